"""Frame generation from an adaptive grid ([VE21]; [Z23] §2.3, §4.2): one thread per pixel.

Find the finest block containing the pixel centre; group the corners by fate and interpolate each
group's values bilinearly (weights renormalised within the group, φ unwrapped) — never across
fates; the pixel's colour is the groups' colours weighted by their bilinear coverage (at the disk
or shadow edge of a max-level block this is a 2×2 supersample). The sky is integrated over the
pixel footprint (its four corners mapped to the celestial sphere), using the axis-aligned box in
(φ∞, θ∞) with a summed-area table [Cro84] of the texture weighted by solid angle, φ wrapping and
boxes around a pole widened to the pole; the box is at least one texel wide, where the box filter
equals bilinear filtering (kernels/footprint.py).

A moving camera (docs/MOTION.md): the lattice traces its boosted looks (the grid's projection
carries the velocity), and each pixel's colours get its own E_c/E_F (kernels/projection.pixel_doppler
at the pixel centre): the disk's g (kernels/shading.disk_shade_seen) and the sky's g⁴ and colour
(kernels/shading.sky_seen, after the footprint filter).

A see-through disk: what lies behind it is interpolated in the same way from the behind values of
all four corners (they are continuous across the disk's edge), grouped by behind fate (the sky
behind with its own footprint, a second disk image point-sampled as the per-pixel renderer does),
and the disk's colour is blended over it with kernels/shading.disk_over.

Lensing magnification μ = Ω_pixel/Ω_footprint (capped at ``MAX_MAGNIFICATION`` where a footprint
collapses onto a caustic; flat-space solid angle of the pixel over the solid angle its footprint
covers on the sky, [Z23] §4.1.5) is an AOV and, with ``magnify_sky``, a factor on the sky. It is
off by default: radiance (surface brightness) is conserved along rays, so an extended sky must
not be rescaled, and a point source painted into the texture already receives its magnification
from the footprint average (flux F spread over Ω_footprint, seen in Ω_pixel: F·μ). The factor
belongs to stars rendered as points, not to a texture.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Iterable

import numpy as np
import warp as wp

from ..enums import TextureFilter, warp_constants
from ..footprint import quad_solid_angle, sample_bilinear_wrap_u, sky_footprint_color, sky_unit
from ..geodesic import DISK, ESCAPED, wrap_2pi
from ..projection import ProjectionParams, pixel_doppler
from ..results import HostBuffers, to_host
from ..scene import ValidationError
from ..shading import (
    L_THESIS_AREA,
    DiskShading,
    disk_over,
    disk_shade_seen,
    sky_seen,
    sky_temperature_at,
    thesis_area_magnification,
)
from ..textures import SceneTextures, SkyTextures
from ..tracer import RayRecord, run_on_cores
from ..variant import MODULE_OPTIONS, ScalarTypes, precision_kernel, precision_struct
from .block import (
    argmax4,
    fate_coverage,
    group_weights,
    interp_hit,
    interp_sky,
    pixel_block,
    pixel_corner,
    pixel_solid_angle,
    weighted_mean4,
)
from .lattice import AdaptiveGrid

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)

FOOTPRINT, POINT = warp_constants(TextureFilter)  # how frame generation samples the sky
BACKGROUND_MODES = {m.label: int(m) for m in TextureFilter}
CPU_CHUNK = 1 << 16  # pixels per CPU launch of the frame (cancel latency: a chunk's time, ~20 ms)
MAX_MAGNIFICATION = 1.0e4  # cap of μ where a pixel's sky footprint degenerates (module docstring)

GRID_AOV_NAMES = (
    "fate", "sky.theta", "sky.phi", "disk.r", "disk.phi", "steps", "hamiltonian",
    "grid.level", "lensing.magnification", "disk.g", "disk.T",
)  # fmt: skip


@precision_struct
def FrameParams(t: ScalarTypes):
    class FrameParams:
        """The image, the grid's lattice and the sampling options of frame generation."""

        proj: ProjectionParams[t.name]
        width: int
        height: int
        nx: int  # finest blocks across and down
        ny: int
        gw: int  # lattice points across
        wrap: int
        min_level: int
        max_level: int
        finest_px: t.scalar  # pixels per finest block
        offset: t.scalar  # sample offset of the lattice
        background: int  # FOOTPRINT or POINT
        magnify_sky: int
        through: int  # a see-through disk
        first: int  # pixel of thread 0 (the CPU launches the frame in chunks)
        phi_offset: t.scalar  # the camera's φ minus the φ the grid was traced from (symmetry)

    return FrameParams


