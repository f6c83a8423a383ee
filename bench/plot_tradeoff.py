"""Pareto figures of a ``python -m bench.tradeoff`` JSON: one PNG per scene, drawn with OpenImageIO.

Each figure: wall time of ``render()`` (ms, log) against the beauty's mean |ΔsRGB| (×255, log),
one marker colour per knob family, the Pareto front of the settings measured against the
reference (per pixel and grid families) joined by a line, the quality presets ringed (their error against the supersampled reference: presets carry edge samples). Edge-sample
points are measured against the supersampled reference, camera-bake points against the camera's
own reference (the legend says so). Errors below ``FLOOR_255`` are drawn at the floor.

    .venv/bin/python -m bench.plot_tradeoff docs/bench/2026-12-17_cpu_tradeoff_256.json --out docs/figures/tradeoff

The extremes matrix of bench/extremes.py is drawn by :func:`draw_extremes` (``bench/extremes.py
--plot FILE.json``): one heat map per quantity, a panel per spin (columns) and precision (rows),
each panel camera r (x) × camera θ (y), colour log10 of the value.
"""

from __future__ import annotations

import argparse
import json
import math
import os

import OpenImageIO as oiio
from OpenImageIO import ImageBufAlgo as iba

from bench.tradeoff import pareto

W, H = 1000, 680
LEFT, RIGHT, TOP, BOTTOM = 90, 300, 70, 70  # plot-area margins in pixels (legend on the right)
FLOOR_255 = 1e-3
FONT = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf" if os.path.exists("/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf") else ""  # "": OIIO's own
COLOURS = {
    "precision_tolerance": (0.12, 0.47, 0.71), "grid_precision": (0.84, 0.15, 0.16), "grid_max_level": (1.0, 0.5, 0.05),
    "grid_min_level": (0.58, 0.40, 0.74), "grid_deform_bound": (0.55, 0.34, 0.29), "edge_samples": (0.17, 0.63, 0.17),
    "bake_scale": (0.89, 0.47, 0.76), "path_frames_per_grid": (0.12, 0.47, 0.71), "path_error_bound": (0.84, 0.15, 0.16),
}  # fmt: skip
LABELS = {
    "precision_tolerance": "per pixel: precision x tolerance", "grid_precision": "grid: precision",
    "grid_max_level": "grid: max level", "grid_min_level": "grid: min level", "grid_deform_bound": "grid: deform bound",
    "edge_samples": "edge samples (vs supersampled ref)", "bake_scale": "bake scale s (vs camera ref)",
    "path_frames_per_grid": "path: frames per grid", "path_error_bound": "path: error bound",
}  # fmt: skip
FRONT_FAMILIES = ("precision_tolerance", "grid_precision", "grid_max_level", "grid_min_level", "grid_deform_bound",
                  "path_frames_per_grid", "path_error_bound")  # fmt: skip
BLACK, GREY = (0.0, 0.0, 0.0), (0.82, 0.82, 0.82)


def error_255(r: dict) -> float:
    e = r["error"]["vs_supersampled"] if r["family"] == "edge_samples" else r["error"]
    return max(FLOOR_255, 255.0 * e["srgb_mean_abs"])


def label(r: dict) -> str:
    k = r["knobs"]
    f = r["family"]
    if f == "precision_tolerance":
        return f"{k['precision'][-2:]} {k['tolerance']:.0e}"
    if f == "grid_precision":
        return f"grid {k['precision'][-2:]}"
    if f == "grid_max_level":
        return f"max {k['max_level']}"
    if f == "grid_min_level":
        return f"min {k['min_level']}"
    if f == "grid_deform_bound":
        return f"{k['deform_bound_px']:g}px"
    if f == "edge_samples":
        return f"{k['samples']} spp"
    if f == "bake_scale":
        return f"s={k['bake_scale']:g}"
    if f == "path_frames_per_grid":
        return f"K={k['frames_per_grid']}"
    if f == "path_error_bound":
        return f"{k['error_bound_255']:g}/255"
    return ""


def text(buf, x, y, s, size=14, colour=BLACK):
    iba.render_text(buf, int(x), int(y), s, size, FONT, colour)


