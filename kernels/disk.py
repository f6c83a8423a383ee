"""Thin equatorial accretion disk: orbits, Novikov–Thorne flux, temperature, redshift.

Units G = M = c = 1 (radii in units of GM/c²), Boyer–Lindquist coordinates, signature (−+++).
The spin ``a`` is signed, |a| < 1: the disk always orbits in the +φ direction, so a < 0 is a
disk that is retrograde with respect to the hole. Every orbit formula is the prograde
[BPT72] formula with a → signed a (the mirror image of the retrograde branch).

Where each formula lives (one implementation per formula):

* Per-hit quantities that render kernels evaluate for every disk hit -- the Keplerian Ω,
  the emitter's u^t, the redshift g for a Keplerian emitter, and the plunging-flow
  four-velocity and redshift, and the thesis' approximate redshift -- are implemented once, as generic Warp ``@wp.func`` device
  functions (``wp_*``; float32 or float64 follows the argument type). The host functions
  with the same physics (:func:`kepler_omega`, :func:`emitter_ut`, :func:`redshift_g`,
  :func:`plunging_emitter_u`, :func:`plunging_redshift_g`) are thin wrappers that launch the
  one kernel of this module, ``_emitter_kernel``, on the CPU in float64
  (:func:`evaluate_emitters`; it can also run float32 or on another device).
* Quantities that are tabulated once per scene on the host -- the ISCO, E and L of circular
  orbits, the Novikov–Thorne flux, temperatures and their LUT, and the thesis comparison
  formulas -- exist only as vectorised numpy (float64) code. Kernels get them as scalars
  (e.g. E_isco, L_isco) or as the LUT from :func:`temperature_lut`.

References (keys in docs/references.md): [BPT72], [PT74], [NT73], [Cun75], [Z23].
"""

from typing import Any

import numpy as np
import warp as wp

from .metric import isco_radius, kerr_delta, kerr_sigma2, zamo_frame  # isco_radius re-exported: [BPT72] Eq. 2.21
from .variant import MODULE_OPTIONS

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)

__all__ = [
    "isco_radius",
    "kepler_omega",
    "emitter_ut",
    "emitter_energy",
    "emitter_angmom",
    "novikov_thorne_flux",
    "flux_si",
    "disk_temperature",
    "thesis_temperature",
    "temperature_lut",
    "redshift_g",
    "thesis_redshift_g",
    "plunging_emitter_u",
    "plunging_redshift_g",
    "evaluate_emitters",
    "wp_kepler_omega",
    "wp_emitter_ut",
    "wp_redshift_g",
    "wp_plunging_u",
    "wp_plunging_redshift_g",
    "wp_zamo_speed",
    "wp_zamo_n_phi",
    "wp_thesis_redshift_g",
    "lut_inner_radius",
    "disk_peak_temperature",
]

# --- physical constants (SI) -------------------------------------------------------------
C_LIGHT = 299792458.0  # speed of light, m/s (CODATA 2018, exact)
G_NEWTON = 6.67430e-11  # Newtonian constant of gravitation, m^3 kg^-1 s^-2 (CODATA 2018)
SIGMA_SB = 5.670374419e-8  # Stefan–Boltzmann constant, W m^-2 K^-4 (CODATA 2018)
GM_SUN = 1.3271244e20  # nominal solar mass parameter, m^3 s^-2 (IAU 2015 Resolution B3)
M_SUN = GM_SUN / G_NEWTON  # solar mass, kg (= 1.98841e30 kg)
YEAR = 365.25 * 86400.0  # Julian year, s (IAU)

# Temperature LUT: nodes are geometric in s = r − r_isco, starting at this fraction of r_isco
# (linear interpolation is accurate for r ≥ r_isco·(1 + LUT_S_FLOOR)); dimensionless.
LUT_S_FLOOR = 1.0e-6


