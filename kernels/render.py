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
from .camera import EQUIRECT, look_direction
from .geodesic import DISK, ESCAPED, HORIZON, UNRESOLVED, trace_kernel, wrap_2pi
from .metric import horizon_radius, photon_orbit_radius
from .scene import RenderSettings, Scene, describe, validate
from .shading import (  # noqa: F401  (sample_bilinear_wrap_u, disk_grid_pattern: used by kernels/grid.py)
    DiskShading,
    disk_grid_pattern,
    disk_over,
    disk_shade,
    make_disk_shading,
    sample_bilinear_wrap_u,
    thesis_area_magnification,
)
from .sky import load_sky
from .variant import Variant, device_name, init_warp, resolve_variant

FATE_NAMES = {0: "escaped", 1: "horizon", 2: "disk", 3: "unresolved"}
AOV_NAMES = ("fate", "sky.theta", "sky.phi", "disk.r", "disk.phi", "steps", "hamiltonian", "disk.g", "disk.T")

# Smallest step in ζ (units of M) and floor of sin²θ in the b/sin²θ terms, per precision.
H_MIN = {"float32": 1.0e-9, "float64": 1.0e-14}
SIN2_FLOOR = {"float32": 1.0e-12, "float64": 1.0e-20}  # |sinθ| of 1e-6 / 1e-10: "on the axis"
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
    # What lies behind a see-through disk (length n when traced ``through``, else length 1, unused).
    through: bool = False
    behind_fate: wp.array | None = None
    behind_sky: wp.array | None = None
    behind_hit: wp.array | None = None

    @classmethod
    def allocate(cls, n: int, variant: Variant, through: bool = False) -> RayBatch:
        dev = variant.device
        m = n if through else 1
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
            through=bool(through),
            behind_fate=wp.zeros(m, dtype=wp.int32, device=dev),
            behind_sky=wp.zeros(m, dtype=variant.vec2, device=dev),
            behind_hit=wp.zeros(m, dtype=variant.vec4, device=dev),
        )

    def kernel_outputs(self) -> list:
        """The output arguments of ``trace_kernel`` (after ``offset``), in order."""
        return [
            self.fate, self.steps, self.sky, self.hit, self.consts, self.length, self.ham, self.final,
            int(self.through), self.behind_fate, self.behind_sky, self.behind_hit,
        ]  # fmt: skip

    def numpy(self) -> dict[str, np.ndarray]:
        keys = ("fate", "steps", "sky", "hit", "consts", "length", "ham", "final")
        if self.through:
            keys = keys + ("behind_fate", "behind_sky", "behind_hit")
        return {k: getattr(self, k).numpy() for k in keys}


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

    @property
    def through(self) -> bool:
        """Trace through the disk (a see-through disk, ``Disk.opacity`` < 1, [Z23] §4.2.5)."""
        d = self.scene.disk
        return d is not None and float(getattr(d, "opacity", 1.0)) < 1.0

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
        out: RayBatch | None = None,
    ) -> RayBatch:
        """Trace every look direction in ``looks`` (device array of vec3, (fwd, right, up)).

        ``out``: a preallocated batch (``RayBatch.allocate`` with at least as many rays, on this
        tracer's variant and with its ``through``) whose first n = len(looks) entries are written
        and which is returned, so that repeated calls allocate nothing; None: a new batch of n.
        Raises ValueError if ``out`` is too small or its ``through`` differs.
        """
        n = looks.shape[0]
        if out is None:
            out = RayBatch.allocate(n, self.variant, through=self.through)
        elif out.n < n or out.through != self.through:
            raise ValueError(
                f"out holds {out.n} rays (through={out.through}); tracing needs {n} (through={self.through})"
            )
        params = self._params()
        outs = out.kernel_outputs()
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
# Shading (the disk's colour: kernels/shading.py, shared with the grid's frame generation)


@wp.func
def sky_point(sky_tex: wp.array2d(dtype=wp.vec3f), s: Any):
    """Sky radiance at celestial (θ∞, φ∞), bilinear."""
    return sample_bilinear_wrap_u(sky_tex, float(s[1]) / (2.0 * wp.pi), float(s[0]) / wp.pi)


@wp.func
def hit_step(fate: wp.array(dtype=wp.int32), hit: wp.array(dtype=Any), c: int, m: int, p: int):
    """Disk coordinates' change (Δr, Δφ) over one pixel towards the neighbours m and p (−1: none).

    The central difference where both neighbours are on the disk with one-sided differences
    within a factor 2 (the same image, smooth); else the shorter one-sided difference (robust
    where a neighbour lies on another image of the disk). (0, 0) without neighbours."""
    pi = wp.float64(wp.pi)
    hc = hit[c]
    best = wp.float64(-1.0)
    dr = wp.float64(0.0)
    dph = wp.float64(0.0)
    n_ok = int(0)
    lens = wp.vec2d(0.0, 0.0)
    sum_r = wp.float64(0.0)
    sum_p = wp.float64(0.0)
    for side in range(2):
        n = m
        if side == 1:
            n = p
        if n >= 0:
            if fate[n] == DISK:
                hn = hit[n]
                d_r = wp.float64(hn[0]) - wp.float64(hc[0])
                d_p = wrap_2pi(wp.float64(hn[1]) - wp.float64(hc[1]) + pi) - pi
                ln = wp.abs(d_r) + wp.float64(hc[0]) * wp.abs(d_p)
                lens[n_ok] = ln
                n_ok += 1
                sgn = wp.float64(float(2 * side - 1))  # (c − m) and (p − c)
                sum_r += sgn * d_r
                sum_p += sgn * d_p
                if best < wp.float64(0.0) or ln < best:
                    best = ln
                    dr = sgn * d_r
                    dph = sgn * d_p
    if n_ok == 2:
        two = wp.float64(2.0)
        if lens[0] <= two * lens[1] and lens[1] <= two * lens[0]:
            return sum_r / two, sum_p / two
    return dr, dph


