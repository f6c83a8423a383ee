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
from ..grid.frame import (
    CPU_CHUNK,
    GRID_AOV_NAMES,
    GridView,
    argmax4,
    behind_color_at,
    disk_color,
    disk_samples,
    fate_coverage,
    grid_view,
    interp_hit,
    pixel_block_at,
    pixel_cell,
    sky_color,
    sky_samples,
    weighted_mean4,
    write_aovs,
)
from ..grid.lattice import AdaptiveGrid
from ..results import HostBuffers, to_host
from ..shading import DiskShading, disk_over
from ..textures import SceneTextures, SkyTextures
from ..tracer import Tracer, run_on_cores
from ..variant import MODULE_OPTIONS, TYPES
from .summary import Stretch, stretch, stretched_corner

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)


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


@wp.kernel
def blend_kernel(
    ga: Any, gb: Any, alpha: Any, st: Stretch, sky: SkyTextures, ds: DiskShading,
    rgba: wp.array(dtype=wp.vec4f), aov: wp.array2d(dtype=wp.float32),
):  # fmt: skip
    """Pixel t of the frame at ``alpha`` between grids ``ga`` and ``gb`` (module docstring), each
    grid read where ``st`` puts the pixel's feature in it (kernels/paths/summary.py)."""
    t = wp.tid() + ga.fp.first
    zero = type(alpha)(0.0)
    one = type(alpha)(1.0)
    xi = type(ga.fp.offset)(float(t % ga.fp.width))
    yj = type(ga.fp.offset)(float(t // ga.fp.width))
    xa = xi
    ya = yj
    xb = xi
    yb = yj
    if alpha > zero:  # the ends read their own grid at the pixel itself: α = 0, 1 are its frames
        xa, ya = stretched_corner(st, ga.fp, xi, yj, float(alpha), 0)
    if alpha < one:
        xb, yb = stretched_corner(st, gb.fp, xi, yj, float(alpha), 1)
    level_a, cell, wa, a0, a1, a2, a3 = pixel_block_at(ga.fp, ga.state, ga.level_offset, ga.points, xa, ya)
    level_b, cell_b, wb, b0, b1, b2, b3 = pixel_block_at(gb.fp, gb.state, gb.level_offset, gb.points, xb, yb)
    own = pixel_cell(xi, yj, cell[2], cell[3], cell[4])  # the frame's pixel: its solid angle
    fa = wp.vec4i(a0.fate, a1.fate, a2.fate, a3.fate)
    fb = wp.vec4i(b0.fate, b1.fate, b2.fate, b3.fate)
    wa_esc, wa_disk, cov_a = fate_coverage(wa, fa)
    wb_esc, wb_disk, cov_b = fate_coverage(wb, fb)
    cov = blend_value(cov_a, cov_b, alpha)
    dominant = argmax4(cov)
    color = wp.vec3f(0.0, 0.0, 0.0)
    th = zero
    ph = zero
    mag = float(0.0)
    if cov[0] > zero:
        if cov_a[0] > zero:
            th, ph, ts, ps = sky_samples(ga.fp, cell, wa_esc, fa, a0.sky, a1.sky, a2.sky, a3.sky)
            if cov_b[0] > zero:
                th_b, ph_b, ts_b, ps_b = sky_samples(gb.fp, cell_b, wb_esc, fb, b0.sky, b1.sky, b2.sky, b3.sky)
                th, ph = blend_direction(th, ph, th_b, ph_b, alpha)
                for q in range(4):
                    t_q, p_q = blend_direction(ts[q], ps[q], ts_b[q], ps_b[q], alpha)
                    ts[q] = t_q
                    ps[q] = p_q
        else:
            th, ph, ts, ps = sky_samples(gb.fp, cell_b, wb_esc, fb, b0.sky, b1.sky, b2.sky, b3.sky)
        c_sky, mag = sky_color(sky, ga.fp, own, th, ph, ts, ps)
        color = color + float(cov[0]) * c_sky
    hc = wp.vector(zero, zero, zero, zero)
    g_disk = float(0.0)
    T_disk = float(0.0)
    if cov[2] > zero:
        hc = interp_hit(wa_disk, a0.hit, a1.hit, a2.hit, a3.hit)
        b_c = weighted_mean4(wa_disk, a0.consts[0], a1.consts[0], a2.consts[0], a3.consts[0])
        l_c = weighted_mean4(wa_disk, a0.length, a1.length, a2.length, a3.length)
        rq, pq = disk_samples(ga.fp, cell, hc, fa, a0.hit, a1.hit, a2.hit, a3.hit)
        if cov_a[2] > zero and cov_b[2] > zero:
            hb = interp_hit(wb_disk, b0.hit, b1.hit, b2.hit, b3.hit)
            rq_b, pq_b = disk_samples(gb.fp, cell_b, hb, fb, b0.hit, b1.hit, b2.hit, b3.hit)
            b_c = blend_value(b_c, weighted_mean4(wb_disk, b0.consts[0], b1.consts[0], b2.consts[0], b3.consts[0]), alpha)
            l_c = blend_value(l_c, weighted_mean4(wb_disk, b0.length, b1.length, b2.length, b3.length), alpha)
            hc = wp.vector(
                blend_value(hc[0], hb[0], alpha), blend_angle(hc[1], hb[1], alpha),
                blend_value(hc[2], hb[2], alpha), blend_value(hc[3], hb[3], alpha),
            )  # fmt: skip
            rq = blend_value(rq, rq_b, alpha)
            for q in range(4):
                pq[q] = blend_angle(pq[q], pq_b[q], alpha)
        elif cov_b[2] > zero:
            hc = interp_hit(wb_disk, b0.hit, b1.hit, b2.hit, b3.hit)
            b_c = weighted_mean4(wb_disk, b0.consts[0], b1.consts[0], b2.consts[0], b3.consts[0])
            l_c = weighted_mean4(wb_disk, b0.length, b1.length, b2.length, b3.length)
            rq, pq = disk_samples(gb.fp, cell_b, hc, fb, b0.hit, b1.hit, b2.hit, b3.hit)
        c_d, g_disk, T_disk, mu = disk_color(ds, ga.fp, own, hc, rq, pq, wp.float64(b_c), wp.float64(l_c))
        if ga.fp.through != 0:
            c_back = behind_color_at(ds, sky, ga.fp, cell, wa, a0, a1, a2, a3, mu)
            if alpha > zero:
                c_back = (1.0 - float(alpha)) * c_back + float(alpha) * behind_color_at(ds, sky, gb.fp, cell_b, wb, b0, b1, b2, b3, mu)
            c_d = disk_over(ds, c_d, c_back)  # [Z23] §4.2.5
        color = color + float(cov[2]) * c_d
    rgba[t] = wp.vec4f(color[0], color[1], color[2], 1.0)
    steps_a = float(wa[0]) * float(a0.steps) + float(wa[1]) * float(a1.steps) + float(wa[2]) * float(a2.steps) + float(wa[3]) * float(a3.steps)
    steps_b = float(wb[0]) * float(b0.steps) + float(wb[1]) * float(b1.steps) + float(wb[2]) * float(b2.steps) + float(wb[3]) * float(b3.steps)
    ham_a = float(wa[0] * a0.ham + wa[1] * a1.ham + wa[2] * a2.ham + wa[3] * a3.ham)
    ham_b = float(wb[0] * b0.ham + wb[1] * b1.ham + wb[2] * b2.ham + wb[3] * b3.ham)
    level = level_a
    if alpha >= type(alpha)(0.5):
        level = level_b
    write_aovs(
        aov, t, dominant, wp.vec2f(float(th), float(ph)), wp.vec4f(float(hc[0]), float(hc[1]), g_disk, T_disk),
        blend_value(steps_a, steps_b, float(alpha)), blend_value(ham_a, ham_b, float(alpha)), level, mag,
    )  # fmt: skip


@wp.kernel
def blend_class_kernel(ga: Any, gb: Any, alpha: Any, st: Stretch, classes: wp.array(dtype=wp.int32)):
    """classes[t] = the class bits (kernels/antialias.py) of the leaf blocks that ``blend_kernel``
    reads for pixel t: grid A's where α < 1, grid B's where α > 0, each where ``st`` puts it."""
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


for _p in TYPES:
    wp.overload(blend_kernel, {"ga": GridView[_p], "gb": GridView[_p], "alpha": TYPES[_p].scalar})
    wp.overload(blend_class_kernel, {"ga": GridView[_p], "gb": GridView[_p], "alpha": TYPES[_p].scalar})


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
        T = g.variant.scalar
        sky = self.textures.sky()
        n = g.width * g.height
        wp.synchronize_device(dev)
        t0 = time.perf_counter()
        self.aov.zero_()

        def launch(first: int) -> None:
            wp.launch(
                blend_kernel, dim=n if g.variant.is_cuda else min(CPU_CHUNK, n - first),
                inputs=[grid_view(self.a, phi_offset_a, first), grid_view(self.b, phi_offset_b, first), T(alpha), self.warp, sky, self.textures.disk],
                outputs=[self.rgba, self.aov], device=dev,
            )  # fmt: skip

        if g.variant.is_cuda:
            launch(0)
        else:
            run_on_cores(list(range(0, n, CPU_CHUNK)), launch)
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

        def launch(first: int) -> None:
            wp.launch(
                blend_class_kernel, dim=n if g.variant.is_cuda else min(CPU_CHUNK, n - first),
                inputs=[grid_view(self.a, phi_a, first), grid_view(self.b, phi_b, first), g.variant.scalar(alpha), self.warp],
                outputs=[out], device=dev,
            )  # fmt: skip

        if g.variant.is_cuda:
            launch(0)
        else:
            run_on_cores(list(range(0, n, CPU_CHUNK)), launch)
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


__all__ = ["BlendFrame", "GridView", "blend_class_kernel", "blend_kernel"]
