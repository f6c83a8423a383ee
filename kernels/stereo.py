"""Stereo pairs traced physically: each eye is a ZAMO observer at its own position.

Eyes (``eyes``, any projection): an eye sits at the proper distance ±IPD/2 (units of M; left −,
right +) along the camera's right vector, measured in the camera's ZAMO frame. Its Boyer–Lindquist
position follows from the frame's proper lengths, dr = d_r̂ √Δ/ρ, dθ = d_θ̂/ρ, dφ = d_φ̂/ϖ
(frame axes forward = −e_r, right = +e_φ, up = −e_θ), to first order in |d|/r: the second-order
error is O(|d|²/r), 10⁻⁵ M for |d| = 0.03 M at r = 50. The eye is a ZAMO there; its orientation is
the camera's carried over through the flat local Cartesian frame at the camera (the spherical
bases at the two points: the eye's axes point where the camera's do, to O(M/r · |d|/r)).
Convergence and pivot as Blender defines them (checked against its source:
``camera_stereo3d_model_matrix`` and ``camera_stereo3d_shift_x`` in
source/blender/blenkernel/intern/camera.cc, ``BKE_camera_params_compute_viewplane`` there for the
shift's units): with the ``center`` pivot each eye moves by ∓IPD/2 (left −), with pivot ``left``
/ ``right`` that eye is the camera itself (no move, turn or shift) and the other moves by the
whole IPD. ``parallel`` keeps the camera's axes. ``toe-in`` turns each moved eye about its up
axis towards the other by α = atan((IPD/2)/D) (pivot centre; the eye stays at ∓IPD/2 along the
camera's right vector); with a left/right pivot the other eye is turned by 2α and placed at IPD
along the right vector turned by α (Blender's rot·translate·rot). ``off-axis`` adds Blender's
lens shift ±fac·IPD/sensor_x·lens/D (fac ½ centre, 1 for the moved eye of a left/right pivot; the
shift is in units of the fitted sensor, so its tangent is fac·IPD/D·sensor_fit/sensor_x: exactly
zero disparity at D unless the sensor fit is vertical with sensor height ≠ width, which Blender
keeps and so do we, for the compositor lays Blender's own objects over these eyes). Blender
shifts no panoramic camera (``BKE_camera_multiview_shift_x`` returns the shift unchanged for
``CAM_PANO``): off-axis fisheyes are parallel eyes. D is in units of M (None: the camera's r, zero
disparity at the hole).

Omni-directional stereo (``ods``, 360° equirect images), Cycles' spherical stereo
(``spherical_stereo_transform`` in intern/cycles/kernel/camera/projection.h, applied after the
camera-to-world transform in kernel/camera/camera.h): the ray of look direction n (the camera's
rotation applied) starts from the eye at ∓IPD/2 along s = n × u/|·|, the horizontal direction to
the right of n about the world's up u (``Stereo.up``, components in the camera's ZAMO frame;
default its up, towards the spin axis' north; Blender passes its world +Z), faded to 0 above the
pole-merge altitudes: ×cos(½π (|asin n·u| − from)/(to − from)) between ``pole_merge_from`` and
``_to``, 0 beyond. Unless ``parallel``, the ray turns to n' = normalize(D·n − offset) so that the eyes'
rays meet at D. Every ray has its own origin and ZAMO frame (``trace_origins_kernel``); stop and
escape radii and the shading's camera redshift stay the mono camera's (the eyes' ZAMO redshift
differs by O(IPD·M/r²)).

A moving camera (``Camera.velocity``, docs/MOTION.md): the rig is at rest in the camera's frame.
Its eyes' offsets are the camera frame's; the ZAMO frame measures them as the boosted
displacement d + (γ − 1)(d·B̂)B̂ (kernels/motion.zamo_displacement; the events, simultaneous for
the camera, differ in ZAMO time, which a stationary spacetime ignores), and each eye moves with
the camera's velocity carried into its own ZAMO basis like its orientation. ODS forms every ray's
direction in the camera's frame and boosts it there (``eye_looks_kernel``, the projection's
boost); its E_c/E_F goes to the shading. Warped stereo refuses a moving camera.

Warped stereo (``warped``, pinhole, parallel or off-axis): the thesis' cheap pair from one trace
([Z23] §7.2): every pixel of the mono image moves sideways by its disparity, Eq. 7.1
d = (½ IPD/p)·z/(z_s + z), which is a flat off-axis rig's: with f the focal length in pixels and
Z the depth, the left eye's content moves by f·(IPD/2)·(1/Z − 1/D) (the right eye's by the
negative), Eq. 7.1 with ½ IPD/p = f·IPD/(2D), z_s = D and z = Z − D. The depth is the
geodesic's affine length (E = 1: the distance travelled in flat space) times the look direction's
forward component, so that the warp is exact in flat space (the thesis took the length itself).
The background is at Z = ∞ and moves by −f·(IPD/2)/D, the same formula's limit, in image space
with the same sign as the disk's far parts (the thesis' code applied the offset to the sky's φ,
with the opposite sign); the shadow's rays take the length they travelled to the horizon, so a
hole at D has about zero disparity, as the thesis chose. A see-through disk's pixels take the
depth of what lies behind it. The background's disparity is not the thesis' constant either:
a lensed image of the sky moves as the image of a thin lens at the hole's distance L does, by
J_n⁻¹ (I − A⁻¹) Δ (Δ the hole's apparent move, −(eye offset)/L; A the Jacobian of the sky
direction over the image angles, from the mono trace's neighbouring pixels; J_n the image angles
per pixel): A = I far from the hole gives the sky at infinity, A → ∞ at the photon ring gives
the hole's own disparity. On the lens' critical curves (A singular) the formula diverges; the
horizontal shift is held between infinity's and the hole's. Each row is warped forward as a 1D mesh ([Z23] §7.2 warps the grid
summary's quads): neighbours of one fate whose disparities differ by less than a pixel are joined
and resampled, nearer content wins, and the gaps a nearer surface uncovers are filled from the
farther side. Its disparity error against the physical pair is measured in docs/STEREO.md.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any, Iterable

import numpy as np
import warp as wp

from .enums import Projection as ProjectionKind
from .enums import SensorFit
from .metric import kerr_delta, kerr_rho2, zamo_frame
from .geodesic import ESCAPED, HORIZON
from .pipeline import render, render_pixels, resolve_render
from .pixel import shade
from .motion import carried_velocity, check_velocity, zamo_displacement
from .projection import IDENTITY, Projection, carried_look, device_rays, eye_looks_kernel, frame_axes  # noqa: F401 (re-exported)
from .results import RenderResult, render_metadata, to_host
from .scene import Camera, RenderSettings, Scene, ValidationError
from .session import Session
from .textures import SceneTextures
from .tracer import RayBatch, RayRecord, Tracer
from .variant import MODULE_OPTIONS, Variant, precision_kernel

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)

EYES = ("left", "right")
EYE_SIGN = {"left": -1.0, "right": 1.0}
MODES = ("off", "eyes", "ods", "warped")
FAR = wp.constant(1.0e30)  # M: the depth of the sky (Z = ∞ in the warp)
CONVERGENCE_MODES = ("off-axis", "parallel", "toe-in")  # Blender: OFFAXIS, PARALLEL, TOE
PIVOTS = ("center", "left", "right")  # Blender: CameraStereoData.pivot CENTER, LEFT, RIGHT
MIN_VARPI = 1.0e-9  # M: an eye beside a camera on the spin axis has no φ to move along


@dataclass(frozen=True)
class Stereo:
    """A stereo rig: interocular distance and convergence in units of M, pole merge in radians."""

    ipd: float = 0.0
    convergence_mode: str = "off-axis"
    convergence: float | None = None  # None: the camera's r
    pole_merge_from: float | None = None  # ODS: None, no pole merge
    pole_merge_to: float | None = None
    pivot: str = "center"  # the eye that stays at the camera ("center": neither)
    up: tuple[float, float, float] | None = None  # ODS: the world's up in the camera's ZAMO frame (None: its up)

    def check(self, camera: Camera) -> float:
        """Validate; return the convergence distance D (M)."""
        if not (math.isfinite(self.ipd) and self.ipd >= 0.0):
            raise ValidationError(f"ipd must be a non-negative number (units of M), got {self.ipd!r}")
        if self.convergence_mode not in CONVERGENCE_MODES:
            raise ValidationError(f"convergence mode must be one of {', '.join(CONVERGENCE_MODES)}, got {self.convergence_mode!r}")
        d = float(camera.r) if self.convergence is None else float(self.convergence)
        if not (math.isfinite(d) and d > 0.0):
            raise ValidationError(f"convergence distance must be positive (units of M), got {self.convergence!r}")
        if self.pivot not in PIVOTS:
            raise ValidationError(f"stereo pivot must be one of {', '.join(PIVOTS)}, got {self.pivot!r}")
        if self.up is not None and not (len(self.up) == 3 and all(math.isfinite(v) for v in self.up) and math.hypot(*self.up) > 0.0):
            raise ValidationError(f"stereo up must be a non-zero 3-vector, got {self.up!r}")
        pm = (self.pole_merge_from, self.pole_merge_to)
        if (pm[0] is None) != (pm[1] is None) or (pm[0] is not None and not 0.0 <= pm[0] < pm[1] <= 0.5 * math.pi):
            raise ValidationError(f"pole merge needs 0 <= from < to <= pi/2 (radians), got {pm}")
        return d


def displaced(camera: Camera, a: float, d) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Boyer–Lindquist (r, θ, φ) of the points at proper displacement(s) ``d`` (..., 3) in
    (forward, right, up) of the ZAMO frame at ``camera`` (module docstring, first order)."""
    f64 = wp.float64
    r, th = f64(camera.r), f64(camera.theta)
    c = math.cos(camera.theta)
    rho = math.sqrt(float(kerr_rho2(r, f64(c * c), f64(a))))
    delta = float(kerr_delta(r, f64(a)))
    sigma_over_rho = float(zamo_frame(r, th, f64(a))[2])
    varpi = sigma_over_rho * math.sin(camera.theta)
    d = np.asarray(d, np.float64)
    if varpi < MIN_VARPI and np.any(d[..., 1] != 0.0):
        raise ValidationError("stereo needs a camera off the spin axis (its right vector has no φ there)")
    dr = -d[..., 0] * math.sqrt(delta) / rho
    dth = -d[..., 2] / rho
    dph = d[..., 1] / max(varpi, MIN_VARPI)
    return camera.r + dr, camera.theta + dth, camera.phi + dph


