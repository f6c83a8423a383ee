"""The extremes matrix: numerical health at the corners of the parameter space.

    python -m bench.extremes --device cpu --out docs/bench/<date>_cpu_extremes.json \
        --rule-out kernels/data/precision.json --figures docs/figures/extremes

Cells: spin a × camera r × camera θ. a ∈ {0, ±0.5, 0.9, 0.99, 0.999, 0.9999}; r log-spaced from
r₊ + 0.05 to 1e4 (per spin: the first column sits 0.05 M outside that spin's horizon); θ from 1e-4
to exactly π/2. Each cell is the scene a, camera (r, θ, 0), a black-body disk from the ISCO to
``DISK_R_OUT`` and the built-in star field, seen through two views:

- ``sky``: an equirectangular 360° image (``SKY_SIZE``): every direction, so the unresolved
  rays (which live near the horizon and along the axis) and the fates are counted over the sphere.
- ``framed``: a pinhole (``FRAMED_SIZE``) whose horizontal field spans ±``FRAME_M`` M around the
  hole (2·atan(FRAME_M/r), at most ``FRAMED_MAX_FOV`` degrees): the narrow view of a distant camera,
  where every pixel's ray passes the hole and lensing amplifies the integrator's error.

Every view is traced with each setting of ``SETTINGS`` (precision × tolerance) and with the
reference, float64 at tolerance 1e-12 (the same reference as ``python -m bench.tradeoff``), in
the same run. Per setting and view the JSON holds:

- ``unresolved_fraction``: rays that ended neither escaped, in the horizon nor on the disk (fate 3);
- ``ham_p99``, ``ham_max``: the relative |H| at the ray's end (kernels/geodesic.hamiltonian_rel:
  H = 0 on a null ray, relative to its largest terms), over the resolved rays;
- ``carter_p99``, ``carter_max``: the drift of Carter's constant, |Q(end) − q|/(p_θ² + cos²θ
  (b²/sin²θ + a²)), Q(end) = p_θ² + cos²θ (b²/sin²θ − a²) from the ray's end state in float64
  ([Car68] via [JvTFT15] Eq. A.13; the same normalisation as H: the sum of the terms' magnitudes);
- against the reference: ``sky_angle_p99_rad`` (great circle, pixels that escaped in both),
  ``sky_px_p99`` (the same over the view's pixel angle, kernels.projection.Projection.pixel_angle:
  the error against the camera's pixel), ``sky_footprint_p99`` (over the angle
  to the neighbouring pixels' reference directions: how far the image itself moves, in pixels),
  ``fate_mismatch_fraction`` and its ``_off_edge`` part, ``srgb_mean_abs`` / ``srgb_p99_abs`` of
  the beauty's 8-bit sRGB preview (0..1), and ``trace_ms``;
- ``nonfinite``: non-finite values in the beauty and in the resolved rays' records (must be 0).

A cell the engine refuses (a camera on the equator inside the disk) records the message.

``--rule-out`` writes the precision rule's table (kernels/autoprecision.py reads it): per setting
and per matrix radius, the worst sky-direction error p99 over spins, θ and both views, the worst
off-edge fate mismatch and unresolved excess over the reference, and the setting's relative cost.
Figures (``--figures``, OpenImageIO; the GPU machine can skip them and draw them later with
``--plot FILE.json``): one heat map per quantity, a panel per spin and precision.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

import numpy as np
import warp as wp

from bench.common import commit, header, write_json
from bench.errors import REFERENCE, angle_between, image_error, off_edge
from kernels.metric import horizon_radius
from kernels.pipeline import resolve_render
from kernels.pixel import shade
from kernels.projection import Projection
from kernels.results import to_host
from kernels.scene import Camera, Disk, RenderSettings, Scene, ValidationError
from kernels.session import Session
from kernels.tracer import Tracer
from kernels.variant import device_name, resolve_variant

SPINS = (0.0, 0.5, -0.5, 0.9, 0.99, 0.999, 0.9999)
R_MAX = 1.0e4
R_HORIZON_GAP = 0.05  # first column: r₊ + 0.05 M
N_R = 6
THETAS = (1.0e-4, 1.0e-2, 0.2, 0.7, 1.2, 0.5 * math.pi)  # the last exactly π/2 (float)
SETTINGS = (
    ("float32", 1e-3), ("float32", 1e-4), ("float32", 1e-5), ("float32", 1e-6),
    ("float64", 1e-6), ("float64", 1e-8), ("float64", 1e-10),
)  # fmt: skip
FIGURE_SETTINGS = (("float32", 1e-5), ("float64", 1e-8))  # the precisions' defaults (kernels/variant.CONSTANTS)
DISK_R_OUT = 20.0
SKY_SIZE = (64, 32)
FRAMED_SIZE = (32, 32)
FRAME_M = 12.0  # the framed view spans ±12 M around the hole (the shadow's ~5 M radius and the inner disk)
FRAMED_MAX_FOV = 120.0
UNRESOLVED = 3  # kernels.enums.Fate.UNRESOLVED
ESCAPED = 0


def radii(spin: float, n: int = N_R) -> list[float]:
    """n camera radii, log-spaced from r₊ + 0.05 to 1e4 (both included)."""
    r0 = horizon_radius(spin) + R_HORIZON_GAP
    return [float(r0 * (R_MAX / r0) ** (k / (n - 1))) for k in range(n)]


def framed_fov(r: float) -> float:
    return min(FRAMED_MAX_FOV, math.degrees(2.0 * math.atan(FRAME_M / r)))


def cell_scene(spin: float, r: float, theta: float) -> Scene:
    return Scene(spin=spin, camera=Camera(r, theta, 0.0), disk=Disk(None, DISK_R_OUT))


def view_settings(view: str, r: float, precision: str, tolerance: float, device: str, sizes: dict) -> RenderSettings:
    w, h = sizes[view]
    cam = {"projection": "equirect"} if view == "sky" else {"projection": "pinhole", "fov_deg": framed_fov(r)}
    return RenderSettings(width=w, height=h, precision=precision, tolerance=tolerance, device=device, samples=1, **cam)


def trace_view(scene: Scene, settings: RenderSettings, session: Session) -> dict:
    """Beauty, the ray records (host, float64) and the trace time of one view."""
    from kernels.textures import SceneTextures

    res = resolve_render(scene, settings)
    textures = SceneTextures(res, cache=session.textures)
    projection = Projection.of(settings)
    looks = session.buffer(("looks", res.variant.device, res.variant.precision, projection), lambda: projection.pixel_looks(res.variant))
    tracer = Tracer(res)
    wp.synchronize_device(settings.device)
    t0 = time.perf_counter()
    batch = tracer.trace(looks)
    ms = 1e3 * (time.perf_counter() - t0)
    rgba, _ = shade(textures, batch, projection)
    rec = {k: np.asarray(v, np.float64) for k, v in batch.numpy().items() if k in ("fate", "sky", "consts", "ham", "final")}
    h, w = settings.height, settings.width
    return {"beauty": to_host(rgba).reshape(h, w, 4), "rec": rec, "ms": ms, "shape": (h, w),
            "pixel_angle": projection.pixel_angle, "wraps": projection.wraps}  # fmt: skip


def carter_drift(rec: dict, spin: float) -> np.ndarray:
    """|Q(end) − q| over the magnitude of Q's terms, per ray (module docstring)."""
    th, pth = rec["final"][:, 1], rec["final"][:, 4]
    b, q = rec["consts"][:, 0], rec["consts"][:, 1]
    s2 = np.maximum(np.sin(th) ** 2, 1e-300)
    c2 = np.cos(th) ** 2
    k = c2 * b * b / s2
    q_end = pth * pth + k - c2 * spin * spin
    scale = pth * pth + k + c2 * spin * spin
    return np.abs(q_end - q) / np.maximum(scale, 1e-300)


