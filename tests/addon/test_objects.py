"""Scene objects lensed by the hole in Cycles (kerr_addon/objects.py, docs/OBJECTS.md).

- Cycles' image of an emissive ball behind the hole (a = 0: its Einstein ring), rendered through
  the custom camera, equals the engine's own object mask pixel for pixel (up to Cycles' sampling
  of edge pixels), and the shadow holds none of it;
- the render puts the camera's lens, the film and the compositor back as they were;
- an object inside the horizon stops the render with its name;
- a Bake on Render sequence with a moving object: each frame shows the object where that frame's
  object pass puts it, the sky bakes stay the frames' own (objects are not in the sky's hash);
- EEVEE (no custom camera): objects are not lensed, and the engine's mask hides the ball's
  pixels inside the shadow.
"""

from __future__ import annotations

import math
import os

import bpy
import numpy as np
import pytest

from kerr_addon import objects, panels, presets

W, H = 48, 36
GREEN = 10.0  # the ball's emission strength: its pixels read G = 10 × coverage


# Cycles' custom camera (the OSL camera the lensed objects are drawn through) is Blender 4.5+, and
# drew no object under 5.0.x (objects.LENS_DRAWS_NOTHING); there the add-on masks objects with the
# engine's mask instead (and says so: the last test).
LENSES = bpy.app.version >= (4, 5, 0) and not objects.lens_draws_nothing(bpy.app.version)
needs_custom_camera = pytest.mark.skipif(not LENSES, reason="Cycles' custom camera: Blender 4.5+ but 5.0.x")


@pytest.fixture
def ring_scene(hole_scene, helpers):
    """a = 0, no disk, a black sky, the camera 50 M out looking at the hole, a green emissive ball
    of radius 3 M 20 M behind the hole; Cycles on the CPU with a box filter of one pixel."""
    scene = hole_scene
    k = scene.kerr
    k.spin, k.disk_enabled, k.sky_source = 0.0, False, "BLACK"
    k.bake_mode, k.units_per_m, k.camera_margin, k.samples = "CAMERA", 1.0, 2, 16
    cam = scene.camera
    cam.data.lens = 50.0
    presets.place_scene_camera(scene, 50.0, 0.45 * math.pi, 0.0)
    bpy.context.view_layer.update()
    u = np.array(cam.location) / np.linalg.norm(cam.location)
    bpy.ops.mesh.primitive_uv_sphere_add(segments=64, ring_count=32, radius=3.0, location=tuple(-20.0 * u))
    ball = bpy.context.object
    ball.name = "Ball"
    mat = bpy.data.materials.new("Green")
    ball.data.materials.append(mat)
    if mat.node_tree is None:  # Blender < 5.0: a new material has no nodes until asked
        mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.remove(nt.nodes["Principled BSDF"])
    em = nt.nodes.new("ShaderNodeEmission")
    em.inputs[0].default_value, em.inputs[1].default_value = (0.0, 1.0, 0.0, 1.0), GREEN
    nt.links.new(em.outputs[0], nt.nodes["Material Output"].inputs[0])
    helpers.tiny_cycles(scene, W, H, samples=64)
    scene.cycles.pixel_filter_type, scene.cycles.filter_width = "BOX", 1.0
    scene.render.image_settings.color_depth = "32"
    k.bake_on_render = True
    return scene


def shadow_mask(scene) -> np.ndarray:
    """Pixels whose centre ray lies inside the Schwarzschild shadow (Synge's angle), from the
    camera's own pinhole geometry (the camera looks straight at the hole)."""
    r0 = 50.0
    alpha = math.asin(3.0 * math.sqrt(3.0) * math.sqrt(1.0 - 2.0 / r0) / r0)
    t = 0.5 * scene.camera.data.sensor_width / scene.camera.data.lens
    x = (2.0 * (np.arange(W) + 0.5) / W - 1.0) * t
    y = (1.0 - 2.0 * (np.arange(H) + 0.5) / H) * t * H / W
    X, Y = np.meshgrid(x, y)
    return np.arctan(np.hypot(X, Y)) < alpha