def figure(report: dict, scene: str, out: str) -> None:
    rows = [r for r in report["results"] if r["scene"] == scene]
    presets = {n: p["measured"][scene] for n, p in report.get("presets", {}).items() if scene in p.get("measured", {})}
    xs = [r["wall_ms"] for r in rows] + [p["wall_ms"] for p in presets.values()]
    ys = [error_255(r) for r in rows] + [max(FLOOR_255, 255 * p["error"]["vs_supersampled"]["srgb_mean_abs"]) for p in presets.values()]
    x0, x1 = math.floor(math.log10(min(xs))), math.ceil(math.log10(max(xs)))
    y0, y1 = math.floor(math.log10(min(ys))), math.ceil(math.log10(max(ys)))
    x1, y1 = max(x1, x0 + 1), max(y1, y0 + 1)
    pw, ph = W - LEFT - RIGHT, H - TOP - BOTTOM

    def px(ms: float) -> float:
        return LEFT + pw * (math.log10(ms) - x0) / (x1 - x0)

    def py(e: float) -> float:
        return TOP + ph * (1.0 - (math.log10(e) - y0) / (y1 - y0))

    buf = oiio.ImageBuf(oiio.ImageSpec(W, H, 3, oiio.FLOAT))
    iba.fill(buf, (1.0, 1.0, 1.0))
    for d in range(x0, x1 + 1):  # decades: grid lines and tick labels
        x = px(10.0**d)
        iba.render_line(buf, int(x), TOP, int(x), TOP + ph, GREY)
        text(buf, x - 14, TOP + ph + 20, f"1e{d}", 13)
    for d in range(y0, y1 + 1):
        y = py(10.0**d)
        iba.render_line(buf, LEFT, int(y), LEFT + pw, int(y), GREY)
        text(buf, LEFT - 50, y + 5, f"1e{d}", 13)
    iba.render_box(buf, LEFT, TOP, LEFT + pw, TOP + ph, BLACK)
    text(buf, LEFT + pw / 2 - 150, H - 18, "wall time of render(), warm session, best of N  [ms, log]", 14)
    text(buf, 8, TOP - 12, "mean |dsRGB| x 255  [log; floor 1e-3]", 14)
    ref = report["reference"]
    text(buf, LEFT, 22, f"{scene}: speed vs accuracy, {report['width']}x{report['height']}, reference {ref['precision']} "
         f"tol {ref['tolerance']:g} per pixel (same run)", 16)  # fmt: skip
    text(buf, LEFT, 42, f"{report['device']} ({report['card']}), {report['created'][:10]}, commit {report['commit']}, warp {report['warp']}", 13)

    front_rows = [r for r in rows if r["family"] in FRONT_FAMILIES]
    idx = pareto([(r["wall_ms"], error_255(r)) for r in front_rows])
    pts = [(px(front_rows[i]["wall_ms"]), py(error_255(front_rows[i]))) for i in idx]
    for (ax, ay), (bx, by) in zip(pts, pts[1:]):
        iba.render_line(buf, int(ax), int(ay), int(bx), int(ay), BLACK)  # a staircase: the front's frontier
        iba.render_line(buf, int(bx), int(ay), int(bx), int(by), BLACK)
    for r in rows:
        x, y, c = px(r["wall_ms"]), py(error_255(r)), COLOURS.get(r["family"], BLACK)
        iba.render_box(buf, int(x) - 4, int(y) - 4, int(x) + 4, int(y) + 4, c, fill=True)
        text(buf, x + 6, y - 5, label(r), 11, c)
    for name, p in presets.items():
        x, y = px(p["wall_ms"]), py(max(FLOOR_255, 255 * p["error"]["vs_supersampled"]["srgb_mean_abs"]))
        for rad in (8, 9):
            iba.render_box(buf, int(x) - rad, int(y) - rad, int(x) + rad, int(y) + rad, BLACK)
        text(buf, x - 20, y + 24, name.upper(), 12)

    lx, ly = LEFT + pw + 20, TOP + 10  # legend
    for f in [f for f in COLOURS if any(r["family"] == f for r in rows)]:
        iba.render_box(buf, lx, ly - 8, lx + 8, ly, COLOURS[f], fill=True)
        text(buf, lx + 14, ly, LABELS[f], 12)
        ly += 20
    iba.render_line(buf, lx, ly - 4, lx + 10, ly - 4, BLACK)
    text(buf, lx + 14, ly, "Pareto front (vs the reference)", 12)
    ly += 20
    if presets:
        iba.render_box(buf, lx, ly - 9, lx + 9, ly, BLACK)
        text(buf, lx + 14, ly, "quality preset (vs supersampled ref)", 12)
        ly += 20
    text(buf, lx, ly + 10, "error: 8-bit sRGB preview, 0..255", 11)
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    buf.set_write_format(oiio.UINT8)
    if not buf.write(out):
        raise RuntimeError(f"cannot write {out}: {buf.geterror()}")
    print(f"wrote {out}")


