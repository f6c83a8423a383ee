"""Tests of kernels/disk.py against independent references.

The Boyer–Lindquist metric, circular-orbit angular velocity, ZAMO frame, null momenta and the
thesis' Eq. 4.1 are written out here independently of the module (G = M = c = 1, (−+++)).
"""

import warnings

import numpy as np
import pytest
from scipy.optimize import brentq, minimize_scalar

from kernels import disk

SPINS = (-0.999, -0.9, -0.5, 0.0, 0.5, 0.94, 0.998)
HALF_PI = 0.5 * np.pi


# --- independent Kerr geometry --------------------------------------------------------------


def bl_metric(r, theta, a):
    """Covariant Boyer–Lindquist metric g_μν, order (t, r, θ, φ)."""
    s2, c2 = np.sin(theta) ** 2, np.cos(theta) ** 2
    rho2 = r * r + a * a * c2
    delta = r * r - 2.0 * r + a * a
    g = np.zeros((4, 4), dtype=np.result_type(r, float))  # complex for complex-step derivatives
    g[0, 0] = -(1.0 - 2.0 * r / rho2)
    g[0, 3] = g[3, 0] = -2.0 * a * r * s2 / rho2
    g[1, 1] = rho2 / delta
    g[2, 2] = rho2
    g[3, 3] = (r * r + a * a + 2.0 * a * a * r * s2 / rho2) * s2
    return g


def horizon(a):
    return 1.0 + np.sqrt(1.0 - a * a)


def circular_omega(r, a, h=1e-30):
    """Ω of the +φ circular equatorial geodesic: ∂_r g_tt + 2Ω ∂_r g_tφ + Ω² ∂_r g_φφ = 0
    (complex-step derivative ∂_r g = Im g(r + ih)/h, exact to rounding)."""
    dg = bl_metric(complex(r, h), HALF_PI, a).imag / h
    dtt, dtp, dpp = dg[0, 0], dg[0, 3], dg[3, 3]
    return (-dtp + np.sqrt(dtp * dtp - dtt * dpp)) / dpp


def circular_u(r, a):
    """Contravariant u^μ of the +φ circular equatorial orbit, normalised with the metric."""
    g = bl_metric(r, HALF_PI, a)
    om = circular_omega(r, a)
    ut = 1.0 / np.sqrt(-(g[0, 0] + 2.0 * g[0, 3] * om + g[3, 3] * om * om))
    return np.array([ut, 0.0, 0.0, ut * om])


def zamo_u(r, theta, a):
    """ZAMO 4-velocity and (α, ω) from the metric."""
    g = bl_metric(r, theta, a)
    omega = -g[0, 3] / g[3, 3]
    alpha = np.sqrt(g[0, 3] ** 2 / g[3, 3] - g[0, 0])
    return np.array([1.0, 0.0, 0.0, omega]) / alpha, alpha, omega


def photon_p(r, theta, a, b, q, sign_r=1.0, sign_theta=1.0):
    """Covariant null momentum (−1, p_r, p_θ, b) with Carter constant q, from g^μν p_μ p_ν = 0."""
    ginv = np.linalg.inv(bl_metric(r, theta, a))
    p_theta2 = q - np.cos(theta) ** 2 * (b * b / np.sin(theta) ** 2 - a * a)
    p_theta = sign_theta * np.sqrt(p_theta2)
    rest = ginv[0, 0] - 2.0 * ginv[0, 3] * b + ginv[3, 3] * b * b + ginv[2, 2] * p_theta2
    p_r = sign_r * np.sqrt(-rest / ginv[1, 1])
    return np.array([-1.0, p_r, p_theta, b])


def energy_from_metric(r, a):
    u = circular_u(r, a)
    return -(bl_metric(r, HALF_PI, a)[0] @ u)


