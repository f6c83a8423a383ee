"""Tests of kernels/color.py against independent references (published values, closed forms)."""

import warnings

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import minimize_scalar

from kernels import color

# CODATA 2018 exact constants, written independently of the module
H, C, K = 6.62607015e-34, 299792458.0, 1.380649e-23  # J s, m/s, J/K
SIGMA = 2.0 * np.pi**5 * K**4 / (15.0 * H**3 * C**2)  # Stefan–Boltzmann, W m^-2 K^-4
WIEN_B = 2.897771955e-3  # Wien displacement constant, m K (CODATA 2018)


def test_cmf_table():
    with open(color.CMF_PATH) as f:
        first, header = f.readline(), f.readline()
    assert first.startswith("#") and "CIE 1931" in first and "colour-science" in first
    assert header.strip() == "wavelength_nm,xbar,ybar,zbar"
    lam, cmf = color.load_cmf()
    assert lam.shape == (471,) and cmf.shape == (471, 3)
    np.testing.assert_array_equal(lam, np.arange(360.0, 831.0))
    assert cmf[lam == 555.0, 1] == pytest.approx(1.0)  # ȳ peaks at 1 at 555 nm
    assert np.argmax(cmf[:, 1]) == 195
    # equal-energy white E has chromaticity (1/3, 1/3) by construction of the CIE 1931 system
    s = cmf.sum(axis=0)
    np.testing.assert_allclose(s[:2] / s.sum(), [1.0 / 3.0, 1.0 / 3.0], atol=3e-4)


@pytest.mark.parametrize(
    "T,xy",
    (
        (2000.0, (0.5267, 0.4133)),
        (4000.0, (0.3804, 0.3767)),
        (6500.0, (0.3135, 0.3236)),
        (10000.0, (0.2806, 0.2883)),
    ),
)
def test_planckian_locus(T, xy):
    np.testing.assert_allclose(color.blackbody_chromaticity(T), xy, atol=5e-4)


def test_illuminant_a():
    """CIE illuminant A: Planckian at 2848 K with c2 = 1.435e-2 m K; xy = (0.44757, 0.40745)."""
    T = 2848.0 * (H * C / K) / 1.435e-2
    np.testing.assert_allclose(color.blackbody_chromaticity(T), (0.44757, 0.40745), atol=1e-4)


def test_chromaticity_vectorised_and_limits():
    T = np.array([[0.0, 1.0], [1e4, 1e9]])
    xy = color.blackbody_chromaticity(T)
    assert xy.shape == (2, 2, 2) and np.all(np.isfinite(xy))
    lam, cmf = color.load_cmf()
    red_end = cmf[-1, :2] / cmf[-1].sum()
    np.testing.assert_allclose(xy[0, 0], red_end, atol=1e-12)
    np.testing.assert_allclose(xy[0, 1], red_end, atol=1e-6)
    # T → ∞: Rayleigh–Jeans B ∝ λ⁻⁴
    rj = (lam**-4.0) @ cmf
    np.testing.assert_allclose(xy[1, 1], rj[:2] / rj.sum(), atol=1e-4)


@pytest.mark.parametrize("T", (300.0, 5772.0, 1.0e5))
def test_stefan_boltzmann(T):
    lam_peak = WIEN_B / T
    integrand = lambda u: float(color.planck_radiance(np.exp(u), T)) * np.exp(u)  # dλ = λ du
    total, _ = quad(integrand, np.log(lam_peak / 100.0), np.log(lam_peak * 1e4), limit=200, epsrel=1e-10)
    assert total == pytest.approx(SIGMA * T**4 / np.pi, rel=1e-4)


@pytest.mark.parametrize("T", (1000.0, 5772.0, 30000.0))
def test_wien_peak(T):
    lam0 = WIEN_B / T
    res = minimize_scalar(lambda s: -float(color.planck_radiance(s * lam0, T)), bounds=(0.5, 2.0),
                          method="bounded", options={"xatol": 1e-10})
    assert res.x * lam0 * T == pytest.approx(WIEN_B, rel=1e-7)