# -- the extremes matrix (bench/extremes.py) ------------------------------------------------------------
# (file stem, view ("both": the larger of the two), key, scale, title, unit, settings (None: the
# precisions' defaults)): what each heat map shows.
LOOSE_AND_TIGHT = ("float32@0.001", "float32@1e-05", "float32@1e-06", "float64@1e-08")
EXTREMES_FIGURES = (
    ("image_shift", "both", "image_shift_p99_rad", 1.0, "image shift p99 (sky error / lens magnification), worse of both views; "
     "the precision rule's quantity", "rad at the camera", None),
    ("unresolved", "sky", "unresolved_fraction", 1.0, "unresolved rays (fate 3), whole-sky view", "fraction of pixels", LOOSE_AND_TIGHT),
    ("hamiltonian", "sky", "ham_p99", 1.0, "drift of H = 0 at the ray's end, p99, whole-sky view", "|H| / its largest terms", None),
    ("carter", "sky", "carter_p99", 1.0, "drift of Carter's Q at the ray's end, p99, whole-sky view", "|dQ| / Q's largest terms", None),
    ("sky_px", "framed", "sky_px_p99", 1.0, "sky-direction error p99 vs reference, framed view (lensing included)",
     "camera pixels (error / pixel angle)", None),
    ("sky_rad", "framed", "sky_angle_p99_rad", 1.0, "sky-direction error p99 vs reference, framed view", "rad (great circle)", None),
    ("fate", "sky", "fate_mismatch_fraction", 1.0, "fate mismatch vs reference, whole-sky view", "fraction of pixels", LOOSE_AND_TIGHT),
    ("srgb", "sky", "srgb_mean_abs", 255.0, "beauty: mean |dsRGB| vs reference, whole-sky view", "x 1/255 (8-bit sRGB)", None),
)
CELL = 26
VIRIDIS = ((0.267, 0.005, 0.329), (0.230, 0.322, 0.546), (0.128, 0.567, 0.551), (0.369, 0.789, 0.383), (0.993, 0.906, 0.144))
ZERO, REFUSED, MISSING = (1.0, 1.0, 1.0), (0.55, 0.55, 0.55), (0.9, 0.75, 0.75)


def colour(t: float) -> tuple[float, float, float]:
    """Viridis (5 anchors, linear between) at t ∈ [0, 1]."""
    t = min(1.0, max(0.0, t)) * (len(VIRIDIS) - 1)
    k = min(int(t), len(VIRIDIS) - 2)
    f = t - k
    return tuple((1 - f) * a + f * b for a, b in zip(VIRIDIS[k], VIRIDIS[k + 1]))


def draw_extremes(report: dict, out_dir: str, settings=("float32@1e-05", "float64@1e-08")) -> list[str]:
    """One PNG per quantity of EXTREMES_FIGURES (rows: its settings, or ``settings``); returns the paths."""
    dev = report["device"].split(":")[0]
    return [heat_map(report, fig, [s for s in (fig[6] or settings) if s in report["settings"]], os.path.join(out_dir, f"extremes_{dev}_{fig[0]}.png"))
            for fig in EXTREMES_FIGURES]  # fmt: skip


def _cell_value(c: dict, view: str, setting: str, key: str):
    views = ("sky", "framed") if view == "both" else (view,)
    vals = [c.get("views", {}).get(v, {}).get(setting, {}).get(key) for v in views]
    vals = [v for v in vals if v is not None]
    return max(vals) if vals else None


