"""The world's Kerr nodes: what shows a bake in Blender, and its rotation's f-curves.

Texture Coordinate (Generated = view direction) → Mapping (VECTOR: the bake's rotation) →
Environment Texture (the equirectangular sky) → Background → World Output; in camera mode a Mix
Shader in front of the output shows camera rays the camera bake at their window coordinates
(:func:`world_nodes`). A still shows one image with the rotation of its frame; a sequence an
image sequence numbered by scene frame, the rotation keyed per frame with constant
interpolation. The reverse questions (which file and rotation the world shows at a frame) are
answered here too, for the bake status of kerr_addon/bake.py.
"""

from __future__ import annotations

import os

import bpy
from mathutils import Euler, Matrix

from .engine import api

IMAGE_STILL = "Kerr Sky"
IMAGE_SEQUENCE = "Kerr Sky Sequence"
IMAGE_CAMERA = "Kerr Camera"
IMAGE_CAMERA_SEQUENCE = "Kerr Camera Sequence"
NODE_ENV = "Kerr Sky"
NODE_MAPPING = "Kerr Mapping"
NODE_COORDS = "Kerr Coordinates"
NODE_BACKGROUND = "Kerr Background"
# Camera mode: camera rays see the camera bake at their window coordinates, all other rays the sky.
NODE_CAMERA_IMAGE = "Kerr Camera Image"
NODE_CAMERA_MAPPING = "Kerr Camera Mapping"
NODE_CAMERA_BACKGROUND = "Kerr Camera Background"
NODE_LIGHT_PATH = "Kerr Light Path"
NODE_MIX = "Kerr Camera Mix"
CAMERA_NODES = (NODE_CAMERA_IMAGE, NODE_CAMERA_MAPPING, NODE_CAMERA_BACKGROUND, NODE_LIGHT_PATH, NODE_MIX)


def world_nodes(bl_scene, camera: bool = False):
    """The world's Kerr nodes, created and linked if missing:
    Texture Coordinate (Generated = view direction) → Mapping (VECTOR) → Environment Texture →
    Background → World Output. Returns (environment node, mapping node).

    ``camera``: camera mode — a Mix Shader in front of the output takes the sky's Background for
    every ray but camera rays (Light Path "Is Camera Ray") and, for those, a second Background
    showing the camera bake at the ray's window coordinates (Texture Coordinate "Window" →
    Mapping (POINT: the frame inside the bake's margin) → Image Texture). Without ``camera`` the
    camera-mode nodes are removed."""
    world = bl_scene.world
    if world is None:
        world = bpy.data.worlds.new("Kerr World")
        bl_scene.world = world
    tree = world.node_tree
    if tree is None:
        world.use_nodes = True  # only reached on files from before world node trees were default
        tree = world.node_tree
    nodes, links = tree.nodes, tree.links

    def get(name, type_, location):
        node = nodes.get(name)
        if node is None or node.bl_idname != type_:
            node = nodes.new(type_)
            node.name = node.label = name
            node.location = location
        return node

    coords = get(NODE_COORDS, "ShaderNodeTexCoord", (-800, 300))
    mapping = get(NODE_MAPPING, "ShaderNodeMapping", (-600, 300))
    mapping.vector_type = "VECTOR"
    env = get(NODE_ENV, "ShaderNodeTexEnvironment", (-350, 300))
    env.projection = "EQUIRECTANGULAR"
    background = nodes.get(NODE_BACKGROUND)
    if background is None or background.bl_idname != "ShaderNodeBackground":
        background = next((n for n in nodes if n.bl_idname == "ShaderNodeBackground" and n.name not in CAMERA_NODES), None)
    if background is None:
        background = get(NODE_BACKGROUND, "ShaderNodeBackground", (-50, 300))
    output = next((n for n in nodes if n.bl_idname == "ShaderNodeOutputWorld" and n.is_active_output), None)
    if output is None:
        output = get("World Output", "ShaderNodeOutputWorld", (200, 300))
        output.is_active_output = True
    links.new(coords.outputs["Generated"], mapping.inputs["Vector"])
    links.new(mapping.outputs["Vector"], env.inputs["Vector"])
    links.new(env.outputs["Color"], background.inputs["Color"])
    if camera:
        cam_mapping = get(NODE_CAMERA_MAPPING, "ShaderNodeMapping", (-600, 0))
        cam_mapping.vector_type = "POINT"
        image = get(NODE_CAMERA_IMAGE, "ShaderNodeTexImage", (-350, 0))
        image.extension = "EXTEND"
        image.interpolation = "Linear"
        cam_background = get(NODE_CAMERA_BACKGROUND, "ShaderNodeBackground", (-50, 0))
        light_path = get(NODE_LIGHT_PATH, "ShaderNodeLightPath", (-50, 600))
        mix = get(NODE_MIX, "ShaderNodeMixShader", (100, 300))
        links.new(coords.outputs["Window"], cam_mapping.inputs["Vector"])
        links.new(cam_mapping.outputs["Vector"], image.inputs["Vector"])
        links.new(image.outputs["Color"], cam_background.inputs["Color"])
        links.new(light_path.outputs["Is Camera Ray"], mix.inputs[0])
        links.new(background.outputs["Background"], mix.inputs[1])
        links.new(cam_background.outputs["Background"], mix.inputs[2])
        links.new(mix.outputs["Shader"], output.inputs["Surface"])
        if image.image is None:
            image.image = placeholder_image()
    else:
        for name in CAMERA_NODES:
            if nodes.get(name) is not None:
                nodes.remove(nodes[name])
        links.new(background.outputs["Background"], output.inputs["Surface"])
    if env.image is None:
        env.image = placeholder_image()
    return env, mapping


