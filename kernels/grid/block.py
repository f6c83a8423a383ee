"""A point's leaf block of an adaptive grid and interpolation within it ([VE21]; [Z23] §2.3): the
finest block containing a point, its corners' bilinear weights, the corners grouped by fate, and
weighted means of sky directions and disk hits with φ unwrapped. Frames read grids through these
(kernels/frames/sample.py), and so do the disk summaries (kernels/paths/summary.py)."""

from __future__ import annotations

from typing import Any

import warp as wp

from ..geodesic import DISK, ESCAPED, HORIZON, UNRESOLVED, wrap_2pi, wrap_pi
from ..variant import MODULE_OPTIONS
from .refine import LEAF, lattice_x

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)


@wp.func
def argmax4(w: Any):
    """Index of the largest component (first on ties)."""
    i = int(0)
    m = w[0]
    if w[1] > m:
        i = 1
        m = w[1]
    if w[2] > m:
        i = 2
        m = w[2]
    if w[3] > m:
        i = 3
    return i


@wp.func
def pick4(i: int, v0: Any, v1: Any, v2: Any, v3: Any):
    if i == 0:
        return v0
    if i == 1:
        return v1
    if i == 2:
        return v2
    return v3


@wp.func
def bilinear_weights(fx: Any, fy: Any):
    """Weights of corners (00, 10, 01, 11) at local block coordinates (fx, fy) ∈ [0, 1]²."""
    one = type(fx)(1.0)
    return wp.vector((one - fx) * (one - fy), fx * (one - fy), (one - fx) * fy, fx * fy)


@wp.func
def turned(r: Any, dphi: Any):
    """The record of the same ray seen from a camera turned by ``dphi`` about the spin axis: the
    metric is axisymmetric, so every geodesic turns with it and only φ∞ and the disk's φ move."""
    out = r
    out.sky = wp.vector(r.sky[0], wrap_2pi(r.sky[1] + dphi))
    out.hit = wp.vector(r.hit[0], wrap_2pi(r.hit[1] + dphi), r.hit[2], r.hit[3])
    out.behind_sky = wp.vector(r.behind_sky[0], wrap_2pi(r.behind_sky[1] + dphi))
    out.behind_hit = wp.vector(r.behind_hit[0], wrap_2pi(r.behind_hit[1] + dphi), r.behind_hit[2], r.behind_hit[3])
    return out


@wp.func
def group_weights(w: Any, f: wp.vec4i, g: int):
    """Bilinear weights restricted to the corners of fate ``g``."""
    zero = type(w[0])(0.0)
    return wp.vector(
        wp.where(f[0] == g, w[0], zero), wp.where(f[1] == g, w[1], zero),
        wp.where(f[2] == g, w[2], zero), wp.where(f[3] == g, w[3], zero),
    )  # fmt: skip


@wp.func
def interp_sky(w: Any, s0: Any, s1: Any, s2: Any, s3: Any):
    """Weighted mean of (θ∞, φ∞), φ unwrapped around the heaviest corner (exact for one-hot w)."""
    ref = pick4(argmax4(w), s0, s1, s2, s3)
    wsum = w[0] + w[1] + w[2] + w[3]
    dth = w[0] * (s0[0] - ref[0]) + w[1] * (s1[0] - ref[0]) + w[2] * (s2[0] - ref[0]) + w[3] * (s3[0] - ref[0])
    dph = (
        w[0] * wrap_pi(s0[1] - ref[1]) + w[1] * wrap_pi(s1[1] - ref[1])
        + w[2] * wrap_pi(s2[1] - ref[1]) + w[3] * wrap_pi(s3[1] - ref[1])
    )  # fmt: skip
    return wp.vector(ref[0] + dth / wsum, wrap_2pi(ref[1] + dph / wsum))


@wp.func
def interp_hit(w: Any, h0: Any, h1: Any, h2: Any, h3: Any):
    """Weighted mean of disk hits (r, φ, p_r, p_θ), φ unwrapped around the heaviest corner."""
    ref = pick4(argmax4(w), h0, h1, h2, h3)
    wsum = w[0] + w[1] + w[2] + w[3]
    d = w[0] * (h0 - ref) + w[1] * (h1 - ref) + w[2] * (h2 - ref) + w[3] * (h3 - ref)
    dph = (
        w[0] * wrap_pi(h0[1] - ref[1]) + w[1] * wrap_pi(h1[1] - ref[1])
        + w[2] * wrap_pi(h2[1] - ref[1]) + w[3] * wrap_pi(h3[1] - ref[1])
    )  # fmt: skip
    return wp.vector(ref[0] + d[0] / wsum, wrap_2pi(ref[1] + dph / wsum), ref[2] + d[2] / wsum, ref[3] + d[3] / wsum)