def heat_map(report: dict, fig: tuple, settings, out: str) -> str:
    stem, view, key, scale, title, unit, _ = fig
    done = {c["spin"] for c in report["cells"]}  # a partial matrix (cut short) shows its finished spins
    spins, thetas, n_r = [a for a in report["spins"] if a in done], report["thetas"], report["n_r"]
    cells = {}
    for c in report["cells"]:
        cells[(c["spin"], round(c["r"], 9), c["theta"])] = c
    radii_of = {a: sorted({r for (s, r, _) in cells if s == a}) for a in spins}
    vals = []
    for c in report["cells"]:
        for s in settings:
            v = _cell_value(c, view, s, key)
            if v is not None and v > 0.0:
                vals.append(scale * v)
    lo = math.floor(math.log10(min(vals))) if vals else -8
    hi = math.ceil(math.log10(max(vals))) if vals else 0
    hi = max(hi, lo + 1)
    left, top, gap, bar = 110, 90, 34, 120
    pw, ph = n_r * CELL, len(thetas) * CELL
    width = left + len(spins) * (pw + gap) + bar
    height = top + len(settings) * (ph + 60) + 10
    buf = oiio.ImageBuf(oiio.ImageSpec(width, height, 3, oiio.FLOAT))
    iba.fill(buf, (1.0, 1.0, 1.0))
    ref = report["reference"]
    cut = f" (cut short: spins {', '.join(f'{a:g}' for a in spins)} only)" if report.get("partial") else ""
    text(buf, 10, 22, f"Extremes matrix{cut}: {title}. Colour: log10 of the value in {unit}", 16)
    text(buf, 10, 42, f"reference: {ref['precision']} tol {ref['tolerance']:g}, per pixel, same run; views {report['sizes']['sky'][0]}x"
         f"{report['sizes']['sky'][1]} equirect, {report['sizes']['framed'][0]}x{report['sizes']['framed'][1]} pinhole spanning "
         f"+-{report['frame_m']:g} M; disk ISCO..{report['disk']['r_out']:g} M", 12)  # fmt: skip
    text(buf, 10, 60, f"{report['device']} ({report['card']}), {report['created'][:10]}, commit {report['commit']}, warp {report['warp']}"
         f"; grey: refused (camera inside the disk); white: exactly 0; pink: nothing to measure (no pixel escaped in both)", 12)  # fmt: skip
    for row, s in enumerate(settings):
        y0 = top + row * (ph + 60)
        prec, tol = s.split("@")
        text(buf, 10, y0 + ph / 2, f"{prec}", 13)
        text(buf, 10, y0 + ph / 2 + 16, f"tol {tol}", 13)
        for col, a in enumerate(spins):
            x0 = left + col * (pw + gap)
            if row == 0:
                text(buf, x0 + 10, y0 - 8, f"a = {a:g}", 13)
            rs = radii_of[a]
            for i, r in enumerate(rs):
                for j, th in enumerate(thetas):
                    c = cells[(a, r, th)]
                    v = _cell_value(c, view, s, key) if "refused" not in c else None
                    if "refused" in c:
                        col_ = REFUSED
                    elif v is None:
                        col_ = MISSING
                    elif v <= 0.0:
                        col_ = ZERO
                    else:
                        col_ = colour((math.log10(scale * v) - lo) / (hi - lo))
                    cx, cy = x0 + i * CELL, y0 + (len(thetas) - 1 - j) * CELL  # θ = π/2 on top
                    iba.fill(buf, col_, oiio.ROI(cx, cx + CELL, cy, cy + CELL))
            iba.render_box(buf, x0, y0, x0 + pw - 1, y0 + ph - 1, BLACK)
            text(buf, x0, y0 + ph + 14, f"{rs[0]:.3g}", 10)
            text(buf, x0 + pw - 26, y0 + ph + 14, f"{rs[-1]:.0e}".replace("e+0", "e"), 10)
            text(buf, x0 + 2, y0 + ph + 28, "r [M], log", 10)
        for j, th in enumerate(thetas):
            lab = "pi/2" if abs(th - 0.5 * math.pi) < 1e-3 else f"{th:g}"  # 4 digits in the JSON
            text(buf, left - 40, y0 + (len(thetas) - 1 - j) * CELL + CELL / 2 + 4, lab, 10)
        text(buf, 10, y0 - 8, "theta [rad] (y)", 10)
    bx, by, bh = width - bar + 30, top, len(settings) * (ph + 60) - 60  # colour bar
    for k in range(bh):
        iba.fill(buf, colour(1.0 - k / (bh - 1)), oiio.ROI(bx, bx + 18, by + k, by + k + 1))
    iba.render_box(buf, bx, by, bx + 18, by + bh, BLACK)
    for d in range(lo, hi + 1):
        y = by + bh * (1.0 - (d - lo) / (hi - lo))
        iba.render_line(buf, bx + 18, int(y), bx + 24, int(y), BLACK)
        text(buf, bx + 27, y + 4, f"1e{d}", 11)
    text(buf, bx - 10, by + bh + 20, unit[:22], 10)
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    buf.set_write_format(oiio.UINT8)
    if not buf.write(out):
        raise RuntimeError(f"cannot write {out}: {buf.geterror()}")
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("json")
    p.add_argument("--out", default="docs/figures/tradeoff", help="folder: one <prefix>_<scene>.png per scene")
    p.add_argument("--prefix", default="tradeoff_cpu")
    args = p.parse_args()
    with open(args.json) as f:
        report = json.load(f)
    for scene in dict.fromkeys(r["scene"] for r in report["results"]):
        figure(report, scene, os.path.join(args.out, f"{args.prefix}_{scene}.png"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
