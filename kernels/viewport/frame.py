"""A camera frame of a free view from up to four 360° grids ([Z23] §9.2.2's bilinear blend).

One thread per pixel of the view's pinhole frame:

1. the pixel's centre and four corners get their look directions in the view's ZAMO frame
   (kernels/projection.py: the pinhole and the view's rotation) and, through the inverse of the
   equirectangular projection, their positions in the grids' own images (every corner grid is a
   360° grid of the same size, traced at φ = 0 and turned by the view's φ);
2. in each grid of weight wₖ > 0, the leaf block containing the centre gives the coverage of each
   fate and the interpolated values (kernels/grid/frame.py's helpers: fate groups, never across
   fates) at the centre and at the corners (weights clamped to that block);
3. the grids are blended: coverages linearly; sky directions as the normalised weighted sum of
   unit vectors (no φ-wrap cases), at the centre and at each corner, over the grids that see the
   sky there; the disk's hit (r, φ unwrapped, p_r, p_θ), b and the corners' (r, φ) as weighted
   means over the grids that see the disk (weights renormalised to the grids that see the fate:
   where one grid alone sees it, its values stand). Where a single grid contributes, its own
   values are used unchanged, so a view on a lattice node is that node's grid's frame bitwise;
4. the sky is filtered over the box of the blended corners (summed-area table, kernels/
   footprint.py) and the disk is shaded once with the view's own camera for the redshift
   (kernels/shading.disk_shade; footprint half-widths from the corners' (r, φ)); a see-through
   disk is blended over what lies behind it, point-sampled per grid (as the per-pixel renderer).

A moving eye (``View.velocity``, docs/MOTION.md): its looks are boosted into the ZAMO frame
(kernels/projection.look_direction), so the 360° grids traced at rest are resampled through the
boost, exact up to the grids' own interpolation (a direction's geodesic does not depend on the
eye's velocity; the boost magnifies the ZAMO frame's directions towards the motion by up to
γ(1 + β), and the grids' error with them); each pixel's colours get its E_c/E_F.

The frame is written linear (``rgba``) and sRGB-encoded for display (``display``, [sRGB]).
Not done here: the thesis' lensing factor (``lensing="thesis-area"``, a comparison option) is 1.
"""

from __future__ import annotations

from typing import Any

import warp as wp

from ..footprint import sample_bilinear_wrap_u, sky_footprint_color
from ..geodesic import DISK, ESCAPED, wrap_2pi, wrap_pi
from ..grid.block import (
    bilinear_weights,
    fate_coverage,
    group_weights,
    interp_hit,
    interp_sky,
    leaf_block,
    weighted_mean4,
)
from ..grid.frame import GridView, disk_footprint
from ..projection import ProjectionParams, look_direction, pixel_doppler
from ..shading import DiskShading, disk_over, disk_shade_seen, sky_seen, sky_temperature_at
from ..textures import SkyTextures
from ..variant import MODULE_OPTIONS, ScalarTypes, precision_kernel, precision_struct

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)


@precision_struct
def ViewGrids(t: ScalarTypes):
    class ViewGrids:
        """The (up to) four grids of a view and their bilinear weights (0: unused slot)."""

        g0: GridView[t.name]
        g1: GridView[t.name]
        g2: GridView[t.name]
        g3: GridView[t.name]
        weights: t.vec4
        slots: int  # 4, read at run time: the kernel's loop over the slots is not unrolled

    return ViewGrids


@wp.func
def point_block(fp: Any, state: wp.array(dtype=wp.int32), level_offset: wp.array(dtype=wp.int32), points: wp.array(dtype=Any), x: Any, y: Any):
    """kernels/grid/frame.py's ``pixel_block`` at a continuous point (x, y) of the grid's image
    (pixels; x wraps on a 360° grid) instead of a pixel centre: the block (x, y, size) in finest
    lattice cells, the point's (u, v) in finest cells (u ∈ [0, nx) on a 360° grid), its bilinear
    weights in the block and the block's corner records turned by ``fp.phi_offset``."""
    nxf = type(x)(float(fp.nx))
    u = (x - fp.offset) / fp.finest_px
    v = (y - fp.offset) / fp.finest_px
    if fp.wrap != 0:
        u = u - nxf * wp.floor(u / nxf)
    level, blk, w, r0, r1, r2, r3 = leaf_block(fp, state, level_offset, points, u, v)
    return blk, wp.vector(u, v), w, r0, r1, r2, r3


