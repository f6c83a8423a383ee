"""The shipped quality tiers (kernels/data/quality.json) hold their claimed error on a scene the
sweep did not derive them from (docs/TRADEOFF.md), re-measured here, and the JSON names a commit
that has the tiers' code.

The claim is measured again in this test, not read from the file: each tier's knobs
(kernels/quality.knobs) render the hold-out scene, and its mean |ΔsRGB| against the reference
(``quality.json``'s ``reference`` settings, one ray per pixel; a tier with edge samples against
the reference with 8×8 rays per edge pixel, as the sweep compares it) must be within the tier's
budget (kernels/quality.BUDGETS_255); final changes no ray fate off the edges. At the sweep's size
(256x128): a tier's error depends on the resolution (preview: 0.8/255 at 256x128, 1.3/255 at
128x64), so a claim made at 256x128 is checked at 256x128 (~10 s on 2 cores, the float64
reference at tolerance 1e-12 most of it)."""

from __future__ import annotations

import math
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bench.tradeoff import EDGE_REFERENCE_SAMPLES, holdout_scene, static_scenes
from kernels import RenderSettings, render
from kernels.io import to_preview
from kernels.quality import BUDGETS_255, TIERS as PRESET_NAMES, knobs as tier_knobs, load as load_quality

ROOT = Path(__file__).resolve().parents[2]


def _srgb(img: np.ndarray) -> np.ndarray:
    return to_preview(np.asarray(img, dtype=np.float64)).astype(np.float64) / 255.0


def _one_fate_around(fate: np.ndarray) -> np.ndarray:
    """Pixels whose 3×3 neighbourhood holds one fate (columns wrap: a 360° image; rows do not)."""
    same = np.ones(fate.shape, dtype=bool)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            same &= np.roll(np.roll(fate, dx, 1), dy, 0) == fate
    same[[0, -1], :] = False
    return same


@pytest.fixture(scope="module")
def holdout():
    """The hold-out scene's reference renders (one ray per pixel, and supersampled edges where a
    tier asks for edge samples) at the sweep's size, and a render of every tier."""
    q = load_quality()
    scene = holdout_scene()
    base = RenderSettings(width=q["width"], height=q["height"], device="cpu")
    ref_knobs = q["reference"]
    ref_settings = replace(base, method=ref_knobs["method"], precision=ref_knobs["precision"], tolerance=ref_knobs["tolerance"], samples=1)
    ref = render(scene, ref_settings, aovs=("fate",))
    tiers, aa_ref = {}, None
    for name in BUDGETS_255:
        s = replace(base, **tier_knobs(name))
        tiers[name] = render(scene, s, aovs=("fate",))
        if s.samples > 1 and aa_ref is None:
            aa_ref = render(scene, replace(ref_settings, samples=EDGE_REFERENCE_SAMPLES), aovs=()).beauty
    return ref, aa_ref, tiers


def test_holdout_scene_is_not_a_sweep_scene():
    h = holdout_scene()
    for s in static_scenes().values():
        assert (h.spin, h.camera.r, h.camera.theta) != (s.spin, s.camera.r, s.camera.theta)
    assert load_quality()["holdout_scene"]["spin"] == h.spin


@pytest.mark.parametrize("name", [n for n in PRESET_NAMES if n in BUDGETS_255])
def test_each_tier_keeps_its_budget_on_the_held_out_scene(holdout, name):
    ref, aa_ref, tiers = holdout
    got = tiers[name]
    against = aa_ref if tier_knobs(name)["samples"] > 1 else ref.beauty
    err = float(np.abs(_srgb(got.beauty) - _srgb(against)).mean())
    assert 255.0 * err <= BUDGETS_255[name], (name, 255.0 * err, BUDGETS_255[name])
    if name == "final":
        changed = (got.aovs["fate"] != ref.aovs["fate"]) & _one_fate_around(ref.aovs["fate"])
        assert not changed.any(), int(changed.sum())


def test_the_tiers_errors_keep_their_order_on_the_held_out_scene(holdout):
    """Cheaper tiers err more: draft ≥ preview ≥ final against the one-ray reference (as measured
    here, not as the file says)."""
    ref, _aa, tiers = holdout
    err = [float(np.abs(_srgb(tiers[n].beauty) - _srgb(ref.beauty)).mean()) for n in ("draft", "preview", "final")]
    assert err[0] >= err[1] >= err[2], err


# The sweep's command and file: bench/tradeoff.py since the measurements left kernels/ (presets
# measured before then name the command they were made with, and its file at their commit).
SWEEPS = {"python -m bench.tradeoff": "bench/tradeoff.py", "python -m kernels tradeoff": "kernels/tradeoff.py"}


def test_quality_json_names_a_commit_with_the_presets_code():
    """The shipped presets were measured at a commit that has the sweep's preset derivation and
    the hold-out check, so the figures' "commit" points at the code that made them."""
    q = load_quality()
    sweep = next((path for command, path in SWEEPS.items() if q["source"].startswith(command)), None)
    assert sweep is not None and q["commit"] != "unknown", q["source"]
    try:
        shown = subprocess.run(["git", "-C", str(ROOT), "show", f"{q['commit']}:{sweep}"],
                               capture_output=True, text=True, timeout=30)  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        pytest.skip("no git here")
    if shown.returncode != 0 and "not a git repository" in shown.stderr:
        pytest.skip("not a git checkout")
    assert shown.returncode == 0, shown.stderr
    assert "def derive_presets" in shown.stdout and "def holdout_scene" in shown.stdout
    assert math.isclose(q["width"] / q["height"], 2.0)
