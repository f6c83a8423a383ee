"""Bake core: scene → engine render → EXR on disk → the world's Environment Texture.

Three steps with a clear thread boundary: :func:`prepare` reads Blender data (main thread),
:meth:`BakeJob.run` only calls the engine and writes the EXR (any thread, no ``bpy``), and the
``apply_*`` functions point the world at the result (main thread). Operators, the render
handler and the demo all go through here. An EXR is written atomically and only after a
complete render, so a cancelled or failed bake leaves the previous image in place.
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass, field

import bpy

from . import bridge

STILL_NAME = "kerr_sky.exr"
SEQUENCE_NAME = "kerr_sky_{frame:04d}.exr"
IMAGE_STILL = "Kerr Sky"
IMAGE_SEQUENCE = "Kerr Sky Sequence"
NODE_ENV = "Kerr Sky"
NODE_MAPPING = "Kerr Mapping"
NODE_COORDS = "Kerr Coordinates"
NODE_BACKGROUND = "Kerr Background"
HASH_KEY = "param_hash"


def bake_folder(bl_scene) -> str:
    """Absolute bake folder; a '//' folder of an unsaved file goes to Blender's temporary folder."""
    folder = bl_scene.kerr.bake_folder or "//kerr_bake/"
    if folder.startswith("//") and not bpy.data.filepath:
        folder = os.path.join(bpy.app.tempdir or os.path.abspath("."), folder[2:])
    return os.path.abspath(bpy.path.abspath(folder))


def sequence_path(bl_scene, frame: int) -> str:
    return os.path.join(bake_folder(bl_scene), SEQUENCE_NAME.format(frame=frame))


def baked_hash(path: str) -> str | None:
    """The parameter hash in an existing bake's header, or None (missing or unreadable file)."""
    if not os.path.isfile(path):
        return None
    try:
        return bridge.engine_io().read_exr_header(path).get(HASH_KEY)
    except OSError:
        return None


@dataclass
class BakeJob:
    """One bake: engine inputs and the EXR path. ``run`` may be called from a worker thread."""

    inp: bridge.BakeInput
    path: str
    content_hash: str
    fraction: float = 0.0
    error: BaseException | None = None
    done: bool = False
    skipped: bool = False
    _cancel: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None

    def progress(self, fraction: float) -> bool:
        self.fraction = float(fraction)
        return not self._cancel.is_set()

    def cancel(self) -> None:
        self._cancel.set()

    @property
    def cancelled(self) -> bool:
        return self._cancel.is_set()

    def run(self) -> None:
        """Render and write the EXR; exceptions are kept in ``error`` for the caller to report."""
        try:
            k = bridge.engine()
            result = k.render(self.inp.scene, self.inp.settings, progress=self.progress)
            metadata = {
                **{key: v for key, v in result.metadata.items() if key != "stats"},
                HASH_KEY: self.content_hash,
                "blender_mapping_euler": list(self.inp.placement.mapping_euler()),
            }
            bridge.engine_io().write_exr(self.path, result.beauty, None, metadata)
        except BaseException as exc:  # noqa: BLE001 - handed to the main thread, re-raised or reported there
            self.error = exc
        finally:
            self.fraction = 1.0
            self.done = True

    def start(self) -> None:
        self._thread = threading.Thread(target=self.run, name="kerr-bake", daemon=True)
        self._thread.start()

    def join(self) -> None:
        if self._thread is not None:
            self._thread.join()

    def raise_error(self) -> None:
        if self.error is not None:
            raise self.error


def prepare(bl_scene, path: str, depsgraph=None) -> BakeJob:
    """Read the scene (main thread) into a job baking to ``path``; raises expected errors early."""
    inp = bridge.bake_input(bl_scene, depsgraph)
    bridge.validate(inp)
    return BakeJob(inp, path, inp.content_hash())


def run_job(job: BakeJob, skip_if_current: bool = False) -> BakeJob:
    """Run a job synchronously; with ``skip_if_current`` an up-to-date EXR is kept as it is."""
    if skip_if_current and baked_hash(job.path) == job.content_hash:
        job.skipped = job.done = True
        return job
    job.run()
    job.raise_error()
    return job


# ---------------------------------------------------------------------------------------------
# World


