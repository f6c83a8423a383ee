"""Farm throughput of a stored-grid sequence (docs/FARM.md, "Throughput"): measured files, simulated farm.

``measure`` makes real grid and frame files at a size (default 4096x2048: a 4K sequence) with the
engine on this machine (a camera path in r, θ, φ; grids every ``--frames-per-grid`` frames) and
records their bytes and the device-independent file costs on this CPU: saving and loading a grid
(.npz, zip), writing a sky EXR (OpenImageIO, zip) and reading it back (what the render step's
Blender does). ``simulate`` runs the OpenJD job of kerr_addon/farm (steps after steps, chunks of
frames, one task per free worker) on N identical GPU workers with per-step times: the GPU kernel
times of docs/BENCHMARKS.md (H100) and the file costs measured here, and writes frames per hour
with the grid step serial (one task) and parallel (a Grids step of N tasks), and the shared
storage the job needs.

    python -m bench.farm_sim measure --out docs/bench/DATE_cpu_farm_files_4096.json
    python -m bench.farm_sim simulate --files docs/bench/DATE_cpu_farm_files_4096.json --out docs/bench/DATE_farm_sim_240x4096.json
"""

from __future__ import annotations

import argparse
import heapq
import json
import math
import os
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# Per-step GPU times, H100, 4096x2048 float32 grid (docs/history/BENCHMARKS-2026-12.md, 2026-12-16
# "end-to-end frame time with an engine session"): trace 10.4 ms for a full grid, frame generation 3.7-3.9 ms,
# session frame wall 130.4 ms without a file (so ~112 ms of host-side work beyond the two kernels,
# not profiled), EXR writer 311 ms a frame (float32 beauty).
GPU = {"grid_trace_s": 0.0104, "frame_gen_s": 0.0039, "frame_host_s": 0.112, "exr_write_s": 0.311}
TASK_START_S = 6.0  # a task's Blender start, file load and kernel load: ~4.4-7.5 s measured here (the pip-bpy stand-in on this CPU)


def measure(args) -> dict:
    import numpy as np

    from kernels import cli, io
    from kernels.grid import store
    from kernels.paths import plan as sequence
    from kernels.paths.schedule import new_grid
    from kernels.pipeline import resolve_render

    from bench.farm_devices import frame_inputs

    cli.install_shipped_kernels(args.device)
    out = {"tool": "bench/farm_sim.py measure", "created": time.strftime("%Y-%m-%dT%H:%M:%S"), "device": args.device,
           "width": args.width, "height": args.height, "frames": args.frames, "frames_per_grid": args.frames_per_grid}  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="kerr_farm_files_") as work:
        t0 = time.perf_counter()
        plan = sequence.write_plan(work, frame_inputs(args.frames, args.width, args.height, args.device), None, args.frames_per_grid)
        t1 = time.perf_counter()
        sequence.bake_grids(plan, device=args.device)
        t2 = time.perf_counter()
        sequence.bake_frames(plan, device=args.device)
        t3 = time.perf_counter()
        grid_files = [os.path.join(work, g["file"]) for g in plan.grids]
        frame_files = [os.path.join(work, sequence.frame_file("sky", f)) for f in plan.frames]
        out["plan_bytes"] = os.path.getsize(plan.path)
        out["grid_bytes"] = [os.path.getsize(p) for p in grid_files]
        out["frame_bytes"] = [os.path.getsize(p) for p in frame_files]
        out["engine_wall_s"] = {"plan": t1 - t0, "grids": t2 - t1, "frames": t3 - t2}
        entry = plan.grids[0]
        inp = plan.input(entry["frame"], entry["layer"], args.device)
        news, loads, saves = [], [], []
        for _ in range(args.repeat):
            s = time.perf_counter()
            empty = new_grid(resolve_render(inp.scene, inp.settings), inp.settings)  # what the frames step sets up before it loads a grid
            news.append(time.perf_counter() - s)
            s = time.perf_counter()
            grid = store.load(grid_files[0], empty)
            loads.append(time.perf_counter() - s)
            s = time.perf_counter()
            store.save(grid, os.path.join(work, "again.npz"))
            saves.append(time.perf_counter() - s)
        header = io.read_exr_header(frame_files[0])
        import OpenImageIO as oiio

        writes, reads = [], []
        for _ in range(args.repeat):
            s = time.perf_counter()
            buf = oiio.ImageBuf(frame_files[0])
            pixels = buf.get_pixels(oiio.FLOAT)
            reads.append(time.perf_counter() - s)
            s = time.perf_counter()
            io.write_exr(os.path.join(work, "again.exr"), np.ascontiguousarray(pixels), None, header)
            writes.append(time.perf_counter() - s)
        out["cpu_file_s"] = {"grid_setup": min(news), "grid_load": min(loads), "grid_save": min(saves), "exr_read": min(reads), "exr_write": min(writes)}
        out["exr_format"] = f"{buf.spec().format} x {buf.spec().nchannels}, {buf.spec().get_string_attribute('compression')}"
    return out


