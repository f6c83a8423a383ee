"""The frame kernel: one thread per pixel, from a :data:`GridSet` of one to four grids.

For pixel t of the frame:

1. the frame's kind gives the pixel's footprint (its centre and four corners) in the grids' image
   and its :data:`FramePixel` (``pixel``), and for each grid where that grid reads the footprint
   (``place``): a still reads its grid at the pixel itself, a camera path each grid where the disk
   summaries put the pixel's feature in it (kernels/paths/interpolate.py), the viewport its 360°
   grids where the view pixel looks (kernels/viewport/frame.py);
2. each grid of weight > 0 is sampled there (kernels/frames/sample.py) and the samples blended
   (kernels/frames/blend.py);
3. the sky and the disk are coloured once from the blend (kernels/frames/shade.py) and, for a
   see-through disk, blended over what lies behind it (kernels/frames/behind.py): every grid read
   with its float32 weight (``BEHIND_READ``) or the grids that see the disk there, renormalised
   (``BEHIND_DISK``), each from its block in a second pass (the colour behind needs the blended
   disk's lensing factor μ) or, in a kind without the thesis' factor (μ = 1), in the first;
4. the colour is written, and as the kind asks the AOVs (``GRID_AOV_NAMES``) or the sRGB frame.

Each grid is sampled, and behind the disk coloured, by one copy of the code in a loop with a
run-time bound (``GridSet.slots``), the grid picked first (``grid_at``): NVRTC compiles the sampler
once per kernel, not once per grid (a still's single grid: a loop of one, unrolled). The kinds
differ in ``pixel`` and ``place`` and in what they compile in, given to :func:`make_frame_kernel`,
which compiles the kernel into the kind's own Warp module (a still compiles no code of the
viewport's).
"""

from __future__ import annotations

from typing import Any, Callable

import warp as wp

from ..geodesic import DISK, ESCAPED
from ..grid.block import argmax4
from ..shading import disk_over
from ..tracer import run_on_cores
from ..variant import MODULE_OPTIONS, PrecisionKernel, ScalarTypes, precision_kernel
from .behind import behind_add, behind_color, takes_behind
from .blend import blend_add, blend_finish, new_blend
from .grids import BEHIND_DISK, GridSet, grid_at
from .sample import block_class, grid_block, lattice_points, pixel_square, sample_block
from .shade import FrameOutputs, Shading, area_magnification, disk_color, frame_pixel, sky_color, srgb_encode_channel, write_aovs

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)

CPU_CHUNK = 1 << 16  # pixels per CPU launch of a frame (cancel latency: a chunk's time, ~20 ms)


