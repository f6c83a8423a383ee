"""bench/farm_sim.py's farm model against the closed forms of docs/FARM.md ("Throughput")."""

from __future__ import annotations

import math

import pytest

from bench import farm_sim

FILES = {"cpu_file_s": {"grid_setup": 0.5, "grid_load": 2.0, "grid_save": 3.0, "exr_read": 0.25, "exr_write": 1.0}}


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
        steps = farm_sim.job_tasks(frames, grids, workers, mode == "parallel", FILES, render_s, 10, 5)
        assert farm_sim.makespan(steps, workers) == pytest.approx(expected, rel=1e-12), mode
