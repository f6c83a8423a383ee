"""Where a warm ``render()`` spends its wall time, host and device: cProfile of one engine-session
render after a warm-up, the device synchronised at the end, written as JSON (top functions by
own time and by cumulative time).

    python -m bench.profile_render --device cuda:0 --method grid --width 4096 --height 2048 --out out/profile.json

On CUDA the host blocks where it waits for the device (a copy to the host, a statistics read
back), so that wait shows under the function that blocks; kernel times themselves are in the
render's ``stats``. It answers where a 4K GPU frame's time outside the kernels goes
(docs/BENCHMARKS.md).
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import sys
import time
from dataclasses import replace

import warp as wp

from bench.common import commit
from kernels import RenderSettings, preset, render
from kernels.cli import install_shipped_kernels
from kernels.session import Session


def top(stats: pstats.Stats, key: str, n: int) -> list[dict]:
    stats.sort_stats(key)
    rows = []
    for func in stats.fcn_list[:n]:
        cc, nc, tt, ct, _ = stats.stats[func]
        rows.append({"function": f"{os.path.basename(func[0])}:{func[1]}({func[2]})", "calls": nc,
                     "own_ms": 1e3 * tt, "cumulative_ms": 1e3 * ct})  # fmt: skip
    return rows


def cuda_activity(session: Session, scene, settings) -> dict:
    """Device time of every kernel launch, copy and memset of one more render (Warp's activity
    timing), summed per name: which launches and copies the device spends the frame on, and
    how many there are (a launch-bound build shows many short ones)."""
    wp.timing_begin(cuda_filter=wp.TIMING_ALL)
    t = time.perf_counter()
    render(scene, settings, session=session, aovs=())
    wp.synchronize()
    wall_ms = 1e3 * (time.perf_counter() - t)
    rows: dict[str, dict] = {}
    for r in wp.timing_end():
        row = rows.setdefault(r.name, {"name": r.name, "count": 0, "device_ms": 0.0})
        row["count"] += 1
        row["device_ms"] += r.elapsed
    ordered = sorted(rows.values(), key=lambda row: -row["device_ms"])
    return {"wall_ms": wall_ms, "device_ms": sum(r["device_ms"] for r in ordered),
            "activities": sum(r["count"] for r in ordered), "by_name": ordered}  # fmt: skip


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--method", default="grid")
    p.add_argument("--precision", default="float32")
    p.add_argument("--scene", default="thesis")
    p.add_argument("--width", type=int, default=1024)
    p.add_argument("--height", type=int, default=512)
    p.add_argument("--top", type=int, default=25)
    p.add_argument("--readback", action="store_true",
                   help="the grid build reads each level's count back (the CPU's way; CUDA's default keeps them on the device)")
    p.add_argument("--no-capture", action="store_true",
                   help="the grid build launches its levels one by one (CUDA's default replays them from a captured graph)")
    p.add_argument("--repeat", type=int, default=5, help="unprofiled renders timed (wall_ms: their median)")
    p.add_argument("--still", action="store_true", help="the same camera every call (a grid render then reuses its grid)")
    p.add_argument("--host-buffers", type=int, default=3, help="page-locked frame buffers (0: copies to fresh numpy arrays)")
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    install_shipped_kernels(args.device)
    if args.readback or args.no_capture:  # the old ways side by side, for every build of this process
        from functools import partialmethod

        from kernels.grid import AdaptiveGrid

        AdaptiveGrid.build = partialmethod(AdaptiveGrid.build, readback=True if args.readback else None, capture=not args.no_capture)
    settings = RenderSettings(width=args.width, height=args.height, method=args.method, precision=args.precision, device=args.device)
    session, base = Session(host_buffers=args.host_buffers), preset(args.scene)
    frames = iter(range(1, 100))

    def next_scene():
        """The scene with the camera moved a little each call, as in a sequence: a grid render
        rebuilds its grid (the same camera would reuse the session's grid and skip the build)."""
        if args.still:
            return base
        cam = base.camera
        return replace(base, camera=replace(cam, r=cam.r * (1.0 + 1e-4 * next(frames))))

    for _ in range(2):  # warm-up: compiled kernels, textures, buffers, the grid build's graph
        render(next_scene(), settings, session=session, aovs=())
    walls = []
    for _ in range(max(1, args.repeat)):
        t = time.perf_counter()
        res = render(next_scene(), settings, session=session, aovs=())
        wp.synchronize()
        walls.append(1e3 * (time.perf_counter() - t))
    unprofiled_ms = float(sorted(walls)[len(walls) // 2])
    prof = cProfile.Profile()
    t = time.perf_counter()
    prof.enable()
    render(next_scene(), settings, session=session, aovs=())
    wp.synchronize()
    prof.disable()
    profiled_ms = 1e3 * (time.perf_counter() - t)
    stats = pstats.Stats(prof)
    activity = cuda_activity(session, next_scene(), settings) if wp.get_device(args.device).is_cuda else None
    report = {"device": args.device, "card": wp.get_device(args.device).name, "commit": commit(), "method": args.method,
              "precision": args.precision, "scene": args.scene, "width": args.width, "height": args.height,
              "host_buffers": args.host_buffers, "still": args.still, "readback": args.readback,
              "capture": not args.no_capture, "grid_captured": res.stats.get("grid_captured"),
              "wall_ms": unprofiled_ms, "wall_ms_each": walls, "profiled_wall_ms": profiled_ms,
              "stats": {k: v for k, v in res.stats.items() if k.endswith("_ms")},
              "by_own_time": top(stats, "tottime", args.top), "by_cumulative": top(stats, "cumulative", args.top),
              "cuda_activity": activity}  # fmt: skip
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w", encoding="utf-8") as f:
        json.dump(report, f, indent=1)
    times = ", ".join(f"{k} {v:.1f}" for k, v in report["stats"].items())
    print(f"wall {unprofiled_ms:.1f} ms (median of {len(walls)}, min {min(walls):.1f}); captured {report['grid_captured']}; {times}")
    if activity:
        print(f"device activity {activity['device_ms']:.1f} ms in {activity['activities']} launches/copies (wall {activity['wall_ms']:.1f} ms)")
        for row in activity["by_name"][:12]:
            print(f"{row['device_ms']:9.2f} ms {row['count']:5d}x  {row['name']}")
    for row in report["by_own_time"][:12]:
        print(f"{row['own_ms']:9.2f} ms own {row['cumulative_ms']:9.2f} cum  {row['calls']:5d}  {row['function']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
