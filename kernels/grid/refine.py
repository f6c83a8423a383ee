"""The refinement rule of the adaptive grid: which blocks split ([VE21]; disk rules [Z23] §4.2.1, §4.2.3).

Corners of different fates → refine; all escaped → refine when bilinear interpolation of the
block would misplace the sky by more than ``sky_bound`` (radians); all on the disk → refine when
a corner's r lies within one block (the block's own extent in r) of r_in or r_out, or when
interpolation would misplace the disk hit by more than ``disk_bound`` (units of M). Blocks refined
by a disk-edge rule also refine their eight neighbours (the disk edge can cross a block none of
whose corners sees it, [Z23] Fig. 4.8).

The misplacement is estimated in a locally isometric chart of the interpolated values
(``polar_chart``: x = θ∞, y = sin θ̄ · unwrapped φ∞; on the disk r and r̄ · φ), where bilinear
interpolation of a smooth map c over a block of size h errs by at most h²/8 (|c_xx| + |c_yy|).
Four corners cannot see c_xx, c_yy; a block's parent can: when a level is classified its parents'
3×3 points (their corners and the five points traced for this level) are on the lattice, and the
second differences along their rows and columns are h²c_xx, h²c_yy at the child's own size
(``parent_curvature``; a fate change among them refines). The corners' twist
|c00 + c11 − c10 − c01| = h²|c_xy| (which bilinear interpolation reproduces, but which is h²|c''|
for a conformal map) enters as /8 too; on the coarsest level, which has no parent, the twist
alone stands in for the error. [VE21]'s diagonal-length difference is not used: it flags shear,
which is affine and reproduced exactly by bilinear interpolation (near the hole, strong shear at
45° to the block axes refined large regions to the pixel level for nothing).

A see-through disk: a block whose corners all see the disk is also judged by the same rules on
its corners' behind values (fates, the sky or a second disk image behind), and refines if either
judgement says so; elsewhere the behind values are the front ones.
"""

from __future__ import annotations

from typing import Any

import warp as wp

from ..enums import BlockState, warp_constants
from ..geodesic import DISK, ESCAPED, wrap_pi
from ..tracer import RayRecord
from ..variant import MODULE_OPTIONS, ScalarTypes, precision_kernel, precision_struct

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)

ABSENT, LEAF, REFINED, REFINED_DISK_EDGE = warp_constants(BlockState)


@wp.struct
class LevelArgs:
    """One level of the grid as its kernels see it."""

    nbx: int  # blocks across
    nby: int  # blocks down
    k: int  # block size in finest lattice steps
    has_parent: int  # ≠ 0 except on the coarsest level
    is_last: int  # ≠ 0 on the finest level (its blocks are leaves)


@precision_struct
def RefineParams(t: ScalarTypes):
    class RefineParams:
        """The lattice and the bounds of the refinement rule."""

        gw: int  # lattice points across
        wrap: int  # ≠ 0: column gw is column 0 (360° image)
        r_in: t.scalar  # disk radii (units of M)
        r_out: t.scalar
        sky_bound: t.scalar  # radians
        disk_bound: t.scalar  # units of M

    return RefineParams


@wp.func
def lattice_x(gx: int, gw: int, wrap: int):
    """Lattice column, wrapped for the 360° image (column nx is column 0)."""
    if wrap != 0:
        return gx % gw
    return gx


@wp.func
def point_fate(points: wp.array(dtype=Any), p: int, behind: int):
    """The fate of lattice point p, or what its ray met behind a see-through disk."""
    if behind != 0:
        return points[p].behind_fate
    return points[p].fate


@wp.func
def chart_value(points: wp.array(dtype=Any), p: int, g: int, behind: int):
    """The (u, ψ) that frame generation interpolates at point p: (θ∞, φ∞) for g = ESCAPED, the
    disk hit's (r, φ) otherwise (front values, or those behind a see-through disk)."""
    rec = points[p]
    if g == ESCAPED:
        if behind != 0:
            return rec.behind_sky
        return rec.sky
    h = rec.hit
    if behind != 0:
        h = rec.behind_hit
    return wp.vector(h[0], h[1])


