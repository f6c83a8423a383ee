"""The object pass's kernels and host class: geodesics integrated with the tracer's steps, each
step's chord tested against the mesh (the package docstring: kernels/objects/__init__.py)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import warp as wp

from ..antialias import ImageShape, compact, neighbour, rays_per_side, subpixel_looks_kernel
from ..geodesic import (
    DISK,
    ESCAPED,
    GROW_MAX,
    HORIZON,
    SAFETY,
    SHRINK_MIN,
    UNRESOLVED,
    camera_ray,
    error_ratio,
    geodesic_rhs,
    land_on_equator,
    reflect_pole,
    rkck_step,
)
from ..projection import Projection
from ..resolved import Resolved
from ..tracer import TraceParams, Tracer, run_on_cores
from ..variant import MODULE_OPTIONS, Variant, precision_kernel
from .maps import MapFrame, ObjectMaps, coverage_kernel, identity_frame, pack_atlas_kernel, pack_pixels_kernel
from .mesh import SceneMesh
from .record import (
    BACKOFF, EXIT, HIT, MAX_ATLAS_WIDTH, MAX_CODE, MAX_SUBCHORDS, NONE, ORIGIN_ULPS, PIXEL_FRACTION, ObjectParams,
    ObjectRecord, ObjectsError,
)  # fmt: skip

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)


@wp.func
def flat_point(y: Any, zs: Any):
    """Cartesian point of Boyer–Lindquist (r, θ, φ) drawn as flat spherical coordinates
    (kernels/objects/__init__.py); ``zs`` = −1 mirrors z (a southern camera's northern image)."""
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
        # The chord test (kernels/objects/__init__.py).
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
    k = recs[i].kind
    ob = recs[i].obj
    mixed = int(0)
    for q in range(9):
        n = neighbour(shape, i, q)
        if n >= 0:
            if recs[n].kind != k or recs[n].obj != ob:
                mixed = 1
    edge[i] = mixed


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


class ObjectPass:
    """The object pass of one resolved scene, projection and mesh (kernels/objects/__init__.py)."""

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
    from ..pipeline import resolve_render

    res = resolve_render(scene, settings)
    if mesh.device != res.variant.device:
        raise ValueError(f"the scene mesh lives on {mesh.device}, the pass runs on {res.variant.device}")
    return ObjectPass(res, Projection.of(settings, res.scene.camera.velocity), mesh).run(settings.samples, frame, progress)


def exit_sphere_radius(pixel_angle: float) -> float:
    """The radius (units of M) beyond which every ray's remaining bending is below a tenth of
    ``pixel_angle``: 2M(1 − cos χ)/(r sin χ) ≤ 2M/r for outgoing rays (kernels/objects/__init__.py)."""
    return 2.0 / (PIXEL_FRACTION * float(pixel_angle))


__all__ = ["ObjectPass", "exit_sphere_radius", "object_edge_kernel", "object_pass_kernel", "trace_objects"]
