"""Host orchestration: trace batches of rays on the device and shade them into images.

:class:`Tracer` owns the ray constants of a scene and launches ``trace_kernel`` on device arrays
of look directions (from pixels here, from grid corners in the adaptive grid). :class:`RayBatch`
keeps the per-ray results on the device. ``render`` is the per-pixel reference renderer.
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import warp as wp

from . import camera as cam_mod
from .geodesic import DISK, ESCAPED, HORIZON, UNRESOLVED, trace_kernel
from .metric import horizon_radius, photon_orbit_radius
from .scene import RenderSettings, Scene, describe, validate
from .sky import load_sky
from .variant import Variant, device_name, init_warp, resolve_variant

FATE_NAMES = {0: "escaped", 1: "horizon", 2: "disk", 3: "unresolved"}
AOV_NAMES = ("fate", "sky.theta", "sky.phi", "disk.r", "disk.phi", "steps", "hamiltonian")

# Smallest step in ζ (units of M) and floor of sin²θ in the b/sin²θ terms, per precision.
H_MIN = {"float32": 1.0e-9, "float64": 1.0e-14}
SIN2_FLOOR = {"float32": 1.0e-18, "float64": 1.0e-40}
R_ESCAPE_MIN = 1000.0


class RenderCancelled(RuntimeError):
    """The progress callback asked to stop."""


@dataclass
class RayBatch:
    """Per-ray results, device arrays of length n (see ``trace_kernel`` for the layout)."""

    n: int
    fate: wp.array
    steps: wp.array
    sky: wp.array
    hit: wp.array
    consts: wp.array
    length: wp.array
    ham: wp.array
    final: wp.array

    @classmethod
    def allocate(cls, n: int, variant: Variant) -> RayBatch:
        dev = variant.device
        return cls(
            n=n,
            fate=wp.empty(n, dtype=wp.int32, device=dev),
            steps=wp.empty(n, dtype=wp.int32, device=dev),
            sky=wp.empty(n, dtype=variant.vec2, device=dev),
            hit=wp.empty(n, dtype=variant.vec4, device=dev),
            consts=wp.empty(n, dtype=variant.vec2, device=dev),
            length=wp.empty(n, dtype=variant.scalar, device=dev),
            ham=wp.empty(n, dtype=variant.scalar, device=dev),
            final=wp.empty(n, dtype=variant.vec5, device=dev),
        )

    def numpy(self) -> dict[str, np.ndarray]:
        return {k: getattr(self, k).numpy() for k in ("fate", "steps", "sky", "hit", "consts", "length", "ham", "final")}


class Tracer:
    """Traces rays of one scene from its camera with one variant (device + precision)."""

    def __init__(self, scene: Scene, variant: Variant, tolerance: float, max_steps: int = 20000):
        init_warp()
        self.scene = scene
        self.variant = variant
        a = float(scene.spin)
        r_cam = float(scene.camera.r)
        r_plus = horizon_radius(a)
        r_ph = photon_orbit_radius(abs(a), prograde=True)  # innermost photon orbit, co-rotating
        # No ray that reaches r_stop moving inwards can turn back: r_stop < r_ph, and below r_cam.
        self.r_stop = r_plus + 0.5 * min(r_ph - r_plus, r_cam - r_plus)
        self.r_escape = max(R_ESCAPE_MIN, 10.0 * r_cam)
        radii = scene.disk_radii()
        self.r_in, self.r_out = radii if radii is not None else (0.0, -1.0)
        self.tolerance = float(tolerance)
        self.max_steps = int(max_steps)

    def _params(self) -> list:
        T = self.variant.scalar
        c = self.scene.camera
        p = self.variant.precision
        return [
            T(self.scene.spin), T(c.r), T(c.theta), T(c.phi), T(self.r_in), T(self.r_out),
            T(self.tolerance), T(self.r_stop), T(self.r_escape), T(H_MIN[p]), T(SIN2_FLOOR[p]),
            self.max_steps,
        ]  # fmt: skip

    def trace(
        self,
        looks: wp.array,
        progress: Callable[[float], bool] | None = None,
        chunk: int | None = None,
    ) -> RayBatch:
        """Trace every look direction in ``looks`` (device array of vec3, (fwd, right, up))."""
        n = looks.shape[0]
        out = RayBatch.allocate(n, self.variant)
        params = self._params()
        outs = [out.fate, out.steps, out.sky, out.hit, out.consts, out.length, out.ham, out.final]
        dev = self.variant.device
        cpu = not self.variant.is_cuda
        if chunk is None:
            chunk = 32768 if cpu else (n if progress is None else max(1 << 20, n // 16))
        starts = list(range(0, n, chunk))

        def launch(start: int) -> None:
            count = min(chunk, n - start)
            wp.launch(trace_kernel, dim=count, inputs=[looks, *params, start], outputs=outs, device=dev)

        if cpu and len(starts) > 1:
            # Warp's CPU kernels run on the calling thread and release the GIL: one thread per core.
            workers = max(1, min(len(starts), _cpu_count()))
            with ThreadPoolExecutor(max_workers=workers) as pool:
                futures = [pool.submit(launch, s) for s in starts]
                for k, f in enumerate(futures):
                    f.result()
                    if progress is not None and progress((k + 1) / len(starts)) is False:
                        for g in futures:
                            g.cancel()
                        raise RenderCancelled("render cancelled")
        else:
            for k, s in enumerate(starts):
                launch(s)
                if progress is not None:
                    wp.synchronize_device(dev)
                    if progress((k + 1) / len(starts)) is False:
                        raise RenderCancelled("render cancelled")
        wp.synchronize_device(dev)
        return out


def _cpu_count() -> int:
    import os

    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def pixel_looks(variant: Variant, settings: RenderSettings) -> wp.array:
    """Device array of look directions through every pixel centre, row-major."""
    n = settings.width * settings.height
    looks = wp.empty(n, dtype=variant.vec3, device=variant.device)
    T = variant.scalar
    projection = cam_mod.EQUIRECT if settings.projection == "equirect" else cam_mod.PINHOLE
    tan_half = T(math.tan(math.radians(settings.fov_deg) / 2.0))
    wp.launch(
        cam_mod.pixel_looks_kernel,
        dim=n,
        inputs=[settings.width, settings.height, projection, tan_half],
        outputs=[looks],
        device=variant.device,
    )
    return looks


# ---------------------------------------------------------------------------------------------
# Shading


@wp.func
def sample_bilinear_wrap_u(tex: wp.array2d(dtype=wp.vec3f), u: float, v: float):
    """Bilinear lookup at (u, v) ∈ [0,1]², wrapping in u, clamped in v (pixel centres at +½)."""
    h = tex.shape[0]
    w = tex.shape[1]
    x = u * float(w) - 0.5
    y = wp.clamp(v * float(h) - 0.5, 0.0, float(h - 1))
    x0 = wp.floor(x)
    y0 = wp.floor(y)
    fx = x - x0
    fy = y - y0
    i0 = int(x0) % w
    if i0 < 0:
        i0 += w
    i1 = (i0 + 1) % w
    j0 = int(y0)
    j1 = wp.min(j0 + 1, h - 1)
    top = tex[j0, i0] * (1.0 - fx) + tex[j0, i1] * fx
    bot = tex[j1, i0] * (1.0 - fx) + tex[j1, i1] * fx
    return top * (1.0 - fy) + bot * fy


@wp.func
def disk_grid_pattern(r: float, phi: float, r_in: float, r_out: float, base: wp.vec3f):
    """Procedural disk texture: rings of equal r and spokes of equal φ ([Z23] Fig. 4.1)."""
    t = (r - r_in) / (r_out - r_in)
    ring = wp.abs(wp.sin(wp.pi * 12.0 * t))
    spoke = wp.abs(wp.sin(phi * 12.0))
    line = wp.min(ring, spoke)
    shade = 0.35 + 0.65 * wp.smoothstep(0.0, 0.25, line)
    check = float((int(t * 12.0) + int(phi / (2.0 * wp.pi) * 24.0)) % 2)
    return base * shade * (0.75 + 0.25 * check)


@wp.kernel
def shade_pixel_kernel(
    fate: wp.array(dtype=wp.int32),
    sky: wp.array(dtype=Any),
    hit: wp.array(dtype=Any),
    sky_tex: wp.array2d(dtype=wp.vec3f),
    disk_mode: int,
    disk_color: wp.vec3f,
    disk_tex: wp.array2d(dtype=wp.vec3f),
    r_in: float,
    r_out: float,
    rgba: wp.array(dtype=wp.vec4f),
):
    """Colour of each ray: sky (bilinear), black horizon, flat/grid/texture disk, black unresolved."""
    i = wp.tid()
    f = fate[i]
    c = wp.vec3f(0.0, 0.0, 0.0)
    if f == ESCAPED:
        s = sky[i]
        c = sample_bilinear_wrap_u(sky_tex, float(s[1]) / (2.0 * wp.pi), float(s[0]) / wp.pi)
    elif f == DISK:
        h = hit[i]
        r = float(h[0])
        phi = float(h[1])
        if disk_mode == 0:
            c = disk_color
        elif disk_mode == 1:
            c = disk_grid_pattern(r, phi, r_in, r_out, disk_color)
        else:
            c = sample_bilinear_wrap_u(disk_tex, phi / (2.0 * wp.pi), (r - r_in) / (r_out - r_in))
    rgba[i] = wp.vec4f(c[0], c[1], c[2], 1.0)


for _V2, _V4 in ((wp.vec2f, wp.vec4f), (wp.vec2d, wp.vec4d)):
    wp.overload(shade_pixel_kernel, {"sky": wp.array(dtype=_V2), "hit": wp.array(dtype=_V4)})


class Shader:
    """Device-resident textures of a scene and the shading launch."""

    def __init__(self, scene: Scene, variant: Variant, sky_height: int = 1024):
        self.variant = variant
        self.scene = scene
        dev = variant.device
        self.sky_tex = wp.array(load_sky(scene.sky, sky_height), dtype=wp.vec3f, device=dev)
        disk = scene.disk
        self.disk_mode = 0
        tex = np.zeros((2, 2, 3), np.float32)
        if disk is not None:
            self.disk_mode = {"flat": 0, "grid": 1, "texture": 2}[disk.mode]
            if disk.mode == "texture":
                tex = load_sky(disk.texture)
        self.disk_tex = wp.array(tex, dtype=wp.vec3f, device=dev)
        radii = scene.disk_radii()
        self.r_in, self.r_out = radii if radii is not None else (0.0, 1.0)
        self.disk_color = wp.vec3f(*(disk.color if disk is not None else (0.0, 0.0, 0.0)))

    def shade(self, batch: RayBatch) -> wp.array:
        rgba = wp.empty(batch.n, dtype=wp.vec4f, device=self.variant.device)
        wp.launch(
            shade_pixel_kernel,
            dim=batch.n,
            inputs=[
                batch.fate, batch.sky, batch.hit, self.sky_tex, self.disk_mode, self.disk_color,
                self.disk_tex, float(self.r_in), float(self.r_out),
            ],  # fmt: skip
            outputs=[rgba],
            device=self.variant.device,
        )
        return rgba


# ---------------------------------------------------------------------------------------------
# Per-pixel render


@dataclass
class RenderResult:
    beauty: np.ndarray  # (H, W, 4) float32, linear scene-referred RGBA
    aovs: dict[str, np.ndarray]  # name -> (H, W) float32
    metadata: dict[str, Any] = field(default_factory=dict)
    stats: dict[str, Any] = field(default_factory=dict)


def batch_aovs(batch: RayBatch, height: int, width: int) -> dict[str, np.ndarray]:
    """AOV images from a batch (undefined values are 0; the ``fate`` channel disambiguates)."""
    d = batch.numpy()
    shape = (height, width)
    return {
        "fate": d["fate"].astype(np.float32).reshape(shape),
        "sky.theta": d["sky"][:, 0].astype(np.float32).reshape(shape),
        "sky.phi": d["sky"][:, 1].astype(np.float32).reshape(shape),
        "disk.r": d["hit"][:, 0].astype(np.float32).reshape(shape),
        "disk.phi": d["hit"][:, 1].astype(np.float32).reshape(shape),
        "steps": d["steps"].astype(np.float32).reshape(shape),
        "hamiltonian": d["ham"].astype(np.float32).reshape(shape),
    }


def fate_stats(fate: np.ndarray, steps: np.ndarray) -> dict[str, Any]:
    n = max(fate.size, 1)
    s = {f"{name}_fraction": float(np.count_nonzero(fate == k)) / n for k, name in FATE_NAMES.items()}
    s["mean_steps"] = float(steps.mean()) if steps.size else 0.0
    s["max_steps"] = int(steps.max()) if steps.size else 0
    return s


def render(
    scene: Scene,
    settings: RenderSettings,
    progress: Callable[[float], bool] | None = None,
) -> RenderResult:
    """Render ``scene`` (per pixel, or with the adaptive grid when ``settings.method == "grid"``).
    Raises ValidationError, VariantError, SkyError or RenderCancelled (``progress`` returned False)."""
    validate(scene, settings)
    if settings.method == "grid":
        from .grid import default_levels, render_grid

        lo, hi = default_levels(settings)
        return render_grid(
            scene, settings,
            lo if settings.min_level is None else settings.min_level,
            hi if settings.max_level is None else settings.max_level,
            settings.deform_bound, progress,
        )  # fmt: skip
    variant = resolve_variant(settings.device, settings.precision)
    t0 = time.perf_counter()
    shader = Shader(scene, variant)  # loads textures first: a bad sky fails before tracing
    looks = pixel_looks(variant, settings)
    tracer = Tracer(scene, variant, settings.resolved_tolerance(), settings.max_steps)
    t1 = time.perf_counter()
    batch = tracer.trace(looks, progress)
    t2 = time.perf_counter()
    rgba = shader.shade(batch)
    beauty = rgba.numpy().reshape(settings.height, settings.width, 4)
    t3 = time.perf_counter()
    aovs = batch_aovs(batch, settings.height, settings.width)
    stats = fate_stats(aovs["fate"].ravel(), aovs["steps"].ravel())
    stats.update(setup_ms=1e3 * (t1 - t0), trace_ms=1e3 * (t2 - t1), shade_ms=1e3 * (t3 - t2))
    metadata = {
        **describe(scene, settings),
        "variant": str(variant),
        "device_name": device_name(variant),
        "r_stop": tracer.r_stop,
        "r_escape": tracer.r_escape,
        "stats": stats,
    }
    return RenderResult(beauty=beauty, aovs=aovs, metadata=metadata, stats=stats)


__all__ = [
    "AOV_NAMES",
    "DISK",
    "ESCAPED",
    "HORIZON",
    "UNRESOLVED",
    "RayBatch",
    "RenderCancelled",
    "RenderResult",
    "Shader",
    "Tracer",
    "pixel_looks",
    "render",
]
