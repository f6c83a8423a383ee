"""Independent float64 reference for photon geodesics in the Kerr metric.

This module is the slow, brute-force yardstick the Warp engine in ``kernels/`` is checked against.
It is written differently from the engine on purpose:

* the engine integrates [JvTFT15] Eq. A.15 (first-order equations in r, theta, phi, p_r, p_theta
  built from the potentials R, Theta and P);
* here the covariant Boyer-Lindquist metric g_{mu nu} [BL] is written out component by component,
  its inverse is obtained numerically from those components (the t-phi block inverted as a 2x2
  matrix), and the 8-dimensional Hamiltonian system H = 1/2 g^{mu nu} p_mu p_nu is integrated with
  scipy's DOP853 (an 8th-order Dormand-Prince pair; adaptive steps as in [NR]). The metric
  derivatives in Hamilton's equations come from complex-step differentiation, so no derivative
  is derived by hand.

The potentials R and Theta appear only in the shadow-edge functions (:func:`critical_curve_finite`,
:func:`critical_curve_raw`), which reproduce the closed form of [GPL14]; they are written there
from [Bar73] and used by nothing else.

Conventions (those of ``/work/shared/PHYSICS.md``): G = M = c = 1, Boyer-Lindquist (t, r, theta,
phi), signature (-+++), spin a along +z, |a| < 1 (a < 0 allowed). Photon constants are normalised
to E = -p_t = 1: b = p_phi, q = Carter constant Q / E^2.

Camera: a ZAMO at (r_o, theta_o, phi_o) with orthonormal spatial frame (e_r, e_theta, e_phi);
forward = -e_r, up = -e_theta, right = +e_phi. A look direction N = (N_r, N_theta, N_phi) is a unit
vector in that frame; the photon arriving at the camera travels along n = -N. Rays are traced
backwards in time, i.e. the reference integrates the physical (future-directed) photon with the
affine parameter decreasing; the returned 'lambda' is the (positive) affine length travelled.

Limitations (documented, checked by ValueError where cheap):

* The camera must not sit on the symmetry axis (sin theta_o = 0): the ZAMO frame e_phi is undefined
  there. Rays that later pass over a pole (only possible for b = 0) are followed through it:
  theta simply leaves [0, pi] and is mapped back when results are reported.
* With a disk, a camera exactly in the equatorial plane ignores the crossing at lambda = 0, and a
  ray lying in the plane (N_theta = 0 there) sees the thin disk edge-on, i.e. not at all.
* 'escaped' directions are the local direction of the momentum at r_escape (see
  :func:`_sky_direction` for the exact frame). The bending still to come beyond r_escape is
  b / r_escape^2 rad (M = 1, leading order; tested for a = 0): ~5e-6 rad for b = 5 at the
  default r_escape = 1000. Pass a larger r_escape when a test needs the asymptotic direction, or
  use the same r_escape as the code under test.
"""

import cmath
import math

import numpy as np
from scipy import integrate, optimize, special

#: Complex-step size (W. Squire & G. Trapp, SIAM Rev. 40, 110 (1998)). Im f(x + i h)/h has
#: error O(h^2 f''') and no subtractive cancellation, so any h far below sqrt(eps) gives machine
#: precision; 1e-20 is the customary choice.
COMPLEX_STEP = 1e-20

#: Largest capture margin above r_+, in units of M; see :func:`horizon_stop_radius`.
HORIZON_EPS = 1e-3


# --------------------------------------------------------------------------------------------
# Metric
# --------------------------------------------------------------------------------------------

def horizon_radius(a):
    """Outer event-horizon radius r_+ = 1 + sqrt(1 - a^2). [BL]; valid for |a| < 1."""
    return 1.0 + math.sqrt(1.0 - a * a)


