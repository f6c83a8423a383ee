"""Bake Animation on stored grids: frames evaluated through the depsgraph, the
engine's schedule, resume without re-tracing, Bake on Render from stored grids, the farm's steps."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import bpy
import numpy as np
import pytest

import kernels.grid
import kernels.grid.store

from kerr_addon import animation, bake, bridge, handlers, jobs, presets, world
from kerr_addon.engine import api

FRAMES = (1, 5)
REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _key(scene, frame, r, theta, phi=0.0):
    presets.place_scene_camera(scene, r, theta, phi)
    scene.camera.keyframe_insert("location", frame=frame)
    scene.camera.keyframe_insert("rotation_euler", frame=frame)


@pytest.fixture
def path_scene(hole_scene):
    """Frames 1-5, the camera keyframed from r = 50 to 40 while it climbs in θ, a driver on the spin."""
    scene = hole_scene
    k = scene.kerr
    k.sequence_method = "GRIDS"
    k.precision = "FLOAT32"
    scene.frame_start, scene.frame_end = FRAMES
    _key(scene, 1, 50.0, 0.40 * math.pi)
    _key(scene, 5, 40.0, 0.45 * math.pi, 0.4)
    fc = scene.driver_add("kerr.spin")
    fc.driver.type = "SCRIPTED"
    fc.driver.expression = "0.9 + 0.01 * frame"  # 0.91 ... 0.95
    return scene


@pytest.fixture
def traces(monkeypatch):
    """Counts the engine's traces of grids and the schedule's probes (every ray batch but the edge
    pixels' sub-pixel rays, kernels/antialias.py, which every frame made from grids traces anew)."""
    tracer = api().Tracer
    calls = []
    trace = tracer.trace

    def counting(self, looks, *a, **kw):
        if not sys._getframe(1).f_globals["__name__"].endswith(".antialias"):
            calls.append(int(looks.shape[0]))
        return trace(self, looks, *a, **kw)

    monkeypatch.setattr(tracer, "trace", counting)
    return calls


def _plan(scene):
    return api().load_plan(bake.bake_folder(scene))


def test_frames_are_the_scenes_the_depsgraph_evaluates(path_scene):
    """A keyframed camera, a Limit Distance constraint and a driver: every frame's engine scene is
    the camera position and spin the evaluated depsgraph has at that frame."""
    scene = path_scene
    cam, hole = scene.camera, scene.kerr.black_hole
    units = scene.kerr.units_per_m
    for frame, x, r_out in ((1, 0.0, 40.0), (5, 0.5, 30.0)):  # the hole's Empty and the disk keyframed too
        hole.location.x, scene.kerr.disk_r_out = x, r_out
        hole.keyframe_insert("location", frame=frame)
        scene.keyframe_insert("kerr.disk_r_out", frame=frame)
    limit = cam.constraints.new("LIMIT_DISTANCE")
    limit.target, limit.distance, limit.limit_mode = hole, 45.0 * units, "LIMITDIST_INSIDE"  # keeps r ≤ 45 M
    frames = animation.evaluate(scene, *FRAMES)
    for f in range(FRAMES[0], FRAMES[1] + 1):
        scene.frame_set(f)
        dg = bpy.context.evaluated_depsgraph_get()
        p = np.array(cam.evaluated_get(dg).matrix_world.translation) - np.array(hole.evaluated_get(dg).matrix_world.translation)
        r = float(np.linalg.norm(p))  # the hole's Empty is not rotated: its frame is the world's
        got = frames[f]["sky"].scene
        assert got.camera.r == pytest.approx(r / units, rel=1e-6)
        assert got.camera.theta == pytest.approx(math.acos(p[2] / r), abs=1e-6)
        assert got.camera.phi == pytest.approx(math.atan2(p[1], p[0]), abs=1e-6)
        assert got.spin == pytest.approx(0.9 + 0.01 * f, abs=1e-6)  # the driver
        r_out = scene.evaluated_get(dg).kerr.disk_r_out  # keyframed (Bézier easing): 40 on frame 1 ... 30 on frame 5
        assert got.disk.r_out == pytest.approx(r_out) and (30.0 < r_out < 40.0 or f in FRAMES)
    assert frames[1]["sky"].scene.camera.r == pytest.approx(45.0, rel=1e-6)  # the constraint, not the keyed 50 M


def test_the_schedule_is_the_engines(path_scene):
    scene = path_scene
    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}
    plan = _plan(scene)
    layer = plan.layers[0]
    inputs = [plan.input(f, layer) for f in plan.frames]
    renderer = api().PathRenderer([x.scene for x in inputs], inputs[0].settings)
    expected = [plan.frames.start + x for x in renderer.schedule(scene.kerr.sequence_error_bound)]
    assert plan.data["runs"][0]["keys"] == expected
    scene.kerr.sequence_frames_per_grid = 2  # the thesis' uniform spacing: grids on frames 1, 3, 5
    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}
    assert _plan(scene).data["runs"][0]["keys"] == [1, 3, 5]
    for f in plan.frames:
        scene.frame_set(f)
        assert bake.bake_status(scene, f).current, f


