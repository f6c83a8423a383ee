"""One GPU call's sweep of the engine's speed options, side by side in one process (JSON).

    PYTHONPATH=$PWD python -m bench.perf_sweep --out $OUT/perf_sweep.json

Every section renders through the engine's API (``render(..., session=, aovs=())``) with the
thesis preset at 4096×2048 (``--width``/``--height``), each variant in a fresh session after
warm-up renders of its own (kernels compiled, the grid's graph recorded), and records wall
times (median and min) with the render's own breakdown, the device time per kernel of one more
render (Warp's activity timing), and a SHA-256 of the last beauty: variants that only change how
rays are scheduled or compiled must give the baseline's bytes (``same_as_baseline``).

On CUDA every module the sweep launches is compiled first, in parallel (``preload``: a fresh
machine has nothing cached; ``--no-preload`` compiles each at its first launch). Sections
(``--sections``, in this order; the JSON is rewritten after every variant, so a call cut short
keeps what it finished):

- ``grid``: a moving camera, every frame a new grid, float32, 16 edge samples (the animation
  path 50, 0.45π, 0 → 30, 0.40π, 1 in 100 frames, ``--frames`` of them after 3 warm-up frames):
  the grid build's options (``$KERR_GRID_BUILD``, kernels/grid/lattice.BuildOptions; the first
  variant is the level loop alone, as before them), the edge AA mode (kernels/antialias.py),
  and trace-kernel options (``$KERR_KERNEL_OPTIONS``, kernels/variant.KernelOptions); and
  ``jump``: the default build for a camera that alternates between two far-apart views (the
  prediction from the previous grid then misses: the worst case).
- ``pixel64``: per-pixel float64 at tolerance 1e-8, trace_kernel's register cap and block size.
- ``pixel32``: per-pixel float32 at 1e-5, the same options (must not get slower).
- ``frame``: the grid frame alone (the camera still: the grid reused) with frame_kernel's
  register cap (kernels/grid/frame.py launches it through ``kernel[precision]``, which applies
  the cap; its block size is Warp's).

``--quick``: 128×64 and two frames a variant, for a check of the script on the CPU.
"""

from __future__ import annotations

import argparse
import gc
import hashlib
import json
import math
import os
import statistics
import subprocess
import sys
import time
import traceback
from dataclasses import replace

import numpy as np
import warp as wp

from kernels import Camera, RenderSettings, preset, render
from kernels.antialias import set_aa_mode
from kernels.grid.lattice import BUILD_OPTIONS_ENV, AdaptiveGrid
from kernels.session import Session
from kernels.variant import device_name, parse_kernel_options, resolve_variant, set_kernel_options

# (name, $KERR_GRID_BUILD, AA mode, $KERR_KERNEL_OPTIONS); the first is the baseline
GRID_VARIANTS = [
    ("level_loop", "dense=0,predict=-1,max_blocks=0", "full", ""),
    ("capped_blocks", "dense=0,predict=-1,max_blocks=-1", "full", ""),
    ("dense2", "dense=2,predict=-1,max_blocks=-1", "full", ""),
    ("dense3", "dense=3,predict=-1,max_blocks=-1", "full", ""),
    ("default", None, "full", ""),  # kernels/grid/lattice.CUDA_BUILD_OPTIONS: dense=2, predict=2
    ("predict0", "dense=2,predict=0,max_blocks=-1", "full", ""),
    ("predict1", "dense=2,predict=1,max_blocks=-1", "full", ""),
    ("predict3", "dense=2,predict=3,max_blocks=-1", "full", ""),
    ("dense3_predict2", "dense=3,predict=2,max_blocks=-1", "full", ""),
    ("default_aa_adaptive", None, "adaptive", ""),
    ("default_trace_block128", None, "full", "trace_count_kernel=block:128;trace_kernel=block:128"),
    ("default_trace_block64", None, "full", "trace_count_kernel=block:64;trace_kernel=block:64"),
    ("default_trace_regs128", None, "full", "trace_count_kernel=regs:128;trace_kernel=regs:128"),
    ("default_trace_regs96_block128", None, "full", "trace_count_kernel=regs:96,block:128;trace_kernel=regs:96,block:128"),
    ("default_half_beauty", None, "full", ""),  # the beauty handed over as float16 (half the bytes to copy)
]
# (name, trace_kernel options); registers 65536 an SM: 242 a thread hold 8 warps, 168 12 (blocks of
# 128), 128 16, 96 20 (blocks of 128)
PIXEL_VARIANTS = [
    ("default", ""),
    ("block128", "trace_kernel=block:128"),
    ("block64", "trace_kernel=block:64"),
    ("regs168_block128", "trace_kernel=regs:168,block:128"),
    ("regs128", "trace_kernel=regs:128"),
    ("regs128_block128", "trace_kernel=regs:128,block:128"),
    ("regs96_block128", "trace_kernel=regs:96,block:128"),
]
PIXEL32_VARIANTS = [("default", ""), ("block128", "trace_kernel=block:128"), ("regs128", "trace_kernel=regs:128")]
FRAME_VARIANTS = [("default", ""), ("regs168", "frame_kernel=regs:168"), ("regs128", "frame_kernel=regs:128")]


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def path_cameras(n: int, start: int = 0) -> list[Camera]:
    """Frames ``start`` … of the animation benchmark's path (r 50 → 30, θ 0.45π → 0.40π, φ 0 → 1 in 100)."""
    out = []
    for k in range(start, start + n):
        t = k / 99.0
        out.append(Camera(50.0 - 20.0 * t, (0.45 - 0.05 * t) * math.pi, t))
    return out