def horizon_stop_radius(a):
    """Radius below which a ray counts as captured: r_+ + min(HORIZON_EPS, (r_ph - r_+)/10),
    r_ph the prograde circular photon orbit [BPT72], the innermost spherical photon orbit.

    A photon moving inward below every spherical photon orbit cannot turn back, so any margin
    under r_ph - r_+ gives the same fates (checked against a 1e-5 margin up to a = 0.9999). The
    margin is kept well clear of r_+ because BL coordinates are singular there: the numerically
    inverted t-phi block (det = -Delta sin^2) and the 1/Delta terms of d_theta H cancel, so
    round-off in the conserved q grows like eps_mach/Delta (~1e-10 at r_+ + 1e-3, a = 0.999;
    ~6e-9 at r_+ + 1e-4).
    """
    r_plus = horizon_radius(a)
    return r_plus + min(HORIZON_EPS, 0.1 * (_photon_orbit_radii(a)[0] - r_plus))


def _metric_components(a, r, s2, c2):
    """Non-zero covariant BL metric components (g_tt, g_tphi, g_rr, g_thth, g_phph). [BL]

    Written in terms of s2 = sin^2 theta and c2 = cos^2 theta so the same code serves real and
    complex (complex-step) arguments. Plain arithmetic only: every operation is analytic.
    """
    rho2 = r * r + a * a * c2
    delta = r * r - 2.0 * r + a * a
    g_tt = -(1.0 - 2.0 * r / rho2)
    g_tph = -2.0 * a * r * s2 / rho2
    g_rr = rho2 / delta
    g_thth = rho2
    g_phph = (r * r + a * a + 2.0 * a * a * r * s2 / rho2) * s2
    return g_tt, g_tph, g_rr, g_thth, g_phph


def _inverse_components(a, r, s2, c2):
    """(g^tt, g^tphi, g^phph, g^rr, g^thth) from the covariant components.

    The t-phi block is inverted as a 2x2 matrix from the numbers g_tt, g_tphi, g_phph (no
    closed-form g^{mu nu} is used); g_rr and g_thth are diagonal.
    """
    g_tt, g_tph, g_rr, g_thth, g_phph = _metric_components(a, r, s2, c2)
    det = g_tt * g_phph - g_tph * g_tph  # = -Delta sin^2(theta) analytically
    return g_phph / det, -g_tph / det, g_tt / det, 1.0 / g_rr, 1.0 / g_thth


def metric(a, r, theta):
    """Covariant BL metric g_{mu nu} as a 4x4 array, index order (t, r, theta, phi). [BL]"""
    g_tt, g_tph, g_rr, g_thth, g_phph = _metric_components(
        a, r, math.sin(theta) ** 2, math.cos(theta) ** 2)
    g = np.zeros((4, 4))
    g[0, 0], g[1, 1], g[2, 2], g[3, 3] = g_tt, g_rr, g_thth, g_phph
    g[0, 3] = g[3, 0] = g_tph
    return g


def inverse_metric(a, r, theta):
    """Contravariant g^{mu nu} (4x4) from :func:`_inverse_components`; order (t, r, theta, phi)."""
    gtt, gtph, gphph, grr, gthth = _inverse_components(
        a, r, math.sin(theta) ** 2, math.cos(theta) ** 2)
    gi = np.zeros((4, 4))
    gi[0, 0], gi[1, 1], gi[2, 2], gi[3, 3] = gtt, grr, gthth, gphph
    gi[0, 3] = gi[3, 0] = gtph
    return gi


def _inverse_and_gradient(a, r, theta):
    """g^{mu nu} and its r- and theta-derivatives by complex-step differentiation.

    Returns (ginv, d_r ginv, d_theta ginv), each a 5-tuple ordered (tt, tphi, phph, rr, thth).
    Re f(x + i h) equals f(x) to O(h^2), so the values come for free from the r-step evaluation.
    """
    h = COMPLEX_STEP
    s, c = math.sin(theta), math.cos(theta)
    f_r = _inverse_components(a, complex(r, h), s * s, c * c)
    sz, cz = cmath.sin(complex(theta, h)), cmath.cos(complex(theta, h))
    f_th = _inverse_components(a, r, sz * sz, cz * cz)
    value = tuple(v.real for v in f_r)
    d_r = tuple(v.imag / h for v in f_r)
    d_th = tuple(v.imag / h for v in f_th)
    return value, d_r, d_th


# --------------------------------------------------------------------------------------------
# Hamiltonian system
# --------------------------------------------------------------------------------------------

