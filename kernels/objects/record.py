"""The object pass's records, parameters and limits (the package docstring: kernels/objects/__init__.py)."""

from __future__ import annotations

import warp as wp

from ..scene import ValidationError
from ..variant import MODULE_OPTIONS, ScalarTypes, precision_struct

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)

NONE, HIT, EXIT = 0, 1, 2  # ObjectRecord.kind
KIND_NAMES = ("none", "hit", "exit")
PIXEL_FRACTION = 0.1  # chords and the exit are bounded by a tenth of a pixel (kernels/objects/__init__.py)
MAX_SUBCHORDS = 64  # sub-chords of one step at most (the bound then holds to 1/4096 of the step's sagitta)
BACKOFF = 1.0e-3  # the origin of a hit sits this fraction of the hit distance before it (at least ORIGIN_ULPS)
ORIGIN_ULPS = 1.0e-5  # ... and this much of |P| + 1 before it, so float32 keeps it in front of the surface
MAX_ATLAS_WIDTH = 4096  # texels per row of the sub-sample atlas
MAX_CODE = 1 << 24  # float32 holds integers exactly below 2^24: the atlas index limit of the maps' codes


class ObjectsError(ValidationError):
    """The scene's objects cannot be traced (an object inside the horizon, too many sub-samples)."""


@precision_struct
def ObjectParams(t: ScalarTypes):
    class ObjectParams:
        """The mesh and the object pass's bounds (kernels/objects/__init__.py)."""

        mesh: wp.uint64  # wp.Mesh id, hole frame, units of M
        spheres: wp.array(dtype=wp.vec4f)  # bounding spheres (centre, radius) of the objects (or of all)
        n_spheres: int
        r_reach: t.scalar  # outgoing rays beyond it meet no triangle
        r_exit: t.scalar  # EXIT: beyond it the remaining bending of every ray is below a tenth of a pixel
        chord_tol: t.scalar  # sagitta bound per unit of path length (rad)
        max_sub: int  # sub-chords per step at most

    return ObjectParams


@precision_struct
def ObjectRecord(t: ScalarTypes):
    class ObjectRecord:
        """The object pass's result for one ray (hole frame, units of M)."""

        kind: wp.int32  # NONE, HIT, EXIT
        obj: wp.int32  # HIT: the object's index, else −1
        face: wp.int32  # HIT: the triangle's index in the mesh, else −1
        fate: wp.int32  # NONE: how the ray ended (kernels.enums.Fate); HIT / EXIT: ESCAPED
        origin: wp.vec3f  # HIT: a point just before the hit; EXIT: the exit point
        direction: wp.vec3f  # unit: HIT the chord's, EXIT the tangent's
        distance: wp.float32  # HIT: from origin to the triangle along direction
        length: t.scalar  # affine parameter travelled to origin (E = 1)
        steps: wp.int32  # accepted integration steps
        chords: wp.int32  # mesh queries made
        sagitta: wp.float32  # the largest tested chord's sagitta over its bound (≤ 1 unless capped)

    return ObjectRecord


__all__ = ["BACKOFF", "EXIT", "HIT", "KIND_NAMES", "MAX_ATLAS_WIDTH", "MAX_CODE", "MAX_SUBCHORDS", "NONE", "ORIGIN_ULPS", "PIXEL_FRACTION", "ObjectParams", "ObjectRecord", "ObjectsError"]
