"""Typical scenes, taken from the engine's presets (one source): spin, disk and camera placement."""

from __future__ import annotations

import math

from mathutils import Matrix, Vector

from . import bridge

PRESETS = (
    ("thesis", "Thesis", "M87-like hole of [Z23] Fig. 4.1: a = 0.999, disk 6–40 M, camera at r = 50 M, θ = 0.45π"),
    ("schwarzschild", "Schwarzschild", "Non-rotating hole (a = 0), disk 6–40 M, camera at r = 50 M, θ = 0.45π"),
    ("edge-on", "Edge-on", "a = 0.999, camera almost in the disk plane (θ = 0.495π)"),
)


def camera_location(hole_matrix, units_per_m: float, r: float, theta: float, phi: float) -> Vector:
    """World position of a camera at Boyer–Lindquist (r, θ, φ) of the hole (inverse of place_camera)."""
    loc, rot, _scale = hole_matrix.decompose()
    local = Vector((math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)))
    return loc + rot.to_matrix() @ (local * (r * units_per_m))


def look_rotation(position: Vector, target: Vector, up: Vector) -> Matrix:
    """Rotation of a camera at ``position`` (looking along its local −Z, up its local +Y) aimed at
    ``target``, rolled so its up is as close to ``up`` as possible (world +Y when looking along it)."""
    back = (position - target).normalized()  # camera local +Z
    up = Vector(up).normalized()
    if abs(back.dot(up)) > 0.999999:
        up = Vector((0.0, 1.0, 0.0))
    right = up.cross(back).normalized()
    return Matrix((right, back.cross(right), back)).transposed()


def place_scene_camera(bl_scene, r: float, theta: float, phi: float) -> None:
    """Move the scene camera to (r, θ, φ) of the black hole, looking at it, up along the spin axis."""
    cam, hole = bl_scene.camera, bl_scene.kerr.black_hole
    if cam is None or hole is None:
        return
    m = hole.matrix_world
    pos = camera_location(m, bl_scene.kerr.units_per_m, r, theta, phi)
    axis = m.to_quaternion().to_matrix() @ Vector((0.0, 0.0, 1.0))
    cam.matrix_world = Matrix.Translation(pos) @ look_rotation(pos, m.translation, axis).to_4x4()


def apply_preset(bl_scene, name: str) -> None:
    """Set ``Scene.kerr`` from the engine preset ``name`` and move the scene camera there."""
    k_mod = bridge.engine()
    p = k_mod.preset(name)
    k = bl_scene.kerr
    k.spin = p.spin
    k.mass_msun = p.mass_msun
    k.mdot_msun_per_yr = p.mdot_msun_per_yr
    bridge.set_disk_properties(k, p.disk)
    place_scene_camera(bl_scene, p.camera.r, p.camera.theta, p.camera.phi)


# -- quality tiers: knobs measured by ``python -m kernels tradeoff`` (kernels/data/quality.json) --
QUALITY_LEVELS = (
    ("CUSTOM", "Custom", "The knobs under Advanced, as set"),
    ("DRAFT", "Draft", "Cheapest measured setting within 4/255 mean sRGB error of the reference"),
    ("PREVIEW", "Preview", "Cheapest measured setting within 1/255 mean sRGB error of the reference"),
    ("FINAL", "Final", "Cheapest measured setting within 0.25/255 and no ray fate changed off the edges"),
    ("REFERENCE", "Reference", "The sweep's reference: float64, tolerance 1e-12, one geodesic per pixel"),
)
QUALITY_FILE = ("data", "quality.json")  # inside the engine package
_quality: dict | None = None


def quality_table() -> dict:
    """The shipped quality presets (read once): ``{"presets": {name: {"knobs", "summary"}}, ...}``."""
    global _quality
    if _quality is None:
        import json
        import os

        path = os.path.join(os.path.dirname(bridge.engine().__file__), *QUALITY_FILE)
        with open(path) as f:
            _quality = json.load(f)
    return _quality


def apply_quality(k, level: str) -> None:
    """Set the raw knobs of ``Scene.kerr`` (``k``) from the quality preset ``level`` (CUSTOM: none)."""
    if level == "CUSTOM":
        return
    knobs = quality_table()["presets"][level.lower()]["knobs"]
    k.method = knobs["method"].upper()
    k.precision = knobs["precision"].upper()
    k.tolerance_auto = knobs.get("tolerance") is None
    if knobs.get("tolerance") is not None:
        k.tolerance = float(knobs["tolerance"])
    k.samples = int(knobs.get("samples", 1))
    for name, auto in (("min_level", "grid_min_level_auto"), ("max_level", "grid_max_level_auto")):
        setattr(k, auto, knobs.get(name) is None)
        if knobs.get(name) is not None:
            setattr(k, "grid_" + name, int(knobs[name]))
    k.deform_bound_auto = True  # presets keep the default bound (one pixel): the sweep found no gain beyond it


def quality_summary(level: str) -> str | None:
    """One line for the panel: the preset's measured cost and error, and where it was measured."""
    if level == "CUSTOM":
        return None
    q = quality_table()
    s = q["presets"][level.lower()]["summary"]
    return (f"{s['wall_ms_mean']:.0f} ms at {q['width']}x{q['height']} on {q['device']}, "
            f"error {255 * s['supersampled_mean_abs_worst']:.2f}/255 mean")  # fmt: skip
