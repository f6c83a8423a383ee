"""The quality tiers at the sizes users render: derived there, measured there, warm, in process.

    python -m bench.tradeoff --sizes camera:1920x1080,sky:4096x2048 --device cpu \\
        --out docs/bench/<date>_cpu_tiers.json --quality-out kernels/data/quality.json
    python -m bench.tiers --device cuda:0 --device-tiers --repeat 3 --quality-in kernels/data/quality.json \\
        --sizes camera:1920x1080,sky:4096x2048,holdout:1024x512 \\
        --out tiers_cuda.json --quality-out quality_cuda.json        (the GPU: bench/gpu/run.sh tiers)

Shots (``SHOTS``), one per size: ``camera`` is the add-on's default shot (kerr_addon/demo.py: the
camera bake of a W×H render, the add-on's 16-pixel margin on every side, 55 mm lens, lens shift)
and ``sky`` the thesis scene's full equirectangular sky (a = 0.999, camera (50, 0.45π, 0), disk
6–40 M). Each shot is rendered once as the **reference** (float64, tolerance 1e-12, one geodesic per
pixel, ``REFERENCE_SAMPLES`` rays per edge pixel: the Reference tier itself, so its error is 0 by
definition) and once per candidate setting (``CANDIDATES``: grid and per-pixel, float32 and
float64, edge samples 1–16). Time: ``render()`` end to end after a warm-up of the same settings at
64 pixels in the same process (kernels compiled, textures loaded and kept in the session), wall
clock around a call that returns host arrays, once (a 4096×2048 reference takes most of an hour on
a 2-core CPU). Error: mean |ΔsRGB| of the 8-bit previews against the reference
(``bench.errors.image_error``; the panel's number), and the fraction of pixels whose fate differs
off the reference's fate edges.

The tiers (``derive``): each the cheapest candidate (total time over the shots) whose worst error
over the shots is within its budget (kernels/quality.py ``BUDGETS_255``; final: and no fate changed
off the edges) and which is slower on *every* shot than the tier below it and more accurate on
every shot: so draft < preview < final < reference in cost and the reverse in error, at each size,
by construction, on the measured shots. The cancel latency of each tier is measured too: a render
whose progress callback says stop after 1 s and after 3 s, and the seconds until RenderCancelled
(kernels/tracer.py sizes its CPU chunks to ``CPU_CHUNK_S``).

``--measure-only``: the shipped tiers (``--quality-in``) are measured, not derived (another
device); the file written (``--quality-out``) is the shipped one with this device's block added to
``measured`` (a block of the same device and shot replaced), which the panel reads
(kernels/quality.py ``summary``: the block of this device nearest in pixel count).

``--device-tiers``: the ladder derived on this device from ``CANDIDATES`` and
``PER_PIXEL_CANDIDATES``, kept in the file as this device kind's own (``by_device``; the file's
other tiers and measurements stay). On a GPU one geodesic per pixel costs what the adaptive grid
does, so the CPU's ladder is not monotone in time there (measured on an H100 at ce80af8: the CPU's
Final 0.03 s against Draft's 0.04 s for the camera bake); ``--repeat 3`` times the least of three.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import replace

import numpy as np
import warp as wp

from bench.common import commit, header, run_cli, write_json
from bench.errors import image_error, off_edge
from kernels.cli_args import Parser
from kernels.pipeline import render
from kernels.quality import BUDGETS_255, KNOBS, QUALITY_PATH, TIERS, device_kind, load, presets
from kernels.scene import Camera, Disk, RenderSettings, Scene, ValidationError, preset
from kernels.session import Session
from kernels.tracer import RenderCancelled
from kernels.variant import resolve_variant

REFERENCE_SAMPLES = 64
REFERENCE = {"method": "pixel", "precision": "float64", "tolerance": 1e-12, "samples": REFERENCE_SAMPLES}
CANDIDATES = (
    {"method": "grid", "precision": "float32", "tolerance": 1e-4, "samples": 1},
    {"method": "grid", "precision": "float32", "tolerance": 1e-5, "samples": 1},
    {"method": "grid", "precision": "float32", "tolerance": 1e-5, "samples": 4},
    {"method": "grid", "precision": "float32", "tolerance": 1e-5, "samples": 16},
    {"method": "grid", "precision": "float64", "tolerance": 1e-8, "samples": 16},
    {"method": "pixel", "precision": "float32", "tolerance": 1e-5, "samples": 4},
    {"method": "pixel", "precision": "float32", "tolerance": 1e-5, "samples": 16},
    {"method": "pixel", "precision": "float64", "tolerance": 1e-8, "samples": 16},
)  # fmt: skip
# Where one geodesic per pixel costs about what the grid does (a GPU), the ladder is made of per-pixel
# settings: these join CANDIDATES for --device-tiers.
PER_PIXEL_CANDIDATES = (
    {"method": "pixel", "precision": "float32", "tolerance": 1e-4, "samples": 1},
    {"method": "pixel", "precision": "float32", "tolerance": 1e-5, "samples": 1},
    {"method": "pixel", "precision": "float64", "tolerance": 1e-8, "samples": 4},
    {"method": "pixel", "precision": "float64", "tolerance": 1e-10, "samples": 16},
    {"method": "pixel", "precision": "float64", "tolerance": 1e-10, "samples": 64},
)  # fmt: skip
CAMERA_MARGIN = 16  # the add-on's default margin (Scene.kerr.camera_margin)
CANCEL_AFTER_S = (1.0, 3.0)
HOLDOUT = "holdout"  # a shot the tiers are not derived from (bench/tradeoff.py's held-out scene, a full sky)
WARM_SIDE = 64


def demo_scene() -> Scene:
    """The add-on's default shot (kerr_addon/demo.py ``SHOT``): spin 0.95 from r = 60 M, 6° above
    a blackbody disk from the ISCO to 14 M, M = 3.5e9 M☉, Ṁ = 1e-3 M☉/yr, exposure +0.5 stops."""
    disk = replace(preset("thesis").disk, r_in=None, r_out=14.0, exposure=0.5, auto_exposure=True)
    return Scene(spin=0.95, camera=Camera(60.0, 0.5 * math.pi - math.radians(6.0), 0.0), disk=disk, mass_msun=3.5e9,
                 mdot_msun_per_yr=1.0e-3)  # fmt: skip


def shot(kind: str, width: int, height: int) -> tuple[Scene, dict]:
    """(scene, the settings' geometry) of a shot: ``camera`` a W×H render's camera bake, ``sky``
    a W×H full sky (module docstring)."""
    if kind == "camera":
        m = CAMERA_MARGIN
        geo = {"projection": "pinhole", "width": width + 2 * m, "height": height + 2 * m, "margin": m, "lens_mm": 55.0,
               "sensor_fit": "horizontal", "shift_x": -0.04}  # fmt: skip
        return demo_scene(), geo
    if kind == "sky":
        return preset("thesis"), {"projection": "equirect", "width": width, "height": height}
    if kind == HOLDOUT:
        from bench.tradeoff import holdout_scene

        return holdout_scene(), {"projection": "equirect", "width": width, "height": height}
    raise ValidationError(f"unknown shot {kind!r}: camera, sky or {HOLDOUT}")


def parse_sizes(text: str) -> list[tuple[str, int, int]]:
    out = []
    for item in text.split(","):
        kind, _, size = item.partition(":")
        w, _, h = size.partition("x")
        try:
            out.append((kind, int(w), int(h)))
        except ValueError:
            raise ValidationError(f"--sizes: {item!r} is not KIND:WxH (camera:1920x1080, sky:4096x2048)") from None
    return out


def settings_of(knobs: dict, geo: dict, device: str) -> RenderSettings:
    return RenderSettings(device=device, **geo, **{k: knobs.get(k) for k in KNOBS if k in knobs})


def _warm(scene: Scene, settings: RenderSettings) -> Session:
    """A session warmed by the same settings at ``WARM_SIDE`` pixels (compiled kernels, textures)."""
    session = Session()
    small = {"width": WARM_SIDE, "height": WARM_SIDE // 2}
    if settings.margin:
        small["margin"] = 2
    render(scene, replace(settings, **small, min_level=None, max_level=None), session=session, aovs=())
    return session


def timed(scene: Scene, settings: RenderSettings, repeat: int = 1):
    """(seconds, result with the fate AOV) of a warm render (module docstring), the least of
    ``repeat`` (each in a session of its own: textures kept, a grid built anew)."""
    warm = _warm(scene, settings)
    best, result = math.inf, None
    for _ in range(max(1, repeat)):
        session = Session()
        session.textures = warm.textures
        wp.synchronize_device(settings.device)
        t0 = time.perf_counter()
        result = render(scene, settings, session=session, aovs=("fate",))
        best = min(best, time.perf_counter() - t0)
    return best, result


def cancel_latency(scene: Scene, settings: RenderSettings, after_s: float, limit_s: float = 600.0) -> float | None:
    """Seconds from the first "stop" of the progress callback (``after_s`` into the render) to
    RenderCancelled; None where the render finished first."""
    warm = _warm(scene, settings)
    session = Session()
    session.textures = warm.textures
    t0 = time.perf_counter()
    asked = {}

    def progress(_fraction) -> bool:
        now = time.perf_counter()
        if now - t0 >= after_s:
            asked.setdefault("at", now)
            return False
        return True

    try:
        render(scene, settings, progress, session=session, aovs=())
    except RenderCancelled:
        return time.perf_counter() - asked["at"]
    return None


def errors(test, ref) -> dict:
    e = image_error(test.beauty, ref.beauty)
    f, fr = test.aovs["fate"], ref.aovs["fate"]
    return {"srgb_mean_abs": e["mean_abs"], "srgb_p99_abs": e["p99_abs"], "psnr_db": e["psnr_db"],
            "fate_mismatch_off_edge": float(np.mean((f != fr) & off_edge(fr)))}  # fmt: skip


def measure(sizes, device: str, candidates, report: dict, out: str | None, with_cancel: bool, repeat: int = 1) -> None:
    """Reference and every candidate on every shot, into ``report["shots"]`` (written after each);
    times the least of ``repeat`` warm renders."""
    for kind, w, h in sizes:
        scene, geo = shot(kind, w, h)
        block = {"shot": kind, "render_size": [w, h], "width": geo["width"], "height": geo["height"],
                 "projection": geo["projection"], "scene": {"camera": "demo", "sky": "thesis"}.get(kind, kind), "rows": []}  # fmt: skip
        report["shots"].append(block)
        ref_s, ref = timed(scene, settings_of(REFERENCE, geo, device), repeat)
        block["reference"] = {"knobs": REFERENCE, "wall_ms": 1e3 * ref_s}
        print(f"{kind} {geo['width']}x{geo['height']}: reference {ref_s:.1f} s", flush=True)
        for knobs in candidates:
            s = settings_of(knobs, geo, device)
            sec, res = timed(scene, s, repeat)
            row = {"knobs": knobs, "wall_ms": 1e3 * sec, "error": errors(res, ref), "rays": int(res.stats.get("rays_traced", 0) or res.stats.get("grid_rays_traced", 0))}
            if with_cancel:
                row["cancel_s"] = [cancel_latency(scene, s, t) for t in CANCEL_AFTER_S]
            block["rows"].append(row)
            print(f"{kind} {json.dumps(knobs):80s} {sec:8.2f} s  {255 * row['error']['srgb_mean_abs']:.3f}/255  "
                  f"fate≠ off edge {row['error']['fate_mismatch_off_edge']:.2e}  cancel {row.get('cancel_s')}", flush=True)  # fmt: skip
            if out:
                write_json(out, report)
        if with_cancel:
            block["reference"]["cancel_s"] = [cancel_latency(scene, settings_of(REFERENCE, geo, device), t) for t in CANCEL_AFTER_S]
        if out:
            write_json(out, report)


def _key(knobs: dict) -> str:
    return json.dumps({k: knobs.get(k) for k in KNOBS}, sort_keys=True)


def derive(shots: list[dict]) -> dict[str, dict]:
    """The ladder (module docstring) from measured shots: {tier: {"knobs", "budget_255"}}."""
    by: dict[str, dict] = {}
    for block in shots:
        if block["shot"] == HOLDOUT:
            continue
        for row in block["rows"]:
            c = by.setdefault(_key(row["knobs"]), {"knobs": row["knobs"], "cost": {}, "err": {}, "fate": {}})
            c["cost"][block["shot"]] = row["wall_ms"]
            c["err"][block["shot"]] = row["error"]["srgb_mean_abs"]
            c["fate"][block["shot"]] = row["error"]["fate_mismatch_off_edge"]
    names = [b["shot"] for b in shots if b["shot"] != HOLDOUT]
    cands = [c for c in by.values() if set(names) <= set(c["cost"])]
    tiers, below = {}, None
    for name in TIERS[:-1]:
        budget = BUDGETS_255[name] / 255.0

        def fits(c, name=name, budget=budget):
            if max(c["err"].values()) > budget or (name == "final" and max(c["fate"].values()) > 0.0):
                return False
            return below is None or all(c["cost"][s] > below["cost"][s] and c["err"][s] < below["err"][s] for s in names)

        ok = [c for c in cands if fits(c)]
        if not ok:
            raise ValidationError(f"no measured candidate makes the {name} tier (budget {BUDGETS_255[name]}/255, slower and "
                                  "more accurate than the tier below on every shot): measure more candidates")  # fmt: skip
        below = min(ok, key=lambda c: sum(c["cost"].values()))
        tiers[name] = {"knobs": dict(below["knobs"]), "budget_255": BUDGETS_255[name]}
    tiers["reference"] = {"knobs": dict(REFERENCE), "budget_255": 0.0}
    return tiers


def tier_block(report: dict, block: dict, tiers: dict) -> dict:
    """One ``measured`` entry of quality.json: each tier's time and error on one shot of one device."""
    rows = {_key(r["knobs"]): r for r in block["rows"]}
    out = {name: None for name in TIERS}
    for name, t in tiers.items():
        if name == "reference":
            ref = block["reference"]
            out[name] = {"wall_ms": ref["wall_ms"], "srgb_mean_abs": 0.0, "fate_mismatch_off_edge": 0.0,
                         "cancel_s_max": _worst(ref.get("cancel_s"))}  # fmt: skip
            continue
        r = rows.get(_key(t["knobs"]))
        if r is not None:
            out[name] = {"wall_ms": r["wall_ms"], "srgb_mean_abs": r["error"]["srgb_mean_abs"],
                         "fate_mismatch_off_edge": r["error"]["fate_mismatch_off_edge"], "cancel_s_max": _worst(r.get("cancel_s"))}  # fmt: skip
    return {"device": report["device"], "card": report["card"], "commit": report["commit"], "created": report["created"],
            "shot": block["shot"], "scene": block["scene"], "projection": block["projection"], "width": block["width"],
            "height": block["height"], "tiers": out}  # fmt: skip


def _worst(values) -> float | None:
    got = [v for v in values or () if v is not None]
    return max(got) if got else None


def monotone(entry: dict) -> bool:
    """Cost rises and error falls from draft to reference on this entry."""
    t = [entry["tiers"][n] for n in TIERS]
    if any(x is None for x in t):
        return False
    return all(a["wall_ms"] < b["wall_ms"] and a["srgb_mean_abs"] > b["srgb_mean_abs"] for a, b in zip(t, t[1:]))


def quality_file(report: dict, tiers: dict, base: dict | None = None, device_tiers: bool = False) -> dict:
    """kernels/data/quality.json: the tiers' knobs, ``measured`` (this run's blocks added to
    ``base``'s, a block of the same device kind and shot replaced), and per tier its ``summary``
    (mean time and worst errors over the shots of the device the tiers were derived on) and its
    ``holdout`` (the held-out shot, where measured: does the tier's claim hold there?).
    ``device_tiers``: ``tiers`` were derived on this run's device, whose kind gets them as its own
    (``by_device``); the rest of ``base`` is kept."""
    mine = [tier_block(report, b, tiers) for b in report["shots"]]
    kind = device_kind(report["device"])
    kept = [m for m in (base or {}).get("measured", [])
            if not (device_kind(m["device"]) == kind and (device_tiers or m["shot"] in {b["shot"] for b in mine}))]  # fmt: skip
    measured = kept + mine
    here = {"device": report["device"], "card": report["card"], "shots": [b["shot"] for b in mine if b["shot"] != HOLDOUT]}
    if device_tiers:
        if base is None or base.get("derived_on") is None:
            raise ValidationError("--device-tiers adds a device's tiers to a file whose tiers are derived (--quality-in)")
        if device_kind(base["derived_on"]["device"]) == kind:
            raise ValidationError(f"the file's own tiers were derived on {kind}: derive them again without --device-tiers")
        out = {**base, "measured": measured, "by_device": {**base.get("by_device", {}),
               kind: {"derived_on": here, "presets": _presets(tiers, measured, here)}}}  # fmt: skip
        return out
    derived_on = (base or {}).get("derived_on") or here
    out = {
        "source": "python -m bench.tiers (bench/tiers.py), through python -m bench.tradeoff --sizes",
        "created": report["created"], "commit": commit(), "budgets_255": BUDGETS_255, "reference": REFERENCE,
        "derived_on": derived_on, "presets": _presets(tiers, measured, derived_on), "measured": measured,
    }  # fmt: skip  (commit: the code that wrote this file; each measured block names the one that measured it)
    if (base or {}).get("by_device"):
        out["by_device"] = base["by_device"]
    if any(m["shot"] == HOLDOUT for m in measured):
        from bench.tradeoff import holdout_scene

        h = holdout_scene()
        out["holdout_scene"] = {"spin": h.spin, "camera": [h.camera.r, h.camera.theta, h.camera.phi], "disk": ["isco", h.disk.r_out]}
    return out


def _presets(tiers: dict, measured: list[dict], derived_on: dict) -> dict:
    """Each tier's knobs and budget, its ``summary`` over the shots it was derived on, its ``holdout``."""
    presets = {}
    for name, t in tiers.items():
        on = [m["tiers"][name] for m in measured if m["device"] == derived_on["device"] and m["shot"] in derived_on["shots"]
              and m["tiers"].get(name)]  # fmt: skip
        held = next((m["tiers"][name] for m in measured if m["device"] == derived_on["device"] and m["shot"] == HOLDOUT
                     and m["tiers"].get(name)), None)  # fmt: skip
        p = {"knobs": t["knobs"], "budget_255": t["budget_255"]}
        if on:
            p["summary"] = {"wall_ms_mean": float(np.mean([x["wall_ms"] for x in on])),
                            "supersampled_mean_abs_worst": max(x["srgb_mean_abs"] for x in on),
                            "fate_mismatch_off_edge_worst": max(x["fate_mismatch_off_edge"] for x in on),
                            "shots": len(on)}  # fmt: skip
        if held is not None:
            ok = name == "reference" or (255 * held["srgb_mean_abs"] <= t["budget_255"]
                                         and (name != "final" or held["fate_mismatch_off_edge"] == 0.0))  # fmt: skip
            p["holdout"] = {"wall_ms": held["wall_ms"], "srgb_mean_abs": held["srgb_mean_abs"],
                            "supersampled_mean_abs": held["srgb_mean_abs"], "fate_mismatch_off_edge": held["fate_mismatch_off_edge"],
                            "holds": bool(ok)}  # fmt: skip
        presets[name] = p
    return presets


def _shipped(path: str, device: str) -> dict:
    """The tiers the file gives ``device`` (kernels/quality.presets), as {name: {"knobs", "budget_255"}}."""
    given = presets(path, device)
    return {n: {"knobs": given[n]["knobs"], "budget_255": given[n]["budget_255"]} for n in TIERS}


def run(args) -> dict:
    args.device_tiers = getattr(args, "device_tiers", False)  # bench.tradeoff --sizes comes here with its own arguments
    args.repeat = getattr(args, "repeat", None) or 1
    if args.measure_only and args.device_tiers:
        raise ValidationError("--measure-only measures the file's tiers, --device-tiers derives this device's: give one")
    base = load(args.quality_in) if args.measure_only or args.device_tiers else None
    if base is not None and base.get("derived_on") is None:
        raise ValidationError(f"{args.quality_in} holds no tiers derived by bench/tiers.py (no 'derived_on'): derive them first")
    if args.from_report:  # the tiers and quality.json again from a report written before (no rendering)
        with open(args.from_report) as f:
            report = json.load(f)
        tiers = _shipped(args.quality_in, report["device"]) if args.measure_only else derive(report["shots"])
        return _write(args, report, tiers, base)
    variant = resolve_variant(args.device, "float64")
    sizes = parse_sizes(args.sizes)
    cands = list(CANDIDATES) + (list(PER_PIXEL_CANDIDATES) if args.device_tiers else [])
    if args.measure_only:
        cands = [t["knobs"] for n, t in _shipped(args.quality_in, variant.device).items() if n != "reference"]
    report = {**header(variant), "sizes": args.sizes, "reference": REFERENCE, "candidates": cands, "repeat": args.repeat, "shots": []}
    measure(sizes, variant.device, cands, report, args.out, not args.no_cancel, args.repeat)
    tiers = _shipped(args.quality_in, variant.device) if args.measure_only else derive(report["shots"])
    return _write(args, report, tiers, base)


def _write(args, report: dict, tiers: dict, base: dict | None) -> dict:
    report["tiers"] = tiers
    q = quality_file(report, tiers, base, device_tiers=bool(getattr(args, "device_tiers", False)))
    report["monotone"] = {f"{m['shot']}@{m['device']}": monotone(m) for m in q["measured"] if m["device"] == report["device"]}
    if args.out:
        write_json(args.out, report)
    if args.quality_out:
        write_json(args.quality_out, q)
    print(f"tiers: {json.dumps({n: t['knobs'] for n, t in tiers.items()})}\nmonotone: {report['monotone']}", flush=True)
    return report


def add_arguments(p: Parser) -> None:
    p.add_argument("--sizes", default="camera:1920x1080,sky:4096x2048", help="KIND:WxH,...: camera (a render's size) or sky")
    p.add_argument("--measure-only", action="store_true", help="measure the tiers of --quality-in, do not derive them")
    p.add_argument("--device-tiers", action="store_true",
                   help="derive this device's own tiers (another device kind than the file's) into --quality-in's by_device")
    p.add_argument("--repeat", type=int, default=1, help="time the least of N warm renders (1 on the CPU: minutes each)")
    p.add_argument("--quality-in", default=QUALITY_PATH)
    p.add_argument("--no-cancel", action="store_true", help="skip the cancel-latency renders")
    p.add_argument("--from-report", default=None, help="derive and write from this report (--out of an earlier run): no rendering")


def make_parser() -> Parser:
    p = Parser(prog="python -m bench.tiers", description="derive and measure the quality tiers at the sizes users render")
    p.add_argument("--device", default=None, help="cpu, cuda:N or auto (default)")
    p.add_argument("--out", default="out/tiers.json")
    p.add_argument("--quality-out", default=None, help="write quality.json here (shipped: kernels/data/quality.json)")
    add_arguments(p)
    return p


def main(argv=None) -> int:
    return run_cli(make_parser(), run, argv)


__all__ = ["CANDIDATES", "PER_PIXEL_CANDIDATES", "REFERENCE", "derive", "main", "measure", "monotone", "quality_file", "run", "shot"]


if __name__ == "__main__":
    raise SystemExit(main())
