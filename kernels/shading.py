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

The summed-area table functions (``sat_*``) also serve the grid's sky footprint filter.
Only device functions and host helpers live here (no kernels: no extra Warp module to compile).
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from . import color, disk
from .metric import isco_radius, zamo_frame
from .scene import Scene

# Disk colouring modes (``DiskShading.mode``); the first three are the original artist modes.
FLAT = wp.constant(0)
GRID = wp.constant(1)
TEXTURE = wp.constant(2)
BLACKBODY = wp.constant(3)
MODE_IDS = {"flat": 0, "grid": 1, "texture": 2, "blackbody": 3}
REDSHIFT_IDS = {"exact": 0, "thesis": 1, "none": 2}
INTENSITY_IDS = {"physical": 0, "thesis-log": 1}
LENSING_IDS = {"coverage": 0, "thesis-area": 1}
FILTER_IDS = {"footprint": 0, "point": 1}
R_EXACT = wp.constant(0)
R_THESIS = wp.constant(1)
I_PHYSICAL = wp.constant(0)
L_THESIS_AREA = wp.constant(1)
F_FOOTPRINT = wp.constant(0)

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

    mode: int  # MODE_IDS
    color: wp.vec3f  # flat / grid colour, linear RGB
    tex: wp.array2d(dtype=wp.vec3f)  # texture (rows: v = (r − r_in)/(r_out − r_in), columns: u = φ/2π)
    tex_sat: wp.array2d(dtype=wp.vec4d)  # its area-weighted summed-area table
    tex_modulate: int  # blackbody mode with a texture: emission × texture
    tex_filter: int  # FILTER_IDS
    r_in: wp.float64
    r_out: wp.float64
    opacity: float
    a: wp.float64
    r_cam: wp.float64
    th_cam: wp.float64
    r_isco: wp.float64
    e_isco: wp.float64  # E and L of the ISCO orbit (plunging gas)
    l_isco: wp.float64
    redshift: int  # REDSHIFT_IDS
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
    intensity: int  # INTENSITY_IDS
    log10_gain: float  # physical: log10 of the exposure factor on cd/m²
    inv_ln_Ymax: float  # thesis-log: 1/ln Y(T_max) (Y in cd/m²)
    thesis_gain: float  # thesis-log: 2^exposure
    lensing: int  # LENSING_IDS


# ---------------------------------------------------------------------------------------------
# Summed-area tables [Cro84]


def weighted_summed_area_table(rgb: np.ndarray, row_weight: np.ndarray) -> np.ndarray:
    """(H+1, W+1, 4) float64 SAT of (L·w, w) per texel, w = ``row_weight`` of the texel's row.

    [Cro84]. The box mean of :func:`sat_box_mean` is then the w-weighted mean of the texture
    (solid angle for the sky, disk area for the disk).
    """
    h, w = rgb.shape[:2]
    texel = np.empty((h, w, 4), np.float64)
    texel[..., :3] = rgb[..., :3].astype(np.float64) * row_weight[:, None, None]
    texel[..., 3] = row_weight[:, None]
    sat = np.zeros((h + 1, w + 1, 4), np.float64)
    sat[1:, 1:] = texel.cumsum(axis=0).cumsum(axis=1)
    return sat


def disk_summed_area_table(tex: np.ndarray, r_in: float, r_out: float) -> np.ndarray:
    """SAT of a disk texture weighted by the disk area of each texel: row j covers
    r ∈ [r_j, r_{j+1}] and φ ∈ 2π/W, area (r_{j+1}² − r_j²)π/W (flat-plane area element r dr dφ)."""
    h, w = tex.shape[:2]
    r = np.linspace(r_in, r_out, h + 1)
    return weighted_summed_area_table(tex, (r[1:] ** 2 - r[:-1] ** 2) * (np.pi / w))


