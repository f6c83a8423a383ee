"""CPU speed before and after, side by side in one run: each case in a fresh process of each source
tree in turn (``--baseline``: a checkout of the commit to compare with), repeated (JSON).

    git archive a2cd899 | tar -x -C /tmp/base
    PYTHONPATH=$PWD python -m bench.perf_cpu --baseline /tmp/base --out docs/bench/perf_cpu.json

Cases (``--cases``):

- ``bake1080``: ``python -m kernels render --preset thesis --projection pinhole --fov 40 --width 1920
  --height 1080 --method grid --precision float32 --samples 16 --device cpu``, in process: the first
  render (a fresh session: set-up included) and a second still of a camera moved by 1e-6 r in the
  same session (set-up kept, a new grid: what a second bake of a session costs); wall and the
  render's breakdown (set-up, grid, frame, edge AA; rays).
- ``e2e1024``: the thesis preset at 1024×512 (equirect, float32, samples 1), grid against per pixel
  end to end: a lone render (a fresh session) and a second render of a moved camera in one session.
- ``aa``: edge error of the grid with 16 samples against the 16×16-ray per-pixel reference
  (box-filtered; 192×108 pinhole fov 40, float32, stars), over the edge pixels (whose 256 rays do
  not share one fate), mean |linear RGB| over channels ×255, and the AA rays. The reference is
  rendered once (by the tree under test) and cached in ``--cache``.

Machine load is recorded before every run (``os.getloadavg``); ratios are of medians over the
repeats of runs that alternate between the trees.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

BAKE_ARGS = ("render --preset thesis --projection pinhole --fov 40 --width 1920 --height 1080 --method grid "
             "--precision float32 --samples 16 --device cpu --out /tmp/unused.png").split()  # fmt: skip
KEYS = ("setup_ms", "trace_ms", "frame_ms", "aa_ms", "total_ms", "rays_traced", "aa_rays", "aa_edge_pixels", "aa_refined_pixels")


def _stats(result, wall_s: float) -> dict:
    s = result.stats
    return {"wall_s": wall_s, **{k: s.get(k) for k in KEYS if k in s}}


def worker(case: str, cache: str) -> dict:
    """One case in this process, with the ``kernels`` on sys.path (the tree under test)."""
    from dataclasses import replace

    import numpy as np

    from kernels import RenderSettings, preset, render
    from kernels.session import Session

    out: dict = {"loadavg_before": os.getloadavg()}
    if case == "bake1080":
        from kernels.cli import _settle_precision, build_scene, build_settings, make_parser

        args = make_parser().parse_args(BAKE_ARGS)
        scene = build_scene(args)
        settings, _ = _settle_precision(args, [scene], build_settings(args))
        render(scene, replace(settings, width=64, height=36), session=Session())  # kernels loaded (or compiled) first
        session = Session()
        t = time.perf_counter()
        first = render(scene, settings, session=session, aovs=())
        out["first"] = _stats(first, time.perf_counter() - t)
        moved = replace(scene, camera=replace(scene.camera, r=scene.camera.r * (1.0 + 1e-6)))
        t = time.perf_counter()
        second = render(moved, settings, session=session, aovs=())
        out["second"] = _stats(second, time.perf_counter() - t)
    elif case == "e2e1024":
        scene = preset("thesis")
        moved = replace(scene, camera=replace(scene.camera, r=scene.camera.r * (1.0 + 1e-6)))
        for method in ("pixel", "grid"):
            s = RenderSettings(width=1024, height=512, device="cpu", precision="float32", method=method)
            render(scene, replace(s, width=64, height=32), session=Session())  # kernels loaded first
            t = time.perf_counter()
            lone = render(scene, s, aovs=())
            out[f"{method}_lone"] = _stats(lone, time.perf_counter() - t)
            session = Session()
            render(scene, s, session=session, aovs=())
            t = time.perf_counter()
            again = render(moved, s, session=session, aovs=())
            out[f"{method}_session"] = _stats(again, time.perf_counter() - t)
    elif case == "aa":
        ref_s = RenderSettings(width=192, height=108, projection="pinhole", fov_deg=40.0, device="cpu", precision="float32")
        scene = preset("thesis")
        path = os.path.join(cache, "perf_cpu_aa_reference_192x108.npz")
        if os.path.exists(path):
            z = np.load(path)
            ref, edge = z["ref"], z["edge"]
        else:
            big = render(scene, replace(ref_s, width=192 * 16, height=108 * 16), aovs=("fate",))
            ref = big.beauty[..., :3].reshape(108, 16, 192, 16, 3).mean(axis=(1, 3))
            fate = big.aovs["fate"].reshape(108, 16, 192, 16)
            edge = fate.min(axis=(1, 3)) != fate.max(axis=(1, 3))
            os.makedirs(cache, exist_ok=True)
            np.savez(path, ref=ref, edge=edge)
        s = replace(ref_s, method="grid", samples=16)
        render(scene, s, aovs=())  # kernels loaded first
        t = time.perf_counter()
        r = render(scene, s, aovs=())
        err = np.abs(r.beauty[..., :3] - ref).mean(axis=-1)[edge]
        out["grid16"] = {**_stats(r, time.perf_counter() - t), "edge_pixels_reference": int(edge.sum()),
                         "mean_edge_error_255": 255 * float(err.mean()), "p99_edge_error_255": 255 * float(np.percentile(err, 99))}  # fmt: skip
    else:
        raise ValueError(f"unknown case {case!r}")
    return out


def run_tree(tree: str, case: str, cache: str) -> dict:
    env = {**os.environ, "PYTHONPATH": tree + os.pathsep + os.path.dirname(os.path.dirname(os.path.abspath(__file__)))}
    cmd = [sys.executable, "-m", "bench.perf_cpu", "--worker", case, "--tree", tree, "--cache", cache]
    t = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=tree)
    line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")), None)
    if proc.returncode != 0 or line is None:
        return {"error": (proc.stderr or proc.stdout)[-3000:], "process_s": time.perf_counter() - t}
    return {**json.loads(line[len("RESULT "):]), "process_s": time.perf_counter() - t}


def _median_of(runs: list[dict], path: tuple[str, str]) -> float | None:
    vals = [r[path[0]][path[1]] for r in runs if path[0] in r and r[path[0]].get(path[1]) is not None]
    return statistics.median(vals) if vals else None


def summarise(rows: dict) -> dict:
    """Medians per tree and after/before ratios of every timed field."""
    out = {}
    for case, trees in rows.items():
        base, new = trees.get("baseline", []), trees.get("new", [])
        parts = sorted({p for r in base + new for p, v in r.items() if isinstance(v, dict)})
        case_out = {}
        for part in parts:
            fields = sorted({f for r in base + new for f, v in r.get(part, {}).items() if isinstance(v, (int, float))})
            case_out[part] = {}
            for f in fields:
                b, n = _median_of(base, (part, f)), _median_of(new, (part, f))
                case_out[part][f] = {"baseline": b, "new": n, "new_over_baseline": (n / b) if b and n is not None else None}
        out[case] = case_out
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--baseline", help="source tree of the commit to compare with (git archive)")
    p.add_argument("--new", default=os.path.dirname(os.path.dirname(os.path.abspath(__file__))), help="source tree under test")
    p.add_argument("--cases", default="bake1080,e2e1024,aa")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--cache", default="/tmp/kerr_perf_cpu")
    p.add_argument("--out", default="perf_cpu.json")
    p.add_argument("--worker", help=argparse.SUPPRESS)
    p.add_argument("--tree", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.worker:
        print("RESULT " + json.dumps(worker(a.worker, a.cache)), flush=True)
        return 0
    if not a.baseline:
        p.error("--baseline is required")
    from kernels.variant import device_name, resolve_variant

    trees = {"baseline": os.path.abspath(a.baseline), "new": os.path.abspath(a.new)}
    rows: dict = {c: {"baseline": [], "new": []} for c in a.cases.split(",")}
    report = {"created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "card": device_name(resolve_variant("cpu", "float32")),
              "cpu_count": os.cpu_count(), "trees": trees, "repeat": a.repeat, "note": __doc__, "runs": rows}  # fmt: skip
    for case in rows:
        for k in range(a.repeat):
            order = ("baseline", "new") if k % 2 == 0 else ("new", "baseline")
            for name in order:
                r = run_tree(trees[name], case, a.cache)
                rows[case][name].append(r)
                print(case, k, name, json.dumps(r)[:400], flush=True)
                report["summary"] = summarise(rows)
                with open(a.out, "w") as f:
                    json.dump(report, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
