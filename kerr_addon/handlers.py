"""The sky at render time: each frame is baked (Bake on Render) or checked just before it renders.

``render_init`` … ``render_complete``/``render_cancel`` bracket a render (a still or a whole
animation); ``render_pre`` names the frame about to render, and ``frame_change_post`` (which the
render pipeline runs on its own depsgraph for every frame, after animation is evaluated) then
either bakes that frame into the image sequence and keys the world's mapping rotation (Bake on
Render), or compares the bake the world shows with the scene at that frame (:func:`bake.bake_status`).
Changing data in ``frame_change_post`` makes the depsgraph evaluate a second pass, so the frame
renders with the new sky. The bake of a frame depends only on the evaluated scene of that frame, so
``blender -b file.blend -a`` on any split of the frame range gives the same images; frames already
baked with the same parameters are reused. Each frame reads the current Bake Folder and settings.

Motion blur: the render engine evaluates the scene again at sub-frame times (the shutter's steps),
which runs ``frame_change_post`` with ``frame_subframe`` ≠ 0 or with the neighbouring frame's
number. Those evaluations bake nothing: a frame renders with its own bake (the camera's motion
blurs the geometry; the lensed sky is the one seen from the frame's camera position).

A failed bake or a stale sky stops the render with the error, and no image is written for that
frame: the render's output path is replaced by an invalid path template that carries the message,
so Blender reports "Parse errors in path '{Kerr: …}'" when it tries to write the frame, stops the
animation (``bpy.ops.render.render`` raises RuntimeError in scripts) and runs ``render_cancel``,
which puts the user's path back. Blender itself exits 0 after a failed ``-a`` render, so for a
command-line render (``blender -b file.blend -a`` / ``-f N``) the add-on exits with status 1 there,
so that render farms see the failure. (A still rendered by ``bpy.ops.render.render(write_still=True)``
from a script copies its output path before the frame handlers run: the error is printed, but
Blender writes that still; ``-f N`` is the command-line form that fails.)
"""

from __future__ import annotations

import os
import sys

import bpy
from bpy.app.handlers import persistent

from . import animation, bake, bridge, objects, stereo
from . import world as world_nodes
from .engine import api

FAILED_EXIT_CODE = 1
CLI_RENDER_ARGS = ("-a", "--render-anim", "-f", "--render-frame")
MAX_MESSAGE = 900  # characters of the message carried in the output path (Blender's FILE_MAX is 1024)


class _Render:
    active = False  # between render_init and render_complete/render_cancel
    frame: int | None = None  # the frame about to render (render_pre)
    failed: str | None = None  # the message of the failure that stopped this render
    user_filepath: str | None = None  # the output path, while it is replaced by the failure's template
    session = None  # Bake on Render: one engine session for the frames of this render (docs/RELIABILITY.md)


R = _Render()


def command_line_render(argv=None, background=None, binary=None) -> bool:
    """A render started by Blender's ``-a``/``-f`` options in background mode (not by a script:
    there ``bpy.ops.render.render`` raises, and the script decides). Arguments after ``--`` belong
    to scripts and are not looked at. The pip ``bpy`` module (no Blender binary) never is one."""
    argv = sys.argv if argv is None else argv
    background = bpy.app.background if background is None else background
    binary = bpy.app.binary_path if binary is None else binary
    if not (background and binary):
        return False
    argv = argv[: argv.index("--")] if "--" in argv else argv
    return any(arg in CLI_RENDER_ARGS for arg in argv[1:])


def failure_template(message: str) -> str:
    """An output path that Blender cannot expand (a path template with a format specifier), so the
    frame is not written and the render stops with an error that shows ``message``."""
    text = message.replace("{", "(").replace("}", ")")[:MAX_MESSAGE]
    return "{Kerr: " + text + "}"


def fail_render(scene, message: str) -> None:
    """Stop the render at this frame with ``message`` (module docstring)."""
    print(f"Kerr: render stopped: {message}", file=sys.stderr, flush=True)
    if R.failed is None:
        R.failed = message
        R.user_filepath = scene.render.filepath
    scene.render.filepath = failure_template(message)


@persistent
def on_render_init(scene, *_args) -> None:
    R.active, R.frame, R.failed, R.user_filepath = True, None, None, None
    _drop_session()
    stereo.prepare_render(scene)  # the per-eye compositor set up before the job (kerr_addon/stereo.py)
    try:
        objects.prepare_render(scene)  # lensed objects: the lens and the compositor (kerr_addon/objects.py)
    except bridge.expected_errors() as exc:
        fail_render(scene, bridge.describe_error(exc))


