"""The camera's velocity (``Scene.kerr.camera_motion``) as the engine's ``Camera.velocity``.

The engine's velocity is β relative to the ZAMO at the camera, along e_r, e_θ, e_φ in units of c
(docs/MOTION.md). The panel's choices:

- **Rest** (default): the camera is the ZAMO there (every bake before camera motion existed);
- **Orbit**: the circular equatorial geodesic at the camera's r, prograde (along the hole's +φ,
  the disk's sense) or retrograde (kernels/motion.circular_orbit_velocity); the camera must lie in
  the Empty's XY plane (θ = π/2 within ``ORBIT_THETA_TOLERANCE``) and outside the photon orbit;
- **From Animation**: the camera's velocity from its keyframes. Its position relative to the hole
  (both objects' F-curves, through their parents) is differentiated at the frame (central
  difference over ±``DT_FRAMES`` = ±¼ frame), the frame's time is ``Time Scale`` M of Boyer–Lindquist
  coordinate time per frame, and the coordinate velocity (dr/dt, dθ/dt, dφ/dt) is measured by the
  ZAMO there (kernels/motion.zamo_velocity: a camera keyed still in a spinning hole's frame
  moves against its frame dragging). A frame where |β| ≥ 1 is refused naming it. Constraints,
  drivers on transforms, NLA strips and non-object parents are not read from keyframes: such a
  camera or hole is refused with what to do (Manual);
- **Manual**: the three components as typed or keyframed.

Every bake path takes the velocity from :func:`camera_velocity` (kerr_addon/bridge.py's
``bake_input``), so stills, sequences, stereo eyes and Bake on Render carry it per frame; the
bake's content hash holds it where the camera moves (a camera at rest hashes as before).
"""

from __future__ import annotations

import math

from mathutils import Euler, Matrix, Quaternion, Vector

from .engine import api
from .world import action_fcurves

MODES = (
    ("REST", "Rest", "The camera is at rest in its local frame (the ZAMO, which frame dragging carries around a spinning hole)"),
    ("ORBIT", "Orbit", "The camera moves on the circular equatorial orbit at its distance (it must lie in the "
     "hole's equatorial plane, outside the photon orbit)"),
    ("ANIMATION", "From Animation", "The camera's velocity from its keyframes (and the hole's), one frame being "
     "Time Scale M of coordinate time"),
    ("MANUAL", "Manual", "The velocity as typed (or keyframed): components along e_r, e_θ, e_φ in units of c"),
)  # fmt: skip
ORBITS = (
    ("PROGRADE", "Prograde", "Along the hole's rotation direction +φ (the disk's sense)"),
    ("RETROGRADE", "Retrograde", "Against +φ"),
)
ORBIT_THETA_TOLERANCE = 1.0e-4  # rad: a Blender camera "in the plane" (float32 matrices) is within this of θ = π/2
DT_FRAMES = 0.25  # half the central difference of From Animation, in frames: F-curves evaluate in float32, whose
# rounding a shorter step amplifies (1e-7 of the position over 2h of its change); a smooth spline's
# truncation error over ±¼ frame is h²/6 of its third derivative, exact for linear and quadratic keys
TRANSFORM_PATHS = ("location", "rotation_euler", "rotation_quaternion", "rotation_axis_angle", "scale",
                   "delta_location", "delta_rotation_euler", "delta_rotation_quaternion", "delta_scale")  # fmt: skip


class MotionError(ValueError):
    """The camera's velocity cannot be had as set: the message says why and what to do."""


# ---------------------------------------------------------------------------------------------
# Keyframes




# Constraints that turn an object without moving it: the camera may aim with these (its velocity
# is that of its location); on a parent they would move the child, so there none is read.
AIMING_CONSTRAINTS = ("TRACK_TO", "DAMPED_TRACK", "LOCKED_TRACK", "COPY_ROTATION", "LIMIT_ROTATION")


