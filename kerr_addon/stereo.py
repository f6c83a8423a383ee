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
ODS: an equirectangular camera with spherical stereo (Cycles) bakes each eye as a full 360° image
in the camera's orientation at the render's resolution with the engine's ODS (per-pixel eye
positions on the circle of radius IPD/2 about the world's +Z, pole merge, convergence unless
parallel: Cycles' ``spherical_stereo_transform``; Blender applies no pivot to spherical stereo).
Bake Animation bakes every frame's eyes after the mono frames (:func:`prepare_sequence`, a
:class:`SequenceEyes` job on a worker thread; resumable, progress in the modal operator and on
stdout in background mode), so that ``blender -b -a`` renders the stereo frames without baking.
Orthographic cameras bake eyes as they bake their view (parallel rays, per pixel: the eyes of a
parallel or toe-in rig; off-axis shifts a perspective lens and is refused); equirectangular ones
with partial latitude/longitude ranges are refused with a message.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
from dataclasses import dataclass, replace

from . import bridge
from .bake import bake_folder, baked_hash, check_writable
from .engine import api
from .jobs import Job, on_frame, run_sync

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
    cam = camera or bl_scene.camera
    st = cam.data.stereo
    upm = float(bl_scene.kerr.units_per_m)
    pole = st.use_pole_merge
    ods = cam.data.type == "PANO" and getattr(cam.data, "panorama_type", "") == "EQUIRECTANGULAR" and st.use_spherical_stereo
    mode = CONVERGENCE[st.convergence_mode]
    if cam.data.type == "PANO" and mode == "off-axis" and not ods:
        mode = "parallel"  # Blender shifts no panoramic camera (BKE_camera_multiview_shift_x)
    # ODS: Cycles converges at D unless parallel (convergence_distance FLT_MAX only for PARALLEL)
    return api().Stereo(
        ipd=float(st.interocular_distance) / upm, convergence_mode=mode,
        pivot="center" if ods else PIVOT[st.pivot],  # no pivot for spherical stereo (RE_engine_get_camera_model_matrix)
        convergence=float(st.convergence_distance) / upm,
        pole_merge_from=float(st.pole_merge_angle_from) if pole else None,
        pole_merge_to=float(st.pole_merge_angle_to) if pole else None,
    ), ("ods" if ods else "eyes")  # fmt: skip


def stereo_input(bl_scene, depsgraph=None, mode: str = "eyes"):
    """The engine input of the camera's own view at the render's resolution: no margin, the
    compositor lays it pixel for pixel under the render. "eyes": the camera bake's view
    (bridge.camera_projection); "ods": the
    equirectangular 360° view in the camera's orientation (:func:`ods_view`)."""
    if mode == "ods":
        return ods_view(bl_scene, depsgraph)
    inp = bridge.bake_input(bl_scene, depsgraph, target="camera")
    s = inp.settings
    m = s.margin
    return replace(inp, settings=replace(s, margin=0, width=s.width - 2 * m, height=s.height - 2 * m))


def _camera_axes(cam_eval, placement):
    """The camera's rotation in its ZAMO frame, rows-major 9 numbers (bridge.camera_projection's
    "look": columns the camera's −Z, +X, +Y in (forward, right, up))."""
    from mathutils import Matrix

    rot = cam_eval.matrix_world.to_3x3().normalized()
    look = placement.frame_world.transposed() @ Matrix((-rot.col[2], rot.col[0], rot.col[1])).transposed()
    return tuple(round(float(look[i][j]), 9) for i in range(3) for j in range(3))


def ods_view(bl_scene, depsgraph=None):
    """An equirectangular camera's view: the engine's equirect (image centre the camera's −Z,
    right its +X, top its +Y: Cycles' ``direction_to_equirectangular`` with the default ranges)
    at the render's resolution, turned by the camera. Partial latitude/longitude ranges raise
    PlacementError (the engine's equirect spans the full sphere)."""
    cam = bl_scene.camera
    cam_eval = cam.evaluated_get(depsgraph) if depsgraph is not None else cam
    data = cam_eval.data
    full = (data.longitude_min, data.longitude_max, data.latitude_min, data.latitude_max)
    if any(abs(v - w) > 1e-5 for v, w in zip(full, (-math.pi, math.pi, -0.5 * math.pi, 0.5 * math.pi))):
        raise bridge.PlacementError(f"camera {cam.name!r}: ODS stereo needs the full latitude/longitude range "
                                    "(−90°..90°, −180°..180°)")  # fmt: skip
    inp = bridge.bake_input(bl_scene, depsgraph, target="sky")
    r = (bl_scene.evaluated_get(depsgraph) if depsgraph is not None else bl_scene).render
    pct = r.resolution_percentage / 100.0
    w, h = max(1, int(r.resolution_x * pct)), max(1, int(r.resolution_y * pct))
    settings = replace(inp.settings, projection="equirect", width=w, height=h, look=_camera_axes(cam_eval, inp.placement))
    params = {**inp.params, "settings": bridge.settings_params(settings)}
    return replace(inp, settings=settings, params=params)


