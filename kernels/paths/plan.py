"""Sequences on stored grids: a plan, its grids and its frames, as files in one folder (docs/ADDON.md,
"Sequences on stored grids", has the files and the plan's fields).

Three steps that separate processes (a render farm's tasks) can run; each reads and writes files
in the folder only:

1. :func:`write_plan`: the grid schedule (:class:`~kernels.paths.schedule.PathRenderer`) of each
   layer and run of frames, written to ``kerr_sequence.json`` with every frame's inputs
   (:class:`FrameInput`); the grids the schedule traces are stored as it goes.
2. :func:`bake_grids` ``(plan, first, last)``: the plan's grids, each to
   ``kerr_grids/kerr_grid_<key>.npz`` (kernels/grid/store.py, filed under the grid's key,
   kernels/grid/key.py); a grid stored under its key is kept.
3. :func:`bake_frames` ``(plan, first, last)``: frames made from the two stored grids around
   each, written atomically to ``kerr_<layer>_####.exr``; a frame whose header holds its content
   hash and plan entry is kept.

A layer is one image per frame (the add-on's ``sky`` and, in camera mode, ``camera``). A grid is
traced in image space, so a schedule serves a run of frames with one projection
(:func:`same_run`). Frames are made only from stored grids, each traced at the frame its plan
entry names: whichever process or step makes a frame, its pixels are the same.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import threading
import time
from dataclasses import asdict, dataclass, field, fields, replace

from ..grid.store import GridFolder, GridMemory, GridSource, stored
from ..io import read_exr_header, write_exr
from ..pipeline import resolve_render
from ..resolved import Resolved
from ..results import render_metadata
from ..scene import Camera, Disk, RenderSettings, Scene, ValidationError
from ..session import Session
from ..tracer import RenderCancelled
from .schedule import PathRenderer, new_grid

PLAN_NAME = "kerr_sequence.json"
GRID_FOLDER = "kerr_grids"
PLAN_FORMAT = 2  # bumped when the plan's layout or the meaning of a grid key changes; 2: the engine's grid key
HASH_KEY = "param_hash"  # EXR header keys (kerr:*): the frame's content hash ...
SEQUENCE_KEY = "sequence"  # ... and the plan entry it was made from (plan id, key frames, grid keys)
FILE_PREFIX = "file:"  # a file input stored relative to the folder


class SequenceError(ValueError):
    """The plan cannot be used: missing, of another format, or not covering a frame."""


def frame_file(layer: str, frame: int) -> str:
    """A frame's file, relative to the folder."""
    return f"kerr_{layer}_{frame:04d}.exr"


def plan_path(folder: str) -> str:
    return os.path.join(folder, PLAN_NAME)


# ---------------------------------------------------------------------------------------------
# Frame inputs <-> JSON


@dataclass
class FrameInput:
    """One layer of one frame: the engine's inputs, the content hash that says whether the frame's
    file is current, and the extra header entries (JSON) the file carries for its caller."""

    scene: Scene
    settings: RenderSettings
    content_hash: str
    header: dict = field(default_factory=dict)


def _rel(path, folder: str):
    if isinstance(path, str) and not path.startswith("builtin:"):
        try:
            return FILE_PREFIX + os.path.relpath(path, folder)
        except ValueError:  # another drive (Windows): kept absolute
            return FILE_PREFIX + path
    return path


def _abs(value, folder: str):
    if isinstance(value, str) and value.startswith(FILE_PREFIX):
        return os.path.normpath(os.path.join(folder, value[len(FILE_PREFIX):]))
    return value


def encode_input(inp: FrameInput, folder: str) -> dict:
    scene = asdict(inp.scene)
    scene["sky"] = _rel(inp.scene.sky, folder)
    if scene["disk"] is not None:
        scene["disk"]["texture"] = _rel(inp.scene.disk.texture, folder)
    return {"scene": scene, "settings": asdict(inp.settings), "hash": inp.content_hash, "header": inp.header}