@needs_custom_camera
def test_cycles_image_of_the_lensed_ball_equals_the_engines_mask(ring_scene, helpers, tmp_path):
    scene = ring_scene
    assert objects.mode(scene) == "lensed"
    scene.render.filepath = str(tmp_path / "still.exr")
    bpy.ops.render.render(write_still=True)
    img = helpers.read_rgba(tmp_path / "still.exr")
    mask = helpers.read_rgba(objects.map_paths(scene)["mask"])[..., 1]  # the engine's HIT fraction per pixel
    g = img[..., 1] / GREEN
    assert (mask == 1.0).sum() > 100 and (mask == 0.0).sum() > 100
    whole = (mask == 0.0) | (mask == 1.0)
    # Pixels wholly on or off the ring: Cycles agrees exactly up to float rounding of the emission.
    assert np.abs(g[whole] - mask[whole]).max() < 1e-3
    # Edge pixels: Cycles' 64 samples against the engine's 4×4 sub-samples (binomial noise ≈ 0.06).
    assert np.abs(g - mask).max() < 0.35 and np.abs(g[~whole] - mask[~whole]).mean() < 0.1
    inside = shadow_mask(scene)
    assert inside.sum() > 12 and g[inside].max() < 1e-3  # no object pixel inside the shadow
    # The render is over: the camera's lens, its clipping and the film are the user's again.
    cam = scene.camera.data
    assert cam.type == "PERSP" and objects.LENS_KEY not in cam and cam.clip_start == pytest.approx(0.1)
    assert not scene.render.film_transparent and objects.SCENE_KEY not in scene


def test_an_object_inside_the_horizon_stops_the_render_naming_it(ring_scene, tmp_path):
    scene = ring_scene
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=tuple(scene.kerr.black_hole.location))
    bpy.context.object.name = "Probe"
    scene.frame_start = scene.frame_end = 1
    scene.render.filepath = str(tmp_path / "frame_")
    with pytest.raises(RuntimeError, match=r"object 'Probe' reaches inside the horizon"):
        bpy.ops.render.render(animation=True)
    assert not (tmp_path / "frame_0001.exr").exists()
    assert scene.camera.data.type == "PERSP"


