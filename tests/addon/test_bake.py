"""Baking: node tree, image size, cancellation, error reports, Cycles render, animation."""

from __future__ import annotations

import math
import os
import time

import bpy
import numpy as np
import pytest
from mathutils import Matrix, Vector

from kerr_addon import bake, bridge, handlers, panels, presets, world
from kerr_addon.engine import api


def test_add_black_hole_builds_the_world_node_tree(hole_scene):
    scene = hole_scene
    hole = scene.kerr.black_hole
    assert hole is not None and hole.type == "EMPTY" and scene.camera is not None
    tree = scene.world.node_tree
    env, mapping = tree.nodes[world.NODE_ENV], tree.nodes[world.NODE_MAPPING]
    assert env.bl_idname == "ShaderNodeTexEnvironment" and env.image is not None
    assert mapping.vector_type == "VECTOR"

    def source(socket):
        (link,) = socket.links
        return link.from_node

    assert source(env.inputs["Vector"]) == mapping
    assert source(mapping.inputs["Vector"]).bl_idname == "ShaderNodeTexCoord"
    background = env.outputs["Color"].links[0].to_node
    assert background.bl_idname == "ShaderNodeBackground"
    output = background.outputs["Background"].links[0].to_node
    assert output.bl_idname == "ShaderNodeOutputWorld" and output.is_active_output
    world.world_nodes(scene)  # idempotent: no duplicate nodes
    assert len([n for n in tree.nodes if n.bl_idname == "ShaderNodeTexEnvironment"]) == 1


def test_bake_operator_yields_an_image_of_the_requested_size(hole_scene, helpers):
    h = helpers
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    img = hole_scene.world.node_tree.nodes[world.NODE_ENV].image
    assert tuple(img.size) == (h.BAKE_W, h.BAKE_H) and img.source == "FILE"
    path = bpy.path.abspath(img.filepath)
    assert h.read_rgba(path).shape == (h.BAKE_H, h.BAKE_W, 4)
    job = bake.prepare(hole_scene, path)
    assert bake.baked_hash(path) == job.content_hash


def test_cancelled_bake_keeps_the_previous_texture(hole_scene, helpers):
    h = helpers
    first = bake.bake_still(hole_scene)
    before = (h.read_rgba(first.path), os.stat(first.path).st_mtime_ns)
    hole_scene.kerr.spin = 0.5
    job = bake.prepare(hole_scene, first.path)
    job.cancel()  # the progress callback now answers False: the engine raises RenderCancelled
    with pytest.raises(api().RenderCancelled):
        bake.run_frame(job, 1)
    assert os.stat(first.path).st_mtime_ns == before[1]
    np.testing.assert_array_equal(h.read_rgba(first.path), before[0])


def test_modal_job_runs_in_a_thread_and_reports_progress(hole_scene, helpers):
    h = helpers
    path = os.path.join(bake.bake_folder(hole_scene), bake.STILL_NAME)
    job = bake.prepare(hole_scene, path)
    job.start()
    job.join()
    assert job.done and job.error is None and job.fraction == 1.0
    world.apply_still(hole_scene, job)
    assert tuple(hole_scene.world.node_tree.nodes[world.NODE_ENV].image.size) == (h.BAKE_W, h.BAKE_H)


@pytest.mark.parametrize(
    "setup, message",
    [
        (lambda k, s: (setattr(k, "disk_inner_isco", False), setattr(k, "disk_r_in", 50.0)), "r_in"),
        (lambda k, s: setattr(k, "units_per_m", 0.2), "inside the disk"),
        (lambda k, s: (setattr(k, "sky_source", "IMAGE"), setattr(k, "sky_image", "/nonexistent/sky.exr")), "sky"),
        (lambda k, s: setattr(s, "camera", None), "camera"),
        (lambda k, s: setattr(k, "black_hole", None), "black hole"),
    ],
    ids=["r_in>r_out", "camera-in-disk", "missing-sky", "no-camera", "no-hole"],
)
def test_invalid_parameters_are_reported_not_raised(hole_scene, helpers, setup, message):
    h = helpers
    scene = hole_scene
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    img = scene.world.node_tree.nodes[world.NODE_ENV].image
    previous = h.read_rgba(bpy.path.abspath(img.filepath))
    if message == "inside the disk":  # camera on the equator at r = 25 M, inside the 6..40 M disk
        presets.place_scene_camera(scene, 5.0 / 0.2 * 1.0, 0.5 * math.pi, 0.0)
    setup(scene.kerr, scene)
    # bpy.ops turns an operator's ERROR report into RuntimeError for scripts; in the UI it is
    # a message in the status bar. Either way the operator returned CANCELLED after reporting.
    with pytest.raises(RuntimeError, match=f"(?i)Kerr: .*{message}"):
        bpy.ops.kerr.bake_sky()
    np.testing.assert_array_equal(h.read_rgba(bpy.path.abspath(img.filepath)), previous)


