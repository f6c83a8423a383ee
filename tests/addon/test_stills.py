"""No wrong still: ``bpy.ops.render.render(write_still=True)`` (F12 and save) writes nothing from a
stale or missing bake and says why, as an animation does (kerr_addon/handlers.py: a still copies
its output path before the frame handlers run, so render_init checks or bakes its frame first).
Run on every pip bpy the add-on supports (docs/ADDON.md, "At render time")."""

from __future__ import annotations

import math
import os

import bpy
import numpy as np
import pytest

from kerr_addon import bake, handlers, presets, stereo, world


def _still_setup(scene, helpers, tmp_path, name="still.exr"):
    helpers.tiny_cycles(scene, 16, 8, samples=1)
    scene.world.cycles.sampling_method = "NONE"  # no importance map of a 64-pixel world: the test is about the file
    out = tmp_path / "out" / name
    scene.render.filepath = str(out)
    return out


def _no_stray_files(tmp_path, before):
    """Nothing was written beside the output folder's expected files (Blender < 4.5 writes a
    literal path where 4.5+ parses a template: the failure path must fail in both)."""
    after = set(os.listdir(os.getcwd()))
    assert not {n for n in after - before if n.startswith(("Kerr", "{Kerr"))}, after - before


def test_stale_still_is_not_written(hole_scene, helpers, tmp_path):
    scene = hole_scene
    out = _still_setup(scene, helpers, tmp_path)
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    bpy.ops.render.render(write_still=True)  # up to date: written
    assert out.is_file()
    os.remove(out)
    presets.place_scene_camera(scene, 40.0, 0.45 * math.pi, 0.3)  # moved, Bake on Render off
    bpy.context.view_layer.update()
    cwd = set(os.listdir(os.getcwd()))
    with pytest.raises(RuntimeError, match=r"Kerr: frame 1: the baked sky is out of date \(camera changed"):
        bpy.ops.render.render(write_still=True)
    assert not out.exists()  # the stale sky was not written
    _no_stray_files(tmp_path, cwd)
    assert scene.render.filepath == str(out)  # the user's path is back
    assert not handlers.R.active and handlers.R.blocker is None
    assert "out of date" in handlers.last_failure()
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    bpy.ops.render.render(write_still=True)  # re-baked: written again, the failure forgotten
    assert out.is_file() and handlers.last_failure() is None


def test_bake_on_render_still_in_an_unsaved_file_is_refused(hole_scene, helpers, tmp_path):
    """Bake on Render with a '//' bake folder in a file never saved: no bake can be made, so no
    (all-black) still is written either."""
    scene = hole_scene
    out = _still_setup(scene, helpers, tmp_path, "still.png")
    scene.render.image_settings.file_format = "PNG"
    scene.kerr.bake_on_render = True
    scene.kerr.bake_folder = "//kerr_bake/"
    assert not bpy.data.filepath
    # (Blender < 4.5 shows the message in a file name: its slashes are U+2215, which make no folder)
    with pytest.raises(RuntimeError, match=r"Kerr: frame 1: Bake Folder '(//|\u2215\u2215)kerr_bake(/|\u2215)' is relative to the \.blend"):
        bpy.ops.render.render(write_still=True)
    assert not out.exists()
    assert scene.render.filepath == str(out)


def test_bake_on_render_still_is_baked_before_it_is_written(hole_scene, helpers, tmp_path):
    """Bake on Render bakes the still's own frame before its path is taken: the written still is
    the sky of the camera as it is, not the world's earlier bake (moved camera) or its placeholder."""
    scene = hole_scene
    out = _still_setup(scene, helpers, tmp_path)
    scene.kerr.sky_source = "GRID"  # structure everywhere: a moved camera changes every pixel
    scene.kerr.bake_on_render = True
    bpy.ops.render.render(write_still=True)
    first = helpers.read_rgba(out)
    assert first[..., :3].mean() > 0.01  # not the black placeholder
    assert bake.bake_status(scene, scene.frame_current).current
    presets.place_scene_camera(scene, 30.0, 0.3 * math.pi, 1.0)
    bpy.context.view_layer.update()
    bpy.ops.render.render(write_still=True)
    second = helpers.read_rgba(out)
    assert np.abs(first - second).max() > 0.05
    assert bake.bake_status(scene, scene.frame_current).current


