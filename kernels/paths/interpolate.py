"""Frames between two grids ([Z23] ch. 5): a camera path needs grids at a few positions only.

A frame at fraction α between grid A (traced at one camera position) and grid B (another) is
made per pixel on the device, from the two grids with weights (1 − α, α) (kernels/frames/). Each
grid is read where the pixel's feature lies in it: the disk summaries of the two grids
(kernels/paths/summary.py: radial walks from the shadow's centre, the shadow's and the disk
segments' edges matched between A and B) give, per pixel, the point of A's and of B's image at the
same fraction between the same edges, so the shadow's edge and the disk's edges move continuously
from their place in A to their place in B ([VE21]'s shadow stretch and [Z23] §5.2's box
interpolation, as one radial warp). There each grid's leaf block gives the coverage of each fate
and the sky's and the disk's values at the pixel's centre and corners. Then (kernels/frames/blend.py)

- the coverages are blended linearly, (1 − α)·A + α·B;
- where both grids see the sky, the celestial directions at the centre and at each corner are
  blended on the sphere (unit vectors, normalised: no φ-wrap cases), and the sky's footprint is
  filtered once from the blended corners: the sky morphs instead of cross-fading;
- where both see the disk, the hit (r, φ unwrapped, p_r, p_θ), b and the affine length are
  blended and the disk is shaded once, with the frame's own camera for the redshift;
- where only one grid sees a fate, that grid's values stand (its coverage fades with α);
- behind a see-through disk, each grid's colour of what lies behind it, (1 − α)·A + α·B.

Edge anti-aliasing (``supersample_edges``; kernels/antialias.py): a pixel's class is the union of
the classes of the blocks it read in A and in B, so pixels at an edge in either grid, or where the
two disagree, get sub-pixel rays traced exactly from the frame's own camera.

α = 0 and α = 1 read their grid at the pixel itself and give the grids' own frames exactly. The
camera's φ is free in both grids (kernels/grid/store.py): each grid turns its points by its own
``phi_offset``.

Limits, measured in docs/BENCHMARKS.md: a segment seen in one grid only (a disk image appearing,
the direct image thinning to a line where the camera crosses the disk plane) still cross-fades,
so the spacing of grids is chosen by the error bound (kernels/paths/schedule.py) rather than
assumed.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import warp as wp

from ..antialias import class_edge_pixels, supersample_frame_edges
from ..frames.grids import grid_set, grid_view
from ..frames.kernel import launch_pixels, make_class_kernel, make_frame_kernel, square_pixel
from ..frames.sample import lattice_points, pixel_square
from ..frames.shade import GRID_AOV_NAMES, outputs, shading
from ..grid.lattice import AdaptiveGrid
from ..results import HostBuffers, to_host
from ..textures import SceneTextures
from ..tracer import Tracer
from ..variant import MODULE_OPTIONS, ScalarTypes, precision_struct
from .summary import Stretch, stretch, stretched_corner

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)


@precision_struct
def PathFrame(t: ScalarTypes):
    class PathFrame:
        """A frame at fraction α between two grids (slots 0: A, 1: B), its pixels counted from
        ``first`` (the CPU launches a frame in chunks)."""

        first: int
        alpha: t.scalar
        stretch: Stretch  # where each grid reads a pixel's feature (kernels/paths/summary.py)

    return PathFrame


@wp.func
def stretched_place(fr: Any, g: Any, k: int, xc: Any, yc: Any, xs: Any, ys: Any):
    """``place`` of a camera path's frame: grid k (0: A, 1: B) read where ``fr.stretch`` puts the
    pixel's feature at α, at its own end at the pixel itself."""
    alpha = fr.alpha
    x = xs[0]
    y = ys[0]
    if (k == 0 and alpha > type(alpha)(0.0)) or (k == 1 and alpha < type(alpha)(1.0)):
        x, y = stretched_corner(fr.stretch, g.fp, xs[0], ys[0], float(alpha), k)
    xc_k, yc_k, xs_k, ys_k = pixel_square(x, y)
    return lattice_points(g.fp, xc_k, yc_k, xs_k, ys_k)


blend_kernel = make_frame_kernel(__name__, lambda t: PathFrame[t.name], square_pixel, stretched_place, name="blend_kernel")
blend_class_kernel = make_class_kernel(__name__, lambda t: PathFrame[t.name], square_pixel, stretched_place, name="blend_class_kernel")


def blend_grids(a: AdaptiveGrid, b: AdaptiveGrid, alpha: float, phi_offset_a: float, phi_offset_b: float):
    """The :data:`~kernels.frames.grids.GridSet` of a frame at ``alpha`` between ``a`` and ``b``,
    each turned by its own φ offset: weights (1 − α, α) in the grids' precision, and in float32
    (1 − α₃₂, α₃₂) with α₃₂ the weight α rounded to float32."""
    v = a.variant
    T = np.dtype(v.precision).type
    w = [T(1.0) - T(alpha), T(alpha)]
    a32 = np.float32(T(alpha))
    return grid_set(v, [grid_view(a, phi_offset_a), grid_view(b, phi_offset_b)], w, [np.float32(1.0) - a32, a32])


