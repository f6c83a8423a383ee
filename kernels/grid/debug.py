"""The [Z23] §4.2.3 "grid image": which lattice points a grid traced, and what they saw."""

from __future__ import annotations

from typing import Any

import numpy as np
import warp as wp

from ..geodesic import DISK, ESCAPED, HORIZON
from ..tracer import RayRecord
from ..variant import MODULE_OPTIONS, precision_kernel
from .lattice import AdaptiveGrid

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)


@precision_kernel(lambda t: {"points": wp.array(dtype=RayRecord[t.name])})
def grid_image_kernel(
    point_level: wp.array(dtype=wp.int32), points: wp.array(dtype=Any), r_in: float, r_out: float, img: wp.array(dtype=wp.vec3f)
):  # fmt: skip
    """Black unsampled, red horizon, magenta unresolved; escaped (0, φ∞/2π, θ∞/π) as [Z23]
    Fig. 3.1; disk (½, (r − r_in)/(r_out − r_in), φ/2π)."""
    p = wp.tid()
    c = wp.vec3f(0.0, 0.0, 0.0)
    if point_level[p] >= 0:
        rec = points[p]
        f = rec.fate
        if f == ESCAPED:
            c = wp.vec3f(0.0, float(rec.sky[1]) / (2.0 * wp.pi), float(rec.sky[0]) / wp.pi)
        elif f == HORIZON:
            c = wp.vec3f(1.0, 0.0, 0.0)
        elif f == DISK:
            c = wp.vec3f(0.5, (float(rec.hit[0]) - r_in) / (r_out - r_in), float(rec.hit[1]) / (2.0 * wp.pi))
        else:
            c = wp.vec3f(1.0, 0.0, 1.0)
    img[p] = c


def grid_image(grid: AdaptiveGrid) -> np.ndarray:
    """(gh, gw, 3) float32, one pixel per finest-lattice point (colours: ``grid_image_kernel``).
    Row 0 is y = 0."""
    dev = grid.variant.device
    img = wp.zeros(grid.n_points, dtype=wp.vec3f, device=dev)
    r_in, r_out = grid.resolved.r_in, grid.resolved.r_out
    if not r_out > r_in:
        r_in, r_out = 0.0, 1.0
    wp.launch(grid_image_kernel[grid.variant.precision], dim=grid.n_points, inputs=[grid.point_level, grid.points, float(r_in), float(r_out)], outputs=[img], device=dev)
    return img.numpy().reshape(grid.gh, grid.gw, 3)


__all__ = ["grid_image"]
