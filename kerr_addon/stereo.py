"""Stereo in Blender: per-eye bakes delivered through the compositor.

The World cannot show a different image per eye (Cycles loops over the views inside one engine
call; no node knows the view), but the compositor runs per view and its Image node reads a
multi-view EXR per view. So a stereo bake renders both eyes of the scene camera
(kernels/stereo.py: eyes from the camera's ``CameraStereoData``; ODS for an equirectangular
camera with spherical stereo) into one multi-view EXR at the render's resolution, and the
compositor lays the render (film transparent) over it. The World keeps its mono bake for
lighting and reflections.
"""

from __future__ import annotations

import math
import os
from dataclasses import replace

from . import bridge
from .bake import bake_folder, check_writable

STEREO_NAME = "kerr_stereo.exr"
GROUP_NAME = "Kerr Stereo"
IMAGE_NAME = "Kerr Stereo Background"
CONVERGENCE = {"OFFAXIS": "off-axis", "PARALLEL": "parallel", "TOE": "toe-in"}


def uses_stereo(bl_scene) -> bool:
    """The scene renders two eyes: Multi-View on in Stereo 3D format."""
    r = bl_scene.render
    return bool(r.use_multiview) and r.views_format == "STEREO_3D"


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
    return Stereo(
        ipd=float(st.interocular_distance) / upm, convergence_mode=CONVERGENCE[st.convergence_mode],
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


def bake_stereo(bl_scene, depsgraph=None) -> str:
    """Render both eyes of the scene camera into <bake folder>/kerr_stereo.exr (multi-view:
    views left, right) and point the compositor at it; returns the path."""
    from kernels.io import write_multiview_exr
    from kernels.stereo import render_stereo

    inp = stereo_input(bl_scene, depsgraph)
    bridge.validate(inp)
    stereo, mode = rig(bl_scene)
    settings = inp.settings if mode == "eyes" else replace(inp.settings, samples=1, method="pixel")
    pair = render_stereo(inp.scene, settings, stereo, mode, aovs=())
    folder = bake_folder(bl_scene)
    check_writable(folder)
    path = os.path.join(folder, STEREO_NAME)
    meta = {"content_hash": inp.content_hash(), "stereo": {"mode": mode, **stereo.__dict__}}
    write_multiview_exr(path, {eye: (r.beauty, {}) for eye, r in pair.items()}, meta)
    apply_compositor(bl_scene, path)
    return path


def apply_compositor(bl_scene, path: str) -> None:
    """Film transparent; the compositor's group lays the render over the per-view image of
    ``path`` (the Image node reads the view being composited)."""
    import bpy

    bl_scene.render.film_transparent = True
    img = bpy.data.images.get(IMAGE_NAME)
    if img is None or bpy.path.abspath(img.filepath) != path:
        if img is not None:
            bpy.data.images.remove(img)
        img = bpy.data.images.load(path, check_existing=False)
        img.name = IMAGE_NAME
    else:
        img.reload()
    img.use_multiview = True
    tree = bpy.data.node_groups.get(GROUP_NAME)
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
    bl_scene.compositing_node_group = tree  # Blender 5: the scene's compositor is a node group
    bl_scene.render.use_compositing = True


__all__ = ["apply_compositor", "bake_stereo", "rig", "stereo_input", "uses_stereo"]