def _f64(*xs):
    """Broadcast the arguments to float64 arrays of a common shape."""
    return np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in xs))


# ==========================================================================================
# Host numpy: tabulated / per-scene quantities
# ==========================================================================================


def _circular_orbit_d(r, a):
    """d = r^{3/4} √(r^{3/2} − 3 r^{1/2} + 2a) of [BPT72] Eq. 2.12–2.13; NaN (no warning) where
    no timelike circular orbit exists (inside the photon orbit)."""
    x = np.sqrt(r)
    cubic = r * x - 3.0 * x + 2.0 * a
    return np.sqrt(r * x) * np.sqrt(np.where(cubic > 0.0, cubic, np.nan))


def emitter_energy(r, a):
    """Specific energy E = −u_t of the circular equatorial +φ orbit at radius r.

    [BPT72] Eq. 2.12: E = (r^{3/2} − 2 r^{1/2} + a)/[r^{3/4} √(r^{3/2} − 3 r^{1/2} + 2a)].
    Valid outside the circular photon orbit (NaN inside it); |a| ≤ 1.
    """
    r, a = _f64(r, a)
    x = np.sqrt(r)
    return (r * x - 2.0 * x + a) / _circular_orbit_d(r, a)


def emitter_angmom(r, a):
    """Specific angular momentum L = u_φ of the circular equatorial +φ orbit at radius r.

    [BPT72] Eq. 2.13: L = (r² − 2a r^{1/2} + a²)/[r^{3/4} √(r^{3/2} − 3 r^{1/2} + 2a)].
    Valid outside the circular photon orbit (NaN inside it); |a| ≤ 1.
    """
    r, a = _f64(r, a)
    x = np.sqrt(r)
    return (r * r - 2.0 * a * x + a * a) / _circular_orbit_d(r, a)


def _cubic_roots(a):
    """Roots x1 > x2 > x3 of x³ − 3x + 2a = 0 ([PT74]; x1 = √r of the circular photon orbit)."""
    acos_a = np.arccos(a)
    x1 = 2.0 * np.cos((acos_a - np.pi) / 3.0)
    x2 = 2.0 * np.cos((acos_a + np.pi) / 3.0)
    x3 = -2.0 * np.cos(acos_a / 3.0)
    return x1, x2, x3


def novikov_thorne_flux(r, a):
    """Dimensionless Novikov–Thorne flux F(r) from one face of the disk, per unit Ṁ/M².

    [PT74] (the Page–Thorne form of the [NT73] flux), with x = √r, x0 = √r_isco and x_i the roots
    of x³ − 3x + 2a = 0:
        F = (3/8π) B/[x⁴(x³ − 3x + 2a)],
        B = x − x0 − (3a/2) ln(x/x0) − Σ_i 3(x_i − a)²/[x_i (x_i − x_j)(x_i − x_k)] ln[(x − x_i)/(x0 − x_i)].
    (x_i − a)²/x_i is evaluated as x_i (x_i² − 1)²/4 (exact for a root), which stays finite at
    a = 0 where x2 = 0; the logarithms as log1p of (x − x0)/(x0 − x_i). Near the ISCO
    F ∝ (r − r_isco)², since dB/dx = (x⁴ − 6x² + 8ax − 3a²)/[x(x³ − 3x + 2a)] vanishes at x0.
    Multiply by Ṁ/M² (G = c = 1) for the physical flux, see :func:`flux_si`.
    F = 0 at and inside the ISCO (zero-torque inner edge). Valid for |a| < 1
    and any r (returns 0 for r ≤ r_isco, also for r ≤ 0, without NaN or warnings).
    """
    r, a = _f64(r, a)
    F = np.zeros(r.shape)
    r_isco = np.asarray(isco_radius(a))
    m = r > r_isco
    if not np.any(m):
        return F
    x, a, x0 = np.sqrt(r[m]), a[m], np.sqrt(r_isco[m])
    dx = (r[m] - r_isco[m]) / (x + x0)  # x − x0 without cancellation
    roots = _cubic_roots(a)
    # Each term is O(dx) and B = O(dx²) near the ISCO (B'(x0) = 0): log1p keeps every term
    # to full relative precision, so B keeps ~ε/dx relative precision instead of ε/dx².
    B = dx - 1.5 * a * np.log1p(dx / x0)
    for i in range(3):
        xi, xj, xk = roots[i], roots[(i + 1) % 3], roots[(i + 2) % 3]
        c_i = 3.0 * xi * (xi * xi - 1.0) ** 2 / (4.0 * (xi - xj) * (xi - xk))
        B -= c_i * np.log1p(dx / (x0 - xi))
    F[m] = 3.0 / (8.0 * np.pi) * np.maximum(B, 0.0) / (x**4 * (x**3 - 3.0 * x + 2.0 * a))
    return F


