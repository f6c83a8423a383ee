"""Scene objects lensed by the hole: depsgraph meshes out, Cycles' custom camera in, compositing.

The engine's object pass (kernels/objects/, docs/OBJECTS.md) integrates every camera ray of
the frame and hands each pixel a straight ray to start from: a point just before the first
triangle its geodesic meets, or where its remaining bending falls under a tenth of a pixel, or
none (the ray ends on the disk or in the horizon first). While a frame renders with Cycles
(Blender 4.5+, CPU or OptiX), the scene camera's lens is a Cycles custom camera
(kerr_addon/osl/kerr_lensed_camera.osl) that starts each camera ray there; Cycles shades the
objects with their own materials and lights (light transport after the hit is flat), the film is
transparent, and the compositor lays the render over the engine's camera bake (sky, disk,
shadow): the shadow and the disk hide what lies behind them, objects in front hide the disk.

Where Cycles cannot take a custom camera (Blender before 4.5, EEVEE, GPU backends other than
OptiX), the scene renders with its own camera, objects not lensed, and the compositor multiplies
the render by the engine's mask (the fraction of each pixel's rays that can reach an object), so
that the shadow and the disk hide objects behind them instead of objects drawn over the shadow.

When: every frame that renders with the Kerr sky and visible mesh objects, per frame (objects
move; the sky's bake is reused when only objects moved), in :func:`for_render` from the render
handler (kerr_addon/handlers.py), after the frame's sky; :func:`prepare_render` at the render's
start switches the camera's lens and the compositor, :func:`restore` at its end puts them back
(the lens the camera had is kept in its data's ``kerr_lens_type`` while it is CUSTOM, which
kerr_addon/bridge.lens_type reads, and a file saved mid-render gets it back when loaded).

Objects the depsgraph cannot triangulate (volumes, point clouds, hair curves, grease pencil,
particles drawn as points) are listed as not lensed; an object reaching inside the horizon
stops the render with its name; the pass's memory is checked before it runs.
"""

from __future__ import annotations

import atexit
import os
import shutil
import string
import sys
import tempfile

import bpy
import numpy as np
from bpy.app.handlers import persistent
from mathutils import Matrix, Vector

from . import bridge
from . import world as world_nodes
from .engine import api

LENS_KEY = bridge.LENS_TYPE_KEY  # the camera data's lens type while its type is CUSTOM
CLIP_KEY = "kerr_lens_clip"
SCENE_KEY = "kerr_objects_render"  # what prepare_render changed on the scene, to restore
SHADER_TEXT = "Kerr Lensed Camera"
GROUP_NAME = "Kerr Objects"
IMAGE_BACKGROUND = "Kerr Objects Background"
IMAGE_MASK = "Kerr Objects Mask"
MAP_FILES = {
    "origin": "kerr_objects_origin.exr", "direction": "kerr_objects_direction.exr", "info": "kerr_objects_info.exr",
    "atlas_origin": "kerr_objects_atlas_origin.exr", "atlas_direction": "kerr_objects_atlas_direction.exr",
    "mask": "kerr_objects_mask.exr", "background": "kerr_objects_background.exr",
}  # fmt: skip
MESH_TYPES = {"MESH", "CURVE", "SURFACE", "META", "FONT"}  # the depsgraph triangulates these (to_mesh)
NOT_LENSED_TYPES = {"VOLUME", "POINTCLOUD", "CURVES", "GPENCIL", "GREASEPENCIL"}
CLIP_START = 1.0e-6  # Cycles adds clip_start along the custom camera's direction
SHADER_PARAMS = ("origin_map", "direction_map", "info_map", "atlas_origin_map", "atlas_direction_map", "width", "height")
SHADER_PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)), "osl", "kerr_lensed_camera.osl")


# ---------------------------------------------------------------------------------------------
# What the scene and this Blender can do


def custom_camera_available() -> bool:
    """Blender 4.5+ with Cycles' custom camera (Camera.type 'CUSTOM') and OSL."""
    if bpy.app.version < (4, 5, 0) or not getattr(bpy.app.build_options, "cycles_osl", False):
        return False
    return "CUSTOM" in {item.identifier for item in bpy.types.Camera.bl_rna.properties["type"].enum_items}


