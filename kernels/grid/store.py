"""Stored grids: a grid saved and loaded, and the grid sources a camera path reads.

A saved grid is an ``.npz`` (its records, point levels, block states and its key as JSON),
written atomically; :func:`load` refuses a file whose key is not the grid the caller asks for
(what a grid depends on: kernels/grid/key.py).

A grid source hands :class:`~kernels.paths.schedule.PathRenderer` the grid stored under a key
instead of a new trace, and keeps each grid the renderer traces: :class:`GridMemory` holds them
on the device, :class:`GridFolder` in a folder (``kerr_grid_<key>.npz``), where a sequence's
steps, run by other processes, find them (kernels/paths/plan.py).
"""

from __future__ import annotations

import contextlib
import json
import os
from collections import OrderedDict
from typing import Callable

import numpy as np
import warp as wp

from ..io import process_alive
from ..tracer import RayRecord
from .key import FORMAT, content_hash, grid_key
from .lattice import AdaptiveGrid


TMP_MARK = ".tmp"  # <grid>.npz.tmp<pid>.npz: a save in progress (swept once its writer is gone)


class GridFileError(ValueError):
    """A stored grid cannot be used: unreadable, another format, or another scene's grid."""


def save(grid: AdaptiveGrid, path: str) -> str:
    """Write the built grid to ``path`` (.npz, atomic); returns its content hash. What the build
    traced only (``AdaptiveGrid.traced_records``): equal grids give equal files, however often
    the grid was retargeted before."""
    if grid.built_hash is None:
        raise GridFileError("the grid has not been built")
    key = grid_key(grid)
    meta = {"key": key, "hash": grid.built_hash, "phi": grid.built_phi, "rays_per_level": grid.rays_per_level}
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    tmp = f"{path}{TMP_MARK}{os.getpid()}.npz"
    np.savez_compressed(
        tmp, points=grid.traced_records(), point_level=grid.point_level.numpy(), block_state=grid.block_state.numpy(),
        meta=np.array(json.dumps(meta)),
    )  # fmt: skip
    os.replace(tmp, path)
    return grid.built_hash


def load(path: str, grid: AdaptiveGrid) -> AdaptiveGrid:
    """Fill ``grid`` (allocated for the scene the caller wants, e.g. by the pipeline) with the grid
    stored at ``path``; GridFileError unless the stored key is that grid's key."""
    try:
        with np.load(path) as z:
            meta = json.loads(str(z["meta"]))
            points, level, state = z["points"], z["point_level"], z["block_state"]
    except (OSError, KeyError, ValueError) as exc:
        raise GridFileError(f"cannot read the stored grid {path}: {exc}") from None
    want = grid_key(grid)
    if meta.get("key", {}).get("format") != FORMAT:
        raise GridFileError(f"{path}: a stored grid of format {meta.get('key', {}).get('format')}, not {FORMAT}")
    if content_hash(meta["key"]) != content_hash(want):
        raise GridFileError(f"{path} is the grid of another scene (differs in {', '.join(_differences(meta['key'], want))})")
    record = grid.variant.struct(RayRecord)
    if points.dtype.itemsize != grid.points.dtype.numpy_dtype()["itemsize"] or points.shape != (grid.n_points,):
        raise GridFileError(f"{path}: its records do not match this engine's ({points.dtype}, {points.shape})")
    if level.shape != grid.point_level.shape or state.shape != grid.block_state.shape:
        raise GridFileError(f"{path}: its point levels {level.shape} or block states {state.shape} do not fit this grid")
    dev = grid.variant.device
    wp.copy(grid.points, wp.array(points, dtype=record, device=dev))  # into the grid's own arrays: a
    wp.copy(grid.point_level, wp.array(level, dtype=wp.int32, device=dev))  # captured build keeps them
    wp.copy(grid.block_state, wp.array(state, dtype=wp.int32, device=dev))
    grid.rays_per_level = list(meta["rays_per_level"])
    grid.built_hash = meta["hash"]
    grid.built_phi = float(meta["phi"])
    return grid


def _differences(a: dict, b: dict, prefix: str = "") -> list[str]:
    """The names (``camera.r``) whose values differ between two keys."""
    out = []
    for name in sorted(set(a) | set(b)):
        x, y = a.get(name), b.get(name)
        if isinstance(x, dict) and isinstance(y, dict):
            out += _differences(x, y, f"{prefix}{name}.")
        elif x != y:
            out.append(prefix + name)
    return out


def stored(path: str) -> bool:
    """A readable grid file is at ``path`` (without reading its records: :func:`load` checks them)."""
    try:
        with np.load(path) as z:
            return "meta" in z.files and "points" in z.files
    except (OSError, ValueError):
        return False


class GridSource:
    """Where a camera path finds grids by key (the content hash of kernels/grid/key.py's key)."""

    def get(self, key: str, make: Callable[[], AdaptiveGrid]) -> AdaptiveGrid | None:
        """The grid stored under ``key``, or None; ``make()`` allocates a grid to load it into."""
        raise NotImplementedError

    def put(self, key: str, grid: AdaptiveGrid) -> None:
        """Keep the built ``grid`` under ``key``."""
        raise NotImplementedError


class GridMemory(GridSource):
    """Built grids kept on their device, the ``max_grids`` most recently used (None: all)."""

    def __init__(self, max_grids: int | None = None):
        self.max_grids = max_grids
        self._grids: OrderedDict[str, AdaptiveGrid] = OrderedDict()

    def get(self, key: str, make: Callable[[], AdaptiveGrid] | None = None) -> AdaptiveGrid | None:
        grid = self._grids.get(key)
        if grid is not None:
            self._grids.move_to_end(key)
        return grid

    def put(self, key: str, grid: AdaptiveGrid) -> None:
        self._grids[key] = grid
        self._grids.move_to_end(key)
        while self.max_grids is not None and len(self._grids) > self.max_grids:
            self._grids.popitem(last=False)

    def __contains__(self, key: str) -> bool:
        return key in self._grids


class GridFolder(GridSource):
    """Grids stored in ``folder`` as ``kerr_grid_<key>.npz`` (a file that cannot be used is
    traced again and replaced)."""

    def __init__(self, folder: str):
        self.folder = folder

    @staticmethod
    def name(key: str) -> str:
        """A grid's file name in its folder."""
        return f"kerr_grid_{key[:24]}.npz"

    def path(self, key: str) -> str:
        return os.path.join(self.folder, self.name(key))

    def has(self, key: str) -> bool:
        return stored(self.path(key))

    def get(self, key: str, make: Callable[[], AdaptiveGrid]) -> AdaptiveGrid | None:
        path = self.path(key)
        if not os.path.isfile(path):
            return None
        try:
            return load(path, make())
        except GridFileError:
            return None  # traced again and replaced (atomic write)

    def put(self, key: str, grid: AdaptiveGrid) -> None:
        save(grid, self.path(key))

    def sweep(self) -> list[str]:
        """Remove the files killed writers left half-written (``<grid>.npz.tmp<pid>.npz`` whose
        pid is gone); returns their names."""
        found = []
        for name in os.listdir(self.folder) if os.path.isdir(self.folder) else ():
            pid = name.rpartition(TMP_MARK)[2].removesuffix(".npz")
            if ".npz" + TMP_MARK in name and pid.isdigit() and not process_alive(int(pid)):
                with contextlib.suppress(OSError):
                    os.remove(os.path.join(self.folder, name))
                    found.append(name)
        return found


__all__ = ["GridFileError", "GridFolder", "GridMemory", "GridSource", "load", "save", "stored"]
