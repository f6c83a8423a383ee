"""Bake on render: each frame's sky is baked just before the frame renders.

``render_init`` … ``render_complete``/``render_cancel`` bracket a render (a still or a whole
animation); inside it, ``frame_change_post`` (which the render pipeline runs on its own
depsgraph for every frame, after animation is evaluated) bakes the frame into the image sequence
and keys the world's mapping rotation. Changing data in ``frame_change_post`` makes the depsgraph
evaluate a second pass, so the frame renders with the new sky. The bake of a frame depends only
on the evaluated scene of that frame, so ``blender -b file.blend -a`` on any split of the frame
range gives the same images; frames already baked with the same parameters are reused.
"""

from __future__ import annotations

import sys

import bpy
from bpy.app.handlers import persistent

from . import bake, bridge

_rendering = False


@persistent
def on_render_init(scene, *_args) -> None:
    global _rendering
    _rendering = True


@persistent
def on_render_done(scene, *_args) -> None:
    global _rendering
    _rendering = False


def bake_for_render(scene, depsgraph=None) -> bake.BakeJob | None:
    """Bake (or reuse) the current frame's sky; failures are logged, never raised into Blender."""
    if not scene.kerr.bake_on_render or scene.kerr.black_hole is None:
        return None
    frame = scene.frame_current
    try:
        job = bake.bake_frame_of_sequence(scene, frame, depsgraph)
        env, _mapping = bake.world_nodes(scene)
        if env.image is None or env.image.name != bake.IMAGE_SEQUENCE:
            bake.apply_sequence(scene, scene.frame_start, scene.frame_end)
        else:
            env.image.reload()  # a frame baked now replaces any cached (missing or stale) image
    except bridge.expected_errors() as exc:
        print(f"Kerr: frame {frame}: sky not baked: {bridge.describe_error(exc)}", file=sys.stderr)
        return None
    state = "reused" if job.skipped else "baked"
    print(f"Kerr: frame {frame}: sky {state} ({job.path})", file=sys.stderr)
    return job


@persistent
def on_frame_change_post(scene, depsgraph=None) -> None:
    if _rendering:
        bake_for_render(scene, depsgraph)


HANDLERS = (
    (bpy.app.handlers.render_init, on_render_init),
    (bpy.app.handlers.render_complete, on_render_done),
    (bpy.app.handlers.render_cancel, on_render_done),
    (bpy.app.handlers.frame_change_post, on_frame_change_post),
)


def register() -> None:
    for handlers, fn in HANDLERS:
        if fn not in handlers:
            handlers.append(fn)


def unregister() -> None:
    global _rendering
    for handlers, fn in HANDLERS:
        while fn in handlers:
            handlers.remove(fn)
    _rendering = False