def test_background_progress_counts_grids_and_frames(path_scene, monkeypatch, capfd):
    monkeypatch.setattr(jobs, "PROGRESS_S", 0.0)  # a line per poll, however short the bake
    path_scene.kerr.sequence_frames_per_grid = 2
    capfd.readouterr()
    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}
    out = capfd.readouterr().out
    assert "Kerr: frames 1–5: planning grids (error bound None, frames per grid 2)" in out
    assert "Kerr: frames 1–5: done: grids 3/3 (3 built), frames 5/5 (5 made)" in out


def test_an_interrupted_bake_resumes_without_re_tracing(path_scene, traces):
    scene = path_scene
    scene.kerr.sequence_frames_per_grid = 2  # three grids: 1, 3, 5
    job = animation.prepare(scene, *FRAMES)
    stop_after = {"grids": 2}

    def interrupt():  # the user presses Esc after the second grid
        if job.steps.phase == "grids" and job.steps.grids_done == stop_after["grids"]:
            job.cancel()

    job.steps.on_step = interrupt
    job.run()
    assert isinstance(job.error, api().RenderCancelled)
    first = len(traces)
    assert first > 0 and job.steps.grids_built == 2
    traces.clear()

    job = animation.prepare(scene, *FRAMES)  # resumed: one grid left, then the frames
    stop_after["frames"] = 3
    job.steps.on_step = lambda: job.steps.frames_done == 3 and job.cancel()
    job.run()
    assert isinstance(job.error, api().RenderCancelled)
    assert job.steps.grids_built == 1 and job.steps.frames_made == 3
    traces_of_one_grid = len(traces)
    traces.clear()

    job = animation.prepare(scene, *FRAMES)  # resumed again: only the two frames left, nothing traced
    job.run()
    job.raise_error()
    assert (job.steps.grids_built, job.steps.frames_made, len(traces)) == (0, 2, 0)
    assert traces_of_one_grid * 3 >= first  # the first run traced two grids, the second one

    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}  # all done: nothing made, nothing traced
    assert traces == []