# Blender versions whose custom camera was seen to draw no object at all (the frame then lacks its
# objects without a word): pip bpy 5.0.1, tests/addon/test_objects.py. Objects are masked there.
LENS_DRAWS_NOTHING = ((5, 0, 0), (5, 1, 0))  # [from, to)


def lens_draws_nothing(version: tuple) -> bool:
    """Whether Blender ``version``'s custom camera is one seen to draw no object (LENS_DRAWS_NOTHING)."""
    return LENS_DRAWS_NOTHING[0] <= tuple(version) < LENS_DRAWS_NOTHING[1]


def lensing_unavailable(bl_scene) -> str | None:
    """Why this scene's render cannot lens objects (None: it can): the Blender, the engine, the
    Cycles device."""
    if not custom_camera_available():
        return f"Blender {bpy.app.version_string} has no Cycles custom camera (4.5+)"
    if lens_draws_nothing(bpy.app.version):
        return f"Blender {bpy.app.version_string}'s custom camera drew no object in the add-on's tests (5.0.x); use 4.5 or 5.1+"
    if bl_scene.render.engine != "CYCLES":
        return f"{bl_scene.render.engine.replace('BLENDER_', '').title()} has no custom camera (Cycles has)"
    if bl_scene.cycles.device == "GPU":
        prefs = bpy.context.preferences.addons.get("cycles")
        backend = getattr(prefs.preferences, "compute_device_type", "NONE") if prefs is not None else "NONE"
        if backend != "OPTIX":
            return f"Cycles' custom camera runs on the CPU and OptiX only, not {backend}"
    return None


def meshes_to_lens(bl_scene) -> list:
    """The scene's objects the pass would triangulate (render-visible, camera-visible)."""
    return [
        ob for ob in bl_scene.objects
        if ob.type in MESH_TYPES and not ob.hide_render and getattr(ob, "visible_camera", True) and ob != bl_scene.kerr.black_hole
    ]  # fmt: skip


def mode(bl_scene) -> str | None:
    """"lensed" (the custom camera), "masked" (objects unlensed, hidden behind the shadow and the
    disk) or None (nothing to do: objects off, no black hole, no mesh objects, a Full Sky bake)."""
    k = bl_scene.kerr
    if not getattr(k, "objects_enabled", True) or k.black_hole is None or bl_scene.camera is None:
        return None
    if k.bake_mode != "CAMERA" or "camera" not in bridge.bake_targets(bl_scene):
        return None
    if not meshes_to_lens(bl_scene):
        return None
    return "masked" if lensing_unavailable(bl_scene) else "lensed"


def describe(bl_scene) -> list[str]:
    """Lines for the panel: what happens to the scene's objects at render time."""
    k = bl_scene.kerr
    if not getattr(k, "objects_enabled", True):
        return ["Objects: not lensed (off)"]
    meshes = meshes_to_lens(bl_scene)
    if not meshes:
        return ["Objects: no visible mesh objects"]
    if k.bake_mode != "CAMERA" or bl_scene.camera is None or "camera" not in bridge.bake_targets(bl_scene):
        return ["Objects: lensed in Camera bake mode only (a perspective or fisheye camera); now drawn unlensed"]
    lines = []
    why = lensing_unavailable(bl_scene)
    if why is None:
        lines.append(f"Objects: {len(meshes)} lensed by the hole (Cycles custom camera)")
    else:
        lines.append(f"Objects: not lensed: {why}")
        lines.append("Objects behind the shadow and the disk are hidden by the engine's mask")
    skipped = not_lensed(bl_scene)
    if skipped:
        shown = ", ".join(skipped[:4]) + (f" and {len(skipped) - 4} more" if len(skipped) > 4 else "")
        lines.append(f"Not lensed (no triangles): {shown}")
    return lines


