"""The command line's scene and render arguments (``python -m kernels render|animate``): the
options and their parsing into a :class:`~kernels.scene.Scene` and
:class:`~kernels.scene.RenderSettings`; a bad value is a :class:`CliError` (one line, exit 2)."""

from __future__ import annotations

import argparse
import math
from dataclasses import replace

from .scene import (
    DISK_MODES,
    INTENSITY_MODELS,
    LENSING_MODELS,
    PRESET_NAMES,
    PROJECTIONS,
    REDSHIFT_MODELS,
    SENSOR_FITS,
    TEMPERATURE_MODELS,
    TEXTURE_FILTERS,
    Camera,
    Disk,
    RenderSettings,
    Scene,
    preset,
)


class CliError(Exception):
    """A user error: printed as one line, exit status 2."""


class Parser(argparse.ArgumentParser):
    """argparse, with a usage error raised as a CliError (one line, exit 2) instead of printed."""

    def error(self, message: str):  # one line, status 2 (argparse prints usage + message by default)
        raise CliError(message)


def parse_angle(text: str) -> float:
    """A number in radians; a ``pi`` suffix multiplies by π (``0.45pi``, ``pi``)."""
    t = text.strip().lower()
    try:
        if t.endswith("pi"):
            head = t[:-2].strip()
            factor = {"": 1.0, "+": 1.0, "-": -1.0}.get(head)
            return (float(head) if factor is None else factor) * math.pi
        return float(t)
    except ValueError:
        raise CliError(f"not a number: {text!r}") from None


def parse_camera(text: str) -> Camera:
    parts = text.split(",")
    if len(parts) != 3:
        raise CliError(f"--camera expects R,THETA,PHI, got {text!r}")
    return Camera(parse_angle(parts[0]), parse_angle(parts[1]), parse_angle(parts[2]))


def parse_velocity(text: str, flag: str = "--camera-velocity") -> tuple[float, float, float]:
    """``BR,BTH,BPH``: a camera velocity relative to its ZAMO, in units of c (kernels/motion.py)."""
    parts = text.split(",")
    if len(parts) != 3:
        raise CliError(f"{flag} expects BR,BTH,BPH (units of c, along e_r, e_theta, e_phi), got {text!r}")
    return tuple(float_arg(flag.lstrip("-"), t) for t in parts)


def motion_of(args) -> tuple[str, object] | None:
    """The command line's camera motion: ("velocity", β), ("orbit", "prograde"|"retrograde") or
    None (at rest); CliError for both flags at once."""
    velocity, orbit = getattr(args, "camera_velocity", None), getattr(args, "camera_orbit", None)
    if velocity is not None and orbit is not None:
        raise CliError("--camera-orbit sets the camera's velocity: give it or --camera-velocity, not both")
    if velocity is not None:
        return "velocity", parse_velocity(velocity)
    if orbit is not None:
        return "orbit", orbit
    return None


def moved(scene: Scene, motion: tuple[str, object] | None, where: str = "") -> Scene:
    """``scene`` with its camera moving as ``motion`` says (``motion_of``; None: unchanged): a
    velocity as given, an orbit the circular equatorial geodesic at the camera's r
    (kernels/motion.circular_orbit_velocity; CliError where it does not exist). ``where``
    prefixes the message (an animation's frame)."""
    from .motion import MotionError, circular_orbit_velocity

    if motion is None:
        return scene
    kind, value = motion
    if kind == "velocity":
        velocity = tuple(float(v) for v in value)
    else:
        try:
            velocity = circular_orbit_velocity(scene.spin, scene.camera.r, scene.camera.theta, value)
        except MotionError as e:
            raise CliError(f"{where}--camera-orbit {value}: {e}") from None
    return replace(scene, camera=replace(scene.camera, velocity=velocity))


def parse_disk(text: str) -> tuple[float | None, float]:
    parts = text.split(",")
    if len(parts) != 2:
        raise CliError(f"--disk expects RIN,ROUT (RIN may be 'isco'), got {text!r}")
    r_in = None if parts[0].strip().lower() == "isco" else parse_angle(parts[0])
    return r_in, parse_angle(parts[1])


