"""The interpolation rules that every frame kernel shares (kernels/grid/block.py, frame.py,
kernels/paths/interpolate.py), called on the device through small test kernels and checked
against numpy written out from their stated definitions; angles straddle φ = 0, where a missed
unwrap puts a mean on the far side of the sphere."""

from __future__ import annotations

import math

import numpy as np
import pytest
import warp as wp

from kernels.grid.block import bilinear_weights, interp_hit, interp_sky
from kernels.grid.frame import disk_footprint
from kernels.paths.interpolate import blend_angle, blend_direction

TWO_PI = 2.0 * math.pi
RNG = np.random.default_rng(7)


@wp.kernel
def _sky_kernel(w: wp.array(dtype=wp.vec4d), s: wp.array(dtype=wp.vec2d), out: wp.array(dtype=wp.vec2d)):
    i = wp.tid()
    out[i] = interp_sky(w[i], s[4 * i], s[4 * i + 1], s[4 * i + 2], s[4 * i + 3])


@wp.kernel
def _hit_kernel(w: wp.array(dtype=wp.vec4d), h: wp.array(dtype=wp.vec4d), out: wp.array(dtype=wp.vec4d)):
    i = wp.tid()
    out[i] = interp_hit(w[i], h[4 * i], h[4 * i + 1], h[4 * i + 2], h[4 * i + 3])


@wp.kernel
def _weights_kernel(f: wp.array(dtype=wp.vec2d), out: wp.array(dtype=wp.vec4d)):
    i = wp.tid()
    out[i] = bilinear_weights(f[i][0], f[i][1])


@wp.kernel
def _footprint_kernel(hc: wp.array(dtype=wp.vec4d), rq: wp.array(dtype=wp.vec4d), pq: wp.array(dtype=wp.vec4d),
                      out: wp.array(dtype=wp.vec4d)):  # fmt: skip
    i = wp.tid()
    r_c, ph_c, half_dr, half_dphi = disk_footprint(hc[i], rq[i], pq[i])
    out[i] = wp.vec4d(r_c, ph_c, half_dr, half_dphi)


@wp.kernel
def _blend_kernel(ab: wp.array(dtype=wp.vec4d), alpha: wp.array(dtype=wp.float64), out: wp.array(dtype=wp.vec4d)):
    i = wp.tid()
    p = ab[i]
    ang = blend_angle(p[1], p[3], alpha[i])
    th, ph = blend_direction(p[0], p[1], p[2], p[3], alpha[i])
    out[i] = wp.vec4d(ang, th, ph, 0.0)


def _launch(kernel, n, *arrays, dtype):
    inputs = [wp.array(a, dtype=t, device="cpu") for a, t in arrays]
    out = wp.zeros(n, dtype=dtype, device="cpu")
    wp.launch(kernel, dim=n, inputs=inputs, outputs=[out], device="cpu")
    return out.numpy()


def _wrap_pi(d):
    return (d + math.pi) % TWO_PI - math.pi


def _seam_angles(n: int, k: int) -> np.ndarray:
    """n groups of k angles within ±0.4 rad of a centre near φ = 0, in [0, 2π)."""
    centre = RNG.uniform(-0.3, 0.3, (n, 1))
    return (centre + RNG.uniform(-0.4, 0.4, (n, k))) % TWO_PI


