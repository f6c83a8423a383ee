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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Iterable

import numpy as np
import warp as wp

from .enums import SensorFit
from .metric import kerr_delta, kerr_rho2, zamo_frame
from .pipeline import render, render_pixels, resolve_render
from .projection import IDENTITY, Projection, rotate_look
from .scene import Camera, RenderSettings, Scene, ValidationError
from .session import Session
from .variant import TYPES, Variant

EYES = ("left", "right")
EYE_SIGN = {"left": -1.0, "right": 1.0}
MODES = ("off", "eyes", "ods")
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


def frame_axes(theta, phi) -> np.ndarray:
    """(..., 3, 3): columns the ZAMO axes (forward, right, up) = (−e_r, e_φ, −e_θ) as flat
    Cartesian vectors at (θ, φ) (the local Cartesian frame of the module docstring)."""
    st, ct, sp, cp = np.sin(theta), np.cos(theta), np.sin(phi), np.cos(phi)
    z = np.zeros_like(st)
    fwd = -np.stack([st * cp, st * sp, ct], -1)
    right = np.stack([-sp, cp, z], -1)
    up = -np.stack([ct * cp, ct * sp, -st], -1)
    return np.stack([fwd, right, up], -1)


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


def carried_look(camera: Camera, theta, phi, look: np.ndarray) -> np.ndarray:
    """The orientation(s) (..., 3, 3) at (θ, φ) that point where ``look`` (3, 3) points at the
    camera: Q·R with Q = F_eyeᵀ F_cam (frame_axes)."""
    q = np.swapaxes(frame_axes(theta, phi), -1, -2) @ frame_axes(camera.theta, camera.phi)
    return q @ look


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
    r, th, ph = displaced(scene.camera, scene.spin, look @ offset)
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
    cam = Camera(float(r), float(th), float(ph))
    return replace(scene, camera=cam), replace(settings, look=tuple(float(v) for v in eye_look.ravel()), shift_x=shift_x)


def ods_rays(scene: Scene, settings: RenderSettings, eye: str, stereo: Stereo, variant: Variant):
    """Per-pixel (directions n in the camera's ZAMO frame, eye origins (N, 3), eye orientations
    (N, 3, 3)) of the ODS ``eye`` (module docstring), host float64 arrays."""
    if settings.projection != "equirect":
        raise ValidationError(f"ods needs a 360° equirect camera, got {settings.projection!r}; use eyes")
    conv = stereo.check(scene.camera)
    n = Projection.of(settings).pixel_looks(variant).numpy().astype(np.float64)  # the camera's rotation applied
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
    d = side * offset[:, None]  # the eye's displacement in the camera's ZAMO frame
    if stereo.convergence_mode != "parallel":
        turned = conv * n - d
        n = turned / np.linalg.norm(turned, axis=-1, keepdims=True)
    r, th, ph = displaced(scene.camera, scene.spin, d)
    rot = carried_look(scene.camera, th, ph, np.eye(3))
    return n, np.stack([r, th, ph], -1), rot


@wp.kernel
def eye_looks_kernel(dirs: wp.array(dtype=Any), rot: wp.array(dtype=Any), looks: wp.array(dtype=Any)):
    """looks[i] = R_i·dirs[i]: each ray's direction in its own eye's ZAMO frame."""
    i = wp.tid()
    m = rot[i]
    looks[i] = rotate_look(m[0], m[1], m[2], dirs[i])


for _p, _t in TYPES.items():
    _mat = wp.types.matrix(shape=(3, 3), dtype=_t.scalar)
    wp.overload(eye_looks_kernel, {"dirs": wp.array(dtype=_t.vec3), "rot": wp.array(dtype=_mat), "looks": wp.array(dtype=_t.vec3)})


def device_rays(dirs: np.ndarray, origins: np.ndarray, rot: np.ndarray, variant: Variant) -> tuple[wp.array, wp.array]:
    """(looks, origins) on the variant's device for ``Tracer.trace(looks, origins=...)``."""
    dt = np.dtype(variant.precision)
    dev = variant.device
    mat = wp.types.matrix(shape=(3, 3), dtype=variant.scalar)
    d = wp.array(np.ascontiguousarray(dirs, dt), dtype=variant.vec3, device=dev)
    m = wp.array(np.ascontiguousarray(rot, dt), dtype=mat, device=dev)
    looks = wp.empty(len(dirs), dtype=variant.vec3, device=dev)
    wp.launch(eye_looks_kernel, dim=len(dirs), inputs=[d, m], outputs=[looks], device=dev)
    return looks, wp.array(np.ascontiguousarray(origins, dt), dtype=variant.vec3, device=dev)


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
            rays = device_rays(dirs, origins, rot, res.variant)
            out[eye] = render_pixels(res, st, progress, session=session, aovs=aovs, rays=rays)
        out[eye].metadata["stereo"] = {"mode": mode, "eye": eye, **stereo.__dict__}
    return out


__all__ = [
    "CONVERGENCE_MODES", "EYES", "MODES", "PIVOTS", "Stereo", "blender_eye", "carried_look", "device_rays", "displaced", "eye_view", "frame_axes",
    "ods_rays", "render_stereo",
]  # fmt: skip