@needs_custom_camera
def test_bake_on_render_sequence_follows_a_moving_object(ring_scene, helpers, tmp_path, capfd):
    scene = ring_scene
    ball = bpy.data.objects["Ball"]
    start = np.array(ball.location)
    side = np.cross(start, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    for frame, shift in ((1, 0.0), (2, 4.0)):  # the ball slides out of line: the ring breaks into arcs
        ball.location = tuple(start + shift * side)
        ball.keyframe_insert("location", frame=frame)
    scene.frame_start, scene.frame_end = 1, 2
    scene.render.filepath = str(tmp_path / "frame_")
    bpy.ops.render.render(animation=True)
    err = capfd.readouterr().err
    assert "frame 1: objects lensed" in err and "frame 2: objects lensed" in err
    frames = [helpers.read_rgba(tmp_path / f"frame_{f:04d}.exr")[..., 1] / GREEN for f in (1, 2)]
    assert np.abs(frames[0] - frames[1]).max() > 0.9  # the object moved in the image
    for f, g in zip((1, 2), frames):  # each frame is its own object pass: re-run it at that frame
        scene.frame_set(f)
        mask = objects.object_pass(scene, bpy.context.evaluated_depsgraph_get())["maps"].hit
        whole = (mask == 0.0) | (mask == 1.0)
        assert np.abs(g[whole] - mask[whole]).max() < 1e-3, f
    # Only the object moved: a second render reuses both frames' sky bakes.
    bpy.ops.render.render(animation=True)
    err = capfd.readouterr().err
    assert "frame 1: camera view and sky reused" in err and "frame 2: camera view and sky reused" in err  # camera mode


@pytest.mark.xfail(bpy.app.version < (4, 5, 0), strict=True,
                   reason="pip bpy 4.2.0's EEVEE Next renders the side ball dark here (its hidden ball does stay hidden): not investigated")
def test_eevee_hides_the_unlensed_ball_behind_the_shadow(ring_scene, helpers, tmp_path):
    scene = ring_scene
    ball = bpy.data.objects["Ball"]
    side = ball.copy()  # a second ball 12° off the axis, clear of the shadow
    scene.collection.objects.link(side)
    u = np.array(scene.camera.location) / np.linalg.norm(scene.camera.location)
    across = np.cross(u, [0.0, 0.0, 1.0])
    side.location = tuple(np.array(ball.location) + 15.0 * across / np.linalg.norm(across))
    scene.render.engine = panels.EEVEE
    assert objects.mode(scene) == "masked"
    assert any("not lensed" in line for line in objects.describe(scene))
    scene.render.filepath = str(tmp_path / "eevee.exr")
    bpy.ops.render.render(write_still=True)
    g = helpers.read_rgba(tmp_path / "eevee.exr")[..., 1] / GREEN
    inside = shadow_mask(scene)
    # Unlensed, the ball behind the hole (4.9° across) would sit inside the shadow (11.7° across):
    # the engine's mask hides it there; the side ball, whose pixels' rays can reach objects, shows.
    assert g[inside].max() < 1e-3
    assert (g > 0.9).sum() > 10
    assert scene.camera.data.type == "PERSP" and not scene.render.film_transparent


@needs_custom_camera
def test_stereo_views_each_show_the_lensed_ball(ring_scene, helpers, tmp_path):
    """Stereo (docs/OBJECTS.md): the per-eye backgrounds of kerr_addon/stereo.py and one object
    pass from the mono camera, moved to each eye by Cycles; both views show the ring."""
    scene = ring_scene
    scene.render.use_multiview, scene.render.views_format = True, "STEREO_3D"
    scene.camera.data.stereo.convergence_mode = "PARALLEL"
    scene.camera.data.stereo.interocular_distance = 0.2
    scene.render.image_settings.views_format = "MULTIVIEW"
    scene.render.filepath = str(tmp_path / "stereo.exr")
    bpy.ops.render.render(write_still=True)
    views = helpers.render_views(tmp_path / "stereo.exr")
    assert set(views) == {"left", "right"}
    mask = helpers.read_rgba(objects.map_paths(scene)["mask"])[..., 1]
    for eye, img in views.items():
        g = img[..., 1] / GREEN
        assert (g > 0.5).sum() > 0.8 * (mask > 0.5).sum(), eye
        assert g[shadow_mask(scene)].max() < 1e-3, eye
    assert scene.camera.data.type == "PERSP"


def test_the_panel_says_what_is_lensed_and_what_is_not(ring_scene):
    scene = ring_scene
    lines = objects.describe(scene)
    if not LENSES:
        assert objects.mode(scene) == "masked"
        why = "has no Cycles custom camera (4.5+)" if bpy.app.version < (4, 5, 0) else "custom camera drew no object"
        assert lines[0].startswith(f"Objects: not lensed: Blender {bpy.app.version_string}") and why in lines[0], lines[0]
        return
    assert lines[0] == "Objects: 1 lensed by the hole (Cycles custom camera)"
    bpy.ops.object.volume_add(location=(0.0, 30.0, 0.0))
    bpy.context.object.name = "Fog"
    assert objects.not_lensed(scene) == ["Fog"]
    assert any("Not lensed (no triangles): Fog" in line for line in objects.describe(scene))
    scene.cycles.device = "GPU"
    prefs = bpy.context.preferences.addons["cycles"].preferences
    if prefs.compute_device_type != "OPTIX":
        assert objects.mode(scene) == "masked" and "not lensed" in objects.describe(scene)[0]
    scene.cycles.device = "CPU"
    scene.kerr.bake_mode = "FULL_SKY"
    assert objects.mode(scene) is None and "Camera bake mode only" in objects.describe(scene)[0]
    scene.kerr.objects_enabled = False
    assert objects.describe(scene) == ["Objects: not lensed (off)"]


def test_the_custom_camera_is_masked_on_5_0_only():
    """The versions whose lens drew no object (pip bpy 5.0.1) are 5.0.x, and only they."""
    for version, broken in (((4, 5, 3), False), ((5, 0, 0), True), ((5, 0, 1), True), ((5, 0, 9), True), ((5, 1, 0), False), ((5, 3, 0), False)):
        assert objects.lens_draws_nothing(version) is broken, version