@wp.func
def equirect_point(fp: Any, n: Any):
    """Position (x, y) in a 360° grid's image (pixels) of the look direction n = (forward, right,
    up): the inverse of kernels/projection.py's equirectangular map (ψ = atan2(right, forward),
    ϑ = arccos(up))."""
    two_pi = type(fp.offset)(2.0) * type(fp.offset)(wp.pi)
    psi = wp.atan2(n[1], n[0])
    vartheta = wp.acos(wp.clamp(n[2], type(fp.offset)(-1.0), type(fp.offset)(1.0)))
    return fp.proj.width * (psi / two_pi + type(fp.offset)(0.5)), fp.proj.height * vartheta / type(fp.offset)(wp.pi)


@wp.func
def corner_weights(fp: Any, blk: Any, uv: Any, x: Any, y: Any):
    """Bilinear weights in block ``blk`` of the image point (x, y) (a footprint corner), its u
    unwrapped next to the centre's ``uv`` (the corner may lie across the 360° seam)."""
    zero = type(fp.offset)(0.0)
    one = type(fp.offset)(1.0)
    nxf = type(fp.offset)(float(fp.nx))
    u = (x - fp.offset) / fp.finest_px
    v = (y - fp.offset) / fp.finest_px
    if fp.wrap != 0:
        du = u - uv[0]
        u = uv[0] + du - nxf * wp.floor(du / nxf + type(fp.offset)(0.5))
    return bilinear_weights(wp.clamp((u - blk[0]) / blk[2], zero, one), wp.clamp((v - blk[1]) / blk[2], zero, one))


@wp.func
def sky_vec(th: Any, ph: Any):
    st = wp.sin(th)
    return wp.vector(st * wp.cos(ph), st * wp.sin(ph), wp.cos(th))


@wp.func
def vec_sky(v: Any):
    """(θ, φ ∈ [0, 2π)) of a (not necessarily unit) vector."""
    return wp.atan2(wp.sqrt(v[0] * v[0] + v[1] * v[1]), v[2]), wrap_2pi(wp.atan2(v[1], v[0]))


@wp.func
def behind_point_color(ds: DiskShading, sky: SkyTextures, w: Any, r0: Any, r1: Any, r2: Any, r3: Any, doppler: float, moving: int):
    """What lies behind a see-through disk at a point, point-sampled (sky bilinear, a second disk
    image unfiltered; black shadow) from the block corners' behind values grouped by fate; seen by
    a moving eye (``moving``) with E_c/E_F = ``doppler`` (docs/MOTION.md)."""
    zero = type(w[0])(0.0)
    f = wp.vec4i(r0.behind_fate, r1.behind_fate, r2.behind_fate, r3.behind_fate)
    w_esc = group_weights(w, f, ESCAPED)
    w_disk = group_weights(w, f, DISK)
    c_esc = w_esc[0] + w_esc[1] + w_esc[2] + w_esc[3]
    c_disk = w_disk[0] + w_disk[1] + w_disk[2] + w_disk[3]
    color = wp.vec3f(0.0, 0.0, 0.0)
    if c_esc > zero:
        s = interp_sky(w_esc, r0.behind_sky, r1.behind_sky, r2.behind_sky, r3.behind_sky)
        c_s = sample_bilinear_wrap_u(sky.tex, float(s[1]) / (2.0 * wp.pi), float(s[0]) / wp.pi)
        if moving != 0:
            c_s = sky_seen(ds, c_s, sky_temperature_at(sky.temp, float(s[0]), float(s[1])), doppler)
        color = color + float(c_esc) * c_s
    if c_disk > zero:
        hb = interp_hit(w_disk, r0.behind_hit, r1.behind_hit, r2.behind_hit, r3.behind_hit)
        bb = weighted_mean4(w_disk, r0.consts[0], r1.consts[0], r2.consts[0], r3.consts[0])
        d0 = wp.float64(0.0)
        c_d, g_b, T_b = disk_shade_seen(ds, wp.float64(hb[0]), wp.float64(hb[1]), wp.float64(hb[2]), wp.float64(bb), d0, d0, wp.float64(1.0), wp.float64(doppler))
        color = color + float(c_disk) * c_d
    return color


@wp.func
def srgb_encode_channel(c: float):
    """sRGB transfer function [sRGB] of a linear value clipped to [0, 1] (the device twin of
    kernels/color.srgb_encode, checked against it in tests/kernels/test_viewport.py)."""
    x = wp.clamp(c, 0.0, 1.0)
    if x <= 0.0031308:
        return 12.92 * x
    return 1.055 * wp.pow(x, 1.0 / 2.4) - 0.055


