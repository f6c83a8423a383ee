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

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import warp as wp

from .antialias import ImageShape, compact, rays_per_side, subpixel_looks_kernel
from .geodesic import (
    DISK,
    ESCAPED,
    HORIZON,
    SAFETY,
    GROW_MAX,
    SHRINK_MIN,
    UNRESOLVED,
    camera_ray,
    error_ratio,
    geodesic_rhs,
    land_on_equator,
    reflect_pole,
    rkck_step,
)
from .projection import Projection
from .resolved import Resolved
from .scene import ValidationError
from .tracer import TraceParams, Tracer, run_on_cores
from .variant import MODULE_OPTIONS, ScalarTypes, Variant, precision_kernel, precision_struct

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)

NONE, HIT, EXIT = 0, 1, 2  # ObjectRecord.kind
KIND_NAMES = ("none", "hit", "exit")
PIXEL_FRACTION = 0.1  # chords and the exit are bounded by a tenth of a pixel (module docstring)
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
        """The mesh and the object pass's bounds (module docstring)."""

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


@wp.func
def flat_point(y: Any, zs: Any):
    """Cartesian point of Boyer–Lindquist (r, θ, φ) drawn as flat spherical coordinates
    (module docstring); ``zs`` = −1 mirrors z (a southern camera's northern image)."""
    r = y[0]
    st = wp.sin(y[1])
    return wp.vector(r * st * wp.cos(y[2]), r * st * wp.sin(y[2]), zs * r * wp.cos(y[1]))


@wp.func
def flat_velocity(y: Any, dy: Any, zs: Any):
    """dP/dσ of :func:`flat_point` along the ray: ṙ e_r + r θ̇ e_θ + r sinθ φ̇ e_φ."""
    r = y[0]
    st = wp.sin(y[1])
    ct = wp.cos(y[1])
    sp = wp.sin(y[2])
    cp = wp.cos(y[2])
    dr = dy[0]
    rt = r * dy[1]
    rp = r * st * dy[2]
    return wp.vector(dr * st * cp + rt * ct * cp - rp * sp, dr * st * sp + rt * ct * sp + rp * cp, zs * (dr * ct - rt * st))


@wp.func
def hermite(p0: Any, v0: Any, p1: Any, v1: Any, h: Any, u: Any):
    """The cubic Hermite curve through p0 (velocity v0) and p1 (v1) over a step h, at u ∈ [0, 1]."""
    one = type(u)(1.0)
    two = type(u)(2.0)
    three = type(u)(3.0)
    u2 = u * u
    u3 = u2 * u
    return (two * u3 - three * u2 + one) * p0 + (u3 - two * u2 + u) * h * v0 + (three * u2 - two * u3) * p1 + (u3 - u2) * h * v1


@wp.func
def segment_near_sphere(p0: wp.vec3f, p1: wp.vec3f, c: wp.vec3f, radius: wp.float32):
    """The segment p0 p1 passes within ``radius`` of c."""
    d = p1 - p0
    dd = wp.dot(d, d)
    u = wp.float32(0.0)
    if dd > wp.float32(0.0):
        u = wp.clamp(wp.dot(c - p0, d) / dd, wp.float32(0.0), wp.float32(1.0))
    q = p0 + u * d - c
    return wp.dot(q, q) <= radius * radius