def _hamiltonian_terms(a, y):
    """The five terms of 2H = g^{mu nu} p_mu p_nu at y = (t, r, th, ph, p_t, p_r, p_th, p_ph)."""
    _, r, th, _, pt, pr, pth, pph = y
    gtt, gtph, gphph, grr, gthth = _inverse_components(a, r, math.sin(th) ** 2, math.cos(th) ** 2)
    return (gtt * pt * pt, 2.0 * gtph * pt * pph, gphph * pph * pph, grr * pr * pr,
            gthth * pth * pth)


def hamiltonian_rel(a, y):
    """|H| relative to the largest of its terms (near r_+ the terms grow like 1/Delta)."""
    terms = _hamiltonian_terms(a, y)
    return abs(math.fsum(terms)) / max(abs(x) for x in terms)


def hamilton_rhs(a, y):
    """Hamilton's equations dx^mu/dlam = g^{mu nu} p_nu, dp_mu/dlam = -1/2 d_mu g^{ab} p_a p_b.

    Forward in the affine parameter (future-directed for a future-directed p). d_t and d_phi of
    the metric vanish, so dp_t/dlam = dp_phi/dlam = 0 identically.
    """
    _, r, th, _, pt, pr, pth, pph = y
    (gtt, gtph, gphph, grr, gthth), d_r, d_th = _inverse_and_gradient(a, r, th)
    quad = (pt * pt, 2.0 * pt * pph, pph * pph, pr * pr, pth * pth)
    dpr = -0.5 * sum(d * w for d, w in zip(d_r, quad))
    dpth = -0.5 * sum(d * w for d, w in zip(d_th, quad))
    return np.array([gtt * pt + gtph * pph, grr * pr, gthth * pth, gtph * pt + gphph * pph,
                     0.0, dpr, dpth, 0.0])


def carter_q(a, theta, p_theta, b):
    """Carter constant per E^2: q = p_theta^2 + cos^2(theta) (b^2/sin^2(theta) - a^2). [Bar73];
    needs sin(theta) != 0."""
    c2 = math.cos(theta) ** 2
    return p_theta * p_theta + c2 * (b * b / (1.0 - c2) - a * a)


# --------------------------------------------------------------------------------------------
# Camera
# --------------------------------------------------------------------------------------------

def zamo_tetrad(a, r, theta):
    """ZAMO frame at (r, theta) built from metric components. [BPT72] Sec. II.

    Returns (g, u, e_r, e_theta, e_phi, alpha, omega): the 4x4 metric and contravariant 4-vectors
    u = (d_t + omega d_phi)/alpha, e_r = d_r/sqrt(g_rr), e_th = d_th/sqrt(g_thth),
    e_ph = d_ph/sqrt(g_phph), with omega = -g_tphi/g_phph, alpha^2 = -(g_tt - g_tphi^2/g_phph).
    """
    if math.sin(theta) ** 2 < 1e-16:
        raise ValueError("camera on the symmetry axis: the ZAMO frame's e_phi is undefined")
    if r <= horizon_radius(a):
        raise ValueError("camera must be outside the outer horizon")
    g = metric(a, r, theta)
    omega = -g[0, 3] / g[3, 3]
    alpha = math.sqrt(-(g[0, 0] - g[0, 3] ** 2 / g[3, 3]))
    u = np.array([1.0 / alpha, 0.0, 0.0, omega / alpha])
    e_r = np.array([0.0, 1.0 / math.sqrt(g[1, 1]), 0.0, 0.0])
    e_th = np.array([0.0, 0.0, 1.0 / math.sqrt(g[2, 2]), 0.0])
    e_ph = np.array([0.0, 0.0, 0.0, 1.0 / math.sqrt(g[3, 3])])
    return g, u, e_r, e_th, e_ph, alpha, omega


def look_to_momentum(a, camera, look):
    """Covariant photon momentum (p_t, p_r, p_theta, p_phi), scaled to p_t = -1, for a look
    direction N in the ZAMO frame of camera = (r, theta, phi). k = u + n^i e_i with n = -N."""
    r, theta, _ = camera
    n = -np.asarray(look, dtype=float)
    norm = np.linalg.norm(n)
    if not abs(norm - 1.0) < 1e-9:
        raise ValueError(f"look direction must be a unit vector, |N| = {norm}")
    g, u, e_r, e_th, e_ph, _, _ = zamo_tetrad(a, r, theta)
    k = u + n[0] * e_r + n[1] * e_th + n[2] * e_ph
    p = g @ k
    return p / -p[0]


