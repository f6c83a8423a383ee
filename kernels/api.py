"""What the command line and the Blender add-on use of the engine: one import, these names.

Stills: :func:`render` (a :class:`Session` keeps the set-up between frames), :func:`resolve_render`,
:func:`validate`, the inputs :class:`Scene` / :class:`Camera` / :class:`Disk` /
:class:`RenderSettings`. Camera paths: :class:`PathRenderer` (grids at a few key frames, the
frames between interpolated) and :func:`camera_path`; how a sequence's frames are made, exact or
between stored grids, measured per device: :func:`choose_sequence` and :func:`render_frames`
(kernels/paths/choose.py). Sequences on stored grids, as files a farm's
tasks share: ``write_plan``, ``bake_grids``, ``bake_frames`` and the rest of kernels/paths/plan.py.
Before a render: :func:`check_memory` (the memory estimate), :func:`fallback_variant` (the device
there is) and :func:`device_failure` (a failure another device may not have: the one CUDA → CPU
fallback). Quality tiers: ``quality`` (kernels/quality.py). Stereo (:class:`Stereo`,
:func:`render_stereo`), the viewport (:class:`ViewportEngine`), files (:func:`write_exr`,
:func:`read_exr_header`) and the compiled kernels (``aot``, :func:`install_shipped_kernels`).
Scene objects met along the geodesics (kernels/objects/): :class:`SceneMesh`,
:func:`trace_objects`, :func:`write_maps`.
"""

from __future__ import annotations

import os

from . import aot, motion, quality
from .autoprecision import settle
from .grid import check_levels, grid_levels
from .io import OutputError, process_alive, read_exr_header, stale_temporaries, write_data_exr, write_exr, write_multiview_exr
from .memory import BudgetError, bytes_per_pixel, check_memory, record_bytes
from .metric import isco_radius, photon_orbit_radius
from .motion import MotionError
from .objects import ObjectsError, SceneMesh, check_objects_memory, map_frame, trace_objects, write_maps
from .paths.plan import (
    GRID_FOLDER, HASH_KEY, LOOK_TOL, PLAN_NAME, SEQUENCE_KEY, FrameInput, Plan, Progress, SequenceError, bake_frames,
    bake_grids, check_path, frame_file, frame_is_done, load_plan, plan_path, sweep, write_plan,
)  # fmt: skip
from .paths.choose import SEQUENCES, SequenceChoice, choose_measured, choose_sequence, render_frames
from .paths.schedule import PathRenderer, camera_path
from .pipeline import prepare, render, resolve_render
from .quality import DEFAULT_ERROR_BOUND
from .resolved import Resolved, resolve
from .results import AOV_NAMES, RenderResult
from .scene import PRESET_NAMES, Camera, Disk, RenderSettings, Scene, ValidationError, check_spin, preset, validate
from .scene import hole_radii as scene_hole_radii
from .session import Session
from .sky import SkyError
from .stereo import Stereo, render_stereo
from .tracer import RenderCancelled, Tracer
from .variant import FALLBACK_DEVICE, PRECISIONS, VariantError, available_devices, fallback_variant, resolve_variant
from .viewport import ViewportEngine, grid_height_for, view_from_matrices

EXPECTED_ERRORS = (ValidationError, VariantError, SkyError, BudgetError, SequenceError, OutputError, MotionError)  # bad input, not bugs
CUDA_FAILURE_WORDS = ("cuda", "out of memory", "failed to allocate", "cudamalloc")


def device_failure(exc: BaseException) -> bool:
    """A device failure the CPU can stand in for (CUDA out of memory, a failed allocation or
    launch), as opposed to the scene's own errors and a cancel, which the CPU would repeat."""
    if isinstance(exc, (RenderCancelled, ValidationError, SkyError)) or not isinstance(exc, (RuntimeError, MemoryError)):
        return False
    text = f"{type(exc).__name__}: {exc}".lower()
    return isinstance(exc, MemoryError) or any(word in text for word in CUDA_FAILURE_WORDS)


def hole_radii(spin: float) -> dict[str, float] | None:
    """The hole's characteristic radii (units of M), for a panel: the horizon and the ISCO along
    +φ (as a render resolves them: kernels/scene.py), the ISCO against it and the circular photon
    orbits; None where the spin is no spin a render takes."""
    try:
        a = check_spin(spin)
    except ValidationError:
        return None
    r_plus, r_isco = scene_hole_radii(a)
    return {
        "r_plus": r_plus, "isco_pro": r_isco, "isco_retro": isco_radius(a, prograde=False),
        "photon_pro": photon_orbit_radius(a, prograde=True), "photon_retro": photon_orbit_radius(a, prograde=False),
    }  # fmt: skip


def install_shipped_kernels(device: str | None, say: bool = True):
    """Seed Warp's kernel cache from the compiled kernels shipped with the engine (``kernels/_aot``,
    or ``$KERR_AOT_DIR``) before the first launch, so that a fresh farm worker or CI machine does
    not compile for minutes; says so (on stdout, with the other progress lines: stderr is kept
    for errors) when something must still be compiled, unless ``say`` is False (a command that
    settles its precision first says it then, counting that precision's modules). Returns the
    :class:`kernels.aot.KernelStatus`."""
    status = aot.install(resolve_variant(device).device, os.environ.get("KERR_AOT_DIR", aot.BUNDLE_DIR))
    if say and status.needs_compile:
        print(status.message(), flush=True)
    return status


__all__ = [
    "AOV_NAMES", "CUDA_FAILURE_WORDS", "DEFAULT_ERROR_BOUND", "EXPECTED_ERRORS", "FALLBACK_DEVICE", "GRID_FOLDER", "HASH_KEY",
    "LOOK_TOL", "MotionError", "PLAN_NAME", "PRECISIONS", "PRESET_NAMES", "SEQUENCE_KEY", "BudgetError", "Camera", "Disk", "FrameInput",
    "OutputError", "PathRenderer", "Plan", "Progress", "RenderCancelled", "RenderResult", "RenderSettings", "Resolved", "Scene",
    "SEQUENCES", "SequenceChoice", "SequenceError", "Session", "SkyError", "Stereo", "Tracer", "ValidationError", "VariantError", "ViewportEngine", "aot",
    "available_devices", "bake_frames", "bake_grids", "bytes_per_pixel", "camera_path", "check_levels", "check_memory",
    "check_path", "choose_measured", "choose_sequence", "device_failure", "fallback_variant", "frame_file", "frame_is_done", "grid_height_for", "grid_levels",
    "hole_radii", "install_shipped_kernels", "load_plan", "motion", "plan_path", "prepare", "preset", "process_alive", "quality", "read_exr_header",
    "record_bytes", "render", "render_frames", "render_stereo", "resolve", "resolve_render", "settle", "stale_temporaries", "sweep",
    "validate", "view_from_matrices", "write_exr", "write_multiview_exr", "write_plan",
    "ObjectsError", "SceneMesh", "check_objects_memory", "map_frame", "trace_objects", "write_data_exr", "write_maps",
]  # fmt: skip
