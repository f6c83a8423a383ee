"""A ``blender`` for the farm tests: the pip ``bpy`` module driven for the arguments the job
template uses, processed in order as Blender processes them, with the add-on registered first (a
worker's Blender has the extension enabled). Any other argument is refused (exit 2), so a template
that starts using one fails here until the stand-in learns it.

    -b                      background (the pip module always is)
    FILE.blend              open the file
    --python-exit-code N    a Python error in a later --python-expr exits N (else it is printed)
    --python-expr EXPR      run EXPR
    -o PATH  -s N  -e N     render output, frame start, frame end
    -a  /  -f N             render the animation / frame N (Blender's -f renders the range N..N)
    --                      the rest belongs to scripts

``KERR_STANDIN_NO_TRACE=1`` makes every engine trace raise (a worker that must not trace);
``KERR_STANDIN_LOG=FILE`` appends one JSON line per run: the arguments, the engine traces and
the Warp kernel launches it made.
"""

from __future__ import annotations

import json
import os
import sys
import traceback

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _count(counts: dict) -> None:
    """Count Warp kernel launches and engine traces; with KERR_STANDIN_NO_TRACE a trace raises."""
    import warp as wp

    launch = wp.launch

    def counted_launch(*a, **kw):
        counts["launches"] += 1
        return launch(*a, **kw)

    wp.launch = counted_launch
    from kernels import tracer

    trace = tracer.Tracer.trace

    def counted_trace(self, *a, **kw):
        # The edge pixels' sub-pixel rays (kernels/antialias.py) that every frame made from grids
        # traces are counted apart from grid and probe traces.
        aa = sys._getframe(1).f_globals.get("__name__", "").endswith(".antialias")
        counts["aa_traces" if aa else "traces"] += 1
        if os.environ.get("KERR_STANDIN_NO_TRACE") == "1":
            raise RuntimeError("stand-in: this worker must not trace (KERR_STANDIN_NO_TRACE=1)")
        return trace(self, *a, **kw)

    tracer.Tracer.trace = counted_trace


def _render(bpy, frames: tuple[int, int] | None) -> None:
    scene = bpy.context.scene
    if frames is None:
        bpy.ops.render.render(animation=True)
        return
    old = scene.frame_start, scene.frame_end
    scene.frame_start = scene.frame_end = frames[0]
    try:
        bpy.ops.render.render(animation=True)
    finally:
        scene.frame_start, scene.frame_end = old


def main(argv: list[str]) -> int:
    sys.path.insert(0, REPO)
    import bpy

    import kerr_addon
    from kerr_addon import handlers

    counts = {"traces": 0, "aa_traces": 0, "launches": 0}
    _count(counts)
    real = handlers.command_line_render  # the pip module has no binary path: it would never count as `blender -a`
    handlers.command_line_render = lambda argv=None, background=None, binary=None: real(argv, background, binary or "blender")
    sys.argv = ["blender"] + argv
    kerr_addon.register()
    exit_code, i, status = None, 0, 0
    try:
        while i < len(argv):
            arg = argv[i]
            value = argv[i + 1] if i + 1 < len(argv) else None
            if arg == "--":
                break
            if arg == "-b":
                i += 1
                continue
            if arg in ("--python-exit-code", "--python-expr", "-o", "-s", "-e", "-f") and value is None:
                print(f"stand-in: {arg} needs a value", file=sys.stderr)
                return 2
            if arg == "--python-exit-code":
                exit_code = int(value)
            elif arg == "--python-expr":
                try:
                    exec(compile(value, "<string>", "exec"), {"__name__": "__main__"})
                except Exception:  # noqa: BLE001 - Blender prints a script's error and goes on, or exits with the code
                    traceback.print_exc()
                    if exit_code is not None:
                        return exit_code
            elif arg == "-o":
                bpy.context.scene.render.filepath = value
            elif arg == "-s":
                bpy.context.scene.frame_start = int(value)
            elif arg == "-e":
                bpy.context.scene.frame_end = int(value)
            elif arg in ("-a", "-f"):
                try:
                    _render(bpy, None if arg == "-a" else (int(value), int(value)))
                except RuntimeError as exc:  # the add-on stopped the render (its handler exits 1 in a real Blender)
                    print(f"stand-in: render failed: {exc}", file=sys.stderr)
                    return 1
                i += 0 if arg == "-a" else 1
            elif arg.endswith(".blend") and not arg.startswith("-"):
                bpy.ops.wm.open_mainfile(filepath=arg, load_ui=False)
                i += 1
                continue
            else:
                print(f"stand-in: unsupported argument {arg!r} (tests/farm/blender_standin.py)", file=sys.stderr)
                return 2
            i += 2 if arg in ("--python-exit-code", "--python-expr", "-o", "-s", "-e") else 1
    finally:
        log = os.environ.get("KERR_STANDIN_LOG")
        if log:
            with open(log, "a") as f:
                f.write(json.dumps({"argv": argv, **counts}) + "\n")
        sys.stdout.flush()
    return status


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