def path_frame(variant, alpha: float, warp: Stretch, first: int):
    fr = variant.struct(PathFrame)()
    fr.first = first
    fr.alpha = variant.scalar(alpha)
    fr.stretch = warp
    return fr


class BlendFrame:
    """Frames between two built grids of the same image, levels and variant (module docstring),
    shaded with ``textures`` (the frame's own scene: its camera sets the disk's redshift)."""

    def __init__(self, a: AdaptiveGrid, b: AdaptiveGrid, textures: SceneTextures, out: tuple | None = None, warp: Stretch | None = None):
        """``out``: (rgba, aov) buffers of a previous BlendFrame of the same image, to reuse;
        ``warp``: the two grids' matched summaries (kernels/paths/summary.stretch), None: each
        grid read at the pixel itself (edges cross-fade)."""
        if (a.variant, a.projection, a.levels, a.through, a.sample_offset) != (b.variant, b.projection, b.levels, b.through, b.sample_offset):
            raise ValueError("frames blend two grids of the same variant, image, levels and transparency")
        self.a, self.b, self.textures = a, b, textures
        self.warp = stretch(None, None, a.variant.device) if warp is None else warp
        n = a.width * a.height
        dev = a.variant.device
        if out is None:
            out = (wp.zeros(n, dtype=wp.vec4f, device=dev), wp.zeros((len(GRID_AOV_NAMES), n), dtype=wp.float32, device=dev))
        self.rgba, self.aov = out
        self.frame_ms = 0.0
        self._made = None  # (alpha, φ offset of A, of B) of the last generate()

    def generate(self, alpha: float, phi_offset_a: float = 0.0, phi_offset_b: float = 0.0) -> None:
        """The frame at ``alpha`` ∈ [0, 1]; each grid turned by its own φ offset."""
        if not 0.0 <= alpha <= 1.0:
            raise ValueError(f"alpha must lie in [0, 1], got {alpha}")
        g = self.a
        dev = g.variant.device
        gs = blend_grids(self.a, self.b, alpha, phi_offset_a, phi_offset_b)
        sh = shading(self.textures)
        n = g.width * g.height
        wp.synchronize_device(dev)
        t0 = time.perf_counter()
        self.aov.zero_()
        out = outputs(self.rgba, self.aov)
        launch_pixels(blend_kernel, g.variant, n, lambda first: [gs, path_frame(g.variant, alpha, self.warp, first), sh], [out])
        wp.synchronize_device(dev)
        self.frame_ms = 1e3 * (time.perf_counter() - t0)
        self._made = (float(alpha), float(phi_offset_a), float(phi_offset_b))

    def classes(self) -> wp.array:
        """Per pixel (int32, on the device) the class bits of the blocks the last frame read
        (``blend_class_kernel``), launched as ``generate`` launches."""
        if self._made is None:
            raise ValueError("generate() a frame before classifying its pixels")
        alpha, phi_a, phi_b = self._made
        g = self.a
        n = g.width * g.height
        out = wp.empty(n, dtype=wp.int32, device=g.variant.device)
        gs = blend_grids(self.a, self.b, alpha, phi_a, phi_b)
        launch_pixels(blend_class_kernel, g.variant, n, lambda first: [gs, path_frame(g.variant, alpha, self.warp, first)], [out])
        return out

    def supersample_edges(self, tracer: Tracer, samples: int, progress=None) -> dict:
        """Replace the last frame's edge pixels (kernels/antialias.py: classes differing within a
        pixel, between its two grids or from a 4-neighbour) with the box filter of up to
        ``samples`` rays traced exactly by ``tracer`` (the frame's own camera). Stats as
        ``antialias.supersample_frame_edges``; ``samples`` 1: nothing changes."""
        find = lambda: class_edge_pixels(self.classes(), self.a.projection)  # noqa: E731
        return supersample_frame_edges(tracer, self.textures, self.a.projection, find, self.rgba, samples, progress)

    def beauty(self, pool: HostBuffers | None = None, half: bool = False) -> np.ndarray:
        return to_host(self.rgba, pool, half).reshape(self.a.height, self.a.width, 4)

    def aovs(self, names=None, pool: HostBuffers | None = None) -> dict[str, np.ndarray]:
        shape = (self.a.height, self.a.width)
        names = GRID_AOV_NAMES if names is None else names
        return {name: to_host(self.aov[GRID_AOV_NAMES.index(name)], pool).reshape(shape) for name in names}


__all__ = ["BlendFrame", "PathFrame", "blend_class_kernel", "blend_grids", "blend_kernel"]