def health(v: dict, spin: float) -> dict:
    """The view's own health: unresolved rays, H and Q drift, non-finite values."""
    rec = v["rec"]
    fate = rec["fate"].astype(int)
    ok = fate != UNRESOLVED
    out = {"unresolved_fraction": float(np.mean(~ok))}
    bad = int(np.count_nonzero(~np.isfinite(v["beauty"])))
    for key in ("sky", "final", "consts", "ham"):
        bad += int(np.count_nonzero(~np.isfinite(rec[key][ok])))
    out["nonfinite"] = bad
    if ok.any():
        ham = rec["ham"][ok]
        qd = carter_drift(rec, spin)[ok]
        out.update(ham_p99=float(np.percentile(ham, 99)), ham_max=float(ham.max()),
                   carter_p99=float(np.percentile(qd, 99)), carter_max=float(qd.max()))  # fmt: skip
    return out


def footprint(sky: np.ndarray, escaped: np.ndarray, shape: tuple[int, int], wraps: bool) -> np.ndarray:
    """Per pixel, the largest great-circle angle to its four neighbours' directions (those that
    escaped; inf where none did): how much sky one pixel spans, lensing included. Rows do not wrap;
    columns wrap in a 360° image."""
    h, w = shape
    th, ph = sky[:, 0].reshape(h, w), sky[:, 1].reshape(h, w)
    esc = escaped.reshape(h, w)
    fp = np.zeros((h, w))
    have = np.zeros((h, w), bool)
    for axis, step in ((0, 1), (0, -1), (1, 1), (1, -1)):
        if (h, w)[axis] < 2:
            continue
        th2, ph2, esc2 = (np.roll(x, -step, axis) for x in (th, ph, esc))
        valid = esc & esc2
        if not (wraps and axis == 1):  # no neighbour beyond the first/last row (column)
            edge = -1 if step == 1 else 0
            if axis == 0:
                valid[edge, :] = False
            else:
                valid[:, edge] = False
        d = angle_between(th, ph, th2, ph2)
        fp = np.where(valid, np.maximum(fp, d), fp)
        have |= valid
    return np.where(have & (fp > 0.0), fp, np.inf).ravel()