def _check_readable(obj, leaf: bool = True) -> None:
    """MotionError unless ``obj``'s world location follows from its keyframes alone (``leaf``:
    the camera itself, which may aim with rotation constraints)."""
    what = f"From Animation reads {obj.name!r}'s keyframes"
    moving = [c for c in obj.constraints if not c.mute and not (leaf and c.type in AIMING_CONSTRAINTS)]
    if moving:
        raise MotionError(f"{what}, but its {moving[0].type.replace('_', ' ').title()} constraint moves it: bake it to "
                          "keyframes (Object > Animation > Bake Action), or set the velocity by hand (Manual)")  # fmt: skip
    ad = obj.animation_data
    if ad is not None:
        if any(d.data_path.split("[")[0] in TRANSFORM_PATHS for d in ad.drivers):
            raise MotionError(f"{what}, but a driver moves it: bake it to keyframes, or set the velocity by hand (Manual)")
        if any(not t.mute for t in ad.nla_tracks):
            raise MotionError(f"{what}, but NLA strips move it: push them down into one action, or use Manual")
    if obj.parent is not None and obj.parent_type != "OBJECT":
        raise MotionError(f"{what}, but its parent is a {obj.parent_type.lower()}: use Manual")


def _channel(obj, curves: dict, path: str, size: int, frame: float) -> list[float]:
    """``obj``'s property ``path`` at ``frame``: its F-curves where it has them, else its value."""
    value = list(getattr(obj, path))
    for i in range(size):
        fc = curves.get((path, i))
        if fc is not None:
            value[i] = fc.evaluate(frame)
    return value


def basis_at(obj, frame: float) -> Matrix:
    """``obj.matrix_basis`` at ``frame`` from its keyframes: location + delta, the delta rotation
    after the rotation in the object's mode (Blender's ``BKE_object_rot_to_mat3``), scale × delta."""
    curves = {(fc.data_path, fc.array_index): fc for fc in action_fcurves(obj)}
    loc = Vector(_channel(obj, curves, "location", 3, frame)) + Vector(_channel(obj, curves, "delta_location", 3, frame))
    mode = obj.rotation_mode
    if mode == "QUATERNION":
        rot = Quaternion(_channel(obj, curves, "rotation_quaternion", 4, frame)).normalized().to_matrix()
        drot = Quaternion(_channel(obj, curves, "delta_rotation_quaternion", 4, frame)).normalized().to_matrix()
    elif mode == "AXIS_ANGLE":
        angle, x, y, z = _channel(obj, curves, "rotation_axis_angle", 4, frame)
        axis = Vector((x, y, z))
        rot = Matrix.Rotation(angle, 3, axis.normalized()) if axis.length > 0.0 else Matrix.Identity(3)
        drot = Matrix.Identity(3)
    else:
        rot = Euler(_channel(obj, curves, "rotation_euler", 3, frame), mode).to_matrix()
        drot = Euler(_channel(obj, curves, "delta_rotation_euler", 3, frame), mode).to_matrix()
    scale = [a * b for a, b in zip(_channel(obj, curves, "scale", 3, frame), _channel(obj, curves, "delta_scale", 3, frame))]
    m = (drot @ rot).to_4x4()
    for i in range(3):
        for j in range(3):
            m[i][j] *= scale[j]
    m.translation = loc
    return m


def world_at(obj, frame: float, leaf: bool = True) -> Matrix:
    """``obj.matrix_world`` at ``frame`` from its keyframes and its parents' (MotionError where
    keyframes alone do not give its location: :func:`_check_readable`; an aiming constraint of the
    camera itself is left out, it turns the camera only)."""
    _check_readable(obj, leaf)
    m = basis_at(obj, frame)
    if obj.parent is None:
        return m
    return world_at(obj.parent, frame, leaf=False) @ obj.matrix_parent_inverse @ m


# ---------------------------------------------------------------------------------------------
# The engine's velocity


def _vector(k) -> tuple[float, float, float]:
    return tuple(float(v) for v in k.camera_velocity)


