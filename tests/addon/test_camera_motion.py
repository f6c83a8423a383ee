"""Camera Motion (kerr_addon/motion.py): Rest / Orbit / From Animation / Manual into the engine's
``Camera.velocity``, the bake hash, refusals that name the frame, and the operator's bake.

From Animation is checked against velocities written out here from the keyframes: a straight
radial fall keyed linearly (Schwarzschild: β_r = ṙ/(1 − 2/r) with ṙ the keyed speed in M per
M of coordinate time), the same through a moving parent, and a hole keyed to move with the
camera (no relative motion: the camera is static, β_φ = −ϖω/α in a spinning hole's frame).
"""

from __future__ import annotations

import math
from dataclasses import replace

import bpy
import numpy as np
import pytest

from kerr_addon import animation, bake, bridge, motion, world
from kerr_addon.engine import api


def _key_linear(obj, path, frames_values):
    for f, value in frames_values:
        setattr(obj, path, value)
        obj.keyframe_insert(path, frame=f)
    for fc in world.action_fcurves(obj):
        for kp in fc.keyframe_points:
            kp.interpolation = "LINEAR"


def _camera_at(scene, x, y=0.0, z=0.0):
    cam = scene.camera
    cam.location = (x, y, z)
    bpy.context.view_layer.update()
    return cam


def test_rest_is_the_default_and_hashes_as_before(hole_scene):
    k = hole_scene.kerr
    assert k.camera_motion == "REST"
    rest = bridge.bake_input(hole_scene)
    assert rest.scene.camera.velocity is None and "camera_velocity" not in rest.params
    k.camera_motion, k.camera_velocity = "MANUAL", (0.0, 0.0, 0.0)
    assert bridge.bake_input(hole_scene).content_hash() == rest.content_hash()  # zero velocity: the same bake
    k.camera_velocity = (0.1, -0.2, 0.3)
    moving = bridge.bake_input(hole_scene)
    assert moving.scene.camera.velocity == pytest.approx((0.1, -0.2, 0.3), abs=1e-7)
    assert moving.params["camera_velocity"] == pytest.approx([0.1, -0.2, 0.3], abs=1e-6)
    assert moving.content_hash() != rest.content_hash()
    assert "|β|" in motion.describe(hole_scene)


def test_manual_faster_than_light_is_refused_naming_the_frame(hole_scene):
    k = hole_scene.kerr
    k.camera_motion = "MANUAL"
    k.camera_velocity = (0.8, 0.0, 0.7)
    hole_scene.frame_set(7)
    with pytest.raises(api().ValidationError, match=r"frame 7: .*\|beta\| = 1\.063"):
        bridge.bake_input(hole_scene)
    with pytest.raises(RuntimeError, match=r"frame 7: the camera's velocity"):
        bpy.ops.kerr.bake_sky()  # the operator reports it (an error report raises in a script)


def test_orbit_is_the_circular_geodesic_at_the_cameras_r(hole_scene):
    k = hole_scene.kerr
    k.spin = 0.5
    k.camera_motion = "ORBIT"
    _camera_at(hole_scene, 8.0 * k.units_per_m)
    v = bridge.bake_input(hole_scene).scene.camera.velocity
    r, a = 8.0, 0.5
    want = (r * r - 2.0 * a * math.sqrt(r) + a * a) / (math.sqrt(r * r - 2.0 * r + a * a) * (r**1.5 + a))  # [BPT72]
    assert v[:2] == (0.0, 0.0) and v[2] == pytest.approx(want, rel=1e-5)
    k.camera_orbit = "RETROGRADE"
    assert bridge.bake_input(hole_scene).scene.camera.velocity[2] < 0.0
    _camera_at(hole_scene, 8.0 * k.units_per_m, 0.0, 1.0 * k.units_per_m)  # off the equatorial plane
    with pytest.raises(motion.MotionError, match="equator"):
        bridge.bake_input(hole_scene)
    _camera_at(hole_scene, 2.5 * k.units_per_m)  # inside the retrograde photon orbit
    with pytest.raises(motion.MotionError, match=r"exist for r > 3\.5"):
        bridge.bake_input(hole_scene)


def test_from_animation_a_radial_fall(hole_scene):
    k = hole_scene.kerr
    k.spin = 0.0
    k.camera_motion = "ANIMATION"
    k.camera_time_scale = 20.0  # M per frame
    u = k.units_per_m
    cam = hole_scene.camera
    cam.constraints.new("TRACK_TO").target = k.black_hole  # aiming does not move the camera: read through
    _key_linear(cam, "location", [(1, (40.0 * u, 0.0, 0.0)), (21, (20.0 * u, 0.0, 0.0))])  # 1 M per frame inwards
    hole_scene.frame_set(11)
    v = bridge.bake_input(hole_scene).scene.camera.velocity
    r, r_dot = 30.0, -1.0 / 20.0
    assert v == pytest.approx((r_dot / (1.0 - 2.0 / r), 0.0, 0.0), rel=2e-5, abs=1e-9)  # Blender's float32 keys
    k.camera_time_scale = 0.9  # 1/0.9 M per M: faster than light
    with pytest.raises(api().ValidationError, match=r"frame 11: .*\|beta\| = .*Time Scale 0\.9 M per frame"):
        bridge.bake_input(hole_scene)