@wp.func
def trace_to_objects(look: Any, p: Any, o: Any):
    """Integrate the ray along ``look`` with the tracer's parameters ``p`` (``TraceParams``) and
    the object pass's ``o`` (``ObjectParams``); returns (kind, face, fate, origin, direction,
    distance, σ, steps, chords, sagitta ratio). The step loop is the tracer's
    (kernels/geodesic.trace_ray, opaque disk) with the chord test of the module docstring."""
    a = p.a
    tol = p.tol
    sin2_floor = p.sin2_floor
    zero = type(a)(0.0)
    one = type(a)(1.0)
    half_pi = type(a)(0.5) * type(a)(wp.pi)
    zs = one
    look_t = look
    if p.south != 0:
        look_t = wp.vector(look[0], look[1], -look[2])
        zs = -one
    pr, pth, b, q, dphi = camera_ray(look_t, p.r_cam, p.th_cam, a, sin2_floor)
    y = wp.vector(p.r_cam, p.th_cam, p.ph_cam + dphi, pr, pth)
    dy = geodesic_rhs(y, a, b, q, sin2_floor)
    p0 = flat_point(y, zs)
    v0 = flat_velocity(y, dy, zs)
    kind = NONE
    fate = UNRESOLVED
    face = int(-1)
    origin = wp.vec3f(0.0, 0.0, 0.0)
    direction = wp.vec3f(0.0, 0.0, 0.0)
    distance = wp.float32(0.0)
    sigma = zero
    h = type(a)(0.05) * p.r_cam
    steps = int(0)
    chords = int(0)
    worst = wp.float32(0.0)
    has_disk = p.r_out > p.r_in
    while steps < p.max_steps:
        h = wp.min(h, type(a)(0.5) * y[0])
        y_new, err = rkck_step(y, h, a, b, q, sin2_floor)
        ratio = error_ratio(y, err, tol)
        if not (ratio <= one):  # also catches NaN
            if wp.isfinite(ratio):
                h = h * wp.max(type(a)(SAFETY) * wp.pow(ratio, type(a)(-0.25)), type(a)(SHRINK_MIN))
            else:
                h = h * type(a)(SHRINK_MIN)
            if h < p.h_min:
                break
            continue
        steps += 1
        hs = h
        on_disk = False
        if has_disk:
            d0 = y[1] - half_pi
            d1 = y_new[1] - half_pi
            if (d0 * d1 < zero) or (d1 == zero and d0 != zero):
                ys, hl = land_on_equator(y, h, a, b, q, sin2_floor, tol)
                if ys[0] >= p.r_in and ys[0] <= p.r_out:
                    y_new = ys
                    hs = hl
                    on_disk = True
        y_new = reflect_pole(y_new)
        if not wp.isfinite(y_new[0] + y_new[1] + y_new[2] + y_new[3] + y_new[4]):
            break
        dy1 = geodesic_rhs(y_new, a, b, q, sin2_floor)
        p1 = flat_point(y_new, zs)
        v1 = flat_velocity(y_new, dy1, zs)
        # The chord test (module docstring).
        sag = hs * wp.length(v0 - v1) / type(a)(8.0)
        a32 = wp.vec3f(float(p0[0]), float(p0[1]), float(p0[2]))
        b32 = wp.vec3f(float(p1[0]), float(p1[1]), float(p1[2]))
        near = bool(False)
        for si in range(o.n_spheres):
            sp = o.spheres[si]
            if segment_near_sphere(a32, b32, wp.vec3f(sp[0], sp[1], sp[2]), sp[3] + wp.float32(float(sag))):
                near = True
                break
        if near:
            bound = o.chord_tol * wp.max(sigma, hs)
            n = int(1)
            if sag > bound:
                n = wp.min(int(wp.ceil(wp.sqrt(sag / bound))), o.max_sub)
            worst = wp.max(worst, wp.float32(float(sag / (bound * type(a)(float(n * n))))))
            start = a32
            for k in range(n):
                end = b32
                if k + 1 < n:
                    e = hermite(p0, v0, p1, v1, hs, type(a)(float(k + 1)) / type(a)(float(n)))
                    end = wp.vec3f(float(e[0]), float(e[1]), float(e[2]))
                seg = end - start
                L = wp.length(seg)
                if L > wp.float32(0.0):
                    chords += 1
                    dirn = seg / L
                    hit = wp.mesh_query_ray(o.mesh, start, dirn, L)
                    if hit.result:
                        back = wp.min(hit.t, wp.max(wp.float32(BACKOFF) * hit.t, wp.float32(ORIGIN_ULPS) * (wp.length(start) + wp.float32(1.0))))
                        kind = HIT
                        face = hit.face
                        origin = start + dirn * (hit.t - back)
                        direction = dirn
                        distance = back
                        sigma = sigma + hs * type(a)(float(k)) / type(a)(float(n))
                        break
                start = end
            if kind == HIT:
                fate = ESCAPED
                break
        sigma = sigma + hs
        if on_disk:
            fate = DISK
            break
        y = y_new
        if y[0] < p.r_stop:
            fate = HORIZON
            break
        if dy1[0] > zero and y[0] > o.r_reach:
            fate = ESCAPED  # outwards beyond every triangle: nothing more to meet
            break
        if dy1[0] > zero and y[0] > o.r_exit:
            kind = EXIT
            fate = ESCAPED
            origin = b32
            vn = wp.normalize(v1)
            direction = wp.vec3f(float(vn[0]), float(vn[1]), float(vn[2]))
            break
        grow = type(a)(GROW_MAX)
        if ratio > type(a)(1.0e-4):
            grow = wp.min(type(a)(SAFETY) * wp.pow(ratio, type(a)(-0.2)), grow)
        h = h * grow
        p0 = p1
        v0 = v1
    return kind, face, fate, origin, direction, distance, sigma, steps, chords, worst