def decode_input(entry: dict, folder: str, device: str | None = "plan") -> FrameInput:
    """``device``: "plan" keeps the plan's device; anything else (None: auto, "cpu", "cuda:0")
    replaces it (the device is in no key: a worker bakes where it can)."""
    s = dict(entry["scene"])
    disk = s.pop("disk")
    if disk is not None:
        disk = Disk(**{**disk, "color": tuple(disk["color"]), "texture": _abs(disk["texture"], folder)})
    scene = Scene(camera=Camera(**s.pop("camera")), disk=disk, sky=_abs(s.pop("sky"), folder), **s)
    st = dict(entry["settings"])
    if st.get("look") is not None:
        st["look"] = tuple(st["look"])
    if device != "plan":
        st["device"] = device
    return FrameInput(scene, RenderSettings(**st), entry["hash"], entry["header"])


def _write_json(path: str, data: dict) -> None:
    tmp = f"{path}.tmp{os.getpid()}-{threading.get_ident()}"  # kernels.io's pattern: swept when its writer is gone
    with open(tmp, "w") as f:
        json.dump(data, f, indent=1, sort_keys=True)
    os.replace(tmp, path)


# ---------------------------------------------------------------------------------------------
# The plan


@dataclass
class Plan:
    """A loaded ``kerr_sequence.json`` (module docstring)."""

    path: str
    data: dict

    @property
    def folder(self) -> str:
        return os.path.dirname(self.path)

    @property
    def grid_folder(self) -> GridFolder:
        return GridFolder(os.path.join(self.folder, GRID_FOLDER))

    @property
    def layers(self) -> list[str]:
        return list(self.data["layers"])

    @property
    def frames(self) -> range:
        return range(self.data["frame_start"], self.data["frame_end"] + 1)

    @property
    def grids(self) -> list[dict]:
        return self.data["grids"]

    def covers(self, frame: int) -> bool:
        return str(frame) in self.data["frames"]

    def _entry(self, frame: int, layer: str) -> dict:
        try:
            return self.data["frames"][str(frame)][layer]
        except KeyError:
            raise SequenceError(f"frame {frame}: not in the plan {self.path} (frames {self.frames.start}–{self.frames.stop - 1})") from None

    def input(self, frame: int, layer: str, device: str | None = "plan") -> FrameInput:
        return decode_input(self._entry(frame, layer), self.folder, device)

    def frame_hash(self, frame: int, layer: str) -> str:
        return self._entry(frame, layer)["hash"]

    def header(self, frame: int, layer: str) -> dict:
        """The extra header entries of the frame's file (:class:`FrameInput`)."""
        return self._entry(frame, layer)["header"]

    def run_of(self, frame: int, layer: str) -> dict:
        for run in self.data["runs"]:
            if run["layer"] == layer and run["first"] <= frame <= run["last"]:
                return run
        raise SequenceError(f"frame {frame}: no {layer} run in the plan {self.path}")

    def span(self, frame: int, layer: str) -> tuple[int, int]:
        """The key frames (i, j), i ≤ frame ≤ j, whose grids make ``frame`` (as
        ``PathRenderer.render`` pairs them: a key frame starts its span; the last ends one)."""
        keys = self.run_of(frame, layer)["keys"]
        if len(keys) == 1:
            return keys[0], keys[0]
        for i, j in zip(keys, keys[1:]):
            if i <= frame < j or (frame == j == keys[-1]):
                return i, j
        raise SequenceError(f"frame {frame}: outside its run's key frames {keys}")

    def grid_entry(self, layer: str, frame: int) -> dict:
        for g in self.grids:
            if g["layer"] == layer and frame in g["frames"]:
                return g
        raise SequenceError(f"frame {frame}: no {layer} grid in the plan {self.path}")

    def sequence_entry(self, frame: int, layer: str) -> dict:
        """What a frame's header must carry (with its content hash) to count as done."""
        i, j = self.span(frame, layer)
        return {"plan": self.data["id"], "layer": layer, "keys": [i, j],
                "grids": [self.grid_entry(layer, i)["key"], self.grid_entry(layer, j)["key"]]}  # fmt: skip


def sweep(folder: str) -> list[str]:
    """Remove the grid files killed writers left half-written (kernels/grid/store.py); the plan's
    temporaries follow kernels.io's pattern (``kernels.io.stale_temporaries``)."""
    return GridFolder(os.path.join(folder, GRID_FOLDER)).sweep()


