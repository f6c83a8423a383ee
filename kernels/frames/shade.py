"""A frame pixel's colour from its blended grid values, and what a frame kernel writes.

The sky is integrated over the pixel's footprint (its four corners mapped to the celestial
sphere), using the axis-aligned box in (φ∞, θ∞) with a summed-area table [Cro84] of the texture
weighted by solid angle (kernels/footprint.py), or sampled bilinearly at the centre (``POINT``, as
the per-pixel renderer). The disk is shaded once (kernels/shading.disk_shade, the per-pixel
renderer's model, with the frame's own camera for the redshift) with the (r, φ) box of its
footprint for the texture filter, [Z23] §4.2.4.

Lensing magnification μ = Ω_pixel/Ω_footprint (capped at ``MAX_MAGNIFICATION`` where a footprint
collapses onto a caustic; flat-space solid angle of the pixel over the solid angle its footprint
covers on the sky, [Z23] §4.1.5) is an AOV and, with ``magnify_sky``, a factor on the sky. It is
off by default: radiance (surface brightness) is conserved along rays, so an extended sky must
not be rescaled, and a point source painted into the texture already receives its magnification
from the footprint average (flux F spread over Ω_footprint, seen in Ω_pixel: F·μ). The factor
belongs to stars rendered as points, not to a texture.

The pixel itself, as the frame's own camera sees it, is one :data:`FramePixel` (the frame's
projection and the pixel's place in its image: its solid angle Ω_pixel, ``pixel_omega``, is
computed where a colour needs it), made once per pixel by the frame's kind (``pixel`` in
kernels/frames/kernel.py) and handed to every colour function here and in kernels/frames/behind.py:
a per-pixel factor of the observer belongs there. A moving camera's (docs/MOTION.md) is its
E_c/E_F at the pixel centre (``doppler``, kernels/projection.pixel_doppler in the frame's own
projection: a still's grid, the viewport's view; 1 at rest): it multiplies the disk's g
(kernels/shading.disk_shade_seen), and the sky, wherever it is seen (in front of the disk, behind
it), gets its g⁴ and its colour temperature moved to gT (kernels/shading.sky_seen, after the
footprint filter and μ), as the per-pixel renderer sees each pixel's ray.
"""

from __future__ import annotations

from typing import Any

import warp as wp

from ..enums import TextureFilter, warp_constants
from ..footprint import quad_solid_angle, sample_bilinear_wrap_u, sky_footprint_color, sky_unit
from ..geodesic import DISK, ESCAPED, wrap_2pi
from ..projection import ProjectionParams, look_direction, pixel_doppler
from ..shading import L_THESIS_AREA, DiskShading, disk_shade_seen, sky_seen, sky_temperature_at, thesis_area_magnification
from ..textures import SceneTextures, SkyTextures
from ..variant import MODULE_OPTIONS, ScalarTypes, precision_struct

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)

FOOTPRINT, POINT = warp_constants(TextureFilter)  # how frame generation samples the sky
BACKGROUND_MODES = {m.label: int(m) for m in TextureFilter}
MAX_MAGNIFICATION = 1.0e4  # cap of μ where a pixel's sky footprint degenerates (module docstring)

GRID_AOV_NAMES = (
    "fate", "sky.theta", "sky.phi", "disk.r", "disk.phi", "steps", "hamiltonian",
    "grid.level", "lensing.magnification", "disk.g", "disk.T",
)  # fmt: skip


@wp.struct
class Shading:
    """How a frame colours its blended values."""

    sky: SkyTextures
    ds: DiskShading  # its camera (r_cam, θ_cam): the frame's own
    background: int  # the sky: FOOTPRINT or POINT
    behind_background: int  # the sky behind a see-through disk
    magnify_sky: int  # ≠ 0: the sky × μ (module docstring)


