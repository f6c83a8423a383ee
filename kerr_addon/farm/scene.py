"""The Blender side of the farm job: a scene read into a :class:`~kerr_addon.farm.FarmJob`, the
"Export Farm Job" operator (Render menu) and the two small operators the job's tasks call besides
the sequence steps (``kerr.farm_device``, ``kerr.farm_grids``)."""

from __future__ import annotations

import os

import bpy
from bpy.props import EnumProperty, IntProperty, StringProperty

from .. import animation, bake, bridge
from ..engine import api
from . import DEVICES, GRID_DEVICES, FarmError, FarmJob, write_bundle


def _inside(path: str, root: str) -> bool:
    try:
        return os.path.commonpath([os.path.realpath(path), os.path.realpath(root)]) == os.path.realpath(root)
    except ValueError:  # another drive
        return False


def _relative(path: str, root: str) -> str:
    return os.path.relpath(path, root).replace(os.sep, "/")


def _shared_path(bl_scene, value: str, what: str, shared: str) -> str:
    """A path property resolved and checked to lie in the shared storage (a worker sees nothing else)."""
    path = bridge.resolve_path(value, what)
    if not _inside(path, shared):
        raise FarmError(f"{what} {path} is outside the job's shared storage {shared}: move it there and make it "
                        "relative to the .blend file (//…)")  # fmt: skip
    if not value.startswith("//"):
        raise FarmError(f"{what} '{value}' is an absolute path: make it relative to the .blend file (//…) so that "
                        "workers with another mount point find it")  # fmt: skip
    return path


def job_from_scene(bl_scene, blend_path: str, shared_dir: str | None = None, **options) -> FarmJob:
    """The farm job of the scene of the saved file ``blend_path``; ``shared_dir``: the shared
    storage's root (default: the .blend's folder). Raises FarmError (or the add-on's expected
    errors) with what to change."""
    if not blend_path:
        raise FarmError("the file is not saved: save it on the farm's shared storage first")
    blend_path = os.path.abspath(blend_path)
    shared = os.path.abspath(shared_dir or os.path.dirname(blend_path))
    if not _inside(blend_path, shared):
        raise FarmError(f"the .blend {blend_path} is outside the shared storage {shared}")
    k = bl_scene.kerr
    if k.black_hole is None:
        raise FarmError("no black hole: Add Black Hole first")
    if not animation.uses_grids(bl_scene):
        raise FarmError("a farm job needs Sequence 'Stored Grids' with the Adaptive Grid method (its steps are plan, "
                        "grids, frames); with 'Every Frame', render the file with Bake on Render on instead")  # fmt: skip
    _shared_path(bl_scene, k.bake_folder or "//kerr_bake/", "Bake Folder", shared)
    if k.sky_source == "IMAGE" and k.sky_image:
        _shared_path(bl_scene, k.sky_image, "Sky Image", shared)
    if k.disk_enabled and k.disk_texture and (k.disk_model == "TEXTURE" or k.disk_emission_map):
        _shared_path(bl_scene, k.disk_texture, "Disk Texture", shared)
    stem = os.path.splitext(os.path.basename(blend_path))[0]
    output = options.pop("output", None)
    if output is None:
        out = bl_scene.render.filepath
        output = f"render/{stem}_####"
        if out.startswith("//") and _inside(bridge.resolve_path(out, "Output"), shared):
            output = _relative(bridge.resolve_path(out, "Output"), shared)
            if "#" not in os.path.basename(output):
                output += "####"
    job = FarmJob(name=f"Kerr {stem} frames {bl_scene.frame_start}-{bl_scene.frame_end}", blend=_relative(blend_path, shared),
                  output=output, frame_start=bl_scene.frame_start, frame_end=bl_scene.frame_end, **options)  # fmt: skip
    job.check()
    return job


LABELS = {"AUTO": ("Auto", "CUDA where the worker has it, else the CPU"), "CPU": ("CPU", "The CPU"),
          "CUDA": ("CUDA", "The first CUDA device; a worker without one fails the task")}


def _enum(values):
    return [(v, *LABELS[v]) for v in values]


