"""Grid levels and bounds chosen from the image (no Warp): which block sizes a grid uses.

Level l has blocks of ``2**(P − l)`` pixels, P = :func:`pixel_level` (H) = ⌈log₂ H⌉, so level P
blocks are single pixels whose corners are pixel corners, and an equirectangular 2H×H image has
2^l rows of blocks over θ ∈ [0, π] as in [VE21]. ``min_level`` ≤ l ≤ ``max_level`` ≤ P. The
coarse blocks tile a domain padded up to a multiple of their size (rows below the image, or
columns right of a pinhole window, are traced but never shown); equirectangular widths must be
a multiple of the coarsest block because column W wraps onto column 0. An equirectangular grid's
level 0 is one row of blocks from pole to pole whose corners are the two poles' directions only:
every block of it refines (``AdaptiveGrid.classify``), whatever those corners see.
"""

from __future__ import annotations

import math

import numpy as np

from ..projection import Projection
from ..scene import RenderSettings, ValidationError

DEFAULT_BOUND_PIXELS = 1.0  # default deformation bound, in pixels (see ``default_deform_bound``)
MIN_LEVEL_DEPTH = 6  # default coarsest blocks: at most 2^6 = 64 pixels...
MAX_BLOCK_ANGLE = math.pi / 32  # ...and at most 5.6° across, so that small features (a distant
# hole's shadow spans ~10/r rad) are sampled by some corner of the coarsest level.


def pixel_level(height: int) -> int:
    """The level whose blocks are single pixels: ⌈log₂ H⌉."""
    return max(0, int(math.ceil(math.log2(height)))) if height > 1 else 0


def default_deform_bound(settings: RenderSettings | Projection) -> float:
    """``DEFAULT_BOUND_PIXELS`` pixel's angle (radians): π/H for 360° images, 2 tan(fov/2)/W for a
    pinhole (the measured trade of other bounds: docs/BENCHMARKS.md)."""
    projection = settings if isinstance(settings, Projection) else Projection.of(settings)
    return DEFAULT_BOUND_PIXELS * projection.pixel_angle


def default_levels(settings: RenderSettings) -> tuple[int, int]:
    """(min_level, max_level): one-pixel finest blocks; coarsest blocks of at most
    ``MIN_LEVEL_DEPTH`` levels above and ``MAX_BLOCK_ANGLE`` across, shallower where a 360° image's
    width is not a multiple of the block."""
    top = pixel_level(settings.height)
    projection = Projection.of(settings)
    pixel_angle = projection.pixel_angle
    depth = MIN_LEVEL_DEPTH
    while depth > 0 and ((1 << depth) * pixel_angle > MAX_BLOCK_ANGLE or (projection.wraps and settings.width % (1 << depth))):
        depth -= 1
    return max(0, top - depth), top


def nearest_disk_distance(camera, r_in: float, r_out: float) -> float:
    """Flat-space distance (units of M) from the camera to the nearest point of the annulus
    r_in ≤ ρ ≤ r_out, z = 0, at least 1 M (a camera on the disk would otherwise ask for bound 0).

    The default disk bound is ``deform_bound`` × this: the sky bound seen from the camera as a
    length on the disk where the disk is closest (thesis scene, r = 50, θ = 0.45π, disk 6–40:
    12.2 M)."""
    rho = camera.r * math.sin(camera.theta)
    z = camera.r * math.cos(camera.theta)
    d_rho = max(0.0, r_in - rho, rho - r_out) if r_out > r_in else 0.0
    return max(1.0, math.hypot(z, d_rho))


def check_levels(settings: RenderSettings, min_level: int, max_level: int) -> None:
    """Raise ValidationError unless the levels fit the image (module docstring)."""
    for name, v in (("min_level", min_level), ("max_level", max_level)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            raise ValidationError(f"{name} must be an integer, got {v!r}")
    top = pixel_level(settings.height)
    if not 0 <= min_level <= max_level <= top:
        raise ValidationError(
            f"grid levels must satisfy 0 <= min_level <= max_level <= {top} (level {top} = one-pixel "
            f"blocks for height {settings.height}), got min_level={min_level}, max_level={max_level}"
        )
    block = 1 << (top - min_level)
    if Projection.of(settings).wraps and settings.width % block != 0:
        raise ValidationError(
            f"360° width {settings.width} must be a multiple of the coarsest grid block ({block} px at "
            f"min_level {min_level}) because column W wraps onto column 0; raise min_level or change the width"
        )


__all__ = [
    "DEFAULT_BOUND_PIXELS",
    "check_levels",
    "default_deform_bound",
    "default_levels",
    "nearest_disk_distance",
    "pixel_level",
]
