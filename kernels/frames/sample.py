"""One grid read at a pixel's footprint: its centre and its four corners ([VE21]; [Z23] §2.3, §4.2).

A footprint is given in the grid's image (pixels): a pixel-sized square (``pixel_square``: a
still's pixel, or the point of another grid's image where a camera path reads the same feature)
or any five points (the viewport: where the view pixel's centre and corners look, in its 360°
grids' images). ``lattice_points`` turns it into lattice units (finest cells), and
``seam_points`` does so on a 360° grid, the centre wrapped into the image and the corners
unwrapped next to it. Then

- ``grid_block``: the leaf block containing the centre, the centre's and the corners' bilinear
  weights in it (clamped to the block) and its four corner records, turned by the grid's φ offset;
- ``sample_block``: the fate coverages at the centre (the sum of the weights of each fate's
  corners), and for the sky and the disk the values interpolated from their own corners only,
  never across fates (kernels/grid/block.py): (θ∞, φ∞) at the centre and the corners, the disk
  hit at the centre, its (r, φ) at the corners, the photon's b and the affine length; steps and
  |H| of the centre;
- ``block_class``: the class bits of the block's corners (edge anti-aliasing, kernels/antialias.py).
"""

from __future__ import annotations

from typing import Any

import warp as wp

from ..geodesic import DISK, ESCAPED
from ..grid.block import bilinear_weights, fate_coverage, group_weights, interp_hit, interp_sky, leaf_block, weighted_mean4
from ..tracer import RayRecord
from ..variant import MODULE_OPTIONS, ScalarTypes, precision_struct

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)


# ---------------------------------------------------------------------------------------------
# Where a footprint lies in a grid's lattice


