"""Operators (all found by F3 search): add a black hole, bake the sky, bake an animation, presets.

Operators are thin: the work is in :mod:`.bake`; expected failures (bad parameters, missing
files, no device) become ``self.report({'ERROR'}, msg)`` and ``{'CANCELLED'}``.
"""

from __future__ import annotations

import math
from dataclasses import replace

import bpy
from bpy.props import EnumProperty, IntProperty

from . import animation, bake, bridge, presets, sequence, stereo, warmup

TIMER_S = 0.1
PROGRESS_STEPS = 1000


def _report_error(op, exc: BaseException) -> set[str]:
    op.report({"ERROR"}, f"Kerr: {bridge.describe_error(exc)}")
    return {"CANCELLED"}


def _report_precision(op, job) -> bool:
    """Say which precision and tolerance the engine used (kernels/autoprecision.py): INFO, or a
    WARNING when the extremes matrix does not know them to be safe for this camera. True if warned."""
    c = job.precision_choice
    if not c:
        return False
    warn = not c.get("safe", True)
    op.report({"WARNING"} if warn else {"INFO"},
              f"Kerr: precision {c['precision']}, tolerance {c['tolerance']:g} ({c['source']}: {c['reason']})")  # fmt: skip
    return warn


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
        bake.world_nodes(scene)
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


class _ModalBakeMixin:
    """Shared end of the modal bakes: stop the worker thread, the timer and the progress bar."""

    def cancel(self, context):  # Blender closes the window or file mid-bake
        for job in (self._job, getattr(self, "_sequence", None), getattr(self, "_stereo", None)):
            if job is not None:
                job.cancel()
                job.join()
        self._finish(context)

    _told = False  # the compile message has been shown

    def _tell_compile(self, context, job) -> None:
        """Say once, in the report and the status bar, that the bake waits for a compile."""
        if job is None or job.compile_message is None or self._told:
            return
        self._told = True
        text = f"{job.compile_message} (Esc cancels the wait)"
        self.report({"INFO"}, text)
        if context.workspace is not None:
            context.workspace.status_text_set(text)

    def _finish(self, context):
        if self._told and context.workspace is not None:
            context.workspace.status_text_set(None)
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()


