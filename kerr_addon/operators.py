"""Operators (all found by F3 search): add a black hole, bake the sky, bake an animation, presets.

Operators are thin: they read the scene into jobs (kerr_addon/bake.py, animation.py, stereo.py)
and drive them (:class:`_JobOperator`: modal from the UI, synchronous in background mode);
expected failures (bad parameters, missing files, no device) become
``self.report({'ERROR'}, msg)`` and ``{'CANCELLED'}``.
"""

from __future__ import annotations

import math
from dataclasses import replace

import bpy
from bpy.props import EnumProperty, IntProperty

from . import animation, bake, bridge, jobs, presets, stereo, warmup, world
from .engine import api

TIMER_S = 0.1
PROGRESS_STEPS = 1000


def _report_error(op, exc: BaseException) -> set[str]:
    op.report({"ERROR"}, f"Kerr: {bridge.describe_error(exc)}")
    return {"CANCELLED"}


def _report_precision(op, job) -> None:
    """Say which precision and tolerance the engine used (kernels/autoprecision.py), where the job
    rendered with a choice: INFO, or a WARNING when the extremes matrix does not know them to be
    safe for this camera (a sequence: its first frame's, or the first one not known to be safe)."""
    c = getattr(job, "precision_choice", None)
    if c:
        op.report({"INFO"} if c.get("safe", True) else {"WARNING"},
                  f"Kerr: precision {c['precision']}, tolerance {c['tolerance']:g} ({c['source']}: {c['reason']})")  # fmt: skip


class KERR_OT_add_black_hole(bpy.types.Operator):
    """Add a black hole (an Empty; its local +Z is the spin axis) and the world nodes showing its baked sky"""

    bl_idname = "kerr.add_black_hole"
    bl_label = "Add Black Hole"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def execute(self, context):
        scene = context.scene
        k = scene.kerr
        cursor = getattr(scene, "cursor", None)
        hole = bpy.data.objects.new("Black Hole", None)
        hole.empty_display_type = "SPHERE"
        hole.empty_display_size = 2.0 * k.units_per_m  # the horizon is at r+ ≤ 2 M
        if cursor is not None:
            hole.location = cursor.location
        (context.collection or scene.collection).objects.link(hole)
        k.black_hole = hole
        k.bake_mode = "CAMERA"  # new holes bake what the camera sees
        if scene.camera is None:
            cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
            cam.data.lens = 20.0
            cam.data.clip_end = 1000.0
            scene.collection.objects.link(cam)
            scene.camera = cam
            presets.place_scene_camera(scene, 50.0, 0.45 * math.pi, 0.0)
        world.world_nodes(scene)
        context.view_layer.update()
        return {"FINISHED"}


class KERR_OT_apply_preset(bpy.types.Operator):
    """Set the black hole, disk and camera of a typical scene"""

    bl_idname = "kerr.apply_preset"
    bl_label = "Apply Kerr Preset"
    bl_options = {"REGISTER", "UNDO"}

    preset: EnumProperty(name="Preset", description="Scene to set up", items=presets.PRESETS)

    def execute(self, context):
        try:
            presets.apply_preset(context.scene, self.preset)
        except bridge.expected_errors() as exc:
            return _report_error(self, exc)
        return {"FINISHED"}


