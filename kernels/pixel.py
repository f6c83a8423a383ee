"""Per-pixel shading: one traced ray per pixel, coloured with its neighbours' footprint.

``shade_pixel_kernel`` colours traced :data:`~kernels.tracer.RayRecord` s (the sky bilinear, the
disk with kernels/shading.disk_shade_seen, a moving camera's sky with kernels/shading.sky_seen);
:func:`shade` launches it (kernels/pipeline.py renders).
"""

from __future__ import annotations

from typing import Any, Iterable

import numpy as np
import warp as wp

from .enums import Projection as ProjectionKind
from .footprint import sample_bilinear_wrap_u
from .geodesic import DISK, ESCAPED, wrap_2pi
from .results import AOV_NAMES
from .projection import EQUIRECT, Projection, ProjectionParams, look_direction
from .shading import (
    L_THESIS_AREA,
    DiskShading,
    disk_over,
    disk_shade_seen,
    sky_seen,
    sky_temperature_at,
    thesis_area_magnification,
)
from .textures import SceneTextures
from .tracer import RayBatch, RayRecord
from .variant import MODULE_OPTIONS, precision_kernel

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)

ProjectionParams64 = ProjectionParams["float64"]


@wp.func
def sky_point(sky_tex: wp.array2d(dtype=wp.vec3f), s: Any):
    """Sky radiance at celestial (θ∞, φ∞), bilinear."""
    return sample_bilinear_wrap_u(sky_tex, float(s[1]) / (2.0 * wp.pi), float(s[0]) / wp.pi)


@wp.func
def sky_point_seen(ds: DiskShading, sky_tex: wp.array2d(dtype=wp.vec3f), sky_temp: wp.array2d(dtype=wp.float32), s: Any, g: float):
    """Sky radiance at celestial (θ∞, φ∞), bilinear, seen by a moving camera for which the sky's
    photons have g = E_c/E_F (kernels/shading.sky_seen)."""
    c = sky_point(sky_tex, s)
    return sky_seen(ds, c, sky_temperature_at(sky_temp, float(s[0]), float(s[1])), g)


@wp.func
def hit_step(rays: wp.array(dtype=Any), c: int, m: int, p: int):
    """Disk coordinates' change (Δr, Δφ) over one pixel towards the neighbours m and p (−1: none).

    The central difference where both neighbours are on the disk with one-sided differences
    within a factor 2 (the same image, smooth); else the shorter one-sided difference (robust
    where a neighbour lies on another image of the disk). (0, 0) without neighbours."""
    pi = wp.float64(wp.pi)
    hc = rays[c].hit
    best = wp.float64(-1.0)
    dr = wp.float64(0.0)
    dph = wp.float64(0.0)
    n_ok = int(0)
    lens = wp.vec2d(0.0, 0.0)
    sum_r = wp.float64(0.0)
    sum_p = wp.float64(0.0)
    for side in range(2):
        n = m
        if side == 1:
            n = p
        if n >= 0:
            if rays[n].fate == DISK:
                hn = rays[n].hit
                d_r = wp.float64(hn[0]) - wp.float64(hc[0])
                d_p = wrap_2pi(wp.float64(hn[1]) - wp.float64(hc[1]) + pi) - pi
                ln = wp.abs(d_r) + wp.float64(hc[0]) * wp.abs(d_p)
                lens[n_ok] = ln
                n_ok += 1
                sgn = wp.float64(float(2 * side - 1))  # (c − m) and (p − c)
                sum_r += sgn * d_r
                sum_p += sgn * d_p
                if best < wp.float64(0.0) or ln < best:
                    best = ln
                    dr = sgn * d_r
                    dph = sgn * d_p
    if n_ok == 2:
        two = wp.float64(2.0)
        if lens[0] <= two * lens[1] and lens[1] <= two * lens[0]:
            return sum_r / two, sum_p / two
    return dr, dph


@wp.func
def pixel_solid_angle(proj: ProjectionParams64, x: wp.float64, y: wp.float64):
    """Flat-space solid angle of the pixel with top-left corner (x, y) (parallelogram of its
    corner directions; pixel-sized, so the small-angle form is exact to O(pixel²))."""
    one = wp.float64(1.0)
    n00 = look_direction(proj, x, y)
    n10 = look_direction(proj, x + one, y)
    n01 = look_direction(proj, x, y + one)
    return wp.length(wp.cross(n10 - n00, n01 - n00))


