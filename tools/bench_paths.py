"""Camera-path benchmark ([Z23] Table A.1, with the error the thesis does not report): frames per
grid against amortized time per frame and the error against exact per-frame renders.

    python tools/bench_paths.py --device cpu --width 1024 --height 512 --frames 41 --out docs/bench/...json

The thesis path: r = 50, θ from 0.40π to 0.45π (here also φ from 0 to 0.5), grid method, float32.
Error: mean and p99 |ΔsRGB| and PSNR of each interpolated frame against the exact grid render of
that frame (kernels.bench_grid.image_error), averaged over the frames; amortized = (grid builds +
frames) / frames. The error-bounded schedule is run at the default bound as well.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402
import warp as wp  # noqa: E402

from kernels import Camera, RenderSettings, preset  # noqa: E402
from kernels.bench_grid import image_error  # noqa: E402
from kernels.paths.schedule import DEFAULT_ERROR_BOUND, PathRenderer  # noqa: E402
from kernels.session import Session  # noqa: E402
from kernels.variant import device_name, resolve_variant  # noqa: E402


def thesis_path(frames: int):
    out = []
    for k in range(frames):
        t = k / (frames - 1)
        sc = preset("thesis")
        sc.camera = Camera(50.0, (0.40 + 0.05 * t) * math.pi, 0.5 * t)
        out.append(sc)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default=None)
    p.add_argument("--width", type=int, default=1024)
    p.add_argument("--height", type=int, default=512)
    p.add_argument("--frames", type=int, default=41)
    p.add_argument("--spacings", default="1,2,4,5,10,20,40")
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    variant = resolve_variant(args.device, "float32")
    settings = RenderSettings(width=args.width, height=args.height, device=variant.device, precision="float32", method="grid")
    scenes = thesis_path(args.frames)
    session = Session()
    session.render(scenes[0], settings, aovs=())  # warm-up (compile, textures)
    t0 = time.perf_counter()
    exact = [session.render(sc, settings, aovs=()).beauty for sc in scenes]
    exact_ms = 1e3 * (time.perf_counter() - t0) / len(scenes)
    print(f"exact per-frame grid renders: {exact_ms:.1f} ms a frame", flush=True)
    rows = []
    runs = [("frames_per_grid", int(k)) for k in args.spacings.split(",")] + [("error_bound", DEFAULT_ERROR_BOUND)]
    for kind, value in runs:
        path = PathRenderer(scenes, settings)
        t0 = time.perf_counter()
        keys = path.schedule(**{kind: value})
        errors = []
        path.render(keys, lambda k, res: errors.append(image_error(res.beauty, exact[k])), aovs=())
        total_ms = 1e3 * (time.perf_counter() - t0)
        row = {
            kind: value, "grids": len(keys), "keys": keys, "amortized_ms": total_ms / len(scenes),
            "mean_grid_ms": float(np.mean(path.report.grid_ms)), "mean_frame_ms": float(np.mean(path.report.frame_ms)),
            "rays_traced": path.report.rays_traced, "probe_rays": path.report.probe_rays,
            "error_mean_abs": float(np.mean([e["mean_abs"] for e in errors])),
            "error_p99_abs": float(np.mean([e["p99_abs"] for e in errors])),
            "error_worst_frame_mean_abs": float(max(e["mean_abs"] for e in errors)),
            "psnr_db": float(np.mean([min(e["psnr_db"], 99.0) for e in errors])),
        }  # fmt: skip
        rows.append(row)
        print(f"{kind}={value:g}: {len(keys)} grids, {row['amortized_ms']:.1f} ms a frame, "
              f"error {255 * row['error_mean_abs']:.3f}/255 mean, {255 * row['error_worst_frame_mean_abs']:.3f}/255 worst frame", flush=True)
    report = {
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "host": platform.node(), "device": variant.device,
        "card": device_name(variant), "warp": wp.config.version, "width": args.width, "height": args.height,
        "frames": args.frames, "path": "r = 50, theta 0.40pi -> 0.45pi, phi 0 -> 0.5", "exact_ms_per_frame": exact_ms,
        "runs": rows,
    }  # fmt: skip
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(report, f, indent=1)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