def world_up(inp) -> tuple[float, float, float]:
    """Blender's world +Z (Cycles' spherical stereo up) in the camera's ZAMO frame (forward, right, up)."""
    from mathutils import Vector

    up = inp.placement.frame_world.transposed() @ Vector((0.0, 0.0, 1.0))
    return tuple(round(float(v), 9) for v in up)


@dataclass
class EyesFrame:
    """What one frame's eyes bake needs (main thread), rendered by :func:`render_eyes` (any thread)."""

    inp: object
    stereo: object
    mode: str
    path: str
    digest: str

    @property
    def current(self) -> bool:
        return baked_hash(self.path) == self.digest


def eyes_frame(bl_scene, depsgraph=None, frame: int | None = None) -> EyesFrame:
    """The eyes' engine input, rig, file and parameter hash of ``frame`` (None: the still)."""
    stereo, mode = rig(bl_scene)
    inp = stereo_input(bl_scene, depsgraph, mode)
    bridge.check(inp)
    if mode == "ods":
        stereo = replace(stereo, up=world_up(inp))
    return EyesFrame(inp, stereo, mode, stereo_path(bl_scene, frame), stereo_hash(inp, stereo, mode))


def render_eyes(spec: EyesFrame, session=None, progress=None) -> None:
    """Render both eyes of ``spec`` into its multi-view EXR (views left, right; written atomically)."""
    k = api()
    inp = spec.inp
    settings = inp.settings if spec.mode == "eyes" else replace(inp.settings, samples=1, method="pixel")
    pair = k.render_stereo(inp.scene, settings, spec.stereo, spec.mode, progress, aovs=(), session=session)
    check_writable(os.path.dirname(spec.path))
    meta = {k.HASH_KEY: spec.digest, "content_hash": inp.content_hash(), "stereo": {"mode": spec.mode, **spec.stereo.__dict__}}
    k.write_multiview_exr(spec.path, {eye: (r.beauty, {}) for eye, r in pair.items()}, meta)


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
    spec = eyes_frame(bl_scene, depsgraph, frame)
    if not spec.current:
        render_eyes(spec, session)
    if apply:
        apply_compositor(bl_scene, spec.path)
    return spec.path


@dataclass(kw_only=True)
class SequenceEyes(Job):
    """The eyes of a frame range: ``pending`` frames rendered on a worker thread (no ``bpy``), the
    others kept (their files hold the same parameter hash); resumable, so a CUDA failure goes on
    on the CPU with the frames left."""

    frames: dict  # frame -> EyesFrame, every frame of the range
    pending: list  # the frames to render
    frames_done: int = 0

    def settings(self):
        return self.frames[self.pending[0]].inp.settings if self.pending else next(iter(self.frames.values())).inp.settings

    def use_device(self, device: str) -> None:
        for spec in self.frames.values():
            spec.inp = spec.inp.on_device(device)

    def name(self) -> str:
        return "stereo eyes"

    def line(self) -> str:
        kept = len(self.frames) - len(self.pending)
        return f"stereo eyes: {self.frames_done}/{len(self.pending)} frames baked, {kept} already up to date"

    def work(self) -> None:
        session = api().Session()
        n = max(len(self.pending), 1)
        try:
            for frame in self.pending[self.frames_done :]:

                def progress(f, base=self.frames_done):
                    self.fraction = max(self.fraction, (base + 0.999 * float(f)) / n)
                    return not self.cancelled

                self.check()
                try:
                    render_eyes(self.frames[frame], session, progress)
                except bridge.expected_errors() as exc:
                    raise on_frame(frame, exc) from exc
                self.frames_done += 1
                self.fraction = self.frames_done / n
        finally:
            session.clear()

    def begin_line(self) -> str:
        return f"baking stereo eyes of {len(self.pending)} frames ({len(self.frames) - len(self.pending)} up to date)"

    def progress_line(self, elapsed: float) -> str:
        return f"{self.line()} ({100 * self.fraction:.0f}%)"

    def changed(self) -> int:
        return self.frames_done

    def end_line(self) -> str:
        return f"{'cancelled, finished frames are kept: ' if self.cancelled else ''}{self.line()}"

    def finish(self, bl_scene) -> None:
        finish_sequence(bl_scene, self)


