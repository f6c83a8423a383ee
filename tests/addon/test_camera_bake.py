"""Camera mode: the bake traces the scene camera's own rays, and the world shows it to camera rays
(Cycles and EEVEE) and the small full sky to everything else."""

from __future__ import annotations

import os

import bpy
import numpy as np
import pytest
from mathutils import Euler, Vector

from kernels.projection import Projection
from kerr_addon import bake, bridge, panels, world
from kerr_addon.engine import api

CAM_W, CAM_H = 48, 24  # the render (and camera bake) size of these tests
SKY_W, SKY_H = 64, 32


@pytest.fixture
def camera_scene(hole_scene):
    k = hole_scene.kerr
    k.bake_mode = "CAMERA"
    k.sky_width, k.sky_height = SKY_W, SKY_H
    k.camera_margin = 2
    r = hole_scene.render
    r.resolution_x, r.resolution_y, r.resolution_percentage = CAM_W, CAM_H, 100
    return hole_scene


def blender_pixel_rays(cam, scene, w, h):
    """World directions through pixel centres (row 0 = top) from Blender's own camera frame
    (``Camera.view_frame``: corners with sensor fit, shift and aspect applied)."""
    tr, br, bl, tl = (Vector(c) for c in cam.data.view_frame(scene=scene))
    u = (np.arange(w) + 0.5) / w
    v = (np.arange(h) + 0.5) / h
    rot = np.array(cam.matrix_world.to_3x3().normalized())
    out = np.empty((h, w, 3))
    for j, vv in enumerate(v):
        left, right = np.array(tl.lerp(bl, vv)), np.array(tr.lerp(br, vv))
        for i, uu in enumerate(u):
            d = rot @ (left + (right - left) * uu)
            out[j, i] = d / np.linalg.norm(d)
    return out


@pytest.mark.parametrize("fit, shift, aspect", [("AUTO", (0.0, 0.0), (1, 1)), ("VERTICAL", (0.1, -0.15), (1, 1)),
                                                ("HORIZONTAL", (-0.05, 0.2), (2, 1))])  # fmt: skip
def test_camera_bake_traces_the_blender_cameras_rays(camera_scene, fit, shift, aspect):
    scene = camera_scene
    cam = scene.camera
    cam.data.lens, cam.data.sensor_fit = 30.0, fit
    cam.data.shift_x, cam.data.shift_y = shift
    scene.render.pixel_aspect_x, scene.render.pixel_aspect_y = aspect
    scene.render.resolution_percentage = 50  # the bake follows resolution × percentage
    cam.rotation_euler.rotate(Euler((0.05, -0.1, 0.2)))  # not aimed at the hole
    bpy.context.view_layer.update()
    inp = bridge.bake_input(scene, target="camera")
    s = inp.settings
    w, h, m = CAM_W // 2, CAM_H // 2, 2
    assert (s.width, s.height, s.margin, s.projection) == (w + 2 * m, h + 2 * m, m, "pinhole")
    x, y = np.meshgrid(np.arange(w) + 0.5 + m, np.arange(h) + 0.5 + m)
    looks = Projection.of(s).looks_at(np.stack([x.ravel(), y.ravel()], -1), api().resolve_variant("cpu", "float64"))
    world = looks @ np.array(inp.placement.frame_world).T
    np.testing.assert_allclose(world.reshape(h, w, 3), blender_pixel_rays(cam, scene, w, h), atol=2e-6)  # float32 matrices


def test_camera_mode_bakes_both_images_and_builds_the_mixed_world(camera_scene, helpers):
    scene = camera_scene
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    tree = scene.world.node_tree
    env, cam_img = tree.nodes[world.NODE_ENV].image, tree.nodes[world.NODE_CAMERA_IMAGE].image
    assert tuple(env.size) == (SKY_W, SKY_H) and tuple(cam_img.size) == (CAM_W + 4, CAM_H + 4)
    mix = tree.nodes[world.NODE_MIX]
    assert mix.inputs[0].links[0].from_socket.name == "Is Camera Ray"
    assert tree.nodes[world.NODE_CAMERA_MAPPING].inputs["Vector"].links[0].from_socket.name == "Window"
    folder = bake.bake_folder(scene)
    for name in (bake.CAMERA_NAME, bake.STILL_NAME):
        assert bake.baked_hash(os.path.join(folder, name)) is not None
    scene.kerr.bake_mode = "FULL_SKY"  # the old mode stays: back to one image, no camera nodes
    scene.kerr.bake_width, scene.kerr.bake_height = helpers.BAKE_W, helpers.BAKE_H
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    assert all(name not in tree.nodes for name in world.CAMERA_NODES)


def test_equirectangular_camera_gets_a_full_sky_bake(camera_scene):
    scene = camera_scene
    scene.camera.data.type, scene.camera.data.panorama_type = "PANO", "EQUIRECTANGULAR"
    job = bake.bake_still(scene)
    assert isinstance(job, bake.BakeJob) and job.inp.settings.projection == "equirect"
    assert (job.inp.settings.width, job.inp.settings.height) == (SKY_W, SKY_H)


@pytest.mark.parametrize("engine", ["CYCLES", panels.EEVEE])
def test_render_shows_the_camera_bake_to_camera_rays(camera_scene, helpers, tmp_path, engine):
    """The rendered frame is the camera bake's frame (inside its margin), pixel for pixel up to the
    renderer's own filtering; the low-resolution full sky, sampled instead, would differ."""
    scene = camera_scene
    scene.kerr.sky_source = "GRID"  # sharp lines: a sky texture of another density shows
    scene.camera.data.lens = 30.0
    scene.camera.data.shift_x = 0.05
    bpy.context.view_layer.update()
    job = bake.bake_still(scene)
    helpers.tiny_cycles(scene, CAM_W, CAM_H, samples=16)
    scene.cycles.filter_width = 0.01  # a pixel's rays hit its centre: no filter blur
    scene.render.filter_size = 0.0
    scene.render.engine = engine
    scene.render.filepath = str(tmp_path / "render.exr")
    bpy.ops.render.render(write_still=True)
    img = helpers.read_rgba(tmp_path / "render.exr")[..., :3]
    from scipy.ndimage import gaussian_filter

    full = helpers.read_rgba(job.camera.path)[..., :3]
    baked = full[2:-2, 2:-2]
    sky = helpers.read_rgba(job.sky.path)[..., :3]

    def err(sigma):  # EEVEE keeps a reconstruction filter of ≈ 0.7 px (measured) even at filter size 0
        blurred = np.stack([gaussian_filter(full[..., c], sigma) for c in range(3)], -1)[2:-2, 2:-2] if sigma else baked
        return np.abs(img - blurred).mean() / baked.mean()

    other = np.abs(baked - _sampled(sky, scene, job)).mean() / baked.mean()
    # Measured: Cycles 0.0012 unfiltered; EEVEE 0.011 against σ = 0.7 px; the full sky 0.55.
    assert min(err(0.0), err(0.7)) < 0.03 and other > 0.3, (err(0.0), err(0.7), other)


def _sampled(sky, scene, job):
    """The full-sky bake sampled along the camera's pixel rays (what a world without the camera
    image would show)."""
    dirs = blender_pixel_rays(scene.camera, scene, CAM_W, CAM_H)
    return bridge.sample_bake(sky, np.array(job.sky.inp.placement.mapping_rotation()), dirs)
