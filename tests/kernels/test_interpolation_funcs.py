"""The interpolation rules that every frame kernel shares (kernels/grid/block.py, kernels/frames/:
the sampler's footprint, the N-grid blend, the disk footprint), called on the device through
small test kernels and checked against numpy written out from their stated definitions; angles
straddle φ = 0, where a missed unwrap puts a mean on the far side of the sphere."""

from __future__ import annotations

import math

import numpy as np
import pytest
import warp as wp

from kernels.frames.blend import blend_add, blend_finish, new_blend
from kernels.frames.grids import PHI_CENTRE, PHI_CORNER
from kernels.frames.sample import new_sample, seam_points
from kernels.frames.shade import disk_footprint
from kernels.grid.block import bilinear_weights, interp_hit, interp_sky

TWO_PI = 2.0 * math.pi
RNG = np.random.default_rng(7)


@wp.struct
class FP:
    """The lattice fields ``seam_points`` reads (kernels/frames/grids.FrameParams)."""

    nx: int
    wrap: int
    offset: wp.float64
    finest_px: wp.float64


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
def _blend_kernel(
    n: int, phi_ref: int, w: wp.array(dtype=wp.float64), cov: wp.array(dtype=wp.vec4d), sky: wp.array(dtype=wp.vec2d),
    hit: wp.array(dtype=wp.vec4d), out: wp.array(dtype=wp.vec4d),
):  # fmt: skip
    """Pixel i blends its n grids; grid k's sample: coverage cov, sky (θ, φ) at the centre and its
    corners sky[5(n i + k) + 0..4], hit (r, φ, p_r, p_θ) at the centre and (r, φ) at the corners
    hit[5(n i + k) + 0..4] (components 0, 1). out[6 i + 0..5]: coverage, (θ, φ) of the centre and
    of corner 3 with the leaf level, the hit, (r, φ) of corner 3 with b and steps."""
    i = wp.tid()
    bl = new_blend(wp.float64(0.0))
    for k in range(n):
        j = n * i + k
        s = new_sample(wp.float64(0.0))
        s.cov = cov[j]
        s.level = k
        s.th = sky[5 * j][0]
        s.ph = sky[5 * j][1]
        s.hc = hit[5 * j]
        s.b = hit[5 * j][0] * wp.float64(0.1)
        s.steps = float(k + 1)
        for q in range(4):
            s.ts[q] = sky[5 * j + 1 + q][0]
            s.ps[q] = sky[5 * j + 1 + q][1]
            s.rq[q] = hit[5 * j + 1 + q][0]
            s.pq[q] = hit[5 * j + 1 + q][1]
        if w[j] > wp.float64(0.0):
            bl = blend_add(bl, s, w[j], float(w[j]), k, phi_ref, True)
    bl = blend_finish(bl, phi_ref)
    out[6 * i] = bl.cov
    out[6 * i + 1] = wp.vec4d(bl.th, bl.ph, wp.float64(float(bl.level)), wp.float64(0.0))
    out[6 * i + 2] = wp.vec4d(bl.ts[3], bl.ps[3], wp.float64(0.0), wp.float64(0.0))
    out[6 * i + 3] = bl.hc
    out[6 * i + 4] = wp.vec4d(bl.rq[3], bl.pq[3], bl.b, wp.float64(bl.steps))
    out[6 * i + 5] = wp.vec4d(wp.float64(float(bl.n_sky)), wp.float64(float(bl.n_disk)), wp.float64(0.0), wp.float64(0.0))


@wp.kernel
def _seam_kernel(fp: FP, xc: wp.array(dtype=wp.vec2d), xs: wp.array(dtype=wp.vec4d), ys: wp.array(dtype=wp.vec4d), out: wp.array(dtype=wp.vec4d)):
    i = wp.tid()
    uc, vc, us, vs = seam_points(fp, xc[i][0], xc[i][1], xs[i], ys[i])
    out[2 * i] = wp.vec4d(uc, vc, wp.float64(0.0), wp.float64(0.0))
    out[2 * i + 1] = us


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


def _unit(t, p):
    return np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1)


def _blend(w, cov, sky, hit, phi_ref=PHI_CORNER):
    m, n = w.shape
    inputs = [n, int(phi_ref), wp.array(w.ravel(), dtype=wp.float64, device="cpu"), wp.array(cov.reshape(-1, 4), dtype=wp.vec4d, device="cpu"),
              wp.array(sky.reshape(-1, 2), dtype=wp.vec2d, device="cpu"), wp.array(hit.reshape(-1, 4), dtype=wp.vec4d, device="cpu")]  # fmt: skip
    out = wp.zeros(6 * m, dtype=wp.vec4d, device="cpu")
    wp.launch(_blend_kernel, dim=m, inputs=inputs, outputs=[out], device="cpu")
    return out.numpy().reshape(m, 6, 4)