def _look(settings: RenderSettings) -> np.ndarray:
    return np.asarray(IDENTITY if settings.look is None else settings.look, np.float64).reshape(3, 3)


def _yaw(angle: float) -> np.ndarray:
    """Rotation about up by ``angle`` (radians, positive: forward towards right), in the frame's
    components (the yaw of projection.look_matrix)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def blender_eye(stereo: Stereo, eye: str, conv: float) -> tuple[np.ndarray, float, float]:
    """(offset, turn, fac) of ``eye`` in Blender's rig (module docstring): the eye's position in
    the camera's (forward, right, up) in M, its turn about up in radians (positive: towards the
    right) and fac·sign, the factor of IPD/D in its off-axis shift (positive: frustum to the right)."""
    if stereo.pivot == eye:
        return np.zeros(3), 0.0, 0.0
    s = EYE_SIGN[eye]
    fac = 0.5 if stereo.pivot == "center" else 1.0
    if stereo.convergence_mode != "toe-in":
        return np.array([0.0, s * fac * stereo.ipd, 0.0]), 0.0, (-s * fac if stereo.convergence_mode == "off-axis" else 0.0)
    alpha = math.atan(0.5 * stereo.ipd / conv)
    if stereo.pivot == "center":
        return np.array([0.0, s * 0.5 * stereo.ipd, 0.0]), -s * alpha, 0.0
    return np.array([stereo.ipd * math.sin(alpha), s * stereo.ipd * math.cos(alpha), 0.0]), -2.0 * s * alpha, 0.0


def eye_view(scene: Scene, settings: RenderSettings, eye: str, stereo: Stereo) -> tuple[Scene, RenderSettings]:
    """The single camera of ``eye`` ("left", "right"): a scene whose camera is the eye and the
    settings with its orientation and frustum shift (module docstring). IPD 0, or the pivot eye:
    the inputs."""
    conv = stereo.check(scene.camera)
    if stereo.ipd == 0.0 or stereo.pivot == eye:
        return scene, settings
    offset, turn, fac = blender_eye(stereo, eye, conv)
    look = _look(settings)
    velocity = scene.camera.velocity
    r, th, ph = displaced(scene.camera, scene.spin, zamo_displacement(velocity, look @ offset))
    shift_x = settings.shift_x
    if turn != 0.0:
        look = look @ _yaw(turn)
    if fac != 0.0:
        if settings.projection != "pinhole":
            raise ValidationError(
                "off-axis convergence shifts a perspective lens (Blender shifts no panoramic camera: its off-axis "
                "fisheye or 360° eyes are parallel ones): use parallel or toe-in eyes, or ods for 360° images"
            )  # fmt: skip
        proj = Projection.of(settings)
        sensor = settings.sensor_height_mm if proj.sensor_fit == SensorFit.VERTICAL else settings.sensor_width_mm
        lens = sensor / (2.0 * proj.fit_tan_half)  # lens_mm, or the lens a fov-given camera has on that sensor
        shift_x += fac * stereo.ipd / settings.sensor_width_mm * lens / conv
    eye_look = carried_look(scene.camera, th, ph, look)
    q = carried_look(scene.camera, th, ph, np.eye(3))
    cam = Camera(float(r), float(th), float(ph), velocity=carried_velocity(velocity, q))
    return replace(scene, camera=cam), replace(settings, look=tuple(float(v) for v in eye_look.ravel()), shift_x=shift_x)


def ods_rays(scene: Scene, settings: RenderSettings, eye: str, stereo: Stereo, variant: Variant):
    """Per-pixel (directions n in the camera's frame, eye origins (N, 3), eye orientations
    (N, 3, 3)) of the ODS ``eye`` (module docstring), host float64 arrays. A moving camera's n
    are its own frame's (``device_rays`` boosts them); the eyes' offsets are measured in the
    ZAMO frame (kernels/motion.zamo_displacement)."""
    if settings.projection != "equirect":
        raise ValidationError(f"ods needs a 360° equirect camera, got {settings.projection!r}; use eyes")
    conv = stereo.check(scene.camera)
    n = Projection.of(settings).pixel_looks(variant).numpy().astype(np.float64)  # at rest: the camera frame's, its rotation applied
    up = np.array((0.0, 0.0, 1.0) if stereo.up is None else stereo.up, np.float64)
    up /= np.linalg.norm(up)
    side = -np.cross(n, up)  # n × u as a vector: (forward, right, up) components are a left-handed basis
    norm = np.linalg.norm(side, axis=-1, keepdims=True)
    side = np.divide(side, norm, out=np.zeros_like(side), where=norm > 0.0)  # straight up or down: no side
    offset = np.full(len(n), EYE_SIGN[eye] * 0.5 * stereo.ipd)
    if stereo.pole_merge_to is not None:
        lo, hi = stereo.pole_merge_from, stereo.pole_merge_to
        altitude = np.abs(np.arcsin(np.clip(n @ up, -1.0, 1.0)))
        fade = np.cos(0.5 * math.pi * np.clip((altitude - lo) / (hi - lo), 0.0, 1.0))
        offset = np.where(altitude > hi, 0.0, offset * fade)
    d = side * offset[:, None]  # the eye's displacement in the camera's frame
    if stereo.convergence_mode != "parallel":
        turned = conv * n - d
        n = turned / np.linalg.norm(turned, axis=-1, keepdims=True)
    r, th, ph = displaced(scene.camera, scene.spin, zamo_displacement(scene.camera.velocity, d))
    rot = carried_look(scene.camera, th, ph, np.eye(3))
    return n, np.stack([r, th, ph], -1), rot


@wp.func
def sky_unit(rec: Any):
    """The celestial direction (θ∞, φ∞) of an escaped ray as a unit vector of the hole's frame."""
    th = float(rec.sky[0])
    ph = float(rec.sky[1])
    return wp.vec3(wp.sin(th) * wp.cos(ph), wp.sin(th) * wp.sin(ph), wp.cos(th))