def plunging_u_independent(r, a):
    """u^μ of gas plunging from the ISCO: lower-index (−E, u_r, 0, L) raised with inv(g)."""
    r_isco = float(disk.isco_radius(a))
    g_isco = bl_metric(r_isco, HALF_PI, a)
    u_low_isco = g_isco @ circular_u(r_isco, a)
    E, L = -u_low_isco[0], u_low_isco[3]
    ginv = np.linalg.inv(bl_metric(r, HALF_PI, a))
    tp = ginv[0, 0] * E * E - 2.0 * ginv[0, 3] * E * L + ginv[3, 3] * L * L
    u_r_low = -np.sqrt(max(-1.0 - tp, 0.0) / ginv[1, 1])  # inward
    return ginv @ np.array([-E, u_r_low, 0.0, L])


# --- radii -----------------------------------------------------------------------------------


def test_isco_values():
    assert disk.isco_radius(0.94) == pytest.approx(2.023593, abs=1e-6)
    assert disk.isco_radius(0.0) == pytest.approx(6.0, abs=1e-12)
    assert disk.isco_radius(-1.0) == pytest.approx(9.0, abs=1e-12)
    assert disk.isco_radius(-(1.0 - 1e-12)) == pytest.approx(9.0, abs=1e-3)
    assert disk.isco_radius(1.0) == pytest.approx(1.0, abs=1e-12)
    r = disk.isco_radius(np.array(SPINS))
    assert r.shape == (len(SPINS),) and np.all(np.diff(r) < 0)


@pytest.mark.parametrize("a", SPINS)
def test_isco_is_minimum_of_energy(a):
    """Independent: the ISCO is where the circular orbit's E(r) (from the metric) is minimal."""
    h = 1e-4
    dE = lambda r: (energy_from_metric(r + h, a) - energy_from_metric(r - h, a)) / (2.0 * h)
    r_isco = float(disk.isco_radius(a))
    root = brentq(dE, 0.5 * (r_isco + horizon(a)) + 0.2 * (r_isco - horizon(a)), 3.0 * r_isco, xtol=1e-12)
    assert root == pytest.approx(r_isco, rel=1e-6)


# --- emitters ---------------------------------------------------------------------------------


@pytest.mark.parametrize("a", SPINS)
def test_keplerian_emitter(a):
    r_isco = float(disk.isco_radius(a))
    radii = r_isco * np.array([1.0, 1.3, 3.0, 10.0, 100.0])
    om, ut = disk.kepler_omega(radii, a), disk.emitter_ut(radii, a)
    E, L = disk.emitter_energy(radii, a), disk.emitter_angmom(radii, a)
    for i, r in enumerate(radii):
        g = bl_metric(r, HALF_PI, a)
        assert om[i] == pytest.approx(circular_omega(r, a), rel=1e-13)
        u = ut[i] * np.array([1.0, 0.0, 0.0, om[i]])
        assert u @ g @ u == pytest.approx(-1.0, abs=1e-12)
        u_low = g @ u
        assert E[i] == pytest.approx(-u_low[0], rel=1e-12)
        assert L[i] == pytest.approx(u_low[3], rel=1e-12)


@pytest.mark.parametrize("a", SPINS)
def test_plunging_emitter(a):
    r_isco, r_h = float(disk.isco_radius(a)), horizon(a)
    radii = r_h + (r_isco - r_h) * np.array([0.02, 0.2, 0.5, 0.9, 0.999])
    ut, ur, uphi = disk.plunging_emitter_u(radii, a)
    E, L = disk.emitter_energy(r_isco, a), disk.emitter_angmom(r_isco, a)
    for i, r in enumerate(radii):
        g = bl_metric(r, HALF_PI, a)
        u = np.array([ut[i], ur[i], 0.0, uphi[i]])
        assert u @ g @ u == pytest.approx(-1.0, abs=1e-10)
        assert ur[i] < 0.0
        u_low = g @ u
        assert -u_low[0] == pytest.approx(E, rel=1e-10) and u_low[3] == pytest.approx(L, rel=1e-10)
        # the reference's u^r comes from a cancelling difference of O(1) terms: ~1e-9 absolute
        np.testing.assert_allclose(u, plunging_u_independent(r, a), rtol=1e-10, atol=5e-9)
    # continuous with the Keplerian orbit at the ISCO
    ut0, ur0, uphi0 = disk.plunging_emitter_u(r_isco, a)
    assert ut0 == pytest.approx(float(disk.emitter_ut(r_isco, a)), rel=1e-6)
    assert uphi0 == pytest.approx(float(disk.emitter_ut(r_isco, a) * disk.kepler_omega(r_isco, a)), rel=1e-6)
    assert abs(ur0) < 1e-5


