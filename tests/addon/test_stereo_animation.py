"""Stereo animations in Blender: Bake on Render and Bake Animation bake each frame's eyes
(resumable) and the compositor lays each frame's own eyes under it, in Cycles and EEVEE
(kerr_addon/stereo.py). One render per engine: the second renders' reuse and re-bake go through
the add-on's render handlers without Cycles."""

from __future__ import annotations

import math
import os

import bpy
import numpy as np
import pytest

from kerr_addon import bake, bridge, handlers, panels, presets, stereo

W, H = 32, 16


def _stereo_scene(scene, helpers, tmp_path, engine="CYCLES", bake_on_render=True):
    """Frames 1-2, the camera keyframed from r = 50 to 40, stereo on (IPD 2 M), tiny renders."""
    k = scene.kerr
    k.bake_mode = "CAMERA"
    k.sky_source = "GRID"
    k.sky_width, k.sky_height = 32, 16
    k.bake_on_render = bake_on_render
    scene.render.use_multiview = True
    scene.render.views_format = "STEREO_3D"
    scene.camera.data.stereo.interocular_distance = 2.0 * k.units_per_m
    cam = scene.camera
    for frame, r in ((1, 50.0), (2, 40.0)):
        presets.place_scene_camera(scene, r, 0.45 * math.pi, 0.0)
        cam.keyframe_insert("location", frame=frame)
        cam.keyframe_insert("rotation_euler", frame=frame)
    helpers.tiny_cycles(scene, W, H, samples=1)
    scene.world.cycles.sampling_method = "NONE"  # no importance map of the Kerr world (film transparent: not seen)
    scene.world.probe_resolution = "128"  # EEVEE's world probe, for lighting only
    if engine != "CYCLES":
        scene.render.engine = engine
        scene.eevee.taa_render_samples = 1  # one sample: the background is the compositor's image
    scene.render.image_settings.views_format = "MULTIVIEW"
    scene.frame_start, scene.frame_end = 1, 2
    scene.render.filepath = str(tmp_path / "out" / "frame_")
    return scene


def _render_animation(tmp_path, helpers):
    bpy.ops.render.render(animation=True)
    return [helpers.render_views(tmp_path / "out" / f"frame_{f:04d}.exr") for f in (1, 2)]


def _stamps(scene):
    return [os.stat(stereo.stereo_path(scene, f)).st_mtime_ns for f in (1, 2)]


def _assert_views_are_the_eyes(scene, frames, helpers):
    """Each frame's views are that frame's own eyes (film transparent, nothing else in the scene)."""
    eyes = [helpers.bake_views(stereo.stereo_path(scene, f)) for f in (1, 2)]
    assert np.abs(eyes[0]["left"] - eyes[1]["left"]).max() > 0.05  # the camera moved: other eyes
    for views, eye_pair in zip(frames, eyes):
        assert set(views) == {"left", "right"}
        for eye in ("left", "right"):
            np.testing.assert_allclose(views[eye][..., :3], eye_pair[eye][..., :3], atol=2e-3)  # half floats
        assert not np.allclose(views["left"], views["right"])


def _render_handlers(scene):
    """What a render does with the add-on's handlers, frame by frame, without the render itself
    (the handlers' own path: render_init, then render_pre and frame_change_post per frame)."""
    handlers.on_render_init(scene)
    try:
        for f in (1, 2):
            scene.frame_set(f)
            handlers.on_render_pre(scene)
            handlers.on_frame_change_post(scene, bpy.context.evaluated_depsgraph_get())
            assert handlers.R.failed is None, handlers.R.failed
    finally:
        handlers.on_render_done(scene)


def test_bake_on_render_shows_each_frames_own_eyes_reuses_them_and_rebakes_on_a_change(hole_scene, helpers, tmp_path):
    """Cycles: a two-frame Bake on Render animation shows each frame's own eyes; a second render
    re-bakes nothing; a changed IPD re-bakes every frame's eyes."""
    scene = _stereo_scene(hole_scene, helpers, tmp_path)
    frames = _render_animation(tmp_path, helpers)
    _assert_views_are_the_eyes(scene, frames, helpers)
    stamps = _stamps(scene)
    _render_handlers(scene)
    assert _stamps(scene) == stamps  # resumed: nothing re-baked
    scene.camera.data.stereo.interocular_distance *= 2.0
    _render_handlers(scene)
    assert all(t != u for t, u in zip(_stamps(scene), stamps))


def test_bake_animation_bakes_the_eyes_once_and_a_render_bakes_nothing(hole_scene, helpers, tmp_path, capfd):
    """EEVEE: Bake Animation bakes each frame's eyes (with progress lines in background mode); a
    second Bake Animation bakes nothing; a render without Bake on Render shows each frame's eyes
    and bakes nothing."""
    scene = _stereo_scene(hole_scene, helpers, tmp_path, engine=panels.EEVEE, bake_on_render=False)
    capfd.readouterr()
    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}
    out = capfd.readouterr().out
    assert "stereo eyes: 2/2 frames baked, 0 already up to date" in out
    for f in (1, 2):  # each file is its own frame's eyes, by their parameters
        scene.frame_set(f)
        assert bake.baked_hash(stereo.stereo_path(scene, f)) == stereo.eyes_frame(scene, bpy.context.evaluated_depsgraph_get(), f).digest
    stamps = _stamps(scene)
    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}
    assert "stereo eyes: 0/0 frames baked, 2 already up to date" in capfd.readouterr().out
    assert _stamps(scene) == stamps
    frames = _render_animation(tmp_path, helpers)
    assert _stamps(scene) == stamps  # the render baked nothing
    _assert_views_are_the_eyes(scene, frames, helpers)


def test_without_bake_on_render_missing_eyes_stop_the_frame(hole_scene, helpers, tmp_path):
    scene = hole_scene
    scene.render.use_multiview = True
    scene.render.views_format = "STEREO_3D"
    scene.kerr.bake_mode = "CAMERA"
    with pytest.raises(bridge.StaleBake, match="stereo eyes are not baked"):
        stereo.for_render(scene)
    scene.kerr.stereo = "OFF"
    assert stereo.for_render(scene) is None


def test_panel_says_what_stereo_does(hole_scene):
    scene = hole_scene
    assert "follows Multi-View" in stereo.describe(scene)
    scene.render.use_multiview = True
    scene.render.views_format = "STEREO_3D"
    scene.camera.data.stereo.convergence_mode = "TOE"
    text = stereo.describe(scene)
    assert "toe-in" in text and "compositor" in text and "World mono" in text
    scene.kerr.stereo = "OFF"
    assert "off" in stereo.describe(scene)
    assert panels.stereo is stereo


def test_rig_follows_the_cameras_stereo_data(hole_scene):
    scene = hole_scene
    st = scene.camera.data.stereo
    st.convergence_mode, st.pivot = "TOE", "LEFT"
    st.interocular_distance, st.convergence_distance = 0.5, 20.0
    rig, mode = stereo.rig(scene)
    upm = scene.kerr.units_per_m
    assert mode == "eyes" and rig.convergence_mode == "toe-in" and rig.pivot == "left"
    assert rig.ipd == pytest.approx(0.5 / upm) and rig.convergence == pytest.approx(20.0 / upm)