def compare(v: dict, ref: dict) -> dict:
    """Errors of view ``v`` against the reference view (module docstring)."""
    f, fr = v["rec"]["fate"].astype(int), ref["rec"]["fate"].astype(int)
    h, w = v["shape"]
    edge_free = off_edge(fr.reshape(h, w))
    if not v["wraps"]:
        edge_free[:, 0] = edge_free[:, -1] = False
    out = {f"srgb_{k}": x for k, x in image_error(v["beauty"], ref["beauty"]).items() if k != "psnr_db"}
    out["fate_mismatch_fraction"] = float(np.mean(f != fr))
    out["fate_mismatch_off_edge_fraction"] = float(np.mean((f != fr) & edge_free.ravel()))
    sky = (f == ESCAPED) & (fr == ESCAPED)
    if sky.any():
        s, sr = v["rec"]["sky"], ref["rec"]["sky"]
        ang = angle_between(s[sky, 0], s[sky, 1], sr[sky, 0], sr[sky, 1])
        fp = footprint(sr, fr == ESCAPED, (h, w), v["wraps"])[sky]
        out.update(sky_angle_p99_rad=float(np.percentile(ang, 99)), sky_angle_max_rad=float(ang.max()),
                   sky_px_p99=float(np.percentile(ang, 99)) / v["pixel_angle"], sky_pixels=int(sky.sum()))  # fmt: skip
        near = np.isfinite(fp)  # a pixel with no escaped neighbour has no footprint to compare with
        if near.any():
            out["sky_footprint_p99"] = float(np.percentile(ang[near] / fp[near], 99))
            out["image_shift_p99_rad"] = out["sky_footprint_p99"] * v["pixel_angle"]
    return out


