"""Stereo animations in Blender: Bake on Render bakes each frame's eyes (resumable) and the
compositor lays each frame's own eyes under it, in Cycles and EEVEE (kerr_addon/stereo.py)."""

from __future__ import annotations

import math
import os

import bpy
import numpy as np
import OpenImageIO as oiio
import pytest

from kerr_addon import bridge, panels, presets, stereo

W, H = 32, 16


def _views(path):
    inp = oiio.ImageInput.open(str(path))
    out, part = {}, 0
    while inp.seek_subimage(part, 0):
        out[inp.spec().getattribute("view")] = np.asarray(inp.read_image(part, 0, 0, 4, "float"))
        part += 1
    inp.close()
    return out


def _bake_views(path):
    inp = oiio.ImageInput.open(str(path))
    spec = inp.spec()
    px = np.asarray(inp.read_image(0, 0, 0, spec.nchannels, "float"))
    inp.close()
    ch = list(spec.channelnames)
    pick = lambda names: np.stack([px[..., ch.index(n)] for n in names], -1)  # noqa: E731
    return {"left": pick(["R", "G", "B", "A"]), "right": pick(["right.R", "right.G", "right.B", "right.A"])}


def _stereo_animation(scene, helpers, tmp_path, engine="CYCLES"):
    k = scene.kerr
    k.bake_mode = "CAMERA"
    k.sky_source = "GRID"
    k.sky_width, k.sky_height = 32, 16
    k.bake_on_render = True
    scene.render.use_multiview = True
    scene.render.views_format = "STEREO_3D"
    scene.camera.data.stereo.interocular_distance = 2.0 * k.units_per_m
    cam = scene.camera
    for frame, r in ((1, 50.0), (2, 40.0)):
        presets.place_scene_camera(scene, r, 0.45 * math.pi, 0.0)
        cam.keyframe_insert("location", frame=frame)
        cam.keyframe_insert("rotation_euler", frame=frame)
    helpers.tiny_cycles(scene, W, H, samples=1)
    if engine != "CYCLES":
        scene.render.engine = engine
    scene.render.image_settings.views_format = "MULTIVIEW"
    scene.frame_start, scene.frame_end = 1, 2
    scene.render.filepath = str(tmp_path / "out" / "frame_")
    bpy.ops.render.render(animation=True)
    return [_views(tmp_path / "out" / f"frame_{f:04d}.exr") for f in (1, 2)]


@pytest.mark.parametrize("engine", ["CYCLES", "BLENDER_EEVEE"])
def test_animation_shows_each_frames_own_eyes(hole_scene, helpers, tmp_path, engine):
    scene = hole_scene
    frames = _stereo_animation(scene, helpers, tmp_path, engine)
    baked = [stereo.stereo_path(scene, f) for f in (1, 2)]
    assert all(os.path.isfile(p) for p in baked)
    eyes = [_bake_views(p) for p in baked]
    assert np.abs(eyes[0]["left"] - eyes[1]["left"]).max() > 0.05  # the camera moved: other eyes
    for views, eye_pair in zip(frames, eyes):
        assert set(views) == {"left", "right"}
        for eye in ("left", "right"):  # film transparent over the frame's own bake, nothing else in the scene
            np.testing.assert_allclose(views[eye][..., :3], eye_pair[eye][..., :3], atol=2e-3)  # half floats
        assert not np.allclose(views["left"], views["right"])


def test_a_second_render_reuses_the_eyes_and_a_change_rebakes_them(hole_scene, helpers, tmp_path):
    scene = hole_scene
    _stereo_animation(scene, helpers, tmp_path)
    stamps = [os.stat(stereo.stereo_path(scene, f)).st_mtime_ns for f in (1, 2)]
    bpy.ops.render.render(animation=True)
    assert [os.stat(stereo.stereo_path(scene, f)).st_mtime_ns for f in (1, 2)] == stamps  # resumed: nothing re-baked
    scene.camera.data.stereo.interocular_distance *= 2.0
    bpy.ops.render.render(animation=True)
    assert all(os.stat(stereo.stereo_path(scene, f)).st_mtime_ns != t for f, t in zip((1, 2), stamps))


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