def not_lensed(bl_scene) -> list[str]:
    """Render-visible objects the pass cannot triangulate (shown unlensed by Cycles)."""
    out = [ob.name for ob in bl_scene.objects if ob.type in NOT_LENSED_TYPES and not ob.hide_render]
    for ob in bl_scene.objects:
        if ob.hide_render:
            continue
        for ps in getattr(ob, "particle_systems", ()):
            if ps.settings.render_type in {"HALO", "PATH", "LINE"}:
                out.append(f"{ob.name} ({ps.name})")
    return out


# ---------------------------------------------------------------------------------------------
# Depsgraph -> engine


def hole_frame(hole_eval, units_per_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(R, t): p_hole(M) = R·(p_world − t) / units_per_m, the frame bridge.place_camera uses."""
    loc, rot, _scale = hole_eval.matrix_world.decompose()
    return np.array(rot.to_matrix(), dtype=np.float64), np.array(loc, dtype=np.float64)


def gather(depsgraph, bl_scene, hole_eval, units_per_m: float):
    """Triangles of every render-visible mesh-like object instance, in the hole's frame (units of
    M): (points (V, 3), faces (F, 3), face_object (F,), names, world bounds (centre, radius))."""
    rot, loc = hole_frame(hole_eval, units_per_m)
    pts, tris, fobj, names = [], [], [], []
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    cache: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    hole_name = bl_scene.kerr.black_hole.name
    n_points = 0
    for inst in depsgraph.object_instances:
        ob = inst.object
        m = np.array(inst.matrix_world, dtype=np.float64)
        corners = np.array([m[:3, :3] @ np.array(c) + m[:3, 3] for c in ob.bound_box]) if ob.type != "EMPTY" else None
        if corners is not None and ob.type not in {"LIGHT", "CAMERA"}:
            lo, hi = np.minimum(lo, corners.min(0)), np.maximum(hi, corners.max(0))
        if ob.type not in MESH_TYPES or ob.original.name == hole_name or not getattr(ob.original, "visible_camera", True):
            continue
        key = ob.original.name + ("" if ob.data is None else "/" + ob.data.name)
        if key not in cache:
            mesh = ob.to_mesh()
            try:
                mesh.calc_loop_triangles()
                v = np.empty(len(mesh.vertices) * 3, np.float64)
                mesh.vertices.foreach_get("co", v)
                f = np.empty(len(mesh.loop_triangles) * 3, np.int64)
                mesh.loop_triangles.foreach_get("vertices", f)
                cache[key] = (v.reshape(-1, 3), f.reshape(-1, 3))
            finally:
                ob.to_mesh_clear()
        v, f = cache[key]
        if not len(f):
            continue
        world = v @ m[:3, :3].T + m[:3, 3]
        pts.append((world - loc) @ rot / float(units_per_m))  # rowwise R^T (p − t)
        tris.append(f + n_points)
        n_points += len(v)
        name = ob.original.name if not inst.is_instance else f"{ob.original.name} (instance of {inst.parent.original.name})"
        if name not in names:
            names.append(name)
        fobj.append(np.full(len(f), names.index(name), np.int32))
    if not tris:
        return None
    centre = 0.5 * (lo + hi) if np.all(np.isfinite(lo)) else np.zeros(3)
    radius = float(0.5 * np.linalg.norm(hi - lo)) if np.all(np.isfinite(lo)) else 1.0
    return np.concatenate(pts), np.concatenate(tris), np.concatenate(fobj), tuple(names), (centre, radius)


def camera_space(cam_eval, hole_eval, units_per_m: float) -> np.ndarray:
    """4×4 from the hole's frame (units of M) to Cycles' camera space of ``cam_eval`` (+X right,
    +Y up, +Z the view direction; Blender units)."""
    c_loc, c_rot, _ = cam_eval.matrix_world.decompose()
    h_loc, h_rot, _ = hole_eval.matrix_world.decompose()
    flip = Matrix.Diagonal((1.0, 1.0, -1.0))
    to_cam = flip @ c_rot.to_matrix().transposed()
    m = np.eye(4)
    m[:3, :3] = np.array(to_cam @ h_rot.to_matrix(), dtype=np.float64) * float(units_per_m)
    m[:3, 3] = np.array(to_cam @ (h_loc - c_loc), dtype=np.float64)
    return m


def far_ray(cam_eval, bounds) -> tuple[np.ndarray, np.ndarray]:
    """A ray in camera space that meets nothing: from outside every object's bounding sphere,
    moving away from it."""
    centre, radius = bounds
    c_loc, c_rot, _ = cam_eval.matrix_world.decompose()
    to_cam = Matrix.Diagonal((1.0, 1.0, -1.0)) @ c_rot.to_matrix().transposed()
    reach = 4.0 * (radius + (Vector(centre) - c_loc).length + 1.0)
    u = Vector((0.0, 0.0, 1.0))
    origin = to_cam @ (Vector(centre) + reach * u - c_loc)
    return np.array(origin, float), np.array(to_cam @ u, float)


_maps_folder: str | None = None


def maps_folder() -> str:
    """This Blender process's own folder of maps (a temporary folder, removed at exit): the lens
    reads fixed paths, and render-farm workers sharing a bake folder must not overwrite each
    other's frames."""
    global _maps_folder
    if _maps_folder is None or not os.path.isdir(_maps_folder):
        _maps_folder = tempfile.mkdtemp(prefix="kerr_objects_")
        atexit.register(shutil.rmtree, _maps_folder, True)
    return _maps_folder


