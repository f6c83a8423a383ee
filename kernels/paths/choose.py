"""Exact frames or stored grids for a sequence, chosen by measurement (docs/TRADEOFF.md, "Sequences").

A sequence's frames are *exact* (each frame rendered on its own, from its own grid or per pixel:
no interpolation error) or made between *stored grids* traced at a few key frames
(kernels/paths/schedule.py). A frame between grids saves its grid's trace but costs a blend of two
grids, the edge anti-aliasing of both grids' edges and of the pixels where they disagree, and the
error-bound schedule tests spans. Whether that pays depends on the device, the size, the precision
and the edge samples, so it is measured: ``python -m bench.sequence_cost --table-out`` writes
``kernels/data/sequence.json``, per device class (:func:`device_class`: ``cpu``, or a CUDA card's
name) and per (precision, edge anti-aliasing on or off, size), what an exact frame, a frame between
grids, a grid with its disk summary and a span's test cost on a measured camera path (side by side
in one run, each frame the best of its repeats).

``sequence="auto"`` (the default of ``animate`` and of the add-on's Sequence) chooses exact frames
unless stored grids are predicted cheaper from those measurements for this device class, precision,
edge anti-aliasing and size (the measured size nearest in pixels, within ``SIZE_FACTOR``). The
prediction for N frames and G grids with T span tests is G·(grid + summary + key frame) +
(N − G)·(frame between grids) + T·(test) against N·(exact frame), a frame between grids taken at
the dearer of the two measured spacings; with ``frames_per_grid`` K (no more than the measured
spacing), G = ⌈(N − 1)/K⌉ + 1 and T = 0. With the error bound G and T are only known once scheduled: stored grids then need both
the prediction for the fewest (G = 2, T = 1) and the error-bound schedule measured on the
calibration path to be cheaper than its exact frames, at a bound no tighter than the one
measured; :func:`render_frames` then watches the sequence itself (below). A sequence that no
measurement covers gets exact frames: a choice is never a guess. Before any
measurement is read, what makes stored grids impossible or pointless chooses exact frames:

- the per-pixel method (no grids);
- two frames or fewer (no frame lies between grids);
- a moving camera (``Camera.velocity``, docs/MOTION.md: frames between grids are made for cameras
  at rest);
- a camera that turns or changes its lens between frames (a grid is traced in image space: each
  such frame needs a grid of its own, which an exact frame traces anyway);
- every frame of one grid key (an orbit: exact frames reuse the one grid too, kernels/grid/key.py).

``"exact"`` and ``"grids"`` are kept as asked (grids need the adaptive grid's method and a camera
at rest: refused otherwise). :func:`render_frames` renders a sequence as chosen; where auto chose
stored grids it measures the sequence's own frames after each span, and where a frame between
grids costs more than a key frame's grid and frame (what an exact frame costs), it renders the
rest exactly.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, fields
from typing import Callable

from ..scene import RenderSettings, Scene, ValidationError

TABLE_PATH = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "data", "sequence.json")
SEQUENCES = ("auto", "exact", "grids")
SIZE_FACTOR = 4.0  # a measured size stands for sizes within this factor of its pixel count
LOOK_TOL = 1e-6  # largest |ΔR| entry of two camera orientations counted as one (kernels/paths/plan.py's)
_tables: dict[str, dict] = {}


def sequence_table(path: str = TABLE_PATH) -> dict:
    """The shipped measurements (read once per path); no file: none measured."""
    if path not in _tables:
        try:
            with open(path) as f:
                _tables[path] = json.load(f)
        except FileNotFoundError:
            _tables[path] = {"classes": {}}
    return _tables[path]


def device_class(device: str | None) -> tuple[str, str]:
    """(class, card) of the device a sequence renders on: ``cpu`` for any CPU (the measured ratios
    are the kernels' on a CPU of this project's kind), a CUDA card by its name."""
    from ..variant import device_name, resolve_variant

    v = resolve_variant(device, "float32")
    card = device_name(v)
    return ("cpu" if not v.is_cuda else card), card


@dataclass(frozen=True)
class SequenceChoice:
    """How a sequence's frames are made and why (a report's ``sequence_choice``)."""

    sequence: str  # "exact" or "grids"
    source: str  # "auto" or "explicit"
    reason: str
    device_class: str | None = None
    measured: dict | None = None  # the measurement the choice read (kernels/data/sequence.json)
    predicted_ms: dict | None = None  # {"exact": ..., "grids": ...} for this sequence
    error_bound: float | None = None
    frames_per_grid: int | None = None

    @property
    def grids(self) -> bool:
        return self.sequence == "grids"

    @property
    def message(self) -> str:
        """One line for the command line and the add-on."""
        return f"sequence {'stored grids' if self.grids else 'exact frames'} ({self.source}: {self.reason})"

    def as_dict(self) -> dict:
        return asdict(self)


def _settings_key(settings: RenderSettings) -> str:
    return json.dumps({f.name: getattr(settings, f.name) for f in fields(settings) if f.name not in ("device", "look")},
                      sort_keys=True, default=str)  # fmt: skip


def same_image(a: RenderSettings, b: RenderSettings) -> bool:
    """One projection for both: the same settings but the device, the camera's orientation within
    LOOK_TOL."""
    if _settings_key(a) != _settings_key(b):
        return False
    identity = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    return max(abs(p - q) for p, q in zip(a.look or identity, b.look or identity)) <= LOOK_TOL


def _grid_count(frames: int, frames_per_grid: int | None) -> tuple[int, int, str]:
    """(grids, span tests, how known) of a schedule before it is made."""
    if frames_per_grid is not None:
        return math.ceil((frames - 1) / max(1, int(frames_per_grid))) + 1, 0, f"a grid every {int(frames_per_grid)} frames"
    return 2, 1, "the fewest an error-bound schedule can make (2 grids, 1 test)"


def measured_row(table: dict, cls: str, settings: RenderSettings) -> tuple[dict | None, str]:
    """(the measurement of ``cls`` for ``settings``' precision, edge anti-aliasing and the nearest
    size within SIZE_FACTOR, or None; what was or was not found)."""
    entry = table.get("classes", {}).get(cls)
    if entry is None:
        return None, f"no sequence measured on {cls} (kernels/data/sequence.json: python -m bench.sequence_cost --table-out)"
    aa = settings.samples > 1
    rows = [r for r in entry["rows"] if r["precision"] == settings.precision and (r["samples"] > 1) == aa]
    pixels = settings.width * settings.height
    if rows:
        best = min(rows, key=lambda r: abs(math.log(r["width"] * r["height"] / pixels)))
        if abs(math.log(best["width"] * best["height"] / pixels)) <= math.log(SIZE_FACTOR):
            return best, f"{cls} ({entry.get('card', cls)}, {best.get('commit', entry.get('commit', '?'))})"
    aa_text = "with edge anti-aliasing" if aa else "without edge anti-aliasing"
    return None, f"no sequence of {settings.precision} {aa_text} measured on {cls} within {SIZE_FACTOR:g}x of {settings.width}x{settings.height} pixels"


def _ms(x: float) -> str:
    return f"{x:.0f} ms" if x >= 10.0 else f"{x:.2g} ms"


def predict(row: dict, frames: int, grids: int, tests: int) -> dict:
    """Predicted ms of ``frames`` exact frames and of the same on ``grids`` stored grids with
    ``tests`` span tests, from a measurement ``row`` (module docstring)."""
    exact = frames * row["exact_frame_ms"]
    between = max(0, frames - grids)
    stored = grids * (row["grid_ms"] + row["summary_ms"] + row["key_frame_ms"]) + between * row["interp_frame_ms"] + tests * row["test_ms"]
    return {"exact": exact, "grids": stored}


def _why_exact(scenes: list[Scene], settings: list[RenderSettings]) -> str | None:
    """What makes stored grids impossible or pointless for these frames (module docstring), else None."""
    from ..grid.key import GridSpec, content_hash, grid_key
    from ..pipeline import resolve_render

    if settings[0].method != "grid":
        return "the per-pixel method has no grids to interpolate"
    if len(scenes) <= 2:
        return f"{len(scenes)} frame{'s' if len(scenes) != 1 else ''}: no frame lies between grids"
    for k, sc in enumerate(scenes):
        if sc.camera.moving:
            return f"frame {k}'s camera moves: frames between grids are made for cameras at rest (docs/MOTION.md)"
    for k in range(1, len(settings)):
        if not same_image(settings[k - 1], settings[k]):
            return (f"the camera turns or changes its lens at frame {k}: a grid is traced in image space, so each such frame "
                    "needs a grid of its own, which an exact frame traces anyway")  # fmt: skip
    keys = {content_hash(grid_key(GridSpec.of(resolve_render(sc, st), st))) for sc, st in zip(scenes, settings)}
    if len(keys) == 1:
        return "every frame has the same grid (the camera only turns about the spin axis): exact frames reuse it"
    return None


def choose_sequence(
    scenes: list[Scene], settings: RenderSettings | list[RenderSettings], sequence: str = "auto", error_bound: float | None = None,
    frames_per_grid: int | None = None, table: dict | None = None,
) -> SequenceChoice:  # fmt: skip
    """How to make the frames of ``scenes`` (``settings``: one for all, or one a frame; validated,
    precision settled): module docstring. Raises ValidationError for an unknown ``sequence``,
    both spacings, or stored grids asked for where there can be none."""
    if sequence not in SEQUENCES:
        raise ValidationError(f"sequence must be one of {', '.join(SEQUENCES)}, got {sequence!r}")
    if error_bound is not None and frames_per_grid is not None:
        raise ValidationError("give an error bound or frames per grid, not both: one spaces the grids")
    if not scenes:
        raise ValidationError("a sequence needs at least one frame")
    per_frame = list(settings) if isinstance(settings, (list, tuple)) else [settings] * len(scenes)
    spacing = {"error_bound": error_bound, "frames_per_grid": frames_per_grid}
    if sequence == "exact":
        if error_bound is not None or frames_per_grid is not None:
            raise ValidationError("an error bound or frames per grid spaces stored grids: leave it out for exact frames")
        return SequenceChoice("exact", "explicit", "asked for")
    if sequence == "grids":
        if per_frame[0].method != "grid":
            raise ValidationError("stored grids need the adaptive grid (method grid)")
        return SequenceChoice("grids", "explicit", "asked for", **spacing)
    why = _why_exact(scenes, per_frame)
    if why is not None:
        return SequenceChoice("exact", "auto", why)
    return choose_measured(per_frame[0], len(scenes), error_bound, frames_per_grid, table)


def choose_measured(settings: RenderSettings, frames: int, error_bound: float | None = None, frames_per_grid: int | None = None,
                    table: dict | None = None) -> SequenceChoice:  # fmt: skip
    """Auto's choice from the measurements alone (module docstring), for ``frames`` frames of
    ``settings`` where nothing else rules stored grids out."""
    from ..quality import DEFAULT_ERROR_BOUND

    cls, _card = device_class(settings.device)
    row, where = measured_row(sequence_table() if table is None else table, cls, settings)
    if row is None:
        return SequenceChoice("exact", "auto", where, cls)
    grids, tests, how = _grid_count(frames, frames_per_grid)
    ms = predict(row, frames, grids, tests)
    ratio = row["interp_frame_ms"] / row["exact_frame_ms"]
    size = f"{row['width']}x{row['height']} {row['precision']}, {row['samples']} edge samples"
    said = (f"a frame between grids measured {_ms(row['interp_frame_ms'])} against {_ms(row['exact_frame_ms'])} exact "
            f"({ratio:.2f}x) at {size} on {where}; {frames} frames on {how}: predicted {ms['grids'] / 1e3:.3g} s "
            f"against {ms['exact'] / 1e3:.3g} s exact")  # fmt: skip
    pays = ms["grids"] < ms["exact"]
    if frames_per_grid is not None and pays and int(frames_per_grid) > row.get("frames_per_grid", 0):
        said += f"; spans of {int(frames_per_grid)} frames are longer than measured ({row.get('frames_per_grid')}: more to anti-alias)"
        pays = False
    if frames_per_grid is None and pays:  # the schedule's grids and tests are not known before it runs: as measured
        bound = DEFAULT_ERROR_BOUND if error_bound is None else float(error_bound)
        if bound < row["bound"] * (1.0 - 1e-9):
            said += f"; the error bound {bound:.3g} is tighter than the one measured ({row['bound']:.3g}: more grids and tests)"
            pays = False
        else:
            bounded, exact = row["bound_total_ms"], row["exact_total_ms"]
            said += (f"; the error-bound schedule measured {bounded / 1e3:.3g} s against {exact / 1e3:.3g} s exact on "
                     f"{row['frames']} frames of the measured path")  # fmt: skip
            pays = bounded < exact
    if not pays:
        return SequenceChoice("exact", "auto", said, cls, row, ms)
    return SequenceChoice("grids", "auto", said, cls, row, ms, error_bound, frames_per_grid)


# ---------------------------------------------------------------------------------------------
# Rendering a sequence as chosen


@dataclass
class SequenceRun:
    """What :func:`render_frames` did: the choice, and where auto's stored grids gave way to
    exact frames (the first exact frame and why), the schedule's report."""

    choice: SequenceChoice
    switched_at: int | None = None
    switch_reason: str | None = None
    path: object = None  # the PathRenderer, where frames were made between grids
    keys: list[int] | None = None


