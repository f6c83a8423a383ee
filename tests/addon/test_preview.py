"""The viewport preview's logic without a GPU: view matrix → camera (r, θ, φ) → low-res render → resampling."""

from __future__ import annotations

import math

import bpy
import numpy as np
import pytest
from mathutils import Matrix

from kerr_addon import bridge, preview


def _srgb(x):
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def test_preview_is_inert_in_background_mode(addon):
    assert bpy.app.background
    assert preview.S.handle is None  # no draw handler without a window / GPU
    assert not bpy.app.timers.is_registered(preview._poll)


def test_view_to_preview_image(hole_scene):
    scene = hole_scene
    k = scene.kerr
    k.sky_source = "BLACK"
    k.preview_width = 64
    cam = scene.camera
    w, h = 33, 19  # odd: the centre pixel's ray is the view axis
    view = cam.matrix_world.inverted()  # a 3D view looking through the scene camera
    proj = cam.calc_matrix_camera(bpy.context.evaluated_depsgraph_get(), x=w, y=h)
    position = preview.view_position(view)
    assert (position - cam.matrix_world.translation).length < 1e-5

    inp = preview.preview_input(scene, position)
    assert (inp.placement.r, inp.placement.theta, inp.placement.phi) == pytest.approx((50.0, 0.45 * math.pi, 0.0), abs=1e-4)
    s = inp.settings
    assert (s.width, s.height, s.precision, s.tolerance) == (64, 32, "float32", None)
    assert inp.params["settings"]["width"] == 64  # the key describes what is rendered

    job = preview._PreviewJob(inp, "", "")
    job.run()  # what the worker thread runs
    assert job.error is None and job.done
    pixels = job.pixels
    assert pixels.shape == (32, 64, 4) and np.isfinite(pixels).all()

    # the timer hands the finished job to the draw state
    preview.S.job, preview.S.job_position, preview.S.job_key = job, position.copy(), preview.parameters_key(inp)
    assert preview._poll() is None
    assert preview.S.bake_pixels is pixels and preview.S.job is None
    rotation = preview.S.rotation
    np.testing.assert_allclose(rotation, np.array(inp.placement.mapping_rotation()))

    inv = np.array((proj @ view).inverted())
    img = preview.preview_image(pixels, rotation, inv, w, h)
    assert img.shape == (h, w, 4) and img.min() >= 0.0 and img.max() <= 1.0
    # the view axis looks at the hole: the bake's centre pixel (its "forward")
    # (exactly on a pixel corner of the bake: any of the four pixels around it, by round-off)
    centre = img[h // 2, w // 2, :3]
    around = _srgb(pixels[15:17, 31:33, :3]).reshape(-1, 3)
    assert np.abs(around - centre).max(axis=-1).min() < 1e-6, (centre, around)
    # the camera is above the disk plane: the near side of the disk fills the lower part of the view
    assert img[-4:, :, :3].mean() > 2.0 * img[:4, :, :3].mean()

    # rotating the view in place reuses the bake; moving it or changing a parameter does not
    assert not preview.needs_update(scene, position)
    turned = (Matrix.Rotation(0.2, 4, "Y") @ view)
    assert (preview.view_position(turned) - position).length < 1e-5
    assert not preview.needs_update(scene, preview.view_position(turned))
    moved = position.copy()
    moved.x += 0.01
    assert preview.needs_update(scene, moved)
    k.spin = 0.5
    assert preview.needs_update(scene, position)
    k.spin = 0.999
    k.disk_exposure = 1.0
    assert preview.needs_update(scene, position)


def test_preview_errors_are_kept_for_display(hole_scene):
    scene = hole_scene
    scene.kerr.disk_inner_isco = False
    scene.kerr.disk_r_in = 100.0  # r_in > r_out
    preview._start_job(scene, scene.camera.matrix_world.translation.copy())
    assert preview.S.job is None and "r_in" in preview.S.error
    with pytest.raises(bridge.engine().ValidationError):
        preview.preview_input(scene, scene.camera.matrix_world.translation)
