"""Scene objects met along the camera's geodesics: the object pass (docs/OBJECTS.md).

The scene's triangles, in the hole's frame and in units of M, are a :class:`SceneMesh` (a
``wp.Mesh``: a BVH on the CPU and on CUDA). :func:`trace_objects` integrates every camera ray's
geodesic exactly as the tracer does (kernels/geodesic.py: Cash–Karp steps, the same tolerance,
stop radius and disk landing) and tests each accepted step against the mesh; the first triangle
hit before the disk, the horizon or escape wins.

Coordinates. Boyer–Lindquist (r, θ, φ) are drawn as flat spherical coordinates,
x = r sinθ cosφ, y = r sinθ sinφ, z = r cosθ: the map the add-on places the camera with
(kerr_addon/bridge.place_camera), so the mesh, the camera and the hole share one frame.

Chords. A step from σ to σ + h is replaced by the cubic Hermite curve through its end points
with the end velocities dP/dσ (exact to O(h⁴)); its deviation from the straight chord (the
sagitta, h |V₀ − V₁| / 8) is bounded by a tenth of the pixel's footprint at that distance
along the ray (``chord_tol`` · σ, ``chord_tol`` = a tenth of the pixel angle): where it is
larger the step is tested as n sub-chords of the Hermite curve, n = ⌈√(sagitta/bound)⌉, whose
sagitta falls as 1/n². Each (sub-)chord is one ``wp.mesh_query_ray``; only steps whose chord
passes within the mesh's bounding sphere (widened by the sagitta) are tested at all.

Outcomes per ray (:data:`ObjectRecord`):
- ``HIT``: a triangle is hit; ``origin`` is a point on the chord just before it and
  ``direction`` the chord's direction, so a straight ray from there (Cycles' camera ray) meets
  the same triangle; ``obj`` the object's index.
- ``EXIT``: the ray crossed, moving outwards, the sphere r = R_exit beyond which the rest of
  every ray's bending is below a tenth of a pixel p: a ray at angle χ from the radial direction
  still turns by 2M(1 − cos χ)/(r sin χ) (the weak-field tail of
  kernels/geodesic.escape_direction), at most 2M/r for outgoing rays, so R_exit = 2M/(0.1 p)
  (:func:`exit_sphere_radius`; 3.3e4 M for a 60° pinhole 1920 pixels wide). What lies farther
  out is met by the straight ray from ``origin`` along ``direction`` (the ray's tangent there);
  every triangle within R_exit is tested along the geodesic, so ``HIT`` is complete there.
- ``NONE``: the ray ended on the disk, in the horizon or unresolved first, or it moves outwards
  beyond every triangle (``r_reach``: farther than the mesh's largest r and than the photon
  orbits, where no outgoing ray turns back).

A camera south of the equator is traced as its mirror image in the north, as the tracer does
(kernels/tracer.store_ray); the mesh is then met through the mirror z → −z.
Light transport after the hit is flat (Cycles shades what the pass hands it): docs/OBJECTS.md.
"""

from __future__ import annotations

from .maps import MAP_NAMES, MapFrame, ObjectMaps, map_frame, map_images, write_maps
from .mesh import SceneMesh, check_objects_memory, object_pass_bytes
from .record import EXIT, HIT, KIND_NAMES, NONE, PIXEL_FRACTION, ObjectRecord, ObjectsError
from .trace import ObjectPass, exit_sphere_radius, trace_objects

__all__ = [
    "EXIT", "HIT", "KIND_NAMES", "MAP_NAMES", "NONE", "PIXEL_FRACTION", "MapFrame", "ObjectMaps", "ObjectPass", "ObjectRecord",
    "ObjectsError", "SceneMesh", "check_objects_memory", "exit_sphere_radius", "map_frame", "map_images", "object_pass_bytes",
    "trace_objects", "write_maps",
]  # fmt: skip