@precision_struct
def FramePixel(t: ScalarTypes):
    class FramePixel:
        """One frame pixel as its colour sees it (module docstring): the frame's own projection,
        the pixel's top-left corner in its image and a moving camera's E_c/E_F at its centre."""

        proj: ProjectionParams[t.name]
        x: t.scalar
        y: t.scalar
        doppler: float  # E_c/E_F at the pixel centre (kernels/projection.pixel_doppler; 1 at rest)

    return FramePixel


_FramePixel32, _FramePixel64 = FramePixel["float32"], FramePixel["float64"]


@wp.func
def new_pixel(zero: wp.float32):
    return _FramePixel32()


@wp.func
def new_pixel(zero: wp.float64):  # noqa: F811 - the float64 overload
    return _FramePixel64()


@wp.func
def frame_pixel(proj: Any, x: Any, y: Any):
    """The :data:`FramePixel` whose top-left corner is (x, y) in the image of ``proj``."""
    px = new_pixel(x)
    px.proj = proj
    px.x = x
    px.y = y
    half = type(x)(0.5)
    px.doppler = float(pixel_doppler(proj, x + half, y + half))
    return px


@wp.struct
class FrameOutputs:
    """What a frame kernel writes, per pixel (row-major): its kind says which of the last two."""

    rgba: wp.array(dtype=wp.vec4f)  # linear RGB, alpha 1
    aov: wp.array2d(dtype=wp.float32)  # rows GRID_AOV_NAMES (stills, camera paths)
    display: wp.array(dtype=wp.vec4f)  # sRGB-encoded (the viewport)


@wp.func
def pixel_omega(px: Any):
    """Ω_pixel: the flat-space solid angle of the pixel, the spherical quadrilateral of its corners'
    look directions, 00 → 10 → 11 → 01."""
    x = px.x
    y = px.y
    one = type(x)(1.0)
    l0 = look_direction(px.proj, x, y)
    l1 = look_direction(px.proj, x + one, y)
    l2 = look_direction(px.proj, x, y + one)
    l3 = look_direction(px.proj, x + one, y + one)
    return quad_solid_angle(
        wp.vec3d(wp.float64(l0[0]), wp.float64(l0[1]), wp.float64(l0[2])),
        wp.vec3d(wp.float64(l1[0]), wp.float64(l1[1]), wp.float64(l1[2])),
        wp.vec3d(wp.float64(l3[0]), wp.float64(l3[1]), wp.float64(l3[2])),
        wp.vec3d(wp.float64(l2[0]), wp.float64(l2[1]), wp.float64(l2[2])),
    )  # fmt: skip


@wp.func
def sky_color(sh: Shading, px: Any, th: Any, ph: Any, ts: Any, ps: Any, mode: int, want_mag: bool):
    """The sky's colour at the pixel from the celestial directions at its centre (θ∞, φ∞) and
    corners (ts, ps): the footprint box of the corners, or bilinear at the centre with ``mode``
    POINT; × μ with ``sh.magnify_sky``; seen by a moving camera with the pixel's E_c/E_F
    (``px.doppler``, the colour temperature at the centre); and the lensing magnification μ (module
    docstring; with ``want_mag`` or ``sh.magnify_sky``, else 0)."""
    t0 = wp.float64(ts[0])
    t1 = wp.float64(ts[1])
    t2 = wp.float64(ts[2])
    t3 = wp.float64(ts[3])
    q0 = wp.float64(ps[0])
    q1 = wp.float64(ps[1])
    q2 = wp.float64(ps[2])
    q3 = wp.float64(ps[3])
    mag = float(0.0)
    if want_mag or sh.magnify_sky != 0:
        omega_sky = quad_solid_angle(sky_unit(t0, q0), sky_unit(t1, q1), sky_unit(t3, q3), sky_unit(t2, q2))
        # A footprint that collapses (corners on a fold caustic, or all on one point) has no area to
        # divide by; the pixel-averaged magnification stays finite there, so μ is capped (documented).
        mag = float(wp.min(pixel_omega(px) / wp.max(omega_sky, wp.float64(1.0e-300)), wp.float64(MAX_MAGNIFICATION)))
    c_sky = wp.vec3f(0.0, 0.0, 0.0)
    if mode == POINT:
        c_sky = sample_bilinear_wrap_u(sh.sky.tex, float(ph) / (2.0 * wp.pi), float(th) / wp.pi)
    else:
        c_sky = sky_footprint_color(sh.sky.sat, t0, t1, t2, t3, q0, q1, q2, q3)
    if sh.magnify_sky != 0:
        c_sky = c_sky * mag
    if px.proj.boost != 0:
        c_sky = sky_seen(sh.ds, c_sky, sky_temperature_at(sh.sky.temp, float(th), float(ph)), px.doppler)
    return c_sky, mag


