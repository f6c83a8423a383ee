"""Sequences on stored grids (issue 10, item 7): plan, bake grids, bake frames — without ``bpy``.

Three steps a farm can run as separate tasks; each reads and writes files in the bake folder only
(docs/ADDON.md, "Sequences on stored grids", has the API, the files and the plan's fields):

1. :func:`write_plan` (called by ``kerr_addon.animation.plan`` once the depsgraph has been
   evaluated per frame): the engine's grid schedule (``kernels.paths.schedule.PathRenderer``) for
   each layer and run of frames, written to ``kerr_sequence.json`` with every frame's inputs.
2. :func:`bake_grids` ``(plan, first, last)``: grids of the plan's list, each to
   ``kerr_grids/kerr_grid_<key>.npz``; a grid stored under its key is kept.
3. :func:`bake_frames` ``(plan, first, last)``: frames made on the device from the two stored
   grids around each, written atomically to ``kerr_sky_####.exr`` (and ``kerr_camera_####.exr``
   in camera mode); a frame with the same content hash and plan entry is kept.

Layers: ``sky`` (Full Sky mode: the equirect at Bake Width × Height; camera mode: the small full
sky) and, in camera mode, ``camera`` (the camera's projection at the render's resolution). A grid
is traced in image space, so a schedule serves a run of frames with one projection
(:func:`_same_run`). Frames are made only from stored grids: whichever worker or step makes a
frame, its pixels are the same.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import json
import math
import os
import threading
import time
from dataclasses import asdict, dataclass, field, fields, replace

PLAN_NAME = "kerr_sequence.json"
GRID_FOLDER = "kerr_grids"
FRAME_NAMES = {"sky": "kerr_sky_{frame:04d}.exr", "camera": "kerr_camera_{frame:04d}.exr"}
PLAN_FORMAT = 1  # bumped when the plan's layout or the meaning of a grid key changes
HASH_KEY = "param_hash"  # EXR header keys (kerr:*), shared with kerr_addon.bake
PARAMS_KEY = "bake_params"
MAPPING_KEY = "blender_mapping_euler"
SEQUENCE_KEY = "sequence"  # the plan entry a frame was made from: plan id, key frames, grid keys
FILE_PREFIX = "file:"  # a file input stored relative to the bake folder


def engine():
    """The ``kernels`` package (the extension's sibling package, else the one on ``sys.path``)."""
    parent = __package__.rpartition(".")[0]
    if parent:
        with contextlib.suppress(ImportError):
            return importlib.import_module(parent + ".kernels")
    return importlib.import_module("kernels")


def _sub(name: str):
    return importlib.import_module(engine().__name__ + "." + name)


class SequenceError(ValueError):
    """The plan cannot be used: missing, of another format, or not covering a frame."""


# ---------------------------------------------------------------------------------------------
# Engine inputs <-> JSON


@dataclass
class FrameInput:
    """One layer of one frame: the engine's inputs and what the frame's EXR header carries."""

    scene: object  # kernels.Scene
    settings: object  # kernels.RenderSettings
    content_hash: str
    params: dict
    mapping: tuple[float, float, float]  # the world's Mapping rotation for this frame (Euler XYZ)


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
    return {"scene": scene, "settings": asdict(inp.settings), "hash": inp.content_hash, "params": inp.params,
            "mapping": list(inp.mapping)}  # fmt: skip


def decode_input(entry: dict, folder: str, device: str | None = "plan") -> FrameInput:
    """``device``: "plan" keeps the plan's device; anything else (None: auto, "cpu", "cuda:0")
    replaces it (the device is not in the content hash: a worker bakes where it can)."""
    k = engine()
    s = dict(entry["scene"])
    disk = s.pop("disk")
    if disk is not None:
        disk = k.Disk(**{**disk, "color": tuple(disk["color"]), "texture": _abs(disk["texture"], folder)})
    scene = k.Scene(camera=k.Camera(**s.pop("camera")), disk=disk, sky=_abs(s.pop("sky"), folder), **s)
    st = dict(entry["settings"])
    if st.get("look") is not None:
        st["look"] = tuple(st["look"])
    if device != "plan":
        st["device"] = device
    return FrameInput(scene, k.RenderSettings(**st), entry["hash"], entry["params"], tuple(entry["mapping"]))


def _settings_key(settings, look: bool = True) -> str:
    """The settings that must agree within a run (one projection, one variant): all but the device
    (and, with ``look`` False, the camera's orientation, compared to a tolerance: :func:`_same_run`)."""
    skip = ("device",) if look else ("device", "look")
    return json.dumps({f.name: getattr(settings, f.name) for f in fields(settings) if f.name not in skip}, sort_keys=True, default=str)


def grid_key(inp: FrameInput) -> str:
    """SHA-256 of what a grid traced at this frame depends on: the spin, the camera (r, θ, φ), the
    disk's radii and transparency and all settings but the device — not the sky or the disk's
    colouring, which only frame generation reads (kernels/grid/store.py)."""
    sc, d = inp.scene, inp.scene.disk
    disk = None if d is None else [d.r_in, d.r_out, bool(d.opacity < 1.0), bool(d.plunging)]
    blob = {"format": PLAN_FORMAT, "spin": sc.spin, "camera": [sc.camera.r, sc.camera.theta, sc.camera.phi],
            "disk": disk, "settings": json.loads(_settings_key(inp.settings))}  # fmt: skip
    return hashlib.sha256(json.dumps(blob, sort_keys=True).encode()).hexdigest()


def grid_file(key: str) -> str:
    """A grid's file, relative to the bake folder."""
    return os.path.join(GRID_FOLDER, f"kerr_grid_{key[:24]}.npz")


def frame_file(layer: str, frame: int) -> str:
    return FRAME_NAMES[layer].format(frame=frame)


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

    def input(self, frame: int, layer: str, device: str | None = "plan") -> FrameInput:
        try:
            entry = self.data["frames"][str(frame)][layer]
        except KeyError:
            raise SequenceError(f"frame {frame}: not in the plan {self.path} (frames {self.frames.start}–{self.frames.stop - 1})") from None
        return decode_input(entry, self.folder, device)

    def frame_hash(self, frame: int, layer: str) -> str:
        return self.data["frames"][str(frame)][layer]["hash"]

    def run_of(self, frame: int, layer: str) -> dict:
        for run in self.data["runs"]:
            if run["layer"] == layer and run["first"] <= frame <= run["last"]:
                return run
        raise SequenceError(f"frame {frame}: no {layer} run in the plan {self.path}")

    def span(self, frame: int, layer: str) -> tuple[int, int]:
        """The key frames (i, j), i ≤ frame ≤ j, whose grids make ``frame`` (as the engine's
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
        """What a frame's EXR header must carry (with its content hash) to count as done."""
        i, j = self.span(frame, layer)
        return {"plan": self.data["id"], "layer": layer, "keys": [i, j],
                "grids": [self.grid_entry(layer, i)["key"], self.grid_entry(layer, j)["key"]]}  # fmt: skip


def sweep(folder: str) -> list[str]:
    """Remove the grid files killed writers left half-written (``<grid>.npz.tmp<pid>.npz`` of
    kernels.grid.store, whose pid is gone); the plan's temporaries follow kernels.io's pattern."""
    grids = os.path.join(folder, GRID_FOLDER)
    found = []
    for name in os.listdir(grids) if os.path.isdir(grids) else ():
        pid = name.rpartition(".tmp")[2].removesuffix(".npz")
        if ".npz.tmp" in name and pid.isdigit() and not _sub("io").process_alive(int(pid)):
            with contextlib.suppress(OSError):
                os.remove(os.path.join(grids, name))
                found.append(name)
    return found


def plan_path(folder: str) -> str:
    return os.path.join(folder, PLAN_NAME)


def load_plan(path: str) -> Plan:
    """The plan at ``path`` (a bake folder or the JSON file itself); SequenceError if unusable."""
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


def check_path(frames: list[int], inputs: list[FrameInput]) -> None:
    """Refuse a camera path that passes through the horizon or an opaque disk between two frames
    (each frame alone is validated by the engine). The segment between consecutive cameras is
    taken straight in Boyer–Lindquist (x, y, z) = r (sinθ cosφ, sinθ sinφ, cosθ)."""
    k = engine()
    for (fa, a), (fb, b) in zip(zip(frames, inputs), zip(frames[1:], inputs[1:])):
        pa, pb = (_cartesian(x.scene.camera) for x in (a, b))
        d = [q - p for p, q in zip(pa, pb)]
        dd = sum(c * c for c in d)
        t = 0.0 if dd == 0.0 else min(1.0, max(0.0, -sum(p * c for p, c in zip(pa, d)) / dd))
        closest = math.sqrt(sum((p + t * c) ** 2 for p, c in zip(pa, d)))
        r_plus = k.horizon_radius(max(abs(a.scene.spin), abs(b.scene.spin)))
        if closest <= r_plus:
            raise k.ValidationError(f"frames {fa}–{fb}: the camera path passes through the horizon "
                                    f"(r = {closest:.3g} M between them, r+ = {r_plus:.3g} M)")  # fmt: skip
        disk = a.scene.disk
        if disk is None or b.scene.disk is None or disk.opacity < 1.0 or (pa[2] > 0.0) == (pb[2] > 0.0) or pa[2] == pb[2]:
            continue
        s = pa[2] / (pa[2] - pb[2])  # where the segment meets the disk plane z = 0
        r_cross = math.hypot(pa[0] + s * d[0], pa[1] + s * d[1])
        r_in, r_out = a.scene.disk_radii(k.isco_radius(a.scene.spin)) or (0.0, 0.0)
        if r_in <= r_cross <= r_out:
            raise k.ValidationError(f"frames {fa}–{fb}: the camera path passes through the opaque disk "
                                    f"(at r = {r_cross:.3g} M, disk {r_in:.3g}–{r_out:.3g} M)")  # fmt: skip


def _cartesian(cam) -> tuple[float, float, float]:
    st = math.sin(cam.theta)
    return (cam.r * st * math.cos(cam.phi), cam.r * st * math.sin(cam.phi), cam.r * math.cos(cam.theta))


LOOK_TOL = 1e-6  # largest |ΔR| entry of two camera orientations in one run: 1e-6 rad, the bridge's camera rounding


def _same_run(a: FrameInput, b: FrameInput) -> bool:
    """Frames one grid schedule can serve: the same settings (one projection) and disk
    transparency, the camera's orientation within LOOK_TOL (the float32 noise of a camera that
    tracks the hole)."""
    through = [x.scene.disk is not None and x.scene.disk.opacity < 1.0 for x in (a, b)]
    if _settings_key(a.settings, look=False) != _settings_key(b.settings, look=False) or through[0] != through[1]:
        return False
    identity = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    la, lb = (x.settings.look or identity for x in (a, b))
    return max(abs(p - q) for p, q in zip(la, lb)) <= LOOK_TOL


def _runs(frames: list[int], inputs: list[FrameInput]) -> list[tuple[int, int]]:
    """(first, last) frames of the runs of frames that one schedule serves (:func:`_same_run`
    with the run's first frame)."""
    runs, start = [], 0
    for n in range(1, len(frames) + 1):
        if n == len(frames) or not _same_run(inputs[start], inputs[n]):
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
    or frame (or inside a grid's trace), raising ``kernels.RenderCancelled``."""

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
            raise engine().RenderCancelled("sequence bake cancelled")

    def step(self) -> None:
        if self.on_step is not None:
            self.on_step()
        self.check()

    def grid_progress(self, fraction: float) -> bool:
        self.fraction = float(fraction)
        return not self.cancelled

    def line(self) -> str:
        return (f"grids {self.grids_done}/{self.grids_total} ({self.grids_built} built), "
                f"frames {self.frames_done}/{self.frames_total} ({self.frames_made} made)")  # fmt: skip


# ---------------------------------------------------------------------------------------------
# Step 1: the schedule


def _renderer_levels(settings) -> tuple[int, int]:
    """The grid levels the engine's PathRenderer uses for ``settings``."""
    lo, hi = _sub("grid").default_levels(settings)
    if settings.min_level is not None or settings.max_level is not None:
        lo, hi = (settings.min_level or lo, settings.max_level or hi)
    return lo, hi


def _new_grid(inp: FrameInput):
    """An unbuilt grid for ``inp`` laid out as the engine's PathRenderer lays out its own."""
    k = engine()
    res = _sub("pipeline").resolve_render(inp.scene, inp.settings)
    lo, hi = _renderer_levels(inp.settings)
    return _sub("grid").AdaptiveGrid(k.Tracer(res), inp.settings, lo, hi, inp.settings.deform_bound)


def _load_grid(folder: str, entry: dict, inp: FrameInput):
    """The stored grid of ``entry`` or None (missing, unreadable or another grid's file)."""
    path = os.path.join(folder, entry["file"])
    if not os.path.isfile(path):
        return None
    store = _sub("grid.store")
    try:
        return store.load(path, _new_grid(inp))
    except store.GridFileError:
        return None  # rebuilt and replaced (atomic write)


def _store_grid(folder: str, entry: dict, grid) -> None:
    _sub("grid.store").save(grid, os.path.join(folder, entry["file"]))


def write_plan(folder: str, frames: dict[int, dict[str, FrameInput]], error_bound: float | None = None,
               frames_per_grid: int | None = None, progress: Progress | None = None, session=None) -> Plan:  # fmt: skip
    """Schedule the grids of ``frames`` ({frame: {layer: FrameInput}}, consecutive frame numbers)
    and write the plan to ``<folder>/kerr_sequence.json``. An existing plan of the same inputs
    (plan id) is kept as it is; grids already stored are loaded, not traced again, and the grids
    the schedule traces are stored as soon as they are built. Raises the engine's errors naming
    the frame (a path through the horizon, a bad value), RenderCancelled. ``session``: a
    ``kernels.Session`` the schedule's frames share (the frames step can reuse it)."""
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
    check_path(order, [frames[f][layers[0]] for f in order])
    frames = {f: dict(v) for f, v in frames.items()}  # the caller's inputs are left as they are
    schedule = _sub("paths.schedule")
    runs, grids = [], []
    os.makedirs(os.path.join(folder, GRID_FOLDER), exist_ok=True)
    for layer in layers:
        for first, last in _runs(order, [frames[f][layer] for f in order]):
            span = list(range(first, last + 1))
            settings = frames[first][layer].settings  # the run's: its frames' orientations differ by ≤ LOOK_TOL
            inputs = [replace(frames[f][layer], settings=settings) for f in span]
            for f, inp in zip(span, inputs):
                frames[f][layer] = inp
            renderer = schedule.PathRenderer([x.scene for x in inputs], settings)
            if session is not None:
                renderer.session = session  # textures and tables set up once for the whole bake
            renderer.grid = _stored_grids(renderer, folder, inputs, progress)
            keys = [span[x] for x in renderer.schedule(error_bound, frames_per_grid)]
            progress.rays += renderer.report.probe_rays
            runs.append({"layer": layer, "first": first, "last": last, "keys": keys, "probes": renderer.report.probes})
            grids += _grid_entries(layer, keys, [frames[f][layer] for f in keys])
            progress.check()
    data = {
        "format": PLAN_FORMAT, "id": pid, "frame_start": order[0], "frame_end": order[-1], "layers": layers,
        "error_bound": error_bound, "frames_per_grid": frames_per_grid, "runs": runs, "grids": grids,
        "frames": {str(f): {layer: encode_input(inp, folder) for layer, inp in frames[f].items()} for f in order},
    }  # fmt: skip
    _write_json(path, data)
    return Plan(os.path.abspath(path), data)


def _grid_entries(layer: str, keys: list[int], inputs: list[FrameInput]) -> list[dict]:
    """The grids of a run's key frames: key frames whose geodesics are the same up to φ share one
    grid (as the engine's PathRenderer shares them), traced at the first of them."""
    by_geodesic = {}
    for f, inp in zip(keys, inputs):
        sc, d = inp.scene, inp.scene.disk
        geo = (sc.spin, sc.camera.r, sc.camera.theta, None if d is None else (d.r_in, d.r_out, d.opacity < 1.0))
        if geo not in by_geodesic:
            key = grid_key(inp)
            by_geodesic[geo] = {"layer": layer, "frame": f, "key": key, "file": grid_file(key), "frames": []}
        by_geodesic[geo]["frames"].append(f)
    return list(by_geodesic.values())


def _stored_grids(renderer, folder: str, inputs: list[FrameInput], progress: Progress):
    """``renderer.grid`` that loads a grid stored under the frame's grid key instead of tracing it,
    stores each grid it traces at a frame's own camera as soon as it is built, and checks for a
    cancel between grids."""
    build = renderer.grid

    def grid(local: int):
        progress.check()
        if local not in renderer.grids:
            stored = _load_grid(folder, {"file": grid_file(grid_key(inputs[local]))}, inputs[local])
            if stored is not None:
                renderer.grids[local] = stored
        traced = len(renderer.report.grid_ms)
        g = build(local)
        if len(renderer.report.grid_ms) > traced:  # traced now, at this frame's camera (not shared)
            _store_grid(folder, {"file": grid_file(grid_key(inputs[local]))}, g)
            progress.grids_built += 1
            progress.rays += g.rays_traced
        return g

    return grid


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
        if not _stored(plan.folder, entry):  # the frames step loads (and checks) it in full
            ensure_grid(plan, entry, device, progress)
        progress.grids_done += 1
        progress.step()
    return progress


def _stored(folder: str, entry: dict) -> bool:
    """A readable grid file is stored under the entry's key (its name)."""
    try:
        with _sub("grid.store").np.load(os.path.join(folder, entry["file"])) as z:
            return "meta" in z.files and "points" in z.files
    except (OSError, ValueError):
        return False


def ensure_grid(plan: Plan, entry: dict, device: str | None, progress: Progress):
    """The grid of ``entry``: loaded if stored, else traced and stored."""
    inp = plan.input(entry["frame"], entry["layer"], device)
    grid = _load_grid(plan.folder, entry, inp)
    if grid is None:
        grid = _new_grid(inp)
        grid.build(progress.grid_progress)
        _store_grid(plan.folder, entry, grid)
        progress.grids_built += 1
        progress.rays += grid.rays_traced
    return grid


# ---------------------------------------------------------------------------------------------
# Step 3: frames


def frame_is_done(plan: Plan, frame: int, layer: str) -> bool:
    """The frame's EXR exists with this frame's content hash and plan entry."""
    path = os.path.join(plan.folder, frame_file(layer, frame))
    try:
        header = _sub("io").read_exr_header(path)
    except OSError:  # missing or unreadable: not done
        return False
    return header.get(HASH_KEY) == plan.frame_hash(frame, layer) and header.get(SEQUENCE_KEY) == plan.sequence_entry(frame, layer)


def bake_frames(plan: Plan | str, first: int | None = None, last: int | None = None, device: str | None = "plan",
                progress: Progress | None = None, session=None) -> Progress:  # fmt: skip
    """Make the frames ``first..last`` (frame numbers, both included; None: the plan's ends) of
    every layer from the stored grids around each (baking a missing grid first) and write them;
    frames already done (:func:`frame_is_done`) are kept. ``session``: a ``kernels.Session``
    whose set-up (textures, tables) the frames share."""
    plan = load_plan(plan) if isinstance(plan, str) else plan
    progress = progress or Progress()
    first = plan.frames.start if first is None else first
    last = plan.frames.stop - 1 if last is None else last
    wanted = [f for f in range(first, last + 1) if plan.covers(f)]
    if len(wanted) != last - first + 1:
        raise SequenceError(f"frames {first}–{last}: the plan {plan.path} covers {plan.frames.start}–{plan.frames.stop - 1}")
    progress.phase = "frames"
    progress.frames_total = progress.frames_done + len(wanted) * len(plan.layers)
    session = session or _sub("session").Session()
    for layer in plan.layers:
        cache: dict[tuple[int, int], tuple] = {}  # the span's renderer, while its frames are made
        held: dict[str, object] = {}  # its grids by key: the next span starts on the last one's end grid
        for f in wanted:
            progress.check()
            if not frame_is_done(plan, f, layer):
                span = plan.span(f, layer)
                if span not in cache:
                    cache.clear()  # earlier spans are not needed again
                    cache[span] = _span_renderer(plan, layer, span, device, progress, session, held)
                _write_frame(plan, layer, f, span, cache[span], device)
                progress.frames_made += 1
            progress.frames_done += 1
            progress.step()
    return progress


def _span_renderer(plan: Plan, layer: str, span: tuple[int, int], device, progress: Progress, session, held: dict):
    """The engine's PathRenderer over the frames i..j of a span, holding the two stored grids
    (``held``: the grids loaded for the previous span, by key; left holding this span's)."""
    i, j = span
    inputs = [plan.input(f, layer, device) for f in range(i, j + 1)]
    renderer = _sub("paths.schedule").PathRenderer([x.scene for x in inputs], inputs[0].settings)
    renderer.session = session
    entries = [plan.grid_entry(layer, x) for x in span]
    grids = {}
    for e in entries:
        if e["key"] not in grids:
            grids[e["key"]] = held[e["key"]] if e["key"] in held else ensure_grid(plan, e, device, progress)
    held.clear()
    held.update(grids)
    renderer.grids[0], renderer.grids[j - i] = (grids[e["key"]] for e in entries)
    return renderer, inputs


def _write_frame(plan: Plan, layer: str, frame: int, span: tuple[int, int], held, device) -> None:
    renderer, inputs = held
    i, j = span
    inp = inputs[frame - i]
    t0 = time.perf_counter()
    bf = renderer.frame(frame - i, 0, j - i)
    beauty = bf.beauty()
    stats = {"frame_ms": bf.frame_ms, "keys": [i, j], "total_ms": 1e3 * (time.perf_counter() - t0)}
    results = _sub("results")
    meta = results.render_metadata(bf.textures.resolved, inp.settings, bf.textures.info, stats, method="grid-path")
    meta = {key: v for key, v in meta.items() if key != "stats"}
    meta.update({HASH_KEY: inp.content_hash, PARAMS_KEY: inp.params, MAPPING_KEY: list(inp.mapping),
                 SEQUENCE_KEY: plan.sequence_entry(frame, layer)})  # fmt: skip
    _sub("io").write_exr(os.path.join(plan.folder, frame_file(layer, frame)), beauty, None, meta)


__all__ = [
    "FRAME_NAMES", "GRID_FOLDER", "PLAN_NAME", "FrameInput", "Plan", "Progress", "SequenceError", "bake_frames",
    "bake_grids", "check_path", "ensure_grid", "frame_file", "frame_is_done", "grid_file", "grid_key", "load_plan",
    "write_plan",
]  # fmt: skip
