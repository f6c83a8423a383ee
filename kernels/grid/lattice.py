"""The grid's lattice on the device: which points a level traces, and :class:`AdaptiveGrid`.

Layout (stable API; later work interpolates two grids and summarises the disk from them)
    *Lattice.* All points live on the finest lattice: ``nx × ny`` finest blocks of
    ``finest_px = 2**(P − max_level)`` pixels, points ``gw × gh`` with ``gh = ny + 1`` and
    ``gw = nx`` (equirect: column nx is column 0) or ``nx + 1`` (pinhole). Lattice point
    (gx, gy) has index ``p = gy·gw + gx`` and sits at continuous pixel position
    ``(gx·finest_px + o, gy·finest_px + o)`` with ``o = sample_offset`` (0: pixel corners, the
    normal mode; ½: pixel centres, a verification mode in which a uniform max-level grid traces
    exactly the per-pixel renderer's rays).
    *Points* (length gw·gh): ``points``, one :data:`~kernels.tracer.RayRecord` per lattice point
    (valid where ``point_level ≥ 0``; ``point_level`` is the level at which the point was
    traced, −1 never) — exactly what ``trace_kernel`` wrote for its ray, copied to its lattice
    point. The behind fields describe what lies behind a see-through disk ([Z23] §4.2.5).
    *Block states* (int32, one array for all levels; level l's nbx_l × nby_l blocks, row-major,
    start at ``level_offset[l − min_level]``; nbx_l = nx >> (max_level − l)): ``ABSENT`` (−1,
    the parent is a leaf), ``LEAF`` (0), ``REFINED`` (1), ``REFINED_DISK_EDGE`` (2, refined by a
    disk-edge rule). Block (bx, by) of level l has corners at lattice (bx·k, by·k) … ((bx+1)·k,
    (by+1)·k), k = 2^(max_level − l); its children are blocks (2bx…2bx+1, 2by…2by+1) of l + 1.
"""

from __future__ import annotations

import dataclasses
import os
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import warp as wp

from ..projection import Projection, ProjectionParams, look_direction
from ..scene import RenderSettings
from ..tracer import BEHIND_FIELDS, RECORD_FIELDS, RayBatch, RayRecord, RenderCancelled, TraceParams, Tracer
from ..variant import MODULE_OPTIONS, ScalarTypes, Variant, device_stream_lock, kernel_options, precision_kernel, precision_struct
from .key import content_hash, grid_bounds, grid_key
from .levels import check_levels, pixel_level
from .refine import REFINED, LevelArgs, RefineParams, classify_behind_kernel, classify_kernel, dilate_disk_edge_kernel

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)


@precision_struct
def LatticeParams(t: ScalarTypes):
    class LatticeParams:
        """Where lattice points sit in the image."""

        gw: int  # lattice points across
        finest_px: t.scalar  # pixels per finest block
        offset: t.scalar  # sample offset: 0 pixel corners, ½ pixel centres

    return LatticeParams


@wp.func
def mark_point(need: wp.array(dtype=wp.int32), ncx: int, wrap: int, cx: int, cy: int):
    x = cx
    if wrap != 0:
        x = cx % ncx
    need[cy * ncx + x] = 1  # concurrent writes of the same value: benign


