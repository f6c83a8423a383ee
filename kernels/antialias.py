"""Adaptive anti-aliasing of both renderers at discontinuities (issue 11 item 3).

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

A frame made between two grids (kernels/paths/interpolate.py) reads each grid's leaf block where
the disk summary's warp puts the pixel's feature in that grid; its class is the union of both
blocks' classes as the frame reads them (one block only at α = 0 or 1, the pixel itself: a key
frame's class is its grid's frame's), so a pixel where the two grids disagree is an edge pixel
too, and its sub-pixel rays are traced from the frame's own camera.
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable

import warp as wp

from .frames.sample import record_class
from .grid.lattice import count_kernel
from .pixel import shade
from .projection import Projection, ProjectionParams, look_direction
from .tracer import RayBatch, RayRecord, Tracer
from .variant import MODULE_OPTIONS, precision_kernel

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)


def rays_per_side(samples: int) -> int:
    """k of the k×k sub-pixel lattice allowed by ``samples`` rays per pixel."""
    return max(1, math.isqrt(max(1, int(samples))))


@wp.struct
class ImageShape:
    width: int
    height: int
    wrap: int  # ≠ 0: column W is column 0 (360° image)


@precision_kernel(lambda t: {"rays": wp.array(dtype=RayRecord[t.name])})
def edge_kernel(rays: wp.array(dtype=Any), shape: ImageShape, edge: wp.array(dtype=wp.int32)):
    """edge[i] = 1 where pixel i's 3×3 neighbourhood holds more than one fate (front or behind)."""
    i = wp.tid()
    w = shape.width
    x = i % w
    y = i // w
    f = rays[i].fate
    b = rays[i].behind_fate
    mixed = int(0)
    for dy in range(-1, 2):
        for dx in range(-1, 2):
            nx = x + dx
            ny = y + dy
            if shape.wrap != 0:
                nx = (nx + w) % w
            if nx >= 0 and nx < w and ny >= 0 and ny < shape.height:
                n = ny * w + nx
                if rays[n].fate != f or rays[n].behind_fate != b:
                    mixed = 1
    edge[i] = mixed


@precision_kernel(lambda t: {"proj": ProjectionParams[t.name], "looks": wp.array(dtype=t.vec3)})
def subpixel_looks_kernel(proj: Any, pixels: wp.array(dtype=wp.int32), shape: ImageShape, k: int, looks: wp.array(dtype=Any)):
    """Look directions of the k×k sub-pixel lattice (cell centres) of every listed pixel;
    ray e·k² + b·k + a is sub-cell (a, b) of pixel ``pixels[e]``."""
    t = wp.tid()
    kk = k * k
    p = pixels[t // kk]
    s = t % kk
    one = type(proj.width)(1.0)
    half = type(proj.width)(0.5)
    step = one / type(proj.width)(float(k))
    x = type(proj.width)(float(p % shape.width)) + (type(proj.width)(float(s % k)) + half) * step
    y = type(proj.width)(float(p // shape.width)) + (type(proj.width)(float(s // k)) + half) * step
    looks[t] = look_direction(proj, x, y)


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


def grid_edge_pixels(frame) -> wp.array:
    """Indices (int32, row-major, ascending) of the edge pixels of a grid frame (``GridFrame``,
    module docstring), classified (``GridFrame.classes``) and compacted on the device; one count
    is read back."""
    return class_edge_pixels(frame.classes(), frame.grid.projection)


def class_edge_pixels(classes: wp.array, projection: Projection) -> wp.array:
    """Indices (int32, row-major, ascending) of the edge pixels of a frame given each pixel's class
    bits (``record_class`` unions; module docstring), flagged and compacted on the device."""
    n = projection.width * projection.height
    edge = wp.empty(n, dtype=wp.int32, device=classes.device)
    wp.launch(class_edge_kernel, dim=n, inputs=[classes, _shape(projection)], outputs=[edge], device=classes.device)
    return compact(edge)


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
    return supersample_frame_edges(tracer, textures, frame.grid.projection, lambda: grid_edge_pixels(frame), frame.rgba, samples, progress)


def supersample_frame_edges(
    tracer: Tracer, textures, projection: Projection, find_edges: Callable[[], wp.array], rgba: wp.array, samples: int, progress=None
) -> dict:  # fmt: skip
    """Re-render the edge pixels that ``find_edges()`` returns (called only when ``samples`` allows
    k ≥ 2; device indices, as :func:`grid_edge_pixels`) of a frame made from grids (``rgba`` on the
    device, replaced in place) with k×k rays traced exactly from ``tracer``'s camera. Returns the
    stats of :func:`supersample_edges` and the time taken (``aa_ms``)."""
    t0 = time.perf_counter()
    k = rays_per_side(samples)
    idx = find_edges() if k > 1 else None
    stats = supersample_pixels(tracer, textures, projection, idx, k, rgba, progress)
    wp.synchronize_device(rgba.device)
    stats["aa_ms"] = 1e3 * (time.perf_counter() - t0)
    return stats


def supersample_pixels(tracer: Tracer, textures, projection: Projection, idx: wp.array | None, k: int, rgba: wp.array, progress=None) -> dict:
    """rgba[idx[e]] = the box filter of k×k rays over pixel idx[e] (sub-pixel lattice, shaded
    as unrelated rays); None or no pixels: nothing."""
    m = 0 if idx is None else idx.shape[0]
    stats = {"aa_edge_pixels": int(m), "aa_rays_per_side": int(k), "aa_rays": int(m) * k * k}
    if m == 0 or k < 2:
        return stats
    v = tracer.variant
    dev = v.device
    n = m * k * k
    looks = wp.empty(n, dtype=v.vec3, device=dev)
    wp.launch(subpixel_looks_kernel[v.precision], dim=n, inputs=[projection.params(v.precision), idx, _shape(projection), k], outputs=[looks], device=dev)
    sub = tracer.trace(looks, progress)
    sub_rgba, _disk = shade(textures, sub)
    wp.launch(box_filter_kernel, dim=m, inputs=[sub_rgba, idx, k], outputs=[rgba], device=dev)
    return stats


__all__ = [
    "class_edge_pixels", "edge_pixels", "grid_edge_pixels", "rays_per_side", "record_class", "supersample_edges",
    "supersample_frame_edges", "supersample_grid_edges",
]  # fmt: skip