@wp.func
def sky_step(rays: wp.array(dtype=Any), c: int, m: int, p: int):
    """The sky direction's change over one pixel towards the neighbours m, p (−1: none): central
    where both escaped, one-sided where one did, 0 where neither."""
    sc = sky_unit(rays[c])
    if m >= 0 and p >= 0 and rays[m].fate == ESCAPED and rays[p].fate == ESCAPED:
        return 0.5 * (sky_unit(rays[p]) - sky_unit(rays[m]))
    if p >= 0 and rays[p].fate == ESCAPED:
        return sky_unit(rays[p]) - sc
    if m >= 0 and rays[m].fate == ESCAPED:
        return sc - sky_unit(rays[m])
    return wp.vec3(0.0, 0.0, 0.0)


@wp.func
def look_step(looks: wp.array(dtype=Any), axes: wp.mat33, m: int, p: int, c: int):
    """The look direction's change over one pixel towards m, p (−1: none), in the hole's frame."""
    lo = c
    hi = c
    scale = float(1.0)
    if m >= 0 and p >= 0:
        lo = m
        hi = p
        scale = 0.5
    elif p >= 0:
        hi = p
    elif m >= 0:
        lo = m
    return scale * (axes * wp.vec3(looks[hi]) - axes * wp.vec3(looks[lo]))


