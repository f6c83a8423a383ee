"""A render farm's job for a stored-grid sequence: an Open Job Description bundle (docs/FARM.md).

The job is the three farm steps of docs/ADDON.md ("Sequences on stored grids"), run by the
workers' own Blender with the extension installed, each step a ``blender -b`` command line that
calls the add-on's operators:

1. ``PlanAndGrids`` (one task, on a GPU host): ``kerr.sequence_plan`` writes the grid schedule,
   ``kerr.sequence_bake_grids`` traces every grid. With ``grid_tasks`` > 1 the grids are their
   own step (``Grids``: task i of N bakes its share, ``kerr.farm_grids``) after a ``Plan`` step.
2. ``Frames``: ``kerr.sequence_bake_frames`` over chunks of frames, after step 1.
3. ``Render``: ``blender -b FILE -o OUT -s A -e B -a`` over chunks of frames, after step 2, with
   Bake on Render on, so each frame's sky is the one step 2 made (or, if it is missing, made now
   from the stored grids).

Every path is relative to the job's shared storage (the job parameter ``SharedDir``, of type
PATH, so that a farm's path mapping moves it): the .blend, its bake folder (blend-relative) and
the render output. Names are deterministic (the plan's ``kerr_grids/kerr_grid_<key>.npz``,
``kerr_sky_####.exr``, the render output's ``####``), and every step resumes: a grid stored under
its key and a frame whose header has its content hash are kept, so a rerun task does only what is
missing.

This module is plain Python (no ``bpy``): :class:`FarmJob` is the exported job,
:func:`job_template` its OpenJD template (specification 2023-09, no extensions),
:func:`write_bundle` the files. :mod:`.scene` reads a Blender scene into a :class:`FarmJob` and
holds the operators; ``python -m kerr_addon.farm export FILE.blend DIR`` is the command line.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass

SPEC = "jobtemplate-2023-09"
TEMPLATE_NAME = "template.yaml"
PARAMETERS_NAME = "parameters.yaml"
TEMPLATES = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "farm_templates")
FLAMENCO_JOB_TYPE = "kerr_sequence.js"  # Flamenco's custom job type (docs/FARM.md), copied into the bundle
DEVICES = ("AUTO", "CPU", "CUDA")  # the add-on's Device values (Scene.kerr.device)
GRID_DEVICES = ("CUDA", "CPU")
NAME_MAX = 128  # characters of an OpenJD job name
PYTHON_EXIT = ["--python-exit-code", "1"]  # a Python error in a step fails its task (Blender exits 0 otherwise)


class FarmError(ValueError):
    """The scene or the options cannot make a farm job (the message says what to change)."""


@dataclass(frozen=True)
class FarmJob:
    """What a farm job needs to know of a shot. Paths are relative to the shared storage, with '/'."""

    name: str
    blend: str  # the .blend file
    output: str  # the render output, Blender's '#' frame-number syntax
    frame_start: int
    frame_end: int
    frames_per_task: int = 10  # frames of sky EXRs per Frames task
    renders_per_task: int = 5  # frames per Render task
    grid_device: str = "CUDA"  # where step 1 traces: CUDA (a GPU host is required) or CPU (none is)
    frame_device: str = "AUTO"  # where frames are made: AUTO picks CUDA where the worker has one
    grid_tasks: int = 1  # 1: the grids in the step-1 task; N > 1: a Grids step of N tasks

    def check(self) -> None:
        if self.frame_end < self.frame_start:
            raise FarmError(f"empty frame range {self.frame_start}–{self.frame_end}")
        for name in ("frames_per_task", "renders_per_task", "grid_tasks"):
            if int(getattr(self, name)) < 1:
                raise FarmError(f"{name.replace('_', ' ')} must be at least 1, got {getattr(self, name)}")
        if self.grid_device not in GRID_DEVICES:
            raise FarmError(f"grid device must be one of {', '.join(GRID_DEVICES)}, got {self.grid_device!r}")
        if self.frame_device not in DEVICES:
            raise FarmError(f"frame device must be one of {', '.join(DEVICES)}, got {self.frame_device!r}")
        for label, path in (("the .blend", self.blend), ("the render output", self.output)):
            if not path or os.path.isabs(path) or path.replace("\\", "/").split("/")[0] == "..":
                raise FarmError(f"{label} ({path!r}) must be a path inside the shared storage, relative to it")


def chunks(first: int, last: int, size: int) -> list[tuple[int, int]]:
    """Consecutive (first, last) frame ranges of at most ``size`` frames covering first..last."""
    return [(a, min(a + size - 1, last)) for a in range(first, last + 1, size)]


# ---------------------------------------------------------------------------------------------
# The commands each step runs (the same for OpenJD, Flamenco and OpenCue: docs/FARM.md)


def blend_arg() -> str:
    return "{{Param.SharedDir}}/{{Param.BlendFile}}"


def python_expr(*statements: str) -> list[str]:
    return PYTHON_EXIT + ["--python-expr", "; ".join(("import bpy",) + statements)]


def plan_args(job: FarmJob, with_grids: bool) -> list[str]:
    steps = [f"bpy.ops.kerr.farm_device(device='{job.grid_device}')", "bpy.ops.kerr.sequence_plan()"]
    if with_grids:
        steps.append("bpy.ops.kerr.sequence_bake_grids()")
    return ["-b", blend_arg()] + python_expr(*steps)


def grids_args(job: FarmJob, task: str) -> list[str]:
    return ["-b", blend_arg()] + python_expr(f"bpy.ops.kerr.farm_device(device='{job.grid_device}')",
                                             f"bpy.ops.kerr.farm_grids(task={task}, tasks={job.grid_tasks})")  # fmt: skip


def frames_args(device: str, first: str, last: str) -> list[str]:
    return ["-b", blend_arg()] + python_expr(f"bpy.ops.kerr.farm_device(device='{device}')",
                                             f"bpy.ops.kerr.sequence_bake_frames(frame_start={first}, frame_end={last})")  # fmt: skip


def render_args(device: str, output: str, first: str, last: str) -> list[str]:
    """Blender's own animation render of frames first..last; Bake on Render takes each frame's sky
    from the bake folder (made by the Frames step: reused, nothing traced)."""
    on = python_expr(f"bpy.ops.kerr.farm_device(device='{device}')", "bpy.context.scene.kerr.bake_on_render = True")
    return ["-b", blend_arg()] + on + ["-o", output, "-s", first, "-e", last, "-a"]


# ---------------------------------------------------------------------------------------------
# The OpenJD template


def _chunk_space(ranges: list[tuple[int, int]]) -> dict:
    """Task parameters First and Last, taken pairwise: one task per chunk of frames."""
    return {"taskParameterDefinitions": [{"name": "First", "type": "INT", "range": [a for a, _ in ranges]},
                                         {"name": "Last", "type": "INT", "range": [b for _, b in ranges]}],
            "combination": "(First, Last)"}  # fmt: skip


def _step(name: str, args: list[str], description: str, after: str | None = None, space: dict | None = None,
          gpu: bool = False) -> dict:  # fmt: skip
    step = {"name": name, "description": description}
    if after is not None:
        step["dependencies"] = [{"dependsOn": after}]
    if space is not None:
        step["parameterSpace"] = space
    if gpu:  # OpenJD's standard amount capability: at least one GPU on the worker
        step["hostRequirements"] = {"amounts": [{"name": "amount.worker.gpu", "min": 1}]}
    step["script"] = {"actions": {"onRun": {"command": "blender", "args": args}}}
    return step


def job_template(job: FarmJob) -> dict:
    """The job's OpenJD template (a dict; :func:`to_yaml` writes it)."""
    job.check()
    gpu = job.grid_device == "CUDA"
    where = "on a GPU host (amount.worker.gpu >= 1)" if gpu else "on the CPU (exported for a farm without GPUs: no GPU required)"
    params = [
        {"name": "SharedDir", "type": "PATH", "objectType": "DIRECTORY", "dataFlow": "INOUT",
         "description": "The job's shared storage: holds the .blend, its bake folder and the render output"},
        {"name": "BlendFile", "type": "STRING", "default": job.blend, "description": "The .blend, relative to SharedDir"},
        {"name": "RenderOutput", "type": "STRING", "default": job.output,
         "description": "Render output relative to SharedDir; '#' is the frame number"},
        {"name": "FrameDevice", "type": "STRING", "default": job.frame_device, "allowedValues": list(DEVICES),
         "description": "Where sky frames are made and, for a missing one, baked (AUTO: CUDA where the worker has it)"},
    ]  # fmt: skip
    frames = chunks(job.frame_start, job.frame_end, job.frames_per_task)
    renders = chunks(job.frame_start, job.frame_end, job.renders_per_task)
    steps = []
    if job.grid_tasks == 1:
        steps.append(_step("PlanAndGrids", plan_args(job, True), f"Grid schedule and every grid, {where}", gpu=gpu))
    else:
        steps.append(_step("Plan", plan_args(job, False), f"Grid schedule (its span tests trace grids), {where}", gpu=gpu))
        space = {"taskParameterDefinitions": [{"name": "GridTask", "type": "INT", "range": f"0-{job.grid_tasks - 1}"}]}
        steps.append(_step("Grids", grids_args(job, "{{Task.Param.GridTask}}"),
                           f"Task i of {job.grid_tasks} traces its share of the plan's grids, {where}", "Plan", space, gpu))  # fmt: skip
    first, last = "{{Task.Param.First}}", "{{Task.Param.Last}}"
    steps.append(_step("Frames", frames_args("{{Param.FrameDevice}}", first, last),
                       "Sky EXRs made from the stored grids around each frame", steps[-1]["name"], _chunk_space(frames)))  # fmt: skip
    out = "{{Param.SharedDir}}/{{Param.RenderOutput}}"
    steps.append(_step("Render", render_args("{{Param.FrameDevice}}", out, first, last),
                       "Blender renders the frames; each frame's sky is the Frames step's EXR", "Frames", _chunk_space(renders)))  # fmt: skip
    return {"specificationVersion": SPEC, "name": job.name[:NAME_MAX], "parameterDefinitions": params, "steps": steps}


