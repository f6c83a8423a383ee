"""What a moving camera costs (docs/MOTION.md): frame times at rest and moving, as JSON.

    python tools/motion_bench.py --device cuda:0 --out motion.json
    PYTHONPATH=<another checkout> python tools/motion_bench.py --label main ...   # its engine at rest

Cases (thesis preset, ``Session.render(..., aovs=())``, median of ``--repeat`` after a first call
that compiles and builds): per pixel in float32 and float64, and the adaptive grid in float32
traced anew every frame (the camera's r steps by 1e-6 M per frame, so no grid is reused) and
reused (frame generation only), each at rest and with the camera moving sideways (β_φ = 0.5) or
falling (β_r = −0.5). An engine without ``Camera.velocity`` (a checkout from before it) times the
rest cases alone. The cost of the boost at rest is this branch's rest time over another
checkout's, measured side by side on one machine; its cost when moving is the moving time over the
rest time of the same engine.
"""

from __future__ import annotations

import argparse
import importlib
import dataclasses
import json
import os
import statistics
import sys
import time

sys.path.append(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # after PYTHONPATH: --label another checkout


def cases(k, width: int, height: int, device: str):
    """(name, settings, per-frame scene maker) of every case the engine ``k`` can render."""
    base = k.preset("thesis")
    moving = "velocity" in {f.name for f in dataclasses.fields(k.Camera)}
    motions = {"rest": None}
    if moving:
        motions.update(side=(0.0, 0.0, 0.5), fall=(-0.5, 0.0, 0.0))
    out = []
    for label, v in motions.items():
        def scene_at(i, v=v, step=0.0):
            cam = dataclasses.replace(base.camera, r=base.camera.r + step * i)
            if v is not None:
                cam = dataclasses.replace(cam, velocity=v)
            return dataclasses.replace(base, camera=cam)

        for precision in ("float32", "float64"):
            s = k.RenderSettings(width=width, height=height, device=device, precision=precision, samples=1)
            out.append((f"pixel_{precision}_{label}", s, scene_at))
        g = k.RenderSettings(width=width, height=height, device=device, precision="float32", samples=1, method="grid")
        out.append((f"grid_new_float32_{label}", g, lambda i, f=scene_at: f(i, step=1e-6)))
        out.append((f"grid_reuse_float32_{label}", g, scene_at))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--width", type=int, default=512)
    p.add_argument("--height", type=int, default=256)
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--label", default="branch", help="names the engine in the JSON (e.g. its commit)")
    p.add_argument("--only", default=None, help="comma-separated case name prefixes")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    import kernels as k
    import warp as wp

    out = {"label": args.label, "engine": os.path.dirname(k.__file__), "device": args.device, "width": args.width,
           "height": args.height, "repeat": args.repeat, "cases": {}}  # fmt: skip
    wp.init()
    out["device_name"] = wp.get_device(args.device).name
    prefixes = None if args.only is None else tuple(args.only.split(","))
    for name, settings, scene_at in cases(k, args.width, args.height, args.device):
        if prefixes is not None and not name.startswith(prefixes):
            continue
        session = importlib.import_module(k.__name__ + ".session").Session()
        t0 = time.perf_counter()
        session.render(scene_at(0), settings, aovs=())
        first = time.perf_counter() - t0
        times = []
        for i in range(1, args.repeat + 1):
            wp.synchronize()
            t0 = time.perf_counter()
            session.render(scene_at(i), settings, aovs=())
            wp.synchronize()
            times.append(1e3 * (time.perf_counter() - t0))
        out["cases"][name] = {"median_ms": statistics.median(times), "min_ms": min(times), "times_ms": times, "first_s": first}
        print(f"{args.label} {name}: median {statistics.median(times):.2f} ms (min {min(times):.2f}; first {first:.1f} s)", flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
