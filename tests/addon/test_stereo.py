"""Stereo: per-eye bakes through the compositor (kerr_addon/stereo.py) in a Cycles stereo render."""

from __future__ import annotations

import bpy
import numpy as np

from kerr_addon import bake, stereo
from kernels import render
from kernels.enums import Fate

W, H = 48, 24


def _stereo_frame(hole_scene, helpers, tmp_path):
    scene = hole_scene
    scene.kerr.bake_mode = "CAMERA"
    scene.kerr.sky_source = "GRID"
    scene.kerr.sky_width, scene.kerr.sky_height = 64, 32
    scene.render.use_multiview = True
    scene.render.views_format = "STEREO_3D"
    cam = scene.camera.data
    cam.lens = 18.0  # 90°: the image sides look 45° off the hole, where lensing parallax is a fraction of a pixel
    cam.stereo.convergence_mode = "PARALLEL"
    cam.stereo.interocular_distance = 2.0 * scene.kerr.units_per_m  # 2 M: pixels of disparity at 48 px
    helpers.tiny_cycles(scene, W, H, samples=4)
    scene.render.image_settings.views_format = "MULTIVIEW"
    bpy.context.view_layer.update()
    assert stereo.uses_stereo(scene)
    bake.bake_still(scene)  # the World keeps its mono bake (lighting, reflections; the render check wants it)
    path = stereo.bake_stereo(scene)
    scene.render.filepath = str(tmp_path / "frame.exr")
    bpy.ops.render.render(write_still=True)
    views = helpers.render_views(tmp_path / "frame.exr")
    assert set(views) == {"left", "right"}
    return scene, views, helpers.bake_views(path)


def test_cycles_stereo_views_show_each_eyes_bake(hole_scene, helpers, tmp_path):
    """Each view of a Cycles stereo frame is its own eye's background (film transparent over the
    compositor's per-view Image node), and the two differ."""
    _, views, baked = _stereo_frame(hole_scene, helpers, tmp_path)
    for eye in ("left", "right"):
        assert np.abs(views[eye][..., :3] - baked[eye][..., :3]).mean() < 0.02 * baked[eye][..., :3].mean()
    assert not np.allclose(views["left"], views["right"])


def test_cycles_stereo_frame_differs_on_the_disk_and_agrees_on_the_far_sky(hole_scene, helpers, tmp_path):
    """Each view is its eye's physical image pixel for pixel, on the disk and on the far sky, and
    the views differ on the disk. The far sky is not the same in both views, nor should it be: at
    r = 50 with IPD 2 M the sky 45° off the hole moves by its lensing parallax, 0.2 px here (its
    size and sign are checked against Schwarzschild's closed form in
    tests/kernels/test_stereo.py::test_far_sky_parallax_is_the_closed_form_lensing); the grid sky's
    one-pixel lines turn that into RGB differences as large as the disk's 1 px disparity, which
    is why this test compares with the eyes' images rather than the two views with each other."""
    scene, views, baked = _stereo_frame(hole_scene, helpers, tmp_path)
    inp = stereo.stereo_input(scene)
    fate = render(inp.scene, inp.settings, aovs=["fate"]).aovs["fate"]  # the mono camera's rays
    disk = fate == int(Fate.DISK)
    far = np.zeros_like(disk)
    far[:, :4] = far[:, -4:] = True  # the image's sides: sky far from the hole
    far &= fate == int(Fate.ESCAPED)
    assert disk.sum() > 20 and far.sum() > 20
    for eye in ("left", "right"):  # film transparent: nothing of the scene's own lies over the background
        for region in (disk, far):
            assert np.array_equal(views[eye][region], baked[eye][region])
    assert np.abs(views["left"][disk] - views["right"][disk]).mean() > 1e-3