# --- redshift ---------------------------------------------------------------------------------


def test_redshift_face_on_schwarzschild():
    r = np.array([6.0, 8.0, 20.0, 100.0])
    np.testing.assert_allclose(disk.redshift_g(r, 0.0, 0.0, 1.0, 0.0), np.sqrt(1.0 - 3.0 / r), rtol=1e-14)


@pytest.mark.parametrize("a", (-0.9, 0.0, 0.5, 0.94, 0.998))
def test_redshift_against_four_vectors(a):
    r_o, th_o = 50.0, 1.2
    u_obs, alpha_o, omega_o = zamo_u(r_o, th_o, a)
    r_isco = float(disk.isco_radius(a))
    for r in r_isco * np.array([1.0, 1.7, 5.0]):
        for b in (-6.0, -2.0, 0.0, 1.5, 4.0):
            # the same photon (E = 1, p_φ = b) at the camera and at the equatorial hit
            q = 12.0  # any q allowed at the camera; drops out of g
            p_obs = photon_p(r_o, th_o, a, b, q)
            p_em = np.array([-1.0, 0.0, 0.0, b])  # p_r, p_θ drop out: u^r = u^θ = 0
            g_ref = (p_obs @ u_obs) / (p_em @ circular_u(r, a))
            assert float(disk.redshift_g(r, a, b, alpha_o, omega_o)) == pytest.approx(g_ref, rel=1e-9)


@pytest.mark.parametrize("a", (-0.9, 0.0, 0.94))
def test_plunging_redshift_against_four_vectors(a):
    r_o, th_o = 50.0, 1.2
    u_obs, alpha_o, omega_o = zamo_u(r_o, th_o, a)
    r_isco, r_h = float(disk.isco_radius(a)), horizon(a)
    for r in r_h + (r_isco - r_h) * np.array([0.3, 0.7, 0.95]):
        for b, q, sign_r in ((1.0, 5.0, 1.0), (-2.0, 10.0, 1.0), (0.5, 3.0, -1.0)):
            p_em = photon_p(r, HALF_PI, a, b, q, sign_r=sign_r)
            p_obs = photon_p(r_o, th_o, a, b, q)
            g_ref = (p_obs @ u_obs) / (p_em @ plunging_u_independent(r, a))
            g = disk.plunging_redshift_g(r, a, b, p_em[1], alpha_o, omega_o)
            assert float(g) == pytest.approx(g_ref, rel=1e-9)


@pytest.mark.parametrize("a", (-0.9, 0.0, 0.5, 0.998))
def test_approaching_side_is_blueshifted(a):
    for r in float(disk.isco_radius(a)) * np.array([1.0, 2.0, 10.0]):
        # photons with ZAMO-frame direction cosine n along e_φ: b = ϖn/(α + ωϖn) (E = 1 > 0
        # needs α + ωϖn > 0, which limits backward emission inside the ergosphere)
        _, alpha, omega = zamo_u(r, HALF_PI, a)
        varpi = np.sqrt(bl_metric(r, HALF_PI, a)[3, 3])
        limit = lambda wv: 1.0 if wv <= alpha else alpha / wv  # largest |n| allowed
        n_plus, n_minus = 0.9 * limit(-omega * varpi), -0.9 * limit(omega * varpi)
        b_plus, b_minus = (varpi * n / (alpha + omega * varpi * n) for n in (n_plus, n_minus))
        g_plus, g_minus = disk.redshift_g(r, a, b_plus), disk.redshift_g(r, a, b_minus)
        assert b_plus > 0.0 > b_minus
        assert g_plus > disk.redshift_g(r, a, 0.0) > g_minus > 0.0


