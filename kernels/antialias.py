"""Adaptive anti-aliasing of both renderers at discontinuities (docs/TRADEOFF.md: its cost and error against a 16×16 supersampled reference).

One ray per pixel aliases where the image is discontinuous: the shadow's edge, the disk's edges,
the thin higher-order images. After the first pass, a pixel whose 3×3 neighbourhood mixes ray
fates (escaped, horizon, disk, unresolved) or, behind a see-through disk, behind-fates is an
*edge pixel*; it is re-rendered with k×k rays on a regular sub-pixel lattice, k = ⌊√samples⌋
(``RenderSettings.samples``: the cap on rays per edge pixel; 1 turns this off), and its colour
becomes their mean (a box filter over the pixel). The sub-pixel rays are shaded as unrelated
rays (sky bilinear at the ray's direction, the disk without a footprint): at k ≥ 2 the lattice
itself filters.

The adaptive grid (kernels/grid/) has no ray per pixel; its frame interpolates each pixel from the
four corner rays of the pixel's leaf block. There a pixel's *class* is the set of what those
corners show: each corner's fate and, on the disk, its image order's parity (the sign of p_θ at
the hit: the direct image meets the disk on the camera's face, the first lensed image on the
other, and so on alternately: the photon rings), and the same of what lies behind a see-through
disk. A grid pixel is an edge pixel where its class holds more than one member (its corners
differ: the frame blended them by coverage) or differs from one of its four neighbours' (an edge
can cross a pixel between its block's corners: without these, 9 of the 286 edge pixels of
tools/aa_bench.py's shot were missed); its sub-pixel rays are traced exactly and their box filter
replaces the frame's colour, as above.

*Adaptive* supersampling of a grid frame (``mode`` "adaptive", :func:`aa_mode`; k ≥ 3): an edge
pixel is first traced with 2k of its k×k rays, k²/2 from k = 4 on (``first_cells``: rook
patterns, each one ray in every row and column of the sub-pixel lattice), and with the others only where those
disagree: they see more than one image (class), or another image than the pixel's own class (a
pixel whose corners differ always), or colours more than ``CONTRAST`` apart in a channel. A
pixel traced in full gets exactly the k×k rays and the box filter of the full mode (bitwise);
the others the mean of their first rays. One rook pattern (k rays first) missed thin features
that the k×k lattice sees. A per-pixel first pass knows no corners: there (and for frames that
give no classes) every edge pixel is traced in full, as in mode "full".

A frame made between two grids (kernels/paths/interpolate.py) reads each grid's leaf block where
the disk summary's warp puts the pixel's feature in that grid; its class is the union of both
blocks' classes as the frame reads them (one block only at α = 0 or 1, the pixel itself: a key
frame's class is its grid's frame's), so a pixel where the two grids disagree is an edge pixel
too, and its sub-pixel rays are traced from the frame's own camera.
"""

from __future__ import annotations

import math
import os
import time
from typing import Any, Callable, NamedTuple

import warp as wp

from .frames.sample import record_class
from .grid.lattice import count_kernel
from .pixel import shade
from .projection import Projection, ProjectionParams, look_direction, pixel_doppler
from .tracer import RayBatch, RayRecord, Tracer
from .variant import MODULE_OPTIONS, precision_kernel

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)


AA_MODES = ("full", "adaptive")
AA_MODE_ENV = "KERR_AA_MODE"
# The CPU traces every ray in its own time: adaptive there. A GPU traces a launch's rays at
# once and waits for its slowest: the second launch of the adaptive mode may cost more than the
# rays it saves (bench/perf_sweep.py measures both), so CUDA keeps the one launch of "full".
DEFAULT_AA_MODE = {"cpu": "adaptive", "cuda": "full"}
CONTRAST = 0.01  # linear RGB: first-pass colours further apart in a channel trace the pixel in full
FIRST_ROOKS = 2  # rook patterns in the first pass at least (k rays each; one missed thin features)
CLASS_TEST = True  # first-pass rays of another class than the pixel's own trace it in full
_mode_override: str | None = None


