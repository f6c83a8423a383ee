"""The disk summary ([Z23] §5.1–5.2) and the shadow stretch ([VE21] §5), as one radial warp.

A grid's *summary* is a set of radial walks over its image from the point that looks at the
hole (the shadow's centre) at ``angles`` uniformly spaced directions, each read at ``samples``
steps out to ``walk_radius`` pixels: at each step the grid's dominant fate at that point, and for
the disk the affine length of the ray to its hit. A *transition* is where the fate changes
(entering or leaving a disk segment, the shadow's edge) or, inside the disk, where the length
jumps by more than ``JUMP`` relative (another segment: the back of the disk, a higher-order
image; [Z23] §5.1.1's criterion); each is refined by bisection to a fraction of a step and kept
with its label (fate before × 4 + fate after), at most ``transitions`` per walk. The segments
between consecutive transitions are the thesis' segment boxes.

Between two grids the walks of the same angle are *matched*: the shadow edges (the first
transitions out of the horizon) with each other, then the other transitions of equal label from
the outside in (the thesis' reversed stack, §5.1.3: the direct image is found last and is always
there); unmatched ones (a segment present in one grid only) are left to cross-fade. At fraction α
each matched pair's radius is interpolated, (1 − α)·r_A + α·r_B, and a pixel at radius ρ between
two interpolated radii reads each grid at the same fraction between that grid's own radii (the
box interpolation); between the two nearest angles the read radius is interpolated linearly, and
beyond the last transition the warp decays to none at the walk's end. So the shadow's edge and the
disk's segment edges move continuously between their positions in A and B instead of
cross-fading, and each grid is read where the same feature lies: the grid itself is the summary's
samples (read at full resolution, not resampled into boxes).

Limits: walks are straight lines in pixel space (the image is nearly flat within the shadow's and
the disk's extent at the thesis' distances); features beyond ``walk_radius`` and segments present in
one grid only still cross-fade.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import warp as wp

from ..geodesic import DISK, HORIZON
from ..grid.block import argmax4, fate_coverage, pixel_block_at, weighted_mean4
from ..grid.frame import GridView, grid_view
from ..grid.lattice import AdaptiveGrid
from ..scene import ValidationError
from ..variant import MODULE_OPTIONS, precision_kernel

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)

DEFAULT_ANGLES = 256  # walks per summary (measured: docs/BENCHMARKS.md, paths)
DEFAULT_SAMPLES = 256  # steps per walk
DEFAULT_MAX_SEGMENTS = 8  # segment boxes per walk; 2·max + 2 transitions are kept
JUMP = 0.25  # relative change of the affine length between steps that starts a new disk segment
BISECTIONS = 8  # refinement of each transition: 2⁻⁸ of a step


@wp.struct
class Stretch:
    """Matched transitions of two grids' walks (module docstring); ``enabled`` 0: no warp."""

    enabled: int
    ox: float  # the walks' origin, pixel units (x right, y down)
    oy: float
    walk_radius: float
    angles: int
    cap: int  # transitions per walk
    ra: wp.array(dtype=float)  # angles × cap: matched radii in grid A, increasing
    rb: wp.array(dtype=float)  # and in grid B
    count: wp.array(dtype=wp.int32)  # matched pairs per walk
    end: wp.array(dtype=float)  # where the warp has decayed to none, per walk


@wp.struct
class Walks:
    """One grid's summary on the device: per walk up to ``cap`` transitions (module docstring)."""

    cap: int
    radius: wp.array(dtype=float)  # walks × cap, pixels from the origin, increasing
    label: wp.array(dtype=wp.int32)  # fate before × 4 + fate after
    count: wp.array(dtype=wp.int32)  # transitions kept
    found: wp.array(dtype=wp.int32)  # transitions found (more than cap: the outer ones are lost)
    end: wp.array(dtype=float)  # where the walk left the image, or the walk radius


