"""The renderer benchmark, ``python -m bench`` (``make bench``): one JSON file.

Per-pixel renderer on the thesis scene (1024×512 on CPU, 4096×2048 on CUDA) and the same view
without the disk, for a sweep of precisions and tolerances: rays/s, steps, ``render()`` walls and
the accuracy each setting buys, measured against a float64 reference at a much tighter tolerance
in the same run (disk radius error, celestial direction error, and how far the shadow/disk edges
moved in pixels); then the adaptive grid against per pixel on four scenes (bench/grid.py) unless
``--pixel-only``. Times are the best of ``--repeat`` warm, device-synchronised runs (compiling is
excluded). Figures per device: docs/BENCHMARKS.md.
"""

from __future__ import annotations

import time

import numpy as np
import warp as wp

from bench.common import header, write_json
from bench.errors import REFERENCE as _REFERENCE, angle_between
from bench.grid import bench_grid, render_wall_ms
from kernels.cli_args import Parser, count
from kernels.pixel import shade
from kernels.projection import pixel_looks
from kernels.resolved import resolve
from kernels.scene import RenderSettings, preset
from kernels.textures import SceneTextures
from kernels.tracer import Tracer
from kernels.variant import device_name, resolve_variant

SWEEP = (("float32", 1e-4), ("float32", 1e-5), ("float32", 1e-6), ("float64", 1e-6), ("float64", 1e-8), ("float64", 1e-10))
REFERENCE = (_REFERENCE["precision"], _REFERENCE["tolerance"])  # bench/errors.py


def _time_trace(tracer: Tracer, looks, repeat: int) -> tuple[float, object]:
    batch = tracer.trace(looks)  # warm-up (compiles on first use)
    best = float("inf")
    for _ in range(repeat):
        wp.synchronize_device(tracer.variant.device)
        t0 = time.perf_counter()
        batch = tracer.trace(looks)
        best = min(best, time.perf_counter() - t0)
    return best, batch


def _edge_pixels(mask: np.ndarray) -> int:
    """Pixels of ``mask`` with a 4-neighbour outside it (horizontal neighbours wrap)."""
    m = mask
    inner = m & np.roll(m, 1, 1) & np.roll(m, -1, 1)
    inner[1:] &= m[:-1]
    inner[:-1] &= m[1:]
    return int(np.count_nonzero(m & ~inner))


def accuracy(d: dict, ref: dict, shape: tuple[int, int]) -> dict:
    """Errors of a traced batch ``d`` against the reference batch ``ref`` (both ``RayBatch.numpy()``)."""
    f, fr = d["fate"], ref["fate"]
    out: dict = {"fate_mismatch_fraction": float(np.mean(f != fr))}
    both_disk = (f == 2) & (fr == 2)
    if both_disk.any():
        rel = np.abs(d["hit"][both_disk, 0] / ref["hit"][both_disk, 0] - 1.0)
        out["disk_r_rel_p99"] = float(np.percentile(rel, 99))
        out["disk_r_rel_max"] = float(rel.max())
    both_sky = (f == 0) & (fr == 0)
    if both_sky.any():
        ang = angle_between(d["sky"][both_sky, 0], d["sky"][both_sky, 1], ref["sky"][both_sky, 0], ref["sky"][both_sky, 1])
        out["sky_angle_p99_rad"] = float(np.percentile(ang, 99))
        out["sky_angle_max_rad"] = float(ang.max())
    # Edge displacement in pixels: pixels that changed class / length of the class boundary.
    for name, k in (("shadow", 1), ("disk", 2)):
        ref_mask = (fr == k).reshape(shape)
        edge = _edge_pixels(ref_mask)
        flipped = int(np.count_nonzero((f == k) != (fr == k)))
        out[f"{name}_edge_shift_px"] = flipped / edge if edge else 0.0
    out["unresolved_fraction"] = float(np.mean(f == 3))
    return out


def bench_scene(name: str):
    """``thesis``, or ``thesis-nodisk`` (the same view without the disk: the whole shadow edge is
    open to the sky, so the edge-shift figure measures the shadow itself)."""
    if name == "thesis-nodisk":
        scene = preset("thesis")
        scene.disk = None
        return scene
    return preset(name)


