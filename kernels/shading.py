"""Disk and texture shading shared by the per-pixel and the grid renderers (docs/DISK.md).

One implementation of the disk's colour: :class:`DiskShading` (a Warp struct holding the disk's
options, its temperature LUT, the black-body colour LUT and its texture with a summed-area table)
is built once per scene on the host by :func:`make_disk_shading` and passed to the render kernels,
whose per-hit work is :func:`disk_shade`:

1. proper temperature T(r): Page–Thorne for the scene's spin, M, Ṁ ([PT74]) or the thesis'
   Schwarzschild form ([Z23] Eq. 4.4), from a LUT geometric in r − r_isco (kernels/disk.py);
2. redshift g = (p·u_cam)/(p·u_em) for the camera's own ZAMO ([Cun75]; Keplerian emitters
   outside the ISCO, optionally plunging gas inside), the thesis' approximation ([Z23]
   Eq. 4.5–4.8) or none;
3. colour: with I_ν/ν³ invariant the observed spectrum is B_ν(gT), so the pixel's radiance is
   the black body of temperature gT, looked up in a log-T LUT of linear sRGB from Planck →
   CIE 1931 → XYZ → sRGB (kernels/color.py), in cd/m² times the exposure; or the thesis'
   log attenuation ([Z23] Eq. 4.10);
4. optional texture (u = φ/2π, v = (r − r_in)/(r_out − r_in)) averaged over the pixel's footprint
   in (φ, r) with an area-weighted summed-area table ([Z23] §4.2.4, [Cro84]);
5. optional thesis area "magnification" ([Z23] §4.1.5) as a brightness factor (off by default:
   radiance is conserved along rays, so a resolved disk needs none).

A moving camera (docs/MOTION.md) multiplies each g by E_c/E_F of the photon
(:func:`disk_shade_seen`) and sees the sky's radiance × g⁴ with black-body texels' colours at g·T
(:func:`sky_seen`).

The summed-area table functions (``sat_*``) also serve the grid's sky footprint filter.
Only device functions and host helpers live here (no kernels: no extra Warp module to compile).
"""

from __future__ import annotations

import math

import warp as wp

from . import disk
from .enums import DiskMode, Intensity, Lensing, Redshift, TextureFilter, warp_constants
from .footprint import sample_bilinear_wrap_u, sat_box_mean
from .metric import zamo_frame

FLAT, GRID, TEXTURE, BLACKBODY = warp_constants(DiskMode)
R_EXACT, R_THESIS, R_NONE = warp_constants(Redshift)
I_PHYSICAL, I_THESIS_LOG = warp_constants(Intensity)
L_COVERAGE, L_THESIS_AREA = warp_constants(Lensing)
F_FOOTPRINT, F_POINT = warp_constants(TextureFilter)

# Black-body colour LUT: uniform in log10 T over [BB_T_MIN, BB_T_MAX] K (colour changes by < 0.1%
# between nodes); below BB_T_MIN the disk is black, above BB_T_MAX log10 Y is extrapolated.
BB_T_MIN = 100.0
BB_T_MAX = 1.0e9
BB_N = 4096
TEMPERATURE_LUT_N = 4096  # nodes of the disk temperature LUT (kernels/disk.temperature_lut)
LN10 = math.log(10.0)


@wp.struct
class DiskShading:
    """Everything the kernels need to colour a disk hit (built by :func:`make_disk_shading`)."""

    mode: int  # DiskMode
    color: wp.vec3f  # flat / grid colour, linear RGB
    tex: wp.array2d(dtype=wp.vec3f)  # texture (rows: v = (r − r_in)/(r_out − r_in), columns: u = φ/2π)
    tex_sat: wp.array2d(dtype=wp.vec4d)  # its area-weighted summed-area table
    tex_modulate: int  # blackbody mode with a texture: emission × texture
    tex_filter: int  # TextureFilter
    r_in: wp.float64
    r_out: wp.float64
    opacity: float
    a: wp.float64
    r_cam: wp.float64
    th_cam: wp.float64
    r_isco: wp.float64
    e_isco: wp.float64  # E and L of the ISCO orbit (plunging gas)
    l_isco: wp.float64
    redshift: int  # Redshift
    plunging: int
    plunging_T: wp.float64  # K
    temp_T: wp.array(dtype=wp.float64)  # disk temperature LUT, K
    temp_r0: wp.float64  # where T starts (r_isco, or 6 for the thesis model)
    temp_log_s_lo: wp.float64
    temp_inv_dlog: wp.float64
    bb_rgb: wp.array(dtype=wp.vec3f)  # black-body colour of luminance 1, linear sRGB
    bb_log10Y: wp.array(dtype=wp.float32)  # log10 of its luminance, cd/m²
    bb_log10T_lo: float
    bb_inv_dlog10T: float
    intensity: int  # Intensity
    log10_gain: float  # physical: log10 of the exposure factor on cd/m²
    inv_ln_Ymax: float  # thesis-log: 1/ln Y(T_max) (Y in cd/m²)
    thesis_gain: float  # thesis-log: 2^exposure
    lensing: int  # Lensing