def flux_si(r, a, mass_msun, mdot_msun_per_yr):
    """Physical Novikov–Thorne flux from one face of the disk, W/m².

    Restoring G and c in [PT74]: F_phys = F(r) · Ṁ c⁶/(G² M²) = F(r) · Ṁ c²/r_g² with
    r_g = GM/c² (F(r) from :func:`novikov_thorne_flux`; at large r this is 3GMṀ/(8π R³), the
    Newtonian thin disk). mass_msun: M in solar masses; mdot_msun_per_yr: Ṁ in solar masses
    per Julian year. r in units of GM/c². Valid range as :func:`novikov_thorne_flux`.
    """
    r, a, mass, mdot = _f64(r, a, mass_msun, mdot_msun_per_yr)
    r_g = GM_SUN * mass / C_LIGHT**2  # gravitational radius GM/c², m
    mdot_si = mdot * M_SUN / YEAR  # accretion rate, kg/s
    return novikov_thorne_flux(r, a) * mdot_si * C_LIGHT**2 / r_g**2


def disk_temperature(r, a, mass_msun, mdot_msun_per_yr):
    """Effective (proper) temperature of the disk surface, K.

    [NT73] / [Z23] Eq. 4.2: T = (F/σ)^{1/4} with F from :func:`flux_si` (black-body surface).
    Units and valid range as :func:`flux_si`; T = 0 at and inside the ISCO.
    """
    return (flux_si(r, a, mass_msun, mdot_msun_per_yr) / SIGMA_SB) ** 0.25


def thesis_temperature(r, mass_msun, mdot_msun_per_yr):
    """The thesis' numerically simplified Schwarzschild disk temperature, K (comparison only).

    [Z23] Eq. 4.4, coefficients exactly as printed there:
        T = 4.2939e9 (Ṁ (4 R^{1/2} + 2.4495 ln[(2√3 − √6)(2√R + √6)/((2√3 + √6)(2√R − √6))]
            − 6.9282)/(M² R^{5/2} (2R − 3)))^{1/4},
    Ṁ in solar masses per year, M in solar masses. R is measured in Schwarzschild radii
    2GM/c² (as in Eq. 4.1, whose ISCO is R = 3), so this function takes the Boyer–Lindquist
    r in units of GM/c² like everything else here and uses R = r/2. Returns 0 below the
    formula's domain R ≤ 3 (r ≤ 6), without NaN or warnings. a = 0 only.
    """
    r, mass, mdot = _f64(r, mass_msun, mdot_msun_per_yr)
    R = 0.5 * r  # Boyer–Lindquist r (units GM/c²) → Schwarzschild radii 2GM/c²
    T = np.zeros(R.shape)
    m = R > 3.0  # Eq. 4.4's inner edge (ISCO) in Schwarzschild radii
    if not np.any(m):
        return T
    R, mass, mdot = R[m], mass[m], mdot[m]
    sR = np.sqrt(R)
    log_arg = ((-np.sqrt(6.0) + 2.0 * np.sqrt(3.0)) * (2.0 * sR + np.sqrt(6.0))) / (
        (np.sqrt(6.0) + 2.0 * np.sqrt(3.0)) * (2.0 * sR - np.sqrt(6.0))
    )
    num = mdot * (4.0 * R**0.5 + 2.4495 * np.log(log_arg) - 6.9282)
    T[m] = 4.2939e9 * np.maximum(num / (mass**2 * R**2.5 * (2.0 * R - 3.0)), 0.0) ** 0.25
    return T


