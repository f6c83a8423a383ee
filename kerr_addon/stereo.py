"""Stereo in Blender: per-eye bakes delivered through the compositor.

The World cannot show a different image per eye (Cycles loops over the views inside one engine
call; no node knows the view), but the compositor runs per view and its Image node reads a
multi-view EXR per view. So a stereo bake renders both eyes of the scene camera
(kernels/stereo.py: eyes from the camera's ``CameraStereoData``; ODS for an equirectangular
camera with spherical stereo) into one multi-view EXR at the render's resolution, and the
compositor lays the render (film transparent) over it. The World keeps its mono bake for
lighting and reflections.

The Kerr panel's Stereo setting (``Scene.kerr.stereo``) follows the scene: with Multi-View on in
Stereo 3D format each bake also renders the eyes, from the camera's ``CameraStereoData``
(interocular and convergence distance, convergence mode, pivot; spherical stereo and pole merge
for ODS); Mono bakes the World alone. Stills bake <bake folder>/kerr_stereo.exr; sequences and
Bake on Render bake kerr_stereo_####.exr per frame, reusing a frame whose header holds the same
parameter hash (an interrupted bake resumes), and point the compositor at the frame being
rendered (:func:`for_render`, called before each frame renders).
Not done: ODS in Blender (an equirectangular camera with spherical stereo needs its full-sky view
turned by the camera, which the camera bake does not do yet): such a camera is refused with a
message, and so are orthographic cameras.
"""

from __future__ import annotations

import math
import os
from dataclasses import replace

import hashlib
import json
import sys

from . import bridge
from .bake import HASH_KEY, bake_folder, baked_hash, check_writable

STEREO_NAME = "kerr_stereo.exr"
STEREO_SEQUENCE = "kerr_stereo_{frame:04d}.exr"
GROUP_NAME = "Kerr Stereo"
IMAGE_NAME = "Kerr Stereo Background"
CONVERGENCE = {"OFFAXIS": "off-axis", "PARALLEL": "parallel", "TOE": "toe-in"}
PIVOT = {"CENTER": "center", "LEFT": "left", "RIGHT": "right"}


def uses_stereo(bl_scene) -> bool:
    """The scene renders two eyes: Multi-View on in Stereo 3D format."""
    r = bl_scene.render
    return bool(r.use_multiview) and r.views_format == "STEREO_3D"


def active(bl_scene) -> bool:
    """Bakes render the eyes: the Stereo setting follows Multi-View and the scene has a camera."""
    return getattr(bl_scene.kerr, "stereo", "AUTO") == "AUTO" and uses_stereo(bl_scene) and bl_scene.camera is not None


def rig(bl_scene, camera=None):
    """(kernels.stereo.Stereo, mode) of the scene camera's stereo data; distances from Blender
    units to M through ``Scene.kerr.units_per_m``. Mode "ods" for an equirectangular camera with
    spherical stereo, else "eyes"."""
    k_mod = bridge.engine()
    from kernels.stereo import Stereo  # the engine package, as bridge.engine() imported it

    cam = camera or bl_scene.camera
    st = cam.data.stereo
    upm = float(bl_scene.kerr.units_per_m)
    pole = st.use_pole_merge
    ods = cam.data.type == "PANO" and getattr(cam.data, "panorama_type", "") == "EQUIRECTANGULAR" and st.use_spherical_stereo
    del k_mod
    mode = CONVERGENCE[st.convergence_mode]
    if cam.data.type == "PANO" and mode == "off-axis":
        mode = "parallel"  # Blender shifts no panoramic camera (BKE_camera_multiview_shift_x)
    return Stereo(
        ipd=float(st.interocular_distance) / upm, convergence_mode=mode, pivot=PIVOT[st.pivot],
        convergence=float(st.convergence_distance) / upm,
        pole_merge_from=float(st.pole_merge_angle_from) if pole else None,
        pole_merge_to=float(st.pole_merge_angle_to) if pole else None,
    ), ("ods" if ods else "eyes")  # fmt: skip