# ---------------------------------------------------------------------------------------------
# The sky, the disk and what lies behind it at a pixel


@wp.func
def disk_samples(fp: Any, cell: Any, hc: Any, f: wp.vec4i, h0: Any, h1: Any, h2: Any, h3: Any):
    """The disk hit's (r, φ) at the pixel's four corners (``cell``: ``pixel_cell``), each from the
    block's disk corners (fates ``f``, hits h; the centre's ``hc`` where a corner has none)."""
    zero = type(fp.offset)(0.0)
    rq = wp.vector(zero, zero, zero, zero)
    pq = wp.vector(zero, zero, zero, zero)
    for q in range(4):
        ex, ey, wq = pixel_corner(q, cell, fp)
        wq_disk = group_weights(wq, f, DISK)
        hq = hc
        if wq_disk[0] + wq_disk[1] + wq_disk[2] + wq_disk[3] > zero:
            hq = interp_hit(wq_disk, h0, h1, h2, h3)
        rq[q] = hq[0]
        pq[q] = hq[1]
    return rq, pq


@wp.func
def disk_footprint(hc: Any, rq: Any, pq: Any):
    """The disk footprint's centre (r, φ) and its half extents in r and φ from the pixel's hit at
    the centre (``hc``) and its corners' (r, φ) (``disk_samples``): the (r, φ) box of the texture
    filter, [Z23] §4.2.4."""
    pi = wp.float64(wp.pi)
    r_c = wp.float64(hc[0])
    ph_c = wp.float64(hc[1])
    r_lo = r_c
    r_hi = r_c
    d_lo = wp.float64(0.0)
    d_hi = wp.float64(0.0)
    for q in range(4):
        r_q = wp.float64(rq[q])
        dq = wrap_2pi(wp.float64(pq[q]) - ph_c + pi) - pi
        r_lo = wp.min(r_lo, r_q)
        r_hi = wp.max(r_hi, r_q)
        d_lo = wp.min(d_lo, dq)
        d_hi = wp.max(d_hi, dq)
    half = wp.float64(0.5)
    return r_c, ph_c, half * (r_hi - r_lo), half * (d_hi - d_lo)


@wp.func
def disk_color(ds: DiskShading, fp: Any, cell: Any, hc: Any, rq: Any, pq: Any, b: wp.float64, length: wp.float64, doppler: wp.float64):
    """The disk's colour, g, gT and thesis lensing factor μ at the pixel (kernels/shading.disk_shade,
    the per-pixel renderer's model) from its hit at the centre (``hc``) and its corners' (r, φ)
    (``disk_samples``): the footprint on the disk is the (r, φ) box for the texture filter
    (``disk_footprint``), and its area for the thesis' lensing factor μ, [Z23] §4.1.5 (1 without
    that option); ``doppler``: a moving camera's E_c/E_F at the pixel (docs/MOTION.md; 1 at rest)."""
    r_c, ph_c, half_dr, half_dphi = disk_footprint(hc, rq, pq)
    mu = wp.float64(1.0)
    if ds.lensing == L_THESIS_AREA:
        pi = wp.float64(wp.pi)
        xs = wp.vec4d(0.0, 0.0, 0.0, 0.0)
        ys = wp.vec4d(0.0, 0.0, 0.0, 0.0)
        for q in range(4):
            r_q = wp.float64(rq[q])
            dq = wrap_2pi(wp.float64(pq[q]) - ph_c + pi) - pi
            xs[q] = r_q * wp.cos(ph_c + dq)
            ys[q] = r_q * wp.sin(ph_c + dq)
        # shoelace area of the corner quad 00 → 10 → 11 → 01 on the disk plane
        area = wp.float64(0.5) * wp.abs(
            xs[0] * ys[1] - xs[1] * ys[0] + xs[1] * ys[3] - xs[3] * ys[1]
            + xs[3] * ys[2] - xs[2] * ys[3] + xs[2] * ys[0] - xs[0] * ys[2]
        )  # fmt: skip
        if area > wp.float64(0.0):
            omega_pix = pixel_solid_angle(cell, fp)
            mu = thesis_area_magnification(area, omega_pix, length, r_c, ds.a, b, wp.float64(hc[3]))
    c, g, T = disk_shade_seen(ds, r_c, ph_c, wp.float64(hc[2]), b, half_dr, half_dphi, mu, doppler)
    return c, g, T, mu


