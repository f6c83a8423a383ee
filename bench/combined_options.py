"""4K frame times of the engine's kernel options as a user gets them, for one GPU call: a moving
camera on the adaptive grid (float32, 16 edge samples, a new grid each frame, the animation path of
bench/perf_sweep.py) and per-pixel float64 at tolerance 1e-8; the options come from
``$KERR_KERNEL_OPTIONS`` or the engine's defaults (kernels/variant.py), so run it once per option
set, in turn, on one warm machine:

    python -m bench.combined_options --device cuda:0 [--half]

Results: docs/bench/2026-12-22_h100_combined_options_9b53b4b.txt.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from dataclasses import replace

import warp as wp

from bench.perf_sweep import path_cameras
from kernels import RenderSettings, preset, render
from kernels.session import Session


def timed(fn) -> float:
    wp.synchronize()
    t0 = time.perf_counter()
    fn()
    wp.synchronize()
    return 1e3 * (time.perf_counter() - t0)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--width", type=int, default=4096)
    p.add_argument("--height", type=int, default=2048)
    p.add_argument("--frames", type=int, default=14, help="grid frames (the first 3 are warm-up)")
    p.add_argument("--half", action="store_true", help="the beauty handed over as float16, as an EXR stores it")
    args = p.parse_args(argv)
    scene, session = preset("thesis"), Session()
    grid = RenderSettings(width=args.width, height=args.height, method="grid", precision="float32", device=args.device, samples=16)
    dtype = "float16" if args.half else "float32"
    ms = [timed(lambda c=c: render(replace(scene, camera=c), grid, session=session, aovs=(), beauty_dtype=dtype))
          for c in path_cameras(args.frames)]  # fmt: skip
    pixel = RenderSettings(width=args.width, height=args.height, method="pixel", precision="float64", device=args.device,
                           samples=1, tolerance=1e-8)  # fmt: skip
    render(scene, pixel, session=session, aovs=())
    ms64 = [timed(lambda: render(scene, pixel, session=session, aovs=())) for _ in range(3)]
    print(os.environ.get("KERR_KERNEL_OPTIONS", "(engine defaults)"), dtype,
          f"grid median {statistics.median(ms[3:]):.2f} ms", [round(x, 1) for x in ms[3:]],
          f"per-pixel float64 median {statistics.median(ms64):.2f} ms")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