def world_nodes(bl_scene):
    """The world's Kerr nodes, created and linked if missing:
    Texture Coordinate (Generated = view direction) → Mapping (VECTOR) → Environment Texture →
    Background → World Output. Returns (environment node, mapping node)."""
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
    background = next((n for n in nodes if n.bl_idname == "ShaderNodeBackground"), None)
    if background is None:
        background = get(NODE_BACKGROUND, "ShaderNodeBackground", (-50, 300))
    output = next((n for n in nodes if n.bl_idname == "ShaderNodeOutputWorld" and n.is_active_output), None)
    if output is None:
        output = get("World Output", "ShaderNodeOutputWorld", (200, 300))
        output.is_active_output = True
    links.new(coords.outputs["Generated"], mapping.inputs["Vector"])
    links.new(mapping.outputs["Vector"], env.inputs["Vector"])
    links.new(env.outputs["Color"], background.inputs["Color"])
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


def apply_still(bl_scene, job: BakeJob) -> None:
    """Show a single-frame bake in the world, with the rotation of the frame it was baked for."""
    env, mapping = world_nodes(bl_scene)
    env.image = _load_image(IMAGE_STILL, job.path, "FILE")
    _clear_rotation_animation(bl_scene, mapping)
    _rotation_socket(mapping).default_value = job.inp.placement.mapping_euler()


def apply_sequence(bl_scene, frame_start: int, frame_end: int) -> None:
    """Point the world at the image sequence kerr_sky_####.exr, numbered by scene frame."""
    env, _mapping = world_nodes(bl_scene)
    first = sequence_path(bl_scene, frame_start)
    if env.image is None or env.image.name != IMAGE_SEQUENCE or not os.path.isfile(bpy.path.abspath(env.image.filepath)):
        env.image = _load_image(IMAGE_SEQUENCE, first, "SEQUENCE")
    else:
        env.image.filepath = bpy.path.relpath(first) if bpy.data.filepath else first
    iu = env.image_user
    iu.frame_start = frame_start  # file number = frame − frame_start + 1 + offset = frame
    iu.frame_offset = frame_start - 1
    iu.frame_duration = frame_end - frame_start + 1
    iu.use_auto_refresh = True


def key_rotation(bl_scene, job: BakeJob, frame: int) -> None:
    """Keyframe (constant interpolation) the mapping rotation of one frame of a sequence."""
    _env, mapping = world_nodes(bl_scene)
    sock = _rotation_socket(mapping)
    sock.default_value = job.inp.placement.mapping_euler()
    tree = bl_scene.world.node_tree
    tree.keyframe_insert(sock.path_from_id("default_value"), frame=frame, keytype="KEYFRAME")
    for fc in _rotation_fcurves(tree, sock.path_from_id("default_value")):
        for kp in fc.keyframe_points:
            kp.interpolation = "CONSTANT"


def _rotation_fcurves(tree, path):
    anim = tree.animation_data
    if anim is None or anim.action is None:
        return []
    action = anim.action
    fcurves = getattr(action, "fcurves", None)
    if fcurves is None:  # layered actions (Blender 4.4+): channel bag of the tree's slot
        from bpy_extras import anim_utils

        bag = anim_utils.action_get_channelbag_for_slot(action, anim.action_slot)
        fcurves = bag.fcurves if bag is not None else []
    return [fc for fc in fcurves if fc.data_path == path]


# ---------------------------------------------------------------------------------------------
# Entry points


def bake_still(bl_scene, depsgraph=None) -> BakeJob:
    """Bake the current frame to <bake folder>/kerr_sky.exr and show it in the world."""
    job = prepare(bl_scene, os.path.join(bake_folder(bl_scene), STILL_NAME), depsgraph)
    run_job(job)
    apply_still(bl_scene, job)
    return job


def bake_frame_of_sequence(bl_scene, frame: int, depsgraph=None, key: bool = True) -> BakeJob:
    """Bake one frame of the sequence (skipped when its EXR already has the same parameters)."""
    job = prepare(bl_scene, sequence_path(bl_scene, frame), depsgraph)
    run_job(job, skip_if_current=True)
    if key:
        key_rotation(bl_scene, job, frame)
    return job


def bake_sequence(bl_scene, frame_start: int, frame_end: int, progress=None) -> list[BakeJob]:
    """Bake every frame of [frame_start, frame_end] (resuming: up-to-date frames are skipped)."""
    if frame_end < frame_start:
        raise bridge.PlacementError(f"empty frame range {frame_start}..{frame_end}")
    jobs = []
    original = bl_scene.frame_current
    try:
        for n, frame in enumerate(range(frame_start, frame_end + 1)):
            bl_scene.frame_set(frame)
            depsgraph = bridge.evaluated_depsgraph()
            jobs.append(bake_frame_of_sequence(bl_scene, frame, depsgraph))
            if progress is not None and progress((n + 1) / (frame_end - frame_start + 1)) is False:
                raise bridge.engine().RenderCancelled("animation bake cancelled")
    finally:
        bl_scene.frame_set(original)
    apply_sequence(bl_scene, frame_start, frame_end)
    return jobs