@wp.func
def tangent_basis(v: wp.vec3, right: wp.vec3, up: wp.vec3):
    """Orthonormal (e1, e2) perpendicular to unit ``v``, e1 along the camera's right, e2 its up."""
    e1 = right - wp.dot(right, v) * v
    e1 = e1 / wp.max(wp.length(e1), 1.0e-12)
    e2 = up - wp.dot(up, v) * v - wp.dot(up, e1) * e1
    e2 = e2 / wp.max(wp.length(e2), 1.0e-12)
    return e1, e2


@wp.func
def beside_shadow(rays: wp.array(dtype=Any), mx: int, px: int, my: int, py: int):
    """A neighbour (−1: none) of the pixel fell into the hole."""
    near = False
    for q in range(4):
        nb = mx
        if q == 1:
            nb = px
        elif q == 2:
            nb = my
        elif q == 3:
            nb = py
        if nb >= 0:
            if rays[nb].fate == HORIZON:
                near = True
    return near


@precision_kernel(lambda t: {"rays": wp.array(dtype=RayRecord[t.name]), "looks": wp.array(dtype=t.vec3)})
def warp_disparity_kernel(
    rays: wp.array(dtype=Any), looks: wp.array(dtype=Any), rig: wp.vec4, axes: wp.mat33, width: int,
    shift: wp.array(dtype=float), depth: wp.array(dtype=float),
):  # fmt: skip
    """The left eye's disparity (pixels, + right) and depth (M) of each mono pixel. ``rig`` = (k =
    f·IPD/2, k/D, IPD/2, L the hole's distance, 0: the sky at infinity); ``axes``: the camera's
    (forward, right, up) in the hole's frame, as columns. [Z23] Eq. 7.1 as the flat off-axis rig's
    d = k·(1/Z − 1/D) (module docstring); the sky's shift from the thin lens at L,
    J_n⁻¹ (I − A⁻¹) Δ with Δ the lens' apparent move and A = J_s J_n⁻¹ the sky direction's
    Jacobian over the image angles (module docstring)."""
    i = wp.tid()
    rec = rays[i]
    if rec.fate != ESCAPED:
        z = wp.max(float(rec.length) * float(looks[i][0]), 1.0e-6)  # depth along the axis, not the path length
        depth[i] = z
        shift[i] = rig[0] / z - rig[1]
        return
    depth[i] = float(FAR)
    shift[i] = -rig[1]
    if rig[3] <= 0.0:
        return
    x = i % width
    y = i / width
    height = rays.shape[0] / width
    mx = int(-1)
    px = int(-1)
    my = int(-1)
    py = int(-1)
    if x > 0:
        mx = i - 1
    if x + 1 < width:
        px = i + 1
    if y + 1 < height:
        my = i + width  # the row below: image up is −y
    if y > 0:
        py = i - width
    right = wp.vec3(axes[0, 1], axes[1, 1], axes[2, 1])
    up = wp.vec3(axes[0, 2], axes[1, 2], axes[2, 2])
    n = wp.normalize(axes * wp.vec3(looks[i]))
    s = sky_unit(rec)
    f1, f2 = tangent_basis(n, right, up)
    e1, e2 = tangent_basis(s, right, up)
    dnx = look_step(looks, axes, mx, px, i)
    dny = look_step(looks, axes, my, py, i)
    dsx = sky_step(rays, i, mx, px)
    dsy = sky_step(rays, i, my, py)
    jn = wp.mat22(wp.dot(f1, dnx), wp.dot(f1, dny), wp.dot(f2, dnx), wp.dot(f2, dny))  # image angle per pixel
    js = wp.mat22(wp.dot(e1, dsx), wp.dot(e1, dsy), wp.dot(e2, dsx), wp.dot(e2, dsy))  # sky angle per pixel
    lens_move = rig[2] / rig[3] * wp.vec2(wp.dot(f1, right), wp.dot(f2, right))  # the left eye at −IPD/2: the lens moves right
    hole = (wp.inverse(jn) * lens_move)[0]  # A → ∞: the sky moves with the hole
    if wp.abs(wp.determinant(js)) < 1.0e-20:  # no sky neighbours to difference: beside the shadow, the hole's
        if beside_shadow(rays, mx, px, my, py):
            shift[i] = hole - rig[1]
        return
    a_inv = jn * wp.inverse(js)  # A⁻¹ = J_n J_s⁻¹
    moved = wp.inverse(jn) * ((wp.identity(n=2, dtype=float) - a_inv) * lens_move)
    depth[i] = float(FAR)
    shift[i] = wp.clamp(moved[0], wp.min(hole, 0.0), wp.max(hole, 0.0)) - rig[1]  # held between infinity and the hole