def _unwrapped_mean(w: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Σ wᵢ φᵢ / Σ wᵢ with the φᵢ unwrapped around the heaviest corner, in [0, 2π)."""
    ref = phi[np.arange(len(phi)), np.argmax(w, axis=1)][:, None]
    return (ref[:, 0] + np.sum(w * _wrap_pi(phi - ref), axis=1) / w.sum(axis=1)) % TWO_PI


def _weights(n: int) -> np.ndarray:
    w = RNG.uniform(0.0, 1.0, (n, 4))
    w[RNG.uniform(size=(n, 4)) < 0.3] = 0.0  # corners of other fates carry no weight
    w[np.arange(n), RNG.integers(0, 4, n)] += 0.1
    return w


def test_sky_and_hit_means_unwrap_phi_across_zero():
    n = 200
    w = _weights(n)
    th = RNG.uniform(0.5, 2.5, (n, 4))
    phi = _seam_angles(n, 4)
    got = _launch(_sky_kernel, n, (w, wp.vec4d), (np.stack([th, phi], -1).reshape(-1, 2), wp.vec2d), dtype=wp.vec2d)
    np.testing.assert_allclose(got[:, 0], np.sum(w * th, axis=1) / w.sum(axis=1), rtol=0, atol=1e-12)
    assert np.abs(_wrap_pi(got[:, 1] - _unwrapped_mean(w, phi))).max() < 1e-12
    assert np.all((got[:, 1] >= 0.0) & (got[:, 1] < TWO_PI))

    r, pr, pt = RNG.uniform(6.0, 40.0, (n, 4)), RNG.normal(size=(n, 4)), RNG.normal(size=(n, 4))
    hits = np.stack([r, phi, pr, pt], -1).reshape(-1, 4)
    got = _launch(_hit_kernel, n, (w, wp.vec4d), (hits, wp.vec4d), dtype=wp.vec4d)
    for k, v in ((0, r), (2, pr), (3, pt)):
        np.testing.assert_allclose(got[:, k], np.sum(w * v, axis=1) / w.sum(axis=1), rtol=0, atol=1e-12)
    assert np.abs(_wrap_pi(got[:, 1] - _unwrapped_mean(w, phi))).max() < 1e-12


def test_bilinear_weights_of_the_corners_00_10_01_11():
    f = RNG.uniform(0.0, 1.0, (50, 2))
    got = _launch(_weights_kernel, 50, (f, wp.vec2d), dtype=wp.vec4d)
    x, y = f[:, 0], f[:, 1]
    want = np.stack([(1 - x) * (1 - y), x * (1 - y), (1 - x) * y, x * y], -1)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)


def test_disk_footprint_is_half_the_range_of_the_centre_and_corners():
    """The (r, φ) box of a pixel's disk footprint: the centre's (r, φ) and half the range of the
    centre's and the corners' r and φ, φ unwrapped around the centre."""
    n = 100
    rc, rq = RNG.uniform(6.0, 40.0, (n, 1)), RNG.uniform(6.0, 40.0, (n, 4))
    ph = _seam_angles(n, 5)
    hc = np.concatenate([rc, ph[:, :1], RNG.normal(size=(n, 2))], axis=1)
    got = _launch(_footprint_kernel, n, (hc, wp.vec4d), (rq, wp.vec4d), (ph[:, 1:], wp.vec4d), dtype=wp.vec4d)
    all_r = np.concatenate([rc, rq], axis=1)
    d = np.concatenate([np.zeros((n, 1)), _wrap_pi(ph[:, 1:] - ph[:, :1])], axis=1)
    np.testing.assert_allclose(got[:, 0], rc[:, 0], rtol=0, atol=0)
    np.testing.assert_allclose(got[:, 1], ph[:, 0], rtol=0, atol=0)
    np.testing.assert_allclose(got[:, 2], 0.5 * (all_r.max(1) - all_r.min(1)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(got[:, 3], 0.5 * (d.max(1) - d.min(1)), rtol=0, atol=1e-12)
    assert got[:, 3].max() < 0.8  # never the long way round the seam


@pytest.mark.parametrize("alpha", [0.0, 0.3, 0.5, 0.9, 1.0])
def test_blends_between_grids_take_the_short_way_and_keep_the_ends(alpha):
    """An angle blended the short way round; a sky direction as the normalised mean of the two
    unit vectors ((1 − α) u_a + α u_b); at α = 0 and 1 the ends exactly."""
    n = 200
    ph = _seam_angles(n, 2)
    th = RNG.uniform(0.2, 2.9, (n, 2))
    ab = np.stack([th[:, 0], ph[:, 0], th[:, 1], ph[:, 1]], -1)
    got = _launch(_blend_kernel, n, (ab, wp.vec4d), (np.full(n, alpha), wp.float64), dtype=wp.vec4d)
    want_angle = (ph[:, 0] + alpha * _wrap_pi(ph[:, 1] - ph[:, 0])) % TWO_PI
    assert np.abs(_wrap_pi(got[:, 0] - want_angle)).max() < 1e-12

    def unit(t, p):
        return np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1)

    v = (1.0 - alpha) * unit(th[:, 0], ph[:, 0]) + alpha * unit(th[:, 1], ph[:, 1])
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    np.testing.assert_allclose(unit(got[:, 1], got[:, 2]), v, rtol=0, atol=1e-12)
    if alpha in (0.0, 1.0):
        k = 0 if alpha == 0.0 else 1
        assert np.array_equal(got[:, 0], ph[:, k]) and np.array_equal(got[:, 1], th[:, k]) and np.array_equal(got[:, 2], ph[:, k])