def temperature_lut(a, mass_msun, mdot, r_min, r_max, n=4096, model="page-thorne"):
    """Tabulate the disk temperature for linear interpolation: returns (r_grid, T), float64.

    T = :func:`disk_temperature` (K) at radii (units GM/c²) r_grid[0] = r_isco (T = 0) and
    r_grid[1:] = r_isco + s_k, with s_k geometric from s_lo = max(r_min − r_isco,
    LUT_S_FLOOR·r_isco) to s_hi = r_max − r_isco (n − 1 nodes). Near the ISCO F ∝ (r − r_isco)²,
    so T ∝ (r − r_isco)^{1/2}, and far out T ∝ r^{−3/4}: power laws s^p in s, which linear
    interpolation on a geometric grid in s approximates with a relative error
    ≈ |p(p − 1)|/8 · ln²(s_{k+1}/s_k) ≤ (21/128) ln²(s_{k+1}/s_k), independent of s (3.5e-6 for
    n = 4096, r_max = 1000; tests/kernels/test_disk_temperature_reference.py measures 1.0e-6 through
    the renderer). Grids uniform in r, √r or log r fail near the ISCO, where T has an infinite slope.
    For O(1) lookups on the device: k = 1 + (ln(r − r_isco) − ln s_lo)/Δ with
    Δ = ln(s_hi/s_lo)/(n − 2); r < r_isco → T = 0.
    a: spin (|a| < 1); mass_msun: M in solar masses; mdot: Ṁ in solar masses per year.
    model "page-thorne" (:func:`disk_temperature`) or "thesis" (:func:`thesis_temperature`,
    spin ignored, its inner edge r = 6 takes the place of r_isco: same (r − r0)^{1/2} onset).
    Requires r_max > max(r_min, r0) and n ≥ 3.
    """
    a = float(a)
    r0 = lut_inner_radius(a, model)
    s_lo = max(float(r_min) - r0, LUT_S_FLOOR * r0)
    s_hi = float(r_max) - r0
    if not s_hi > s_lo or n < 3:
        raise ValueError("temperature_lut needs r_max > max(r_min, r_isco) and n >= 3")
    r_grid = np.concatenate(([r0], r0 + np.geomspace(s_lo, s_hi, n - 1)))
    if model == "thesis":
        return r_grid, thesis_temperature(r_grid, mass_msun, mdot)
    return r_grid, disk_temperature(r_grid, a, mass_msun, mdot)


def lut_inner_radius(a, model="page-thorne"):
    """Radius where the model's temperature starts (units GM/c²): r_isco(a) for "page-thorne",
    6 (R = 3 Schwarzschild radii, [Z23] Eq. 4.4's domain) for "thesis"."""
    if model == "thesis":
        return 6.0
    if model != "page-thorne":
        raise ValueError(f"unknown temperature model {model!r}")
    return float(isco_radius(float(a)))