def jump_cameras(n: int) -> list[Camera]:
    """Alternately two far-apart views (each frame's prediction comes from the other)."""
    views = [Camera(50.0, 0.45 * math.pi, 0.0), Camera(25.0, 0.30 * math.pi, 1.0)]
    return [replace(views[k % 2], r=views[k % 2].r * (1.0 + 1e-6 * k)) for k in range(n)]


class Options:
    """Apply a variant's build options, AA mode and kernel options; undo them on exit."""

    def __init__(self, build: str | None, aa: str | None, kernels: str):
        self.build, self.aa, self.kernels = build, aa, parse_kernel_options(kernels)

    def __enter__(self):
        self._env = os.environ.get(BUILD_OPTIONS_ENV)
        if self.build is None:
            os.environ.pop(BUILD_OPTIONS_ENV, None)
        else:
            os.environ[BUILD_OPTIONS_ENV] = self.build
        self._aa = set_aa_mode(self.aa)
        self._old = {name: set_kernel_options(name, opts) for name, opts in self.kernels.items()}
        return self

    def __exit__(self, *exc):
        if self._env is None:
            os.environ.pop(BUILD_OPTIONS_ENV, None)
        else:
            os.environ[BUILD_OPTIONS_ENV] = self._env
        set_aa_mode(self._aa)
        for name, opts in self._old.items():
            set_kernel_options(name, opts)


def preload(device: str, workers: int | None = None) -> dict:
    """Compile (or load) up front, in parallel, every module the sweep launches: the engine's at
    Warp's block size, and each variant's register-capped builds and block sizes of its kernels
    (one thread a module; a fresh GPU machine has nothing cached). Returns the seconds and count."""
    from kernels import aot
    from kernels.grid import frame as grid_frame
    from kernels import tracer as tracer_mod
    from kernels.variant import KernelOptions

    dev = wp.get_device(device)
    kernels = {"trace_kernel": tracer_mod.trace_kernel, "trace_count_kernel": tracer_mod.trace_count_kernel, "frame_kernel": grid_frame.frame_kernel}
    wanted: dict = {}  # module -> block sizes
    specs = [v[3] for v in GRID_VARIANTS] + [v[1] for v in PIXEL_VARIANTS + PIXEL32_VARIANTS + FRAME_VARIANTS]
    for spec in specs:
        for name, opts in parse_kernel_options(spec).items():
            pk = kernels.get(name)
            if pk is None:
                continue
            for prec in ("float32", "float64"):
                m = pk.kernel(prec, KernelOptions(opts.max_registers)).module
                wanted.setdefault(m, set()).add(opts.block_dim or 256)
    for m in aot.engine_modules():
        wanted.setdefault(m, set()).add(m.options["block_dim"])

    by_block: dict = {}
    for m, blocks in wanted.items():
        for b in blocks:
            by_block.setdefault(b, []).append(m)
    t0 = time.perf_counter()
    for b, mods in sorted(by_block.items()):  # Warp's parallel loader, one block size at a time
        wp.force_load(device=dev, modules=mods, block_dim=b, max_workers=workers or os.cpu_count() or 1)
    return {"seconds": time.perf_counter() - t0, "modules": len(wanted), "loads": sum(len(m) for m in by_block.values())}


