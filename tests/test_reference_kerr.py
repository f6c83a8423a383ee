"""Tests of the independent float64 reference (tests/reference_kerr.py) against closed forms.

The reference is what the Warp engine will be judged by, so it is itself checked here against
results that share none of its code: closed-form metric inverses, the [JvTFT15] camera formulas,
Schwarzschild orbit integrals and Darwin's elliptic deflection, the post-Newtonian and strong-
deflection expansions, [Syn66]'s shadow and the [GPL14] shadow edge.

Tolerances are set from the error budget stated next to each one, never from the observed result.
The integrator runs at rtol = 1e-11, atol = 1e-12; conserved quantities then drift by ~1e-12 to
~1e-10 over a ray, so 1e-8 leaves a wide margin while still catching any wrong metric derivative
(which shows up at the 1e-3 level or worse).
"""

import math

import numpy as np
import pytest

from tests import reference_kerr as ref

SQRT27 = math.sqrt(27.0)


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _spherical_basis(theta, phi):
    """Flat-space unit vectors (e_r, e_theta, e_phi) in Cartesian components."""
    st, ct, sp, cp = math.sin(theta), math.cos(theta), math.sin(phi), math.cos(phi)
    return (np.array([st * cp, st * sp, ct]), np.array([ct * cp, ct * sp, -st]),
            np.array([-sp, cp, 0.0]))


def _sky_vector(theta_inf, phi_inf):
    return _spherical_basis(theta_inf, phi_inf)[0]


def _angle_between(u, v):
    """Angle between two unit vectors, accurate also for tiny angles."""
    return 2.0 * math.atan2(np.linalg.norm(u - v), np.linalg.norm(u + v))


# --------------------------------------------------------------------------------------------
# Metric and camera
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("a, expected", [(0.0, 2.0), (0.94, 1.341174), (-0.94, 1.341174),
                                         (0.6, 1.8)])
def test_horizon_radius(a, expected):
    # PHYSICS.md quotes r_+ = 1.341174 for a = 0.94 to 7 digits; the others are exact.
    assert ref.horizon_radius(a) == pytest.approx(expected, abs=5e-7)


@pytest.mark.parametrize("a, r, theta", [(0.0, 7.0, 1.1), (0.9, 3.0, 0.4), (-0.999, 1.2, 2.0),
                                         (0.5, 40.0, math.pi / 2)])
