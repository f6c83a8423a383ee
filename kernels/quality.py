"""Quality tiers: named sets of render knobs, each one measured at the sizes users render
(``python -m bench.tradeoff --sizes camera:1920x1080,sky:4096x2048`` writes
kernels/data/quality.json through bench/tiers.py; docs/TRADEOFF.md). The command line's
``--quality`` and the add-on's Quality setting read the tiers here: their names, the shipped file,
what a tier sets (:func:`knobs`, :func:`describe`) and what it was measured to cost and err on
each shot and device (:func:`measurement`, :func:`summary`): draft < preview < final < reference
in time and the reverse in error, on every measured shot.

A tier sets every knob of :data:`KNOBS` (a knob it leaves at None takes the engine's default);
whoever applies it keeps the knobs the user gave explicitly (:func:`apply`). The ladder depends on
the device: on a GPU one geodesic per pixel costs about what the adaptive grid does, so a GPU's
tiers are derived on that GPU (``by_device`` in the file: ``python -m bench.tiers --device cuda:0
--device-tiers``); a device kind the file has no tiers for gets the ones derived first (the CPU's).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import replace

from .scene import RenderSettings

TIERS = ("draft", "preview", "final", "reference")  # cheapest first
BUDGETS_255 = {"draft": 4.0, "preview": 1.0, "final": 0.25}  # each tier's mean |ΔsRGB| budget × 255 (reference: none)
DESCRIPTIONS = {
    "draft": "Cheapest measured setting within 4/255 mean sRGB error of the reference",
    "preview": "Cheapest measured setting within 1/255 of the reference, slower and more accurate than Draft",
    "final": "Cheapest measured setting within 0.25/255 and no ray fate changed off the edges, more accurate than Preview",
    "reference": "The measurements' reference: float64, tolerance 1e-12, one geodesic per pixel, 64 rays per edge pixel",
}
KNOBS = ("method", "precision", "tolerance", "samples", "min_level", "max_level", "deform_bound")  # RenderSettings fields
QUALITY_PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "quality.json")
DEFAULT_ERROR_BOUND = 1.0 / 255.0  # mean |ΔsRGB| that interpolating between grids may add (camera paths, the viewport)

_tables: dict[str, dict] = {}


def load(path: str = QUALITY_PATH) -> dict:
    """The tiers' file (read once per path): ``{"presets": {name: {"knobs", "summary", ...}}, ...}``."""
    if path not in _tables:
        with open(path) as f:
            _tables[path] = json.load(f)
    return _tables[path]


def check(name: str) -> str:
    if name not in TIERS:
        raise ValueError(f"unknown quality tier {name!r}; choose from {', '.join(TIERS)}")
    return name


def device_kind(device: str | None) -> str:
    """"cuda" for a CUDA device ("cuda", "cuda:N"), else "cpu" (the device a render runs on, resolved)."""
    return "cuda" if device is not None and str(device).startswith("cuda") else "cpu"


def presets(path: str = QUALITY_PATH, device: str | None = None) -> dict:
    """The tiers for ``device``'s kind: ``{name: {"knobs", "budget_255", ...}}`` (module docstring)."""
    table = load(path)
    own = table.get("by_device", {}).get(device_kind(device))
    return own["presets"] if own else table["presets"]


def knobs(name: str, path: str = QUALITY_PATH, device: str | None = None) -> dict:
    """What tier ``name`` sets on ``device``: every knob of :data:`KNOBS` (None: the engine's
    default; samples: 1)."""
    given = presets(path, device)[check(name)]["knobs"]
    out = {k: given.get(k) for k in KNOBS}
    out["samples"] = int(given.get("samples", 1))
    return out


def apply(settings: RenderSettings, name: str, keep=(), path: str = QUALITY_PATH) -> RenderSettings:
    """``settings`` with tier ``name``'s knobs for ``settings.device``, but for the fields named in
    ``keep`` (the user's own)."""
    return replace(settings, **{k: v for k, v in knobs(name, path, settings.device).items() if k not in keep})