def kernel_times(session: Session, scene, settings) -> dict:
    """Device ms and launches per kernel name of one render (Warp's activity timing)."""
    wp.timing_begin(cuda_filter=wp.TIMING_KERNEL)
    render(scene, settings, session=session, aovs=())
    wp.synchronize()
    rows: dict[str, dict] = {}
    for r in wp.timing_end():
        name = r.name.split("_cuda_kernel")[0]
        row = rows.setdefault(name, {"count": 0, "device_ms": 0.0})
        row["count"] += 1
        row["device_ms"] += r.elapsed
    return dict(sorted(rows.items(), key=lambda kv: -kv[1]["device_ms"]))


def grid_of(session: Session) -> AdaptiveGrid | None:
    return next((b for b in session._buffers.values() if isinstance(b, AdaptiveGrid)), None)


def run_frames(scene0, settings, cams_warm, cams_timed, timing: bool, moving: bool, beauty_dtype: str = "float32") -> dict:
    """Warm-up renders, then timed ones, in one fresh session; the breakdown of every timed frame;
    ``timing``: the device time per kernel of one more render (``moving``: of a camera moved a
    little, so that a grid render builds its grid; else of the last camera again)."""
    session = Session()
    try:
        t0 = time.perf_counter()
        for cam in cams_warm:
            render(replace(scene0, camera=cam), settings, session=session, aovs=(), beauty_dtype=beauty_dtype)
        warm_s = time.perf_counter() - t0
        walls, rows, last = [], [], None
        for cam in cams_timed:
            t = time.perf_counter()
            last = render(replace(scene0, camera=cam), settings, session=session, aovs=(), beauty_dtype=beauty_dtype)
            walls.append(1e3 * (time.perf_counter() - t))
            s = last.stats
            rows.append({k: s.get(k) for k in ("trace_ms", "frame_ms", "aa_ms", "grid_rays_launched", "grid_rays_prefetched", "grid_rays_traced_by_level",
                                               "rays_traced", "aa_rays", "aa_edge_pixels", "aa_refined_pixels", "grid_captured", "grid_reused")})  # fmt: skip
        out = {
            "warmup_s": warm_s, "wall_ms": walls, "wall_ms_median": statistics.median(walls), "wall_ms_min": min(walls), "frames": rows,
            "beauty_sha256": hashlib.sha256(np.ascontiguousarray(last.beauty, dtype=np.float32).tobytes()).hexdigest(),
        }  # fmt: skip
        for key in ("trace_ms", "frame_ms", "aa_ms", "grid_rays_launched", "aa_rays"):
            vals = [r[key] for r in rows if r.get(key) is not None]
            if vals:
                out[f"{key}_median"] = statistics.median(vals)
        g = grid_of(session)
        if g is not None:
            out["grid_state_sha256"] = hashlib.sha256(g.block_state.numpy().tobytes() + g.point_level.numpy().tobytes()).hexdigest()
            out["build_options"] = g.stats()["grid_build_options"]
        if timing:
            cam = cams_timed[-1]
            out["kernels"] = kernel_times(session, replace(scene0, camera=replace(cam, r=cam.r * (1.0 + 1e-7)) if moving else cam), settings)
        return out
    finally:
        session.clear()
        del session
        gc.collect()