@wp.func
def store_object(look: Any, p: Any, o: Any, face_object: wp.array(dtype=wp.int32), i: int, out: wp.array(dtype=Any)):
    kind, face, fate, origin, direction, distance, sigma, steps, chords, worst = trace_to_objects(look, p, o)
    out[i].kind = kind
    out[i].face = face
    out[i].obj = wp.where(face >= 0, face_object[wp.max(face, 0)], -1)
    out[i].fate = fate
    out[i].origin = origin
    out[i].direction = direction
    out[i].distance = distance
    out[i].length = sigma
    out[i].steps = steps
    out[i].chords = chords
    out[i].sagitta = worst


@precision_kernel(
    lambda t: {
        "looks": wp.array(dtype=t.vec3), "params": TraceParams[t.name], "o": ObjectParams[t.name],
        "out": wp.array(dtype=ObjectRecord[t.name]),
    }
)  # fmt: skip
def object_pass_kernel(
    looks: wp.array(dtype=Any), params: Any, o: Any, face_object: wp.array(dtype=wp.int32), offset: int, out: wp.array(dtype=Any)
):
    """Ray ``offset + tid`` along ``looks[i]`` (fwd, right, up) into ``out[i]``."""
    i = wp.tid() + offset
    store_object(looks[i], params, o, face_object, i, out)


@precision_kernel(lambda t: {"recs": wp.array(dtype=ObjectRecord[t.name])})
def object_edge_kernel(recs: wp.array(dtype=Any), shape: ImageShape, edge: wp.array(dtype=wp.int32)):
    """edge[i] = 1 where pixel i's 3×3 neighbourhood holds more than one (kind, object)."""
    i = wp.tid()
    w = shape.width
    x = i % w
    y = i // w
    k = recs[i].kind
    ob = recs[i].obj
    mixed = int(0)
    for dy in range(-1, 2):
        for dx in range(-1, 2):
            nx = x + dx
            ny = y + dy
            if shape.wrap != 0:
                nx = (nx + w) % w
            if nx >= 0 and nx < w and ny >= 0 and ny < shape.height:
                n = ny * w + nx
                if recs[n].kind != k or recs[n].obj != ob:
                    mixed = 1
    edge[i] = mixed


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


@precision_kernel(lambda t: {"recs": wp.array(dtype=ObjectRecord[t.name])})
def stats_kernel(recs: wp.array(dtype=Any), counts: wp.array(dtype=wp.int64), worst: wp.array(dtype=wp.float32)):
    """counts += (HIT rays, EXIT rays, steps, chords); worst = max sagitta ratio."""
    i = wp.tid()
    r = recs[i]
    if r.kind == HIT:
        wp.atomic_add(counts, 0, wp.int64(1))
    if r.kind == EXIT:
        wp.atomic_add(counts, 1, wp.int64(1))
    wp.atomic_add(counts, 2, wp.int64(r.steps))
    wp.atomic_add(counts, 3, wp.int64(r.chords))
    wp.atomic_max(worst, 0, r.sagitta)


@wp.kernel
def atlas_start_kernel(pixels: wp.array(dtype=wp.int32), kk: int, start: wp.array(dtype=wp.int32)):
    e = wp.tid()
    start[pixels[e]] = e * kk


