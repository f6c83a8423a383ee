"""Typical scenes, taken from the engine's presets (one source): spin, disk and camera placement."""

from __future__ import annotations

import math

from mathutils import Matrix, Vector

from . import bridge
from .engine import api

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
    p = api().preset(name)
    k = bl_scene.kerr
    k.spin = p.spin
    k.mass_msun = p.mass_msun
    k.mdot_msun_per_yr = p.mdot_msun_per_yr
    bridge.set_disk_properties(k, p.disk)
    place_scene_camera(bl_scene, p.camera.r, p.camera.theta, p.camera.phi)


# -- quality tiers: names, knobs and measurements in the engine (kernels/quality.py) ----------------
CUSTOM = ("CUSTOM", "Custom", "The knobs under Advanced, as set")
_quality_items: list[tuple[str, str, str]] = []  # kept: Blender needs the strings of dynamic enum items to live on


def quality_items(_self=None, _context=None) -> list[tuple[str, str, str]]:
    """Scene.kerr.quality's items: Custom, then the engine's tiers (cheapest first); imports the
    engine (the Quality panel's first draw does)."""
    if not _quality_items:
        q = api().quality
        _quality_items[:] = [CUSTOM] + [(name.upper(), name.title(), q.DESCRIPTIONS[name]) for name in q.TIERS]
    return _quality_items


def apply_quality(k, level: str) -> None:
    """Set the raw knobs of ``Scene.kerr`` (``k``) from the quality tier ``level`` (CUSTOM: none)."""
    if level != "CUSTOM":
        bridge.set_quality_knobs(k, api().quality.knobs(level.lower()))


def quality_summary(level: str) -> str | None:
    """One line for the panel: the tier's measured cost and error, and where it was measured."""
    return None if level == "CUSTOM" else api().quality.summary(level.lower())