def grids_pay(path) -> tuple[bool, str]:
    """Whether the frames made between grids so far cost less than the key frames' grids and
    frames (what exact frames cost), measured on this sequence (``path``: a PathRenderer after
    at least one span)."""
    r = path.report
    keys = set(r.keys)
    key_ms = [r.frame_ms[x] for x, k in enumerate(r.made) if k in keys]
    mid_ms = [r.frame_ms[x] for x, k in enumerate(r.made) if k not in keys]
    if not key_ms or not mid_ms or not r.grid_ms:
        return True, "nothing measured yet"
    exact = sum(r.grid_ms) / len(r.grid_ms) + sum(key_ms) / len(key_ms)
    between = (sum(mid_ms) + r.test_ms + sum(r.summary_ms)) / len(mid_ms)
    ok = between < exact
    return ok, (f"frames between grids cost {_ms(between)} each (tests and summaries included) against {_ms(exact)} for a key "
                f"frame's grid and frame, measured on this sequence's first {len(r.made)} frames")  # fmt: skip


def render_frames(
    scenes: list[Scene], settings: RenderSettings, choice: SequenceChoice, on_frame: Callable[[int, object], None], *, session=None,
    aovs=None, beauty_dtype: str = "float32", progress=None,
) -> SequenceRun:  # fmt: skip
    """Render ``scenes`` (one ``settings``, validated and settled) as ``choice`` says,
    ``on_frame(k, RenderResult)`` for each in order (module docstring)."""
    from ..pipeline import render
    from ..session import Session
    from .schedule import PathRenderer

    session = Session() if session is None else session
    run = SequenceRun(choice)
    start = 0
    if choice.grids:
        path = PathRenderer(scenes, settings, session=session, progress=progress)
        run.path = path

        def keep_going(p) -> bool:
            if choice.source != "auto":
                return True
            ok, why = grids_pay(p)
            if not ok:
                run.switch_reason = why
            return ok

        run.keys = path.run(on_frame, choice.error_bound, choice.frames_per_grid, aovs=aovs, beauty_dtype=beauty_dtype, keep_going=keep_going)
        start = path.report.made[-1] + 1
        if start < len(scenes):
            run.switched_at = start
        path.grids.clear()
    for k in range(start, len(scenes)):
        t0 = time.perf_counter()
        result = render(scenes[k], settings, progress, session=session, aovs=aovs, beauty_dtype=beauty_dtype)
        result.stats["wall_ms"] = 1e3 * (time.perf_counter() - t0)
        on_frame(k, result)
    return run


__all__ = [
    "SEQUENCES", "SIZE_FACTOR", "TABLE_PATH", "SequenceChoice", "SequenceRun", "choose_measured", "choose_sequence", "device_class", "grids_pay",
    "measured_row", "predict", "render_frames", "same_image", "sequence_table",
]  # fmt: skip