@wp.func
def disk_footprint(hc: Any, rq: Any, pq: Any):
    """The disk footprint's centre (r, φ) and its half extents in r and φ from the pixel's hit at
    the centre (``hc``) and its corners' (r, φ): the (r, φ) box of the texture filter, [Z23] §4.2.4."""
    pi = wp.float64(wp.pi)
    r_c = wp.float64(hc[0])
    ph_c = wp.float64(hc[1])
    r_lo = r_c
    r_hi = r_c
    d_lo = wp.float64(0.0)
    d_hi = wp.float64(0.0)
    for q in range(4):
        r_q = wp.float64(rq[q])
        dq = wrap_2pi(wp.float64(pq[q]) - ph_c + pi) - pi
        r_lo = wp.min(r_lo, r_q)
        r_hi = wp.max(r_hi, r_q)
        d_lo = wp.min(d_lo, dq)
        d_hi = wp.max(d_hi, dq)
    half = wp.float64(0.5)
    return r_c, ph_c, half * (r_hi - r_lo), half * (d_hi - d_lo)


@wp.func
def disk_area(rq: Any, pq: Any, ph_c: wp.float64):
    """Area (units M²) of the disk-plane quad of the corners' (r, φ), 00 → 10 → 11 → 01 (shoelace),
    φ unwrapped around the centre's ``ph_c``."""
    pi = wp.float64(wp.pi)
    xs = wp.vec4d(0.0, 0.0, 0.0, 0.0)
    ys = wp.vec4d(0.0, 0.0, 0.0, 0.0)
    for q in range(4):
        r_q = wp.float64(rq[q])
        dq = wrap_2pi(wp.float64(pq[q]) - ph_c + pi) - pi
        xs[q] = r_q * wp.cos(ph_c + dq)
        ys[q] = r_q * wp.sin(ph_c + dq)
    return wp.float64(0.5) * wp.abs(
        xs[0] * ys[1] - xs[1] * ys[0] + xs[1] * ys[3] - xs[3] * ys[1]
        + xs[3] * ys[2] - xs[2] * ys[3] + xs[2] * ys[0] - xs[0] * ys[2]
    )  # fmt: skip


@wp.func
def area_magnification(sh: Shading, px: Any, hc: Any, rq: Any, pq: Any, b: wp.float64, length: wp.float64):
    """The thesis' lensing factor μ of the disk at the pixel ([Z23] §4.1.5, where ``sh.ds.lensing``
    asks for it, else 1) from the area of its footprint on the disk (the corners' (r, φ)), the hit
    at the centre (``hc``), the photon's b and the affine length."""
    ds = sh.ds
    mu = wp.float64(1.0)
    if ds.lensing == L_THESIS_AREA:
        r_c = wp.float64(hc[0])
        area = disk_area(rq, pq, wp.float64(hc[1]))
        if area > wp.float64(0.0):
            mu = thesis_area_magnification(area, pixel_omega(px), length, r_c, ds.a, b, wp.float64(hc[3]))
    return mu


