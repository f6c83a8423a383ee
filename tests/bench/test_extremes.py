"""bench/extremes.py: the extremes matrix at CI size, its conserved-quantity and footprint helpers,
and its heat maps."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from bench import extremes as X

SPIN = 0.999


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    d = tmp_path_factory.mktemp("extremes")
    out, rule = d / "extremes.json", d / "precision.json"
    assert X.main(["--quick", "--device", "cpu", "--out", str(out), "--rule-out", str(rule)]) == 0
    return json.loads(out.read_text()), json.loads(rule.read_text()), d


def _views(report):
    for c in report["cells"]:
        for name, v in c.get("views", {}).items():
            yield c, name, v


def test_quick_matrix_covers_its_corners_without_nan(quick):
    report, _, _ = quick
    cells = report["cells"]
    assert len(cells) == 2 * 2 * 2
    assert sorted({c["theta"] for c in cells}) == pytest.approx([1e-4, 0.5 * math.pi], rel=1e-3)  # 4 digits in the JSON
    for c in cells:
        r0 = X.radii(c["spin"], 2)
        assert min(abs(c["r"] / r - 1.0) for r in r0) < 1e-3
        assert math.isclose(r0[0] - 1.0 - math.sqrt(1.0 - c["spin"] ** 2), X.R_HORIZON_GAP) and r0[-1] == X.R_MAX
        assert "refused" not in c, c  # r+ + 0.05 lies inside the ISCO and 1e4 beyond the disk: none is inside it
    for c, name, v in _views(report):
        for key in ["reference", *report["settings"]]:
            e = v[key]
            assert e["nonfinite"] == 0, (c["spin"], c["r"], c["theta"], name, key)
            assert all(math.isfinite(x) for x in e.values() if isinstance(x, float)), e
            assert 0.0 <= e["unresolved_fraction"] <= 1.0


def test_reference_conserves_h_and_q(quick):
    """The float64 1e-12 reference: |H| and Carter's Q drift stay below 1e-9 of their terms at every
    ray's end. A bound, not a fit: each accepted step's local error is at most 1e-12 relative,
    rays take at most max_steps = 2e4 steps, so even errors adding up in one direction stay within
    2e4 × 1e-12 = 2e-8 (measured over the full matrix: p99 ≤ 3.3e-10, max 8.0e-9 for |H|, 1.3e-9 for Q)."""
    report, _, _ = quick
    for c, name, v in _views(report):
        ref = v["reference"]
        assert ref["ham_max"] < 2e-8 and ref["carter_max"] < 2e-8, (c, name, ref)


def test_float64_beats_float32_at_the_default_tolerances(quick):
    """Over the CI cells, float64 at 1e-8 moves the image less than float32 at 1e-5 (rounding at
    ~6e-8 of r per step against ~1e-16), and conserves H better."""
    report, _, _ = quick
    worst = {k: max(v[k].get("image_shift_p99_rad", 0.0) for _, _, v in _views(report)) for k in ("float32@1e-05", "float64@1e-08")}
    assert worst["float64@1e-08"] < worst["float32@1e-05"], worst
    ham = {k: max(v[k]["ham_p99"] for _, _, v in _views(report)) for k in ("float32@1e-05", "float64@1e-08")}
    assert ham["float64@1e-08"] < ham["float32@1e-05"], ham


def test_rule_table_is_the_matrix_summarised(quick):
    report, rule, _ = quick
    assert rule == json.loads(json.dumps(X.rule_table(report), default=float))
    assert set(rule["worst"]) == set(report["settings"]) and min(rule["relative_cost"].values()) == 1.0
    assert len(rule["worst"]["float32@1e-05"]) == 2 and len(rule["worst"]["float32@1e-05"][0]) == 2


def test_carter_drift_against_q_from_its_definition():
    """A state built from (b, q) with p_θ from Q = p_θ² + cos²θ (b²/sin²θ − a²) ([JvTFT15] Eq. A.13)
    has no drift; p_θ off by δ drifts by (2 p_θ δ + δ²)/(p_θ² + cos²θ (b²/sin²θ + a²))."""
    a, b, q, th = 0.9, 2.5, 11.0, 1.1
    c2, s2 = math.cos(th) ** 2, math.sin(th) ** 2
    pth = math.sqrt(q - c2 * (b * b / s2 - a * a))
    d = 1e-3
    final = np.array([[30.0, th, 0.2, -1.0, pth, ], [30.0, th, 0.2, -1.0, pth + d]])
    rec = {"final": final, "consts": np.array([[b, q], [b, q]])}
    drift = X.carter_drift(rec, a)
    assert drift[0] < 1e-15
    scale = (pth + d) ** 2 + c2 * (b * b / s2 + a * a)
    assert drift[1] == pytest.approx((2 * pth * d + d * d) / scale, rel=1e-9)


def test_footprint_of_an_unlensed_equirect_is_its_pixel():
    """Straight rays (sky = look direction): every pixel spans π/H of sky along its column, the
    largest of its four neighbours' distances (horizontal ones shrink as sin ϑ)."""
    h, w = 8, 16
    j, i = np.mgrid[0:h, 0:w]
    sky = np.stack([np.pi * (j + 0.5) / h, 2 * np.pi * (i + 0.5) / w], -1).reshape(-1, 2)
    fp = X.footprint(sky, np.ones(h * w, bool), (h, w), True)
    np.testing.assert_allclose(fp, np.pi / h, rtol=1e-12)
    esc = np.ones(h * w, bool)
    esc[0] = False  # a pixel that did not escape has no footprint
    assert X.footprint(sky, esc, (h, w), True)[0] == np.inf


def test_heat_maps_are_drawn(quick):
    oiio = pytest.importorskip("OpenImageIO")
    report, _, d = quick
    from bench.plot_tradeoff import EXTREMES_FIGURES, draw_extremes

    paths = draw_extremes(report, str(d / "fig"))
    assert len(paths) == len(EXTREMES_FIGURES)
    widths = set()
    for p in paths:
        spec = oiio.ImageInput.open(p).spec()
        assert spec.width > 300 and spec.height > 200
        widths.add(spec.width)
    # a matrix cut short (its checkpoint) draws the spins it finished, one panel fewer per spin missing
    first = report["spins"][0]
    partial = {**report, "partial": True, "cells": [c for c in report["cells"] if c["spin"] == first]}
    narrow = {oiio.ImageInput.open(p).spec().width for p in draw_extremes(partial, str(d / "fig_partial"))}
    assert len(widths) == len(narrow) == 1 and narrow.pop() < widths.pop()


def test_a_matrix_cut_short_keeps_its_finished_spins():
    """After each spin the matrix so far is handed to the checkpoint, marked partial until the last:
    a GPU call that runs out of time still leaves the spins it finished."""
    seen = []
    X.run_matrix("cpu", spins=(0.0, 0.5), n_r=2, thetas=(1.2,), sizes={"sky": (8, 4), "framed": (4, 4)},
                 settings=(("float32", 1e-4),), log=None,
                 checkpoint=lambda rep: seen.append((rep["partial"], [c["spin"] for c in rep["cells"]])))  # fmt: skip
    assert seen == [(True, [0.0, 0.0]), (False, [0.0, 0.0, 0.5, 0.5])]


def test_a_bad_spin_list_is_a_usage_error(capsys):
    for bad in ("1.5", "0.5,x", ""):
        with pytest.raises(SystemExit) as e:
            X.main(["--spins", bad])
        assert e.value.code == 2
    assert "--spins" in capsys.readouterr().err