def test_still_outside_the_frame_range_with_bake_on_render_shows_its_own_frame(hole_scene, helpers, tmp_path):
    """The world's image sequence is numbered by frame and clamped to its range: a still on a frame
    past the scene's end must still show that frame's own bake (the sequence covers it)."""
    scene = hole_scene
    out = _still_setup(scene, helpers, tmp_path)
    scene.kerr.bake_on_render = True
    scene.frame_start, scene.frame_end = 1, 2
    cam = scene.camera
    for frame, r in ((1, 50.0), (5, 30.0)):
        presets.place_scene_camera(scene, r, 0.45 * math.pi, 0.0)
        cam.keyframe_insert("location", frame=frame)
    scene.frame_set(2)
    bpy.ops.render.render(write_still=True)  # frame 2's sky in kerr_sky_0002.exr
    scene.frame_set(5)
    bpy.ops.render.render(write_still=True)
    assert out.is_file()
    assert bake.bake_status(scene, 5).current, bake.bake_status(scene, 5).message


def test_stereo_still_without_its_eyes_is_refused(hole_scene, helpers, tmp_path):
    """Stereo turned on after a mono Bake Sky: the still would be two copies of the mono sky."""
    scene = hole_scene
    scene.kerr.bake_mode = "CAMERA"
    scene.kerr.sky_width, scene.kerr.sky_height = 32, 16
    out = _still_setup(scene, helpers, tmp_path)
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    scene.render.use_multiview = True
    scene.render.views_format = "STEREO_3D"
    scene.render.image_settings.views_format = "MULTIVIEW"
    assert stereo.active(scene)
    with pytest.raises(RuntimeError, match=r"Kerr: frame 1: the stereo eyes are not baked"):
        bpy.ops.render.render(write_still=True)
    assert not out.exists()


def test_an_animation_is_not_stopped_by_the_current_frame_it_does_not_render(hole_scene, helpers, tmp_path):
    """render_init cannot tell a still from an animation: a failure of the current frame found
    there, outside the frame range, is dropped when the render starts at another frame (that
    frame is checked on its own); inside the range it stops the animation before any frame."""
    scene = hole_scene
    scene.kerr.bake_on_render = True
    helpers.tiny_cycles(scene, 16, 8, samples=1)
    scene.world.cycles.sampling_method = "NONE"
    cam = scene.camera
    for frame, r in ((1, 50.0), (5, 1.0)):  # r = 1 M at frame 5: inside the horizon
        presets.place_scene_camera(scene, r, 0.45 * math.pi, 0.0)
        cam.keyframe_insert("location", frame=frame)
        cam.keyframe_insert("rotation_euler", frame=frame)
    for fc in world.action_fcurves(cam):  # Blender 4.2 to 5.x
        for kp in fc.keyframe_points:
            kp.interpolation = "CONSTANT"
    scene.frame_start, scene.frame_end = 1, 2
    scene.frame_set(5)
    scene.render.filepath = str(tmp_path / "out" / "frame_")
    bpy.ops.render.render(animation=True)
    assert (tmp_path / "out" / "frame_0001.exr").is_file() and (tmp_path / "out" / "frame_0002.exr").is_file()
    assert handlers.last_failure() is None
    scene.render.filepath = str(tmp_path / "out" / "still.exr")
    with pytest.raises(RuntimeError, match=r"Kerr: frame 5: camera r = .* inside the horizon"):
        bpy.ops.render.render(write_still=True)  # the same frame as a still is refused
    assert not (tmp_path / "out" / "still.exr").exists()
    scene.frame_end = 5  # the failing frame in the range: nothing is written
    scene.render.filepath = str(tmp_path / "again" / "frame_")
    with pytest.raises(RuntimeError, match=r"Kerr: frame 5: camera r = .* inside the horizon"):
        bpy.ops.render.render(animation=True)
    assert not (tmp_path / "again" / "frame_0005.exr").exists()


def test_failure_path_cannot_be_written_on_any_blender(tmp_path):
    """The two failure paths (module docstring of kerr_addon/handlers.py): a template Blender 4.5+
    refuses, and for 4.2–4.4 a path whose folder is a regular file, which no writer can create."""
    msg = "frame 3: the baked sky is out of date (camera changed since the bake)"
    template = handlers.failure_path(msg, templates=True)
    assert template.startswith("Kerr: frame 3: the baked sky") and template.endswith(handlers.STOP_VARIABLE)
    literal = handlers.failure_path("frame 3: no baked sky at /a/b#.exr", templates=False)
    try:
        folder, name = os.path.split(literal)
        assert os.path.isfile(folder) and name.startswith("Kerr: frame 3: no baked sky at \u2215a\u2215b") and "#" not in name
        with pytest.raises(OSError):
            os.makedirs(folder + "/x", exist_ok=True)
        with pytest.raises(OSError):
            open(literal, "w")  # noqa: SIM115
    finally:
        handlers._remove_blocker()


