"""Black-body colour: Planck spectrum → CIE 1931 XYZ → linear sRGB, and lookup tables.

Host numpy (float64) only: colours are tabulated once (log-T LUT) and looked up by the render
kernels. A redshifted black body stays a black body: with I_ν/ν³ invariant, a surface at
temperature T seen with redshift g has the observed spectrum B_ν(gT) exactly, so the
observed colour and radiance are those of the LUT at gT (no extra g⁴ factor).

References (keys in docs/references.md): [CIE31], [sRGB], [Z23].
"""

import functools
import os

import numpy as np

__all__ = [
    "load_cmf",
    "planck_radiance",
    "blackbody_xyz",
    "blackbody_chromaticity",
    "blackbody_linear_srgb",
    "blackbody_rgb_lut",
    "xyz_to_linear_srgb",
    "XYZ_TO_LINEAR_SRGB",
    "srgb_encode",
    "thesis_rgb_lut",
    "thesis_log_attenuation",
    "blackbody_log10_luminance",
    "blackbody_lut",
]

# --- physical constants (SI, CODATA 2018; h, c, k are exact) ------------------------------
H_PLANCK = 6.62607015e-34  # Planck constant, J s
C_LIGHT = 299792458.0  # speed of light, m/s
K_BOLTZMANN = 1.380649e-23  # Boltzmann constant, J/K
C2 = H_PLANCK * C_LIGHT / K_BOLTZMANN  # second radiation constant hc/k, m K (1.438777e-2)
K_M = 683.0  # luminous efficacy of 540 THz radiation, lm/W (SI definition of the candela)

CMF_PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "cie1931_2deg.csv")
CMF_STEP_M = 1.0e-9  # wavelength step of the shipped CIE table, m (1 nm)

# sRGB primaries and white point, CIE 1931 xy [sRGB] (Rec. ITU-R BT.709, D65).
SRGB_PRIMARIES_XY = ((0.64, 0.33), (0.30, 0.60), (0.15, 0.06))
D65_XY = (0.3127, 0.3290)


@functools.lru_cache(maxsize=1)
def _cmf_table():
    lam_nm_and_cmf = np.loadtxt(CMF_PATH, delimiter=",", comments="#", skiprows=2)
    lam_nm = lam_nm_and_cmf[:, 0]
    cmf = lam_nm_and_cmf[:, 1:4]
    lam_nm.setflags(write=False)
    cmf.setflags(write=False)
    return lam_nm, cmf


def load_cmf():
    """CIE 1931 2° colour-matching functions [CIE31] from kernels/data/cie1931_2deg.csv.

    Returns (wavelength_nm (471,), cmf (471, 3) = x̄, ȳ, z̄), 360–830 nm at 1 nm, read-only.
    """
    return _cmf_table()


def _log_planck(lam_m, T):
    """ln B_λ(T) (B_λ in W sr⁻¹ m⁻³); −inf where B_λ = 0 (T ≤ 0). Overflow-free: uses
    1/(eˣ − 1) = e^{−x}/(1 − e^{−x}) with x = hc/(λkT)."""
    lam_m, T = np.broadcast_arrays(np.asarray(lam_m, dtype=np.float64), np.asarray(T, dtype=np.float64))
    pos = T > 0.0
    x = C2 / (lam_m * np.where(pos, T, 1.0))
    log_b = np.log(2.0 * H_PLANCK * C_LIGHT**2) - 5.0 * np.log(lam_m) - x - np.log(-np.expm1(-x))
    return np.where(pos, log_b, -np.inf)


def planck_radiance(lam_m, T):
    """Spectral radiance of a black body, B_λ = (2hc²/λ⁵)/(e^{hc/(λkT)} − 1), W sr⁻¹ m⁻³.

    Planck's law ([Z23] Eq. 4.9 is π B_λ, the hemispherical flux). lam_m: wavelength in m (> 0);
    T: temperature in K (≥ 0; B = 0 at T = 0). Broadcasts; no overflow or warnings for T → 0
    or hc/(λkT) → ∞ (the exponential underflows to 0 instead).
    """
    return np.exp(_log_planck(lam_m, T))