def look_to_constants(a, camera, look):
    """(b, q) of the photon seen along look direction N by a ZAMO at camera = (r, theta, phi).

    b = p_phi and q = p_theta^2 + cos^2(theta)(b^2/sin^2(theta) - a^2), with E = -p_t = 1.
    Sign convention: looking right (N_phi > 0) means the photon moves towards -phi, so b < 0.
    """
    p = look_to_momentum(a, camera, look)
    b = p[3]
    return float(b), float(carter_q(a, camera[1], p[2], b))


# --------------------------------------------------------------------------------------------
# Tracing
# --------------------------------------------------------------------------------------------

def _canonical(theta, phi, p_theta):
    """Map a (theta, phi) that left [0, pi] (a ray over a pole) back: theta -> -theta is the
    point (|theta|, phi + pi), with p_theta reversed. phi wrapped to [0, 2 pi)."""
    theta = math.fmod(theta, 2.0 * math.pi)
    if theta < 0.0:
        theta += 2.0 * math.pi
    if theta > math.pi:
        theta, phi, p_theta = 2.0 * math.pi - theta, phi + math.pi, -p_theta
    return theta, phi % (2.0 * math.pi), p_theta


def _sky_direction(a, y):
    """(theta_inf, phi_inf) of the backward-travel direction at state y.

    The coordinate velocity dx^i/dlam = g^{i nu} p_nu is scaled to the local orthonormal
    lengths, (sqrt(g_rr) dr, sqrt(g_thth) dtheta, sqrt(g_phph) dphi), reversed (backward travel)
    and expressed in Cartesian axes through the flat spherical basis at (theta, phi). This is the
    convention of the brief; the true ZAMO projection would use sqrt(g_phph)(dphi - omega dt)
    and differs by ~2a/r^2 rad (2e-6 at r = 1000), the same order as the bending still to come.
    """
    _, r, th, ph, pt, pr, pth, pph = y
    th, ph, pth = _canonical(th, ph, pth)
    g = metric(a, r, th)
    k = inverse_metric(a, r, th) @ np.array([pt, pr, pth, pph])
    d = -np.array([math.sqrt(g[1, 1]) * k[1], math.sqrt(g[2, 2]) * k[2],
                   math.sqrt(g[3, 3]) * k[3]])
    d /= np.linalg.norm(d)
    st, ct, sp, cp = math.sin(th), math.cos(th), math.sin(ph), math.cos(ph)
    e_r = np.array([st * cp, st * sp, ct])
    e_th = np.array([ct * cp, ct * sp, -st])
    e_ph = np.array([-sp, cp, 0.0])
    x, yy, z = d[0] * e_r + d[1] * e_th + d[2] * e_ph
    return math.acos(max(-1.0, min(1.0, z))), math.atan2(yy, x) % (2.0 * math.pi)


def _event(fun, terminal, direction):
    fun.terminal = terminal
    fun.direction = direction
    return fun