def run_cell(spin: float, r: float, theta: float, device: str, session: Session, sizes: dict,
             settings=SETTINGS) -> dict:  # fmt: skip
    cell = {"spin": spin, "r": r, "theta": theta, "views": {}}
    scene = cell_scene(spin, r, theta)
    for view in ("sky", "framed"):
        try:
            ref = trace_view(scene, view_settings(view, r, REFERENCE["precision"], REFERENCE["tolerance"], device, sizes), session)
        except ValidationError as e:
            cell["refused"] = str(e)
            return cell
        out = {"reference": {**health(ref, spin), "trace_ms": ref["ms"]}}
        if view == "framed":
            out["fov_deg"] = framed_fov(r)
        out["pixel_angle_rad"] = ref["pixel_angle"]
        for precision, tol in settings:
            v = trace_view(scene, view_settings(view, r, precision, tol, device, sizes), session)
            out[f"{precision}@{tol:g}"] = {**health(v, spin), **compare(v, ref), "trace_ms": v["ms"]}
        cell["views"][view] = out
    return cell


def run_matrix(device: str | None, spins=SPINS, n_r: int = N_R, thetas=THETAS, sizes=None, settings=SETTINGS,
               log=print, checkpoint=None) -> dict:  # fmt: skip
    """The matrix; ``checkpoint(report)``, if given, is called after each spin with what is done so
    far (``partial`` true until the last), so a run cut short keeps its finished spins."""
    variant = resolve_variant(device, "float64")
    sizes = sizes or {"sky": SKY_SIZE, "framed": FRAMED_SIZE}
    report = {
        "tool": "bench/extremes.py", **header(variant),
        "reference": REFERENCE, "settings": [f"{p}@{t:g}" for p, t in settings], "spins": list(spins),
        "thetas": list(thetas), "n_r": n_r, "r_max": R_MAX, "sizes": {k: list(v) for k, v in sizes.items()},
        "frame_m": FRAME_M, "disk": {"r_in": "isco", "r_out": DISK_R_OUT}, "sky": "builtin:stars", "cells": [],
    }  # fmt: skip
    session = Session()
    t0 = time.perf_counter()
    for spin in spins:
        for r in radii(spin, n_r):
            for theta in thetas:
                c = run_cell(spin, r, theta, variant.device, session, sizes, settings)
                report["cells"].append(c)
                if log:
                    log(_cell_line(c))
        report["wall_s"] = time.perf_counter() - t0
        report["partial"] = spin != spins[-1]
        if checkpoint:
            checkpoint(report)
    return report


def _cell_line(c: dict) -> str:
    head = f"a={c['spin']:+.4f} r={c['r']:9.3f} th={c['theta']:.4g}"
    if "refused" in c:
        return f"{head}: refused ({c['refused']})"
    f = c["views"]["framed"]
    parts = [f"{k}: sky {f[k].get('sky_px_p99', float('nan')):.2g}px unres {f[k]['unresolved_fraction']:.2g}" for k in ("float32@1e-05", "float64@1e-08") if k in f]
    return f"{head}: " + "; ".join(parts)


# -- one scene, every setting, and what the precision rule picks for it -------------------------------
def check_scene(scene: Scene, settings: RenderSettings, session: Session | None = None, table=None) -> dict:
    """Every setting of SETTINGS measured on ``scene`` seen through ``settings`` against the
    reference, with the precision rule's verdict on each and its automatic choice (a scene the
    matrix did not use: the rule's test)."""
    from dataclasses import replace

    from kernels.autoprecision import choose

    session = session or Session()
    ref = trace_view(scene, replace(settings, precision=REFERENCE["precision"], tolerance=REFERENCE["tolerance"]), session)
    auto = choose(scene, replace(settings, precision="auto", tolerance=None), table=table)
    out = {"scene": {"spin": scene.spin, "camera": [scene.camera.r, scene.camera.theta, scene.camera.phi],
                     "disk": None if scene.disk is None else [scene.disk.r_in, scene.disk.r_out]},
           "view": {"projection": settings.projection, "fov_deg": settings.fov_deg, "size": [settings.width, settings.height],
                    "look": settings.look},
           "reference": {**health(ref, scene.spin), "trace_ms": ref["ms"]}, "auto": auto.as_dict(), "settings": {}}  # fmt: skip
    for precision, tol in SETTINGS:
        v = trace_view(scene, replace(settings, precision=precision, tolerance=tol), session)
        verdict = choose(scene, replace(settings, precision=precision, tolerance=tol), table=table)
        out["settings"][f"{precision}@{tol:g}"] = {**health(v, scene.spin), **compare(v, ref), "trace_ms": v["ms"],
                                                   "rule_safe": verdict.safe, "rule_predicted_rad": verdict.predicted_rad}  # fmt: skip
    return out


