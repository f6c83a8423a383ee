"""Command line: ``python -m kernels render|animate ...`` (the benchmarks: ``python -m bench``).

Bad input exits with status 2 and one line on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
import time
from dataclasses import replace

from . import api
from .api import camera_path, install_shipped_kernels  # noqa: F401  (the command line's own names too)
from .cli_args import (
    CliError,
    Parser,
    add_scene_args,
    add_settings_args,
    build_scene,
    build_settings,
    count,
    flags,
    float_arg,
    int_arg,
    motion_of,
    moved,
    parse_camera,
)
from .scene import Camera, RenderSettings, Scene, ValidationError, preset

EXIT_USAGE = 2
DEFAULT_IPD = "0.0136"  # M: 0.065 m when the hole is 10 m across at a = 0.999 (render --ipd's help)


class _ProgressBar:
    def __init__(self, stream=sys.stderr, width: int = 40):
        self.stream = stream
        self.width = width
        self.enabled = stream.isatty()
        self.t0 = time.perf_counter()

    def __call__(self, fraction: float) -> bool:
        if self.enabled:
            n = int(round(fraction * self.width))
            dt = time.perf_counter() - self.t0
            self.stream.write(f"\rtracing [{'#' * n}{'.' * (self.width - n)}] {100 * fraction:5.1f}% {dt:6.1f}s")
            if fraction >= 1.0:
                self.stream.write("\n")
            self.stream.flush()
        return True


def cmd_render(args) -> int:
    from .io import write_png

    scene = build_scene(args)
    settings, choice = _settle_precision(args, [scene], build_settings(args))
    out = args.out
    ext = os.path.splitext(out)[1].lower()
    if ext not in (".exr", ".png"):
        raise CliError(f"--out must end in .exr or .png, got {out!r}")
    aovs = _parse_aovs(args.aov)
    _check_outputs(args, ext, aovs)
    if args.exposure is None:  # None only so that _check_outputs can tell an --exposure given for nothing
        args.exposure = 0.0
    if args.stereo != "off":
        return _render_stereo(args, scene, settings, out, ext, aovs)
    t0 = time.perf_counter()
    result = api.render(scene, settings, progress=_ProgressBar())
    total_ms = 1e3 * (time.perf_counter() - t0)
    result.metadata["total_ms"] = total_ms
    result.metadata["precision_choice"] = choice.as_dict()  # the CLI's (a preset's precision may have been replaced)
    if ext == ".exr":
        chosen = {k: result.aovs[k] for k in aovs}
        api.write_exr(out, result.beauty, chosen, result.metadata)
        if args.preview:
            write_png(os.path.splitext(out)[0] + ".png", result.beauty, args.exposure)
    else:
        write_png(out, result.beauty, args.exposure)
    s = result.stats
    print(
        f"wrote {out}: {settings.width}x{settings.height} {result.metadata['variant']} "
        f"trace {s['trace_ms']:.0f} ms, total {total_ms:.0f} ms; "
        f"escaped {s['escaped_fraction']:.3f} horizon {s['horizon_fraction']:.3f} "
        f"disk {s['disk_fraction']:.3f} unresolved {s['unresolved_fraction']:.2e}"
        + (f"; grid: {s['rays_traced']} rays ({s['pixel_rays_ratio']:.1f}x fewer than per pixel)" if "rays_traced" in s else "")
        + (f"; edge AA: {s['aa_edge_pixels']} pixels, {s['aa_rays']} rays" if s.get("aa_rays") else "")
    )
    return 0


STEREO_OPTIONS = ("ipd", "convergence", "convergence_mode", "pivot")


def _check_outputs(args, ext: str, aovs: list[str]) -> None:
    """Refuse ``render`` options that its outputs would not use (rather than ignore them)."""
    if aovs and ext == ".png":
        raise CliError("--aov needs an .exr --out: a PNG holds the beauty alone")
    if args.preview and ext == ".png":
        raise CliError("--preview writes a PNG beside an .exr --out; this --out is a PNG already")
    if args.exposure is not None:
        if not math.isfinite(args.exposure):
            raise CliError(f"--exposure must be finite (stops), got {args.exposure}")
        if ext == ".exr" and not args.preview and args.stereo == "off":
            raise CliError("--exposure sets a PNG's exposure: add --preview, or write a .png")
    if args.stereo == "off":
        given = [n for n in STEREO_OPTIONS if getattr(args, n) is not None]
        if given:
            raise CliError(f"{flags(given)} {'applies' if len(given) == 1 else 'apply'} to stereo renders: add --stereo eyes, ods or warped")


def _render_stereo(args, scene: Scene, settings: RenderSettings, out: str, ext: str, aovs: list[str]) -> int:
    """``render --stereo eyes|ods``: a multi-view EXR (views left, right; every AOV per view) and
    a top-bottom PNG beside it (left on top); a .png ``--out`` gets the top-bottom PNG alone."""
    from .io import write_top_bottom_png

    given = {n: getattr(args, n) for n in ("convergence_mode", "pivot") if getattr(args, n) is not None}  # else Stereo's
    rig = api.Stereo(
        ipd=float_arg("ipd", args.ipd or DEFAULT_IPD),
        convergence=None if args.convergence is None else float_arg("convergence", args.convergence), **given,
    )  # fmt: skip
    if args.stereo == "warped" and aovs:
        raise ValidationError("--stereo warped writes the beauty alone (a warp of the mono image): drop --aov, or use eyes")
    if args.stereo in ("ods", "warped") and settings.samples != 1:
        settings = replace(settings, samples=1)  # per-ray origins: no edge supersampling
        print(f"note: --stereo {args.stereo} traces one ray per pixel (no edge anti-aliasing, --samples 1)", flush=True)
    t0 = time.perf_counter()
    pair = api.render_stereo(scene, settings, rig, args.stereo, progress=_ProgressBar(), aovs=aovs)
    total_ms = 1e3 * (time.perf_counter() - t0)
    png = out if ext == ".png" else os.path.splitext(out)[0] + ".png"
    if ext == ".exr":
        meta = {**pair["left"].metadata, "total_ms": total_ms, "right_camera": pair["right"].metadata.get("camera")}
        api.write_multiview_exr(out, {eye: (r.beauty, {k: r.aovs[k] for k in aovs}) for eye, r in pair.items()}, meta)
    write_top_bottom_png(png, pair["left"].beauty, pair["right"].beauty, args.exposure)
    trace = sum(r.stats["trace_ms"] for r in pair.values()) if args.stereo != "warped" else pair["left"].stats["trace_ms"]  # one trace
    print(
        f"wrote {out if ext == '.exr' else png}{' and ' + png if ext == '.exr' else ''}: stereo {args.stereo} "
        f"ipd {rig.ipd:g} M, 2 x {settings.width}x{settings.height}, trace {trace:.0f} ms, total {total_ms:.0f} ms"
    )
    return 0


def _parse_aovs(spec: list[str] | None) -> list[str]:
    AOV_NAMES = api.AOV_NAMES
    names: list[str] = []
    for item in spec or []:
        for name in item.split(","):
            name = name.strip()
            if name == "all":
                names.extend(AOV_NAMES)
            elif name:
                if name not in AOV_NAMES:
                    raise CliError(f"unknown AOV {name!r}; choose from {', '.join(AOV_NAMES)} or all")
                names.append(name)
    return list(dict.fromkeys(names))


def read_path(path: str) -> tuple[list[Camera], list[float | None], list[tuple[str, object] | None]]:
    """A camera path file: a JSON list with one entry per frame, ``{"camera": [r, theta, phi]}``
    (radians) and optionally ``"spin": a`` and the camera's motion, ``"velocity": [b_r, b_theta,
    b_phi]`` (units of c, relative to the ZAMO; docs/MOTION.md) or ``"orbit": "prograde"`` /
    ``"retrograde"``. Returns the cameras, the spins (None: the scene's) and the motions (None:
    the command line's, ``cli_args.motion_of``)."""
    import json

    try:
        with open(path) as f:
            frames = json.load(f)
    except (OSError, ValueError) as e:
        raise CliError(f"cannot read the path {path}: {e}") from None
    if not isinstance(frames, list) or not frames:
        raise CliError(f"{path}: a path is a non-empty JSON list of frames")
    cameras, spins, motions = [], [], []
    for k, entry in enumerate(frames):
        cam = entry.get("camera") if isinstance(entry, dict) else None
        if not (isinstance(cam, list) and len(cam) == 3 and all(isinstance(v, (int, float)) for v in cam)):
            raise CliError(f"{path}: frame {k} needs \"camera\": [r, theta, phi] (numbers), got {entry!r}")
        spin = entry.get("spin")
        if spin is not None and not isinstance(spin, (int, float)):
            raise CliError(f"{path}: frame {k}: spin must be a number, got {spin!r}")
        velocity, orbit = entry.get("velocity"), entry.get("orbit")
        if velocity is not None and orbit is not None:
            raise CliError(f"{path}: frame {k}: give \"velocity\" or \"orbit\", not both")
        if velocity is not None and not (
            isinstance(velocity, list) and len(velocity) == 3 and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in velocity)
        ):  # fmt: skip
            raise CliError(f"{path}: frame {k}: velocity must be [b_r, b_theta, b_phi] (numbers, units of c), got {velocity!r}")
        if orbit is not None and orbit not in ("prograde", "retrograde"):
            raise CliError(f"{path}: frame {k}: orbit must be \"prograde\" or \"retrograde\", got {orbit!r}")
        cameras.append(Camera(*map(float, cam)))
        spins.append(None if spin is None else float(spin))
        motions.append(("velocity", tuple(map(float, velocity))) if velocity is not None else ("orbit", orbit) if orbit is not None else None)
    return cameras, spins, motions