def trace(a, camera, look, disk=None, rtol=1e-11, atol=1e-12, r_escape=None, max_crossings=8):
    """Trace one camera ray backwards in time and classify its fate.

    Integrates the 8-dimensional Hamiltonian system (:func:`hamilton_rhs`, negated so the affine
    parameter runs into the past) with scipy's DOP853 (Hairer, Norsett & Wanner, Solving Ordinary
    Differential Equations I, Sec. II.10; step control as in [NR]), stopping at

    * the horizon, r < :func:`horizon_stop_radius`     -> 'horizon';
    * r > r_escape (default max(1000, 20 r_o))          -> 'escaped';
    * an equatorial crossing (cos theta = 0) with r_in <= r <= r_out, if disk = (r_in, r_out)
      -> 'disk'. Crossings outside the disk restart the integration from the crossing point with
      the event direction reversed (the next crossing necessarily goes the other way); after
      max_crossings of them, or if the affine length exceeds a generous bound, -> 'unresolved'.

    Returns a dict: fate, theta_inf, phi_inf (escaped), r_hit, phi_hit, p_hit (disk; p_hit is the
    covariant (p_t, p_r, p_theta, p_phi) of the physical photon, p_t = -1), b, q, lambda (affine
    length, > 0), and the health of the end state: H_rel (|H| over its largest term), dE, dL
    (absolute changes of p_t, p_phi: zero by construction here) and dQ (|change of Carter q| /
    max(1, |q|)). Fields that do not apply are nan.
    """
    r_o, theta_o, phi_o = (float(x) for x in camera)
    p0 = look_to_momentum(a, camera, look)
    b = float(p0[3])
    q0 = carter_q(a, theta_o, p0[2], b)
    r_stop = horizon_stop_radius(a)
    r_escape = max(1000.0, 20.0 * r_o) if r_escape is None else float(r_escape)
    if not r_o < r_escape:
        raise ValueError("camera must be inside r_escape")
    lam_max = 10.0 * (r_o + r_escape) + 1e4  # a straight escape takes ~ r_o + r_escape

    def rhs(_lam, y):
        return -hamilton_rhs(a, y)

    horizon = _event(lambda _lam, y: y[1] - r_stop, True, -1)
    escape = _event(lambda _lam, y: y[1] - r_escape, True, 1)
    events = [horizon, escape]
    use_disk = disk is not None
    eq_dir = 0.0
    if use_disk:
        r_in, r_out = (float(x) for x in disk)
        if abs(math.cos(theta_o)) < 1e-12:  # camera in the disk plane
            dcos0 = -math.sin(theta_o) * rhs(0.0, np.r_[0.0, r_o, theta_o, phi_o, p0])[2]
            if p0[2] == 0.0 or abs(dcos0) < 1e-14:
                use_disk = False  # ray lies in the plane: the thin disk is seen edge-on
            else:
                eq_dir = -math.copysign(1.0, dcos0)  # ignore the crossing at lambda = 0
    if use_disk:
        equator = _event(lambda _lam, y: math.cos(y[2]), True, eq_dir)
        events.append(equator)

    y = np.r_[0.0, r_o, theta_o, phi_o, p0]
    lam = 0.0
    crossings = 0
    fate = "unresolved"
    while True:
        sol = integrate.solve_ivp(rhs, (lam, lam_max), y, method="DOP853", rtol=rtol, atol=atol,
                                  events=events)
        if sol.status != 1:  # 0: reached lam_max, -1: integrator failure
            y, lam = sol.y[:, -1], sol.t[-1]
            break
        hit = [i for i, te in enumerate(sol.t_events) if te.size]
        i = hit[0]
        y, lam = sol.y_events[i][0], sol.t_events[i][0]
        if i == 0:
            fate = "horizon"
            break
        if i == 1:
            fate = "escaped"
            break
        if r_in <= y[1] <= r_out:
            fate = "disk"
            break
        crossings += 1
        if crossings >= max_crossings:
            break
        dcos = -math.sin(y[2]) * rhs(lam, y)[2]
        equator.direction = -math.copysign(1.0, dcos)

    out = dict(fate=fate, theta_inf=math.nan, phi_inf=math.nan, r_hit=math.nan,
               phi_hit=math.nan, p_hit=np.full(4, math.nan), b=b, q=float(q0),
               **{"lambda": float(lam)})
    th_c, ph_c, pth_c = _canonical(y[2], y[3], y[6])
    if fate == "escaped":
        out["theta_inf"], out["phi_inf"] = _sky_direction(a, y)
    elif fate == "disk":
        out["r_hit"], out["phi_hit"] = float(y[1]), float(ph_c)
        out["p_hit"] = np.array([y[4], y[5], pth_c, y[7]])
    out["H_rel"] = float(hamiltonian_rel(a, y))
    out["dE"] = float(abs(y[4] - p0[0]))
    out["dL"] = float(abs(y[7] - p0[3]))
    out["dQ"] = float(abs(carter_q(a, th_c, pth_c, y[7]) - q0) / max(1.0, abs(q0)))
    return out


# --------------------------------------------------------------------------------------------
# Closed forms: shadow edge
# --------------------------------------------------------------------------------------------

