"""Scene description (black hole, camera, disk, sky), render settings, presets and validation.

Everything a render needs is in :class:`Scene` and :class:`RenderSettings`; ``validate`` turns
bad input into one clear :class:`ValidationError` message before any kernel runs.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from .enums import DiskMode, Intensity, Lensing, Method, Projection, Redshift, SensorFit, TemperatureModel, TextureFilter
from .metric import horizon_radius, isco_radius
from .motion import MotionError, check_velocity
from .projection import check_look
from .variant import CONSTANTS

MAX_PIXELS = 16384 * 16384
MAX_SIDE = 65536
MAX_CAMERA_R = 1.0e8
DISK_MODES = tuple(sorted(DiskMode.labels(), key=lambda m: m != DiskMode.BLACKBODY.label))  # the default first
TEMPERATURE_MODELS = TemperatureModel.labels()
REDSHIFT_MODELS = Redshift.labels()
INTENSITY_MODELS = Intensity.labels()
LENSING_MODELS = Lensing.labels()
TEXTURE_FILTERS = TextureFilter.labels()
MAX_EXPOSURE_STOPS = 200.0
PROJECTIONS = Projection.labels()
SENSOR_FITS = SensorFit.labels()
MAX_SHIFT = 10.0  # lens shift, in sensor (or frame) sizes
MAX_PIXEL_ASPECT = 100.0  # and its inverse
MAX_SAMPLES = 1024  # rays per edge pixel (32×32)
METHODS = Method.labels()
DEFAULT_TOLERANCE = {p: c.default_tolerance for p, c in CONSTANTS.items()}
MIN_TOLERANCE = {p: c.min_tolerance for p, c in CONSTANTS.items()}


class ValidationError(ValueError):
    """Invalid scene or settings; the message says what and why, in one line."""


@dataclass
class Camera:
    """Camera at Boyer–Lindquist (r, θ, φ), looking at the hole (forward = −e_r).

    ``velocity`` (β_r, β_θ, β_φ): its velocity relative to the ZAMO there, components along the
    ZAMO's e_r, e_θ, e_φ in units of c, |β| < 1; None (or zeros): the ZAMO itself, at rest. A
    moving camera sees the sky and the disk aberrated, Doppler-shifted and beamed (docs/MOTION.md).
    """

    r: float = 50.0
    theta: float = 0.45 * math.pi
    phi: float = 0.0
    velocity: tuple[float, float, float] | None = None

    @property
    def moving(self) -> bool:
        """The camera moves relative to its ZAMO: a non-zero velocity (an unusable one too, which
        ``validate`` refuses)."""
        try:
            return check_velocity(self.velocity) is not None
        except MotionError:
            return True


@dataclass
class Disk:
    """Infinitesimally thin equatorial disk between ``r_in`` (None: the ISCO) and ``r_out`` (docs/DISK.md).

    ``mode``: "blackbody" (the observed black body of temperature g·T, [PT74], [Cun75]), or the
    artist modes "flat", "grid" (rings and spokes, [Z23] Fig. 4.1), "texture" (the image).
    Blackbody options: ``temperature_model`` "page-thorne" (for the scene's spin, M and Ṁ) or
    "thesis" ([Z23] Eq. 4.4, Schwarzschild); ``redshift`` "exact" (g = p·u_cam/p·u_em for the
    camera's ZAMO), "thesis" ([Z23] Eq. 4.5–4.8, comparison only) or "none"; ``intensity``
    "physical" (radiance of B(gT) in cd/m² scaled by the exposure) or "thesis-log" ([Z23]
    Eq. 4.10); ``exposure`` in stops, relative to the automatic exposure (the disk's hottest
    proper temperature has luminance 1) when ``auto_exposure``, else relative to 1 cd/m²;
    ``plunging``: gas inside the ISCO (r_in < r_isco) emits on plunging geodesics at
    ``plunging_temperature`` K (None: the disk's peak temperature), otherwise it is dark;
    a ``texture`` in blackbody mode multiplies the emission. ``lensing`` "coverage" (radiance is
    conserved; the footprint only sets coverage and filtering) or "thesis-area" ([Z23] §4.1.5
    area magnification as a brightness factor). ``texture_filter`` "footprint" (summed-area table
    over the pixel's footprint, [Z23] §4.2.4) or "point". ``opacity`` < 1 alpha-blends the disk
    over what lies behind it ([Z23] §4.2.5; rays continue through the disk).
    """

    r_in: float | None = None
    r_out: float = 40.0
    mode: str = "blackbody"
    color: tuple[float, float, float] = (1.0, 0.55, 0.25)
    texture: object = None  # path or (H, W, C) array: u = φ/2π, v = (r − r_in)/(r_out − r_in)
    temperature_model: str = "page-thorne"
    redshift: str = "exact"
    intensity: str = "physical"
    exposure: float = 0.0  # stops
    auto_exposure: bool = True
    lensing: str = "coverage"
    texture_filter: str = "footprint"
    opacity: float = 1.0
    plunging: bool = False
    plunging_temperature: float | None = None  # K; None: the disk's peak proper temperature


@dataclass
class Scene:
    spin: float = 0.999
    camera: Camera = field(default_factory=Camera)
    disk: Disk | None = field(default_factory=Disk)
    sky: object = None  # None (built-in star field), a built-in name, a path or an (H, W, C) array
    mass_msun: float = 3.5e9  # M in solar masses (disk temperature)
    mdot_msun_per_yr: float = 0.1  # accretion rate Ṁ in solar masses per year

    def disk_radii(self, r_isco: float | None = None) -> tuple[float, float] | None:
        """(r_in, r_out) of the disk, r_in None meaning the ISCO (``r_isco`` when the caller has
        it already); None without a disk."""
        if self.disk is None:
            return None
        if self.disk.r_in is not None:
            return float(self.disk.r_in), float(self.disk.r_out)
        return hole_radii(self.spin)[1] if r_isco is None else float(r_isco), float(self.disk.r_out)


@dataclass
class RenderSettings:
    width: int = 1024
    height: int = 512
    projection: str = "equirect"
    fov_deg: float = 60.0  # horizontal field of view, pinhole only
    precision: str = "float64"
    device: str | None = None  # None/"auto": first CUDA device, else cpu
    tolerance: float | None = None  # None: DEFAULT_TOLERANCE[precision]
    max_steps: int = 20000
    method: str = "pixel"  # "pixel": one geodesic per pixel; "grid": adaptive grid [VE21]
    min_level: int | None = None  # grid: coarsest level (None: 3 levels below max_level... see grid.default_levels)
    max_level: int | None = None  # grid: finest level (None: one-pixel blocks)
    deform_bound: float | None = None  # grid: sky deformation bound in radians (None: one pixel)
    # The camera (kernels/projection.py): sensor, lens and shift as Blender's camera defines them.
    sensor_fit: str = "horizontal"  # the axis fov_deg / the sensor spans: auto, horizontal, vertical
    lens_mm: float | None = None  # pinhole, fisheye-equisolid: focal length (None: from fov_deg)
    sensor_width_mm: float = 36.0
    sensor_height_mm: float = 24.0
    shift_x: float = 0.0  # fractions of the fitted sensor (pinhole) or of the frame (fisheye)
    shift_y: float = 0.0
    pixel_aspect: float = 1.0  # a pixel's width over its height
    margin: int = 0  # extra pixels on every side of the frame (motion blur, overscan); in width/height
    look: tuple[float, ...] | None = None  # camera rotation in its ZAMO frame, 3x3 row-major (projection.look_matrix)
    samples: int = 1  # per pixel: the cap on rays per edge pixel (kernels/antialias.py); 1 = one ray per pixel
    ortho_scale: float | None = None  # orthographic: the view plane's extent across the fitted axis, in M (Blender's Orthographic Scale)

    def resolved_tolerance(self) -> float:
        return DEFAULT_TOLERANCE[self.precision] if self.tolerance is None else float(self.tolerance)


def preset(name: str) -> Scene:
    """Named scenes. ``thesis``: [Z23] Fig. 4.1–4.5 (M87-like: M = 3.5e9 M☉, Ṁ = 0.1 M☉/yr)."""
    # The Blender add-on's preset operator copies PRESET_DISK_MODE into its disk-model enum.
    m = PRESET_DISK_MODE
    presets = {
        "thesis": Scene(spin=0.999, camera=Camera(50.0, 0.45 * math.pi, 0.0), disk=Disk(6.0, 40.0, mode=m)),
        "schwarzschild": Scene(spin=0.0, camera=Camera(50.0, 0.45 * math.pi, 0.0), disk=Disk(6.0, 40.0, mode=m)),
        "edge-on": Scene(spin=0.999, camera=Camera(50.0, 0.495 * math.pi, 0.0), disk=Disk(6.0, 40.0, mode=m)),
        "close": Scene(spin=0.999, camera=Camera(5.0, 0.45 * math.pi, 0.0), disk=None),
    }
    if name not in presets:
        raise ValidationError(f"unknown preset {name!r}; choose from {', '.join(presets)}")
    return presets[name]


PRESET_NAMES = ("thesis", "schwarzschild", "edge-on", "close")
PRESET_DISK_MODE = "blackbody"


def _finite(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValidationError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValidationError(f"{name} must be finite, got {value!r}")
    return v


def check_spin(spin) -> float:
    """The spin as a number, |a| < 1 (else ValidationError)."""
    a = _finite("spin", spin)
    if not abs(a) < 1.0:
        raise ValidationError(f"spin must satisfy |a| < 1 (a = ±1 has no horizon regularity), got {a}")
    return a


def hole_radii(spin: float) -> tuple[float, float]:
    """(r₊, r_isco): the outer horizon and the ISCO along +φ (the disk's sense) of spin |a| < 1, from
    kernels/metric.py's closed forms; what :func:`validate` checks against and what
    kernels/resolved.py resolves: one derivation for both."""
    a = float(spin)
    return horizon_radius(a), float(isco_radius(a))


def validate(scene: Scene, settings: RenderSettings) -> None:
    """Raise ValidationError with a one-line message if the scene or settings are unusable."""
    a = check_spin(scene.spin)
    r_plus, r_isco = hole_radii(a)
    cam = scene.camera
    r = _finite("camera r", cam.r)
    theta = _finite("camera theta", cam.theta)
    _finite("camera phi", cam.phi)
    if r <= r_plus:
        raise ValidationError(f"camera r = {r} is at or inside the horizon r+ = {r_plus:.6g}")
    if r > MAX_CAMERA_R:
        raise ValidationError(f"camera r = {r} is beyond the supported {MAX_CAMERA_R:g}")
    if not 0.0 <= theta <= math.pi:
        raise ValidationError(f"camera theta must lie in [0, pi], got {theta}")
    try:
        check_velocity(cam.velocity)
    except MotionError as e:
        raise ValidationError(str(e)) from None
    if scene.disk is not None:
        d = scene.disk
        r_in = r_isco if d.r_in is None else _finite("disk r_in", d.r_in)
        r_out = _finite("disk r_out", d.r_out)
        if r_in <= r_plus:
            raise ValidationError(f"disk r_in = {r_in} is at or inside the horizon r+ = {r_plus:.6g}")
        if r_in >= r_out:
            raise ValidationError(f"disk r_in = {r_in} must be smaller than r_out = {r_out}")
        if d.mode not in DISK_MODES:
            raise ValidationError(f"disk mode must be one of {', '.join(DISK_MODES)}, got {d.mode!r}")
        if d.mode == "texture" and d.texture is None:
            raise ValidationError("disk mode 'texture' needs a disk texture")
        for name, choices in (
            ("temperature_model", TEMPERATURE_MODELS), ("redshift", REDSHIFT_MODELS),
            ("intensity", INTENSITY_MODELS), ("lensing", LENSING_MODELS), ("texture_filter", TEXTURE_FILTERS),
        ):  # fmt: skip
            if getattr(d, name) not in choices:
                raise ValidationError(f"disk {name} must be one of {', '.join(choices)}, got {getattr(d, name)!r}")
        exposure = _finite("disk exposure", d.exposure)
        if abs(exposure) > MAX_EXPOSURE_STOPS:
            raise ValidationError(f"disk exposure must lie within ±{MAX_EXPOSURE_STOPS:g} stops, got {exposure}")
        opacity = _finite("disk opacity", d.opacity)
        if not 0.0 <= opacity <= 1.0:
            raise ValidationError(f"disk opacity must lie in [0, 1], got {opacity}")
        if d.plunging_temperature is not None and _finite("disk plunging_temperature", d.plunging_temperature) <= 0.0:
            raise ValidationError(f"disk plunging_temperature must be positive (K), got {d.plunging_temperature}")
        if d.mode == "blackbody" and d.temperature_model == "thesis" and r_out <= 6.0:
            raise ValidationError(f"the thesis temperature model starts at r = 6 (R = 3 Schwarzschild radii); r_out = {r_out}")
        if theta == 0.5 * math.pi and r_in <= r <= r_out:
            raise ValidationError(f"camera at r = {r} on the equator lies inside the disk ({r_in}..{r_out})")
    for name in ("mass_msun", "mdot_msun_per_yr"):
        if _finite(name, getattr(scene, name)) <= 0.0:
            raise ValidationError(f"{name} must be positive")

    s = settings
    if s.precision == "auto":  # chosen by kernels.autoprecision before a render; checked as float64 until then
        s = replace(s, precision="float64")
    for name in ("width", "height"):
        v = getattr(s, name)
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            raise ValidationError(f"{name} must be an integer, got {v!r}")
        if not 1 <= v <= MAX_SIDE:
            raise ValidationError(f"{name} = {v} is outside 1..{MAX_SIDE}")
    if s.width * s.height > MAX_PIXELS:
        raise ValidationError(f"{s.width}x{s.height} exceeds the {MAX_PIXELS} pixel limit")
    if s.projection not in PROJECTIONS:
        raise ValidationError(f"projection must be one of {', '.join(PROJECTIONS)}, got {s.projection!r}")
    if s.projection == "pinhole":
        fov = _finite("fov", s.fov_deg)
        if not 0.0 < fov < 180.0:
            raise ValidationError(f"pinhole fov must lie strictly between 0 and 180 degrees, got {fov}")
    elif s.projection.startswith("fisheye"):
        fov = _finite("fov", s.fov_deg)
        if not 0.0 < fov <= 360.0:
            raise ValidationError(f"fisheye fov must lie in (0, 360] degrees, got {fov}")
    if s.projection == "orthographic":
        if s.ortho_scale is None or not _finite("ortho_scale", s.ortho_scale) > 0.0:
            raise ValidationError(f"an orthographic camera needs ortho_scale > 0 (the view's width in M), got {s.ortho_scale!r}")
        if s.method != "pixel":
            raise ValidationError("an orthographic camera traces one geodesic per pixel (each ray has its own origin on the "
                                  "view plane): use method pixel")  # fmt: skip
        if s.samples != 1:
            raise ValidationError("an orthographic camera has no edge anti-aliasing (each ray has its own origin): use samples 1")
        if scene.disk is not None and scene.disk.lensing == "thesis-area":
            raise ValidationError("thesis-area lensing divides by a pixel's solid angle, which is zero for parallel rays: use "
                                  "lensing coverage with an orthographic camera")  # fmt: skip
    elif s.ortho_scale is not None:
        raise ValidationError(f"ortho_scale is the orthographic projection's, not {s.projection!r}'s")
    _validate_camera(s)
    if s.method not in METHODS:
        raise ValidationError(f"method must be one of {', '.join(METHODS)}, got {s.method!r}")
    if s.precision not in DEFAULT_TOLERANCE:
        raise ValidationError(f"precision must be float32, float64 or auto, got {s.precision!r}")
    tol = _finite("tolerance", s.resolved_tolerance())
    if not MIN_TOLERANCE[s.precision] <= tol <= 1.0e-2:
        raise ValidationError(
            f"tolerance {tol:g} is outside {MIN_TOLERANCE[s.precision]:g}..1e-2 for {s.precision}"
        )
    if isinstance(s.samples, bool) or not isinstance(s.samples, (int, np.integer)) or not 1 <= s.samples <= MAX_SAMPLES:
        raise ValidationError(f"samples must be an integer in 1..{MAX_SAMPLES}, got {s.samples!r}")
    if isinstance(s.max_steps, bool) or not isinstance(s.max_steps, (int, np.integer)) or s.max_steps < 1:
        raise ValidationError(f"max_steps must be a positive integer, got {s.max_steps!r}")


def _validate_camera(s: RenderSettings) -> None:
    """The sensor, lens, shift, pixel aspect, margin and orientation of ``s`` (validate)."""
    if s.sensor_fit not in SENSOR_FITS:
        raise ValidationError(f"sensor_fit must be one of {', '.join(SENSOR_FITS)}, got {s.sensor_fit!r}")
    names = ["sensor_width_mm", "sensor_height_mm"] + ([] if s.lens_mm is None else ["lens_mm"])
    for name in names:
        if not _finite(name, getattr(s, name)) > 0.0:
            raise ValidationError(f"{name} must be positive, got {getattr(s, name)!r}")
    for name in ("shift_x", "shift_y"):
        if abs(_finite(name, getattr(s, name))) > MAX_SHIFT:
            raise ValidationError(f"{name} must lie within ±{MAX_SHIFT:g}, got {getattr(s, name)!r}")
    aspect = _finite("pixel_aspect", s.pixel_aspect)
    if not 1.0 / MAX_PIXEL_ASPECT <= aspect <= MAX_PIXEL_ASPECT:
        raise ValidationError(f"pixel_aspect must lie in {1.0 / MAX_PIXEL_ASPECT:g}..{MAX_PIXEL_ASPECT:g}, got {aspect}")
    m = s.margin
    if isinstance(m, bool) or not isinstance(m, (int, np.integer)) or m < 0:
        raise ValidationError(f"margin must be a non-negative integer (pixels), got {m!r}")
    if m and s.projection == "equirect":
        raise ValidationError("a 360° (equirect) image has no margin: it sees every direction already")
    if 2 * m >= min(s.width, s.height):
        raise ValidationError(f"margin {m} leaves no frame inside {s.width}x{s.height}")
    try:
        check_look(s.look)
    except ValueError as e:
        raise ValidationError(str(e)) from None


def describe(scene: Scene, settings: RenderSettings, radii: tuple[float, float] | None = None) -> dict:
    """Flat, JSON/EXR-header friendly description of the render's inputs (``radii``: the disk's,
    when resolved already)."""
    camera = asdict(scene.camera)
    velocity = check_velocity(camera.pop("velocity"))
    if velocity is not None:  # a camera at rest is described as before (docs/MOTION.md)
        camera["velocity"] = list(velocity)
    d = {"spin": scene.spin, "camera": camera}
    radii = scene.disk_radii() if radii is None else radii
    if radii is not None:
        k = scene.disk
        d["disk"] = {
            "r_in": radii[0], "r_out": radii[1], "mode": k.mode, "temperature_model": k.temperature_model,
            "redshift": k.redshift, "intensity": k.intensity, "exposure": k.exposure,
            "auto_exposure": k.auto_exposure, "lensing": k.lensing, "texture_filter": k.texture_filter,
            "opacity": k.opacity, "plunging": k.plunging, "plunging_temperature": k.plunging_temperature,
        }  # fmt: skip
    d["sky"] = scene.sky if isinstance(scene.sky, str) or scene.sky is None else "array"
    d["mass_msun"] = scene.mass_msun
    d["mdot_msun_per_yr"] = scene.mdot_msun_per_yr
    d["settings"] = {**asdict(replace(settings)), "tolerance": settings.resolved_tolerance()}
    return d
