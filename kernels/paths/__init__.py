"""Camera paths ([Z23] ch. 5): frames interpolated between grids traced at a few camera positions.

- ``interpolate``: the frame between two grids (:class:`BlendFrame`);
- ``summary``: each grid's disk summary, whose matched edges warp the frame between two grids
  (:class:`DiskSummary`);
- ``schedule``: where along a path grids are traced, chosen by an error bound.
"""

from .interpolate import BlendFrame
from .summary import DiskSummary

__all__ = ["BlendFrame", "DiskSummary"]
