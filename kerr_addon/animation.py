"""Bake Animation on stored grids: the Blender side of :mod:`.sequence` (issue 10, item 7).

:func:`evaluate` reads every frame of the range through the depsgraph (``frame_set``, so
keyframes, constraints and drivers of the camera, the hole's Empty and ``Scene.kerr`` are
evaluated as a render would) into the engine's inputs, one per layer (:func:`layer_targets`).
:class:`SequenceJob` then runs the three steps of :mod:`.sequence` — plan, grids, frames — on a
worker thread (no ``bpy`` there), and :func:`apply_plan` points the world at the frames and
keys its rotation per frame. :func:`frame_from_plan` is Bake on Render's way to a frame that a
plan covers: made from the stored grids around it, so a farm that splits the frame range renders
the frames Bake Animation would have made, bit for bit.

Bake Animation uses stored grids when Sequence is "Stored Grids" and the method is the adaptive
grid (the per-pixel method has no grids: its frames are baked one by one, as are all frames with
Sequence "Every Frame").
"""

from __future__ import annotations

import os
import sys
import threading
import time
from dataclasses import dataclass, field, replace

import bpy

from . import bake, bridge, sequence, warmup


def uses_grids(bl_scene) -> bool:
    """Bake Animation makes this scene's frames from stored grids (module docstring); a moving
    camera's frames are baked one by one (frames between grids are made for cameras at rest,
    kernels/paths/schedule.py)."""
    k = bl_scene.kerr
    return k.sequence_method == "GRIDS" and k.method == "GRID" and k.camera_motion == "REST"


def expected_errors() -> tuple[type[BaseException], ...]:
    return bridge.expected_errors() + (sequence.SequenceError,)


def layer_targets(bl_scene, depsgraph=None) -> dict[str, str]:
    """The layers of a frame and the bridge target of each: the full sky alone (Full Sky mode, or
    a camera that needs it), or the camera's view and the small full sky (camera mode)."""
    if bridge.bake_targets(bl_scene, depsgraph) == ("sky",):
        return {"sky": "sequence"}
    return {"camera": "camera", "sky": "sky"}


def frame_inputs(bl_scene, frame: int, depsgraph, checked: set | None = None) -> dict[str, sequence.FrameInput]:
    """The engine's inputs of ``frame`` (``depsgraph`` evaluated at it), per layer; an expected
    error names the frame. ``checked``: settings whose memory need was checked already."""
    out = {}
    try:
        for layer, target in layer_targets(bl_scene, depsgraph).items():
            inp = bridge.bake_input(bl_scene, depsgraph, target=target)
            bridge.validate(inp)
            key = repr(inp.settings)
            if checked is None or key not in checked:
                bridge.check_memory(inp)
                if checked is not None:
                    checked.add(key)
            out[layer] = sequence.FrameInput(inp.scene, inp.settings, inp.content_hash(), inp.params, inp.placement.mapping_euler())
    except bridge.expected_errors() as exc:
        raise bake.on_frame(frame, exc) from exc
    return out


def evaluate(bl_scene, frame_start: int, frame_end: int) -> dict[int, dict[str, sequence.FrameInput]]:
    """Every frame's inputs, evaluated through the depsgraph (main thread); the current frame is
    put back afterwards."""
    if frame_end < frame_start:
        raise bridge.PlacementError(f"empty frame range {frame_start}..{frame_end}")
    original = bl_scene.frame_current
    frames, checked = {}, set()
    try:
        for f in range(frame_start, frame_end + 1):
            bl_scene.frame_set(f)
            frames[f] = frame_inputs(bl_scene, f, bridge.evaluated_depsgraph(), checked)
            if set(frames[f]) != set(frames[frame_start]):
                raise bridge.PlacementError(f"frame {f}: the camera needs a {' and '.join(frames[f])} bake here but a "
                                            f"{' and '.join(frames[frame_start])} bake on frame {frame_start}: bake "
                                            "the two ranges separately")  # fmt: skip
    finally:
        bl_scene.frame_set(original)
    return frames


def schedule_options(bl_scene) -> tuple[float | None, int | None]:
    """(error bound, frames per grid) from the panel: a frames-per-grid override replaces the bound."""
    k = bl_scene.kerr
    per_grid = int(k.sequence_frames_per_grid)
    if per_grid != 0:
        return None, per_grid  # the engine refuses a negative count with its own message
    return float(k.sequence_error_bound), None


def bake_device(bl_scene) -> str | None:
    """The scene's device for grids and frames made here (CUDA where asked for and present)."""
    device = bridge.DEVICES[bl_scene.kerr.device]
    if device is not None and device.startswith("cuda") and device not in bake._devices():
        print(f"Kerr: CUDA device {device!r} is not available: baking the sequence on the CPU", file=sys.stderr, flush=True)
        return bake.FALLBACK_DEVICE
    return device