KILLED_CHILD = """
import sys, math, time
sys.path.insert(0, {repo!r})
import bpy, kerr_addon
from kerr_addon import presets
from kernels.paths.plan import Progress
bpy.ops.wm.read_factory_settings(use_empty=True)
kerr_addon.register()
scene = bpy.context.scene
bpy.ops.kerr.add_black_hole(demo_shot=False)  # as the parent's hole_scene
k = scene.kerr
k.bake_width, k.bake_height, k.bake_mode, k.device, k.bake_folder = 64, 32, "FULL_SKY", "CPU", {folder!r}
k.sequence_method, k.precision, k.sequence_frames_per_grid = "GRIDS", "FLOAT32", 2
scene.frame_start, scene.frame_end = 1, 5
for f, r, th, ph in ((1, 50.0, 0.40, 0.0), (5, 40.0, 0.45, 0.4)):
    presets.place_scene_camera(scene, r, th * math.pi, ph)
    scene.camera.keyframe_insert("location", frame=f)
    scene.camera.keyframe_insert("rotation_euler", frame=f)
fc = scene.driver_add("kerr.spin")
fc.driver.type, fc.driver.expression = "SCRIPTED", "0.9 + 0.01 * frame"
step = Progress.step
def stall(self):  # the process is killed here, with two frames written
    step(self)
    if self.phase == "frames" and self.frames_done == 2:
        print("STALLED", flush=True)
        time.sleep(600)
Progress.step = stall
bpy.ops.kerr.bake_animation()
"""


def test_a_killed_bake_resumes_without_re_tracing(path_scene, tmp_path, traces):
    """The process is killed (SIGKILL: no handler runs) after its grids and two frames: the next
    Bake Animation traces nothing and makes the three frames left."""
    scene = path_scene
    scene.kerr.sequence_frames_per_grid = 2
    folder = bake.bake_folder(scene)
    code = KILLED_CHILD.format(repo=REPO, folder=folder + "/")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        lines = []
        for line in proc.stdout:
            lines.append(line)
            if line.startswith("STALLED"):
                break
        assert lines and lines[-1].startswith("STALLED"), "".join(lines)
    finally:
        proc.kill()
        proc.wait(60)
    assert len(os.listdir(os.path.join(folder, api().GRID_FOLDER))) == 3
    job = animation.prepare(scene, *FRAMES)
    job.run()
    job.raise_error()
    assert (job.steps.grids_built, job.steps.frames_made, len(traces)) == (0, 3, 0)
    assert not [n for n in os.listdir(folder) if ".tmp" in n]


def _read_frames(scene, layers=("sky",)):
    return {(f, layer): bake.sequence_path(scene, f, layer) for f in range(FRAMES[0], FRAMES[1] + 1) for layer in layers}


def test_bake_on_render_makes_the_bake_animation_frame_bitwise(path_scene, helpers, tmp_path, capfd):
    scene = path_scene
    scene.kerr.sequence_frames_per_grid = 2
    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}
    files = _read_frames(scene)
    baked = {key: helpers.read_rgba(path) for key, path in files.items()}
    plan = _plan(scene)
    os.remove(files[(2, "sky")])  # a frame between grids 1 and 3 ...
    os.remove(os.path.join(plan.folder, plan.grid_entry("sky", 3)["file"]))  # ... and one of its grids
    scene.kerr.bake_on_render = True
    helpers.tiny_cycles(scene, 16, 8, samples=1)
    scene.frame_start = scene.frame_end = 2  # a farm task rendering frame 2 alone
    scene.render.filepath = str(tmp_path / "out" / "frame_")
    capfd.readouterr()
    bpy.ops.render.render(animation=True)
    assert "made from stored grids" in capfd.readouterr().err
    np.testing.assert_array_equal(helpers.read_rgba(files[(2, "sky")]), baked[(2, "sky")])
    assert (tmp_path / "out" / "frame_0002.exr").is_file()
    scene.frame_set(2)
    assert bake.bake_status(scene, 2).current


