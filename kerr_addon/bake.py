"""Bake core: scene → engine render → EXR on disk → the world's Environment Texture.

Three steps with a clear thread boundary: :func:`prepare` reads Blender data (main thread),
:meth:`BakeJob.run` only calls the engine and writes the EXR (any thread, no ``bpy``), and the
``apply_*`` functions point the world at the result (main thread). Operators, the render
handler and the demo all go through here. An EXR is written atomically and only after a
complete render, so a cancelled or failed bake leaves the previous image in place.

Every EXR carries the content hash of what it was baked from (:data:`HASH_KEY`) and the world
rotation it needs; :func:`bake_status` compares both with the scene at a frame, for the panel
and for the render handler (a stale sky is re-baked or refused, never rendered silently).

In background mode the synchronous bakes run on a worker thread while the main thread prints
progress lines to stdout and turns Ctrl-C (SIGINT) into a cancel (:func:`run_job`).
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib
import json
import os
import signal
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field, replace

import bpy
from mathutils import Euler, Matrix

from . import bridge, warmup
from .sequence import FRAME_NAMES, HASH_KEY, MAPPING_KEY, PARAMS_KEY, SEQUENCE_KEY

STILL_NAME = "kerr_sky.exr"
SEQUENCE_NAME = FRAME_NAMES["sky"]
CAMERA_SEQUENCE_NAME = FRAME_NAMES["camera"]  # camera mode: each frame's camera bake
IMAGE_CAMERA_SEQUENCE = "Kerr Camera Sequence"
IMAGE_STILL = "Kerr Sky"
IMAGE_SEQUENCE = "Kerr Sky Sequence"
NODE_ENV = "Kerr Sky"
NODE_MAPPING = "Kerr Mapping"
NODE_COORDS = "Kerr Coordinates"
NODE_BACKGROUND = "Kerr Background"
# Camera mode: camera rays see the camera bake at their window coordinates, all other rays the sky.
CAMERA_NAME = "kerr_camera.exr"
IMAGE_CAMERA = "Kerr Camera"
NODE_CAMERA_IMAGE = "Kerr Camera Image"
NODE_CAMERA_MAPPING = "Kerr Camera Mapping"
NODE_CAMERA_BACKGROUND = "Kerr Camera Background"
NODE_LIGHT_PATH = "Kerr Light Path"
NODE_MIX = "Kerr Camera Mix"
CAMERA_NODES = (NODE_CAMERA_IMAGE, NODE_CAMERA_MAPPING, NODE_CAMERA_BACKGROUND, NODE_LIGHT_PATH, NODE_MIX)
# HASH_KEY, PARAMS_KEY (the hashed parameters themselves: says what changed when a bake is stale) and
# MAPPING_KEY are the EXR header keys, shared with kerr_addon.sequence.
PROGRESS_S = 2.0  # background mode: seconds between progress lines
ROTATION_TOL = 1e-5  # largest |ΔR| entry of the world rotation still counted as the same
FALLBACK_DEVICE = "cpu"  # where a bake goes when CUDA is unavailable or fails mid-bake
CUDA_FAILURE_WORDS = ("cuda", "out of memory", "failed to allocate", "cudamalloc")


def bake_folder(bl_scene) -> str:
    """Absolute bake folder ('//' is the .blend file's folder; an unsaved file raises PathError)."""
    return bridge.resolve_path(bl_scene.kerr.bake_folder or "//kerr_bake/", "Bake Folder")


def check_writable(folder: str) -> None:
    """Create the folder and write a probe file in it: an unusable bake folder fails before tracing."""
    try:
        os.makedirs(folder, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".kerr-probe-"):
            pass  # created and removed: the folder takes new files
    except OSError as exc:
        raise bridge.PathError(f"cannot write to the bake folder {folder}: {exc.strerror or exc}") from exc


def sweep_temporaries(folder: str) -> list[str]:
    """Remove the half-written files of bakes that were killed while writing (issue 17: no
    partial file anywhere after a resume); files another live process is writing are kept."""
    removed = []
    for path in bridge.engine_io().stale_temporaries(folder):
        with contextlib.suppress(OSError):
            os.remove(path)
            removed.append(path)
    if removed:
        print(f"Kerr: removed {len(removed)} partial file(s) of an interrupted bake in {folder}", file=sys.stderr, flush=True)
    return removed


def sequence_path(bl_scene, frame: int, layer: str = "sky") -> str:
    """A frame's file of a sequence: the (full or, in camera mode, small) sky, or the camera bake."""
    return os.path.join(bake_folder(bl_scene), FRAME_NAMES[layer].format(frame=frame))


_headers: dict[tuple[str, int, int], dict | None] = {}  # (path, size, mtime_ns): the panel asks on every redraw
MAX_HEADERS = 4096  # cached headers kept (oldest dropped): a long session of re-bakes stays bounded


def baked_header(path: str) -> dict | None:
    """The ``kerr:*`` header of an existing bake, or None (missing or unreadable file)."""
    try:
        st = os.stat(path)
    except OSError:  # no such file: not baked
        return None
    key = (path, st.st_size, st.st_mtime_ns)
    if key not in _headers:
        try:
            _headers[key] = bridge.engine_io().read_exr_header(path)
        except OSError:  # unreadable (truncated, foreign) file: treated as no bake, re-baked or reported stale
            _headers[key] = None
        while len(_headers) > MAX_HEADERS:
            del _headers[next(iter(_headers))]
    return _headers[key]


def baked_hash(path: str) -> str | None:
    """The parameter hash in an existing bake's header, or None (missing or unreadable file)."""
    header = baked_header(path)
    return None if header is None else header.get(HASH_KEY)


def is_current(path: str, content_hash: str) -> bool:
    """The EXR at ``path`` was baked exactly (not made from stored grids: no ``kerr:sequence``)
    from these parameters."""
    header = baked_header(path)
    return header is not None and header.get(HASH_KEY) == content_hash and SEQUENCE_KEY not in header


def frame_is_current(job) -> bool:
    """Every image of a job (a :class:`BakeJob` or both of a :class:`CameraBake`) is current."""
    return all(is_current(j.path, j.content_hash) for j in (job.jobs if isinstance(job, CameraBake) else (job,)))


def new_session():
    """A fresh ``kernels.Session`` (device set-up kept between the frames of one sequence)."""
    return importlib.import_module(bridge.engine().__name__ + ".session").Session()


def _devices() -> list[str]:
    return importlib.import_module(bridge.engine().__name__ + ".variant").available_devices()


def on_cuda(settings) -> bool:
    """The bake asks for CUDA (explicitly, or AUTO, which takes CUDA where there is one)."""
    return settings.device is None or str(settings.device).startswith("cuda")


def device_failure(exc: BaseException) -> bool:
    """A device failure the CPU can stand in for (CUDA out of memory, a failed allocation or
    launch), as opposed to the scene's own errors and a cancel, which the CPU would repeat."""
    k = bridge.engine()
    if isinstance(exc, (k.RenderCancelled, k.ValidationError, k.SkyError)) or not isinstance(exc, (RuntimeError, MemoryError)):
        return False
    text = f"{type(exc).__name__}: {exc}".lower()
    return isinstance(exc, MemoryError) or any(word in text for word in CUDA_FAILURE_WORDS)


def on_frame(frame: int, exc: BaseException) -> BaseException:
    """The same expected error, its message naming the frame (a keyframed value can be out of range
    on one frame only)."""
    message = bridge.describe_error(exc)
    return type(exc)(message if message.startswith(f"frame {frame}: ") else f"frame {frame}: {message}")


class _OnThread:
    """A bake run on a worker thread: ``run`` (the subclass's) in ``start``; ``error`` kept for the
    caller's thread, which ``raise_error`` re-raises there."""

    def start(self) -> None:
        self._thread = threading.Thread(target=self.run, name="kerr-bake", daemon=True)
        self._thread.start()

    def join(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)

    def raise_error(self) -> None:
        if self.error is not None:
            raise self.error


@dataclass
class BakeJob(_OnThread):
    """One bake: engine inputs and the EXR path. ``run`` may be called from a worker thread."""

    inp: bridge.BakeInput
    path: str
    content_hash: str
    fraction: float = 0.0
    error: BaseException | None = None
    done: bool = False
    skipped: bool = False
    rays: int = 0  # geodesics traced (after the run)
    seconds: float = 0.0  # wall time of the engine render (after the run)
    compile_message: str | None = None  # set while the run waits for kernels to compile
    session: object | None = None  # kernels.Session shared by the frames of a sequence (None: a fresh one)
    fallback: str | None = None  # why this bake ran on the CPU instead of CUDA (None: it did not)
    precision_choice: dict | None = None  # the engine's metadata["precision_choice"] (kernels/autoprecision.py)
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
            warmup.ready_for(self.inp.settings, lambda: self.cancelled, self._compiling)
            t0 = time.perf_counter()
            try:
                result = k.render(self.inp.scene, self.inp.settings, progress=self.progress, session=self.session, aovs=())
            except BaseException as exc:  # noqa: BLE001 - a CUDA failure is retried on the CPU, the rest re-raised
                if not (on_cuda(self.inp.settings) and device_failure(exc)):
                    raise
                if self.session is not None:
                    self.session.clear()  # let go of what the failed device holds
                self.to_cpu(f"CUDA failed ({bridge.describe_error(exc)})")
                warmup.ready_for(self.inp.settings, lambda: self.cancelled, self._compiling)
                t0 = time.perf_counter()
                result = k.render(self.inp.scene, self.inp.settings, progress=self.progress, session=self.session, aovs=())
            self.seconds = time.perf_counter() - t0
            s = self.inp.settings
            self.rays = int(result.stats.get("rays_traced", s.width * s.height))
            self.precision_choice = result.metadata.get("precision_choice")
            metadata = {
                **{key: v for key, v in result.metadata.items() if key != "stats"},
                HASH_KEY: self.content_hash,
                PARAMS_KEY: self.inp.params,
                MAPPING_KEY: list(self.inp.placement.mapping_euler()),
            }
            bridge.engine_io().write_exr(self.path, result.beauty, None, metadata)
        except BaseException as exc:  # noqa: BLE001 - handed to the main thread, re-raised or reported there
            self.error = exc
        finally:
            self.fraction = 1.0
            self.done = True

    def to_cpu(self, reason: str) -> None:
        """Bake on the CPU instead (the device is not in the content hash: same key, same frame
        within the CPU/CUDA agreement of docs/RELIABILITY.md); says so on stderr."""
        self.inp.settings = replace(self.inp.settings, device=FALLBACK_DEVICE)
        self.fallback = f"{reason}: baking on the CPU"
        print(f"Kerr: {os.path.basename(self.path)}: {self.fallback}", file=sys.stderr, flush=True)

    def _compiling(self, message: str) -> None:
        self.compile_message = message



def prepare(bl_scene, path: str, depsgraph=None, target: str = "sky") -> BakeJob:
    """Read the scene (main thread) into a job baking to ``path``; raises expected errors early:
    bad values, a bake too large for the device's free memory, an unwritable bake folder.
    ``target``: bridge.bake_input's ("sequence" for a frame of a sequence)."""
    inp = bridge.bake_input(bl_scene, depsgraph, target=target)
    bridge.validate(inp)
    job = BakeJob(inp, path, inp.content_hash())
    device = inp.settings.device
    if device is not None and str(device).startswith("cuda") and device not in _devices():
        job.to_cpu(f"CUDA device {device!r} is not available")
    bridge.check_memory(inp)
    check_writable(os.path.dirname(path))
    return job


def run_job(job: BakeJob, skip_if_current: bool = False, label: str = "sky") -> BakeJob:
    """Run a job synchronously; with ``skip_if_current`` an up-to-date EXR is kept as it is.

    In background mode the job runs on a worker thread: the calling thread prints progress lines
    (``label``, percent, rays/s) and, if it is the main thread, Ctrl-C cancels the bake
    (RenderCancelled; the previous EXR is kept).
    """
    if skip_if_current and is_current(job.path, job.content_hash):
        job.skipped = job.done = True
        return job
    if not bpy.app.background:
        job.run()
    else:
        _run_reporting(job, label)
    job.raise_error()
    return job


def _run_reporting(job: BakeJob, label: str) -> None:
    s = job.inp.settings
    pixels = s.width * s.height
    print(f"Kerr: {label}: baking {s.width}x{s.height} ({s.method}, {s.precision}) to {job.path}", flush=True)
    t0 = last = time.perf_counter()
    with sigint_cancels(job):
        job.start()
        while not job.done:
            job.join(0.1)
            now = time.perf_counter()
            if now - last >= PROGRESS_S and not job.done:
                last = now
                rate = f", {job.fraction * pixels / (now - t0):.3g} px/s" if job.fraction > 0 else ""
                print(f"Kerr: {label}: {100 * job.fraction:3.0f}% after {now - t0:.1f} s{rate}", flush=True)
        job.join()
    if job.error is None:
        rate = job.rays / job.seconds if job.seconds > 0 else float("nan")
        print(f"Kerr: {label}: 100% in {job.seconds:.1f} s, {job.rays} rays ({rate:.3g} rays/s)", flush=True)
    elif isinstance(job.error, bridge.engine().RenderCancelled):
        print(f"Kerr: {label}: cancelled, the previous sky is kept", flush=True)


@contextlib.contextmanager
def sigint_cancels(job: BakeJob):
    """While the block runs, Ctrl-C (SIGINT) cancels ``job`` instead of being ignored (Blender's
    background handler only flags its own render loop) or interrupting at a random point.
    A second Ctrl-C gives SIGINT back to the previous handler. Main thread only (else no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGINT)
    raw = _raw_sigint() if previous is None else None  # a handler installed outside Python (Blender's)

    def on_sigint(_signum, _frame):
        if job.cancelled:
            _restore_sigint(previous, raw)
            return
        print("Kerr: Ctrl-C: cancelling the bake (Ctrl-C again to interrupt)", flush=True)
        job.cancel()

    signal.signal(signal.SIGINT, on_sigint)
    try:
        yield
    finally:
        _restore_sigint(previous, raw)


def _libc():
    libc = ctypes.CDLL(None) if os.name == "posix" else ctypes.cdll.msvcrt
    libc.signal.restype = ctypes.c_void_p
    libc.signal.argtypes = (ctypes.c_int, ctypes.c_void_p)
    return libc


def _raw_sigint():
    """The C-level SIGINT handler (Blender installs one in background mode; Python cannot see it)."""
    try:
        libc = _libc()
    except (OSError, AttributeError):  # no C library to ask: the handler becomes the default one after the bake
        return None
    old = libc.signal(signal.SIGINT, None)  # SIG_DFL for an instant, to read the current handler
    libc.signal(signal.SIGINT, old)
    return old


def _restore_sigint(previous, raw) -> None:
    signal.signal(signal.SIGINT, previous if previous is not None else signal.SIG_DFL)
    if raw is not None:
        _libc().signal(signal.SIGINT, raw)


# ---------------------------------------------------------------------------------------------
# World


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


def apply_still(bl_scene, job: BakeJob) -> None:
    """Show a single-frame bake in the world, with the rotation of the frame it was baked for."""
    env, mapping = world_nodes(bl_scene)
    env.image = _load_image(IMAGE_STILL, job.path, "FILE")
    _clear_rotation_animation(bl_scene, mapping)
    _rotation_socket(mapping).default_value = job.inp.placement.mapping_euler()


def apply_camera_still(bl_scene, pair: CameraBake) -> None:
    """Camera mode: show the camera bake to camera rays and the small full sky to all others."""
    env, mapping = world_nodes(bl_scene, camera=True)
    env.image = _load_image(IMAGE_STILL, pair.sky.path, "FILE")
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


def apply_sequence(bl_scene, frame_start: int, frame_end: int, camera_settings=None) -> None:
    """Point the world at the image sequence kerr_sky_####.exr, numbered by scene frame; with
    ``camera_settings`` (a camera bake's RenderSettings) camera rays see kerr_camera_####.exr."""
    env, _mapping = world_nodes(bl_scene, camera=camera_settings is not None)
    _show_sequence(env, IMAGE_SEQUENCE, sequence_path(bl_scene, frame_start), frame_start, frame_end)
    if camera_settings is not None:
        image = bl_scene.world.node_tree.nodes[NODE_CAMERA_IMAGE]
        _show_sequence(image, IMAGE_CAMERA_SEQUENCE, sequence_path(bl_scene, frame_start, "camera"), frame_start, frame_end)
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


def key_rotation(bl_scene, job: BakeJob, frame: int) -> None:
    """Keyframe (constant interpolation) the mapping rotation of one frame of a sequence."""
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


def prepare_frame(bl_scene, path: str, frame: int, depsgraph=None) -> BakeJob:
    """:func:`prepare` for one frame; an expected error names the frame."""
    try:
        return prepare(bl_scene, path, depsgraph, target="sequence")
    except bridge.expected_errors() as exc:
        raise on_frame(frame, exc) from exc


def run_frame(job: BakeJob, frame: int, skip_if_current: bool = False, label: str | None = None) -> BakeJob:
    """:func:`run_job` for one frame; an expected error names the frame."""
    try:
        return run_job(job, skip_if_current, label or f"frame {frame}")
    except bridge.expected_errors() as exc:
        raise on_frame(frame, exc) from exc


@dataclass
class CameraBake(_OnThread):
    """Camera mode's two bakes of one frame, run one after the other with one progress: the
    camera's view (<bake folder>/kerr_camera.exr) and the small full sky (kerr_sky.exr). Offers
    what the operators read of a :class:`BakeJob`."""

    camera: BakeJob
    sky: BakeJob
    _thread: threading.Thread | None = None

    @property
    def jobs(self) -> tuple[BakeJob, BakeJob]:
        return (self.camera, self.sky)

    @property
    def inp(self) -> bridge.BakeInput:
        return self.camera.inp

    @property
    def path(self) -> str:
        return self.camera.path

    @property
    def fraction(self) -> float:
        return 0.5 * (self.camera.fraction + self.sky.fraction)

    @property
    def done(self) -> bool:
        return self.sky.done or self.camera.error is not None

    @property
    def error(self) -> BaseException | None:
        return self.camera.error or self.sky.error

    @property
    def rays(self) -> int:
        return self.camera.rays + self.sky.rays

    @property
    def seconds(self) -> float:
        return self.camera.seconds + self.sky.seconds

    @property
    def precision_choice(self) -> dict | None:
        """The camera view's precision choice, or the sky's where only that one is not known to be safe."""
        choices = [j.precision_choice for j in self.jobs if j.precision_choice]
        return next((c for c in choices if not c.get("safe", True)), choices[0] if choices else None)

    @property
    def compile_message(self) -> str | None:
        return self.camera.compile_message or self.sky.compile_message

    @property
    def cancelled(self) -> bool:
        return self.camera.cancelled

    def cancel(self) -> None:
        for job in self.jobs:
            job.cancel()

    @property
    def skipped(self) -> bool:
        return self.camera.skipped and self.sky.skipped

    @property
    def fallback(self) -> str | None:
        return self.camera.fallback or self.sky.fallback

    @property
    def session(self):
        return self.camera.session

    @session.setter
    def session(self, value) -> None:
        for job in self.jobs:
            job.session = value

    def run(self) -> None:
        self.camera.run()
        if self.camera.error is None:
            self.sky.run()



def prepare_still(bl_scene, depsgraph=None) -> BakeJob | CameraBake:
    """The current frame's still bake: a :class:`CameraBake` in camera mode (where the camera
    allows: bridge.bake_targets), else the full sky to <bake folder>/kerr_sky.exr."""
    folder = bake_folder(bl_scene)
    return _prepare_bake(bl_scene, bl_scene.frame_current, depsgraph, os.path.join(folder, CAMERA_NAME),
                         os.path.join(folder, STILL_NAME))  # fmt: skip


def prepare_sequence_frame(bl_scene, frame: int, depsgraph=None) -> BakeJob | CameraBake:
    """One frame of a sequence baked exactly: in camera mode (where the camera allows) its camera
    bake kerr_camera_####.exr and its small full sky kerr_sky_####.exr, else the full sky at
    Bake Width × Height to kerr_sky_####.exr."""
    return _prepare_bake(bl_scene, frame, depsgraph, sequence_path(bl_scene, frame, "camera"), sequence_path(bl_scene, frame),
                         full_sky="sequence")  # fmt: skip


def _prepare_bake(bl_scene, frame, depsgraph, camera_path: str, sky_path: str, full_sky: str = "sky") -> BakeJob | CameraBake:
    if bridge.bake_targets(bl_scene, depsgraph) == ("sky",):
        try:
            return prepare(bl_scene, sky_path, depsgraph, target=full_sky)
        except bridge.expected_errors() as exc:
            raise on_frame(frame, exc) from exc
    folder = os.path.dirname(sky_path)
    try:
        inputs = [bridge.bake_input(bl_scene, depsgraph, target=t) for t in ("camera", "sky")]
        for inp in inputs:
            bridge.validate(inp)
            bridge.check_memory(inp)
        check_writable(folder)
    except bridge.expected_errors() as exc:
        raise on_frame(frame, exc) from exc
    cam, sky = (BakeJob(inp, path, inp.content_hash()) for inp, path in zip(inputs, (camera_path, sky_path)))
    return CameraBake(cam, sky)


def apply_bake(bl_scene, job: BakeJob | CameraBake) -> None:
    """Show a still bake (either kind) in the world."""
    if isinstance(job, CameraBake):
        apply_camera_still(bl_scene, job)
    else:
        apply_still(bl_scene, job)


def bake_still(bl_scene, depsgraph=None) -> BakeJob | CameraBake:
    """Bake the current frame (camera mode: the camera's view and the small full sky; else the
    full sky to <bake folder>/kerr_sky.exr) and show it in the world."""
    frame = bl_scene.frame_current
    job = prepare_still(bl_scene, depsgraph)
    for one in job.jobs if isinstance(job, CameraBake) else (job,):
        run_frame(one, frame)
    apply_bake(bl_scene, job)
    return job


def bake_frame_of_sequence(
    bl_scene, frame: int, depsgraph=None, key: bool = True, label: str | None = None, session=None,
    fallback: str | None = None,
) -> BakeJob:
    """Bake one frame of the sequence (skipped when its EXR already has the same parameters).
    ``session``: the engine session of the whole sequence (textures and buffers stay set up);
    ``fallback``: CUDA failed on an earlier frame, this one goes to the CPU at once (the reason)."""
    job = prepare_sequence_frame(bl_scene, frame, depsgraph)
    label = label or f"frame {frame}"
    parts = zip((f"{label} camera", f"{label} sky"), job.jobs) if isinstance(job, CameraBake) else ((label, job),)
    for name, one in parts:
        one.session = session
        if fallback is not None and one.fallback is None and on_cuda(one.inp.settings):
            one.to_cpu(fallback)
        run_frame(one, frame, skip_if_current=True, label=name)
    if key:
        key_rotation(bl_scene, job, frame)
    return job


def bake_sequence(bl_scene, frame_start: int, frame_end: int, progress=None) -> list[BakeJob]:
    """Bake every frame of [frame_start, frame_end] (resuming: up-to-date frames are skipped).

    All frames render with one engine session (issue 17): the sky, its summed-area table and the
    work buffers are set up once, not per frame (a fresh set-up per frame on a new worker thread
    grew the process by ~10 MiB a frame through malloc arenas, and cost time)."""
    if frame_end < frame_start:
        raise bridge.PlacementError(f"empty frame range {frame_start}..{frame_end}")
    sweep_temporaries(bake_folder(bl_scene))  # an unusable folder fails before the first frame
    jobs = []
    original = bl_scene.frame_current
    count = frame_end - frame_start + 1
    session = new_session()
    fallback = None  # after CUDA failed once, the rest of the sequence is baked on the CPU
    try:
        for n, frame in enumerate(range(frame_start, frame_end + 1)):
            bl_scene.frame_set(frame)
            depsgraph = bridge.evaluated_depsgraph()
            label = f"frame {frame} ({n + 1}/{count})"
            job = bake_frame_of_sequence(bl_scene, frame, depsgraph, label=label, session=session, fallback=fallback)
            if job.fallback is not None and fallback is None:
                fallback = f"{job.fallback.split(': baking')[0]} on frame {frame}"
            job.session = None  # the list handed back does not keep the session's buffers alive
            if job.skipped and bpy.app.background:
                print(f"Kerr: {label}: up to date, kept {job.path}", flush=True)
            jobs.append(job)
            if progress is not None and progress((n + 1) / count) is False:
                raise bridge.engine().RenderCancelled("animation bake cancelled")
    finally:
        session.clear()
        bl_scene.frame_set(original)
    camera = next((j.camera.inp.settings for j in jobs if isinstance(j, CameraBake)), None)
    apply_sequence(bl_scene, frame_start, frame_end, camera)
    return jobs


# ---------------------------------------------------------------------------------------------
# Is the world's sky the one the scene needs?


@dataclass
class BakeStatus:
    current: bool
    message: str  # one line, for the panel and the render error
    path: str | None = None  # the EXR the world shows at that frame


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
    name = CAMERA_SEQUENCE_NAME if node == NODE_CAMERA_IMAGE else SEQUENCE_NAME
    return os.path.join(os.path.dirname(path), name.format(frame=n + iu.frame_offset))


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


def _json(value):
    return json.loads(json.dumps(value, sort_keys=True, default=str))  # as stored in the EXR header


def bake_status(bl_scene, frame: int, depsgraph=None) -> BakeStatus:
    """Compare the bake the world shows at ``frame`` with the scene at that frame (``depsgraph``:
    evaluated for that frame; None: the scene as it is): content hash and world rotation; in
    camera mode also the camera bake camera rays see."""
    camera = world_shows_camera(bl_scene)
    sky_target = "sky" if camera or not world_shows_sequence(bl_scene) else "sequence"
    status = _image_status(bl_scene, frame, depsgraph, NODE_ENV, sky_target)
    if status.current and camera:
        cam = _image_status(bl_scene, frame, depsgraph, NODE_CAMERA_IMAGE, "camera")
        if not cam.current:
            return cam
    return status


def _image_status(bl_scene, frame: int, depsgraph, node: str, target: str) -> BakeStatus:
    what_image = "camera view" if target == "camera" else "sky"
    path = world_bake_path(bl_scene, frame, node)
    if path is None:
        return BakeStatus(False, "not baked yet: Bake Sky, Bake Animation, or turn on Bake on Render")
    header = baked_header(path)
    if header is None:
        return BakeStatus(False, f"frame {frame}: no baked {what_image} at {path}", path)
    try:
        inp = bridge.bake_input(bl_scene, depsgraph, target=target)
    except bridge.expected_errors() as exc:
        return BakeStatus(False, f"frame {frame}: {bridge.describe_error(exc)}", path)
    if header.get(HASH_KEY) != inp.content_hash():
        baked, now = header.get(PARAMS_KEY) or {}, _json(inp.params)
        changed = sorted(key for key in now if baked.get(key) != now[key]) if isinstance(baked, dict) else []
        what = ", ".join(changed) if changed else "the bake's parameters"
        return BakeStatus(False, f"frame {frame}: the baked {what_image} is out of date ({what} changed since the bake)", path)
    rotation = world_rotation_at(bl_scene, frame)
    need = inp.placement.mapping_rotation()
    if rotation is None or max(abs(rotation[i][j] - need[i][j]) for i in range(3) for j in range(3)) > ROTATION_TOL:
        return BakeStatus(False, f"frame {frame}: the world's sky rotation is out of date (the black hole or the "
                                 "camera moved since the bake)", path)  # fmt: skip
    return BakeStatus(True, f"frame {frame}: up to date", path)