def section(report: dict, name: str, variants, settings, scene0, cams_warm, cams_timed, save, build_aa=True, moving=True) -> None:
    rows = report.setdefault("sections", {}).setdefault(name, {"settings": repr(settings), "variants": {}})["variants"]
    base = None
    for v in variants:
        vname, build, aa, kern = v if build_aa else (v[0], None, None, v[1])
        t0 = time.perf_counter()
        try:
            with Options(build, aa, kern):
                half = "float16" if vname.endswith("_half_beauty") else "float32"
                row = run_frames(scene0, settings, cams_warm, cams_timed, timing=True, moving=moving, beauty_dtype=half)
        except Exception as exc:  # noqa: BLE001 - one variant's failure must not lose the others
            row = {"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()[-2000:]}
        row.update(build=build, aa=aa, kernel_options=kern, seconds=time.perf_counter() - t0)
        if base is None and "error" not in row:
            base = row
        if base is not None and "error" not in row:
            same_aa = (row.get("aa") or "") == (base.get("aa") or "") and not vname.endswith("_half_beauty")
            row["same_as_baseline"] = row["beauty_sha256"] == base["beauty_sha256"] if same_aa else None
            row["grid_same_as_baseline"] = row.get("grid_state_sha256") == base.get("grid_state_sha256") if "grid_state_sha256" in row else None
            row["speedup_vs_baseline"] = base["wall_ms_median"] / row["wall_ms_median"]
        rows[vname] = row
        print(f"{name}/{vname}: {row.get('wall_ms_median', float('nan')):.2f} ms median "
              f"(trace {row.get('trace_ms_median')}, frame {row.get('frame_ms_median')}, aa {row.get('aa_ms_median')}) "
              f"same={row.get('same_as_baseline')} {row.get('error', '')}", flush=True)  # fmt: skip
        save()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--width", type=int, default=4096)
    p.add_argument("--height", type=int, default=2048)
    p.add_argument("--frames", type=int, default=12, help="timed frames a grid variant (3 warm-up frames first)")
    p.add_argument("--sections", default="grid,pixel64,pixel32,frame")
    p.add_argument("--quick", action="store_true", help="128x64, 2 frames: a check of the script on the CPU")
    p.add_argument("--no-preload", action="store_true", help="compile each module at its first launch instead of all up front")
    p.add_argument("--out", default=os.path.join(os.environ.get("OUT", "."), "perf_sweep.json"))
    a = p.parse_args(argv)
    if a.quick:
        a.width, a.height, a.frames = 128, 64, 2
    variant = resolve_variant(a.device, "float32")
    report = {
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "commit": _commit(), "device": variant.device,
        "card": device_name(variant), "warp": wp.__version__, "width": a.width, "height": a.height, "frames": a.frames,
        "scene": "thesis preset", "note": __doc__,
    }  # fmt: skip
    os.makedirs(os.path.dirname(os.path.abspath(a.out)) or ".", exist_ok=True)

    def save():
        with open(a.out, "w") as f:
            json.dump(report, f, indent=1, default=str)

    scene0 = preset("thesis")
    sections = a.sections.split(",")
    t_all = time.perf_counter()
    if variant.is_cuda and not a.no_preload:
        report["preload"] = preload(variant.device)
        print(f"preloaded {report['preload']}", flush=True)
        save()
    warm, timed = path_cameras(3), path_cameras(a.frames, start=3)
    if "grid" in sections:
        s = RenderSettings(width=a.width, height=a.height, device=variant.device, precision="float32", method="grid", samples=16)
        section(report, "grid", GRID_VARIANTS, s, scene0, warm, timed, save)
        jump = jump_cameras(3 + a.frames)
        section(report, "jump", [GRID_VARIANTS[0], ("default", None, "full", "")], s, scene0, jump[:3], jump[3:], save)
    if "pixel64" in sections:
        s = RenderSettings(width=a.width, height=a.height, device=variant.device, precision="float64", tolerance=1e-8, method="pixel")
        cams = path_cameras(1)
        section(report, "pixel64", PIXEL_VARIANTS, s, scene0, cams, cams * 3, save, build_aa=False)
    if "pixel32" in sections:
        s = RenderSettings(width=a.width, height=a.height, device=variant.device, precision="float32", tolerance=1e-5, method="pixel")
        cams = path_cameras(1)
        section(report, "pixel32", PIXEL32_VARIANTS, s, scene0, cams, cams * 3, save, build_aa=False)
    if "frame" in sections:
        s = RenderSettings(width=a.width, height=a.height, device=variant.device, precision="float32", method="grid", samples=1)
        cams = path_cameras(1)
        section(report, "frame", FRAME_VARIANTS, s, scene0, cams * 2, cams * max(3, a.frames // 2), save, build_aa=False, moving=False)
    report["seconds"] = time.perf_counter() - t_all
    save()
    print(f"wrote {a.out} ({report['seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
