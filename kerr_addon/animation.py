"""Bake Animation on stored grids: Blender's frames as the inputs of the engine's sequence steps.

:func:`evaluate` reads every frame of the range through the depsgraph (``frame_set``, so
keyframes, constraints and drivers of the camera, the hole's Empty and ``Scene.kerr`` are
evaluated as a render would) into the engine's frame inputs, one per layer (:func:`layer_targets`).
:class:`SequenceJob` then runs the engine's three steps (kernels/paths/plan.py: plan, grids,
frames, in the bake folder) on a worker thread, and :func:`apply_plan` points the world at the
frames and keys its rotation per frame. :func:`frame_from_plan` is Bake on Render's way to a
frame that a plan covers: made from the stored grids around it, so a farm that splits the frame
range renders the frames Bake Animation would have made, bit for bit.

Bake Animation uses stored grids when Sequence is "Stored Grids" and the method is the adaptive
grid (the per-pixel method has no grids: its frames are baked one by one, as are all frames with
Sequence "Every Frame"). Sequence "Auto" (the default) bakes every frame exactly unless the engine's
measurements (kernels/paths/choose.py) predict stored grids cheaper for this device, layer size,
precision and spacing: :func:`sequence_choice` decides from the current frame's layers first and
evaluates every frame only where the measurements leave stored grids in the running (a camera that
turns or zooms, or moves, then still gets exact frames); the panel shows the choice and its reason
(:func:`panel_choice`), Bake Animation reports it.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass, field, replace

from . import bake, bridge, warmup, world
from .engine import api
from .jobs import MAPPING_KEY, PARAMS_KEY, Job, on_frame, run_sync


def uses_grids(bl_scene) -> bool:
    """Bake on Render may make this scene's frames from a stored-grid plan (module docstring):
    Sequence "Stored Grids", or "Auto" where the measurements pick stored grids; a moving
    camera's frames are baked one by one (frames between grids are made for cameras at rest,
    kernels/paths/schedule.py)."""
    k = bl_scene.kerr
    if k.method != "GRID" or k.camera_motion != "REST":
        return False
    if k.sequence_method == "AUTO":
        return panel_choice(bl_scene).grids
    return k.sequence_method == "GRIDS"


def _exact(reason: str, source: str = "auto"):
    return api().SequenceChoice("exact", source, reason)


def _quick_choice(bl_scene, frame_start: int, frame_end: int, depsgraph=None):
    """The choice as far as the scene's settings and the current frame's layers decide it: a
    SequenceChoice, whose ``grids`` means only that stored grids are not ruled out yet."""
    k = bl_scene.kerr
    if k.sequence_method == "EXACT":
        return _exact("asked for", "explicit")
    if k.method != "GRID":
        return _exact("the per-pixel method has no grids to interpolate", "auto" if k.sequence_method == "AUTO" else "explicit")
    if k.camera_motion != "REST":
        return _exact("a moving camera: frames between grids are made for cameras at rest (docs/MOTION.md)",
                      "auto" if k.sequence_method == "AUTO" else "explicit")  # fmt: skip
    bound, per_grid = schedule_options(bl_scene)
    if k.sequence_method == "GRIDS":
        return api().SequenceChoice("grids", "explicit", "asked for", error_bound=bound, frames_per_grid=per_grid)
    n = frame_end - frame_start + 1
    if n <= 2:
        return _exact(f"{n} frame{'s' if n != 1 else ''}: no frame lies between grids")
    device = bake_device(bl_scene, say=False)
    choice = None
    for layer, target in layer_targets(bl_scene, depsgraph).items():
        inp = bridge.bake_input(bl_scene, depsgraph, target=target)
        bridge.check(inp)
        c = api().choose_measured(replace(inp.checked[0], device=device), n, bound, per_grid)
        if not c.grids:
            return replace(c, reason=f"{layer} layer: {c.reason}")
        choice = c
    return choice


def sequence_choice(bl_scene, frame_start: int, frame_end: int, frames: dict | None = None):
    """How Bake Animation makes frames ``frame_start..frame_end`` (module docstring) and the
    frames' inputs where they were evaluated to decide (else None): (SequenceChoice, frames).
    Main thread; raises the expected errors naming the frame."""
    choice = _quick_choice(bl_scene, frame_start, frame_end)
    if not choice.grids or choice.source == "explicit":
        return choice, frames
    frames = evaluate(bl_scene, frame_start, frame_end) if frames is None else frames
    order = sorted(frames)
    device = bake_device(bl_scene, say=False)
    for layer in frames[order[0]]:
        inputs = [frames[f][layer] for f in order]
        settings = [replace(x.settings, device=device) for x in inputs]
        c = api().choose_sequence([x.scene for x in inputs], settings, "auto", choice.error_bound, choice.frames_per_grid)
        if not c.grids:
            return replace(c, reason=f"{layer} layer: {c.reason}"), frames
        choice = c
    return choice, frames


_panel_cache: dict = {}


def panel_choice(bl_scene):
    """The Sequence choice the panel shows (the current frame's layers; cached by the settings it
    reads), or None where the scene cannot be baked as it is."""
    k = bl_scene.kerr
    try:
        key = (k.sequence_method, k.method, k.camera_motion, k.device, k.precision, k.samples, k.bake_mode, k.bake_width,
               k.bake_height, k.sky_width, k.sky_height, k.camera_margin, bl_scene.frame_start, bl_scene.frame_end,
               float(k.sequence_error_bound), int(k.sequence_frames_per_grid), bl_scene.render.resolution_x,
               bl_scene.render.resolution_y, bl_scene.render.resolution_percentage)  # fmt: skip
    except AttributeError:
        key = None
    if key is not None and key in _panel_cache:
        return _panel_cache[key]
    try:
        choice = _quick_choice(bl_scene, bl_scene.frame_start, bl_scene.frame_end)
    except Exception:  # noqa: BLE001 - a scene that cannot be baked as it is: the bake reports why
        choice = None
    if key is not None:
        _panel_cache.clear()
        _panel_cache[key] = choice
    return choice


def layer_targets(bl_scene, depsgraph=None) -> dict[str, str]:
    """The layers of a frame and the bridge target of each: the full sky alone (Full Sky mode, or
    a camera that needs it), or the camera's view and the small full sky (camera mode)."""
    if bridge.bake_targets(bl_scene, depsgraph) == ("sky",):
        return {"sky": "sequence"}
    return {"camera": "camera", "sky": "sky"}


