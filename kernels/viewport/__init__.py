"""Free movement in the viewport ([Z23] ch. 6 and §9.2.2): frames of a free view interpolated
bilinearly from four 360° grids at lattice nodes in (ln r, θ), built ahead of the motion on a
background thread.

- ``view``: the view (position, orientation, frustum) and the lattice of grid positions;
- ``frame``: the view's frame from up to four grids (device kernel);
- ``cache``: stored grids and the builder thread;
- ``engine``: :class:`ViewportEngine`, one ``update`` per redraw;
- ``navigation``: a recorded navigation for measurements (tools/replay_nav.py) and tests.
"""

from .engine import UpdateResult, ViewportEngine, grid_height_for
from .view import DEFAULT_ERROR_BOUND, View, ViewLattice, perspective_matrix, view_from_matrices, view_matrix_looking_at

__all__ = [
    "DEFAULT_ERROR_BOUND",
    "UpdateResult",
    "View",
    "ViewLattice",
    "ViewportEngine",
    "grid_height_for",
    "perspective_matrix",
    "view_from_matrices",
    "view_matrix_looking_at",
]
