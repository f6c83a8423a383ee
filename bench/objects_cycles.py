"""The lensed Cycles render against an ordinary Cycles render of the same objects (docs/OBJECTS.md),
JSON out. Pip bpy, Cycles on the CPU; the scene of bench/objects_figures.py.

    .venv/bin/python -m bench.objects_cycles --out docs/bench/<day>_cpu_objects_cycles.json

Each render is timed ``--repeat`` times, ordinary and lensed interleaved, after a first one of
each that bakes the sky (reused afterwards) and compiles; the best of each is kept, the lensed
render's time split into the engine's object pass and the rest (Cycles with the custom camera,
the maps written, the compositor, the frame written).
"""

from __future__ import annotations

import argparse
import os
import time

import bpy

from bench.common import ROOT, header, write_json
from bench.objects_figures import build
from kerr_addon import objects


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=int, default=480)
    ap.add_argument("--height", type=int, default=270)
    ap.add_argument("--samples", type=int, default=32)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    scene = build(args.width, args.height, args.samples, os.path.join(ROOT, "out", "objects_bench_cycles"))
    scene.render.filepath = os.path.join(ROOT, "out", "objects_bench_cycles", "frame.png")
    passes = []
    original = objects.object_pass

    def timed(*a, **kw):
        t = time.perf_counter()
        out = original(*a, **kw)
        passes.append(time.perf_counter() - t)
        return out

    objects.object_pass = timed
    for on in (False, True):  # the sky is baked and the kernels compiled once, untimed
        scene.kerr.objects_enabled = on
        bpy.ops.render.render(write_still=True)
    timings = {"ordinary": [], "lensed": []}
    for _ in range(args.repeat):  # interleaved: the shared machine's load changes from minute to minute
        for name, on in (("ordinary", False), ("lensed", True)):
            scene.kerr.objects_enabled = on
            passes.clear()
            t = time.perf_counter()
            bpy.ops.render.render(write_still=True)
            timings[name].append((time.perf_counter() - t, sum(passes)))
    rows = {}
    for name, runs in timings.items():
        total, pass_s = min(runs)
        rows[name] = {"render_s": total, "object_pass_s": pass_s, "render_less_pass_s": total - pass_s, "runs": runs}
        print(name, rows[name], flush=True)
    out = {
        **header(), "benchmark": "lensed vs ordinary Cycles render, bench/objects_cycles.py", "cpu_count": os.cpu_count(), "load_average": os.getloadavg(), "blender": bpy.app.version_string,
        "width": args.width, "height": args.height, "cycles_samples": args.samples, "rows": rows,
        "ratio_render": rows["lensed"]["render_s"] / rows["ordinary"]["render_s"],
        "ratio_without_pass": rows["lensed"]["render_less_pass_s"] / rows["ordinary"]["render_s"],
    }  # fmt: skip
    write_json(args.out, out)
    print({k: out[k] for k in ("ratio_render", "ratio_without_pass")})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
