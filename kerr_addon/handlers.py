"""The sky at render time: each frame is baked (Bake on Render) or checked before it is written.

``render_init`` … ``render_complete``/``render_cancel`` bracket a render (a still or a whole
animation); ``render_pre`` names the frame about to render, and ``frame_change_post`` (which the
render pipeline runs on its own depsgraph for every frame, after animation is evaluated) then
either bakes that frame into the image sequence and keys the world's mapping rotation (Bake on
Render), or compares the bake the world shows with the scene at that frame (:func:`bake.bake_status`).
Changing data in ``frame_change_post`` makes the depsgraph evaluate a second pass, so the frame
renders with the new sky. The bake of a frame depends only on the evaluated scene of that frame, so
``blender -b file.blend -a`` on any split of the frame range gives the same images; frames already
baked with the same parameters are reused. Each frame reads the current Bake Folder and settings.

Stills. A still (``bpy.ops.render.render(write_still=True)``, F12) copies its output path right
after ``render_init``, before ``render_pre`` and the frame handlers run (Blender's
``RE_RenderFrame``), so a failure found there would come too late: the still would be written
from the old sky. So ``render_init`` already does for the current frame what the frame handlers
do (:func:`check_frame`: bake it with Bake on Render, else check the world's bake, and the stereo
eyes), on the viewport's depsgraph with the frame's animation applied. Python cannot tell a still from an animation at
``render_init``: for a render started by ``blender -b … -a``/``-f`` (always an animation, ``-f``
a one-frame one) nothing is done there; otherwise a Bake on Render bake made there is the file
that frame of an animation reuses, and a failure found there stops an animation too where the
current frame lies in the frame range (the animation would stop at that frame: it stops before
writing any), while outside the range it is undone at the first ``render_pre`` of an animation
(which renders other frames, each checked on its own).

Motion blur: the render engine evaluates the scene again at sub-frame times (the shutter's steps),
which runs ``frame_change_post`` with ``frame_subframe`` ≠ 0 or with the neighbouring frame's
number. Those evaluations bake nothing: a frame renders with its own bake (the camera's motion
blurs the geometry; the lensed sky is the one seen from the frame's camera position).

How a render is stopped (Python handlers cannot cancel one): the render's output path is replaced
by one Blender cannot write, carrying the message (:func:`failure_path`), so that no image is
written for that frame, Blender reports the error (``bpy.ops.render.render`` raises RuntimeError
in scripts) and stops the animation, and ``render_cancel``/``render_complete`` put the user's path
back. Blender 4.5 and later take the path as a path template: "Kerr: <message>
{kerr_stopped_the_render}" fails with "Parse errors in path 'Kerr: <message> …'" and writes
nothing. Blender 4.2–4.4 take the path literally: it becomes "<a regular file>/Kerr: <message>",
a folder that cannot be made, and the write fails with "Render error (…) cannot save: '…/Kerr:
<message>'". Blender itself exits 0 after a failed ``-a`` render, so for a command-line render
(``blender -b file.blend -a`` / ``-f N``) the add-on exits with status 1 there, so that render
farms see the failure. The message is also printed (``Kerr: render stopped: …``) and shown in the
panel (:func:`last_failure`) until the next render.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import threading

import bpy
from bpy.app.handlers import persistent

from . import animation, bake, bridge, objects, stereo
from . import world as world_nodes
from .engine import api

FAILED_EXIT_CODE = 1
CLI_RENDER_ARGS = ("-a", "--render-anim", "-f", "--render-frame")
MAX_MESSAGE = 900  # characters of the message carried in the output path (Blender's FILE_MAX is 1024)
PATH_TEMPLATES = bpy.app.version >= (4, 5, 0)  # the output path is a path template (module docstring)
STOP_VARIABLE = "{kerr_stopped_the_render}"  # no such template variable: Blender refuses the path


class _Render:
    active = False  # between render_init and render_complete/render_cancel
    frame: int | None = None  # the frame about to render (render_pre)
    init_frame: int | None = None  # the current frame at render_init: the frame a still renders
    failed: str | None = None  # the message of the failure that stopped this render
    failed_at_init: bool = False  # found by render_init for its frame (undone if the render starts elsewhere)
    user_filepath: str | None = None  # the output path, while it is replaced by the failure's path
    blocker: str | None = None  # Blender < 4.5: the regular file standing where the failure path's folder would be
    session = None  # Bake on Render: one engine session for the frames of this render (docs/RELIABILITY.md)
    last_failure: str | None = None  # the message of the last render that was stopped (the panel shows it)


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


def failure_path(message: str, templates: bool | None = None) -> str:
    """An output path Blender cannot write, so that the frame is not written and the render stops
    with an error that shows ``message`` (module docstring). ``templates``: whether Blender reads
    the path as a template (None: this Blender's)."""
    templates = PATH_TEMPLATES if templates is None else templates
    text = message.replace("{", "(").replace("}", ")").replace("#", "no. ")[:MAX_MESSAGE]
    if templates:
        return f"Kerr: {text} {STOP_VARIABLE}"
    if R.blocker is None or not os.path.isfile(R.blocker):
        fd, R.blocker = tempfile.mkstemp(prefix="kerr-render-stopped-")  # a file: no folder can be made there
        os.close(fd)
    name = "Kerr: " + text.replace("/", "\u2215").replace("\\", "\u29f5").replace("\0", "")  # slashes that make no folders
    return os.path.join(R.blocker, name)


def fail_render(scene, message: str, at_init: bool = False) -> None:
    """Stop the render at this frame with ``message`` (module docstring). ``at_init``: found by
    render_init for the current frame; outside the frame range that frame is a still's alone, so
    the literal path is used there (Blender 4.5+ checks an animation's path template before its
    first frame: a template would stop an animation that never renders the frame)."""
    print(f"Kerr: render stopped: {message}", file=sys.stderr, flush=True)
    if R.failed is None:
        R.failed, R.failed_at_init = message, at_init
        R.user_filepath = scene.render.filepath
    in_range = scene.frame_start <= scene.frame_current <= scene.frame_end
    scene.render.filepath = failure_path(message, templates=None if in_range or not at_init else False)


def _undo_failure(scene) -> None:
    """The user's output path back, the failure forgotten (render_init's, for a frame this render
    does not start at)."""
    if R.user_filepath is not None:
        scene.render.filepath = R.user_filepath
    R.failed, R.failed_at_init, R.user_filepath = None, False, None
    _remove_blocker()


def _remove_blocker() -> None:
    if R.blocker is not None:
        with contextlib.suppress(OSError):
            os.remove(R.blocker)
        R.blocker = None


def last_failure() -> str | None:
    """The message of the last render that was stopped (None: none since the last render began)."""
    return R.last_failure


@persistent
def on_render_init(scene, *_args) -> None:
    R.active, R.frame, R.failed, R.failed_at_init, R.user_filepath = True, None, None, False, None
    R.init_frame, R.last_failure = scene.frame_current, None
    _drop_session()
    if command_line_render():  # -a, -f: an animation, each frame checked by the frame handlers
        with contextlib.suppress(*bridge.expected_errors()):  # the first frame's own check reports it
            stereo.prepare_render(scene)  # the per-eye compositor set up before the job (kerr_addon/stereo.py)
        try:
            objects.prepare_render(scene)  # lensed objects: the lens and the compositor (kerr_addon/objects.py)
        except bridge.expected_errors() as exc:
            fail_render(scene, bridge.describe_error(exc))
        return
    try:
        check_frame(scene, _viewport_depsgraph(scene), at_init=True)
        objects.prepare_render(scene)  # lensed objects: the lens and the compositor (kerr_addon/objects.py)
    except bridge.expected_errors() as exc:
        fail_render(scene, _on_frame(scene, exc), at_init=True)
    except api().RenderCancelled:
        fail_render(scene, f"frame {scene.frame_current}: bake cancelled", at_init=True)


def _on_frame(scene, exc: BaseException) -> str:
    """The error's one line, naming the frame (once)."""
    message, frame = bridge.describe_error(exc), scene.frame_current
    return message if message.startswith(f"frame {frame}: ") else f"frame {frame}: {message}"


def _viewport_depsgraph(scene):
    """The view layer's depsgraph with the current frame evaluated as a render evaluates it
    (main thread: ``frame_set`` applies the animation, as the render's own depsgraph will, so
    that an unkeyed edit of an animated camera is checked as the render will see it; a render
    job's thread gets None: the scene as it is)."""
    if threading.current_thread() is not threading.main_thread():
        return None
    scene.frame_set(scene.frame_current, subframe=scene.frame_subframe)
    return bridge.evaluated_depsgraph()


def _drop_session() -> None:
    if R.session is not None:
        R.session.clear()
    R.session = None


@persistent
def on_render_pre(scene, *_args) -> None:
    R.frame = scene.frame_current
    if R.failed_at_init and R.frame != R.init_frame:
        _undo_failure(scene)  # an animation starting at another frame: the current frame's failure is not its


@persistent
def on_render_done(scene, *_args) -> None:
    failed = R.failed
    if R.user_filepath is not None:
        scene.render.filepath = R.user_filepath
    R.active, R.frame, R.failed, R.failed_at_init, R.user_filepath = False, None, None, False, None
    R.last_failure = failed
    _remove_blocker()
    _drop_session()
    objects.restore(scene)
    if failed is None:
        return
    if command_line_render():
        print(f"Kerr: render failed: {failed}", file=sys.stderr, flush=True)
        sys.stdout.flush()
        os._exit(FAILED_EXIT_CODE)  # Blender would exit 0 after a failed -a render; farms need to see it
    if not bpy.app.background:
        bpy.app.timers.register(lambda: _tell_window(failed), first_interval=0.2)


def _tell_window(message: str) -> None:
    """With a window: a popup with the message, where Blender's own report names a path."""
    wm = bpy.context.window_manager
    if wm is None or not wm.windows:
        return
    window = wm.windows[0]
    try:
        with bpy.context.temp_override(window=window, screen=window.screen):
            wm.popup_menu(lambda menu, _ctx: menu.layout.label(text=message), title="Kerr: render stopped", icon="ERROR")
    except (RuntimeError, TypeError, AttributeError) as exc:  # no window to draw in after all: the panel shows it
        print(f"Kerr: could not show the render's failure in a window ({exc})", file=sys.stderr)


def check_frame(scene, depsgraph=None, session=None, at_init: bool = False) -> None:
    """Make the current frame's render right or raise: the sky baked (Bake on Render) or checked,
    and the stereo eyes. ``at_init``: before the render job (render_init), where the stereo
    compositor is built and Bake on Render bakes that say nothing are quiet."""
    sky_for_render(scene, depsgraph, quiet=at_init)
    if at_init:
        stereo.for_render(scene, depsgraph, session=R.session, during_render=False)
    else:
        stereo.for_render(scene, depsgraph, session=session)  # per-eye backgrounds (kerr_addon/stereo.py)
        objects.for_render(scene, depsgraph)  # the frame's object pass (kerr_addon/objects.py)


def sky_for_render(scene, depsgraph=None, quiet: bool = False) -> bake.BakeJob | None:
    """Bake (or reuse) the current frame's sky, or check the world's bake against the frame; then
    the world must show a current bake of the frame (a still outside the frame range, a stale
    image). ``quiet``: no line for a reused sky.

    Raises the expected errors (a failed bake, a stale sky); None when nothing is to be done."""
    k = scene.kerr
    if k.black_hole is None:
        return None
    frame = scene.frame_current
    if not k.bake_on_render:
        world = scene.world
        if world is None or world.node_tree is None or world_nodes.NODE_ENV not in world.node_tree.nodes:
            return None  # this world does not show the Kerr sky: nothing of ours to check
        status = bake.bake_status(scene, frame, depsgraph, eyes=False)
        if not status.current:
            raise bridge.StaleBake(f"{status.message}; re-bake, or turn on Bake on Render")
        return None
    if R.active and R.session is None:  # the first frame this render bakes
        R.session = bake.new_session()
        bake.sweep_temporaries(bake.bake_folder(scene))
    session = R.session if R.active else None
    made = animation.frame_from_plan(scene, frame, depsgraph, session=session)
    job = None
    if made is not None:  # a frame of the bake folder's plan, made from its stored grids (or kept)
        state, path = ("made from stored grids" if made.frames_made else "reused"), bake.sequence_path(scene, frame)
        what = "sky"
    else:
        job = bake.bake_frame_of_sequence(scene, frame, depsgraph, session=session)
        job.session = None
        camera = job.camera.inp.settings if isinstance(job, bake.CameraBake) else None
        first, last = min(scene.frame_start, frame), max(scene.frame_end, frame)  # the sequence shows this frame too
        world_nodes.apply_sequence(scene, bake.bake_folder(scene), first, last, camera, baked=frame)  # the current Bake Folder
        state, path, what = ("reused" if job.skipped else "baked"), job.path, job.what
    _reload_world_images(scene)
    if not (quiet and state == "reused"):
        when = " before the render" if quiet else ""
        print(f"Kerr: frame {frame}: {what} {state}{when} ({path})", file=sys.stderr)
    status = bake.bake_status(scene, frame, depsgraph, eyes=False)
    if not status.current:  # what the world shows at this frame is not the bake just made
        raise bridge.StaleBake(f"{status.message} (after Bake on Render)")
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
        check_frame(scene, depsgraph, session=R.session)
    except bridge.expected_errors() as exc:
        fail_render(scene, _on_frame(scene, exc))
    except api().RenderCancelled:
        fail_render(scene, f"frame {scene.frame_current}: bake cancelled")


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
    R.active, R.frame, R.failed, R.failed_at_init, R.user_filepath = False, None, None, False, None
    _remove_blocker()
    _drop_session()
    from .jobs import drop_still_textures

    drop_still_textures()
