"""Frame generation from an adaptive grid ([VE21]; [Z23] §2.3, §4.2): a still, one grid of weight 1.

Each pixel reads the finest block containing its centre; the corners are grouped by fate and each
group's values interpolated bilinearly (weights renormalised within the group, φ unwrapped) —
never across fates; the pixel's colour is the groups' colours weighted by their bilinear coverage
(at the disk or shadow edge of a max-level block this is a 2×2 supersample). The sky is filtered
over the pixel's footprint, the disk shaded with its footprint, and a see-through disk blended
over what lies behind it. The frame kernel, its sampler and its shading are kernels/frames/'s,
shared with the camera path's frames (two grids) and the viewport's (four).

A moving camera (docs/MOTION.md): the lattice traces its boosted looks (the grid's projection
carries the velocity), and each pixel's colours get its own E_c/E_F at the pixel centre
(``FramePixel.doppler``, kernels/frames/shade.py): the disk's g and the sky's g⁴ and colour.
"""

from __future__ import annotations

import time
from typing import Callable, Iterable

import numpy as np
import warp as wp

from ..frames.grids import FrameParams, GridView, frame_params, grid_set, grid_view
from ..frames.kernel import launch_pixels, make_class_kernel, make_frame_kernel, square_pixel, square_place
from ..frames.shade import BACKGROUND_MODES, GRID_AOV_NAMES, MAX_MAGNIFICATION, outputs, shading
from ..results import HostBuffers, to_host
from ..scene import ValidationError
from ..textures import SceneTextures
from ..variant import MODULE_OPTIONS
from .lattice import AdaptiveGrid

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)


@wp.struct
class StillFrame:
    """A still's pixels counted from ``first`` (the CPU launches a frame in chunks)."""

    first: int


def still_frame(first: int) -> StillFrame:
    fr = StillFrame()
    fr.first = first
    return fr


# The kernels of a still, in this module's Warp modules (kernels/frames/kernel.py).
frame_kernel = make_frame_kernel(__name__, lambda t: StillFrame, square_pixel, square_place, one_grid=True)
class_kernel = make_class_kernel(__name__, lambda t: StillFrame, square_pixel, square_place, one_grid=True)


class GridFrame:
    """Frame generation from an :class:`AdaptiveGrid` with a scene's :class:`SceneTextures`.

    Output buffers are allocated once; ``generate()`` is one launch.
    """

    def __init__(self, grid: AdaptiveGrid, textures: SceneTextures, background: str = "footprint", magnify_sky: bool = False):
        if background not in BACKGROUND_MODES:
            raise ValidationError(f"background must be one of {', '.join(BACKGROUND_MODES)}, got {background!r}")
        self.grid = grid
        self.textures = textures
        self.background = background
        self.magnify_sky = bool(magnify_sky)
        dev = grid.variant.device
        n = grid.width * grid.height
        self.rgba = wp.zeros(n, dtype=wp.vec4f, device=dev)
        self.aov = wp.zeros((len(GRID_AOV_NAMES), n), dtype=wp.float32, device=dev)
        self.phi_offset = 0.0  # radians: the camera's φ minus the φ of the grid's camera
        self.frame_ms = 0.0

    def view(self) -> GridView:
        """The grid as the frame reads it: turned by ``phi_offset``."""
        return grid_view(self.grid, self.phi_offset)

    def generate(self, progress: Callable[[float], bool] | None = None) -> None:
        """Make the frame: one launch on CUDA; on the CPU chunks of ``CPU_CHUNK`` pixels over the
        cores, ``progress`` asked between chunks (False: RenderCancelled, within a chunk's time)."""
        g = self.grid
        dev = g.variant.device
        view = self.view()
        gs = grid_set(g.variant, [view], [1.0])
        moving = view.fp.proj.boost != 0  # as the kernel tells (FramePixel.proj): the sky's colour temperatures
        sh = shading(self.textures, self.background, self.magnify_sky, moving=moving)
        n = g.width * g.height
        wp.synchronize_device(dev)
        t0 = time.perf_counter()
        self.aov.zero_()
        out = outputs(self.rgba, self.aov)
        report = None if progress is None else lambda _f: progress(1.0)
        launch_pixels(frame_kernel, g.variant, n, lambda first: [gs, still_frame(first), sh], [out], report)
        wp.synchronize_device(dev)
        self.frame_ms = 1e3 * (time.perf_counter() - t0)

    def classes(self) -> wp.array:
        """Per pixel (int32, on the device) the class bits (kernels/antialias.py) of the corners
        of the pixel's leaf block, launched as ``generate`` launches."""
        g = self.grid
        n = g.width * g.height
        out = wp.empty(n, dtype=wp.int32, device=g.variant.device)
        gs = grid_set(g.variant, [self.view()], [1.0])
        launch_pixels(class_kernel, g.variant, n, lambda first: [gs, still_frame(first)], [out])
        return out

    def beauty(self, pool: HostBuffers | None = None, half: bool = False) -> np.ndarray:
        """The frame's RGBA, (H, W, 4) float32 (``half``: float16): the caller's own copy
        (``pool``: see ``to_host``)."""
        return to_host(self.rgba, pool, half).reshape(self.grid.height, self.grid.width, 4)

    def aovs(self, names: Iterable[str] | None = None, pool: HostBuffers | None = None) -> dict[str, np.ndarray]:
        """AOV images (``names``, default all of ``GRID_AOV_NAMES``), (H, W) float32 copies."""
        shape = (self.grid.height, self.grid.width)
        names = GRID_AOV_NAMES if names is None else names
        return {name: to_host(self.aov[GRID_AOV_NAMES.index(name)], pool).reshape(shape) for name in names}


__all__ = [
    "BACKGROUND_MODES", "GRID_AOV_NAMES", "MAX_MAGNIFICATION", "FrameParams", "GridFrame", "GridView", "StillFrame",
    "class_kernel", "frame_kernel", "frame_params", "grid_view",
]  # fmt: skip