def test_the_farm_steps_make_the_same_frames(path_scene, helpers, tmp_path):
    """Plan once (an operator, in Blender); grids and frames as separate tasks that read the plan
    file only: operators, the Python API, and a plain Python without bpy (``python -m kerr_addon``);
    the frames equal those of one Bake Animation, bit for bit."""
    scene = path_scene
    scene.kerr.sequence_frames_per_grid = 2
    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}
    once = {key: helpers.read_rgba(p) for key, p in _read_frames(scene).items()}
    scene.kerr.bake_folder = str(tmp_path / "farm") + "/"
    assert bpy.ops.kerr.sequence_plan() == {"FINISHED"}
    plan = _plan(scene)
    assert [g["frame"] for g in plan.grids] == [1, 3, 5]
    env = {**os.environ, "PYTHONPATH": REPO}
    run = subprocess.run([sys.executable, "-c", "import sys; sys.modules['bpy'] = None; from kerr_addon.__main__ import main; "
                          f"raise SystemExit(main(['grids', {plan.path!r}, '0', '0']))"],
                         env=env, capture_output=True, text=True, timeout=600)  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert "grids 1/1 (1 built)" in run.stdout
    assert bpy.ops.kerr.sequence_bake_grids(first=1) == {"FINISHED"}
    assert bpy.ops.kerr.sequence_bake_frames(frame_start=1, frame_end=2) == {"FINISHED"}
    progress = api().bake_frames(plan.path, 3, 5)
    assert (progress.grids_built, progress.frames_made) == (0, 3)  # the grids were all stored
    farm = {key: helpers.read_rgba(p) for key, p in _read_frames(scene).items()}
    for key in once:
        np.testing.assert_array_equal(farm[key], once[key], err_msg=str(key))
    bad = subprocess.run([sys.executable, "-m", "kerr_addon", "grids", plan.path, "3", "7"], env=env, cwd=REPO,
                         capture_output=True, text=True, timeout=600)  # fmt: skip
    assert bad.returncode == 2 and "the plan" in bad.stderr and "has 3 grids (0..2)" in bad.stderr
    assert "Traceback" not in bad.stderr


def test_camera_mode_sequence_frames_equal_camera_stills(path_scene, helpers):
    scene = path_scene
    k = scene.kerr
    k.bake_mode = "CAMERA"
    k.sky_width, k.sky_height, k.camera_margin = 32, 16, 2
    r = scene.render
    r.resolution_x, r.resolution_y, r.resolution_percentage = 40, 20, 100
    k.sequence_frames_per_grid = 1  # every frame its own grid: a key frame's frame is its grid's
    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}
    assert _plan(scene).layers == ["camera", "sky"]
    frames = {key: helpers.read_rgba(p) for key, p in _read_frames(scene, ("camera", "sky")).items()}
    assert frames[(1, "camera")].shape == (24, 44, 4) and frames[(1, "sky")].shape == (16, 32, 4)
    assert world.world_shows_camera(scene) and world.world_shows_sequence(scene)
    for f in range(FRAMES[0], FRAMES[1] + 1):
        scene.frame_set(f)
        assert bake.bake_status(scene, f).current, f
    for f in (1, 3):  # a still replaces the world's sequence: compared after the status checks
        scene.frame_set(f)
        still = bake.bake_still(scene, bridge.evaluated_depsgraph())
        assert isinstance(still, bake.CameraBake)
        np.testing.assert_array_equal(frames[(f, "camera")], helpers.read_rgba(still.camera.path))
        np.testing.assert_array_equal(frames[(f, "sky")], helpers.read_rgba(still.sky.path))


def test_the_plan_files_each_grid_under_the_engines_key(path_scene):
    """The add-on adds no key of its own: each planned grid is filed under the engine's grid key
    of its frame (kernels/grid/key.py: what every input of the rays changes, tests/kernels/
    test_grid_key.py), and a disk that only colours differently (plunging gas: the tracer never
    reads it) plans the same grids."""
    scene = path_scene
    scene.kerr.sequence_frames_per_grid = 2
    plan = animation.plan(scene, *FRAMES)
    k = api()
    for g in plan.grids:
        inp = plan.input(g["frame"], g["layer"])
        spec = kernels.grid.GridSpec.of(k.resolve_render(inp.scene, inp.settings), inp.settings)
        assert g["key"] == kernels.grid.content_hash(kernels.grid.grid_key(spec))
        assert g["file"] == os.path.join(k.GRID_FOLDER, kernels.grid.store.GridFolder.name(g["key"]))
    scene.kerr.disk_plunging = True
    again = animation.plan(scene, *FRAMES)
    assert again.data["id"] != plan.data["id"]  # another bake (the frames' colours change) ...
    assert [g["key"] for g in again.grids] == [g["key"] for g in plan.grids]  # ... on the same grids


