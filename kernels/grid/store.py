"""Stored grids: what a traced grid depends on (its key and content hash), saving and loading.

A grid's traced values depend on the spin, the camera's r and θ, the disk's radii and
transparency, the integrator (precision, tolerance, step limit) and the grid's own geometry and
bounds — not on the camera's φ: the metric is stationary and axisymmetric, so a camera turned by
Δφ about the spin axis sees every geodesic turned with it, and a frame is made from the same grid
with φ∞ and the disk's φ offset by Δφ (``GridFrame.phi_offset``). Nor on the disk's colouring or
the sky, which only frame generation reads. An orbit at fixed r and θ needs one grid.

A saved grid is an ``.npz`` (its records, point levels, block states and its key as JSON),
written atomically; :func:`load` refuses a file whose key is not the grid the caller asks for.
"""

from __future__ import annotations

import json
import os

import numpy as np
import warp as wp

from ..tracer import RayRecord
from .lattice import FORMAT, AdaptiveGrid, content_hash, grid_key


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
    tmp = f"{path}.tmp{os.getpid()}.npz"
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
        diff = sorted(k for k in want if meta["key"].get(k) != want[k])
        raise GridFileError(f"{path} is the grid of another scene (differs in {', '.join(diff)})")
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


__all__ = ["GridFileError", "content_hash", "grid_key", "load", "save"]