@wp.func
def disk_color(sh: Shading, px: Any, hc: Any, rq: Any, pq: Any, b: wp.float64, mu: wp.float64):
    """The disk's colour, g and gT at the pixel ``px`` from its hit at the centre (``hc``), its
    corners' (r, φ), the photon's b and the lensing factor μ: the footprint's (r, φ) box for the
    texture filter; g × the pixel's E_c/E_F (``px.doppler``)."""
    r_c, ph_c, half_dr, half_dphi = disk_footprint(hc, rq, pq)
    return disk_shade_seen(sh.ds, r_c, ph_c, wp.float64(hc[2]), b, half_dr, half_dphi, mu, wp.float64(px.doppler))


@wp.func
def srgb_encode_channel(c: float):
    """sRGB transfer function [sRGB] of a linear value clipped to [0, 1] (the device twin of
    kernels/color.srgb_encode, checked against it in tests/kernels/test_viewport.py)."""
    x = wp.clamp(c, 0.0, 1.0)
    if x <= 0.0031308:
        return 12.92 * x
    return 1.055 * wp.pow(x, 1.0 / 2.4) - 0.055


@wp.func
def write_aovs(
    aov: wp.array2d(dtype=wp.float32), t: int, dominant: int, sky: wp.vec2f, disk: wp.vec4f, steps: float, ham: float, level: int, mag: float
):  # fmt: skip
    """Pixel t's AOV rows (``GRID_AOV_NAMES``): the dominant fate, (θ∞, φ∞) where it is the sky,
    (r, φ, g, gT) where it is the disk, steps, |H|, the leaf level and μ."""
    aov[0, t] = float(dominant)
    if dominant == ESCAPED:
        aov[1, t] = sky[0]
        aov[2, t] = sky[1]
    if dominant == DISK:
        aov[3, t] = disk[0]
        aov[4, t] = disk[1]
        aov[9, t] = disk[2]
        aov[10, t] = disk[3]
    aov[5, t] = steps
    aov[6, t] = ham
    aov[7, t] = float(level)
    aov[8, t] = mag


def shading(textures: SceneTextures, background: str = "footprint", magnify_sky: bool = False,
            behind_background: str | None = None, moving: bool = False) -> Shading:  # fmt: skip
    """The :class:`Shading` of a frame with ``textures`` (the frame's own scene: its camera sets the
    disk's redshift); ``behind_background`` None: as ``background``; ``moving``: a moving camera's
    frame, the sky with its colour temperatures (kernels/textures.SceneTextures.sky)."""
    return make_shading(textures.sky(moving=moving), textures.disk, background, magnify_sky, behind_background)


def make_shading(sky: SkyTextures, ds: DiskShading, background: str = "footprint", magnify_sky: bool = False,
                 behind_background: str | None = None) -> Shading:  # fmt: skip
    """:func:`shading` from the sky and the disk's shading structs (their values as they are now)."""
    sh = Shading()
    sh.sky, sh.ds = sky, ds
    sh.background = BACKGROUND_MODES[background]
    sh.behind_background = BACKGROUND_MODES[background if behind_background is None else behind_background]
    sh.magnify_sky = int(magnify_sky)
    return sh


def outputs(rgba: wp.array, aov: wp.array | None = None, display: wp.array | None = None) -> FrameOutputs:
    """The :class:`FrameOutputs` of ``rgba`` and the AOVs or the display frame its kind writes."""
    out = FrameOutputs()
    out.rgba = rgba
    if aov is not None:
        out.aov = aov
    if display is not None:
        out.display = display
    return out


__all__ = [
    "BACKGROUND_MODES", "FOOTPRINT", "GRID_AOV_NAMES", "MAX_MAGNIFICATION", "POINT", "FrameOutputs", "FramePixel", "Shading",
    "area_magnification", "disk_color", "disk_footprint", "frame_pixel", "make_shading", "outputs", "pixel_omega", "shading", "sky_color",
    "srgb_encode_channel", "write_aovs",
]  # fmt: skip