@dataclass(kw_only=True)
class StillEyes(Job):
    """Bake Sky's stereo pass: both eyes of the current frame into kerr_stereo.exr, on a worker
    thread (no ``bpy``)."""

    spec: EyesFrame
    frame: int
    kept: bool = False  # the file holds these eyes already: nothing baked

    def settings(self):
        return self.spec.inp.settings

    def use_device(self, device: str) -> None:
        self.spec.inp = self.spec.inp.on_device(device)

    def name(self) -> str:
        return "stereo eyes"

    def line(self) -> str:
        return f"stereo eyes {'up to date in' if self.kept else 'baked to'} {self.spec.path}"

    def work(self) -> None:
        session = api().Session()
        try:
            self.wait_for_kernels(self.spec.inp.settings)
            render_eyes(self.spec, session, self.progress)
        except bridge.expected_errors() as exc:
            raise on_frame(self.frame, exc) from exc
        finally:
            session.clear()
        self.fraction = 1.0

    def begin_line(self) -> str:
        s = self.spec.inp.settings
        return f"baking both stereo eyes ({self.spec.mode}, {s.width}x{s.height} each) to {self.spec.path}"

    def end_line(self) -> str:
        return "cancelled, the previous eyes are kept" if self.cancelled else self.line()

    def finish(self, bl_scene) -> None:
        apply_compositor(bl_scene, self.spec.path)


def prepare_still(bl_scene, depsgraph=None) -> StillEyes | None:
    """Bake Sky's stereo pass, main thread: the current frame's eyes (None where the scene's stereo
    is not active, or where kerr_stereo.exr holds them already: then shown at once); raises the
    expected errors naming the frame."""
    if not active(bl_scene) or bl_scene.kerr.black_hole is None:
        return None
    frame = bl_scene.frame_current
    try:
        spec = eyes_frame(bl_scene, depsgraph)
    except bridge.expected_errors() as exc:
        raise on_frame(frame, exc) from exc
    check_writable(os.path.dirname(spec.path))
    job = StillEyes(spec=spec, frame=frame)
    if spec.current:
        job.done = job.kept = True
    return job


def prepare_sequence(bl_scene, frame_start: int, frame_end: int) -> SequenceEyes | None:
    """Bake Animation's stereo pass, main thread: every frame's eyes evaluated (None where the
    scene's stereo is not active); raises the expected errors naming the frame."""
    if not active(bl_scene) or bl_scene.kerr.black_hole is None:
        return None
    frames = {}
    current = bl_scene.frame_current
    try:
        for frame in range(frame_start, frame_end + 1):
            bl_scene.frame_set(frame)
            try:
                frames[frame] = eyes_frame(bl_scene, bridge.evaluated_depsgraph(), frame)
            except bridge.expected_errors() as exc:
                raise on_frame(frame, exc) from exc
    finally:
        bl_scene.frame_set(current)
    pending = [f for f, spec in frames.items() if not spec.current]
    if pending:
        check_writable(bake_folder(bl_scene))
    return SequenceEyes(frames=frames, pending=pending)


def finish_sequence(bl_scene, job: SequenceEyes) -> None:
    """Main thread, after the job: re-raise its error, else show the current frame's eyes (the
    range's first where the current frame lies outside it) through the compositor."""
    job.raise_error()
    frame = bl_scene.frame_current if bl_scene.frame_current in job.frames else min(job.frames)
    apply_compositor(bl_scene, job.frames[frame].path)


def bake_stereo_sequence(bl_scene, frame_start: int, frame_end: int, session=None) -> SequenceEyes | None:
    """Bake Animation's stereo pass, synchronous: both eyes of every frame (resumable: frames
    baked with the same parameters are kept); background mode prints a line per frame and Ctrl-C
    cancels, keeping the finished frames. None where stereo is not active."""
    job = prepare_sequence(bl_scene, frame_start, frame_end)
    if job is None:
        return None
    run_sync(job, f"frames {frame_start}–{frame_end}")
    finish_sequence(bl_scene, job)
    return job