@pytest.mark.parametrize("engine", ["CYCLES", panels.EEVEE])
def test_render_looking_at_the_hole_has_a_dark_centre_and_bright_disk(hole_scene, helpers, tmp_path, engine):
    h = helpers
    scene = hole_scene
    assert bpy.ops.kerr.apply_preset(preset="schwarzschild") == {"FINISHED"}  # disk from 6 M: open shadow
    scene.kerr.sky_source = "BLACK"
    scene.kerr.bake_width, scene.kerr.bake_height = 256, 128
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    scene.camera.data.lens = 50.0
    h.tiny_cycles(scene, 64, 32, samples=4)
    scene.render.engine = engine  # the world node tree is engine-independent
    scene.render.filepath = str(tmp_path / "render.exr")
    bpy.ops.render.render(write_still=True)
    img = h.read_rgba(tmp_path / "render.exr")[..., :3].mean(axis=-1)
    # Shadow radius ≈ √27 M / 50 M ≈ 6° ≈ 10 px at 50 mm; the disk in front covers its lower
    # part, so its visible centre sits a few pixels above the image centre.
    centre = img[10:15, 28:36].mean()
    ring = np.concatenate([img[:4].ravel(), img[20:].ravel()])  # lensed far side above, near side below
    assert centre < 0.02
    assert ring.max() > 0.3 and np.percentile(ring, 75) > 10 * max(centre, 1e-3)


def test_world_mapping_points_the_bake_centre_at_the_hole(hole_scene):
    """The world direction from the camera to the hole maps onto the bake's centre pixel."""
    scene = hole_scene
    hole = scene.kerr.black_hole
    hole.rotation_euler = (0.3, -0.7, 1.1)  # an arbitrarily oriented spin axis
    hole.location = (1.0, -2.0, 0.5)
    bpy.context.view_layer.update()
    inp = bridge.bake_input(scene)
    rot = np.array(inp.placement.mapping_rotation())
    cam = scene.camera.matrix_world.translation
    to_hole = np.array(hole.matrix_world.translation - cam)
    spin_axis = np.array(hole.matrix_world.to_3x3().normalized() @ Vector((0, 0, 1)))
    bake_img = np.zeros((9, 17, 1))
    bake_img[4, 8] = 1.0  # centre pixel = forward
    bake_img[0, :] = 2.0  # top row = up (towards the spin axis' north)
    assert bridge.sample_bake(bake_img, rot, to_hole / np.linalg.norm(to_hole))[0] == 1.0
    assert bridge.sample_bake(bake_img, rot, spin_axis)[0] == 2.0  # up is the pole θ = 0 ... within a row
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-6)
    assert np.linalg.det(rot) == pytest.approx(1.0, abs=1e-6)


def test_camera_placement_round_trip(hole_scene):
    m = Matrix.Translation((0.5, 1.0, -2.0)) @ Matrix.Rotation(0.4, 4, Vector((1, 2, 3)).normalized())
    for r, theta, phi in ((50.0, 0.45 * math.pi, 0.3), (7.0, 2.5, -2.0), (300.0, 0.1, 3.0)):
        pos = presets.camera_location(m, 0.1, r, theta, phi)
        p = bridge.place_camera(m, pos, 0.1)
        assert (p.r, p.theta, p.phi) == pytest.approx((r, theta, phi), rel=1e-5)


def test_presets_set_the_scene(hole_scene):
    scene = hole_scene
    assert bpy.ops.kerr.apply_preset(preset="schwarzschild") == {"FINISHED"}
    inp = bridge.bake_input(scene)
    assert inp.scene.spin == 0.0 and inp.scene.camera.r == pytest.approx(50.0, rel=1e-5)
    assert inp.scene.camera.theta == pytest.approx(0.45 * math.pi, rel=1e-5)
    assert bpy.ops.kerr.apply_preset(preset="thesis") == {"FINISHED"}
    assert scene.kerr.spin == pytest.approx(0.999)


def _keyframe_spin(scene):
    scene.frame_start, scene.frame_end = 1, 3
    for frame, a in ((1, 0.0), (3, 0.99)):
        scene.kerr.spin = a
        scene.keyframe_insert("kerr.spin", frame=frame)


