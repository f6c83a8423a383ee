"""A camera frame of a free view from up to four 360° grids ([Z23] §9.2.2's bilinear blend).

One thread per pixel of the view's pinhole frame (the frame kernel of kernels/frames/):

1. the pixel's centre and four corners get their look directions in the view's ZAMO frame
   (kernels/projection.py: the pinhole and the view's rotation) and, through the inverse of the
   equirectangular projection, their positions in the grids' own images (every corner grid is a
   360° grid of the same size, traced at φ = 0 and turned by the view's φ);
2. in each grid of weight wₖ > 0, the leaf block containing the centre gives the coverage of each
   fate and the interpolated values at the centre and at the corners (weights clamped to that
   block; a footprint across the grids' seam unwrapped, kernels/frames/sample.seam_points);
3. the grids are blended (kernels/frames/blend.py): coverages linearly; sky directions as the
   normalised weighted sum of unit vectors, at the centre and at each corner, over the grids
   that see the sky there; the disk's hit, b and the corners' (r, φ) as weighted means over the
   grids that see the disk (weights renormalised to those grids: where one grid alone sees it,
   its values stand). A view on a lattice node is that node's grid's frame bitwise;
4. the sky is filtered over the box of the blended corners (summed-area table, kernels/
   footprint.py) and the disk is shaded once with the view's own camera for the redshift; a
   see-through disk is blended over what lies behind it, the sky there point-sampled, averaged
   over the grids that see the disk (``BEHIND_DISK``).

A moving eye (``View.velocity``, docs/MOTION.md): its looks are boosted into the ZAMO frame
(kernels/projection.look_direction), so the 360° grids traced at rest are resampled through the
boost, exact up to the grids' own interpolation (a direction's geodesic does not depend on the
eye's velocity; the boost magnifies the ZAMO frame's directions towards the motion by up to
γ(1 + β), and the grids' error with them); each pixel's colours get its E_c/E_F (the view's
``FramePixel.doppler``, kernels/frames/shade.py).

The frame is written linear (``rgba``) and sRGB-encoded for display (``display``, [sRGB]).
Not done here: the thesis' lensing factor (``lensing="thesis-area"``, a comparison option) is 1.
"""

from __future__ import annotations

from typing import Any

import warp as wp

from ..frames.kernel import make_frame_kernel
from ..frames.sample import seam_points
from ..frames.shade import frame_pixel, make_shading, outputs, srgb_encode_channel
from ..projection import ProjectionParams, look_direction
from ..shading import DiskShading
from ..textures import SkyTextures
from ..variant import MODULE_OPTIONS, ScalarTypes, precision_struct

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)


@precision_struct
def ViewFrame(t: ScalarTypes):
    class ViewFrame:
        """A view's pinhole frame."""

        proj: ProjectionParams[t.name]

    return ViewFrame


@wp.func
def equirect_point(fp: Any, n: Any):
    """Position (x, y) in a 360° grid's image (pixels) of the look direction n = (forward, right,
    up): the inverse of kernels/projection.py's equirectangular map (ψ = atan2(right, forward),
    ϑ = arccos(up))."""
    two_pi = type(fp.offset)(2.0) * type(fp.offset)(wp.pi)
    psi = wp.atan2(n[1], n[0])
    vartheta = wp.acos(wp.clamp(n[2], type(fp.offset)(-1.0), type(fp.offset)(1.0)))
    return fp.proj.width * (psi / two_pi + type(fp.offset)(0.5)), fp.proj.height * vartheta / type(fp.offset)(wp.pi)


@wp.func
def view_pixel(fr: Any, gs: Any, tid: int):
    """``pixel`` of a view: its centre and corners where they look in the grids' image, and its
    FramePixel in the view's own frame."""
    fp = gs.g0.fp
    proj = fr.proj
    zero = type(fp.offset)(0.0)
    half = type(fp.offset)(0.5)
    width = int(proj.width)
    x = type(fp.offset)(float(tid % width))
    y = type(fp.offset)(float(tid // width))
    xc, yc = equirect_point(fp, look_direction(proj, x + half, y + half))
    xs = wp.vector(zero, zero, zero, zero)
    ys = wp.vector(zero, zero, zero, zero)
    for q in range(4):
        xq, yq = equirect_point(fp, look_direction(proj, x + type(fp.offset)(float(q % 2)), y + type(fp.offset)(float(q // 2))))
        xs[q] = xq
        ys[q] = yq
    return tid, xc, yc, xs, ys, frame_pixel(proj, x, y)


@wp.func
def view_place(fr: Any, g: Any, k: int, xc: Any, yc: Any, xs: Any, ys: Any):
    """``place`` of a view: every grid read where the pixel looks, across the seam."""
    return seam_points(g.fp, xc, yc, xs, ys)


view_kernel = make_frame_kernel(
    __name__, lambda t: ViewFrame[t.name], view_pixel, view_place, aovs=False, area_lensing=False, display=True, name="view_kernel"
)  # fmt: skip


def draw_view(variant, proj, grids, sky: SkyTextures, ds: DiskShading, rgba: wp.array, display: wp.array, stream=None) -> None:
    """Launch the view kernel: the frame of pinhole projection ``proj`` (kernels/projection.py's
    Projection, a moving eye's with its velocity) from ``grids`` (a GridSet, ``BEHIND_DISK``),
    shaded with ``sky`` (a moving eye's with its colour temperatures) and ``ds`` (its camera the
    view's), into ``rgba`` and ``display``; on ``stream`` where given."""
    fr = variant.struct(ViewFrame)()
    fr.proj = proj.params(variant.precision)
    sh = make_shading(sky, ds, "footprint", behind_background="point")
    wp.launch(view_kernel.for_variant(variant), dim=proj.width * proj.height, inputs=[grids, fr, sh], outputs=[outputs(rgba, display=display)],
              device=variant.device, stream=stream)  # fmt: skip


__all__ = ["ViewFrame", "draw_view", "equirect_point", "srgb_encode_channel", "view_kernel"]
