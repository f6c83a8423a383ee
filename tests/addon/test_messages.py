"""Messages say what happened where the user looks: a stopped render's report leads with the Kerr
message, camera images are not called "sky", F3 finds the button's name, and the farm's grid step
counts the grids planning traced."""

from __future__ import annotations

import math
import re

import bpy
import pytest

from kerr_addon import bake, handlers, operators, panels, presets


def _inside_horizon_at_frame_2(scene, helpers, tmp_path):
    scene.kerr.bake_on_render = True
    cam = scene.camera
    for frame, r in ((1, 50.0), (2, 1.0)):
        presets.place_scene_camera(scene, r, 0.45 * math.pi, 0.0)
        cam.keyframe_insert("location", frame=frame)
    helpers.tiny_cycles(scene, 16, 8, samples=1)
    scene.world.cycles.sampling_method = "NONE"
    scene.frame_start, scene.frame_end = 1, 2
    scene.frame_set(1)
    scene.render.filepath = str(tmp_path / "out" / "frame_")


def test_a_stopped_render_leads_with_the_kerr_message(hole_scene, helpers, tmp_path, capfd):
    scene = hole_scene
    _inside_horizon_at_frame_2(scene, helpers, tmp_path)
    with pytest.raises(RuntimeError) as err:
        bpy.ops.render.render(animation=True)
    text = str(err.value)
    # Blender's words come first in any report; then, at once, the Kerr message (not a template's braces)
    if handlers.PATH_TEMPLATES:  # Blender 4.5+: the report's first line
        assert text.startswith("Error: Parse errors in path 'Kerr: frame 2: camera r = "), text
    else:  # 4.2–4.4: the file Blender could not save is named by the message
        assert re.search(r"^Error: Render error \(.*?\) cannot save: '[^']*/Kerr: frame 2: camera r = ", text, re.M), text
    assert "{Kerr" not in text and "format specifier" not in text
    log = capfd.readouterr().err
    assert re.search(r"^Kerr: render stopped: frame 2: camera r = .* inside the horizon", log, re.M), log
    layout = helpers.RecordingLayout()
    panels.draw_bake(layout, scene)
    assert any(t.startswith("Last render stopped: frame 2: camera r = ") for t in layout.labels), layout.labels
    assert handlers.last_failure().startswith("frame 2: camera r")


def test_camera_images_are_called_camera_views(hole_scene, helpers, tmp_path, capfd):
    scene = hole_scene
    scene.kerr.bake_mode = "CAMERA"
    scene.kerr.sky_width, scene.kerr.sky_height = 32, 16
    helpers.tiny_cycles(scene, 16, 8, samples=1)
    job = bake.prepare_still(scene)
    assert job.camera.what == "camera view" and job.sky.what == "sky"
    assert "camera view to" in job.camera.line() and "sky to" not in job.camera.line()
    scene.kerr.bake_on_render = True
    scene.world.cycles.sampling_method = "NONE"
    scene.render.filepath = str(tmp_path / "out" / "frame_")
    scene.frame_start = scene.frame_end = 1
    capfd.readouterr()
    bpy.ops.render.render(animation=True)
    log = capfd.readouterr().err
    assert "frame 1: camera view and sky baked" in log, log


def test_f3_finds_the_buttons_name(hole_scene, helpers):
    layout = helpers.RecordingLayout()
    panels.draw_bake(layout, hole_scene)
    calls = layout.ops
    for idname, text in calls:
        cls = getattr(bpy.types, operators.KERR_OT_bake_animation.__name__ if idname == "kerr.bake_animation" else
                      operators.KERR_OT_bake_sky.__name__)  # fmt: skip
        assert text in (None, cls.bl_label), (idname, text, cls.bl_label)  # the button reads what F3 lists
    assert operators.KERR_OT_bake_animation.bl_label == "Bake Animation"
    assert {i for i, _ in calls} == {"kerr.bake_sky", "kerr.bake_animation"}


def test_the_grids_step_counts_the_grids_planning_traced(hole_scene, capfd):
    """The farm's PlanAndGrids task: planning traces grids to test its spans (stored under their
    keys); the grids step then finds them stored. Its line says so instead of "0 built, 0 rays"."""
    scene = hole_scene
    k = scene.kerr
    k.sequence_method = "GRIDS"
    k.method = "GRID"
    k.bake_width, k.bake_height = 32, 16
    cam = scene.camera
    for frame, r in ((1, 50.0), (3, 40.0)):
        presets.place_scene_camera(scene, r, 0.45 * math.pi, 0.0)
        cam.keyframe_insert("location", frame=frame)
        cam.keyframe_insert("rotation_euler", frame=frame)
    scene.frame_start, scene.frame_end = 1, 3
    capfd.readouterr()
    assert bpy.ops.kerr.sequence_plan() == {"FINISHED"}
    plan_out = capfd.readouterr().out
    m = re.search(r"Kerr: frames 1–3: (\d+) grids planned in .*; (\d+) grids? traced \((\d+) rays\) while planning", plan_out)
    assert m, plan_out
    planned, traced, rays = (int(g) for g in m.groups())
    assert traced > 0 and rays > 0
    assert bpy.ops.kerr.sequence_bake_grids() == {"FINISHED"}
    out = capfd.readouterr().out
    assert f"grids {planned}/{planned}: " in out, out
    built = int(re.search(r"grids \d+/\d+: (\d+) grids? traced \(\d+ rays\) now, (\d+) found stored", out).group(1))
    stored = int(re.search(r"now, (\d+) found stored \(traced earlier, e.g. by planning\)", out).group(1))
    assert built + stored == planned and stored >= min(traced, planned)