@wp.func
def grid_sample(g: Any, sky: SkyTextures, ds: DiskShading, xc: Any, yc: Any, xs: Any, ys: Any, doppler: float, moving: int):
    """One grid at a view pixel: centre (xc, yc) and corners (xs, ys) in its image. Returns the
    fate coverage, the sky (θ∞, φ∞) at the centre and corners, the disk hit at the centre, the
    corners' disk (r, φ), the photon's b, and what lies behind the disk."""
    fp = g.fp
    zero = type(fp.offset)(0.0)
    blk, uv, w, r0, r1, r2, r3 = point_block(fp, g.state, g.level_offset, g.points, xc, yc)
    f = wp.vec4i(r0.fate, r1.fate, r2.fate, r3.fate)
    w_esc, w_disk, cov = fate_coverage(w, f)
    th = zero
    ph = zero
    ts = wp.vector(zero, zero, zero, zero)
    ps = wp.vector(zero, zero, zero, zero)
    if cov[0] > zero:
        s_c = interp_sky(w_esc, r0.sky, r1.sky, r2.sky, r3.sky)
        th = s_c[0]
        ph = s_c[1]
        for q in range(4):
            wq = group_weights(corner_weights(fp, blk, uv, xs[q], ys[q]), f, ESCAPED)
            sq = s_c
            if wq[0] + wq[1] + wq[2] + wq[3] > zero:
                sq = interp_sky(wq, r0.sky, r1.sky, r2.sky, r3.sky)
            ts[q] = sq[0]
            ps[q] = sq[1]
    hc = wp.vector(zero, zero, zero, zero)
    rq = wp.vector(zero, zero, zero, zero)
    pq = wp.vector(zero, zero, zero, zero)
    b = zero
    back = wp.vec3f(0.0, 0.0, 0.0)
    if cov[2] > zero:
        hc = interp_hit(w_disk, r0.hit, r1.hit, r2.hit, r3.hit)
        b = weighted_mean4(w_disk, r0.consts[0], r1.consts[0], r2.consts[0], r3.consts[0])
        for q in range(4):
            wq = group_weights(corner_weights(fp, blk, uv, xs[q], ys[q]), f, DISK)
            hq = hc
            if wq[0] + wq[1] + wq[2] + wq[3] > zero:
                hq = interp_hit(wq, r0.hit, r1.hit, r2.hit, r3.hit)
            rq[q] = hq[0]
            pq[q] = hq[1]
        if fp.through != 0:
            back = behind_point_color(ds, sky, w, r0, r1, r2, r3, doppler, moving)
    return cov, th, ph, ts, ps, hc, rq, pq, b, back