def bench_pixel(device: str | None, width: int, height: int, repeat: int, scene_name: str = "thesis") -> list[dict]:
    scene = bench_scene(scene_name)
    results = []
    ref_variant = resolve_variant(device, REFERENCE[0])
    settings = RenderSettings(width=width, height=height, precision=REFERENCE[0], device=ref_variant.device)
    ref_looks = pixel_looks(ref_variant, settings)
    ref = Tracer(resolve(scene, ref_variant, REFERENCE[1])).trace(ref_looks).numpy()
    for precision, tol in SWEEP:
        variant = resolve_variant(device, precision)
        s = RenderSettings(width=width, height=height, precision=precision, device=variant.device, tolerance=tol)
        looks = pixel_looks(variant, s)
        res = resolve(scene, variant, tol)
        tracer = Tracer(res)
        seconds, batch = _time_trace(tracer, looks, repeat)
        textures = SceneTextures(res)
        shade(textures, batch)
        wp.synchronize_device(variant.device)
        t0 = time.perf_counter()
        shade(textures, batch)
        wp.synchronize_device(variant.device)
        shade_s = time.perf_counter() - t0
        d = batch.numpy()
        n = width * height
        walls = render_wall_ms(scene, s, repeat, moving=False)
        wall = walls["render_wall_ms"]
        results.append(
            {
                "bench": "pixel",
                "scene": scene_name,
                "device": variant.device,
                "card": device_name(variant),
                "precision": precision,
                "tolerance": tol,
                "width": width,
                "height": height,
                "trace_ms": 1e3 * seconds,
                "shade_ms": 1e3 * shade_s,
                **walls,
                "rays_per_s": n / seconds,
                "us_per_ray": 1e6 * seconds / n,
                "mean_steps": float(d["steps"].mean()),
                "max_steps": int(d["steps"].max()),
                "accuracy_vs": {"precision": REFERENCE[0], "tolerance": REFERENCE[1]},
                "accuracy": accuracy(d, ref, (height, width)),
            }
        )
        print(
            f"{scene_name} {variant.device} {precision} tol={tol:g}: trace {1e3 * seconds:8.1f} ms, render() {wall:8.1f} ms  {n / seconds:10.3e} rays/s  "
            f"steps {results[-1]['mean_steps']:.1f}  shadow edge shift {results[-1]['accuracy']['shadow_edge_shift_px']:.3f} px",
            flush=True,
        )
    return results


def run_bench(args) -> dict:
    """The benchmark of ``python -m bench`` (module docstring), written to ``args.out``."""
    variant = resolve_variant(args.device, "float64")
    cuda = variant.is_cuda
    width = args.width or (256 if args.quick else (4096 if cuda else 1024))
    height = args.height or width // 2
    report = {
        **header(variant),
        "results": [
            *bench_pixel(variant.device, width, height, args.repeat, "thesis"),
            *bench_pixel(variant.device, width, height, args.repeat, "thesis-nodisk"),
        ],
    }
    if not args.pixel_only:
        report["grid"] = bench_grid(variant.device, width, height, args.repeat)
    write_json(args.out, report, indent=2)
    print(f"wrote {args.out}")
    return report


def make_parser() -> Parser:
    p = Parser(prog="python -m bench", description="benchmark the renderer (per pixel, then the adaptive grid), write JSON")
    p.add_argument("--device", default=None, help="cpu, cuda:N or auto (default)")
    p.add_argument("--out", default="out/bench.json")
    p.add_argument("--width", type=count, default=None, help="default 1024 on cpu, 4096 on cuda")
    p.add_argument("--height", type=count, default=None, help="default width / 2")
    p.add_argument("--repeat", type=count, default=3, help="timed runs per point, best kept")
    p.add_argument("--quick", action="store_true", help="small sizes (smoke test)")
    p.add_argument("--pixel-only", action="store_true", help="skip the adaptive-grid benchmark")
    return p


__all__ = ["accuracy", "bench_pixel", "make_parser", "run_bench"]
