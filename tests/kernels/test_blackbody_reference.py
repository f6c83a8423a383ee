"""Black-body colour against a Planck × CIE 1931 integration written here.

kernels/color.py sums B_λ(T) x̄(λ) Δλ over the 1 nm table (rectangle rule, log-space Planck).
This file reads the same data file (kernels/data/cie1931_2deg.csv, the CIE 1931 2° observer)
with the csv module, writes Planck's law from h, c, k, integrates with Simpson's rule on the
table (scipy.integrate.simpson) and derives the sRGB matrix from the primaries and D65 by
Cramer's rule. It then checks, over 1000 K … 1e5 K, the chromaticity (x, y) and luminance Y
of color.blackbody_chromaticity / blackbody_xyz / blackbody_log10_luminance, and the colour of
every disk pixel of a render (the renderer's LUT path) at the observed temperature g·T of its
disk.T AOV.
"""

from __future__ import annotations

import csv
import math
import os

import numpy as np
import pytest
from scipy.integrate import simpson

from kernels import color

H_PLANCK = 6.62607015e-34  # J s (SI, exact)
C_LIGHT = 299792458.0  # m/s (exact)
K_BOLTZMANN = 1.380649e-23  # J/K (exact)
K_M = 683.0  # lm/W, luminous efficacy of 540 THz radiation (SI definition of the candela)

CSV = os.path.join(os.path.dirname(__file__), "..", "..", "kernels", "data", "cie1931_2deg.csv")
TEMPERATURES = np.geomspace(1000.0, 1.0e5, 41)


def cmf_table():
    lam, cmf = [], []
    with open(CSV, newline="") as f:
        for row in csv.reader(f):
            if not row or row[0].startswith("#") or row[0] == "wavelength_nm":
                continue
            lam.append(float(row[0]))
            cmf.append([float(v) for v in row[1:4]])
    return np.array(lam) * 1e-9, np.array(cmf)  # m, (n, 3)


def planck(lam, T):
    """B_λ(T) = 2hc²/λ⁵ / (exp(hc/λkT) − 1), W sr⁻¹ m⁻³."""
    return 2.0 * H_PLANCK * C_LIGHT**2 / lam**5 / np.expm1(H_PLANCK * C_LIGHT / (lam * K_BOLTZMANN * T))


def reference_xyz(T):
    """Absolute XYZ (Y in cd/m²) per temperature, Simpson's rule over 360–830 nm."""
    lam, cmf = cmf_table()
    T = np.atleast_1d(np.asarray(T, dtype=np.float64))
    spec = planck(lam[None, :], T[:, None])  # (nT, nλ)
    return K_M * np.stack([simpson(spec * cmf[:, j], x=lam, axis=1) for j in range(3)], axis=1)


def srgb_to_xyz():
    """Linear sRGB → XYZ: columns are the Rec. 709 primaries' XYZ, scaled (Cramer's rule) so
    that RGB = (1, 1, 1) is D65 with Y = 1 (IEC 61966-2-1)."""
    prim = [(0.64, 0.33), (0.30, 0.60), (0.15, 0.06)]
    wx, wy = 0.3127, 0.3290
    cols = np.array([[x / y, 1.0, (1.0 - x - y) / y] for x, y in prim]).T
    white = np.array([wx / wy, 1.0, (1.0 - wx - wy) / wy])
    det = np.linalg.det(cols)
    scale = []
    for j in range(3):
        m = cols.copy()
        m[:, j] = white
        scale.append(np.linalg.det(m) / det)
    return cols * np.array(scale)[None, :]


def test_chromaticity_matches_reference():
    """Planckian locus (x, y) over 1000 K … 1e5 K: measured max |Δ| 9.0e-7 (sum vs Simpson)."""
    xyz = reference_xyz(TEMPERATURES)
    xy_ref = xyz[:, :2] / xyz.sum(1, keepdims=True)
    d = np.abs(color.blackbody_chromaticity(TEMPERATURES) - xy_ref)
    assert d.max() < 5e-6, d.max()


def test_luminance_matches_reference():
    """Absolute Y (cd/m²) over 1000 K … 1e5 K, linear and log forms: measured max relative
    difference 5.3e-7 for both."""
    y_ref = reference_xyz(TEMPERATURES)[:, 1]
    rel = np.abs(color.blackbody_xyz(TEMPERATURES)[:, 1] / y_ref - 1.0)
    assert rel.max() < 3e-6, rel.max()
    rel_log = np.abs(10.0 ** color.blackbody_log10_luminance(TEMPERATURES) / y_ref - 1.0)
    assert rel_log.max() < 3e-6, rel_log.max()


def test_srgb_matrix_matches_reference():
    """XYZ → linear sRGB vs the inverse of the matrix derived here (measured max |Δ| 8.9e-16)."""
    d = np.abs(color.XYZ_TO_LINEAR_SRGB - np.linalg.inv(srgb_to_xyz())).max()
    assert d < 1e-14, d


def test_rendered_disk_colour_is_the_blackbody_at_gT():
    """Every disk pixel of a render (blackbody mode, physical intensity, black sky): its
    chromaticity is the reference locus at the observed temperature gT of its disk.T AOV, and its
    luminance is Y_ref(gT) times one exposure constant for the whole image. Measured: max |Δxy|
    7.8e-7, spread of Y_pix/Y_ref(gT) 8.8e-6 (844 pixels, gT = 3800 … 29000 K; the LUT's
    linear interpolation in log T, float32 beauty and AOV)."""
    from kernels import Camera, Disk, RenderSettings, Scene, render

    scene = Scene(spin=0.999, camera=Camera(30.0, 0.42 * math.pi, 0.0), disk=Disk(None, 40.0), sky="black")
    res = render(scene, RenderSettings(width=64, height=32, precision="float64", device="cpu"))
    T_obs = res.aovs["disk.T"].astype(np.float64)
    on = (res.aovs["fate"] == 2) & (T_obs > 1000.0)
    assert on.sum() > 100
    xyz = res.beauty[..., :3][on].astype(np.float64) @ srgb_to_xyz().T
    ref = reference_xyz(T_obs[on])
    dxy = np.abs(xyz[:, :2] / xyz.sum(1, keepdims=True) - ref[:, :2] / ref.sum(1, keepdims=True)).max()
    ratio = xyz[:, 1] / ref[:, 1]
    spread = np.abs(ratio / np.median(ratio) - 1.0).max()
    assert dxy < 5e-6, dxy
    assert spread < 5e-5, spread
