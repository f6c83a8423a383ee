"""bench/farm_sim.py models the farm job the product exports: its steps, tasks, chunks and key
frames are checked against the product (kerr_addon/farm's OpenJD template, the engine's
frames-per-grid schedule, the grid loads of the engine's frames step), so the throughput docs/FARM.md
gives from it is the product's; then its makespan against the closed forms of docs/FARM.md
("Throughput")."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from bench import farm_sim
from kerr_addon import farm

FILES = {"cpu_file_s": {"grid_setup": 0.5, "grid_load": 2.0, "grid_save": 3.0, "exr_read": 0.25, "exr_write": 1.0}}
COUNTING = {"cpu_file_s": {"grid_setup": 0.0, "grid_load": 0.0, "grid_save": 0.0, "exr_read": 0.0, "exr_write": 0.0}}


def _frames_in(task: farm_sim.Task, per_frame: float) -> int:
    """Frames of a simulated Frames/Render task with no file costs: (seconds − start) / per frame."""
    return round((task.seconds - farm_sim.TASK_START_S) / per_frame)


@pytest.mark.parametrize("frames, per_task, renders, grid_tasks", [(240, 10, 5, 1), (240, 10, 5, 4), (37, 8, 3, 3), (5, 10, 2, 1)])
def test_the_simulated_job_has_the_exported_jobs_steps_and_tasks(frames, per_task, renders, grid_tasks):
    """The same steps in the same order (each after the one before), as many tasks per step, and
    each Frames and Render task covering the frames of the template's chunk."""
    job = farm.FarmJob("shot", "shot.blend", "render/shot_####", 1, frames, per_task, renders, grid_tasks=grid_tasks)
    steps = farm.job_template(job)["steps"]
    grids = frames  # one grid a frame: every step has work for every Grids task
    sim = farm_sim.job_tasks(frames, grids, grid_tasks, grid_tasks > 1, COUNTING, 0.0, per_task, renders)
    assert [s["name"] for s in steps] == [tasks[0].step for tasks in sim]
    assert [s.get("dependencies", [{}])[0].get("dependsOn") for s in steps] == [None] + [s["name"] for s in steps[:-1]]
    frame_s = farm_sim.GPU["frame_gen_s"] + farm_sim.GPU["frame_host_s"] + farm_sim.GPU["exr_write_s"]
    for step, tasks in zip(steps, sim):
        space = step.get("parameterSpace", {}).get("taskParameterDefinitions")
        if space is None:
            assert len(tasks) == 1, step["name"]
        elif step["name"] == "Grids":
            lo, hi = map(int, space[0]["range"].split("-"))
            assert len(tasks) == hi - lo + 1 == grid_tasks
        else:
            sizes = [b - a + 1 for a, b in zip(space[0]["range"], space[1]["range"])]
            assert len(tasks) == len(sizes), step["name"]
            if step["name"] == "Frames":  # (the Render tasks' frames: the next test)
                assert [_frames_in(t, frame_s) for t in tasks] == sizes


def test_the_simulated_render_tasks_cover_the_templates_chunks():
    job = farm.FarmJob("shot", "shot.blend", "render/shot_####", 1, 23, 10, 4)
    space = farm.job_template(job)["steps"][-1]["parameterSpace"]["taskParameterDefinitions"]
    sizes = [b - a + 1 for a, b in zip(space[0]["range"], space[1]["range"])]
    render_s = 7.0
    sim = farm_sim.job_tasks(23, 3, 1, False, COUNTING, render_s, 10, 4)[-1]
    assert [_frames_in(t, render_s) for t in sim] == sizes


@pytest.mark.parametrize("frames", [2, 5, 12, 37, 61, 240])
def test_the_simulated_key_frames_are_the_schedules(frames):
    """The grids the simulation places for Frames per Grid K (and so the grids each Frames task
    loads) are those of the engine's schedule (kernels/paths/schedule.py), for every K."""
    from kernels import Camera, RenderSettings, preset
    from kernels.paths.schedule import PathRenderer, camera_path

    scenes = [replace(preset("thesis"), camera=c) for c in camera_path(Camera(50.0, 1.4, 0.0), Camera(30.0, 1.3, 1.0), frames)]
    path = PathRenderer(scenes, RenderSettings(width=16, height=8, device="cpu", precision="float32", method="grid"), probes=1)
    for k in sorted({1, 2, 3, 4, 7, 10, 40, max(1, frames - 2), frames}):
        keys = path.schedule(frames_per_grid=k)
        grids = math.ceil((frames - 1) / k) + 1 if frames > 1 else 1
        assert len(keys) == grids, (frames, k)  # the grid count the simulation is given
        assert farm_sim.key_frames(frames, grids, k) == keys, (frames, k)


