"""Memory estimate of a render, checked before the engine allocates anything.

The engine allocates per-ray records on its device (``kernels.tracer.RayBatch``; for the adaptive
grid one record per lattice point, about one per pixel, plus its work buffers), shades into RGBA,
then copies the records and the image to the host for the AOVs and the EXR. The byte counts below
follow those arrays for the scalar size s (8 for float64, 4 for float32); they are an estimate of
the peak, not an exact account, so the check keeps a margin (:data:`USABLE_FRACTION`).

On the CPU the device memory is the host memory: both counts are held against the available RAM.
On a CUDA device the device part is held against the GPU's free memory, the host part against RAM.
A render that does not fit is refused with the largest size of the same aspect ratio that does
(:func:`check_memory`: the Blender add-on asks before every bake, on the main thread).
"""

from __future__ import annotations

import math
import os

from .scene import RenderSettings, Scene
from .tracer import RayRecord
from .variant import resolve_variant

USABLE_FRACTION = 0.8  # of the free memory; the rest is left to Blender, the OS and the estimate's error


class BudgetError(ValueError):
    """The render would not fit in the free memory of its device."""


def record_bytes(precision: str) -> int:
    """Bytes of the engine's per-ray record (``kernels.tracer.RayRecord``: fate, steps, sky, hit,
    consts, length, ham, final state and the behind-the-disk fields, aligned) in ``precision``."""
    return int(RayRecord[precision].numpy_dtype()["itemsize"])


def bytes_per_pixel(method: str, precision: str, through: bool) -> tuple[int, int]:
    """(device, host) bytes per pixel of a bake (module docstring).

    One :func:`record_bytes` per ray (the record holds the behind-the-disk fields whether the disk
    is see-through or not, so ``through`` changes nothing); per pixel also the look direction (3s),
    RGBA (16) and (g, T) (8). Host: the RGBA copy (16), the records' copy, the AOV images (9 or
    11 float32) and the EXR's float32 buffer and its contiguous copy (2 × 16).
    """
    s = 8 if precision == "float64" else 4
    record = record_bytes(precision)
    if method == "grid":
        # points (a record each) + point level (4) + need/offs/todo (12) + looks (3s) + the traced
        # batch (a record); frame: RGBA (16) + 11 AOVs (44). Host: the points' copy for statistics.
        device = record + 4 + 12 + 3 * s + record + 16 + 44
        host = record + 16 + 44 + 2 * 16
    else:
        device = 3 * s + record + 16 + 8
        host = 16 + record + 9 * 4 + 8 + 2 * 16
    return device, host


def texture_bytes(paths) -> int:
    """Decoded size of image inputs: float32 RGB on the host and the device, plus a float64 RGBA
    summed-area table (the grid's sky footprint and the disk texture filter): 12 + 12 + 32 per texel."""
    total = 0
    for path in paths:
        w, h = image_size(path)
        total += w * h * (12 + 12 + 32)
    return total


def image_size(path: str) -> tuple[int, int]:
    """(width, height) from the file's header (OpenImageIO, shipped with Blender); (0, 0) if unreadable
    (the engine then reports the file itself)."""
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(path)
    if inp is None:
        return 0, 0
    try:
        spec = inp.spec()
        return spec.width, spec.height
    finally:
        inp.close()


def available_ram() -> int | None:
    """Bytes of RAM available to a new allocation (Linux: MemAvailable), or None if unknown."""
    if os.path.isfile("/proc/meminfo"):
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):  # no sysconf (Windows) or no such name
        return None


def device_free(device: str) -> int | None:
    """Free bytes on a CUDA device (Warp's count), None for the CPU or if unknown."""
    if not device.startswith("cuda"):
        return None
    import warp as wp

    free = getattr(wp.get_device(device), "free_memory", None)
    return int(free) if free else None


def _gib(n: float) -> str:
    return f"{n / 2**30:.1f} GiB"


def check(width: int, height: int, method: str, precision: str, device: str, through: bool = False,
          textures=(), ram: int | None = None, gpu: int | None = None) -> None:  # fmt: skip
    """Raise BudgetError if a ``width`` × ``height`` bake does not fit; ``device`` is the resolved
    engine device ("cpu", "cuda:0"). ``ram``/``gpu``: free bytes (None: measured now)."""
    dev_px, host_px = bytes_per_pixel(method, precision, through)
    fixed = texture_bytes(textures)
    cuda = device.startswith("cuda")
    ram = available_ram() if ram is None else ram
    gpu = (device_free(device) if cuda else None) if gpu is None else gpu
    limits = []  # (bytes per pixel, usable bytes, what)
    if cuda:
        if gpu is not None:
            limits.append((dev_px, USABLE_FRACTION * gpu - fixed, f"{device} has {_gib(gpu)} free"))
        if ram is not None:
            limits.append((host_px, USABLE_FRACTION * ram - fixed, f"the host has {_gib(ram)} of RAM available"))
    elif ram is not None:
        limits.append((dev_px + host_px, USABLE_FRACTION * ram - 2 * fixed, f"the CPU has {_gib(ram)} of RAM available"))
    n = width * height
    for per_px, usable, what in limits:
        if n * per_px <= usable:
            continue
        need = n * per_px + fixed
        scale = math.sqrt(max(usable, 0.0) / (n * per_px))
        w, h = int(width * scale), int(height * scale)
        while w > 0 and h > 0 and w * h * per_px > usable:
            w, h = w - 1, max(h - 1, 0)
        fits = f"the largest bake of this shape that fits is {w}x{h}" if w > 0 and h > 0 else "no size fits"
        raise BudgetError(
            f"a {width}x{height} bake needs about {_gib(need)} ({method}, {precision}) but {what}; {fits}"
        )


def check_memory(scene: Scene, settings: RenderSettings, ram: int | None = None, gpu: int | None = None) -> None:
    """Raise BudgetError if rendering ``scene`` with ``settings`` (validated) would not fit in its
    device's free memory, with the size that fits: before the engine allocates, so that a render
    too large for the machine fails at once."""
    device = resolve_variant(settings.device, settings.precision).device
    disk = scene.disk
    through = disk is not None and float(disk.opacity) < 1.0
    textures = [p for p in (scene.sky, disk.texture if disk is not None else None) if isinstance(p, str) and os.path.isfile(p)]
    check(settings.width, settings.height, settings.method, settings.precision, device, through, textures, ram, gpu)


__all__ = ["BudgetError", "USABLE_FRACTION", "bytes_per_pixel", "check", "check_memory", "record_bytes", "texture_bytes"]
