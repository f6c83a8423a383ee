"""Camera bake against the full-sky bake at equal pixel density, on the demo shot (figures: docs/BENCHMARKS.md).

    python -m bench.camera_bake --widths 240,480 --out docs/bench/DATE_cpu_camera_bake.json

For each render width, builds the demo scene (kerr_addon/demo.py, its camera and bake settings:
grid, float64, 16 edge samples) with the pip ``bpy`` module and renders through the engine, as the
add-on's Bake Sky does (EXR writing excluded), (a) the camera mode's two bakes: the camera's own
view (the render's pixels plus the margin) and the small full sky for everything else, and (b) a
full-sky equirectangular bake at the camera's pixel density: W = 2π·f, f the focal length in
pixels at the frame's centre (width × lens / sensor width), so that the centre of the frame gets
as many texels per radian from either bake. Reports rays traced (the grid's own plus the edge
pixels' sub-pixel rays) and wall times. A warm-up render of each kind first (kernel loading).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from dataclasses import replace

from bench.common import commit, write_json



def timed(k_mod, inp) -> dict:
    session = k_mod.Session()
    t0 = time.perf_counter()
    r = k_mod.render(inp.scene, inp.settings, session=session, aovs=())
    wall = time.perf_counter() - t0
    s = r.stats
    rays = int(s.get("rays_traced", inp.settings.width * inp.settings.height)) + int(s.get("aa_rays", 0))
    return {"width": inp.settings.width, "height": inp.settings.height, "projection": inp.settings.projection,
            "method": inp.settings.method, "precision": inp.settings.precision, "samples": inp.settings.samples,
            "rays": rays, "grid_rays": int(s.get("rays_traced", 0)), "aa_rays": int(s.get("aa_rays", 0)),
            "aa_edge_pixels": int(s.get("aa_edge_pixels", 0)), "wall_s": wall,
            "trace_ms": s.get("trace_ms"), "frame_ms": s.get("frame_ms"), "aa_ms": s.get("aa_ms"), "setup_ms": s.get("setup_ms")}  # fmt: skip


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--widths", default="240,480", help="render widths (16:9) of the demo shot")
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)
    import bpy  # noqa: F401  (the pip module)

    import kerr_addon
    from kerr_addon import bridge, demo

    from kerr_addon.engine import api

    k_mod = api()
    rows = []
    for n, width in enumerate(int(w) for w in a.widths.split(",")):
        with tempfile.TemporaryDirectory() as tmp:
            scene, _blend, _ = demo.build_scene(tmp, width, "CPU", bake=False)
            k = scene.kerr
            cam = bridge.bake_input(scene, target="camera")
            sky = bridge.bake_input(scene, target="sky")
            f_px = width * scene.camera.data.lens / scene.camera.data.sensor_width
            w_eq = 2 * int(round(math.pi * f_px))  # 2π f, even
            k.bake_mode = "FULL_SKY"
            k.bake_width, k.bake_height = w_eq, w_eq // 2
            full = bridge.bake_input(scene, target="sky")
            if n == 0:
                for inp in (cam, full):  # warm-up: kernels loaded (or compiled) outside the timings
                    k_mod.render(inp.scene, replace(inp.settings, width=64, height=32, margin=0), aovs=())
            row = {"render_width": width, "render_height": scene.render.resolution_y, "camera_margin": int(k.camera_margin),
                   "focal_px": f_px, "camera": timed(k_mod, cam), "small_sky": timed(k_mod, sky), "full_sky": timed(k_mod, full)}  # fmt: skip
            cm = row["camera"]["rays"] + row["small_sky"]["rays"]
            ct = row["camera"]["wall_s"] + row["small_sky"]["wall_s"]
            row["camera_mode"] = {"rays": cm, "wall_s": ct}
            row["full_over_camera_mode"] = {"rays": row["full_sky"]["rays"] / cm, "wall": row["full_sky"]["wall_s"] / ct}
            print(json.dumps(row), flush=True)
            rows.append(row)
            kerr_addon.unregister()  # build_scene registers it again
    from kernels.variant import device_name, resolve_variant

    report = {
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "commit": commit(), "card": device_name(resolve_variant("cpu", "float64")),
        "cores": os.cpu_count(), "note": "machine shared with other jobs: wall times vary, compare within a row",
        "shot": "kerr_addon/demo.py SHOT", "rows": rows,
    }  # fmt: skip
    write_json(a.out, report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