def for_render(bl_scene, depsgraph=None, session=None, during_render: bool = True) -> str | None:
    """Before a frame renders (kerr_addon/handlers.py): with stereo active, bake the frame's eyes
    (Bake on Render) or check that they are current, and show them through the compositor
    (``during_render``: inside the render job, where only the image's file may change; False: at
    render_init, where the compositor group is built). Raises bridge.StaleBake where the frame's
    eyes are missing or stale without Bake on Render."""
    if not active(bl_scene) or bl_scene.kerr.black_hole is None:
        return None
    frame = bl_scene.frame_current
    if bl_scene.kerr.bake_on_render:
        path = bake_stereo(bl_scene, depsgraph, frame, session=session, apply=False)
        apply_compositor(bl_scene, path, during_render=during_render)
        print(f"Kerr: frame {frame}: stereo eyes ({path})", file=sys.stderr)
        return path
    path = current_eyes(bl_scene, frame, depsgraph)
    if path is None:
        raise bridge.StaleBake(f"frame {frame}: the stereo eyes are not baked for this frame (Bake Sky or Bake Animation "
                               "bakes them with Stereo on); bake, or turn on Bake on Render")  # fmt: skip
    apply_compositor(bl_scene, path, during_render=during_render)
    return path


def current_eyes(bl_scene, frame: int, depsgraph=None) -> str | None:
    """The eyes' bake that holds ``frame``'s eyes (the frame's of a sequence, else the still's), or
    None. Raises the expected errors of the eyes' inputs."""
    digest = eyes_frame(bl_scene, depsgraph, frame).digest
    return next((p for p in (stereo_path(bl_scene, frame), stereo_path(bl_scene)) if baked_hash(p) == digest), None)


def eyes_status(bl_scene, frame: int, depsgraph=None):
    """(current, message) of the stereo eyes at ``frame`` for the panel and the bake status; None
    where the scene's stereo is not active."""
    if not active(bl_scene) or bl_scene.kerr.black_hole is None:
        return None
    try:
        path = current_eyes(bl_scene, frame, depsgraph)
    except bridge.expected_errors() as exc:
        return False, f"frame {frame}: stereo eyes: {bridge.describe_error(exc)}"
    if path is None:
        return False, f"frame {frame}: the stereo eyes are not baked (Bake Sky bakes them with Stereo on)"
    return True, f"frame {frame}: up to date (stereo eyes too)"


def prepare_render(bl_scene) -> None:
    """At a render's start (handlers.on_render_init): with stereo active, build the compositor
    group and film transparency before the render job runs; :func:`for_render` then only points
    its image at each frame's eyes (changing the scene's settings inside the job stops Blender
    from evaluating the next frame's handlers)."""
    if active(bl_scene) and bl_scene.kerr.black_hole is not None:
        if bl_scene.kerr.bake_on_render:  # the image must exist with its views before the job: bake the first frame now
            bake_stereo(bl_scene, None, bl_scene.frame_current)
        else:  # a baked sequence's frame (Bake Animation), else the still
            paths = (stereo_path(bl_scene, bl_scene.frame_current), stereo_path(bl_scene))
            path = next((p for p in paths if os.path.isfile(p)), None)
            if path is not None:
                apply_compositor(bl_scene, path)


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
    if rig(bl_scene)[1] == "ods":
        merge = f", pole merge {math.degrees(st.pole_merge_angle_from):.0f}–{math.degrees(st.pole_merge_angle_to):.0f}°" if st.use_pole_merge else ""
        return (f"Stereo: ODS 360° ({'parallel' if st.convergence_mode == 'PARALLEL' else 'converging'}{merge}), IPD "
                f"{st.interocular_distance:g} ({st.interocular_distance / upm:.3g} M), per-eye background in the compositor, World mono")
    return (f"Stereo: eyes {CONVERGENCE[st.convergence_mode]}, IPD {st.interocular_distance:g} "
            f"({st.interocular_distance / upm:.3g} M), per-eye background in the compositor, World mono")


