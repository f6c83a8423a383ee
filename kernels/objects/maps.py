"""The maps a renderer reads: the object pass's rays in the renderer's frame, packed on the
device (the package docstring: kernels/objects/__init__.py; docs/OBJECTS.md "Maps")."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import warp as wp

from ..geodesic import ESCAPED
from ..variant import MODULE_OPTIONS, precision_kernel
from .record import HIT, NONE, ObjectRecord

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)


@wp.struct
class MapFrame:
    """Where the maps are written: target = R·p + t for points (R·d for directions; rows of R),
    a scale from M to the target's units folded into R; ``far_origin`` and ``far_direction``
    (target frame) the ray that meets nothing, given to rays of kind NONE."""

    r0: wp.vec3f
    r1: wp.vec3f
    r2: wp.vec3f
    t: wp.vec3f
    far_origin: wp.vec3f
    far_direction: wp.vec3f


@wp.func
def to_target(f: MapFrame, kind: int, origin: wp.vec3f, direction: wp.vec3f):
    if kind == NONE:
        return f.far_origin, f.far_direction
    po = wp.vec3f(wp.dot(f.r0, origin), wp.dot(f.r1, origin), wp.dot(f.r2, origin)) + f.t
    do = wp.normalize(wp.vec3f(wp.dot(f.r0, direction), wp.dot(f.r1, direction), wp.dot(f.r2, direction)))
    return po, do


@precision_kernel(lambda t: {"recs": wp.array(dtype=ObjectRecord[t.name])})
def pack_pixels_kernel(
    recs: wp.array(dtype=Any), f: MapFrame, atlas_start: wp.array(dtype=wp.int32), origin_map: wp.array(dtype=wp.vec4f),
    direction_map: wp.array(dtype=wp.vec4f), info_map: wp.array(dtype=wp.vec4f),
):  # fmt: skip
    """The pixel maps (docs/OBJECTS.md "Maps"): origin and direction in the target frame (alpha
    1: a renderer may premultiply colour by alpha); the info map's R the pixel's code (kind 0,
    1, 2, or −(1 + first atlas texel) for an edge pixel), G the object's index + 1 (0: none), B
    the kind of the pixel's centre ray."""
    i = wp.tid()
    r = recs[i]
    po, do = to_target(f, r.kind, r.origin, r.direction)
    code = float(r.kind)
    s = atlas_start[i]
    if s >= 0:
        code = -float(s + 1)
    origin_map[i] = wp.vec4f(po[0], po[1], po[2], 1.0)
    direction_map[i] = wp.vec4f(do[0], do[1], do[2], 1.0)
    info_map[i] = wp.vec4f(code, float(r.obj + 1), float(r.kind), 1.0)


@precision_kernel(lambda t: {"recs": wp.array(dtype=ObjectRecord[t.name])})
def pack_atlas_kernel(recs: wp.array(dtype=Any), f: MapFrame, origin_atlas: wp.array(dtype=wp.vec4f), direction_atlas: wp.array(dtype=wp.vec4f)):
    """The sub-sample atlas: texel j = sub-sample j (alpha 1)."""
    j = wp.tid()
    r = recs[j]
    po, do = to_target(f, r.kind, r.origin, r.direction)
    origin_atlas[j] = wp.vec4f(po[0], po[1], po[2], 1.0)
    direction_atlas[j] = wp.vec4f(do[0], do[1], do[2], 1.0)


@wp.func
def is_open(kind: int, fate: int):
    """The ray is not stopped by the disk or the horizon before any object (it hits one, or
    leaves): where an object may show."""
    return kind != NONE or fate == ESCAPED


@precision_kernel(lambda t: {"recs": wp.array(dtype=ObjectRecord[t.name]), "sub": wp.array(dtype=ObjectRecord[t.name])})
def coverage_kernel(
    recs: wp.array(dtype=Any), sub: wp.array(dtype=Any), atlas_start: wp.array(dtype=wp.int32), k: int,
    coverage: wp.array(dtype=wp.float32), obj_cover: wp.array(dtype=wp.float32),
):  # fmt: skip
    """coverage[i] = the fraction of pixel i's rays (its k×k sub-samples on an edge, else its one
    ray) not stopped by the disk or the horizon first (:func:`is_open`); obj_cover[i] the
    fraction that hit a triangle (kind HIT)."""
    i = wp.tid()
    s = atlas_start[i]
    if s < 0:
        coverage[i] = wp.where(is_open(recs[i].kind, recs[i].fate), 1.0, 0.0)
        obj_cover[i] = wp.where(recs[i].kind == HIT, 1.0, 0.0)
        return
    kk = k * k
    c = float(0.0)
    h = float(0.0)
    for e in range(kk):
        if is_open(sub[s + e].kind, sub[s + e].fate):
            c += 1.0
        if sub[s + e].kind == HIT:
            h += 1.0
    coverage[i] = c / float(kk)
    obj_cover[i] = h / float(kk)