def _spectrum_times_cmf(T, normalised):
    """Σ_λ B_λ(T) (x̄, ȳ, z̄) Δλ, shape T.shape + (3,). With normalised=True the spectrum is
    divided by its maximum over the table first (finite for any T > 0; T ≤ 0 gives the
    T → 0 limit, the 830 nm end of the table)."""
    lam_nm, cmf = load_cmf()
    T = np.asarray(T, dtype=np.float64)
    log_b = _log_planck(lam_nm * CMF_STEP_M, T[..., None])
    if normalised:
        # T → 0 limit: all weight on the longest wavelength of the table.
        red_end = np.where(np.arange(lam_nm.size) == lam_nm.size - 1, 0.0, -np.inf)
        log_b = np.where(T[..., None] > 0.0, log_b, red_end)
        log_b = log_b - np.max(log_b, axis=-1, keepdims=True)
    return np.exp(log_b) @ cmf * CMF_STEP_M


def blackbody_xyz(T):
    """Absolute CIE 1931 XYZ of a black body's radiance, Y in cd/m².

    [CIE31]: X = K_m Σ_λ B_λ(T) x̄(λ) Δλ (likewise Y, Z), K_m = 683 lm/W, 360–830 nm at
    Δλ = 1 nm. T in K (≥ 0), any shape; returns T.shape + (3,). Underflows to 0 for
    T ≲ 10 K (float64); use :func:`blackbody_chromaticity` for colours at any T.
    """
    return K_M * _spectrum_times_cmf(T, normalised=False)


def blackbody_chromaticity(T):
    """CIE 1931 xy chromaticity of a black body (the Planckian locus), shape T.shape + (2,).

    [CIE31]: x = X/(X + Y + Z), y = Y/(X + Y + Z) with XYZ as in :func:`blackbody_xyz`,
    computed from the peak-normalised spectrum, so finite for every T ≥ 0 (T = 0 gives the
    T → 0 limit, the 830 nm point of the spectrum locus).
    """
    xyz = _spectrum_times_cmf(T, normalised=True)
    return xyz[..., :2] / np.sum(xyz, axis=-1, keepdims=True)


def _rgb_to_xyz_matrix(primaries_xy, white_xy):
    """RGB → XYZ matrix whose columns are the primaries' XYZ, scaled so that RGB = (1, 1, 1)
    is the white point with Y = 1 (the construction used by [sRGB])."""
    xy = np.asarray(primaries_xy, dtype=np.float64)
    P = np.stack([xy[:, 0] / xy[:, 1], np.ones(3), (1.0 - xy[:, 0] - xy[:, 1]) / xy[:, 1]])
    w = np.array([white_xy[0] / white_xy[1], 1.0, (1.0 - white_xy[0] - white_xy[1]) / white_xy[1]])
    return P * np.linalg.solve(P, w)


# Linear sRGB from CIE XYZ [sRGB] (IEC 61966-2-1 prints this matrix rounded to 4 digits).
XYZ_TO_LINEAR_SRGB = np.linalg.inv(_rgb_to_xyz_matrix(SRGB_PRIMARIES_XY, D65_XY))
XYZ_TO_LINEAR_SRGB.setflags(write=False)


def xyz_to_linear_srgb(xyz):
    """Linear sRGB from CIE XYZ, RGB = M · XYZ with M = XYZ_TO_LINEAR_SRGB [sRGB]
    (Rec. 709 primaries, D65 white → R = G = B = Y). xyz: shape (..., 3); no clipping, so
    out-of-gamut colours have negative components."""
    return np.asarray(xyz, dtype=np.float64) @ XYZ_TO_LINEAR_SRGB.T


def srgb_encode(rgb_linear):
    """sRGB transfer function (gamma encoding) [sRGB]: 12.92 c for c ≤ 0.0031308,
    else 1.055 c^{1/2.4} − 0.055. Input clipped to [0, 1]."""
    c = np.clip(np.asarray(rgb_linear, dtype=np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1.0 / 2.4) - 0.055)


def blackbody_linear_srgb(T):
    """Absolute linear sRGB of a black body's radiance (Y scale: cd/m²), T.shape + (3,).

    :func:`blackbody_xyz` followed by :func:`xyz_to_linear_srgb` [CIE31; sRGB]; unclipped
    (low temperatures lie outside the sRGB gamut: negative blue/green).
    """
    return xyz_to_linear_srgb(blackbody_xyz(T))


