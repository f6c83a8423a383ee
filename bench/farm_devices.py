"""Do farm workers on different devices make the same sky frames? (docs/FARM.md, "Devices")

A stored-grid plan is written (no Blender: the engine's inputs are built here, a camera path in r,
θ and φ), its grids traced once on ``--grid-device``, and its frames then made on each of
``--devices`` from copies of the same plan and grid files, as farm workers of different kinds
would; the EXRs are compared per frame with the first device's (max and mean |Δ| of the linear
RGBA values, and the largest difference relative to the pixel's value). ``--retrace`` also lets
each device trace its own grids (a worker that did not get the stored grids).

    python -m bench.farm_devices --devices cpu --out docs/bench/DATE_cpu_farm_devices.json
    python -m bench.farm_devices --devices cpu cuda:0 --out $OUT/farm_devices_h100.json   # on a GPU host

Each device's frames are made twice (in two folders): the repeat shows whether a device is
deterministic by itself (0 difference expected on both).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import sys
import tempfile
import time

import numpy as np

import kernels as k
from bench.common import commit
from kernels.paths import plan as sequence


def frame_inputs(n: int, width: int, height: int, device: str) -> dict[int, dict[str, sequence.FrameInput]]:
    """n frames of the thesis scene, the camera from (50, 0.40π, 0) to (40, 0.45π, 0.5)."""
    frames = {}
    for i in range(n):
        t = i / max(n - 1, 1)
        cam = k.Camera(50.0 - 10.0 * t, math.pi * (0.40 + 0.05 * t), 0.5 * t)
        scene = k.Scene(spin=0.999, camera=cam, disk=k.Disk(r_in=6.0, r_out=40.0))
        settings = k.RenderSettings(width=width, height=height, precision="float32", method="grid", device=device)
        digest = f"farm-devices {width}x{height} frame {i} {cam}"
        frames[i + 1] = {"sky": sequence.FrameInput(scene, settings, digest, {"frame": i + 1})}
    return frames


def copy_plan(src: str, dst: str, grids: bool = True) -> str:
    os.makedirs(dst)
    shutil.copy2(sequence.plan_path(src), sequence.plan_path(dst))
    if grids:
        shutil.copytree(os.path.join(src, sequence.GRID_FOLDER), os.path.join(dst, sequence.GRID_FOLDER))
    return dst


def pixels(path: str) -> np.ndarray:
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(path)
    try:
        return np.asarray(inp.read_image(0, 0, 0, inp.spec().nchannels, "float"), dtype=np.float64)
    finally:
        inp.close()


def compare(a_dir: str, b_dir: str, frames) -> list[dict]:
    out = []
    for f in frames:
        a, b = (pixels(os.path.join(d, sequence.frame_file("sky", f))) for d in (a_dir, b_dir))
        d = np.abs(a - b)
        rel = d / np.maximum(np.abs(a), 1e-6)
        out.append({"frame": f, "max_abs": float(d.max()), "mean_abs": float(d.mean()), "max_rel": float(rel.max()),
                    "pixels_differing": int(np.any(d > 0, axis=-1).sum()), "pixels": int(d.shape[0] * d.shape[1])})  # fmt: skip
    return out


def make_frames(folder: str, device: str) -> dict:
    t0 = time.perf_counter()
    p = sequence.bake_frames(folder, device=device)
    wall = time.perf_counter() - t0
    return {"frames_made": p.frames_made, "grids_built": p.grids_built, "wall_s": wall}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--devices", nargs="+", default=["cpu"], help="devices that make the frames; the first is the reference")
    ap.add_argument("--grid-device", help="where the stored grids are traced (default: the first device)")
    ap.add_argument("--width", type=int, default=1024)
    ap.add_argument("--height", type=int, default=512)
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--frames-per-grid", type=int, default=4)
    ap.add_argument("--retrace", action="store_true", help="also let each device trace its own grids")
    ap.add_argument("--out", required=True)
    ap.add_argument("--keep", help="keep the work folder here (default: a temporary folder, removed)")
    ap.add_argument("--plan", help="the plan folder of another run (--keep DIR/plan), its grids baked there: frames "
                    "are made from copies of it instead of a new plan (a worker of another kind, another machine)")
    ap.add_argument("--reference", help="frames made elsewhere from the same plan (another run's DIR/<device>_a): "
                    "every run is compared with them too")
    args = ap.parse_args(argv)
    from kernels import cli

    grid_device = args.grid_device or args.devices[0]
    work = args.keep or tempfile.mkdtemp(prefix="kerr_farm_devices_")
    os.makedirs(work, exist_ok=True)
    result = {"tool": "bench/farm_devices.py", "argv": sys.argv[1:], "created": time.strftime("%Y-%m-%dT%H:%M:%S"),
              "host": platform.node(), "machine": platform.machine(), "cpu_count": os.cpu_count(), "commit": commit(),
              "width": args.width, "height": args.height, "frames": args.frames, "frames_per_grid": args.frames_per_grid,
              "grid_device": grid_device, "devices": args.devices, "runs": {}, "compare": {}}  # fmt: skip
    try:
        for d in {grid_device, *args.devices}:
            cli.install_shipped_kernels(d)
        if args.plan:
            base = args.plan
            plan = sequence.load_plan(sequence.plan_path(base))
            result["plan"] = {"from": args.plan, "grids": len(plan.grids)}
        else:
            base = os.path.join(work, "plan")
            os.makedirs(base)
            t0 = time.perf_counter()
            plan = sequence.write_plan(base, frame_inputs(args.frames, args.width, args.height, grid_device), None, args.frames_per_grid)
            g = sequence.bake_grids(plan, device=grid_device)
            result["plan"] = {"grids": len(plan.grids), "grids_built": g.grids_built, "rays": g.rays, "wall_s": time.perf_counter() - t0}
        frames = list(plan.frames)
        folders = {}
        for d in args.devices:
            for run in ("a", "b"):
                folders[d, run] = copy_plan(base, os.path.join(work, f"{d.replace(':', '_')}_{run}"))
                result["runs"][f"{d} {run}"] = make_frames(folders[d, run], d)
            if args.retrace:
                folders[d, "traced"] = copy_plan(base, os.path.join(work, f"{d.replace(':', '_')}_traced"), grids=False)
                result["runs"][f"{d} traced"] = make_frames(folders[d, "traced"], d)
        ref = args.devices[0]
        pairs = [(f"{d} {run} vs {ref} a", folders[ref, "a"], folder) for (d, run), folder in folders.items() if (d, run) != (ref, "a")]
        if args.reference:
            pairs += [(f"{d} {run} vs reference", args.reference, folder) for (d, run), folder in folders.items()]
        for name, a_dir, b_dir in pairs:
            per_frame = compare(a_dir, b_dir, frames)
            result["compare"][name] = {
                "max_abs": max(x["max_abs"] for x in per_frame), "max_rel": max(x["max_rel"] for x in per_frame),
                "per_frame": per_frame}  # fmt: skip
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(result, f, indent=1)
    for name, c in result["compare"].items():
        print(f"{name}: max |Δ| {c['max_abs']:.3g}, max relative {c['max_rel']:.3g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