def load_plan(path: str) -> Plan:
    """The plan at ``path`` (a folder or the JSON file itself); SequenceError if unusable."""
    if os.path.isdir(path):
        path = plan_path(path)
    try:
        with open(path) as f:
            data = json.load(f)
    except (OSError, ValueError) as exc:
        raise SequenceError(f"cannot read the sequence plan {path}: {exc}") from None
    if data.get("format") != PLAN_FORMAT:
        raise SequenceError(f"{path}: a sequence plan of format {data.get('format')}, not {PLAN_FORMAT}: plan again")
    return Plan(os.path.abspath(path), data)


def check_path(frames: list[int], resolved: list[Resolved]) -> None:
    """Refuse a camera path that passes through the horizon or an opaque disk between two frames
    (``resolved``: each frame's scene, validated on its own). The segment between consecutive
    cameras is taken straight in Boyer–Lindquist (x, y, z) = r (sinθ cosφ, sinθ sinφ, cosθ)."""
    for (fa, a), (fb, b) in zip(zip(frames, resolved), zip(frames[1:], resolved[1:])):
        pa, pb = (_cartesian(x.scene.camera) for x in (a, b))
        d = [q - p for p, q in zip(pa, pb)]
        dd = sum(c * c for c in d)
        t = 0.0 if dd == 0.0 else min(1.0, max(0.0, -sum(p * c for p, c in zip(pa, d)) / dd))
        closest = math.sqrt(sum((p + t * c) ** 2 for p, c in zip(pa, d)))
        r_plus = min(a.r_plus, b.r_plus)  # the smaller horizon (the larger |a|'s): refused where the path surely enters
        if closest <= r_plus:
            raise ValidationError(f"frames {fa}–{fb}: the camera path passes through the horizon "
                                  f"(r = {closest:.3g} M between them, r+ = {r_plus:.3g} M)")  # fmt: skip
        if not (a.has_disk and b.has_disk) or a.through or (pa[2] > 0.0) == (pb[2] > 0.0) or pa[2] == pb[2]:
            continue
        s = pa[2] / (pa[2] - pb[2])  # where the segment meets the disk plane z = 0
        r_cross = math.hypot(pa[0] + s * d[0], pa[1] + s * d[1])
        if a.r_in <= r_cross <= a.r_out:
            raise ValidationError(f"frames {fa}–{fb}: the camera path passes through the opaque disk "
                                  f"(at r = {r_cross:.3g} M, disk {a.r_in:.3g}–{a.r_out:.3g} M)")  # fmt: skip


def _cartesian(cam) -> tuple[float, float, float]:
    st = math.sin(cam.theta)
    return (cam.r * st * math.cos(cam.phi), cam.r * st * math.sin(cam.phi), cam.r * math.cos(cam.theta))


LOOK_TOL = 1e-6  # largest |ΔR| entry of two camera orientations in one run: 1e-6 rad, the add-on's camera rounding


def _settings_key(settings: RenderSettings) -> str:
    """The settings that must agree within a run (one projection, one variant): all but the device
    and the camera's orientation, which is compared to a tolerance (:func:`same_run`)."""
    return json.dumps({f.name: getattr(settings, f.name) for f in fields(settings) if f.name not in ("device", "look")},
                      sort_keys=True, default=str)  # fmt: skip


def same_run(a: FrameInput, b: FrameInput) -> bool:
    """Frames one grid schedule can serve: the same settings (one projection) and disk
    transparency, the camera's orientation within LOOK_TOL (the float32 noise of a camera that
    tracks the hole)."""
    through = [x.scene.disk is not None and x.scene.disk.opacity < 1.0 for x in (a, b)]
    if _settings_key(a.settings) != _settings_key(b.settings) or through[0] != through[1]:
        return False
    identity = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    la, lb = (x.settings.look or identity for x in (a, b))
    return max(abs(p - q) for p, q in zip(la, lb)) <= LOOK_TOL