def add_scene_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", choices=PRESET_NAMES, default="thesis", help="starting scene (default: thesis)")
    p.add_argument("--spin", type=str, help="spin a, |a| < 1 (negative: the hole spins against the disk)")
    p.add_argument("--camera", type=str, help="camera R,THETA,PHI in M and radians ('pi' suffix: ×π)")
    p.add_argument("--disk", type=str, help="disk RIN,ROUT in M (RIN 'isco' for the ISCO)")
    p.add_argument("--no-disk", action="store_true", help="render without a disk")
    p.add_argument("--disk-mode", choices=DISK_MODES, help="disk colouring (default blackbody: observed g*T, docs/DISK.md)")
    p.add_argument("--disk-texture", type=str,
                   help="image mapped with u = phi/2pi, v = (r - r_in)/(r_out - r_in); multiplies a blackbody disk")
    p.add_argument("--temperature-model", choices=TEMPERATURE_MODELS, help="page-thorne (spin, M, Mdot) or thesis Eq. 4.4")
    p.add_argument("--redshift", choices=REDSHIFT_MODELS, help="exact g for the camera, thesis Eq. 4.5-4.8, or none")
    p.add_argument("--intensity", choices=INTENSITY_MODELS, help="physical radiance or the thesis' log attenuation Eq. 4.10")
    p.add_argument("--disk-exposure", type=str, help="disk exposure in stops (relative to the automatic exposure)")
    p.add_argument("--no-auto-exposure", action="store_true", help="disk exposure relative to 1 cd/m^2 instead of the disk's peak")
    p.add_argument("--lensing", choices=LENSING_MODELS, help="coverage (radiance conserved) or the thesis' area factor")
    p.add_argument("--texture-filter", choices=TEXTURE_FILTERS, help="disk texture: footprint summed-area table or point")
    p.add_argument("--disk-opacity", type=str, help="0..1; below 1 the disk is alpha-blended over what lies behind")
    p.add_argument("--plunging", action="store_true", help="gas inside the ISCO emits (plunging flow; needs r_in < r_isco)")
    p.add_argument("--plunging-temperature", type=str, help="proper temperature of the plunging gas in K (default: disk peak)")
    p.add_argument("--mass", type=str, help="black-hole mass in solar masses (disk temperature)")
    p.add_argument("--mdot", type=str, help="accretion rate in solar masses per year (disk temperature)")
    p.add_argument("--sky", type=str, help="equirectangular sky image, or builtin:stars|grid|black|blackbody:T[:Y] "
                                           "(a uniform black body of T K and luminance Y, default 1)")
    p.add_argument("--camera-velocity", type=str, default=None,
                   help="the camera's velocity BR,BTH,BPH relative to the ZAMO at its position, units of c along e_r, e_theta, "
                        "e_phi (|beta| < 1): aberration, Doppler shift and beaming (docs/MOTION.md); a negative first "
                        "component needs the = form: --camera-velocity=-0.4,0,0")
    p.add_argument("--camera-orbit", choices=("prograde", "retrograde"), default=None,
                   help="the camera moves on the circular equatorial geodesic at its r (theta = pi/2; prograde: along +phi, "
                        "the disk's sense), [BPT72]")


