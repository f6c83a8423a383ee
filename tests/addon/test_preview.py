"""The viewport preview's logic without a GPU: view matrices → engine view → four-grid frame at the
view's resolution, and the camera preview that follows the timeline."""

from __future__ import annotations

import math

import bpy
import numpy as np
import pytest

from kerr_addon import bridge, handlers, preview
from kerr_addon.engine import api


def _wait_grids():
    assert preview.S.engine is not None
    assert preview.S.engine.builder.wait_idle(120.0)


def test_preview_is_inert_in_background_mode(addon):
    assert bpy.app.background
    assert preview.S.handle is None  # no draw handler without a window / GPU
    assert not bpy.app.timers.is_registered(preview._poll)
    assert addon.kerr_camera_preview is False
    assert preview.on_frame_change not in bpy.app.handlers.frame_change_post  # added only while it is used
    addon.kerr_camera_preview = True
    assert preview.on_frame_change in bpy.app.handlers.frame_change_post
    addon.kerr_camera_preview = False
    assert preview.on_frame_change not in bpy.app.handlers.frame_change_post


def test_view_of_the_scene_camera(hole_scene):
    scene = hole_scene
    cam = scene.camera
    w, h = 64, 36
    dg = bpy.context.evaluated_depsgraph_get()
    view = preview.view_of(scene, cam.matrix_world.inverted(), cam.calc_matrix_camera(dg, x=w, y=h), w, h)
    placement = bridge.place_camera(scene.kerr.black_hole.matrix_world, cam.matrix_world.translation, scene.kerr.units_per_m)
    assert (view.r, view.theta, view.phi) == pytest.approx((placement.r, placement.theta, placement.phi), abs=1e-5)
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = w, h, 100
    ref = bridge.camera_projection(cam, scene.render, placement, 0)  # the camera bake's projection (mathutils)
    np.testing.assert_allclose(view.look, ref["look"], atol=1e-5)
    assert view.fov_deg == pytest.approx(math.degrees(2.0 * math.atan(0.5 * ref["sensor_width_mm"] / ref["lens_mm"])), abs=1e-4)
    assert (view.width, view.height) == (w, h)


def test_update_draws_at_the_views_resolution(hole_scene):
    scene = hole_scene
    view = preview.camera_view(scene, width=48)
    assert (view.width, view.height) == (48, round(48 * scene.render.resolution_y / scene.render.resolution_x))
    first = preview.update(scene, view, wait=True)
    assert first is None and "first grid" in preview.S.message  # the grids are traced, not waited for
    _wait_grids()
    img = preview.update(scene, view)
    assert img.shape == (view.height, view.width, 4) and np.isfinite(img).all()
    assert img.min() >= 0.0 and img.max() <= 1.0
    # the camera is above the disk plane, looking at the hole: the disk's near side fills the lower part
    assert img[-view.height // 4 :, :, :3].mean() > 2.0 * img[: view.height // 4, :, :3].mean()
    assert preview.S.error is None
    # a parameter change makes a new engine (its grids are for other inputs); a move does not
    eng = preview.S.engine
    preview.update(scene, view.__class__(**{**view.__dict__, "r": view.r * 1.01}))
    assert preview.S.engine is eng
    scene.kerr.spin = 0.5
    preview.update(scene, view, wait=True)
    assert preview.S.engine is not eng


def test_camera_preview_follows_the_timeline(hole_scene):
    scene = hole_scene
    cam = scene.camera
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 96, 54, 50
    start = cam.location.copy()
    cam.keyframe_insert("location", frame=1)
    cam.location = start * 0.8
    cam.keyframe_insert("location", frame=10)
    scene.kerr_camera_preview = True
    scene.frame_set(1)
    preview.engine_for(scene, preview.camera_view(scene), wait=True)
    scene.frame_set(1)
    _wait_grids()
    scene.frame_set(1)
    img = bpy.data.images[preview.CAMERA_IMAGE]
    assert tuple(img.size) == (48, 27)  # the render's size × percentage
    a = np.array(img.pixels[:])
    scene.frame_set(10)
    _wait_grids()
    scene.frame_set(10)
    b = np.array(img.pixels[:])
    assert np.isfinite(b).all() and np.abs(a - b).mean() > 1e-3  # the camera moved in: another image
    handlers.R.active = True  # a render is running: its frames are baked, not previewed
    try:
        scene.frame_set(1)
        assert np.array_equal(np.array(img.pixels[:]), b)
    finally:
        handlers.R.active = False


def test_preview_errors_are_kept_for_display(hole_scene):
    scene = hole_scene
    view = preview.camera_view(scene, width=32)
    scene.kerr.disk_inner_isco = False
    scene.kerr.disk_r_in = 100.0  # r_in > r_out
    assert preview.update(scene, view) is None and "r_in" in preview.S.error
    with pytest.raises(api().ValidationError):
        preview.preview_input(scene, scene.camera.matrix_world.translation)
    scene.kerr.disk_r_in = 6.0
    inside = view.__class__(**{**view.__dict__, "r": 1.0})  # inside the horizon
    preview.update(scene, inside, wait=True)
    assert "horizon" in preview.S.error