def test_keyframed_spin_gives_different_bakes_on_different_frames(hole_scene, helpers):
    h = helpers
    scene = hole_scene
    _keyframe_spin(scene)
    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}
    paths = [bake.sequence_path(scene, f) for f in (1, 2, 3)]
    images = [h.read_rgba(p) for p in paths]
    hashes = {bake.baked_hash(p) for p in paths}
    assert len(hashes) == 3
    assert np.abs(images[0] - images[2]).max() > 0.1
    env = scene.world.node_tree.nodes[world.NODE_ENV]
    assert env.image.source == "SEQUENCE" and env.image_user.frame_duration == 3
    # interrupted bake: delete one frame; the rerun re-bakes only that one
    mtimes = [os.stat(p).st_mtime_ns for p in paths]
    os.remove(paths[1])
    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}
    assert [os.stat(p).st_mtime_ns for p in (paths[0], paths[2])] == [mtimes[0], mtimes[2]]
    assert bake.baked_hash(paths[1]) in hashes


def test_background_render_of_three_frames_bakes_and_resumes(hole_scene, helpers, tmp_path, capfd):
    h = helpers
    """`blender -b file.blend -a` path: bake on render, then a rerun reuses every bake."""
    scene = hole_scene
    _keyframe_spin(scene)
    scene.kerr.bake_on_render = True
    h.tiny_cycles(scene, 16, 8, samples=1)
    scene.render.filepath = str(tmp_path / "out" / "frame_")
    bpy.ops.render.render(animation=True)
    paths = [bake.sequence_path(scene, f) for f in (1, 2, 3)]
    skies = [h.read_rgba(p) for p in paths]
    assert all(np.abs(skies[i] - skies[j]).max() > 0.01 for i, j in ((0, 1), (1, 2), (0, 2)))
    first = [h.read_rgba(tmp_path / "out" / f"frame_{f:04d}.exr") for f in (1, 2, 3)]
    mtimes = [os.stat(p).st_mtime_ns for p in paths]
    capfd.readouterr()
    bpy.ops.render.render(animation=True)
    log = capfd.readouterr().err
    assert log.count("sky reused") == 3 and "sky baked" not in log
    assert [os.stat(p).st_mtime_ns for p in paths] == mtimes
    again = [h.read_rgba(tmp_path / "out" / f"frame_{f:04d}.exr") for f in (1, 2, 3)]
    for a, b in zip(first, again):  # each frame rendered with its own (current) sky both times
        np.testing.assert_array_equal(a, b)
    assert not handlers.R.active


def test_bake_animation_on_timer_ticks_makes_the_synchronous_frames(hole_scene, helpers):
    """What the modal Bake Animation does on each timer tick (kerr_addon/operators.py): its job
    evaluates the next frame on the main thread and bakes it on a worker thread; the frames, the
    world's keyed rotation and the current frame afterwards are those of the synchronous bake."""
    scene = hole_scene
    scene.frame_start, scene.frame_end, scene.frame_current = 1, 2, 2
    for frame, spin in ((1, 0.5), (2, 0.9)):
        scene.kerr.spin = spin
        scene.keyframe_insert("kerr.spin", frame=frame)
    job = bake.ExactSequence(scene=scene, frame_start=1, frame_end=2)
    job.start()
    while not job.done:
        job.poll()
        time.sleep(0.02)
    job.raise_error()
    job.finish(scene)
    assert scene.frame_current == 2 and job.baked == 2 and job.fraction == 1.0
    paths = [bake.sequence_path(scene, f) for f in (1, 2)]
    ticked = [helpers.read_rgba(p) for p in paths]
    for f in (1, 2):
        scene.frame_set(f)
        assert bake.bake_status(scene, f).current, f
    for p in paths:
        os.remove(p)
    bake.bake_sequence(scene, 1, 2)
    for p, want in zip(paths, ticked):
        np.testing.assert_array_equal(helpers.read_rgba(p), want)



def test_a_bake_checks_its_inputs_once(hole_scene, monkeypatch):
    """The spin (and every other input) is checked once per bake: on the main thread, where an
    error is reported before anything starts; the engine renders what was checked, with the
    precision chosen there (kernels.api.prepare, render(choice=...))."""
    import kernels.scene

    calls = []
    check = kernels.scene.check_spin
    monkeypatch.setattr(kernels.scene, "check_spin", lambda a: calls.append(a) or check(a))
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    assert calls == [hole_scene.kerr.spin]