@wp.func
def polar_chart(v: Any, ref: Any, scale: Any):
    """(u, ψ) → (u, scale · ψ unwrapped next to ``ref``'s ψ): a locally isometric flat chart.

    Sky: (θ∞, sin θ̄ · φ∞), lengths ≈ angles (radians); disk: (r, r̄ · φ), lengths in M. It is
    linear in the (u, ψ) that frame generation interpolates, so a bilinear error measured in it
    is the frame's own error, as a length.
    """
    return wp.vector(v[0], scale * (ref[1] + wrap_pi(v[1] - ref[1])))


@wp.func
def chart_twist(v00: Any, v10: Any, v01: Any, v11: Any, scale: Any):
    """|c00 + c11 − c10 − c01| of a block's corners in ``polar_chart`` = h²·|∂²c/∂x∂y| (block
    size h): the one second derivative four corners see. Zero for any affine block, sheared too."""
    return wp.length(
        polar_chart(v00, v00, scale) + polar_chart(v11, v00, scale) - polar_chart(v10, v00, scale) - polar_chart(v01, v00, scale)
    )  # fmt: skip


@wp.func
def chart_second_difference(points: wp.array(dtype=Any), behind: int, g: int, p0: int, p1: int, p2: int, scale: Any):
    """|c(p0) − 2 c(p1) + c(p2)| in ``polar_chart`` for three lattice points a step h apart on a
    line (h²·|c''| along it); −1 unless all three have fate ``g``."""
    if point_fate(points, p0, behind) != g or point_fate(points, p1, behind) != g or point_fate(points, p2, behind) != g:
        return type(scale)(-1.0)
    v1 = chart_value(points, p1, g, behind)
    return wp.length(
        polar_chart(chart_value(points, p0, g, behind), v1, scale) - type(scale)(2.0) * polar_chart(v1, v1, scale)
        + polar_chart(chart_value(points, p2, g, behind), v1, scale)
    )  # fmt: skip


@wp.func
def parent_curvature(
    points: wp.array(dtype=Any), behind: int, g: int, rp: Any, x0: int, y0: int, k: int, cx: int, cy: int, scale: Any
):  # fmt: skip
    """|D_x| + |D_y| for child (cx, cy) ∈ {0, 1}² of a refined block whose 3×3 lattice points
    (corner (x0, y0), spacing k = the child's size h) are all traced: the larger second difference
    along the parent's two rows through the child (h²|c_xx|) plus the larger along its two
    columns (h²|c_yy|). −1 where one of those points has another fate (no estimate)."""
    gw = rp.gw
    x1 = lattice_x(x0 + k, gw, rp.wrap)
    x2 = lattice_x(x0 + 2 * k, gw, rp.wrap)
    zero = type(scale)(0.0)
    d_x = zero
    d_y = zero
    for j in range(cy, cy + 2):
        row = (y0 + j * k) * gw
        d = chart_second_difference(points, behind, g, row + x0, row + x1, row + x2, scale)
        if d < zero:
            return d
        d_x = wp.max(d_x, d)
    for i in range(cx, cx + 2):
        x = lattice_x(x0 + i * k, gw, rp.wrap)
        d = chart_second_difference(points, behind, g, y0 * gw + x, (y0 + k) * gw + x, (y0 + 2 * k) * gw + x, scale)
        if d < zero:
            return d
        d_y = wp.max(d_y, d)
    return d_x + d_y