@precision_kernel(lambda t: {"proj": ProjectionParams[t.name], "grids": ViewGrids[t.name]})
def view_kernel(proj: Any, grids: Any, sky: SkyTextures, ds: DiskShading, rgba: wp.array(dtype=wp.vec4f), display: wp.array(dtype=wp.vec4f)):
    """Pixel t of the view from ``grids`` (module docstring)."""
    t = wp.tid()
    fp = grids.g0.fp
    weights = grids.weights
    zero = type(fp.offset)(0.0)
    one = type(fp.offset)(1.0)
    half = type(fp.offset)(0.5)
    width = int(proj.width)
    x = type(fp.offset)(float(t % width))
    y = type(fp.offset)(float(t // width))
    xc, yc = equirect_point(fp, look_direction(proj, x + half, y + half))  # a moving eye's look boosted: the rest grid resampled
    doppler = float(pixel_doppler(proj, x + half, y + half))
    xs = wp.vector(zero, zero, zero, zero)
    ys = wp.vector(zero, zero, zero, zero)
    for q in range(4):
        xq, yq = equirect_point(fp, look_direction(proj, x + type(fp.offset)(float(q % 2)), y + type(fp.offset)(float(q // 2))))
        xs[q] = xq
        ys[q] = yq
    cov = wp.vector(zero, zero, zero, zero)
    v_c = wp.vector(zero, zero, zero)
    v_q = wp.matrix(zero, zero, zero, zero, zero, zero, zero, zero, zero, zero, zero, zero, shape=(4, 3))
    w_sky = zero
    n_sky = int(0)
    th1 = zero
    ph1 = zero
    ts1 = wp.vector(zero, zero, zero, zero)
    ps1 = wp.vector(zero, zero, zero, zero)
    w_disk = zero
    n_disk = int(0)
    h_sum = wp.vector(zero, zero, zero, zero)
    rq_sum = wp.vector(zero, zero, zero, zero)
    dq_sum = wp.vector(zero, zero, zero, zero)
    ph_ref = zero
    b_sum = zero
    back = wp.vec3f(0.0, 0.0, 0.0)
    h1 = wp.vector(zero, zero, zero, zero)
    rq1 = wp.vector(zero, zero, zero, zero)
    pq1 = wp.vector(zero, zero, zero, zero)
    b1 = zero
    for k in range(grids.slots):  # a run-time bound: one copy of the loop body, not four
        wk = weights[k]
        if wk > zero:
            cov_k = wp.vector(zero, zero, zero, zero)
            th = zero
            ph = zero
            ts = wp.vector(zero, zero, zero, zero)
            ps = wp.vector(zero, zero, zero, zero)
            hc = wp.vector(zero, zero, zero, zero)
            rq = wp.vector(zero, zero, zero, zero)
            pq = wp.vector(zero, zero, zero, zero)
            b = zero
            back_k = wp.vec3f(0.0, 0.0, 0.0)
            # The slot's grid first, then one grid_sample: a call per slot had the compiler
            # inline the whole sampling four times (NVRTC 98 s for this module).
            g = grids.g0
            if k == 1:
                g = grids.g1
            elif k == 2:
                g = grids.g2
            elif k == 3:
                g = grids.g3
            cov_k, th, ph, ts, ps, hc, rq, pq, b, back_k = grid_sample(g, sky, ds, xc, yc, xs, ys, doppler, proj.boost)
            cov = cov + wk * cov_k
            if cov_k[0] > zero:
                if n_sky == 0:
                    th1 = th
                    ph1 = ph
                    ts1 = ts
                    ps1 = ps
                n_sky += 1
                w_sky += wk
                v_c = v_c + wk * sky_vec(th, ph)
                for q in range(4):
                    v = wk * sky_vec(ts[q], ps[q])
                    v_q[q, 0] = v_q[q, 0] + v[0]
                    v_q[q, 1] = v_q[q, 1] + v[1]
                    v_q[q, 2] = v_q[q, 2] + v[2]
            if cov_k[2] > zero:
                if n_disk == 0:
                    ph_ref = hc[1]
                    h1 = hc
                    rq1 = rq
                    pq1 = pq
                    b1 = b
                n_disk += 1
                w_disk += wk
                h_sum = h_sum + wk * wp.vector(hc[0], wrap_pi(hc[1] - ph_ref), hc[2], hc[3])
                for q in range(4):
                    rq_sum[q] = rq_sum[q] + wk * rq[q]
                    dq_sum[q] = dq_sum[q] + wk * wrap_pi(pq[q] - ph_ref)
                b_sum += wk * b
                back = back + float(wk) * back_k
    color = wp.vec3f(0.0, 0.0, 0.0)
    if n_sky > 0:
        th = th1
        ph = ph1
        ts = ts1
        ps = ps1
        if n_sky > 1:
            th, ph = vec_sky(v_c)
            for q in range(4):
                tq, pq_ = vec_sky(wp.vector(v_q[q, 0], v_q[q, 1], v_q[q, 2]))
                ts[q] = tq
                ps[q] = pq_
        c_sky = sky_footprint_color(
            sky.sat, wp.float64(ts[0]), wp.float64(ts[1]), wp.float64(ts[2]), wp.float64(ts[3]),
            wp.float64(ps[0]), wp.float64(ps[1]), wp.float64(ps[2]), wp.float64(ps[3]),
        )  # fmt: skip
        if proj.boost != 0:
            c_sky = sky_seen(ds, c_sky, sky_temperature_at(sky.temp, float(th), float(ph)), doppler)
        color = color + float(cov[0]) * c_sky
    if n_disk > 0:
        hc = h1
        rq = rq1
        pq = pq1
        b = b1
        if n_disk > 1:
            inv = one / w_disk
            hc = wp.vector(h_sum[0] * inv, wrap_2pi(ph_ref + h_sum[1] * inv), h_sum[2] * inv, h_sum[3] * inv)
            b = b_sum * inv
            for q in range(4):
                rq[q] = rq_sum[q] * inv
                pq[q] = wrap_2pi(ph_ref + dq_sum[q] * inv)
        back = back / float(w_disk)
        r_c, ph_c, half_dr, half_dphi = disk_footprint(hc, rq, pq)
        c_d, g_d, T_d = disk_shade_seen(ds, r_c, ph_c, wp.float64(hc[2]), wp.float64(b), half_dr, half_dphi, wp.float64(1.0), wp.float64(doppler))
        if fp.through != 0:
            c_d = disk_over(ds, c_d, back)  # [Z23] §4.2.5
        color = color + float(cov[2]) * c_d
    rgba[t] = wp.vec4f(color[0], color[1], color[2], 1.0)
    display[t] = wp.vec4f(srgb_encode_channel(color[0]), srgb_encode_channel(color[1]), srgb_encode_channel(color[2]), 1.0)


__all__ = ["ViewGrids", "equirect_point", "point_block", "srgb_encode_channel", "view_kernel"]