# ---------------------------------------------------------------------------------------------
# Artist patterns and textures


@wp.func
def disk_grid_pattern(r: float, phi: float, r_in: float, r_out: float, base: wp.vec3f):
    """Procedural disk texture: rings of equal r and spokes of equal φ ([Z23] Fig. 4.1)."""
    t = (r - r_in) / (r_out - r_in)
    ring = wp.abs(wp.sin(wp.pi * 12.0 * t))
    spoke = wp.abs(wp.sin(phi * 12.0))
    line = wp.min(ring, spoke)
    shade = 0.35 + 0.65 * wp.smoothstep(0.0, 0.25, line)
    check = float((int(t * 12.0) + int(phi / (2.0 * wp.pi) * 24.0)) % 2)
    return base * shade * (0.75 + 0.25 * check)


@wp.func
def disk_texture(ds: DiskShading, r: wp.float64, phi: wp.float64, dr: wp.float64, dphi: wp.float64):
    """Texture colour at (r, φ): the area-weighted mean over the footprint box
    [r ± dr] × [φ ± dφ] ([Z23] §4.2.4) with the footprint filter, else bilinear at the point.
    The box is at least one texel wide (a one-texel box filter equals bilinear filtering)."""
    two_pi = wp.float64(2.0) * wp.float64(wp.pi)
    span = ds.r_out - ds.r_in
    if ds.tex_filter != F_FOOTPRINT:
        return sample_bilinear_wrap_u(ds.tex, float(phi / two_pi), float((r - ds.r_in) / span))
    wt = wp.float64(float(ds.tex.shape[1]))
    ht = wp.float64(float(ds.tex.shape[0]))
    half = wp.float64(0.5)
    uc = phi / two_pi * wt
    vc = (r - ds.r_in) / span * ht
    hu = wp.max(dphi / two_pi * wt, half)
    hv = wp.max(dr / span * ht, half)
    hu = wp.min(hu, half * wt)
    v0 = wp.max(vc - hv, wp.float64(0.0))
    v1 = wp.min(vc + hv, ht)
    if v1 - v0 < wp.float64(1.0):  # keep one texel at the radial edges
        if v0 <= wp.float64(0.0):
            v1 = wp.min(wp.float64(1.0), ht)
        else:
            v0 = wp.max(v1 - wp.float64(1.0), wp.float64(0.0))
    return sat_box_mean(ds.tex_sat, uc - hu, uc + hu, v0, v1)


# ---------------------------------------------------------------------------------------------
# Blackbody disk


@wp.func
def disk_proper_temperature(ds: DiskShading, r: wp.float64):
    """Proper temperature T(r) in K from the LUT of kernels/disk.temperature_lut (linear in T
    on nodes geometric in s = r − r0); 0 inside r0 (no NaN below the model's domain)."""
    s = r - ds.temp_r0
    n = ds.temp_T.shape[0]
    if s <= wp.float64(0.0):
        return wp.float64(0.0)
    x = (wp.log(s) - ds.temp_log_s_lo) * ds.temp_inv_dlog
    if x < wp.float64(0.0):
        # below the first geometric node: between T(r0) = 0 and node 1, T ∝ s^{1/2}
        return ds.temp_T[1] * wp.sqrt(wp.exp(x / ds.temp_inv_dlog))
    k = wp.min(int(wp.floor(x)), n - 3)
    f = wp.min(x - wp.float64(float(k)), wp.float64(1.0))
    return ds.temp_T[k + 1] * (wp.float64(1.0) - f) + ds.temp_T[k + 2] * f


@wp.func
def disk_cos_incidence(r: wp.float64, a: wp.float64, b: wp.float64, p_th: wp.float64):
    """|cos| of the angle between the photon and the disk normal seen by the equatorial ZAMO at r:
    |p_θ|/ρ over the local energy (1 − ω b)/α ([JvTFT15] Eq. A.9 inverted, ρ = r)."""
    alpha, omega, sigma_over_rho = zamo_frame(r, wp.float64(0.5) * wp.float64(wp.pi), a)
    return wp.abs(p_th) / r * alpha / (wp.float64(1.0) - omega * b)