@wp.func
def interpolation_error(
    points: wp.array(dtype=Any), behind: int, g: int, level: LevelArgs, rp: Any, bx: int, by: int, c: wp.vec4i, scale: Any
):  # fmt: skip
    """Bound on how far bilinear interpolation of block (bx, by) (size h = ``level.k`` lattice
    steps, corners ``c`` all of fate ``g``) misplaces its values, in ``polar_chart`` lengths.

    For smooth c the bilinear error is at most h²/8 (|c_xx| + |c_yy|) (at the centre), and
    h²|c_xy| / 8 for a holomorphic map (|c_xy| = |c_xx| there): max(|twist|, |D_x| + |D_y|) / 8
    with ``parent_curvature``. The coarsest level has no parent points; there the twist alone, not
    divided by 8, stands in for the curvature four corners cannot see. −1: unknown (refine).
    """
    twist = chart_twist(
        chart_value(points, c[0], g, behind), chart_value(points, c[1], g, behind),
        chart_value(points, c[2], g, behind), chart_value(points, c[3], g, behind), scale,
    )  # fmt: skip
    if level.has_parent == 0:
        return twist
    k = level.k
    d = parent_curvature(points, behind, g, rp, (bx // 2) * 2 * k, (by // 2) * 2 * k, k, bx % 2, by % 2, scale)
    if d < type(scale)(0.0):
        return d
    return wp.max(twist, d) * type(scale)(0.125)


@wp.func
def refine_state(f: wp.vec4i, h00: Any, h10: Any, h01: Any, h11: Any, error: Any, rp: Any):
    """Refinement decision for one block of corner fates ``f`` and disk values h (module
    docstring); ``error``: ``interpolation_error`` of a block whose corners share one fate (−1:
    unknown)."""
    if f[0] != f[1] or f[0] != f[2] or f[0] != f[3]:
        if f[0] == DISK or f[1] == DISK or f[2] == DISK or f[3] == DISK:
            return REFINED_DISK_EDGE  # some but not all on the disk
        return REFINED
    if f[0] == ESCAPED:
        if error < type(error)(0.0) or error > rp.sky_bound:
            return REFINED
        return LEAF
    if f[0] == DISK:
        r_lo = wp.min(wp.min(h00[0], h10[0]), wp.min(h01[0], h11[0]))
        r_hi = wp.max(wp.max(h00[0], h10[0]), wp.max(h01[0], h11[0]))
        dr = r_hi - r_lo  # the block's extent in r: "one block"
        if r_lo - dr <= rp.r_in or r_hi + dr >= rp.r_out:
            return REFINED_DISK_EDGE
        if error < type(error)(0.0) or error > rp.disk_bound:
            return REFINED
        return LEAF
    return LEAF  # all horizon or all unresolved: nothing to interpolate


@wp.func
def block_corners(level: LevelArgs, gw: int, wrap: int, bx: int, by: int):
    """Lattice indices of the corners 00, 10, 01, 11 of block (bx, by)."""
    k = level.k
    x0 = bx * k
    x1 = lattice_x(x0 + k, gw, wrap)
    r0 = by * k * gw
    r1 = (by + 1) * k * gw
    return wp.vec4i(r0 + x0, r0 + x1, r1 + x0, r1 + x1)


@wp.func
def corner_fates(points: wp.array(dtype=Any), c: wp.vec4i, behind: int):
    return wp.vec4i(
        point_fate(points, c[0], behind), point_fate(points, c[1], behind),
        point_fate(points, c[2], behind), point_fate(points, c[3], behind),
    )  # fmt: skip


@wp.func
def classify_block(points: wp.array(dtype=Any), behind: int, level: LevelArgs, rp: Any, bx: int, by: int, c: wp.vec4i):
    """``refine_state`` of block (bx, by) (corners ``c``) from its points' front values or, with
    ``behind``, the values behind a see-through disk."""
    f = corner_fates(points, c, behind)
    quarter = type(rp.sky_bound)(0.25)
    error = type(rp.sky_bound)(0.0)
    h00 = chart_value(points, c[0], DISK, behind)
    h10 = chart_value(points, c[1], DISK, behind)
    h01 = chart_value(points, c[2], DISK, behind)
    h11 = chart_value(points, c[3], DISK, behind)
    if f[0] == f[1] and f[0] == f[2] and f[0] == f[3]:
        if f[0] == ESCAPED:
            s00 = chart_value(points, c[0], ESCAPED, behind)
            s10 = chart_value(points, c[1], ESCAPED, behind)
            s01 = chart_value(points, c[2], ESCAPED, behind)
            s11 = chart_value(points, c[3], ESCAPED, behind)
            sin_t = wp.sin((s00[0] + s10[0] + s01[0] + s11[0]) * quarter)
            error = interpolation_error(points, behind, ESCAPED, level, rp, bx, by, c, sin_t)
        elif f[0] == DISK:
            r_bar = (h00[0] + h10[0] + h01[0] + h11[0]) * quarter
            error = interpolation_error(points, behind, DISK, level, rp, bx, by, c, r_bar)
    return refine_state(f, h00, h10, h01, h11, error, rp)


@precision_kernel(lambda t: {"points": wp.array(dtype=RayRecord[t.name]), "refine": wp.array(dtype=RefineParams[t.name])})
def classify_kernel(
    level: LevelArgs, refine: wp.array(dtype=Any), parent_state: wp.array(dtype=wp.int32), points: wp.array(dtype=Any),
    state: wp.array(dtype=wp.int32),
):  # fmt: skip
    """State of every block of one level (``ABSENT`` where the parent is a leaf). ``refine``
    holds the one RefineParams (on the device, so that a captured build replays for any camera)."""
    t = wp.tid()
    rp = refine[0]
    bx = t % level.nbx
    by = t // level.nbx
    if level.has_parent != 0:
        if parent_state[(by // 2) * (level.nbx // 2) + bx // 2] <= LEAF:
            state[t] = ABSENT
            return
    if level.is_last != 0:
        state[t] = LEAF
        return
    state[t] = classify_block(points, 0, level, rp, bx, by, block_corners(level, rp.gw, rp.wrap, bx, by))


@precision_kernel(lambda t: {"points": wp.array(dtype=RayRecord[t.name]), "refine": wp.array(dtype=RefineParams[t.name])})
def classify_behind_kernel(level: LevelArgs, refine: wp.array(dtype=Any), points: wp.array(dtype=Any), state: wp.array(dtype=wp.int32)):
    """See-through disk: refine a block of one level (after ``classify_kernel``, not on the last
    level) whose corners all see the disk if its corners' behind values call for it (module
    docstring). Elsewhere the behind values equal the front ones (or the block already refines
    by a disk-edge rule), so the front decision stands."""
    t = wp.tid()
    s = state[t]
    if s == ABSENT or s == REFINED_DISK_EDGE:
        return
    rp = refine[0]
    bx = t % level.nbx
    by = t // level.nbx
    c = block_corners(level, rp.gw, rp.wrap, bx, by)
    f = corner_fates(points, c, 0)
    if f[0] != DISK or f[1] != DISK or f[2] != DISK or f[3] != DISK:
        return
    s_behind = classify_block(points, 1, level, rp, bx, by, c)
    state[t] = wp.max(s, s_behind)  # LEAF < REFINED < REFINED_DISK_EDGE


@wp.kernel
def dilate_disk_edge_kernel(level: LevelArgs, wrap: int, state: wp.array(dtype=wp.int32)):
    """Refine leaves next to a block refined by a disk-edge rule ([Z23] §4.2.3)."""
    t = wp.tid()
    if state[t] != LEAF:
        return
    nbx = level.nbx
    bx = t % nbx
    by = t // nbx
    for dy in range(-1, 2):
        for dx in range(-1, 2):
            x = bx + dx
            y = by + dy
            if wrap != 0:
                x = (x + nbx) % nbx
            if x >= 0 and x < nbx and y >= 0 and y < level.nby:
                if state[y * nbx + x] == REFINED_DISK_EDGE:
                    state[t] = REFINED  # not REFINED_DISK_EDGE: the dilation does not cascade
                    return


__all__ = ["ABSENT", "LEAF", "REFINED", "REFINED_DISK_EDGE", "LevelArgs", "RefineParams"]
