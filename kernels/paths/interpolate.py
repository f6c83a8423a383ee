"""Frames between two grids ([Z23] ch. 5): a camera path needs grids at a few positions only.

A frame at fraction α between grid A (traced at one camera position) and grid B (another) is
made per pixel on the device. Each grid is read where the pixel's feature lies in it: the disk
summaries of the two grids (kernels/paths/summary.py: radial walks from the shadow's centre, the
shadow's and the disk segments' edges matched between A and B) give, per pixel, the point of A's
and of B's image at the same fraction between the same edges, so the shadow's edge and the disk's
edges move continuously from their place in A to their place in B ([VE21]'s shadow stretch and
[Z23] §5.2's box interpolation, as one radial warp). At those points each grid's leaf block gives
the coverage of each fate and, for the sky and the disk, the interpolated values at the pixel's
centre and corners (kernels/grid/frame.py's ``sky_samples``/``disk_samples``). Then

- the coverages are blended linearly, (1 − α)·A + α·B;
- where both grids see the sky, the celestial directions at the centre and at each corner are
  blended on the sphere (unit vectors, normalised: no φ-wrap cases), and the sky's footprint is
  filtered once from the blended corners: the sky morphs instead of cross-fading;
- where both see the disk, the hit (r, φ unwrapped, p_r, p_θ), b and the affine length are
  blended and the disk is shaded once, with the frame's own camera for the redshift;
- where only one grid sees a fate, that grid's values stand (its coverage fades with α).

Edge anti-aliasing (``supersample_edges``; kernels/antialias.py): a pixel's class is the union of
the classes of the blocks it read in A and in B, so pixels at an edge in either grid, or where the
two disagree, get sub-pixel rays traced exactly from the frame's own camera.

α = 0 and α = 1 read their grid at the pixel itself and give the grids' own frames exactly. The
camera's φ is free in both grids (kernels/grid/store.py): each grid turns its points by its own
``phi_offset``.

Limits, measured in docs/BENCHMARKS.md: a segment seen in one grid only (a disk image appearing,
the direct image thinning to a line where the camera crosses the disk plane) still cross-fades,
so the spacing of grids is chosen by the error bound (kernels/paths/schedule.py) rather than
assumed.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import warp as wp

from ..antialias import class_edge_pixels, record_class, supersample_frame_edges
from ..geodesic import wrap_2pi, wrap_pi
from ..grid.block import argmax4, fate_coverage, interp_hit, pixel_block_at, pixel_cell, weighted_mean4
from ..grid.frame import (
    GRID_AOV_NAMES,
    GridView,
    behind_color_at,
    disk_color,
    disk_samples,
    grid_view,
    launch_pixels,
    sky_color,
    sky_samples,
    write_aovs,
)
from ..grid.lattice import AdaptiveGrid
from ..results import HostBuffers, to_host
from ..shading import DiskShading, disk_over
from ..textures import SceneTextures, SkyTextures
from ..tracer import Tracer
from ..variant import MODULE_OPTIONS, ScalarTypes, precision_kernel, precision_struct
from .summary import Stretch, stretch, stretched_corner

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)


@precision_struct
def BlendGrids(t: ScalarTypes):
    class BlendGrids:
        """The two grids of a frame between them, and its fraction α."""

        a: GridView[t.name]
        b: GridView[t.name]
        alpha: t.scalar
        slots: int  # 2, read at run time: the kernels' loops over the grids are not unrolled

    return BlendGrids


@wp.func
def blend_direction(th_a: Any, ph_a: Any, th_b: Any, ph_b: Any, alpha: Any):
    """The direction at fraction ``alpha`` between (θ_a, φ_a) and (θ_b, φ_b) on the sphere:
    the normalised mean of the unit vectors (the ends exactly)."""
    if alpha <= type(alpha)(0.0):
        return th_a, ph_a
    if alpha >= type(alpha)(1.0):
        return th_b, ph_b
    one = type(alpha)(1.0)
    sa = wp.sin(th_a)
    sb = wp.sin(th_b)
    x = (one - alpha) * sa * wp.cos(ph_a) + alpha * sb * wp.cos(ph_b)
    y = (one - alpha) * sa * wp.sin(ph_a) + alpha * sb * wp.sin(ph_b)
    z = (one - alpha) * wp.cos(th_a) + alpha * wp.cos(th_b)
    return wp.atan2(wp.sqrt(x * x + y * y), z), wrap_2pi(wp.atan2(y, x))


@wp.func
def blend_angle(a: Any, b: Any, alpha: Any):
    """An angle at fraction ``alpha`` from a to b the short way round, in [0, 2π) (the ends exactly)."""
    if alpha <= type(alpha)(0.0):
        return a
    if alpha >= type(alpha)(1.0):
        return b
    return wrap_2pi(a + alpha * wrap_pi(b - a))


@wp.func
def blend_value(a: Any, b: Any, alpha: Any):
    if alpha <= type(alpha)(0.0):
        return a
    if alpha >= type(alpha)(1.0):
        return b
    return (type(alpha)(1.0) - alpha) * a + alpha * b


@wp.func
def behind_blend(ds: DiskShading, sky: SkyTextures, ga: Any, gb: Any, slots: int, alpha: Any, xa: Any, ya: Any, xb: Any, yb: Any, mu: wp.float64):
    """What lies behind the see-through disk at the pixel, blended (1 − α)·A + α·B between the
    grids, each read at the point (x, y) where ``grid_sample`` read it, with the blended disk's μ.
    A grid of weight 0 (A at α = 1, B at α = 0) is not read."""
    zero = type(alpha)(0.0)
    one = type(alpha)(1.0)
    c_a = wp.vec3f(0.0, 0.0, 0.0)
    c_b = wp.vec3f(0.0, 0.0, 0.0)
    for k in range(slots):  # a run-time bound: one copy of the (large) behind colour
        if (k == 0 and alpha < one) or (k == 1 and alpha > zero):
            g = ga
            x = xa
            y = ya
            if k == 1:
                g = gb
                x = xb
                y = yb
            level, cell, w, r0, r1, r2, r3 = pixel_block_at(g.fp, g.state, g.level_offset, g.points, x, y)
            c_k = behind_color_at(ds, sky, g.fp, cell, w, r0, r1, r2, r3, mu, 1.0)  # cameras at rest (PathRenderer)
            if k == 0:
                c_a = c_k
            else:
                c_b = c_k
    if alpha > zero:
        return (1.0 - float(alpha)) * c_a + float(alpha) * c_b
    return c_a


@wp.func
def grid_sample(g: Any, k: int, st: Stretch, xi: Any, yj: Any, alpha: Any):
    """Grid ``g`` (k 0: A, 1: B) for the pixel whose top-left corner is (xi, yj): where it is read
    (``st`` at α; its own pixel at its own end), the fate coverage there, the sky's (θ∞, φ∞) at the
    centre and corners, the disk hit, the corners' disk (r, φ), b, the affine length, steps, |H| and
    the leaf level."""
    zero = type(alpha)(0.0)
    one = type(alpha)(1.0)
    z4 = wp.vector(zero, zero, zero, zero)
    x = xi
    y = yj
    if (k == 0 and alpha > zero) or (k == 1 and alpha < one):
        x, y = stretched_corner(st, g.fp, xi, yj, float(alpha), k)
    level, cell, w, r0, r1, r2, r3 = pixel_block_at(g.fp, g.state, g.level_offset, g.points, x, y)
    f = wp.vec4i(r0.fate, r1.fate, r2.fate, r3.fate)
    w_esc, w_disk, cov = fate_coverage(w, f)
    th = zero
    ph = zero
    ts = z4
    ps = z4
    if cov[0] > zero:
        th, ph, ts, ps = sky_samples(g.fp, cell, w_esc, f, r0.sky, r1.sky, r2.sky, r3.sky)
    hc = z4
    rq = z4
    pq = z4
    b = zero
    length = zero
    if cov[2] > zero:
        hc = interp_hit(w_disk, r0.hit, r1.hit, r2.hit, r3.hit)
        b = weighted_mean4(w_disk, r0.consts[0], r1.consts[0], r2.consts[0], r3.consts[0])
        length = weighted_mean4(w_disk, r0.length, r1.length, r2.length, r3.length)
        rq, pq = disk_samples(g.fp, cell, hc, f, r0.hit, r1.hit, r2.hit, r3.hit)
    steps = float(w[0]) * float(r0.steps) + float(w[1]) * float(r1.steps) + float(w[2]) * float(r2.steps) + float(w[3]) * float(r3.steps)
    ham = float(w[0] * r0.ham + w[1] * r1.ham + w[2] * r2.ham + w[3] * r3.ham)
    return x, y, cov, th, ph, ts, ps, hc, rq, pq, b, length, steps, ham, level


@precision_kernel(lambda t: {"grids": BlendGrids[t.name]})
def blend_kernel(
    grids: Any, st: Stretch, sky: SkyTextures, ds: DiskShading, rgba: wp.array(dtype=wp.vec4f), aov: wp.array2d(dtype=wp.float32)
):  # fmt: skip
    """Pixel t of the frame at ``grids.alpha`` between grids ``grids.a`` and ``grids.b`` (module
    docstring), each grid read where ``st`` puts the pixel's feature in it (kernels/paths/summary.py).

    Each grid is sampled (``grid_sample``) and, behind a see-through disk, coloured
    (``behind_blend``) by one copy of the code in a loop with a run-time bound (``grids.slots``:
    2), the grid picked first: a call per grid had the compiler inline each two or three times
    (NVRTC sm_90, both precisions in one module, compiled alone: 51.7 s, 33.9 s so; docs/BENCHMARKS.md). A grid
    of weight 0 is not read."""
    ga = grids.a
    gb = grids.b
    alpha = grids.alpha
    slots = grids.slots
    t = wp.tid() + ga.fp.first
    zero = type(alpha)(0.0)
    one = type(alpha)(1.0)
    xi = type(ga.fp.offset)(float(t % ga.fp.width))
    yj = type(ga.fp.offset)(float(t // ga.fp.width))
    z4 = wp.vector(zero, zero, zero, zero)
    xa = xi
    ya = yj
    cov_a = z4
    th_a = zero
    ph_a = zero
    ts_a = z4
    ps_a = z4
    hc_a = z4
    rq_a = z4
    pq_a = z4
    b_a = zero
    l_a = zero
    steps_a = float(0.0)
    ham_a = float(0.0)
    level_a = int(0)
    xb = xi
    yb = yj
    cov_b = z4
    th_b = zero
    ph_b = zero
    ts_b = z4
    ps_b = z4
    hc_b = z4
    rq_b = z4
    pq_b = z4
    b_b = zero
    l_b = zero
    steps_b = float(0.0)
    ham_b = float(0.0)
    level_b = int(0)
    for k in range(slots):  # a run-time bound: one copy of the sampling, not one per grid
        if (k == 0 and alpha < one) or (k == 1 and alpha > zero):
            g = ga
            if k == 1:
                g = gb
            x, y, cov, th, ph, ts, ps, hc, rq, pq, b, length, steps, ham, level = grid_sample(g, k, st, xi, yj, alpha)
            if k == 0:
                xa = x
                ya = y
                cov_a = cov
                th_a = th
                ph_a = ph
                ts_a = ts
                ps_a = ps
                hc_a = hc
                rq_a = rq
                pq_a = pq
                b_a = b
                l_a = length
                steps_a = steps
                ham_a = ham
                level_a = level
            else:
                xb = x
                yb = y
                cov_b = cov
                th_b = th
                ph_b = ph
                ts_b = ts
                ps_b = ps
                hc_b = hc
                rq_b = rq
                pq_b = pq
                b_b = b
                l_b = length
                steps_b = steps
                ham_b = ham
                level_b = level
    own = pixel_cell(xi, yj, zero, zero, one)  # the frame's pixel: its solid angle (no block needed)
    cov = blend_value(cov_a, cov_b, alpha)
    dominant = argmax4(cov)
    color = wp.vec3f(0.0, 0.0, 0.0)
    th = zero
    ph = zero
    mag = float(0.0)
    if cov[0] > zero:
        ts = ts_b
        ps = ps_b
        th = th_b
        ph = ph_b
        if cov_a[0] > zero:
            ts = ts_a
            ps = ps_a
            th = th_a
            ph = ph_a
            if cov_b[0] > zero:
                th, ph = blend_direction(th_a, ph_a, th_b, ph_b, alpha)
                for q in range(4):
                    t_q, p_q = blend_direction(ts_a[q], ps_a[q], ts_b[q], ps_b[q], alpha)
                    ts[q] = t_q
                    ps[q] = p_q
        c_sky, mag = sky_color(sky, ga.fp, own, th, ph, ts, ps)
        color = color + float(cov[0]) * c_sky
    hc = z4
    g_disk = float(0.0)
    T_disk = float(0.0)
    if cov[2] > zero:
        hc = hc_a
        b_c = b_a
        l_c = l_a
        rq = rq_a
        pq = pq_a
        if cov_a[2] > zero and cov_b[2] > zero:
            b_c = blend_value(b_a, b_b, alpha)
            l_c = blend_value(l_a, l_b, alpha)
            hc = wp.vector(
                blend_value(hc_a[0], hc_b[0], alpha), blend_angle(hc_a[1], hc_b[1], alpha),
                blend_value(hc_a[2], hc_b[2], alpha), blend_value(hc_a[3], hc_b[3], alpha),
            )  # fmt: skip
            rq = blend_value(rq_a, rq_b, alpha)
            for q in range(4):
                pq[q] = blend_angle(pq_a[q], pq_b[q], alpha)
        elif cov_b[2] > zero:
            hc = hc_b
            b_c = b_b
            l_c = l_b
            rq = rq_b
            pq = pq_b
        c_d, g_disk, T_disk, mu = disk_color(ds, ga.fp, own, hc, rq, pq, wp.float64(b_c), wp.float64(l_c), wp.float64(1.0))
        if ga.fp.through != 0:
            # What lies behind needs the blended disk's μ: a second pass over the grids, each
            # read again where the first pass read it.
            c_back = behind_blend(ds, sky, ga, gb, slots, alpha, xa, ya, xb, yb, mu)
            c_d = disk_over(ds, c_d, c_back)  # [Z23] §4.2.5
        color = color + float(cov[2]) * c_d
    rgba[t] = wp.vec4f(color[0], color[1], color[2], 1.0)
    level = level_a
    if alpha >= type(alpha)(0.5):
        level = level_b
    write_aovs(
        aov, t, dominant, wp.vec2f(float(th), float(ph)), wp.vec4f(float(hc[0]), float(hc[1]), g_disk, T_disk),
        blend_value(steps_a, steps_b, float(alpha)), blend_value(ham_a, ham_b, float(alpha)), level, mag,
    )  # fmt: skip


@precision_kernel(lambda t: {"grids": BlendGrids[t.name]})
def blend_class_kernel(grids: Any, st: Stretch, classes: wp.array(dtype=wp.int32)):
    """classes[t] = the class bits (kernels/antialias.py) of the leaf blocks that ``blend_kernel``
    reads for pixel t: grid A's where α < 1, grid B's where α > 0, each where ``st`` puts it."""
    ga = grids.a
    gb = grids.b
    alpha = grids.alpha
    t = wp.tid() + ga.fp.first
    zero = type(alpha)(0.0)
    one = type(alpha)(1.0)
    xi = type(ga.fp.offset)(float(t % ga.fp.width))
    yj = type(ga.fp.offset)(float(t // ga.fp.width))
    c = int(0)
    if alpha < one:
        xa = xi
        ya = yj
        if alpha > zero:
            xa, ya = stretched_corner(st, ga.fp, xi, yj, float(alpha), 0)
        level_a, cell_a, wa, a0, a1, a2, a3 = pixel_block_at(ga.fp, ga.state, ga.level_offset, ga.points, xa, ya)
        c = c | record_class(a0) | record_class(a1) | record_class(a2) | record_class(a3)
    if alpha > zero:
        xb = xi
        yb = yj
        if alpha < one:
            xb, yb = stretched_corner(st, gb.fp, xi, yj, float(alpha), 1)
        level_b, cell_b, wb, b0, b1, b2, b3 = pixel_block_at(gb.fp, gb.state, gb.level_offset, gb.points, xb, yb)
        c = c | record_class(b0) | record_class(b1) | record_class(b2) | record_class(b3)
    classes[t] = c


def blend_grids(a: AdaptiveGrid, b: AdaptiveGrid, alpha: float, phi_offset_a: float, phi_offset_b: float, first: int):
    """The :data:`BlendGrids` of a frame at ``alpha`` between ``a`` and ``b``, each turned by its own
    φ offset, from pixel ``first``."""
    g = BlendGrids[a.variant.precision]()
    g.a = grid_view(a, phi_offset_a, first)
    g.b = grid_view(b, phi_offset_b, first)
    g.alpha = a.variant.scalar(alpha)
    g.slots = 2
    return g


class BlendFrame:
    """Frames between two built grids of the same image, levels and variant (module docstring),
    shaded with ``textures`` (the frame's own scene: its camera sets the disk's redshift)."""

    def __init__(self, a: AdaptiveGrid, b: AdaptiveGrid, textures: SceneTextures, out: tuple | None = None, warp: Stretch | None = None):
        """``out``: (rgba, aov) buffers of a previous BlendFrame of the same image, to reuse;
        ``warp``: the two grids' matched summaries (kernels/paths/summary.stretch), None: each
        grid read at the pixel itself (edges cross-fade)."""
        if (a.variant, a.projection, a.levels, a.through, a.sample_offset) != (b.variant, b.projection, b.levels, b.through, b.sample_offset):
            raise ValueError("frames blend two grids of the same variant, image, levels and transparency")
        self.a, self.b, self.textures = a, b, textures
        self.warp = stretch(None, None, a.variant.device) if warp is None else warp
        n = a.width * a.height
        dev = a.variant.device
        if out is None:
            out = (wp.zeros(n, dtype=wp.vec4f, device=dev), wp.zeros((len(GRID_AOV_NAMES), n), dtype=wp.float32, device=dev))
        self.rgba, self.aov = out
        self.frame_ms = 0.0
        self._made = None  # (alpha, φ offset of A, of B) of the last generate()

    def generate(self, alpha: float, phi_offset_a: float = 0.0, phi_offset_b: float = 0.0) -> None:
        """The frame at ``alpha`` ∈ [0, 1]; each grid turned by its own φ offset."""
        if not 0.0 <= alpha <= 1.0:
            raise ValueError(f"alpha must lie in [0, 1], got {alpha}")
        g = self.a
        dev = g.variant.device
        sky = self.textures.sky()
        n = g.width * g.height
        wp.synchronize_device(dev)
        t0 = time.perf_counter()
        self.aov.zero_()

        def inputs(first: int) -> list:
            return [blend_grids(self.a, self.b, alpha, phi_offset_a, phi_offset_b, first), self.warp, sky, self.textures.disk]

        launch_pixels(blend_kernel, g.variant, n, inputs, [self.rgba, self.aov])
        wp.synchronize_device(dev)
        self.frame_ms = 1e3 * (time.perf_counter() - t0)
        self._made = (float(alpha), float(phi_offset_a), float(phi_offset_b))

    def classes(self) -> wp.array:
        """Per pixel (int32, on the device) the class bits of the blocks the last frame read
        (``blend_class_kernel``), launched as ``generate`` launches."""
        if self._made is None:
            raise ValueError("generate() a frame before classifying its pixels")
        alpha, phi_a, phi_b = self._made
        g = self.a
        dev = g.variant.device
        n = g.width * g.height
        out = wp.empty(n, dtype=wp.int32, device=dev)

        def inputs(first: int) -> list:
            return [blend_grids(self.a, self.b, alpha, phi_a, phi_b, first), self.warp]

        launch_pixels(blend_class_kernel, g.variant, n, inputs, [out])
        return out

    def supersample_edges(self, tracer: Tracer, samples: int, progress=None) -> dict:
        """Replace the last frame's edge pixels (kernels/antialias.py: classes differing within a
        pixel, between its two grids or from a 4-neighbour) with the box filter of up to
        ``samples`` rays traced exactly by ``tracer`` (the frame's own camera). Stats as
        ``antialias.supersample_frame_edges``; ``samples`` 1: nothing changes."""
        find = lambda: class_edge_pixels(self.classes(), self.a.projection)  # noqa: E731
        return supersample_frame_edges(tracer, self.textures, self.a.projection, find, self.rgba, samples, progress)

    def beauty(self, pool: HostBuffers | None = None, half: bool = False) -> np.ndarray:
        return to_host(self.rgba, pool, half).reshape(self.a.height, self.a.width, 4)

    def aovs(self, names=None, pool: HostBuffers | None = None) -> dict[str, np.ndarray]:
        shape = (self.a.height, self.a.width)
        names = GRID_AOV_NAMES if names is None else names
        return {name: to_host(self.aov[GRID_AOV_NAMES.index(name)], pool).reshape(shape) for name in names}


__all__ = ["BlendFrame", "BlendGrids", "GridView", "blend_class_kernel", "blend_grids", "blend_kernel"]
