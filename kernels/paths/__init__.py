"""Camera paths ([Z23] ch. 5): frames interpolated between grids traced at a few camera positions.

- ``interpolate``: the frame between two grids (:class:`BlendFrame`);
- ``schedule``: where along a path grids are traced, chosen by an error bound.
"""

from .interpolate import BlendFrame

__all__ = ["BlendFrame"]