def aa_mode(variant) -> str:
    """The supersampling mode for ``variant``'s device: :func:`set_aa_mode`'s, else
    ``$KERR_AA_MODE``, else ``DEFAULT_AA_MODE``."""
    mode = _mode_override or os.environ.get(AA_MODE_ENV) or DEFAULT_AA_MODE["cuda" if variant.is_cuda else "cpu"]
    if mode not in AA_MODES:
        raise ValueError(f"{AA_MODE_ENV} must be one of {', '.join(AA_MODES)}, got {mode!r}")
    return mode


def set_aa_mode(mode: str | None) -> str | None:
    """Set the process's supersampling mode for every device (None: the defaults); returns the
    previous setting."""
    global _mode_override
    if mode is not None and mode not in AA_MODES:
        raise ValueError(f"anti-aliasing mode must be one of {', '.join(AA_MODES)}, got {mode!r}")
    old, _mode_override = _mode_override, mode
    return old


def first_cells(k: int) -> list[int]:
    """The sub-cells (s = b·k + a) of the adaptive mode's first pass: max(``FIRST_ROOKS``, k/2)
    rook patterns, each one cell in every row and column (shifted copies of ``rook_columns``), in
    cell order (k = 4: 8 of 16; 8: 32 of 64)."""
    cols = rook_columns(k)
    rooks = min(k, max(FIRST_ROOKS, k // 2))
    cells = {b * k + (cols[b] + shift) % k for b in range(k) for shift in range(rooks)}
    return sorted(cells)


def rook_columns(k: int) -> list[int]:
    """Column of the first-pass sub-cell in each row of the k×k lattice: one ray in every row and
    column (4: the rotated grid 1, 3, 0, 2); k ≥ 5: b·m mod k, m coprime to k near 0.38 k."""
    if k <= 2:
        return list(range(k))
    if k == 3:
        return [0, 2, 1]
    if k == 4:
        return [1, 3, 0, 2]
    m = max(2, round(0.38 * k))
    while math.gcd(m, k) != 1:
        m += 1
    return [(b * m) % k for b in range(k)]


def rays_per_side(samples: int) -> int:
    """k of the k×k sub-pixel lattice allowed by ``samples`` rays per pixel."""
    return max(1, math.isqrt(max(1, int(samples))))


@wp.struct
class ImageShape:
    width: int
    height: int
    wrap: int  # ≠ 0: column W is column 0 (360° image)


@wp.func
def neighbour(shape: ImageShape, i: int, q: int):
    """Pixel index of neighbour q (0..8: dx = q % 3 − 1, dy = q // 3 − 1) of pixel i in the 3×3
    around it (pixel i itself at q = 4), columns wrapping in a 360° image; −1 off the image."""
    w = shape.width
    nx = i % w + q % 3 - 1
    ny = i // w + q // 3 - 1
    if shape.wrap != 0:
        nx = (nx + w) % w
    if nx >= 0 and nx < w and ny >= 0 and ny < shape.height:
        return ny * w + nx
    return -1


@precision_kernel(lambda t: {"rays": wp.array(dtype=RayRecord[t.name])})
def edge_kernel(rays: wp.array(dtype=Any), shape: ImageShape, edge: wp.array(dtype=wp.int32)):
    """edge[i] = 1 where pixel i's 3×3 neighbourhood holds more than one fate (front or behind)."""
    i = wp.tid()
    f = rays[i].fate
    b = rays[i].behind_fate
    mixed = int(0)
    for q in range(9):
        n = neighbour(shape, i, q)
        if n >= 0:
            if rays[n].fate != f or rays[n].behind_fate != b:
                mixed = 1
    edge[i] = mixed


@wp.func
def sub_cell_point(proj: Any, shape: ImageShape, k: int, p: int, s: int):
    """Continuous image position of the centre of sub-cell s = b·k + a of pixel p's k×k lattice."""
    one = type(proj.width)(1.0)
    half = type(proj.width)(0.5)
    step = one / type(proj.width)(float(k))
    x = type(proj.width)(float(p % shape.width)) + (type(proj.width)(float(s % k)) + half) * step
    y = type(proj.width)(float(p // shape.width)) + (type(proj.width)(float(s // k)) + half) * step
    return x, y


@wp.func
def subpixel_point(proj: Any, pixels: wp.array(dtype=wp.int32), shape: ImageShape, k: int, t: int):
    """Continuous pixel position of ray t of the k×k sub-pixel lattice (cell centres) of the
    listed pixels: ray e·k² + b·k + a is sub-cell (a, b) of pixel ``pixels[e]``."""
    kk = k * k
    return sub_cell_point(proj, shape, k, pixels[t // kk], t % kk)


@precision_kernel(lambda t: {"proj": ProjectionParams[t.name], "looks": wp.array(dtype=t.vec3)})
def subpixel_looks_kernel(proj: Any, pixels: wp.array(dtype=wp.int32), shape: ImageShape, k: int, looks: wp.array(dtype=Any)):
    """Look directions of the k×k sub-pixel lattice (``subpixel_point``) of every listed pixel."""
    t = wp.tid()
    x, y = subpixel_point(proj, pixels, shape, k, t)
    looks[t] = look_direction(proj, x, y)


@precision_kernel(lambda t: {"proj": ProjectionParams[t.name]})
def subpixel_doppler_kernel(proj: Any, pixels: wp.array(dtype=wp.int32), shape: ImageShape, k: int, doppler: wp.array(dtype=wp.float32)):
    """A moving camera's E_c/E_F (kernels/projection.pixel_doppler) at the sub-pixel lattice's rays."""
    t = wp.tid()
    x, y = subpixel_point(proj, pixels, shape, k, t)
    doppler[t] = wp.float32(pixel_doppler(proj, x, y))


@wp.func
def cell_point(proj: Any, pixels: wp.array(dtype=wp.int32), shape: ImageShape, k: int, cells: wp.array(dtype=wp.int32), t: int):
    """The image point of ray t of :func:`cell_looks_kernel`: sub-cell cells[t % len(cells)] of pixel
    pixels[t // len(cells)]."""
    nc = cells.shape[0]
    return sub_cell_point(proj, shape, k, pixels[t // nc], cells[t % nc])


@precision_kernel(lambda t: {"proj": ProjectionParams[t.name], "looks": wp.array(dtype=t.vec3)})
def cell_looks_kernel(
    proj: Any, pixels: wp.array(dtype=wp.int32), shape: ImageShape, k: int, cells: wp.array(dtype=wp.int32), looks: wp.array(dtype=Any)
):  # fmt: skip
    """As :func:`subpixel_looks_kernel` for the sub-cells ``cells`` (s = b·k + a) of every listed
    pixel only: ray e·len(cells) + j is sub-cell cells[j] of pixel ``pixels[e]``, the same look."""
    t = wp.tid()
    x, y = cell_point(proj, pixels, shape, k, cells, t)
    looks[t] = look_direction(proj, x, y)


@precision_kernel(lambda t: {"proj": ProjectionParams[t.name]})
def cell_doppler_kernel(
    proj: Any, pixels: wp.array(dtype=wp.int32), shape: ImageShape, k: int, cells: wp.array(dtype=wp.int32), doppler: wp.array(dtype=wp.float32)
):  # fmt: skip
    """A moving camera's E_c/E_F (kernels/projection.pixel_doppler) at :func:`cell_looks_kernel`'s rays."""
    t = wp.tid()
    x, y = cell_point(proj, pixels, shape, k, cells, t)
    doppler[t] = wp.float32(pixel_doppler(proj, x, y))


@precision_kernel(lambda t: {"rays": wp.array(dtype=RayRecord[t.name])})
def ray_class_kernel(rays: wp.array(dtype=Any), classes: wp.array(dtype=wp.int32)):
    """classes[i] = the class bits (``record_class``) of ray i (a per-pixel first pass)."""
    i = wp.tid()
    classes[i] = record_class(rays[i])


@precision_kernel(lambda t: {"rays": wp.array(dtype=RayRecord[t.name])})
def disagree_kernel(
    rays: wp.array(dtype=Any), rgba: wp.array(dtype=wp.vec4f), pixels: wp.array(dtype=wp.int32), classes: wp.array(dtype=wp.int32),
    k: int, contrast: float, refine: wp.array(dtype=wp.int32),
):  # fmt: skip
    """refine[e] = 1 where the k first-pass rays of edge pixel e (rays e·k … e·k + k − 1; k: the
    first pass's rays a pixel) see
    more than one class, or a class the pixel's own (``classes[pixels[e]]``; an empty array: not
    known) does not hold alone, or colours more than ``contrast`` apart in a channel (module
    docstring)."""
    e = wp.tid()
    c0 = record_class(rays[e * k])
    lo = wp.vec3f(1.0e30, 1.0e30, 1.0e30)
    hi = wp.vec3f(-1.0e30, -1.0e30, -1.0e30)
    mixed = int(0)
    for j in range(k):
        if record_class(rays[e * k + j]) != c0:
            mixed = 1
        c = rgba[e * k + j]
        lo = wp.min(lo, wp.vec3f(c[0], c[1], c[2]))
        hi = wp.max(hi, wp.vec3f(c[0], c[1], c[2]))
    if classes.shape[0] > 0:
        if c0 != classes[pixels[e]]:
            mixed = 1
    d = hi - lo
    if wp.max(d[0], wp.max(d[1], d[2])) > contrast:
        mixed = 1
    refine[e] = mixed


@wp.kernel
def adaptive_filter_kernel(
    first: wp.array(dtype=wp.vec4f), rest: wp.array(dtype=wp.vec4f), refine: wp.array(dtype=wp.int32), offs: wp.array(dtype=wp.int32),
    pixels: wp.array(dtype=wp.int32), cell_slot: wp.array(dtype=wp.int32), nf: int, rgba: wp.array(dtype=wp.vec4f),
):  # fmt: skip
    """rgba[pixels[e]] = the box filter of pixel e's k×k colours where it was traced in full (cell
    s's colour is the first pass's ray cell_slot[s] ≥ 0 of the pixel's ``nf``, else the second
    pass's ray −1 − cell_slot[s] of its slot offs[e]; summed in cell order, as
    ``box_filter_kernel``), else the mean of its ``nf`` first-pass colours."""
    e = wp.tid()
    kk = cell_slot.shape[0]
    acc = wp.vec4f(0.0, 0.0, 0.0, 0.0)
    if refine[e] != 0:
        base = offs[e] * (kk - nf)
        for s in range(kk):
            j = cell_slot[s]
            if j >= 0:
                acc += first[e * nf + j]
            else:
                acc += rest[base - 1 - j]
        rgba[pixels[e]] = acc / float(kk)
    else:
        for j in range(nf):
            acc += first[e * nf + j]
        rgba[pixels[e]] = acc / float(nf)


@wp.kernel
def box_filter_kernel(sub: wp.array(dtype=wp.vec4f), pixels: wp.array(dtype=wp.int32), k: int, rgba: wp.array(dtype=wp.vec4f)):
    """rgba[pixels[e]] = the mean of pixel e's k² sub-pixel colours."""
    e = wp.tid()
    kk = k * k
    acc = wp.vec4f(0.0, 0.0, 0.0, 0.0)
    for s in range(kk):
        acc += sub[e * kk + s]
    rgba[pixels[e]] = acc / float(kk)


@wp.kernel
def class_edge_kernel(classes: wp.array(dtype=wp.int32), shape: ImageShape, edge: wp.array(dtype=wp.int32)):
    """edge[i] = 1 where pixel i's class holds more than one image in front or behind (more than one
    bit in either byte) or differs from one of its four neighbours'."""
    i = wp.tid()
    w = shape.width
    x = i % w
    y = i // w
    c = classes[i]
    front = c & 255
    behind = c >> 8
    mixed = int(0)
    if (front & (front - 1)) != 0 or (behind & (behind - 1)) != 0:
        mixed = 1
    for q in range(4):
        nx = x + wp.where(q == 0, -1, wp.where(q == 1, 1, 0))
        ny = y + wp.where(q == 2, -1, wp.where(q == 3, 1, 0))
        if shape.wrap != 0:
            nx = (nx + w) % w
        if nx >= 0 and nx < w and ny >= 0 and ny < shape.height:
            if classes[ny * w + nx] != c:
                mixed = 1
    edge[i] = mixed


@wp.kernel
def compact_edges_kernel(edge: wp.array(dtype=wp.int32), offs: wp.array(dtype=wp.int32), pixels: wp.array(dtype=wp.int32)):
    """pixels[offs[i]] = i for every flagged pixel i (offs: the exclusive prefix sum of edge)."""
    i = wp.tid()
    if edge[i] != 0:
        pixels[offs[i]] = i


def edge_pixels(batch: RayBatch, projection: Projection) -> wp.array:
    """Indices (int32, row-major, ascending) of the edge pixels of a per-pixel first pass (module
    docstring), found and compacted on the device; one count is read back."""
    n = projection.width * projection.height
    edge = wp.empty(n, dtype=wp.int32, device=batch.rays.device)
    wp.launch(edge_kernel[RayRecord.precision_of(batch.rays)], dim=n, inputs=[batch.rays, _shape(projection)], outputs=[edge], device=edge.device)
    return compact(edge)


class EdgePixels(NamedTuple):
    """A frame's edge pixels (int32 indices, row-major, ascending) and every pixel's class bits
    (``record_class`` unions), on the device: what the adaptive mode tests first rays against."""

    pixels: wp.array
    classes: wp.array


def grid_edge_pixels(frame, with_classes: bool = False):
    """Indices (int32, row-major, ascending) of the edge pixels of a grid frame (``GridFrame``,
    module docstring), classified (``GridFrame.classes``) and compacted on the device; one count
    is read back. ``with_classes``: an :class:`EdgePixels`, every pixel's class bits with them
    (what the adaptive mode tests first rays against)."""
    found = class_edge_pixels(frame.classes(), frame.grid.projection)
    return found if with_classes else found.pixels


def class_edge_pixels(classes: wp.array, projection: Projection) -> EdgePixels:
    """The edge pixels of a frame given each pixel's class bits (``record_class`` unions; module
    docstring), flagged and compacted on the device, with those classes (:class:`EdgePixels`)."""
    n = projection.width * projection.height
    edge = wp.empty(n, dtype=wp.int32, device=classes.device)
    wp.launch(class_edge_kernel, dim=n, inputs=[classes, _shape(projection)], outputs=[edge], device=classes.device)
    return EdgePixels(compact(edge), classes)


def compact(edge: wp.array) -> wp.array:
    """Indices (int32, ascending) of the non-zero flags of ``edge``, on its device (prefix sum)."""
    dev = edge.device
    n = edge.shape[0]
    offs = wp.empty(n, dtype=wp.int32, device=dev)
    wp.utils.array_scan(edge, offs, inclusive=False)
    count = wp.zeros(1, dtype=wp.int32, device=dev)
    wp.launch(count_kernel, dim=1, inputs=[n, edge, offs, count], device=dev)
    pixels = wp.empty(int(count.numpy()[0]), dtype=wp.int32, device=dev)
    if pixels.shape[0]:
        wp.launch(compact_edges_kernel, dim=n, inputs=[edge, offs], outputs=[pixels], device=dev)
    return pixels


def _shape(projection: Projection) -> ImageShape:
    s = ImageShape()
    s.width, s.height, s.wrap = projection.width, projection.height, int(projection.wraps)
    return s


def supersample_edges(
    tracer: Tracer, textures, batch: RayBatch, projection: Projection, rgba: wp.array, samples: int, progress=None
) -> dict:
    """Re-render the edge pixels of a per-pixel first pass (``batch``, its colours ``rgba`` on the
    device, replaced in place) with k×k rays each (module docstring). Returns stats: edge pixels,
    k, the extra rays traced."""
    k = rays_per_side(samples)
    idx = edge_pixels(batch, projection) if k > 1 else None
    return supersample_pixels(tracer, textures, projection, idx, k, rgba, progress)


def supersample_grid_edges(tracer: Tracer, textures, frame, samples: int, progress=None) -> dict:
    """Re-render the edge pixels of a generated grid frame (``GridFrame``; its ``rgba`` replaced in
    place) with k×k exactly traced rays each (module docstring). Returns the stats of
    :func:`supersample_edges` and the time taken."""
    return supersample_frame_edges(tracer, textures, frame.grid.projection, lambda: grid_edge_pixels(frame, True), frame.rgba, samples, progress)


def supersample_frame_edges(
    tracer: Tracer, textures, projection: Projection, find_edges: Callable[[], wp.array], rgba: wp.array, samples: int, progress=None
) -> dict:  # fmt: skip
    """Re-render the edge pixels that ``find_edges()`` returns (called only when ``samples`` allows
    k ≥ 2; device indices, as :func:`grid_edge_pixels`, or an :class:`EdgePixels`, whose classes
    the adaptive mode tests first rays against) of a frame made from grids (``rgba`` on the device,
    replaced in place) with k×k rays traced exactly from ``tracer``'s camera. Returns the stats
    of :func:`supersample_edges` and the time taken (``aa_ms``)."""
    t0 = time.perf_counter()
    k = rays_per_side(samples)
    found = find_edges() if k > 1 else None
    idx, classes = found if isinstance(found, tuple) else (found, None)
    stats = supersample_pixels(tracer, textures, projection, idx, k, rgba, progress, classes)
    wp.synchronize_device(rgba.device)
    stats["aa_ms"] = 1e3 * (time.perf_counter() - t0)
    return stats


def supersample_pixels(
    tracer: Tracer, textures, projection: Projection, idx: wp.array | None, k: int, rgba: wp.array, progress=None,
    classes: wp.array | None = None, mode: str | None = None,
) -> dict:  # fmt: skip
    """rgba[idx[e]] = the box filter of k×k rays over pixel idx[e] (sub-pixel lattice, shaded
    as unrelated rays); None or no pixels: nothing. ``mode`` (None: :func:`aa_mode`) "adaptive"
    (k ≥ 3, with ``classes``, every pixel's class bits: a grid frame's): a few rays first, the
    rest only where they disagree (module docstring); without ``classes`` (a per-pixel first
    pass, whose pixels know no corners) every edge pixel is traced in full."""
    m = 0 if idx is None else idx.shape[0]
    stats = {"aa_edge_pixels": int(m), "aa_rays_per_side": int(k), "aa_rays": int(m) * k * k}
    if m == 0 or k < 2:
        return stats
    mode = aa_mode(tracer.variant) if mode is None else mode
    if mode == "adaptive" and k >= 3 and classes is not None:
        return _supersample_adaptive(tracer, textures, projection, idx, k, rgba, progress, classes, stats)
    stats["aa_mode"] = "full"
    v = tracer.variant
    dev = v.device
    n = m * k * k
    looks = wp.empty(n, dtype=v.vec3, device=dev)
    inputs = [projection.params(v.precision), idx, _shape(projection), k]
    wp.launch(subpixel_looks_kernel[v.precision], dim=n, inputs=inputs, outputs=[looks], device=dev)
    doppler = None
    if projection.moving:  # the sub-pixel rays' own E_c/E_F (docs/MOTION.md)
        doppler = wp.empty(n, dtype=wp.float32, device=dev)
        wp.launch(subpixel_doppler_kernel[v.precision], dim=n, inputs=inputs, outputs=[doppler], device=dev)
    sub = tracer.trace(looks, progress)
    sub_rgba, _disk = shade(textures, sub, doppler=doppler)
    wp.launch(box_filter_kernel, dim=m, inputs=[sub_rgba, idx, k], outputs=[rgba], device=dev)
    return stats


def _supersample_adaptive(tracer: Tracer, textures, projection: Projection, idx: wp.array, k: int, rgba: wp.array, progress, classes, stats) -> dict:
    """The adaptive mode of :func:`supersample_pixels` (module docstring)."""
    v = tracer.variant
    dev = v.device
    m = idx.shape[0]
    kk = k * k
    firsts = first_cells(k)
    rests = [s for s in range(kk) if s not in set(firsts)]
    nf, nr = len(firsts), len(rests)
    slot = [0] * kk
    for j, c in enumerate(firsts):
        slot[c] = j
    for j, c in enumerate(rests):
        slot[c] = -1 - j
    shape = _shape(projection)
    proj = projection.params(v.precision)

    def cell_rays(pixels: wp.array, cells: list[int]):
        """Looks of the sub-cells ``cells`` of every pixel listed, and a moving camera's E_c/E_F there."""
        n = pixels.shape[0] * len(cells)
        inputs = [proj, pixels, shape, k, wp.array(cells, dtype=wp.int32, device=dev)]
        looks = wp.empty(n, dtype=v.vec3, device=dev)
        cell_looks_kernel.launch(v, n, inputs, [looks])
        doppler = None
        if projection.moving:  # each sub-pixel ray's own E_c/E_F (docs/MOTION.md), as the full mode
            doppler = wp.empty(n, dtype=wp.float32, device=dev)
            cell_doppler_kernel.launch(v, n, inputs, [doppler])
        return looks, doppler

    looks, doppler = cell_rays(idx, firsts)
    first = tracer.trace(looks, None if progress is None else (lambda f: progress(0.5 * f)))
    first_rgba, _disk = shade(textures, first, doppler=doppler)
    no_classes = wp.empty(0, dtype=wp.int32, device=dev)
    refine = wp.empty(m, dtype=wp.int32, device=dev)
    test_classes = classes if CLASS_TEST else no_classes
    disagree_kernel.launch(v, m, [first.rays, first_rgba, idx, test_classes, nf, float(CONTRAST)], [refine])
    offs = wp.empty(m, dtype=wp.int32, device=dev)
    wp.utils.array_scan(refine, offs, inclusive=False)
    count = wp.zeros(1, dtype=wp.int32, device=dev)
    wp.launch(count_kernel, dim=1, inputs=[m, refine, offs, count], device=dev)
    r = int(count.numpy()[0])
    rest_rgba = wp.empty(max(1, r * nr), dtype=wp.vec4f, device=dev)
    if r:
        full = wp.empty(r, dtype=wp.int32, device=dev)
        wp.launch(compact_refined_kernel, dim=m, inputs=[refine, offs, idx], outputs=[full], device=dev)
        looks, doppler = cell_rays(full, rests)
        rest = tracer.trace(looks, None if progress is None else (lambda f: progress(0.5 + 0.5 * f)))
        rest_rgba, _disk = shade(textures, rest, doppler=doppler)
    wp.launch(
        adaptive_filter_kernel, dim=m, inputs=[first_rgba, rest_rgba, refine, offs, idx, wp.array(slot, dtype=wp.int32, device=dev), nf],
        outputs=[rgba], device=dev,
    )  # fmt: skip
    stats.update(aa_rays=int(m * nf + r * nr), aa_refined_pixels=r, aa_mode="adaptive")
    return stats


@wp.kernel
def compact_refined_kernel(refine: wp.array(dtype=wp.int32), offs: wp.array(dtype=wp.int32), idx: wp.array(dtype=wp.int32), out: wp.array(dtype=wp.int32)):
    """out[offs[e]] = idx[e] for every edge pixel e traced in full."""
    e = wp.tid()
    if refine[e] != 0:
        out[offs[e]] = idx[e]


__all__ = [
    "AA_MODES", "EdgePixels", "ImageShape", "aa_mode", "first_cells", "neighbour", "set_aa_mode", "rook_columns",
    "class_edge_pixels", "edge_pixels", "grid_edge_pixels", "rays_per_side", "record_class", "supersample_edges",
    "supersample_frame_edges", "supersample_grid_edges",
]  # fmt: skip