@wp.func
def classify(g: Any, x: float, y: float):
    """The grid's dominant fate at image point (x, y) (pixel units) and, on the disk, the affine
    length to the hit (0 elsewhere)."""
    level, cell, w, r0, r1, r2, r3 = pixel_block_at(
        g.fp, g.state, g.level_offset, g.points, type(g.fp.offset)(x - 0.5), type(g.fp.offset)(y - 0.5)
    )  # fmt: skip
    f = wp.vec4i(r0.fate, r1.fate, r2.fate, r3.fate)
    w_esc, w_disk, cov = fate_coverage(w, f)
    c = argmax4(cov)
    length = float(0.0)
    if c == DISK:
        length = float(weighted_mean4(w_disk, r0.length, r1.length, r2.length, r3.length))
    return c, length


@wp.func
def in_image(fp: Any, x: float, y: float):
    inside = y >= 0.0 and y <= float(fp.height)
    if fp.wrap == 0:
        inside = inside and x >= 0.0 and x <= float(fp.width)
    return inside


@wp.func
def wrap_x(fp: Any, x: float):
    if fp.wrap != 0:
        w = float(fp.width)
        return x - w * wp.floor(x / w)
    return x


@wp.func
def new_segment(c0: int, l0: float, c1: int, l1: float):
    """A transition between two walk points: another fate, or a jump of the disk's length."""
    if c0 != c1:
        return True
    return c0 == DISK and wp.abs(l1 - l0) > JUMP * wp.min(l0, l1)


@precision_kernel(lambda t: {"g": GridView[t.name]})
def walk_kernel(g: Any, ox: float, oy: float, walk_radius: float, samples: int, out: Walks):
    """Walk k of the summary (module docstring): its transitions, their labels and its end."""
    k = wp.tid()
    cap = out.cap
    psi = 2.0 * wp.pi * float(k) / float(out.count.shape[0])
    dx = wp.cos(psi)
    dy = wp.sin(psi)
    c0, l0 = classify(g, wrap_x(g.fp, ox), oy)
    rho0 = float(0.0)
    n = int(0)
    stop = walk_radius
    for s in range(1, samples + 1):
        rho = walk_radius * float(s) / float(samples)
        x = ox + rho * dx
        y = oy + rho * dy
        if not in_image(g.fp, x, y):
            stop = rho0
            break
        c1, l1 = classify(g, wrap_x(g.fp, x), y)
        if new_segment(c0, l0, c1, l1):
            lo = rho0
            hi = rho
            for _it in range(BISECTIONS):
                mid = 0.5 * (lo + hi)
                cm, lm = classify(g, wrap_x(g.fp, ox + mid * dx), oy + mid * dy)
                near_lo = cm == c0
                if c0 == c1:
                    near_lo = cm == c0 and wp.abs(lm - l0) < wp.abs(lm - l1)
                if near_lo:
                    lo = mid
                else:
                    hi = mid
            if n < cap:
                out.radius[k * cap + n] = 0.5 * (lo + hi)
                out.label[k * cap + n] = c0 * 4 + c1
            n += 1
        c0 = c1
        l0 = l1
        rho0 = rho
    out.count[k] = wp.min(n, cap)
    out.found[k] = n
    out.end[k] = stop


@wp.func
def outer_matches(a: Walks, b: Walks, st: Stretch, base: int, first: int, na: int, nb: int, last: int):
    """Pairs of equal-label transitions of walks ``a`` and ``b`` (from index ``first``) matched from
    the outside in; returns their number. ``last`` ≥ 0: also writes the pairs' radii to ``st``,
    the outermost at ``base + last`` and inwards from there (so a first call counts, a second
    with ``last`` = count − 1 fills the walk's slots in increasing order)."""
    i = na - 1
    j = nb - 1
    m = int(0)
    while i >= first and j >= first:
        if a.label[base + i] == b.label[base + j]:
            if last >= 0:
                st.ra[base + last - m] = a.radius[base + i]
                st.rb[base + last - m] = b.radius[base + j]
            m += 1
            i -= 1
            j -= 1
        elif i > j:
            i -= 1
        elif j > i:
            j -= 1
        else:
            i -= 1
            j -= 1
    return m