def _samples(m: int, n: int, sky_p: float, disk_p: float):
    """m pixels of n grids: weights (some 0), coverages (sky, disk present with the given
    probabilities), sky directions and disk hits whose φ straddle φ = 0 (centre and corners)."""
    w = RNG.uniform(0.05, 1.0, (m, n))
    w[RNG.uniform(size=(m, n)) < 0.2] = 0.0
    w[np.arange(m), RNG.integers(0, n, m)] += 0.1
    w /= w.sum(axis=1, keepdims=True)
    cov = np.zeros((m, n, 4))
    cov[..., 0] = np.where(RNG.uniform(size=(m, n)) < sky_p, RNG.uniform(0.1, 1.0, (m, n)), 0.0)
    cov[..., 2] = np.where(RNG.uniform(size=(m, n)) < disk_p, RNG.uniform(0.1, 1.0, (m, n)), 0.0)
    sky = np.stack([RNG.uniform(0.3, 2.8, (m, n, 5)), _seam_angles(m * n, 5).reshape(m, n, 5)], -1)
    hit = np.stack([RNG.uniform(6.0, 40.0, (m, n, 5)), _seam_angles(m * n, 5).reshape(m, n, 5),
                    RNG.normal(size=(m, n, 5)), RNG.normal(size=(m, n, 5))], -1)  # fmt: skip
    return w, cov, sky, hit


@pytest.mark.parametrize("n", [2, 3, 4])
def test_the_n_grid_blend_is_the_weighted_mean_of_what_each_grid_sees(n):
    """Coverages Σ wₖ covₖ; the sky direction (centre, corners) the normalised Σ wₖ uₖ over the grids
    that see the sky; the disk's r, p_r, p_θ, b and the corners' r weighted means over the grids
    that see the disk (weights renormalised), φ their unwrapped mean; a fate seen by one grid
    keeps its values bitwise; steps by all grids; the level the heaviest grid's."""
    m = 300
    w, cov, sky, hit = _samples(m, n, 0.7, 0.7)
    got = _blend(w, cov, sky, hit)
    np.testing.assert_allclose(got[:, 0], np.einsum("mk,mkc->mc", w, cov), rtol=0, atol=1e-15)
    sees_sky, sees_disk = (w > 0) & (cov[..., 0] > 0), (w > 0) & (cov[..., 2] > 0)
    assert np.array_equal(got[:, 5, 0], sees_sky.sum(1)) and np.array_equal(got[:, 5, 1], sees_disk.sum(1))
    ws = np.where(sees_sky, w, 0.0)
    for row, q in ((1, 0), (2, 4)):  # the centre, corner 3
        v = np.einsum("mk,mkc->mc", ws, _unit(sky[:, :, q, 0], sky[:, :, q, 1]))
        ok = sees_sky.any(1)
        v = v[ok] / np.linalg.norm(v[ok], axis=1, keepdims=True)
        np.testing.assert_allclose(_unit(got[ok, row, 0], got[ok, row, 1]), v, rtol=0, atol=1e-12)
    wd = np.where(sees_disk, w, 0.0)
    ok = sees_disk.any(1)
    wn = wd[ok] / wd[ok].sum(1, keepdims=True)
    for col in (0, 2, 3):
        np.testing.assert_allclose(got[ok, 3, col], np.sum(wn * hit[ok, :, 0, col], 1), rtol=0, atol=1e-12)
    np.testing.assert_allclose(got[ok, 4, 0], np.sum(wn * hit[ok, :, 4, 0], 1), rtol=0, atol=1e-12)
    np.testing.assert_allclose(got[ok, 4, 2], np.sum(wn * 0.1 * hit[ok, :, 0, 0], 1), rtol=0, atol=1e-12)
    for row, q in ((3, 0), (4, 4)):  # φ of the hit at the centre and at corner 3: within ±0.7 rad of each other
        ph = hit[ok, :, q, 1]
        ref = ph[np.arange(len(ph)), np.argmax(wd[ok] > 0, axis=1)][:, None]
        want = (ref[:, 0] + np.sum(wn * _wrap_pi(ph - ref), 1)) % TWO_PI
        assert np.abs(_wrap_pi(got[ok, row, 1] - want)).max() < 1e-12
    np.testing.assert_allclose(got[:, 4, 3], np.sum(w * (np.arange(n) + 1.0), 1), rtol=1e-6)
    heaviest = n - 1 - np.argmax(w[:, ::-1], axis=1)  # the later on ties
    assert np.array_equal(got[:, 1, 2], heaviest)
    one = sees_disk.sum(1) == 1
    k = np.argmax(sees_disk[one], axis=1)
    assert one.any() and np.array_equal(got[one, 3], hit[one][np.arange(one.sum()), k, 0])
    one = sees_sky.sum(1) == 1
    k = np.argmax(sees_sky[one], axis=1)
    assert one.any() and np.array_equal(got[one, 2, :2], sky[one][np.arange(one.sum()), k, 4])