# -- the precision rule's table ----------------------------------------------------------------------
def rule_table(report: dict) -> dict:
    """The precision rule's table (kernels/autoprecision.py): per setting, per matrix radius column
    k and camera angle θ_j, the worst over spins and both views of the image shift p99 (rad at the
    camera: the sky-direction error over the lens's local magnification, ``image_shift_p99_rad``;
    ``sky_views`` counts the views it was measured in: 0 where no ray escaped or the cells were
    refused), of the off-edge fate mismatch, of the unresolved rays beyond the reference's and of the
    non-finite values; and each setting's cost relative to the cheapest (its total trace time
    over the matrix, on the matrix's device)."""
    n_r, thetas = report["n_r"], report["thetas"]
    cells = [c for c in report["cells"] if "refused" not in c]
    table, cost = {}, {}
    for key in report["settings"]:
        grid = []
        for k in range(n_r):
            row = []
            for th in thetas:
                worst = {"image_shift_p99_rad": 0.0, "sky_angle_p99_rad": 0.0, "fate_off_edge": 0.0,
                         "unresolved_excess": 0.0, "nonfinite": 0, "cells": 0, "sky_views": 0}  # fmt: skip
                for c in cells:
                    if c["theta"] != th or not math.isclose(radii(c["spin"], n_r)[k], c["r"], rel_tol=1e-3):  # r rounded in the JSON
                        continue
                    worst["cells"] += 1
                    for v in c["views"].values():
                        e, ref = v[key], v["reference"]
                        worst["sky_views"] += int("image_shift_p99_rad" in e)
                        for q in ("image_shift_p99_rad", "sky_angle_p99_rad"):
                            worst[q] = max(worst[q], e.get(q, 0.0))
                        worst["fate_off_edge"] = max(worst["fate_off_edge"], e["fate_mismatch_off_edge_fraction"])
                        worst["unresolved_excess"] = max(worst["unresolved_excess"], e["unresolved_fraction"] - ref["unresolved_fraction"])
                        worst["nonfinite"] = max(worst["nonfinite"], e["nonfinite"])
                row.append(worst)
            grid.append(row)
        table[key] = grid
        cost[key] = sum(v[key]["trace_ms"] for c in cells for v in c["views"].values())
    cheapest = min(cost.values())
    r_cols = [[min(radii(a, n_r)[k] for a in report["spins"]), max(radii(a, n_r)[k] for a in report["spins"])] for k in range(n_r)]
    return {
        "source": "bench/extremes.py --rule-out (the extremes matrix)", "created": report["created"],
        "device": report["device"], "card": report["card"], "commit": report["commit"], "reference": report["reference"],
        "sizes": report["sizes"], "spins": report["spins"], "thetas": thetas, "r_columns": r_cols,
        "settings": report["settings"], "relative_cost": {k: v / cheapest for k, v in cost.items()}, "worst": table,
    }  # fmt: skip