def _runs(frames: list[int], inputs: list[FrameInput]) -> list[tuple[int, int]]:
    """(first, last) frames of the runs of frames that one schedule serves (:func:`same_run`
    with the run's first frame)."""
    runs, start = [], 0
    for n in range(1, len(frames) + 1):
        if n == len(frames) or not same_run(inputs[start], inputs[n]):
            runs.append((frames[start], frames[n - 1]))
            start = n
    return runs


def plan_id(frames: dict[int, dict[str, FrameInput]], error_bound, frames_per_grid) -> str:
    blob = {"format": PLAN_FORMAT, "bound": error_bound, "frames_per_grid": frames_per_grid,
            "frames": {str(f): {layer: inp.content_hash for layer, inp in v.items()} for f, v in frames.items()}}  # fmt: skip
    return hashlib.sha256(json.dumps(blob, sort_keys=True).encode()).hexdigest()


# ---------------------------------------------------------------------------------------------
# Progress and cancelling


@dataclass
class Progress:
    """What a step has done, for progress lines and bars; ``cancel()`` stops it at the next grid
    or frame (or inside a grid's trace), raising RenderCancelled."""

    phase: str = "plan"  # plan, grids, frames, done
    grids_total: int = 0
    grids_done: int = 0  # built or found stored
    grids_built: int = 0
    frames_total: int = 0
    frames_done: int = 0  # made or found up to date
    frames_made: int = 0
    rays: int = 0  # rays traced by grid builds (the schedule's probe rays included)
    fraction: float = 0.0  # of the grid in flight
    on_step: object = None  # called (without arguments) after each grid and frame
    _cancel: threading.Event = field(default_factory=threading.Event)

    def cancel(self) -> None:
        self._cancel.set()

    @property
    def cancelled(self) -> bool:
        return self._cancel.is_set()

    def check(self) -> None:
        if self.cancelled:
            raise RenderCancelled("sequence bake cancelled")

    def step(self) -> None:
        if self.on_step is not None:
            self.on_step()
        self.check()

    def grid_progress(self, fraction: float) -> bool:
        self.fraction = float(fraction)
        return not self.cancelled

    def built(self, grid) -> None:
        self.grids_built += 1
        self.rays += grid.rays_traced

    def line(self) -> str:
        return (f"grids {self.grids_done}/{self.grids_total} ({self.grids_built} built), "
                f"frames {self.frames_done}/{self.frames_total} ({self.frames_made} made)")  # fmt: skip


class _Counted(GridSource):
    """A grid source that checks for a cancel before each grid and counts the grids it keeps
    (each one traced by the caller)."""

    def __init__(self, source: GridSource, progress: Progress):
        self.source, self.progress = source, progress

    def get(self, key, make):
        self.progress.check()
        return self.source.get(key, make)

    def put(self, key, grid) -> None:
        self.source.put(key, grid)
        self.progress.built(grid)


# ---------------------------------------------------------------------------------------------
# Step 1: the schedule


