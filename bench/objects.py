"""Benchmark of the object pass (kernels/objects/): a 1920×1080 camera frame of a scene of
about 100 k triangles, timed on one device, JSON out.

    python -m bench.objects --device cpu --out docs/bench/<day>_cpu_objects.json
    python -m bench.objects --device cuda:0 --out out/objects_h100.json

The scene: a = 0.9, the camera 50 M out, 3.6° above the equator, a disk to 20 M; a planet of
100 352 triangles 20 M behind the hole (its Einstein ring), a moon of 2 112 in front of the disk
to one side. The tracer's own per-pixel trace of the same frame is timed in the same run, side
by side (the pass integrates the same geodesics, with the chord tests and earlier stops). Each
timing is the best of ``--repeat`` after one warm-up call (compilation).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

import numpy as np
import warp as wp

from bench.common import header, write_json
from kernels import Camera, Disk, RenderSettings, Scene
from kernels.objects import ObjectPass, SceneMesh, exit_sphere_radius
from kernels.pipeline import resolve_render
from kernels.projection import Projection
from kernels.tracer import Tracer


def uv_sphere(centre, radius, nu, nv):
    th = np.linspace(0.0, np.pi, nv + 1)
    ph = np.linspace(0.0, 2.0 * np.pi, nu, endpoint=False)
    T, P = np.meshgrid(th, ph, indexing="ij")
    pts = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1).reshape(-1, 3) * radius + centre
    i, j = np.meshgrid(np.arange(nv), np.arange(nu), indexing="ij")
    a, b = i * nu + j, i * nu + (j + 1) % nu
    c, d = a + nu, b + nu
    return pts, np.concatenate([np.stack([a, c, b], -1).reshape(-1, 3), np.stack([b, c, d], -1).reshape(-1, 3)])


def scene_mesh(device: str) -> SceneMesh:
    p1, f1 = uv_sphere(np.array([-20.0, 0.0, 0.0]), 2.0, 224, 224)  # 100 352 triangles
    p2, f2 = uv_sphere(np.array([30.0, -9.0, 1.0]), 1.5, 48, 22)  # 2 112
    pts = np.concatenate([p1, p2])
    faces = np.concatenate([f1, f2 + len(p1)])
    obj = np.r_[np.zeros(len(f1), np.int32), np.ones(len(f2), np.int32)]
    return SceneMesh.build(pts, faces, obj, ("planet", "moon"), device=device)


def best_of(fn, repeat: int, device: str) -> tuple[float, object]:
    out = fn()  # warm-up: compiles on first use
    best = float("inf")
    for _ in range(repeat):
        wp.synchronize_device(device)
        t0 = time.perf_counter()
        out = fn()
        wp.synchronize_device(device)
        best = min(best, time.perf_counter() - t0)
    return best, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--precision", default="float32,float64", help="comma-separated")
    ap.add_argument("--width", type=int, default=1920)
    ap.add_argument("--height", type=int, default=1080)
    ap.add_argument("--samples", type=int, default=16, help="edge sub-samples cap (k = floor(sqrt))")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    wp.init()
    load_before = os.getloadavg() if hasattr(os, "getloadavg") else None
    mesh = scene_mesh(args.device)
    scene = Scene(spin=0.9, camera=Camera(50.0, 0.48 * math.pi, 0.0), disk=Disk(r_in=None, r_out=20.0))
    rows = []
    for precision in args.precision.split(","):
        settings = RenderSettings(
            width=args.width, height=args.height, projection="pinhole", fov_deg=40.0, precision=precision,
            device=args.device, samples=args.samples,
        )  # fmt: skip
        res = resolve_render(scene, settings)
        proj = Projection.of(settings)
        looks = proj.pixel_looks(res.variant)
        tracer = Tracer(res)
        op = ObjectPass(res, proj, mesh)
        t_trace, _ = best_of(lambda: tracer.trace(looks), args.repeat, args.device)
        t_rays, recs = best_of(lambda: op.trace(looks), args.repeat, args.device)
        t_frame, maps = best_of(lambda: op.run(settings.samples), args.repeat, args.device)
        r = recs.numpy()
        rows.append({
            "precision": precision, "tolerance": res.tolerance, "tracer_trace_ms": 1e3 * t_trace,
            "object_rays_ms": 1e3 * t_rays, "object_frame_ms": 1e3 * t_frame,
            "frame_stats": maps.stats, "mean_steps": float(r["steps"].mean()), "mean_chords": float(r["chords"].mean()),
            "max_sagitta_ratio": float(r["sagitta"].max()),
            "hit_pixels": int((r["kind"] == 1).sum()), "exit_pixels": int((r["kind"] == 2).sum()),
        })  # fmt: skip
        print(json.dumps(rows[-1]), flush=True)
    out = {
        **header(res.variant), "benchmark": "object pass, kernels/objects/", "cpu_count": os.cpu_count(),
        "width": args.width, "height": args.height,
        "samples": args.samples, "triangles": mesh.n_triangles, "load_average_before": load_before,
        "load_average_after": os.getloadavg() if hasattr(os, "getloadavg") else None, "pixel_angle": proj.pixel_angle,
        "exit_sphere_radius": exit_sphere_radius(proj.pixel_angle), "repeat": args.repeat, "rows": rows,
        "note": "frame = the pass's run(): pixel rays, edge sub-samples, maps packed and copied to the host",
    }  # fmt: skip
    write_json(args.out, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