def frame_path(pattern: str, frame: int) -> str:
    """``pattern`` with its last run of ``#`` replaced by the zero-padded frame number."""
    run = list(re.finditer(r"#+", pattern))[-1]
    return f"{pattern[: run.start()]}{frame:0{len(run.group())}d}{pattern[run.end() :]}"


def cmd_animate(args) -> int:
    """Render a camera path frame by frame with one engine session (set-up kept on the device)
    and EXRs written on a background thread; ``--report`` writes the timings as JSON."""
    import json

    import numpy as np

    from .io import ExrWriter, default_writers
    from .variant import device_name

    base = build_scene(args, motion=False)  # each frame's camera moves on its own (below)
    settings = build_settings(args)
    if args.path is not None:
        if args.start or args.end:
            raise CliError("--path gives every frame's camera: leave out --from and --to")
        cameras, spins, motions = read_path(args.path)
        frames = len(cameras)
    else:
        frames = int_arg("frames", args.frames)
        if frames < 1:
            raise CliError(f"--frames must be at least 1, got {frames}")
    if args.out is not None:
        if not args.out.endswith(".exr") or "#" not in os.path.basename(args.out):
            raise CliError(f"--out must be a frame pattern ending in .exr with a run of '#', got {args.out!r}")
    if args.path is None:
        start = parse_camera(args.start) if args.start else base.camera
        end = parse_camera(args.end) if args.end else start
        cameras, spins, motions = camera_path(start, end, frames), [None] * frames, [None] * frames
    aovs = _parse_aovs(args.aov)
    given = motion_of(args)  # every frame's motion unless its path entry has its own
    if aovs and not args.out:
        raise CliError("--aov names channels of the written frames: add --out")
    scenes = []
    for k, (cam, spin, motion) in enumerate(zip(cameras, spins, motions)):
        scene = replace(base, camera=cam) if spin is None else replace(base, camera=cam, spin=spin)
        scene = moved(scene, given if motion is None else motion, f"frame {k}: ")
        try:
            api.validate(scene, settings)
        except ValidationError as e:
            raise CliError(f"frame {k}: {e}") from None
        scenes.append(scene)
    settings, _ = _settle_precision(args, scenes, settings)
    variant = api.resolve_variant(settings.device, settings.precision)
    spaced = args.error_bound is not None or args.frames_per_grid is not None
    if spaced and settings.method != "grid":
        raise CliError("--error-bound and --frames-per-grid space stored grids: use --method grid")
    if args.writers is not None and not args.out:
        raise CliError("--writers sets the EXR writer threads: add --out")
    choice = api.choose_sequence(
        scenes, settings, args.sequence,
        None if args.error_bound is None else float_arg("error-bound", args.error_bound),
        None if args.frames_per_grid is None else int_arg("frames-per-grid", args.frames_per_grid),
    )  # fmt: skip
    print(choice.message, flush=True)
    writers = default_writers() if args.writers is None else args.writers
    # a page-locked buffer for every frame the writers may hold, and one for the frame being made
    session = api.Session(host_buffers=2 * writers + 1)
    writer = ExrWriter(depth=writers, workers=writers) if args.out else None
    per_frame = []
    path_report = None
    t_start = time.perf_counter()
    run = None

    def on_frame(k, result):
        if writer is not None:
            writer.submit(frame_path(args.out, k), result.beauty, {n: result.aovs[n] for n in aovs}, result.metadata)
        st = result.stats
        if "keys" in st:  # made between stored grids (kernels/paths/schedule.py)
            per_frame.append({"frame": k, "wall_ms": st["wall_ms"], "frame_ms": st["frame_ms"],
                              "keys": st["keys"], "alpha": st["alpha"], "aa_rays": st.get("aa_rays", 0)})  # fmt: skip
        else:
            per_frame.append({
                "frame": k, "wall_ms": st["wall_ms"], "trace_ms": st["trace_ms"],
                "frame_ms": st.get("frame_ms", st.get("shade_ms")), "setup_ms": st["setup_ms"],
                "rays": st.get("rays_traced", settings.width * settings.height), "aa_rays": st.get("aa_rays", 0),
            })  # fmt: skip

    try:  # frames as the EXR stores them (float16)
        run = api.render_frames(scenes, settings, choice, on_frame, session=session, aovs=aovs, beauty_dtype="float16")
    finally:
        if writer is not None:
            writer.close()
    if run.path is not None:
        r = run.path.report
        path_report = {"grids": run.keys, "grid_ms": r.grid_ms, "rays_traced": r.rays_traced, "probe_rays": r.probe_rays,
                       "aa_rays": r.aa_rays, "probes": r.probes, "mean_grid_ms": float(np.mean(r.grid_ms)) if r.grid_ms else 0.0,
                       "summary_ms": r.summary_ms, "test_ms": r.test_ms, "test_frames": r.test_frames,
                       "reused_frames": r.reused_frames, "exact_from": run.switched_at, "exact_because": run.switch_reason}  # fmt: skip
        if run.switched_at is not None:
            print(f"exact frames from frame {run.switched_at}: {run.switch_reason}", flush=True)
    total_s = time.perf_counter() - t_start
    later = [f["wall_ms"] for f in per_frame[1:]] or [per_frame[0]["wall_ms"]]
    report = {
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "device": variant.device, "card": device_name(variant),
        "width": settings.width, "height": settings.height, "method": settings.method, "precision": settings.precision,
        "frames": frames, "wrote": args.out is not None, "total_s": total_s, "fps": frames / total_s,
        "first_frame_ms": per_frame[0]["wall_ms"], "median_later_frame_ms": float(sorted(later)[len(later) // 2]),
        "write_s_on_writer_thread": writer.seconds if writer is not None else 0.0,
        "writers": writers if writer is not None else 0, "per_frame": per_frame,
    }  # fmt: skip
    report["sequence_choice"] = choice.as_dict()
    if path_report is not None:
        report["path"] = path_report
    if args.report:
        os.makedirs(os.path.dirname(os.path.abspath(args.report)), exist_ok=True)
        with open(args.report, "w") as f:
            json.dump(report, f, indent=1)
    print(
        f"{frames} frames {settings.width}x{settings.height} {settings.method} {variant}: {report['fps']:.2f} frames/s "
        f"(first {report['first_frame_ms']:.0f} ms, then {report['median_later_frame_ms']:.1f} ms median)"
        + (f"; {len(path_report['grids'])} grids at frames {path_report['grids']}" if path_report else "")
        + (f"; wrote {args.out}" if args.out else "")
    )
    return 0


def _settle_precision(args, scenes: list[Scene], settings: RenderSettings):
    """(settings, choice): the precision and tolerance for these frames (kernels/autoprecision.py),
    printed; a ``--quality`` preset's precision counts as a preset's, not as the user's."""
    from .autoprecision import settle_frames  # several frames: not the engine API's one-scene settle

    source = None  # the user's: auto, or float32/float64 kept
    if getattr(args, "quality", None) and "precision" not in getattr(args, "quality_explicit", ()):
        source = "preset"
    elif args.precision is None:
        source = "default"
    settings, choice = settle_frames(scenes, settings, source)
    print(choice.message)
    if choice.warning:
        print(f"warning: {choice.warning}", file=sys.stderr)
    status = getattr(args, "kernel_status", None)
    if status is not None and status.pending(settings.precision):
        print(status.message(settings.precision), flush=True)
    return settings, choice


def apply_quality(args, argv: list[str]) -> None:
    """Set the render arguments of tier ``args.quality`` (kernels/quality.py; the tiers of the device
    the render runs on) that ``argv`` does not give explicitly (a knob's argument has the knob's name)."""
    given = Parser(add_help=False)
    add_scene_args(given)
    add_settings_args(given, 1024, 512)
    for action in given._actions:
        action.default = argparse.SUPPRESS  # what parses is only what the command line gave
    explicit = vars(given.parse_known_args(argv[1:])[0])
    args.quality_explicit = set(explicit)
    device = api.resolve_variant(getattr(args, "device", None)).device
    for knob, value in api.quality.knobs(args.quality, device=device).items():
        if knob not in explicit:
            setattr(args, knob, None if value is None else str(value))


def make_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="python -m kernels", description="Kerr black-hole renderer")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    r = sub.add_parser("render", help="render a scene to EXR/PNG")
    add_scene_args(r)
    add_settings_args(r, 1024, 512)
    r.add_argument("--out", default="out/render.exr", help="output .exr or .png")
    r.add_argument("--aov", action="append", help="extra EXR channels (comma separated, or 'all')")
    r.add_argument("--preview", action="store_true", help="with .exr: also write a PNG preview beside it")
    r.add_argument("--exposure", type=float, default=None, help="PNG exposure in stops (default 0)")
    r.add_argument("--stereo", choices=("off", "eyes", "ods", "warped"), default="off",
                   help="eyes: a camera per eye; ods: omni-directional stereo for equirect; warped: the thesis' warp of one "
                        "trace, pinhole (kernels/stereo.py, docs/STEREO.md); "
                        "writes a multi-view EXR (views left, right) and a top-bottom PNG, left on top")
    r.add_argument("--ipd", default=None, help="stereo: interocular distance in M (default: 0.065 m when the hole is 10 m across at a = 0.999)")
    r.add_argument("--convergence", default=None, help="stereo: convergence distance in M (default: the camera's r)")
    r.add_argument("--convergence-mode", choices=("off-axis", "parallel", "toe-in"), default=None,
                   help="stereo: as Blender's camera stereo (ods: anything but parallel turns rays to meet at --convergence)")
    r.add_argument("--pivot", choices=("center", "left", "right"), default=None,
                   help="stereo: the eye that stays at the camera, as Blender's stereo pivot (center: neither)")
    r.add_argument("--quality", choices=api.quality.TIERS, default=None,
                   help="measured preset of method, precision, tolerance, samples and grid levels (kernels/data/"
                        "quality.json); flags given explicitly override it")
    r.set_defaults(func=cmd_render)
    a = sub.add_parser("animate", help="render a camera path (one session, EXRs written in the background)")
    add_scene_args(a)
    add_settings_args(a, 1024, 512)
    a.add_argument("--from", dest="start", help="first camera R,THETA,PHI (default: --camera / the preset's)")
    a.add_argument("--to", dest="end", help="last camera R,THETA,PHI (default: the first); straight in r, theta, phi")
    a.add_argument("--frames", default="2", help="number of frames, both ends included")
    a.add_argument("--path", default=None,
                   help='JSON list of frames, each {"camera": [r, theta, phi], "spin": a, "velocity": [b_r, b_theta, b_phi] or '
                        '"orbit": "prograde"|"retrograde" (each optional)}, instead of --from/--to')
    a.add_argument("--out", default=None, help="frame pattern, e.g. out/anim/frame_####.exr (frames from 0); none: render only")
    a.add_argument("--aov", action="append", help="extra EXR channels (comma separated, or 'all')")
    a.add_argument("--report", default=None, help="write timings as JSON here")
    a.add_argument("--writers", type=count, default=None,
                   help="EXR writer threads, each with a frame in flight and one queued (default: half the cores, at "
                        "most 4; a many-core host writing 4K frames may want more, at 2 page-locked frames each)")
    a.add_argument("--sequence", choices=api.SEQUENCES, default="auto",
                   help="exact: every frame rendered on its own (its own grid, or per pixel); grids: frames made between "
                        "stored grids traced at a few key frames (grid method); auto (default): exact unless stored grids "
                        "are measured cheaper for this device, size, precision and spacing (kernels/data/sequence.json, "
                        "kernels/paths/choose.py); the choice and its reason are printed")
    a.add_argument("--error-bound", default=None,
                   help="stored grids (--sequence grids or auto): spaced so that interpolation adds at most this mean sRGB "
                        f"error (0..1; default {api.DEFAULT_ERROR_BOUND:.4g}, one 8-bit level); grid method")
    a.add_argument("--frames-per-grid", default=None,
                   help="stored grids (--sequence grids or auto): a grid every K frames, the others interpolated; grid method")
    a.set_defaults(func=cmd_animate)
    return parser


def main(argv: list[str] | None = None) -> int:
    try:
        args = make_parser().parse_args(argv)
        if getattr(args, "quality", None):
            apply_quality(args, sys.argv[1:] if argv is None else argv)
        if hasattr(args, "device"):
            settles = args.func in (cmd_render, cmd_animate)  # _settle_precision says it
            args.kernel_status = install_shipped_kernels(args.device, say=not settles)
        return args.func(args)
    except (CliError, ValidationError, api.VariantError, api.SkyError, api.OutputError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except api.RenderCancelled:
        print("cancelled", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