class Task:
    def __init__(self, step: str, seconds: float):
        self.step, self.seconds = step, seconds


def key_frames(frames: int, grids: int, frames_per_grid: int | None = None) -> list[int]:
    """The key frames of frames 0..frames-1: with ``frames_per_grid`` K, as the engine's schedule
    places them (every K-th frame and the last: kernels/paths/schedule.py); else ``grids`` at
    uniform spacing, both ends included (the same where K divides frames − 1)."""
    if frames_per_grid is not None:
        return sorted(set(range(0, frames, frames_per_grid)) | {frames - 1})
    if grids == 1:
        return [0]
    k = math.ceil((frames - 1) / (grids - 1))
    return sorted({min(i * k, frames - 1) for i in range(grids)})


def span(keys: list[int], frame: int) -> tuple[int, int]:
    """The two key frames whose grids make ``frame`` (sequence.Plan.span's pairing)."""
    for i, j in zip(keys, keys[1:]):
        if i <= frame < j or frame == j == keys[-1]:
            return i, j
    return keys[0], keys[0]


def job_tasks(frames: int, grids: int, workers: int, parallel: bool, files: dict, render_s: float,
              frames_per_task: int, renders_per_task: int, frames_per_grid: int | None = None) -> list[list[Task]]:  # fmt: skip
    """The job's steps (each a list of tasks), in dependency order, with each task's seconds
    (``frames_per_grid``: the key frames the engine's schedule gives it, see :func:`key_frames`)."""
    f = files["cpu_file_s"]
    grid_s = GPU["grid_trace_s"] + f["grid_save"]
    frame_s = GPU["frame_gen_s"] + GPU["frame_host_s"] + GPU["exr_write_s"]  # bake_frames writes each EXR before the next frame
    steps = []
    if not parallel:
        steps.append([Task("PlanAndGrids", TASK_START_S + grids * grid_s)])
    else:
        n = min(workers, grids)
        steps.append([Task("Plan", TASK_START_S)])
        steps.append([Task("Grids", TASK_START_S + len(range(i * grids // n, (i + 1) * grids // n)) * grid_s) for i in range(n)])
    keys = key_frames(frames, grids, frames_per_grid)
    chunk_tasks = []
    for a in range(0, frames, frames_per_task):
        c = min(frames_per_task, frames - a)
        needed = {x for frame in range(a, a + c) for x in span(keys, frame)}  # each grid of the chunk's spans loaded once
        chunk_tasks.append(Task("Frames", TASK_START_S + len(needed) * (f["grid_setup"] + f["grid_load"]) + c * frame_s))
    steps.append(chunk_tasks)
    steps.append([Task("Render", TASK_START_S + min(renders_per_task, frames - a) * (f["exr_read"] + render_s))
                  for a in range(0, frames, renders_per_task)])  # fmt: skip
    return steps


def makespan(steps: list[list[Task]], workers: int) -> float:
    """Each step starts when the previous one has finished (OpenJD step dependencies); its tasks
    go to the first free worker."""
    t = 0.0
    for tasks in steps:
        free = [t] * workers
        heapq.heapify(free)
        end = t
        for task in tasks:
            start = heapq.heappop(free)
            heapq.heappush(free, start + task.seconds)
            end = max(end, start + task.seconds)
        t = end
    return t


def simulate(args) -> dict:
    with open(args.files) as fh:
        files = json.load(fh)
    grid_bytes = sum(files["grid_bytes"]) / len(files["grid_bytes"])
    frame_bytes = sum(files["frame_bytes"]) / len(files["frame_bytes"])
    rows = []
    for k in args.frames_per_grid:
        grids = math.ceil((args.frames - 1) / k) + 1
        for render_s in args.render_s:
            for n in args.workers:
                row = {"frames_per_grid": k, "grids": grids, "render_s": render_s, "workers": n}
                for mode in ("serial", "parallel"):
                    steps = job_tasks(args.frames, grids, n, mode == "parallel", files, render_s, args.frames_per_task,
                                      args.renders_per_task, k)  # fmt: skip
                    span = makespan(steps, n)
                    row[mode] = {"makespan_s": span, "frames_per_hour": args.frames * 3600.0 / span,
                                 "grid_step_s": sum(makespan([s], n) for s in steps[: 1 if mode == "serial" else 2])}  # fmt: skip
                rows.append(row)
    return {
        "tool": "bench/farm_sim.py simulate", "created": time.strftime("%Y-%m-%dT%H:%M:%S"), "frames": args.frames,
        "width": files["width"], "height": files["height"], "files": os.path.relpath(args.files, REPO),
        "gpu_step_s": GPU, "gpu_source": "docs/BENCHMARKS.md, H100 80GB HBM3, 4096x2048 float32 grid (2026-12-16)",
        "cpu_file_s": files["cpu_file_s"], "cpu_file_source": "measured on this 2-core CPU (shared machine) by farm_sim measure",
        "task_start_s": TASK_START_S, "task_start_source": "measured on this CPU: openjd run of the pip-bpy blender stand-in",
        "frames_per_task": args.frames_per_task, "renders_per_task": args.renders_per_task,
        "storage": {"grid_bytes": grid_bytes, "frame_bytes": frame_bytes, "plan_bytes_measured": files["plan_bytes"],
                    "per_frames_per_grid": {str(k): {"grids": math.ceil((args.frames - 1) / k) + 1,
                                                     "bytes": (math.ceil((args.frames - 1) / k) + 1) * grid_bytes + args.frames * frame_bytes}
                                            for k in args.frames_per_grid}},
        "rows": rows,
    }  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    m = sub.add_parser("measure")
    m.add_argument("--device", default="cpu")
    m.add_argument("--width", type=int, default=4096)
    m.add_argument("--height", type=int, default=2048)
    m.add_argument("--frames", type=int, default=3)
    m.add_argument("--frames-per-grid", type=int, default=2)
    m.add_argument("--repeat", type=int, default=3)
    m.add_argument("--out", required=True)
    s = sub.add_parser("simulate")
    s.add_argument("--files", required=True, help="the JSON of `measure`")
    s.add_argument("--frames", type=int, default=240)
    s.add_argument("--frames-per-grid", type=int, nargs="+", default=[1, 4, 10, 40])
    s.add_argument("--workers", type=int, nargs="+", default=[1, 2, 4, 8, 16, 32])
    s.add_argument("--render-s", type=float, nargs="+", default=[0.0, 60.0], help="Blender's own render time a frame")
    s.add_argument("--frames-per-task", type=int, default=10)
    s.add_argument("--renders-per-task", type=int, default=5)
    s.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    result = measure(args) if args.command == "measure" else simulate(args)
    with open(args.out, "w") as f:
        json.dump(result, f, indent=1)
    if args.command == "simulate":
        for r in result["rows"]:
            print(f"K={r['frames_per_grid']:>2} grids={r['grids']:>3} render={r['render_s']:>4.0f}s N={r['workers']:>2}: "
                  f"serial {r['serial']['frames_per_hour']:8.0f} f/h, parallel {r['parallel']['frames_per_hour']:8.0f} f/h")  # fmt: skip
    else:
        print(json.dumps({key: result[key] for key in ("grid_bytes", "frame_bytes", "cpu_file_s", "engine_wall_s")}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