class KERR_OT_export_farm_job(bpy.types.Operator):
    """Write an Open Job Description bundle (template and parameter values) that bakes this scene's stored-grid
    sequence on a farm and renders it: plan and grids on a GPU host, sky frames and renders in chunks"""

    bl_idname = "kerr.export_farm_job"
    bl_label = "Export Farm Job"
    bl_options = {"REGISTER"}

    directory: StringProperty(name="Bundle Folder", description="Folder the job bundle is written to", subtype="DIR_PATH")
    shared_dir: StringProperty(name="Shared Storage", description="The farm's shared storage holding the .blend "
                               "(empty: the .blend's folder)", subtype="DIR_PATH")  # fmt: skip
    frames_per_task: IntProperty(name="Frames per Task", description="Sky frames made per Frames task", default=10, min=1)
    renders_per_task: IntProperty(name="Renders per Task", description="Frames rendered per Render task", default=5, min=1)
    grid_tasks: IntProperty(name="Grid Tasks", description="1: one task plans and traces every grid; N: a Grids step of "
                            "N tasks after the plan", default=1, min=1)  # fmt: skip
    grid_device: EnumProperty(name="Grid Device", description="CUDA: the grid step requires a GPU host and fails on a "
                              "worker without CUDA; CPU: no GPU required (slow)", items=_enum(GRID_DEVICES), default="CUDA")  # fmt: skip
    frame_device: EnumProperty(name="Frame Device", description="Where sky frames are made (Auto: CUDA where the worker has it)",
                               items=_enum(DEVICES), default="AUTO")  # fmt: skip

    def invoke(self, context, _event):
        if not self.directory and bpy.data.filepath:
            self.directory = os.path.join(os.path.dirname(bpy.data.filepath), "farm_job") + os.sep
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        try:
            if bpy.data.is_dirty and bpy.data.filepath:
                raise FarmError("the file has unsaved changes: save it first (the farm renders the saved file)")
            if not self.directory:
                raise FarmError("choose a folder for the job bundle")
            options = {name: getattr(self, name) for name in ("frames_per_task", "renders_per_task", "grid_tasks", "grid_device", "frame_device")}
            shared = bpy.path.abspath(self.shared_dir) if self.shared_dir else None
            job = job_from_scene(context.scene, bpy.data.filepath, shared, **options)
            files = write_bundle(bpy.path.abspath(self.directory), job, shared or os.path.dirname(bpy.data.filepath))
        except (FarmError, OSError) + bridge.expected_errors() as exc:
            self.report({"ERROR"}, f"Kerr: {bridge.describe_error(exc)}")
            return {"CANCELLED"}
        self.report({"INFO"}, f"Kerr: farm job for frames {job.frame_start}–{job.frame_end} written to {os.path.dirname(files[0])}")
        return {"FINISHED"}


class KERR_OT_farm_device(bpy.types.Operator):
    """Farm task: bake on this device (CUDA refuses a worker without a CUDA device instead of falling back to the CPU)"""

    bl_idname = "kerr.farm_device"
    bl_label = "Farm Task Device"
    bl_options = {"REGISTER"}

    device: EnumProperty(name="Device", description="The task's device", items=_enum(DEVICES), default="AUTO")

    def execute(self, context):
        if self.device == "CUDA":
            found = api().available_devices()
            if not any(d.startswith("cuda") for d in found):
                self.report({"ERROR"}, f"Kerr: this farm task needs a CUDA device and this worker has {', '.join(found)}: "
                            "run it on a GPU host, or export the job with Grid Device CPU")  # fmt: skip
                return {"CANCELLED"}
        context.scene.kerr.device = self.device
        return {"FINISHED"}


class KERR_OT_farm_grids(bpy.types.Operator):
    """Farm task: bake task i of N's share of the sequence plan's grids (consecutive grids; none if N exceeds them)"""

    bl_idname = "kerr.farm_grids"
    bl_label = "Bake Farm Task's Grids"
    bl_options = {"REGISTER"}

    task: IntProperty(name="Task", description="This task's index, from 0", default=0, min=0)
    tasks: IntProperty(name="Tasks", description="How many tasks share the grids", default=1, min=1)

    def execute(self, context):
        if self.task >= self.tasks:
            self.report({"ERROR"}, f"Kerr: task {self.task} of {self.tasks}: the index must be below the count")
            return {"CANCELLED"}
        try:
            n = len(api().load_plan(api().plan_path(bake.bake_folder(context.scene))).grids)
        except bridge.expected_errors() as exc:
            self.report({"ERROR"}, f"Kerr: {bridge.describe_error(exc)}")
            return {"CANCELLED"}
        first, last = self.task * n // self.tasks, (self.task + 1) * n // self.tasks - 1
        if last < first:
            self.report({"INFO"}, f"Kerr: task {self.task} of {self.tasks}: no grid (the plan has {n})")
            return {"FINISHED"}
        return bpy.ops.kerr.sequence_bake_grids(first=first, last=last)


CLASSES = (KERR_OT_export_farm_job, KERR_OT_farm_device, KERR_OT_farm_grids)


def menu_render(self, _context):
    self.layout.separator()
    self.layout.operator(KERR_OT_export_farm_job.bl_idname, icon="NETWORK_DRIVE")


def register() -> None:
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.TOPBAR_MT_render.append(menu_render)


def unregister() -> None:
    bpy.types.TOPBAR_MT_render.remove(menu_render)
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
