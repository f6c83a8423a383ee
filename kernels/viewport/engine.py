"""Free movement around the hole: one update per redraw, never waiting for a grid ([Z23] ch. 6).

:class:`ViewportEngine` keeps the scene's textures, a :class:`~kernels.viewport.cache.GridCache`
of 360° grids at the nodes of a :class:`~kernels.viewport.view.ViewLattice` and a
:class:`~kernels.viewport.cache.GridBuilder` thread. :meth:`ViewportEngine.update` (the drawing
path) for a :class:`~kernels.viewport.view.View`:

1. finds the view's cell and its four corners' bilinear weights in (ln r, θ);
2. asks the builder for what is missing and what comes next (prediction, ``_predict``): from
   the view's velocity in (ln r / h_r, θ / h_θ) over the last redraws and the recent build time,
   the cell it will be in when a build is done, on a lattice coarse enough for the builder to
   keep up, then its cell now and the cells ahead; the request replaces the previous one, so a
   reversal drops the nodes of the old direction;
3. draws from the cell's corners when all are stored (a prefetch *hit*); else (a *miss*: the
   frame is less accurate, never late) from the finest complete cell of a coarser lattice
   (every 2nd, 4th … node), else from the cell's stored corners (weights renormalised), else
   from the nearest stored grids; with no grid at all yet, nothing (``rgba`` is None);
4. launches :mod:`kernels.viewport.frame`'s kernel (on CUDA on the engine's own stream; the
   drawing path never synchronises the device, so a build on the builder's stream never holds
   it up) and, on :meth:`frame_host`, copies the display frame out.

Nothing in ``update`` waits for a build: the builder publishes a grid with one dictionary
insertion, and the drawing thread only takes that dictionary's lock for look-ups
(``stats()["lock_wait_ms_max"]`` measures it).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np
import warp as wp

from ..enums import Projection as ProjectionKind
from ..frames.grids import BEHIND_DISK, PHI_CENTRE, grid_set
from ..grid import grid_levels
from ..pipeline import resolve_render
from ..motion import check_velocity
from ..projection import Projection
from ..scene import Camera, RenderSettings, Scene, ValidationError
from ..session import Session
from ..textures import SceneTextures
from .cache import GridBuilder, GridCache, NodeGrids, StoredGrid, geodesic_key
from .frame import draw_view
from .view import View, ViewLattice

LOOKAHEAD_S = 0.5  # how far ahead of the motion grids are requested
VELOCITY_SMOOTHING = 0.5  # weight of the newest redraw in the velocity estimate
GRID_HEIGHT_RANGE = (128, 2048)  # 4096×2048: 8.4e6 points, 0.8 GB a grid at float32  # rows of the 360° grids chosen for a view (grid_height_for)


def grid_height_for(view: View) -> int:
    """Rows of a 360° grid whose pixel (π/H) is nearest the view's pixel angle (a power of two,
    within ``GRID_HEIGHT_RANGE``): finer grids cost memory and build time the view cannot show."""
    pixel = 2.0 * math.tan(math.radians(view.fov_deg) / 2.0) / view.width
    h = 2 ** round(math.log2(math.pi / pixel))
    return int(min(max(h, GRID_HEIGHT_RANGE[0]), GRID_HEIGHT_RANGE[1]))


def view_grids(variant, grids: list, phi: float):
    """The kernel's :data:`~kernels.frames.grids.GridSet` of up to four (stored grid, weight),
    each turned by the view's φ, blended by the viewport's rules (kernels/frames/: behind the disk
    the grids that see it, the disk corners' φ around the centre's)."""
    views = [g.view(variant, phi) for g, _w in grids]
    return grid_set(variant, views, [w for _g, w in grids], behind=BEHIND_DISK, phi_ref=PHI_CENTRE)


@dataclass
class UpdateResult:
    """One redraw: the device frames (None before the first grid), what was drawn from, timings."""

    rgba: wp.array | None  # linear RGBA, row-major (H·W)
    display: wp.array | None  # sRGB-encoded RGBA for display
    width: int
    height: int
    nodes: list  # (node, weight) drawn from
    hit: bool  # every corner of the view's cell was stored (a prefetch hit)
    corners_hit: int  # of the corners with weight > 0
    corners_wanted: int
    update_ms: float
    message: str = ""
    found: str = ""  # how the grids were found: cell, coarse, partial or nearest (ViewportEngine._grids)


class ViewportEngine:
    """Free-view frames of one scene (module docstring). ``grid``: the 360° grids' settings
    (projection equirect; width = 2·height; precision, device, tolerance, levels); ``lattice``:
    the node spacing (None: ``ViewLattice.for_error_bound()``)."""

    def __init__(self, scene: Scene, grid: RenderSettings, lattice: ViewLattice | None = None, max_grids: int = 16,
                 session: Session | None = None):  # fmt: skip
        if grid.projection != "equirect":
            raise ValidationError("viewport grids are 360° (equirect) grids")
        self.scene = scene
        self.settings = replace(grid, method="grid")
        self.lattice = ViewLattice.for_error_bound() if lattice is None else lattice
        self.session = Session() if session is None else session
        probe = self._scene_at(50.0, 0.3)  # any valid camera: checks the scene once
        res = resolve_render(probe, self.settings)
        self.variant = res.variant
        self.levels = grid_levels(self.settings)
        self.geo = geodesic_key(probe, self.settings, self.levels)  # the camera is not in it
        self.textures = SceneTextures(res, cache=self.session.textures)
        self._sky = self.textures.sky()  # builds the sky's summed-area table now, not on a redraw
        self._ds = self.textures.disk
        self.cache = GridCache(max_grids)
        self._preload()
        self.stream = wp.Stream(self.variant.device) if self.variant.is_cuda else None
        self.builder = GridBuilder(self.cache, NodeGrids(scene, self.settings, self.levels, self.lattice), self.variant.device)
        self._buffers: dict[tuple, tuple] = {}
        self._last: tuple[float, float, float] | None = None  # (t, x, y) of the last update, cell units
        self._velocity = (0.0, 0.0)
        self.updates = 0
        self.hits = 0
        self._drawn: set = set()
        self.found: dict[str, int] = {}  # redraws by how their grids were found (_grids)
        self.corner_hits = 0
        self.corner_wanted = 0
        self.result: UpdateResult | None = None

    def _scene_at(self, r: float, theta: float, phi: float = 0.0) -> Scene:
        return replace(self.scene, camera=Camera(r=r, theta=theta, phi=phi))

    def _preload(self) -> None:
        """Load (or compile) every module the builder and the frame use, on this thread, before
        the builder starts: two threads must not load one Warp module at once."""
        dev = self.variant.device
        from ..grid import frame as grid_frame
        from ..grid import lattice, refine
        from .. import tracer
        from . import frame

        for m in (frame, grid_frame, lattice, refine, tracer):
            wp.load_module(m, device=dev)

    # -- the drawing path ---------------------------------------------------------------------
    def _out(self, width: int, height: int) -> tuple:
        key = (width, height)
        if key not in self._buffers:
            dev = self.variant.device
            n = width * height
            # empty, not zeros: a fill would go to the device's current stream (the builder's while it builds)
            self._buffers = {key: (wp.empty(n, dtype=wp.vec4f, device=dev), wp.empty(n, dtype=wp.vec4f, device=dev),
                                   wp.empty(n, dtype=wp.vec4f, device="cpu", pinned=self.variant.is_cuda))}  # fmt: skip
            if self.variant.is_cuda:  # stream-ordered allocations: ready for the drawing stream (once per size)
                wp.synchronize_device(dev)
        return self._buffers[key]

    def _build_s(self) -> float:
        """Recent build time (s): how far ahead of the view a requested grid is needed."""
        ms = self.builder.build_ms[-8:]
        return 1e-3 * float(np.median(ms)) if ms else 0.05

    def _predict(self, view: View, now: float) -> list[tuple[float, tuple]]:
        """(priority, key) of the nodes to build, most urgent first: the corners of the cell the
        view will be in two builds from now and of its cell now, on the finest lattice whose cells
        it crosses in no less than two builds (every s-th node: a fast move is drawn from coarser
        cells than the builder cannot keep up with at full density); then the fine cells now and
        ahead up to ``LOOKAHEAD_S``, the neighbouring cells in the direction of motion, and coarse
        cells further ahead."""
        lat = self.lattice
        x, y = math.log(view.r) / lat.h_r, view.theta / lat.h_theta
        if self._last is not None:
            dt = max(now - self._last[0], 1e-3)
            vx, vy = (x - self._last[1]) / dt, (y - self._last[2]) / dt
            s = VELOCITY_SMOOTHING
            self._velocity = (s * vx + (1 - s) * self._velocity[0], s * vy + (1 - s) * self._velocity[1])
            if (x, y) == self._last[1:]:
                self._velocity = (0.0, 0.0)  # the view stopped: nothing ahead to fetch ([Z23] §6.2's first case)
        self._last = (now, x, y)
        vx, vy = self._velocity
        speed = math.hypot(vx, vy)  # fine cells per second
        wanted: dict[tuple, float] = {}

        def add(t: float, s: int, priority: float) -> None:
            rr = math.exp((x + vx * t) * lat.h_r)
            tt = min(max((y + vy * t) * lat.h_theta, 0.0), math.pi)
            for node, _w in lat.corners(rr, tt, s):
                wanted.setdefault((self.geo, node), priority)

        t_b = self._build_s()
        levels = [1] + lat.coarse_steps()
        s0 = next((s for s in levels if 2.0 * speed * t_b <= s), levels[-1])
        add(2.0 * t_b, s0, 0.0)
        add(0.0, s0, 0.5)
        add(t_b, 1, 1.0)
        add(0.0, 1, 1.5)
        if speed > 1e-6:
            n_ahead = max(2, min(8, math.ceil(LOOKAHEAD_S / t_b)))
            for k in range(2, n_ahead + 1):
                add(k * LOOKAHEAD_S / n_ahead, 1, 2.0 + k)
            i, j, _a, _b = lat.cell(view.r, view.theta)
            sx, sy = (1 if vx > 0 else -1 if vx < 0 else 0), (1 if vy > 0 else -1 if vy < 0 else 0)
            for di, dj in ((sx, 0), (0, sy), (sx, sy)):  # the neighbouring cells in the direction of motion
                if (di, dj) != (0, 0):
                    for ci in (0, 1):
                        for cj in (0, 1):
                            wanted.setdefault((self.geo, (i + di + ci, j + dj + cj)), 3.5)
            for s in levels[1:3]:
                add(LOOKAHEAD_S, s, 20.0)
        return [(p, k) for k, p in wanted.items()]

    def _stored(self, corners) -> tuple[list[tuple[StoredGrid, float]], bool]:
        have = [(g, w) for g, w in ((self.cache.get((self.geo, n)), w) for n, w in corners if w > 0.0) if g is not None]
        return have, len(have) == sum(1 for _n, w in corners if w > 0.0)

    def _grids(self, view: View) -> tuple[list[tuple[StoredGrid, float]], str, int, int]:
        """The grids to draw from and how they were found: "cell" (the view's cell, complete),
        "coarse" (a complete cell of every 2nd, 4th … node), "partial" (the cell's stored corners,
        weights renormalised) or "nearest" (the nearest stored grids)."""
        lat = self.lattice
        fine = lat.corners(view.r, view.theta)
        pinned = {(self.geo, n) for n, _w in fine}
        have, complete = self._stored(fine)
        n_hit, n_want = len(have), sum(1 for _n, w in fine if w > 0.0)
        how = "cell"
        if not complete:
            for s in lat.coarse_steps():
                corners = lat.corners(view.r, view.theta, s)
                coarse, ok = self._stored(corners)
                if ok:
                    have, how = coarse, "coarse"
                    pinned |= {(self.geo, n) for n, _w in corners}
                    break
            else:
                how = "partial" if have else "nearest"
        if how == "nearest":  # the nearest stored grids, up to four, by distance in cell units
            stored = sorted(self.cache.items(self.geo), key=lambda item: lat.distance(item[0], view.r, view.theta))
            if stored:
                d0 = lat.distance(stored[0][0], view.r, view.theta)
                have = [(g, 1.0) for n, g in stored[:4] if lat.distance(n, view.r, view.theta) <= d0 + 1e-9]
        drawn = {(self.geo, g.node) for g, _w in have}
        self.cache.pinned = pinned | drawn | self._drawn  # never dropped while a frame may still read them
        self._drawn = drawn
        total = sum(w for _g, w in have)
        return [(g, w / total) for g, w in have], how, n_hit, n_want

    def update(self, view: View) -> UpdateResult:
        """The frame of ``view`` (module docstring); ValidationError for a view the engine cannot
        draw (inside the horizon, NaN ...). Never waits for a grid build."""
        t0 = time.perf_counter()
        view.check()
        resolve_render(self._scene_at(view.r, view.theta, view.phi), self.settings)  # the view itself must be valid
        self.builder.request(self._predict(view, time.monotonic()))
        grids, how, n_hit, n_want = self._grids(view)
        hit = how == "cell"
        self.updates += 1
        self.hits += int(hit)
        self.found[how] = self.found.get(how, 0) + 1
        self.corner_hits += n_hit
        self.corner_wanted += n_want
        if not grids:
            self.result = UpdateResult(None, None, view.width, view.height, [], False, 0, n_want,
                                       1e3 * (time.perf_counter() - t0), "tracing the first grid")  # fmt: skip
            return self.result
        v = self.variant
        rgba, display, _host = self._out(view.width, view.height)
        proj = Projection(ProjectionKind.PINHOLE, view.width, view.height, fov_deg=view.fov_deg, shift_x=view.shift_x,
                          shift_y=view.shift_y, look=view.look, velocity=check_velocity(view.velocity))  # fmt: skip
        sky = self.textures.sky(moving=True) if proj.moving else self._sky  # a moving eye: the sky's colour temperatures
        ds = self._ds
        ds.r_cam, ds.th_cam = wp.float64(view.r), wp.float64(view.theta)  # the view's own redshift
        draw_view(v, proj, view_grids(v, grids, view.phi), sky, ds, rgba, display, self.stream)
        nodes = [(g.node, w) for g, w in grids]
        self.result = UpdateResult(rgba, display, view.width, view.height, nodes, hit, n_hit, n_want, 1e3 * (time.perf_counter() - t0), found=how)
        return self.result

    def frame_host(self, linear: bool = False, copy: bool = True) -> np.ndarray | None:
        """The last update's frame on the host, (H, W, 4) float32, row 0 = top (sRGB-encoded for
        display; ``linear``: the linear frame). Waits for the frame's own kernel only. ``copy``
        False: the engine's own host buffer, valid until the next call."""
        r = self.result
        if r is None or r.rgba is None:
            return None
        host = self._out(r.width, r.height)[2]
        wp.copy(host, r.rgba if linear else r.display, stream=self.stream)
        if self.stream is not None:
            wp.synchronize_stream(self.stream)
        out = host.numpy().reshape(r.height, r.width, 4)
        return out.copy() if copy else out

    # -- reports --------------------------------------------------------------------------------
    def stats(self) -> dict:
        b = self.builder
        return {
            "updates": self.updates,
            "cell_hit_rate": self.hits / max(self.updates, 1),
            "corner_hit_rate": self.corner_hits / max(self.corner_wanted, 1),
            "drawn_from": dict(self.found),
            "grids_built": b.built,
            "grid_build_ms": list(b.build_ms),
            "grid_build_wall_ms": list(b.build_wall_ms),
            "grids_stored": len(self.cache),
            "failed_nodes": {str(k[1]): v for k, v in b.errors.items()},
            "lock_wait_ms_max": 1e3 * self.cache.lock_wait_s,
            "grid": [self.settings.width, self.settings.height, *self.levels],
            "lattice": {"h_r": self.lattice.h_r, "n_theta": self.lattice.n_theta},
        }

    def close(self, wait: bool = True) -> None:
        """Stop the builder and drop the grids (``wait`` False: without waiting for the build in
        progress, which then ends the builder's thread by itself)."""
        self.builder.stop(wait)
        self.cache.clear()


__all__ = ["LOOKAHEAD_S", "UpdateResult", "ViewportEngine", "grid_height_for", "view_grids"]
