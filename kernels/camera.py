"""Camera projections: pixel → look direction in the camera frame (forward, right, up).

Equirectangular (360°): pixel (i, j), j = 0 the top row, u = (i + ½)/W, v = (j + ½)/H,
azimuth ψ = 2π(u − ½) (positive to the right), polar angle ϑ = πv (0 = up);
N = sinϑ cosψ·forward + sinϑ sinψ·right + cosϑ·up; the image centre looks at the hole.

Pinhole: horizontal field of view ``fov``; pixel (i, j) looks along forward + x·right + y·up with
x = (2(i + ½)/W − 1)·tan(fov/2), y = (1 − 2(j + ½)/H)·tan(fov/2)·H/W.

Both map continuous pixel coordinates (i, j may be fractional: grid corners sit at integers), so
the adaptive grid samples exactly the same directions as the per-pixel renderer.
"""

from __future__ import annotations

from typing import Any

import warp as wp

EQUIRECT = wp.constant(0)
PINHOLE = wp.constant(1)


@wp.func
def look_direction(x: Any, y: Any, width: Any, height: Any, projection: int, tan_half_fov: Any):
    """Unit look direction (forward, right, up) at continuous pixel position (x, y).

    (x, y) = (i + ½, j + ½) is the centre of pixel (i, j); (0, 0) its top-left corner.
    """
    one = type(x)(1.0)
    if projection == EQUIRECT:
        psi = type(x)(2.0) * type(x)(wp.pi) * (x / width - type(x)(0.5))
        vartheta = type(x)(wp.pi) * (y / height)
        st = wp.sin(vartheta)
        return wp.vector(st * wp.cos(psi), st * wp.sin(psi), wp.cos(vartheta))
    px = (type(x)(2.0) * x / width - one) * tan_half_fov
    py = (one - type(x)(2.0) * y / height) * tan_half_fov * height / width
    return wp.normalize(wp.vector(one, px, py))


@wp.kernel
def pixel_looks_kernel(
    width: int,
    height: int,
    projection: int,
    tan_half_fov: Any,
    looks: wp.array(dtype=Any),
):
    """Look direction through the centre of every pixel, row-major (j·W + i)."""
    tid = wp.tid()
    i = tid % width
    j = tid // width
    half = type(tan_half_fov)(0.5)
    x = type(tan_half_fov)(float(i)) + half
    y = type(tan_half_fov)(float(j)) + half
    looks[tid] = look_direction(
        x, y, type(tan_half_fov)(float(width)), type(tan_half_fov)(float(height)), projection, tan_half_fov
    )


for _T, _V3 in ((wp.float32, wp.vec3f), (wp.float64, wp.vec3d)):
    wp.overload(pixel_looks_kernel, {"tan_half_fov": _T, "looks": wp.array(dtype=_V3)})