def describe(name: str, path: str = QUALITY_PATH, device: str | None = None) -> str:
    """What tier ``name`` sets on ``device``, one line: "adaptive grid, float32 at tolerance 1e-05,
    4 rays per edge pixel"."""
    k = knobs(name, path, device)
    method = {"grid": "adaptive grid", "pixel": "one geodesic per pixel"}[k["method"]]
    tol = "the precision's default tolerance" if k["tolerance"] is None else f"tolerance {k['tolerance']:g}"
    edges = "no edge anti-aliasing" if k["samples"] <= 1 else f"up to {k['samples']} rays per edge pixel"
    levels = ""
    if k["method"] == "grid" and (k["min_level"], k["max_level"], k["deform_bound"]) != (None, None, None):
        levels = f", levels {k['min_level']}..{k['max_level']}, bound {k['deform_bound']}"
    return f"{method}, {k['precision']} at {tol}, {edges}{levels}"


def measurement(name: str, width: int | None = None, height: int | None = None, device: str | None = None,
                projection: str | None = None, path: str = QUALITY_PATH) -> dict | None:  # fmt: skip
    """The measured block (bench/tiers.py) nearest to an image of ``width`` × ``height`` and
    ``projection`` on ``device`` (its kind: "cpu" or "cuda"), with tier ``name``'s numbers:
    {"tier": {wall_ms, srgb_mean_abs, ...}, "width", "height", "shot", "device", "card",
    "this_device"}. A block of this device kind first (of the same projection, then the nearest
    pixel count); blocks of another device where this one was never measured (``this_device``
    False). None where the file has no measurements."""
    check(name)
    blocks = [b for b in load(path).get("measured", []) if b["tiers"].get(name)]
    if not blocks:
        return None
    kind = device_kind(device)
    same = [b for b in blocks if str(b["device"]).split(":")[0] == kind]
    pool = same or blocks
    px = None if width is None or height is None else max(1, int(width) * int(height))

    def distance(b):  # a camera view's time and error go with a camera view's, then with the nearest pixel count
        size = 0.0 if px is None else abs(math.log(b["width"] * b["height"] / px))
        return (0 if projection is None or b["projection"] == projection else 1, size)

    b = min(pool, key=distance)
    return {"tier": b["tiers"][name], "width": b["width"], "height": b["height"], "shot": b["shot"], "device": b["device"],
            "card": b.get("card"), "projection": b["projection"], "this_device": bool(same)}  # fmt: skip


def summary(name: str, width: int | None = None, height: int | None = None, device: str | None = None,
            projection: str | None = None, path: str = QUALITY_PATH) -> str:  # fmt: skip
    """One line: the tier's measured time and error for the nearest measured size on this device
    kind (:func:`measurement`), and where it was measured."""
    m = measurement(name, width, height, device, projection, path)
    if m is None:
        s = presets(path, device)[check(name)]["summary"]
        return f"{s['wall_ms_mean'] / 1e3:.3g} s, error {255 * s['supersampled_mean_abs_worst']:.2f}/255 mean"
    t = m["tier"]
    where = f"{m['width']}x{m['height']} {'camera view' if m['projection'] != 'equirect' else 'sky'} on {m['device']}"
    if not m["this_device"]:
        where += " (not measured on this device)"
    err = "0 (it is the reference)" if name == "reference" else f"{255 * t['srgb_mean_abs']:.2f}/255 mean"
    return f"{_seconds(t['wall_ms'] / 1e3)} for {where}, error {err}"


def _seconds(s: float) -> str:
    return f"{s:.2g} s" if s < 10 else f"{s:.0f} s" if s < 120 else f"{s / 60:.0f} min"


__all__ = ["BUDGETS_255", "DEFAULT_ERROR_BOUND", "DESCRIPTIONS", "KNOBS", "QUALITY_PATH", "TIERS", "apply", "describe", "device_kind",
           "knobs", "load", "measurement", "presets", "summary"]  # fmt: skip