@wp.func
def find_leaf(cx: int, cy: int, fp: Any, state: wp.array(dtype=wp.int32), level_offset: wp.array(dtype=wp.int32)):
    """Finest existing block containing finest block (cx, cy): its level."""
    level = fp.min_level
    while level < fp.max_level:
        sh = fp.max_level - level
        if state[level_offset[level - fp.min_level] + (cy >> sh) * (fp.nx >> sh) + (cx >> sh)] <= LEAF:
            break
        level += 1
    return level


@wp.func
def weighted_mean4(w: Any, v0: Any, v1: Any, v2: Any, v3: Any):
    """Σ wᵢ vᵢ / Σ wᵢ of four scalars."""
    return (w[0] * v0 + w[1] * v1 + w[2] * v2 + w[3] * v3) / (w[0] + w[1] + w[2] + w[3])


@wp.func
def leaf_block(fp: Any, state: wp.array(dtype=wp.int32), level_offset: wp.array(dtype=wp.int32), points: wp.array(dtype=Any), u: Any, v: Any):  # fmt: skip
    """The leaf block holding the lattice point (u, v) (finest cells; u already wrapped on a 360°
    grid): its level, corner (bx0, by0) and size k in finest cells, the point's bilinear weights in
    it and its four corner records turned by ``fp.phi_offset``."""
    zero = type(u)(0.0)
    one = type(u)(1.0)
    gw = fp.gw
    cx = wp.clamp(int(wp.floor(u)), 0, fp.nx - 1)
    cy = wp.clamp(int(wp.floor(v)), 0, fp.ny - 1)
    level = find_leaf(cx, cy, fp, state, level_offset)
    sh = fp.max_level - level
    k = 1 << sh
    gx0 = (cx >> sh) * k
    gy0 = (cy >> sh) * k
    gx1 = lattice_x(gx0 + k, gw, fp.wrap)
    kf = type(u)(float(k))
    bx0 = type(u)(float(gx0))
    by0 = type(u)(float(gy0))
    r0 = points[gy0 * gw + gx0]
    r1 = points[gy0 * gw + gx1]
    r2 = points[(gy0 + k) * gw + gx0]
    r3 = points[(gy0 + k) * gw + gx1]
    if fp.phi_offset != zero:
        r0 = turned(r0, fp.phi_offset)
        r1 = turned(r1, fp.phi_offset)
        r2 = turned(r2, fp.phi_offset)
        r3 = turned(r3, fp.phi_offset)
    w = bilinear_weights(wp.clamp((u - bx0) / kf, zero, one), wp.clamp((v - by0) / kf, zero, one))
    return level, wp.vector(bx0, by0, kf), w, r0, r1, r2, r3


@wp.func
def pixel_block_at(fp: Any, state: wp.array(dtype=wp.int32), level_offset: wp.array(dtype=wp.int32), points: wp.array(dtype=Any), xi: Any, yj: Any):  # fmt: skip
    """``leaf_block`` of the centre of the pixel-sized square whose top-left corner is at (xi, yj)
    in pixel units, anywhere in the image: its level, block (x, y, size), the centre's weights and
    the corner records."""
    half = type(fp.offset)(0.5)
    uc = (xi + half - fp.offset) / fp.finest_px
    vc = (yj + half - fp.offset) / fp.finest_px
    return leaf_block(fp, state, level_offset, points, uc, vc)


@wp.func
def fate_coverage(w: Any, f: wp.vec4i):
    """The weights of the escaped and the disk corners, and the coverage of each fate (the sum of
    its corners' weights; index = fate)."""
    w_esc = group_weights(w, f, ESCAPED)
    w_disk = group_weights(w, f, DISK)
    w_hor = group_weights(w, f, HORIZON)
    w_unr = group_weights(w, f, UNRESOLVED)
    c_esc = w_esc[0] + w_esc[1] + w_esc[2] + w_esc[3]
    c_disk = w_disk[0] + w_disk[1] + w_disk[2] + w_disk[3]
    return w_esc, w_disk, wp.vector(c_esc, w_hor[0] + w_hor[1] + w_hor[2] + w_hor[3], c_disk, w_unr[0] + w_unr[1] + w_unr[2] + w_unr[3])


__all__ = [
    "argmax4", "bilinear_weights", "fate_coverage", "find_leaf", "group_weights", "interp_hit", "interp_sky", "leaf_block", "pick4",
    "pixel_block_at", "turned", "weighted_mean4",
]  # fmt: skip