@wp.func
def sat_node(sat: wp.array2d(dtype=wp.vec4d), u: wp.float64, v: wp.float64):
    """Bilinear interpolation of the summed-area table at continuous texel coordinates (u, v) ∈
    [0, W] × [0, H]: the exact integral of the piecewise-constant texture over [0, u] × [0, v]."""
    wt = sat.shape[1] - 1
    ht = sat.shape[0] - 1
    uu = wp.clamp(u, wp.float64(0.0), wp.float64(float(wt)))
    vv = wp.clamp(v, wp.float64(0.0), wp.float64(float(ht)))
    i0 = wp.min(int(wp.floor(uu)), wt - 1)
    j0 = wp.min(int(wp.floor(vv)), ht - 1)
    fu = uu - wp.float64(float(i0))
    fv = vv - wp.float64(float(j0))
    one = wp.float64(1.0)
    top = sat[j0, i0] * (one - fu) + sat[j0, i0 + 1] * fu
    bot = sat[j0 + 1, i0] * (one - fu) + sat[j0 + 1, i0 + 1] * fu
    return top * (one - fv) + bot * fv


@wp.func
def sat_prefix(sat: wp.array2d(dtype=wp.vec4d), u: wp.float64, v: wp.float64):
    """Integral over [0, u] × [0, v] for any real u (u wraps: each whole turn adds full rows)."""
    wt = wp.float64(float(sat.shape[1] - 1))
    turns = wp.floor(u / wt)
    return turns * sat_node(sat, wt, v) + sat_node(sat, u - turns * wt, v)


@wp.func
def sat_box_mean(sat: wp.array2d(dtype=wp.vec4d), u0: wp.float64, u1: wp.float64, v0: wp.float64, v1: wp.float64):
    """Weighted mean of the texture over the texel box [u0, u1] × [v0, v1]. [Cro84]"""
    s = sat_prefix(sat, u1, v1) - sat_prefix(sat, u0, v1) - sat_prefix(sat, u1, v0) + sat_prefix(sat, u0, v0)
    if s[3] <= wp.float64(0.0):
        return wp.vec3f(0.0, 0.0, 0.0)
    return wp.vec3f(float(s[0] / s[3]), float(s[1] / s[3]), float(s[2] / s[3]))


# ---------------------------------------------------------------------------------------------
# Artist patterns and textures


@wp.func
def sample_bilinear_wrap_u(tex: wp.array2d(dtype=wp.vec3f), u: float, v: float):
    """Bilinear lookup at (u, v) ∈ [0,1]², wrapping in u, clamped in v (pixel centres at +½)."""
    h = tex.shape[0]
    w = tex.shape[1]
    x = u * float(w) - 0.5
    y = wp.clamp(v * float(h) - 0.5, 0.0, float(h - 1))
    x0 = wp.floor(x)
    y0 = wp.floor(y)
    fx = x - x0
    fy = y - y0
    i0 = int(x0) % w
    if i0 < 0:
        i0 += w
    i1 = (i0 + 1) % w
    j0 = int(y0)
    j1 = wp.min(j0 + 1, h - 1)
    top = tex[j0, i0] * (1.0 - fx) + tex[j0, i1] * fx
    bot = tex[j1, i0] * (1.0 - fx) + tex[j1, i1] * fx
    return top * (1.0 - fy) + bot * fy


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
        if ds.redshift == 2:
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
    """Colour (linear RGB), redshift g and observed temperature gT (K) of a disk hit.

    (r, φ, p_r) of the hit and the photon's b; (dr, dφ): half-widths of the pixel's footprint on
    the disk (texture filter); μ: the thesis' area magnification (used with lensing
    "thesis-area"). g and gT are those of the emission model, also for the artist modes; 0 where
    nothing emits (inside the ISCO without plunging gas)."""
    g, emits = disk_redshift(ds, r, b, p_r)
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


# ---------------------------------------------------------------------------------------------
# Host