def write_plan(folder: str, frames: dict[int, dict[str, FrameInput]], error_bound: float | None = None,
               frames_per_grid: int | None = None, progress: Progress | None = None, session: Session | None = None) -> Plan:  # fmt: skip
    """Schedule the grids of ``frames`` ({frame: {layer: FrameInput}}, consecutive frame numbers)
    and write the plan to ``<folder>/kerr_sequence.json``. An existing plan of the same inputs
    (plan id) is kept as it is; grids already stored are loaded, not traced again, and the grids
    the schedule traces are stored as soon as they are built. Raises the engine's errors naming
    the frame (a path through the horizon, a bad value), RenderCancelled. ``session``: the
    engine session the schedule's frames share (the frames step can reuse it)."""
    progress = progress or Progress()
    progress.phase = "plan"
    order = sorted(frames)
    if not order or order != list(range(order[0], order[-1] + 1)):
        raise SequenceError(f"a sequence needs consecutive frames, got {order[:3]}…")
    pid = plan_id(frames, error_bound, frames_per_grid)
    path = plan_path(folder)
    with contextlib.suppress(SequenceError):
        old = load_plan(path)
        if old.data.get("id") == pid:
            return old
    layers = list(frames[order[0]])
    frames = {f: dict(v) for f, v in frames.items()}  # the caller's inputs are left as they are
    source = _Counted(GridFolder(os.path.join(folder, GRID_FOLDER)), progress)
    todo = []  # (layer, first, last, renderer): every frame validated before anything is traced
    for layer in layers:
        for first, last in _runs(order, [frames[f][layer] for f in order]):
            span = range(first, last + 1)
            settings = frames[first][layer].settings  # the run's: its frames' orientations differ by ≤ LOOK_TOL
            for f in span:
                frames[f][layer] = replace(frames[f][layer], settings=settings)
            renderer = PathRenderer([frames[f][layer].scene for f in span], settings, session=session, grids=source,
                                    progress=progress.grid_progress, first_frame=first)  # fmt: skip
            todo.append((layer, first, last, renderer))
    check_path(order, [res for layer, _, _, r in todo if layer == layers[0] for res in r.resolved])
    runs, grids = [], {}
    for layer, first, last, renderer in todo:
        keys = [first + x for x in renderer.schedule(error_bound, frames_per_grid)]
        progress.rays += renderer.report.probe_rays
        runs.append({"layer": layer, "first": first, "last": last, "keys": keys, "probes": renderer.report.probes})
        for f in keys:  # one entry a grid key, traced at the frame whose grid the schedule made (or found) first
            key = renderer.keys[f - first]
            entry = grids.setdefault(key, {"layer": layer, "frame": first + renderer.obtained.get(key, f - first), "key": key,
                                           "file": os.path.join(GRID_FOLDER, GridFolder.name(key)), "frames": []})  # fmt: skip
            entry["frames"].append(f)
        progress.check()
    data = {
        "format": PLAN_FORMAT, "id": pid, "frame_start": order[0], "frame_end": order[-1], "layers": layers,
        "error_bound": error_bound, "frames_per_grid": frames_per_grid, "runs": runs, "grids": list(grids.values()),
        "frames": {str(f): {layer: encode_input(inp, folder) for layer, inp in frames[f].items()} for f in order},
    }  # fmt: skip
    os.makedirs(folder, exist_ok=True)
    _write_json(path, data)
    return Plan(os.path.abspath(path), data)


# ---------------------------------------------------------------------------------------------
# Step 2: grids


def bake_grids(plan: Plan | str, first: int = 0, last: int | None = None, device: str | None = "plan",
               progress: Progress | None = None) -> Progress:  # fmt: skip
    """Bake the grids ``first..last`` (indices into ``plan.grids``, both included; None: to the
    end) to their files; a grid already stored is kept. Returns the progress (counts)."""
    plan = load_plan(plan) if isinstance(plan, str) else plan
    progress = progress or Progress()
    n = len(plan.grids)
    last = n - 1 if last is None else last
    if not 0 <= first <= last < n:
        raise SequenceError(f"grids {first}..{last}: the plan {plan.path} has {n} grids (0..{n - 1})")
    entries = plan.grids[first : last + 1]
    progress.phase, progress.grids_total = "grids", progress.grids_total + len(entries)
    for entry in entries:
        progress.check()
        if not stored(os.path.join(plan.folder, entry["file"])):  # the frames step loads (and checks) it in full
            ensure_grid(plan, entry, device, progress)
        progress.grids_done += 1
        progress.step()
    return progress


def ensure_grid(plan: Plan, entry: dict, device: str | None, progress: Progress):
    """The grid of ``entry``: loaded if stored, else traced at the entry's frame and stored."""
    inp = plan.input(entry["frame"], entry["layer"], device)
    res = resolve_render(inp.scene, inp.settings)
    folder = plan.grid_folder
    grid = folder.get(entry["key"], lambda: new_grid(res, inp.settings))
    if grid is None:
        grid = new_grid(res, inp.settings)
        grid.build(progress.grid_progress)
        folder.put(entry["key"], grid)
        progress.built(grid)
    return grid


# ---------------------------------------------------------------------------------------------
# Step 3: frames


def frame_is_done(plan: Plan, frame: int, layer: str) -> bool:
    """The frame's EXR exists with this frame's content hash and plan entry."""
    try:
        header = read_exr_header(os.path.join(plan.folder, frame_file(layer, frame)))
    except OSError:  # missing or unreadable: not done
        return False
    return header.get(HASH_KEY) == plan.frame_hash(frame, layer) and header.get(SEQUENCE_KEY) == plan.sequence_entry(frame, layer)