def test_a_camera_tracking_the_hole_is_one_run_of_grids(path_scene):
    """A Track To constraint keeps the camera aimed at the hole: its orientation in the ZAMO frame
    is the same on every frame up to float32 noise, so one schedule serves the whole path."""
    scene = path_scene
    scene.kerr.bake_mode = "CAMERA"
    scene.kerr.sky_width, scene.kerr.sky_height, scene.kerr.camera_margin = 32, 16, 0
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 32, 16, 100
    track = scene.camera.constraints.new("TRACK_TO")
    track.target, track.track_axis, track.up_axis = scene.kerr.black_hole, "TRACK_NEGATIVE_Z", "UP_Y"
    scene.kerr.sequence_frames_per_grid = 4  # grids on frames 1 and 5
    frames = animation.evaluate(scene, *FRAMES)
    looks = np.array([frames[f]["camera"].settings.look for f in range(FRAMES[0], FRAMES[1] + 1)])
    np.testing.assert_allclose(looks, np.tile(np.eye(3).ravel(), (5, 1)), atol=api().LOOK_TOL)  # aimed at the hole
    plan = animation.plan(scene, *FRAMES)
    runs = [(r["layer"], r["first"], r["last"], r["keys"]) for r in plan.data["runs"]]
    assert runs == [("camera", 1, 5, [1, 5]), ("sky", 1, 5, [1, 5])]


@pytest.mark.parametrize("case, message", [
    ("horizon", r"Kerr: frames 1–2: the camera path passes through the horizon"),
    ("disk", r"Kerr: frames 1–2: the camera path passes through the opaque disk"),
    ("inside", r"Kerr: frame 2: .*horizon"),
])  # fmt: skip
def test_a_path_through_the_hole_or_the_disk_names_its_frames(hole_scene, case, message, traces):
    scene = hole_scene
    scene.kerr.sequence_method = "GRIDS"
    scene.frame_start, scene.frame_end = 1, 2
    if case == "horizon":  # from one side of the hole to the other in one frame
        scene.kerr.disk_enabled = False
        _key(scene, 1, 30.0, 0.5 * math.pi, 0.0)
        _key(scene, 2, 30.0, 0.5 * math.pi, math.pi)
    elif case == "disk":  # across the disk plane at r = 20, inside the disk (6-40 M)
        _key(scene, 1, 20.0, 0.3 * math.pi)
        _key(scene, 2, 20.0, 0.7 * math.pi)
    else:
        scene.kerr.units_per_m = 1.0
        _key(scene, 1, 30.0, 0.45 * math.pi)
        _key(scene, 2, 0.9, 0.45 * math.pi)  # r+ = 1.04 M at a = 0.999
    with pytest.raises(RuntimeError, match=message):
        bpy.ops.kerr.bake_animation()
    assert traces == []  # refused before anything is traced


def test_an_unsaved_file_is_refused_with_what_to_do(path_scene, traces):
    path_scene.kerr.bake_folder = "//kerr_bake/"
    with pytest.raises(RuntimeError, match=r"Kerr: .*not saved yet: save the file first or choose an absolute folder"):
        bpy.ops.kerr.bake_animation()
    assert traces == []
    assert handlers.R.active is False


