"""``python -m kerr_addon.farm export FILE.blend DIR``: write the farm job bundle of a saved file.

Needs the ``bpy`` module (pip ``bpy``, or Blender's own Python:
``blender -b FILE.blend --python-expr "import bpy; bpy.ops.kerr.export_farm_job(directory='DIR')"``).
Bad input (no such file, a scene that cannot make a job) exits 2 with one line on stderr.
"""

from __future__ import annotations

import argparse
import os
import sys

from . import DEVICES, GRID_DEVICES, FarmError, write_bundle


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m kerr_addon.farm", description="farm jobs of stored-grid sequences")
    sub = ap.add_subparsers(dest="command", required=True)
    ex = sub.add_parser("export", help="write the OpenJD job bundle (template.yaml, parameters.yaml) of FILE.blend")
    ex.add_argument("blend", help="the saved .blend (its scene's frame range is the job's)")
    ex.add_argument("directory", help="folder the bundle is written to")
    ex.add_argument("--shared-dir", help="the farm's shared storage holding the .blend (default: its folder)")
    ex.add_argument("--frames-per-task", type=int, default=10)
    ex.add_argument("--renders-per-task", type=int, default=5)
    ex.add_argument("--grid-tasks", type=int, default=1, help="1: grids in the plan's task; N: a Grids step of N tasks")
    ex.add_argument("--grid-device", choices=GRID_DEVICES, default="CUDA", help="CUDA requires a GPU host for the grids")
    ex.add_argument("--frame-device", choices=DEVICES, default="AUTO")
    ex.add_argument("--scene", help="scene name (default: the file's active scene)")
    args = ap.parse_args(argv)
    if not os.path.isfile(args.blend):
        print(f"error: no such file: {args.blend}", file=sys.stderr)
        return 2
    try:
        import bpy
    except ImportError:
        print("error: exporting reads the .blend and needs the bpy module (pip install bpy, or run inside Blender: "
              "blender -b FILE --python-expr \"import bpy; bpy.ops.kerr.export_farm_job(directory='DIR')\")", file=sys.stderr)  # fmt: skip
        return 2
    from .. import bridge, register
    from .scene import job_from_scene

    register()
    try:
        bpy.ops.wm.open_mainfile(filepath=os.path.abspath(args.blend), load_ui=False)
    except RuntimeError as exc:
        print(f"error: cannot open {args.blend}: {str(exc).strip().splitlines()[-1]}", file=sys.stderr)
        return 2
    scene = bpy.data.scenes.get(args.scene) if args.scene else bpy.context.scene
    options = {"frames_per_task": args.frames_per_task, "renders_per_task": args.renders_per_task,
               "grid_tasks": args.grid_tasks, "grid_device": args.grid_device, "frame_device": args.frame_device}  # fmt: skip
    try:
        if scene is None:
            raise FarmError(f"no scene {args.scene!r} in {args.blend}")
        job = job_from_scene(scene, bpy.data.filepath, args.shared_dir, **options)
        files = write_bundle(args.directory, job, args.shared_dir or os.path.dirname(bpy.data.filepath))
    except (FarmError, OSError) + bridge.expected_errors() as exc:
        print(f"error: {str(exc).strip().splitlines()[0]}", file=sys.stderr)
        return 2
    for path in files:
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
