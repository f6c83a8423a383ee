"""Frames made from grids: one sampler, one blend and one shading for every frame kind.

A still reads one grid (kernels/grid/frame.py), a frame of a camera path two (kernels/paths/
interpolate.py), a viewport frame up to four (kernels/viewport/frame.py). One job a module:

- ``grids``: the grids as kernels read them (:data:`GridView`) and a frame's set of them with
  their weights (:data:`GridSet`);
- ``sample``: one grid read at a pixel's footprint, its centre and four corners;
- ``blend``: the N-grid blend of coverages, sky directions and disk hits;
- ``shade``: the pixel's sky and disk colours, what the pixel contributes (:data:`FramePixel`),
  the outputs;
- ``behind``: what lies behind a see-through disk;
- ``kernel``: the frame kernel of a kind of frame, made from its ``pixel`` and ``place`` functions.
"""

from .grids import BEHIND_DISK, BEHIND_READ, FrameParams, GridSet, GridView, frame_params, grid_set, grid_view
from .kernel import launch_pixels, make_class_kernel, make_frame_kernel
from .shade import BACKGROUND_MODES, GRID_AOV_NAMES, MAX_MAGNIFICATION, FrameOutputs, FramePixel, Shading, make_shading, outputs, shading

__all__ = [
    "BACKGROUND_MODES", "BEHIND_DISK", "BEHIND_READ", "GRID_AOV_NAMES", "MAX_MAGNIFICATION", "FrameOutputs", "FrameParams",
    "FramePixel", "GridSet", "GridView", "Shading", "frame_params", "grid_set", "grid_view", "launch_pixels",
    "make_class_kernel", "make_frame_kernel", "make_shading", "outputs", "shading",
]  # fmt: skip
