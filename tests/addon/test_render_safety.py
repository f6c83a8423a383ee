"""Never a wrong frame without a word: stale bakes, Bake on Render with a
changed folder, motion blur sub-frames, failed bakes during an animation render, unsaved files."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap

import bpy
import numpy as np
import pytest

from kerr_addon import bake, bridge, handlers, presets, world

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _render_setup(scene, helpers, out_dir, frames=(1, 1)):
    helpers.tiny_cycles(scene, 16, 8, samples=1)
    scene.frame_start, scene.frame_end = frames
    scene.render.filepath = str(out_dir / "frame_")


def _frame_file(out_dir, frame):
    return out_dir / f"frame_{frame:04d}.exr"


def _key_camera(scene, r_by_frame, constant=True):
    cam = scene.camera
    for frame, r in r_by_frame.items():
        presets.place_scene_camera(scene, r, 0.45 * math.pi, 0.0)
        cam.keyframe_insert("location", frame=frame)
        cam.keyframe_insert("rotation_euler", frame=frame)
    if constant:
        for fc in world.action_fcurves(cam):  # Blender 4.2 to 5.x
            for kp in fc.keyframe_points:
                kp.interpolation = "CONSTANT"


# ---------------------------------------------------------------------------------------------
# Case 1: a moved camera or a rotated hole without a re-bake


@pytest.mark.parametrize("change", ["camera-moved", "hole-rotated"])
def test_stale_bake_stops_the_render_with_an_error(hole_scene, helpers, tmp_path, change):
    scene = hole_scene
    out = tmp_path / "out"
    _render_setup(scene, helpers, out)
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    bpy.ops.render.render(animation=True)  # up to date: renders
    assert _frame_file(out, 1).is_file()
    os.remove(_frame_file(out, 1))
    if change == "camera-moved":
        presets.place_scene_camera(scene, 40.0, 0.45 * math.pi, 0.3)
    else:
        scene.kerr.black_hole.rotation_euler = (0.4, 0.0, 0.0)
    bpy.context.view_layer.update()
    assert not bake.bake_status(scene, 1).current
    with pytest.raises(RuntimeError, match=r"Kerr: frame 1: the baked sky is out of date \(camera changed"):
        bpy.ops.render.render(animation=True)
    assert not _frame_file(out, 1).exists()  # no stale frame written
    assert scene.render.filepath == str(out / "frame_")  # the user's output path is back
    assert not handlers.R.active


def test_only_the_world_rotation_stale_is_reported(hole_scene):
    """Hole and camera turned together about the hole: same image, but the world must turn too."""
    scene = hole_scene
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    hole, cam = scene.kerr.black_hole, scene.camera
    cam.parent = hole
    hole.rotation_euler = (0.0, 0.0, 0.7)
    bpy.context.view_layer.update()
    status = bake.bake_status(scene, scene.frame_current)
    assert not status.current and "rotation" in status.message


# ---------------------------------------------------------------------------------------------
# Case 2: Bake on Render reads the current folder and settings on every frame


def test_bake_on_render_follows_a_changed_bake_folder_and_disk_model(hole_scene, helpers, tmp_path):
    scene = hole_scene
    k = scene.kerr
    k.bake_on_render = True
    k.disk_model = "FLAT"
    k.disk_color = (1.0, 1.0, 1.0)
    scene.camera.data.lens = 50.0  # the disk fills much of the frame
    out = tmp_path / "out"
    _render_setup(scene, helpers, out, frames=(1, 2))
    bpy.ops.render.render(animation=True)
    first = [helpers.read_rgba(_frame_file(out, f)) for f in (1, 2)]

    k.bake_folder = str(tmp_path / "other_bake") + "/"
    k.disk_model = "GRID"
    k.disk_color = (0.0, 0.2, 1.0)  # blue rings instead of a white disk
    bpy.ops.render.render(animation=True)
    second = [helpers.read_rgba(_frame_file(out, f)) for f in (1, 2)]
    env = scene.world.node_tree.nodes[world.NODE_ENV]
    assert os.path.dirname(bpy.path.abspath(env.image.filepath)) == str(tmp_path / "other_bake")
    for f, a, b in zip((1, 2), first, second):
        assert os.path.isfile(bake.sequence_path(scene, f))
        assert np.abs(a - b).max() > 0.1  # rendered from the new bake, not the old folder's
        assert b[..., 2].mean() > b[..., 0].mean()  # the blue disk


# ---------------------------------------------------------------------------------------------
# Case 3: motion blur sub-frames never write a frame's file


def test_motion_blur_subframes_leave_each_frame_its_own_bake(hole_scene, helpers, tmp_path, capfd):
    scene = hole_scene
    scene.kerr.bake_on_render = True
    _key_camera(scene, {1: 36.0, 3: 30.0}, constant=False)  # moving every frame
    out = tmp_path / "out"
    _render_setup(scene, helpers, out, frames=(1, 3))
    scene.render.use_motion_blur = True
    capfd.readouterr()
    bpy.ops.render.render(animation=True)
    log = capfd.readouterr().err
    assert log.count("sky baked") == 3  # once per frame, none at the shutter's sub-frames
    for frame in (1, 2, 3):
        scene.frame_set(frame)
        expected = bridge.bake_input(scene, bridge.evaluated_depsgraph()).content_hash()
        assert bake.baked_hash(bake.sequence_path(scene, frame)) == expected, frame


# ---------------------------------------------------------------------------------------------
# Case 4: a failed bake stops the animation render; no magenta frame


def _inside_horizon_at_frame_2(scene):
    scene.kerr.bake_on_render = True
    _key_camera(scene, {1: 50.0, 2: 1.0, 3: 50.0})  # r = 1 M: inside the horizon (r+ ≈ 1.04 M)


def test_failed_bake_stops_the_animation_render(hole_scene, helpers, tmp_path):
    scene = hole_scene
    _inside_horizon_at_frame_2(scene)
    out = tmp_path / "out"
    _render_setup(scene, helpers, out, frames=(1, 3))
    with pytest.raises(RuntimeError, match=r"Kerr: frame 2: camera r = .* inside the horizon"):
        bpy.ops.render.render(animation=True)
    assert _frame_file(out, 1).is_file()
    assert not _frame_file(out, 2).exists() and not _frame_file(out, 3).exists()
    assert scene.render.filepath == str(out / "frame_")
    assert not handlers.R.active
    scene.frame_set(1)
    scene.kerr.bake_on_render = False
    _key_camera(scene, {2: 50.0})
    scene.kerr.bake_on_render = True
    bpy.ops.render.render(animation=True)  # a later render in the same session is not stopped by the last one
    assert _frame_file(out, 3).is_file()


CHILD = textwrap.dedent(
    """
    import sys
    sys.path.insert(0, {repo!r})
    import bpy
    import kerr_addon
    from kerr_addon import handlers
    bpy.ops.wm.open_mainfile(filepath={blend!r})
    kerr_addon.register()
    if {as_cli!r}:
        handlers.command_line_render = lambda: True  # as if started by `blender -b file.blend -a`
    bpy.ops.render.render(animation=True)
    print("RENDER RETURNED")
    """
)


@pytest.mark.parametrize("as_cli", [False, True], ids=["script", "blender-b-a"])
def test_failed_background_render_exits_non_zero(hole_scene, helpers, tmp_path, as_cli):
    scene = hole_scene
    _inside_horizon_at_frame_2(scene)
    out = tmp_path / "out"
    _render_setup(scene, helpers, out, frames=(1, 3))
    blend = str(tmp_path / "shot.blend")
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    code = CHILD.format(repo=REPO, blend=blend, as_cli=as_cli)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0, proc.stdout + proc.stderr
    assert "frame 2: camera r" in proc.stderr and "inside the horizon" in proc.stderr
    assert "RENDER RETURNED" not in proc.stdout
    if as_cli:
        assert proc.returncode == handlers.FAILED_EXIT_CODE
    assert _frame_file(out, 1).is_file() and not _frame_file(out, 2).exists()


def test_command_line_render_is_recognised():
    blender = "/opt/blender/blender"
    for argv, background, binary, expected in (
        (["blender", "-b", "shot.blend", "-a"], True, blender, True),
        (["blender", "-b", "shot.blend", "-f", "12"], True, blender, True),
        (["blender", "shot.blend", "-a"], False, blender, False),  # with a window: the render shows the error
        (["blender", "-b", "shot.blend", "--python", "x.py", "--", "-a"], True, blender, False),
        (["blender", "-b", "shot.blend", "--python-expr", "..."], True, blender, False),
        (["python", "-a"], True, "", False),  # the pip bpy module
    ):
        assert handlers.command_line_render(argv, background, binary) is expected, argv


# ---------------------------------------------------------------------------------------------
# Case 5: no bake into a temporary folder for a file that was never saved


def test_unsaved_file_is_asked_to_save_before_baking(hole_scene):
    scene = hole_scene
    assert not bpy.data.filepath
    scene.kerr.bake_folder = "//kerr_bake/"
    temp_bake = os.path.join(bpy.app.tempdir, "kerr_bake")
    with pytest.raises(RuntimeError, match=r"Kerr: Bake Folder '//kerr_bake/' is relative to the \.blend file, "
                                           r"which is not saved yet"):  # fmt: skip
        bpy.ops.kerr.bake_sky()
    with pytest.raises(RuntimeError, match="not saved yet"):
        bpy.ops.kerr.bake_animation()
    assert not os.path.exists(temp_bake)