def test_a_frames_task_loads_the_grids_the_simulation_counts(tmp_path, monkeypatch):
    """The engine's frames step (kernels/paths/plan.py) over each chunk loads each grid of the
    chunk's spans once: as many loads as the simulation charges the task."""
    from kernels import Camera, RenderSettings, preset
    from kernels.api import camera_path
    from kernels.grid import AdaptiveGrid, store
    from kernels.paths import plan as seq

    n, k, chunk = 12, 4, 5
    s = RenderSettings(width=16, height=8, device="cpu", precision="float32", method="grid")
    frames = {f: {"sky": seq.FrameInput(replace(preset("thesis"), camera=cam), s, f"frame {f}")}
              for f, cam in enumerate(camera_path(Camera(50.0, 1.4, 0.0), Camera(30.0, 1.3, 1.0), n))}  # fmt: skip
    plan = seq.write_plan(str(tmp_path), frames, None, k)
    seq.bake_grids(plan)
    loads, traced = [], []
    real = store.load
    monkeypatch.setattr(store, "load", lambda path, grid: loads.append(path) or real(path, grid))
    build = AdaptiveGrid.build
    monkeypatch.setattr(AdaptiveGrid, "build", lambda self, *a, **kw: traced.append(self) or build(self, *a, **kw))
    got = []
    for a in range(0, n, chunk):
        loads.clear()
        seq.bake_frames(seq.load_plan(str(tmp_path)), a, min(a + chunk, n) - 1)
        got.append(len(loads))
    assert traced == []  # the frames step loads the stored grids: it traces none
    grid_load = 1.0
    files = {"cpu_file_s": {**COUNTING["cpu_file_s"], "grid_load": grid_load}}
    sim = farm_sim.job_tasks(n, math.ceil((n - 1) / k) + 1, 1, False, files, 0.0, chunk, 1, frames_per_grid=k)[1]
    frame_s = farm_sim.GPU["frame_gen_s"] + farm_sim.GPU["frame_host_s"] + farm_sim.GPU["exr_write_s"]
    charged = [round(t.seconds - farm_sim.TASK_START_S - min(chunk, n - a) * frame_s) for t, a in zip(sim, range(0, n, chunk))]
    assert got == charged and got == [3, 3, 2], (got, charged)


@pytest.mark.parametrize("workers", [1, 3, 8, 40])
def test_the_simulated_job_takes_the_paper_time(workers):
    frames, k, render_s = 240, 10, 30.0
    grids = math.ceil((frames - 1) / k) + 1  # 25
    f, g = FILES["cpu_file_s"], farm_sim.GPU
    t0, grid_s = farm_sim.TASK_START_S, g["grid_trace_s"] + f["grid_save"]
    frame_s = g["frame_gen_s"] + g["frame_host_s"] + g["exr_write_s"]
    chunk = t0 + (10 // k + 1) * (f["grid_setup"] + f["grid_load"]) + 10 * frame_s  # 10-frame chunks: 2 grids each
    render = t0 + 5 * (f["exr_read"] + render_s)
    rest = math.ceil(24 / workers) * chunk + math.ceil(48 / workers) * render
    serial = t0 + grids * grid_s + rest
    n = min(workers, grids)
    parallel = t0 + t0 + math.ceil(grids / n) * grid_s + rest
    for mode, expected in (("serial", serial), ("parallel", parallel)):
        steps = farm_sim.job_tasks(frames, grids, workers, mode == "parallel", FILES, render_s, 10, 5, frames_per_grid=k)
        assert farm_sim.makespan(steps, workers) == pytest.approx(expected, rel=1e-12), mode