def thesis_redshift_g(r, a, n_phi, beta=None):
    """The thesis' approximate redshift g = 1/(1 + z) for a disk hit (comparison only).

    [Z23] Eq. 4.5–4.8: g = g_grav · g_D with the "gravitational" part for an observer at
    infinity, Eq. 4.7, g_grav = √(−g_tt − 2 g_tφ Ω − g_φφ Ω²) (equatorial BL metric,
    Keplerian Ω), and the special-relativistic Doppler part, Eq. 4.8,
    g_D = (1 + n_φ β)/√(1 − β²).
    Inputs: r (units GM/c²) and a of the hit; n_phi = V̂·R̂_d, the cosine between the disk
    velocity direction e_φ and the photon's unit 3-direction of propagation at the hit (from
    the disk towards the camera, i.e. minus the backward-traced ray's direction). The thesis
    takes R̂_d from the normalised ray derivatives (dr, dθ, dφ)/dζ; the local ZAMO-frame value
    is n_φ = α b/(ϖ (1 − ω b)). beta: emitter speed; default is the speed measured by the local
    ZAMO, β = ϖ(Ω − ω)/α ([BPT72] §3). Valid for r > r_photon-orbit.
    Note: Eq. 4.7 is exactly 1/u^t, which already contains the orbital time dilation 1/γ, and
    Eq. 4.8 multiplies by γ again; the frame-dragging factor (1 − ω b) of the exact
    :func:`redshift_g` is absent (e.g. a = 0, b = 0: this gives √(1 − 2/r), exact √(1 − 3/r)).
    Host wrapper of :func:`wp_thesis_redshift_g` (β default: :func:`wp_zamo_speed`).
    """
    r, a, n_phi = _f64(r, a, n_phi)
    if beta is None:
        beta = evaluate_emitters(r, a)["zamo_beta"]
    r, a, n_phi, beta = _f64(r, a, n_phi, beta)
    return evaluate_emitters(r, a, n_phi=n_phi, beta=beta)["thesis_g"]


# ==========================================================================================
# Device (Warp) functions: the single implementation of the per-hit formulas
# ==========================================================================================


@wp.func
def wp_kepler_omega(r: Any, a: Any):
    """Keplerian angular velocity Ω = dφ/dt = 1/(r^{3/2} + a) of the +φ circular equatorial
    orbit. [BPT72] Eq. 2.16 with signed a. Valid for r > r_photon-orbit."""
    return type(r)(1.0) / (r * wp.sqrt(r) + a)


@wp.func
def wp_emitter_ut(r: Any, a: Any):
    """u^t = (r^{3/2} + a)/(r^{3/4} √(r^{3/2} − 3 r^{1/2} + 2a)) of the +φ circular equatorial
    orbit: u^t = dt/dτ of the orbit of [BPT72] Eq. 2.12–2.16, signed a.
    Valid for r > r_photon-orbit (NaN inside)."""
    x = wp.sqrt(r)
    r32 = r * x
    return (r32 + a) / (wp.sqrt(r32) * wp.sqrt(r32 - type(r)(3.0) * x + type(r)(2.0) * a))


@wp.func
def wp_redshift_g(r: Any, a: Any, b: Any, cam_alpha: Any, cam_omega: Any):
    """Redshift g = ν_obs/ν_em = (1 − ω_o b)/(α_o u^t (1 − Ω b)) of a photon with p_t = −1,
    p_φ = b emitted by the Keplerian +φ emitter at r and received by a ZAMO camera with lapse
    α_o and frame-dragging angular velocity ω_o. [Cun75]: g∞ = 1/(u^t(1 − Ωb)), times the
    ZAMO factor (1 − ω_o b)/α_o. Valid for r > r_photon-orbit; α_o = 1, ω_o = 0 gives the
    observer at infinity."""
    one = type(r)(1.0)
    return (one - cam_omega * b) / (cam_alpha * wp_emitter_ut(r, a) * (one - wp_kepler_omega(r, a) * b))