@wp.struct
class PixelImage:
    """The rays are the pixels of an image (``width`` > 0: the disk footprint of a pixel comes
    from its neighbours), else unrelated rays (``width`` = 0)."""

    width: int
    height: int
    proj: ProjectionParams64


@precision_kernel(lambda t: {"rays": wp.array(dtype=RayRecord[t.name])})
def shade_pixel_kernel(
    rays: wp.array(dtype=Any),
    sky_tex: wp.array2d(dtype=wp.vec3f),
    sky_temp: wp.array2d(dtype=wp.float32),
    ds: DiskShading,
    image: PixelImage,
    doppler: wp.array(dtype=wp.float32),
    rgba: wp.array(dtype=wp.vec4f),
    disk_aov: wp.array(dtype=wp.vec2f),
):
    """Colour of each ray: sky (bilinear), black horizon, the disk (kernels/shading.disk_shade_seen;
    alpha-blended over what lies behind a see-through disk), black unresolved.

    ``image.width`` > 0: the rays are the pixels of a width × height image, row-major; the disk
    footprint of a pixel (texture filter, thesis area lensing) comes from its neighbours.
    ``doppler``: E_c/E_F of each ray for a moving camera (kernels/projection.observer_doppler),
    empty at rest; ``sky_temp`` the sky's colour temperatures then (docs/MOTION.md).
    ``disk_aov`` = (g, observed T in K) of the disk hit, 0 off the disk."""
    i = wp.tid()
    rec = rays[i]
    moving = doppler.shape[0] > 0
    d_obs = float(1.0)
    if moving:
        d_obs = doppler[i]
    width = image.width
    height = image.height
    f = rec.fate
    c = wp.vec3f(0.0, 0.0, 0.0)
    g = float(0.0)
    T = float(0.0)
    if f == ESCAPED:
        if moving:
            c = sky_point_seen(ds, sky_tex, sky_temp, rec.sky, d_obs)
        else:
            c = sky_point(sky_tex, rec.sky)
    elif f == DISK:
        h = rec.hit
        r = wp.float64(h[0])
        phi = wp.float64(h[1])
        b = wp.float64(rec.consts[0])
        zero = wp.float64(0.0)
        dr = zero
        dphi = zero
        mu = wp.float64(1.0)
        if width > 0:
            x = i % width
            y = i // width
            xm = x - 1
            xp = x + 1
            if image.proj.kind == EQUIRECT:
                xm = (xm + width) % width
                xp = xp % width
            mx = -1
            px = -1
            if xm >= 0:
                mx = y * width + xm
            if xp < width:
                px = y * width + xp
            my = -1
            py = -1
            if y > 0:
                my = i - width
            if y + 1 < height:
                py = i + width
            dr_x, dp_x = hit_step(rays, i, mx, px)
            dr_y, dp_y = hit_step(rays, i, my, py)
            half = wp.float64(0.5)
            dr = half * (wp.abs(dr_x) + wp.abs(dr_y))
            dphi = half * (wp.abs(dp_x) + wp.abs(dp_y))
            if ds.lensing == L_THESIS_AREA:
                # disk area of the pixel: |∂P/∂x × ∂P/∂y|, P = (r cos φ, r sin φ)
                cp = wp.cos(phi)
                sp = wp.sin(phi)
                ax = dr_x * cp - r * sp * dp_x
                ay = dr_x * sp + r * cp * dp_x
                bx = dr_y * cp - r * sp * dp_y
                by = dr_y * sp + r * cp * dp_y
                area = wp.abs(ax * by - ay * bx)
                omega = pixel_solid_angle(image.proj, wp.float64(float(x)), wp.float64(float(y)))
                if area > zero:
                    mu = thesis_area_magnification(area, omega, wp.float64(rec.length), r, ds.a, b, wp.float64(h[3]))
        c, g, T = disk_shade_seen(ds, r, phi, wp.float64(h[2]), b, dr, dphi, mu, wp.float64(d_obs))
        if ds.opacity < 1.0:
            bf = rec.behind_fate
            cb = wp.vec3f(0.0, 0.0, 0.0)
            if bf == ESCAPED:
                if moving:
                    cb = sky_point_seen(ds, sky_tex, sky_temp, rec.behind_sky, d_obs)
                else:
                    cb = sky_point(sky_tex, rec.behind_sky)
            elif bf == DISK:
                hb = rec.behind_hit
                cb, gb, Tb = disk_shade_seen(
                    ds, wp.float64(hb[0]), wp.float64(hb[1]), wp.float64(hb[2]), b, zero, zero, mu, wp.float64(d_obs)
                )  # fmt: skip
            c = disk_over(ds, c, cb)  # [Z23] §4.2.5
    rgba[i] = wp.vec4f(c[0], c[1], c[2], 1.0)
    disk_aov[i] = wp.vec2f(g, T)


