"""Quality tiers: named sets of render knobs, each one measured (``python -m bench.tradeoff`` writes
kernels/data/quality.json; docs/TRADEOFF.md). The command line's ``--quality`` and the add-on's
Quality setting read the tiers here: their names, the shipped file, and what a tier sets.

A tier sets every knob of :data:`KNOBS` (a knob it leaves at None takes the engine's default);
whoever applies it keeps the knobs the user gave explicitly (:func:`apply`).
"""

from __future__ import annotations

import json
import os
from dataclasses import replace

from .scene import RenderSettings

TIERS = ("draft", "preview", "final", "reference")  # cheapest first
BUDGETS_255 = {"draft": 4.0, "preview": 1.0, "final": 0.25}  # each tier's mean |ΔsRGB| budget × 255 (reference: none)
DESCRIPTIONS = {
    "draft": "Cheapest measured setting within 4/255 mean sRGB error of the reference",
    "preview": "Cheapest measured setting within 1/255 mean sRGB error of the reference",
    "final": "Cheapest measured setting within 0.25/255 and no ray fate changed off the edges",
    "reference": "The sweep's reference: float64, tolerance 1e-12, one geodesic per pixel",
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


def knobs(name: str, path: str = QUALITY_PATH) -> dict:
    """What tier ``name`` sets: every knob of :data:`KNOBS` (None: the engine's default; samples: 1)."""
    given = load(path)["presets"][check(name)]["knobs"]
    out = {k: given.get(k) for k in KNOBS}
    out["samples"] = int(given.get("samples", 1))
    return out


def apply(settings: RenderSettings, name: str, keep=(), path: str = QUALITY_PATH) -> RenderSettings:
    """``settings`` with tier ``name``'s knobs, but for the fields named in ``keep`` (the user's own)."""
    return replace(settings, **{k: v for k, v in knobs(name, path).items() if k not in keep})


def summary(name: str, path: str = QUALITY_PATH) -> str:
    """One line: the tier's measured cost and error, and where it was measured."""
    q = load(path)
    s = q["presets"][check(name)]["summary"]
    return (f"{s['wall_ms_mean']:.0f} ms at {q['width']}x{q['height']} on {q['device']}, "
            f"error {255 * s['supersampled_mean_abs_worst']:.2f}/255 mean")  # fmt: skip


__all__ = ["BUDGETS_255", "DEFAULT_ERROR_BOUND", "DESCRIPTIONS", "KNOBS", "QUALITY_PATH", "TIERS", "apply", "knobs", "load", "summary"]
