"""The shipped quality presets (kernels/data/quality.json) hold their claimed error on a scene the
tiers were not derived from (docs/TRADEOFF.md: every preset's claimed error holds when
re-measured on a held-out scene), and the JSON names a commit that has the presets' code.

The claim is re-measured by the measurement itself (bench/tiers.py: the ``holdout`` shot, the
held-out scene of bench/tradeoff.py ``holdout_scene`` as a full sky) and checked here from the
committed measurement; that the sweep's hold-out step runs is tested at CI size in
test_tradeoff.py."""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import pytest

from bench.tradeoff import holdout_scene, static_scenes
from kernels.quality import BUDGETS_255, TIERS as PRESET_NAMES, load as load_quality

ROOT = Path(__file__).resolve().parents[2]


def test_holdout_scene_is_not_a_sweep_scene():
    h = holdout_scene()
    for s in static_scenes().values():
        assert (h.spin, h.camera.r, h.camera.theta) != (s.spin, s.camera.r, s.camera.theta)


@pytest.mark.parametrize("name", [n for n in PRESET_NAMES if n in BUDGETS_255])
def test_shipped_preset_error_holds_on_the_held_out_scene(name):
    """Against the supersampled reference where the preset has edge samples (as the sweep chose
    them), else the one-ray reference; final: no fate changed off the edges either."""
    q = load_quality()
    p = q["presets"][name]
    h = p["holdout"]
    assert q["holdout_scene"]["spin"] == holdout_scene().spin
    err = h["supersampled_mean_abs"] if p["knobs"].get("samples", 1) > 1 else h["srgb_mean_abs"]
    assert 255 * err <= p["budget_255"], (name, 255 * err, p["budget_255"])
    if name == "final":
        assert h["fate_mismatch_off_edge"] == 0.0
    assert h["holds"] is True


def test_shipped_presets_keep_their_order_on_the_held_out_scene():
    q = load_quality()
    err = {n: q["presets"][n]["holdout"]["supersampled_mean_abs"] for n in PRESET_NAMES}
    cost = {n: q["presets"][n]["holdout"]["wall_ms"] for n in PRESET_NAMES}
    assert err["reference"] == min(err.values()) and err["draft"] == max(err.values()), err
    assert max(cost, key=cost.get) == "reference", cost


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
