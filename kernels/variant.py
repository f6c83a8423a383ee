"""The precision/device choice, made once and passed down explicitly.

A :class:`Variant` names a device (``cpu``, ``cuda:N``) and a scalar precision (``float32``,
``float64``) and carries the matching Warp types. ``resolve_variant`` turns a user's request
(``None``/``"auto"`` = first CUDA device, else ``cpu``) into one, or raises
:class:`VariantError` listing what is available.
"""

from __future__ import annotations

from dataclasses import dataclass

import warp as wp

from .geodesic import vec5d, vec5f

PRECISIONS = ("float32", "float64")

_TYPES = {
    "float32": (wp.float32, wp.vec2f, wp.vec3f, wp.vec4f, vec5f),
    "float64": (wp.float64, wp.vec2d, wp.vec3d, wp.vec4d, vec5d),
}


class VariantError(ValueError):
    """The requested device or precision is not available."""


_initialised = False


def init_warp() -> None:
    """Initialise Warp once (configured in ``kernels/__init__``)."""
    global _initialised
    if _initialised:
        return
    wp.init()
    _initialised = True


def available_devices() -> list[str]:
    init_warp()
    return [d.alias for d in wp.get_devices()]


@dataclass(frozen=True)
class Variant:
    device: str
    precision: str

    @property
    def scalar(self):
        return _TYPES[self.precision][0]

    @property
    def vec2(self):
        return _TYPES[self.precision][1]

    @property
    def vec3(self):
        return _TYPES[self.precision][2]

    @property
    def vec4(self):
        return _TYPES[self.precision][3]

    @property
    def vec5(self):
        return _TYPES[self.precision][4]

    @property
    def is_cuda(self) -> bool:
        return self.device.startswith("cuda")

    def __str__(self) -> str:
        return f"{self.device}_{self.precision}"


def resolve_variant(device: str | None = None, precision: str = "float64") -> Variant:
    """Pick the device (``None``/``auto``: first CUDA device if any, else ``cpu``) and precision."""
    if precision not in PRECISIONS:
        raise VariantError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    devices = available_devices()
    if device in (None, "", "auto"):
        device = next((d for d in devices if d.startswith("cuda")), "cpu")
    elif device == "cuda":
        device = "cuda:0"
    if device not in devices:
        raise VariantError(f"device {device!r} is not available; available: {', '.join(devices)}")
    return Variant(device=device, precision=precision)


def device_name(variant: Variant) -> str:
    """Human-readable name of the device, e.g. the GPU model or the CPU."""
    dev = wp.get_device(variant.device)
    if dev.is_cuda:
        return str(dev.name)
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "CPU"
