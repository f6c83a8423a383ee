"""Null geodesics in the Kerr metric, traced backwards from a ZAMO camera on the device.

State y = (r, θ, φ, p_r, p_θ) with the conserved b = p_φ and Carter q (E = −p_t = 1);
equations [JvTFT15] Eq. A.15 (thesis [Z23] Eq. 2.4), integrated with adaptive Runge–Kutta
Cash–Karp [CK90] and the step control of [NR] §17.2. One kernel source serves float32 and
float64 (``wp.overload``) on ``cpu`` and ``cuda``.

Backwards tracing: we integrate in σ = −ζ, so the momenta stay those of the photon arriving at
the camera while the ray runs into the past.

Coordinate singularities
- Spin axis (sinθ → 0): ray constants with b ≠ 0 have a θ turning point before the axis; the
  adaptive step resolves the fast φ swing there. Rays with b = 0 cross the axis; after each step a
  θ outside [0, π] is reflected (θ → −θ or 2π − θ, φ → φ + π, p_θ → −p_θ), which is exact since
  the metric depends on sin²θ and cos²θ only. sin²θ is floored at ``SIN2_FLOOR`` in the
  b/sin²θ terms so that b = 0 exactly never produces 0/0.
- Horizon: Δ → 0 makes p_r = √R/Δ diverge while dr/dσ stays finite; rays are declared
  ``HORIZON`` at r < r_stop (between r₊ and the prograde photon orbit, where no ray turns back).
  Non-finite trial steps are rejected and retried with a smaller step.

Disk: infinitesimally thin, in θ = π/2 between r_in and r_out; opaque by default (the ray ends at
the first hit), optionally see-through (``through``: the first hit is recorded, the ray goes on). A step that changes the
side of the equator is followed by Newton iterations on the length of a Cash–Karp step from its
start so that the step lands on θ = π/2 (the principled form of the thesis' step heuristic,
[Z23] Eq. 4.11): the hit point is the integrator's own solution, accurate to the tolerance.
"""

from __future__ import annotations

from typing import Any

import warp as wp

from .enums import Fate, warp_constants
from .metric import kerr_delta, kerr_rho2, zamo_frame

ESCAPED, HORIZON, DISK, UNRESOLVED = warp_constants(Fate)  # ray fates (the ``fate`` AOV)

# Step control [NR] §17.2.
SAFETY = 0.9
GROW_MAX = 5.0
SHRINK_MIN = 0.1
HIT_NEWTON_ITERS = 8


@wp.func
def kerr_potentials(r: Any, sin2: Any, cos2: Any, a: Any, b: Any, q: Any):
    """(Δ, P, K, R, Θ) of a photon with E = 1, b = p_φ and Carter q, as in [JvTFT15] Eq. A.15:
    P = r² + a² − ab, K = (b − a)² + q, R = P² − ΔK, Θ = q − cos²θ (b²/sin²θ − a²)."""
    a2 = a * a
    delta = kerr_delta(r, a)
    P = r * r + a2 - a * b
    K = (b - a) * (b - a) + q
    R = P * P - delta * K
    Theta = q - cos2 * (b * b / sin2 - a2)
    return delta, P, K, R, Theta


@wp.func
def geodesic_rhs(y: Any, a: Any, b: Any, q: Any, sin2_floor: Any):
    """dy/dσ = −dy/dζ of [JvTFT15] Eq. A.15, including the terms ∝ H (exact Hamiltonian flow):
    H = N/(2ρ²), N = Δ p_r² + p_θ² − R/Δ − Θ with the potentials of :func:`kerr_potentials`."""
    one = type(a)(1.0)
    two = type(a)(2.0)
    r = y[0]
    pr = y[3]
    pth = y[4]
    sn = wp.sin(y[1])
    cs = wp.cos(y[1])
    sin2 = wp.max(sn * sn, sin2_floor)
    cos2 = cs * cs
    a2 = a * a
    delta, P, K, R, Theta = kerr_potentials(r, sin2, cos2, a, b, q)
    rho2 = kerr_rho2(r, cos2, a)
    inv_rho2 = one / rho2
    inv_delta = one / delta
    ddelta = two * r - two
    dR = type(a)(4.0) * r * P - ddelta * K
    dTheta = two * b * b * cs * sn / (sin2 * sin2) - two * a2 * cs * sn  # ∂Θ/∂θ
    N = delta * pr * pr + pth * pth - R * inv_delta - Theta
    dN_dr = ddelta * pr * pr - dR * inv_delta + R * ddelta * inv_delta * inv_delta
    drho2_dth = -two * a2 * cs * sn
    dH_dr = (dN_dr - N * two * r * inv_rho2) * inv_rho2 / two
    dH_dth = (-dTheta - N * drho2_dth * inv_rho2) * inv_rho2 / two
    dr = delta * pr * inv_rho2
    dth = pth * inv_rho2
    dph = (a * P * inv_delta - a + b / sin2) * inv_rho2
    return wp.vector(-dr, -dth, -dph, dH_dr, dH_dth)


