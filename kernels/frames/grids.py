"""The grids a frame is made from, as frame kernels read them (kernels/frames/kernel.py).

A :data:`GridView` is one built grid: its lattice (:data:`FrameParams`), its blocks' states and its
points, turned about the spin axis by ``phi_offset`` (the camera's φ minus the φ the grid was traced
from: the metric is axisymmetric, kernels/grid/store.py). A :data:`GridSet` is up to four of them
over one image layout with their weights: a still reads one grid (weight 1), a frame of a camera
path two ((1 − α, α)), the viewport four (the bilinear weights of its lattice cell's corners). A
slot of weight 0 is not read.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import warp as wp

from ..projection import ProjectionParams
from ..tracer import RayRecord
from ..variant import MODULE_OPTIONS, ScalarTypes, Variant, precision_struct

if TYPE_CHECKING:
    from ..grid.lattice import AdaptiveGrid

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)

MAX_GRIDS = 4
# What lies behind a see-through disk, blended over the grids (kernels/frames/kernel.py):
BEHIND_READ = 0  # every grid read, by its float32 weight (stills, camera paths)
BEHIND_DISK = 1  # the grids that see the disk at the pixel, weights renormalised (the viewport)
# Around which φ the disk's φ at the footprint's corners is unwrapped (kernels/frames/blend.py):
PHI_CORNER = 0  # the first grid's at the same corner (stills, camera paths)
PHI_CENTRE = 1  # the first grid's at the centre (the viewport)


@precision_struct
def FrameParams(t: ScalarTypes):
    class FrameParams:
        """A grid's image and lattice as frame generation reads them."""

        proj: ProjectionParams[t.name]
        width: int
        height: int
        nx: int  # finest blocks across and down
        ny: int
        gw: int  # lattice points across
        wrap: int
        min_level: int
        max_level: int
        finest_px: t.scalar  # pixels per finest block
        offset: t.scalar  # sample offset of the lattice
        through: int  # a see-through disk: the points carry what lies behind it
        phi_offset: t.scalar  # the camera's φ minus the φ the grid was traced from (symmetry)

    return FrameParams


@precision_struct
def GridView(t: ScalarTypes):
    class GridView:
        """One grid as frame generation reads it."""

        fp: FrameParams[t.name]
        state: wp.array(dtype=wp.int32)
        level_offset: wp.array(dtype=wp.int32)
        points: wp.array(dtype=RayRecord[t.name])

    return GridView


@precision_struct
def GridSet(t: ScalarTypes):
    class GridSet:
        """Up to four grids of one image layout blended into one frame (module docstring)."""

        g0: GridView[t.name]
        g1: GridView[t.name]
        g2: GridView[t.name]
        g3: GridView[t.name]
        weights: t.vec4  # > 0: the slot is read; the blend of coverages, sky directions, disk hits
        mix: wp.vec4f  # the weights in float32: what is blended in float32 (the colour behind the disk, steps, |H|)
        behind: int  # BEHIND_READ or BEHIND_DISK
        phi_ref: int  # PHI_CORNER or PHI_CENTRE
        slots: int  # slots to loop over, read at run time: the kernels' loops over the grids are not unrolled

    return GridSet


@wp.func
def grid_at(gs: Any, k: int):
    """Slot k of a :data:`GridSet`. Kernels pick the slot's grid first and then make one call of the
    sampler: a call per slot had the compiler inline the whole sampling once per grid (NVRTC 98 s
    for the viewport's module, 51.7 s against 33.9 s for the camera path's; docs/BENCHMARKS.md)."""
    g = gs.g0
    if k == 1:
        g = gs.g1
    elif k == 2:
        g = gs.g2
    elif k == 3:
        g = gs.g3
    return g


def frame_params(grid: AdaptiveGrid, phi_offset: float = 0.0):
    """The :data:`FrameParams` of ``grid`` turned by ``phi_offset``."""
    g = grid
    T = g.variant.scalar
    fp = g.variant.struct(FrameParams)()
    fp.proj = g.projection.params(g.variant.precision)
    fp.width, fp.height = g.width, g.height
    fp.nx, fp.ny, fp.gw, fp.wrap = g.nx, g.ny, g.gw, int(g.wrap)
    fp.min_level, fp.max_level = g.min_level, g.max_level
    fp.finest_px, fp.offset = T(g.finest_px), T(g.sample_offset)
    fp.through = int(g.through)
    fp.phi_offset = T(phi_offset)
    return fp


def grid_view(grid: AdaptiveGrid, phi_offset: float = 0.0):
    """The :data:`GridView` of ``grid`` turned by ``phi_offset``."""
    v = grid.variant.struct(GridView)()
    v.fp = frame_params(grid, phi_offset)
    v.state, v.level_offset, v.points = grid.block_state, grid.level_offset, grid.points
    return v


def grid_set(variant: Variant, views: list, weights, mix=None, behind: int = BEHIND_READ, phi_ref: int = PHI_CORNER):
    """The :data:`GridSet` of up to four :data:`GridView` s and their weights (in the variant's
    precision: numpy scalars of it are taken as they are); ``mix``: the weights in float32 (None:
    the weights rounded to float32); ``behind`` and ``phi_ref`` (kernels/frames/blend.py): how the
    grids are blended. Unused slots repeat the first grid with weight 0."""
    if not 1 <= len(views) <= MAX_GRIDS or len(weights) != len(views):
        raise ValueError(f"a frame blends 1 to {MAX_GRIDS} grids with one weight each, got {len(views)} and {len(weights)}")
    w = np.zeros(MAX_GRIDS, dtype=np.dtype(variant.precision))
    w[: len(weights)] = weights
    m = np.zeros(MAX_GRIDS, dtype=np.float32)
    m[: len(weights)] = w[: len(weights)] if mix is None else mix
    gs = variant.struct(GridSet)()
    gs.g0, gs.g1, gs.g2, gs.g3 = list(views) + [views[0]] * (MAX_GRIDS - len(views))
    gs.weights = variant.vec4(*w)
    gs.mix = wp.vec4f(*m)
    gs.behind = int(behind)
    gs.phi_ref = int(phi_ref)
    gs.slots = len(views)
    return gs


__all__ = [
    "BEHIND_DISK", "BEHIND_READ", "MAX_GRIDS", "PHI_CENTRE", "PHI_CORNER", "FrameParams", "GridSet", "GridView", "frame_params",
    "grid_at", "grid_set", "grid_view",
]  # fmt: skip