@wp.func
def warp_splat(out: wp.array2d(dtype=wp.vec4f), zbuf: wp.array2d(dtype=float), row: int, px: int, c: wp.vec4f, z: float):
    """Write colour ``c`` of depth ``z`` into pixel ``px`` of the eye's row unless nearer content is there."""
    width = out.shape[1]
    if px >= 0 and px < width:
        if z < zbuf[row, px]:
            zbuf[row, px] = z
            out[row, px] = c


@precision_kernel(lambda t: {"rays": wp.array(dtype=RayRecord[t.name])})
def warp_rows_kernel(
    rgba: wp.array(dtype=wp.vec4f), rays: wp.array(dtype=Any), shift: wp.array(dtype=float), depth: wp.array(dtype=float),
    width: int, sign: float, out: wp.array2d(dtype=wp.vec4f), zbuf: wp.array2d(dtype=float),
):  # fmt: skip
    """One row of one eye (``sign`` +1 left, −1 right): a forward 1D mesh warp (module
    docstring), then the uncovered pixels filled from their farther neighbour."""
    row = wp.tid()
    base = row * width
    for x in range(width):
        zbuf[row, x] = float(FAR) * 10.0
        out[row, x] = wp.vec4f(0.0, 0.0, 0.0, 0.0)
    for x in range(width):
        i = base + x
        xa = float(x) + 0.5 + sign * shift[i]
        warp_splat(out, zbuf, row, int(wp.floor(xa)), rgba[i], depth[i])
        if x + 1 < width:
            j = i + 1
            xb = float(x) + 1.5 + sign * shift[j]
            if rays[i].fate == rays[j].fate and wp.abs(xb - xa) < 2.0 and wp.abs(xb - xa) > 0.0:
                lo = wp.min(xa, xb)
                hi = wp.max(xa, xb)
                for px in range(int(wp.ceil(lo - 0.5)), int(wp.floor(hi - 0.5)) + 1):
                    t = (float(px) + 0.5 - xa) / (xb - xa)
                    warp_splat(out, zbuf, row, px, rgba[i] * (1.0 - t) + rgba[j] * t, depth[i] * (1.0 - t) + depth[j] * t)
    for x in range(width):  # gaps: the farther of the nearest filled pixels on either side
        if zbuf[row, x] > float(FAR):
            left = int(-1)
            for q in range(x):
                if zbuf[row, x - 1 - q] <= float(FAR) and left < 0:
                    left = x - 1 - q
            right = int(-1)
            for q in range(width - 1 - x):
                if zbuf[row, x + 1 + q] <= float(FAR) and right < 0:
                    right = x + 1 + q
            pick = left
            if pick < 0 or (right >= 0 and zbuf[row, right] > zbuf[row, left]):
                pick = right
            if pick >= 0:
                out[row, x] = out[row, pick]


