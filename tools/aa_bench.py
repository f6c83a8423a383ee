"""Edge anti-aliasing against the issue's reference: per pixel at 16×16 rays, box-filtered.

    python tools/aa_bench.py --device cpu --out docs/bench/antialias.json

For each method (per pixel, adaptive grid) and ``--samples`` setting, renders the shot and
reports the mean and p99 absolute error (linear RGB, mean over channels) over the edge pixels
(whose 256 reference rays do not share one fate), the rays traced (the grid's own and the edge
pixels' sub-pixel rays) and the wall time (after a warm-up render of each method, so that no row
pays for compiling kernels). The reference is the per-pixel renderer at 16× the resolution (its
pixel centres are every pixel's 16×16 sub-pixel lattice), box-filtered.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from dataclasses import replace

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from kernels import RenderSettings, preset, render  # noqa: E402
from kernels.variant import device_name, resolve_variant  # noqa: E402

REF = 16


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--width", type=int, default=96)
    p.add_argument("--height", type=int, default=48)
    p.add_argument("--methods", default="pixel,grid")
    p.add_argument("--out", default="docs/bench/antialias.json")
    a = p.parse_args(argv)
    scene = preset("thesis")
    base = RenderSettings(width=a.width, height=a.height, projection="pinhole", fov_deg=30.0, device=a.device)
    t0 = time.perf_counter()
    big = render(scene, replace(base, width=a.width * REF, height=a.height * REF), aovs=("fate",))
    ref_s = time.perf_counter() - t0
    h, w = a.height, a.width
    ref = big.beauty[..., :3].reshape(h, REF, w, REF, 3).mean(axis=(1, 3))
    fate = big.aovs["fate"].reshape(h, REF, w, REF)
    edge = fate.min(axis=(1, 3)) != fate.max(axis=(1, 3))
    rows = []
    for method in a.methods.split(","):
        render(scene, replace(base, method=method, samples=4), aovs=())  # warm-up: kernels loaded or compiled
        for samples in (1, 4, 9, 16, 64, 256):
            t0 = time.perf_counter()
            r = render(scene, replace(base, method=method, samples=samples), aovs=())
            dt = time.perf_counter() - t0
            err = np.abs(r.beauty[..., :3] - ref).mean(axis=-1)[edge]
            rays = r.stats.get("rays_traced", w * h) + r.stats.get("aa_rays", 0)
            rows.append({"method": method, "samples": samples, "mean_edge_error": float(err.mean()),
                         "p99_edge_error": float(np.percentile(err, 99)), "rays": int(rays), "rays_per_pixel": rays / (w * h),
                         "aa_rays": int(r.stats.get("aa_rays", 0)), "edge_pixels_found": r.stats.get("aa_edge_pixels", 0),
                         "seconds": dt})  # fmt: skip
            print(rows[-1], flush=True)
    report = {
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "card": device_name(resolve_variant(a.device, "float64")),
        "scene": "thesis (stars, blackbody disk), pinhole fov 30", "width": w, "height": h,
        "settings": "float64, default tolerance; grid: default levels and deformation bound", "commit": _commit(),
        "reference": {"rays_per_pixel": REF * REF, "rays": int(w * h * REF * REF), "seconds": ref_s,
                      "edge_pixels": int(edge.sum()), "mean_rgb": float(ref.mean())},
        "rows": rows,
    }  # fmt: skip
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with open(a.out, "w") as f:
        json.dump(report, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