def placeholder_image():
    """Black float image shown until the first bake (an empty texture would render magenta)."""
    img = bpy.data.images.get(IMAGE_STILL)
    if img is None:
        img = bpy.data.images.new(IMAGE_STILL, 64, 32, alpha=False, float_buffer=True)
        img.generated_color = (0.0, 0.0, 0.0, 1.0)
    return img


def _rotation_socket(mapping):
    return mapping.inputs["Rotation"]


def _clear_rotation_animation(bl_scene, mapping) -> None:
    tree = bl_scene.world.node_tree
    path = _rotation_socket(mapping).path_from_id("default_value")
    anim = tree.animation_data
    if anim is not None and anim.action is not None:
        for i in range(3):
            try:
                tree.keyframe_delete(path, index=i)
            except RuntimeError:  # no keyframe on this frame / channel
                continue
        fcurves = getattr(anim.action, "fcurves", None)  # legacy actions; layered ones keep empty channels
        for fc in [fc for fc in fcurves or () if fc.data_path == path]:
            fcurves.remove(fc)


def _load_image(name: str, path: str, source: str):
    img = bpy.data.images.get(name)
    if img is not None and img.source == "GENERATED":
        bpy.data.images.remove(img)
        img = None
    if img is None:
        img = bpy.data.images.load(path, check_existing=False)
        img.name = name
    img.source = source
    img.filepath = bpy.path.relpath(path) if bpy.data.filepath else path
    img.colorspace_settings.is_data = False
    img.reload()
    return img


SAMPLING_KEY = "kerr_world_sampling"  # the world's Cycles importance map was sized once by the add-on


def size_importance_map(bl_scene, image) -> None:
    """Cycles' world importance map at the resolution of the sky that lights the scene (once per
    world, where it was still Automatic): Automatic took 10.2 s a frame at 480x270 on a 2-core CPU
    against 2.6 s for a map of the 1024-pixel sky's width, which holds everything that sky has
    (docs/ADDON.md, "Render engines"). A world whose sampling was set by hand is left alone."""
    world = bl_scene.world
    cycles = getattr(world, "cycles", None) if world is not None else None
    if cycles is None or image is None or world.get(SAMPLING_KEY) or cycles.sampling_method != "AUTOMATIC":
        return
    width = int(image.size[0]) if image.size[0] else 1024
    cycles.sampling_method = "MANUAL"
    cycles.sample_map_resolution = max(256, min(4096, width))
    world[SAMPLING_KEY] = True