def warped_focal_px(settings: RenderSettings) -> float:
    """f: the pinhole's focal length in pixel widths (the frame's half width over tan of half its fov)."""
    proj = Projection.of(settings)
    return 0.5 * proj.frame_size[0] / proj.tan_half_fov


def render_warped(
    scene: Scene, settings: RenderSettings, stereo: Stereo, progress=None, *, session=None, background: str = "lens",
) -> dict:  # fmt: skip
    """{"left", "right": RenderResult} warped from one mono trace (module docstring; beauty only,
    per pixel, no edge supersampling); each result's ``aovs`` holds its "disparity" (pixels, the
    shift its own content got, + right) and "depth" (M) at the mono pixels. ``background``
    "lens": the sky's depth from the thin lens; "infinity": the thesis' constant offset (with the
    disk's sign), kept for comparison."""
    if background not in ("lens", "infinity"):
        raise ValidationError(f"warped background must be lens or infinity, got {background!r}")
    if settings.projection != "pinhole":
        raise ValidationError(f"warped stereo shifts a pinhole image sideways, got {settings.projection!r}: use eyes or ods")
    if stereo.convergence_mode == "toe-in":
        raise ValidationError("warped stereo is a parallel or off-axis pair (toe-in turns the eyes): use eyes for toe-in")
    if stereo.pivot != "center":
        raise ValidationError("warped stereo moves both eyes by IPD/2 (pivot center): use eyes for a left/right pivot")
    if settings.method != "pixel":
        raise ValidationError("warped stereo warps a per-pixel trace: use method pixel")
    if scene.camera.moving:
        raise ValidationError("warped stereo warps a camera at rest (its disparity is a flat rig's): use eyes or ods for a moving camera")
    conv = stereo.check(scene.camera)
    session = Session() if session is None else session
    st = replace(settings, samples=1)
    t0 = time.perf_counter()
    res = resolve_render(scene, st)
    v = res.variant
    textures = SceneTextures(res, cache=session.textures)
    projection = Projection.of(st)
    n, w, h = projection.width * projection.height, projection.width, projection.height
    looks = session.buffer(("looks", v.device, v.precision, projection), lambda: projection.pixel_looks(v))
    batch = RayBatch.allocate(n, v, res.through)
    t1 = time.perf_counter()
    Tracer(res).trace(looks, progress, out=batch)
    t2 = time.perf_counter()
    rgba, _ = shade(textures, batch, projection)
    f = warped_focal_px(st)
    inv_d = 0.0 if stereo.convergence_mode == "parallel" else 1.0 / conv
    axes = frame_axes(scene.camera.theta, scene.camera.phi) @ _look(st)  # the camera's (forward, right, up) in the hole's frame
    k = f * 0.5 * stereo.ipd
    rig = wp.vec4(k, k * inv_d, 0.5 * stereo.ipd, float(scene.camera.r) if background == "lens" else 0.0)
    shift = wp.empty(n, dtype=float, device=v.device)
    depth = wp.empty(n, dtype=float, device=v.device)
    wp.launch(
        warp_disparity_kernel[v.precision], dim=n, inputs=[batch.rays, looks, rig, wp.mat33(*axes.ravel()), w],
        outputs=[shift, depth], device=v.device,
    )  # fmt: skip
    eyes = {}
    for eye in EYES:
        out = wp.empty((h, w), dtype=wp.vec4f, device=v.device)
        zbuf = wp.empty((h, w), dtype=float, device=v.device)
        sign = -EYE_SIGN[eye]  # the left eye's content moves by +shift
        wp.launch(warp_rows_kernel[v.precision], dim=h, inputs=[rgba, batch.rays, shift, depth, w, float(sign)], outputs=[out, zbuf], device=v.device)
        eyes[eye] = (out, sign)
    host_shift = shift.numpy().reshape(h, w)
    host_depth = depth.numpy().reshape(h, w)
    t3 = time.perf_counter()
    stats = {"setup_ms": 1e3 * (t1 - t0), "trace_ms": 1e3 * (t2 - t1), "warp_ms": 1e3 * (t3 - t2), "rays": n}
    out = {}
    for eye, (img, sign) in eyes.items():
        beauty = to_host(img, session.host).reshape(h, w, 4)
        stats_eye = {**stats, "total_ms": 1e3 * (time.perf_counter() - t0)}
        meta = render_metadata(res, st, textures.info, stats_eye)
        out[eye] = RenderResult(beauty=beauty, aovs={"disparity": sign * host_shift, "depth": host_depth}, metadata=meta, stats=stats_eye)
    session.frames += 1
    return out