@dataclass
class SceneMesh:
    """Triangles of the scene's objects in the hole's frame (units of M) with the object of each
    triangle, as a ``wp.Mesh`` on ``device`` (built once per set of objects)."""

    points: np.ndarray  # (V, 3) float32
    faces: np.ndarray  # (F, 3) int32
    face_object: np.ndarray  # (F,) int32
    names: tuple[str, ...]
    device: str
    mesh: Any = field(default=None, repr=False)
    face_object_device: Any = field(default=None, repr=False)

    @classmethod
    def build(cls, points, faces, face_object=None, names=(), device: str = "cpu") -> SceneMesh:
        """Check and upload the triangles. ValueError for malformed input (non-finite points,
        indices out of range, no triangles)."""
        pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
        tri = np.ascontiguousarray(np.asarray(faces, dtype=np.int64).reshape(-1, 3))
        if len(tri) == 0:
            raise ValueError("the scene mesh has no triangles")
        if not np.all(np.isfinite(pts)):
            raise ValueError("the scene mesh has non-finite vertex positions")
        if tri.min() < 0 or tri.max() >= len(pts):
            raise ValueError(f"the scene mesh's triangles index vertices 0..{len(pts) - 1}, found {tri.min()}..{tri.max()}")
        fo = np.zeros(len(tri), np.int32) if face_object is None else np.ascontiguousarray(np.asarray(face_object, np.int32).reshape(-1))
        if len(fo) != len(tri):
            raise ValueError(f"{len(fo)} object indices for {len(tri)} triangles")
        m = cls(pts.astype(np.float32), tri.astype(np.int32), fo, tuple(names), device)
        m.mesh = wp.Mesh(points=wp.array(m.points, dtype=wp.vec3f, device=device), indices=wp.array(m.faces.reshape(-1), dtype=wp.int32, device=device))
        m.face_object_device = wp.array(fo, dtype=wp.int32, device=device)
        return m

    @property
    def n_triangles(self) -> int:
        return int(len(self.faces))

    def radii(self) -> tuple[float, float]:
        """(smallest, largest) distance of a vertex from the hole's centre (units of M): a lower
        bound of the nearest point of any triangle, and the farthest."""
        r = np.linalg.norm(self.points.astype(np.float64), axis=1)
        return float(r.min()), float(r.max())

    def object_spheres(self, max_spheres: int = 64) -> np.ndarray:
        """(n, 4) float32 bounding spheres (centre, radius) holding each object's triangles, widened
        by float32 rounding; one sphere round everything beyond ``max_spheres`` objects."""
        p = self.points.astype(np.float64)
        ids = np.unique(self.face_object)
        groups = [self.faces[self.face_object == i].reshape(-1) for i in ids] if len(ids) <= max_spheres else [self.faces.reshape(-1)]
        out = []
        for g in groups:
            q = p[np.unique(g)]
            c = 0.5 * (q.min(axis=0) + q.max(axis=0))
            r = float(np.linalg.norm(q - c, axis=1).max())
            out.append((*c, r * (1.0 + 1.0e-6) + 1.0e-6 * (np.abs(c).max() + 1.0)))
        return np.asarray(out, np.float32)

    def objects_inside(self, r: float) -> list[str]:
        """Names of the objects with a vertex inside radius ``r`` (the horizon)."""
        inside = np.linalg.norm(self.points.astype(np.float64), axis=1) <= r
        if not inside.any():
            return []
        hit = np.unique(self.face_object[inside[self.faces].any(axis=1)])
        return [self.names[i] if i < len(self.names) else f"object {i}" for i in hit]

    @staticmethod
    def memory_bytes(n_vertices: int, n_triangles: int) -> int:
        """Device bytes of a mesh of this size: points, indices, the object per triangle and the
        BVH (about two nodes of 32 bytes and two bounds of 24 bytes per triangle)."""
        return int(12 * n_vertices + 16 * n_triangles + 2 * (32 + 24) * n_triangles)


def object_pass_bytes(width: int, height: int, samples: int, precision: str, n_vertices: int, n_triangles: int, edge_fraction: float = 0.1) -> int:
    """Device bytes an object pass of a width × height frame needs (records, looks, maps, the
    sub-samples of an ``edge_fraction`` of the pixels, the mesh): for the budget check before a
    bake."""
    n = int(width) * int(height)
    rec = 64 if precision == "float32" else 72
    look = 12 if precision == "float32" else 24
    k = rays_per_side(samples)
    sub = int(n * edge_fraction) * k * k if k > 1 else 0
    return (n + sub) * (rec + look + 32) + n * 16 + SceneMesh.memory_bytes(n_vertices, n_triangles)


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
    from .io import write_data_exr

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


