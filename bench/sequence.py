"""Bake Animation through the add-on (pip ``bpy``): every frame exact against stored grids.

    python -m bench.sequence --frames 24 --out docs/bench/2026-12-16_cpu_sequence.json

One process, side by side on the same machine: a keyframed camera path (r 50 → 40 M, θ 0.40π →
0.45π, φ 0 → 0.5, the default hole), float32, adaptive grid, CPU, baked by ``kerr.bake_animation``
with Sequence "Every Frame", then "Stored Grids" at the default error bound (1/255) and at 4
frames per grid, then the stored-grid bake again with nothing left to do (a resume). In Full Sky
mode (1024×512) and in camera mode (960×540 render through a 24 mm lens, 16 px margin, with the
1024×512 small sky). Wall time of the operator (planning, tracing, frame making, EXR writing);
rays traced; the error of each stored-grid frame against the exact frame of the same run
(bench.errors.image_error on the 8-bit sRGB previews), mean over frames and the worst frame.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import tempfile
import time

import bpy
import numpy as np

import kerr_addon
from bench.common import commit
from kernels.paths import plan as sequence
from kerr_addon import bake, presets


def read(path: str) -> np.ndarray:
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(path)
    try:
        return np.asarray(inp.read_image(0, 0, 0, 4, "float"))
    finally:
        inp.close()


def scene_for(mode: str, frames: int, folder: str):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    kerr_addon.register()
    scene = bpy.context.scene
    bpy.ops.kerr.add_black_hole()
    k = scene.kerr
    k.device, k.precision, k.method, k.bake_folder = "CPU", "FLOAT32", "GRID", folder + "/"
    k.bake_mode = mode
    k.bake_width, k.bake_height = 1024, 512
    k.sky_width, k.sky_height = 1024, 512
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 960, 540, 100
    scene.camera.data.lens = 24.0
    scene.frame_start, scene.frame_end = 1, frames
    for f, r, th, ph in ((1, 50.0, 0.40, 0.0), (frames, 40.0, 0.45, 0.5)):
        presets.place_scene_camera(scene, r, th * math.pi, ph)
        scene.camera.keyframe_insert("location", frame=f)
    track = scene.camera.constraints.new("TRACK_TO")  # aimed at the hole on every frame
    track.target, track.track_axis, track.up_axis = k.black_hole, "TRACK_NEGATIVE_Z", "UP_Y"
    return scene


def layers_of(mode: str) -> tuple[str, ...]:
    return ("camera", "sky") if mode == "CAMERA" else ("sky",)


def run(scene, method: str, per_grid: int, rays_counter: list) -> dict:
    k = scene.kerr
    k.sequence_method, k.sequence_frames_per_grid = method, per_grid
    rays_counter.clear()
    t0 = time.perf_counter()
    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}
    wall = time.perf_counter() - t0
    out = {"sequence": method, "frames_per_grid": per_grid or None, "wall_s": round(wall, 3), "rays": int(sum(rays_counter))}
    if method == "GRIDS":
        plan = sequence.load_plan(bake.bake_folder(scene))
        out["keys"] = {r["layer"]: r["keys"] for r in plan.data["runs"]}
        out["runs"] = len(plan.data["runs"])
        out["grids"] = len(plan.grids)
    return out


def frames_of(scene, mode: str, frames: int) -> dict:
    return {(f, layer): read(bake.sequence_path(scene, f, layer)) for f in range(1, frames + 1) for layer in layers_of(mode)}


def errors(test: dict, exact: dict) -> dict:
    from bench.errors import image_error

    out = {}
    for layer in sorted({layer for _f, layer in exact}):
        e = [image_error(test[key], exact[key]) for key in sorted(exact) if key[1] == layer]
        out[layer] = {
            "mean_abs_255": round(255 * float(np.mean([x["mean_abs"] for x in e])), 4),
            "worst_frame_mean_abs_255": round(255 * max(x["mean_abs"] for x in e), 4),
            "p99_abs_255": round(255 * float(np.mean([x["p99_abs"] for x in e])), 3),
            "psnr_db_min": round(min(x["psnr_db"] for x in e), 2),
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--modes", default="FULL_SKY,CAMERA")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    from kernels import Tracer

    rays: list[int] = []
    trace = Tracer.trace

    def counting(self, looks, *a, **kw):
        rays.append(int(looks.shape[0]))
        return trace(self, looks, *a, **kw)

    Tracer.trace = counting
    import warp as wp

    report = {
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "host": platform.node(), "commit": commit(), "cpu_count": os.cpu_count(),
        "machine": "shared with other jobs (timings vary; compare within one run)", "device": "cpu",
        "warp": wp.config.version, "frames": args.frames, "precision": "float32", "method": "grid",
        "path": "r 50 -> 40 M, theta 0.40pi -> 0.45pi, phi 0 -> 0.5 (linear in location), Track To the hole",
        "modes": {},
    }  # fmt: skip
    for mode in args.modes.split(","):
        folder = tempfile.mkdtemp(prefix="kerr_bench_seq_")
        try:
            scene = scene_for(mode, args.frames, folder)
            assert bpy.ops.kerr.bake_sky() == {"FINISHED"}  # kernels loaded and textures read before timing
            runs = [run(scene, "EXACT", 0, rays)]
            exact = frames_of(scene, mode, args.frames)
            for per_grid in (0, 4):
                runs.append(run(scene, "GRIDS", per_grid, rays))
                runs[-1]["error_vs_exact"] = errors(frames_of(scene, mode, args.frames), exact)
                if per_grid == 0:
                    runs.append(dict(run(scene, "GRIDS", 0, rays), resume=True))
            base = runs[0]["wall_s"]
            for r in runs:
                r["wall_vs_exact"] = round(r["wall_s"] / base, 3)
            report["modes"][mode] = {"sizes": "1024x512 sky" if mode == "FULL_SKY" else "992x572 camera + 1024x512 sky",
                                     "runs": runs}  # fmt: skip
            print(json.dumps(report["modes"][mode], indent=1), flush=True)
        finally:
            kerr_addon.unregister()
            shutil.rmtree(folder, ignore_errors=True)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(report, f, indent=1)


if __name__ == "__main__":
    main()
