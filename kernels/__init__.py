"""Kerr black-hole rendering engine: Warp kernels and numpy host code (no Blender imports).

Public API::

    from kernels import Scene, Camera, Disk, RenderSettings, render
    result = render(Scene(), RenderSettings(width=512, height=256))

``kernels.api`` is what the command line and the Blender add-on use: these names and camera
paths, stored-grid sequences, the memory estimate, quality tiers and the device fallback.
"""

import os as _os

import warp as _wp

# Before any Warp module is declared: quiet by default, kernel cache where the host asks
# (Blender points KERR_WARP_CACHE at the extension's user directory).
_wp.config.log_level = _wp.LOG_INFO if _os.environ.get("KERR_WARP_VERBOSE") else _wp.LOG_ERROR
if _os.environ.get("KERR_WARP_CACHE"):
    _wp.config.kernel_cache_dir = _os.environ["KERR_WARP_CACHE"]

from .metric import horizon_radius, isco_radius, photon_orbit_radius
from .pipeline import render
from .projection import Projection, pixel_looks
from .resolved import Resolved, resolve
from .results import AOV_NAMES, RenderResult
from .scene import PRESET_NAMES, Camera, Disk, RenderSettings, Scene, ValidationError, preset, validate
from .sky import SkyError, load_sky
from .tracer import RayBatch, RenderCancelled, Tracer
from .variant import Variant, VariantError, resolve_variant, select_variant

__all__ = [
    "AOV_NAMES",
    "PRESET_NAMES",
    "Camera",
    "Projection",
    "Disk",
    "RayBatch",
    "RenderCancelled",
    "RenderResult",
    "RenderSettings",
    "Resolved",
    "Scene",
    "SkyError",
    "Tracer",
    "ValidationError",
    "Variant",
    "VariantError",
    "horizon_radius",
    "isco_radius",
    "load_sky",
    "photon_orbit_radius",
    "pixel_looks",
    "preset",
    "render",
    "resolve",
    "resolve_variant",
    "select_variant",
    "validate",
]