def apply_still(bl_scene, job) -> None:
    """Show a single-frame bake (a jobs.BakeJob) in the world, with the rotation of the frame it was baked for."""
    env, mapping = world_nodes(bl_scene)
    env.image = _load_image(IMAGE_STILL, job.path, "FILE")
    size_importance_map(bl_scene, env.image)
    _clear_rotation_animation(bl_scene, mapping)
    _rotation_socket(mapping).default_value = job.inp.placement.mapping_euler()


def apply_camera_still(bl_scene, pair) -> None:
    """Camera mode (a jobs.CameraBake): show the camera bake to camera rays and the small full sky to all others."""
    env, mapping = world_nodes(bl_scene, camera=True)
    env.image = _load_image(IMAGE_STILL, pair.sky.path, "FILE")
    size_importance_map(bl_scene, env.image)
    _clear_rotation_animation(bl_scene, mapping)
    _rotation_socket(mapping).default_value = pair.sky.inp.placement.mapping_euler()
    tree = bl_scene.world.node_tree
    tree.nodes[NODE_CAMERA_IMAGE].image = _load_image(IMAGE_CAMERA, pair.camera.path, "FILE")
    _camera_window(bl_scene, pair.camera.inp.settings)


def _camera_window(bl_scene, s) -> None:
    """The Camera Mapping node: the render's window coordinates onto the bake inside its margin."""
    tree = bl_scene.world.node_tree
    m = s.margin  # window (0..1 over the frame) → the bake's uv: (window·frame + m) / (frame + 2m)
    cam_mapping = tree.nodes[NODE_CAMERA_MAPPING]
    cam_mapping.inputs["Scale"].default_value = ((s.width - 2 * m) / s.width, (s.height - 2 * m) / s.height, 1.0)
    cam_mapping.inputs["Location"].default_value = (m / s.width, m / s.height, 0.0)


def apply_sequence(bl_scene, folder: str, frame_start: int, frame_end: int, camera_settings=None,
                   baked: int | None = None) -> None:  # fmt: skip
    """Point the world at the image sequence kerr_sky_####.exr in ``folder``, numbered by scene
    frame; with ``camera_settings`` (a camera bake's RenderSettings) camera rays see
    kerr_camera_####.exr. ``baked``: a frame whose files exist (loaded to name the sequence;
    None: ``frame_start``'s)."""
    env, _mapping = world_nodes(bl_scene, camera=camera_settings is not None)
    frame_file = api().frame_file
    shown = frame_start if baked is None else baked
    _show_sequence(env, IMAGE_SEQUENCE, os.path.join(folder, frame_file("sky", shown)), frame_start, frame_end)
    size_importance_map(bl_scene, env.image)
    if camera_settings is not None:
        image = bl_scene.world.node_tree.nodes[NODE_CAMERA_IMAGE]
        _show_sequence(image, IMAGE_CAMERA_SEQUENCE, os.path.join(folder, frame_file("camera", shown)), frame_start, frame_end)
        _camera_window(bl_scene, camera_settings)


def _show_sequence(node, name: str, first: str, frame_start: int, frame_end: int) -> None:
    if node.image is None or node.image.name != name or not os.path.isfile(bpy.path.abspath(node.image.filepath)):
        node.image = _load_image(name, first, "SEQUENCE")
    else:
        node.image.filepath = bpy.path.relpath(first) if bpy.data.filepath else first
    iu = node.image_user
    iu.frame_start = frame_start  # file number = frame − frame_start + 1 + offset = frame
    iu.frame_offset = frame_start - 1
    iu.frame_duration = frame_end - frame_start + 1
    iu.use_auto_refresh = True


def key_rotation(bl_scene, job, frame: int) -> None:
    """Keyframe (constant interpolation) the mapping rotation of one frame (a job) of a sequence."""
    key_mapping(bl_scene, job.inp.placement.mapping_euler(), frame)


