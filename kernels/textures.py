"""Device-resident textures and tables of a scene: the sky, its summed-area table, the disk's shading.

:class:`SceneTextures` loads the sky (a file, an array or a built-in) and builds the
:class:`~kernels.shading.DiskShading` struct (temperature and black-body LUTs, the disk texture
and its summed-area table, the options) for a resolved scene. Both renderers read it.
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
from collections import OrderedDict
from typing import Callable

import numpy as np
import warp as wp

from . import color, disk
from .enums import DiskMode, Intensity, Lensing, Redshift, TemperatureModel, TextureFilter
from .footprint import disk_summed_area_table, sky_summed_area_table
from .resolved import Resolved
from .shading import BB_N, BB_T_MAX, BB_T_MIN, TEMPERATURE_LUT_N, DiskShading
from .sky import BUILTIN_SKIES, is_blackbody_sky, load_sky, load_sky_temperature

SKY_HEIGHT = 1024  # texels of the sky over θ∞ ∈ [0, π]


@wp.struct
class SkyTextures:
    """The sky as kernels sample it: texels (rows θ∞ ∈ [0, π], columns φ∞ ∈ [0, 2π)) and their
    solid-angle-weighted summed-area table (kernels/footprint.py)."""

    tex: wp.array2d(dtype=wp.vec3f)
    sat: wp.array2d(dtype=wp.vec4d)
    temp: wp.array2d(dtype=wp.float32)  # colour temperature (K) of the texels: a moving camera's (1×1 zero: none)


def source_key(source) -> tuple:
    """A key that changes when an image input's content can have changed: a built-in's name, a
    file's real path with its size and modification time, an array's SHA-256."""
    if source is None:
        return ("builtin", "stars")
    if isinstance(source, np.ndarray):
        a = np.ascontiguousarray(source)
        return ("array", hashlib.sha256(a.view(np.uint8)).hexdigest(), a.shape, a.dtype.str)
    name = os.fspath(source)
    key = name.removeprefix("builtin:")
    if (key in BUILTIN_SKIES or is_blackbody_sky(key)) and not os.path.exists(name):
        return ("builtin", key)
    try:
        st = os.stat(name)
    except OSError:
        return ("file", name)  # load_sky reports it
    return ("file", os.path.realpath(name), st.st_size, st.st_mtime_ns)


class TextureCache:
    """Device textures and tables by the content of their inputs, the least recently used dropped
    beyond ``max_entries`` (a session keeps one for all its frames; a lone render a fresh one)."""

    def __init__(self, max_entries: int = 16):
        self.max_entries = int(max_entries)
        self._entries: OrderedDict[tuple, object] = OrderedDict()
        self.hits = 0
        self.misses = 0

    def get(self, key: tuple, build: Callable[[], object]):
        if key in self._entries:
            self._entries.move_to_end(key)
            self.hits += 1
            return self._entries[key]
        self.misses += 1
        value = build()
        self._entries[key] = value
        while len(self._entries) > self.max_entries:
            self._entries.popitem(last=False)
        return value

    def clear(self) -> None:
        self._entries.clear()


class _Sky:
    """A sky on one device: its texels and, on first use, its summed-area table and its colour
    temperature map."""

    def __init__(self, rgb: np.ndarray, device: str, source=None, height: int = SKY_HEIGHT):
        self.rgb = rgb
        self.device = device
        self.tex = wp.array(rgb, dtype=wp.vec3f, device=device)
        self._sat: wp.array | None = None
        self._source, self._height = source, int(height)
        self._temperature: wp.array | None = None

    @property
    def sat(self) -> wp.array:
        if self._sat is None:
            self._sat = wp.array(sky_summed_area_table(self.rgb), dtype=wp.vec4d, device=self.device)
        return self._sat

    @property
    def temperature(self) -> wp.array:
        """(H, W) float32 colour temperatures (K) of the texels (kernels/sky.load_sky_temperature),
        or a 1×1 zero where the sky has none: read by a moving camera only (docs/MOTION.md)."""
        if self._temperature is None:
            t = load_sky_temperature(self._source, self._height)
            if t is None or t.shape != self.rgb.shape[:2]:
                t = np.zeros((1, 1), np.float32)
            self._temperature = wp.array(np.ascontiguousarray(t, np.float32), dtype=wp.float32, device=self.device)
        return self._temperature


class SceneTextures:
    """The sky texture and the disk's :class:`~kernels.shading.DiskShading` of a resolved scene on
    its variant's device; ``sky_sat`` (the solid-angle-weighted summed-area table of the sky,
    [Cro84]) is built on first use. ``info``: the disk's peak proper temperature and exposure.
    ``cache``: where textures and tables are kept between scenes (kernels/session.py)."""

    def __init__(self, res: Resolved, sky_height: int = SKY_HEIGHT, cache: TextureCache | None = None):
        self.resolved = res
        self.device = res.variant.device
        cache = TextureCache() if cache is None else cache
        sky = res.scene.sky

        def build_sky():
            # float32 as on the device; a bad sky fails here, before any tracing
            return _Sky(np.asarray(load_sky(sky, sky_height), dtype=np.float32), self.device, sky, sky_height)

        self._sky = cache.get(("sky", self.device, source_key(sky), int(sky_height)), build_sky)
        self.sky_rgb = self._sky.rgb
        self.sky_tex = self._sky.tex
        self.disk, self.info = make_disk_shading(res, self.device, cache)
        self._no_temperature: wp.array | None = None

    @property
    def sky_sat(self) -> wp.array:
        return self._sky.sat

    @property
    def sky_temperature(self) -> wp.array:
        """The sky's colour temperature map (``_Sky.temperature``), built on first use."""
        return self._sky.temperature

    def sky(self, moving: bool = False) -> SkyTextures:
        """The sky texture with its summed-area table, for footprint filtering; ``moving``: with
        its colour temperature map (else a 1×1 zero, nothing built)."""
        s = SkyTextures()
        s.tex, s.sat = self.sky_tex, self.sky_sat
        s.temp = self.sky_temperature if moving else self.no_temperature()
        return s

    def no_temperature(self) -> wp.array:
        """A 1×1 zero colour temperature map on this device (a sky seen at rest)."""
        if self._no_temperature is None:
            self._no_temperature = wp.zeros((1, 1), dtype=wp.float32, device=self.device)
        return self._no_temperature


