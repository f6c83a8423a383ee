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
_applying = False  # a tier's knobs are being set: their update callbacks do not call it Custom


def quality_items(_self=None, _context=None) -> list[tuple[str, str, str]]:
    """Scene.kerr.quality's items: Custom, then the engine's tiers (cheapest first), each one's
    tooltip saying what it promises (what it sets depends on the device: the Quality panel lists
    it); imports the engine (the Quality panel's first draw does)."""
    if not _quality_items:
        q = api().quality
        _quality_items[:] = [CUSTOM] + [(name.upper(), name.title(), f"{q.DESCRIPTIONS[name]} on this device") for name in q.TIERS]
    return _quality_items


def device_of(k) -> str:
    """The device a bake of ``Scene.kerr`` (``k``) runs on: its Device, or the CPU where that is
    not available (the bake's own fallback). A tier's knobs are that device's (kernels/quality.py)."""
    return api().fallback_variant(bridge.DEVICES[k.device], "float32")[0].device


def apply_quality(k, level: str) -> None:
    """Set the raw knobs of ``Scene.kerr`` (``k``) from the quality tier ``level`` (CUSTOM: none),
    as the tier is on the bake's device; a change of Device applies the tier again."""
    global _applying
    if level == "CUSTOM":
        return
    _applying = True
    try:
        bridge.set_quality_knobs(k, api().quality.knobs(level.lower(), device=device_of(k)))
    finally:
        _applying = False


def knobs_of(k) -> dict:
    """The knobs ``Scene.kerr`` sets (the inverse of bridge.set_quality_knobs; Auto: None)."""
    return {
        "method": k.method.lower(), "precision": k.precision.lower(), "samples": int(k.samples),
        "tolerance": None if k.tolerance_auto else float(k.tolerance),
        "min_level": None if k.grid_min_level_auto else int(k.grid_min_level),
        "max_level": None if k.grid_max_level_auto else int(k.grid_max_level),
        "deform_bound": None if k.deform_bound_auto else float(k.deform_bound),
    }  # fmt: skip


def _same(a, b) -> bool:
    if a is None or b is None or isinstance(a, str) or isinstance(b, str):
        return a == b
    return math.isclose(float(a), float(b), rel_tol=1e-6)  # Blender keeps floats in single precision


def knob_edited(k) -> None:
    """An Advanced knob changed (its update callback): a tier whose knobs are no longer all set
    reads Custom (the label never names knobs it does not set)."""
    if _applying or k.quality == "CUSTOM":
        return
    tier = api().quality.knobs(k.quality.lower(), device=device_of(k))
    now = knobs_of(k)
    if any(not _same(now[name], tier[name]) for name in tier):
        k.quality = "CUSTOM"  # its update applies nothing


def quality_summary(level: str, device: str | None = None) -> str | None:
    """One line for the panel: the tier's measured cost and error on ``device``'s kind."""
    return None if level == "CUSTOM" else api().quality.summary(level.lower(), device=device)


def quality_lines(bl_scene) -> list[str]:
    """The Quality panel's lines: for each tier what it sets and, for each image the next bake
    writes, its time and error measured nearest that size on this device (kernels/quality.py);
    where the tier's precision is raised for this camera (kernels/autoprecision.py), what is used."""
    q = api().quality
    k = bl_scene.kerr
    device = device_of(k)
    images = []
    try:
        for target in ("camera", "sky") if bridge.bake_targets(bl_scene) == ("camera", "sky") else ("full",):
            inp = bridge.bake_input(bl_scene, target=target)
            s = inp.settings
            images.append(("Camera view" if target == "camera" else "Full sky", s.width, s.height, s.projection, inp))
    except bridge.expected_errors() as exc:
        return [f"Quality: {bridge.describe_error(exc)}"]
    lines = []
    for name in q.TIERS:
        mark = "▸ " if k.quality == name.upper() else ""
        lines.append(f"{mark}{name.title()}: {q.describe(name, device=device)}")
        for what, w, h, proj, _inp in images[:1]:
            lines.append(f"    {what} {w}x{h}: {q.summary(name, w, h, device, proj)}")
    if k.quality != "CUSTOM":
        tier = q.knobs(k.quality.lower(), device=device)
        for what, w, h, proj, inp in images:
            used = inp.checked[0] if inp.checked is not None else inp.settings
            if used.precision != tier["precision"] or not _same(used.resolved_tolerance(), tier["tolerance"] or used.resolved_tolerance()):
                choice = (inp.checked[1].as_dict() if inp.checked is not None else {}) or {}
                lines.append(f"{what}: this camera is traced at {used.precision}, tolerance {used.resolved_tolerance():g} "
                             f"({choice.get('reason', 'kernels/autoprecision.py')})")  # fmt: skip
    lines.append(f"Measured on {device} where it says so (bench/tiers.py; kernels/data/quality.json)")
    return lines
