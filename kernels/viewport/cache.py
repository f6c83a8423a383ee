"""Grids at lattice nodes, kept on the device, and the background thread that builds them.

A :class:`GridCache` holds :class:`StoredGrid` s keyed on (geodesic key, node): the geodesic key is
everything the traced values depend on besides the camera's (r, θ) (the grid key without the
camera, kernels/grid/key.py), the node the (i, j) of
kernels/viewport/view.py's lattice. Every grid is a 360° grid traced from φ = 0 (φ and the
orientation are free). The least recently used grids beyond ``max_grids`` are dropped, never
those of the cell being drawn.

A :class:`GridBuilder` is one thread that builds the requested nodes, most urgent first, on
CUDA on a Warp stream of its own (the drawing thread launches on another stream and never
synchronises the device, so it never waits for a build). A request replaces the previous one:
nodes no longer wanted (the motion turned) are dropped before they are built. The drawing
thread only ever takes the cache's lock for dictionary look-ups.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, replace
from typing import Callable

import warp as wp

from ..grid import AdaptiveGrid
from ..grid.key import GridSpec, content_hash, grid_bounds, grid_key, lattice_key
from ..grid.frame import GridView, frame_params
from ..pipeline import resolve_render
from ..projection import Projection
from ..scene import Camera, RenderSettings, Scene
from ..tracer import Tracer
from ..variant import device_stream_lock

Node = tuple[int, int]


@dataclass
class StoredGrid:
    """A built grid's device arrays (copies: the builder's work grid is reused) and frame params."""

    node: Node
    r: float
    theta: float
    fp: object  # FrameParams (phi_offset 0)
    state: wp.array
    level_offset: wp.array
    points: wp.array
    build_ms: float
    rays: int

    def view(self, variant, phi_offset: float):
        """The :data:`~kernels.grid.frame.GridView` of this grid turned by ``phi_offset``."""
        g = variant.struct(GridView)()
        self.fp.phi_offset = variant.scalar(phi_offset)  # the drawing thread alone reads a stored grid's fp
        g.fp = self.fp
        g.state, g.level_offset, g.points = self.state, self.level_offset, self.points
        return g


class GridCache:
    """Stored grids by (geodesic key, node) (module docstring); thread-safe."""

    def __init__(self, max_grids: int = 16):
        self.max_grids = int(max_grids)
        self._grids: OrderedDict[tuple, StoredGrid] = OrderedDict()
        self._lock = threading.Lock()
        self.pinned: set[tuple] = set()
        self.lock_wait_s = 0.0  # the longest wait of the drawing thread for the lock

    def _locked(self):
        t0 = time.perf_counter()
        self._lock.acquire()
        self.lock_wait_s = max(self.lock_wait_s, time.perf_counter() - t0)
        return self._lock

    def get(self, key: tuple) -> StoredGrid | None:
        lock = self._locked()
        try:
            g = self._grids.get(key)
            if g is not None:
                self._grids.move_to_end(key)
            return g
        finally:
            lock.release()

    def __contains__(self, key: tuple) -> bool:
        with self._lock:
            return key in self._grids

    def put(self, key: tuple, grid: StoredGrid) -> None:
        with self._lock:
            self._grids[key] = grid
            for k in list(self._grids):
                if len(self._grids) <= self.max_grids:
                    break
                if k not in self.pinned and k != key:
                    del self._grids[k]

    def items(self, geo_key: tuple) -> list[tuple[Node, StoredGrid]]:
        """The stored grids of one geodesic key."""
        lock = self._locked()
        try:
            return [(k[1], g) for k, g in self._grids.items() if k[0] == geo_key]
        finally:
            lock.release()

    def __len__(self) -> int:
        with self._lock:
            return len(self._grids)

    def clear(self) -> None:
        with self._lock:
            self._grids.clear()


def geodesic_key(scene: Scene, settings: RenderSettings, levels: tuple[int, int]) -> tuple:
    """What a node's grid depends on besides (r, θ): the grid key without the camera
    (kernels/grid/key.py), and the device its arrays live on."""
    res = resolve_render(scene, settings)
    projection = Projection.of(settings)
    spec = GridSpec(res, projection, *levels, *grid_bounds(res, projection, settings.deform_bound))
    return content_hash(lattice_key(grid_key(spec))), settings.device


class GridBuilder:
    """The background thread building requested nodes into a :class:`GridCache` (module docstring).

    ``build(node) -> StoredGrid`` runs on this thread; :meth:`request` hands it a new list of
    (priority, key) (lower first) that replaces the pending one and returns at once.
    """

    def __init__(self, cache: GridCache, build: Callable[[tuple], StoredGrid], device: str):
        self.cache = cache
        self._build = build
        self.device = device
        self._cv = threading.Condition()
        self._pending: list[tuple[float, tuple]] = []
        self._stop = False
        self.building: tuple | None = None
        self.built = 0
        self.build_ms: list[float] = []
        self.build_wall_ms: list[float] = []  # from taking a request to publishing the grid
        self.errors: dict[tuple, str] = {}  # nodes whose build failed (e.g. inside the horizon), not retried
        self.gate: threading.Event | None = None  # tests: a build waits for it (a slow builder)
        self._thread = threading.Thread(target=self._run, name="kerr-viewport-grids", daemon=True)
        self._thread.start()

    def request(self, wanted: list[tuple[float, tuple]]) -> None:
        """Replace the pending requests with ``wanted`` (keys already stored or failed are skipped)."""
        with self._cv:
            self._pending = sorted((p, k) for p, k in wanted if k not in self.errors)
            self._cv.notify()

    @property
    def idle(self) -> bool:
        with self._cv:
            return self.building is None and not any(k not in self.cache for _p, k in self._pending)

    def _next(self) -> tuple | None:
        with self._cv:
            while not self._stop:
                while self._pending:
                    _p, key = self._pending.pop(0)
                    if key not in self.cache and key not in self.errors:
                        self.building = key
                        return key
                self._cv.wait(0.1)
            return None

    def _run(self) -> None:
        stream = wp.Stream(self.device) if wp.get_device(self.device).is_cuda else None
        while True:
            key = self._next()
            if key is None:
                return
            t0 = time.perf_counter()
            try:
                if self.gate is not None:
                    self.gate.wait()
                if stream is not None:
                    with device_stream_lock(self.device), wp.ScopedStream(stream):  # the device's current stream is set
                        grid = self._build(key)
                        wp.synchronize_stream(stream)  # published only once its arrays are complete
                else:
                    grid = self._build(key)
                self.cache.put(key, grid)
                self.built += 1
                self.build_ms.append(grid.build_ms)
                self.build_wall_ms.append(1e3 * (time.perf_counter() - t0))
            except Exception as exc:  # noqa: BLE001 - a node that cannot be traced is skipped, with its reason
                self.errors[key] = f"{type(exc).__name__}: {exc}"
            finally:
                with self._cv:
                    self.building = None

    def wait_idle(self, timeout: float = 60.0) -> bool:
        """Tools and tests: wait until nothing requested is left to build."""
        t_end = time.monotonic() + timeout
        while not self.idle:
            if time.monotonic() > t_end:
                return False
            time.sleep(0.002)
        return True

    def stop(self, wait: bool = True) -> None:
        """Stop after the build in progress; ``wait`` False: return at once (the drawing thread
        must not wait for that build: the thread ends by itself)."""
        with self._cv:
            self._stop = True
            self._pending = []
            self._cv.notify()
        if self.gate is not None:
            self.gate.set()
        if wait:
            self._thread.join()


class NodeGrids:
    """Builds the grid of a lattice node for one scene and settings (360°, φ = 0) on one work
    :class:`AdaptiveGrid` whose points are copied out after each build."""

    def __init__(self, scene: Scene, settings: RenderSettings, levels: tuple[int, int], lattice):
        self.scene, self.settings, self.levels, self.lattice = scene, settings, levels, lattice
        self._work: AdaptiveGrid | None = None

    def __call__(self, key: tuple) -> StoredGrid:
        node = key[1]
        r, theta = self.lattice.node(*node)
        scene = replace(self.scene, camera=Camera(r=r, theta=theta, phi=0.0))
        res = resolve_render(scene, self.settings)  # ValidationError inside the horizon / on the disk
        tracer = Tracer(res)
        lo, hi = self.levels
        if self._work is None:
            self._work = AdaptiveGrid(tracer, self.settings, lo, hi, self.settings.deform_bound)
        g = self._work.retarget(tracer, self.settings.deform_bound)
        g.build(capture=False)  # no graph: the drawing thread allocates on the device while this builds
        return StoredGrid(
            node, r, theta, frame_params(g), wp.clone(g.block_state), wp.clone(g.level_offset), wp.clone(g.points),
            g.grid_build_ms, g.rays_traced,
        )  # fmt: skip


__all__ = ["GridBuilder", "GridCache", "NodeGrids", "StoredGrid", "geodesic_key"]