def map_paths(_bl_scene=None) -> dict[str, str]:
    """The files the lens and the compositor read (:data:`MAP_FILES` in :func:`maps_folder`)."""
    folder = maps_folder()
    return {name: os.path.join(folder, file) for name, file in MAP_FILES.items()}


def object_pass(bl_scene, depsgraph=None, frame: int | None = None) -> dict:
    """Run the engine's object pass for the scene camera at this frame and write the maps
    (:func:`map_paths`). Returns the pass's stats, with "objects" (names) and
    "path" (the maps). Raises the expected errors (bridge.expected_errors(): ObjectsError for an
    object inside the horizon, BudgetError where the pass does not fit)."""
    k_mod = api()
    inp = bridge.bake_input(bl_scene, depsgraph, target="camera")
    s = inp.settings
    m = s.margin
    settings = type(s)(**{**s.__dict__, "margin": 0, "width": s.width - 2 * m, "height": s.height - 2 * m})
    hole = bridge.hole_object(bl_scene)
    hole_eval = hole.evaluated_get(depsgraph) if depsgraph is not None else hole
    cam = bl_scene.camera
    cam_eval = cam.evaluated_get(depsgraph) if depsgraph is not None else cam
    upm = float(bl_scene.kerr.units_per_m)
    dg = depsgraph if depsgraph is not None else bpy.context.evaluated_depsgraph_get()
    got = gather(dg, bl_scene, hole_eval, upm)
    if got is None:
        raise k_mod.ObjectsError("no mesh objects to lens")
    pts, faces, fobj, names, bounds = got
    device = k_mod.resolve_variant(settings.device, settings.precision).device
    k_mod.check_objects_memory(settings.width, settings.height, settings.samples, settings.precision, device, len(pts), len(faces))
    mesh = k_mod.SceneMesh.build(pts, faces, fobj, names, device=device)
    fo, fd = far_ray(cam_eval, bounds)
    frame_map = k_mod.map_frame(camera_space(cam_eval, hole_eval, upm), fo, fd)
    maps = k_mod.trace_objects(inp.scene, settings, mesh, frame_map)
    paths = map_paths(bl_scene)
    k_mod.write_maps(maps, paths, {"frame": bl_scene.frame_current if frame is None else frame, "objects": list(names)})
    return {**maps.stats, "objects": list(names), "triangles": int(len(faces)), "path": paths["origin"], "maps": maps, "margin": m}


# ---------------------------------------------------------------------------------------------
# The render: lens, film, compositor


