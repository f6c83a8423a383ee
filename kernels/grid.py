"""Adaptive geodesic grid on the device, and frame generation from it. [VE21]; [Z23] §2.3, §4.2.

The camera sky (an equirectangular 360° image or a pinhole window, W×H pixels) is covered by
square blocks whose corners are traced with :class:`~kernels.render.Tracer`. A block is split into
four when interpolating its corners would be wrong; the grid stops at ``max_level``. A frame is
then made from the grid without tracing: each pixel interpolates the corners of the finest block
that contains it.

Levels
    Level l has blocks of ``2**(P − l)`` pixels, P = ``pixel_level(H)`` = ⌈log₂ H⌉, so level P
    blocks are single pixels whose corners are pixel corners, and an equirectangular 2H×H image has
    2^l rows of blocks over θ ∈ [0, π] as in [VE21]. ``min_level`` ≤ l ≤ ``max_level`` ≤ P. The
    coarse blocks tile a domain padded up to a multiple of their size (rows below the image, or
    columns right of a pinhole window, are traced but never shown); equirectangular widths must be
    a multiple of the coarsest block because column W wraps onto column 0.

Device layout (stable API; later work interpolates two grids and summarises the disk from them)
    *Lattice.* All points live on the finest lattice: ``nx × ny`` finest blocks of
    ``finest_px = 2**(P − max_level)`` pixels, points ``gw × gh`` with ``gh = ny + 1`` and
    ``gw = nx`` (equirect: column nx is column 0) or ``nx + 1`` (pinhole). Lattice point
    (gx, gy) has index ``p = gy·gw + gx`` and sits at continuous pixel position
    ``(gx·finest_px + o, gy·finest_px + o)`` with ``o = sample_offset`` (0: pixel corners, the
    normal mode; ½: pixel centres, a verification mode in which a uniform max-level grid traces
    exactly the per-pixel renderer's rays).
    *Point arrays* (length gw·gh, valid where ``point_level ≥ 0``): ``point_level`` (int32, the
    level at which the point was traced, −1 never), ``fate`` (int32, geodesic fates), ``sky``
    (vec2: θ∞, φ∞ ∈ [0, 2π)), ``hit`` (vec4: disk r, φ ∈ [0, 2π), p_r, p_θ), ``consts`` (vec2:
    b, q), ``length`` (affine parameter), ``steps`` (int32), ``ham`` (relative |H|) — exactly the
    per-ray outputs of ``trace_kernel``, scattered to their lattice points.
    *Behind the disk* (``through``: only for a see-through disk, ``Disk.opacity`` < 1, [Z23]
    §4.2.5; else length 1, unused): ``behind_fate`` (int32), ``behind_sky`` (vec2),
    ``behind_hit`` (vec4): ``trace_kernel``'s behind outputs, what the ray meets after passing
    through its first disk hit (the same as fate, sky, hit where it misses the disk).
    *Block states* (int32, one array for all levels; level l's nbx_l × nby_l blocks, row-major,
    start at ``level_offset[l − min_level]``; nbx_l = nx >> (max_level − l)): ``ABSENT`` (−1,
    the parent is a leaf), ``LEAF`` (0), ``REFINED`` (1), ``REFINED_DISK_EDGE`` (2, refined by a
    disk-edge rule). Block (bx, by) of level l has corners at lattice (bx·k, by·k) … ((bx+1)·k,
    (by+1)·k), k = 2^(max_level − l); its children are blocks (2bx…2bx+1, 2by…2by+1) of l + 1.

Refinement ([VE21]; disk rules [Z23] §4.2.1, §4.2.3):
    corners of different fates → refine; all escaped → refine when bilinear interpolation of the
    block would misplace the sky by more than ``deform_bound`` (radians); all on the disk → refine
    when a corner's r lies within one block (the block's own extent in r) of r_in or r_out, or when
    interpolation would misplace the disk hit by more than ``disk_bound`` (units of M). Blocks
    refined by a disk-edge rule also refine their eight neighbours (the disk edge can cross a block
    none of whose corners sees it, [Z23] Fig. 4.8).
    The misplacement is estimated in a locally isometric chart of the interpolated values
    (``polar_chart``: x = θ∞, y = sin θ̄ · unwrapped φ∞; on the disk r and r̄ · φ), where bilinear
    interpolation of a smooth map c over a block of size h errs by at most h²/8 (|c_xx| + |c_yy|).
    Four corners cannot see c_xx, c_yy; a block's parent can: when a level is classified its
    parents' 3×3 points (their corners and the five points traced for this level) are on the
    lattice, and the second differences along their rows and columns are h²c_xx, h²c_yy at the
    child's own size (``parent_curvature``; a fate change among them refines). The corners' twist
    |c00 + c11 − c10 − c01| = h²|c_xy| (which bilinear interpolation reproduces, but which is
    h²|c''| for a conformal map) enters as /8 too; on the coarsest level, which has no parent, the
    twist alone stands in for the error. [VE21]'s diagonal-length difference is not used: it flags
    shear, which is affine and reproduced exactly by bilinear interpolation (near the hole, strong
    shear at 45° to the block axes refined large regions to the pixel level for nothing).
    A see-through disk: a block whose corners all see the disk is also judged by the same rules
    on its corners' behind values (fates, the sky or a second disk image behind), and refines if
    either judgement says so; elsewhere the behind values are the front ones.

Frame generation (one thread per pixel): find the finest block containing the pixel centre; group
the corners by fate and interpolate each group's values bilinearly (weights renormalised within
the group, φ unwrapped) — never across fates; the pixel's colour is the groups' colours weighted
by their bilinear coverage (at the disk or shadow edge of a max-level block this is a 2×2
supersample). The sky is integrated over the pixel footprint (its four corners mapped to the
celestial sphere), using the axis-aligned box in (φ∞, θ∞) with a summed-area table [Cro84] of the
texture weighted by solid angle, φ wrapping and boxes around a pole widened to the pole; the box
is at least one texel wide, where the box filter equals bilinear filtering.
A see-through disk: what lies behind it is interpolated in the same way from the behind values of
all four corners (they are continuous across the disk's edge), grouped by behind fate (the sky
behind with its own footprint, a second disk image point-sampled as the per-pixel renderer does),
and the disk's colour is blended over it with kernels/shading.disk_over.

Lensing magnification μ = Ω_pixel/Ω_footprint (capped at ``MAX_MAGNIFICATION`` where a footprint
collapses onto a caustic; flat-space solid angle of the pixel over the solid
angle its footprint covers on the sky, [Z23] §4.1.5) is an AOV and, with ``magnify_sky``, a factor
on the sky. It is off by default: radiance (surface brightness) is conserved along rays, so an
extended sky must not be rescaled, and a point source painted into the texture already receives
its magnification from the footprint average (flux F spread over Ω_footprint, seen in Ω_pixel:
F·μ). The factor belongs to stars rendered as points, not to a texture.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any, Callable

import numpy as np
import warp as wp

from . import camera as cam_mod
from .camera import look_direction
from .geodesic import DISK, ESCAPED, HORIZON, UNRESOLVED, wrap_2pi
from .render import RayBatch, RenderResult, Shader, Tracer, fate_stats, render_metadata
from .shading import (
    DiskShading,
    disk_over,
    disk_shade,
    sample_bilinear_wrap_u,
    sat_box_mean,
    thesis_area_magnification,
    weighted_summed_area_table,
)
from .scene import METHODS, RenderSettings, Scene, ValidationError, validate
from .variant import Variant, resolve_variant

# Block states.
ABSENT = wp.constant(-1)
LEAF = wp.constant(0)
REFINED = wp.constant(1)
REFINED_DISK_EDGE = wp.constant(2)

# Background sampling modes of frame generation.
BACKGROUND_MODES = {"footprint": 0, "point": 1}
FOOTPRINT = wp.constant(0)
POINT = wp.constant(1)

GRID_AOV_NAMES = (
    "fate", "sky.theta", "sky.phi", "disk.r", "disk.phi", "steps", "hamiltonian",
    "grid.level", "lensing.magnification", "disk.g", "disk.T",
)  # fmt: skip

DEFAULT_BOUND_PIXELS = 1.0  # default deformation bound, in pixels (see ``default_deform_bound``)
SKY_TEXTURE_HEIGHT = 1024  # texels over θ∞ ∈ [0, π] (the Shader's default)


def default_deform_bound(settings: RenderSettings) -> float:
    """``DEFAULT_BOUND_PIXELS`` pixel's angle (radians): π/H for 360° images, 2 tan(fov/2)/W for a
    pinhole. Measured at 1024×512 (thesis scene): 1 px gives 16× fewer rays than per-pixel at a mean
    sRGB error of 0.3/255, ½ px 9× at 0.25/255."""
    if settings.projection == "equirect":
        return DEFAULT_BOUND_PIXELS * math.pi / settings.height
    return DEFAULT_BOUND_PIXELS * 2.0 * math.tan(math.radians(settings.fov_deg) / 2.0) / settings.width


MAX_MAGNIFICATION = 1.0e4  # cap of μ where a pixel's sky footprint degenerates (module docstring)
MIN_LEVEL_DEPTH = 6  # default coarsest blocks: at most 2^6 = 64 pixels...
MAX_BLOCK_ANGLE = math.pi / 32  # ...and at most 5.6° across, so that small features (a distant
# hole's shadow spans ~10/r rad) are sampled by some corner of the coarsest level.


def default_levels(settings: RenderSettings) -> tuple[int, int]:
    """(min_level, max_level): one-pixel finest blocks; coarsest blocks of at most
    ``MIN_LEVEL_DEPTH`` levels above and ``MAX_BLOCK_ANGLE`` across, shallower where a 360° image's
    width is not a multiple of the block."""
    top = pixel_level(settings.height)
    if settings.projection == "equirect":
        pixel_angle = math.pi / settings.height
    else:
        pixel_angle = 2.0 * math.tan(math.radians(settings.fov_deg) / 2.0) / settings.width
    depth = MIN_LEVEL_DEPTH
    while depth > 0 and ((1 << depth) * pixel_angle > MAX_BLOCK_ANGLE or (
        settings.projection == "equirect" and settings.width % (1 << depth)
    )):
        depth -= 1
    return max(0, top - depth), top


def nearest_disk_distance(camera, r_in: float, r_out: float) -> float:
    """Flat-space distance (units of M) from the camera to the nearest point of the annulus
    r_in ≤ ρ ≤ r_out, z = 0, at least 1 M (a camera on the disk would otherwise ask for bound 0).

    The default disk bound is ``deform_bound`` × this: the sky bound seen from the camera as a
    length on the disk where the disk is closest. Thesis scene (r = 50, θ = 0.45π, disk 6–40):
    12.2 M; measured at 1024×512 with it, 29.7× fewer rays at a mean error of 0.27/255, against
    33.0× / 0.29 and 34.0× / 0.32 with half and all of the camera's r (50 M)."""
    rho = camera.r * math.sin(camera.theta)
    z = camera.r * math.cos(camera.theta)
    d_rho = max(0.0, r_in - rho, rho - r_out) if r_out > r_in else 0.0
    return max(1.0, math.hypot(z, d_rho))