@wp.func
def pixel_solid_angle(x: wp.float64, y: wp.float64, w: wp.float64, h: wp.float64, projection: int, tan_half: wp.float64):
    """Flat-space solid angle of the pixel with top-left corner (x, y) (parallelogram of its
    corner directions; pixel-sized, so the small-angle form is exact to O(pixel²))."""
    one = wp.float64(1.0)
    n00 = look_direction(x, y, w, h, projection, tan_half)
    n10 = look_direction(x + one, y, w, h, projection, tan_half)
    n01 = look_direction(x, y + one, w, h, projection, tan_half)
    return wp.length(wp.cross(n10 - n00, n01 - n00))


@wp.kernel
def shade_pixel_kernel(
    fate: wp.array(dtype=wp.int32),
    sky: wp.array(dtype=Any),
    hit: wp.array(dtype=Any),
    consts: wp.array(dtype=Any),
    length: wp.array(dtype=Any),
    through: int,
    behind_fate: wp.array(dtype=wp.int32),
    behind_sky: wp.array(dtype=Any),
    behind_hit: wp.array(dtype=Any),
    sky_tex: wp.array2d(dtype=wp.vec3f),
    ds: DiskShading,
    width: int,
    height: int,
    projection: int,
    tan_half_fov: wp.float64,
    rgba: wp.array(dtype=wp.vec4f),
    disk_aov: wp.array(dtype=wp.vec2f),
):
    """Colour of each ray: sky (bilinear), black horizon, the disk (kernels/shading.disk_shade;
    alpha-blended over what lies behind a see-through disk), black unresolved.

    ``width`` > 0: the rays are the pixels of a width × height image, row-major; the disk
    footprint of a pixel (texture filter, thesis area lensing) comes from its neighbours.
    ``disk_aov`` = (g, observed T in K) of the disk hit, 0 off the disk."""
    i = wp.tid()
    f = fate[i]
    c = wp.vec3f(0.0, 0.0, 0.0)
    g = float(0.0)
    T = float(0.0)
    if f == ESCAPED:
        c = sky_point(sky_tex, sky[i])
    elif f == DISK:
        h = hit[i]
        r = wp.float64(h[0])
        phi = wp.float64(h[1])
        b = wp.float64(consts[i][0])
        zero = wp.float64(0.0)
        dr = zero
        dphi = zero
        mu = wp.float64(1.0)
        if width > 0:
            x = i % width
            y = i // width
            xm = x - 1
            xp = x + 1
            if projection == EQUIRECT:
                xm = (xm + width) % width
                xp = xp % width
            mx = -1
            px = -1
            if xm >= 0:
                mx = y * width + xm
            if xp < width:
                px = y * width + xp
            my = -1
            py = -1
            if y > 0:
                my = i - width
            if y + 1 < height:
                py = i + width
            dr_x, dp_x = hit_step(fate, hit, i, mx, px)
            dr_y, dp_y = hit_step(fate, hit, i, my, py)
            half = wp.float64(0.5)
            dr = half * (wp.abs(dr_x) + wp.abs(dr_y))
            dphi = half * (wp.abs(dp_x) + wp.abs(dp_y))
            if ds.lensing == 1:
                # disk area of the pixel: |∂P/∂x × ∂P/∂y|, P = (r cos φ, r sin φ)
                cp = wp.cos(phi)
                sp = wp.sin(phi)
                ax = dr_x * cp - r * sp * dp_x
                ay = dr_x * sp + r * cp * dp_x
                bx = dr_y * cp - r * sp * dp_y
                by = dr_y * sp + r * cp * dp_y
                area = wp.abs(ax * by - ay * bx)
                omega = pixel_solid_angle(
                    wp.float64(float(x)), wp.float64(float(y)), wp.float64(float(width)), wp.float64(float(height)),
                    projection, tan_half_fov,
                )
                if area > zero:
                    mu = thesis_area_magnification(area, omega, wp.float64(length[i]), r, ds.a, b, wp.float64(h[3]))
        c, g, T = disk_shade(ds, r, phi, wp.float64(h[2]), b, dr, dphi, mu)
        if through != 0 and ds.opacity < 1.0:
            bf = behind_fate[i]
            cb = wp.vec3f(0.0, 0.0, 0.0)
            if bf == ESCAPED:
                cb = sky_point(sky_tex, behind_sky[i])
            elif bf == DISK:
                hb = behind_hit[i]
                cb, gb, Tb = disk_shade(ds, wp.float64(hb[0]), wp.float64(hb[1]), wp.float64(hb[2]), b, zero, zero, mu)
            c = disk_over(ds, c, cb)  # [Z23] §4.2.5
    rgba[i] = wp.vec4f(c[0], c[1], c[2], 1.0)
    disk_aov[i] = wp.vec2f(g, T)


