"""The shipped quality presets (kernels/data/quality.json) hold their claimed error on a scene the
sweep did not use (issue 13: "every preset's claimed error holds when re-measured on a scene the
sweep did not use"), and the JSON is the sweep's output from a commit that has the presets' code."""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import pytest

from kernels import Camera, Disk, Scene
from kernels.tradeoff import BUDGETS_255, PRESET_NAMES, load_quality, measure_presets

ROOT = Path(__file__).resolve().parents[2]
# Not one of the sweep's scenes (thesis a = 0.999 at (50, 0.45π), edge-on, close, the fly-in):
# another spin, camera and disk, every fate on screen.
UNSEEN = Scene(spin=0.7, camera=Camera(35.0, 0.4 * math.pi, 0.5), disk=Disk(None, 30.0))
SIZE = (128, 64)  # large enough that the grid has its levels and edges are a minority of pixels


@pytest.fixture(scope="module")
def measured():
    q = load_quality()
    return q, measure_presets(q["presets"], {"unseen": UNSEEN}, *SIZE, "cpu", repeat=1)


@pytest.mark.parametrize("name", [n for n in PRESET_NAMES if n in BUDGETS_255])
def test_preset_error_holds_on_an_unseen_scene(measured, name):
    """Mean |ΔsRGB| within the preset's budget against both the sweep's reference (float64 1e-12,
    one ray per pixel) and its supersampled one (anti-aliasing moves a picture away from one ray
    per pixel by design: a preset with edge samples is judged against the supersampled reference,
    as the sweep chose it); final: no fate changed off the edges either."""
    q, m = measured
    budget = q["presets"][name]["budget_255"] / 255.0
    e = m[name]["unseen"]["error"]
    samples = q["presets"][name]["knobs"].get("samples", 1)
    err = e["vs_supersampled"]["srgb_mean_abs"] if samples > 1 else e["srgb_mean_abs"]
    assert err <= budget, (name, 255 * err, q["presets"][name]["budget_255"])
    if name == "final":
        assert e["fate_mismatch_off_edge_fraction"] == 0.0, e


def test_presets_keep_their_order_on_the_unseen_scene(measured):
    _, m = measured
    err = {n: m[n]["unseen"]["error"]["vs_supersampled"]["srgb_mean_abs"] for n in PRESET_NAMES}
    assert err["reference"] == min(err.values()) and err["draft"] == max(err.values()), err


def test_quality_json_names_a_commit_with_the_presets_code():
    """The shipped presets were measured at a commit that has kernels/tradeoff.py's preset
    derivation (``derive_presets``), so the figures' "commit" points at the code that made them."""
    q = load_quality()
    assert q["source"].startswith("python -m kernels tradeoff") and q["commit"] != "unknown"
    try:
        shown = subprocess.run(["git", "-C", str(ROOT), "show", f"{q['commit']}:kernels/tradeoff.py"],
                               capture_output=True, text=True, timeout=30)  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        pytest.skip("no git here")
    if shown.returncode != 0 and "not a git repository" in shown.stderr:
        pytest.skip("not a git checkout")
    assert shown.returncode == 0, shown.stderr
    assert "def derive_presets" in shown.stdout and "def measure_presets" in shown.stdout
