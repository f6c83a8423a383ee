"""Camera projections: pixel → look direction in the camera frame (forward, right, up).

Equirectangular (360°): pixel (i, j), j = 0 the top row, u = (i + ½)/W, v = (j + ½)/H,
azimuth ψ = 2π(u − ½) (positive to the right), polar angle ϑ = πv (0 = up);
N = sinϑ cosψ·forward + sinϑ sinψ·right + cosϑ·up; the image centre looks at the hole.

Pinhole: horizontal field of view ``fov``; pixel (i, j) looks along forward + x·right + y·up with
x = (2(i + ½)/W − 1)·tan(fov/2), y = (1 − 2(j + ½)/H)·tan(fov/2)·H/W.

Both map continuous pixel coordinates (i, j may be fractional: grid corners sit at integers), so
the adaptive grid samples exactly the same directions as the per-pixel renderer. The host
:class:`Projection` owns the field of view and the image size; kernels get
them as a :data:`ProjectionParams` struct.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import warp as wp

from .enums import Projection as ProjectionKind
from .enums import warp_constants
from .variant import TYPES, ScalarTypes, Variant, precision_struct

EQUIRECT, PINHOLE = warp_constants(ProjectionKind)


@precision_struct
def ProjectionParams(t: ScalarTypes):
    class ProjectionParams:
        kind: int  # kernels.enums.Projection
        width: t.scalar  # image size in pixels
        height: t.scalar
        tan_half_fov: t.scalar  # pinhole: tan of half the horizontal field of view

    return ProjectionParams


@wp.func
def look_direction(proj: Any, x: Any, y: Any):
    """Unit look direction (forward, right, up) at continuous pixel position (x, y).

    (x, y) = (i + ½, j + ½) is the centre of pixel (i, j); (0, 0) its top-left corner.
    """
    one = type(x)(1.0)
    width = proj.width
    height = proj.height
    if proj.kind == EQUIRECT:
        psi = type(x)(2.0) * type(x)(wp.pi) * (x / width - type(x)(0.5))
        vartheta = type(x)(wp.pi) * (y / height)
        st = wp.sin(vartheta)
        return wp.vector(st * wp.cos(psi), st * wp.sin(psi), wp.cos(vartheta))
    px = (type(x)(2.0) * x / width - one) * proj.tan_half_fov
    py = (one - type(x)(2.0) * y / height) * proj.tan_half_fov * height / width
    return wp.normalize(wp.vector(one, px, py))


@wp.kernel
def pixel_looks_kernel(proj: Any, width: int, looks: wp.array(dtype=Any)):
    """Look direction through the centre of every pixel, row-major (j·W + i)."""
    tid = wp.tid()
    half = type(proj.width)(0.5)
    x = type(proj.width)(float(tid % width)) + half
    y = type(proj.width)(float(tid // width)) + half
    looks[tid] = look_direction(proj, x, y)


for _p, _t in TYPES.items():
    wp.overload(pixel_looks_kernel, {"proj": ProjectionParams[_p], "looks": wp.array(dtype=_t.vec3)})


@dataclass(frozen=True)
class Projection:
    """A camera's projection: its kind, image size (pixels) and horizontal field of view."""

    kind: ProjectionKind
    width: int
    height: int
    fov_deg: float = 60.0  # pinhole only

    @classmethod
    def of(cls, settings) -> Projection:
        """The projection of :class:`~kernels.scene.RenderSettings` (validated)."""
        return cls(ProjectionKind.parse(settings.projection), int(settings.width), int(settings.height), float(settings.fov_deg))

    @property
    def wraps(self) -> bool:
        """Column W is column 0 (the 360° image)."""
        return self.kind == ProjectionKind.EQUIRECT

    @property
    def tan_half_fov(self) -> float:
        return math.tan(math.radians(self.fov_deg) / 2.0)

    @property
    def pixel_angle(self) -> float:
        """The angle one pixel spans at the image centre (radians): π/H for 360° images,
        2 tan(fov/2)/W for a pinhole."""
        if self.kind == ProjectionKind.EQUIRECT:
            return math.pi / self.height
        return 2.0 * self.tan_half_fov / self.width

    def params(self, precision: str):
        """The :data:`ProjectionParams` of this projection in ``precision``."""
        T = TYPES[precision].scalar
        p = ProjectionParams[precision]()
        p.kind = int(self.kind)
        p.width, p.height, p.tan_half_fov = T(self.width), T(self.height), T(self.tan_half_fov)
        return p

    def pixel_looks(self, variant: Variant) -> wp.array:
        """Device array of look directions through every pixel centre, row-major."""
        n = self.width * self.height
        looks = wp.empty(n, dtype=variant.vec3, device=variant.device)
        wp.launch(pixel_looks_kernel, dim=n, inputs=[self.params(variant.precision), self.width], outputs=[looks], device=variant.device)
        return looks


def pixel_looks(variant: Variant, settings) -> wp.array:
    """Device array of look directions through every pixel centre of ``settings``' image."""
    return Projection.of(settings).pixel_looks(variant)


__all__ = ["EQUIRECT", "PINHOLE", "Projection", "ProjectionParams", "look_direction", "pixel_looks"]