def shade(
    textures: SceneTextures, batch: RayBatch, projection: Projection | None = None, out: tuple[wp.array, wp.array] | None = None,
    doppler: wp.array | None = None,
) -> tuple[wp.array, wp.array]:  # fmt: skip
    """(RGBA, (g, T)) of every ray of ``batch``, device arrays (``out``: preallocated ones of at
    least ``batch.n``); with ``projection`` the batch is that image's pixels (enables the pixel
    footprint). ``doppler``: E_c/E_F per ray of a moving camera (float32, at least ``batch.n``;
    ``Projection.pixel_doppler``), None at rest."""
    dev = textures.device
    if out is None:
        out = (wp.empty(batch.n, dtype=wp.vec4f, device=dev), wp.empty(batch.n, dtype=wp.vec2f, device=dev))
    rgba, disk_aov = out
    image = PixelImage()
    image.width = image.height = 0
    image.proj = Projection(ProjectionKind.EQUIRECT, 1, 1).params("float64")  # unused without an image
    if projection is not None and projection.width * projection.height == batch.n:
        image.width, image.height = projection.width, projection.height
        image.proj = projection.params("float64")
    moving = doppler is not None
    if moving and doppler.shape[0] < batch.n:
        raise ValueError(f"{doppler.shape[0]} Doppler factors for {batch.n} rays")
    sky_temp = textures.sky_temperature if moving else textures.no_temperature()
    factors = doppler if moving else wp.empty(0, dtype=wp.float32, device=dev)
    wp.launch(
        shade_pixel_kernel[RayRecord.precision_of(batch.rays)], dim=batch.n,
        inputs=[batch.rays, textures.sky_tex, sky_temp, textures.disk, image, factors], outputs=[rgba, disk_aov], device=dev,
    )  # fmt: skip
    return rgba, disk_aov



@precision_kernel(lambda t: {"rays": wp.array(dtype=RayRecord[t.name])})
def pack_aovs_kernel(
    rays: wp.array(dtype=Any), disk_aov: wp.array(dtype=wp.vec2f), channels: wp.array(dtype=wp.int32), out: wp.array2d(dtype=wp.float32)
):  # fmt: skip
    """Row k of ``out`` = AOV ``AOV_NAMES[channels[k]]`` of every ray, float32 (undefined: 0)."""
    k, i = wp.tid()
    rec = rays[i]
    c = channels[k]
    v = float(0.0)
    if c == 0:
        v = float(rec.fate)
    elif c == 1:
        v = float(rec.sky[0])
    elif c == 2:
        v = float(rec.sky[1])
    elif c == 3:
        v = float(rec.hit[0])
    elif c == 4:
        v = float(rec.hit[1])
    elif c == 5:
        v = float(rec.steps)
    elif c == 6:
        v = float(rec.ham)
    elif c == 7:
        v = disk_aov[i][0]
    else:
        v = disk_aov[i][1]
    out[k, i] = v


def batch_aovs(
    batch: RayBatch, height: int, width: int, disk_aov: wp.array | None = None, names: Iterable[str] | None = None
) -> dict[str, np.ndarray]:
    """AOV images (``names``, default all of ``AOV_NAMES``) of a batch of a height × width image's
    pixels, packed on the device and copied once (undefined values are 0; the ``fate`` channel
    disambiguates). ``disk_aov``: the (g, T) per ray that :func:`shade` returns (else 0)."""
    names = list(AOV_NAMES if names is None else names)
    if not names:
        return {}
    dev = batch.rays.device
    n = batch.n
    if disk_aov is None:
        disk_aov = wp.zeros(n, dtype=wp.vec2f, device=dev)
    channels = wp.array(np.array([AOV_NAMES.index(k) for k in names], np.int32), dtype=wp.int32, device=dev)
    out = wp.empty((len(names), n), dtype=wp.float32, device=dev)
    wp.launch(pack_aovs_kernel[RayRecord.precision_of(batch.rays)], dim=(len(names), n), inputs=[batch.rays, disk_aov, channels], outputs=[out], device=dev)
    packed = out.numpy()  # a fresh array: the caller's own
    return {k: packed[j].reshape(height, width) for j, k in enumerate(names)}


__all__ = ["batch_aovs", "pack_aovs_kernel", "shade", "shade_pixel_kernel"]