def bake_frames(plan: Plan | str, first: int | None = None, last: int | None = None, device: str | None = "plan",
                progress: Progress | None = None, session: Session | None = None) -> Progress:  # fmt: skip
    """Make the frames ``first..last`` (frame numbers, both included; None: the plan's ends) of
    every layer from the stored grids around each (baking a missing grid first) and write them;
    frames already done (:func:`frame_is_done`) are kept. ``session``: the engine session whose
    set-up (textures, tables) the frames share."""
    plan = load_plan(plan) if isinstance(plan, str) else plan
    progress = progress or Progress()
    first = plan.frames.start if first is None else first
    last = plan.frames.stop - 1 if last is None else last
    wanted = [f for f in range(first, last + 1) if plan.covers(f)]
    if len(wanted) != last - first + 1:
        raise SequenceError(f"frames {first}–{last}: the plan {plan.path} covers {plan.frames.start}–{plan.frames.stop - 1}")
    progress.phase = "frames"
    progress.frames_total = progress.frames_done + len(wanted) * len(plan.layers)
    session = session or Session()
    for layer in plan.layers:
        held = GridMemory(max_grids=2)  # the span's grids: the next span starts on the last one's end grid
        made = None
        for f in wanted:
            progress.check()
            if not frame_is_done(plan, f, layer):
                span = plan.span(f, layer)
                if made is None or made.span != span:
                    made = _span_renderer(plan, layer, span, device, progress, session, held)
                _write_frame(plan, layer, f, made)
                progress.frames_made += 1
            progress.frames_done += 1
            progress.step()
    return progress


@dataclass
class _Span:
    """The frames i..j of a span: their inputs and the PathRenderer that makes them."""

    span: tuple[int, int]
    inputs: list[FrameInput]
    renderer: PathRenderer


def _span_renderer(plan: Plan, layer: str, span: tuple[int, int], device, progress: Progress, session: Session,
                   held: GridMemory) -> _Span:  # fmt: skip
    """The engine's PathRenderer over the frames i..j of a span, reading the two stored grids
    (loaded into ``held``, or traced first where missing)."""
    i, j = span
    inputs = [plan.input(f, layer, device) for f in range(i, j + 1)]
    for x in span:
        entry = plan.grid_entry(layer, x)
        if entry["key"] not in held:
            held.put(entry["key"], ensure_grid(plan, entry, device, progress))
    renderer = PathRenderer([x.scene for x in inputs], inputs[0].settings, session=session, grids=held)
    for x in span:
        if renderer.keys[x - i] != plan.grid_entry(layer, x)["key"]:
            raise SequenceError(f"frame {x}: the plan {plan.path} files its grid under another key than this engine: plan again")
    return _Span(span, inputs, renderer)


def _write_frame(plan: Plan, layer: str, frame: int, made: _Span) -> None:
    i, j = made.span
    inp = made.inputs[frame - i]
    t0 = time.perf_counter()
    bf = made.renderer.frame(frame - i, 0, j - i)
    beauty = bf.beauty()
    stats = {"frame_ms": bf.frame_ms, "keys": [i, j], "total_ms": 1e3 * (time.perf_counter() - t0)}
    meta = render_metadata(bf.textures.resolved, inp.settings, bf.textures.info, stats, method="grid-path")
    meta = {key: v for key, v in meta.items() if key != "stats"}
    meta.update({HASH_KEY: inp.content_hash, **inp.header, SEQUENCE_KEY: plan.sequence_entry(frame, layer)})
    write_exr(os.path.join(plan.folder, frame_file(layer, frame)), beauty, None, meta)


__all__ = [
    "GRID_FOLDER", "HASH_KEY", "LOOK_TOL", "PLAN_NAME", "SEQUENCE_KEY", "FrameInput", "Plan", "Progress", "SequenceError",
    "bake_frames", "bake_grids", "check_path", "ensure_grid", "frame_file", "frame_is_done", "load_plan", "plan_path",
    "same_run", "sweep", "write_plan",
]  # fmt: skip