@wp.func
def square_pixel(fr: Any, gs: Any, tid: int):
    """``pixel`` of a frame whose image is its grids' (a still, a camera path): pixel
    t = tid + ``fr.first`` (the CPU launches a frame in chunks), its square, and its FramePixel in
    the first grid's projection."""
    fp = gs.g0.fp
    t = tid + fr.first
    xi = type(fp.offset)(float(t % fp.width))
    yj = type(fp.offset)(float(t // fp.width))
    xc, yc, xs, ys = pixel_square(xi, yj)
    return t, xc, yc, xs, ys, frame_pixel(fp.proj, xi, yj)


@wp.func
def square_place(fr: Any, g: Any, k: int, xc: Any, yc: Any, xs: Any, ys: Any):
    """``place`` of a still: every grid read at the pixel itself."""
    return lattice_points(g.fp, xc, yc, xs, ys)


def make_frame_kernel(module: str, frame: Callable[[ScalarTypes], type], pixel: wp.Function, place: wp.Function,
                      aovs: bool = True, area_lensing: bool = True, display: bool = False, one_grid: bool = False,
                      name: str = "frame_kernel") -> PrecisionKernel:  # fmt: skip
    """The frame kernel (module docstring) of one kind of frame, compiled into the Warp modules of
    ``module`` (its ``.float32`` and ``.float64``) as ``name`` (each kind its own: the name that
    sets its register cap, kernels/variant.kernel_options): ``frame(types)``, the kind's struct
    for one precision (the kernel's ``fr``); ``pixel(fr, gs, tid)`` → (t, xc, yc, xs, ys, FramePixel);
    ``place(fr, g, k, xc, yc, xs, ys)`` → grid k's (uc, vc, us, vs) (kernels/frames/sample.py).
    What the kind compiles in: ``aovs`` (the AOV rows), ``area_lensing`` (the thesis' lensing factor
    μ where the disk's shading asks for it; without it μ = 1, and what lies behind a see-through
    disk is coloured in the first pass, from the blocks at hand), ``display`` (the sRGB frame);
    ``one_grid``: the grid set holds one grid (a still), its loops are unrolled (one copy of the
    sampler all the same; a loop of one iteration cost a CPU still 50 % more time)."""

    def kernel(gs: Any, fr: Any, sh: Shading, out: FrameOutputs):
        t, xc, yc, xs, ys, px = pixel(fr, gs, wp.tid())
        zero = type(xc)(0.0)
        through = gs.g0.fp.through != 0
        z4 = wp.vector(zero, zero, zero, zero)
        uc_k = z4  # where each slot was read, for the second pass
        vc_k = z4
        us_k = wp.matrix_from_rows(z4, z4, z4, z4)
        vs_k = wp.matrix_from_rows(z4, z4, z4, z4)
        c_b = wp.vec3f(0.0, 0.0, 0.0)  # what lies behind the disk, Σ of the grids' (frames/behind.py)
        n_b = int(0)
        bl = new_blend(zero)
        slots = gs.slots
        if wp.static(one_grid):
            slots = 1
        for k in range(slots):  # a run-time bound (one grid: 1, unrolled): one copy of the sampler, not one per grid
            w = gs.weights[k]
            if w > zero:
                g = grid_at(gs, k)
                uc, vc, us, vs = place(fr, g, k, xc, yc, xs, ys)
                blk = grid_block(g, uc, vc, us, vs)
                s = sample_block(blk)
                bl = blend_add(bl, s, w, gs.mix[k], k, gs.phi_ref, wp.static(not one_grid))
                if wp.static(area_lensing):
                    uc_k[k] = uc
                    vc_k[k] = vc
                    us_k[k] = us
                    vs_k[k] = vs
                else:
                    if through and takes_behind(gs, s.cov[DISK] > zero):
                        c_b = behind_add(c_b, n_b, gs.mix[k], behind_color(sh, px, blk, wp.float64(1.0)))
                        n_b += 1
        bl = blend_finish(bl, gs.phi_ref)
        color = wp.vec3f(0.0, 0.0, 0.0)
        mag = float(0.0)
        if bl.cov[ESCAPED] > zero:
            c_sky, mag = sky_color(sh, px, bl.th, bl.ph, bl.ts, bl.ps, sh.background, wp.static(aovs))
            color = color + float(bl.cov[ESCAPED]) * c_sky
        g_disk = float(0.0)
        T_disk = float(0.0)
        if bl.cov[DISK] > zero:
            mu = wp.float64(1.0)
            if wp.static(area_lensing):
                mu = area_magnification(sh, px, bl.hc, bl.rq, bl.pq, wp.float64(bl.b), wp.float64(bl.length))
            c_d, g_disk, T_disk = disk_color(sh, px, bl.hc, bl.rq, bl.pq, wp.float64(bl.b), mu)
            if through:
                if wp.static(area_lensing):
                    # What lies behind needs the blended disk's μ: a second pass over the grids, each
                    # read again where the first pass read it.
                    for k in range(slots):  # a run-time bound: one copy of the behind colour
                        if gs.weights[k] > zero and takes_behind(gs, ((bl.disk_grids >> k) & 1) != 0):
                            blk = grid_block(grid_at(gs, k), uc_k[k], vc_k[k], us_k[k], vs_k[k])
                            c_b = behind_add(c_b, n_b, gs.mix[k], behind_color(sh, px, blk, mu))
                            n_b += 1
                if gs.behind == BEHIND_DISK:
                    c_b = c_b / float(bl.w_disk)
                c_d = disk_over(sh.ds, c_d, c_b)  # [Z23] §4.2.5
            color = color + float(bl.cov[DISK]) * c_d
        out.rgba[t] = wp.vec4f(color[0], color[1], color[2], 1.0)
        if wp.static(aovs):
            sky = wp.vec2f(float(bl.th), float(bl.ph))
            hit = wp.vec4f(float(bl.hc[0]), float(bl.hc[1]), g_disk, T_disk)
            write_aovs(out.aov, t, argmax4(bl.cov), sky, hit, bl.steps, bl.ham, bl.level, mag)
        if wp.static(display):
            out.display[t] = wp.vec4f(srgb_encode_channel(color[0]), srgb_encode_channel(color[1]), srgb_encode_channel(color[2]), 1.0)

    kernel.__name__ = kernel.__qualname__ = name
    kernel.__module__ = module
    return precision_kernel(lambda t: {"gs": GridSet[t.name], "fr": frame(t)})(kernel)


def make_class_kernel(module: str, frame: Callable[[ScalarTypes], type], pixel: wp.Function, place: wp.Function,
                      one_grid: bool = False, name: str = "class_kernel") -> PrecisionKernel:  # fmt: skip
    """classes[t] = the class bits (kernels/antialias.py) of the leaf blocks that the frame kernel
    of the same ``frame``, ``pixel``, ``place`` and ``one_grid`` reads for pixel t (:func:`make_frame_kernel`;
    ``name`` as there)."""

    def kernel(gs: Any, fr: Any, classes: wp.array(dtype=wp.int32)):
        t, xc, yc, xs, ys, px = pixel(fr, gs, wp.tid())
        zero = type(xc)(0.0)
        c = int(0)
        slots = gs.slots
        if wp.static(one_grid):
            slots = 1
        for k in range(slots):  # a run-time bound, as the frame kernel's
            if gs.weights[k] > zero:
                g = grid_at(gs, k)
                uc, vc, us, vs = place(fr, g, k, xc, yc, xs, ys)
                c = c | block_class(grid_block(g, uc, vc, us, vs))
        classes[t] = c

    kernel.__name__ = kernel.__qualname__ = name
    kernel.__module__ = module
    return precision_kernel(lambda t: {"gs": GridSet[t.name], "fr": frame(t)})(kernel)


def launch_pixels(kernel: PrecisionKernel, variant, n: int, inputs: Callable[[int], list], outputs: list,
                  progress: Callable[[float], bool] | None = None) -> None:  # fmt: skip
    """``kernel`` over ``n`` pixels: one launch on CUDA; on the CPU chunks of ``CPU_CHUNK`` pixels
    over the cores (``inputs(first)`` gives a chunk's inputs, which carry its first pixel), with
    ``progress`` told the fraction done after each chunk (False: RenderCancelled)."""

    def launch(first: int) -> None:
        dim = n if variant.is_cuda else min(CPU_CHUNK, n - first)
        wp.launch(kernel.for_variant(variant), dim=dim, inputs=inputs(first), outputs=outputs, device=variant.device)

    if variant.is_cuda:
        launch(0)
    else:
        run_on_cores(list(range(0, n, CPU_CHUNK)), launch, progress)


__all__ = ["CPU_CHUNK", "launch_pixels", "make_class_kernel", "make_frame_kernel", "square_pixel", "square_place"]