def rounded(x, digits: int = 4):
    """``x`` with every float to ``digits`` significant digits (the matrix JSON stays small; errors
    are not known better than that)."""
    if isinstance(x, float):
        return float(f"{x:.{digits}g}") if math.isfinite(x) else x
    if isinstance(x, dict):
        return {k: rounded(v, digits) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [rounded(v, digits) for v in x]
    return x


def _spins(text: str) -> tuple[float, ...]:
    """``--spins``' list (an argparse type: a bad one is a usage error, exit 2)."""
    try:
        spins = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of numbers") from None
    if not spins or any(not -1.0 < a < 1.0 for a in spins):
        raise argparse.ArgumentTypeError(f"each spin must lie in (-1, 1), got {text!r}")
    return spins


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cpu", help="cpu, cuda:N or auto")
    p.add_argument("--out", default=None, help="matrix JSON (default docs/bench/<date>_<device>_extremes.json)")
    p.add_argument("--rule-out", default=None, help="also write the precision rule's table here (kernels/data/precision.json)")
    p.add_argument("--figures", default=None, help="also draw the heat maps into this folder (needs OpenImageIO)")
    p.add_argument("--plot", default=None, metavar="JSON", help="only draw the figures of an existing matrix JSON")
    p.add_argument("--quick", action="store_true", help="CI size: 2 spins, 2 radii, 2 angles, 16x8 views")
    p.add_argument("--spins", type=_spins, default=SPINS, metavar="A,B,...",
                   help=f"only these spins (default {','.join(f'{a:g}' for a in SPINS)}); the JSON is rewritten after each")
    p.add_argument("--check", default=None, metavar="A,R,THETA",
                   help="instead: measure every setting on one scene (spin, camera r and theta; thesis disk ISCO..20 M) "
                        "seen through --fov/--size, with the precision rule's verdicts")
    p.add_argument("--fov", type=float, default=0.25, help="--check: pinhole horizontal field (degrees)")
    p.add_argument("--size", default="256x128", help="--check: WIDTHxHEIGHT")
    args = p.parse_args(argv)
    if not args.plot:
        from kernels.cli import install_shipped_kernels

        install_shipped_kernels(args.device)  # a fresh GPU host: the shipped compiled kernels, not minutes of compiling
    if args.check:
        a, r, th = (float(x) for x in args.check.split(","))
        w, h = (int(x) for x in args.size.lower().split("x"))
        variant = resolve_variant(args.device, "float64")
        settings = RenderSettings(width=w, height=h, projection="pinhole", fov_deg=args.fov, device=variant.device, samples=1)
        t0 = time.perf_counter()
        out = {"tool": "bench/extremes.py --check", "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "device": variant.device,
               "card": device_name(variant), "commit": commit(), "reference": REFERENCE,
               **check_scene(Scene(spin=a, camera=Camera(r, th, 0.0), disk=Disk(None, DISK_R_OUT)), settings)}  # fmt: skip
        out["wall_s"] = time.perf_counter() - t0
        write_json(args.out or "out/extremes_check.json", rounded(out))
        print(f"wrote {args.out or 'out/extremes_check.json'}: auto {out['auto']['precision']} {out['auto']['tolerance']:g}")
        return 0
    if args.plot:
        with open(args.plot) as f:
            report = json.load(f)
    else:
        dev = "cpu" if resolve_variant(args.device, "float64").device == "cpu" else "gpu"
        out = args.out or os.path.join("docs", "bench", f"{time.strftime('%Y-%m-%d')}_{dev}_extremes.json")
        save = lambda rep: write_json(out, rounded(rep), indent=None)  # noqa: E731
        if args.quick:
            report = run_matrix(args.device, spins=(0.0, 0.999), n_r=2, thetas=(1e-4, 0.5 * math.pi),
                                sizes={"sky": (16, 8), "framed": (8, 8)}, checkpoint=save)  # fmt: skip
        else:
            report = run_matrix(args.device, spins=args.spins, checkpoint=save)
        report = rounded(report)  # the rule's table is made from what the JSON holds
        print(f"wrote {out} ({report['wall_s']:.0f} s)")
        if args.rule_out:
            write_json(args.rule_out, rule_table(report))
            print(f"wrote {args.rule_out}")
    if args.figures or args.plot:
        from bench.plot_tradeoff import draw_extremes  # OpenImageIO: not on the GPU machine

        for path in draw_extremes(report, args.figures or "docs/figures/extremes"):
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