# ---------------------------------------------------------------------------------------------
# Stereo stills: Bake Sky bakes the eyes where the scene renders stereo


def _stereo_still_scene(scene, helpers, tmp_path):
    k = scene.kerr
    k.bake_mode = "CAMERA"
    k.sky_source = "GRID"
    k.sky_width, k.sky_height = 32, 16
    scene.render.use_multiview = True
    scene.render.views_format = "STEREO_3D"
    cam = scene.camera.data
    cam.lens = 18.0
    cam.stereo.convergence_mode = "PARALLEL"
    cam.stereo.interocular_distance = 2.0 * k.units_per_m  # 2 M: pixels of disparity at 48 px
    out = _still_setup(scene, helpers, tmp_path)
    scene.render.resolution_x, scene.render.resolution_y = 48, 24
    scene.render.image_settings.views_format = "MULTIVIEW"
    bpy.context.view_layer.update()
    return out


def test_bake_sky_bakes_the_eyes_of_a_stereo_still(hole_scene, helpers, tmp_path):
    scene = hole_scene
    out = _stereo_still_scene(scene, helpers, tmp_path)
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    eyes = stereo.stereo_path(scene)
    assert os.path.isfile(eyes)
    status = bake.bake_status(scene, scene.frame_current)
    assert status.current and "stereo eyes" in status.message, status.message
    bpy.ops.render.render(write_still=True)
    views = helpers.render_views(out)
    assert set(views) == {"left", "right"}
    baked = helpers.bake_views(eyes)
    for eye in ("left", "right"):  # each view is its own eye's bake (film transparent)
        assert np.abs(views[eye][..., :3] - baked[eye][..., :3]).mean() < 0.02 * baked[eye][..., :3].mean()
    assert np.abs(views["left"][..., :3] - views["right"][..., :3]).mean() > 5e-3  # not two copies of the mono sky
    mtime = os.stat(eyes).st_mtime_ns
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}  # eyes up to date: kept
    assert os.stat(eyes).st_mtime_ns == mtime


def test_panel_never_calls_mono_bakes_of_a_stereo_scene_up_to_date(hole_scene, helpers, tmp_path):
    from kerr_addon import panels

    scene = hole_scene
    _stereo_still_scene(scene, helpers, tmp_path)
    scene.kerr.stereo = "OFF"  # Mono: Bake Sky bakes the World alone
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    assert bake.bake_status(scene, scene.frame_current).current
    scene.kerr.stereo = "AUTO"  # follows Multi-View again: the eyes are missing
    status = bake.bake_status(scene, scene.frame_current)
    assert not status.current and "stereo eyes are not baked" in status.message
    layout = helpers.RecordingLayout()
    panels.draw_bake(layout, scene)
    assert not any("up to date" in t for t in layout.labels), layout.labels


# ---------------------------------------------------------------------------------------------
# Bake sizes: one rule for stills and sequences, shown in the panel