def pixel_level(height: int) -> int:
    """The level whose blocks are single pixels: ⌈log₂ H⌉."""
    return max(0, int(math.ceil(math.log2(height)))) if height > 1 else 0


# ---------------------------------------------------------------------------------------------
# Device helpers


@wp.func
def wrap_pi(d: Any):
    """Signed angle difference mapped to [−π, π)."""
    two_pi = type(d)(2.0) * type(d)(wp.pi)  # a Python float expression would be float32
    return d - two_pi * wp.floor(d / two_pi + type(d)(0.5))


@wp.func
def polar_chart(v: Any, ref: Any, scale: Any):
    """(u, ψ, …) → (u, scale · ψ unwrapped next to ``ref``'s ψ): a locally isometric flat chart.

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
def chart_second_difference(
    fate: wp.array(dtype=wp.int32), values: wp.array(dtype=Any), g: int, p0: int, p1: int, p2: int, scale: Any,
):  # fmt: skip
    """|c(p0) − 2 c(p1) + c(p2)| in ``polar_chart`` for three lattice points a step h apart on a
    line (h²·|c''| along it); −1 unless all three have fate ``g``."""
    if fate[p0] != g or fate[p1] != g or fate[p2] != g:
        return type(scale)(-1.0)
    v1 = values[p1]
    return wp.length(
        polar_chart(values[p0], v1, scale) - type(scale)(2.0) * polar_chart(v1, v1, scale) + polar_chart(values[p2], v1, scale)
    )  # fmt: skip


@wp.func
def parent_curvature(
    fate: wp.array(dtype=wp.int32), values: wp.array(dtype=Any), g: int, gw: int, wrap: int,
    x0: int, y0: int, k: int, cx: int, cy: int, scale: Any,
):  # fmt: skip
    """|D_x| + |D_y| for child (cx, cy) ∈ {0, 1}² of a refined block whose 3×3 lattice points
    (corner (x0, y0), spacing k = the child's size h) are all traced: the larger second difference
    along the parent's two rows through the child (h²|c_xx|) plus the larger along its two
    columns (h²|c_yy|). −1 where one of those points has another fate (no estimate)."""
    x1 = lattice_x(x0 + k, gw, wrap)
    x2 = lattice_x(x0 + 2 * k, gw, wrap)
    zero = type(scale)(0.0)
    d_x = zero
    d_y = zero
    for j in range(cy, cy + 2):
        row = (y0 + j * k) * gw
        d = chart_second_difference(fate, values, g, row + x0, row + x1, row + x2, scale)
        if d < zero:
            return d
        d_x = wp.max(d_x, d)
    for i in range(cx, cx + 2):
        x = lattice_x(x0 + i * k, gw, wrap)
        d = chart_second_difference(fate, values, g, y0 * gw + x, (y0 + k) * gw + x, (y0 + 2 * k) * gw + x, scale)
        if d < zero:
            return d
        d_y = wp.max(d_y, d)
    return d_x + d_y


@wp.func
def interpolation_error(
    fate: wp.array(dtype=wp.int32), values: wp.array(dtype=Any), g: int, has_parent: int, gw: int, wrap: int,
    bx: int, by: int, k: int, p00: int, p10: int, p01: int, p11: int, scale: Any,
):  # fmt: skip
    """Bound on how far bilinear interpolation of block (bx, by) (size h = k lattice steps, all
    corners of fate ``g``) misplaces its values, in ``polar_chart`` lengths (module docstring).

    For smooth c the bilinear error is at most h²/8 (|c_xx| + |c_yy|) (at the centre), and
    h²|c_xy| / 8 for a holomorphic map (|c_xy| = |c_xx| there): max(|twist|, |D_x| + |D_y|) / 8
    with ``parent_curvature``. The coarsest level has no parent points; there the twist alone, not
    divided by 8, stands in for the curvature four corners cannot see. −1: unknown (refine).
    """
    twist = chart_twist(values[p00], values[p10], values[p01], values[p11], scale)
    if has_parent == 0:
        return twist
    d = parent_curvature(fate, values, g, gw, wrap, (bx // 2) * 2 * k, (by // 2) * 2 * k, k, bx % 2, by % 2, scale)
    if d < type(scale)(0.0):
        return d
    return wp.max(twist, d) * type(scale)(0.125)


@wp.func
def refine_state(
    f00: int, f10: int, f01: int, f11: int,
    h00: Any, h10: Any, h01: Any, h11: Any,
    error: Any, r_in: Any, r_out: Any, sky_bound: Any, disk_bound: Any,
):  # fmt: skip
    """Refinement decision for one block (module docstring; [VE21], [Z23] §4.2.1, §4.2.3);
    ``error``: ``interpolation_error`` of a block whose corners share one fate (−1: unknown)."""
    if f00 != f10 or f00 != f01 or f00 != f11:
        if f00 == DISK or f10 == DISK or f01 == DISK or f11 == DISK:
            return REFINED_DISK_EDGE  # some but not all on the disk
        return REFINED
    if f00 == ESCAPED:
        if error < type(error)(0.0) or error > sky_bound:
            return REFINED
        return LEAF
    if f00 == DISK:
        r_lo = wp.min(wp.min(h00[0], h10[0]), wp.min(h01[0], h11[0]))
        r_hi = wp.max(wp.max(h00[0], h10[0]), wp.max(h01[0], h11[0]))
        dr = r_hi - r_lo  # the block's extent in r: "one block"
        if r_lo - dr <= r_in or r_hi + dr >= r_out:
            return REFINED_DISK_EDGE
        if error < type(error)(0.0) or error > disk_bound:
            return REFINED
        return LEAF
    return LEAF  # all horizon or all unresolved: nothing to interpolate


@wp.func
def lattice_x(gx: int, gw: int, wrap: int):
    """Lattice column, wrapped for the 360° image (column nx is column 0)."""
    if wrap != 0:
        return gx % gw
    return gx


# ---------------------------------------------------------------------------------------------
# Grid construction kernels


@wp.func
def classify_block(
    fate: wp.array(dtype=wp.int32), sky: wp.array(dtype=Any), hit: wp.array(dtype=Any), has_parent: int,
    gw: int, wrap: int, bx: int, by: int, k: int, p00: int, p10: int, p01: int, p11: int,
    r_in: Any, r_out: Any, sky_bound: Any, disk_bound: Any,
):  # fmt: skip
    """``refine_state`` of block (bx, by) (corners p00 … p11) from the point values ``fate``,
    ``sky``, ``hit``: the grid's own or those behind a see-through disk."""
    f00 = fate[p00]
    f10 = fate[p10]
    f01 = fate[p01]
    f11 = fate[p11]
    quarter = type(sky_bound)(0.25)
    error = type(sky_bound)(0.0)
    if f00 == f10 and f00 == f01 and f00 == f11:
        if f00 == ESCAPED:
            sin_t = wp.sin((sky[p00][0] + sky[p10][0] + sky[p01][0] + sky[p11][0]) * quarter)
            error = interpolation_error(fate, sky, ESCAPED, has_parent, gw, wrap, bx, by, k, p00, p10, p01, p11, sin_t)
        elif f00 == DISK:
            r_bar = (hit[p00][0] + hit[p10][0] + hit[p01][0] + hit[p11][0]) * quarter
            error = interpolation_error(fate, hit, DISK, has_parent, gw, wrap, bx, by, k, p00, p10, p01, p11, r_bar)
    return refine_state(
        f00, f10, f01, f11, hit[p00], hit[p10], hit[p01], hit[p11], error, r_in, r_out, sky_bound, disk_bound
    )  # fmt: skip


@wp.kernel
def classify_kernel(
    nbx: int,
    k: int,
    gw: int,
    wrap: int,
    has_parent: int,
    is_last: int,
    parent_state: wp.array(dtype=wp.int32),
    fate: wp.array(dtype=wp.int32),
    sky: wp.array(dtype=Any),
    hit: wp.array(dtype=Any),
    r_in: Any,
    r_out: Any,
    sky_bound: Any,
    disk_bound: Any,
    state: wp.array(dtype=wp.int32),
):
    """State of every block of one level (``ABSENT`` where the parent is a leaf)."""
    t = wp.tid()
    bx = t % nbx
    by = t // nbx
    if has_parent != 0:
        if parent_state[(by // 2) * (nbx // 2) + bx // 2] <= LEAF:
            state[t] = ABSENT
            return
    if is_last != 0:
        state[t] = LEAF
        return
    x0 = bx * k
    x1 = lattice_x(x0 + k, gw, wrap)
    r0 = by * k * gw
    r1 = (by + 1) * k * gw
    state[t] = classify_block(
        fate, sky, hit, has_parent, gw, wrap, bx, by, k, r0 + x0, r0 + x1, r1 + x0, r1 + x1, r_in, r_out, sky_bound, disk_bound
    )  # fmt: skip


@wp.kernel
def classify_behind_kernel(
    nbx: int,
    k: int,
    gw: int,
    wrap: int,
    has_parent: int,
    fate: wp.array(dtype=wp.int32),
    behind_fate: wp.array(dtype=wp.int32),
    behind_sky: wp.array(dtype=Any),
    behind_hit: wp.array(dtype=Any),
    r_in: Any,
    r_out: Any,
    sky_bound: Any,
    disk_bound: Any,
    state: wp.array(dtype=wp.int32),
):
    """See-through disk: refine a block of one level (after ``classify_kernel``, not on the last
    level) whose corners all see the disk if its corners' behind values call for it (module
    docstring). Elsewhere the behind values equal the front ones (or the block already refines
    by a disk-edge rule), so the front decision stands."""
    t = wp.tid()
    s = state[t]
    if s == ABSENT or s == REFINED_DISK_EDGE:
        return
    bx = t % nbx
    by = t // nbx
    x0 = bx * k
    x1 = lattice_x(x0 + k, gw, wrap)
    r0 = by * k * gw
    r1 = (by + 1) * k * gw
    p00 = r0 + x0
    p10 = r0 + x1
    p01 = r1 + x0
    p11 = r1 + x1
    if fate[p00] != DISK or fate[p10] != DISK or fate[p01] != DISK or fate[p11] != DISK:
        return
    s_behind = classify_block(
        behind_fate, behind_sky, behind_hit, has_parent, gw, wrap, bx, by, k, p00, p10, p01, p11,
        r_in, r_out, sky_bound, disk_bound,
    )  # fmt: skip
    state[t] = wp.max(s, s_behind)  # LEAF < REFINED < REFINED_DISK_EDGE


@wp.kernel
def dilate_disk_edge_kernel(nbx: int, nby: int, wrap: int, state: wp.array(dtype=wp.int32)):
    """Refine leaves next to a block refined by a disk-edge rule ([Z23] §4.2.3)."""
    t = wp.tid()
    if state[t] != LEAF:
        return
    bx = t % nbx
    by = t // nbx
    for dy in range(-1, 2):
        for dx in range(-1, 2):
            x = bx + dx
            y = by + dy
            if wrap != 0:
                x = (x + nbx) % nbx
            if x >= 0 and x < nbx and y >= 0 and y < nby:
                if state[y * nbx + x] == REFINED_DISK_EDGE:
                    state[t] = REFINED  # not REFINED_DISK_EDGE: the dilation does not cascade
                    return


@wp.func
def mark_point(need: wp.array(dtype=wp.int32), ncx: int, wrap: int, cx: int, cy: int):
    x = cx
    if wrap != 0:
        x = cx % ncx
    need[cy * ncx + x] = 1  # concurrent writes of the same value: benign


@wp.kernel
def mark_children_kernel(nbx: int, ncx: int, wrap: int, state: wp.array(dtype=wp.int32), need: wp.array(dtype=wp.int32)):
    """Flag the five new points of each refined block (candidate space of the next level)."""
    t = wp.tid()
    if state[t] < REFINED:
        return
    cx = 2 * (t % nbx)
    cy = 2 * (t // nbx)
    mark_point(need, ncx, wrap, cx + 1, cy)
    mark_point(need, ncx, wrap, cx, cy + 1)
    mark_point(need, ncx, wrap, cx + 1, cy + 1)
    mark_point(need, ncx, wrap, cx + 2, cy + 1)
    mark_point(need, ncx, wrap, cx + 1, cy + 2)


@wp.kernel
def count_kernel(n: int, need: wp.array(dtype=wp.int32), offs: wp.array(dtype=wp.int32), count: wp.array(dtype=wp.int32)):
    count[0] = offs[n - 1] + need[n - 1]


@wp.kernel
def compact_kernel(
    ncx: int,
    k: int,
    gw: int,
    finest_px: Any,
    offset: Any,
    width: Any,
    height: Any,
    projection: int,
    tan_half_fov: Any,
    need: wp.array(dtype=wp.int32),
    offs: wp.array(dtype=wp.int32),
    todo: wp.array(dtype=wp.int32),
    looks: wp.array(dtype=Any),
):
    """Write the lattice index and the look direction of every flagged point to its slot."""
    c = wp.tid()
    if need[c] == 0:
        return
    gx = (c % ncx) * k
    gy = (c // ncx) * k
    slot = offs[c]
    todo[slot] = gy * gw + gx
    x = type(offset)(float(gx)) * finest_px + offset
    y = type(offset)(float(gy)) * finest_px + offset
    looks[slot] = look_direction(x, y, width, height, projection, tan_half_fov)


@wp.kernel
def scatter_kernel(
    level: int,
    todo: wp.array(dtype=wp.int32),
    b_fate: wp.array(dtype=wp.int32),
    b_steps: wp.array(dtype=wp.int32),
    b_sky: wp.array(dtype=Any),
    b_hit: wp.array(dtype=Any),
    b_consts: wp.array(dtype=Any),
    b_length: wp.array(dtype=Any),
    b_ham: wp.array(dtype=Any),
    point_level: wp.array(dtype=wp.int32),
    fate: wp.array(dtype=wp.int32),
    steps: wp.array(dtype=wp.int32),
    sky: wp.array(dtype=Any),
    hit: wp.array(dtype=Any),
    consts: wp.array(dtype=Any),
    length: wp.array(dtype=Any),
    ham: wp.array(dtype=Any),
):
    """Store the traced batch at its lattice points."""
    i = wp.tid()
    p = todo[i]
    point_level[p] = level
    fate[p] = b_fate[i]
    steps[p] = b_steps[i]
    sky[p] = b_sky[i]
    hit[p] = b_hit[i]
    consts[p] = b_consts[i]
    length[p] = b_length[i]
    ham[p] = b_ham[i]


@wp.kernel
def scatter_behind_kernel(
    todo: wp.array(dtype=wp.int32),
    b_fate: wp.array(dtype=wp.int32),
    b_sky: wp.array(dtype=Any),
    b_hit: wp.array(dtype=Any),
    fate: wp.array(dtype=wp.int32),
    sky: wp.array(dtype=Any),
    hit: wp.array(dtype=Any),
):
    """Store a see-through batch's behind values at its lattice points."""
    i = wp.tid()
    p = todo[i]
    fate[p] = b_fate[i]
    sky[p] = b_sky[i]
    hit[p] = b_hit[i]


# ---------------------------------------------------------------------------------------------
# Frame generation helpers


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
def pixel_corner(q: int, xi: Any, yj: Any, offset: Any, finest_px: Any, bx0: Any, by0: Any, kf: Any):
    """Corner q (0..3, x fastest) of the pixel with top-left corner (xi, yj): its position and
    its bilinear weights within the leaf block at (bx0, by0) of ``kf`` finest cells."""
    zero = type(offset)(0.0)
    one = type(offset)(1.0)
    ex = xi + type(offset)(float(q % 2))
    ey = yj + type(offset)(float(q // 2))
    w = bilinear_weights(
        wp.clamp(((ex - offset) / finest_px - bx0) / kf, zero, one),
        wp.clamp(((ey - offset) / finest_px - by0) / kf, zero, one),
    )
    return ex, ey, w


@wp.func
def group_weights(w: Any, f0: int, f1: int, f2: int, f3: int, g: int):
    """Bilinear weights restricted to the corners of fate ``g``."""
    zero = type(w[0])(0.0)
    return wp.vector(
        wp.where(f0 == g, w[0], zero), wp.where(f1 == g, w[1], zero),
        wp.where(f2 == g, w[2], zero), wp.where(f3 == g, w[3], zero),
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
def sky_unit(th: wp.float64, ph: wp.float64):
    st = wp.sin(th)
    return wp.vec3d(st * wp.cos(ph), st * wp.sin(ph), wp.cos(th))


@wp.func
def triangle_solid_angle(a: wp.vec3d, b: wp.vec3d, c: wp.vec3d):
    """Signed solid angle of the spherical triangle abc (unit vectors).

    Van Oosterom & Strackee, IEEE Trans. Biomed. Eng. 30, 125 (1983):
    tan(Ω/2) = a·(b × c) / (1 + a·b + b·c + c·a); the triple product from differences for accuracy
    on pixel-sized triangles.
    """
    one = wp.float64(1.0)
    num = wp.dot(a, wp.cross(b - a, c - a))
    den = one + wp.dot(a, b) + wp.dot(b, c) + wp.dot(c, a)
    return wp.float64(2.0) * wp.atan2(num, den)


@wp.func
def quad_solid_angle(a: wp.vec3d, b: wp.vec3d, c: wp.vec3d, d: wp.vec3d):
    """|Ω| of the spherical quadrilateral a b c d (in order)."""
    return wp.abs(triangle_solid_angle(a, b, c) + triangle_solid_angle(a, c, d))


sky_box_mean = sat_box_mean  # solid-angle-weighted box mean of the sky SAT (kernels/shading.py, [Cro84])


@wp.func
def widen(lo: wp.float64, hi: wp.float64, min_width: wp.float64):
    """Grow [lo, hi] symmetrically to at least ``min_width``."""
    half = wp.float64(0.5)
    if hi - lo < min_width:
        mid = half * (lo + hi)
        return mid - half * min_width, mid + half * min_width
    return lo, hi


@wp.func
def sky_footprint_color(
    sat: wp.array2d(dtype=wp.vec4d),
    t0: wp.float64, t1: wp.float64, t2: wp.float64, t3: wp.float64,
    p0: wp.float64, p1: wp.float64, p2: wp.float64, p3: wp.float64,
):  # fmt: skip
    """Mean sky over the bounding box of the footprint (corners 00, 10, 01, 11 on the sky).

    φ is unwrapped around corner 00; a footprint winding around a pole (total φ turn ≈ ±2π along
    its boundary) is widened to the full φ range and to the pole. The box is at least one texel
    in each direction (the box filter of one texel is bilinear interpolation).
    """
    one = wp.float64(1.0)
    pi = wp.float64(wp.pi)
    two_pi = wp.float64(2.0 * wp.pi)
    wt = wp.float64(float(sat.shape[1] - 1))
    ht = wp.float64(float(sat.shape[0] - 1))
    q1 = p0 + wrap_pi(p1 - p0)
    q2 = p0 + wrap_pi(p2 - p0)
    q3 = p0 + wrap_pi(p3 - p0)
    turn = wrap_pi(p1 - p0) + wrap_pi(p3 - p1) + wrap_pi(p2 - p3) + wrap_pi(p0 - p2)  # 00→10→11→01→00
    th_lo = wp.min(wp.min(t0, t1), wp.min(t2, t3))
    th_hi = wp.max(wp.max(t0, t1), wp.max(t2, t3))
    ph_lo = wp.min(wp.min(p0, q1), wp.min(q2, q3))
    ph_hi = wp.max(wp.max(p0, q1), wp.max(q2, q3))
    if wp.abs(turn) > pi:
        ph_lo = wp.float64(0.0)
        ph_hi = two_pi
        if th_lo + th_hi < pi:
            th_lo = wp.float64(0.0)
        else:
            th_hi = pi
    u0, u1 = widen(ph_lo / two_pi * wt, ph_hi / two_pi * wt, one)
    v0, v1 = widen(th_lo / pi * ht, th_hi / pi * ht, one)
    return sky_box_mean(sat, u0, wp.min(u1, u0 + wt), wp.max(v0, wp.float64(0.0)), wp.min(v1, ht))


@wp.func
def find_leaf(
    cx: int, cy: int, nx: int, min_level: int, max_level: int,
    state: wp.array(dtype=wp.int32), level_offset: wp.array(dtype=wp.int32),
):  # fmt: skip
    """Finest existing block containing finest block (cx, cy): its level."""
    level = min_level
    while level < max_level:
        sh = max_level - level
        if state[level_offset[level - min_level] + (cy >> sh) * (nx >> sh) + (cx >> sh)] <= LEAF:
            break
        level += 1
    return level


@wp.func
def weighted_mean4(w: Any, v0: Any, v1: Any, v2: Any, v3: Any):
    """Σ wᵢ vᵢ / Σ wᵢ of four scalars."""
    return (w[0] * v0 + w[1] * v1 + w[2] * v2 + w[3] * v3) / (w[0] + w[1] + w[2] + w[3])


@wp.func
def disk_color_at(
    ds: DiskShading, w_disk: Any, hc: Any, f0: int, f1: int, f2: int, f3: int,
    h0: Any, h1: Any, h2: Any, h3: Any, b: wp.float64, length: wp.float64,
    xi: Any, yj: Any, offset: Any, finest_px: Any, bx0: Any, by0: Any, kf: Any,
    w_f: Any, h_f: Any, projection: int, tan_half_fov: Any,
):  # fmt: skip
    """The disk's colour, g, gT and thesis lensing factor μ at the pixel (kernels/shading.disk_shade,
    the per-pixel renderer's model): the hit interpolated at the pixel centre (``hc``) and at the
    pixel's four corners (the footprint on the disk: the (r, φ) box for the texture filter, [Z23]
    §4.2.4, and its area for the thesis' lensing factor μ, §4.1.5, 1 without that option), each
    from the block's disk corners."""
    zero = type(offset)(0.0)
    one = type(offset)(1.0)
    pi = wp.float64(wp.pi)
    r_c = wp.float64(hc[0])
    ph_c = wp.float64(hc[1])
    r_lo = r_c
    r_hi = r_c
    d_lo = wp.float64(0.0)
    d_hi = wp.float64(0.0)
    xs = wp.vec4d(0.0, 0.0, 0.0, 0.0)
    ys = wp.vec4d(0.0, 0.0, 0.0, 0.0)
    a_pix = wp.vec3d(0.0, 0.0, 0.0)
    b_pix = wp.vec3d(0.0, 0.0, 0.0)
    c_pix = wp.vec3d(0.0, 0.0, 0.0)
    d_pix = wp.vec3d(0.0, 0.0, 0.0)
    for q in range(4):
        ex, ey, wq = pixel_corner(q, xi, yj, offset, finest_px, bx0, by0, kf)
        wq_disk = group_weights(wq, f0, f1, f2, f3, DISK)
        hq = hc
        if wq_disk[0] + wq_disk[1] + wq_disk[2] + wq_disk[3] > zero:
            hq = interp_hit(wq_disk, h0, h1, h2, h3)
        rq = wp.float64(hq[0])
        dq = wrap_2pi(wp.float64(hq[1]) - ph_c + pi) - pi
        r_lo = wp.min(r_lo, rq)
        r_hi = wp.max(r_hi, rq)
        d_lo = wp.min(d_lo, dq)
        d_hi = wp.max(d_hi, dq)
        xs[q] = rq * wp.cos(ph_c + dq)
        ys[q] = rq * wp.sin(ph_c + dq)
        look = look_direction(ex, ey, w_f, h_f, projection, tan_half_fov)
        lv = wp.vec3d(wp.float64(look[0]), wp.float64(look[1]), wp.float64(look[2]))
        if q == 0:
            a_pix = lv
        elif q == 1:
            b_pix = lv
        elif q == 2:
            d_pix = lv  # corner 01 follows 11 around the quad
        else:
            c_pix = lv
    mu = wp.float64(1.0)
    if ds.lensing == 1:
        # shoelace area of the corner quad 00 → 10 → 11 → 01 on the disk plane
        area = wp.float64(0.5) * wp.abs(
            xs[0] * ys[1] - xs[1] * ys[0] + xs[1] * ys[3] - xs[3] * ys[1]
            + xs[3] * ys[2] - xs[2] * ys[3] + xs[2] * ys[0] - xs[0] * ys[2]
        )  # fmt: skip
        if area > wp.float64(0.0):
            omega_pix = quad_solid_angle(a_pix, b_pix, c_pix, d_pix)
            mu = thesis_area_magnification(area, omega_pix, length, r_c, ds.a, b, wp.float64(hc[3]))
    half = wp.float64(0.5)
    c, g, T = disk_shade(ds, r_c, ph_c, wp.float64(hc[2]), b, half * (r_hi - r_lo), half * (d_hi - d_lo), mu)
    return c, g, T, mu


@wp.func
def sky_color_at(
    sky_tex: wp.array2d(dtype=wp.vec3f), sky_sat: wp.array2d(dtype=wp.vec4d), background: int, magnify_sky: int,
    w_esc: Any, f0: int, f1: int, f2: int, f3: int, s0: Any, s1: Any, s2: Any, s3: Any,
    xi: Any, yj: Any, offset: Any, finest_px: Any, bx0: Any, by0: Any, kf: Any,
    w_f: Any, h_f: Any, projection: int, tan_half_fov: Any,
):  # fmt: skip
    """The sky at the pixel from the block's escaped corners (fates f, sky values s; ``w_esc``:
    the pixel centre's bilinear weights restricted to them, not all 0): (θ∞, φ∞) at the centre,
    the colour (footprint box of the pixel's four corners, each interpolated from the escaped
    corners, or bilinear at the centre with ``background`` POINT; × μ with ``magnify_sky``) and
    the lensing magnification μ = Ω_pixel/Ω_footprint (module docstring)."""
    zero = type(offset)(0.0)
    one = type(offset)(1.0)
    s_c = interp_sky(w_esc, s0, s1, s2, s3)
    th = s_c[0]
    ph = s_c[1]
    # Footprint: the pixel's corners, each interpolated from the escaped corners.
    ts = wp.vector(zero, zero, zero, zero)
    ps = wp.vector(zero, zero, zero, zero)
    a_pix = wp.vec3d(0.0, 0.0, 0.0)
    b_pix = wp.vec3d(0.0, 0.0, 0.0)
    c_pix = wp.vec3d(0.0, 0.0, 0.0)
    d_pix = wp.vec3d(0.0, 0.0, 0.0)
    for q in range(4):
        ex, ey, wq = pixel_corner(q, xi, yj, offset, finest_px, bx0, by0, kf)
        wq_esc = group_weights(wq, f0, f1, f2, f3, ESCAPED)
        sq = s_c
        if wq_esc[0] + wq_esc[1] + wq_esc[2] + wq_esc[3] > zero:
            sq = interp_sky(wq_esc, s0, s1, s2, s3)
        ts[q] = sq[0]
        ps[q] = sq[1]
        look = look_direction(ex, ey, w_f, h_f, projection, tan_half_fov)
        lv = wp.vec3d(wp.float64(look[0]), wp.float64(look[1]), wp.float64(look[2]))
        if q == 0:
            a_pix = lv
        elif q == 1:
            b_pix = lv
        elif q == 2:
            d_pix = lv  # corner 01 follows 11 around the quad
        else:
            c_pix = lv
    t0 = wp.float64(ts[0])
    t1 = wp.float64(ts[1])
    t2 = wp.float64(ts[2])
    t3 = wp.float64(ts[3])
    q0 = wp.float64(ps[0])
    q1 = wp.float64(ps[1])
    q2 = wp.float64(ps[2])
    q3 = wp.float64(ps[3])
    omega_pix = quad_solid_angle(a_pix, b_pix, c_pix, d_pix)
    omega_sky = quad_solid_angle(sky_unit(t0, q0), sky_unit(t1, q1), sky_unit(t3, q3), sky_unit(t2, q2))
    # A footprint that collapses (corners on a fold caustic, or all on one point) has no area to
    # divide by; the pixel-averaged magnification stays finite there, so μ is capped (documented).
    mag = float(wp.min(omega_pix / wp.max(omega_sky, wp.float64(1.0e-300)), wp.float64(MAX_MAGNIFICATION)))
    c_sky = wp.vec3f(0.0, 0.0, 0.0)
    if background == POINT:
        c_sky = sample_bilinear_wrap_u(sky_tex, float(ph) / (2.0 * wp.pi), float(th) / wp.pi)
    else:
        c_sky = sky_footprint_color(sky_sat, t0, t1, t2, t3, q0, q1, q2, q3)
    if magnify_sky != 0:
        c_sky = c_sky * mag
    return th, ph, c_sky, mag


@wp.func
def behind_color_at(
    ds: DiskShading, sky_tex: wp.array2d(dtype=wp.vec3f), sky_sat: wp.array2d(dtype=wp.vec4d),
    background: int, magnify_sky: int, w: Any, f0: int, f1: int, f2: int, f3: int,
    s0: Any, s1: Any, s2: Any, s3: Any, h0: Any, h1: Any, h2: Any, h3: Any,
    b0: Any, b1: Any, b2: Any, b3: Any, mu: wp.float64,
    xi: Any, yj: Any, offset: Any, finest_px: Any, bx0: Any, by0: Any, kf: Any,
    w_f: Any, h_f: Any, projection: int, tan_half_fov: Any,
):  # fmt: skip
    """What lies behind a see-through disk at the pixel, from the block corners' behind values
    (fates f, sky s, hits h, photon b) grouped by fate with the pixel's bilinear weights ``w``,
    each group's colour weighted by its coverage: the sky as ``sky_color_at`` does it, a second
    disk image point-sampled with the front hit's μ (as the per-pixel renderer), black shadow."""
    zero = type(offset)(0.0)
    w_esc = group_weights(w, f0, f1, f2, f3, ESCAPED)
    w_disk = group_weights(w, f0, f1, f2, f3, DISK)
    c_esc = w_esc[0] + w_esc[1] + w_esc[2] + w_esc[3]
    c_disk = w_disk[0] + w_disk[1] + w_disk[2] + w_disk[3]
    color = wp.vec3f(0.0, 0.0, 0.0)
    if c_esc > zero:
        th, ph, c_sky, mag = sky_color_at(
            sky_tex, sky_sat, background, magnify_sky, w_esc, f0, f1, f2, f3, s0, s1, s2, s3,
            xi, yj, offset, finest_px, bx0, by0, kf, w_f, h_f, projection, tan_half_fov,
        )  # fmt: skip
        color = color + float(c_esc) * c_sky
    if c_disk > zero:
        hb = interp_hit(w_disk, h0, h1, h2, h3)
        bb = weighted_mean4(w_disk, b0, b1, b2, b3)
        d0 = wp.float64(0.0)
        c_d, g_b, T_b = disk_shade(ds, wp.float64(hb[0]), wp.float64(hb[1]), wp.float64(hb[2]), wp.float64(bb), d0, d0, mu)
        color = color + float(c_disk) * c_d
    return color


@wp.kernel
def frame_kernel(
    width: int,
    height: int,
    projection: int,
    tan_half_fov: Any,
    nx: int,
    ny: int,
    gw: int,
    wrap: int,
    min_level: int,
    max_level: int,
    finest_px: Any,
    offset: Any,
    state: wp.array(dtype=wp.int32),
    level_offset: wp.array(dtype=wp.int32),
    fate: wp.array(dtype=wp.int32),
    sky: wp.array(dtype=Any),
    hit: wp.array(dtype=Any),
    steps: wp.array(dtype=wp.int32),
    ham: wp.array(dtype=Any),
    consts: wp.array(dtype=Any),
    length: wp.array(dtype=Any),
    sky_tex: wp.array2d(dtype=wp.vec3f),
    sky_sat: wp.array2d(dtype=wp.vec4d),
    background: int,
    magnify_sky: int,
    ds: DiskShading,
    through: int,
    behind_fate: wp.array(dtype=wp.int32),
    behind_sky: wp.array(dtype=Any),
    behind_hit: wp.array(dtype=Any),
    rgba: wp.array(dtype=wp.vec4f),
    aov: wp.array2d(dtype=wp.float32),
):
    """One pixel from the grid (module docstring). ``aov`` rows follow ``GRID_AOV_NAMES``.
    ``through`` ≠ 0: a see-through disk, blended over the ``behind_*`` point values."""
    t = wp.tid()
    i = t % width
    j = t // width
    zero = type(offset)(0.0)
    one = type(offset)(1.0)
    half = type(offset)(0.5)
    w_f = type(offset)(float(width))
    h_f = type(offset)(float(height))
    xi = type(offset)(float(i))
    yj = type(offset)(float(j))
    # Pixel centre in lattice units, its finest block and its leaf block.
    uc = (xi + half - offset) / finest_px
    vc = (yj + half - offset) / finest_px
    cx = wp.clamp(int(wp.floor(uc)), 0, nx - 1)
    cy = wp.clamp(int(wp.floor(vc)), 0, ny - 1)
    level = find_leaf(cx, cy, nx, min_level, max_level, state, level_offset)
    sh = max_level - level
    k = 1 << sh
    gx0 = (cx >> sh) * k
    gy0 = (cy >> sh) * k
    gx1 = lattice_x(gx0 + k, gw, wrap)
    p0 = gy0 * gw + gx0
    p1 = gy0 * gw + gx1
    p2 = (gy0 + k) * gw + gx0
    p3 = (gy0 + k) * gw + gx1
    kf = type(offset)(float(k))
    bx0 = type(offset)(float(gx0))
    by0 = type(offset)(float(gy0))
    f0 = fate[p0]
    f1 = fate[p1]
    f2 = fate[p2]
    f3 = fate[p3]
    w = bilinear_weights(wp.clamp((uc - bx0) / kf, zero, one), wp.clamp((vc - by0) / kf, zero, one))
    w_esc = group_weights(w, f0, f1, f2, f3, ESCAPED)
    w_disk = group_weights(w, f0, f1, f2, f3, DISK)
    w_hor = group_weights(w, f0, f1, f2, f3, HORIZON)
    w_unr = group_weights(w, f0, f1, f2, f3, UNRESOLVED)
    c_esc = w_esc[0] + w_esc[1] + w_esc[2] + w_esc[3]
    c_disk = w_disk[0] + w_disk[1] + w_disk[2] + w_disk[3]
    coverage = wp.vector(c_esc, w_hor[0] + w_hor[1] + w_hor[2] + w_hor[3], c_disk, w_unr[0] + w_unr[1] + w_unr[2] + w_unr[3])
    dominant = argmax4(coverage)  # fates are 0..3, the coverage index is the fate
    color = wp.vec3f(0.0, 0.0, 0.0)
    th = zero
    ph = zero
    mag = float(0.0)
    if c_esc > zero:
        th, ph, c_sky, mag = sky_color_at(
            sky_tex, sky_sat, background, magnify_sky, w_esc, f0, f1, f2, f3, sky[p0], sky[p1], sky[p2], sky[p3],
            xi, yj, offset, finest_px, bx0, by0, kf, w_f, h_f, projection, tan_half_fov,
        )  # fmt: skip
        color = color + float(c_esc) * c_sky
    dr = zero
    dphi = zero
    g_disk = float(0.0)
    T_disk = float(0.0)
    if c_disk > zero:
        hc = interp_hit(w_disk, hit[p0], hit[p1], hit[p2], hit[p3])
        dr = hc[0]
        dphi = hc[1]
        b_c = weighted_mean4(w_disk, consts[p0][0], consts[p1][0], consts[p2][0], consts[p3][0])
        l_c = weighted_mean4(w_disk, length[p0], length[p1], length[p2], length[p3])
        c_d, g_disk, T_disk, mu = disk_color_at(
            ds, w_disk, hc, f0, f1, f2, f3, hit[p0], hit[p1], hit[p2], hit[p3], wp.float64(b_c), wp.float64(l_c),
            xi, yj, offset, finest_px, bx0, by0, kf, w_f, h_f, projection, tan_half_fov,
        )  # fmt: skip
        if through != 0:
            c_b = behind_color_at(
                ds, sky_tex, sky_sat, background, magnify_sky, w,
                behind_fate[p0], behind_fate[p1], behind_fate[p2], behind_fate[p3],
                behind_sky[p0], behind_sky[p1], behind_sky[p2], behind_sky[p3],
                behind_hit[p0], behind_hit[p1], behind_hit[p2], behind_hit[p3],
                consts[p0][0], consts[p1][0], consts[p2][0], consts[p3][0], mu,
                xi, yj, offset, finest_px, bx0, by0, kf, w_f, h_f, projection, tan_half_fov,
            )  # fmt: skip
            c_d = disk_over(ds, c_d, c_b)  # [Z23] §4.2.5, the per-pixel renderer's blend
        color = color + float(c_disk) * c_d
    rgba[t] = wp.vec4f(color[0], color[1], color[2], 1.0)
    aov[0, t] = float(dominant)
    if dominant == ESCAPED:
        aov[1, t] = float(th)
        aov[2, t] = float(ph)
    if dominant == DISK:
        aov[3, t] = float(dr)
        aov[4, t] = float(dphi)
        aov[9, t] = g_disk
        aov[10, t] = T_disk
    aov[5, t] = float(w[0]) * float(steps[p0]) + float(w[1]) * float(steps[p1]) + float(w[2]) * float(steps[p2]) + float(w[3]) * float(steps[p3])
    aov[6, t] = float(w[0] * ham[p0] + w[1] * ham[p1] + w[2] * ham[p2] + w[3] * ham[p3])
    aov[7, t] = float(level)
    aov[8, t] = mag


@wp.kernel
def grid_image_kernel(
    point_level: wp.array(dtype=wp.int32),
    fate: wp.array(dtype=wp.int32),
    sky: wp.array(dtype=Any),
    hit: wp.array(dtype=Any),
    r_in: float,
    r_out: float,
    img: wp.array(dtype=wp.vec3f),
):
    """[Z23] §4.2.3 grid image: black unsampled, red horizon, magenta unresolved; escaped
    (0, φ∞/2π, θ∞/π) as [Z23] Fig. 3.1; disk (½, (r − r_in)/(r_out − r_in), φ/2π)."""
    p = wp.tid()
    c = wp.vec3f(0.0, 0.0, 0.0)
    if point_level[p] >= 0:
        f = fate[p]
        if f == ESCAPED:
            c = wp.vec3f(0.0, float(sky[p][1]) / (2.0 * wp.pi), float(sky[p][0]) / wp.pi)
        elif f == HORIZON:
            c = wp.vec3f(1.0, 0.0, 0.0)
        elif f == DISK:
            c = wp.vec3f(0.5, (float(hit[p][0]) - r_in) / (r_out - r_in), float(hit[p][1]) / (2.0 * wp.pi))
        else:
            c = wp.vec3f(1.0, 0.0, 1.0)
    img[p] = c


for _T, _V2, _V3, _V4 in ((wp.float32, wp.vec2f, wp.vec3f, wp.vec4f), (wp.float64, wp.vec2d, wp.vec3d, wp.vec4d)):
    wp.overload(
        classify_kernel,
        {"sky": wp.array(dtype=_V2), "hit": wp.array(dtype=_V4), "r_in": _T, "r_out": _T, "sky_bound": _T, "disk_bound": _T},
    )
    wp.overload(
        classify_behind_kernel,
        {
            "behind_sky": wp.array(dtype=_V2), "behind_hit": wp.array(dtype=_V4), "r_in": _T, "r_out": _T,
            "sky_bound": _T, "disk_bound": _T,
        },
    )  # fmt: skip
    wp.overload(scatter_behind_kernel, {"b_sky": wp.array(dtype=_V2), "b_hit": wp.array(dtype=_V4), "sky": wp.array(dtype=_V2), "hit": wp.array(dtype=_V4)})
    wp.overload(
        compact_kernel,
        {"finest_px": _T, "offset": _T, "width": _T, "height": _T, "tan_half_fov": _T, "looks": wp.array(dtype=_V3)},
    )
    wp.overload(
        scatter_kernel,
        {
            "b_sky": wp.array(dtype=_V2), "b_hit": wp.array(dtype=_V4), "b_consts": wp.array(dtype=_V2),
            "b_length": wp.array(dtype=_T), "b_ham": wp.array(dtype=_T), "sky": wp.array(dtype=_V2),
            "hit": wp.array(dtype=_V4), "consts": wp.array(dtype=_V2), "length": wp.array(dtype=_T),
            "ham": wp.array(dtype=_T),
        },
    )  # fmt: skip
    wp.overload(
        frame_kernel,
        {
            "tan_half_fov": _T, "finest_px": _T, "offset": _T, "sky": wp.array(dtype=_V2),
            "hit": wp.array(dtype=_V4), "ham": wp.array(dtype=_T), "consts": wp.array(dtype=_V2),
            "length": wp.array(dtype=_T), "behind_sky": wp.array(dtype=_V2), "behind_hit": wp.array(dtype=_V4),
        },
    )  # fmt: skip
    wp.overload(grid_image_kernel, {"sky": wp.array(dtype=_V2), "hit": wp.array(dtype=_V4)})


# ---------------------------------------------------------------------------------------------
# Host classes


def check_levels(settings: RenderSettings, min_level: int, max_level: int) -> None:
    """Raise ValidationError unless the levels fit the image (module docstring, 'Levels')."""
    for name, v in (("min_level", min_level), ("max_level", max_level)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            raise ValidationError(f"{name} must be an integer, got {v!r}")
    top = pixel_level(settings.height)
    if not 0 <= min_level <= max_level <= top:
        raise ValidationError(
            f"grid levels must satisfy 0 <= min_level <= max_level <= {top} (level {top} = one-pixel "
            f"blocks for height {settings.height}), got min_level={min_level}, max_level={max_level}"
        )
    block = 1 << (top - min_level)
    if settings.projection == "equirect" and settings.width % block != 0:
        raise ValidationError(
            f"360° width {settings.width} must be a multiple of the coarsest grid block ({block} px at "
            f"min_level {min_level}) because column W wraps onto column 0; raise min_level or change the width"
        )


class AdaptiveGrid:
    """Device-resident adaptive grid of one camera view (layout: module docstring).

    ``build()`` traces one batch of rays per level (refinement, marking and compaction of the new
    points run in kernels; one scalar count is read back per level).
    """

    def __init__(
        self,
        tracer: Tracer,
        settings: RenderSettings,
        min_level: int,
        max_level: int,
        deform_bound: float | None = None,
        disk_bound: float | None = None,
        sample_offset: float = 0.0,
        dilate_disk_edge: bool = True,
    ):
        check_levels(settings, min_level, max_level)
        if deform_bound is None:
            deform_bound = default_deform_bound(settings)
        if not (deform_bound >= 0.0 and math.isfinite(deform_bound)):
            raise ValidationError(f"deform_bound must be a finite number >= 0 (radians), got {deform_bound!r}")
        self.tracer = tracer
        self.variant: Variant = tracer.variant
        self.width = int(settings.width)
        self.height = int(settings.height)
        self.projection = settings.projection
        self.fov_deg = float(settings.fov_deg)
        self.min_level = int(min_level)
        self.max_level = int(max_level)
        self.deform_bound = float(deform_bound)
        if disk_bound is None:
            disk_bound = self.deform_bound * nearest_disk_distance(tracer.scene.camera, tracer.r_in, tracer.r_out)
        self.disk_bound = float(disk_bound)
        self.sample_offset = float(sample_offset)
        self.dilate_disk_edge = bool(dilate_disk_edge)
        top = pixel_level(self.height)
        self.finest_px = 1 << (top - self.max_level)  # pixels per finest block
        coarse = 1 << (self.max_level - self.min_level)  # finest blocks per coarsest block
        coarse_px = coarse * self.finest_px
        self.wrap = self.projection == "equirect"
        self.nx = -(-self.width // coarse_px) * coarse
        self.ny = -(-self.height // coarse_px) * coarse
        self.gw = self.nx if self.wrap else self.nx + 1
        self.gh = self.ny + 1
        self.n_points = self.gw * self.gh
        self.levels = list(range(self.min_level, self.max_level + 1))
        shapes = [self.level_shape(level) for level in self.levels]
        offsets = np.concatenate([[0], np.cumsum([bx * by for bx, by in shapes])]).astype(np.int32)
        self.level_offsets = [int(o) for o in offsets[:-1]]

        v = self.variant
        dev = v.device
        n = self.n_points
        self.point_level = wp.full(n, -1, dtype=wp.int32, device=dev)
        self.fate = wp.zeros(n, dtype=wp.int32, device=dev)
        self.steps = wp.zeros(n, dtype=wp.int32, device=dev)
        self.sky = wp.zeros(n, dtype=v.vec2, device=dev)
        self.hit = wp.zeros(n, dtype=v.vec4, device=dev)
        self.consts = wp.zeros(n, dtype=v.vec2, device=dev)
        self.length = wp.zeros(n, dtype=v.scalar, device=dev)
        self.ham = wp.zeros(n, dtype=v.scalar, device=dev)
        # Behind a see-through disk (module docstring): per point only where traced ``through``.
        self.through = bool(tracer.through)
        m = n if self.through else 1
        self.behind_fate = wp.zeros(m, dtype=wp.int32, device=dev)
        self.behind_sky = wp.zeros(m, dtype=v.vec2, device=dev)
        self.behind_hit = wp.zeros(m, dtype=v.vec4, device=dev)
        self.block_state = wp.full(int(offsets[-1]), -1, dtype=wp.int32, device=dev)
        self.level_offset = wp.array(offsets[:-1], dtype=wp.int32, device=dev)
        # Work buffers, sized for the largest level (the finest lattice).
        self._need = wp.zeros(n, dtype=wp.int32, device=dev)
        self._offs = wp.zeros(n, dtype=wp.int32, device=dev)
        self._todo = wp.zeros(n, dtype=wp.int32, device=dev)
        self._looks = wp.zeros(n, dtype=v.vec3, device=dev)
        self._count = wp.zeros(1, dtype=wp.int32, device=dev)
        self._batch = RayBatch.allocate(n, v, through=tracer.through)  # every level's rays, traced into it
        self.rays_per_level: list[int] = []
        self.grid_build_ms = 0.0

    # -- geometry -------------------------------------------------------------------------------
    def level_shape(self, level: int) -> tuple[int, int]:
        """(nbx, nby) blocks of ``level``."""
        sh = self.max_level - level
        return self.nx >> sh, self.ny >> sh

    def level_state(self, level: int) -> wp.array:
        """Device view of the block states of ``level`` (nbx·nby, row-major)."""
        bx, by = self.level_shape(level)
        o = self.level_offsets[level - self.min_level]
        return self.block_state[o : o + bx * by]

    def _candidates(self, level: int) -> tuple[int, int]:
        """(ncx, ncy): lattice points of ``level`` (spacing k), the candidate space of its batch."""
        bx, by = self.level_shape(level)
        return (bx if self.wrap else bx + 1), by + 1

    @property
    def rays_traced(self) -> int:
        return int(sum(self.rays_per_level))

    # -- construction ---------------------------------------------------------------------------
    def build(self, progress: Callable[[float], bool] | None = None) -> AdaptiveGrid:
        """Trace the grid, coarsest level first. Raises RenderCancelled if ``progress`` says stop."""
        dev = self.variant.device
        wp.synchronize_device(dev)
        t0 = time.perf_counter()
        self.point_level.fill_(-1)
        self.block_state.fill_(-1)
        self.rays_per_level = []
        n_levels = len(self.levels)
        for idx, level in enumerate(self.levels):
            ncx, ncy = self._candidates(level)
            n = ncx * ncy
            need = self._need[:n]
            if idx == 0:
                need.fill_(1)
            else:
                need.zero_()
                pbx, _ = self.level_shape(level - 1)
                prev = self.level_state(level - 1)
                wp.launch(mark_children_kernel, dim=prev.shape[0], inputs=[pbx, ncx, int(self.wrap), prev, need], device=dev)
            count = self._compact(level, need, n, ncx)
            self.rays_per_level.append(count)
            if count > 0:
                sub = None
                if progress is not None:
                    lo, hi = idx / n_levels, (idx + 1) / n_levels
                    sub = lambda f, lo=lo, hi=hi: progress(lo + (hi - lo) * f)  # noqa: E731
                batch = self.tracer.trace(self._looks[:count], progress=sub, out=self._batch)
                self._scatter(level, batch, count)
            self.classify(level)
        wp.synchronize_device(dev)
        self.grid_build_ms = 1e3 * (time.perf_counter() - t0)
        return self

    def _compact(self, level: int, need: wp.array, n: int, ncx: int) -> int:
        dev = self.variant.device
        T = self.variant.scalar
        k = 1 << (self.max_level - level)
        offs = self._offs[:n]
        wp.utils.array_scan(need, offs, inclusive=False)
        wp.launch(count_kernel, dim=1, inputs=[n, need, offs, self._count], device=dev)
        wp.launch(
            compact_kernel,
            dim=n,
            inputs=[
                ncx, k, self.gw, T(self.finest_px), T(self.sample_offset), T(self.width), T(self.height),
                self._projection_id(), T(self._tan_half()), need, offs, self._todo, self._looks,
            ],  # fmt: skip
            device=dev,
        )
        return int(self._count.numpy()[0])  # the one readback per level

    def _scatter(self, level: int, batch, count: int) -> None:
        wp.launch(
            scatter_kernel,
            dim=count,
            inputs=[
                level, self._todo, batch.fate, batch.steps, batch.sky, batch.hit, batch.consts, batch.length,
                batch.ham, self.point_level, self.fate, self.steps, self.sky, self.hit, self.consts,
                self.length, self.ham,
            ],  # fmt: skip
            device=self.variant.device,
        )
        if self.through:
            wp.launch(
                scatter_behind_kernel,
                dim=count,
                inputs=[
                    self._todo, batch.behind_fate, batch.behind_sky, batch.behind_hit, self.behind_fate,
                    self.behind_sky, self.behind_hit,
                ],  # fmt: skip
                device=self.variant.device,
            )

    def classify(self, level: int) -> None:
        """Refinement decisions for the blocks of ``level`` from the traced points (device)."""
        dev = self.variant.device
        T = self.variant.scalar
        bx, by = self.level_shape(level)
        state = self.level_state(level)
        has_parent = int(level > self.min_level)
        parent = self.level_state(level - 1) if has_parent else state
        r_in, r_out = self.tracer.r_in, self.tracer.r_out
        wp.launch(
            classify_kernel,
            dim=bx * by,
            inputs=[
                bx, 1 << (self.max_level - level), self.gw, int(self.wrap), has_parent,
                int(level == self.max_level), parent, self.fate, self.sky, self.hit, T(r_in), T(r_out),
                T(self.deform_bound), T(self.disk_bound),
            ],  # fmt: skip
            outputs=[state],
            device=dev,
        )
        if self.through and level < self.max_level:
            wp.launch(
                classify_behind_kernel,
                dim=bx * by,
                inputs=[
                    bx, 1 << (self.max_level - level), self.gw, int(self.wrap), has_parent, self.fate,
                    self.behind_fate, self.behind_sky, self.behind_hit, T(r_in), T(r_out), T(self.deform_bound),
                    T(self.disk_bound),
                ],  # fmt: skip
                outputs=[state],
                device=dev,
            )
        if self.dilate_disk_edge and level < self.max_level:
            wp.launch(dilate_disk_edge_kernel, dim=bx * by, inputs=[bx, by, int(self.wrap), state], device=dev)

    # -- helpers --------------------------------------------------------------------------------
    def _projection_id(self) -> int:
        return cam_mod.EQUIRECT if self.projection == "equirect" else cam_mod.PINHOLE

    def _tan_half(self) -> float:
        return math.tan(math.radians(self.fov_deg) / 2.0)

    def numpy(self) -> dict[str, np.ndarray]:
        """Host copies: point arrays reshaped (gh, gw[, c]) (the behind values only ``through``)
        and block states per level (nby, nbx)."""
        shape = (self.gh, self.gw)
        names = ("point_level", "fate", "steps", "sky", "hit", "consts", "length", "ham")
        if self.through:
            names = names + ("behind_fate", "behind_sky", "behind_hit")
        out = {name: getattr(self, name).numpy().reshape(shape + getattr(self, name).numpy().shape[1:]) for name in names}
        out["block_state"] = {level: self.level_state(level).numpy().reshape(self.level_shape(level)[::-1]) for level in self.levels}
        return out

    def stats(self) -> dict[str, Any]:
        n_pix = self.width * self.height
        return {
            "rays_traced": self.rays_traced,
            "rays_per_level": {str(level): n for level, n in zip(self.levels, self.rays_per_level)},
            "rays_per_pixel": self.rays_traced / n_pix,
            "pixel_rays_ratio": n_pix / max(self.rays_traced, 1),
            "grid_build_ms": self.grid_build_ms,
            "through": self.through,
        }


def sky_summed_area_table(sky_rgb: np.ndarray) -> np.ndarray:
    """(H+1, W+1, 4) float64 SAT of (L·ΔΩ, ΔΩ) per texel, ΔΩ = solid angle of the texel row.

    [Cro84]; texel rows cover θ∞ ∈ [jπ/H, (j+1)π/H], so ΔΩ = (cos θ_j − cos θ_{j+1})·2π/W.
    """
    h, w = sky_rgb.shape[:2]
    edges = np.cos(np.linspace(0.0, np.pi, h + 1))
    return weighted_summed_area_table(sky_rgb, (edges[:-1] - edges[1:]) * (2.0 * np.pi / w))


class GridFrame:
    """Frame generation from an :class:`AdaptiveGrid` with a :class:`Shader`'s textures.

    Output buffers and the sky's summed-area table are allocated once; ``generate()`` is one launch.
    """

    def __init__(self, grid: AdaptiveGrid, shader: Shader, background: str = "footprint", magnify_sky: bool = False):
        if background not in BACKGROUND_MODES:
            raise ValidationError(f"background must be one of {', '.join(BACKGROUND_MODES)}, got {background!r}")
        self.grid = grid
        self.shader = shader
        self.background = background
        self.magnify_sky = bool(magnify_sky)
        dev = grid.variant.device
        self.sky_sat = wp.array(sky_summed_area_table(shader.sky_tex.numpy()), dtype=wp.vec4d, device=dev)
        n = grid.width * grid.height
        self.rgba = wp.zeros(n, dtype=wp.vec4f, device=dev)
        self.aov = wp.zeros((len(GRID_AOV_NAMES), n), dtype=wp.float32, device=dev)
        self.frame_ms = 0.0

    def generate(self) -> None:
        g = self.grid
        s = self.shader
        T = g.variant.scalar
        dev = g.variant.device
        wp.synchronize_device(dev)
        t0 = time.perf_counter()
        self.aov.zero_()
        wp.launch(
            frame_kernel,
            dim=g.width * g.height,
            inputs=[
                g.width, g.height, g._projection_id(), T(g._tan_half()), g.nx, g.ny, g.gw, int(g.wrap),
                g.min_level, g.max_level, T(g.finest_px), T(g.sample_offset), g.block_state, g.level_offset,
                g.fate, g.sky, g.hit, g.steps, g.ham, g.consts, g.length, s.sky_tex, self.sky_sat,
                BACKGROUND_MODES[self.background], int(self.magnify_sky), s.disk, int(g.through), g.behind_fate,
                g.behind_sky, g.behind_hit,
            ],  # fmt: skip
            outputs=[self.rgba, self.aov],
            device=dev,
        )
        wp.synchronize_device(dev)
        self.frame_ms = 1e3 * (time.perf_counter() - t0)

    def beauty(self) -> np.ndarray:
        return self.rgba.numpy().reshape(self.grid.height, self.grid.width, 4)

    def aovs(self) -> dict[str, np.ndarray]:
        a = self.aov.numpy()
        shape = (self.grid.height, self.grid.width)
        return {name: a[k].reshape(shape) for k, name in enumerate(GRID_AOV_NAMES)}


def grid_image(grid: AdaptiveGrid) -> np.ndarray:
    """[Z23] §4.2.3 "grid image": (gh, gw, 3) float32, one pixel per finest-lattice point, showing
    which points were traced and their values (colours: ``grid_image_kernel``). Row 0 is y = 0."""
    dev = grid.variant.device
    img = wp.zeros(grid.n_points, dtype=wp.vec3f, device=dev)
    r_in, r_out = grid.tracer.r_in, grid.tracer.r_out
    if not r_out > r_in:
        r_in, r_out = 0.0, 1.0
    wp.launch(
        grid_image_kernel,
        dim=grid.n_points,
        inputs=[grid.point_level, grid.fate, grid.sky, grid.hit, float(r_in), float(r_out)],
        outputs=[img],
        device=dev,
    )
    return img.numpy().reshape(grid.gh, grid.gw, 3)


def render_grid(
    scene: Scene,
    settings: RenderSettings,
    min_level: int,
    max_level: int,
    deform_bound: float | None = None,
    progress: Callable[[float], bool] | None = None,
    *,
    background: str = "footprint",
    magnify_sky: bool = False,
    sample_offset: float = 0.0,
    disk_bound: float | None = None,
    dilate_disk_edge: bool = True,
) -> RenderResult:
    """Render ``scene`` through an adaptive grid ([VE21]); same result fields as ``render``.

    ``deform_bound`` in radians (None: ``default_deform_bound``); ``background`` "footprint"
    (summed-area table over the pixel footprint) or "point" (bilinear at the pixel centre, as the
    per-pixel renderer); ``sample_offset`` ½ puts lattice points on pixel centres (verification).

    Raises ValidationError, VariantError, SkyError or RenderCancelled.
    """
    checked = settings if settings.method in METHODS else replace(settings, method=METHODS[0])
    validate(scene, checked)
    check_levels(settings, min_level, max_level)
    variant = resolve_variant(settings.device, settings.precision)
    t0 = time.perf_counter()
    shader = Shader(scene, variant)
    tracer = Tracer(scene, variant, settings.resolved_tolerance(), settings.max_steps)
    grid = AdaptiveGrid(
        tracer, settings, min_level, max_level, deform_bound, disk_bound=disk_bound,
        sample_offset=sample_offset, dilate_disk_edge=dilate_disk_edge,
    )  # fmt: skip
    frame = GridFrame(grid, shader, background=background, magnify_sky=magnify_sky)
    t1 = time.perf_counter()
    grid.build(progress)
    frame.generate()
    beauty = frame.beauty()
    aovs = frame.aovs()
    fates = grid.fate.numpy()[grid.point_level.numpy() >= 0]
    steps = grid.steps.numpy()[grid.point_level.numpy() >= 0]
    stats = {f"grid_{k}": v for k, v in fate_stats(fates, steps).items()}
    stats.update(fate_stats(aovs["fate"].ravel(), aovs["steps"].ravel()))
    stats.update(grid.stats())
    stats.update(setup_ms=1e3 * (t1 - t0), frame_ms=frame.frame_ms, trace_ms=grid.grid_build_ms)
    metadata = render_metadata(
        scene, settings, tracer, shader, stats, method="grid",
        grid={
            "min_level": min_level, "max_level": max_level, "deform_bound": grid.deform_bound,
            "disk_bound": grid.disk_bound, "sample_offset": grid.sample_offset, "background": background,
            "magnify_sky": bool(magnify_sky), "dilate_disk_edge": grid.dilate_disk_edge,
            "finest_block_px": grid.finest_px, "rays_per_level": stats["rays_per_level"], "through": grid.through,
        },
    )  # fmt: skip
    return RenderResult(beauty=beauty, aovs=aovs, metadata=metadata, stats=stats)


__all__ = [
    "ABSENT",
    "BACKGROUND_MODES",
    "DEFAULT_BOUND_PIXELS",
    "GRID_AOV_NAMES",
    "LEAF",
    "REFINED",
    "REFINED_DISK_EDGE",
    "AdaptiveGrid",
    "GridFrame",
    "check_levels",
    "default_deform_bound",
    "grid_image",
    "pixel_level",
    "render_grid",
    "sky_summed_area_table",
]
