"""Footprints on textures: summed-area tables, box means, bilinear lookups and solid angles.

A pixel's footprint is where its four corners land on a texture (the celestial sphere for the
sky, the disk plane for a disk texture). The mean of the texture over the footprint's bounding
box comes from a summed-area table [Cro84] weighted by each texel's area (solid angle on the
sky, disk area on the disk); solid angles of pixels and footprints come from spherical
triangles (Van Oosterom & Strackee). Device functions here serve both renderers.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import warp as wp

from .geodesic import wrap_pi

# ---------------------------------------------------------------------------------------------
# Summed-area tables [Cro84]




def weighted_summed_area_table(rgb: np.ndarray, row_weight: np.ndarray) -> np.ndarray:
    """(H+1, W+1, 4) float64 SAT of (L·w, w) per texel, w = ``row_weight`` of the texel's row.

    [Cro84]. The box mean of :func:`sat_box_mean` is then the w-weighted mean of the texture
    (solid angle for the sky, disk area for the disk).
    """
    h, w = rgb.shape[:2]
    sat = np.zeros((h + 1, w + 1, 4), np.float64)
    body = sat[1:, 1:]  # built in place: the texels, then their running sums down and across
    np.multiply(rgb[..., :3], row_weight[:, None, None], out=body[..., :3], dtype=np.float64, casting="unsafe")
    body[..., 3] = row_weight[:, None]
    np.cumsum(body, axis=0, out=body)
    np.cumsum(body, axis=1, out=body)
    return sat


def disk_summed_area_table(tex: np.ndarray, r_in: float, r_out: float) -> np.ndarray:
    """SAT of a disk texture weighted by the disk area of each texel: row j covers
    r ∈ [r_j, r_{j+1}] and φ ∈ 2π/W, area (r_{j+1}² − r_j²)π/W (flat-plane area element r dr dφ)."""
    h, w = tex.shape[:2]
    r = np.linspace(r_in, r_out, h + 1)
    return weighted_summed_area_table(tex, (r[1:] ** 2 - r[:-1] ** 2) * (np.pi / w))


@wp.func
def sat_node(sat: wp.array2d(dtype=wp.vec4d), u: wp.float64, v: wp.float64):
    """Bilinear interpolation of the summed-area table at continuous texel coordinates (u, v) ∈
    [0, W] × [0, H]: the exact integral of the piecewise-constant texture over [0, u] × [0, v]."""
    wt = sat.shape[1] - 1
    ht = sat.shape[0] - 1
    uu = wp.clamp(u, wp.float64(0.0), wp.float64(float(wt)))
    vv = wp.clamp(v, wp.float64(0.0), wp.float64(float(ht)))
    i0 = wp.min(int(wp.floor(uu)), wt - 1)
    j0 = wp.min(int(wp.floor(vv)), ht - 1)
    fu = uu - wp.float64(float(i0))
    fv = vv - wp.float64(float(j0))
    one = wp.float64(1.0)
    top = sat[j0, i0] * (one - fu) + sat[j0, i0 + 1] * fu
    bot = sat[j0 + 1, i0] * (one - fu) + sat[j0 + 1, i0 + 1] * fu
    return top * (one - fv) + bot * fv


@wp.func
def sat_prefix(sat: wp.array2d(dtype=wp.vec4d), u: wp.float64, v: wp.float64):
    """Integral over [0, u] × [0, v] for any real u (u wraps: each whole turn adds full rows)."""
    wt = wp.float64(float(sat.shape[1] - 1))
    turns = wp.floor(u / wt)
    return turns * sat_node(sat, wt, v) + sat_node(sat, u - turns * wt, v)


@wp.func
def sat_box_mean(sat: wp.array2d(dtype=wp.vec4d), u0: wp.float64, u1: wp.float64, v0: wp.float64, v1: wp.float64):
    """Weighted mean of the texture over the texel box [u0, u1] × [v0, v1]. [Cro84]"""
    s = sat_prefix(sat, u1, v1) - sat_prefix(sat, u0, v1) - sat_prefix(sat, u1, v0) + sat_prefix(sat, u0, v0)
    if s[3] <= wp.float64(0.0):
        return wp.vec3f(0.0, 0.0, 0.0)
    return wp.vec3f(float(s[0] / s[3]), float(s[1] / s[3]), float(s[2] / s[3]))


def sky_summed_area_table(sky_rgb: np.ndarray) -> np.ndarray:
    """(H+1, W+1, 4) float64 SAT of (L·ΔΩ, ΔΩ) per texel, ΔΩ = solid angle of the texel row.

    [Cro84]; texel rows cover θ∞ ∈ [jπ/H, (j+1)π/H], so ΔΩ = (cos θ_j − cos θ_{j+1})·2π/W.
    """
    h, w = sky_rgb.shape[:2]
    edges = np.cos(np.linspace(0.0, np.pi, h + 1))
    return weighted_summed_area_table(sky_rgb, (edges[:-1] - edges[1:]) * (2.0 * np.pi / w))


# ---------------------------------------------------------------------------------------------
# Lookups and solid angles


@wp.func
def sample_bilinear_wrap_u(tex: wp.array2d(dtype=Any), u: float, v: float):
    """Bilinear lookup at (u, v) ∈ [0,1]², wrapping in u, clamped in v (pixel centres at +½), of a
    texture of colours (vec3f) or of scalars (the sky's colour temperatures)."""
    h = tex.shape[0]
    w = tex.shape[1]
    x = u * float(w) - 0.5
    y = wp.clamp(v * float(h) - 0.5, 0.0, float(h - 1))
    x0 = wp.floor(x)
    y0 = wp.floor(y)
    fx = x - x0
    fy = y - y0
    i0 = int(x0) % w
    if i0 < 0:
        i0 += w
    i1 = (i0 + 1) % w
    j0 = int(y0)
    j1 = wp.min(j0 + 1, h - 1)
    top = tex[j0, i0] * (1.0 - fx) + tex[j0, i1] * fx
    bot = tex[j1, i0] * (1.0 - fx) + tex[j1, i1] * fx
    return top * (1.0 - fy) + bot * fy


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
    return sat_box_mean(sat, u0, wp.min(u1, u0 + wt), wp.max(v0, wp.float64(0.0)), wp.min(v1, ht))

__all__ = [
    "disk_summed_area_table",
    "quad_solid_angle",
    "sample_bilinear_wrap_u",
    "sat_box_mean",
    "sky_footprint_color",
    "sky_summed_area_table",
    "triangle_solid_angle",
    "weighted_summed_area_table",
]