@wp.func
def wp_plunging_u(r: Any, a: Any, r_isco: Any, e_isco: Any, l_isco: Any):
    """Four-velocity (u^t, u^r, u^φ) of gas plunging from the ISCO in the equatorial plane.

    Geodesic with the ISCO's constants [BPT72 §2; Cun75]: u_t = −E_isco, u_φ = L_isco, u_θ = 0.
    u^t, u^φ: raised with the equatorial inverse BL metric
    g^tt = −Σ²/(r²Δ), g^tφ = −2a/(rΔ), g^φφ = (r − 2)/(rΔ).
    u^r (inward) from u·u = −1, i.e. r⁴(u^r)² = R(r) = [E(r² + a²) − aL]² − Δ[r² + (L − aE)²];
    R(0) = 0 and the ISCO is a triple root, so R = (E² − 1) r (r − r_isco)³ and, with
    1 − E_isco² = 2/(3 r_isco) [BPT72], u^r = −√(2/(3 r_isco)) (r_isco/r − 1)^{3/2}: no
    cancellation near the ISCO (float32-safe). Valid for r₊ < r ≤ r_isco (u^r = 0 outside)."""
    one = type(r)(1.0)
    two = type(r)(2.0)
    delta = kerr_delta(r, a)
    sigma2 = kerr_sigma2(r, one, a, delta)  # sin²θ = 1
    gtt = -sigma2 / (r * r * delta)
    gtphi = -two * a / (r * delta)
    gphiphi = (r - two) / (r * delta)
    ut = -gtt * e_isco + gtphi * l_isco
    uphi = -gtphi * e_isco + gphiphi * l_isco
    s = wp.max(r_isco / r - one, type(r)(0.0))
    ur = -wp.sqrt(two / (type(r)(3.0) * r_isco)) * s * wp.sqrt(s)
    return ut, ur, uphi


@wp.func
def wp_plunging_redshift_g(
    r: Any, a: Any, b: Any, p_r: Any, r_isco: Any, e_isco: Any, l_isco: Any, cam_alpha: Any, cam_omega: Any
):
    """Redshift g = (p·u_obs)/(p·u_em) for plunging gas (definition of g in [Cun75]):
    g = (1 − ω_o b)/(α_o (u^t − b u^φ − p_r u^r)), with p = (p_t, p_r, p_θ, p_φ) = (−1, p_r, p_θ, b)
    the photon's covariant BL momentum at the hit (future-directed, E = 1, p_r as the engine
    carries it, positive for a photon moving outward), u_em from :func:`wp_plunging_u` and a ZAMO
    camera (α_o, ω_o). p_θ drops out (u^θ = 0). Valid for r₊ < r ≤ r_isco."""
    ut, ur, uphi = wp_plunging_u(r, a, r_isco, e_isco, l_isco)
    return (type(r)(1.0) - cam_omega * b) / (cam_alpha * (ut - b * uphi - p_r * ur))


@wp.func
def wp_zamo_speed(r: Any, a: Any):
    """Speed β = ϖ(Ω − ω)/α of the Keplerian +φ emitter measured by the local ZAMO in the
    equatorial plane. [BPT72] Eq. 3.9 (ρ = r, Σ² = (r² + a²)² − a²Δ). Valid for r > r_photon-orbit."""
    alpha, omega, varpi = zamo_frame(r, type(r)(0.5) * type(r)(wp.pi), a)  # ϖ = Σ/ρ on the equator
    return varpi * (wp_kepler_omega(r, a) - omega) / alpha


@wp.func
def wp_zamo_n_phi(r: Any, a: Any, b: Any):
    """Cosine between e_φ and the photon's direction of propagation measured by the equatorial
    ZAMO at r: n_φ = α b/(ϖ(1 − ω b)) for p_t = −1, p_φ = b ([JvTFT15] Eq. A.9 inverted)."""
    alpha, omega, varpi = zamo_frame(r, type(r)(0.5) * type(r)(wp.pi), a)  # ϖ = Σ/ρ on the equator
    return alpha * b / (varpi * (type(r)(1.0) - omega * b))