@wp.kernel
def match_kernel(a: Walks, b: Walks, st: Stretch):
    """Walk k of two summaries matched into ``st`` (module docstring)."""
    k = wp.tid()
    cap = a.cap
    base = k * cap
    na = a.count[k]
    nb = b.count[k]
    first = int(0)
    if na > 0 and nb > 0:
        if a.label[base] // 4 == HORIZON and b.label[base] // 4 == HORIZON:  # the shadow's edge
            first = 1
            st.ra[base] = a.radius[base]
            st.rb[base] = b.radius[base]
    total = first + outer_matches(a, b, st, base, first, na, nb, -1)
    outer_matches(a, b, st, base, first, na, nb, total - 1)
    st.count[k] = total
    st.end[k] = wp.max(a.end[k], b.end[k])


@wp.func
def read_radius(st: Stretch, k: int, rho: float, alpha: float, to_b: int):
    """Where grid A (``to_b`` 0) or B reads the feature at radius ρ of walk k at fraction α."""
    base = k * st.cap
    r_end = st.end[k]
    out = rho
    if rho < r_end:
        s0 = float(0.0)
        t0 = float(0.0)
        done = int(0)
        for m in range(st.count[k]):
            a = st.ra[base + m]
            b = st.rb[base + m]
            s1 = (1.0 - alpha) * a + alpha * b
            t1 = wp.where(to_b != 0, b, a)
            if done == 0 and rho < s1:
                out = t0 + (rho - s0) * (t1 - t0) / (s1 - s0)
                done = 1
            if done == 0:
                s0 = s1
                t0 = t1
        if done == 0 and r_end > s0:
            out = t0 + (rho - s0) * (r_end - t0) / (r_end - s0)
    return out


@wp.func
def stretched_corner(st: Stretch, fp: Any, xi: Any, yj: Any, alpha: float, to_b: int):
    """The top-left corner (pixel units) at which grid A (``to_b`` 0) or B is read for the pixel
    whose top-left corner is (xi, yj), at fraction α (module docstring)."""
    if st.enabled == 0:
        return xi, yj
    x = float(xi) + 0.5
    y = float(yj) + 0.5
    dx = x - st.ox
    dy = y - st.oy
    if fp.wrap != 0:
        w = float(fp.width)
        dx = dx - w * wp.floor(dx / w + 0.5)
    rho = wp.sqrt(dx * dx + dy * dy)
    if rho <= 0.0 or rho >= st.walk_radius:
        return xi, yj
    u = wp.atan2(dy, dx) / (2.0 * wp.pi)
    u = (u - wp.floor(u)) * float(st.angles)
    k0 = int(wp.floor(u))
    f = u - float(k0)
    k0 = k0 % st.angles
    k1 = (k0 + 1) % st.angles
    rho_g = (1.0 - f) * read_radius(st, k0, rho, alpha, to_b) + f * read_radius(st, k1, rho, alpha, to_b)
    xs = wrap_x(fp, st.ox + dx * rho_g / rho)
    ys = wp.clamp(st.oy + dy * rho_g / rho, 0.5, float(fp.height) - 0.5)
    if fp.wrap == 0:
        xs = wp.clamp(xs, 0.5, float(fp.width) - 0.5)
    return type(xi)(xs - 0.5), type(xi)(ys - 0.5)


def check_summary_options(angles: int, samples: int, max_segments: int) -> None:
    for name, v in (("angles", angles), ("samples", samples), ("max segments", max_segments)):
        if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or not 1 <= v <= 1 << 16:
            raise ValidationError(f"disk summary {name} must be an integer in 1..65536, got {v!r}")


