"""The farm job run by the OpenJD reference runtime (``openjd run``), one step at a
time as a farm would, with tests/farm/bin/blender (the pip ``bpy`` module) as the workers' Blender:
its sky frames and renders equal those of a local Bake Animation and render, bit for bit; a
rerun chunk keeps what is done and remakes a missing frame with the same bytes; the render step
launches no Warp kernel at all."""

from __future__ import annotations

import os
import subprocess
import sys

import bpy
import numpy as np
import pytest
from openjd.model import DocumentType, decode_job_template, document_string_to_object

from kerr_addon import farm
from kerr_addon.engine import api

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
FRAMES = range(1, 7)


def _export(directory, **options) -> None:
    options = {"grid_device": "CPU", "frames_per_task": 3, "renders_per_task": 3, **options}
    assert bpy.ops.kerr.export_farm_job(directory=str(directory) + os.sep, **options) == {"FINISHED"}


def _template(bundle) -> dict:
    text = (bundle / farm.TEMPLATE_NAME).read_text()
    return document_string_to_object(document=text, document_type=DocumentType.YAML)


def test_the_job_runs_in_openjd_and_renders_the_local_frames(shot, openjd, pixels):
    scene, shared = shot
    bundle = shared / "job"
    _export(bundle)
    check = openjd.check(bundle / farm.TEMPLATE_NAME)
    assert check.returncode == 0 and "passes validation" in check.stdout, check.stdout + check.stderr

    openjd.run(bundle, "PlanAndGrids")  # one task: the plan and its three grids (keys 1, 4, 6)
    frames = openjd.run(bundle, "Frames", "--no-run-dependencies")  # two tasks: frames 1-3, 4-6
    assert "frames 1–3: grids 0/0 (0 built), frames 3/3 (3 made)" in frames.stdout
    assert "frames 4–6: grids 0/0 (0 built), frames 3/3 (3 made)" in frames.stdout
    openjd.run(bundle, "Render", "--no-run-dependencies", KERR_STANDIN_NO_TRACE="1")  # a worker that cannot trace
    runs = openjd.entries()
    assert [r["argv"][-1] for r in runs[-2:]] == ["-a", "-a"] and len(runs) == 5
    assert runs[0]["traces"] > 0 and [r["traces"] for r in runs[1:]] == [0, 0, 0, 0]  # only step 1 traces grids
    assert [r["aa_traces"] for r in runs[3:]] == [0, 0]  # the renders trace nothing at all
    assert [r["launches"] for r in runs[3:]] == [0, 0]  # the renders launch no Warp kernel: the skies are files

    bake = shared / "kerr_bake"
    sky = {f: bake / f"kerr_sky_{f:04d}.exr" for f in FRAMES}
    rendered = {f: shared / "render" / f"shot_{f:04d}.exr" for f in FRAMES}
    farm_sky = {f: p.read_bytes() for f, p in sky.items()}
    assert len(list((bake / "kerr_grids").glob("*.npz"))) == 3

    # The same shot without the farm: one Bake Animation and one render of the animation, here.
    scene.kerr.bake_folder = "//local_bake/"
    scene.render.filepath = "//local_render/shot_"
    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}
    scene.kerr.bake_on_render = True
    bpy.ops.render.render(animation=True)
    for f in FRAMES:
        np.testing.assert_array_equal(pixels(sky[f]), pixels(shared / "local_bake" / sky[f].name), err_msg=f"sky {f}")
        np.testing.assert_array_equal(pixels(rendered[f]), pixels(shared / "local_render" / rendered[f].name), err_msg=f"render {f}")

    # A rerun chunk: frames 1 and 3 are kept (their headers carry the content hash), frame 2 was
    # lost and is made again, with the bytes it had.
    kept = {f: os.stat(sky[f]).st_mtime_ns for f in (1, 3)}
    os.remove(sky[2])
    again = openjd.run(bundle, "Frames", "--no-run-dependencies", "-tp", "First=1", "-tp", "Last=3")
    assert "frames 1–3: grids 0/0 (0 built), frames 3/3 (1 made)" in again.stdout
    assert {f: os.stat(sky[f]).st_mtime_ns for f in (1, 3)} == kept
    assert {f: sky[f].read_bytes() for f in FRAMES if f != 2} == {f: b for f, b in farm_sky.items() if f != 2}
    assert sky[2].read_bytes() == farm_sky[2]  # remade: the same bytes (kernels.io fixes the EXR's date stamp)