@wp.func
def disk_color_at(
    ds: DiskShading, fp: Any, cell: Any, hc: Any, f: wp.vec4i, h0: Any, h1: Any, h2: Any, h3: Any, b: wp.float64, length: wp.float64,
    doppler: wp.float64,
):  # fmt: skip
    """``disk_color`` of the pixel from one block's corners."""
    rq, pq = disk_samples(fp, cell, hc, f, h0, h1, h2, h3)
    return disk_color(ds, fp, cell, hc, rq, pq, b, length, doppler)


@wp.func
def sky_samples(fp: Any, cell: Any, w_esc: Any, f: wp.vec4i, s0: Any, s1: Any, s2: Any, s3: Any):
    """(θ∞, φ∞) at the pixel centre and (θ∞, φ∞) at its four corners (ts, ps), each interpolated
    from the block's escaped corners (fates f, sky values s; ``w_esc``: the centre's bilinear
    weights restricted to them, not all 0)."""
    zero = type(fp.offset)(0.0)
    s_c = interp_sky(w_esc, s0, s1, s2, s3)
    ts = wp.vector(zero, zero, zero, zero)
    ps = wp.vector(zero, zero, zero, zero)
    for q in range(4):
        ex, ey, wq = pixel_corner(q, cell, fp)
        wq_esc = group_weights(wq, f, ESCAPED)
        sq = s_c
        if wq_esc[0] + wq_esc[1] + wq_esc[2] + wq_esc[3] > zero:
            sq = interp_sky(wq_esc, s0, s1, s2, s3)
        ts[q] = sq[0]
        ps[q] = sq[1]
    return s_c[0], s_c[1], ts, ps


@wp.func
def sky_color(sky: SkyTextures, fp: Any, cell: Any, th: Any, ph: Any, ts: Any, ps: Any):  # the camera's ZAMO sees it
    """The sky's colour at the pixel from the celestial directions at its centre (θ∞, φ∞) and
    corners (``sky_samples``): the footprint box of the corners, or bilinear at the centre with
    ``fp.background`` POINT; × μ with ``fp.magnify_sky``; and the lensing magnification
    μ = Ω_pixel/Ω_footprint (module docstring)."""
    t0 = wp.float64(ts[0])
    t1 = wp.float64(ts[1])
    t2 = wp.float64(ts[2])
    t3 = wp.float64(ts[3])
    q0 = wp.float64(ps[0])
    q1 = wp.float64(ps[1])
    q2 = wp.float64(ps[2])
    q3 = wp.float64(ps[3])
    omega_pix = pixel_solid_angle(cell, fp)
    omega_sky = quad_solid_angle(sky_unit(t0, q0), sky_unit(t1, q1), sky_unit(t3, q3), sky_unit(t2, q2))
    # A footprint that collapses (corners on a fold caustic, or all on one point) has no area to
    # divide by; the pixel-averaged magnification stays finite there, so μ is capped (documented).
    mag = float(wp.min(omega_pix / wp.max(omega_sky, wp.float64(1.0e-300)), wp.float64(MAX_MAGNIFICATION)))
    c_sky = wp.vec3f(0.0, 0.0, 0.0)
    if fp.background == POINT:
        c_sky = sample_bilinear_wrap_u(sky.tex, float(ph) / (2.0 * wp.pi), float(th) / wp.pi)
    else:
        c_sky = sky_footprint_color(sky.sat, t0, t1, t2, t3, q0, q1, q2, q3)
    if fp.magnify_sky != 0:
        c_sky = c_sky * mag
    return c_sky, mag


