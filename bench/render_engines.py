"""The first render of the add-on's default shot in Cycles and in EEVEE: where the time goes.

    python -m bench.render_engines --out docs/bench/<date>_cpu_render_engines.json [--width 480]

Through the pip ``bpy`` module: kerr_addon/demo.py's shot (what *Add Black Hole* sets up) at
``--width`` × 9/16, its bakes made once (not timed), then ``bpy.ops.render.render(write_still=True)``
timed end to end (wall clock) in one process, in this order:

- Cycles, 16 samples, the world's importance map Automatic (the factory default): first and
  second render; then the map Manual at the sky bake's width (what the add-on sets:
  kerr_addon/world.size_importance_map), and Manual 256/2048 for scale; then no map;
- EEVEE (the factory default engine): the first render (its shaders compile), the second, then
  1 render sample, then 16 samples with a 128-pixel world probe.

Without a GPU, EEVEE draws through a software OpenGL (Mesa): the JSON's ``gl`` says which. What
it shows is in docs/ADDON.md ("Render engines").
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

from bench.common import commit, write_json


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.render_engines", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/render_engines.json")
    ap.add_argument("--width", type=int, default=480)
    args = ap.parse_args(argv)
    import bpy

    from kerr_addon import demo

    out = tempfile.mkdtemp(prefix="kerr-engines-")
    scene, _blend, bake_s = demo.build_scene(out, args.width, "CPU")
    scene.render.filepath = os.path.join(out, "frame.png")
    scene.kerr.bake_on_render = False  # baked once by build_scene: the renders below only render
    rows = []

    def timed(engine: str, case: str) -> float:
        t0 = time.perf_counter()
        bpy.ops.render.render(write_still=True)
        dt = time.perf_counter() - t0
        rows.append({"engine": engine, "case": case, "seconds": dt})
        print(f"{engine:6s} {case:48s} {dt:7.2f} s", flush=True)
        return dt

    world = scene.world.cycles
    scene.render.engine = "CYCLES"
    scene.cycles.samples = 16
    world.sampling_method = "AUTOMATIC"
    timed("cycles", "16 samples, importance map automatic, first")
    timed("cycles", "16 samples, importance map automatic")
    sky = scene.world.node_tree.nodes["Kerr Sky"].image.size[0]
    for res in (sky, 256, 2048):
        world.sampling_method, world.sample_map_resolution = "MANUAL", res
        timed("cycles", f"16 samples, importance map manual {res}")
    world.sampling_method = "NONE"
    timed("cycles", "16 samples, no importance map")
    world.sampling_method, world.sample_map_resolution = "MANUAL", sky
    scene.render.engine = "BLENDER_EEVEE_NEXT" if bpy.app.version < (4, 3, 0) else "BLENDER_EEVEE"
    eevee = scene.eevee
    samples, probe = eevee.taa_render_samples, getattr(scene.world, "probe_resolution", None)
    timed("eevee", f"{samples} samples, world probe {probe}, first (shaders compile)")
    timed("eevee", f"{samples} samples, world probe {probe}")
    eevee.taa_render_samples = 1
    timed("eevee", f"1 sample, world probe {probe}")
    eevee.taa_render_samples = 16
    if probe is not None:
        scene.world.probe_resolution = "128"
        timed("eevee", "16 samples, world probe 128")
    gl = None
    try:
        import gpu

        gl = gpu.platform.renderer_get()
    except (ImportError, SystemError, RuntimeError):
        gl = "unknown (background mode)"
    report = {"created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "commit": commit(), "blender": bpy.app.version_string,
              "width": args.width, "height": args.width * 9 // 16, "bake_s": bake_s, "sky_width": sky, "gl": gl,
              "load_average": os.getloadavg(), "rows": rows}  # fmt: skip
    write_json(args.out, report)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