def _photon_orbit_radii(a):
    """Prograde and retrograde circular equatorial photon orbit radii. [BPT72] Sec. II."""
    r1 = 2.0 * (1.0 + math.cos(2.0 / 3.0 * math.acos(-abs(a))))
    r2 = 2.0 * (1.0 + math.cos(2.0 / 3.0 * math.acos(abs(a))))
    return r1, r2


def _bardeen_xi_eta(a, r):
    """Constants (xi, eta) = (b, q) of the spherical photon orbit of radius r. [Bar73]; a != 0."""
    xi = (r * r * (3.0 - r) - a * a * (r + 1.0)) / (a * (r - 1.0))
    eta = r ** 3 * (4.0 * a * a - r * (r - 3.0) ** 2) / (a * a * (r - 1.0) ** 2)
    return xi, eta


def _theta_potential(a, theta, b, q):
    """Theta(theta) = q + a^2 cos^2 - b^2 cot^2 (for E = 1). [Bar73]"""
    c2 = math.cos(theta) ** 2
    return q + a * a * c2 - b * b * c2 / (1.0 - c2)


def _radial_potential(a, r, b, q):
    """R(r) = (r^2 + a^2 - a b)^2 - Delta ((b - a)^2 + q) (for E = 1). [Bar73]"""
    delta = r * r - 2.0 * r + a * a
    return (r * r + a * a - a * b) ** 2 - delta * ((b - a) ** 2 + q)


def critical_curve_raw(a, r_o, theta_o, n=64, return_constants=False):
    """Unnormalised shadow-edge look directions (N_r, N_theta, N_phi), shape (2n, 3). [GPL14]

    For each spherical photon orbit radius r_s with Theta(theta_o) >= 0, the critical photon
    (xi, eta) is projected on the ZAMO frame at (r_o, theta_o): with f = alpha/(1 - omega xi),
    N_right = -xi f/varpi, N_up = +-sqrt(Theta) f/rho, N_fwd = sqrt(R) f/(rho sqrt(Delta)), and
    (N_r, N_theta, N_phi) = (-N_fwd, -N_up, N_right). These are unit vectors analytically (the
    photon is null), which is a check of the formulas; a = 0 is the r_s = 3 circle.
    N_fwd takes the sign of r_o - r_s: a camera inside the photon region (e.g. r_o < 3 for
    a = 0) receives the critical photons of the orbits outside it moving inward, so that part
    of the edge lies more than 90 degrees from forward. (PHYSICS.md writes only the + sign,
    which holds for r_o beyond the photon region.)
    First n rows: the 'up' branch (+), last n rows: the 'down' branch (-). With
    return_constants, also returns the (xi, eta) of each row, shape (2n,) each.
    """
    if math.sin(theta_o) ** 2 < 1e-16:
        raise ValueError("observer on the axis: use a sin(theta_o) > 0")
    t = np.linspace(0.0, math.pi, n)
    if abs(a) < 1e-8:  # Schwarzschild: all critical photons have xi^2 + eta = 27, r_s = 3
        xi = math.sqrt(27.0) * math.sin(theta_o) * np.cos(t)
        eta = 27.0 - xi ** 2
        rs = np.full_like(t, 3.0)
    else:
        r1, r2 = _photon_orbit_radii(a)

        def theta_of(rs):
            return _theta_potential(a, theta_o, *_bardeen_xi_eta(a, rs))

        # The window where Theta(theta_o) >= 0: roots bracketed on a fine grid. At the ends
        # (equatorial orbits, eta = 0) Theta = -xi^2 cot^2(theta_o) <= 0, = 0 for theta_o = pi/2.
        grid = np.linspace(r1, r2, 2001)
        vals = np.array([theta_of(x) for x in grid])
        pos = np.nonzero(vals > 0.0)[0]
        if pos.size == 0:
            raise ValueError("no spherical photon orbit reaches theta_o")
        i, j = pos[0], pos[-1]
        lo = grid[0] if i == 0 else optimize.brentq(theta_of, grid[i - 1], grid[i], xtol=1e-15)
        hi = grid[-1] if j == grid.size - 1 else optimize.brentq(theta_of, grid[j], grid[j + 1],
                                                                 xtol=1e-15)
        rs = lo + (hi - lo) * 0.5 * (1.0 - np.cos(t))  # cluster where the curve turns
        xi, eta = _bardeen_xi_eta(a, rs)

    g = metric(a, r_o, theta_o)
    omega = -g[0, 3] / g[3, 3]
    alpha = math.sqrt(-(g[0, 0] - g[0, 3] ** 2 / g[3, 3]))
    delta = r_o * r_o - 2.0 * r_o + a * a
    rho = math.sqrt(r_o * r_o + a * a * math.cos(theta_o) ** 2)
    varpi = math.sqrt(g[3, 3])
    f = alpha / (1.0 - omega * xi)
    big_theta = np.array([max(0.0, _theta_potential(a, theta_o, x, e)) for x, e in zip(xi, eta)])
    # R has a double root at r_s, R = (r - r_s)^2 (...) >= 0: negatives are round-off.
    big_r = np.array([max(0.0, _radial_potential(a, r_o, x, e)) for x, e in zip(xi, eta)])
    n_right = -xi * f / varpi
    n_up = np.sqrt(big_theta) * f / rho
    n_fwd = np.sign(r_o - rs) * np.sqrt(big_r) * f / (rho * math.sqrt(delta))
    up = np.column_stack([-n_fwd, -n_up, n_right])
    down = np.column_stack([-n_fwd, n_up, n_right])
    raw = np.vstack([up, down])
    if return_constants:
        return raw, np.concatenate([xi, xi]), np.concatenate([eta, eta])
    return raw