def test_the_template_and_its_requirements(shot, tmp_path):
    """Step order, chunks covering each frame once, the GPU host requirement of the grid steps
    (and none when exported for the CPU), every path under SharedDir; the same scene exports the
    same bytes."""
    _, shared = shot
    _export(tmp_path / "cpu")
    _export(tmp_path / "gpu", grid_device="CUDA", grid_tasks=2)
    _export(tmp_path / "gpu2", grid_device="CUDA", grid_tasks=2)
    for name in (farm.TEMPLATE_NAME, farm.PARAMETERS_NAME):
        assert (tmp_path / "gpu" / name).read_bytes() == (tmp_path / "gpu2" / name).read_bytes()
    for kind, steps in (("cpu", ["PlanAndGrids", "Frames", "Render"]), ("gpu", ["Plan", "Grids", "Frames", "Render"])):
        data = _template(tmp_path / kind)
        decode_job_template(template=data, supported_extensions=[])  # openjd-model's validation, 2023-09 without extensions
        assert [s["name"] for s in data["steps"]] == steps
        assert [s.get("dependencies", [{}])[0].get("dependsOn") for s in data["steps"]] == [None] + steps[:-1]
        gpu = [s["name"] for s in data["steps"] if "hostRequirements" in s]
        assert gpu == ([] if kind == "cpu" else ["Plan", "Grids"])
        for s in data["steps"]:
            args = s["script"]["actions"]["onRun"]["args"]
            assert args[:2] == ["-b", "{{Param.SharedDir}}/{{Param.BlendFile}}"] and s["script"]["actions"]["onRun"]["command"] == "blender"
            if s["name"] in ("Frames", "Render"):
                space = s["parameterSpace"]["taskParameterDefinitions"]
                covered = [f for a, b in zip(space[0]["range"], space[1]["range"]) for f in range(a, b + 1)]
                assert covered == list(FRAMES)
        render = data["steps"][-1]["script"]["actions"]["onRun"]["args"]
        assert render[-7:] == ["-o", "{{Param.SharedDir}}/{{Param.RenderOutput}}", "-s", "{{Task.Param.First}}",
                               "-e", "{{Task.Param.Last}}", "-a"]  # fmt: skip
    gpu_step = _template(tmp_path / "gpu")["steps"][0]
    assert gpu_step["hostRequirements"] == {"amounts": [{"name": "amount.worker.gpu", "min": 1}]}
    values = (tmp_path / "cpu" / farm.PARAMETERS_NAME).read_text()
    assert f'SharedDir: "{shared}"' in values and 'BlendFile: "shot.blend"' in values and 'RenderOutput: "render/shot_####"' in values


def test_a_cuda_task_on_a_worker_without_cuda_fails_and_grid_tasks_split_the_plan(shot):
    scene, shared = shot
    from kerr_addon import bake

    if any(d.startswith("cuda") for d in api().available_devices()):
        pytest.skip("this machine has CUDA: the refusal needs a worker without it")
    with pytest.raises(RuntimeError, match="this farm task needs a CUDA device and this worker has cpu"):
        bpy.ops.kerr.farm_device(device="CUDA")
    assert scene.kerr.device == "CPU"  # left as it was
    scene.kerr.bake_width, scene.kerr.bake_height = 32, 16
    assert bpy.ops.kerr.sequence_plan() == {"FINISHED"}
    grids = shared / "kerr_bake" / "kerr_grids"
    assert bpy.ops.kerr.farm_grids(task=0, tasks=5) == {"FINISHED"}  # 3 grids over 5 tasks: 0 gets none
    assert not list(grids.glob("*.npz"))
    assert bpy.ops.kerr.farm_grids(task=0, tasks=2) == {"FINISHED"}  # grid 0
    assert len(list(grids.glob("*.npz"))) == 1
    assert bpy.ops.kerr.farm_grids(task=1, tasks=2) == {"FINISHED"}  # grids 1, 2
    assert len(list(grids.glob("*.npz"))) == 3


def test_export_refuses_what_a_worker_could_not_find(shot, tmp_path):
    scene, _ = shot
    scene.kerr.bake_folder = str(tmp_path / "elsewhere") + os.sep
    bpy.ops.wm.save_mainfile()
    with pytest.raises(RuntimeError, match=r"Bake Folder .* is outside the job's shared storage"):
        _export(tmp_path / "job")
    scene.kerr.bake_folder = "//kerr_bake/"
    scene.kerr.sequence_method = "EXACT"
    bpy.ops.wm.save_mainfile()
    with pytest.raises(RuntimeError, match="a farm job needs Sequence 'Stored Grids'"):
        _export(tmp_path / "job")
    assert not (tmp_path / "job" / farm.TEMPLATE_NAME).exists()


def test_the_command_line_exports_the_operators_bundle(shot, tmp_path):
    _, shared = shot
    _export(tmp_path / "op")
    env = {**os.environ, "PYTHONPATH": REPO}
    cmd = [sys.executable, "-m", "kerr_addon.farm", "export", str(shared / "shot.blend"), str(tmp_path / "cli"),
           "--grid-device", "CPU", "--frames-per-task", "3", "--renders-per-task", "3"]  # fmt: skip
    done = subprocess.run(cmd, env=env, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    for name in (farm.TEMPLATE_NAME, farm.PARAMETERS_NAME, farm.FLAMENCO_JOB_TYPE):
        assert (tmp_path / "cli" / name).read_bytes() == (tmp_path / "op" / name).read_bytes(), name
    bad = subprocess.run(cmd[:4] + [str(shared / "missing.blend"), str(tmp_path / "x")], env=env, cwd=REPO,
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    assert bad.returncode == 2 and "no such file" in bad.stderr and "Traceback" not in bad.stderr


@pytest.mark.skipif(not os.environ.get("KERR_FARM_FULL"), reason="set KERR_FARM_FULL=1: the whole job in one openjd run (~2 min)")
def test_the_whole_job_with_a_grids_step_in_one_run(shot, openjd, pixels):
    """Plan, a Grids step of 2 tasks, frames and renders: `openjd run --step Render --run-dependencies`
    runs every step in order; the sky frames equal a local Bake Animation's."""
    scene, shared = shot
    bundle = shared / "job"
    _export(bundle, grid_tasks=2, frames_per_task=2, renders_per_task=6)
    done = openjd.run(bundle, "Render", "--run-dependencies")
    assert "Running step 'Plan'" in done.stdout and "Running step 'Grids'" in done.stdout
    assert len(list((shared / "kerr_bake" / "kerr_grids").glob("*.npz"))) == 3
    scene.kerr.bake_folder = "//local_bake/"
    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}
    for f in FRAMES:
        name = f"kerr_sky_{f:04d}.exr"
        np.testing.assert_array_equal(pixels(shared / "kerr_bake" / name), pixels(shared / "local_bake" / name), err_msg=name)
        assert (shared / "render" / f"shot_{f:04d}.exr").is_file()