def ensure_oslquery() -> None:
    """Cycles' camera update imports ``oslquery``; the pip bpy module keeps it in its own
    site-packages, off ``sys.path``."""
    try:
        import oslquery  # noqa: F401
    except ImportError:
        base = os.path.dirname(bpy.__file__)  # <bpy>/<version>/scripts/modules/bpy
        version_dir = os.path.dirname(os.path.dirname(os.path.dirname(base)))
        py = f"python{sys.version_info.major}.{sys.version_info.minor}"
        for root in (version_dir, os.path.dirname(version_dir)):
            cand = os.path.join(root, "python", "lib", py, "site-packages")
            if os.path.isdir(os.path.join(cand, "oslquery")) and cand not in sys.path:
                sys.path.append(cand)


def shader_source(bl_scene, width: int, height: int) -> str:
    """The lensed camera's OSL with this scene's map paths and frame size written in."""
    paths = map_paths(bl_scene)
    with open(SHADER_PATH, encoding="utf-8") as f:
        template = string.Template(f.read())
    esc = {f"{name}_map": p.replace("\\", "/").replace('"', '\\"') for name, p in paths.items() if name != "mask"}
    return template.substitute(width=int(width), height=int(height), **esc)


def render_size(bl_scene) -> tuple[int, int]:
    pct = bl_scene.render.resolution_percentage / 100.0
    return max(1, int(bl_scene.render.resolution_x * pct)), max(1, int(bl_scene.render.resolution_y * pct))


def set_lens(bl_scene) -> None:
    """The scene camera's lens becomes the lensed custom camera (its own kept in its data)."""
    ensure_oslquery()  # the type change below runs Cycles' camera update too
    data = bl_scene.camera.data
    if data.type != "CUSTOM":
        data[LENS_KEY] = data.type
        data[CLIP_KEY] = (float(data.clip_start), float(data.clip_end))
    w, h = render_size(bl_scene)
    text = bpy.data.texts.get(SHADER_TEXT) or bpy.data.texts.new(SHADER_TEXT)
    text.clear()
    text.write(shader_source(bl_scene, w, h))
    data.type = "CUSTOM"
    data.custom_mode = "INTERNAL"
    data.custom_shader = text
    data.clip_start = CLIP_START
    data.clip_end = max(float(data.get(CLIP_KEY, (0.0, 1.0e5))[1]), 1.0e8)
    cam = bl_scene.camera
    with bpy.context.temp_override(scene=bl_scene, object=cam, active_object=cam):
        bpy.ops.object.camera_custom_update()
    # Where Cycles registered the shader's parameters (Blender's own build; the pip module does not),
    # an update keeps the values they had: set them to this scene's, as written in the source.
    params = getattr(data, "cycles_custom", None)
    if params is not None:
        values = {f"{name}_map": path for name, path in map_paths(bl_scene).items() if f"{name}_map" in SHADER_PARAMS}
        values.update(width=w, height=h)
        for key, value in values.items():
            if key in params.keys() or hasattr(params, key):
                try:
                    setattr(params, key, value)
                except (AttributeError, TypeError):
                    params[key] = value


def restore_lens(data) -> None:
    if data is None or LENS_KEY not in data:
        return
    data.type = data[LENS_KEY]
    clip = data.get(CLIP_KEY)
    if clip is not None:
        data.clip_start, data.clip_end = float(clip[0]), float(clip[1])
    for key in (LENS_KEY, CLIP_KEY):
        if key in data:
            del data[key]


def _compositor_tree(bl_scene):
    """(get, set) of the scene's compositor tree (Blender 5: a node group; before: scene.node_tree)."""
    if hasattr(bl_scene, "compositing_node_group"):
        return bl_scene.compositing_node_group, lambda t: setattr(bl_scene, "compositing_node_group", t)
    bl_scene.use_nodes = True
    return bl_scene.node_tree, None


def _image(name: str, path: str):
    img = bpy.data.images.get(name)
    if img is None:
        img = bpy.data.images.load(path, check_existing=False)
        img.name = name
    if os.path.abspath(bpy.path.abspath(img.filepath)) != os.path.abspath(path):
        img.filepath = path
    img.source = "FILE"
    img.reload()
    return img