@wp.func
def sky_color_at(
    ds: DiskShading, sky: SkyTextures, fp: Any, cell: Any, w_esc: Any, f: wp.vec4i, s0: Any, s1: Any, s2: Any, s3: Any, doppler: float
):  # fmt: skip
    """(θ∞, φ∞) at the pixel centre, ``sky_color`` and μ of the pixel from one block's corners; a
    moving camera (``fp.proj.boost``) sees that colour with E_c/E_F = ``doppler``
    (kernels/shading.sky_seen, the colour temperature at the centre)."""
    th, ph, ts, ps = sky_samples(fp, cell, w_esc, f, s0, s1, s2, s3)
    c_sky, mag = sky_color(sky, fp, cell, th, ph, ts, ps)
    if fp.proj.boost != 0:
        c_sky = sky_seen(ds, c_sky, sky_temperature_at(sky.temp, float(th), float(ph)), doppler)
    return th, ph, c_sky, mag


@wp.func
def behind_color_at(
    ds: DiskShading, sky: SkyTextures, fp: Any, cell: Any, w: Any, r0: Any, r1: Any, r2: Any, r3: Any, mu: wp.float64, doppler: float
):  # fmt: skip
    """What lies behind a see-through disk at the pixel, from the block corners' behind values
    (records r: fates, sky, hits, photon b) grouped by fate with the pixel's bilinear weights ``w``,
    each group's colour weighted by its coverage: the sky as ``sky_color_at`` does it, a second
    disk image point-sampled with the front hit's μ (as the per-pixel renderer), black shadow."""
    zero = type(fp.offset)(0.0)
    f = wp.vec4i(r0.behind_fate, r1.behind_fate, r2.behind_fate, r3.behind_fate)
    w_esc = group_weights(w, f, ESCAPED)
    w_disk = group_weights(w, f, DISK)
    c_esc = w_esc[0] + w_esc[1] + w_esc[2] + w_esc[3]
    c_disk = w_disk[0] + w_disk[1] + w_disk[2] + w_disk[3]
    color = wp.vec3f(0.0, 0.0, 0.0)
    if c_esc > zero:
        th, ph, c_sky, mag = sky_color_at(ds, sky, fp, cell, w_esc, f, r0.behind_sky, r1.behind_sky, r2.behind_sky, r3.behind_sky, doppler)
        color = color + float(c_esc) * c_sky
    if c_disk > zero:
        hb = interp_hit(w_disk, r0.behind_hit, r1.behind_hit, r2.behind_hit, r3.behind_hit)
        bb = weighted_mean4(w_disk, r0.consts[0], r1.consts[0], r2.consts[0], r3.consts[0])
        d0 = wp.float64(0.0)
        c_d, g_b, T_b = disk_shade_seen(ds, wp.float64(hb[0]), wp.float64(hb[1]), wp.float64(hb[2]), wp.float64(bb), d0, d0, mu, wp.float64(doppler))
        color = color + float(c_disk) * c_d
    return color


@wp.func
def write_aovs(
    aov: wp.array2d(dtype=wp.float32), t: int, dominant: int, sky: wp.vec2f, disk: wp.vec4f, steps: float, ham: float, level: int, mag: float
):  # fmt: skip
    """Pixel t's AOV rows (``GRID_AOV_NAMES``): the dominant fate, (θ∞, φ∞) where it is the sky,
    (r, φ, g, gT) where it is the disk, steps, |H|, the leaf level and μ."""
    aov[0, t] = float(dominant)
    if dominant == ESCAPED:
        aov[1, t] = sky[0]
        aov[2, t] = sky[1]
    if dominant == DISK:
        aov[3, t] = disk[0]
        aov[4, t] = disk[1]
        aov[9, t] = disk[2]
        aov[10, t] = disk[3]
    aov[5, t] = steps
    aov[6, t] = ham
    aov[7, t] = float(level)
    aov[8, t] = mag


# ---------------------------------------------------------------------------------------------
# The frame


