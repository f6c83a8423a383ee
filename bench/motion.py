"""What a moving camera costs (docs/MOTION.md): frame times at rest and moving, as JSON.

    python -m bench.motion --device cuda:0 --out motion.json
    python -m bench.motion --against <folder holding another checkout's kernels/>   # rest, side by side
    python -m bench.motion --versus-rest                                            # moving against rest

Cases (thesis preset, ``Session.render(..., aovs=())``, after a first call that compiles and
builds): per pixel in float32 and float64, and the adaptive grid in float32 traced anew every
frame (the camera's r steps by 1e-6 M per frame, so no grid is reused) and reused (frame
generation only), each at rest and with the camera moving sideways (β_φ = 0.5) or falling
(β_r = −0.5). Plain: the median of ``--repeat`` frames per case.

``--against DIR``: that checkout's engine is imported in the same process under another package
name and every rest case is rendered by the two engines in turn, frame by frame (the order
alternating), so that the ratio of their times sees the same machine state (a shared CPU drifts
by tens of percent between runs): the cost of the boost's code at rest. ``--versus-rest``: each
moving case and the same engine's rest case in turn: the cost of moving. Each case gets its
ratios' median and the ratio of the minima.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import importlib.util
import os
import statistics
import sys
import time

from bench.common import header, run_cli, write_json

MOTIONS = {"rest": None, "side": (0.0, 0.0, 0.5), "fall": (-0.5, 0.0, 0.0)}


def cases(k, width: int, height: int, device: str) -> dict:
    """{name: (settings, frame → scene)} of every case the engine ``k`` can render (an engine
    without ``Camera.velocity``, from before it, has the rest cases alone)."""
    base = k.preset("thesis")
    moving = "velocity" in {f.name for f in dataclasses.fields(k.Camera)}
    out = {}
    for label, v in MOTIONS.items():
        if v is not None and not moving:
            continue

        def scene_at(i, v=v, step=0.0):
            cam = dataclasses.replace(base.camera, r=base.camera.r + step * i)
            if v is not None:
                cam = dataclasses.replace(cam, velocity=v)
            return dataclasses.replace(base, camera=cam)

        for precision in ("float32", "float64"):
            out[f"pixel_{precision}_{label}"] = (
                k.RenderSettings(width=width, height=height, device=device, precision=precision, samples=1), scene_at
            )  # fmt: skip
        grid = k.RenderSettings(width=width, height=height, device=device, precision="float32", samples=1, method="grid")
        out[f"grid_new_float32_{label}"] = (grid, lambda i, f=scene_at: f(i, step=1e-6))
        out[f"grid_reuse_float32_{label}"] = (grid, scene_at)
    return out


def load_as(folder: str, name: str):
    """The ``kernels`` package under ``folder`` imported as the package ``name`` (its imports are
    relative, so it runs beside this checkout's)."""
    spec = importlib.util.spec_from_file_location(
        name, os.path.join(folder, "kernels", "__init__.py"), submodule_search_locations=[os.path.join(folder, "kernels")]
    )  # fmt: skip
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def _render(session, scene, settings):
    """``render()`` of the engine ``session`` belongs to (this checkout's or the one compared against)."""
    pipeline = importlib.import_module(type(session).__module__.rsplit(".", 1)[0] + ".pipeline")
    return pipeline.render(scene, settings, session=session, aovs=())


def _frame_ms(wp, session, settings, scene) -> float:
    wp.synchronize()
    t0 = time.perf_counter()
    _render(session, scene, settings)
    wp.synchronize()
    return 1e3 * (time.perf_counter() - t0)


def plain(k, args) -> dict:
    """The median of ``args.repeat`` frames of every case, one case after another."""
    import warp as wp

    out = {}
    for name, (settings, scene_at) in cases(k, args.width, args.height, args.device).items():
        if args.only and not name.startswith(tuple(args.only.split(","))):
            continue
        session = importlib.import_module(k.__name__ + ".session").Session()
        t0 = time.perf_counter()
        _render(session, scene_at(0), settings)
        first = time.perf_counter() - t0
        times = [_frame_ms(wp, session, settings, scene_at(i)) for i in range(1, args.repeat + 1)]
        out[name] = {"median_ms": statistics.median(times), "min_ms": min(times), "ms": times, "first_s": first}
        print(f"{name}: median {statistics.median(times):.2f} ms (min {min(times):.2f}; first {first:.1f} s)", flush=True)
    return out


def interleaved(k, other, args) -> dict:
    """Rest cases of ``k`` and ``other`` in turn; ``other`` is ``k``: each moving case and the rest
    case of its kind in turn (module docstring)."""
    import warp as wp

    versus_rest = other is k
    mine = {n: c for n, c in cases(k, args.width, args.height, args.device).items() if n.endswith("_rest") != versus_rest}
    theirs = cases(other, args.width, args.height, args.device)
    out = {}
    for name, (settings, scene_at) in mine.items():
        if args.only and not name.startswith(tuple(args.only.split(","))):
            continue
        ref = theirs[name.rsplit("_", 1)[0] + "_rest" if versus_rest else name]
        runs = [(importlib.import_module(k.__name__ + ".session").Session(), *mine[name]),
                (importlib.import_module(other.__name__ + ".session").Session(), *ref)]  # fmt: skip
        for session, s, f in runs:
            _render(session, f(0), s)  # compiles, builds
        times = ([], [])
        for i in range(1, args.repeat + 1):
            order = (0, 1) if i % 2 else (1, 0)
            for j in order:
                session, s, f = runs[j]
                times[j].append(_frame_ms(wp, session, s, f(i)))
        ratios = [a / b for a, b in zip(*times)]
        out[name] = {"ms": times[0], "against_ms": times[1], "ratio_median": statistics.median(ratios),
                     "ratio_of_mins": min(times[0]) / min(times[1])}  # fmt: skip
        print(f"{name}: {statistics.median(times[0]):.1f} ms against {statistics.median(times[1]):.1f} ms; ratio median "
              f"{statistics.median(ratios):.3f}, of the minima {min(times[0]) / min(times[1]):.3f}", flush=True)  # fmt: skip
    return out


def run(args) -> None:
    import kernels as k
    from kernels.variant import resolve_variant

    if args.against:
        found = interleaved(k, load_as(args.against, "kernels_against"), args)
        against = os.path.abspath(args.against)
    elif args.versus_rest:
        found, against = interleaved(k, k, args), "the same engine's rest cases"
    else:
        found, against = plain(k, args), None
    out = {**header(resolve_variant(args.device, "float32")), "width": args.width, "height": args.height,
           "repeat": args.repeat, "against": against, "cases": found}  # fmt: skip
    if args.out:
        write_json(args.out, out)


def main(argv=None) -> int:
    from kernels.cli_args import Parser, count

    p = Parser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--width", type=count, default=512)
    p.add_argument("--height", type=count, default=256)
    p.add_argument("--repeat", type=count, default=5)
    p.add_argument("--only", default=None, help="comma-separated case name prefixes")
    p.add_argument("--against", default=None, help="a folder holding another checkout's kernels/: rest cases interleaved")
    p.add_argument("--versus-rest", action="store_true", help="each moving case interleaved with the same engine's rest case")
    p.add_argument("--out", default=None)
    return run_cli(p, run, argv)


if __name__ == "__main__":
    sys.exit(main())