@wp.func
def hamiltonian_rel(y: Any, a: Any, b: Any, q: Any, sin2_floor: Any):
    """|H| relative to the magnitude of its largest terms (see module docstring)."""
    sn = wp.sin(y[1])
    cs = wp.cos(y[1])
    sin2 = wp.max(sn * sn, sin2_floor)
    delta, P, K, R, Theta = kerr_potentials(y[0], sin2, cs * cs, a, b, q)
    t1 = delta * y[3] * y[3]
    t2 = y[4] * y[4]
    t3 = R / delta
    N = t1 + t2 - t3 - Theta
    return wp.abs(N) / (wp.abs(t1) + t2 + wp.abs(t3) + wp.abs(Theta))


@wp.func
def frac(x: Any, num: int, den: int):
    """num/den in the precision of ``x``.

    Warp types a Python float expression such as ``37.0 / 378.0`` as float32, so float64
    coefficients must be formed from exactly representable parts in the target type.
    """
    return type(x)(float(num)) / type(x)(float(den))


@wp.func
def rkck_step(y: Any, h: Any, a: Any, b: Any, q: Any, sin2_floor: Any):
    """One Cash–Karp 5(4) step [CK90] (Butcher tableau as in [NR] §17.2): returns (y₅, y₅ − y₄)."""
    k1 = geodesic_rhs(y, a, b, q, sin2_floor)
    k2 = geodesic_rhs(y + h * frac(h, 1, 5) * k1, a, b, q, sin2_floor)
    k3 = geodesic_rhs(y + h * (frac(h, 3, 40) * k1 + frac(h, 9, 40) * k2), a, b, q, sin2_floor)
    k4 = geodesic_rhs(y + h * (frac(h, 3, 10) * k1 - frac(h, 9, 10) * k2 + frac(h, 6, 5) * k3), a, b, q, sin2_floor)
    k5 = geodesic_rhs(
        y + h * (frac(h, -11, 54) * k1 + frac(h, 5, 2) * k2 - frac(h, 70, 27) * k3 + frac(h, 35, 27) * k4),
        a, b, q, sin2_floor,
    )  # fmt: skip
    # The 5th- and 4th-order sums of k1 … k5 are formed before k6's evaluation (the same sums, in
    # the same order), so that k1, k3, k4 and k5 need not be kept through it (registers on a GPU).
    s6 = (
        frac(h, 1631, 55296) * k1
        + frac(h, 175, 512) * k2
        + frac(h, 575, 13824) * k3
        + frac(h, 44275, 110592) * k4
        + frac(h, 253, 4096) * k5
    )
    p5 = frac(h, 37, 378) * k1 + frac(h, 250, 621) * k3 + frac(h, 125, 594) * k4
    # y₅ − y₄: differences of the 5th- and 4th-order weights, reduced exactly.
    pe = frac(h, -277, 64512) * k1 + frac(h, 6925, 370944) * k3 + frac(h, -6925, 202752) * k4 + frac(h, -277, 14336) * k5
    k6 = geodesic_rhs(y + h * s6, a, b, q, sin2_floor)
    y5 = y + h * (p5 + frac(h, 512, 1771) * k6)
    err = h * (pe + frac(h, 277, 7084) * k6)
    return y5, err