@precision_kernel(lambda t: {"fp": FrameParams[t.name], "points": wp.array(dtype=RayRecord[t.name])})
def frame_kernel(
    fp: Any,
    state: wp.array(dtype=wp.int32),
    level_offset: wp.array(dtype=wp.int32),
    points: wp.array(dtype=Any),
    sky: SkyTextures,
    ds: DiskShading,
    rgba: wp.array(dtype=wp.vec4f),
    aov: wp.array2d(dtype=wp.float32),
):
    """One pixel from the grid (module docstring). ``aov`` rows follow ``GRID_AOV_NAMES``.
    ``fp.through`` ≠ 0: a see-through disk, blended over the points' behind values."""
    t = wp.tid() + fp.first
    zero = type(fp.offset)(0.0)
    level, cell, w, r0, r1, r2, r3 = pixel_block(fp, state, level_offset, points, t)
    half = type(fp.offset)(0.5)
    doppler = float(pixel_doppler(fp.proj, type(fp.offset)(float(t % fp.width)) + half, type(fp.offset)(float(t // fp.width)) + half))
    f = wp.vec4i(r0.fate, r1.fate, r2.fate, r3.fate)
    w_esc, w_disk, coverage = fate_coverage(w, f)
    c_esc = coverage[0]
    c_disk = coverage[2]
    dominant = argmax4(coverage)  # fates are 0..3, the coverage index is the fate
    color = wp.vec3f(0.0, 0.0, 0.0)
    th = zero
    ph = zero
    mag = float(0.0)
    if c_esc > zero:
        th, ph, c_sky, mag = sky_color_at(ds, sky, fp, cell, w_esc, f, r0.sky, r1.sky, r2.sky, r3.sky, doppler)
        color = color + float(c_esc) * c_sky
    dr = zero
    dphi = zero
    g_disk = float(0.0)
    T_disk = float(0.0)
    if c_disk > zero:
        hc = interp_hit(w_disk, r0.hit, r1.hit, r2.hit, r3.hit)
        dr = hc[0]
        dphi = hc[1]
        b_c = weighted_mean4(w_disk, r0.consts[0], r1.consts[0], r2.consts[0], r3.consts[0])
        l_c = weighted_mean4(w_disk, r0.length, r1.length, r2.length, r3.length)
        c_d, g_disk, T_disk, mu = disk_color_at(
            ds, fp, cell, hc, f, r0.hit, r1.hit, r2.hit, r3.hit, wp.float64(b_c), wp.float64(l_c), wp.float64(doppler)
        )  # fmt: skip
        if fp.through != 0:
            c_b = behind_color_at(ds, sky, fp, cell, w, r0, r1, r2, r3, mu, doppler)
            c_d = disk_over(ds, c_d, c_b)  # [Z23] §4.2.5, the per-pixel renderer's blend
        color = color + float(c_disk) * c_d
    rgba[t] = wp.vec4f(color[0], color[1], color[2], 1.0)
    steps = float(w[0]) * float(r0.steps) + float(w[1]) * float(r1.steps) + float(w[2]) * float(r2.steps) + float(w[3]) * float(r3.steps)
    ham = float(w[0] * r0.ham + w[1] * r1.ham + w[2] * r2.ham + w[3] * r3.ham)
    write_aovs(aov, t, dominant, wp.vec2f(float(th), float(ph)), wp.vec4f(float(dr), float(dphi), g_disk, T_disk), steps, ham, level, mag)


def frame_params(grid: AdaptiveGrid, background: str = "footprint", magnify_sky: bool = False, phi_offset: float = 0.0):
    """The :data:`FrameParams` of a frame of ``grid`` (module docstring), turned by ``phi_offset``."""
    g = grid
    T = g.variant.scalar
    fp = g.variant.struct(FrameParams)()
    fp.proj = g.projection.params(g.variant.precision)
    fp.width, fp.height = g.width, g.height
    fp.nx, fp.ny, fp.gw, fp.wrap = g.nx, g.ny, g.gw, int(g.wrap)
    fp.min_level, fp.max_level = g.min_level, g.max_level
    fp.finest_px, fp.offset = T(g.finest_px), T(g.sample_offset)
    fp.background, fp.magnify_sky, fp.through = BACKGROUND_MODES[background], int(magnify_sky), int(g.through)
    fp.first = 0
    fp.phi_offset = T(phi_offset)
    return fp


@precision_struct
def GridView(t: ScalarTypes):
    class GridView:
        """One grid as frame generation reads it."""

        fp: FrameParams[t.name]
        state: wp.array(dtype=wp.int32)
        level_offset: wp.array(dtype=wp.int32)
        points: wp.array(dtype=RayRecord[t.name])

    return GridView


def grid_view(grid: AdaptiveGrid, phi_offset: float = 0.0, first: int = 0):
    """The :data:`GridView` of ``grid`` turned by ``phi_offset``, its pixels counted from ``first``."""
    v = grid.variant.struct(GridView)()
    v.fp = frame_params(grid, phi_offset=phi_offset)
    v.fp.first = first
    v.state, v.level_offset, v.points = grid.block_state, grid.level_offset, grid.points
    return v


def launch_pixels(kernel, variant, n: int, inputs: Callable[[int], list], outputs: list,
                  progress: Callable[[float], bool] | None = None) -> None:  # fmt: skip
    """``kernel`` over ``n`` pixels: one launch on CUDA; on the CPU chunks of ``CPU_CHUNK`` pixels
    over the cores (``inputs(first)`` gives a chunk's inputs, which carry its first pixel), with
    ``progress`` told the fraction done after each chunk (False: RenderCancelled)."""
    def launch(first: int) -> None:
        dim = n if variant.is_cuda else min(CPU_CHUNK, n - first)
        wp.launch(kernel[variant.precision], dim=dim, inputs=inputs(first), outputs=outputs, device=variant.device)

    if variant.is_cuda:
        launch(0)
    else:
        run_on_cores(list(range(0, n, CPU_CHUNK)), launch, progress)


class GridFrame:
    """Frame generation from an :class:`AdaptiveGrid` with a scene's :class:`SceneTextures`.

    Output buffers are allocated once; ``generate()`` is one launch.
    """

    def __init__(self, grid: AdaptiveGrid, textures: SceneTextures, background: str = "footprint", magnify_sky: bool = False):
        if background not in BACKGROUND_MODES:
            raise ValidationError(f"background must be one of {', '.join(BACKGROUND_MODES)}, got {background!r}")
        self.grid = grid
        self.textures = textures
        self.background = background
        self.magnify_sky = bool(magnify_sky)
        dev = grid.variant.device
        n = grid.width * grid.height
        self.rgba = wp.zeros(n, dtype=wp.vec4f, device=dev)
        self.aov = wp.zeros((len(GRID_AOV_NAMES), n), dtype=wp.float32, device=dev)
        self.phi_offset = 0.0  # radians: the camera's φ minus the φ of the grid's camera
        self.frame_ms = 0.0

    def params(self):
        """The :data:`FrameParams` of this frame."""
        return frame_params(self.grid, self.background, self.magnify_sky, self.phi_offset)

    def generate(self, progress: Callable[[float], bool] | None = None) -> None:
        """Make the frame: one launch on CUDA; on the CPU chunks of ``CPU_CHUNK`` pixels over the
        cores, ``progress`` asked between chunks (False: RenderCancelled, within a chunk's time)."""
        g = self.grid
        dev = g.variant.device
        sky = self.textures.sky(moving=self.params().proj.boost != 0)  # a moving camera reads the colour temperatures
        n = g.width * g.height
        wp.synchronize_device(dev)
        t0 = time.perf_counter()
        self.aov.zero_()

        def inputs(first: int) -> list:
            fp = self.params()
            fp.first = first
            return [fp, g.block_state, g.level_offset, g.points, sky, self.textures.disk]

        launch_pixels(frame_kernel, g.variant, n, inputs, [self.rgba, self.aov], None if progress is None else lambda _f: progress(1.0))
        wp.synchronize_device(dev)
        self.frame_ms = 1e3 * (time.perf_counter() - t0)

    def beauty(self, pool: HostBuffers | None = None, half: bool = False) -> np.ndarray:
        """The frame's RGBA, (H, W, 4) float32 (``half``: float16): the caller's own copy
        (``pool``: see ``to_host``)."""
        return to_host(self.rgba, pool, half).reshape(self.grid.height, self.grid.width, 4)

    def aovs(self, names: Iterable[str] | None = None, pool: HostBuffers | None = None) -> dict[str, np.ndarray]:
        """AOV images (``names``, default all of ``GRID_AOV_NAMES``), (H, W) float32 copies."""
        shape = (self.grid.height, self.grid.width)
        names = GRID_AOV_NAMES if names is None else names
        return {name: to_host(self.aov[GRID_AOV_NAMES.index(name)], pool).reshape(shape) for name in names}


__all__ = [
    "BACKGROUND_MODES", "GRID_AOV_NAMES", "MAX_MAGNIFICATION", "FrameParams", "GridFrame", "GridView", "frame_kernel",
    "frame_params", "grid_view",
]  # fmt: skip