@wp.func
def wp_thesis_redshift_g(r: Any, a: Any, n_phi: Any, beta: Any):
    """The thesis' approximate g = g_grav · g_D (comparison only). [Z23] Eq. 4.5–4.8:
    g_grav = √(−g_tt − 2 g_tφ Ω − g_φφ Ω²) (Eq. 4.7, equatorial BL metric, Keplerian Ω) and
    g_D = (1 + n_φ β)/√(1 − β²) (Eq. 4.8). See :func:`thesis_redshift_g`."""
    one = type(r)(1.0)
    two = type(r)(2.0)
    omega_k = wp_kepler_omega(r, a)
    g_tt = -(one - two / r)
    g_tphi = -two * a / r
    g_phiphi = r * r + a * a + two * a * a / r
    g_grav = wp.sqrt(-g_tt - two * g_tphi * omega_k - g_phiphi * omega_k * omega_k)
    return g_grav * (one + n_phi * beta) / wp.sqrt(one - beta * beta)


# Input columns of _emitter_kernel: r, a, b, p_r, cam_alpha, cam_omega, r_isco, E_isco, L_isco,
# n_φ, β (thesis redshift). Output columns: Ω, u^t, g (Keplerian), plunging u^t, u^r, u^φ,
# g (plunging), ZAMO-measured β, thesis g.
_OUT_KEYS = ("omega", "ut", "g", "plunge_ut", "plunge_ur", "plunge_uphi", "plunge_g", "zamo_beta", "thesis_g")


@wp.kernel
def _emitter_kernel(inp: wp.array2d(dtype=Any), out: wp.array2d(dtype=Any)):
    i = wp.tid()
    r = inp[i, 0]
    a = inp[i, 1]
    b = inp[i, 2]
    p_r = inp[i, 3]
    cam_alpha = inp[i, 4]
    cam_omega = inp[i, 5]
    r_isco = inp[i, 6]
    e_isco = inp[i, 7]
    l_isco = inp[i, 8]
    out[i, 0] = wp_kepler_omega(r, a)
    out[i, 1] = wp_emitter_ut(r, a)
    out[i, 2] = wp_redshift_g(r, a, b, cam_alpha, cam_omega)
    ut, ur, uphi = wp_plunging_u(r, a, r_isco, e_isco, l_isco)
    out[i, 3] = ut
    out[i, 4] = ur
    out[i, 5] = uphi
    out[i, 6] = wp_plunging_redshift_g(r, a, b, p_r, r_isco, e_isco, l_isco, cam_alpha, cam_omega)
    out[i, 7] = wp_zamo_speed(r, a)
    out[i, 8] = wp_thesis_redshift_g(r, a, inp[i, 9], inp[i, 10])


_WP_DTYPES = {np.dtype(np.float32): wp.float32, np.dtype(np.float64): wp.float64}
for _T in _WP_DTYPES.values():
    wp.overload(_emitter_kernel, {"inp": wp.array2d(dtype=_T), "out": wp.array2d(dtype=_T)})