def stereo_input(bl_scene, depsgraph=None):
    """The engine input of the camera's own view (bridge.camera_projection) at the render's
    resolution: no margin, the compositor lays it pixel for pixel under the render. A camera
    without a camera bake (orthographic, equirectangular) raises PlacementError: ODS in Blender
    needs the camera's rotation on the full-sky bake, not done yet."""
    inp = bridge.bake_input(bl_scene, depsgraph, target="camera")
    s = inp.settings
    m = s.margin
    return replace(inp, settings=replace(s, margin=0, width=s.width - 2 * m, height=s.height - 2 * m))


def stereo_path(bl_scene, frame: int | None = None) -> str:
    """The eyes' bake of a still (``frame`` None) or of a frame of a sequence."""
    name = STEREO_NAME if frame is None else STEREO_SEQUENCE.format(frame=frame)
    return os.path.join(bake_folder(bl_scene), name)


def stereo_hash(inp, stereo, mode: str) -> str:
    """What the eyes' bake depends on: the camera view's engine input and the rig."""
    text = json.dumps([inp.content_hash(), mode, stereo.__dict__], sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def bake_stereo(bl_scene, depsgraph=None, frame: int | None = None, session=None, apply: bool = True) -> str:
    """Render both eyes of the scene camera into :func:`stereo_path` (multi-view: views left,
    right) unless that file holds the same parameters already, and (``apply``) point the
    compositor at it; returns the path."""
    from kernels.io import write_multiview_exr
    from kernels.stereo import render_stereo

    inp = stereo_input(bl_scene, depsgraph)
    bridge.validate(inp)
    stereo, mode = rig(bl_scene)
    path = stereo_path(bl_scene, frame)
    digest = stereo_hash(inp, stereo, mode)
    if baked_hash(path) != digest:
        settings = inp.settings if mode == "eyes" else replace(inp.settings, samples=1, method="pixel")
        pair = render_stereo(inp.scene, settings, stereo, mode, aovs=(), session=session)
        folder = bake_folder(bl_scene)
        check_writable(folder)
        meta = {HASH_KEY: digest, "content_hash": inp.content_hash(), "stereo": {"mode": mode, **stereo.__dict__}}
        write_multiview_exr(path, {eye: (r.beauty, {}) for eye, r in pair.items()}, meta)
    if apply:
        apply_compositor(bl_scene, path)
    return path


def bake_stereo_sequence(bl_scene, frame_start: int, frame_end: int, session=None) -> list[str]:
    """Both eyes of every frame (resumable: frames baked with the same parameters are kept); the
    scene is left at ``frame_start``'s bake."""
    import bpy

    paths = []
    current = bl_scene.frame_current
    try:
        for frame in range(frame_start, frame_end + 1):
            bl_scene.frame_set(frame)
            paths.append(bake_stereo(bl_scene, bpy.context.evaluated_depsgraph_get(), frame, session=session, apply=False))
    finally:
        bl_scene.frame_set(current)
    apply_compositor(bl_scene, paths[0])
    return paths


def for_render(bl_scene, depsgraph=None, session=None) -> str | None:
    """Before a frame renders (handlers.on_frame_change_post): with stereo active, bake the frame's
    eyes (Bake on Render) or check that they are current, and show them through the compositor.
    Raises bridge.StaleBake where the frame's eyes are missing or stale without Bake on Render."""
    if not active(bl_scene) or bl_scene.kerr.black_hole is None:
        return None
    frame = bl_scene.frame_current
    if bl_scene.kerr.bake_on_render:
        path = bake_stereo(bl_scene, depsgraph, frame, session=session, apply=False)
        apply_compositor(bl_scene, path, during_render=True)
        print(f"Kerr: frame {frame}: stereo eyes ({path})", file=sys.stderr)
        return path
    inp = stereo_input(bl_scene, depsgraph)
    stereo, mode = rig(bl_scene)
    digest = stereo_hash(inp, stereo, mode)
    for path in (stereo_path(bl_scene, frame), stereo_path(bl_scene)):
        if baked_hash(path) == digest:
            apply_compositor(bl_scene, path, during_render=True)
            return path
    raise bridge.StaleBake(f"frame {frame}: the stereo eyes are not baked for this frame; bake, or turn on Bake on Render")


def prepare_render(bl_scene) -> None:
    """At a render's start (handlers.on_render_init): with stereo active, build the compositor
    group and film transparency before the render job runs; :func:`for_render` then only points
    its image at each frame's eyes (changing the scene's settings inside the job stops Blender
    from evaluating the next frame's handlers)."""
    if active(bl_scene) and bl_scene.kerr.black_hole is not None:
        if bl_scene.kerr.bake_on_render:  # the image must exist with its views before the job: bake the first frame now
            bake_stereo(bl_scene, None, bl_scene.frame_current)
        elif os.path.isfile(stereo_path(bl_scene)):
            apply_compositor(bl_scene, stereo_path(bl_scene))


def describe(bl_scene) -> str:
    """One line for the panel: what the Stereo setting does for this scene."""
    if getattr(bl_scene.kerr, "stereo", "AUTO") != "AUTO":
        return "Stereo: off (mono bakes)"
    if not uses_stereo(bl_scene):
        return "Stereo: follows Multi-View (off in Output > Stereoscopy)"
    if bl_scene.camera is None:
        return "Stereo: no scene camera"
    st = bl_scene.camera.data.stereo
    upm = float(bl_scene.kerr.units_per_m)
    return (f"Stereo: eyes {CONVERGENCE[st.convergence_mode]}, IPD {st.interocular_distance:g} "
            f"({st.interocular_distance / upm:.3g} M), per-eye background in the compositor, World mono")


def apply_compositor(bl_scene, path: str, during_render: bool = False) -> None:
    """Film transparent; the compositor's group lays the render over the per-view image of
    ``path`` (the Image node reads the view being composited). Before a frame renders only the
    image's file changes (the node tree is built once: it is not rebuilt during a render job)."""
    import bpy

    img = bpy.data.images.get(IMAGE_NAME)
    if during_render and img is not None:  # a render job is running: only the file changes (handlers.py)
        if os.path.abspath(bpy.path.abspath(img.filepath)) != os.path.abspath(path):
            img.filepath = path
        img.reload()
        return
    bl_scene.render.film_transparent = True
    if img is None:
        img = bpy.data.images.load(path, check_existing=False)  # as a file: linear EXR colour, its views
        img.name = IMAGE_NAME
    if os.path.abspath(bpy.path.abspath(img.filepath)) != os.path.abspath(path):
        img.filepath = path
    img.reload()
    img.use_multiview = True
    tree = bpy.data.node_groups.get(GROUP_NAME)
    if tree is None or not _is_ours(tree, bl_scene, img):
        if tree is None:
            tree = bpy.data.node_groups.new(GROUP_NAME, "CompositorNodeTree")
            tree.interface.new_socket("Image", in_out="OUTPUT", socket_type="NodeSocketColor")
        tree.nodes.clear()
        layers = tree.nodes.new("CompositorNodeRLayers")
        layers.scene = bl_scene
        background = tree.nodes.new("CompositorNodeImage")
        background.image = img
        over = tree.nodes.new("CompositorNodeAlphaOver")
        out = tree.nodes.new("NodeGroupOutput")
        tree.links.new(background.outputs[0], over.inputs["Background"])  # "Combined": Blender reads the file as multilayer
        tree.links.new(layers.outputs["Image"], over.inputs["Foreground"])
        tree.links.new(over.outputs["Image"], out.inputs[0])
    if bl_scene.compositing_node_group != tree:
        bl_scene.compositing_node_group = tree  # Blender 5: the scene's compositor is a node group
    bl_scene.render.use_compositing = True


def _is_ours(tree, bl_scene, img) -> bool:
    """The group is the one :func:`apply_compositor` builds, for this scene and image."""
    kinds = sorted(n.bl_idname for n in tree.nodes)
    if kinds != sorted(("CompositorNodeRLayers", "CompositorNodeImage", "CompositorNodeAlphaOver", "NodeGroupOutput")):
        return False
    nodes = {n.bl_idname: n for n in tree.nodes}
    return nodes["CompositorNodeImage"].image == img and nodes["CompositorNodeRLayers"].scene == bl_scene and len(tree.links) == 3


__all__ = [
    "active", "apply_compositor", "prepare_render", "bake_stereo", "bake_stereo_sequence", "describe", "for_render", "rig", "stereo_hash",
    "stereo_input", "stereo_path", "uses_stereo",
]  # fmt: skip