def render_stereo(
    scene: Scene, settings: RenderSettings, stereo: Stereo, mode: str = "eyes", progress=None, *, session=None,
    aovs: Iterable[str] | None = None,
) -> dict:  # fmt: skip
    """{"left": RenderResult, "right": RenderResult} of ``mode`` "eyes" (each eye rendered as a
    camera with ``pipeline.render``, per pixel or grid) or "ods" (per pixel, per-ray origins;
    edge supersampling off). Raises ValidationError (and what ``render`` raises)."""
    session = Session() if session is None else session
    if mode not in MODES[1:]:
        raise ValidationError(f"stereo mode must be one of {', '.join(MODES[1:])}, got {mode!r}")
    if mode == "warped":
        out = render_warped(scene, settings, stereo, progress, session=session)
        for eye in EYES:
            out[eye].metadata["stereo"] = {"mode": mode, "eye": eye, **stereo.__dict__}
        return out
    out = {}
    for eye in EYES:
        if mode == "eyes":
            sc, st = eye_view(scene, settings, eye, stereo)
            out[eye] = render(sc, st, progress, session=session, aovs=aovs)
        else:
            if settings.method != "pixel":
                raise ValidationError("ods traces per pixel (each ray its own origin): use method pixel")
            st = replace(settings, samples=1)
            res = resolve_render(scene, st)
            dirs, origins, rot = ods_rays(scene, st, eye, stereo, res.variant)
            rays = device_rays(dirs, origins, rot, res.variant, scene.camera.velocity)
            out[eye] = render_pixels(res, st, progress, session=session, aovs=aovs, rays=rays)
        out[eye].metadata["stereo"] = {"mode": mode, "eye": eye, **stereo.__dict__}
    return out


__all__ = [
    "CONVERGENCE_MODES", "EYES", "MODES", "PIVOTS", "Stereo", "blender_eye", "carried_look", "device_rays", "displaced", "eye_view", "frame_axes",
    "ods_rays", "render_stereo", "render_warped", "warped_focal_px",
]  # fmt: skip