def _measured(monkeypatch, interp_ms: float):
    """The engine's measurements (kernels/paths/choose.py) replaced by one row per layer size of
    these tests: a frame between grids costing ``interp_ms`` against an exact frame's 100 ms."""
    from kernels.paths import choose

    rows = [{"precision": p, "samples": s, "width": w, "height": h, "exact_frame_ms": 100.0, "interp_frame_ms": interp_ms,
             "grid_ms": 1.0, "summary_ms": 0.0, "key_frame_ms": 1.0, "test_ms": 0.0, "frames": 21, "bound": 1.0 / 255.0,
             "exact_total_ms": 2100.0, "bound_total_ms": 21 * interp_ms, "frames_per_grid": 10}
            for p in ("float32", "float64") for s in (1, 16) for w, h in ((64, 32), (40, 20))]  # fmt: skip
    monkeypatch.setattr(choose, "_tables", {choose.TABLE_PATH: {"classes": {"cpu": {"card": "test", "commit": "test", "rows": rows}}}})
    animation._panel_cache.clear()


def test_auto_is_the_default_and_bakes_exact_frames_where_they_are_measured_cheaper(path_scene, helpers, monkeypatch, capfd):
    """Sequence Auto (a new scene's default) bakes every frame exactly where a frame between grids
    is measured dearer: bitwise the frames of Every Frame, no plan; the choice is reported and shown."""
    from kerr_addon import properties

    assert properties.KerrSceneProperties.bl_rna.properties["sequence_method"].default == "AUTO"
    scene = path_scene
    _measured(monkeypatch, 250.0)
    scene.kerr.sequence_method = "AUTO"
    shown = animation.panel_choice(scene)
    assert not shown.grids and "250 ms against 100 ms exact (2.50x)" in shown.reason
    capfd.readouterr()
    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}
    assert "Kerr: sequence exact frames (auto: sky layer: a frame between grids measured 250 ms" in capfd.readouterr().out
    assert not os.path.exists(api().plan_path(bake.bake_folder(scene)))
    auto = {key: helpers.read_rgba(p) for key, p in _read_frames(scene).items()}
    scene.kerr.sequence_method = "EXACT"
    for path in _read_frames(scene).values():
        os.remove(path)  # baked again, not kept
    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}
    for key, path in _read_frames(scene).items():
        np.testing.assert_array_equal(helpers.read_rgba(path), auto[key], err_msg=str(key))


def test_auto_bakes_stored_grids_where_they_are_measured_cheaper(path_scene, monkeypatch):
    scene = path_scene
    _measured(monkeypatch, 10.0)
    scene.kerr.sequence_method = "AUTO"
    scene.kerr.sequence_frames_per_grid = 2
    assert animation.panel_choice(scene).grids
    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}
    assert _plan(scene).data["runs"][0]["keys"] == [1, 3, 5]
    assert animation.uses_grids(scene)  # Bake on Render reads the plan too
    scene.kerr.method = "PIXEL"
    choice = animation.panel_choice(scene)
    assert not choice.grids and "per-pixel" in choice.reason


def test_auto_bakes_a_turning_camera_frame_by_frame(hole_scene, monkeypatch):
    """A camera that only turns needs a grid a frame (grids are traced in image space): Auto
    bakes exact frames even where frames between grids would be measured cheaper."""
    scene = hole_scene
    _measured(monkeypatch, 10.0)
    k = scene.kerr
    k.sequence_method, k.bake_mode, k.camera_margin = "AUTO", "CAMERA", 0
    k.sky_width, k.sky_height = 64, 32
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 40, 20, 100
    scene.frame_start, scene.frame_end = 1, 4
    presets.place_scene_camera(scene, 50.0, 0.45 * math.pi, 0.0)
    base = scene.camera.rotation_euler.copy()
    for f, yaw in ((1, 0.0), (4, 0.2)):
        scene.camera.rotation_euler = (base[0], base[1], base[2] + yaw)
        scene.camera.keyframe_insert("rotation_euler", frame=f)
    choice, frames = animation.sequence_choice(scene, 1, 4)
    assert not choice.grids and "turns or changes its lens" in choice.reason and frames is not None