@wp.func
def error_ratio(y: Any, err: Any, tol: Any):
    """max_i |err_i| / (tol · scale_i): r relative, angles absolute, momenta relative to |p| + 1."""
    one = type(tol)(1.0)
    e = wp.abs(err[0]) / wp.abs(y[0])
    e = wp.max(e, wp.abs(err[1]))
    e = wp.max(e, wp.abs(err[2]))
    e = wp.max(e, wp.abs(err[3]) / (wp.abs(y[3]) + one))
    e = wp.max(e, wp.abs(err[4]) / (wp.abs(y[4]) + one))
    return e / tol


@wp.func
def reflect_pole(y: Any):
    """Map θ outside [0, π] back by crossing the axis (exact for the b = 0 rays that do)."""
    pi = type(y[0])(wp.pi)
    th = y[1]
    if th < type(th)(0.0):
        return wp.vector(y[0], -th, y[2] + pi, y[3], -y[4])
    if th > pi:
        return wp.vector(y[0], type(th)(2.0) * pi - th, y[2] + pi, y[3], -y[4])
    return y


@wp.func
def wrap_pi(d: Any):
    """Signed angle difference mapped to [−π, π)."""
    two_pi = type(d)(2.0) * type(d)(wp.pi)  # a Python float expression would be float32
    return d - two_pi * wp.floor(d / two_pi + type(d)(0.5))


@wp.func
def wrap_2pi(x: Any):
    two_pi = type(x)(2.0) * type(x)(wp.pi)
    w = x - two_pi * wp.floor(x / two_pi)
    if w >= two_pi:
        w = w - two_pi
    return w


@wp.func
def camera_ray(look: Any, r: Any, theta: Any, a: Any, sin2_floor: Any):
    """Initial state and constants of the photon seen along ``look`` = (fwd, right, up).

    [JvTFT15] Eq. A.9–A.11: camera axes forward = −e_r, up = −e_θ, right = +e_φ; the photon moves
    along n = −N. E_F = 1/(α + ω ϖ n_φ), p_r = E_F ρ n_r/√Δ, p_θ = E_F ρ n_θ, b = E_F ϖ n_φ,
    q = p_θ² + cos²θ (b²/sin²θ − a²) with b/sinθ = E_F (Σ/ρ) n_φ.
    Returns (p_r, p_θ, b, q, Δφ): on the spin axis (|sinθ|² < ``sin2_floor``; sin π rounds to
    1e-16, not 0) every ray has b = 0 and runs in a meridional plane, so the transverse part of n
    is turned onto e_θ by starting the ray at φ + Δφ, Δφ = ±atan2(n_φ, n_θ) (sign of cosθ).
    """
    n_r = look[0]  # n = −N, N_r = −fwd
    n_th = look[2]  # N_θ = −up
    n_ph = -look[1]  # N_φ = right
    alpha, omega, sigma_over_rho = zamo_frame(r, theta, a)
    sn = wp.sin(theta)
    cs = wp.cos(theta)
    rho = wp.sqrt(kerr_rho2(r, cs * cs, a))
    delta = kerr_delta(r, a)
    dphi = type(r)(0.0)
    if sn * sn < sin2_floor:
        dphi = wp.atan2(n_ph, n_th) * wp.sign(cs)
        n_th = wp.sqrt(n_th * n_th + n_ph * n_ph)
        n_ph = type(r)(0.0)
        sn = type(r)(0.0)
    varpi = sigma_over_rho * sn
    e_f = type(r)(1.0) / (alpha + omega * varpi * n_ph)
    pr = e_f * rho * n_r / wp.sqrt(delta)
    pth = e_f * rho * n_th
    b = e_f * varpi * n_ph
    b_over_sin = e_f * sigma_over_rho * n_ph
    q = pth * pth + cs * cs * (b_over_sin * b_over_sin - a * a)
    # A ray whose θ turning point lies inside the floor, "on the axis" (sin²θ_min ≈ b²/(q + a² + b²),
    # from Θ = 0), is traced as the axis-crossing ray b = 0 it is within sin θ_min ≤ √sin2_floor:
    # its look turned onto its meridian, as for a camera on the axis. Followed with b ≠ 0 through
    # the floored b/sin²θ terms it came out up to 7e-2 rad off in float32 (sinθ_min 1e-7 .. 3e-7;
    # tests/kernels/test_pole_rays.py).
    if b != type(r)(0.0) and b * b < sin2_floor * wp.max(q + a * a + b * b, type(r)(0.0)):
        n_th = wp.sqrt(n_th * n_th + n_ph * n_ph) * wp.where(n_th < type(r)(0.0), type(r)(-1.0), type(r)(1.0))
        e_f = type(r)(1.0) / alpha
        pr = e_f * rho * n_r / wp.sqrt(delta)
        pth = e_f * rho * n_th
        b = type(r)(0.0)
        q = pth * pth - cs * cs * a * a
    return pr, pth, b, q, dphi