def summary_origin(looks: np.ndarray, width: int) -> tuple[float, float] | None:
    """The walks' origin: the centre of the pixel that looks most nearly at the hole (look
    component 0 is forward, towards the hole); None when the hole is more than 60° off every pixel."""
    k = int(np.argmax(looks[:, 0]))
    if looks[k, 0] < 0.5:
        return None
    return (k % width + 0.5, k // width + 0.5)


class DiskSummary:
    """The walks of one built grid (module docstring); ``build()`` is one launch, deterministic
    (each walk is one thread reading only the grid)."""

    def __init__(self, grid: AdaptiveGrid, origin: tuple[float, float], angles: int = DEFAULT_ANGLES,
                 samples: int = DEFAULT_SAMPLES, max_segments: int = DEFAULT_MAX_SEGMENTS):  # fmt: skip
        check_summary_options(angles, samples, max_segments)
        self.grid, self.origin = grid, (float(origin[0]), float(origin[1]))
        self.angles, self.samples, self.cap = int(angles), int(samples), 2 * int(max_segments) + 2
        self.walk_radius = 0.5 * min(grid.width, grid.height)
        dev = grid.variant.device
        self.walks = Walks()
        self.walks.cap = self.cap
        self.walks.radius = wp.zeros(self.angles * self.cap, dtype=float, device=dev)
        self.walks.label = wp.zeros(self.angles * self.cap, dtype=wp.int32, device=dev)
        self.walks.count = wp.zeros(self.angles, dtype=wp.int32, device=dev)
        self.walks.found = wp.zeros(self.angles, dtype=wp.int32, device=dev)
        self.walks.end = wp.zeros(self.angles, dtype=float, device=dev)

    def build(self) -> DiskSummary:
        g = self.grid
        wp.launch(
            walk_kernel[g.variant.precision], dim=self.angles, inputs=[grid_view(g), self.origin[0], self.origin[1], self.walk_radius, self.samples],
            outputs=[self.walks], device=g.variant.device,
        )  # fmt: skip
        return self

    def host(self) -> dict[str, np.ndarray]:
        """The summary's arrays on the host (tests, debugging)."""
        return {k: getattr(self.walks, k).numpy() for k in ("radius", "label", "count", "found", "end")}

    def overflow(self) -> int:
        """Walks that found more transitions than kept (their outer ones are lost)."""
        return int(np.sum(self.walks.found.numpy() > self.cap))


def stretch(a: DiskSummary | None, b: DiskSummary | None, device) -> Stretch:
    """The :class:`Stretch` of two summaries of the same image and options (none: no warp)."""
    st = Stretch()
    if a is None or b is None:
        st.enabled, st.ox, st.oy, st.walk_radius, st.angles, st.cap = 0, 0.0, 0.0, 0.0, 1, 1
        st.ra = st.rb = st.end = wp.zeros(1, dtype=float, device=device)
        st.count = wp.zeros(1, dtype=wp.int32, device=device)
        return st
    if (a.origin, a.angles, a.samples, a.cap, a.walk_radius) != (b.origin, b.angles, b.samples, b.cap, b.walk_radius):
        raise ValueError("two summaries of different origins or options cannot be matched")
    st.enabled, st.ox, st.oy, st.walk_radius, st.angles, st.cap = 1, a.origin[0], a.origin[1], a.walk_radius, a.angles, a.cap
    st.ra = wp.zeros(a.angles * a.cap, dtype=float, device=device)
    st.rb = wp.zeros(a.angles * a.cap, dtype=float, device=device)
    st.count = wp.zeros(a.angles, dtype=wp.int32, device=device)
    st.end = wp.zeros(a.angles, dtype=float, device=device)
    wp.launch(match_kernel, dim=a.angles, inputs=[a.walks, b.walks], outputs=[st], device=device)
    return st


__all__ = [
    "DEFAULT_ANGLES", "DEFAULT_MAX_SEGMENTS", "DEFAULT_SAMPLES", "DiskSummary", "Stretch", "stretch", "stretched_corner", "summary_origin",
]  # fmt: skip