def apply_compositor(bl_scene, background: str, mask: str | None) -> None:
    """The compositor lays the render (film transparent) over ``background`` (the frame's camera
    bake inside its margin, at the render's size), the render multiplied by ``mask``'s R channel
    (premultiplied RGBA) if given."""
    bg = _image(IMAGE_BACKGROUND, background)
    mk = _image(IMAGE_MASK, mask) if mask is not None else None
    if mk is not None:
        mk.colorspace_settings.is_data = True
    current, set_tree = _compositor_tree(bl_scene)
    if set_tree is None:  # Blender < 5: the scene's own tree, rebuilt
        tree = current
        tree.nodes.clear()
        out = tree.nodes.new("CompositorNodeComposite")
    else:
        tree = bpy.data.node_groups.get(GROUP_NAME)
        if tree is None:
            tree = bpy.data.node_groups.new(GROUP_NAME, "CompositorNodeTree")
            tree.interface.new_socket("Image", in_out="OUTPUT", socket_type="NodeSocketColor")
        tree.nodes.clear()
        out = tree.nodes.new("NodeGroupOutput")
    layers = tree.nodes.new("CompositorNodeRLayers")
    layers.scene = bl_scene
    image = tree.nodes.new("CompositorNodeImage")
    image.image = bg
    over = tree.nodes.new("CompositorNodeAlphaOver")
    tree.links.new(image.outputs[0], over.inputs["Background"])
    front = layers.outputs["Image"]
    if mk is not None:  # premultiplied RGBA × m: the mask hides objects behind the shadow and the disk
        mask_node = tree.nodes.new("CompositorNodeImage")
        mask_node.image = mk
        sep = tree.nodes.new("CompositorNodeSeparateColor")
        tree.links.new(mask_node.outputs[0], sep.inputs[0])
        front = _scale_rgba(tree, front, sep.outputs[0])
    tree.links.new(front, over.inputs["Foreground"])
    tree.links.new(over.outputs[0], out.inputs[0])
    if set_tree is not None and current is not tree:
        if current is not None and current.name != GROUP_NAME:
            bl_scene[SCENE_KEY + "_group"] = current.name
        set_tree(tree)
    bl_scene.render.use_compositing = True


MATH_NODE = "ShaderNodeMath" if bpy.app.version >= (5, 0, 0) else "CompositorNodeMath"  # the compositor's Math node


def _scale_rgba(tree, rgba_socket, m_socket):
    """A socket of ``rgba_socket`` × ``m_socket`` (all four channels)."""
    sep = tree.nodes.new("CompositorNodeSeparateColor")
    comb = tree.nodes.new("CompositorNodeCombineColor")
    tree.links.new(rgba_socket, sep.inputs[0])
    for idx in range(4):
        mul = tree.nodes.new(MATH_NODE)
        mul.operation = "MULTIPLY"
        tree.links.new(sep.outputs[idx], mul.inputs[0])
        tree.links.new(m_socket, mul.inputs[1])
        tree.links.new(mul.outputs[0], comb.inputs[idx])
    return comb.outputs[0]


def prepare_render(bl_scene) -> str | None:
    """At the render's start (handlers.on_render_init): the lens, film and compositor of
    :func:`mode`; returns the mode. The stereo compositor, where active, composites instead."""
    from . import stereo

    how = mode(bl_scene)
    if how is None:
        return None
    saved = {"film_transparent": bool(bl_scene.render.film_transparent), "use_compositing": bool(bl_scene.render.use_compositing)}
    if how == "lensed":
        set_lens(bl_scene)
    bl_scene[SCENE_KEY] = saved
    bl_scene.render.film_transparent = True
    paths = map_paths(bl_scene)
    if not stereo.active(bl_scene):
        _placeholders(paths)
        apply_compositor(bl_scene, paths["background"], paths["mask"] if how == "masked" else None)
    return how


def _placeholders(paths: dict[str, str]) -> None:
    """Tiny valid map files, so that images load before the first frame's pass writes them."""
    for name, path in paths.items():
        if not os.path.isfile(path):
            os.makedirs(os.path.dirname(path), exist_ok=True)
            api().write_data_exr(path, np.zeros((2, 2, 4), np.float32))