def add_settings_args(p: argparse.ArgumentParser, width: int, height: int) -> None:
    p.add_argument("--width", type=str, default=str(width))
    p.add_argument("--height", type=str, default=str(height))
    p.add_argument("--projection", choices=PROJECTIONS, default="equirect",
                   help="equirect (360 degrees), pinhole (perspective) or a fisheye as Cycles' panoramic camera")
    p.add_argument("--fov", type=str, default=None,
                   help="field of view in degrees (default 60): pinhole across the --sensor-fit axis (default horizontal); "
                        "fisheye-equidistant its fov")
    p.add_argument("--lens", type=str, default=None, help="focal length in mm (pinhole, fisheye-equisolid); replaces --fov")
    p.add_argument("--ortho-scale", type=str, default=None,
                   help="orthographic: the view plane's extent across the --sensor-fit axis, in M (per pixel, --samples 1)")
    p.add_argument("--sensor", type=str, default=None, help="sensor WIDTH,HEIGHT in mm (default 36,24)")
    p.add_argument("--sensor-fit", choices=SENSOR_FITS, default=None,
                   help="the axis the fov / sensor spans, as Blender's camera (auto: the larger)")
    p.add_argument("--shift-x", type=str, default=None, help="lens shift, fraction of the fitted sensor (fisheye: of the frame)")
    p.add_argument("--shift-y", type=str, default=None)
    p.add_argument("--pixel-aspect", type=str, default=None, help="a pixel's width over its height (default 1)")
    p.add_argument("--margin", type=str, default="0", help="extra pixels on every side of the frame (included in --width/--height)")
    p.add_argument("--look", type=str, default=None,
                   help="camera rotation in its ZAMO frame: YAW,PITCH,ROLL in degrees, or 9 numbers (3x3 matrix, row-major)")
    p.add_argument("--samples", type=str, default="16",
                   help="anti-aliasing, both methods: up to this many rays (k x k) for pixels at a discontinuity of ray fates "
                        "or disk images; 1: off")
    p.add_argument("--precision", choices=("float32", "float64", "auto"), default=None,
                   help="default float64, raised where the extremes matrix finds it moves the image by more than half a "
                        "pixel for this camera; auto: the cheapest measured precision and tolerance that does not "
                        "(kernels/autoprecision.py); float32/float64: kept, with a warning where unsafe")
    p.add_argument("--device", type=str, default=None, help="cpu, cuda:N or auto (default)")
    p.add_argument("--tolerance", type=str, default=None, help="integrator tolerance (default per precision)")
    p.add_argument("--max-steps", type=str, default="20000")
    p.add_argument("--method", choices=("pixel", "grid"), default="pixel",
                   help="pixel: one geodesic per pixel; grid: adaptive grid (far fewer rays)")
    p.add_argument("--min-level", type=str, default=None, help="grid: coarsest level (default: 64-pixel blocks)")
    p.add_argument("--max-level", type=str, default=None, help="grid: finest level (default: one-pixel blocks)")
    p.add_argument("--deform-bound", type=str, default=None, help="grid: sky deformation bound in radians (default: one pixel)")