@wp.func
def disk_redshift(ds: DiskShading, r: wp.float64, b: wp.float64, p_r: wp.float64):
    """(g, emits) for a disk hit at r of the photon (p_t = −1, p_r, b), see module docstring.

    Keplerian emitters at r ≥ r_isco; inside the ISCO plunging gas (``plunging``) or nothing."""
    one = wp.float64(1.0)
    cam_alpha, cam_omega, s_o_r = zamo_frame(ds.r_cam, ds.th_cam, ds.a)
    if r < ds.r_isco:
        if ds.plunging == 0:
            return wp.float64(0.0), 0
        if ds.redshift == R_NONE:
            return one, 1
        return (
            disk.wp_plunging_redshift_g(r, ds.a, b, p_r, ds.r_isco, ds.e_isco, ds.l_isco, cam_alpha, cam_omega),
            1,
        )
    if ds.redshift == R_EXACT:
        return disk.wp_redshift_g(r, ds.a, b, cam_alpha, cam_omega), 1
    if ds.redshift == R_THESIS:
        return disk.wp_thesis_redshift_g(r, ds.a, disk.wp_zamo_n_phi(r, ds.a, b), disk.wp_zamo_speed(r, ds.a)), 1
    return one, 1


@wp.func
def blackbody_color(ds: DiskShading, T: wp.float64):
    """Observed colour of a black body at temperature T (K), linear sRGB (module docstring, 3.)."""
    if T <= wp.float64(0.0):
        return wp.vec3f(0.0, 0.0, 0.0)
    x = (float(wp.log10(T)) - ds.bb_log10T_lo) * ds.bb_inv_dlog10T
    if x < 0.0:
        return wp.vec3f(0.0, 0.0, 0.0)
    n = ds.bb_rgb.shape[0]
    k = wp.min(int(x), n - 2)
    f = x - float(k)  # > 1 above the LUT: log10 Y extrapolated, colour clamped
    rgb = ds.bb_rgb[k] * (1.0 - wp.min(f, 1.0)) + ds.bb_rgb[k + 1] * wp.min(f, 1.0)
    log10Y = ds.bb_log10Y[k] * (1.0 - f) + ds.bb_log10Y[k + 1] * f
    if ds.intensity == I_PHYSICAL:
        return rgb * wp.pow(10.0, wp.min(log10Y + ds.log10_gain, 30.0))
    # [Z23] Eq. 4.10: I = I_sRGB ln Y / ln Y_Tmax (Y in cd/m²; 0 where Y ≤ 1)
    ln_y = log10Y * 2.302585092994046  # ln 10
    return rgb * (wp.max(ln_y * ds.inv_ln_Ymax, 0.0) * ds.thesis_gain)


@wp.func
def disk_shade(
    ds: DiskShading,
    r: wp.float64,
    phi: wp.float64,
    p_r: wp.float64,
    b: wp.float64,
    dr: wp.float64,
    dphi: wp.float64,
    mu: wp.float64,
):
    """:func:`disk_shade_seen` by the camera at rest (E_c/E_F = 1)."""
    return disk_shade_seen(ds, r, phi, p_r, b, dr, dphi, mu, wp.float64(1.0))


@wp.func
def disk_shade_seen(
    ds: DiskShading,
    r: wp.float64,
    phi: wp.float64,
    p_r: wp.float64,
    b: wp.float64,
    dr: wp.float64,
    dphi: wp.float64,
    mu: wp.float64,
    doppler: wp.float64,
):
    """Colour (linear RGB), redshift g and observed temperature gT (K) of a disk hit.

    (r, φ, p_r) of the hit and the photon's b; (dr, dφ): half-widths of the pixel's footprint on
    the disk (texture filter); μ: the thesis' area magnification (used with lensing
    "thesis-area"); ``doppler``: E_c/E_F of the photon for a moving camera
    (kernels/projection.observer_doppler; 1 at rest), the factor g = p·u_obs/p·u_em gains over
    the camera's ZAMO (docs/MOTION.md; not with redshift "none"). g and gT are those of the
    emission model, also for the artist modes; 0 where nothing emits (inside the ISCO without
    plunging gas)."""
    g, emits = disk_redshift(ds, r, b, p_r)
    if ds.redshift != R_NONE:
        g = g * doppler
    T = wp.float64(0.0)
    if emits != 0:
        if r < ds.r_isco:
            T = ds.plunging_T
        else:
            T = disk_proper_temperature(ds, r)
    T_obs = g * T
    c = wp.vec3f(0.0, 0.0, 0.0)
    if ds.mode == FLAT:
        c = ds.color
    elif ds.mode == GRID:
        c = disk_grid_pattern(float(r), float(phi), float(ds.r_in), float(ds.r_out), ds.color)
    elif ds.mode == TEXTURE:
        c = disk_texture(ds, r, phi, dr, dphi)
    else:
        c = blackbody_color(ds, T_obs)
        if ds.tex_modulate != 0:
            t = disk_texture(ds, r, phi, dr, dphi)
            c = wp.cw_mul(c, t)
        if ds.lensing == L_THESIS_AREA:
            c = c * float(mu)
    return c, float(g), float(T_obs)