def crop_background(bl_scene, frame: int, margin: int, size: tuple[int, int]) -> str:
    """The frame's camera bake inside its margin, written where the compositor reads it (the
    render's own size: the compositor resamples images of another size). Raises StaleBake when
    the frame has no camera bake."""
    path = world_nodes.world_bake_path(bl_scene, frame, world_nodes.NODE_CAMERA_IMAGE)
    if path is None or not os.path.isfile(path):
        raise bridge.StaleBake(f"frame {frame}: no camera bake to lay the lensed objects over")
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise OSError(f"cannot read {path}: {oiio.geterror()}")
    try:
        rgba = np.asarray(inp.read_image(0, 0, 0, 4, "float"))
    finally:
        inp.close()
    w, h = size
    crop = rgba[margin : margin + h, margin : margin + w]
    if crop.shape[:2] != (h, w):
        raise bridge.StaleBake(f"frame {frame}: the camera bake {path} is {rgba.shape[1]}x{rgba.shape[0]}, not the render's {w}x{h} plus its margin")
    out = map_paths(bl_scene)["background"]
    api().write_data_exr(out, crop)
    return out


def for_render(bl_scene, depsgraph=None) -> dict | None:
    """Before a frame renders (handlers.on_frame_change_post, after its sky): the frame's object
    pass, its maps written where the lens reads them, and the frame's camera bake (inside its
    margin) where the compositor reads it. None where :func:`prepare_render` set nothing up."""
    from . import stereo

    if bl_scene.get(SCENE_KEY) is None:
        return None
    data = bl_scene.camera.data if bl_scene.camera is not None else None
    how = "lensed" if data is not None and data.type == "CUSTOM" and LENS_KEY in data else "masked"
    stats = object_pass(bl_scene, depsgraph)
    frame = bl_scene.frame_current
    if not stereo.active(bl_scene):
        maps = stats["maps"]
        h, w = maps.coverage.shape
        crop_background(bl_scene, frame, stats["margin"], (w, h))
        for name in (IMAGE_BACKGROUND, IMAGE_MASK):
            img = bpy.data.images.get(name)
            if img is not None:
                img.reload()
    print(f"Kerr: frame {frame}: objects {how} ({', '.join(stats['objects'])}; {stats['hit_pixels']} pixels hit, "
          f"{stats['edge_pixels']} edge pixels, {stats['total_ms']:.0f} ms; {stats['path']})", file=sys.stderr)  # fmt: skip
    return stats


def restore(bl_scene) -> None:
    """At the render's end: the camera's lens, the film and the compositor as they were."""
    saved = bl_scene.get(SCENE_KEY)
    if bl_scene.camera is not None:
        restore_lens(bl_scene.camera.data)
    if saved is None:
        return
    bl_scene.render.film_transparent = bool(saved.get("film_transparent", False))
    bl_scene.render.use_compositing = bool(saved.get("use_compositing", True))
    group = bl_scene.get(SCENE_KEY + "_group")
    if hasattr(bl_scene, "compositing_node_group"):
        bl_scene.compositing_node_group = bpy.data.node_groups.get(group) if group else None
    for key in (SCENE_KEY, SCENE_KEY + "_group"):
        if key in bl_scene:
            del bl_scene[key]


@persistent
def on_load_post(_dummy=None) -> None:
    """A file saved while a render had switched a camera's lens gets its lens back."""
    for cam in bpy.data.cameras:
        restore_lens(cam)
    for sc in bpy.data.scenes:
        if SCENE_KEY in sc:
            restore(sc)


def register() -> None:
    if on_load_post not in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.append(on_load_post)


def unregister() -> None:
    while on_load_post in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(on_load_post)


__all__ = [
    "apply_compositor", "camera_space", "custom_camera_available", "describe", "for_render", "gather", "lensing_unavailable",
    "map_paths", "meshes_to_lens", "mode", "not_lensed", "object_pass", "prepare_render", "restore", "set_lens", "shader_source",
]  # fmt: skip