def test_a_camera_that_needs_the_full_sky_bakes_it_at_one_size_for_stills_and_sequences(hole_scene, helpers):
    scene = hole_scene
    k = scene.kerr
    k.bake_mode = "CAMERA"
    k.bake_width, k.bake_height = 64, 32
    k.sky_width, k.sky_height = 32, 16  # the small sky beside a camera bake: not this camera's image
    cam = scene.camera.data
    cam.type = "PANO"
    if hasattr(cam, "panorama_type"):
        cam.panorama_type = "EQUIRECTANGULAR"
    else:  # Blender < 4.0 kept it in Cycles' settings
        cam.cycles.panorama_type = "EQUIRECTANGULAR"
    bpy.context.view_layer.update()
    layout = helpers.RecordingLayout()
    from kerr_addon import panels

    panels.draw_bake(layout, scene)
    assert "bake_width" in layout.props and "sky_width" not in layout.props
    assert any(t.startswith("Bakes the full sky at 64x32 (camera 'Camera' needs the full sky)") for t in layout.labels), layout.labels
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    still = helpers.read_rgba(os.path.join(bake.bake_folder(scene), bake.STILL_NAME))
    assert still.shape[:2] == (32, 64)
    assert bake.bake_status(scene, 1).current
    assert bpy.ops.kerr.bake_animation(frame_start=1, frame_end=1) == {"FINISHED"}
    frame = helpers.read_rgba(bake.sequence_path(scene, 1))
    assert frame.shape[:2] == (32, 64)
    np.testing.assert_array_equal(frame, still)  # the same image, by the same rule
    assert bake.bake_status(scene, 1).current
    cam.type = "PERSP"  # a camera bake: the camera view at the render's size and the small sky
    layout = helpers.RecordingLayout()
    panels.draw_bake(layout, scene)
    assert "sky_width" in layout.props and "camera_margin" in layout.props and "bake_width" not in layout.props
    r = scene.render
    w, h = int(r.resolution_x * r.resolution_percentage / 100), int(r.resolution_y * r.resolution_percentage / 100)
    m = k.camera_margin
    assert f"Bakes the camera view at {w + 2 * m}x{h + 2 * m} ({w}x{h} + {m} px margin) and the full sky at 32x16" in layout.labels


# ---------------------------------------------------------------------------------------------
# Orthographic cameras: parallel rays from the view plane (kernels/projection.py)


def _ortho_scene(scene, helpers, tmp_path):
    k = scene.kerr
    k.bake_mode = "CAMERA"
    k.sky_width, k.sky_height = 32, 16
    k.sky_source = "GRID"
    cam = scene.camera.data
    cam.type = "ORTHO"
    cam.ortho_scale = 30.0 * k.units_per_m  # 30 M across: the shadow, the disk and the sky around them
    out = _still_setup(scene, helpers, tmp_path)
    scene.render.resolution_x, scene.render.resolution_y = 48, 24
    bpy.context.view_layer.update()
    return out


def test_an_orthographic_camera_renders_its_parallel_rays(hole_scene, helpers, tmp_path):
    """Not one flat colour (the full sky's one direction): the camera bake of parallel rays, shown
    to camera rays; the hole's shadow in the middle of the frame."""
    from kerr_addon import bridge, panels

    scene = hole_scene
    out = _ortho_scene(scene, helpers, tmp_path)
    assert bridge.bake_targets(scene) == ("camera", "sky")
    inp = bridge.bake_input(scene, target="camera")
    assert inp.settings.projection == "orthographic" and inp.settings.ortho_scale == pytest.approx(30.0)
    assert (inp.settings.method, inp.settings.samples) == ("pixel", 1)
    layout = helpers.RecordingLayout()
    panels.draw_bake(layout, scene)
    assert any(t.startswith("Bakes the camera view at 80x56 (48x24 + 16 px margin)") for t in layout.labels), layout.labels
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    bpy.ops.render.render(write_still=True)
    img = helpers.read_rgba(out)[..., :3]
    assert img.std() > 0.02, img.std()  # the old bake: std 0.0014 (one direction of the sky)
    from kerr_addon.engine import api

    fate = api().render(inp.scene, inp.settings, aovs=("fate",)).aovs["fate"][16:-16, 16:-16]
    shadow = fate == 1
    assert 0.02 < shadow.mean() < 0.5, shadow.mean()  # the shadow, a few M across in a 30 M frame
    inner = shadow & np.roll(shadow, 1, 0) & np.roll(shadow, -1, 0) & np.roll(shadow, 1, 1) & np.roll(shadow, -1, 1)
    assert img[inner].max() < 0.02  # dark where the parallel rays fall in
    cam_bake = helpers.read_rgba(os.path.join(bake.bake_folder(scene), bake.CAMERA_NAME))[16:-16, 16:-16, :3]
    assert np.abs(img - cam_bake).mean() < 0.05 * cam_bake.mean() + 1e-3  # the frame is the camera bake inside its margin


def test_an_orthographic_camera_with_a_full_sky_bake_is_refused(hole_scene, helpers, tmp_path):
    scene = hole_scene
    out = _ortho_scene(scene, helpers, tmp_path)
    scene.kerr.bake_mode = "FULL_SKY"
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    status = bake.bake_status(scene, 1)
    assert not status.current and "orthographic" in status.message
    with pytest.raises(RuntimeError, match=r"Kerr: frame 1: camera 'Camera' is orthographic: .*set Bake Mode to Camera"):
        bpy.ops.render.render(write_still=True)
    assert not out.exists()
