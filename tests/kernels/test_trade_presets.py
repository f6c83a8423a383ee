"""The shipped quality tiers (kernels/data/quality.json) hold their claimed error on a scene they
were not derived from (docs/TRADEOFF.md), re-measured here, and the JSON names a commit that has
the tiers' code.

The claim is measured again in this test, not read from the file: the held-out shot (bench/tiers.py
``HOLDOUT``: bench/tradeoff.py's held-out scene as a full sky, at the size the file claims it for)
is rendered with the Reference tier's knobs (float64 at 1e-12, per pixel, 64 rays per edge pixel)
and with each tier's (kernels/quality.knobs); each tier's mean |ΔsRGB| of the 8-bit images against
it must be within the tier's budget (kernels/quality.BUDGETS_255), final must change no ray fate off
the edges, and the errors must keep the tiers' order. The reference is most of the test's time
(about a minute on 2 cores at 1024x512)."""

from __future__ import annotations

import math
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bench.tiers import HOLDOUT, shot
from bench.tradeoff import holdout_scene, static_scenes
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
    """The held-out shot at the size of the file's held-out measurement: the Reference tier's
    render and every other tier's."""
    q = load_quality()
    block = next(m for m in q["measured"] if m["shot"] == HOLDOUT and m["device"] == q["derived_on"]["device"])
    scene, geo = shot(HOLDOUT, block["width"], block["height"])
    base = RenderSettings(device="cpu", **geo)
    ref = render(scene, replace(base, **tier_knobs("reference")), aovs=("fate",))
    tiers = {name: render(scene, replace(base, **tier_knobs(name)), aovs=("fate",)) for name in BUDGETS_255}
    return ref, tiers


def test_holdout_scene_is_not_a_sweep_scene():
    h = holdout_scene()
    for s in static_scenes().values():
        assert (h.spin, h.camera.r, h.camera.theta) != (s.spin, s.camera.r, s.camera.theta)
    assert load_quality()["holdout_scene"]["spin"] == h.spin


@pytest.mark.parametrize("name", [n for n in PRESET_NAMES if n in BUDGETS_255])
def test_each_tier_keeps_its_budget_on_the_held_out_scene(holdout, name):
    ref, tiers = holdout
    got = tiers[name]
    err = float(np.abs(_srgb(got.beauty) - _srgb(ref.beauty)).mean())
    assert 255.0 * err <= BUDGETS_255[name], (name, 255.0 * err, BUDGETS_255[name])
    if name == "final":
        changed = (got.aovs["fate"] != ref.aovs["fate"]) & _one_fate_around(ref.aovs["fate"])
        assert not changed.any(), int(changed.sum())


def test_the_tiers_errors_keep_their_order_on_the_held_out_scene(holdout):
    """Cheaper tiers err more: draft ≥ preview ≥ final against the reference (as measured here, not
    as the file says)."""
    ref, tiers = holdout
    err = [float(np.abs(_srgb(tiers[n].beauty) - _srgb(ref.beauty)).mean()) for n in ("draft", "preview", "final")]
    assert err[0] >= err[1] >= err[2], err


# The sweep's command and file: bench/tiers.py since the tiers are derived at the sizes users
# render, bench/tradeoff.py before, kernels/tradeoff.py before the measurements left kernels/
# (presets measured then name the command they were made with, and its file at their commit),
# with what the file must define.
SWEEPS = {
    "python -m bench.tiers": ("bench/tiers.py", ("def derive", "HOLDOUT")),
    "python -m bench.tradeoff": ("bench/tradeoff.py", ("def derive_presets", "def holdout_scene")),
    "python -m kernels tradeoff": ("kernels/tradeoff.py", ("def derive_presets", "def holdout_scene")),
}


def test_quality_json_names_a_commit_with_the_presets_code():
    """The shipped presets were measured at a commit that has the sweep's preset derivation and
    the hold-out check, so the figures' "commit" points at the code that made them."""
    q = load_quality()
    sweep, defines = next((v for command, v in SWEEPS.items() if q["source"].startswith(command)), (None, ()))
    assert sweep is not None and q["commit"] != "unknown", q["source"]
    try:
        shown = subprocess.run(["git", "-C", str(ROOT), "show", f"{q['commit']}:{sweep}"],
                               capture_output=True, text=True, timeout=30)  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        pytest.skip("no git here")
    if shown.returncode != 0 and "not a git repository" in shown.stderr:
        pytest.skip("not a git checkout")
    assert shown.returncode == 0, shown.stderr
    assert all(word in shown.stdout for word in defines), (sweep, defines)
    if "measured" in q:  # bench/tiers.py: the shots users render, the held-out one too
        shots = {(m["shot"], m["width"], m["height"]) for m in q["measured"] if m["device"] == q["derived_on"]["device"]}
        assert {("camera", 1952, 1112), ("sky", 4096, 2048)} <= shots and any(s[0] == "holdout" for s in shots), shots
    else:
        assert math.isclose(q["width"] / q["height"], 2.0)