def test_inverse_metric_closed_form(a, r, theta):
    """The numerically inverted t-phi block equals the textbook g^{mu nu} [BL; BPT72]:
    g^tt = -Sigma^2/(rho^2 Delta), g^tphi = -2ar/(rho^2 Delta),
    g^phph = (Delta - a^2 sin^2)/(rho^2 Delta sin^2), g^rr = Delta/rho^2, g^thth = 1/rho^2."""
    s2, c2 = math.sin(theta) ** 2, math.cos(theta) ** 2
    rho2 = r * r + a * a * c2
    delta = r * r - 2 * r + a * a
    sigma2 = (r * r + a * a) ** 2 - a * a * delta * s2
    expected = np.zeros((4, 4))
    expected[0, 0] = -sigma2 / (rho2 * delta)
    expected[0, 3] = expected[3, 0] = -2 * a * r / (rho2 * delta)
    expected[3, 3] = (delta - a * a * s2) / (rho2 * delta * s2)
    expected[1, 1] = delta / rho2
    expected[2, 2] = 1 / rho2
    gi = ref.inverse_metric(a, r, theta)
    # Round-off only: the 2x2 determinant cancels to Delta sin^2 (loses ~log10(g_tphi^2/det)
    # digits, at most ~2 here), so 1e-12 relative.
    np.testing.assert_allclose(gi, expected, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(gi @ ref.metric(a, r, theta), np.eye(4), atol=1e-12)


@pytest.mark.parametrize("a, r, theta", [(0.9, 3.0, 0.7), (-0.5, 12.0, 2.2), (0.999, 1.1, 1.5)])
def test_complex_step_gradient(a, r, theta):
    """Complex-step derivatives: exact against d_r g^rr = d_r (Delta/rho^2) and
    d_theta g^thth = d_theta (1/rho^2); all components against central differences."""
    value, d_r, d_th = ref._inverse_and_gradient(a, r, theta)
    rho2 = r * r + a * a * math.cos(theta) ** 2
    delta = r * r - 2 * r + a * a
    # Machine precision expected (no cancellation in the complex step): 1e-13 relative.
    assert d_r[3] == pytest.approx((2 * r - 2) / rho2 - delta * 2 * r / rho2 ** 2, rel=1e-13)
    assert d_th[4] == pytest.approx(a * a * math.sin(2 * theta) / rho2 ** 2, rel=1e-13, abs=1e-16)
    # Central differences with h = 1e-5 have truncation error ~h^2 f'''/6 ~ 1e-10 * f''' and
    # round-off ~eps f/h ~ 1e-11 f; near r_+ (third case) f''' is ~1e4 larger, so 1e-5 relative.
    h = 1e-5

    def comps(rr, tt):
        return np.array(ref._inverse_components(a, rr, math.sin(tt) ** 2, math.cos(tt) ** 2))

    fd_r = (comps(r + h, theta) - comps(r - h, theta)) / (2 * h)
    fd_th = (comps(r, theta + h) - comps(r, theta - h)) / (2 * h)
    scale = np.abs(np.array(value)) + 1.0
    np.testing.assert_allclose(np.array(d_r) / scale, fd_r / scale, atol=1e-5)
    np.testing.assert_allclose(np.array(d_th) / scale, fd_th / scale, atol=1e-5)


@pytest.mark.parametrize("a, r, theta", [(0.0, 6.0, 1.0), (0.94, 2.0, 1.3), (-0.9, 30.0, 0.2)])
def test_zamo_tetrad(a, r, theta):
    """u.u = -1, e_i.e_j = delta_ij, u.e_i = 0, and alpha = rho sqrt(Delta)/Sigma,
    omega = 2ar/Sigma^2 [BPT72; JvTFT15 App. A]."""
    g, u, e_r, e_th, e_ph, alpha, omega = ref.zamo_tetrad(a, r, theta)
    frame = np.array([u, e_r, e_th, e_ph])
    np.testing.assert_allclose(frame @ g @ frame.T, np.diag([-1.0, 1, 1, 1]), atol=1e-13)
    rho2 = r * r + a * a * math.cos(theta) ** 2
    delta = r * r - 2 * r + a * a
    sigma2 = (r * r + a * a) ** 2 - a * a * delta * math.sin(theta) ** 2
    assert alpha == pytest.approx(math.sqrt(rho2 * delta / sigma2), rel=1e-13)
    assert omega == pytest.approx(2 * a * r / sigma2, rel=1e-13, abs=1e-300)


def test_camera_rejects_axis():
    with pytest.raises(ValueError):
        ref.look_to_constants(0.5, (10.0, 0.0, 0.0), (-1.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        ref.trace(0.5, (10.0, math.pi, 0.0), (-1.0, 0.0, 0.0))


@pytest.mark.parametrize("a", [0.0, 0.6, 0.999, -0.9])
@pytest.mark.parametrize("theta_o", [0.3, math.pi / 2, 2.5])
def test_look_straight_at_hole_has_zero_b(a, theta_o):
    # The ZAMO has zero angular momentum, and so does a photon it sees head-on; only round-off
    # of g_tphi + omega g_phph remains: 1e-13 of g_tphi ~ 2a/r.
    b, q = ref.look_to_constants(a, (10.0, theta_o, 0.3), (-1.0, 0.0, 0.0))
    assert abs(b) < 1e-13


@pytest.mark.parametrize("r_o", [3.5, 10.0, 1000.0])
@pytest.mark.parametrize("psi", [0.1, 0.7, 1.4, 2.5])
def test_schwarzschild_impact_parameter(r_o, psi):
    """a = 0, equatorial camera: |b| = r_o sin(psi)/sqrt(1 - 2/r_o) for a ray at angle psi from
    forward (the static observer's aberration formula, cf. [Syn66]). Sign: looking left
    (N_phi < 0) gives b > 0, looking right gives b < 0; q = 0 for in-plane rays."""
    expected = r_o * math.sin(psi) / math.sqrt(1 - 2 / r_o)
    b_left, q_left = ref.look_to_constants(0.0, (r_o, math.pi / 2, 0.0),
                                           (-math.cos(psi), 0.0, -math.sin(psi)))
    b_right, q_right = ref.look_to_constants(0.0, (r_o, math.pi / 2, 0.0),
                                             (-math.cos(psi), 0.0, math.sin(psi)))
    assert b_left == pytest.approx(expected, rel=1e-13)
    assert b_right == pytest.approx(-expected, rel=1e-13)
    # cos^2(pi/2) = 3.7e-33 in floating point, so q is b^2 * 3.7e-33: zero to round-off.
    assert abs(q_left) < 1e-20 and abs(q_right) < 1e-20


def test_look_to_constants_matches_jvtft15_camera():
    """Metric-built (b, q, p_r) equal the closed-form camera of [JvTFT15] Eqs. A.9-A.11:
    E_F = 1/(alpha + omega varpi n_phi), p_r = E_F rho n_r/sqrt(Delta), p_theta = E_F rho n_theta,
    b = E_F varpi n_phi, with n = -N. Round-off only, 1e-12 relative."""
    rng = np.random.default_rng(11)
    for _ in range(25):
        a = rng.uniform(-0.999, 0.999)
        r = rng.uniform(1.5, 80.0)
        if r <= ref.horizon_radius(a) + 0.05:
            continue
        theta = rng.uniform(0.05, math.pi - 0.05)
        look = _unit(rng.normal(size=3))
        rho2 = r * r + a * a * math.cos(theta) ** 2
        delta = r * r - 2 * r + a * a
        sigma2 = (r * r + a * a) ** 2 - a * a * delta * math.sin(theta) ** 2
        alpha = math.sqrt(rho2 * delta / sigma2)
        omega = 2 * a * r / sigma2
        varpi = math.sqrt(sigma2 / rho2) * math.sin(theta)
        n_r, n_th, n_ph = -look
        e_f = 1 / (alpha + omega * varpi * n_ph)
        b_exp = e_f * varpi * n_ph
        p_th = e_f * math.sqrt(rho2) * n_th
        q_exp = p_th ** 2 + math.cos(theta) ** 2 * (b_exp ** 2 / math.sin(theta) ** 2 - a * a)
        p = ref.look_to_momentum(a, (r, theta, 0.0), look)
        b, q = ref.look_to_constants(a, (r, theta, 0.0), look)
        assert b == pytest.approx(b_exp, rel=1e-12, abs=1e-12)
        assert q == pytest.approx(q_exp, rel=1e-12, abs=1e-12)
        assert p[1] == pytest.approx(e_f * math.sqrt(rho2) * n_r / math.sqrt(delta), rel=1e-12,
                                     abs=1e-12)
        # The photon is null: H vanishes relative to its largest term to round-off.
        assert ref.hamiltonian_rel(a, np.r_[0.0, r, theta, 0.0, p]) < 1e-13


# --------------------------------------------------------------------------------------------
# Integrator health
# --------------------------------------------------------------------------------------------

def test_conservation_random_rays():
    """20 random rays (spins 0 ... 0.999 and -0.9, cameras at r = 50 and r = 6, half of them
    with a disk so the restart at non-disk crossings is exercised): H, E, L, Q conserved.

    E and L are conserved exactly by construction (d_t g = d_phi g = 0 makes dp_t = dp_phi = 0),
    so dE, dL are 0; H and Q test the metric derivatives. Budget: truncation, rtol 1e-11 per
    step over ~1e2-1e3 steps, <~1e-10; plus, for rays ending at the horizon, round-off growing
    like eps_mach/Delta at the stop radius (BL is singular at r_+), ~1e-9 for a = 0.999
    (see horizon_stop_radius). Bound 1e-8.
    """
    rng = np.random.default_rng(2024)
    fates = []
    for a in (0.0, 0.5, 0.9, 0.999, -0.9):
        for r_o, psi_max in ((50.0, 0.25), (6.0, 1.2)):  # shadow radius ~0.1 rad / ~0.75 rad
            for k in range(2):
                theta_o = rng.uniform(0.1 * math.pi, 0.9 * math.pi)
                psi, chi = rng.uniform(0.0, psi_max), rng.uniform(0.0, 2 * math.pi)
                look = (-math.cos(psi), math.sin(psi) * math.cos(chi),
                        math.sin(psi) * math.sin(chi))
                disk = (3.0, 30.0) if k == 1 else None
                res = ref.trace(a, (r_o, theta_o, 1.0), look, disk=disk)
                fates.append(res["fate"])
                assert res["fate"] != "unresolved"
                assert res["lambda"] > 0
                for key in ("H_rel", "dQ", "dL", "dE"):
                    assert res[key] <= 1e-8, (a, r_o, key, res)
    # The sample must actually cover the three terminations, or the test proves less.
    assert {"horizon", "escaped", "disk"} <= set(fates)


def test_radial_rays_affine_length():
    """a = 0 radial photons have dr/dlambda = +-E exactly, so lambda = |Delta r| and the ray
    keeps its (theta, phi). Outward: lambda = r_escape - r_o; inward: r_o - r_stop."""
    camera = (30.0, 1.0, 2.0)
    out = ref.trace(0.0, camera, (1.0, 0.0, 0.0))
    assert out["fate"] == "escaped"
    # Event location by brentq on the dense output: ~1e-12 relative to lambda ~ 1e3.
    assert out["lambda"] == pytest.approx(1000.0 - 30.0, rel=1e-11)
    assert out["theta_inf"] == pytest.approx(1.0, abs=1e-12)
    assert out["phi_inf"] == pytest.approx(2.0, abs=1e-12)
    inward = ref.trace(0.0, camera, (-1.0, 0.0, 0.0))
    assert inward["fate"] == "horizon"
    assert inward["lambda"] == pytest.approx(30.0 - ref.horizon_stop_radius(0.0), rel=1e-11)


# --------------------------------------------------------------------------------------------
# Schwarzschild orbit integrals
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("b", [5.3, 6.0, 10.0, 40.0])
def test_sweep_matches_darwin_elliptic(b):
    """quad of the orbit integral at r_o -> infinity equals Darwin's elliptic deflection.
    sweep(b, r_o) = pi + deflection - arcsin(b/r_o) + O(b^3/r_o^4): the first integral misses
    int_0^{u_o} du/sqrt(f) = arcsin(b u_o) - b^3 u_o^4/4 + ... Both are quadrature-accurate
    to ~1e-12; the remainder is < 1e-13 at r_o = 1e5, ~2.5e-10 * (b/10)^3 at r_o = 1e3."""
    deflection = ref.schwarzschild_deflection_infinity(b)
    for r_o in (1e3, 1e4, 1e5):
        sweep = ref.schwarzschild_sweep(b, r_o)
        predicted = math.pi + deflection - math.asin(b / r_o)
        assert abs(sweep - predicted) <= 2 * b ** 3 / (4 * r_o ** 4) + 1e-11


def test_weak_field_deflection_series():
    """Deflection = 4/b + 15 pi/(4 b^2) + 128/(3 b^3) + 3465 pi/(64 b^4) + 3584/(5 b^5) + ...
    (C. R. Keeton & A. O. Petters, PRD 72, 104006 (2005)). At b = 100 the fifth-order term is
    7.2e-8; what is left after it is the sixth-order term, ~1% of it. Bound 5%."""
    b = 100.0
    d = ref.schwarzschild_deflection_infinity(b)
    four = 4 / b + 15 * math.pi / (4 * b ** 2) + 128 / (3 * b ** 3) + 3465 * math.pi / (64 * b ** 4)
    assert (d - four) == pytest.approx(3584 / (5 * b ** 5), rel=0.05)
    # Plain weak-field sanity bound: 4/b is the leading term; the relative excess is the
    # second-order 15 pi/(16 b) = 2.95/b plus 32/(3 b^2) + ..., below 3.5/b for b >= 50.
    for b in (50.0, 1e3, 1e4):
        excess = ref.schwarzschild_deflection_infinity(b) * b / 4 - 1
        assert 0 < excess < 3.5 / b


@pytest.mark.parametrize("eps", [1e-4, 1e-6])
def test_strong_deflection_limit(eps):
    """Near b_c = sqrt(27): deflection = -log(b/b_c - 1) + log(216 (7 - 4 sqrt 3)) - pi + O(eps
    log eps) (V. Bozza, PRD 66, 103001 (2002)). Correction terms are O(eps |log eps|) with O(1)
    coefficients; bound 2 eps |log eps|."""
    d = ref.schwarzschild_deflection_infinity(SQRT27 * (1 + eps))
    sdl = -math.log(eps) + math.log(216 * (7 - 4 * math.sqrt(3))) - math.pi
    assert abs(d - sdl) < 2 * eps * abs(math.log(eps))


@pytest.mark.parametrize("b_abs", [5.5, 8.0, 30.0])
def test_trace_equatorial_schwarzschild_sweep(b_abs):
    """a = 0, camera on the equator at r_o = 1e3, in-plane look direction to the right: the
    backward ray sweeps +phi by schwarzschild_sweep(b, r_o) and ends at theta = pi/2.

    r_escape = 1e7 so the bending still to come (~b/r_escape^2 < 1e-12) is negligible; the
    integrator error on phi is ~1e-10 (rtol 1e-11 over a few hundred steps); bound 1e-8.
    """
    r_o = 1e3
    psi = math.asin(b_abs * math.sqrt(1 - 2 / r_o) / r_o)
    res = ref.trace(0.0, (r_o, math.pi / 2, 0.0), (-math.cos(psi), 0.0, math.sin(psi)),
                    r_escape=1e7)
    assert res["fate"] == "escaped"
    assert res["b"] == pytest.approx(-b_abs, rel=1e-12)
    expected = ref.schwarzschild_sweep(b_abs, r_o) % (2 * math.pi)
    dphi = (res["phi_inf"] - expected + math.pi) % (2 * math.pi) - math.pi
    assert abs(dphi) < 1e-8
    assert res["theta_inf"] == pytest.approx(math.pi / 2, abs=1e-8)
    # At the default r_escape = 2e4 the bending still to come is b/r_escape^2 (1.4e-8 ...
    # 7.5e-8 here; next order is O(1/r_escape) smaller). Integration error ~1e-10 is <1% of it.
    r_e = 20 * r_o
    short = ref.trace(0.0, (r_o, math.pi / 2, 0.0), (-math.cos(psi), 0.0, math.sin(psi)))
    missing = (short["phi_inf"] - expected + math.pi) % (2 * math.pi) - math.pi
    assert missing == pytest.approx(res["b"] / r_e ** 2, rel=0.05)


@pytest.mark.parametrize("camera, look", [
    ((1e3, 0.3 * math.pi, 1.0), (-0.999, 0.02, -0.03)),       # tilted plane, looking left
    ((1e3, 0.3 * math.pi, 4.0), (-0.999, -math.sqrt(1 - 0.999 ** 2), 0.0)),  # over the pole
    ((200.0, 2.0, 5.0), (-0.97, 0.2, 0.1)),
])
def test_trace_tilted_plane_schwarzschild(camera, look):
    """Spherical symmetry: for a = 0 any ray stays in the plane of (camera position, look
    direction) and sweeps schwarzschild_sweep(L, r_o), L = sqrt(q + b^2) the total angular
    momentum. Exercises theta motion, b > 0 and a pass over the pole (b = 0, theta < 0 inside
    the integration). Same budget as the equatorial test; bound 1e-8 rad on the sky."""
    look = _unit(look)
    r_o, theta_o, phi_o = camera
    b, q = ref.look_to_constants(0.0, camera, look)
    psi = math.acos(-look[0])
    L = math.sqrt(q + b * b)
    assert L == pytest.approx(r_o * math.sin(psi) / math.sqrt(1 - 2 / r_o), rel=1e-10)
    e_r, e_th, e_ph = _spherical_basis(theta_o, phi_o)
    n_cart = look[0] * e_r + look[1] * e_th + look[2] * e_ph
    t_hat = _unit(n_cart - (n_cart @ e_r) * e_r)
    sweep = ref.schwarzschild_sweep(L, r_o)
    expected = math.cos(sweep) * e_r + math.sin(sweep) * t_hat
    res = ref.trace(0.0, camera, look, r_escape=1e7)
    assert res["fate"] == "escaped"
    assert _angle_between(_sky_vector(res["theta_inf"], res["phi_inf"]), expected) < 1e-8


# --------------------------------------------------------------------------------------------
# Shadows
# --------------------------------------------------------------------------------------------

def _fate_boundary(a, camera, look_of, lo, hi, tol):
    """Bisection on a look-angle parameter between 'horizon' (at lo) and 'escaped' (at hi)."""
    assert ref.trace(a, camera, look_of(lo))["fate"] == "horizon"
    assert ref.trace(a, camera, look_of(hi))["fate"] == "escaped"
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        fate = ref.trace(a, camera, look_of(mid))["fate"]
        assert fate in ("horizon", "escaped")
        lo, hi = (mid, hi) if fate == "horizon" else (lo, mid)
    return 0.5 * (lo + hi)


@pytest.mark.parametrize("r_o, lo, hi", [(6.0, 0.0, math.pi / 2), (10.0, 0.0, math.pi / 2),
                                         (50.0, 0.0, math.pi / 2),
                                         (2.5, math.pi / 2, math.pi)])  # inside r = 3
def test_synge_shadow_by_bisection(r_o, lo, hi):
    """a = 0: the horizon/escape boundary in the look angle psi from forward is [Syn66]'s
    shadow radius. Bisection to 1e-8; a ray 1e-8 from critical winds only ~3 times round the
    photon sphere, where integration errors (~1e-11) shift the boundary by far less. Bound
    1e-7 (brief: ~1e-6). r_o = 2.5 checks the branch with theta_sh > pi/2."""
    def look_of(psi):
        return (-math.cos(psi), 0.0, math.sin(psi))

    psi_c = _fate_boundary(0.0, (r_o, math.pi / 2, 0.0), look_of, lo, hi, 1e-8)
    assert abs(psi_c - ref.synge_shadow_angle(r_o)) < 1e-7


def test_synge_branches():
    assert ref.synge_shadow_angle(3.0) == pytest.approx(math.pi / 2, abs=1e-7)
    assert ref.synge_shadow_angle(2.5) > math.pi / 2
    # Far away: theta_sh -> sqrt(27)/r_o (first order in 1/r_o).
    assert ref.synge_shadow_angle(1e6) == pytest.approx(SQRT27 / 1e6, rel=2e-6)
    with pytest.raises(ValueError):
        ref.synge_shadow_angle(2.0)


@pytest.mark.parametrize("r_o, theta_o", [(50.0, math.pi / 2), (10.0, 0.4), (4.0, 2.0),
                                         (2.5, 1.0)])  # inside the photon sphere
def test_critical_curve_schwarzschild_is_synge_circle(r_o, theta_o):
    """For a = 0 the [GPL14] curve is the circle of [Syn66] radius about forward (beyond 90
    degrees for r_o < 3), and the raw GPL14 vectors are already unit (null photon) -- both to
    round-off."""
    raw = ref.critical_curve_raw(0.0, r_o, theta_o, n=32)
    np.testing.assert_allclose(np.linalg.norm(raw, axis=1), 1.0, atol=1e-13)
    angle = np.arccos(-raw[:, 0])
    np.testing.assert_allclose(angle, ref.synge_shadow_angle(r_o), atol=1e-12)


@pytest.mark.parametrize("a, r_o, theta_o", [(0.9, 50.0, math.pi / 2), (0.999, 8.0, 0.5),
                                             (-0.7, 20.0, 2.3)])
def test_critical_curve_consistent_with_camera(a, r_o, theta_o):
    """The [GPL14] projection is built from R, Theta; the camera from the metric. They agree:
    the raw vectors are unit (the critical photon is null), and sending each back through
    look_to_constants returns the spherical-orbit constants (xi, eta) [Bar73] it came from.
    Round-off only; near the branch ends sqrt(Theta) amplifies it, so 1e-9."""
    raw, xi, eta = ref.critical_curve_raw(a, r_o, theta_o, n=24, return_constants=True)
    np.testing.assert_allclose(np.linalg.norm(raw, axis=1), 1.0, atol=1e-12)
    for look, x, e in zip(raw, xi, eta):
        b, q = ref.look_to_constants(a, (r_o, theta_o, 0.0), _unit(look))
        assert b == pytest.approx(x, abs=1e-9)
        assert q == pytest.approx(e, abs=1e-9)


@pytest.mark.parametrize("a, theta_o", [(0.9, math.pi / 2), (-0.6, 1.0)])
def test_critical_curve_distant_limit_is_bardeen(a, theta_o):
    """r_o -> infinity: r_o (N_right, N_up) -> Bardeen's (alpha, beta) = (-xi/sin theta_o,
    +-sqrt(eta + a^2 cos^2 - xi^2 cot^2)) [Bar73]. Corrections are O(M/r_o) = 1e-7 relative
    at r_o = 1e7; bound 1e-6 (of the shadow size ~5)."""
    r_o = 1e7
    raw, xi, eta = ref.critical_curve_raw(a, r_o, theta_o, n=16, return_constants=True)
    alpha_b = -xi / math.sin(theta_o)
    beta_sq = eta + a * a * math.cos(theta_o) ** 2 - xi ** 2 / math.tan(theta_o) ** 2
    beta_b = np.sqrt(np.maximum(beta_sq, 0.0))
    n = raw.shape[0] // 2
    np.testing.assert_allclose(r_o * raw[:, 2], alpha_b, atol=5e-6)
    np.testing.assert_allclose(r_o * -raw[:n, 1], beta_b[:n], atol=5e-6)   # 'up' branch
    np.testing.assert_allclose(r_o * -raw[n:, 1], -beta_b[n:], atol=5e-6)  # 'down' branch


def _scale_offset(look, s):
    """Scale a look direction's angular offset from forward by s, keeping its orientation."""
    n_fwd = -look[0]
    trans = np.array(look[1:])
    delta = math.atan2(np.linalg.norm(trans), n_fwd)
    t_hat = trans / np.linalg.norm(trans)
    return np.array([-math.cos(s * delta), *(math.sin(s * delta) * t_hat)])


@pytest.mark.parametrize("a, r_o, theta_o, eps", [(0.9, 50.0, math.pi / 2, 0.02),
                                                  (0.9, 50.0, math.pi / 2, 1e-5),
                                                  (-0.9, 20.0, 0.3 * math.pi, 1e-5),
                                                  (0.9, 3.0, 0.4 * math.pi, 1e-4)])
def test_critical_curve_separates_fates(a, r_o, theta_o, eps):
    """Look directions with the offset from forward scaled by 1 - eps fall into the hole, by
    1 + eps escape. eps = 0.02 (brief) is a coarse check; eps = 1e-5 (~1e-6 rad at r_o = 50)
    tests the [GPL14] curve far beyond any integration error (boundary shift ~1e-10 rad).
    Includes both equatorial ends of the curve (N_up = 0) and both branches, and a camera at
    r_o = 3 inside the photon region (r_ph = 1.56 ... 3.91 for a = 0.9), whose edge is partly
    behind it (N_fwd < 0)."""
    curve = ref.critical_curve_finite(a, r_o, theta_o, n=12)
    for i in (0, 3, 6, 11, 14, 20):
        look = curve[i]
        inner = ref.trace(a, (r_o, theta_o, 0.0), _scale_offset(look, 1 - eps))
        outer = ref.trace(a, (r_o, theta_o, 0.0), _scale_offset(look, 1 + eps))
        assert inner["fate"] == "horizon", (i, inner)
        assert outer["fate"] == "escaped", (i, outer)


# --------------------------------------------------------------------------------------------
# Disk
# --------------------------------------------------------------------------------------------

def _meridional_prediction(r_o, theta_o, psi, s, disk):
    """a = 0 prediction for a look at angle psi from forward, tilted down (s = +1, towards +e_th)
    or up (s = -1), from a camera at phi = 0: the ray stays in the x-z plane, where its polar
    angle chi = theta_o + s * (azimuth swept). Equatorial nodes are chi = pi/2 + k pi; at each
    node the radius follows from the orbit integral. Returns (fate, r_hit, phi_hit)."""
    L = r_o * math.sin(psi) / math.sqrt(1 - 2 / r_o)
    k = math.floor((theta_o - math.pi / 2) / math.pi) if s > 0 else math.ceil(
        (theta_o - math.pi / 2) / math.pi)
    while True:
        chi_node = math.pi / 2 + k * math.pi
        sweep = s * (chi_node - theta_o)
        if sweep > 1e-9:  # a camera on the equator ignores the node it sits on
            r = ref.schwarzschild_radius_at(L, r_o, sweep)
            if math.isnan(r):
                return ("escaped" if L > SQRT27 else "horizon"), math.nan, math.nan
            if disk[0] <= r <= disk[1]:
                return "disk", r, (0.0 if math.sin(chi_node) > 0 else math.pi)
        k += s


def _flat_look(camera_xyz, theta_o, target_xyz):
    """Look direction (N_r, N_th, N_ph) of a straight line from the camera to a target."""
    d = _unit(np.asarray(target_xyz) - np.asarray(camera_xyz))
    e_r, e_th, e_ph = _spherical_basis(theta_o, 0.0)
    return np.array([d @ e_r, d @ e_th, d @ e_ph])


DISK = (6.0, 40.0)
THETA_DISK_CAM = 0.45 * math.pi  # 9 degrees above the disk plane


def test_disk_forward_ray_misses():
    """Looking straight at the hole from theta = 0.45 pi (a = 0): a radial ray keeps
    theta = 0.45 pi and never reaches the equator, so it ends at the horizon despite the disk."""
    res = ref.trace(0.0, (50.0, THETA_DISK_CAM, 0.0), (-1.0, 0.0, 0.0), disk=DISK)
    assert res["fate"] == "horizon"


def test_disk_near_side_flat_estimate():
    """A ray aimed (in flat space) at the disk's near side at r = 20 hits it. Light bends
    towards the hole, so r_hit is somewhat below 20; for a = 0 and 0.9 it must stay within the
    brief's 20% of the flat-space estimate (the bending over this ~30 M path is ~0.1 rad)."""
    cam = 50.0 * np.array([math.sin(THETA_DISK_CAM), 0.0, math.cos(THETA_DISK_CAM)])
    look = _flat_look(cam, THETA_DISK_CAM, (20.0, 0.0, 0.0))
    for a in (0.0, 0.9):
        res = ref.trace(a, (50.0, THETA_DISK_CAM, 0.0), look, disk=DISK)
        assert res["fate"] == "disk"
        assert abs(res["r_hit"] / 20.0 - 1) < 0.2
        # The photon at the hit is null and has the camera's constants, p_t = -1.
        p = res["p_hit"]
        assert p[0] == -1.0 and p[3] == pytest.approx(res["b"], abs=1e-12)
        y = np.r_[0.0, res["r_hit"], math.pi / 2, res["phi_hit"], p]
        assert ref.hamiltonian_rel(a, y) < 1e-8
        assert res["q"] == pytest.approx(p[2] ** 2, rel=1e-8)  # cos(theta) = 0 at the hit


@pytest.mark.parametrize("theta_o, psi, s", [
    (THETA_DISK_CAM, 0.12, +1),   # near side, in front of the hole
    (THETA_DISK_CAM, 0.035, +1),  # L < sqrt(27), doomed, but hits the near side (r ~ 9) first
    (THETA_DISK_CAM, 0.2, -1),    # over the pole (b = 0), far side behind the hole
    (THETA_DISK_CAM, 0.13, -1),   # closer to the shadow: far side, after a longer sweep
    (math.pi / 2, 0.15, +1),      # camera in the disk plane: its own node is ignored
    (THETA_DISK_CAM, 0.015, +1),  # crosses the plane in the gap (r ~ 4.5 < r_in), restarts
    (THETA_DISK_CAM, 0.01, +1),   # falls in before reaching the plane
    (0.3 * math.pi, 0.4, +1),     # steep look down: near side at r ~ 23
    (0.3 * math.pi, 1.1, +1),     # crosses the plane beyond r_out (r ~ 45), then escapes
])
def test_disk_meridional_exact(theta_o, psi, s):
    """a = 0, ray in the camera's meridional plane: fate, r_hit and phi_hit against the exact
    orbit integral (schwarzschild_radius_at, quad + brentq, ~1e-12). Integrator error on r at
    a crossing ~1e-10 relative (event located on the DOP853 dense output); bound 1e-8."""
    r_o = 50.0
    look = (-math.cos(psi), s * math.sin(psi), 0.0)
    fate, r_hit, phi_hit = _meridional_prediction(r_o, theta_o, psi, s, DISK)
    res = ref.trace(0.0, (r_o, theta_o, 0.0), look, disk=DISK)
    assert res["fate"] == fate
    if fate == "disk":
        assert res["r_hit"] == pytest.approx(r_hit, rel=1e-8)
        assert abs((res["phi_hit"] - phi_hit + 1) % (2 * math.pi) - 1) < 1e-8


def test_disk_restart_is_transparent():
    """A ray that crosses the plane outside the disk and escapes must reach the same sky point
    as with no disk at all: the restart at the crossing changes only the step sequence. Both
    are integrated to ~1e-10; bound 1e-8 rad. With max_crossings = 1 it is 'unresolved'."""
    look = (-math.cos(1.1), math.sin(1.1), 0.0)  # crosses the plane at r ~ 45 > r_out
    for a, camera in ((0.0, (50.0, 0.3 * math.pi, 0.0)), (0.9, (50.0, 0.3 * math.pi, 1.0))):
        free = ref.trace(a, camera, look)
        with_disk = ref.trace(a, camera, look, disk=DISK)
        assert free["fate"] == with_disk["fate"] == "escaped"
        assert _angle_between(_sky_vector(free["theta_inf"], free["phi_inf"]),
                              _sky_vector(with_disk["theta_inf"], with_disk["phi_inf"])) < 1e-8
        assert ref.trace(a, camera, look, disk=DISK, max_crossings=1)["fate"] == "unresolved"


def test_disk_edge_on_from_the_plane():
    """A camera in the disk plane looking along it (N_theta = 0) sees the zero-thickness disk
    edge-on: the ray stays in the plane by reflection symmetry and the result equals no disk."""
    camera, look = (50.0, math.pi / 2, 0.0), (-math.cos(0.3), 0.0, math.sin(0.3))
    for a in (0.0, 0.9):
        free = ref.trace(a, camera, look)
        with_disk = ref.trace(a, camera, look, disk=DISK)
        assert with_disk["fate"] == free["fate"] == "escaped"
        assert with_disk["phi_inf"] == free["phi_inf"]


def test_horizon_stop_margin_does_not_change_fates(monkeypatch):
    """Capture is declared at horizon_stop_radius, below the innermost spherical photon orbit.
    Moving the stop to r_+ + 1e-5 must not change any fate. a = 0.999 rays just inside and just
    outside the shadow edge (offset scaled by 1 -+ 1e-3) graze the photon orbits, the
    prograde ones within ~0.01 M of r_+; plus wide-angle rays from r_o = 4."""
    a = 0.999
    assert ref.horizon_radius(a) < ref.horizon_stop_radius(a) < ref._photon_orbit_radii(a)[0]
    camera = (50.0, 0.45 * math.pi, 0.0)
    curve = ref.critical_curve_finite(a, camera[0], camera[1], n=4)
    cases = [(camera, _scale_offset(look, s)) for look in curve[:4] for s in (0.999, 1.001)]
    cases += [((4.0, 1.0, 0.0), (-math.cos(psi), 0.0, math.sin(psi))) for psi in (1.5, 2.5, 3.0)]
    fates = [ref.trace(a, cam, look)["fate"] for cam, look in cases]
    monkeypatch.setattr(ref, "horizon_stop_radius", lambda a: ref.horizon_radius(a) + 1e-5)
    assert [ref.trace(a, cam, look)["fate"] for cam, look in cases] == fates
    assert "horizon" in fates and "escaped" in fates