def make_disk_shading(res: Resolved, device: str, cache: TextureCache | None = None) -> tuple[DiskShading, dict]:
    """Build the :class:`~kernels.shading.DiskShading` of a resolved scene on ``device`` (LUTs,
    texture, SAT, options); the LUTs and the texture come from ``cache`` where it has them.

    Returns (struct, info) with info = {"disk_peak_temperature_K", "disk_exposure_log10_gain"}:
    the hottest proper temperature of the disk and log10 of the factor applied to cd/m²
    (physical intensity; with ``auto_exposure`` the peak's luminance maps to 1)."""
    cache = TextureCache() if cache is None else cache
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
    # Without a disk the struct is unused; any valid annulus keeps the LUT builders in range.
    r_in, r_out = res.disk_radii if res.has_disk else (max(r_isco, 6.0), max(r_isco, 6.0) + 34.0)
    source = None
    if d is not None and d.texture is not None and d.mode in (DiskMode.TEXTURE.label, DiskMode.BLACKBODY.label):
        source = d.texture

    def build_texture():
        tex = np.zeros((2, 2, 3), np.float32) if source is None else load_sky(source)
        sat = disk_summed_area_table(tex, r_in, r_out)
        return wp.array(tex, dtype=wp.vec3f, device=device), wp.array(sat, dtype=wp.vec4d, device=device)

    key = ("disk texture", device, None if source is None else source_key(source), r_in, r_out)
    ds.tex, ds.tex_sat = cache.get(key, build_texture)
    ds.mode = int(DiskMode.parse(d.mode)) if d is not None else 0
    ds.color = wp.vec3f(*(d.color if d is not None else (0.0, 0.0, 0.0)))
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
    mass, mdot = scene.mass_msun, scene.mdot_msun_per_yr

    def build_temperature():
        r0 = disk.lut_inner_radius(a, model)
        r_lo = max(r_in, r0)
        r_hi = max(r_out, r_lo * 1.01)
        r_grid, T = disk.temperature_lut(a, mass, mdot, r_lo, r_hi, TEMPERATURE_LUT_N, model)
        s_lo, s_hi = r_grid[1] - r0, r_grid[-1] - r0
        T_peak = disk.disk_peak_temperature(a, mass, mdot, r_lo, r_hi, model)[0]
        return (
            wp.array(T, dtype=wp.float64, device=device), r0, math.log(s_lo),
            (TEMPERATURE_LUT_N - 2) / math.log(s_hi / s_lo), T_peak,
        )  # fmt: skip

    key = ("temperature", device, a, float(mass), float(mdot), r_in, r_out, model)
    ds.temp_T, r0, log_s_lo, inv_dlog, T_peak = cache.get(key, build_temperature)
    ds.temp_r0 = wp.float64(r0)
    ds.temp_log_s_lo = wp.float64(log_s_lo)
    ds.temp_inv_dlog = wp.float64(inv_dlog)
    plunging_T = T_peak if d is None or d.plunging_temperature is None else float(d.plunging_temperature)
    ds.plunging_T = wp.float64(plunging_T)
    if ds.plunging:
        T_peak = max(T_peak, plunging_T)

    def build_blackbody():
        log10T, rgb, log10Y = blackbody_table()
        return (
            wp.array(rgb.astype(np.float32), dtype=wp.vec3f, device=device),
            wp.array(log10Y.astype(np.float32), dtype=wp.float32, device=device),
            float(log10T[0]), float((BB_N - 1) / (log10T[-1] - log10T[0])),
        )  # fmt: skip

    ds.bb_rgb, ds.bb_log10Y, ds.bb_log10T_lo, ds.bb_inv_dlog10T = cache.get(("blackbody", device), build_blackbody)
    stops = float(d.exposure) if d is not None else 0.0
    log10_Ypeak = float(color.blackbody_log10_luminance(T_peak)) if T_peak > 0.0 else 0.0
    auto = d is None or d.auto_exposure
    ds.log10_gain = float(stops * math.log10(2.0) - (log10_Ypeak if auto else 0.0))
    ds.inv_ln_Ymax = float(1.0 / (log10_Ypeak * math.log(10.0))) if log10_Ypeak > 0.0 else 0.0
    ds.thesis_gain = float(2.0**stops)
    return ds, {"disk_peak_temperature_K": T_peak, "disk_exposure_log10_gain": ds.log10_gain}


@functools.lru_cache(maxsize=1)
def blackbody_table() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The black-body colour LUT of kernels/color.blackbody_lut on the shading's nodes (a constant:
    computed once per process, ~0.1 s of numpy)."""
    return color.blackbody_lut(BB_T_MIN, BB_T_MAX, BB_N)


__all__ = ["SKY_HEIGHT", "SceneTextures", "SkyTextures", "TextureCache", "make_disk_shading", "source_key"]
