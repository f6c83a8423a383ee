"""A moving camera: its velocity relative to the ZAMO at its position (docs/MOTION.md).

A camera's velocity is β = (β_r, β_θ, β_φ), the components along the ZAMO's orthonormal
e_r, e_θ, e_φ in units of c, |β| < 1 (``Camera.velocity``). Host helpers here:

- :func:`check_velocity` validates it and tells a camera at rest (None or all zero) apart;
- :func:`boost_frame` gives the boost in the camera frame's components (forward, right, up) =
  (−e_r, e_φ, −e_θ) that the projection's kernels apply (kernels/projection.py);
- :func:`circular_orbit_velocity` is the velocity of the circular equatorial geodesic at r
  relative to the ZAMO there, v = ϖ(Ω − ω)/α ([BPT72] §3, with Ω of their Eq. 2.16);
- :func:`zamo_velocity` turns a coordinate velocity (dr/dt, dθ/dt, dφ/dt) (Blender's keyframed
  camera, t the Boyer–Lindquist time) into the ZAMO's components: proper lengths over the
  ZAMO's proper time dτ = α dt, β_r = ρ ṙ/(√Δ α), β_θ = ρ θ̇/α, β_φ = ϖ(φ̇ − ω)/α ([BPT72]
  §3: e_r = (√Δ/ρ)∂_r, e_θ = ∂_θ/ρ, and the ZAMO turns with dφ/dt = ω).

The boost itself (the look directions, E_c/E_F) is a device function in kernels/projection.py;
these are the host's numpy float64 counterparts for validation, metadata and tests.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from .metric import horizon_radius, kerr_delta, kerr_rho2, photon_orbit_radius, zamo_frame

ORBITS = ("prograde", "retrograde")  # along +φ (the disk's sense) or against it


class MotionError(ValueError):
    """A velocity or orbit that does not exist: the message says which and why."""


def check_velocity(velocity) -> tuple[float, float, float] | None:
    """``velocity`` as three floats (β_r, β_θ, β_φ), or None for a camera at rest (None or all
    zero). MotionError unless it is three finite numbers with |β| < 1."""
    if velocity is None:
        return None
    try:
        v = tuple(float(x) for x in velocity)
    except (TypeError, ValueError):
        raise MotionError(f"camera velocity must be three numbers (b_r, b_theta, b_phi), got {velocity!r}") from None
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise MotionError(f"camera velocity must be three finite numbers (b_r, b_theta, b_phi), got {velocity!r}")
    speed = math.sqrt(sum(x * x for x in v))
    if not speed < 1.0:
        raise MotionError(f"camera velocity {list(v)} has |beta| = {speed:.6g}: a camera moves slower than light (|beta| < 1)")
    return None if speed == 0.0 else v


def lorentz_gamma(velocity) -> float:
    """γ = 1/√(1 − β²) of a checked velocity (1 at rest)."""
    v = check_velocity(velocity)
    return 1.0 if v is None else 1.0 / math.sqrt(1.0 - sum(x * x for x in v))


def boost_frame(velocity) -> tuple[tuple[float, float, float], float, float] | None:
    """(β in (forward, right, up), γ, k = (γ − 1)/β² = γ²/(γ + 1)) of a checked velocity; None
    at rest. forward = −e_r, right = e_φ, up = −e_θ (the camera convention)."""
    v = check_velocity(velocity)
    if v is None:
        return None
    b_r, b_th, b_ph = v
    b2 = b_r * b_r + b_th * b_th + b_ph * b_ph
    gamma = 1.0 / math.sqrt(1.0 - b2)
    return (-b_r, b_ph, -b_th), gamma, gamma * gamma / (gamma + 1.0)


def zamo_displacement(velocity, d: np.ndarray) -> np.ndarray:
    """A displacement ``d`` (..., 3) in the moving camera's rest frame, components (forward,
    right, up), as the ZAMO frame measures it: the spatial part of the boosted 4-vector (0, d),
    d + (γ − 1)(d·B̂)B̂ (its time part γβ d·B̂ changes nothing in a stationary spacetime). A stereo
    rig's eyes, simultaneous in the camera's frame, sit that far apart in the ZAMO's
    (kernels/stereo.py); ``d`` itself at rest."""
    d = np.asarray(d, np.float64)
    bf = boost_frame(velocity)
    if bf is None:
        return d
    b, gamma, k = bf
    b = np.asarray(b)
    return d + (k * (d @ b))[..., None] * b  # (γ − 1)/β² (d·b) b = (γ − 1)(d·B̂)B̂


def carried_velocity(velocity, q: np.ndarray) -> tuple[float, float, float] | None:
    """``velocity`` (β_r, β_θ, β_φ) at one point expressed in another's ZAMO basis: q (3, 3) maps
    (forward, right, up) components between the two frames (kernels/stereo.carried_look)."""
    v = check_velocity(velocity)
    if v is None:
        return None
    f, r, u = np.asarray(q, np.float64) @ np.array([-v[0], v[2], -v[1]])
    return float(-f), float(-u), float(r)


def _zamo(r: float, theta: float, a: float) -> tuple[float, float, float, float, float]:
    """(α, ω, ϖ, ρ, Δ) of the ZAMO at (r, θ), from kernels/metric.py's device functions run on
    the host in float64."""
    f64 = wp.float64
    alpha, omega, sigma_over_rho = (float(x) for x in zamo_frame(f64(r), f64(theta), f64(a)))
    c = math.cos(theta)
    rho = math.sqrt(float(kerr_rho2(f64(r), f64(c * c), f64(a))))
    return alpha, omega, sigma_over_rho * math.sin(theta), rho, float(kerr_delta(f64(r), f64(a)))


def orbit_range(spin: float, orbit: str) -> float:
    """The circular photon orbit r_ph of ``orbit`` ("prograde": along +φ): timelike circular
    equatorial geodesics exist for r > r_ph. [BPT72] Eq. 2.18."""
    if orbit not in ORBITS:
        raise MotionError(f"camera orbit must be one of {', '.join(ORBITS)}, got {orbit!r}")
    return photon_orbit_radius(float(spin), prograde=orbit == "prograde")


def circular_orbit_velocity(spin: float, r: float, theta: float, orbit: str = "prograde") -> tuple[float, float, float]:
    """(0, 0, v): the velocity of the circular equatorial geodesic at r relative to the ZAMO
    there, v = ϖ(Ω − ω)/α with Ω = ±1/(r^{3/2} ± a) ([BPT72] Eq. 2.16; + along +φ).
    Only on the equator (θ = π/2) and for r > r_ph of that sense (:func:`orbit_range`); else
    MotionError saying where the orbit exists. Unstable inside the ISCO, but it exists."""
    a, r, theta = float(spin), float(r), float(theta)
    r_ph = orbit_range(a, orbit)
    if abs(theta - 0.5 * math.pi) > 1.0e-9:
        raise MotionError(
            f"a circular orbit lies in the equator: camera theta = {theta:.6g}, not pi/2 "
            f"({orbit} orbits exist for r > {r_ph:.6g} at theta = pi/2)"
        )
    if not r > r_ph:
        raise MotionError(f"no {orbit} circular orbit at r = {r:.6g}: they exist for r > {r_ph:.6g} (the photon orbit) for spin {a:g}")
    sign = 1.0 if orbit == "prograde" else -1.0
    big_omega = sign / (r**1.5 + sign * a)
    alpha, omega, varpi, _, _ = _zamo(r, 0.5 * math.pi, a)
    v = varpi * (big_omega - omega) / alpha
    return 0.0, 0.0, float(v)


def zamo_velocity(spin: float, r: float, theta: float, r_dot: float, theta_dot: float, phi_dot: float) -> tuple[float, float, float]:
    """(β_r, β_θ, β_φ) relative to the ZAMO at (r, θ) of a camera moving with the coordinate
    velocity (dr/dt, dθ/dt, dφ/dt) (t the Boyer–Lindquist time, module docstring). Not
    checked against |β| < 1 (a static camera inside the ergosphere has none): the caller checks."""
    a, r, theta = float(spin), float(r), float(theta)
    if not r > horizon_radius(a):
        raise MotionError(f"camera r = {r:.6g} is at or inside the horizon r+ = {horizon_radius(a):.6g}")
    alpha, omega, varpi, rho, delta = _zamo(r, theta, a)
    return (
        float(rho * r_dot / (math.sqrt(delta) * alpha)),
        float(rho * theta_dot / alpha),
        float(varpi * (phi_dot - omega) / alpha),
    )


__all__ = [
    "ORBITS", "MotionError", "boost_frame", "carried_velocity", "check_velocity", "circular_orbit_velocity", "lorentz_gamma",
    "orbit_range", "zamo_displacement", "zamo_velocity",
]  # fmt: skip