def animated_velocity(bl_scene, camera, frame: float, spin: float, placement) -> tuple[float, float, float]:
    """The ZAMO velocity of ``camera`` at ``frame`` from keyframes (module docstring), measured at
    its (evaluated) ``placement``: the central difference of its position in the hole's frame
    (Cartesian, M), projected on e_r, e_θ, e_φ there (ṙ = e_r·ṗ, θ̇ = e_θ·ṗ/r, φ̇ = e_φ·ṗ/(r sin θ):
    exact for keys linear in time). Not checked against |β| < 1 (kerr_addon/bridge.py names it)."""
    from . import bridge

    k = bl_scene.kerr
    scale = float(k.camera_time_scale)
    if not (math.isfinite(scale) and scale > 0.0):
        raise MotionError(f"Time Scale must be a positive number of M per frame, got {scale}")
    hole = bridge.hole_object(bl_scene)
    h = DT_FRAMES
    ends = [bridge.hole_local(world_at(hole, f, leaf=False), world_at(camera, f).translation)[0] for f in (frame - h, frame + h)]
    p_dot = (ends[1] - ends[0]) / (2.0 * h * scale * float(k.units_per_m))  # M per M of coordinate time
    r, th, ph = placement.r, placement.theta, placement.phi
    st, ct, sp, cp = math.sin(th), math.cos(th), math.sin(ph), math.cos(ph)
    e_r = Vector((st * cp, st * sp, ct))
    e_th = Vector((ct * cp, ct * sp, -st))
    e_ph = Vector((-sp, cp, 0.0))
    if st * r < 1e-12:
        raise MotionError("From Animation: the camera sits on the hole's spin axis, where φ has no rate; use Manual")
    m = api().motion
    try:
        return m.zamo_velocity(spin, r, th, e_r.dot(p_dot), e_th.dot(p_dot) / r, e_ph.dot(p_dot) / (r * st))
    except m.MotionError as e:
        raise MotionError(f"From Animation: {e}") from None


def camera_velocity(bl_scene, k, placement, camera, frame: float) -> tuple[float, float, float] | None:
    """The engine's ``Camera.velocity`` of the scene camera at ``placement`` (bridge.place_camera)
    on ``frame`` as ``k.camera_motion`` says (module docstring); None at rest. Raises MotionError
    for a velocity that cannot be had; |β| < 1 is checked by the caller, naming the frame."""
    from . import bridge

    mode = k.camera_motion
    if mode == "REST":
        return None
    if mode == "MANUAL":
        return _vector(k)
    m = api().motion
    if mode == "ORBIT":
        theta = placement.theta
        if abs(theta - 0.5 * math.pi) <= ORBIT_THETA_TOLERANCE:
            theta = 0.5 * math.pi
        try:
            return m.circular_orbit_velocity(float(k.spin), placement.r, theta, k.camera_orbit.lower())
        except m.MotionError as e:
            raise MotionError(f"Camera Motion 'Orbit': {e}") from None
    if camera is None:
        raise MotionError("Camera Motion 'From Animation' needs the scene camera")
    return animated_velocity(bl_scene, camera, frame, float(k.spin), placement)


def describe(bl_scene) -> str:
    """The panel's line: the camera's velocity at the current frame, its speed and γ."""
    from . import bridge

    k = bl_scene.kerr
    if k.camera_motion == "REST":
        return "At rest in the local (ZAMO) frame"
    try:
        inp = bridge.bake_input(bl_scene)
    except bridge.expected_errors() as exc:
        return f"Velocity: {bridge.describe_error(exc)}"
    v = inp.scene.camera.velocity
    if v is None:
        return "At rest in the local (ZAMO) frame"
    beta = math.sqrt(sum(x * x for x in v))
    if not beta < 1.0:
        return f"Velocity β = ({v[0]:.3f}, {v[1]:.3f}, {v[2]:.3f}): |β| = {beta:.4g} ≥ 1, refused"
    return f"β = ({v[0]:.3f}, {v[1]:.3f}, {v[2]:.3f}) c, |β| = {beta:.3f}, γ = {1.0 / math.sqrt(1.0 - beta * beta):.3f}"


__all__ = ["MODES", "ORBITS", "MotionError", "animated_velocity", "basis_at", "camera_velocity", "describe", "world_at"]
