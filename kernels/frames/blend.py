"""One pixel's grids blended into one set of values ([Z23] §5.2, §9.2.2): the N-grid blend.

The grids of weight wₖ > 0 are added one after the other (``blend_add``, a :data:`GridSample`
each, kernels/frames/sample.py: the first grid's values kept, each grid's terms summed) and the
sums finished once (``blend_finish``) where more than one grid sees a fate:

- coverages: Σ wₖ covₖ;
- the sky, over the grids that see it at the pixel: the direction at the centre and at each
  corner the normalised Σ wₖ uₖ of the unit vectors (no φ-wrap cases; the footprint is then
  filtered once from the blended corners, so the sky morphs instead of cross-fading);
- the disk, over the grids that see it, weights renormalised to theirs: the hit's r, p_r, p_θ,
  the photon's b, the affine length and the corners' r as weighted means, the hit's φ unwrapped
  around the first such grid's, the corners' φ around the first grid's at the same corner
  (``PHI_CORNER``, camera paths) or at the centre (``PHI_CENTRE``, the viewport; the two part
  where a corner's φ lies about π from the centre's);
- steps and |H| by the float32 weights ``mix`` (AOVs); the leaf level of the heaviest grid (the
  later on ties).

A fate seen by a single grid takes that grid's values unchanged, so one grid of weight 1 (a
still, a path's key frame, the viewport on a lattice node) is that grid's frame bitwise. The sums
start from the first term (no 0 + x), and with two grids of weights (1 − α, α) whose sum rounds
to 1 they are (1 − α)·a + α·b exactly (a camera path's frames).
"""

from __future__ import annotations

from typing import Any

import warp as wp

from ..geodesic import wrap_2pi, wrap_pi
from ..variant import MODULE_OPTIONS, ScalarTypes, precision_struct
from .grids import PHI_CENTRE

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)


@precision_struct
def Blend(t: ScalarTypes):
    class Blend:
        """The running blend of a pixel's grids (module docstring); after ``blend_finish`` the
        values of a :data:`GridSample` hold the blend."""

        cov: t.vec4
        n_read: int  # grids added
        n_sky: int  # of them seeing the sky at the pixel
        th: t.scalar  # the sky at the centre and the corners (the first grid's, then the blend)
        ph: t.scalar
        ts: t.vec4
        ps: t.vec4
        u_c: t.vec3  # Σ wₖ uₖ at the centre
        ux: t.vec4  # and at the corners, by component
        uy: t.vec4
        uz: t.vec4
        n_disk: int  # grids seeing the disk at the pixel
        disk_grids: int  # their slots' bits
        w_disk: t.scalar  # Σ of their weights
        hc: t.vec4  # the disk at the centre and the corners (the first grid's, then the blend)
        rq: t.vec4
        pq: t.vec4
        b: t.scalar
        length: t.scalar
        h_sum: t.vec4  # Σ wₖ (r, Δφ, p_r, p_θ), Δφ from the first grid's φ
        rq_sum: t.vec4
        dq_sum: t.vec4  # Σ wₖ Δφ at the corners, from the first grid's (phi_ref)
        b_sum: t.scalar
        l_sum: t.scalar
        steps: float
        ham: float
        level: int
        w_level: t.scalar

    return Blend


_Blend32, _Blend64 = Blend["float32"], Blend["float64"]


@wp.func
def new_blend(zero: wp.float32):
    return _Blend32()


@wp.func
def new_blend(zero: wp.float64):  # noqa: F811 - the float64 overload
    return _Blend64()


@wp.func
def unit_term(w: Any, th: Any, ph: Any):
    """w·u of the unit vector u at (θ, φ), as (w sin θ) cos φ, (w sin θ) sin φ, w cos θ."""
    ws = w * wp.sin(th)
    return wp.vector(ws * wp.cos(ph), ws * wp.sin(ph), w * wp.cos(th))


@wp.func
def unit_direction(v: Any):
    """(θ, φ ∈ [0, 2π)) of a (not necessarily unit) vector."""
    return wp.atan2(wp.sqrt(v[0] * v[0] + v[1] * v[1]), v[2]), wrap_2pi(wp.atan2(v[1], v[0]))


@wp.func
def sky_terms(w: Any, th: Any, ph: Any, ts: Any, ps: Any):
    """w·u of the centre direction (θ, φ) and, by component, of the corners' (ts, ps)."""
    c = unit_term(w, th, ph)
    zero = type(w)(0.0)
    ux = wp.vector(zero, zero, zero, zero)
    uy = wp.vector(zero, zero, zero, zero)
    uz = wp.vector(zero, zero, zero, zero)
    for q in range(4):
        cq = unit_term(w, ts[q], ps[q])
        ux[q] = cq[0]
        uy[q] = cq[1]
        uz[q] = cq[2]
    return c, ux, uy, uz