def make_disk_shading(scene: Scene, device: str) -> tuple[DiskShading, dict]:
    """Build the :class:`DiskShading` of ``scene`` on ``device`` (LUTs, texture, SAT, options).

    Returns (struct, info) with info = {"disk_peak_temperature_K", "disk_exposure_log10_gain"}:
    the hottest proper temperature of the disk and log10 of the factor applied to cd/m²
    (physical intensity; with ``auto_exposure`` the peak's luminance maps to 1)."""
    from .sky import load_sky

    ds = DiskShading()
    d = scene.disk
    a = float(scene.spin)
    ds.a = wp.float64(a)
    ds.r_cam = wp.float64(scene.camera.r)
    ds.th_cam = wp.float64(scene.camera.theta)
    r_isco = float(isco_radius(a))
    ds.r_isco = wp.float64(r_isco)
    ds.e_isco = wp.float64(float(disk.emitter_energy(r_isco, a)))
    ds.l_isco = wp.float64(float(disk.emitter_angmom(r_isco, a)))
    tex = np.zeros((2, 2, 3), np.float32)
    radii = scene.disk_radii()
    r_in, r_out = radii if radii is not None else (max(r_isco, 6.0), max(r_isco, 6.0) + 34.0)
    if d is not None and d.texture is not None and d.mode in ("texture", "blackbody"):
        tex = load_sky(d.texture)
    ds.mode = MODE_IDS[d.mode] if d is not None else 0
    ds.color = wp.vec3f(*(d.color if d is not None else (0.0, 0.0, 0.0)))
    ds.tex = wp.array(tex, dtype=wp.vec3f, device=device)
    ds.tex_sat = wp.array(disk_summed_area_table(tex, r_in, r_out), dtype=wp.vec4d, device=device)
    ds.tex_modulate = int(d is not None and d.mode == "blackbody" and d.texture is not None)
    ds.tex_filter = FILTER_IDS[d.texture_filter] if d is not None else 0
    ds.r_in = wp.float64(r_in)
    ds.r_out = wp.float64(r_out)
    ds.opacity = float(d.opacity) if d is not None else 1.0
    ds.redshift = REDSHIFT_IDS[d.redshift] if d is not None else 0
    ds.plunging = int(d is not None and d.plunging)
    ds.intensity = INTENSITY_IDS[d.intensity] if d is not None else 0
    ds.lensing = LENSING_IDS[d.lensing] if d is not None else 0

    # Temperature LUT (kernels/disk.temperature_lut): nodes r0, r0 + s_k, s_k geometric.
    model = d.temperature_model if d is not None else "page-thorne"
    r0 = disk.lut_inner_radius(a, model)
    r_lo = max(r_in, r0)
    r_hi = max(r_out, r_lo * 1.01)
    mass, mdot = scene.mass_msun, scene.mdot_msun_per_yr
    r_grid, T = disk.temperature_lut(a, mass, mdot, r_lo, r_hi, TEMPERATURE_LUT_N, model)
    s_lo, s_hi = r_grid[1] - r0, r_grid[-1] - r0
    ds.temp_T = wp.array(T, dtype=wp.float64, device=device)
    ds.temp_r0 = wp.float64(r0)
    ds.temp_log_s_lo = wp.float64(math.log(s_lo))
    ds.temp_inv_dlog = wp.float64((TEMPERATURE_LUT_N - 2) / math.log(s_hi / s_lo))
    T_peak = disk.disk_peak_temperature(a, mass, mdot, r_lo, r_hi, model)[0]
    plunging_T = T_peak if d is None or d.plunging_temperature is None else float(d.plunging_temperature)
    ds.plunging_T = wp.float64(plunging_T)
    if ds.plunging:
        T_peak = max(T_peak, plunging_T)

    log10T, rgb, log10Y = color.blackbody_lut(BB_T_MIN, BB_T_MAX, BB_N)
    ds.bb_rgb = wp.array(rgb.astype(np.float32), dtype=wp.vec3f, device=device)
    ds.bb_log10Y = wp.array(log10Y.astype(np.float32), dtype=wp.float32, device=device)
    ds.bb_log10T_lo = float(log10T[0])
    ds.bb_inv_dlog10T = float((BB_N - 1) / (log10T[-1] - log10T[0]))
    stops = float(d.exposure) if d is not None else 0.0
    log10_Ypeak = float(color.blackbody_log10_luminance(T_peak)) if T_peak > 0.0 else 0.0
    auto = d is None or d.auto_exposure
    ds.log10_gain = float(stops * math.log10(2.0) - (log10_Ypeak if auto else 0.0))
    ds.inv_ln_Ymax = float(1.0 / (log10_Ypeak * LN10)) if log10_Ypeak > 0.0 else 0.0
    ds.thesis_gain = float(2.0**stops)
    return ds, {"disk_peak_temperature_K": T_peak, "disk_exposure_log10_gain": ds.log10_gain}


__all__ = [
    "DiskShading",
    "disk_over",
    "disk_shade",
    "disk_summed_area_table",
    "make_disk_shading",
    "sat_box_mean",
    "thesis_area_magnification",
    "weighted_summed_area_table",
]