def parameter_values(job: FarmJob, shared_dir: str) -> dict:
    """Values for ``openjd run TEMPLATE -p file://parameters.yaml`` (a farm's submitter maps SharedDir)."""
    return {"SharedDir": os.path.abspath(shared_dir), "BlendFile": job.blend, "RenderOutput": job.output,
            "FrameDevice": job.frame_device}  # fmt: skip


def write_bundle(directory: str, job: FarmJob, shared_dir: str) -> list[str]:
    """Write the job bundle into ``directory``: template.yaml, parameters.yaml and Flamenco's job
    type; returns the paths. Each file is written whole or not at all (an earlier bundle stays)."""
    template = job_template(job)
    os.makedirs(directory, exist_ok=True)
    written = []
    for name, data in ((TEMPLATE_NAME, template), (PARAMETERS_NAME, parameter_values(job, shared_dir))):
        written.append(_write_text(os.path.join(directory, name), to_yaml(data)))
    with open(os.path.join(TEMPLATES, FLAMENCO_JOB_TYPE), encoding="utf-8") as f:
        written.append(_write_text(os.path.join(directory, FLAMENCO_JOB_TYPE), f.read()))
    return written


def _write_text(path: str, text: str) -> str:
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w", encoding="utf-8", newline="\n") as f:
        f.write(text)
    os.replace(tmp, path)
    return path