def frame_inputs(bl_scene, frame: int, depsgraph, checked: set | None = None) -> dict:
    """The engine's inputs of ``frame`` (``depsgraph`` evaluated at it), per layer; an expected
    error names the frame. ``checked``: settings whose memory need was checked already."""
    out = {}
    try:
        for layer, target in layer_targets(bl_scene, depsgraph).items():
            inp = bridge.bake_input(bl_scene, depsgraph, target=target)
            bridge.check(inp)
            key = repr(inp.settings)
            if checked is None or key not in checked:
                bridge.check_memory(inp)
                if checked is not None:
                    checked.add(key)
            header = {PARAMS_KEY: inp.params, MAPPING_KEY: list(inp.placement.mapping_euler())}
            out[layer] = api().FrameInput(inp.scene, inp.settings, inp.content_hash(), header)
    except bridge.expected_errors() as exc:
        raise on_frame(frame, exc) from exc
    return out


def evaluate(bl_scene, frame_start: int, frame_end: int) -> dict[int, dict]:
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


def bake_device(bl_scene, say: bool = True) -> str | None:
    """The scene's device for grids and frames made here (CUDA where asked for and present, else
    the CPU, said on stderr unless ``say`` is False)."""
    device = bridge.DEVICES[bl_scene.kerr.device]
    variant, why = api().fallback_variant(device, "float32")
    if why is not None:
        if say:
            print(f"Kerr: {why}: baking the sequence on the CPU", file=sys.stderr, flush=True)
        return variant.device
    return device


@dataclass(kw_only=True)
class SequenceJob(Job):
    """Plan, grids and frames of one sequence, on a worker thread (no ``bpy``); a CUDA failure
    runs the rest on the CPU (the finished grids and frames are kept)."""

    folder: str
    frames: dict
    error_bound: float | None
    frames_per_grid: int | None
    device: str | None
    steps: object = field(default_factory=lambda: api().Progress())  # the engine's counts of grids and frames, its cancel
    plan: object = None  # kernels.api.Plan, once written

    @property
    def label(self) -> str:
        return f"frames {min(self.frames)}–{max(self.frames)}"

    def settings(self):
        return replace(next(iter(self.frames[min(self.frames)].values())).settings, device=self.device)

    def use_device(self, device: str) -> None:
        self.device = device

    def name(self) -> str:
        return self.label

    def cancel(self) -> None:
        super().cancel()
        self.steps.cancel()  # at the next grid or frame (or inside a grid's trace); finished ones are kept

    def poll(self) -> None:
        p = self.steps
        total = p.grids_total + p.frames_total
        self.fraction = 0.0 if total == 0 else (p.grids_done + p.frames_done) / total

    def work(self) -> None:
        k = api()
        session = k.Session()
        try:
            self.wait_for_kernels(self.settings())
            p = self.steps
            frames = {f: {layer: replace(inp, settings=replace(inp.settings, device=self.device)) for layer, inp in v.items()}
                      for f, v in self.frames.items()}  # the schedule too runs where the job does (in no hash)  # fmt: skip
            self.plan = k.write_plan(self.folder, frames, self.error_bound, self.frames_per_grid, p, session)
            p.frames_total = len(self.plan.frames) * len(self.plan.layers)
            k.bake_grids(self.plan, device=self.device, progress=p)
            k.bake_frames(self.plan, device=self.device, progress=p, session=session)
            p.phase = "done"
        finally:
            session.clear()

    def line(self) -> str:
        return self.steps.line()

    def begin_line(self) -> str:
        return f"planning grids (error bound {self.error_bound}, frames per grid {self.frames_per_grid}) in {self.folder}"

    def progress_line(self, elapsed: float) -> str:
        return f"{self.steps.phase}: {self.steps.line()}"

    def end_line(self) -> str:
        state = "cancelled, finished grids and frames are kept" if self.cancelled else "done" if self.error is None else "failed"
        return f"{state}: {self.steps.line()}, {self.steps.rays} rays"

    def finish(self, bl_scene) -> None:
        apply_plan(bl_scene, self.plan)