def test_from_animation_through_a_parent_and_with_the_hole(hole_scene):
    """A camera riding a keyed Empty moves with it; a hole keyed to move along with the camera
    leaves it static in the hole's frame: with spin, a static camera moves against the frame
    dragging, β_φ = −ϖω/α."""
    k = hole_scene.kerr
    k.spin, k.camera_motion, k.camera_time_scale = 0.0, "ANIMATION", 10.0
    u = k.units_per_m
    cam = hole_scene.camera
    for c in list(cam.constraints):
        cam.constraints.remove(c)
    rig = bpy.data.objects.new("rig", None)
    hole_scene.collection.objects.link(rig)
    cam.parent = rig
    cam.location = (30.0 * u, 0.0, 0.0)
    cam.animation_data_clear()
    _key_linear(rig, "location", [(1, (0.0, 0.0, 0.0)), (11, (0.0, 10.0 * u, 0.0))])  # 1 M per frame along +y = e_φ at φ = 0
    hole_scene.frame_set(6)
    v = bridge.bake_input(hole_scene).scene.camera.velocity
    r = math.hypot(30.0, 5.0)
    phi = math.atan2(5.0, 30.0)
    # Schwarzschild: β along e_r, e_φ of the velocity (0, 0.1) M/M; β_i = (proper length)/(α dt)
    vx, vy = 0.0, 0.1
    b_r = (vx * math.cos(phi) + vy * math.sin(phi)) / (1.0 - 2.0 / r)
    b_ph = (-vx * math.sin(phi) + vy * math.cos(phi)) / math.sqrt(1.0 - 2.0 / r)
    assert v == pytest.approx((b_r, 0.0, b_ph), rel=2e-5, abs=1e-9)
    k.spin = 0.9
    _key_linear(k.black_hole, "location", [(1, (0.0, 0.0, 0.0)), (11, (0.0, 10.0 * u, 0.0))])
    bpy.context.view_layer.update()
    v = bridge.bake_input(hole_scene).scene.camera.velocity
    p = bridge.bake_input(hole_scene).placement
    a = 0.9
    s2 = math.sin(p.theta) ** 2
    delta = p.r**2 - 2.0 * p.r + a * a
    big_a = (p.r**2 + a * a) ** 2 - a * a * delta * s2
    rho2 = p.r**2 + (a * math.cos(p.theta)) ** 2
    alpha, omega, varpi = math.sqrt(rho2 * delta / big_a), 2.0 * a * p.r / big_a, math.sqrt(big_a / rho2 * s2)
    assert v == pytest.approx((0.0, 0.0, -varpi * omega / alpha), abs=1e-7)


def test_from_animation_refuses_what_keyframes_do_not_say(hole_scene):
    k = hole_scene.kerr
    k.camera_motion = "ANIMATION"
    cam = hole_scene.camera
    anchor = bpy.data.objects.new("anchor", None)
    hole_scene.collection.objects.link(anchor)
    anchor.location = (3.0, 0.5, 0.2)
    cam.constraints.new("COPY_LOCATION").target = anchor
    with pytest.raises(motion.MotionError, match="Copy Location constraint moves it"):
        bridge.bake_input(hole_scene)
    with pytest.raises(RuntimeError, match="Copy Location constraint moves it"):
        bpy.ops.kerr.bake_sky()


def test_a_moving_camera_bakes_what_the_engine_renders(hole_scene, helpers):
    """The operator's bake of a moving camera is the engine's render of the bridge's input, and it
    is not the rest camera's image; a moving camera's Bake Animation bakes every frame."""
    k = hole_scene.kerr
    k.camera_motion, k.camera_velocity = "MANUAL", (-0.3, 0.0, 0.4)
    inp = bridge.bake_input(hole_scene)
    want = api().render(inp.scene, inp.settings).beauty
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    path = bpy.path.abspath(hole_scene.world.node_tree.nodes[world.NODE_ENV].image.filepath)
    got = helpers.read_rgba(path)
    np.testing.assert_array_equal(got, want.astype(np.float16).astype(np.float32))
    assert bake.baked_hash(path) == inp.content_hash()
    rest = api().render(replace(inp.scene, camera=replace(inp.scene.camera, velocity=None)), inp.settings).beauty
    assert not np.array_equal(rest, want)
    k.sequence_method, k.method = "GRIDS", "GRID"
    assert not animation.uses_grids(hole_scene)
    k.camera_motion = "REST"
    assert animation.uses_grids(hole_scene)
