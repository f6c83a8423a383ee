"""Camera-path benchmark ([Z23] Table A.1, with the error the thesis does not report): frames per
grid against amortized time per frame and the error against exact per-frame renders, frames
between grids made with and without the disk summary's warp (kernels/paths/summary.py) side by
side in one run; the error-bounded schedule on three paths (thesis, fly-in, climb); the summary's
options against the error.

    python -m bench.paths --device cpu --width 1024 --height 512 --frames 41 --out docs/bench/...json
    python -m bench.paths --device cuda:0 --width 4096 --height 2048 --frames 200 --out docs/bench/...json

Paths: the thesis' (r = 50, θ from 0.40π to 0.45π; here also φ from 0 to 0.5), a fly-in from
r = 40 to r = 8 at θ = 0.45π and a climb across the disk plane from θ = 0.30π to 0.70π at r = 50;
grid method, float32. Times include each frame's copy to the host (beauty and the fate AOV), not
the benchmark's own error measurement (made on the device: bench/preview_error.py). Error: mean and p99 |ΔsRGB| and PSNR of each frame against the exact grid
render of that frame (bench.errors.image_error), averaged over the frames, and the fraction
of pixels whose dominant fate differs from the exact frame's; amortized = (grid builds + summaries
+ frames) / frames.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np

from bench.common import header
from bench.preview_error import PreviewErrors
from kernels import Camera, RenderSettings, preset, render
from kernels.paths.schedule import DEFAULT_ERROR_BOUND, PathRenderer
from kernels.paths.summary import DEFAULT_ANGLES, DEFAULT_SAMPLES
from kernels.session import Session
from kernels.variant import resolve_variant


def _path(frames: int, camera) -> list:
    out = []
    for k in range(frames):
        sc = preset("thesis")
        sc.camera = camera(k / (frames - 1))
        out.append(sc)
    return out


PATHS = {
    "thesis": ("r = 50, theta 0.40pi -> 0.45pi, phi 0 -> 0.5", lambda t: Camera(50.0, (0.40 + 0.05 * t) * math.pi, 0.5 * t)),
    "fly-in": ("r = 40 -> 8, theta = 0.45pi", lambda t: Camera(40.0 - 32.0 * t, 0.45 * math.pi, 0.0)),
    "climb": ("r = 50, theta 0.30pi -> 0.70pi (across the disk plane)", lambda t: Camera(50.0, (0.30 + 0.40 * t) * math.pi, 0.0)),
}  # fmt: skip


def exact_frames(session: Session, scenes, settings) -> tuple[PreviewErrors, float]:
    """Each frame's exact render, kept on the device as its 8-bit sRGB preview and fate (reference
    k is frame k; 6.7 GB for 200 frames at 4096×2048), and the mean ms a frame."""
    refs, ms = PreviewErrors(settings.device), 0.0
    for sc in scenes:
        t0 = time.perf_counter()
        r = render(sc, settings, session=session, aovs=("fate",))
        ms += 1e3 * (time.perf_counter() - t0)
        refs.add(r.beauty, r.aovs["fate"])
    return refs, ms / len(scenes)


def run_path(scenes, settings, exact, warp: bool, **kind) -> dict:
    """One schedule of one path against its exact frames."""
    opts = {k: kind.pop(k) for k in ("angles", "samples") if k in kind}
    path = PathRenderer(scenes, settings, warp=warp, **opts)
    t0 = time.perf_counter()
    keys = path.schedule(**kind)
    errors, fate, judged = [], [], [0.0]

    def on_frame(k, res):
        t1 = time.perf_counter()
        e = exact.error(k, res.beauty, res.aovs["fate"])  # on the device (bench/preview_error.py)
        errors.append(e)
        fate.append(e["fate_mismatch"])
        judged[0] += time.perf_counter() - t1

    path.render(keys, on_frame, aovs=("fate",))
    total_ms = 1e3 * (time.perf_counter() - t0 - judged[0])  # without the host's error measurement
    rep = path.report
    return {
        **kind, **opts, "warp": warp, "grids": len(keys), "keys": keys, "amortized_ms": total_ms / len(scenes),
        "mean_grid_ms": float(np.mean(rep.grid_ms)), "mean_frame_ms": float(np.mean(rep.frame_ms)),
        "mean_summary_ms": float(np.mean(rep.summary_ms)) if rep.summary_ms else 0.0,
        "rays_traced": rep.rays_traced, "probe_rays": rep.probe_rays,
        "error_mean_abs": float(np.mean([e["mean_abs"] for e in errors])),
        "error_p99_abs": float(np.mean([e["p99_abs"] for e in errors])),
        "error_worst_frame_mean_abs": float(max(e["mean_abs"] for e in errors)),
        "psnr_db": float(np.mean([min(e["psnr_db"], 99.0) for e in errors])),
        "fate_mismatch_mean": float(np.mean(fate)), "fate_mismatch_max": float(max(fate)),
    }  # fmt: skip


def show(label: str, row: dict) -> None:
    print(
        f"{label} warp={row['warp']}: {row['grids']} grids, {row['amortized_ms']:.1f} ms a frame, error {255 * row['error_mean_abs']:.3f}/255 "
        f"mean, {255 * row['error_worst_frame_mean_abs']:.3f}/255 worst frame, fate mismatch max {100 * row['fate_mismatch_max']:.2f}%", flush=True,
    )  # fmt: skip


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default=None)
    p.add_argument("--width", type=int, default=1024)
    p.add_argument("--height", type=int, default=512)
    p.add_argument("--frames", type=int, default=41, help="frames of the thesis path (Table A.1: 200)")
    p.add_argument("--path-frames", type=int, default=21, help="frames of each path of the error-bounded schedule")
    p.add_argument("--spacings", default="1,2,4,5,10,20,40")
    p.add_argument("--sweep", default="64,128,256,512", help="summary angles to try (samples likewise), '' to skip")
    p.add_argument("--parts", default="spacing,sweep,paths", help="which parts to run (comma-separated)")
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    variant = resolve_variant(args.device, "float32")
    settings = RenderSettings(width=args.width, height=args.height, device=variant.device, precision="float32", method="grid")
    session = Session()
    scenes = _path(args.frames, PATHS["thesis"][1])
    render(scenes[0], settings, session=session, aovs=())  # warm-up (compile, textures)
    exact, exact_ms = exact_frames(session, scenes, settings)
    print(f"exact per-frame grid renders: {exact_ms:.1f} ms a frame", flush=True)
    parts = set(args.parts.split(","))
    spacing = []
    for k in [int(x) for x in args.spacings.split(",")] if "spacing" in parts else []:
        for warp in (False, True) if k > 1 else (True,):  # one frame per grid: no frame between grids
            spacing.append(run_path(scenes, settings, exact, warp, frames_per_grid=k))
            show(f"thesis, {k} frames/grid", spacing[-1])
    sweep = []
    k_sweep = min(20, args.frames - 1)
    tried = set()
    for value in [int(x) for x in args.sweep.split(",") if x] if "sweep" in parts else []:  # the options, on one span
        for name in ("angles", "samples"):
            opts = {"angles": DEFAULT_ANGLES, "samples": DEFAULT_SAMPLES, name: value}
            if tuple(opts.values()) in tried:
                continue
            tried.add(tuple(opts.values()))
            sweep.append(run_path(scenes[: k_sweep + 1], settings, exact, True, frames_per_grid=k_sweep, **opts))
            show(f"thesis frames 0-{k_sweep}, {opts}", sweep[-1])
    bounded = []
    for name, (desc, camera) in PATHS.items() if "paths" in parts else ():
        pscenes = _path(args.path_frames, camera)
        pexact, pexact_ms = exact_frames(session, pscenes, settings)
        for warp in (False, True):
            row = run_path(pscenes, settings, pexact, warp, error_bound=DEFAULT_ERROR_BOUND)
            row.update(path=name, description=desc, frames=args.path_frames, exact_ms_per_frame=pexact_ms)
            bounded.append(row)
            show(f"{name}, error bound", row)
    report = {
        **header(variant), "width": args.width, "height": args.height,
        "frames": args.frames, "path": PATHS["thesis"][0], "exact_ms_per_frame": exact_ms,
        "runs": spacing, "summary_sweep": sweep, "error_bound_paths": bounded,
    }  # fmt: skip
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(report, f, indent=1)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
