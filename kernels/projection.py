"""Camera projections: pixel → look direction in the camera's ZAMO frame (forward, right, up).

Every projection maps continuous pixel coordinates (x, y) — (i + ½, j + ½) is the centre of
pixel (i, j), j = 0 the top row; grid corners sit at integers — so the adaptive grid samples
exactly the directions of the per-pixel renderer. An image may carry a ``margin`` of m extra
pixels on every side (motion blur, overscan): the frame is then the central
(W − 2m) × (H − 2m) pixels, x_f = x − m, y_f = y − m, and the formulas below use the frame's
W_f, H_f; pixels in the margin continue the projection outwards.

Equirectangular (360°; no margin): u = x/W, v = y/H, azimuth ψ = 2π(u − ½) (positive to the
right), polar angle ϑ = πv (0 = up); N = sinϑ cosψ·forward + sinϑ sinψ·right + cosϑ·up; the
image centre looks at the hole.

Perspective (``pinhole``), as Blender's camera (``BKE_camera_params_compute_viewplane``): the
field of view ``fov`` spans the fitted axis (sensor fit AUTO: the larger of the frame's width
W_f and height H_f·c, c = 1/pixel aspect = the height of a pixel over its width; HORIZONTAL,
VERTICAL). With t = the half-width tangent (tan(fov/2), or its horizontal equivalent
tan(fov/2)·W_f/(H_f·c) for a vertical fit) the pixel looks along forward + p_x·right + p_y·up,
p_x = (2x_f/W_f − 1)·t + s_x, p_y = (1 − 2y_f/H_f)·t·H_f·c/W_f + s_y, with the lens shift
s = shift·2·tan(fov/2) (Blender's shift is a fraction of the fitted sensor dimension). A lens of
focal length f (mm) on a sensor of width/height (mm) is fov = 2 atan(sensor/2f), the sensor
being the height for a VERTICAL fit and the width otherwise (Blender's ``BKE_camera_sensor_size``).

Fisheye, as Cycles' panoramic camera (``fisheye_to_direction``, ``fisheye_equisolid_to_direction``
in ``kernel/camera/projection.h``): the frame spans u = x_f/W_f + shift_x, v = 1 − y_f/H_f + shift_y
over [0, 1]² (v up). Equidistant: d = (2(u − ½), 2(v − ½)), the angle from forward is
θ = |d|·fov/2 (the fov spans the frame's width and its height). Equisolid: d = ((u − ½)·w_s,
(v − ½)·h_s) on the sensor (mm; w_s, h_s the sensor fitted to the frame's aspect as Cycles'
``blender_camera_sync`` does), θ = 2 asin(|d|/2f). Both look along
cosθ·forward + sinθ (d/|d|)·(right, up). Cycles traces no ray beyond the fisheye circle (|d| > 1,
|d| > 2f sin(fov/4)); there the formulas are continued (θ grows on; the equisolid argument is
clamped at 1) so every pixel has a finite direction.

Orthographic (``orthographic``), as Blender's orthographic camera: every ray looks along forward,
from its own origin on the view plane through the camera; the pixel's plane offset along the
camera's right and up is the pinhole's p_x, p_y with the plane's half extent ``ortho_scale``/2 (M,
across the fitted axis) in the tangent's place (Blender's shift is a fraction of the Orthographic
Scale). The plane and the parallel lines are those of Blender's space, the Boyer–Lindquist
coordinates read as spherical ones (the add-on's placement of every object, kerr_addon/bridge.py):
:meth:`Projection.orthographic_rays` gives each ray its origin (r, θ, φ) and its direction in the
origin's ZAMO frame, traced per pixel (``render_pixels(rays=...)``, as kernels/stereo.py's ODS
eyes; the shading's camera redshift stays the camera's: a plane from r to r + Δr shifts g by
O(M Δr/r²), 0.6 % from 50 to 70 M). No adaptive grid and no edge supersampling: each ray has its
own origin.

The camera's orientation in its ZAMO frame (``look``: a rotation R, rows in (forward, right,
up); :func:`look_matrix` builds it from yaw, pitch, roll) turns every look direction: N ← R·N,
the columns of R being the camera's own forward, right and up. The host :class:`Projection` owns
the parameters; kernels get them as a :data:`ProjectionParams` struct.

A moving camera (``velocity``: β relative to its ZAMO, kernels/motion.py) forms its image in its
own rest frame: the look N_c above (orientation applied) is the camera frame's, and the ray is
traced along the ZAMO frame's N_F = :func:`boost_look` (N_c), the relativistic aberration
([JvTFT15] App. A.1; docs/MOTION.md): with b = βB in (forward, right, up) and the photon's
n = −N, n_F = (n_c + (γ − 1)(n_c·B)B + γβB)/(γ(1 + β n_c·B)). A photon seen along N_c has the
energy ratio E_c/E_F = 1/(γ(1 − b·N_c)) (:func:`observer_doppler`), the factor the shading gives
every redshift. This module is the one place pixel looks are made: :func:`look_direction` (every
projection, the grid's lattice, the edge supersampling) and :func:`boost_look` (the stereo ODS
eyes, kernels/stereo.py) apply the boost; at rest (``boost`` = 0) nothing of it runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import warp as wp

from .enums import Projection as ProjectionKind
from .enums import SensorFit, warp_constants
from .motion import boost_frame, check_velocity, zamo_displacement
from .variant import MODULE_OPTIONS, TYPES, ScalarTypes, Variant, precision_kernel, precision_struct

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)

EQUIRECT, PINHOLE, FISHEYE_EQUIDISTANT, FISHEYE_EQUISOLID, ORTHOGRAPHIC = warp_constants(ProjectionKind)

IDENTITY = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
ORTHONORMAL_TOLERANCE = 1.0e-6  # |RᵀR − I| and |det R − 1| a look matrix may have (float32 input)


@precision_struct
def ProjectionParams(t: ScalarTypes):
    class ProjectionParams:
        kind: int  # kernels.enums.Projection
        width: t.scalar  # image size in pixels, margins included
        height: t.scalar
        tan_half_fov: t.scalar  # pinhole: tangent of half the frame's width (after the sensor fit)
        margin: t.scalar  # pixels outside the frame on every side
        frame_w: t.scalar  # the frame's width W_f (pixels)
        frame_h: t.scalar  # pinhole: H_f·c, the frame's height in pixel widths; fisheye: H_f
        extent_x: t.scalar  # fisheye: the frame's extent in θ units (equidistant: fov; equisolid: w_s/f)
        extent_y: t.scalar
        shift_x: t.scalar  # lens shift in the plane's units (pinhole: tangents; fisheye: θ units)
        shift_y: t.scalar
        rotate: int  # ≠ 0: turn look directions by the rows below
        rot_f: t.vec3  # rows of R: N ← (rot_f·N, rot_r·N, rot_u·N)
        rot_r: t.vec3
        rot_u: t.vec3
        boost: int  # ≠ 0: a moving camera, looks boosted into the ZAMO frame (module docstring)
        beta: t.vec3  # b = βB in (forward, right, up)
        gamma: t.scalar  # γ = 1/√(1 − β²)
        gamma_k: t.scalar  # (γ − 1)/β² = γ²/(γ + 1)

    return ProjectionParams


@wp.func
def fisheye_direction(proj: Any, px: Any, py: Any):
    """Unit direction (forward, right, up) of the fisheye plane point (px, py) (θ units)."""
    zero = type(px)(0.0)
    rho = wp.sqrt(px * px + py * py)
    theta = rho
    if proj.kind == FISHEYE_EQUISOLID:
        theta = type(px)(2.0) * wp.asin(wp.min(type(px)(0.5) * rho, type(px)(1.0)))
    if rho == zero:
        return wp.vector(type(px)(1.0), zero, zero)
    s = wp.sin(theta) / rho
    return wp.vector(wp.cos(theta), s * px, s * py)


@wp.func
def camera_direction(proj: Any, x: Any, y: Any):
    """Look direction at continuous pixel position (x, y) before the camera's rotation
    (module docstring); unit length."""
    one = type(x)(1.0)
    two = type(x)(2.0)
    half = type(x)(0.5)
    width = proj.width
    height = proj.height
    if proj.kind == ORTHOGRAPHIC:
        return wp.vector(one, type(x)(0.0), type(x)(0.0))  # every ray along forward, from its own origin
    if proj.kind == EQUIRECT:
        psi = two * type(x)(wp.pi) * (x / width - half)
        vartheta = type(x)(wp.pi) * (y / height)
        st = wp.sin(vartheta)
        return wp.vector(st * wp.cos(psi), st * wp.sin(psi), wp.cos(vartheta))
    m = proj.margin
    xf = x - m
    yf = y - m
    wf = proj.frame_w
    hf = height - two * m
    if proj.kind == PINHOLE:
        px = (two * xf / wf - one) * proj.tan_half_fov + proj.shift_x
        py = (one - two * yf / hf) * proj.tan_half_fov * proj.frame_h / wf + proj.shift_y
        return wp.normalize(wp.vector(one, px, py))
    px = (xf / wf - half) * proj.extent_x + proj.shift_x
    py = (half - yf / hf) * proj.extent_y + proj.shift_y
    return fisheye_direction(proj, px, py)


@wp.func
def rotate_look(rot_f: Any, rot_r: Any, rot_u: Any, n: Any):
    """R·n for the rotation R of rows ``rot_f``, ``rot_r``, ``rot_u`` (the camera's orientation)."""
    return wp.vector(wp.dot(rot_f, n), wp.dot(rot_r, n), wp.dot(rot_u, n))


@wp.func
def boost_look(beta: Any, gamma: Any, gamma_k: Any, n: Any):
    """The ZAMO frame's unit look N_F of the camera frame's look ``n`` = N_c of a camera moving
    with b = ``beta`` (γ, (γ − 1)/β²): N_F = (N_c + k(N_c·b)b − γb)/(γ(1 − N_c·b)), the
    aberration of [JvTFT15] App. A.1 for N = −n (module docstring); renormalised."""
    nb = wp.dot(n, beta)
    one = type(gamma)(1.0)
    nf = (n + (gamma_k * nb) * beta - gamma * beta) / (gamma * (one - nb))
    return wp.normalize(nf)


@wp.func
def observer_doppler(beta: Any, gamma: Any, n: Any):
    """E_c/E_F = 1/(γ(1 − b·N_c)) of a photon the camera (moving with b = ``beta``) sees along
    its own frame's look ``n`` = N_c: the factor a moving observer gives the redshift
    g = p·u_obs/p·u_em of everything it sees ([JvTFT15] App. A.1; > 1 towards the motion)."""
    return type(gamma)(1.0) / (gamma * (type(gamma)(1.0) - wp.dot(n, beta)))


@wp.func
def camera_look(proj: Any, x: Any, y: Any):
    """Unit look direction (forward, right, up) of the camera's own frame at continuous pixel
    position (x, y), its orientation applied: the ZAMO frame's at rest (module docstring)."""
    n = camera_direction(proj, x, y)
    if proj.rotate != 0:
        return rotate_look(proj.rot_f, proj.rot_r, proj.rot_u, n)
    return n


@wp.func
def boosted(proj: Any, n: Any):
    """The ZAMO frame's look of the camera frame's look ``n`` (:func:`boost_look` for a moving
    camera, ``n`` itself at rest)."""
    if proj.boost != 0:
        return boost_look(proj.beta, proj.gamma, proj.gamma_k, n)
    return n


@wp.func
def look_direction(proj: Any, x: Any, y: Any):
    """Unit look direction (forward, right, up) of the ZAMO frame at continuous pixel position
    (x, y): (x, y) = (i + ½, j + ½) is the centre of pixel (i, j); (0, 0) its top-left corner.
    A moving camera's look is boosted (module docstring)."""
    return boosted(proj, camera_look(proj, x, y))


@wp.func
def pixel_doppler(proj: Any, x: Any, y: Any):
    """E_c/E_F of what the camera sees at continuous pixel position (x, y) (:func:`observer_doppler`
    of its own frame's look); 1 at rest."""
    if proj.boost == 0:
        return type(proj.gamma)(1.0)
    return observer_doppler(proj.beta, proj.gamma, camera_look(proj, x, y))


@precision_kernel(lambda t: {"proj": ProjectionParams[t.name], "looks": wp.array(dtype=t.vec3)})
def pixel_looks_kernel(proj: Any, width: int, looks: wp.array(dtype=Any)):
    """Look direction through the centre of every pixel, row-major (j·W + i)."""
    tid = wp.tid()
    half = type(proj.width)(0.5)
    x = type(proj.width)(float(tid % width)) + half
    y = type(proj.width)(float(tid // width)) + half
    looks[tid] = look_direction(proj, x, y)


@precision_kernel(lambda t: {"proj": ProjectionParams[t.name], "xy": wp.array(dtype=t.vec2), "looks": wp.array(dtype=t.vec3)})
def looks_at_kernel(proj: Any, xy: wp.array(dtype=Any), looks: wp.array(dtype=Any)):
    """Look direction at each continuous pixel position ``xy[i]``."""
    i = wp.tid()
    looks[i] = look_direction(proj, xy[i][0], xy[i][1])


@precision_kernel(lambda t: {"proj": ProjectionParams[t.name]})
def pixel_doppler_kernel(proj: Any, width: int, doppler: wp.array(dtype=wp.float32)):
    """E_c/E_F of every pixel centre, row-major (j·W + i)."""
    tid = wp.tid()
    half = type(proj.width)(0.5)
    x = type(proj.width)(float(tid % width)) + half
    y = type(proj.width)(float(tid // width)) + half
    doppler[tid] = wp.float32(pixel_doppler(proj, x, y))


def look_matrix(yaw_deg: float = 0.0, pitch_deg: float = 0.0, roll_deg: float = 0.0) -> tuple[float, ...]:
    """The rotation (rows in forward, right, up; 9 numbers, row-major) of a camera turned by
    ``yaw`` about up (positive: towards the right), then ``pitch`` about its right axis
    (positive: towards up), then ``roll`` about its forward axis (positive: its right axis tilts
    towards up). Degrees. R = R_up(yaw)·R_right(pitch)·R_forward(roll); columns = the camera's
    forward, right, up."""
    y, p, r = (math.radians(float(v)) for v in (yaw_deg, pitch_deg, roll_deg))
    cy, sy, cp, sp, cr, sr = math.cos(y), math.sin(y), math.cos(p), math.sin(p), math.cos(r), math.sin(r)
    yaw = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])  # forward → cos·f + sin·r
    pitch = np.array([[cp, 0.0, -sp], [0.0, 1.0, 0.0], [sp, 0.0, cp]])  # forward → cos·f + sin·u
    roll = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])  # right → cos·r + sin·u
    return tuple(float(v) for v in (yaw @ pitch @ roll).ravel())


def check_look(look) -> tuple[float, ...] | None:
    """``look`` as 9 floats (row-major rotation) or None; ValueError unless it is a rotation."""
    if look is None:
        return None
    m = np.asarray(look, dtype=np.float64).reshape(-1)
    if m.size != 9 or not np.all(np.isfinite(m)):
        raise ValueError(f"look must be 9 finite numbers (a 3x3 rotation, row-major), got {look!r}")
    r = m.reshape(3, 3)
    if np.abs(r.T @ r - np.eye(3)).max() > ORTHONORMAL_TOLERANCE or abs(np.linalg.det(r) - 1.0) > ORTHONORMAL_TOLERANCE:
        raise ValueError("look must be a rotation (orthonormal rows, determinant +1)")
    return tuple(float(v) for v in m)


def fov_of_lens(lens_mm: float, sensor_mm: float) -> float:
    """Field of view (degrees) of a lens of focal length ``lens_mm`` across ``sensor_mm``."""
    return math.degrees(2.0 * math.atan(0.5 * float(sensor_mm) / float(lens_mm)))


@dataclass(frozen=True)
class Projection:
    """A camera's projection (module docstring): kind, image size in pixels (margins included),
    field of view or lens, sensor, sensor fit, shift, pixel aspect, margin and orientation."""

    kind: ProjectionKind
    width: int
    height: int
    fov_deg: float = 60.0  # pinhole: across the fitted axis (lens None); fisheye-equidistant: the fisheye's fov
    lens_mm: float | None = None  # pinhole, fisheye-equisolid: focal length (None: from fov_deg)
    sensor_width_mm: float = 36.0
    sensor_height_mm: float = 24.0
    sensor_fit: SensorFit = SensorFit.HORIZONTAL
    shift_x: float = 0.0  # fractions of the fitted sensor (pinhole) or of the frame (fisheye)
    shift_y: float = 0.0
    pixel_aspect: float = 1.0  # a pixel's width over its height (Blender: aspect x / aspect y)
    margin: int = 0  # extra pixels on every side of the frame (not equirect)
    look: tuple[float, ...] | None = None  # 3x3 rotation, row-major (None: the identity)
    velocity: tuple[float, float, float] | None = None  # the camera's β (e_r, e_θ, e_φ); None: at rest
    ortho_scale: float | None = None  # orthographic: the view plane's extent across the fitted axis (M)

    @classmethod
    def of(cls, settings, velocity=None) -> Projection:
        """The projection of :class:`~kernels.scene.RenderSettings` (validated) for a camera of
        ``velocity`` (``Camera.velocity``, checked; None or zeros: at rest, the ZAMO's own looks).
        Every projection of a scene's camera passes the camera's velocity."""
        return cls(
            ProjectionKind.parse(settings.projection), int(settings.width), int(settings.height), float(settings.fov_deg),
            None if settings.lens_mm is None else float(settings.lens_mm), float(settings.sensor_width_mm),
            float(settings.sensor_height_mm), SensorFit.parse(settings.sensor_fit), float(settings.shift_x),
            float(settings.shift_y), float(settings.pixel_aspect), int(settings.margin), check_look(settings.look),
            check_velocity(velocity), None if getattr(settings, "ortho_scale", None) is None else float(settings.ortho_scale),
        )  # fmt: skip

    @property
    def moving(self) -> bool:
        """The camera moves relative to its ZAMO: looks are boosted (module docstring)."""
        return check_velocity(self.velocity) is not None

    def at_rest(self) -> Projection:
        """This projection for the camera at rest (its own frame's looks, unboosted)."""
        return replace(self, velocity=None)

    @property
    def wraps(self) -> bool:
        """Column W is column 0 (the 360° image)."""
        return self.kind == ProjectionKind.EQUIRECT

    @property
    def frame_size(self) -> tuple[int, int]:
        """(W_f, H_f): the frame inside the margins."""
        return self.width - 2 * self.margin, self.height - 2 * self.margin

    @property
    def ycor(self) -> float:
        """c: a pixel's height over its width (Blender's ``ycor``)."""
        return 1.0 / self.pixel_aspect

    @property
    def horizontal_fit(self) -> bool:
        """The fov / sensor spans the frame's width (AUTO: when the width is at least the height,
        as Blender's ``BKE_camera_sensor_fit``)."""
        if self.sensor_fit == SensorFit.AUTO:
            w, h = self.frame_size
            return w >= h * self.ycor
        return self.sensor_fit == SensorFit.HORIZONTAL

    @property
    def fit_tan_half(self) -> float:
        """Pinhole: tangent of half the field of view across the fitted axis; orthographic: half
        the view plane's extent there (M), which plays the tangent's part in every formula."""
        if self.kind == ProjectionKind.ORTHOGRAPHIC:
            return 0.5 * float(self.ortho_scale)
        if self.lens_mm is not None:
            sensor = self.sensor_width_mm if self.sensor_fit != SensorFit.VERTICAL else self.sensor_height_mm
            return 0.5 * sensor / self.lens_mm
        return math.tan(math.radians(self.fov_deg) / 2.0)

    @property
    def tan_half_fov(self) -> float:
        """Pinhole: tangent of half the frame's width."""
        t = self.fit_tan_half
        if self.horizontal_fit:
            return t
        w, h = self.frame_size
        return t * w / (h * self.ycor)

    def fisheye_extent(self) -> tuple[float, float]:
        """Fisheye: the frame's (width, height) in the plane's θ units (module docstring)."""
        if self.kind == ProjectionKind.FISHEYE_EQUIDISTANT:
            fov = math.radians(self.fov_deg)
            return fov, fov
        w, h = self.frame_size
        xr, yr = w * self.pixel_aspect, float(h)  # the frame's width and height in pixel heights
        horizontal = (xr > yr) if self.sensor_fit == SensorFit.AUTO else self.sensor_fit == SensorFit.HORIZONTAL
        # Cycles' blender_camera_sync: AUTO fits the width when strictly wider, with the sensor width
        sensor = self.sensor_height_mm if self.sensor_fit == SensorFit.VERTICAL else self.sensor_width_mm
        lens = self.lens_mm
        if lens is None:  # the fisheye circle (r = 2f sin(fov/4)) spans the fitted sensor
            lens = sensor / (4.0 * math.sin(math.radians(self.fov_deg) / 4.0))
        if horizontal:
            return sensor / lens, sensor * yr / xr / lens
        return sensor * xr / yr / lens, sensor / lens

    def plane_shift(self) -> tuple[float, float]:
        """The lens shift in the plane's units (module docstring)."""
        if self.kind in (ProjectionKind.PINHOLE, ProjectionKind.ORTHOGRAPHIC):
            s = 2.0 * self.fit_tan_half
            return self.shift_x * s, self.shift_y * s
        if self.kind == ProjectionKind.EQUIRECT:
            return 0.0, 0.0
        ex, ey = self.fisheye_extent()
        return self.shift_x * ex, self.shift_y * ey

    @property
    def pixel_angle(self) -> float:
        """The smallest angle a pixel spans at the image centre (radians): π/H for 360° images,
        its tangent extent 2t/W_f (× c vertically) for a pinhole, the fisheye's θ per pixel."""
        if self.kind == ProjectionKind.EQUIRECT:
            return math.pi / self.height
        if self.kind == ProjectionKind.ORTHOGRAPHIC:
            raise ValueError("an orthographic pixel is a length, not an angle: Projection.plane_pixel (M)")
        w, h = self.frame_size
        if self.kind == ProjectionKind.PINHOLE:
            a = 2.0 * self.tan_half_fov / w
            return a if self.ycor >= 1.0 else a * self.ycor
        ex, ey = self.fisheye_extent()
        return min(ex / w, ey / h)

    @property
    def plane_pixel(self) -> float:
        """Orthographic: the smaller side of a pixel on the view plane (M)."""
        w, _h = self.frame_size
        a = 2.0 * self.tan_half_fov / w
        return a if self.ycor >= 1.0 else a * self.ycor

    def plane_points(self) -> np.ndarray:
        """Orthographic: (H·W, 2) offsets (right, up) in M on the view plane of every pixel centre,
        row-major: Blender's orthographic view plane (``BKE_camera_params_compute_viewplane``: the
        Orthographic Scale spans the fitted axis, the shift is a fraction of it), the pinhole's
        p_x, p_y of the module docstring with the plane's half extent for the tangent."""
        w, h = self.frame_size
        t = self.tan_half_fov
        sx, sy = self.plane_shift()
        x = np.arange(self.width, dtype=np.float64) + 0.5 - self.margin
        y = np.arange(self.height, dtype=np.float64) + 0.5 - self.margin
        px = (2.0 * x / w - 1.0) * t + sx
        py = (1.0 - 2.0 * y / h) * t * (h * self.ycor) / w + sy
        gx, gy = np.meshgrid(px, py)
        return np.stack([gx.ravel(), gy.ravel()], -1)

    def orthographic_rays(self, camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Orthographic: per pixel (the camera frame's look, its origin (r, θ, φ), the rotation
        into the origin's ZAMO frame), host float64, for :func:`device_rays`. Each ray starts on
        the view plane through the camera, at its plane offset along the camera's right and up,
        and runs along the camera's forward, parallel: a plane and parallel lines of Blender's
        space, whose coordinates are the Boyer–Lindquist ones read as spherical (kerr_addon/bridge.py
        places every object so), the direction carried to each origin through that flat frame
        (:func:`carried_look`). A moving camera's plane is its rest frame's: the ZAMO measures the
        offsets as kernels/motion.zamo_displacement says, and each origin moves with the camera's
        velocity carried likewise (the boost of :func:`device_rays`)."""
        look = np.asarray(IDENTITY if self.look is None else self.look, np.float64).reshape(3, 3)
        plane = self.plane_points()
        d = plane[:, :1] * look[:, 1] + plane[:, 1:] * look[:, 2]  # camera right, up in the ZAMO's (forward, right, up)
        d = zamo_displacement(self.velocity, d)
        st, ct, sp, cp = math.sin(camera.theta), math.cos(camera.theta), math.sin(camera.phi), math.cos(camera.phi)
        at = float(camera.r) * np.array([st * cp, st * sp, ct])
        pos = at + d @ frame_axes(camera.theta, camera.phi).T
        r = np.linalg.norm(pos, axis=-1)
        theta = np.arccos(np.clip(pos[:, 2] / r, -1.0, 1.0))
        phi = np.arctan2(pos[:, 1], pos[:, 0])
        rot = carried_look(camera, theta, phi, np.eye(3))
        dirs = np.broadcast_to(look[:, 0], plane.shape[:1] + (3,))
        return np.ascontiguousarray(dirs), np.stack([r, theta, phi], -1), rot

    def params(self, precision: str):
        """The :data:`ProjectionParams` of this projection in ``precision``."""
        t = TYPES[precision]
        T = t.scalar
        p = ProjectionParams[precision]()
        p.kind = int(self.kind)
        p.width, p.height, p.tan_half_fov = T(self.width), T(self.height), T(self.tan_half_fov)
        w, h = self.frame_size
        p.margin, p.frame_w = T(self.margin), T(w)
        if self.kind in (ProjectionKind.PINHOLE, ProjectionKind.ORTHOGRAPHIC):
            p.frame_h = T(h * self.ycor)
            p.extent_x = p.extent_y = T(0.0)
        else:
            ex, ey = self.fisheye_extent() if self.kind != ProjectionKind.EQUIRECT else (0.0, 0.0)
            p.frame_h, p.extent_x, p.extent_y = T(h), T(ex), T(ey)
        sx, sy = self.plane_shift()
        p.shift_x, p.shift_y = T(sx), T(sy)
        look = IDENTITY if self.look is None else self.look
        p.rotate = int(self.look is not None and tuple(look) != IDENTITY)
        p.rot_f, p.rot_r, p.rot_u = (t.vec3(*look[3 * k : 3 * k + 3]) for k in range(3))
        set_boost(p, self.velocity, precision)
        return p

    def pixel_looks(self, variant: Variant) -> wp.array:
        """Device array of look directions through every pixel centre, row-major."""
        n = self.width * self.height
        looks = wp.empty(n, dtype=variant.vec3, device=variant.device)
        wp.launch(pixel_looks_kernel[variant.precision], dim=n, inputs=[self.params(variant.precision), self.width], outputs=[looks], device=variant.device)
        return looks

    def pixel_doppler(self, variant: Variant) -> wp.array | None:
        """Device array (float32) of E_c/E_F through every pixel centre, row-major; None at rest."""
        if not self.moving:
            return None
        n = self.width * self.height
        doppler = wp.empty(n, dtype=wp.float32, device=variant.device)
        wp.launch(pixel_doppler_kernel[variant.precision], dim=n, inputs=[self.params(variant.precision), self.width], outputs=[doppler], device=variant.device)
        return doppler

    def looks_at(self, xy: np.ndarray, variant: Variant) -> np.ndarray:
        """Host (N, 3) look directions at continuous pixel positions ``xy`` (N, 2)."""
        xy = np.ascontiguousarray(xy, dtype=np.dtype(variant.precision)).reshape(-1, 2)
        pts = wp.array(xy, dtype=variant.vec2, device=variant.device)
        looks = wp.empty(len(xy), dtype=variant.vec3, device=variant.device)
        wp.launch(looks_at_kernel[variant.precision], dim=len(xy), inputs=[self.params(variant.precision), pts], outputs=[looks], device=variant.device)
        return looks.numpy()


def frame_axes(theta, phi) -> np.ndarray:
    """(..., 3, 3): columns the ZAMO axes (forward, right, up) = (−e_r, e_φ, −e_θ) as flat
    Cartesian vectors at (θ, φ) (the Boyer–Lindquist coordinates read as spherical ones: the
    local Cartesian frame of kernels/stereo.py and of Blender's scene, kerr_addon/bridge.py)."""
    st, ct, sp, cp = np.sin(theta), np.cos(theta), np.sin(phi), np.cos(phi)
    z = np.zeros_like(st)
    fwd = -np.stack([st * cp, st * sp, ct], -1)
    right = np.stack([-sp, cp, z], -1)
    up = -np.stack([ct * cp, ct * sp, -st], -1)
    return np.stack([fwd, right, up], -1)



def carried_look(camera, theta, phi, look: np.ndarray) -> np.ndarray:
    """The orientation(s) (..., 3, 3) at (θ, φ) that point where ``look`` (3, 3) points at the
    camera: Q·R with Q = F_eyeᵀ F_cam (frame_axes)."""
    q = np.swapaxes(frame_axes(theta, phi), -1, -2) @ frame_axes(camera.theta, camera.phi)
    return q @ look



@precision_kernel(lambda t: {
    "dirs": wp.array(dtype=t.vec3), "rot": wp.array(dtype=wp.types.matrix(shape=(3, 3), dtype=t.scalar)),
    "proj": ProjectionParams[t.name], "looks": wp.array(dtype=t.vec3),
})  # fmt: skip
def eye_looks_kernel(
    dirs: wp.array(dtype=Any), rot: wp.array(dtype=Any), proj: Any, looks: wp.array(dtype=Any), doppler: wp.array(dtype=wp.float32)
):  # fmt: skip
    """looks[i] = R_i·N_F(dirs[i]): each ray's direction, boosted from the camera's frame into the
    ZAMO's for a moving camera (``proj``'s boost, kernels/projection.boosted), in its own eye's
    ZAMO frame; ``doppler[i]`` its E_c/E_F where ``doppler`` is not empty."""
    i = wp.tid()
    m = rot[i]
    n = dirs[i]
    looks[i] = rotate_look(m[0], m[1], m[2], boosted(proj, n))
    if doppler.shape[0] > 0:
        doppler[i] = wp.float32(observer_doppler(proj.beta, proj.gamma, n))


def device_rays(
    dirs: np.ndarray, origins: np.ndarray, rot: np.ndarray, variant: Variant, velocity=None
) -> tuple[wp.array, wp.array, wp.array | None]:  # fmt: skip
    """(looks, origins, E_c/E_F or None at rest) on the variant's device for
    ``Tracer.trace(looks, origins=...)`` and the shading; ``dirs`` in the frame of a camera of
    ``velocity`` (``Camera.velocity``: boosted here)."""
    dt = np.dtype(variant.precision)
    dev = variant.device
    mat = wp.types.matrix(shape=(3, 3), dtype=variant.scalar)
    d = wp.array(np.ascontiguousarray(dirs, dt), dtype=variant.vec3, device=dev)
    m = wp.array(np.ascontiguousarray(rot, dt), dtype=mat, device=dev)
    looks = wp.empty(len(dirs), dtype=variant.vec3, device=dev)
    moving = check_velocity(velocity) is not None
    doppler = wp.empty(len(dirs) if moving else 0, dtype=wp.float32, device=dev)
    proj = Projection(ProjectionKind.EQUIRECT, 1, 1, velocity=velocity).params(variant.precision)  # its boost alone
    wp.launch(eye_looks_kernel[variant.precision], dim=len(dirs), inputs=[d, m, proj], outputs=[looks, doppler], device=dev)
    return looks, wp.array(np.ascontiguousarray(origins, dt), dtype=variant.vec3, device=dev), (doppler if moving else None)



def set_boost(p, velocity, precision: str) -> None:
    """Fill the boost fields of a :data:`ProjectionParams` ``p`` of ``precision`` for a camera of
    ``velocity`` (checked; None: at rest, ``boost`` = 0)."""
    t = TYPES[precision]
    bf = boost_frame(velocity)
    if bf is None:
        p.boost, p.beta, p.gamma, p.gamma_k = 0, t.vec3(0.0, 0.0, 0.0), t.scalar(1.0), t.scalar(0.5)
        return
    b, gamma, k = bf
    p.boost, p.beta, p.gamma, p.gamma_k = 1, t.vec3(*b), t.scalar(gamma), t.scalar(k)


def pixel_looks(variant: Variant, settings) -> wp.array:
    """Device array of look directions through every pixel centre of ``settings``' image."""
    return Projection.of(settings).pixel_looks(variant)


__all__ = [
    "EQUIRECT",
    "ORTHOGRAPHIC",
    "carried_look",
    "device_rays",
    "eye_looks_kernel",
    "frame_axes",
    "FISHEYE_EQUIDISTANT",
    "FISHEYE_EQUISOLID",
    "PINHOLE",
    "Projection",
    "ProjectionParams",
    "boost_look",
    "boosted",
    "camera_look",
    "check_look",
    "fov_of_lens",
    "look_direction",
    "look_matrix",
    "observer_doppler",
    "pixel_doppler",
    "pixel_looks",
    "rotate_look",
    "set_boost",
]
