"""Edge anti-aliasing against a supersampled reference: per pixel at 16×16 rays, box-filtered.

    python -m bench.antialias --device cpu --out docs/bench/antialias.json

For each method (per pixel, adaptive grid) and ``--samples`` setting, renders the shot and
reports the mean and p99 absolute error (linear RGB, mean over channels) over the edge pixels
(whose 256 reference rays do not share one fate), the rays traced (the grid's own and the edge
pixels' sub-pixel rays) and the wall time (after a warm-up render of each method, so that no row
pays for compiling kernels). The reference is the per-pixel renderer at 16× the resolution (its
pixel centres are every pixel's 16×16 sub-pixel lattice), box-filtered.

    python -m bench.antialias --path --device cpu --out docs/bench/paths_antialias.json

``--path``: the same for a frame made between two grids (kernels/paths/) at mid-span on the thesis
path (r = 50, θ 0.40π → 0.45π, φ 0 → 0.5 in ``--frames`` frames; frame F/2 from the key frames
F/2 ± ``--spans``/2, the warp of the disk summary on), per span and samples 1/4/16/64: the edge
error against that frame's own reference as above, the rays (the two grids', the edge pixels'),
and the whole frame's mean and p99 |ΔsRGB| (bench.errors.image_error) against the exact grid
render of the same frame with the same samples (the still's AA), whose edge error is listed too.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace

import numpy as np

from bench.common import commit, write_json
from kernels import RenderSettings, preset, render
from kernels.variant import device_name, resolve_variant

REF = 16


def reference(scene, settings) -> tuple[np.ndarray, np.ndarray, float]:
    """The per-pixel render at 16×16 rays a pixel, box-filtered; the edge pixels (whose 256 rays do
    not share one fate); its seconds."""
    t0 = time.perf_counter()
    big = render(scene, replace(settings, method="pixel", samples=1, width=settings.width * REF, height=settings.height * REF), aovs=("fate",))
    h, w = settings.height, settings.width
    ref = big.beauty[..., :3].reshape(h, REF, w, REF, 3).mean(axis=(1, 3))
    fate = big.aovs["fate"].reshape(h, REF, w, REF)
    return ref, fate.min(axis=(1, 3)) != fate.max(axis=(1, 3)), time.perf_counter() - t0


def edge_error(beauty: np.ndarray, ref: np.ndarray, edge: np.ndarray) -> dict:
    err = np.abs(beauty[..., :3] - ref).mean(axis=-1)[edge]
    return {"mean_edge_error": float(err.mean()), "p99_edge_error": float(np.percentile(err, 99))}


def path_rows(base: RenderSettings, frames: int, spans: list[int]) -> tuple[dict, list[dict]]:
    """Rows of ``--path`` (module docstring)."""
    from kernels import Camera
    from bench.errors import image_error
    from kernels.paths.schedule import PathRenderer

    scenes = []
    for k in range(frames):
        t = k / (frames - 1)
        sc = preset("thesis")
        sc.camera = Camera(50.0, (0.40 + 0.05 * t) * math.pi, 0.5 * t)
        scenes.append(sc)
    m = frames // 2
    ref, edge, ref_s = reference(scenes[m], base)
    info = {"path": "thesis: r = 50, theta 0.40pi -> 0.45pi, phi 0 -> 0.5", "frames": frames, "frame": m,
            "camera": [scenes[m].camera.r, scenes[m].camera.theta, scenes[m].camera.phi], "reference_seconds": ref_s,
            "edge_pixels": int(edge.sum()), "mean_rgb": float(ref.mean())}  # fmt: skip
    render(scenes[m], replace(base, method="grid", samples=4), aovs=())  # warm-up: kernels loaded or compiled
    rows, stills = [], {}
    for span in spans:
        i, j = m - span // 2, m + span - span // 2
        path = PathRenderer(scenes, base)
        path.frame(m, i, j, antialias=False)  # grids, summaries and the warp built, frame kernels warm
        grid_rays = path.report.rays_traced
        for samples in (1, 4, 16, 64):
            path.settings = replace(base, samples=samples)  # grids do not depend on samples
            t0 = time.perf_counter()
            bf = path.frame(m, i, j)
            beauty = bf.beauty()
            dt = time.perf_counter() - t0
            if samples not in stills:
                stills[samples] = render(scenes[m], replace(base, method="grid", samples=samples), aovs=())
            still = stills[samples]
            whole = image_error(beauty, still.beauty)
            aa = bf.aa_stats
            rows.append({
                "span": [i, j], "frames_per_grid": span, "alpha": bf._made[0], "samples": samples, **edge_error(beauty, ref, edge),
                "grid_rays": int(grid_rays), "aa_rays": int(aa.get("aa_rays", 0)), "edge_pixels_found": int(aa.get("aa_edge_pixels", 0)),
                "frame_seconds": dt, "aa_ms": aa.get("aa_ms", 0.0),
                "whole_mean_abs_srgb_vs_exact_aa": whole["mean_abs"], "whole_p99_abs_srgb_vs_exact_aa": whole["p99_abs"],
                "whole_psnr_db_vs_exact_aa": whole["psnr_db"],
                "exact_still": {**edge_error(still.beauty, ref, edge), "rays": int(still.stats["rays_traced"] + still.stats.get("aa_rays", 0)),
                                "aa_rays": int(still.stats.get("aa_rays", 0)), "edge_pixels_found": int(still.stats.get("aa_edge_pixels", 0))},
            })  # fmt: skip
            print(rows[-1], flush=True)
    return info, rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--width", type=int, default=96)
    p.add_argument("--height", type=int, default=48)
    p.add_argument("--methods", default="pixel,grid")
    p.add_argument("--out", default="docs/bench/antialias.json")
    p.add_argument("--path", action="store_true", help="a frame between grids on the thesis path (module docstring)")
    p.add_argument("--frames", type=int, default=41)
    p.add_argument("--spans", default="10,40", help="frames per grid of the spans around the middle frame")
    p.add_argument("--precision", default="float64")
    a = p.parse_args(argv)
    scene = preset("thesis")
    base = RenderSettings(width=a.width, height=a.height, projection="pinhole", fov_deg=30.0, device=a.device, precision=a.precision)
    if a.path:
        info, rows = path_rows(replace(base, method="grid"), a.frames, [int(x) for x in a.spans.split(",")])
        report = {
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "card": device_name(resolve_variant(a.device, a.precision)),
            "scene": "thesis (stars, blackbody disk), pinhole fov 30", "width": a.width, "height": a.height, "commit": commit(),
            "settings": f"{a.precision}, default tolerance; grid: default levels and deformation bound; disk summary warp on",
            "errors": "edge: |linear RGB| (mean of channels) against the 16x16 box-filtered per-pixel reference of the frame; "
                      "whole: |sRGB 8-bit| / 255 against the exact grid render of the frame with the same samples",
            "reference": {"rays_per_pixel": REF * REF, "rays": int(a.width * a.height * REF * REF), **info},
            "rows": rows,
        }  # fmt: skip
        write_json(a.out, report)
        return 0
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
        "settings": "float64, default tolerance; grid: default levels and deformation bound", "commit": commit(),
        "reference": {"rays_per_pixel": REF * REF, "rays": int(w * h * REF * REF), "seconds": ref_s,
                      "edge_pixels": int(edge.sum()), "mean_rgb": float(ref.mean())},
        "rows": rows,
    }  # fmt: skip
    write_json(a.out, report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