@wp.func
def escape_direction(y: Any, a: Any, b: Any):
    """Celestial (θ∞, φ∞) of the backward-travelling ray, from its momentum at the final point.

    The local orthonormal momentum components (p_r√Δ/ρ, p_θ/ρ, b/ϖ) are negated (the ray runs
    into the past) and rotated to Cartesian with the spherical basis at (θ, φ). The bending still
    to come beyond r is added in the weak-field limit: a straight line at angle χ from the radial
    direction turns by δ = 2M(1 − cosχ)/(r sinχ) = 2M tan(χ/2)/r away from the radial direction
    (the tail of the 4M/b deflection integral); without it the direction is off by ≈ b/r².
    """
    one = type(a)(1.0)
    r = y[0]
    th = y[1]
    ph = y[2]
    st = wp.sin(th)
    ct = wp.cos(th)
    sp = wp.sin(ph)
    cp = wp.cos(ph)
    rho = wp.sqrt(kerr_rho2(r, ct * ct, a))
    delta = kerr_delta(r, a)
    alpha, omega, sigma_over_rho = zamo_frame(r, th, a)
    vr = -y[3] * wp.sqrt(delta) / rho
    vt = -y[4] / rho
    vp = -b / (sigma_over_rho * wp.max(st, type(a)(1.0e-30)))
    norm = wp.sqrt(vr * vr + vt * vt + vp * vp)
    cos_chi = vr / norm
    sin_chi = wp.sqrt(vt * vt + vp * vp) / norm
    if sin_chi > type(a)(1.0e-12):
        # χ → χ + δ, keeping the transverse direction.
        chi = wp.atan2(sin_chi, cos_chi) + type(a)(2.0) * (one - cos_chi) / (sin_chi * r)
        scale = wp.sin(chi) / (sin_chi * norm)
        vr = wp.cos(chi)
        vt = vt * scale
        vp = vp * scale
    x = vr * st * cp + vt * ct * cp - vp * sp
    yy = vr * st * sp + vt * ct * sp + vp * cp
    z = vr * ct - vt * st
    # atan2 rather than acos: acos loses half the digits near the celestial poles (≈3e-4 in float32).
    return wp.atan2(wp.sqrt(x * x + yy * yy), z), wrap_2pi(wp.atan2(yy, x))


@wp.func
def land_on_equator(y0: Any, h: Any, a: Any, b: Any, q: Any, sin2_floor: Any, tol: Any):
    """Newton iterations on the Cash–Karp step length h* ∈ (0, h] with θ(y0, h*) = π/2."""
    y1, e1 = rkck_step(y0, h, a, b, q, sin2_floor)
    return land_on_equator_from(y0, y1[1], h, a, b, q, sin2_floor, tol)


@wp.func
def land_on_equator_from(y0: Any, th1: Any, h: Any, a: Any, b: Any, q: Any, sin2_floor: Any, tol: Any):
    """:func:`land_on_equator` for a step from ``y0`` of length h whose end's θ, ``th1``, is known
    (the tracer's own step: not computed again)."""
    half_pi = type(h)(0.5) * type(h)(wp.pi)
    d0 = y0[1] - half_pi
    d1 = th1 - half_pi
    hs = h * d0 / (d0 - d1)
    ys = y0  # HIT_NEWTON_ITERS ≥ 1: always the last iterate
    for it in range(HIT_NEWTON_ITERS):
        ys, es = rkck_step(y0, hs, a, b, q, sin2_floor)
        dth = ys[1] - half_pi
        if wp.abs(dth) <= tol * type(h)(1.0e-3):
            break
        slope = -ys[4] / kerr_rho2(ys[0], wp.cos(ys[1]) * wp.cos(ys[1]), a)  # dθ/dσ
        hs = wp.clamp(hs - dth / slope, type(h)(0.0), h)
    return ys, hs