for _V2, _V4, _T in ((wp.vec2f, wp.vec4f, wp.float32), (wp.vec2d, wp.vec4d, wp.float64)):
    wp.overload(
        shade_pixel_kernel,
        {
            "sky": wp.array(dtype=_V2), "hit": wp.array(dtype=_V4), "consts": wp.array(dtype=_V2),
            "length": wp.array(dtype=_T), "behind_sky": wp.array(dtype=_V2), "behind_hit": wp.array(dtype=_V4),
        },
    )  # fmt: skip


class Shader:
    """Device-resident textures and disk model of a scene, and the shading launch.

    ``disk`` is the :class:`~kernels.shading.DiskShading` shared with the grid's frame generation;
    ``info`` has the disk's peak proper temperature and exposure (render metadata)."""

    def __init__(self, scene: Scene, variant: Variant, sky_height: int = 1024):
        self.variant = variant
        self.scene = scene
        dev = variant.device
        self.sky_tex = wp.array(load_sky(scene.sky, sky_height), dtype=wp.vec3f, device=dev)
        self.disk, self.info = make_disk_shading(scene, dev)
        radii = scene.disk_radii()
        self.r_in, self.r_out = radii if radii is not None else (0.0, 1.0)
        self.disk_aov: wp.array | None = None

    def shade(self, batch: RayBatch, settings: RenderSettings | None = None) -> wp.array:
        """RGBA of every ray of ``batch``; with ``settings`` the batch is that image's pixels
        (enables the pixel footprint). Leaves (g, T) per ray in ``self.disk_aov``."""
        dev = self.variant.device
        rgba = wp.empty(batch.n, dtype=wp.vec4f, device=dev)
        self.disk_aov = wp.zeros(batch.n, dtype=wp.vec2f, device=dev)
        width = height = 0
        projection = cam_mod.EQUIRECT
        tan_half = 1.0
        if settings is not None and settings.width * settings.height == batch.n:
            width, height = settings.width, settings.height
            projection = cam_mod.EQUIRECT if settings.projection == "equirect" else cam_mod.PINHOLE
            tan_half = math.tan(math.radians(settings.fov_deg) / 2.0)
        wp.launch(
            shade_pixel_kernel,
            dim=batch.n,
            inputs=[
                batch.fate, batch.sky, batch.hit, batch.consts, batch.length, int(batch.through),
                batch.behind_fate, batch.behind_sky, batch.behind_hit, self.sky_tex, self.disk,
                width, height, projection, wp.float64(tan_half),
            ],  # fmt: skip
            outputs=[rgba, self.disk_aov],
            device=dev,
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


def batch_aovs(batch: RayBatch, height: int, width: int, disk_aov: wp.array | None = None) -> dict[str, np.ndarray]:
    """AOV images from a batch (undefined values are 0; the ``fate`` channel disambiguates).
    ``disk_aov``: the (g, T) per ray left by :meth:`Shader.shade` (``disk.g``, ``disk.T``; else 0)."""
    d = batch.numpy()
    shape = (height, width)
    gT = disk_aov.numpy() if disk_aov is not None else np.zeros((batch.n, 2), np.float32)
    return {
        "disk.g": gT[:, 0].astype(np.float32).reshape(shape),
        "disk.T": gT[:, 1].astype(np.float32).reshape(shape),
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
    rgba = shader.shade(batch, settings)
    beauty = rgba.numpy().reshape(settings.height, settings.width, 4)
    t3 = time.perf_counter()
    aovs = batch_aovs(batch, settings.height, settings.width, shader.disk_aov)
    stats = fate_stats(aovs["fate"].ravel(), aovs["steps"].ravel())
    stats.update(setup_ms=1e3 * (t1 - t0), trace_ms=1e3 * (t2 - t1), shade_ms=1e3 * (t3 - t2))
    metadata = render_metadata(scene, settings, tracer, shader, stats)
    return RenderResult(beauty=beauty, aovs=aovs, metadata=metadata, stats=stats)


def render_metadata(scene: Scene, settings: RenderSettings, tracer: Tracer, shader: Shader, stats: dict, **extra) -> dict:
    """The EXR-header/metadata dict shared by the per-pixel and grid renderers."""
    return {
        **describe(scene, settings),
        **extra,
        "variant": str(tracer.variant),
        "device_name": device_name(tracer.variant),
        "r_stop": tracer.r_stop,
        "r_escape": tracer.r_escape,
        **shader.info,
        "stats": stats,
    }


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
    "render_metadata",
]