def blackbody_rgb_lut(T_min=100.0, T_max=1.0e6, n=1024, normalised=False):
    """Black-body colour LUT on a uniform log10(T) grid: returns (log10T_grid (n,), rgb (n, 3)).

    normalised=False: absolute linear sRGB radiance of :func:`blackbody_linear_srgb`, in units
    where Y = 1 is 1 cd/m², so an exposure control scales it (float64: spans ~1e-60 at 100 K to
    ~1e17 at 1e6 K, store log10 Y separately for float32 use). normalised=True: the same colour
    divided by its luminance Y (rgb/Y, luminance 1), the thesis' intensity-free look, computed
    from the peak-normalised spectrum (no underflow). T_min, T_max in K (> 0); n ≥ 2.
    """
    log10T = np.linspace(np.log10(T_min), np.log10(T_max), n)
    T = 10.0**log10T
    if normalised:
        xyz = _spectrum_times_cmf(T, normalised=True)
        rgb = xyz_to_linear_srgb(xyz / xyz[:, 1:2])
    else:
        rgb = blackbody_linear_srgb(T)
    return log10T, rgb


def thesis_rgb_lut():
    """The thesis' colour LUT [Z23] Fig. 4.2 (comparison only): T = 0, 100, ..., 10000 K.

    Chromaticity xyz = XYZ/(X + Y + Z) → linear sRGB (matrix of [sRGB]) → clipped to [0, 1] →
    sRGB gamma encoding, as in [Z23] §4.1.3. T = 0 uses the T → 0 limit (830 nm chromaticity).
    Returns (T_grid (101,) in K, srgb (101, 3) gamma-encoded in [0, 1]).
    """
    T = np.linspace(0.0, 10000.0, 101)  # 100 K steps, [Z23] Fig. 4.2
    xyz = _spectrum_times_cmf(T, normalised=True)
    xyz = xyz / np.sum(xyz, axis=-1, keepdims=True)
    return T, srgb_encode(xyz_to_linear_srgb(xyz))


def thesis_log_attenuation(Y, Y_Tmax):
    """Intensity factor of [Z23] Eq. 4.10, I_p = I_sRGB · ln(Y)/ln(Y_Tmax) (comparison only).

    Y: luminance of the pixel's colour; Y_Tmax: luminance at the disk's maximum proper
    temperature (same unit, Y_Tmax > 1 so that ln Y_Tmax > 0). The ratio of logarithms depends
    on the unit of Y (the thesis does not state it); values for Y ≤ 1 (negative or undefined
    logarithm ratio) are returned as 0 instead of negative intensities, without warnings.
    """
    Y, Y_Tmax = np.broadcast_arrays(np.asarray(Y, dtype=np.float64), np.asarray(Y_Tmax, dtype=np.float64))
    ok = (Y > 1.0) & (Y_Tmax > 1.0)
    ratio = np.log(np.where(ok, Y, np.e)) / np.log(np.where(ok, Y_Tmax, np.e))
    return np.where(ok, ratio, 0.0)


def blackbody_log10_luminance(T):
    """log10 of the black body's luminance Y (cd/m², as :func:`blackbody_xyz`), any T ≥ 0.

    [CIE31] Y = K_m Σ_λ B_λ(T) ȳ(λ) Δλ evaluated in logarithms (peak-normalised spectrum plus
    its log peak), so finite where Y itself underflows (T ≲ 10 K); −inf at T ≤ 0.
    """
    lam_nm, cmf = load_cmf()
    T = np.asarray(T, dtype=np.float64)
    log_b = _log_planck(lam_nm * CMF_STEP_M, T[..., None])
    peak = np.max(log_b, axis=-1, keepdims=True)
    safe = np.where(np.isfinite(peak), peak, 0.0)
    y = np.exp(log_b - safe) @ cmf[:, 1] * CMF_STEP_M
    with np.errstate(divide="ignore"):
        out = (np.log(K_M * y) + safe[..., 0]) / np.log(10.0)
    return np.where(T > 0.0, out, -np.inf)


def blackbody_lut(T_min=100.0, T_max=1.0e7, n=2048):
    """Float32-safe black-body LUT on a uniform log10 T grid: (log10T (n,), rgb_per_Y (n, 3), log10Y (n,)).

    The absolute linear sRGB radiance of :func:`blackbody_linear_srgb` factored as colour of
    luminance 1 (rgb/Y, from the peak-normalised spectrum) times 10^log10Y with Y in cd/m²
    (:func:`blackbody_log10_luminance`): the product spans ~1e−60..1e20 and does not fit
    float32, the factors do. T_min, T_max in K (> 0); n ≥ 2.
    """
    log10T, rgb = blackbody_rgb_lut(T_min, T_max, n, normalised=True)
    return log10T, rgb, blackbody_log10_luminance(10.0**log10T)
