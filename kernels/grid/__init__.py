"""Adaptive geodesic grid on the device, and frame generation from it. [VE21]; [Z23] §2.3, §4.2.

The camera sky (an equirectangular 360° image or a pinhole window, W×H pixels) is covered by
square blocks whose corners are traced with :class:`~kernels.tracer.Tracer`. A block is split into
four when interpolating its corners would be wrong; the grid stops at ``max_level``. A frame is
then made from the grid without tracing: each pixel interpolates the corners of the finest block
that contains it. One job a module:

- ``levels``: which block sizes an image uses (no Warp);
- ``refine``: the refinement rule (which blocks split);
- ``lattice``: the lattice of points, marking and compacting each level's rays, :class:`AdaptiveGrid`;
- ``block``: a point's leaf block and interpolation within it (kernels/frames/ reads grids so);
- ``frame``: a still's frame, :class:`GridFrame` (made by kernels/frames/, which reads the modules
  above: it is imported on first use, so that importing them does not import frame generation);
- ``key``: what a grid depends on (its levels, bounds, key and hash);
- ``store``: saving and loading grids, in memory or in a folder;
- ``debug``: the thesis' grid image.
"""

from .debug import grid_image
from .key import GridSpec, content_hash, grid_key, grid_levels
from .lattice import AdaptiveGrid
from .levels import DEFAULT_BOUND_PIXELS, check_levels, default_deform_bound, default_levels, nearest_disk_distance, pixel_level
from .refine import ABSENT, LEAF, REFINED, REFINED_DISK_EDGE

_FRAME = ("BACKGROUND_MODES", "GRID_AOV_NAMES", "MAX_MAGNIFICATION", "GridFrame")


def __getattr__(name: str):
    """The frame module's names, imported on first use (module docstring)."""
    if name in _FRAME:
        from . import frame

        globals()[name] = value = getattr(frame, name)
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "ABSENT",
    "BACKGROUND_MODES",
    "DEFAULT_BOUND_PIXELS",
    "GRID_AOV_NAMES",
    "LEAF",
    "MAX_MAGNIFICATION",
    "REFINED",
    "REFINED_DISK_EDGE",
    "AdaptiveGrid",
    "GridFrame",
    "GridSpec",
    "check_levels",
    "content_hash",
    "default_deform_bound",
    "default_levels",
    "grid_image",
    "grid_key",
    "grid_levels",
    "nearest_disk_distance",
    "pixel_level",
]
