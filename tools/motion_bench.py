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

``--against DIR`` (a folder holding another checkout's ``kernels``): that engine is imported in
the same process under another package name and every rest case is rendered by the two engines
in turn, frame by frame, so that the ratio of their times sees the same machine state (a shared
CPU drifts by tens of percent between runs); the JSON gets each case's ratio, median and min.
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
    p.add_argument("--against", default=None, help="a folder with another checkout's kernels: rest cases interleaved")
    p.add_argument("--versus-rest", action="store_true", help="each moving case interleaved with the same engine's rest case")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    import kernels as k
    import warp as wp

    if args.against:
        return interleaved(k, load_as(args.against, "kernels_against"), args)
    if args.versus_rest:
        return interleaved(k, k, args)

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


def load_as(folder: str, name: str):
    """The ``kernels`` package under ``folder`` imported as package ``name`` (its imports are relative)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, os.path.join(folder, "kernels", "__init__.py"),
                                                  submodule_search_locations=[os.path.join(folder, "kernels")])  # fmt: skip
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def interleaved(k, other, args) -> int:
    """Every rest case by ``k`` and ``other`` in turn (module docstring); ``other`` is ``k``: each
    moving case and the rest case of its kind in turn."""
    import warp as wp

    wp.init()
    versus_rest = other is k
    out = {"label": args.label, "against": "rest" if versus_rest else os.path.abspath(args.against), "device": args.device,
           "device_name": wp.get_device(args.device).name, "width": args.width, "height": args.height,
           "repeat": args.repeat, "cases": {}}  # fmt: skip
    every = {n: c for n, *c in cases(k, args.width, args.height, args.device)}
    mine = {n: c for n, c in every.items() if n.endswith("_rest") != versus_rest}
    theirs = {n: c for n, *c in cases(other, args.width, args.height, args.device)}
    for name, (settings, scene_at) in mine.items():
        if args.only and not name.startswith(tuple(args.only.split(","))):
            continue
        o_settings, o_scene_at = theirs[name.rsplit("_", 1)[0] + "_rest" if versus_rest else name]
        runs = [(importlib.import_module(k.__name__ + ".session").Session(), settings, scene_at),
                (importlib.import_module(other.__name__ + ".session").Session(), o_settings, o_scene_at)]
        for session, s, f in runs:
            session.render(f(0), s, aovs=())  # compile, build
        times = ([], [])
        for i in range(1, args.repeat + 1):
            for j, (session, s, f) in enumerate(runs if i % 2 else runs[::-1]):
                wp.synchronize()
                t0 = time.perf_counter()
                session.render(f(i), s, aovs=())
                wp.synchronize()
                times[j].append(1e3 * (time.perf_counter() - t0))
        ratios = [a / b for a, b in zip(*times)]
        out["cases"][name] = {"ms": times[0], "against_ms": times[1], "ratio_median": statistics.median(ratios),
                              "ratio_of_mins": min(times[0]) / min(times[1])}  # fmt: skip
        print(f"{name}: {args.label} {statistics.median(times[0]):.1f} ms, against {statistics.median(times[1]):.1f} ms; "
              f"ratio median {statistics.median(ratios):.3f}, of mins {min(times[0]) / min(times[1]):.3f}", flush=True)  # fmt: skip
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