def test_planck_no_overflow_or_warnings():
    lam = np.array([1e-10, 1e-9, 5e-7, 1e-3, 1.0])[:, None]
    T = np.array([0.0, 1e-6, 1.0, 300.0, 1e9])[None, :]
    with warnings.catch_warnings(), np.errstate(all="raise", under="ignore"):
        warnings.simplefilter("error")
        B = color.planck_radiance(lam, T)
        xyz = color.blackbody_xyz(T.ravel())
        xy = color.blackbody_chromaticity(T.ravel())
    assert np.all(np.isfinite(B)) and np.all(B >= 0.0) and np.all(B[:, 0] == 0.0)
    assert np.all(np.isfinite(xyz)) and np.all(np.isfinite(xy))
    # Rayleigh–Jeans limit hc/λkT → 0: B → 2ckT/λ⁴
    assert float(color.planck_radiance(1.0, 1e9)) == pytest.approx(2.0 * C * K * 1e9, rel=1e-4)
    # direct formula where it does not overflow
    lam0, T0 = 5e-7, 5000.0
    direct = 2.0 * H * C**2 / lam0**5 / np.expm1(H * C / (lam0 * K * T0))
    assert float(color.planck_radiance(lam0, T0)) == pytest.approx(direct, rel=1e-13)


def test_xyz_to_srgb_matrix():
    x, y = 0.3127, 0.3290  # D65
    white = np.array([x / y, 1.0, (1.0 - x - y) / y])
    rgb = color.xyz_to_linear_srgb(white)
    np.testing.assert_allclose(rgb, [1.0, 1.0, 1.0], rtol=1e-12)
    # the 4-digit matrix printed in IEC 61966-2-1
    iec = np.array([[3.2406, -1.5372, -0.4986], [-0.9689, 1.8758, 0.0415], [0.0557, -0.2040, 1.0570]])
    np.testing.assert_allclose(color.XYZ_TO_LINEAR_SRGB, iec, atol=5e-4)
    # primaries map to unit vectors
    for i, (px, py) in enumerate(((0.64, 0.33), (0.30, 0.60), (0.15, 0.06))):
        rgb = color.xyz_to_linear_srgb([px / py, 1.0, (1.0 - px - py) / py])
        assert np.argmax(rgb) == i
        np.testing.assert_allclose(np.delete(rgb, i), 0.0, atol=1e-12)


def test_srgb_encode():
    expect = [0.0, 12.92 * 0.0031308, 1.055 * 0.18 ** (1.0 / 2.4) - 0.055, 1.0, 1.0, 0.0]
    np.testing.assert_allclose(color.srgb_encode([0.0, 0.0031308, 0.18, 1.0, 2.0, -1.0]), expect, rtol=1e-12)


def test_absolute_luminance_platinum_point():
    """Pre-1979 candela: a black body at the freezing point of platinum (2041.35 K, ITS-90)
    has a luminance of 60 cd/cm² = 6e5 cd/m²; 683 lm/W was chosen to keep this (±1%)."""
    Y = color.blackbody_xyz(2041.35)[1]
    assert Y == pytest.approx(6.0e5, rel=1e-2)


def test_xyz_consistency():
    T = np.array([1500.0, 6500.0, 20000.0])
    xyz = color.blackbody_xyz(T)
    assert xyz.shape == (3, 3)
    np.testing.assert_allclose(xyz[:, :2] / xyz.sum(axis=1, keepdims=True), color.blackbody_chromaticity(T), rtol=1e-12)
    np.testing.assert_allclose(color.blackbody_linear_srgb(T), xyz @ color.XYZ_TO_LINEAR_SRGB.T, rtol=1e-12)
    # Y ≈ K_m ∫ B_λ ȳ dλ, with the integral done independently (trapezoid on the same table)
    lam, cmf = color.load_cmf()
    B = 2.0 * H * C**2 / (lam * 1e-9) ** 5 / np.expm1(H * C / (lam * 1e-9 * K * 6500.0))
    assert xyz[1, 1] == pytest.approx(683.0 * np.trapezoid(B * cmf[:, 1], lam * 1e-9), rel=1e-6)