def prepare(bl_scene, frame_start: int, frame_end: int, frames: dict | None = None) -> SequenceJob:
    """Main thread: the bake folder (an unsaved file's '//' folder is refused), every frame
    evaluated (``frames``: evaluated already); raises the expected errors naming the frame."""
    if bl_scene.kerr.method != "GRID":
        raise bridge.PlacementError("stored-grid sequences need the Adaptive Grid method (Per Pixel bakes every frame: "
                                    "Sequence 'Every Frame')")  # fmt: skip
    try:
        folder = bake.bake_folder(bl_scene)
    except bridge.PathError as exc:
        raise bridge.PathError(f"frames {frame_start}–{frame_end}: {exc}") from None
    frames = evaluate(bl_scene, frame_start, frame_end) if frames is None else frames
    bake.check_writable(folder)
    bake.sweep_temporaries(folder)
    api().sweep(folder)  # the grids and the plan of a killed bake
    bound, per_grid = schedule_options(bl_scene)
    return SequenceJob(folder=folder, frames=frames, error_bound=bound, frames_per_grid=per_grid, device=bake_device(bl_scene))


def plan(bl_scene, frame_start: int, frame_end: int, progress=None):
    """A farm job's first step: every frame evaluated, the engine's grid schedule written to
    <bake folder>/kerr_sequence.json (``kernels.api.write_plan``). Main thread."""
    job = prepare(bl_scene, frame_start, frame_end)
    return api().write_plan(job.folder, job.frames, job.error_bound, job.frames_per_grid, progress)


def apply_plan(bl_scene, plan, frames=None) -> None:
    """Show the plan's frames in the world (camera mode: camera rays see the camera layer) and key
    the world's rotation for ``frames`` (None: all of the plan's)."""
    camera = plan.input(plan.frames.start, "camera").settings if "camera" in plan.layers else None
    world.apply_sequence(bl_scene, plan.folder, plan.frames.start, plan.frames.stop - 1, camera)
    for f in plan.frames if frames is None else frames:
        world.key_mapping(bl_scene, plan.header(f, "sky")[MAPPING_KEY], f)


def bake_animation(bl_scene, frame_start: int, frame_end: int) -> SequenceJob:
    """Bake the range on stored grids and show it (synchronous; background mode prints progress
    lines and Ctrl-C cancels, keeping every finished grid and frame for the next run)."""
    job = run_sync(prepare(bl_scene, frame_start, frame_end), f"frames {frame_start}–{frame_end}")
    job.raise_error()
    job.finish(bl_scene)
    return job


def frame_from_plan(bl_scene, frame: int, depsgraph=None, session=None):
    """Bake on Render: make ``frame`` from the stored grids of the bake folder's plan, where the
    plan covers the frame with the scene as it is now (else None: the frame is baked exactly).
    Returns the engine's progress (counts)."""
    if not uses_grids(bl_scene):
        return None
    k = api()
    path = k.plan_path(bake.bake_folder(bl_scene))
    if not os.path.isfile(path):
        return None
    try:
        plan = k.load_plan(path)
    except k.SequenceError as exc:
        print(f"Kerr: frame {frame}: {exc}; baking the frame exactly", file=sys.stderr, flush=True)
        return None
    if not plan.covers(frame):
        return None
    now = frame_inputs(bl_scene, frame, depsgraph)
    if set(now) != set(plan.layers) or any(now[layer].content_hash != plan.frame_hash(frame, layer) for layer in now):
        print(f"Kerr: frame {frame}: the scene differs from the plan {path}; baking the frame exactly", file=sys.stderr, flush=True)
        return None
    device = bake_device(bl_scene)
    warmup.ready_for(replace(now[plan.layers[0]].settings, device=device))
    progress = k.bake_frames(plan, frame, frame, device=device, session=session)
    apply_plan(bl_scene, plan, frames=[frame])
    return progress