class _JobOperator:
    """An operator that runs bake jobs (kerr_addon/jobs.py): modal from the UI (a timer polls the
    job, the progress bar and the status text follow it, Esc cancels it), synchronous in
    background mode and from scripts; one way to end, whatever the job (:meth:`_ended`)."""

    _job = None
    _timer = None
    _told = False  # the status text is ours (cleared by _finish)
    _said_compile = False  # the compile message has been shown

    def _jobs(self, context) -> list:
        """The jobs to run, in order (main thread: raises the expected errors)."""
        raise NotImplementedError

    def _next(self, context):
        """The job after ``self._job`` (main thread), or None."""
        return None

    kept = "the previous sky is kept"  # after a cancel

    def _label(self, context) -> str:
        """What the reports and background mode's progress lines name."""
        return f"frame {context.scene.frame_current}"

    def execute(self, context):
        try:
            job = self._jobs(context)
            while job is not None:
                result = self._ended(context, job.sync(self._label(context)))
                if result != {"FINISHED"}:
                    return result
                job = self._next(context)
        except bridge.expected_errors() as exc:
            return _report_error(self, exc)
        return {"FINISHED"}

    def invoke(self, context, _event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        try:
            job = self._jobs(context)
        except bridge.expected_errors() as exc:
            return _report_error(self, exc)
        self._start(context, job)
        wm = context.window_manager
        self._timer = wm.event_timer_add(TIMER_S, window=context.window)
        wm.progress_begin(0, PROGRESS_STEPS)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def _start(self, context, job) -> None:
        self._job = job
        job.start()

    def modal(self, context, event):
        job = self._job
        if event.type == "ESC" and event.value == "PRESS":
            job.cancel()  # finished frames and grids are kept
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        job.poll()
        self._tell_compile(context, job)
        context.window_manager.progress_update(int(job.fraction * PROGRESS_STEPS))
        if context.workspace is not None and not job.done:
            context.workspace.status_text_set(f"Kerr: {job.line()} (Esc cancels)")
            self._told = True  # the status text is cleared by _finish
        if not job.done:
            return {"PASS_THROUGH"}
        self._job = None
        try:
            result = self._ended(context, job)
            nxt = self._next(context) if result == {"FINISHED"} else None
        except bridge.expected_errors() as exc:
            self._finish(context)
            return _report_error(self, exc)
        if nxt is None:
            self._finish(context)
            return result
        self._start(context, nxt)
        return {"PASS_THROUGH"}

    def _ended(self, context, job) -> set[str]:
        """The one way a job ends: shown in Blender and reported, cancelled, or its error
        reported (a bug is re-raised: Blender shows the traceback)."""
        k = api()
        if job.error is None:
            job.finish(context.scene)
            self.report({"INFO"}, f"Kerr: {self._label(context)}: {job.line()}")
            _report_precision(self, job)
            return {"FINISHED"}
        if isinstance(job.error, k.RenderCancelled):
            self.report({"WARNING"}, f"Kerr: {self._label(context)}: cancelled ({job.line()}); {self.kept}")
            return {"CANCELLED"}
        if isinstance(job.error, bridge.expected_errors()):
            return _report_error(self, job.error)
        raise job.error

    def cancel(self, context):  # Blender closes the window or file mid-bake
        if self._job is not None:
            self._job.cancel()
            self._job.join()
            if hasattr(self._job, "current") and self._job.current is not None:
                self._job.current.join()
            self._job = None
        self._finish(context)

    def _tell_compile(self, context, job) -> None:
        """Say once, in the report and the status bar, that the bake waits for a compile."""
        if job.compile_message is None or self._said_compile:
            return
        self._said_compile = True
        text = f"{job.compile_message} (Esc cancels the wait)"
        self.report({"INFO"}, text)
        if context.workspace is not None:
            context.workspace.status_text_set(text)
            self._told = True

    def _finish(self, context):
        if self._told and context.workspace is not None:
            context.workspace.status_text_set(None)
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()


class KERR_OT_bake_sky(_JobOperator, bpy.types.Operator):
    """Bake the lensed sky seen from the scene camera for the current frame into the world (Esc cancels)"""

    bl_idname = "kerr.bake_sky"
    bl_label = "Bake Sky"
    bl_options = {"REGISTER"}

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def _jobs(self, context):
        return bake.prepare_still(context.scene, bridge.evaluated_depsgraph(context))

    def _ended(self, context, job):
        if isinstance(job.error, bridge.expected_errors()):
            job.error = jobs.on_frame(context.scene.frame_current, job.error)
        return super()._ended(context, job)


class KERR_OT_bake_animation(_JobOperator, bpy.types.Operator):
    """Bake the sky of every frame in the range to an EXR image sequence in the bake folder (with Stored Grids,
    from grids traced at a few frames); grids and frames already baked with the same parameters are kept, so an
    interrupted bake resumes (Esc cancels)"""

    bl_idname = "kerr.bake_animation"
    bl_label = "Bake Sky Animation"
    bl_options = {"REGISTER"}

    frame_start: IntProperty(name="Start", description="First frame to bake (-1: the scene's start)", default=-1)
    frame_end: IntProperty(name="End", description="Last frame to bake (-1: the scene's end)", default=-1)

    kept = "rerun to resume (finished grids and frames are kept)"
    _stereo_next = False  # the eyes' pass is still to come (after the mono frames)

    def _range(self, scene) -> tuple[int, int]:
        fs = scene.frame_start if self.frame_start < 0 else self.frame_start
        fe = scene.frame_end if self.frame_end < 0 else self.frame_end
        return fs, fe

    def _label(self, context) -> str:
        fs, fe = self._range(context.scene)
        return f"frames {fs}–{fe}"

    def _jobs(self, context):
        """The mono frames as Sequence chooses (kerr_addon/animation.py, reported): on stored grids
        (every frame evaluated now), else frame by frame."""
        scene = context.scene
        fs, fe = self._range(scene)
        self._stereo_next = True
        if fe < fs:
            raise bridge.PlacementError(f"empty frame range {fs}..{fe}")
        choice, frames = animation.sequence_choice(scene, fs, fe)
        self.report({"INFO"}, f"Kerr: {choice.message}")
        if choice.grids:
            return animation.prepare(scene, fs, fe, frames)
        return bake.ExactSequence(scene=scene, frame_start=fs, frame_end=fe)

    def _next(self, context):
        """After the mono frames: the eyes of every frame, where the scene renders stereo
        (kerr_addon/stereo.py); a job with nothing to bake is finished at once."""
        if not self._stereo_next:
            return None
        self._stereo_next = False
        job = stereo.prepare_sequence(context.scene, *self._range(context.scene))
        if job is not None and not job.pending:
            stereo.finish_sequence(context.scene, job)
            self.report({"INFO"}, f"Kerr: {job.line()}")
            return None
        return job


class _SequenceStep:
    """The farm's steps of a sequence on stored grids (docs/ADDON.md, "Sequences on stored grids"),
    one operator each, for ``blender -b shot.blend --python-expr 'import bpy; bpy.ops.kerr.…'``:
    synchronous, a line per grid and frame in background mode."""

    bl_options = {"REGISTER"}

    def _range(self, scene) -> tuple[int, int]:
        fs = scene.frame_start if self.frame_start < 0 else self.frame_start
        fe = scene.frame_end if self.frame_end < 0 else self.frame_end
        return fs, fe

    @staticmethod
    def _progress(what: str):
        p = api().Progress()
        if bpy.app.background:
            p.on_step = lambda: print(f"Kerr: {what}: {p.line()}", flush=True)
        return p

    def execute(self, context):
        try:
            scene = context.scene
            settings = bridge.bake_input(scene, bridge.evaluated_depsgraph(context)).settings
            warmup.ready_for(replace(settings, device=animation.bake_device(scene)))  # the kernels, before a launch
            text = self.step(scene)
        except bridge.expected_errors() as exc:
            return _report_error(self, exc)
        self.report({"INFO"}, f"Kerr: {text}")
        return {"FINISHED"}


class KERR_OT_sequence_plan(_SequenceStep, bpy.types.Operator):
    """Evaluate every frame of the range and write the grid schedule of a stored-grid sequence (kerr_sequence.json)
    to the bake folder; the grids the schedule traces are stored on the way"""

    bl_idname = "kerr.sequence_plan"
    bl_label = "Plan Sequence"

    frame_start: IntProperty(name="Start", description="First frame (-1: the scene's start)", default=-1)
    frame_end: IntProperty(name="End", description="Last frame (-1: the scene's end)", default=-1)

    def step(self, scene) -> str:
        plan = animation.plan(scene, *self._range(scene), self._progress("plan"))
        return f"frames {plan.frames.start}–{plan.frames.stop - 1}: {len(plan.grids)} grids planned in {plan.path}"


class KERR_OT_sequence_bake_grids(_SequenceStep, bpy.types.Operator):
    """Bake the grids First..Last of the bake folder's sequence plan (grids already stored are kept)"""

    bl_idname = "kerr.sequence_bake_grids"
    bl_label = "Bake Sequence Grids"

    first: IntProperty(name="First", description="First grid (index into the plan's grids, from 0)", default=0)
    last: IntProperty(name="Last", description="Last grid (-1: the plan's last)", default=-1)

    def step(self, scene) -> str:
        path = api().plan_path(bake.bake_folder(scene))
        p = api().bake_grids(path, self.first, None if self.last < 0 else self.last, animation.bake_device(scene),
                             self._progress("grids"))  # fmt: skip
        return f"{p.line()}, {p.rays} rays"


class KERR_OT_sequence_bake_frames(_SequenceStep, bpy.types.Operator):
    """Make the frames Start..End of the bake folder's sequence plan from its stored grids (frames already made are
    kept) and show the sequence in the world"""

    bl_idname = "kerr.sequence_bake_frames"
    bl_label = "Bake Sequence Frames"

    frame_start: IntProperty(name="Start", description="First frame (-1: the plan's start)", default=-1)
    frame_end: IntProperty(name="End", description="Last frame (-1: the plan's end)", default=-1)

    def step(self, scene) -> str:
        plan = api().load_plan(api().plan_path(bake.bake_folder(scene)))
        fs = plan.frames.start if self.frame_start < 0 else self.frame_start
        fe = plan.frames.stop - 1 if self.frame_end < 0 else self.frame_end
        p = api().bake_frames(plan, fs, fe, animation.bake_device(scene), self._progress("frames"))
        animation.apply_plan(scene, plan)
        return f"frames {fs}–{fe}: {p.line()}"


CLASSES = (
    KERR_OT_add_black_hole, KERR_OT_apply_preset, KERR_OT_bake_sky, KERR_OT_bake_animation, KERR_OT_sequence_plan,
    KERR_OT_sequence_bake_grids, KERR_OT_sequence_bake_frames,
)  # fmt: skip


def menu_add(self, _context):
    self.layout.operator(KERR_OT_add_black_hole.bl_idname, icon="SHADING_RENDERED")


def register() -> None:
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.VIEW3D_MT_add.append(menu_add)


def unregister() -> None:
    bpy.types.VIEW3D_MT_add.remove(menu_add)
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
