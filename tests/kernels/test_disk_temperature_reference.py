"""Disk temperature against an independent Page–Thorne flux: quadrature of [PT74] Eq. 15n.

The engine (kernels/disk.py) evaluates the closed form of the integral with the roots of
x³ − 3x + 2a (the [PT74] B(x) expression). Here the flux is obtained the way [PT74] defines it,

    F(r) = (Ṁ / 4π e^{ν+ψ+μ}) · f,   f = −Ω_{,r} (E − ΩL)⁻² ∫_{r_ms}^{r} (E − ΩL) L_{,r} dr,

with e^{ν+ψ+μ} = r in the equatorial plane of Kerr (Boyer–Lindquist), and the circular-orbit
Ω, E, L taken from the equatorial metric components rather than from [BPT72]'s closed forms:
Ω = [−g_tφ,r + √(g_tφ,r² − g_tt,r g_φφ,r)]/g_φφ,r (geodesic condition), u^t from u·u = −1,
E = −(g_tt + Ω g_tφ) u^t, L = (g_tφ + Ω g_φφ) u^t. Derivatives by complex step, the ISCO as the
root of dE/dr, the integral with scipy.integrate.quad. Physical units restored here with
constants written out in this file.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, optimize

from kernels import disk

H_STEP = 1e-30  # complex-step size: derivative exact to rounding for analytic functions

# SI constants (CODATA 2018; GM☉ nominal, IAU 2015 B3), written here independently of kernels/.
G = 6.67430e-11
C = 299792458.0
SIGMA = 5.670374419e-8
GM_SUN = 1.3271244e20
JULIAN_YEAR = 365.25 * 86400.0


def _metric_eq(r, a):
    """Equatorial BL g_tt, g_tφ, g_φφ (θ = π/2: ρ² = r²); complex-safe."""
    g_tt = -(1.0 - 2.0 / r)
    g_tph = -2.0 * a / r
    g_phph = r * r + a * a + 2.0 * a * a / r
    return g_tt, g_tph, g_phph


def _d(f, r):
    """df/dr by complex step."""
    return f(complex(r, H_STEP)).imag / H_STEP


def omega(r, a):
    """Ω of the prograde (+φ) circular geodesic: root of g_tt,r + 2Ω g_tφ,r + Ω² g_φφ,r = 0,
    the metric derivatives written out (rational functions of r)."""
    dg_tt = -2.0 / (r * r)
    dg_tph = 2.0 * a / (r * r)
    dg_phph = 2.0 * r - 2.0 * a * a / (r * r)
    return (-dg_tph + (dg_tph * dg_tph - dg_tt * dg_phph) ** 0.5) / dg_phph


def _norm(r, a):
    """−(g_tt + 2 g_tφ Ω + g_φφ Ω²) = 1/(u^t)²; positive where a timelike circular orbit exists."""
    g_tt, g_tph, g_phph = _metric_eq(r, a)
    om = omega(r, a)
    return -(g_tt + 2.0 * g_tph * om + g_phph * om * om)


def energy_angmom(r, a):
    """(E, L) = (−u_t, u_φ) of the circular orbit at r."""
    g_tt, g_tph, g_phph = _metric_eq(r, a)
    om = omega(r, a)
    ut = _norm(r, a) ** -0.5
    return -(g_tt + om * g_tph) * ut, (g_tph + om * g_phph) * ut


def isco(a):
    """Marginally stable orbit: the root of dE/dr, found scanning inward from r = 12 (dE/dr > 0)
    until circular orbits cease (the photon orbit), then brentq."""
    de = lambda r: _d(lambda x: energy_angmom(x, a)[0], r)  # noqa: E731
    grid = np.geomspace(12.0, 1.0, 6000)
    prev = grid[0]
    for r in grid[1:]:
        if _norm(float(r), a) <= 0.0:
            break
        if de(float(r)) <= 0.0:
            return optimize.brentq(de, float(r), float(prev), xtol=1e-15, rtol=1e-15)
        prev = r
    raise ValueError(f"no ISCO found for a = {a}")


def flux_dimensionless(r, a, r_ms):
    """[PT74] F per unit Ṁ/M² (G = c = 1), one face."""

    def e_minus_omega_l(x):
        e, l = energy_angmom(x, a)
        return e - omega(x, a) * l

    def integrand(x):
        return e_minus_omega_l(x) * _d(lambda y: energy_angmom(y, a)[1], x)

    integral, _ = integrate.quad(integrand, r_ms, r, epsabs=0.0, epsrel=1e-12, limit=200)
    f = -_d(lambda y: omega(y, a), r) / e_minus_omega_l(r) ** 2 * integral
    return f / (4.0 * math.pi * r)


def temperature_K(r, a, r_ms, mass_msun, mdot_msun_per_yr):
    """T = (F/σ)^{1/4} with F = F_dimless · Ṁ c⁶/(G² M²)."""
    mass = mass_msun * GM_SUN / G  # kg
    mdot = mdot_msun_per_yr * (GM_SUN / G) / JULIAN_YEAR  # kg/s
    F = flux_dimensionless(r, a, r_ms) * mdot * C**6 / (G * G * mass * mass)
    return (F / SIGMA) ** 0.25


SPINS = (0.0, 0.5, 0.9, 0.999, 0.9999, -0.9)
M_THESIS, MDOT_THESIS = 3.5e9, 0.1  # the thesis scene's M (M☉) and Ṁ (M☉/yr)


@pytest.mark.parametrize("a", SPINS)
def test_isco_is_the_root_of_dE_dr(a):
    """[BPT72] Eq. 2.21 closed form vs the marginally stable orbit found from the metric
    (measured |Δr/r| ≤ 1.8e-14 over these spins)."""
    assert disk.isco_radius(a) == pytest.approx(isco(a), rel=2e-13)


@pytest.mark.parametrize("a", SPINS)
def test_page_thorne_temperature_matches_quadrature(a):
    """kernels.disk.disk_temperature (closed form) vs the quadrature of [PT74] Eq. 15n from
    r_isco + 1e-3 to r_isco + 1000: measured max relative difference 6.4e-12 (a = 0.9999;
    2.3e-12 at a = 0), largest next to the ISCO where T ∝ (r − r_isco)^{1/2}."""
    r_ms = isco(a)
    r = r_ms + np.geomspace(1e-3, 1e3, 25)
    expected = np.array([temperature_K(float(x), a, r_ms, M_THESIS, MDOT_THESIS) for x in r])
    got = disk.disk_temperature(r, a, M_THESIS, MDOT_THESIS)
    np.testing.assert_allclose(got, expected, rtol=5e-11, atol=0.0)
    # T ∝ (Ṁ/M²)^{1/4}: doubling M and halving Ṁ scales T by (1/8)^{1/4}.
    got2 = disk.disk_temperature(r, a, 2.0 * M_THESIS, 0.5 * MDOT_THESIS)
    np.testing.assert_allclose(got2, expected * 0.125**0.25, rtol=5e-11, atol=0.0)


@pytest.mark.parametrize("a", [0.999, -0.9])
def test_rendered_disk_temperature_matches_quadrature(a):
    """The render's disk.T / disk.g AOVs (proper T through the engine's LUT, [PT74]) at the hit
    radius of each pixel vs the quadrature. Measured max relative difference: 1.03e-6 (a = 0.999), 4.7e-7
    (a = −0.9) (LUT interpolation ≤ 4e-6 plus float32 AOVs); r within 0.5 M of the ISCO is left out,
    where T ∝ (r − r_isco)^{1/2} turns float32 rounding of r into a large relative error."""
    from kernels import Camera, Disk, RenderSettings, Scene, render

    scene = Scene(spin=a, camera=Camera(30.0, 0.42 * math.pi, 0.0), disk=Disk(None, 40.0), sky="black")
    res = render(scene, RenderSettings(width=64, height=32, precision="float64", device="cpu"))
    r_ms = isco(a)
    on = (res.aovs["fate"] == 2) & (res.aovs["disk.r"] > r_ms + 0.5) & (res.aovs["disk.g"] > 0)
    assert on.sum() > 100
    r = res.aovs["disk.r"][on].astype(np.float64)
    T = res.aovs["disk.T"][on].astype(np.float64) / res.aovs["disk.g"][on].astype(np.float64)
    expected = np.array([temperature_K(float(x), a, r_ms, scene.mass_msun, scene.mdot_msun_per_yr) for x in r])
    rel = np.abs(T / expected - 1.0)
    assert rel.max() < 5e-6, rel.max()