def apply_compositor(bl_scene, path: str, during_render: bool = False) -> None:
    """Film transparent; the compositor lays the render over the per-view image of ``path``: two
    Image nodes, the file's left and right views, into a Switch View node, which passes the view
    being composited (an Image node set to "All" views gave the left eye to both views in
    Blender 5.0). Blender 5: the scene's compositor is a node group of ours; before 5.0 the
    scene's own compositor tree is used where it holds nothing but the default nodes or ours
    (else PlacementError: the user's compositor is not replaced). Before a frame renders only the
    image's file changes (the node tree is built once: it is not rebuilt during a render job)."""
    import bpy

    img = bpy.data.images.get(IMAGE_NAME)
    if during_render and img is not None:  # a render job is running: only the file changes (handlers.py)
        if os.path.abspath(bpy.path.abspath(img.filepath)) != os.path.abspath(path):
            img.filepath = path
        img.reload()
        return
    groups = hasattr(bl_scene, "compositing_node_group")  # Blender 5.0+
    tree = bpy.data.node_groups.get(GROUP_NAME) if groups else _scene_tree(bl_scene)
    bl_scene.render.film_transparent = True
    if img is None:
        img = bpy.data.images.load(path, check_existing=False)  # as a file: linear EXR colour, its views
        img.name = IMAGE_NAME
    if os.path.abspath(bpy.path.abspath(img.filepath)) != os.path.abspath(path):
        img.filepath = path
    img.reload()
    img.use_multiview = True
    output = "NodeGroupOutput" if groups else "CompositorNodeComposite"
    if tree is None or not _is_ours(tree, bl_scene, img, output):
        if tree is None:
            tree = bpy.data.node_groups.new(GROUP_NAME, "CompositorNodeTree")
            tree.interface.new_socket("Image", in_out="OUTPUT", socket_type="NodeSocketColor")
        _build(tree, bl_scene, img, output)
    if groups and bl_scene.compositing_node_group != tree:
        bl_scene.compositing_node_group = tree  # Blender 5: the scene's compositor is a node group
    bl_scene.render.use_compositing = True


NODE_PREFIX = "Kerr Stereo"  # the names of the compositor nodes apply_compositor builds


def _scene_tree(bl_scene):
    """Blender < 5.0: the scene's compositor tree, if it holds only its default nodes (Render
    Layers into Composite) or ours; else PlacementError."""
    bl_scene.use_nodes = True
    tree = bl_scene.node_tree
    kinds = sorted(n.bl_idname for n in tree.nodes)
    default = kinds in ([], ["CompositorNodeComposite", "CompositorNodeRLayers"])
    if not default and not all(n.name.startswith(NODE_PREFIX) for n in tree.nodes):
        raise bridge.PlacementError(
            "stereo backgrounds are laid under the render by the compositor, and this scene's compositor has nodes of "
            "its own (Blender before 5.0 has one compositor tree per scene): remove them, or set Stereo to Mono"
        )  # fmt: skip
    return tree


def _build(tree, bl_scene, img, output: str) -> None:
    tree.nodes.clear()

    def node(kind, name):
        n = tree.nodes.new(kind)
        n.name = n.label = f"{NODE_PREFIX} {name}"
        return n

    layers = node("CompositorNodeRLayers", "Render")
    layers.scene = bl_scene
    switch = node("CompositorNodeSwitchView", "Views")
    for view in ("left", "right"):
        background = node("CompositorNodeImage", view)
        background.image = img
        background.view = view
        tree.links.new(background.outputs["Combined"], switch.inputs[view])  # Blender reads the file as multilayer
    over = node("CompositorNodeAlphaOver", "Over")
    out = node(output, "Output")
    background_in = over.inputs.get("Background") or over.inputs[1]  # Blender < 5.0: Fac, Image (under), Image (over)
    foreground_in = over.inputs.get("Foreground") or over.inputs[2]
    tree.links.new(switch.outputs[0], background_in)
    tree.links.new(layers.outputs["Image"], foreground_in)
    tree.links.new(over.outputs["Image"], out.inputs[0])


def _is_ours(tree, bl_scene, img, output: str) -> bool:
    """The tree is the one :func:`_build` makes, for this scene and image."""
    kinds = sorted(n.bl_idname for n in tree.nodes)
    want = sorted(("CompositorNodeRLayers", "CompositorNodeImage", "CompositorNodeImage", "CompositorNodeSwitchView",
                   "CompositorNodeAlphaOver", output))  # fmt: skip
    if kinds != want:
        return False
    images = [n for n in tree.nodes if n.bl_idname == "CompositorNodeImage"]
    layers = next(n for n in tree.nodes if n.bl_idname == "CompositorNodeRLayers")
    return all(n.image == img for n in images) and sorted(n.view for n in images) == ["left", "right"] and \
        layers.scene == bl_scene and len(tree.links) == 5


__all__ = [
    "EyesFrame", "SequenceEyes", "StillEyes", "current_eyes", "eyes_frame", "eyes_status", "prepare_still", "finish_sequence", "ods_view", "prepare_sequence", "render_eyes", "world_up",
    "active", "apply_compositor", "prepare_render", "bake_stereo", "bake_stereo_sequence", "describe", "for_render", "rig", "stereo_hash",
    "stereo_input", "stereo_path", "uses_stereo",
]  # fmt: skip
