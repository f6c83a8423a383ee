"""Replay a recorded viewport navigation through the preview's update function (docs/VIEWPORT.md).

    python -m bench.replay_nav --device cpu --width 160 --height 90 --out docs/bench/DATE_cpu_replay_nav.json
    python3 -m bench.replay_nav --device cuda:0 --width 1280 --height 720 --fps 60 --out $OUT/replay_nav.json

The navigation (kernels/viewport/navigation.py: orbit, dolly in to r = 6, a pass across the disk
plane, a quick reversal) is shown one view per redraw at ``--fps`` (a redraw that finishes early
waits for the next one, as a viewport does, so the builder thread gets the time a viewport would
give it). Per redraw: ``ViewportEngine.update`` plus the copy of the display frame to the host
(what the add-on draws), timed; a copy of the linear frame, untimed; then, after the replay (so that it does not slow the builder), each
frame's error against an exact per-pixel render of its view (mean |ΔsRGB| of the 8-bit previews).
Before the first redraw the first view's cell is built (the viewport was open before moving).
``--convergence`` instead measures the error of views at cell centres for a lattice refined
twice (grids built synchronously, not timed). Thesis scene, float32. Exit 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from dataclasses import replace

import numpy as np

from bench.common import commit
from bench.errors import image_error
from kernels import Camera, RenderSettings, preset
from kernels.scene import ValidationError
from kernels.session import Session
from kernels.variant import VariantError, device_name, resolve_variant
from kernels.viewport import ViewLattice, ViewportEngine, grid_height_for
from kernels.viewport.navigation import views


REFERENCE = Session()  # the exact renders' textures and buffers, kept between frames


def exact(scene, view, device: str) -> np.ndarray:
    """The view rendered per pixel (float32, default tolerance): the reference."""
    s = RenderSettings(width=view.width, height=view.height, projection="pinhole", fov_deg=view.fov_deg, look=view.look,
                       shift_x=view.shift_x, shift_y=view.shift_y, precision="float32", device=device, method="pixel")  # fmt: skip
    return REFERENCE.render(replace(scene, camera=Camera(view.r, view.theta, view.phi)), s, aovs=()).beauty


def stats_ms(xs: list[float]) -> dict:
    a = np.asarray(xs, dtype=np.float64)
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99.0)), "max": float(a.max()), "n": int(a.size)}


def grid_settings(args, first_view) -> RenderSettings:
    h = args.grid_height or grid_height_for(first_view)
    return RenderSettings(width=2 * h, height=h, projection="equirect", precision="float32", device=args.device, max_steps=args.max_steps)


def replay(args) -> dict:
    scene = preset("thesis")
    nav = views(args.frames, args.width, args.height, args.fov)
    engine = ViewportEngine(scene, grid_settings(args, nav[0][1]), ViewLattice(args.h_r, args.n_theta), max_grids=args.max_grids)
    t0 = time.perf_counter()
    engine.update(nav[0][1])
    engine.builder.wait_idle(600.0)
    first_cell_s = time.perf_counter() - t0
    budget_ms = 1e3 / args.fps
    frame_ms, update_ms, previews, rows = [], [], [], []
    start = time.perf_counter()
    for k, (leg, view) in enumerate(nav):
        due = start + k / args.fps
        while time.perf_counter() < due:
            time.sleep(min(0.001, max(0.0, due - time.perf_counter())))
        t = time.perf_counter()
        res = engine.update(view)
        if res.rgba is not None:
            engine.frame_host(copy=False)  # what the add-on draws
        frame_ms.append(1e3 * (time.perf_counter() - t))
        update_ms.append(res.update_ms)
        keep = res.rgba is not None and k % args.error_every == 0
        previews.append(engine.frame_host(linear=True) if keep else None)  # untimed: for the error
        rows.append({"k": k, "leg": leg, "r": view.r, "theta": view.theta, "ms": frame_ms[-1], "hit": res.hit, "found": res.found,
                     "corners": [res.corners_hit, res.corners_wanted], "drawn_from": [list(n) for n, _w in res.nodes]})  # fmt: skip
    replay_s = time.perf_counter() - start
    stats = engine.stats()
    engine.close()
    errors = []
    for k, (leg, view) in enumerate(nav):
        if previews[k] is None:
            continue
        e = image_error(previews[k], exact(scene, view, args.device))
        rows[k]["error_mean_255"] = 255.0 * e["mean_abs"]
        errors.append((leg, 255.0 * e["mean_abs"]))
    per_leg = {leg: {"mean_255": float(np.mean([e for l_, e in errors if l_ == leg])), "max_255": float(max(e for l_, e in errors if l_ == leg))}
               for leg in dict.fromkeys(l_ for l_, _e in errors)}  # fmt: skip
    return {
        "frame_ms": stats_ms(frame_ms),  # update + copy of the frame to the host
        "update_ms": stats_ms(update_ms),
        "budget_ms": budget_ms,
        "redraws_over_budget": int(sum(1 for x in frame_ms if x > budget_ms)),
        "redraws_waiting_for_a_grid": 0,  # by construction (kernels/viewport/engine.py); lock_wait_ms_max measures it
        "first_cell_build_s": first_cell_s,
        "error_mean_255": float(np.mean([e for _l, e in errors])) if errors else None,
        "error_max_frame_255": float(max(e for _l, e in errors)) if errors else None,
        "error_per_leg": per_leg,
        **stats,
        "grid_build_ms": stats_ms(stats["grid_build_ms"]) if stats["grid_build_ms"] else None,
        "grid_build_wall_ms": stats_ms(stats["grid_build_wall_ms"]) if stats["grid_build_wall_ms"] else None,
        "replay_s": replay_s,
        "frames": rows,
    }


def convergence(args) -> dict:
    """Error of views at cell centres (a = b = ½) and on nodes for lattices (h_r, n_θ)·2^−k."""
    scene = preset("thesis")
    nav = [v for _leg, v in views(args.frames, args.width, args.height, args.fov)][:: max(1, args.frames // args.samples)]
    out = []
    for k in range(3):
        lat = ViewLattice(args.h_r / 2**k, args.n_theta * 2**k)
        engine = ViewportEngine(scene, grid_settings(args, nav[0]), lat, max_grids=8)
        centre, node = [], []
        for v in nav:
            i, j, _a, _b = lat.cell(v.r, v.theta)
            r0, t0 = lat.node(i, j)
            r1, t1 = lat.node(i + 1, j + 1)
            for dest, (r, th) in ((centre, (math.sqrt(r0 * r1), 0.5 * (t0 + t1))), (node, (r0, t0))):
                vv = replace(v, r=r, theta=th)
                engine.update(vv)
                engine.builder.wait_idle(600.0)
                res = engine.update(vv)
                assert res.hit, res
                dest.append(255.0 * image_error(engine.frame_host(linear=True), exact(scene, vv, args.device))["mean_abs"])
        engine.close()
        out.append({"h_r": lat.h_r, "n_theta": lat.n_theta, "cell_centre_error_255": float(np.mean(centre)),
                    "node_error_255": float(np.mean(node)), "added_255": float(np.mean(centre) - np.mean(node))})  # fmt: skip
    for a, b in zip(out, out[1:]):
        b["order"] = math.log2(a["added_255"] / b["added_255"]) if a["added_255"] > 0 and b["added_255"] > 0 else None
    return {"lattices": out, "views": len(nav)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--width", type=int, default=160)
    p.add_argument("--height", type=int, default=90)
    p.add_argument("--fov", type=float, default=50.0, help="horizontal field of view, degrees")
    p.add_argument("--frames", type=int, default=300)
    p.add_argument("--fps", type=float, default=10.0, help="redraws per second of the replay")
    p.add_argument("--grid-height", type=int, default=None, help="rows of the 360° grids (default: from the view's pixel)")
    p.add_argument("--h-r", type=float, default=None, help="lattice spacing in ln r (default: ViewLattice.for_error_bound())")
    p.add_argument("--n-theta", type=int, default=None, help="lattice rows over θ ∈ [0, π] (even; default: as --h-r)")
    p.add_argument("--max-grids", type=int, default=24)
    p.add_argument("--max-steps", type=int, default=RenderSettings.max_steps, help="integration steps a grid's ray may take")
    p.add_argument("--error-every", type=int, default=1, help="compare every N-th frame with an exact render")
    p.add_argument("--convergence", action="store_true")
    p.add_argument("--samples", type=int, default=6, help="--convergence: views taken from the navigation")
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    try:
        if min(args.width, args.height, args.frames, args.error_every, args.samples, args.max_steps) < 1 or not args.fps > 0:
            raise ValidationError("width, height, frames, error-every, samples and max-steps must be >= 1 and fps > 0")
        variant = resolve_variant(args.device, "float32")
        default = ViewLattice.for_error_bound()
        args.h_r = default.h_r if args.h_r is None else args.h_r
        args.n_theta = default.n_theta if args.n_theta is None else args.n_theta
        ViewLattice(args.h_r, args.n_theta)
        t0 = time.time()
        result = convergence(args) if args.convergence else replay(args)
    except (ValidationError, VariantError) as e:
        print(f"replay_nav: {e}", file=sys.stderr)
        return 2
    result.update(
        created=time.strftime("%Y-%m-%d %H:%M:%S"), commit=commit(), device=device_name(variant), device_arg=args.device,
        view=[args.width, args.height, args.fov], frames_total=args.frames, fps=args.fps, wall_s=time.time() - t0,
        max_steps=args.max_steps, load_average=os.getloadavg(),
        python=platform.python_version(), note="thesis scene, float32; CPU timings on a shared 2-core machine" if variant.device == "cpu" else "",
    )  # fmt: skip
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(result, f, indent=1)
    summary = {k: result[k] for k in ("frame_ms", "corner_hit_rate", "grids_built", "error_mean_255") if k in result}
    print(json.dumps(summary if summary else result["lattices"], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