class ObjectPass:
    """The object pass of one resolved scene, projection and mesh (module docstring)."""

    def __init__(self, resolved: Resolved, projection: Projection, mesh: SceneMesh):
        inside = mesh.objects_inside(resolved.r_plus)
        if inside:
            raise ObjectsError(f"object {', '.join(repr(n) for n in inside)} reaches inside the horizon (r+ = {resolved.r_plus:.4g} M)")
        self.resolved = resolved
        self.projection = projection
        self.mesh = mesh
        self.variant: Variant = resolved.variant
        self.tracer = Tracer(resolved)  # its TraceParams: the same tolerance, radii and disk
        self.params = self.object_params()

    def object_params(self):
        v = self.variant
        T = v.scalar
        o = v.struct(ObjectParams)()
        _r_min, r_max = self.mesh.radii()
        self.spheres = wp.array(self.mesh.object_spheres(), dtype=wp.vec4f, device=self.variant.device)
        o.mesh = self.mesh.mesh.id
        o.spheres = self.spheres
        o.n_spheres = int(self.spheres.shape[0])
        o.r_reach = T(max(r_max * (1.0 + 1.0e-6), self.resolved.r_photon_retrograde))
        tol = PIXEL_FRACTION * self.projection.pixel_angle
        o.r_exit, o.chord_tol = T(exit_sphere_radius(self.projection.pixel_angle)), T(tol)
        o.max_sub = MAX_SUBCHORDS
        return o

    def trace(self, looks: wp.array, progress=None) -> wp.array:
        """ObjectRecords of every look (device array of vec3, (fwd, right, up))."""
        v = self.variant
        n = looks.shape[0]
        out = wp.empty(n, dtype=v.struct(ObjectRecord), device=v.device)
        kernel = object_pass_kernel[v.precision]
        inputs = lambda start: [looks, self.tracer.params, self.params, self.mesh.face_object_device, start, out]  # noqa: E731
        if not v.is_cuda and n > 32768:
            chunk = 32768
            run_on_cores(list(range(0, n, chunk)), lambda s: wp.launch(kernel, dim=min(chunk, n - s), inputs=inputs(s), device=v.device), progress)
        elif n:
            wp.launch(kernel, dim=n, inputs=inputs(0), device=v.device)
        wp.synchronize_device(v.device)
        return out

    def run(self, samples: int = 1, frame: MapFrame | None = None, progress=None) -> ObjectMaps:
        """The maps of the projection's frame: one ray per pixel, then k×k sub-samples
        (k = ⌊√samples⌋) of every pixel whose 3×3 neighbourhood holds more than one (kind,
        object). ``frame``: where the maps' points and directions go (:func:`map_frame`)."""
        t0 = time.perf_counter()
        v = self.variant
        dev = v.device
        proj = self.projection
        n = proj.width * proj.height
        looks = proj.pixel_looks(v)
        recs = self.trace(looks, progress)
        t1 = time.perf_counter()
        k = rays_per_side(samples)
        shape = ImageShape()
        shape.width, shape.height, shape.wrap = proj.width, proj.height, int(proj.wraps)
        atlas_start = wp.full(n, -1, dtype=wp.int32, device=dev)
        m = 0
        sub = wp.empty(1, dtype=v.struct(ObjectRecord), device=dev)
        if k > 1 and n:
            edge = wp.empty(n, dtype=wp.int32, device=dev)
            wp.launch(object_edge_kernel[v.precision], dim=n, inputs=[recs, shape], outputs=[edge], device=dev)
            pixels = compact(edge)
            m = int(pixels.shape[0])
            if m * k * k >= MAX_CODE:
                raise ObjectsError(f"{m} edge pixels × {k * k} sub-samples exceed the maps' {MAX_CODE} atlas texels: lower the samples")
            if m:
                sub_looks = wp.empty(m * k * k, dtype=v.vec3, device=dev)
                wp.launch(subpixel_looks_kernel[v.precision], dim=m * k * k, inputs=[proj.params(v.precision), pixels, shape, k], outputs=[sub_looks], device=dev)
                sub = self.trace(sub_looks)
                wp.launch(atlas_start_kernel, dim=m, inputs=[pixels, k * k], outputs=[atlas_start], device=dev)
        t2 = time.perf_counter()
        f = identity_frame() if frame is None else frame
        origin_map = wp.empty(n, dtype=wp.vec4f, device=dev)
        direction_map = wp.empty(n, dtype=wp.vec4f, device=dev)
        info_map = wp.empty(n, dtype=wp.vec4f, device=dev)
        wp.launch(pack_pixels_kernel[v.precision], dim=n, inputs=[recs, f, atlas_start], outputs=[origin_map, direction_map, info_map], device=dev)
        coverage = wp.empty(n, dtype=wp.float32, device=dev)
        hit = wp.empty(n, dtype=wp.float32, device=dev)
        wp.launch(coverage_kernel[v.precision], dim=n, inputs=[recs, sub, atlas_start, k], outputs=[coverage, hit], device=dev)
        n_sub = m * k * k
        aw = max(1, min(MAX_ATLAS_WIDTH, n_sub))
        ah = max(1, -(-n_sub // aw))
        atlas_o = wp.zeros(aw * ah, dtype=wp.vec4f, device=dev)
        atlas_d = wp.zeros(aw * ah, dtype=wp.vec4f, device=dev)
        if n_sub:
            wp.launch(pack_atlas_kernel[v.precision], dim=n_sub, inputs=[sub, f], outputs=[atlas_o, atlas_d], device=dev)
        counts = wp.zeros(4, dtype=wp.int64, device=dev)
        worst = wp.zeros(1, dtype=wp.float32, device=dev)
        wp.launch(stats_kernel[v.precision], dim=n, inputs=[recs], outputs=[counts, worst], device=dev)
        c = counts.numpy()
        h, w = proj.height, proj.width
        stats = {
            "pixels": n, "edge_pixels": m, "rays_per_side": k, "sub_rays": n_sub, "hit_pixels": int(c[0]), "exit_pixels": int(c[1]),
            "mean_steps": float(c[2]) / max(n, 1), "mean_chords": float(c[3]) / max(n, 1), "max_sagitta_ratio": float(worst.numpy()[0]),
            "trace_ms": 1e3 * (t1 - t0), "edges_ms": 1e3 * (t2 - t1),
        }  # fmt: skip
        info = info_map.numpy().reshape(h, w, 4)
        maps = ObjectMaps(
            origin=origin_map.numpy().reshape(h, w, 4), direction=direction_map.numpy().reshape(h, w, 4), info=info,
            atlas_origin=atlas_o.numpy().reshape(ah, aw, 4), atlas_direction=atlas_d.numpy().reshape(ah, aw, 4),
            coverage=coverage.numpy().reshape(h, w), hit=hit.numpy().reshape(h, w), k=k, stats=stats,
            centre_kind=info[..., 2].astype(np.int32),
        )  # fmt: skip
        stats["total_ms"] = 1e3 * (time.perf_counter() - t0)
        return maps


def trace_objects(scene, settings, mesh: SceneMesh, frame: MapFrame | None = None, progress=None) -> ObjectMaps:
    """The object pass of ``scene`` seen with ``settings`` (validated here; its ``samples`` set the
    edge sub-samples) against ``mesh`` (on the settings' device). Raises ValidationError,
    VariantError or :class:`ObjectsError`."""
    from .pipeline import resolve_render

    res = resolve_render(scene, settings)
    if mesh.device != res.variant.device:
        raise ValueError(f"the scene mesh lives on {mesh.device}, the pass runs on {res.variant.device}")
    return ObjectPass(res, Projection.of(settings), mesh).run(settings.samples, frame, progress)


def exit_sphere_radius(pixel_angle: float) -> float:
    """The radius (units of M) beyond which every ray's remaining bending is below a tenth of
    ``pixel_angle``: 2M(1 − cos χ)/(r sin χ) ≤ 2M/r for outgoing rays (module docstring)."""
    return 2.0 / (PIXEL_FRACTION * float(pixel_angle))


__all__ = [
    "EXIT", "HIT", "KIND_NAMES", "NONE", "ObjectMaps", "ObjectPass", "ObjectRecord", "ObjectsError", "SceneMesh",
    "MAP_NAMES", "exit_sphere_radius", "map_frame", "map_images", "object_pass_bytes", "trace_objects", "write_maps",
]  # fmt: skip