@pytest.mark.parametrize("alpha", [0.0, 0.3, 0.5, 0.9, 1.0])
def test_two_grids_at_alpha_blend_the_short_way_and_keep_the_ends(alpha):
    """Weights (1 − α, α) (a camera path's frame): an angle blended the short way round, the sky
    direction the normalised (1 − α) u_a + α u_b; at α = 0 and 1 (one grid read) the ends exactly."""
    m = 200
    w, cov, sky, hit = _samples(m, 2, 1.0, 1.0)
    w = np.tile([1.0 - alpha, alpha], (m, 1))
    got = _blend(w, cov, sky, hit)
    k = 0 if alpha < 0.5 else 1
    if alpha in (0.0, 1.0):
        assert np.array_equal(got[:, 1, :2], sky[:, k, 0]) and np.array_equal(got[:, 3], hit[:, k, 0])
    ph_a, ph_b = hit[:, 0, 0, 1], hit[:, 1, 0, 1]
    assert np.abs(_wrap_pi(got[:, 3, 1] - (ph_a + alpha * _wrap_pi(ph_b - ph_a)))).max() < 1e-12
    v = (1.0 - alpha) * _unit(sky[:, 0, 0, 0], sky[:, 0, 0, 1]) + alpha * _unit(sky[:, 1, 0, 0], sky[:, 1, 0, 1])
    np.testing.assert_allclose(_unit(got[:, 1, 0], got[:, 1, 1]), v / np.linalg.norm(v, axis=1, keepdims=True), rtol=0, atol=1e-12)
    assert np.all(got[:, 1, 2] == k)


def test_the_corners_phi_reference_differs_only_for_footprints_wider_than_pi():
    """The disk's φ at a corner, unwrapped around the first grid's φ at that corner (PHI_CORNER) or
    at the centre (PHI_CENTRE): the same mean while a footprint spans less than π around the
    centre; across a footprint spanning about π they part (the viewport's and the path's rules)."""
    m = 200
    w, cov, sky, hit = _samples(m, 4, 1.0, 1.0)
    a, b = _blend(w, cov, sky, hit, PHI_CORNER), _blend(w, cov, sky, hit, PHI_CENTRE)
    assert np.abs(_wrap_pi(a[:, 4, 1] - b[:, 4, 1])).max() < 1e-12
    hit[:, :, 4, 1] = (hit[:, :, 0, 1] + math.pi + RNG.uniform(-0.3, 0.3, (m, 4))) % TWO_PI  # corner 3 across the ring
    a, b = _blend(w, cov, sky, hit, PHI_CORNER), _blend(w, cov, sky, hit, PHI_CENTRE)
    ph = hit[:, :, 4, 1]
    wn = np.where(w > 0, w, 0.0) / np.where(w > 0, w, 0.0).sum(1, keepdims=True)
    ref = ph[np.arange(m), np.argmax(w > 0, axis=1)][:, None]
    want = (ref[:, 0] + np.sum(wn * _wrap_pi(ph - ref), 1)) % TWO_PI
    assert np.abs(_wrap_pi(a[:, 4, 1] - want)).max() < 1e-12
    assert np.abs(_wrap_pi(a[:, 4, 1] - b[:, 4, 1])).max() > 0.1


def test_seam_points_unwrap_the_corners_next_to_the_centre():
    """A footprint across a 360° grid's seam (x = 0 ≡ W): the centre wrapped into [0, nx), each
    corner within half the image of it (lattice units: (x − offset)/finest_px)."""
    fp = FP()
    fp.nx, fp.wrap, fp.offset, fp.finest_px = 64, 1, 0.0, 4.0
    width = 256.0
    m = 100
    xc = np.stack([RNG.uniform(-3.0, 3.0, m) % width, RNG.uniform(0.0, 128.0, m)], -1)
    xs = (xc[:, :1] + RNG.uniform(-4.0, 4.0, (m, 4))) % width
    ys = xc[:, 1:] + RNG.uniform(-2.0, 2.0, (m, 4))
    res = wp.zeros(2 * m, dtype=wp.vec4d, device="cpu")
    wp.launch(_seam_kernel, dim=m, inputs=[fp, wp.array(xc, dtype=wp.vec2d, device="cpu"), wp.array(xs, dtype=wp.vec4d, device="cpu"),
              wp.array(ys, dtype=wp.vec4d, device="cpu")], outputs=[res], device="cpu")  # fmt: skip
    res = res.numpy().reshape(m, 2, 4)
    uc, us = res[:, 0, 0], res[:, 1]
    assert np.all((uc >= 0.0) & (uc < 64.0))
    np.testing.assert_allclose(uc, (xc[:, 0] / 4.0) % 64.0, rtol=0, atol=1e-12)
    du = us - uc[:, None]
    assert np.abs(du).max() <= 1.0 + 1e-12  # 4 px of 4 px per cell, never across the image
    np.testing.assert_allclose(((uc[:, None] + du) * 4.0) % width, xs, rtol=0, atol=1e-9)