def critical_curve_finite(a, r_o, theta_o, n=64):
    """Shadow edge for a ZAMO camera at (r_o, theta_o): look directions (N_r, N_theta, N_phi),
    shape (2n, 3), both branches, normalised. [GPL14]; see :func:`critical_curve_raw`."""
    raw = critical_curve_raw(a, r_o, theta_o, n)
    return raw / np.linalg.norm(raw, axis=1, keepdims=True)


def synge_shadow_angle(r_o):
    """Angular radius of the Schwarzschild shadow seen by a static observer at r_o, measured from
    the forward (towards-the-hole) direction. [Syn66]: sin(theta_sh) = sqrt(27) sqrt(1 - 2/r_o)/r_o;
    theta_sh < pi/2 outside the photon sphere r = 3, > pi/2 inside it. Valid for r_o > 2."""
    if r_o <= 2.0:
        raise ValueError("static observers exist only outside r = 2")
    s = min(1.0, math.sqrt(27.0) * math.sqrt(1.0 - 2.0 / r_o) / r_o)
    psi = math.asin(s)
    return psi if r_o >= 3.0 else math.pi - psi


# --------------------------------------------------------------------------------------------
# Closed forms: Schwarzschild orbit integrals
# --------------------------------------------------------------------------------------------

def _schwarzschild_roots(b):
    """Roots u1 < 0 < u_t < u3 of f(u) = 1/b^2 - u^2 + 2u^3 = 2(u - u1)(u - u_t)(u - u3).

    b > sqrt(27). Trigonometric solution of the cubic, then one Newton step each."""
    if not b > math.sqrt(27.0):
        raise ValueError("need b > sqrt(27) for a turning point")
    # 2u^3 - u^2 + 1/b^2 = 0, u = v + 1/6: v^3 - v/12 + (1/(2b^2) - 1/108) = 0
    p, q = -1.0 / 12.0, 1.0 / (2.0 * b * b) - 1.0 / 108.0
    m = 2.0 * math.sqrt(-p / 3.0)
    theta = math.acos(3.0 * q / (p * m)) / 3.0
    roots = sorted(1.0 / 6.0 + m * math.cos(theta - 2.0 * math.pi * k / 3.0) for k in range(3))

    def newton(u):
        return u - (1.0 / b ** 2 - u * u + 2.0 * u ** 3) / (-2.0 * u + 6.0 * u * u)

    return tuple(newton(u) for u in roots)


def _sweep_to_turning_point(b, u):
    """int_u^{u_t} du'/sqrt(f(u')) for 0 <= u <= u_t, with u' = u_t - s^2 to remove the endpoint
    singularity: the integrand becomes 2/sqrt(2 (u' - u1)(u3 - u')), smooth on
    [0, sqrt(u_t - u)]."""
    u1, ut, u3 = _schwarzschild_roots(b)
    if u > ut:
        raise ValueError("u beyond the turning point")

    def integrand(s):
        w = ut - s * s
        return 2.0 / math.sqrt(2.0 * (w - u1) * (u3 - w))

    val, _ = integrate.quad(integrand, 0.0, math.sqrt(ut - u), epsabs=1e-14, epsrel=1e-13,
                            limit=200)
    return val


