"""Camera mode bakes stills only: a sequence in camera mode bakes its full sky at Bake Width ×
Height (what its camera rays see), not at the small Sky Width × Height, and reads as up to date."""

from __future__ import annotations

import bpy

from kerr_addon import bake


def test_sequence_in_camera_mode_bakes_the_full_sky_at_bake_size(hole_scene, helpers):
    scene = hole_scene
    k = scene.kerr
    k.bake_mode = "CAMERA"
    k.sky_width, k.sky_height = 32, 16  # the small sky of camera stills
    scene.frame_start, scene.frame_end = 1, 2
    jobs = bake.bake_sequence(scene, 1, 2)
    for job in jobs:
        assert helpers.read_rgba(job.path).shape == (helpers.BAKE_H, helpers.BAKE_W, 4)
    assert bake.world_shows_sequence(scene)
    status = bake.bake_status(scene, 1)
    assert status.current, status.message
    k.bake_width, k.bake_height = 2 * helpers.BAKE_W, 2 * helpers.BAKE_H
    assert not bake.bake_status(scene, 1).current
    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}