def evaluate_emitters(
    r, a, b=0.0, p_r=0.0, cam_alpha=1.0, cam_omega=0.0, dtype=np.float64, device="cpu", n_phi=0.0, beta=0.0
):
    """Evaluate all device functions of this module on arrays (broadcast together).

    Launches ``_emitter_kernel`` (the ``wp_*`` functions) on ``device`` in ``dtype``
    (float32 or float64) and returns a dict of numpy arrays of the broadcast shape:
    ``omega`` (Ω), ``ut`` (u^t), ``g`` (Keplerian redshift) and ``plunge_ut``, ``plunge_ur``,
    ``plunge_uphi``, ``plunge_g`` (plunging flow with r_isco, E_isco, L_isco of spin a),
    ``zamo_beta`` (emitter speed seen by the ZAMO) and ``thesis_g`` ([Z23] Eq. 4.7–4.8 with the
    given n_phi, beta). Keplerian
    entries are NaN inside the photon orbit, plunging entries meaningless outside the ISCO.
    Arguments as in :func:`redshift_g` and :func:`plunging_redshift_g`.
    """
    r, a, b, p_r, cam_alpha, cam_omega, n_phi, beta = _f64(r, a, b, p_r, cam_alpha, cam_omega, n_phi, beta)
    r_isco = np.asarray(isco_radius(a))
    cols = (
        r, a, b, p_r, cam_alpha, cam_omega, r_isco, emitter_energy(r_isco, a), emitter_angmom(r_isco, a), n_phi, beta
    )  # fmt: skip
    dt = np.dtype(dtype)
    inp = np.stack([c.ravel() for c in cols], axis=1).astype(dt)
    n = inp.shape[0]
    wdt = _WP_DTYPES[dt]
    out = wp.zeros((n, len(_OUT_KEYS)), dtype=wdt, device=device)
    if n:
        inp_wp = wp.array(inp, dtype=wdt, device=device)
        wp.launch(_emitter_kernel, dim=n, inputs=[inp_wp], outputs=[out], device=device)
    res = out.numpy()
    return {k: res[:, j].reshape(r.shape) for j, k in enumerate(_OUT_KEYS)}


def kepler_omega(r, a):
    """Keplerian Ω = 1/(r^{3/2} + a) (host wrapper of :func:`wp_kepler_omega`, [BPT72])."""
    return evaluate_emitters(r, a)["omega"]


def emitter_ut(r, a):
    """u^t of the Keplerian +φ emitter (host wrapper of :func:`wp_emitter_ut`, [BPT72])."""
    return evaluate_emitters(r, a)["ut"]


def redshift_g(r, a, b, cam_alpha=1.0, cam_omega=0.0):
    """Exact redshift g for a Keplerian emitter and a ZAMO camera (host wrapper of
    :func:`wp_redshift_g`, [Cun75]). b = p_φ/E of the photon; cam_alpha, cam_omega: the
    camera's lapse α_o and frame-dragging ω_o (defaults: observer at infinity)."""
    return evaluate_emitters(r, a, b, 0.0, cam_alpha, cam_omega)["g"]


def plunging_emitter_u(r, a):
    """(u^t, u^r, u^φ) of gas plunging from the ISCO (host wrapper of :func:`wp_plunging_u`)."""
    res = evaluate_emitters(r, a)
    return res["plunge_ut"], res["plunge_ur"], res["plunge_uphi"]


def plunging_redshift_g(r, a, b, p_r, cam_alpha=1.0, cam_omega=0.0):
    """Exact redshift g for plunging gas inside the ISCO (host wrapper of
    :func:`wp_plunging_redshift_g`, [Cun75]). p_r: covariant radial photon momentum at the hit
    (E = 1, future-directed; p_r = ±√R(r)/Δ with the sign of dr/dt of the photon)."""
    return evaluate_emitters(r, a, b, p_r, cam_alpha, cam_omega)["plunge_g"]


def disk_peak_temperature(a, mass_msun, mdot, r_in, r_out, model="page-thorne"):
    """Largest proper temperature (K) of the model over [r_in, r_out] and its radius (units GM/c²).

    The LUT maximum of :func:`temperature_lut`, refined on a fine grid between its neighbouring
    nodes (relative accuracy ~1e-6). Returns (T_peak, r_peak)."""
    r_grid, T = temperature_lut(a, mass_msun, mdot, r_in, r_out, n=4096, model=model)
    k = int(np.argmax(T))
    lo = max(r_grid[max(k - 1, 0)], float(r_in))
    hi = min(r_grid[min(k + 1, r_grid.size - 1)], float(r_out))
    r = np.linspace(lo, hi, 2001)
    T_fine = (
        thesis_temperature(r, mass_msun, mdot) if model == "thesis" else disk_temperature(r, a, mass_msun, mdot)
    )
    j = int(np.argmax(T_fine))
    return float(T_fine[j]), float(r[j])