def schwarzschild_sweep(b, r_o):
    """Azimuth swept (a = 0, orbital plane) by a photon of impact parameter b > sqrt(27) that
    starts at r_o moving inward, passes its turning point u_t and escapes:
    Delta phi = int_{u_o}^{u_t} du/sqrt(f) + int_0^{u_t} du/sqrt(f), f = 1/b^2 - u^2 + 2u^3,
    u = 1/r (C. G. Darwin, Proc. R. Soc. A 249, 180 (1959)). Requires r_o beyond the turning
    point."""
    return _sweep_to_turning_point(b, 1.0 / r_o) + _sweep_to_turning_point(b, 0.0)


def schwarzschild_deflection_infinity(b):
    """Total light deflection Delta phi - pi for a photon from and to infinity, a = 0.

    Darwin's elliptic form (C. G. Darwin 1959, as written by J.-P. Luminet, A&A 75, 228 (1979);
    neither is in docs/references.md yet): with periastron P = 1/u_t,
    Q^2 = (P - 2)(P + 6), k^2 = (Q - P + 6)/(2Q), sin^2 zeta_inf = (Q - P + 2)/(Q - P + 6),
    deflection = -pi + 4 sqrt(P/Q) [K(k) - F(zeta_inf, k)] (scipy uses the parameter m = k^2).
    """
    _, ut, _ = _schwarzschild_roots(b)
    P = 1.0 / ut
    Q = math.sqrt((P - 2.0) * (P + 6.0))
    m = (Q - P + 6.0) / (2.0 * Q)
    zeta = math.asin(math.sqrt((Q - P + 2.0) / (Q - P + 6.0)))
    return -math.pi + 4.0 * math.sqrt(P / Q) * (special.ellipk(m) - special.ellipkinc(zeta, m))


def _sweep_inward_captured(b, u_o, u):
    """int_{u_o}^{u} du'/sqrt(f(u')) for b < sqrt(27), where f > 0 for all u' > 0 (no turning
    point: min f = f(1/3) = 1/b^2 - 1/27). u may be inf (the photon reaches r = 0)."""
    val, _ = integrate.quad(lambda x: 1.0 / math.sqrt(1.0 / b ** 2 - x * x + 2.0 * x ** 3),
                            u_o, u, epsabs=1e-14, epsrel=1e-13, limit=200)
    return val


def schwarzschild_radius_at(b, r_o, dphi):
    """Radius reached after sweeping azimuth dphi in the orbital plane (a = 0), for a photon of
    impact parameter b that starts at r_o moving inward, as in :func:`schwarzschild_sweep`.

    Inverts the same orbit integral with brentq: on the inward leg, or past the turning point on
    the outward leg (b > sqrt(27)). Returns nan if the photon escapes (b > sqrt(27)) or reaches
    the horizon r = 2 (b < sqrt(27)) before sweeping dphi. Not for b = sqrt(27) exactly.
    """
    u_o = 1.0 / r_o
    if b < math.sqrt(27.0):
        if dphi >= _sweep_inward_captured(b, u_o, 0.5):
            return math.nan
        u = optimize.brentq(lambda x: _sweep_inward_captured(b, u_o, x) - dphi, u_o, 0.5,
                            xtol=1e-15, rtol=1e-14)
        return 1.0 / u
    _, ut, _ = _schwarzschild_roots(b)
    inward = _sweep_to_turning_point(b, u_o)
    if dphi <= inward:
        u = optimize.brentq(lambda x: inward - _sweep_to_turning_point(b, x) - dphi, u_o, ut,
                            xtol=1e-15, rtol=1e-14)
    else:
        if dphi >= inward + _sweep_to_turning_point(b, 0.0):
            return math.nan
        u = optimize.brentq(lambda x: inward + _sweep_to_turning_point(b, x) - dphi, 0.0, ut,
                            xtol=1e-15, rtol=1e-14)
    return 1.0 / u