@wp.func
def corner_ref(hc: Any, pq: Any, q: int, phi_ref: int):
    """The φ around which corner q's φ of the disk is unwrapped (``PHI_CORNER``, ``PHI_CENTRE``;
    ``hc``, ``pq``: the first grid's hit and corners)."""
    if phi_ref == PHI_CENTRE:
        return hc[1]
    return pq[q]


@wp.func
def disk_terms(w: Any, hc: Any, rq: Any, pq: Any, hc_1: Any, pq_1: Any, phi_ref: int):
    """w·(the disk's hit, with φ as its offset from the first grid's ``hc_1``), w·(the corners' r)
    and w·(the corners' φ as offsets from the first grid's, ``corner_ref``)."""
    h = w * wp.vector(hc[0], wrap_pi(hc[1] - hc_1[1]), hc[2], hc[3])
    zero = type(w)(0.0)
    d = wp.vector(zero, zero, zero, zero)
    for q in range(4):
        d[q] = w * wrap_pi(pq[q] - corner_ref(hc_1, pq_1, q, phi_ref))
    return h, w * rq, d


@wp.func
def blend_add(bl: Any, s: Any, w: Any, m: float, k: int, phi_ref: int, sums: bool):
    """``bl`` with grid sample ``s`` of weight ``w`` (float32 ``m``; slot ``k``) added; ``sums``
    False: a set of one grid, whose values stand (no sums are kept)."""
    zero = type(w)(0.0)
    out = bl
    if bl.n_read == 0:
        out.cov = w * s.cov
        out.steps = m * s.steps
        out.ham = m * s.ham
    else:
        out.cov = bl.cov + w * s.cov
        out.steps = bl.steps + m * s.steps
        out.ham = bl.ham + m * s.ham
    out.n_read = bl.n_read + 1
    if w >= bl.w_level:
        out.level = s.level
        out.w_level = w
    if s.cov[0] > zero:
        if bl.n_sky == 0:
            out.th = s.th
            out.ph = s.ph
            out.ts = s.ts
            out.ps = s.ps
        if sums:
            c, ux, uy, uz = sky_terms(w, s.th, s.ph, s.ts, s.ps)
            if bl.n_sky == 0:
                out.u_c = c
                out.ux = ux
                out.uy = uy
                out.uz = uz
            else:
                out.u_c = bl.u_c + c
                out.ux = bl.ux + ux
                out.uy = bl.uy + uy
                out.uz = bl.uz + uz
        out.n_sky = bl.n_sky + 1
    if s.cov[2] > zero:
        out.disk_grids = bl.disk_grids | (1 << k)
        if bl.n_disk == 0:
            out.w_disk = w
            out.hc = s.hc
            out.rq = s.rq
            out.pq = s.pq
            out.b = s.b
            out.length = s.length
        else:
            out.w_disk = bl.w_disk + w
        if sums:
            h, r, d = disk_terms(w, s.hc, s.rq, s.pq, out.hc, out.pq, phi_ref)
            if bl.n_disk == 0:
                out.h_sum = h
                out.rq_sum = r
                out.dq_sum = d
                out.b_sum = w * s.b
                out.l_sum = w * s.length
            else:
                out.h_sum = bl.h_sum + h
                out.rq_sum = bl.rq_sum + r
                out.dq_sum = bl.dq_sum + d
                out.b_sum = bl.b_sum + w * s.b
                out.l_sum = bl.l_sum + w * s.length
        out.n_disk = bl.n_disk + 1
    return out


@wp.func
def blend_finish(bl: Any, phi_ref: int):
    """The blended sky and disk values from the sums (module docstring); one grid's stand."""
    out = bl
    if bl.n_sky > 1:
        th, ph = unit_direction(bl.u_c)
        out.th = th
        out.ph = ph
        for q in range(4):
            tq, pq = unit_direction(wp.vector(bl.ux[q], bl.uy[q], bl.uz[q]))
            out.ts[q] = tq
            out.ps[q] = pq
    if bl.n_disk > 1:
        inv = type(bl.w_disk)(1.0) / bl.w_disk
        h = bl.h_sum
        out.hc = wp.vector(h[0] * inv, wrap_2pi(bl.hc[1] + h[1] * inv), h[2] * inv, h[3] * inv)
        out.rq = bl.rq_sum * inv
        for q in range(4):
            out.pq[q] = wrap_2pi(corner_ref(bl.hc, bl.pq, q, phi_ref) + bl.dq_sum[q] * inv)
        out.b = bl.b_sum * inv
        out.length = bl.l_sum * inv
    return out


__all__ = ["Blend", "blend_add", "blend_finish", "new_blend", "unit_direction", "unit_term"]
