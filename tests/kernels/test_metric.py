"""Characteristic radii against literature values, and the ZAMO frame against the metric."""

import math

import numpy as np
import pytest
import warp as wp

from kernels import horizon_radius, isco_radius, photon_orbit_radius
from kernels.metric import zamo_frame


def test_radii_literature_a094():
    # PHYSICS.md example values for a = 0.94 (from [BPT72] closed forms).
    assert horizon_radius(0.94) == pytest.approx(1.341174, abs=1e-6)
    assert isco_radius(0.94) == pytest.approx(2.023593, abs=1e-6)
    assert photon_orbit_radius(0.94, prograde=True) == pytest.approx(1.425244, abs=1e-6)
    assert photon_orbit_radius(0.94, prograde=False) == pytest.approx(3.946366, abs=1e-6)


def test_radii_limits():
    assert horizon_radius(0.0) == 2.0
    assert isco_radius(0.0) == pytest.approx(6.0, abs=1e-12)
    assert photon_orbit_radius(0.0) == pytest.approx(3.0, abs=1e-12)
    # Extremal limits [BPT72]: prograde ISCO and photon orbit → 1, retrograde → 9 and 4.
    assert isco_radius(1.0) == pytest.approx(1.0, abs=1e-9)
    assert isco_radius(-1.0) == pytest.approx(9.0, abs=1e-9)
    assert isco_radius(0.7, prograde=False) == pytest.approx(isco_radius(-0.7))
    assert photon_orbit_radius(1.0) == pytest.approx(1.0, abs=1e-9)
    assert photon_orbit_radius(1.0, prograde=False) == pytest.approx(4.0, abs=1e-9)


def test_isco_is_marginally_stable():
    # Independent check: at the ISCO the circular-orbit energy E(r) of [BPT72] Eq. 2.12 is minimal.
    for a in (-0.9, 0.0, 0.5, 0.99):
        r = np.linspace(isco_radius(a) * 0.9, isco_radius(a) * 1.2, 20001)
        x = np.sqrt(r)
        with np.errstate(invalid="ignore"):
            e = (r * x - 2 * x + a) / (r**0.75 * np.sqrt(r * x - 3 * x + 2 * a))
        assert r[np.nanargmin(e)] == pytest.approx(isco_radius(a), rel=2e-4)


@wp.kernel
def _zamo_kernel(rt: wp.array(dtype=wp.vec2d), a: wp.float64, out: wp.array(dtype=wp.vec3d)):
    i = wp.tid()
    alpha, omega, s_over_rho = zamo_frame(rt[i][0], rt[i][1], a)
    out[i] = wp.vec3d(alpha, omega, s_over_rho)


def test_zamo_frame_from_metric_components():
    """α² = −g_tt + g_tφ²/g_φφ, ω = −g_tφ/g_φφ, ϖ² = g_φφ from the covariant BL metric."""
    a = 0.9
    rt = np.array([[50.0, 0.45 * math.pi], [2.0, 0.3], [1e4, 1e-4], [1.5, math.pi / 2]])
    out = wp.zeros(len(rt), dtype=wp.vec3d, device="cpu")
    wp.launch(_zamo_kernel, dim=len(rt), inputs=[wp.array(rt, dtype=wp.vec2d, device="cpu"), a, out], device="cpu")
    got = out.numpy()
    for (r, th), (alpha, omega, s_over_rho) in zip(rt, got):
        rho2 = r * r + a * a * math.cos(th) ** 2
        g_tt = -(1 - 2 * r / rho2)
        g_tp = -2 * a * r * math.sin(th) ** 2 / rho2
        g_pp = (r * r + a * a + 2 * a * a * r * math.sin(th) ** 2 / rho2) * math.sin(th) ** 2
        assert alpha == pytest.approx(math.sqrt(-g_tt + g_tp**2 / g_pp), rel=1e-12)
        assert omega == pytest.approx(-g_tp / g_pp, rel=1e-12)
        assert s_over_rho * math.sin(th) == pytest.approx(math.sqrt(g_pp), rel=1e-12)
