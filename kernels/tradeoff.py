"""The quality tiers (draft, preview, final, reference): their names, the mean sRGB error each
promises, and the shipped knobs measured for them (``kernels/data/quality.json``), read by
``render --quality`` and the add-on's Quality panel.

The sweep that measures every knob and picks the tiers' knobs is measurement code, apart from the
engine: bench/tradeoff.py (``python -m bench.tradeoff --quality-out kernels/data/quality.json``);
its results are in docs/TRADEOFF.md.
"""

from __future__ import annotations

import json
import os

BUDGETS_255 = {"draft": 4.0, "preview": 1.0, "final": 0.25}  # mean |ΔsRGB| × 255 (issue 13 item 4)
PRESET_NAMES = ("draft", "preview", "final", "reference")
QUALITY_PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "quality.json")
QUALITY_KNOBS = ("method", "precision", "tolerance", "samples", "min_level", "max_level")


def load_quality(path: str = QUALITY_PATH) -> dict:
    """The shipped presets (``kernels/data/quality.json``, written by ``--quality-out``)."""
    with open(path) as f:
        return json.load(f)


def quality_knobs(name: str, path: str = QUALITY_PATH) -> dict:
    """The render settings of preset ``name`` (draft, preview, final, reference); absent: default."""
    knobs = load_quality(path)["presets"][name]["knobs"]
    return {k: knobs.get(k) for k in QUALITY_KNOBS}


__all__ = ["BUDGETS_255", "PRESET_NAMES", "QUALITY_KNOBS", "QUALITY_PATH", "load_quality", "quality_knobs"]
