"""Where along a camera path grids are traced: by an error bound, or every K frames.

:func:`render_path` renders the frames of a path (one scene per frame, the same settings) from
grids traced at a few key frames, every other frame interpolated between the two key frames
around it (kernels/paths/interpolate.py). The key frames come from the error bound (beyond the
thesis, which spaces grids by hand): grids at both ends; for each span, the frame in its middle
is interpolated and compared with an exact trace of a sparse set of its pixels (``probes``); the
span is split there when the interpolated frame's mean sRGB error exceeds the error the key
frames' own grids have against the same kind of exact trace by more than ``error_bound``.
``frames_per_grid`` K instead puts a grid on every K-th frame (the thesis' uniform spacing).
Each key frame's grid gets its disk summary once (kernels/paths/summary.py) and each span its
matched summaries once; frames between grids are warped by them (``warp=False``: cross-faded).

With ``settings.samples`` > 1 every frame, key frames included, has its edge pixels traced
exactly from its own camera (kernels/antialias.py), as a still's are; spans are judged on the
frames before that (the probes are one exact ray per pixel, not a pixel's box filter, and the
schedule does not depend on ``samples``).

Frames whose camera differs from a key frame's only in φ use that grid turned: frames of equal
grid keys (kernels/grid/key.py) share one grid, so an orbit needs one grid whatever the bound.
A grid source (kernels/grid/store.py: in memory or in a folder) hands the renderer a grid stored
under a frame's key instead of a new trace, and keeps each grid it traces.

:meth:`PathRenderer.run` schedules and renders in one pass: the spans are tested depth first, left
to right, and a span's frames are made as soon as its test passes, so the frames come out in
order and the frames a test made (the key frames' own frames, the middle frame of a span kept)
are the frames output, edge anti-aliasing added: only the middle frames of the spans that were
split are made for the test alone. Their pixels are those of ``schedule`` then ``render``. The
frames a test made are held (each with buffers of its own) within ``HELD_BYTES``, or on a CUDA
device ``HELD_FRACTION`` of its free memory where that is more; beyond it they are made again.
"""

from __future__ import annotations

import math
import time
import weakref
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np
import warp as wp

from ..grid import AdaptiveGrid
from ..grid.frame import GRID_AOV_NAMES
from ..grid.key import GridSpec, content_hash, grid_key, grid_levels
from ..grid.store import GridSource
from ..io import to_preview
from ..pipeline import resolve_render
from ..pixel import shade
from ..projection import Projection
from ..quality import DEFAULT_ERROR_BOUND
from ..resolved import Resolved
from ..results import RenderResult, half_beauty, render_metadata
from ..scene import Camera, RenderSettings, Scene, ValidationError
from ..session import Session
from ..textures import SceneTextures
from ..tracer import Tracer
from .interpolate import BlendFrame
from .summary import DEFAULT_ANGLES, DEFAULT_MAX_SEGMENTS, DEFAULT_SAMPLES, DiskSummary, check_summary_options, stretch, summary_origin

DEFAULT_PROBES = 4096  # pixels traced exactly to judge a span
HELD_BYTES = 1 << 30  # memory the frames made by span tests may hold until they are output (PathRenderer.run) ...
HELD_FRACTION = 0.25  # ... or on a CUDA device this share of its free memory, where more (a 4K frame holds 0.5 GB)


@dataclass
class PathReport:
    keys: list[int] = field(default_factory=list)  # frames with a grid of their own
    probes: list[dict] = field(default_factory=list)  # span tests: (i, m, j, error, baseline, split)
    grid_ms: list[float] = field(default_factory=list)
    frame_ms: list[float] = field(default_factory=list)
    rays_traced: int = 0
    probe_rays: int = 0
    summary_ms: list[float] = field(default_factory=list)  # disk summaries built (one per grid)
    aa_rays: int = 0  # sub-pixel rays of the frames' edge pixels (settings.samples > 1)
    test_ms: float = 0.0  # time spent judging spans (their frames and exact probes), reused frames included
    test_frames: int = 0  # frames made to judge spans
    reused_frames: int = 0  # of those, output as frames of the sequence (PathRenderer.run)
    made: list[int] = field(default_factory=list)  # the frames output, in order


def camera_path(start: Camera, end: Camera, frames: int) -> list[Camera]:
    """Frame k of N at t = k/(N − 1) on the straight line from ``start`` to ``end`` in (r, θ, φ)
    (both ends included; one frame: ``start``)."""
    if frames == 1:
        return [replace(start)]
    out = []
    for k in range(frames):
        t = k / (frames - 1)
        out.append(Camera(*((1.0 - t) * a + t * b for a, b in ((start.r, end.r), (start.theta, end.theta), (start.phi, end.phi)))))
    return out


