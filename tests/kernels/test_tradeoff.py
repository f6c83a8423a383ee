"""The quality tiers: the sweep that picks them (bench/tradeoff.py) at CI size, the shipped presets'
ordering (kernels/quality.py), ``render --quality``."""

from __future__ import annotations

import json
import math

import pytest

from bench import tradeoff
from kernels import cli
from kernels.quality import QUALITY_PATH, TIERS as PRESET_NAMES, knobs as quality_knobs, load as load_quality

FAMILIES = {
    "precision_tolerance", "grid_precision", "grid_deform_bound", "edge_samples", "bake_scale",
    "path_frames_per_grid", "path_error_bound",
}  # fmt: skip  (grid min/max level rows need more levels than 32x16 has; the full sweep has them)
ERROR_KEYS = ("srgb_mean_abs", "srgb_p99_abs", "srgb_psnr_db")
AOV_KEYS = ("fate_mismatch_fraction", "fate_mismatch_off_edge_fraction")


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    d = tmp_path_factory.mktemp("tradeoff")
    out, quality = d / "tradeoff.json", d / "quality.json"
    argv = ["--quick", "--device", "cpu", "--width", "32", "--height", "16", "--frames", "3",
            "--out", str(out), "--quality-out", str(quality)]  # fmt: skip
    assert tradeoff.main(argv) == 0
    return json.loads(out.read_text()), json.loads(quality.read_text())


def test_quick_sweep_measures_every_knob(quick):
    report, _ = quick
    assert report["reference"] == {"method": "pixel", "precision": "float64", "tolerance": 1e-12, "samples": 1}
    assert {r["family"] for r in report["results"]} >= FAMILIES
    assert {r["scene"] for r in report["results"]} == {"thesis", "edge-on", "close", "fly-in"}
    for r in report["results"]:
        assert math.isfinite(r["wall_ms"]) and r["wall_ms"] > 0.0, r
        assert all(k in r["error"] for k in ERROR_KEYS), r
        if r["family"] != "bake_scale":  # a bake is compared as an image only
            assert all(0.0 <= r["error"][k] <= 1.0 for k in AOV_KEYS), r
        if r["family"] == "edge_samples":
            assert all(k in r["error"]["vs_supersampled"] for k in ERROR_KEYS)


def _check_order(presets: dict, cheapest: bool = True) -> None:
    """Draft least accurate, reference most accurate and slowest; with ``cheapest``, draft fastest
    (at CI size, 32x16, draft and preview differ by less than the timing noise: not asserted)."""
    s = {n: presets[n]["summary"] for n in PRESET_NAMES}
    cost = {n: s[n]["wall_ms_mean"] for n in PRESET_NAMES}
    error = {n: s[n]["supersampled_mean_abs_worst"] for n in PRESET_NAMES}
    assert max(cost, key=cost.get) == "reference" and cost["draft"] < cost["reference"], cost
    if cheapest:
        assert min(cost, key=cost.get) == "draft", cost
    assert error["draft"] == max(error.values()) and error["reference"] == min(error.values()), error
    assert all(presets[n]["knobs"]["samples"] <= presets[m]["knobs"]["samples"] for n, m in zip(PRESET_NAMES, PRESET_NAMES[1:]))


def test_shipped_presets_are_ordered():
    q = load_quality()
    assert set(q["presets"]) == set(PRESET_NAMES)
    assert q["presets"]["reference"]["knobs"]["precision"] == "float64" and q["presets"]["reference"]["knobs"]["tolerance"] == 1e-12
    _check_order(q["presets"])


def test_fresh_quick_presets_are_ordered(quick):
    _, quality = quick
    _check_order(quality["presets"], cheapest=False)


def test_quick_sweep_remeasures_the_presets_on_the_held_out_scene(quick):
    """Every preset is re-rendered on the held-out scene, with a verdict on its claim (the verdict
    itself is asserted on the shipped 256x128 sweep: test_trade_presets.py)."""
    report, quality = quick
    assert report["holdout_scene"]["camera"][0] == 35.0
    for name in PRESET_NAMES:
        h = quality["presets"][name]["holdout"]
        assert isinstance(h["holds"], bool) and h["wall_ms"] > 0.0
        assert 0.0 <= h["srgb_mean_abs"] <= 1.0 and 0.0 <= h["supersampled_mean_abs"] <= 1.0


def test_pareto_keeps_only_undominated_points():
    pts = [(1.0, 5.0), (2.0, 1.0), (3.0, 2.0), (0.5, 9.0), (4.0, 0.5)]
    assert sorted(tradeoff.pareto(pts)) == [0, 1, 3, 4]


@pytest.mark.parametrize("level", PRESET_NAMES)
def test_quality_sets_the_presets_knobs(level):
    argv = ["render", "--quality", level]
    args = cli.make_parser().parse_args(argv)
    cli.apply_quality(args, argv)
    s = cli.build_settings(args)
    k = quality_knobs(level, QUALITY_PATH)
    assert (s.method, s.precision, s.tolerance, s.samples) == (k["method"], k["precision"], k["tolerance"], k["samples"])
    assert (s.min_level, s.max_level) == (k["min_level"], k["max_level"])


def test_explicit_flags_override_the_quality():
    argv = ["render", "--quality", "reference", "--samples", "4", "--precision", "float32", "--tolerance", "1e-6"]
    args = cli.make_parser().parse_args(argv)
    cli.apply_quality(args, argv)
    s = cli.build_settings(args)
    assert (s.samples, s.precision, s.tolerance) == (4, "float32", 1e-6)
    assert s.method == quality_knobs("reference")["method"]