def test_rgb_lut():
    log10T, rgb = color.blackbody_rgb_lut(100.0, 1e6, 512)
    assert log10T.shape == (512,) and rgb.shape == (512, 3)
    np.testing.assert_allclose(np.diff(log10T), 4.0 / 511, rtol=1e-12)
    np.testing.assert_allclose(rgb[-1], color.blackbody_linear_srgb(1e6), rtol=1e-12)
    log10T, rgbn = color.blackbody_rgb_lut(100.0, 1e6, 512, normalised=True)
    assert np.all(np.isfinite(rgbn))
    Y = rgbn @ np.linalg.inv(color.XYZ_TO_LINEAR_SRGB).T[:, 1]
    np.testing.assert_allclose(Y, 1.0, rtol=1e-12)
    hot = log10T > 3.5  # where the absolute version is well above underflow
    np.testing.assert_allclose(rgbn[hot], rgb[hot] / (rgb[hot] @ np.linalg.inv(color.XYZ_TO_LINEAR_SRGB).T[:, 1:2]), rtol=1e-10)
    # 6500 K is close to the D65 white: R ≈ G ≈ B
    i = np.argmin(np.abs(10**log10T - 6500.0))
    assert np.ptp(rgbn[i]) < 0.1


def test_thesis_lut():
    T, srgb = color.thesis_rgb_lut()
    assert T.shape == (101,) and srgb.shape == (101, 3)
    np.testing.assert_allclose(np.diff(T), 100.0)
    assert T[0] == 0.0 and T[-1] == 10000.0
    assert np.all(srgb >= 0.0) and np.all(srgb <= 1.0)
    np.testing.assert_allclose(srgb[0], [1.0, 0.0, 0.0], atol=1e-12)  # deep red (clipped)
    assert np.ptp(srgb[65]) < 0.05  # 6500 K ≈ white chromaticity
    assert srgb[100, 2] > srgb[100, 0]  # 10000 K is bluish


def test_thesis_log_attenuation():
    Ymax = 1e8
    f = color.thesis_log_attenuation(np.array([0.0, 0.5, 1.0, 1e4, 1e8]), Ymax)
    np.testing.assert_allclose(f, [0.0, 0.0, 0.0, 0.5, 1.0], atol=1e-15)


def test_8bit_srgb_by_table_equals_the_formula():
    """kernels.io.srgb8_float32 (the previews' and PNGs' encoding, by table) gives the bytes of
    rint(255·srgb_encode(x)) in float64: at random values, within 3 float32 steps of every level
    change, and at the special values (NaN and negatives 0, above 1 255). Every float32 from 0 to
    1.001 was compared once, exhaustively (docs/BENCHMARKS.md, session 13)."""
    from kernels.io import srgb8_table, srgb8_float32, to_preview

    rng = np.random.default_rng(3)
    x = [rng.uniform(-0.1, 1.2, 200_000).astype(np.float32), rng.uniform(0.0, 0.01, 100_000).astype(np.float32)]
    thresholds = srgb8_table()[2]
    edges = thresholds[thresholds < (1 << 31)].astype(np.int64)
    assert edges.size == 256  # one change per level 1..255, and +inf to NaN
    x.append((edges[:, None] + np.arange(-3, 4)[None, :]).astype(np.int32).view(np.float32).ravel())
    x = np.concatenate(x)
    x = x[np.isfinite(x)]
    want = np.rint(color.srgb_encode(x) * 255.0).astype(np.uint8)
    assert np.array_equal(srgb8_float32(x), want)
    special = np.array([np.nan, -np.nan, np.inf, -np.inf, -0.0, 0.0, 1.0, 2.0, 1e-45, -1.0], np.float32)
    assert srgb8_float32(special).tolist() == [0, 0, 255, 0, 0, 0, 255, 255, 0, 0]
    img = rng.uniform(0.0, 1.0, (8, 8, 4))  # float64 images take the formula itself
    assert np.array_equal(to_preview(img), np.rint(color.srgb_encode(img[..., :3]) * 255.0).astype(np.uint8))