class KERR_OT_bake_sky(_ModalBakeMixin, bpy.types.Operator):
    """Bake the lensed sky seen from the scene camera for the current frame into the world (Esc cancels)"""

    bl_idname = "kerr.bake_sky"
    bl_label = "Bake Sky"
    bl_options = {"REGISTER"}

    _job = None
    _timer = None

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def execute(self, context):
        try:
            job = bake.bake_still(context.scene, bridge.evaluated_depsgraph(context))
        except bridge.expected_errors() as exc:
            return _report_error(self, exc)
        except bridge.engine().RenderCancelled:
            self.report({"WARNING"}, "Kerr: bake cancelled, previous sky kept")
            return {"CANCELLED"}
        self._report_done(job)
        return {"FINISHED"}

    def invoke(self, context, _event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        scene = context.scene
        try:
            self._job = bake.prepare_still(scene, bridge.evaluated_depsgraph(context))
        except bridge.expected_errors() as exc:
            return _report_error(self, exc)
        wm = context.window_manager
        self._job.start()
        self._timer = wm.event_timer_add(TIMER_S, window=context.window)
        wm.progress_begin(0, PROGRESS_STEPS)
        wm.modal_handler_add(self)
        self.report({"INFO"}, "Kerr: baking sky (Esc to cancel)")
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        job = self._job
        if event.type == "ESC" and event.value == "PRESS":
            job.cancel()
        if event.type != "TIMER" and not job.done:
            return {"PASS_THROUGH"}
        self._tell_compile(context, job)
        context.window_manager.progress_update(int(job.fraction * PROGRESS_STEPS))
        if not job.done:
            return {"PASS_THROUGH"}
        self._finish(context)
        if job.error is None:
            bake.apply_bake(context.scene, job)
            self._report_done(job)
            return {"FINISHED"}
        if isinstance(job.error, bridge.engine().RenderCancelled):
            self.report({"WARNING"}, "Kerr: bake cancelled, previous sky kept")
            return {"CANCELLED"}
        if isinstance(job.error, bridge.expected_errors()):
            return _report_error(self, bake.on_frame(context.scene.frame_current, job.error))
        raise job.error  # a bug: let Blender show the traceback

    def _report_done(self, job):
        s = job.inp.settings
        self.report({"INFO"}, f"Kerr: baked {s.width}x{s.height} sky to {job.path}")
        _report_precision(self, job)


class KERR_OT_bake_animation(_ModalBakeMixin, bpy.types.Operator):
    """Bake the sky of every frame in the range to an EXR image sequence in the bake folder (with Stored Grids,
    from grids traced at a few frames); grids and frames already baked with the same parameters are kept, so an
    interrupted bake resumes (Esc cancels)"""

    bl_idname = "kerr.bake_animation"
    bl_label = "Bake Sky Animation"
    bl_options = {"REGISTER"}

    frame_start: IntProperty(name="Start", description="First frame to bake (-1: the scene's start)", default=-1)
    frame_end: IntProperty(name="End", description="Last frame to bake (-1: the scene's end)", default=-1)

    _timer = None
    _frames = ()
    _job = None
    _session = None  # one engine session for the frames of this bake (issue 17)

    def _range(self, scene) -> tuple[int, int]:
        fs = scene.frame_start if self.frame_start < 0 else self.frame_start
        fe = scene.frame_end if self.frame_end < 0 else self.frame_end
        return fs, fe

    _sequence = None  # Stored Grids: the animation.SequenceJob in flight

    def execute(self, context):
        scene = context.scene
        fs, fe = self._range(scene)
        if animation.uses_grids(scene):
            try:
                job = animation.bake_animation(scene, fs, fe)
            except animation.expected_errors() as exc:
                return _report_error(self, exc)
            except bridge.engine().RenderCancelled:
                self.report({"WARNING"}, f"Kerr: frames {fs}–{fe}: cancelled; rerun to resume")
                return {"CANCELLED"}
            self.report({"INFO"}, f"Kerr: frames {fs}–{fe}: {job.progress.line()}")
            return self._execute_stereo(scene, fs, fe)
        try:
            jobs = bake.bake_sequence(scene, fs, fe)
        except bridge.expected_errors() as exc:
            return _report_error(self, exc)
        skipped = sum(j.skipped for j in jobs)
        self.report({"INFO"}, f"Kerr: frames {fs}–{fe}: {len(jobs) - skipped} baked, {skipped} already up to date")
        return self._execute_stereo(scene, fs, fe)

    def _execute_stereo(self, scene, fs, fe):
        """The eyes of every frame where the scene renders stereo (kerr_addon/stereo.py)."""
        try:
            job = stereo.bake_stereo_sequence(scene, fs, fe)
        except animation.expected_errors() as exc:
            return _report_error(self, exc)
        except bridge.engine().RenderCancelled:
            self.report({"WARNING"}, f"Kerr: frames {fs}–{fe}: stereo eyes cancelled; rerun to resume")
            return {"CANCELLED"}
        if job is not None:
            self.report({"INFO"}, f"Kerr: frames {fs}–{fe}: {job.line()}")
        return {"FINISHED"}

    def invoke(self, context, _event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        fs, fe = self._range(context.scene)
        if fe < fs:
            self.report({"ERROR"}, f"Kerr: empty frame range {fs}..{fe}")
            return {"CANCELLED"}
        self._frames = list(range(fs, fe + 1))
        self._range_fs_fe = (fs, fe)
        self._original_frame = context.scene.frame_current
        self._index = 0
        self._baked = self._skipped = 0
        self._camera_settings = None
        if animation.uses_grids(context.scene):
            try:
                self._sequence = animation.prepare(context.scene, fs, fe)  # every frame evaluated here
            except animation.expected_errors() as exc:
                return _report_error(self, exc)
            self._sequence.start()
        else:
            self._session = bake.new_session()
        wm = context.window_manager
        self._timer = wm.event_timer_add(TIMER_S, window=context.window)
        wm.progress_begin(0, PROGRESS_STEPS)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    _stereo = None  # the stereo.SequenceEyes in flight, after the mono frames

    def modal(self, context, event):
        if self._stereo is not None:
            return self._modal_stereo(context, event)
        if self._sequence is not None:
            return self._modal_sequence(context, event)
        scene = context.scene
        if event.type == "ESC" and event.value == "PRESS":
            if self._job is not None:
                self._job.cancel()
            self._frames = self._frames[: self._index + 1]  # stop after the frame in flight
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        n = len(self._frames)
        job = self._job
        if job is not None:
            self._tell_compile(context, job)
            if not job.done:
                context.window_manager.progress_update(int((self._index + job.fraction) / max(n, 1) * PROGRESS_STEPS))
                return {"PASS_THROUGH"}
            self._job = None
            if job.error is not None:
                self._finish(context)
                if isinstance(job.error, bridge.engine().RenderCancelled):
                    self.report({"WARNING"}, f"Kerr: cancelled at frame {self._frames[self._index]}; rerun to resume")
                    return {"CANCELLED"}
                if isinstance(job.error, bridge.expected_errors()):
                    return _report_error(self, bake.on_frame(self._frames[self._index], job.error))
                raise job.error
            bake.key_rotation(scene, job, self._frames[self._index])
            if not getattr(self, "_precision_warned", False) and not (job.precision_choice or {}).get("safe", True):
                self._precision_warned = _report_precision(self, job)  # once per sequence
            self._baked += 1
            self._index += 1
        if self._index >= n:
            self._finish(context)
            bake.apply_sequence(scene, *self._range_fs_fe, self._camera_settings)
            self.report({"INFO"}, f"Kerr: {self._baked} frames baked, {self._skipped} already up to date")
            return self._start_stereo(context)
        frame = self._frames[self._index]
        scene.frame_set(frame)
        try:
            job = bake.prepare_sequence_frame(scene, frame, bridge.evaluated_depsgraph(context))
        except bridge.expected_errors() as exc:
            self._finish(context)
            return _report_error(self, exc)
        if isinstance(job, bake.CameraBake):
            self._camera_settings = job.camera.inp.settings
        if bake.frame_is_current(job):
            bake.key_rotation(scene, job, frame)
            self._skipped += 1
            self._index += 1
        else:
            job.session = self._session
            self._job = job
            job.start()
        return {"PASS_THROUGH"}

    def _modal_sequence(self, context, event):
        """Stored Grids: the worker thread plans, bakes grids and makes frames; this shows its progress."""
        job = self._sequence
        if event.type == "ESC" and event.value == "PRESS":
            job.cancel()  # at the next grid or frame (or inside a grid's trace); finished ones are kept
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        context.window_manager.progress_update(int(job.fraction * PROGRESS_STEPS))
        if context.workspace is not None:
            context.workspace.status_text_set(f"Kerr: {job.progress.phase}: {job.progress.line()} (Esc cancels)")
        if not job.done:
            return {"PASS_THROUGH"}
        self._sequence = None
        self._told = True  # the status text is cleared by _finish
        self._finish(context)
        fs, fe = self._range_fs_fe
        if job.error is None:
            animation.apply_plan(context.scene, job.plan)
            self.report({"INFO"}, f"Kerr: frames {fs}–{fe}: {job.progress.line()}")
            return self._start_stereo(context)
        if isinstance(job.error, bridge.engine().RenderCancelled):
            self.report({"WARNING"}, f"Kerr: frames {fs}–{fe}: cancelled ({job.progress.line()}); rerun to resume")
            return {"CANCELLED"}
        if isinstance(job.error, animation.expected_errors()):
            return _report_error(self, job.error)
        raise job.error

    def _start_stereo(self, context):
        """After the mono frames: the eyes of every frame on a worker thread, where the scene
        renders stereo (kerr_addon/stereo.py); FINISHED where there is nothing to bake."""
        try:
            job = stereo.prepare_sequence(context.scene, *self._range_fs_fe)
        except animation.expected_errors() as exc:
            return _report_error(self, exc)
        if job is None:
            return {"FINISHED"}
        if not job.pending:
            stereo.finish_sequence(context.scene, job)
            self.report({"INFO"}, f"Kerr: {job.line()}")
            return {"FINISHED"}
        self._stereo = job
        job.start()
        wm = context.window_manager
        self._timer = wm.event_timer_add(TIMER_S, window=context.window)
        wm.progress_begin(0, PROGRESS_STEPS)
        return {"PASS_THROUGH"}

    def _modal_stereo(self, context, event):
        """The eyes' pass: progress in the bar and the status text; Esc cancels (inside the trace; finished frames are kept)."""
        job = self._stereo
        if event.type == "ESC" and event.value == "PRESS":
            job.cancel()
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        context.window_manager.progress_update(int(job.fraction * PROGRESS_STEPS))
        if context.workspace is not None:
            context.workspace.status_text_set(f"Kerr: {job.line()} (Esc cancels)")
        if not job.done:
            return {"PASS_THROUGH"}
        self._stereo = None
        self._told = True  # the status text is cleared by _finish
        self._finish(context)
        if isinstance(job.error, bridge.engine().RenderCancelled):
            self.report({"WARNING"}, f"Kerr: {job.line()}: cancelled; rerun to resume")
            return {"CANCELLED"}
        if isinstance(job.error, animation.expected_errors()):
            return _report_error(self, job.error)
        stereo.finish_sequence(context.scene, job)  # a bug re-raises here
        self.report({"INFO"}, f"Kerr: {job.line()}")
        return {"FINISHED"}

    def _finish(self, context):
        super()._finish(context)
        if self._session is not None:
            self._session.clear()  # the device memory goes with the bake
            self._session = None
        context.scene.frame_set(self._original_frame)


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
    def _progress(what: str) -> sequence.Progress:
        p = sequence.Progress()
        if bpy.app.background:
            p.on_step = lambda: print(f"Kerr: {what}: {p.line()}", flush=True)
        return p

    def execute(self, context):
        try:
            scene = context.scene
            settings = bridge.bake_input(scene, bridge.evaluated_depsgraph(context)).settings
            warmup.ready_for(replace(settings, device=animation.bake_device(scene)))  # the kernels, before a launch
            text = self.step(scene)
        except animation.expected_errors() as exc:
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
        path = sequence.plan_path(bake.bake_folder(scene))
        p = sequence.bake_grids(path, self.first, None if self.last < 0 else self.last, animation.bake_device(scene),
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
        plan = sequence.load_plan(sequence.plan_path(bake.bake_folder(scene)))
        fs = plan.frames.start if self.frame_start < 0 else self.frame_start
        fe = plan.frames.stop - 1 if self.frame_end < 0 else self.frame_end
        p = sequence.bake_frames(plan, fs, fe, animation.bake_device(scene), self._progress("frames"))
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
