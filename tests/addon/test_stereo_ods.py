"""ODS in Blender: an equirectangular camera with spherical stereo bakes each eye's 360° image with
the engine's ODS (kerr_addon/stereo.py) and a Cycles stereo render shows it per view."""

from __future__ import annotations

import math

import bpy
import numpy as np
import pytest

from kerr_addon import bake, bridge, presets, stereo

W, H = 128, 64  # 2.8° a pixel: the shadow seen from r = 20 M is ~10 px across
R_CAM, THETA = 20.0, 0.45 * math.pi
YAW = math.radians(60.0)  # the camera turned left about world +Z: the hole lies 60° to its right


def _ods_scene(scene, helpers):
    k = scene.kerr
    k.sky_source = "GRID"
    k.spin, k.disk_enabled = 0.0, False  # a shadow symmetric about the hole's direction, not covered by a disk
    k.bake_width, k.bake_height = 64, 32
    scene.render.use_multiview = True
    scene.render.views_format = "STEREO_3D"
    presets.place_scene_camera(scene, R_CAM, THETA, 0.0)
    cam = scene.camera
    cam.data.type = "PANO"
    cam.data.panorama_type = "EQUIRECTANGULAR"
    st = cam.data.stereo
    st.use_spherical_stereo = True
    st.interocular_distance = 2.0 * k.units_per_m  # 2 M
    st.convergence_mode = "OFFAXIS"  # ODS converges at D unless parallel (Cycles)
    st.convergence_distance = 30.0 * k.units_per_m
    st.use_pole_merge = True  # 60°..75°
    # level (no pitch), its view centre turned by YAW to the left of the hole's direction
    to_hole = k.black_hole.matrix_world.translation - cam.matrix_world.translation
    cam.rotation_mode = "XYZ"
    cam.rotation_euler = (0.5 * math.pi, 0.0, math.atan2(to_hole.y, to_hole.x) - 0.5 * math.pi + YAW)
    helpers.tiny_cycles(scene, W, H, samples=1)
    scene.world.cycles.sampling_method = "NONE"  # film transparent: the world is not seen
    scene.render.image_settings.views_format = "MULTIVIEW"
    bpy.context.view_layer.update()
    return scene


def _marker(scene, radius_m):
    """An emissive green sphere at the hole: Cycles' own projection of the hole's direction."""
    bpy.ops.mesh.primitive_uv_sphere_add(radius=radius_m * scene.kerr.units_per_m, location=scene.kerr.black_hole.location)
    mat = bpy.data.materials.new("marker")
    mat.use_nodes = True
    nodes = mat.node_tree.nodes
    nodes.clear()
    em = nodes.new("ShaderNodeEmission")
    em.inputs["Color"].default_value = (0.0, 1.0, 0.0, 1.0)
    out = nodes.new("ShaderNodeOutputMaterial")
    mat.node_tree.links.new(em.outputs[0], out.inputs[0])
    bpy.context.object.data.materials.append(mat)


def _centroid(weight):
    j, i = np.nonzero(weight > 0)
    w = weight[j, i]
    return np.array([np.sum(w * i), np.sum(w * j)]) / np.sum(w)


def test_cycles_ods_views_are_each_eyes_ods_image_in_the_cameras_orientation(hole_scene, helpers, tmp_path):
    scene = _ods_scene(hole_scene, helpers)
    spec = stereo.eyes_frame(scene)
    assert spec.mode == "ods" and spec.inp.settings.projection == "equirect" and (spec.inp.settings.width, spec.inp.settings.height) == (W, H)
    assert spec.stereo.convergence_mode == "off-axis" and spec.stereo.pole_merge_to == pytest.approx(math.radians(75.0))
    # world +Z in the camera's ZAMO frame (forward −e_r, right e_φ, up −e_θ): (−cos θ, 0, sin θ)
    np.testing.assert_allclose(spec.stereo.up, (-math.cos(THETA), 0.0, math.sin(THETA)), atol=1e-6)
    assert "ODS" in stereo.describe(scene)
    bake.bake_still(scene)  # the World's mono full sky (lighting; the render checks it is current)
    baked = helpers.bake_views(stereo.bake_stereo(scene))
    _marker(scene, 4.0)
    scene.render.filepath = str(tmp_path / "ods.exr")
    bpy.ops.render.render(write_still=True)
    views = helpers.render_views(tmp_path / "ods.exr")
    assert set(views) == {"left", "right"}
    shadow = {eye: np.all(baked[eye][..., :3] == 0.0, -1) for eye in baked}  # no disk: the shadow is black
    for eye in ("left", "right"):
        changed = np.abs(views[eye][..., :3] - baked[eye][..., :3]).max(-1) > 0.0
        assert 10 < changed.sum() < shadow[eye].sum()  # the sphere (inside the shadow); elsewhere the view is the eye's bake
        # Cycles' own sphere at the hole lies on the centre of the ODS image's shadow (a = 0: symmetric about
        # the hole's direction): the eye images are in the orientation Cycles renders the camera with
        np.testing.assert_allclose(_centroid(changed.astype(float)), _centroid(shadow[eye].astype(float)), atol=0.75)
    i, j = _centroid(shadow["left"].astype(float))  # 60° right of the view's centre, 9° below the horizon
    assert (i, j) == (pytest.approx(W * (0.5 + YAW / (2 * math.pi)), abs=1.0), pytest.approx(H * (0.5 + (0.5 - THETA / math.pi)), abs=1.0))
    # pole merge: above 75° altitude both eyes sit at the camera (rows are altitude: the camera is level)
    altitude = 90.0 - 180.0 * (np.arange(H) + 0.5) / H
    merged, apart = np.abs(altitude) > 75.0, np.abs(altitude) < 30.0
    np.testing.assert_allclose(baked["left"][merged], baked["right"][merged], atol=1e-3)
    assert np.abs(baked["left"][apart] - baked["right"][apart]).max() > 0.05


def test_ods_refuses_a_partial_equirect_range(hole_scene, helpers):
    scene = _ods_scene(hole_scene, helpers)
    scene.camera.data.latitude_min = -1.0
    with pytest.raises(bridge.PlacementError, match="full latitude/longitude range"):
        stereo.bake_stereo(scene)