def int_arg(name: str, text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise CliError(f"--{name} must be an integer, got {text!r}") from None


def count(text: str) -> int:
    """argparse type of the bench and tradeoff sizes and repeats: an integer of at least 1 (a
    repeat of 0 would time nothing and report an infinite time)."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {n}")
    return n


def float_arg(name: str, text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise CliError(f"--{name} must be a number, got {text!r}") from None


def build_scene(args, motion: bool = True) -> Scene:
    """The command line's scene; ``motion``: its camera moving as --camera-velocity /
    --camera-orbit say (``animate`` moves each frame's camera instead)."""
    scene = preset(args.preset)
    if args.spin is not None:
        scene.spin = float_arg("spin", args.spin)
    if args.camera is not None:
        scene.camera = parse_camera(args.camera)
    if args.no_disk:
        scene.disk = None
    elif args.disk is not None:
        r_in, r_out = parse_disk(args.disk)
        scene.disk = Disk(r_in=r_in, r_out=r_out) if scene.disk is None else replace(scene.disk, r_in=r_in, r_out=r_out)
    if args.mass is not None:
        scene.mass_msun = float_arg("mass", args.mass)
    if args.mdot is not None:
        scene.mdot_msun_per_yr = float_arg("mdot", args.mdot)
    if scene.disk is not None:
        d = scene.disk
        if args.disk_texture is not None:
            d.texture = args.disk_texture
            if args.disk_mode is None and d.mode != "blackbody":
                d.mode = "texture"
        if args.disk_mode is not None:
            d.mode = args.disk_mode
        for name in ("temperature_model", "redshift", "intensity", "lensing", "texture_filter"):
            if getattr(args, name) is not None:
                setattr(d, name, getattr(args, name))
        if args.disk_exposure is not None:
            d.exposure = float_arg("disk-exposure", args.disk_exposure)
        if args.no_auto_exposure:
            d.auto_exposure = False
        if args.disk_opacity is not None:
            d.opacity = float_arg("disk-opacity", args.disk_opacity)
        if args.plunging:
            d.plunging = True
        if args.plunging_temperature is not None:
            d.plunging_temperature = float_arg("plunging-temperature", args.plunging_temperature)
    if args.sky is not None:
        scene.sky = args.sky
    return moved(scene, motion_of(args)) if motion else scene


# The camera options a projection does not read (kernels/projection.py): given on the command line,
# they would change nothing, so they are refused rather than ignored.
UNUSED_CAMERA_OPTIONS = {
    "equirect": ("fov", "lens", "sensor", "sensor_fit", "shift_x", "shift_y", "pixel_aspect", "ortho_scale"),
    "pinhole": ("ortho_scale",),
    "fisheye-equidistant": ("lens", "sensor", "sensor_fit", "ortho_scale"),
    "fisheye-equisolid": ("ortho_scale",),
    "orthographic": ("fov", "lens", "sensor"),
}


GRID_OPTIONS = ("min_level", "max_level", "deform_bound")  # read by --method grid only


def flags(dests: list[str]) -> str:
    """argparse destinations as the command line spells them: ``--min-level, --deform-bound``."""
    return ", ".join("--" + n.replace("_", "-") for n in dests)


def check_unused_options(args) -> None:
    """Refuse camera options that ``--projection`` ignores, --fov given with --lens, and the grid's
    options given to a per-pixel render."""
    given = [n for n in UNUSED_CAMERA_OPTIONS.get(args.projection, ()) if getattr(args, n) is not None]
    if given:
        uses = {"equirect": "sees all 360 degrees", "orthographic": "spans its --ortho-scale"}.get(
            args.projection, "spans its --fov" if "ortho_scale" not in given else "is no orthographic one")
        raise CliError(f"{flags(given)} {'does' if len(given) == 1 else 'do'} not apply to the {args.projection} projection "
                       f"(it {uses}); see --projection")
    if args.fov is not None and args.lens is not None:
        raise CliError("--lens replaces --fov: give one of them")
    explicit = getattr(args, "quality_explicit", None)  # with --quality: what the command line gave itself
    levels = [n for n in GRID_OPTIONS if getattr(args, n) is not None and (explicit is None or n in explicit)]
    if levels and args.method != "grid":
        raise CliError(f"{flags(levels)} {'shapes' if len(levels) == 1 else 'shape'} the adaptive grid: add --method grid")


def build_settings(args) -> RenderSettings:
    check_unused_options(args)
    sensor = (36.0, 24.0) if args.sensor is None else tuple(float_arg("sensor", t) for t in args.sensor.split(","))
    if len(sensor) != 2:
        raise CliError(f"--sensor expects WIDTH,HEIGHT in mm, got {args.sensor!r}")
    return RenderSettings(
        width=int_arg("width", args.width),
        height=int_arg("height", args.height),
        projection=args.projection,
        fov_deg=60.0 if args.fov is None else float_arg("fov", args.fov),
        precision=args.precision or "float64",
        device=args.device,
        tolerance=None if args.tolerance is None else float_arg("tolerance", args.tolerance),
        max_steps=int_arg("max-steps", args.max_steps),
        method=args.method,
        min_level=None if args.min_level is None else int_arg("min-level", args.min_level),
        max_level=None if args.max_level is None else int_arg("max-level", args.max_level),
        deform_bound=None if args.deform_bound is None else float_arg("deform-bound", args.deform_bound),
        sensor_fit=args.sensor_fit or "horizontal",
        lens_mm=None if args.lens is None else float_arg("lens", args.lens),
        sensor_width_mm=sensor[0],
        sensor_height_mm=sensor[1],
        shift_x=0.0 if args.shift_x is None else float_arg("shift-x", args.shift_x),
        shift_y=0.0 if args.shift_y is None else float_arg("shift-y", args.shift_y),
        ortho_scale=None if args.ortho_scale is None else float_arg("ortho-scale", args.ortho_scale),
        pixel_aspect=1.0 if args.pixel_aspect is None else float_arg("pixel-aspect", args.pixel_aspect),
        margin=int_arg("margin", args.margin),
        look=parse_look(args.look),
        samples=int_arg("samples", args.samples),
    )


def parse_look(text: str | None) -> tuple[float, ...] | None:
    """``--look``: YAW,PITCH,ROLL in degrees (projection.look_matrix) or 9 numbers (a matrix)."""
    from .projection import check_look, look_matrix

    if text is None:
        return None
    parts = [float_arg("look", t) for t in text.split(",")]
    if len(parts) == 3:
        return look_matrix(*parts)
    if len(parts) != 9:
        raise CliError(f"--look expects YAW,PITCH,ROLL or 9 numbers, got {text!r}")
    try:
        return check_look(parts)
    except ValueError as e:
        raise CliError(f"--look: {e}") from None