@dataclass
class ObjectMaps:
    """The object pass of one frame (host arrays, row 0 = top; docs/OBJECTS.md "Maps").

    ``origin`` / ``direction`` (H, W, 4) float32 in the target frame (alpha 1); ``info[..., 0]``
    the code (0 none, 1 hit, 2 exit, −(1 + j) an edge pixel whose k×k sub-samples start at atlas
    texel j), ``info[..., 1]`` the object index + 1. ``atlas_origin`` / ``atlas_direction``
    (AH, AW, 4): sub-sample j at (j // AW, j % AW).
    ``coverage`` (H, W): the fraction of a pixel's rays not stopped by the disk or the horizon
    before any object (where an object may show); ``hit`` (H, W): the fraction of kind HIT (the
    engine's own object mask)."""

    origin: np.ndarray
    direction: np.ndarray
    info: np.ndarray
    atlas_origin: np.ndarray
    atlas_direction: np.ndarray
    coverage: np.ndarray
    hit: np.ndarray
    k: int
    stats: dict

    centre_kind: np.ndarray  # (H, W) kind of each pixel's centre ray

    @property
    def obj(self) -> np.ndarray:
        """(H, W) object index of each pixel's centre ray, −1 where none."""
        return self.info[..., 1].astype(np.int32) - 1


MAP_NAMES = ("origin", "direction", "info", "atlas_origin", "atlas_direction", "mask")


def map_images(maps: ObjectMaps) -> dict[str, np.ndarray]:
    """The images a renderer reads (docs/OBJECTS.md "Maps"; kerr_addon/osl/kerr_lensed_camera.osl):
    the pixel maps, the info map with one row of metadata below the frame (its first texel: atlas
    width, atlas height, k), the atlas, and the mask (R: the fraction of the pixel's rays not
    stopped by the disk or the horizon before any object, G: the fraction that hit one). Every
    alpha is 1 (renderers premultiply by it)."""
    h, w = maps.coverage.shape
    ah, aw = maps.atlas_origin.shape[:2]
    meta = np.zeros((1, w, 4), np.float32)
    meta[..., 3] = 1.0
    meta[0, 0, :3] = (aw, ah, maps.k)
    mask = np.zeros((h, w, 4), np.float32)
    mask[..., 0], mask[..., 1], mask[..., 3] = maps.coverage, maps.hit, 1.0
    return {
        "origin": maps.origin, "direction": maps.direction, "info": np.concatenate([maps.info, meta]),
        "atlas_origin": maps.atlas_origin, "atlas_direction": maps.atlas_direction, "mask": mask,
    }  # fmt: skip


def write_maps(maps: ObjectMaps, paths: dict[str, str], metadata: dict | None = None) -> None:
    """Write :func:`map_images` to ``paths`` (name → file) as float32 EXRs (atomically, each)."""
    from ..io import write_data_exr

    for name, image in map_images(maps).items():
        if name in paths:
            write_data_exr(paths[name], image, metadata)


def identity_frame() -> MapFrame:
    f = MapFrame()
    f.r0, f.r1, f.r2 = wp.vec3f(1.0, 0.0, 0.0), wp.vec3f(0.0, 1.0, 0.0), wp.vec3f(0.0, 0.0, 1.0)
    f.t = wp.vec3f(0.0, 0.0, 0.0)
    f.far_origin, f.far_direction = wp.vec3f(0.0, 0.0, 1.0e30), wp.vec3f(0.0, 0.0, 1.0)
    return f


def map_frame(matrix: np.ndarray | None, far_origin=None, far_direction=None, r_far: float = 1.0e6) -> MapFrame:
    """The :class:`MapFrame` of a 3×4 (or 4×4) affine ``matrix`` from the hole's frame (M) to the
    target frame (None: the hole's frame). ``far_origin``/``far_direction`` (target frame): the
    ray that meets nothing (None: ``r_far`` M out along the hole's +z, outwards)."""
    f = MapFrame()
    m = np.eye(4) if matrix is None else np.asarray(matrix, dtype=np.float64)
    rot, t = m[:3, :3], m[:3, 3]
    f.r0, f.r1, f.r2 = (wp.vec3f(*(float(v) for v in rot[i])) for i in range(3))
    f.t = wp.vec3f(*(float(v) for v in t))
    if far_origin is None:
        far_origin = rot @ np.array([0.0, 0.0, r_far]) + t
        d = rot @ np.array([0.0, 0.0, 1.0])
        far_direction = d / np.linalg.norm(d)
    f.far_origin = wp.vec3f(*(float(v) for v in far_origin))
    f.far_direction = wp.vec3f(*(float(v) for v in np.asarray(far_direction, float) / np.linalg.norm(far_direction)))
    return f


__all__ = ["MAP_NAMES", "MapFrame", "ObjectMaps", "coverage_kernel", "identity_frame", "map_frame", "map_images", "pack_atlas_kernel", "pack_pixels_kernel", "write_maps"]