# ---------------------------------------------------------------------------------------------
# YAML without PyYAML (Blender's Python has none): block mappings and lists, JSON scalars


def to_yaml(data, indent: int = 0) -> str:
    """YAML 1.2 for dicts, lists and scalars; strings are written as JSON strings (a YAML
    double-quoted scalar), lists of numbers in flow style."""
    return "".join(_yaml_lines(data, indent))


def _scalar(v) -> str:
    if isinstance(v, bool) or v is None or isinstance(v, (int, float, str)):
        return json.dumps(v)
    raise TypeError(f"no YAML for {type(v).__name__}")


def _yaml_lines(data, indent: int):
    pad = " " * indent
    if isinstance(data, dict):
        for key, value in data.items():
            if isinstance(value, (dict, list)) and value and not _flat(value):
                yield f"{pad}{key}:\n"
                yield from _yaml_lines(value, indent + 2)
            else:
                yield f"{pad}{key}: {_flow(value)}\n"
    elif isinstance(data, list):
        for item in data:
            if isinstance(item, (dict, list)) and item and not _flat(item):
                lines = list(_yaml_lines(item, indent + 2))
                yield f"{pad}- {lines[0][indent + 2:]}"
                yield from lines[1:]
            else:
                yield f"{pad}- {_flow(item)}\n"
    else:
        yield f"{pad}{_scalar(data)}\n"


def _flat(value) -> bool:
    """Numbers go on one line; strings (commands, their arguments) one per line."""
    return isinstance(value, list) and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value)


def _flow(value) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(_scalar(x) for x in value) + "]"
    if isinstance(value, dict):
        return "{}"
    return _scalar(value)


__all__ = ["FarmError", "FarmJob", "chunks", "job_template", "parameter_values", "to_yaml", "write_bundle"]