@wp.kernel
def mark_children_kernel(nbx: int, ncx: int, wrap: int, state: wp.array(dtype=wp.int32), need: wp.array(dtype=wp.int32)):
    """Flag the five new points of each refined block (candidate space of the next level)."""
    t = wp.tid()
    if state[t] < REFINED:
        return
    cx = 2 * (t % nbx)
    cy = 2 * (t // nbx)
    mark_point(need, ncx, wrap, cx + 1, cy)
    mark_point(need, ncx, wrap, cx, cy + 1)
    mark_point(need, ncx, wrap, cx + 1, cy + 1)
    mark_point(need, ncx, wrap, cx + 2, cy + 1)
    mark_point(need, ncx, wrap, cx + 1, cy + 2)


@wp.kernel
def count_kernel(n: int, need: wp.array(dtype=wp.int32), offs: wp.array(dtype=wp.int32), count: wp.array(dtype=wp.int32)):
    """count[0] = the flagged points (the exclusive scan's last value plus the last flag)."""
    count[0] = offs[n - 1] + need[n - 1]


@precision_kernel(lambda t: {"lattice": LatticeParams[t.name], "proj": ProjectionParams[t.name], "looks": wp.array(dtype=t.vec3)})
def compact_kernel(
    ncx: int,
    k: int,
    lattice: Any,
    proj: Any,
    need: wp.array(dtype=wp.int32),
    offs: wp.array(dtype=wp.int32),
    todo: wp.array(dtype=wp.int32),
    looks: wp.array(dtype=Any),
):
    """Write the lattice index and the look direction of every flagged point to its slot."""
    c = wp.tid()
    if need[c] == 0:
        return
    gx = (c % ncx) * k
    gy = (c // ncx) * k
    slot = offs[c]
    todo[slot] = gy * lattice.gw + gx
    x = type(lattice.offset)(float(gx)) * lattice.finest_px + lattice.offset
    y = type(lattice.offset)(float(gy)) * lattice.finest_px + lattice.offset
    looks[slot] = look_direction(proj, x, y)


@precision_kernel(lambda t: {"rays": wp.array(dtype=RayRecord[t.name]), "points": wp.array(dtype=RayRecord[t.name])})
def scatter_kernel(
    level: int, count: wp.array(dtype=wp.int32), todo: wp.array(dtype=wp.int32), rays: wp.array(dtype=Any),
    point_level: wp.array(dtype=wp.int32), points: wp.array(dtype=Any),
):  # fmt: skip
    """Store the traced batch (its first ``count[0]`` rays) at its lattice points."""
    i = wp.tid()
    if i >= count[0]:
        return
    p = todo[i]
    point_level[p] = level
    points[p] = rays[i]


@wp.kernel
def dense_kernel(gw: int, spacing: int, pre: wp.array(dtype=wp.int32)):
    """Flag every lattice point on the lattice of ``spacing`` (a level's candidate points)."""
    p = wp.tid()
    if (p % gw) % spacing == 0 and (p // gw) % spacing == 0:
        pre[p] = 1


@wp.kernel
def predict_kernel(level: LevelArgs, gw: int, wrap: int, dilate: int, state: wp.array(dtype=wp.int32), pre: wp.array(dtype=wp.int32)):
    """Flag the five child points (on the finest lattice) of every block of one level that lies
    within ``dilate`` blocks of a block an earlier build refined (``state``: that build's states
    of the level)."""
    t = wp.tid()
    nbx = level.nbx
    bx = t % nbx
    by = t // nbx
    near = int(0)
    for dy in range(-dilate, dilate + 1):
        for dx in range(-dilate, dilate + 1):
            x = bx + dx
            y = by + dy
            if wrap != 0:
                x = (x + nbx) % nbx
            if x >= 0 and x < nbx and y >= 0 and y < level.nby:
                if state[y * nbx + x] >= REFINED:
                    near = 1
    if near == 0:
        return
    k = level.k
    h = k // 2
    x0 = bx * k
    y0 = by * k
    mark_point(pre, gw, wrap, x0 + h, y0)
    mark_point(pre, gw, wrap, x0, y0 + h)
    mark_point(pre, gw, wrap, x0 + h, y0 + h)
    mark_point(pre, gw, wrap, x0 + k, y0 + h)
    mark_point(pre, gw, wrap, x0 + h, y0 + k)


@precision_kernel(lambda t: {"rays": wp.array(dtype=RayRecord[t.name]), "points": wp.array(dtype=RayRecord[t.name])})
def prefetch_scatter_kernel(
    count: wp.array(dtype=wp.int32), todo: wp.array(dtype=wp.int32), rays: wp.array(dtype=Any), have: wp.array(dtype=wp.int32),
    points: wp.array(dtype=Any),
):  # fmt: skip
    """Store the prefetched rays (the first ``count[0]``) at their lattice points, flagged in ``have``."""
    i = wp.tid()
    if i >= count[0]:
        return
    p = todo[i]
    have[p] = 1
    points[p] = rays[i]


@wp.kernel
def take_prefetched_kernel(
    ncx: int, k: int, gw: int, level: int, have: wp.array(dtype=wp.int32), need: wp.array(dtype=wp.int32),
    point_level: wp.array(dtype=wp.int32), hits: wp.array(dtype=wp.int32),
):  # fmt: skip
    """A flagged candidate of this level whose point was prefetched is the level's without a
    trace: its level recorded, its flag cleared (the rest are traced), counted in ``hits[0]``."""
    c = wp.tid()
    if need[c] == 0:
        return
    p = (c // ncx) * k * gw + (c % ncx) * k
    if have[p] != 0:
        point_level[p] = level
        need[c] = 0
        wp.atomic_add(hits, 0, 1)


@dataclass(frozen=True)
class BuildOptions:
    """Which rays a build traces up front, in one launch before its level loop; none changes the
    grid (the same rays at the same points, bitwise: one trace kernel, one look function), only
    how many launches it waits on and how many rays it traces for nothing.

    A level's trace waits for its slowest ray (those that wind round the hole take hundreds of
    steps), and on a GPU a few thousand rays cost what a hundred thousand do, so a build of L
    levels costs about L slow rays. Traced up front: ``dense`` levels after the coarsest, every
    point of their lattices (their classification then traces nothing; the coarsest level's
    points are always traced up front when anything is); ``predict`` ≥ 0: the child points of
    every block within ``predict`` blocks of one the grid's previous build refined (a moving
    camera's next grid is nearly its last one: its levels then find their points traced). A
    level's flagged points not traced up front are traced by the level as before.
    ``max_blocks`` > 0 (CUDA): the level loop's trace launches capped at that many blocks
    (:meth:`~kernels.tracer.Tracer.trace_counted`); −1: what the SMs hold. All 0/−1/0: the level loop alone."""

    dense: int = 0
    predict: int = -1
    max_blocks: int = 0

    @property
    def prefetches(self) -> bool:
        return self.dense > 0 or self.predict >= 0

    @classmethod
    def parse(cls, spec: str) -> BuildOptions:
        """``"dense=2,predict=1,max_blocks=-1"`` (any subset; the rest 0/−1/0)."""
        values = {}
        for item in filter(None, (x.strip() for x in spec.split(","))):
            key, sep, value = item.partition("=")
            if not sep or key.strip() not in ("dense", "predict", "max_blocks"):
                raise ValueError(f"{BUILD_OPTIONS_ENV}: {item!r} is not dense=N, predict=N or max_blocks=N")
            values[key.strip()] = int(value)
        return cls(**values)


BUILD_OPTIONS_ENV = "KERR_GRID_BUILD"
# A build without readbacks (CUDA's) traces the two levels after the coarsest with it and what the
# previous build refined, dilated by two blocks, and caps its trace launches' blocks; the CPU reads
# each level's size back and traces exactly the rays it flags (there every ray costs its own time).
# Measured on the CPU along the animation path (2048x1024, 50 -> 30 M in 100 frames), rays each
# level still traced itself: dilation 0: 130-2400 at three levels; 1: 600-800 at the finest; 2:
# 0-61 at the finest, for 2.2x the lattice's rays traced up front.
CUDA_BUILD_OPTIONS = BuildOptions(dense=2, predict=2, max_blocks=-1)
CPU_BUILD_OPTIONS = BuildOptions()


def default_build_options(variant: Variant) -> BuildOptions:
    """``$KERR_GRID_BUILD`` if set, else the device's default (above)."""
    spec = os.environ.get(BUILD_OPTIONS_ENV)
    if spec is not None:
        return BuildOptions.parse(spec)
    return CUDA_BUILD_OPTIONS if variant.is_cuda else CPU_BUILD_OPTIONS


def _report(progress: Callable[[float], bool] | None, fraction: float) -> None:
    if progress is not None and progress(fraction) is False:
        raise RenderCancelled("render cancelled")


class AdaptiveGrid:
    """Device-resident adaptive grid of one camera view (layout: module docstring).

    ``build()`` traces one batch of rays per level (refinement, marking and compaction of the new
    points run in kernels). On CUDA nothing is read back until the end: each level's size stays
    on the device and its trace and scatter launch over every candidate point, the surplus
    threads returning at once, so the host queues every level's launches while the device works
    (and from the second build replays them as one graph); a progress callback is told the
    start and the end of the build (a 4K build measured 10.9 ms on an H100: docs/history/BENCHMARKS-2026-12.md). On the CPU each level's
    count is read back, exactly that many rays are traced, and progress is told within levels.
    """

    def __init__(
        self,
        tracer: Tracer,
        settings: RenderSettings,
        min_level: int,
        max_level: int,
        deform_bound: float | None = None,
        disk_bound: float | None = None,
        sample_offset: float = 0.0,
        dilate_disk_edge: bool = True,
    ):
        check_levels(settings, min_level, max_level)
        self.variant: Variant = tracer.variant
        self.through = bool(tracer.through)
        self.projection = Projection.of(settings, tracer.resolved.scene.camera.velocity)  # a moving camera's boosted looks
        self.width = self.projection.width
        self.height = self.projection.height
        self.min_level = int(min_level)
        self.max_level = int(max_level)
        self.sample_offset = float(sample_offset)
        top = pixel_level(self.height)
        self.finest_px = 1 << (top - self.max_level)  # pixels per finest block
        coarse = 1 << (self.max_level - self.min_level)  # finest blocks per coarsest block
        coarse_px = coarse * self.finest_px
        self.wrap = self.projection.wraps
        self.nx = -(-self.width // coarse_px) * coarse
        self.ny = -(-self.height // coarse_px) * coarse
        self.gw = self.nx if self.wrap else self.nx + 1
        self.gh = self.ny + 1
        self.n_points = self.gw * self.gh
        self.levels = list(range(self.min_level, self.max_level + 1))
        shapes = [self.level_shape(level) for level in self.levels]
        offsets = np.concatenate([[0], np.cumsum([bx * by for bx, by in shapes])]).astype(np.int32)
        self.level_offsets = [int(o) for o in offsets[:-1]]

        v = self.variant
        dev = v.device
        n = self.n_points
        self.point_level = wp.full(n, -1, dtype=wp.int32, device=dev)
        self.points = wp.zeros(n, dtype=v.struct(RayRecord), device=dev)
        self.block_state = wp.full(int(offsets[-1]), -1, dtype=wp.int32, device=dev)
        self.level_offset = wp.array(offsets[:-1], dtype=wp.int32, device=dev)
        # Work buffers, sized for the largest level (the finest lattice).
        self._need = wp.zeros(n, dtype=wp.int32, device=dev)
        self._offs = wp.zeros(n, dtype=wp.int32, device=dev)
        self._todo = wp.zeros(n, dtype=wp.int32, device=dev)
        self._looks = wp.zeros(n, dtype=v.vec3, device=dev)
        self._batch = RayBatch.allocate(n, v, through=self.through)  # every level's rays, traced into it
        # Rays traced up front (BuildOptions): the lattice points flagged, those traced, the
        # previous build's block states (the prediction), per level the flagged points found traced.
        self.build_options = default_build_options(v)
        self._pre = wp.zeros(n, dtype=wp.int32, device=dev)
        self._have = wp.zeros(n, dtype=wp.int32, device=dev)
        self._prev_state = wp.full(int(offsets[-1]), -1, dtype=wp.int32, device=dev)
        # per level the rays traced and the flagged points found traced up front, and the rays
        # traced up front: one array, read back once at the end of a build
        n_levels = len(self.levels)
        self._tallies = wp.zeros(2 * n_levels + 1, dtype=wp.int32, device=dev)
        self._counts = self._tallies[:n_levels]
        self._hits = self._tallies[n_levels : 2 * n_levels]
        self._pre_count = self._tallies[2 * n_levels :]
        self.rays_prefetched = 0  # traced up front by the last build
        self.rays_launched = 0  # traced by the last build in all: up front and by its levels
        self.rays_traced_by_level: list[int] = []  # by each level's own trace (the prefetch's misses)
        self._trace_dev = wp.empty(1, dtype=v.struct(TraceParams), device=dev)  # the tracer's and the refinement's
        self._refine_dev = wp.empty(1, dtype=v.struct(RefineParams), device=dev)  # parameters (retarget)
        self._graph = None  # the captured level loop (build(capture=True)), for the launches of _graph_key
        self._graph_key: tuple | None = None
        self._loaded = False  # a build without readbacks ran: its modules are loaded
        self.capture_error: str | None = None
        self.captured = False  # the last build replayed the graph
        self._lattice = self._lattice_params()
        self._proj = self.projection.params(v.precision)
        self.retarget(tracer, deform_bound, disk_bound, dilate_disk_edge)
        self.rays_per_level: list[int] = []
        self.grid_build_ms = 0.0
        self.built_hash: str | None = None  # content_hash(grid_key) of what the points hold
        self.built_phi = 0.0  # the camera's φ they were traced from

    def retarget(
        self, tracer: Tracer, deform_bound: float | None = None, disk_bound: float | None = None, dilate_disk_edge: bool = True
    ) -> AdaptiveGrid:
        """Trace another scene (of the same variant and disk transparency) on this grid's lattice:
        the next :meth:`build` uses ``tracer`` and the bounds (None: the defaults of the module
        docstring), and reuses every device buffer."""
        if tracer.variant != self.variant or bool(tracer.through) != self.through:
            raise ValueError(f"grid of {self.variant} (through={self.through}) cannot trace {tracer.variant} (through={tracer.through})")
        self.deform_bound, self.disk_bound = grid_bounds(tracer.resolved, self.projection, deform_bound, disk_bound)
        self.tracer = tracer
        self.resolved = tracer.resolved
        self.dilate_disk_edge = bool(dilate_disk_edge)
        self._refine = self._refine_params()
        # What the level loop's kernels read lives on the device, so that a captured loop traces this scene.
        self._refine_dev.fill_(self._refine)
        self._trace_dev.fill_(tracer.params)
        return self

    # -- geometry -------------------------------------------------------------------------------
    def level_shape(self, level: int) -> tuple[int, int]:
        """(nbx, nby) blocks of ``level``."""
        sh = self.max_level - level
        return self.nx >> sh, self.ny >> sh

    def level_state(self, level: int) -> wp.array:
        """Device view of the block states of ``level`` (nbx·nby, row-major)."""
        bx, by = self.level_shape(level)
        o = self.level_offsets[level - self.min_level]
        return self.block_state[o : o + bx * by]

    def level_args(self, level: int) -> LevelArgs:
        bx, by = self.level_shape(level)
        a = LevelArgs()
        a.nbx, a.nby, a.k = bx, by, 1 << (self.max_level - level)
        a.has_parent = int(level > self.min_level)
        a.is_last = int(level == self.max_level)
        return a

    def _candidates(self, level: int) -> tuple[int, int]:
        """(ncx, ncy): lattice points of ``level`` (spacing k), the candidate space of its batch."""
        bx, by = self.level_shape(level)
        return (bx if self.wrap else bx + 1), by + 1

    def _lattice_params(self):
        T = self.variant.scalar
        p = self.variant.struct(LatticeParams)()
        p.gw, p.finest_px, p.offset = self.gw, T(self.finest_px), T(self.sample_offset)
        return p

    def _refine_params(self):
        T = self.variant.scalar
        res = self.resolved
        p = self.variant.struct(RefineParams)()
        p.gw, p.wrap = self.gw, int(self.wrap)
        p.r_in, p.r_out = T(res.r_in), T(res.r_out)
        p.sky_bound, p.disk_bound = T(self.deform_bound), T(self.disk_bound)
        return p

    @property
    def rays_traced(self) -> int:
        return int(sum(self.rays_per_level))

    # -- construction ---------------------------------------------------------------------------
    def build(
        self, progress: Callable[[float], bool] | None = None, readback: bool | None = None, capture: bool | None = None
    ) -> AdaptiveGrid:  # fmt: skip
        """Trace the grid, coarsest level first. Raises RenderCancelled if ``progress`` says stop.
        ``readback``: read each level's count back before tracing it (None: on the CPU, class
        docstring). ``capture`` (without readbacks only; None: on CUDA): record the level loop's
        launches once as a graph and replay it on later builds. Every way gives the same grid."""
        dev = self.variant.device
        if readback is None:
            readback = not self.variant.is_cuda
        if capture is None:
            capture = self.variant.is_cuda
        wp.synchronize_device(dev)
        t0 = time.perf_counter()
        self.built_hash = None
        self.captured = False
        if readback:
            self._levels(True, progress)
        else:
            _report(progress, 0.0)
            if capture:
                self.captured = self._replay_levels()
            else:
                self._levels(False, None)
        tallies = self._tallies.numpy()  # waits for the device
        n_levels = len(self.levels)
        traced, hits = tallies[:n_levels], tallies[n_levels : 2 * n_levels]
        self.rays_per_level = [int(c) for c in traced + hits]
        self.rays_prefetched = int(tallies[-1]) if self._prefetching else 0
        self.rays_launched = int(traced.sum()) + self.rays_prefetched
        self.rays_traced_by_level = [int(c) for c in traced]  # all of them, or what the prefetch missed
        if not readback:
            _report(progress, 1.0)
        self.grid_build_ms = 1e3 * (time.perf_counter() - t0)
        self.built_hash = content_hash(grid_key(self))
        self.built_phi = float(self.resolved.scene.camera.phi)
        return self

    @property
    def _prefetching(self) -> bool:
        return self.build_options.prefetches

    def _max_blocks(self) -> int:
        """The trace launches' block cap: ``BuildOptions.max_blocks``, or for −1 as many blocks as
        the device's SMs hold threads at most (2048 each), at the trace kernel's block size."""
        mb = self.build_options.max_blocks
        if mb < 0:
            dev = wp.get_device(self.variant.device)
            if not dev.is_cuda:
                return 0
            block = kernel_options("trace_count_kernel").block_dim or 256
            return int(getattr(dev, "sm_count", 0) or 0) * max(1, 2048 // block)
        return mb

    def _prefetch(self, readback: bool) -> None:
        """Trace up front, in one launch, the points that :class:`BuildOptions` names, into
        ``points`` (flagged in ``_have``; their levels are recorded when a level flags them)."""
        dev = self.variant.device
        opts = self.build_options
        pre = self._pre
        pre.zero_()
        dense = min(max(0, opts.dense), self.max_level - self.min_level)
        wp.launch(dense_kernel, dim=self.n_points, inputs=[self.gw, 1 << (self.max_level - self.min_level - dense), pre], device=dev)
        if opts.predict >= 0:
            for level in self.levels[:-1]:
                bx, by = self.level_shape(level)
                o = self.level_offsets[level - self.min_level]
                args = [self.level_args(level), self.gw, int(self.wrap), int(opts.predict), self._prev_state[o : o + bx * by], pre]
                wp.launch(predict_kernel, dim=bx * by, inputs=args, device=dev)
        count = self._pre_count
        # the finest level's candidates are the lattice's points, candidate c = point c
        self._compact(self.max_level, pre, self.n_points, self.gw, count)
        k = int(count.numpy()[0]) if readback else self.n_points
        if k > 0 and readback and not self.variant.is_cuda:
            self.tracer.trace(self._looks[:k], out=self._batch)
        elif k > 0:
            self.tracer.trace_counted(self._looks[:k], count, self._batch, self._trace_dev, self._max_blocks())
        if k > 0:
            prefetch_scatter_kernel.launch(self.variant, k, [count, self._todo, self._batch.rays, self._have, self.points])

    def _levels(self, readback: bool, progress: Callable[[float], bool] | None) -> None:
        """Every level's marking, compaction, trace, scatter and classification (:meth:`build`),
        after the rays traced up front (:class:`BuildOptions`)."""
        dev = self.variant.device
        self.point_level.fill_(-1)
        self.block_state.fill_(-1)
        prefetching = self._prefetching
        self._hits.zero_()
        if prefetching:
            self._have.zero_()
            self._prefetch(readback)
        n_levels = len(self.levels)
        for idx, level in enumerate(self.levels):
            ncx, ncy = self._candidates(level)
            n = ncx * ncy
            need = self._need[:n]
            if idx == 0:
                need.fill_(1)
            else:
                need.zero_()
                pbx, _ = self.level_shape(level - 1)
                prev = self.level_state(level - 1)
                wp.launch(mark_children_kernel, dim=prev.shape[0], inputs=[pbx, ncx, int(self.wrap), prev, need], device=dev)
            if prefetching:
                k_level = 1 << (self.max_level - level)
                wp.launch(
                    take_prefetched_kernel, dim=n, inputs=[ncx, k_level, self.gw, level, self._have, need, self.point_level, self._hits[idx : idx + 1]],
                    device=dev,
                )  # fmt: skip
            count = self._counts[idx : idx + 1]
            self._compact(level, need, n, ncx, count)
            # the one readback per level (trace exactly that many), or every candidate, the surplus threads returning
            k = int(count.numpy()[0]) if readback else n
            if k > 0 and readback and not self.variant.is_cuda:
                sub = None
                if progress is not None:
                    lo, hi = idx / n_levels, (idx + 1) / n_levels
                    sub = lambda f, lo=lo, hi=hi: progress(lo + (hi - lo) * f)  # noqa: E731
                self.tracer.trace(self._looks[:k], progress=sub, out=self._batch)
            elif k > 0:
                # one kernel for every way of building a CUDA grid: NVRTC compiles trace_kernel and
                # trace_count_kernel apart and rounds their arithmetic differently (seen on an
                # H200: same fates, other step counts), so a build with readbacks launches the
                # kernel of the build without them, over exactly its k looks
                self.tracer.trace_counted(self._looks[:k], count, self._batch, self._trace_dev, self._max_blocks())
                if progress is not None:  # only a build with readbacks has one here
                    wp.synchronize_device(dev)
                    _report(progress, (idx + 1) / n_levels)
            if k > 0:
                rays = self._batch.rays
                scatter_kernel.launch(self.variant, k, [level, count, self._todo, rays, self.point_level, self.points])
            self.classify(level)
        if self.build_options.predict >= 0:
            wp.copy(self._prev_state, self.block_state)  # the next build's prediction

    def _replay_levels(self) -> bool:
        """The level loop without readbacks, replayed from a captured graph (True) where one is
        recorded for this grid's launches. The first build runs the launches directly (it loads
        the modules, which a capture must not), the second records them. A device where capture
        fails (no stream-ordered allocator) runs them directly from then on (``capture_error``)."""
        # What the graph's launches hold beyond the contents of the arrays they read: the outputs'
        # addresses too, in case a caller gave the grid new arrays (stored grids are copied in).
        key = (self.dilate_disk_edge, self.build_options, self._max_blocks(), self.points.ptr, self.point_level.ptr, self.block_state.ptr)
        if self._graph is not None and self._graph_key == key:
            wp.capture_launch(self._graph)
            return True
        if not self._loaded or self.capture_error is not None:
            self._levels(False, None)
            self._loaded = True
            return False
        dev = self.variant.device
        try:
            with device_stream_lock(dev):  # no other thread's work may join the recording
                wp.capture_begin(dev, force_module_load=False)
                try:
                    self._levels(False, None)
                finally:
                    graph = wp.capture_end(dev)
        except Exception as exc:  # noqa: BLE001 - any capture failure: the direct launches give the same grid
            self.capture_error = f"{type(exc).__name__}: {exc}"
            self._levels(False, None)
            return False
        self._graph, self._graph_key = graph, key
        wp.capture_launch(graph)
        return True

    @property
    def is_current(self) -> bool:
        """The points hold this grid's scene (up to the camera's φ): a frame needs no new trace."""
        return self.built_hash is not None and self.built_hash == content_hash(grid_key(self))

    def _compact(self, level: int, need: wp.array, n: int, ncx: int, count: wp.array) -> None:
        """Write the flagged points' lattice indices and looks to the front of the work buffers
        and their number to ``count`` (on the device)."""
        dev = self.variant.device
        k = 1 << (self.max_level - level)
        offs = self._offs[:n]
        wp.utils.array_scan(need, offs, inclusive=False)
        wp.launch(count_kernel, dim=1, inputs=[n, need, offs, count], device=dev)
        compact_kernel.launch(self.variant, n, [ncx, k, self._lattice, self._proj, need, offs, self._todo, self._looks])

    def classify(self, level: int) -> None:
        """Refinement decisions for the blocks of ``level`` from the traced points (device)."""
        dev = self.variant.device
        args = self.level_args(level)
        state = self.level_state(level)
        parent = self.level_state(level - 1) if args.has_parent else state
        n = args.nbx * args.nby
        wp.launch(classify_kernel[self.variant.precision], dim=n, inputs=[args, self._refine_dev, parent, self.points], outputs=[state], device=dev)
        if self.through and level < self.max_level:
            wp.launch(classify_behind_kernel[self.variant.precision], dim=n, inputs=[args, self._refine_dev, self.points], outputs=[state], device=dev)
        if self.dilate_disk_edge and level < self.max_level:
            wp.launch(dilate_disk_edge_kernel, dim=n, inputs=[args, int(self.wrap), state], device=dev)
        if self.wrap and level == 0 and level < self.max_level:
            # A 360° grid's level 0 is one row of blocks from pole to pole: its corners are the two
            # poles' directions only and see nothing between them (judged by them, a grid from
            # level 0 missed the hole and the disk). Every block refines.
            state.fill_(REFINED)

    # -- host access ----------------------------------------------------------------------------
    def set_points(self, **fields: np.ndarray) -> None:
        """Overwrite fields of every point's record from host arrays of length gw·gh (e.g.
        ``fate=``, ``sky=``, ``hit=``), leaving the other fields as they are."""
        rec = self.points.numpy()
        for name, value in fields.items():
            rec[name] = np.asarray(value).reshape(rec[name].shape)
        wp.copy(self.points, wp.array(rec, dtype=self.variant.struct(RayRecord), device=self.variant.device))

    def traced_records(self) -> np.ndarray:
        """A host copy of the point records with the points this build did not trace
        (``point_level`` < 0) zeroed: a reused grid keeps there what an earlier camera's build
        left, which no frame reads but which would make two equal grids differ in their bytes."""
        rec = self.points.numpy().copy()
        rec[self.point_level.numpy() < 0] = np.zeros((), dtype=rec.dtype)
        return rec

    def numpy(self) -> dict[str, np.ndarray]:
        """Host copies: point fields reshaped (gh, gw[, c]) (the behind values only ``through``;
        points the build did not trace are 0) and block states per level (nby, nbx)."""
        shape = (self.gh, self.gw)
        rec = self.traced_records()
        names = RECORD_FIELDS[:-1] + (BEHIND_FIELDS if self.through else ())  # all but the end state
        out = {"point_level": self.point_level.numpy().reshape(shape)}
        out.update({name: np.ascontiguousarray(rec[name]).reshape(shape + rec[name].shape[1:]) for name in names})
        out["block_state"] = {level: self.level_state(level).numpy().reshape(self.level_shape(level)[::-1]) for level in self.levels}
        return out

    def stats(self) -> dict[str, Any]:
        n_pix = self.width * self.height
        return {
            "rays_traced": self.rays_traced,
            "rays_per_level": {str(level): n for level, n in zip(self.levels, self.rays_per_level)},
            "rays_per_pixel": self.rays_traced / n_pix,
            "pixel_rays_ratio": n_pix / max(self.rays_traced, 1),
            "grid_build_ms": self.grid_build_ms,
            "grid_rays_launched": self.rays_launched,
            "grid_rays_prefetched": self.rays_prefetched,
            "grid_rays_traced_by_level": self.rays_traced_by_level,
            "grid_build_options": dataclasses.asdict(self.build_options),
            "grid_captured": self.captured,
            "grid_capture_error": self.capture_error,
            "through": self.through,
        }


__all__ = ["AdaptiveGrid", "LatticeParams"]
