"""What lies behind a see-through disk at a pixel, from one grid's block ([Z23] §4.2.5).

Every grid point carries what its ray meets after its first disk hit (the tracer's ``behind_*``
values: for a ray that never hits the disk, its own). They are continuous across the disk's edge,
so behind the disk they are interpolated as the front values are, grouped by behind fate and each
group weighted by its coverage: the sky behind with its own footprint (``Shading.behind_background``),
a second disk image point-sampled as the per-pixel renderer does (no footprint, the front disk's
μ), the shadow black. The frame blends the disk's colour over it (kernels/shading.disk_over).

Over a frame's grids the colours are summed by their float32 weights: every grid read
(``BEHIND_READ``: stills, camera paths) or the grids that see the disk at the pixel, the sum
divided by their weights' (``BEHIND_DISK``: the viewport; kernels/frames/grids.py).
"""

from __future__ import annotations

from typing import Any

import warp as wp

from ..geodesic import DISK, ESCAPED
from ..grid.block import group_weights, interp_hit, interp_sky, weighted_mean4
from ..shading import disk_shade_seen
from ..variant import MODULE_OPTIONS
from .grids import BEHIND_READ
from .sample import corner_skies
from .shade import POINT, Shading, sky_color

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)


@wp.func
def behind_color(sh: Shading, px: Any, b: Any, mu: wp.float64):
    """The colour behind the disk at the pixel from grid block ``b`` (a GridBlock, its centre's and
    corners' weights; module docstring); ``mu``: the front disk's lensing factor. A moving camera
    sees it with the pixel's E_c/E_F (``px.doppler``, kernels/frames/shade.py)."""
    w = b.w
    zero = type(w[0])(0.0)
    f = wp.vec4i(b.r0.behind_fate, b.r1.behind_fate, b.r2.behind_fate, b.r3.behind_fate)
    w_esc = group_weights(w, f, ESCAPED)
    w_disk = group_weights(w, f, DISK)
    c_esc = w_esc[0] + w_esc[1] + w_esc[2] + w_esc[3]
    c_disk = w_disk[0] + w_disk[1] + w_disk[2] + w_disk[3]
    color = wp.vec3f(0.0, 0.0, 0.0)
    if c_esc > zero:
        s_c = interp_sky(w_esc, b.r0.behind_sky, b.r1.behind_sky, b.r2.behind_sky, b.r3.behind_sky)
        ts = wp.vector(zero, zero, zero, zero)
        ps = wp.vector(zero, zero, zero, zero)
        if sh.behind_background != POINT or sh.magnify_sky != 0:  # the footprint's corners are needed
            ts, ps = corner_skies(b, f, s_c, b.r0.behind_sky, b.r1.behind_sky, b.r2.behind_sky, b.r3.behind_sky)
        c_sky, mag = sky_color(sh, px, s_c[0], s_c[1], ts, ps, sh.behind_background, False)
        color = color + float(c_esc) * c_sky
    if c_disk > zero:
        hb = interp_hit(w_disk, b.r0.behind_hit, b.r1.behind_hit, b.r2.behind_hit, b.r3.behind_hit)
        bb = weighted_mean4(w_disk, b.r0.consts[0], b.r1.consts[0], b.r2.consts[0], b.r3.consts[0])
        d0 = wp.float64(0.0)
        c_d, g_b, T_b = disk_shade_seen(
            sh.ds, wp.float64(hb[0]), wp.float64(hb[1]), wp.float64(hb[2]), wp.float64(bb), d0, d0, mu, wp.float64(px.doppler)
        )  # fmt: skip
        color = color + float(c_disk) * c_d
    return color


@wp.func
def takes_behind(gs: Any, sees_disk: bool):
    """Whether a grid of the set (``sees_disk``: whether it sees the disk at the pixel) adds its
    colour behind the disk (module docstring)."""
    return gs.behind == BEHIND_READ or sees_disk


@wp.func
def behind_add(c_b: wp.vec3f, n: int, m: float, c: wp.vec3f):
    """The sum ``c_b`` of ``n`` grids' colours behind the disk with colour ``c`` of weight ``m`` added."""
    if n == 0:
        return m * c
    return c_b + m * c


__all__ = ["behind_add", "behind_color", "takes_behind"]
