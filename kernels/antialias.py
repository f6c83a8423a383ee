"""Adaptive anti-aliasing of the per-pixel renderer at discontinuities (issue 11 item 3).

One ray per pixel aliases where the image is discontinuous: the shadow's edge, the disk's edges,
the thin higher-order images. After the first pass, a pixel whose 3×3 neighbourhood mixes ray
fates (escaped, horizon, disk, unresolved) or, behind a see-through disk, behind-fates is an
*edge pixel*; it is re-rendered with k×k rays on a regular sub-pixel lattice, k = ⌊√samples⌋
(``RenderSettings.samples``: the cap on rays per edge pixel; 1 turns this off), and its colour
becomes their mean (a box filter over the pixel). The sub-pixel rays are shaded as unrelated
rays (sky bilinear at the ray's direction, the disk without a footprint): at k ≥ 2 the lattice
itself filters.
"""

from __future__ import annotations

import math
from typing import Any

import warp as wp

from .grid.lattice import count_kernel
from .pixel import shade
from .projection import Projection, ProjectionParams, look_direction
from .tracer import RayBatch, RayRecord, Tracer
from .variant import TYPES

wp.set_module_options({"enable_backward": False})  # forward kernels only: no adjoint code to compile


def rays_per_side(samples: int) -> int:
    """k of the k×k sub-pixel lattice allowed by ``samples`` rays per pixel."""
    return max(1, math.isqrt(max(1, int(samples))))


@wp.struct
class ImageShape:
    width: int
    height: int
    wrap: int  # ≠ 0: column W is column 0 (360° image)


@wp.kernel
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


@wp.kernel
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


for _p, _t in TYPES.items():
    wp.overload(edge_kernel, {"rays": wp.array(dtype=RayRecord[_p])})
    wp.overload(subpixel_looks_kernel, {"proj": ProjectionParams[_p], "looks": wp.array(dtype=_t.vec3)})


@wp.kernel
def compact_edges_kernel(edge: wp.array(dtype=wp.int32), offs: wp.array(dtype=wp.int32), pixels: wp.array(dtype=wp.int32)):
    """pixels[offs[i]] = i for every flagged pixel i (offs: the exclusive prefix sum of edge)."""
    i = wp.tid()
    if edge[i] != 0:
        pixels[offs[i]] = i


def edge_pixels(batch: RayBatch, projection: Projection) -> wp.array:
    """Indices (int32, row-major, ascending) of the edge pixels of a first pass (module docstring),
    found and compacted on the device; one count is read back."""
    shape = _shape(projection)
    dev = batch.rays.device
    n = projection.width * projection.height
    edge = wp.empty(n, dtype=wp.int32, device=dev)
    wp.launch(edge_kernel, dim=n, inputs=[batch.rays, shape], outputs=[edge], device=dev)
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
    """Re-render the edge pixels of a first pass (``batch``, its colours ``rgba`` on the device,
    replaced in place) with k×k rays each (module docstring). Returns stats: edge pixels, k, the
    extra rays traced."""
    k = rays_per_side(samples)
    m = 0
    if k > 1:
        idx = edge_pixels(batch, projection)
        m = idx.shape[0]
    stats = {"aa_edge_pixels": int(m), "aa_rays_per_side": int(k), "aa_rays": int(m) * k * k}
    if m == 0:
        return stats
    v = tracer.variant
    dev = v.device
    n = m * k * k
    looks = wp.empty(n, dtype=v.vec3, device=dev)
    wp.launch(subpixel_looks_kernel, dim=n, inputs=[projection.params(v.precision), idx, _shape(projection), k], outputs=[looks], device=dev)
    sub = tracer.trace(looks, progress)
    sub_rgba, _disk = shade(textures, sub)
    wp.launch(box_filter_kernel, dim=m, inputs=[sub_rgba, idx, k], outputs=[rgba], device=dev)
    return stats


__all__ = ["edge_pixels", "rays_per_side", "supersample_edges"]