@wp.func
def pixel_square(xi: Any, yj: Any):
    """The footprint of the pixel-sized square whose top-left corner is (xi, yj): its centre and
    its corners (00, 10, 01, 11, x fastest), image pixels."""
    zero = type(xi)(0.0)
    xs = wp.vector(zero, zero, zero, zero)
    ys = wp.vector(zero, zero, zero, zero)
    for q in range(4):
        xs[q] = xi + type(xi)(float(q % 2))
        ys[q] = yj + type(xi)(float(q // 2))
    half = type(xi)(0.5)
    return xi + half, yj + half, xs, ys


@wp.func
def lattice_points(fp: Any, xc: Any, yc: Any, xs: Any, ys: Any):
    """The footprint (centre, corners; image pixels) in the grid's lattice units."""
    us = (xs - wp.vector(fp.offset, fp.offset, fp.offset, fp.offset)) / fp.finest_px
    vs = (ys - wp.vector(fp.offset, fp.offset, fp.offset, fp.offset)) / fp.finest_px
    return (xc - fp.offset) / fp.finest_px, (yc - fp.offset) / fp.finest_px, us, vs


@wp.func
def seam_points(fp: Any, xc: Any, yc: Any, xs: Any, ys: Any):
    """``lattice_points`` of a footprint that may cross a 360° grid's seam: the centre wrapped to
    u ∈ [0, nx), each corner's u unwrapped next to the centre's (the block's weights are clamped)."""
    nxf = type(xc)(float(fp.nx))
    uc = (xc - fp.offset) / fp.finest_px
    vc = (yc - fp.offset) / fp.finest_px
    zero = type(xc)(0.0)
    us = wp.vector(zero, zero, zero, zero)
    vs = wp.vector(zero, zero, zero, zero)
    if fp.wrap != 0:
        uc = uc - nxf * wp.floor(uc / nxf)
    for q in range(4):
        u = (xs[q] - fp.offset) / fp.finest_px
        if fp.wrap != 0:
            du = u - uc
            u = uc + du - nxf * wp.floor(du / nxf + type(xc)(0.5))
        us[q] = u
        vs[q] = (ys[q] - fp.offset) / fp.finest_px
    return uc, vc, us, vs


# ---------------------------------------------------------------------------------------------
# The block and the values read from it


@precision_struct
def GridBlock(t: ScalarTypes):
    class GridBlock:
        """A grid's leaf block where a footprint reads it (``grid_block``)."""

        level: int
        w: t.vec4  # the centre's bilinear weights of the corners 00, 10, 01, 11
        wq: wp.types.matrix(shape=(4, 4), dtype=t.scalar)  # row q: corner q's
        r0: RayRecord[t.name]  # the corner records, turned by the grid's φ offset
        r1: RayRecord[t.name]
        r2: RayRecord[t.name]
        r3: RayRecord[t.name]

    return GridBlock


@precision_struct
def GridSample(t: ScalarTypes):
    class GridSample:
        """What a frame reads from one grid at a pixel (``sample_block``); 0 where the fate is absent."""

        level: int  # of the leaf block
        cov: t.vec4  # coverage of each fate (index = fate)
        th: t.scalar  # the sky (θ∞, φ∞) at the centre
        ph: t.scalar
        ts: t.vec4  # and at the corners
        ps: t.vec4
        hc: t.vec4  # the disk hit (r, φ, p_r, p_θ) at the centre
        rq: t.vec4  # the disk's r and φ at the corners
        pq: t.vec4
        b: t.scalar  # the photon's b and the affine length to the disk
        length: t.scalar
        steps: float
        ham: float

    return GridSample


# A struct is made in a kernel by calling its type; one overload per precision picks it.
_GridBlock32, _GridBlock64 = GridBlock["float32"], GridBlock["float64"]
_GridSample32, _GridSample64 = GridSample["float32"], GridSample["float64"]


@wp.func
def new_block(zero: wp.float32):
    return _GridBlock32()


@wp.func
def new_block(zero: wp.float64):  # noqa: F811 - the float64 overload
    return _GridBlock64()


@wp.func
def new_sample(zero: wp.float32):
    return _GridSample32()


@wp.func
def new_sample(zero: wp.float64):  # noqa: F811 - the float64 overload
    return _GridSample64()


@wp.func
def grid_block(g: Any, uc: Any, vc: Any, us: Any, vs: Any):
    """The :data:`GridBlock` of grid ``g`` (a GridView) at the footprint with centre (uc, vc)
    and corners (us, vs), lattice units."""
    zero = type(uc)(0.0)
    one = type(uc)(1.0)
    level, blk, w, r0, r1, r2, r3 = leaf_block(g.fp, g.state, g.level_offset, g.points, uc, vc)
    b = new_block(zero)
    b.level = level
    b.w = w
    b.wq = wp.matrix_from_rows(
        bilinear_weights(wp.clamp((us[0] - blk[0]) / blk[2], zero, one), wp.clamp((vs[0] - blk[1]) / blk[2], zero, one)),
        bilinear_weights(wp.clamp((us[1] - blk[0]) / blk[2], zero, one), wp.clamp((vs[1] - blk[1]) / blk[2], zero, one)),
        bilinear_weights(wp.clamp((us[2] - blk[0]) / blk[2], zero, one), wp.clamp((vs[2] - blk[1]) / blk[2], zero, one)),
        bilinear_weights(wp.clamp((us[3] - blk[0]) / blk[2], zero, one), wp.clamp((vs[3] - blk[1]) / blk[2], zero, one)),
    )  # fmt: skip
    b.r0 = r0
    b.r1 = r1
    b.r2 = r2
    b.r3 = r3
    return b


@wp.func
def corner_skies(b: Any, f: wp.vec4i, s_c: Any, s0: Any, s1: Any, s2: Any, s3: Any):
    """(θ∞, φ∞) at the four corners of the footprint, each interpolated from the block's corners of
    fate ESCAPED in ``f`` (sky values s), else the centre's ``s_c``."""
    zero = type(s_c[0])(0.0)
    ts = wp.vector(zero, zero, zero, zero)
    ps = wp.vector(zero, zero, zero, zero)
    for q in range(4):
        wq = group_weights(b.wq[q], f, ESCAPED)
        sq = s_c
        if wq[0] + wq[1] + wq[2] + wq[3] > zero:
            sq = interp_sky(wq, s0, s1, s2, s3)
        ts[q] = sq[0]
        ps[q] = sq[1]
    return ts, ps


@wp.func
def corner_hits(b: Any, f: wp.vec4i, hc: Any):
    """The disk's (r, φ) at the four corners of the footprint, each interpolated from the block's
    disk corners (fates ``f``), else the centre's hit ``hc``."""
    zero = type(hc[0])(0.0)
    rq = wp.vector(zero, zero, zero, zero)
    pq = wp.vector(zero, zero, zero, zero)
    for q in range(4):
        wq = group_weights(b.wq[q], f, DISK)
        hq = hc
        if wq[0] + wq[1] + wq[2] + wq[3] > zero:
            hq = interp_hit(wq, b.r0.hit, b.r1.hit, b.r2.hit, b.r3.hit)
        rq[q] = hq[0]
        pq[q] = hq[1]
    return rq, pq


@wp.func
def sample_block(b: Any):
    """The :data:`GridSample` of a :data:`GridBlock` (module docstring)."""
    w = b.w
    zero = type(w[0])(0.0)
    s = new_sample(zero)
    s.level = b.level
    f = wp.vec4i(b.r0.fate, b.r1.fate, b.r2.fate, b.r3.fate)
    w_esc, w_disk, cov = fate_coverage(w, f)
    s.cov = cov
    if cov[0] > zero:
        s_c = interp_sky(w_esc, b.r0.sky, b.r1.sky, b.r2.sky, b.r3.sky)
        s.th = s_c[0]
        s.ph = s_c[1]
        ts, ps = corner_skies(b, f, s_c, b.r0.sky, b.r1.sky, b.r2.sky, b.r3.sky)
        s.ts = ts
        s.ps = ps
    if cov[2] > zero:
        s.hc = interp_hit(w_disk, b.r0.hit, b.r1.hit, b.r2.hit, b.r3.hit)
        s.b = weighted_mean4(w_disk, b.r0.consts[0], b.r1.consts[0], b.r2.consts[0], b.r3.consts[0])
        s.length = weighted_mean4(w_disk, b.r0.length, b.r1.length, b.r2.length, b.r3.length)
        rq, pq = corner_hits(b, f, s.hc)
        s.rq = rq
        s.pq = pq
    s.steps = float(w[0]) * float(b.r0.steps) + float(w[1]) * float(b.r1.steps) + float(w[2]) * float(b.r2.steps) + float(w[3]) * float(b.r3.steps)
    s.ham = float(w[0] * b.r0.ham + w[1] * b.r1.ham + w[2] * b.r2.ham + w[3] * b.r3.ham)
    return s


# ---------------------------------------------------------------------------------------------
# Edge classes (kernels/antialias.py)


@wp.func
def image_class(fate: int, hit: Any):
    """Bit of a ray's image: 2·fate, + 1 on the disk where p_θ < 0 at the hit (the direct image
    of a camera above the disk; kernels/antialias.py's module docstring)."""
    bit = 2 * fate
    if fate == DISK and hit[3] < type(hit[3])(0.0):
        bit += 1
    return bit


@wp.func
def record_class(r: Any):
    """Class bits of one grid point: its image (bits 0..7), what lies behind it (8..15)."""
    return (1 << image_class(r.fate, r.hit)) | (1 << (8 + image_class(r.behind_fate, r.behind_hit)))


@wp.func
def block_class(b: Any):
    """The union of the class bits of a block's four corners."""
    return record_class(b.r0) | record_class(b.r1) | record_class(b.r2) | record_class(b.r3)


__all__ = [
    "GridBlock", "GridSample", "block_class", "grid_block", "image_class", "lattice_points", "new_block", "new_sample",
    "pixel_square", "record_class", "sample_block", "seam_points",
]  # fmt: skip