def key_mapping(bl_scene, euler, frame: int) -> None:
    """Keyframe (constant interpolation) the mapping rotation ``euler`` (XYZ) at ``frame``."""
    mapping = bl_scene.world.node_tree.nodes.get(NODE_MAPPING) if bl_scene.world and bl_scene.world.node_tree else None
    if mapping is None:
        _env, mapping = world_nodes(bl_scene)
    sock = _rotation_socket(mapping)
    sock.default_value = tuple(euler)
    tree = bl_scene.world.node_tree
    tree.keyframe_insert(sock.path_from_id("default_value"), frame=frame, keytype="KEYFRAME")
    for fc in _rotation_fcurves(tree, sock.path_from_id("default_value")):
        for kp in fc.keyframe_points:
            kp.interpolation = "CONSTANT"


def action_fcurves(id_data) -> list:
    """The F-curves of ``id_data``'s action (an object, a scene, a node tree): the channel bag of
    its slot for the layered actions of Blender 4.4+, ``Action.fcurves`` before."""
    anim = id_data.animation_data
    if anim is None or anim.action is None:
        return []
    action = anim.action
    if hasattr(action, "layers") and getattr(anim, "action_slot", None) is not None:
        from bpy_extras import anim_utils

        bag = anim_utils.action_get_channelbag_for_slot(action, anim.action_slot)
        return list(bag.fcurves) if bag is not None else []
    return list(getattr(action, "fcurves", ()))


def _rotation_fcurves(tree, path):
    return [fc for fc in action_fcurves(tree) if fc.data_path == path]



def world_bake_path(bl_scene, frame: int, node: str = NODE_ENV) -> str | None:
    """The EXR the world's Kerr texture (``node``: or the camera mode's camera image) shows at
    ``frame`` (None: no baked image in the world).

    For an image sequence this is Blender's own mapping of a scene frame to a file number
    (``BKE_image_user_frame_get``): clamped to the sequence unless it is cyclic, then the offset.
    """
    world = bl_scene.world
    tree = world.node_tree if world is not None else None
    env = tree.nodes.get(node) if tree is not None else None
    img = env.image if env is not None else None
    if img is None or img.source not in ("FILE", "SEQUENCE") or not img.filepath:
        return None
    path = os.path.abspath(bpy.path.abspath(img.filepath, library=img.library))
    if img.source == "FILE":
        return path
    iu = env.image_user
    length = iu.frame_duration
    n = frame - iu.frame_start + 1
    if iu.use_cyclic and length > 0:
        n %= length
        n = length if n == 0 else n
    else:
        n = min(max(n, 0), length)
    layer = "camera" if node == NODE_CAMERA_IMAGE else "sky"
    return os.path.join(os.path.dirname(path), api().frame_file(layer, n + iu.frame_offset))


def world_shows_camera(bl_scene) -> bool:
    """The world has camera mode's nodes (camera rays see the camera bake)."""
    world = bl_scene.world
    return world is not None and world.node_tree is not None and NODE_CAMERA_IMAGE in world.node_tree.nodes


def world_shows_sequence(bl_scene) -> bool:
    """The world's Kerr texture is an image sequence (Bake Animation / Bake on Render)."""
    world = bl_scene.world
    env = world.node_tree.nodes.get(NODE_ENV) if world is not None and world.node_tree is not None else None
    return env is not None and env.image is not None and env.image.source == "SEQUENCE"


def world_rotation_at(bl_scene, frame: int) -> Matrix | None:
    """The Kerr Mapping node's rotation at ``frame`` (its F-curves where keyed), as a matrix."""
    world = bl_scene.world
    tree = world.node_tree if world is not None else None
    mapping = tree.nodes.get(NODE_MAPPING) if tree is not None else None
    if mapping is None:
        return None
    sock = _rotation_socket(mapping)
    fcurves = {fc.array_index: fc for fc in _rotation_fcurves(tree, sock.path_from_id("default_value"))}
    angles = [fcurves[i].evaluate(frame) if i in fcurves else sock.default_value[i] for i in range(3)]
    return Euler(angles, "XYZ").to_matrix()