def test_thesis_redshift_approximation():
    """[Z23] Eq. 4.7–4.8: at a = 0 and n_φ = 0 it reduces to √(1 − 2/r) (the orbital time
    dilation of Eq. 4.7 is cancelled by the γ of Eq. 4.8), exact value √(1 − 3/r)."""
    r = np.array([6.0, 10.0, 50.0])
    np.testing.assert_allclose(disk.thesis_redshift_g(r, 0.0, 0.0), np.sqrt(1.0 - 2.0 / r), rtol=1e-12)
    a = 0.94
    r = float(disk.isco_radius(a)) * 2.0
    assert disk.thesis_redshift_g(r, a, 0.5) > disk.thesis_redshift_g(r, a, -0.5)
    # explicit β: (1/u^t)(1 + n β)/√(1 − β²)
    beta, n = 0.3, -0.4
    expect = (1.0 + n * beta) / np.sqrt(1.0 - beta**2) / circular_u(r, a)[0]
    assert float(disk.thesis_redshift_g(r, a, n, beta=beta)) == pytest.approx(expect, rel=1e-9)


# --- device functions in float32 / float64 ---------------------------------------------------


@pytest.mark.parametrize("dtype,rtol", ((np.float64, 1e-12), (np.float32, 1e-5)))
def test_device_functions_precision(dtype, rtol):
    a = np.array([-0.9, 0.0, 0.5, 0.94, 0.998])[:, None]
    r = disk.isco_radius(a) * np.array([1.0, 1.5, 4.0, 20.0])[None, :]
    b = np.array([-4.0, 0.0, 2.0, 3.0])[None, :]
    alpha_o, omega_o = 0.97, 1.5e-3
    res = disk.evaluate_emitters(r, a, b, 0.0, alpha_o, omega_o, dtype=dtype)
    assert res["g"].dtype == dtype
    # independent closed forms (float64)
    x = np.sqrt(r)
    om = 1.0 / (r * x + a)
    ut = (r * x + a) / (r**0.75 * np.sqrt(r * x - 3.0 * x + 2.0 * a))
    g = (1.0 - omega_o * b) / (alpha_o * ut * (1.0 - om * b))
    np.testing.assert_allclose(res["omega"], om, rtol=rtol)
    np.testing.assert_allclose(res["ut"], ut, rtol=rtol)
    np.testing.assert_allclose(res["g"], g, rtol=rtol)


def test_device_plunging_float32():
    a = 0.94
    r_isco, r_h = float(disk.isco_radius(a)), horizon(a)
    r = r_h + (r_isco - r_h) * np.array([0.3, 0.6, 0.9])
    r64 = disk.evaluate_emitters(r, a, 1.0, 0.5)
    r32 = disk.evaluate_emitters(r, a, 1.0, 0.5, dtype=np.float32)
    for k in ("plunge_ut", "plunge_ur", "plunge_uphi", "plunge_g"):
        np.testing.assert_allclose(r32[k], r64[k], rtol=2e-5)


# --- flux and temperature --------------------------------------------------------------------


