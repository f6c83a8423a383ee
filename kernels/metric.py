"""Kerr metric in Boyer–Lindquist coordinates: metric functions and characteristic radii.

Units G = M = c = 1, signature (−+++), spin ``a`` along +z with |a| < 1; a < 0 means the hole
spins against the +φ direction in which the disk orbits. Symbols follow [JvTFT15] App. A:
Δ = ``delta``, ρ² = ``rho2``, Σ² = ``sigma2``, α = ``alpha``, ω = ``omega``, ϖ = ``varpi``.

The ``kerr_*`` / ``zamo_frame`` functions are Warp device functions, generic over float32 and
float64; host code uses the closed-form radii below (numpy, float64).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import warp as wp


@wp.func
def kerr_delta(r: Any, a: Any):
    """Δ = r² − 2r + a². [JvTFT15] Eq. A.1."""
    return r * r - type(r)(2.0) * r + a * a


@wp.func
def kerr_rho2(r: Any, cos2: Any, a: Any):
    """ρ² = r² + a² cos²θ. [JvTFT15] Eq. A.1."""
    return r * r + a * a * cos2


@wp.func
def kerr_sigma2(r: Any, sin2: Any, a: Any, delta: Any):
    """Σ² = (r² + a²)² − a² Δ sin²θ. [JvTFT15] Eq. A.1."""
    ra = r * r + a * a
    return ra * ra - a * a * delta * sin2


@wp.func
def zamo_frame(r: Any, theta: Any, a: Any):
    """Lapse α = ρ√Δ/Σ, frame dragging ω = 2ar/Σ², and Σ/ρ (= ϖ/sinθ) of the ZAMO at (r, θ).

    [JvTFT15] Eq. A.1, [BPT72] Eq. 3.2. Returned as (α, ω, Σ/ρ) so that ϖ = (Σ/ρ) sinθ and
    b/sinθ stay finite on the spin axis. Valid outside the outer horizon (Δ > 0).
    """
    s = wp.sin(theta)
    c = wp.cos(theta)
    delta = kerr_delta(r, a)
    rho2 = kerr_rho2(r, c * c, a)
    sigma2 = kerr_sigma2(r, s * s, a, delta)
    alpha = wp.sqrt(rho2 * delta / sigma2)
    omega = type(r)(2.0) * a * r / sigma2
    sigma_over_rho = wp.sqrt(sigma2 / rho2)
    return alpha, omega, sigma_over_rho


def horizon_radius(a: float) -> float:
    """Outer event horizon r₊ = 1 + √(1 − a²). [BL]; valid for |a| < 1."""
    return 1.0 + float(np.sqrt(1.0 - a * a))


def photon_orbit_radius(a: float, prograde: bool = True) -> float:
    """Circular equatorial photon orbit r_ph = 2{1 + cos[(2/3) arccos(∓a)]}. [BPT72] Eq. 2.18.

    ``prograde`` is relative to +φ (the disk's sense); with signed ``a`` the prograde orbit of a
    hole with a < 0 is the retrograde one of |a|.
    """
    s = -a if prograde else a
    return 2.0 * (1.0 + float(np.cos(2.0 / 3.0 * np.arccos(s))))


def isco_radius(a, prograde: bool = True):
    """Innermost stable circular orbit. [BPT72] Eq. 2.21; valid for −1 ≤ a ≤ 1 (scalar or array).

    Z1 = 1 + (1 − a²)^{1/3}[(1 + a)^{1/3} + (1 − a)^{1/3}], Z2 = √(3a² + Z1²),
    r_isco = 3 + Z2 − sgn(a)√((3 − Z1)(3 + Z1 + 2Z2)) with signed a: the orbit runs along +φ, so
    a < 0 (or ``prograde=False``) gives the retrograde ISCO of |a| (6 at a = 0, 1 at a = 1, 9 at a = −1).
    """
    a = np.asarray(a if prograde else np.negative(a), dtype=np.float64)
    z1 = 1.0 + np.cbrt(1.0 - a * a) * (np.cbrt(1.0 + a) + np.cbrt(1.0 - a))
    z2 = np.sqrt(3.0 * a * a + z1 * z1)
    root = np.sqrt(np.maximum((3.0 - z1) * (3.0 + z1 + 2.0 * z2), 0.0))
    r = 3.0 + z2 - np.sign(a) * root
    return float(r) if r.ndim == 0 else r
