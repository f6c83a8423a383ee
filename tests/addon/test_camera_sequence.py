"""Camera mode works for sequences as for stills: each frame baked frame by frame (Sequence
"Every Frame", or Bake on Render without a plan) is the camera's own view at the render's
resolution for camera rays plus the small full sky (Sky Width × Height) for everything else, and
reads as up to date; a camera change makes exactly the camera view stale."""

from __future__ import annotations

import math

import bpy
import numpy as np

from kerr_addon import bake, bridge, presets, world

CAM_W, CAM_H, MARGIN = 40, 20, 2
SKY_W, SKY_H = 32, 16


def _camera_sequence_scene(scene):
    k = scene.kerr
    k.bake_mode = "CAMERA"
    k.sky_width, k.sky_height, k.camera_margin = SKY_W, SKY_H, MARGIN
    r = scene.render
    r.resolution_x, r.resolution_y, r.resolution_percentage = CAM_W, CAM_H, 100
    scene.frame_start, scene.frame_end = 1, 2
    for frame, r_m in ((1, 50.0), (2, 45.0)):
        presets.place_scene_camera(scene, r_m, 0.45 * math.pi, 0.0)
        scene.camera.keyframe_insert("location", frame=frame)
    return scene


def test_a_camera_mode_sequence_bakes_the_camera_view_and_the_small_sky(hole_scene, helpers):
    scene = _camera_sequence_scene(hole_scene)
    jobs = bake.bake_sequence(scene, 1, 2)
    for frame, job in zip((1, 2), jobs):
        assert isinstance(job, bake.CameraBake)
        assert job.camera.path == bake.sequence_path(scene, frame, "camera")
        assert helpers.read_rgba(job.camera.path).shape == (CAM_H + 2 * MARGIN, CAM_W + 2 * MARGIN, 4)
        assert helpers.read_rgba(job.sky.path).shape == (SKY_H, SKY_W, 4)
    assert world.world_shows_sequence(scene) and world.world_shows_camera(scene)
    for frame in (1, 2):
        scene.frame_set(frame)
        status = bake.bake_status(scene, frame)
        assert status.current, status.message
    scene.camera.data.lens *= 1.5  # the camera's view changes, the small sky does not
    status = bake.bake_status(scene, 2)
    assert not status.current and "camera view is out of date" in status.message
    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}
    assert bake.bake_status(scene, 2).current


def test_a_camera_mode_sequence_frame_equals_the_still_of_that_frame(hole_scene, helpers):
    scene = _camera_sequence_scene(hole_scene)
    bake.bake_sequence(scene, 1, 2)
    frames = [(helpers.read_rgba(bake.sequence_path(scene, 2, layer))) for layer in ("camera", "sky")]
    scene.frame_set(2)
    still = bake.bake_still(scene, bridge.evaluated_depsgraph())
    np.testing.assert_array_equal(frames[0], helpers.read_rgba(still.camera.path))
    np.testing.assert_array_equal(frames[1], helpers.read_rgba(still.sky.path))