@pytest.mark.parametrize("a", SPINS)
def test_flux_zero_inside_and_finite(a):
    r_isco = float(disk.isco_radius(a))
    r = np.concatenate([horizon(a) * (1.0 + np.geomspace(1e-12, 1.0, 200)), np.linspace(0.1, 1e3, 5000), [r_isco]])
    with warnings.catch_warnings(), np.errstate(divide="raise", over="raise", invalid="raise"):
        warnings.simplefilter("error")
        F = disk.novikov_thorne_flux(r, a)
        T = disk.disk_temperature(r, a, 10.0, 1e-8)
    assert np.all(np.isfinite(F)) and np.all(F >= 0.0) and np.all(np.isfinite(T))
    assert np.all(F[r <= r_isco] == 0.0)
    assert np.all(F[r > r_isco * (1.0 + 1e-6)] > 0.0)
    assert float(disk.novikov_thorne_flux(r_isco, a)) == 0.0


@pytest.mark.parametrize("a,r_peak", ((0.0, 9.5509), (0.5, 6.6151), (0.94, 2.9452), (0.998, 1.5812)))
def test_flux_maximum(a, r_peak):
    r_isco = float(disk.isco_radius(a))
    res = minimize_scalar(lambda r: -float(disk.novikov_thorne_flux(r, a)), bounds=(r_isco, 30.0),
                          method="bounded", options={"xatol": 1e-8})
    assert res.x == pytest.approx(r_peak, abs=1e-3)


@pytest.mark.parametrize("a", SPINS)
def test_flux_integrand(a):
    """Kerr check: B = (8π/3) x⁴(x³ − 3x + 2a) F has dB/dx = (x⁴ − 6x² + 8ax − 3a²)/[x(x³ − 3x + 2a)]
    ([PT74]; its numerator is the ISCO condition r² − 6r + 8a√r − 3a² = 0 in x = √r)."""
    x0 = np.sqrt(float(disk.isco_radius(a)))
    x = x0 + np.array([0.05, 0.3, 1.0, 4.0, 20.0])
    B = lambda x: disk.novikov_thorne_flux(x * x, a) * x**4 * (x**3 - 3.0 * x + 2.0 * a) * 8.0 * np.pi / 3.0
    h = 1e-5
    dB = (B(x + h) - B(x - h)) / (2.0 * h)
    np.testing.assert_allclose(dB, (x**4 - 6.0 * x * x + 8.0 * a * x - 3.0 * a * a) / (x * (x**3 - 3.0 * x + 2.0 * a)), rtol=1e-8)
    assert x0**4 - 6.0 * x0**2 + 8.0 * a * x0 - 3.0 * a * a == pytest.approx(0.0, abs=1e-12)


def test_flux_schwarzschild_equals_thesis_eq_4_1():
    """[Z23] Eq. 4.1 (R in Schwarzschild radii r_g = 2M) per unit Ṁ with G = c = M = 1."""
    r = np.linspace(6.0 + 1e-3, 500.0, 2000)
    R = r / 2.0
    s15, s3 = np.sqrt(1.5), np.sqrt(3.0)
    bracket = np.sqrt(R) - s3 + s15 / 2.0 * np.log((np.sqrt(R) + s15) / (np.sqrt(R) - s15) * (s3 - s15) / (s3 + s15))
    F_thesis = 3.0 / (8.0 * np.pi * 2.0**3) / ((R - 1.5) * R**2.5) * bracket
    np.testing.assert_allclose(disk.novikov_thorne_flux(r, 0.0), F_thesis, rtol=1e-8)


def test_flux_si_newtonian_limit():
    """Far out, F → 3GMṀ/(8πR³) with R = r GM/c² (independent SI constants)."""
    G, c = 6.67430e-11, 299792458.0  # CODATA 2018
    GM_sun = 1.3271244e20  # IAU 2015 nominal, m^3/s^2
    M, mdot = 10.0, 1e-8  # solar masses, solar masses per year
    r = 1e12
    R = r * GM_sun * M / c**2
    mdot_si = mdot * GM_sun / G / (365.25 * 86400.0)
    F_newton = 3.0 * GM_sun * M * mdot_si / (8.0 * np.pi * R**3)
    assert float(disk.flux_si(r, 0.3, M, mdot)) == pytest.approx(F_newton, rel=1e-5)
    sigma = 5.670374419e-8
    assert float(disk.disk_temperature(r, 0.3, M, mdot)) == pytest.approx((F_newton / sigma) ** 0.25, rel=1e-5)


