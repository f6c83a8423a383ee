"""The farm's steps of a stored-grid sequence from a plain Python (no Blender): grids and frames.

    python -m kerr_addon info   /shots/kerr_bake/kerr_sequence.json
    python -m kerr_addon grids  /shots/kerr_bake/kerr_sequence.json 0 3
    python -m kerr_addon frames /shots/kerr_bake 1 24

Run from the extension's folder (or a checkout), so that the engine is importable; the plan
itself is written by Blender (``bpy.ops.kerr.sequence_plan()``), the steps are the engine's
(kernels/paths/plan.py). docs/ADDON.md, "Sequences on stored grids".
"""

from __future__ import annotations

import json

from .engine import api


def main(argv: list[str] | None = None) -> int:
    """``python -m kerr_addon grids PLAN FIRST LAST | frames PLAN FIRST LAST | info PLAN``
    (PLAN: kerr_sequence.json or its bake folder; ``info`` prints the grid count and frame range
    as JSON). Bad input exits 2 with one line on stderr."""
    import argparse
    import sys

    ap = argparse.ArgumentParser(prog="python -m kerr_addon", description="steps of a stored-grid sequence")
    ap.add_argument("step", choices=("info", "grids", "frames"))
    ap.add_argument("plan")
    ap.add_argument("first", type=int, nargs="?")
    ap.add_argument("last", type=int, nargs="?")
    ap.add_argument("--device", default="plan", help="cpu, cuda:N or auto (default: the plan's)")
    args = ap.parse_args(argv)
    device = None if args.device == "auto" else args.device
    k = api()
    try:
        plan = k.load_plan(args.plan)
        if args.step == "info":
            print(json.dumps({"plan": plan.path, "grids": len(plan.grids), "frame_start": plan.frames.start,
                              "frame_end": plan.frames.stop - 1, "layers": plan.layers}))  # fmt: skip
            return 0
        device = plan.input(plan.frames.start, plan.layers[0]).settings.device if device == "plan" else device
        k.install_shipped_kernels(device)  # before the first launch
        p = k.Progress(on_step=lambda: print(f"Kerr: {args.step}: {p.line()}", flush=True))
        if args.step == "grids":
            k.bake_grids(plan, args.first or 0, args.last, device, p)
        else:
            k.bake_frames(plan, args.first, args.last, device, p)
    except k.EXPECTED_ERRORS + (OSError,) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"Kerr: {args.step}: {p.line()}, {p.rays} rays", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