@dataclass
class SequenceJob(bake._OnThread):
    """Plan, grids and frames of one sequence, on a worker thread (no ``bpy``)."""

    folder: str
    frames: dict
    error_bound: float | None
    frames_per_grid: int | None
    device: str | None
    progress: sequence.Progress = field(default_factory=sequence.Progress)
    plan: sequence.Plan | None = None
    error: BaseException | None = None
    done: bool = False
    compile_message: str | None = None
    _thread: threading.Thread | None = None

    @property
    def fraction(self) -> float:
        p = self.progress
        total = p.grids_total + p.frames_total
        return 0.0 if total == 0 else (p.grids_done + p.frames_done) / total

    @property
    def cancelled(self) -> bool:
        return self.progress.cancelled

    def cancel(self) -> None:
        self.progress.cancel()

    def _compiling(self, message: str) -> None:
        self.compile_message = message

    def run(self) -> None:
        session = bake.new_session()
        try:
            first = next(iter(self.frames[min(self.frames)].values())).settings
            warmup.ready_for(replace(first, device=self.device), lambda: self.cancelled, self._compiling)
            p = self.progress
            self.plan = sequence.write_plan(self.folder, self.frames, self.error_bound, self.frames_per_grid, p, session)
            p.frames_total = len(self.plan.frames) * len(self.plan.layers)
            sequence.bake_grids(self.plan, device=self.device, progress=p)
            sequence.bake_frames(self.plan, device=self.device, progress=p, session=session)
            p.phase = "done"
        except BaseException as exc:  # noqa: BLE001 - handed to the main thread, re-raised or reported there
            self.error = exc
        finally:
            session.clear()
            self.done = True


def prepare(bl_scene, frame_start: int, frame_end: int) -> SequenceJob:
    """Main thread: the bake folder (an unsaved file's '//' folder is refused), every frame
    evaluated; raises the expected errors naming the frame."""
    if bl_scene.kerr.method != "GRID":
        raise bridge.PlacementError("stored-grid sequences need the Adaptive Grid method (Per Pixel bakes every frame: "
                                    "Sequence 'Every Frame')")  # fmt: skip
    try:
        folder = bake.bake_folder(bl_scene)
    except bridge.PathError as exc:
        raise bridge.PathError(f"frames {frame_start}–{frame_end}: {exc}") from None
    frames = evaluate(bl_scene, frame_start, frame_end)
    bake.check_writable(folder)
    bake.sweep_temporaries(folder)
    sequence.sweep(folder)  # the grids and the plan of a killed bake
    bound, per_grid = schedule_options(bl_scene)
    return SequenceJob(folder, frames, bound, per_grid, bake_device(bl_scene))


def plan(bl_scene, frame_start: int, frame_end: int, progress: sequence.Progress | None = None) -> sequence.Plan:
    """A farm job's first step: every frame evaluated, the engine's grid schedule written to
    <bake folder>/kerr_sequence.json (:func:`.sequence.write_plan`). Main thread."""
    job = prepare(bl_scene, frame_start, frame_end)
    return sequence.write_plan(job.folder, job.frames, job.error_bound, job.frames_per_grid, progress)


def apply_plan(bl_scene, plan: sequence.Plan, frames=None) -> None:
    """Show the plan's frames in the world (camera mode: camera rays see the camera layer) and key
    the world's rotation for ``frames`` (None: all of the plan's)."""
    camera = plan.input(plan.frames.start, "camera").settings if "camera" in plan.layers else None
    bake.apply_sequence(bl_scene, plan.frames.start, plan.frames.stop - 1, camera)
    for f in plan.frames if frames is None else frames:
        bake.key_mapping(bl_scene, plan.data["frames"][str(f)]["sky"]["mapping"], f)


def bake_animation(bl_scene, frame_start: int, frame_end: int) -> SequenceJob:
    """Bake the range on stored grids and show it (synchronous; background mode prints progress
    lines and Ctrl-C cancels, keeping every finished grid and frame for the next run)."""
    job = prepare(bl_scene, frame_start, frame_end)
    label = f"frames {frame_start}–{frame_end}"
    if not bpy.app.background:
        job.run()
    else:
        print(f"Kerr: {label}: planning grids (error bound {job.error_bound}, frames per grid {job.frames_per_grid}) "
              f"in {job.folder}", flush=True)  # fmt: skip
        last = time.perf_counter()
        with bake.sigint_cancels(job):
            job.start()
            while not job.done:
                job.join(0.1)
                if time.perf_counter() - last >= bake.PROGRESS_S and not job.done:
                    last = time.perf_counter()
                    print(f"Kerr: {label}: {job.progress.phase}: {job.progress.line()}", flush=True)
            job.join()
        state = "cancelled, finished grids and frames are kept" if job.cancelled else "done" if job.error is None else "failed"
        print(f"Kerr: {label}: {state}: {job.progress.line()}, {job.progress.rays} rays", flush=True)
    job.raise_error()
    apply_plan(bl_scene, job.plan)
    return job


def frame_from_plan(bl_scene, frame: int, depsgraph=None, session=None) -> sequence.Progress | None:
    """Bake on Render: make ``frame`` from the stored grids of the bake folder's plan, where the
    plan covers the frame with the scene as it is now (else None: the frame is baked exactly)."""
    if not uses_grids(bl_scene):
        return None
    path = sequence.plan_path(bake.bake_folder(bl_scene))
    if not os.path.isfile(path):
        return None
    try:
        plan = sequence.load_plan(path)
    except sequence.SequenceError as exc:
        print(f"Kerr: frame {frame}: {exc}; baking the frame exactly", file=sys.stderr, flush=True)
        return None
    if not plan.covers(frame):
        return None
    now = frame_inputs(bl_scene, frame, depsgraph)
    if set(now) != set(plan.layers) or any(now[layer].content_hash != plan.frame_hash(frame, layer) for layer in now):
        print(f"Kerr: frame {frame}: the scene differs from the plan {path}; baking the frame exactly", file=sys.stderr, flush=True)
        return None
    warmup.ready_for(replace(now[plan.layers[0]].settings, device=bake_device(bl_scene)))
    progress = sequence.bake_frames(plan, frame, frame, device=bake_device(bl_scene), session=session)
    apply_plan(bl_scene, plan, frames=[frame])
    return progress