@wp.func
def trace_ray(look: Any, p: Any):
    """Trace one ray with the parameters ``p`` (a ``TraceParams`` struct, kernels/tracer.py);
    returns (fate, steps, y_end, b, q, σ at end, hit y, behind fate, behind y); hit y is the state
    at the (first) disk hit, y_end for a ray that met no disk.

    Opaque (``p.through`` = 0): the ray stops at the first disk hit; the behind values repeat
    (fate, y_end). Through (``p.through`` ≠ 0): fate, y_end, σ and hit y are those of the first
    disk hit exactly as in the opaque mode, and the ray continues through the disk to its final
    fate behind it (escaped, horizon, a second disk hit, or unresolved) with its end state.
    """
    a = p.a
    r_in = p.r_in
    r_out = p.r_out
    tol = p.tol
    sin2_floor = p.sin2_floor
    zero = type(a)(0.0)
    half_pi = type(a)(0.5) * type(a)(wp.pi)
    r_cam = p.r_cam
    pr, pth, b, q, dphi = camera_ray(look, r_cam, p.th_cam, a, sin2_floor)
    y = wp.vector(r_cam, p.th_cam, p.ph_cam + dphi, pr, pth)
    y_first = y  # the first disk hit of a see-through disk (its hit y too)
    sigma_first = zero
    first = int(0)
    fate = UNRESOLVED
    sigma = zero
    h = type(a)(0.05) * r_cam
    steps = int(0)
    has_disk = r_out > r_in
    while steps < p.max_steps:
        h = wp.min(h, type(a)(0.5) * y[0])
        y_new, err = rkck_step(y, h, a, b, q, sin2_floor)
        ratio = error_ratio(y, err, tol)
        if not (ratio <= type(a)(1.0)):  # also catches NaN
            if wp.isfinite(ratio):
                h = h * wp.max(type(a)(SAFETY) * wp.pow(ratio, type(a)(-0.25)), type(a)(SHRINK_MIN))
            else:
                h = h * type(a)(SHRINK_MIN)
            if h < p.h_min:
                break
            continue
        steps += 1
        if has_disk:
            d0 = y[1] - half_pi
            d1 = y_new[1] - half_pi
            crossed = (d0 * d1 < zero) or (d1 == zero and d0 != zero)
            if first != 0 and wp.abs(d0) <= tol:
                crossed = False  # the step leaving the recorded hit, which sits on the equator
            if crossed:
                ys, hs = land_on_equator_from(y, y_new[1], h, a, b, q, sin2_floor, tol)
                if ys[0] >= r_in and ys[0] <= r_out:
                    sigma = sigma + hs
                    y = ys
                    fate = DISK
                    if first != 0 or p.through == 0:
                        break
                    # First hit of a see-through disk: record it, continue from the equator.
                    first = 1
                    y_first = ys
                    sigma_first = sigma
                    fate = UNRESOLVED
                    continue
        y = reflect_pole(y_new)
        sigma = sigma + h
        if y[0] < p.r_stop:
            fate = HORIZON
            break
        if y[0] > p.r_esc:
            fate = ESCAPED
            break
        if not wp.isfinite(y[0] + y[1] + y[2] + y[3] + y[4]):
            break
        grow = type(a)(GROW_MAX)
        if ratio > type(a)(1.0e-4):
            grow = wp.min(type(a)(SAFETY) * wp.pow(ratio, type(a)(-0.2)), grow)
        h = h * grow
    if first == 0:
        return fate, steps, y, b, q, sigma, y, fate, y
    return DISK, steps, y_first, b, q, sigma_first, y_first, fate, y


@wp.func
def end_record(fate: int, y: Any, y_hit: Any, a: Any, b: Any):
    """(θ∞, φ∞) if escaped and (r, φ ∈ [0, 2π), p_r, p_θ) of the disk hit if on the disk, else 0."""
    zero = type(a)(0.0)
    sky = wp.vector(zero, zero)
    if fate == ESCAPED:
        sky_t, sky_p = escape_direction(y, a, b)
        sky = wp.vector(sky_t, sky_p)
    hit = wp.vector(zero, zero, zero, zero)
    if fate == DISK:
        hit = wp.vector(y_hit[0], wrap_2pi(y_hit[2]), y_hit[3], y_hit[4])
    return sky, hit