def test_thesis_eq_4_4_vs_exact_temperature():
    """[Z23] Eq. 4.4 is Eq. 4.1–4.2 with R in Schwarzschild radii and constants evaluated with
    M_sun = 2e30 kg and a 365-day year: it equals the exact a = 0 temperature times a constant
    0.99871 (CODATA/IAU constants here), except close to R = 3 where its 4-digit coefficients
    (6.9282 for 4√3) no longer cancel."""
    G, c, sigma = 6.67430e-11, 299792458.0, 5.670374419e-8  # CODATA 2018
    M_sun, yr = 1.3271244e20 / G, 365.25 * 86400.0  # IAU 2015 GM_sun / G (kg), Julian year (s)
    # expected constant: printed 4.2939e9 over the exact (3c⁶/(128πG²σ M_sun yr))^{1/4}
    K_exact = (3.0 * c**6 / (128.0 * np.pi * G**2 * sigma) / (M_sun * yr)) ** 0.25
    assert 4.2939e9 / K_exact == pytest.approx(0.99871, abs=1e-5)
    # the rounded constants G = 6.674e-11, σ = 5.6704e-8, M_sun = 2e30 kg, yr = 3.154e7 s reproduce it
    K_thesis = (3.0 * c**6 / (128.0 * np.pi * 6.674e-11**2 * 5.6704e-8) / (2e30 * 3.154e7)) ** 0.25
    assert K_thesis == pytest.approx(4.2939e9, rel=2e-5)
    r = np.linspace(6.0, 2000.0, 200001)
    for M, mdot in ((10.0, 1e-8), (3.5e9, 0.1)):  # thesis Fig. 4.3 uses the second
        T_exact = disk.disk_temperature(r, 0.0, M, mdot)
        T_thesis = disk.thesis_temperature(r, M, mdot)
        assert np.all(np.isfinite(T_thesis)) and np.all(T_thesis[r <= 6.0] == 0.0)
        far = r > 8.0
        np.testing.assert_allclose(T_thesis[far] / T_exact[far], 4.2939e9 / K_exact, rtol=2e-5)
    # Eq. 4.4 fed with the BL r (units M) instead of R = r/2 is not a constant factor off
    r = np.array([7.0, 9.55, 20.0, 100.0])
    misuse = disk.thesis_temperature(2.0 * r, 10.0, 1e-8) / disk.disk_temperature(r, 0.0, 10.0, 1e-8)
    assert misuse.max() / misuse.min() > 1.5


@pytest.mark.parametrize("a", (-0.9, 0.0, 0.94, 0.998))
def test_temperature_lut_interpolation(a):
    M, mdot, r_out = 10.0, 1e-8, 1000.0
    r_isco = float(disk.isco_radius(a))
    rng = np.random.default_rng(1)
    for r_min in (r_isco, 1.5 * r_isco, 0.5 * (r_isco + horizon(a))):
        r_grid, T = disk.temperature_lut(a, M, mdot, r_min, r_out)
        assert r_grid.shape == T.shape == (4096,) and np.all(np.diff(r_grid) > 0.0)
        lo = max(r_min, r_isco * 1.001)
        r = np.concatenate([lo * np.geomspace(1.0, r_out / lo, 5000), rng.uniform(lo, r_out, 5000)])
        T_direct = disk.disk_temperature(r, a, M, mdot)
        err = np.abs(np.interp(r, r_grid, T) / T_direct - 1.0)
        assert err.max() < 1e-3
        assert np.interp(r_isco * 0.99, r_grid, T) == 0.0