# ---------------------------------------------------------------------------------------------
# The sky seen by a moving camera


@wp.func
def blackbody_chroma(ds: DiskShading, T: float):
    """Linear sRGB of luminance 1 of a black body at T (K) (the LUT's colour, clamped to its range)."""
    n = ds.bb_rgb.shape[0]
    x = wp.clamp((wp.log10(wp.max(T, 1.0e-30)) - ds.bb_log10T_lo) * ds.bb_inv_dlog10T, 0.0, float(n - 1))
    k = wp.min(int(x), n - 2)
    f = x - float(k)
    return ds.bb_rgb[k] * (1.0 - f) + ds.bb_rgb[k + 1] * f


@wp.func
def sky_temperature_at(temp: wp.array2d(dtype=wp.float32), th: float, ph: float):
    """The colour temperature (K; 0: none) of the sky's texels at (θ∞, φ∞), bilinear as the sky's
    colour (kernels/footprint.sample_bilinear_wrap_u); 0 for a sky without one (a 1×1 map)."""
    if temp.shape[0] * temp.shape[1] <= 1:
        return float(0.0)
    return sample_bilinear_wrap_u(temp, ph / (2.0 * wp.pi), th / wp.pi)


@wp.func
def sky_seen(ds: DiskShading, c: wp.vec3f, T: float, g: float):
    """The sky's radiance ``c`` (the camera's ZAMO sees it, docs/MOTION.md) seen by a camera for
    which its photons have g = E_c/E_F: the bolometric intensity I ∝ g⁴ (I_ν/ν³ invariant, [RL79] §4.9) as a
    factor g⁴ on the colour; where the texel has a colour temperature T > 0 (a black body: the
    built-in stars, a blackbody sky) its colour also moves from the black body's at T to the one
    at g·T, c + Y(c)·(ĉ(gT) − ĉ(T)) with ĉ the colour of luminance 1 and Y(c) the texel's
    luminance ([sRGB] Y row): exactly Y·ĉ(gT) for a black-body texel, the texel's own tint kept
    otherwise. A texel without T (an image sky) keeps its hue: a grey spectrum's approximation."""
    g2 = g * g
    g4 = g2 * g2
    if T <= 0.0:
        return c * g4
    y = 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
    d = blackbody_chroma(ds, g * T) - blackbody_chroma(ds, T)
    out = c + y * d
    return wp.vec3f(wp.max(out[0], 0.0), wp.max(out[1], 0.0), wp.max(out[2], 0.0)) * g4


@wp.func
def disk_over(ds: DiskShading, front: wp.vec3f, behind: wp.vec3f):
    """A see-through disk's colour ``front`` alpha-blended over what lies behind it ([Z23] §4.2.5):
    opacity · front + (1 − opacity) · behind. The one blend of both renderers."""
    return ds.opacity * front + (1.0 - ds.opacity) * behind


@wp.func
def thesis_area_magnification(
    area: wp.float64, omega_pix: wp.float64, length: wp.float64, r: wp.float64, a: wp.float64, b: wp.float64, p_th: wp.float64
):
    """[Z23] §4.1.5: μ = Ω_pixel/Ω_disk with Ω_disk = A cos ι / L², the solid angle the footprint's
    disk area A (units M²) would subtend seen straight from the distance L travelled by the ray
    (affine length with E = 1) at the local incidence ι. 1 for a flat, unlensed view."""
    cos_i = wp.max(disk_cos_incidence(r, a, b, p_th), wp.float64(1.0e-6))
    omega_disk = area * cos_i / wp.max(length * length, wp.float64(1.0e-30))
    return omega_pix / wp.max(omega_disk, wp.float64(1.0e-300))


__all__ = [
    "BB_N",
    "BB_T_MAX",
    "BB_T_MIN",
    "TEMPERATURE_LUT_N",
    "DiskShading",
    "blackbody_chroma",
    "disk_over",
    "disk_shade",
    "disk_shade_seen",
    "sky_seen",
    "sky_temperature_at",
    "thesis_area_magnification",
]