def _drop_session() -> None:
    if R.session is not None:
        R.session.clear()
    R.session = None


@persistent
def on_render_pre(scene, *_args) -> None:
    R.frame = scene.frame_current


@persistent
def on_render_done(scene, *_args) -> None:
    failed = R.failed
    if R.user_filepath is not None:
        scene.render.filepath = R.user_filepath
    R.active, R.frame, R.failed, R.user_filepath = False, None, None, None
    _drop_session()
    objects.restore(scene)
    if failed is not None and command_line_render():
        print(f"Kerr: render failed: {failed}", file=sys.stderr, flush=True)
        sys.stdout.flush()
        os._exit(FAILED_EXIT_CODE)  # Blender would exit 0 after a failed -a render; farms need to see it


def sky_for_render(scene, depsgraph=None) -> bake.BakeJob | None:
    """Bake (or reuse) the current frame's sky, or check the world's bake against the frame.

    Raises the expected errors (a failed bake, a stale sky); None when nothing is to be done."""
    k = scene.kerr
    if k.black_hole is None:
        return None
    frame = scene.frame_current
    if not k.bake_on_render:
        world = scene.world
        if world is None or world.node_tree is None or world_nodes.NODE_ENV not in world.node_tree.nodes:
            return None  # this world does not show the Kerr sky: nothing of ours to check
        status = bake.bake_status(scene, frame, depsgraph)
        if not status.current:
            raise bridge.StaleBake(f"{status.message}; re-bake, or turn on Bake on Render")
        return None
    if R.active and R.session is None:  # the first frame this render bakes
        R.session = bake.new_session()
        bake.sweep_temporaries(bake.bake_folder(scene))
    made = animation.frame_from_plan(scene, frame, depsgraph, session=R.session if R.active else None)
    if made is not None:  # a frame of the bake folder's plan, made from its stored grids (or kept)
        _reload_world_images(scene)
        state = "made from stored grids" if made.frames_made else "reused"
        print(f"Kerr: frame {frame}: sky {state} ({bake.sequence_path(scene, frame)})", file=sys.stderr)
        return None
    job = bake.bake_frame_of_sequence(scene, frame, depsgraph, session=R.session if R.active else None)
    job.session = None
    camera = job.camera.inp.settings if isinstance(job, bake.CameraBake) else None
    world_nodes.apply_sequence(scene, bake.bake_folder(scene), scene.frame_start, scene.frame_end, camera)  # the current Bake Folder
    _reload_world_images(scene)
    state = "reused" if job.skipped else "baked"
    print(f"Kerr: frame {frame}: sky {state} ({job.path})", file=sys.stderr)
    return job


def _reload_world_images(scene) -> None:
    """A frame baked now replaces any cached (missing or stale) image of the world's Kerr nodes."""
    nodes = scene.world.node_tree.nodes
    for name in (world_nodes.NODE_ENV, world_nodes.NODE_CAMERA_IMAGE):
        if name in nodes and nodes[name].image is not None:
            nodes[name].image.reload()


@persistent
def on_frame_change_post(scene, depsgraph=None) -> None:
    if not R.active or R.failed is not None:
        return
    if R.frame is None or scene.frame_current != R.frame or scene.frame_subframe != 0.0:
        return  # a sub-frame evaluation (motion blur): the frame's own bake is used (module docstring)
    try:
        sky_for_render(scene, depsgraph)
        stereo.for_render(scene, depsgraph, session=R.session)  # per-eye backgrounds (kerr_addon/stereo.py)
        objects.for_render(scene, depsgraph)  # the frame's object pass (kerr_addon/objects.py)
    except bridge.expected_errors() as exc:
        fail_render(scene, bridge.describe_error(exc))
    except api().RenderCancelled:
        fail_render(scene, f"frame {scene.frame_current}: sky bake cancelled")


HANDLERS = (
    (bpy.app.handlers.render_init, on_render_init),
    (bpy.app.handlers.render_pre, on_render_pre),
    (bpy.app.handlers.render_complete, on_render_done),
    (bpy.app.handlers.render_cancel, on_render_done),
    (bpy.app.handlers.frame_change_post, on_frame_change_post),
)


def register() -> None:
    for handlers, fn in HANDLERS:
        if fn not in handlers:
            handlers.append(fn)
    objects.register()


def unregister() -> None:
    objects.unregister()
    for handlers, fn in HANDLERS:
        while fn in handlers:
            handlers.remove(fn)
    R.active, R.frame, R.failed, R.user_filepath = False, None, None, None
    _drop_session()
