"""Device-resident textures and tables of a scene: the sky, its summed-area table, the disk's shading.

:class:`SceneTextures` loads the sky (a file, an array or a built-in) and builds the
:class:`~kernels.shading.DiskShading` struct (temperature and black-body LUTs, the disk texture
and its summed-area table, the options) for a resolved scene. Both renderers read it.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from . import color, disk
from .enums import DiskMode, Intensity, Lensing, Redshift, TemperatureModel, TextureFilter
from .footprint import disk_summed_area_table, sky_summed_area_table
from .resolved import Resolved
from .shading import BB_N, BB_T_MAX, BB_T_MIN, TEMPERATURE_LUT_N, DiskShading
from .sky import load_sky

SKY_HEIGHT = 1024  # texels of the sky over θ∞ ∈ [0, π]


@wp.struct
class SkyTextures:
    """The sky as kernels sample it: texels (rows θ∞ ∈ [0, π], columns φ∞ ∈ [0, 2π)) and their
    solid-angle-weighted summed-area table (kernels/footprint.py)."""

    tex: wp.array2d(dtype=wp.vec3f)
    sat: wp.array2d(dtype=wp.vec4d)


class SceneTextures:
    """The sky texture and the disk's :class:`~kernels.shading.DiskShading` of a resolved scene on
    its variant's device; ``sky_sat`` (the solid-angle-weighted summed-area table of the sky,
    [Cro84]) is built on first use. ``info``: the disk's peak proper temperature and exposure."""

    def __init__(self, res: Resolved, sky_height: int = SKY_HEIGHT):
        self.resolved = res
        self.device = res.variant.device
        # float32 as on the device; a bad sky fails here, before any tracing
        self.sky_rgb = np.asarray(load_sky(res.scene.sky, sky_height), dtype=np.float32)
        self.sky_tex = wp.array(self.sky_rgb, dtype=wp.vec3f, device=self.device)
        self.disk, self.info = make_disk_shading(res, self.device)
        self._sky_sat: wp.array | None = None

    @property
    def sky_sat(self) -> wp.array:
        if self._sky_sat is None:
            self._sky_sat = wp.array(sky_summed_area_table(self.sky_rgb), dtype=wp.vec4d, device=self.device)
        return self._sky_sat

    def sky(self) -> SkyTextures:
        """The sky texture with its summed-area table, for footprint filtering."""
        s = SkyTextures()
        s.tex, s.sat = self.sky_tex, self.sky_sat
        return s


def make_disk_shading(res: Resolved, device: str) -> tuple[DiskShading, dict]:
    """Build the :class:`~kernels.shading.DiskShading` of a resolved scene on ``device`` (LUTs,
    texture, SAT, options).

    Returns (struct, info) with info = {"disk_peak_temperature_K", "disk_exposure_log10_gain"}:
    the hottest proper temperature of the disk and log10 of the factor applied to cd/m²
    (physical intensity; with ``auto_exposure`` the peak's luminance maps to 1)."""
    scene = res.scene
    ds = DiskShading()
    d = scene.disk
    a = res.spin
    ds.a = wp.float64(a)
    ds.r_cam = wp.float64(scene.camera.r)
    ds.th_cam = wp.float64(scene.camera.theta)
    r_isco = res.r_isco
    ds.r_isco = wp.float64(r_isco)
    ds.e_isco = wp.float64(res.e_isco)
    ds.l_isco = wp.float64(res.l_isco)
    tex = np.zeros((2, 2, 3), np.float32)
    # Without a disk the struct is unused; any valid annulus keeps the LUT builders in range.
    r_in, r_out = res.disk_radii if res.has_disk else (max(r_isco, 6.0), max(r_isco, 6.0) + 34.0)
    if d is not None and d.texture is not None and d.mode in (DiskMode.TEXTURE.label, DiskMode.BLACKBODY.label):
        tex = load_sky(d.texture)
    ds.mode = int(DiskMode.parse(d.mode)) if d is not None else 0
    ds.color = wp.vec3f(*(d.color if d is not None else (0.0, 0.0, 0.0)))
    ds.tex = wp.array(tex, dtype=wp.vec3f, device=device)
    ds.tex_sat = wp.array(disk_summed_area_table(tex, r_in, r_out), dtype=wp.vec4d, device=device)
    ds.tex_modulate = int(d is not None and d.mode == DiskMode.BLACKBODY.label and d.texture is not None)
    ds.tex_filter = int(TextureFilter.parse(d.texture_filter)) if d is not None else 0
    ds.r_in = wp.float64(r_in)
    ds.r_out = wp.float64(r_out)
    ds.opacity = float(d.opacity) if d is not None else 1.0
    ds.redshift = int(Redshift.parse(d.redshift)) if d is not None else 0
    ds.plunging = int(d is not None and d.plunging)
    ds.intensity = int(Intensity.parse(d.intensity)) if d is not None else 0
    ds.lensing = int(Lensing.parse(d.lensing)) if d is not None else 0

    # Temperature LUT (kernels/disk.temperature_lut): nodes r0, r0 + s_k, s_k geometric.
    model = d.temperature_model if d is not None else TemperatureModel.PAGE_THORNE.label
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
    ds.inv_ln_Ymax = float(1.0 / (log10_Ypeak * math.log(10.0))) if log10_Ypeak > 0.0 else 0.0
    ds.thesis_gain = float(2.0**stops)
    return ds, {"disk_peak_temperature_K": T_peak, "disk_exposure_log10_gain": ds.log10_gain}


__all__ = ["SKY_HEIGHT", "SceneTextures", "SkyTextures", "make_disk_shading"]