def _alpha(scenes: list[Scene], i: int, j: int, k: int) -> float:
    """Where frame k lies between key frames i and j: its camera projected on the segment between
    theirs in (ln r, θ) (the ends exactly 0 and 1)."""
    if k == i:
        return 0.0
    if k == j:
        return 1.0
    ci, cj, ck = (scenes[x].camera for x in (i, j, k))
    d = np.array([math.log(cj.r / ci.r), cj.theta - ci.theta])
    e = np.array([math.log(ck.r / ci.r), ck.theta - ci.theta])
    n2 = float(d @ d)
    return float(np.clip(e @ d / n2, 0.0, 1.0)) if n2 > 0.0 else (k - i) / (j - i)


def new_grid(res: Resolved, settings: RenderSettings) -> AdaptiveGrid:
    """An unbuilt grid of a resolved scene, laid out as a path traces it (its key:
    kernels/grid/key.py's ``GridSpec.of``)."""
    return AdaptiveGrid(Tracer(res), settings, *grid_levels(settings), settings.deform_bound)


class PathRenderer:
    """Grids and frames of one path (``scenes``: one per frame; ``settings``: method grid;
    ``session``: the engine session whose textures and page-locked frame buffers it uses, None:
    its own; ``grids``: where grids are looked up by key before one is traced, and kept once
    traced (kernels/grid/store.py), None: nowhere; ``progress``: told within each grid's trace,
    returning False cancels it (RenderCancelled))."""

    def __init__(
        self, scenes: list[Scene], settings: RenderSettings, probes: int = DEFAULT_PROBES, seed: int = 0, warp: bool = True,
        angles: int = DEFAULT_ANGLES, samples: int = DEFAULT_SAMPLES, max_segments: int = DEFAULT_MAX_SEGMENTS,
        session: Session | None = None, grids: GridSource | None = None, progress: Callable[[float], bool] | None = None,
        first_frame: int = 0,
    ):  # fmt: skip
        """``warp``: frames between grids read each grid where the shadow's and the disk's edges
        lie (kernels/paths/summary.py, with ``angles``, ``samples``, ``max_segments``); False:
        each grid at the pixel itself (edges cross-fade). ``first_frame``: the number of the
        first frame, in messages."""
        check_summary_options(angles, samples, max_segments)
        self.warp, self.summary_options = bool(warp), (int(angles), int(samples), int(max_segments))
        self._summaries: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # grid -> its summary (or None)
        self._stretches: dict[tuple[int, int], object] = {}
        self._origin = False  # the walks' origin, found once (one projection)
        if not scenes:
            raise ValidationError("a path needs at least one frame")
        self.scenes = scenes
        self.settings = settings
        self.levels = grid_levels(settings)
        self.resolved = []  # every frame's scene, validated and resolved once
        for k, sc in enumerate(scenes):
            try:
                self.resolved.append(resolve_render(sc, settings))
            except ValidationError as e:
                raise ValidationError(f"frame {first_frame + k}: {e}") from None
            if sc.camera.moving:  # the blend shades with the cameras at rest (kernels/paths/interpolate.py)
                raise ValidationError(
                    f"frame {first_frame + k}: frames between grids are made for cameras at rest; a moving camera's frames are each "
                    "rendered from their own grid (exact frames: --sequence exact or auto; docs/MOTION.md)"
                )  # fmt: skip
        self.keys = [content_hash(grid_key(GridSpec.of(res, settings))) for res in self.resolved]  # frames of equal keys share a grid
        self.source = grids
        self.progress = progress
        self.session = Session() if session is None else session  # textures, page-locked frame buffers
        self.grids: dict[int, AdaptiveGrid] = {}
        self.obtained: dict[str, int] = {}  # grid key -> the frame whose grid was traced (or found in ``grids``) first
        self.report = PathReport()
        self._baseline: dict[int, float] = {}
        self._out = None  # the frames' output buffers, allocated once
        self._looks = None  # the probe pixels' look directions
        self._holding = False  # span tests hold their frames for output (run)
        self._budget: int | None = None  # bytes they may hold (_held_budget)
        self._held: dict[tuple[int, int, int], BlendFrame] = {}  # (k, i, j) -> frame k of span (i, j), made by a test
        n = settings.width * settings.height
        rng = np.random.default_rng(seed)
        self.probe_pixels = np.sort(rng.choice(n, size=min(probes, n), replace=False)).astype(np.int32)
        self._probe_index: wp.array | None = None  # probe_pixels on the frames' device (_probe_rgba)

    # -- grids ------------------------------------------------------------------------------
    def grid(self, k: int) -> AdaptiveGrid:
        """The grid of key frame k: one shared by the frames of its key, found in the grid source
        or traced once (and then kept there)."""
        if k not in self.grids:
            key = self.keys[k]
            same = [g for x, g in self.grids.items() if self.keys[x] == key]
            if same:
                self.grids[k] = same[0]
                return same[0]
            g = None if self.source is None else self.source.get(key, lambda: self._new_grid(k))
            if g is None:
                g = self._new_grid(k)
                t0 = time.perf_counter()
                g.build(self.progress)
                self.report.grid_ms.append(1e3 * (time.perf_counter() - t0))
                self.report.rays_traced += g.rays_traced
                if self.source is not None:
                    self.source.put(key, g)
            self.obtained.setdefault(key, k)
            self.grids[k] = g
        return self.grids[k]

    def _new_grid(self, k: int) -> AdaptiveGrid:
        return new_grid(self.resolved[k], self.settings)

    def _textures(self, k: int) -> SceneTextures:
        return SceneTextures(self.resolved[k], cache=self.session.textures)

    def _probe_looks(self, variant) -> wp.array:
        """The probe pixels' look directions: the same for every frame of the path (one projection),
        gathered once."""
        if self._looks is None:
            looks = Projection.of(self.settings).pixel_looks(variant)
            self._looks = wp.array(looks.numpy()[self.probe_pixels], dtype=variant.vec3, device=variant.device)
        return self._looks

    def summary(self, k: int) -> DiskSummary | None:
        """The disk summary of key frame k's grid (built once), None without the warp or when no
        pixel looks at the hole."""
        g = self.grid(k)
        if g not in self._summaries:
            if self._origin is False:
                looks = Projection.of(self.settings).pixel_looks(g.variant).numpy()
                self._origin = summary_origin(looks, self.settings.width) if self.warp else None
            s = None
            if self._origin is not None:
                t0 = time.perf_counter()
                s = DiskSummary(g, self._origin, *self.summary_options).build()
                wp.synchronize_device(g.variant.device)
                self.report.summary_ms.append(1e3 * (time.perf_counter() - t0))
            self._summaries[g] = s
        return self._summaries[g]

    def _stretch(self, i: int, j: int):
        if (i, j) not in self._stretches:
            a, b = self.grid(i), self.grid(j)
            self._stretches[(i, j)] = None if a is b else stretch(self.summary(i), self.summary(j), a.variant.device)
        return self._stretches[(i, j)]

    def frame(self, k: int, i: int, j: int, antialias: bool = True) -> BlendFrame:
        """Frame k made from the grids of key frames i ≤ k ≤ j; with ``antialias`` and
        ``settings.samples`` > 1 its edge pixels are traced exactly from frame k's camera
        (kernels/antialias.py; the stats in ``aa_stats``)."""
        bf = self._blend(k, i, j)
        if antialias:
            self._antialias(bf)
        else:
            bf.aa_stats = {}
        return bf

    def _blend(self, k: int, i: int, j: int, own: bool = False) -> BlendFrame:
        """Frame k between the grids of key frames i and j, before edge anti-aliasing; ``own``: in
        buffers of its own (a frame held until it is output), else in the renderer's one pair."""
        a, b = self.grid(i), self.grid(j)
        phi = self.scenes[k].camera.phi
        alpha = _alpha(self.scenes, i, j, k)
        ends = alpha in (0.0, 1.0)  # a grid's own frame: read at the pixel itself, no summary needed
        bf = BlendFrame(a, b, self._textures(k), None if own else self._out, None if ends else self._stretch(i, j))
        if not own:
            self._out = (bf.rgba, bf.aov)
        bf.generate(alpha, phi - a.built_phi, phi - b.built_phi)
        bf.aa_stats = {}
        return bf

    def _antialias(self, bf: BlendFrame) -> None:
        if self.settings.samples > 1:
            bf.aa_stats = bf.supersample_edges(Tracer(bf.textures.resolved), self.settings.samples)
            self.report.aa_rays += bf.aa_stats["aa_rays"]

    # -- judging a span -----------------------------------------------------------------------
    def exact_probes(self, k: int) -> np.ndarray:
        """sRGB (0..1) of the probe pixels of frame k traced exactly, one ray each."""
        textures = self._textures(k)
        res = textures.resolved
        batch = Tracer(res).trace(self._probe_looks(res.variant))
        rgba, _ = shade(textures, batch)
        self.report.probe_rays += len(self.probe_pixels)
        return to_preview(rgba.numpy()[None, :, :])[0].astype(np.float64) / 255.0

    def probe_error(self, image: np.ndarray, exact: np.ndarray) -> float:
        """Mean |ΔsRGB| at the probe pixels of a frame's (H, W, 4) ``image`` against ``exact``."""
        return self._probe_error(image.reshape(-1, 4)[self.probe_pixels], exact)

    @staticmethod
    def _probe_error(probes: np.ndarray, exact: np.ndarray) -> float:
        got = to_preview(probes[None])[0].astype(np.float64) / 255.0
        return float(np.abs(got - exact).mean())

    def _probe_rgba(self, rgba: wp.array) -> np.ndarray:
        """The probe pixels of a frame's RGBA, gathered on its device: (P, 4) float32 on the host
        (a whole 4K frame crossing to the host for them cost most of a span's test on a GPU)."""
        if self._probe_index is None or self._probe_index.device != rgba.device:
            self._probe_index = wp.array(self.probe_pixels, dtype=wp.int32, device=rgba.device)
        return np.asarray(rgba[self._probe_index].numpy(), dtype=np.float32).reshape(-1, 4)

    def _frame_bytes(self) -> int:
        n = self.settings.width * self.settings.height
        return n * (16 + 4 * len(GRID_AOV_NAMES))

    def _held_budget(self) -> int:
        """Bytes the held test frames may take (HELD_BYTES, HELD_FRACTION), measured once a run."""
        if self._budget is None:
            from ..memory import device_free

            free = device_free(str(self.resolved[0].variant.device))
            self._budget = max(HELD_BYTES, int(HELD_FRACTION * free)) if free else HELD_BYTES
        return self._budget

    def _test_frame(self, k: int, i: int, j: int) -> BlendFrame:
        """Frame k between key frames i and j for a span's test (no edge anti-aliasing): held for
        output where ``run`` holds test frames and their budget allows, else in the shared buffers."""
        hold = self._holding and (len(self._held) + 1) * self._frame_bytes() <= self._held_budget()
        bf = self._blend(k, i, j, own=hold)
        self.report.test_frames += 1
        if hold:
            self._held[(k, i, j)] = bf
        return bf

    def _test_error(self, k: int, i: int, j: int) -> float:
        bf = self._test_frame(k, i, j)
        return self._probe_error(self._probe_rgba(bf.rgba), self.exact_probes(k))

    def test_span(self, i: int, j: int, error_bound: float) -> int | None:
        """The frame at which span (i, j) is split to keep its added error within
        ``error_bound`` (its middle), or None where it passes (module docstring)."""
        if j - i < 2 or self.keys[i] == self.keys[j]:
            return None
        t0 = time.perf_counter()
        m = (i + j) // 2
        for x in (i, j):  # the key frames' own error against the exact probes (footprint filtering, grid)
            if x not in self._baseline:
                self._baseline[x] = self._test_error(x, x, x)
        baseline = max(self._baseline[i], self._baseline[j])
        error = self._test_error(m, i, j)
        split = error - baseline > error_bound
        if split:
            self._held.pop((m, i, j), None)  # made for the test alone
        self.report.probes.append({"span": [i, j], "middle": m, "error": error, "baseline": baseline, "split": split})
        self.report.test_ms += 1e3 * (time.perf_counter() - t0)
        return m if split else None

    def split(self, i: int, j: int, error_bound: float) -> list[int]:
        """Key frames in (i, j) that keep every span's added error within ``error_bound``."""
        m = self.test_span(i, j, error_bound)
        if m is None:
            return []
        return self.split(i, m, error_bound) + [m] + self.split(m, j, error_bound)

    @staticmethod
    def _bound(error_bound: float | None) -> float:
        bound = DEFAULT_ERROR_BOUND if error_bound is None else float(error_bound)
        if not (bound > 0.0 and math.isfinite(bound)):
            raise ValidationError(f"error bound must be a positive number, got {error_bound!r}")
        return bound

    def _uniform(self, frames_per_grid: int, error_bound: float | None) -> list[int]:
        if error_bound is not None:
            raise ValidationError("give an error bound or frames per grid, not both: one spaces the grids")
        if isinstance(frames_per_grid, bool) or not isinstance(frames_per_grid, (int, np.integer)) or frames_per_grid < 1:
            raise ValidationError(f"frames per grid must be an integer of at least 1, got {frames_per_grid!r}")
        n = len(self.scenes)
        return sorted(set(range(0, n, int(frames_per_grid))) | {n - 1})

    def schedule(self, error_bound: float | None = None, frames_per_grid: int | None = None) -> list[int]:
        """The key frames that get a traced grid: every ``frames_per_grid``-th (and the last), or
        as few as keep the interpolation's added error within ``error_bound`` (default
        DEFAULT_ERROR_BOUND); one of the two."""
        n = len(self.scenes)
        if frames_per_grid is not None:
            keys = self._uniform(frames_per_grid, error_bound)
        else:
            keys = sorted({0, n - 1} | set(self.split(0, n - 1, self._bound(error_bound))))
        self.report.keys = keys
        return keys

    # -- frames -------------------------------------------------------------------------------
    def render(self, keys: list[int], on_frame: Callable[[int, RenderResult], None], aovs=None, beauty_dtype: str = "float32") -> None:
        """Render every frame from the key frames' grids; ``on_frame(k, result)`` for each
        (``beauty_dtype`` as for ``kernels.render``)."""
        spans = list(zip(keys, keys[1:])) or [(keys[0], keys[0])]
        for i, j in spans:
            self._render_span(i, j, j == keys[-1], on_frame, aovs, beauty_dtype)

    def run(self, on_frame: Callable[[int, RenderResult], None], error_bound: float | None = None, frames_per_grid: int | None = None,
            aovs=None, beauty_dtype: str = "float32", keep_going: Callable[[PathRenderer], bool] | None = None) -> list[int]:  # fmt: skip
        """Schedule and render in one pass (module docstring): the frames, in order, as
        ``schedule`` then ``render`` make them, the frames the span tests made output rather than
        made again. ``keep_going(self)`` is asked after each span's frames: False stops there
        (``report.made`` lists the frames output). Returns the key frames scheduled so far."""
        n = len(self.scenes)
        if frames_per_grid is not None:
            keys = self.schedule(None, frames_per_grid)
            spans = list(zip(keys, keys[1:])) or [(0, 0)]
            for i, j in spans:
                self._render_span(i, j, j == n - 1, on_frame, aovs, beauty_dtype)
                if j != n - 1 and keep_going is not None and not keep_going(self):
                    break
            return keys
        bound = self._bound(error_bound)
        keys = [0]
        self.report.keys = keys
        self._holding, self._held = True, {}
        try:
            stack = [(0, n - 1)]
            while stack:
                i, j = stack.pop()
                m = self.test_span(i, j, bound)
                if m is not None:
                    stack += [(m, j), (i, m)]  # the left half first
                    continue
                if j != keys[-1]:
                    keys.append(j)
                self._render_span(i, j, j == n - 1, on_frame, aovs, beauty_dtype)
                if j != n - 1 and keep_going is not None and not keep_going(self):
                    break
        finally:
            self._holding = False
            self._held.clear()
        return keys

    def _render_span(self, i: int, j: int, last: bool, on_frame, aovs, beauty_dtype: str) -> None:
        """Frames i..j − 1 of span (i, j), and j too where it ends the path (``last``)."""
        half = half_beauty(beauty_dtype)
        for k in range(i, (j if last else j - 1) + 1):
            t0 = time.perf_counter()
            bf = self._take(k, i, j)
            tested = bf is not None  # made by a span's test (its blend timed there, in test_ms)
            if bf is None:
                bf = self._blend(k, i, j)
            self._antialias(bf)
            res = bf.textures.resolved
            stats = {"frame_ms": bf.frame_ms, "keys": [i, j], "alpha": _alpha(self.scenes, i, j, k), "test_frame": tested, **bf.aa_stats}
            result = RenderResult(
                beauty=bf.beauty(self.session.host, half), aovs=bf.aovs(aovs, self.session.host), stats=stats,
                metadata=render_metadata(res, self.settings, bf.textures.info, stats, method="grid-path"),
            )  # fmt: skip
            stats["wall_ms"] = 1e3 * (time.perf_counter() - t0)
            self.report.frame_ms.append(stats["wall_ms"])
            self.report.made.append(k)
            on_frame(k, result)
        for x in [x for x in self.grids if x < j]:
            del self.grids[x]
        self._stretches.pop((i, j), None)  # grids behind the path are not needed again (a shared one stays referenced)

    def _take(self, k: int, i: int, j: int) -> BlendFrame | None:
        """A held test frame that is frame k of span (i, j): the span's own middle frame, or a key
        frame's own frame (at α = 0 or 1 a frame reads its one grid at the pixel itself, whichever
        the other grid is)."""
        if not self._held:
            return None
        bf = self._held.pop((k, i, j), None)
        if bf is None and k in (i, j):
            bf = self._held.pop((k, k, k), None)
        if bf is not None:
            self.report.reused_frames += 1
        return bf


__all__ = ["DEFAULT_ERROR_BOUND", "PathRenderer", "PathReport", "camera_path", "new_grid"]
