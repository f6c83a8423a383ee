"""Sequences that never cost more than exact frames (kernels/paths/choose.py): what auto chooses
and why, exact frames bitwise as rendered one by one, frames between grids within their bound
against exact renders made here, and the schedule's span tests output as frames."""

from __future__ import annotations

import copy
import json
import math
import os
from dataclasses import replace

import numpy as np
import pytest

from kernels import Camera, RenderSettings, preset, render
from kernels.cli import main
from kernels.io import read_exr_header
from kernels.paths import choose
from kernels.paths.choose import choose_measured, choose_sequence, device_class, grids_pay, predict, render_frames
from kernels.paths.schedule import PathRenderer, PathReport, camera_path
from kernels.projection import look_matrix
from kernels.scene import ValidationError

SETTINGS = RenderSettings(width=96, height=48, device="cpu", precision="float32", method="grid", samples=1)
PATH = (Camera(50.0, 0.45 * math.pi, 0.0), Camera(40.0, 0.42 * math.pi, 0.6))


def _scenes(n, start=PATH[0], end=PATH[1]):
    base = preset("thesis")
    return [replace(base, camera=c) for c in camera_path(start, end, n)]


def _row(settings=SETTINGS, exact=100.0, interp=40.0, grid=30.0, summary=5.0, key=45.0, test=20.0, bounded=None, bound=1.0 / 255.0):
    """A measurement (kernels/data/sequence.json's row) of 21 frames; ``bounded``: the error-bound
    schedule's total (default: what the per-frame figures make of 6 grids and 5 tests)."""
    if bounded is None:
        bounded = 6 * (grid + summary + key) + 15 * interp + 5 * test
    return {"precision": settings.precision, "samples": settings.samples, "width": settings.width, "height": settings.height,
            "exact_frame_ms": exact, "interp_frame_ms": interp, "grid_ms": grid, "summary_ms": summary, "key_frame_ms": key,
            "test_ms": test, "frames": 21, "bound": bound, "exact_total_ms": 21 * exact, "bound_total_ms": bounded,
            "frames_per_grid": 10}  # fmt: skip


def _table(*rows):
    return {"classes": {"cpu": {"card": "test CPU", "commit": "test", "rows": list(rows)}}}


def _srgb8(beauty):
    """8-bit sRGB of a linear image, by the IEC 61966-2-1 formula (not the engine's table)."""
    x = np.clip(beauty[..., :3].astype(np.float64), 0.0, 1.0)
    s = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)
    return np.rint(255.0 * s)


# -- what auto chooses --------------------------------------------------------------------------------
def test_what_rules_stored_grids_out_comes_before_any_measurement():
    cheap = _table(_row(interp=1.0, key=1.0, grid=1.0, summary=0.0, test=0.0))  # grids would win by the measurements
    scenes = _scenes(6)
    assert choose_sequence(scenes, replace(SETTINGS, method="pixel"), table=cheap).reason.startswith("the per-pixel method")
    assert "no frame lies between" in choose_sequence(scenes[:2], SETTINGS, table=cheap).reason
    moving = [replace(s, camera=replace(s.camera, velocity=(0.0, 0.0, 0.3))) for s in scenes]
    c = choose_sequence(moving, SETTINGS, table=cheap)
    assert c.sequence == "exact" and "camera moves" in c.reason
    pan = [replace(SETTINGS, projection="pinhole", look=look_matrix(5.0 * k, 0.0, 0.0)) for k in range(6)]
    c = choose_sequence([scenes[0]] * 6, pan, table=cheap)
    assert c.sequence == "exact" and "turns or changes its lens at frame 1" in c.reason
    zoom = [replace(SETTINGS, projection="pinhole", fov_deg=60.0 - 5.0 * k) for k in range(6)]
    assert "lens" in choose_sequence([scenes[0]] * 6, zoom, table=cheap).reason
    orbit = [replace(scenes[0], camera=Camera(50.0, 0.45 * math.pi, phi)) for phi in np.linspace(0.0, 1.0, 6)]
    assert "same grid" in choose_sequence(orbit, SETTINGS, table=cheap).reason
    assert choose_sequence(scenes, SETTINGS, table=cheap).sequence == "grids"  # nothing rules them out here


def test_auto_reads_the_measurements_of_this_device_class_precision_and_size():
    scenes = _scenes(21)
    assert device_class("cpu")[0] == "cpu"
    none = choose_sequence(scenes, SETTINGS, table={"classes": {}})
    assert none.sequence == "exact" and "no sequence measured on cpu" in none.reason
    dear = choose_sequence(scenes, SETTINGS, table=_table(_row(interp=120.0)))  # a frame between grids costs more
    assert dear.sequence == "exact" and "1.20x" in dear.reason and dear.measured["interp_frame_ms"] == 120.0
    assert dear.predicted_ms["grids"] > dear.predicted_ms["exact"]
    other = _table(_row(replace(SETTINGS, precision="float64"), interp=1.0), _row(replace(SETTINGS, samples=16), interp=1.0))
    c = choose_sequence(scenes, SETTINGS, table=other)  # only other precisions and edge samples measured
    assert c.sequence == "exact" and "no sequence of float32 without edge anti-aliasing" in c.reason
    far = _table(_row(replace(SETTINGS, width=1024, height=512), interp=1.0))  # 114x the pixels: beyond SIZE_FACTOR
    assert choose_sequence(scenes, SETTINGS, table=far).sequence == "exact"
    near = _table(_row(replace(SETTINGS, width=128, height=64)))  # 1.8x: stands for this size
    c = choose_sequence(scenes, SETTINGS, table=near, frames_per_grid=5)
    assert c.sequence == "grids" and c.frames_per_grid == 5 and c.error_bound is None
    # 21 frames every 5: 5 grids, 16 between, no test; 21 exact
    assert c.predicted_ms == pytest.approx({"exact": 2100.0, "grids": 5 * (30 + 5 + 45) + 16 * 40.0})


def test_the_prediction_counts_grids_frames_and_tests():
    row = _row()
    assert predict(row, 10, 2, 1) == {"exact": 1000.0, "grids": 2 * 80.0 + 8 * 40.0 + 20.0}
    # A few frames do not pay for the grids: exact, with both totals said.
    c = choose_measured(SETTINGS, 3, table=_table(_row(grid=300.0)))
    assert c.sequence == "exact" and "predicted" in c.reason and c.predicted_ms["grids"] >= c.predicted_ms["exact"]


def test_the_error_bound_needs_its_schedule_measured_cheaper():
    """The error bound's grids and tests are not known before the schedule runs: auto needs the
    schedule measured cheaper than exact frames on the calibration path, at a bound no tighter."""
    cheap_frames = dict(interp=10.0, key=10.0, grid=10.0, summary=0.0, test=0.0)
    assert choose_measured(SETTINGS, 21, table=_table(_row(**cheap_frames))).sequence == "grids"
    c = choose_measured(SETTINGS, 21, table=_table(_row(**cheap_frames, bounded=2500.0)))  # its tests cost more than exact frames
    assert c.sequence == "exact" and "schedule measured 2.5 s against 2.1 s exact on 21 frames" in c.reason
    c = choose_measured(SETTINGS, 21, error_bound=0.5 / 255.0, table=_table(_row(**cheap_frames)))
    assert c.sequence == "exact" and "tighter than the one measured" in c.reason
    assert choose_measured(SETTINGS, 21, error_bound=4.0 / 255.0, table=_table(_row(**cheap_frames))).sequence == "grids"
    # frames per grid: the grids are known, the prediction alone decides, for spans no longer than measured
    assert choose_measured(SETTINGS, 21, frames_per_grid=5, table=_table(_row(**cheap_frames, bounded=2500.0))).sequence == "grids"
    c = choose_measured(SETTINGS, 41, frames_per_grid=20, table=_table(_row(**cheap_frames)))
    assert c.sequence == "exact" and "longer than measured" in c.reason


def test_bad_requests_are_refused():
    scenes = _scenes(4)
    with pytest.raises(ValidationError, match="must be one of"):
        choose_sequence(scenes, SETTINGS, "sometimes")
    with pytest.raises(ValidationError, match="leave it out for exact"):
        choose_sequence(scenes, SETTINGS, "exact", error_bound=0.01)
    with pytest.raises(ValidationError, match="not both"):
        choose_sequence(scenes, SETTINGS, "auto", error_bound=0.01, frames_per_grid=2)
    with pytest.raises(ValidationError, match="method grid"):
        choose_sequence(scenes, replace(SETTINGS, method="pixel"), "grids")


# -- the frames --------------------------------------------------------------------------------------
def test_exact_frames_are_the_frames_rendered_one_by_one():
    """Where auto chooses exact frames, each is bitwise the still of its camera, rendered here
    with a fresh session."""
    scenes = _scenes(4)
    settings = replace(SETTINGS, samples=4)
    c = choose_sequence(scenes, settings, table=_table(_row(replace(SETTINGS, samples=4), interp=150.0)))
    assert c.sequence == "exact" and c.source == "auto"
    got = {}
    run = render_frames(scenes, settings, c, lambda k, r: got.setdefault(k, r))
    assert run.path is None and sorted(got) == [0, 1, 2, 3]
    for k, sc in enumerate(scenes):
        ref = render(sc, settings, aovs=("fate",))
        assert np.array_equal(got[k].beauty, ref.beauty) and np.array_equal(got[k].aovs["fate"], ref.aovs["fate"])


@pytest.mark.parametrize("samples", [1, 4])
def test_frames_between_grids_stay_within_their_bound_of_exact_renders(samples):
    """Where auto chooses stored grids (here by a table that says they pay), every frame's mean
    |ΔsRGB| against the exact render of its own camera, made here, is within the error bound."""
    settings = replace(SETTINGS, width=128, height=64, samples=samples)
    bound = 2.0 / 255.0
    scenes = _scenes(9)
    c = choose_sequence(scenes, settings, error_bound=bound, table=_table(_row(settings, interp=10.0)))
    assert c.sequence == "grids" and c.error_bound == bound
    got = {}
    run = render_frames(scenes, settings, c, lambda k, r: got.setdefault(k, r.beauty))
    assert sorted(got) == list(range(9)) and run.switched_at is None
    between = [k for k in range(9) if k not in run.keys]
    assert between, run.keys  # the test is about frames made between grids
    for k, sc in enumerate(scenes):
        exact = render(sc, settings, aovs=()).beauty
        err = float(np.abs(_srgb8(got[k]) - _srgb8(exact)).mean()) / 255.0
        assert err <= bound, (k, 255 * err, run.keys)
        if k in run.keys:
            assert np.array_equal(got[k], exact)  # a key frame is its own grid's exact frame


def test_a_run_outputs_its_tests_frames_as_schedule_then_render_makes_them():
    settings = replace(SETTINGS, samples=4)
    scenes = _scenes(11, PATH[0], Camera(30.0, 0.40 * math.pi, 1.0))
    first = PathRenderer(scenes, settings, probes=1000)
    keys = first.schedule(error_bound=1.0 / 255.0)
    a = {}
    first.render(keys, lambda k, r: a.setdefault(k, (r.beauty, r.aovs)))
    second = PathRenderer(scenes, settings, probes=1000)
    order, b = [], {}
    assert second.run(lambda k, r: (order.append(k), b.setdefault(k, (r.beauty, r.aovs))), error_bound=1.0 / 255.0) == keys
    assert order == list(range(11)) and second.report.probes == first.report.probes
    for k in range(11):
        assert np.array_equal(a[k][0], b[k][0]), k
        for name in a[k][1]:
            assert np.array_equal(a[k][1][name], b[k][1][name]), (k, name)
    rep = second.report
    splits = sum(p["split"] for p in rep.probes)
    assert rep.test_frames == first.report.test_frames
    # made for the tests alone: the middles of the spans that were split
    assert rep.test_frames - rep.reused_frames == splits and rep.reused_frames > 0


def test_a_run_without_room_to_hold_its_tests_frames_makes_them_again(monkeypatch):
    from kernels.paths import schedule

    scenes = _scenes(7)
    first = PathRenderer(scenes, SETTINGS, probes=500)
    a = {}
    first.render(first.schedule(error_bound=1.0 / 255.0), lambda k, r: a.setdefault(k, r.beauty))
    monkeypatch.setattr(schedule, "HELD_BYTES", 0)
    second = PathRenderer(scenes, SETTINGS, probes=500)
    b = {}
    second.run(lambda k, r: b.setdefault(k, r.beauty), error_bound=1.0 / 255.0)
    assert second.report.test_frames > 0 and second.report.reused_frames == 0
    assert sorted(b) == list(range(7)) and all(np.array_equal(a[k], b[k]) for k in a)


def test_auto_gives_way_to_exact_frames_where_the_sequence_itself_says_grids_cost_more(monkeypatch):
    """After a span, auto's stored grids are measured on the sequence's own frames; where they
    lose, the rest are exact frames (bitwise the stills)."""
    scenes = _scenes(9)
    c = choose_sequence(scenes, SETTINGS, frames_per_grid=4, table=_table(_row(interp=10.0)))
    assert c.sequence == "grids"
    monkeypatch.setattr(choose, "grids_pay", lambda path: (False, "measured dearer"))
    got = {}
    run = render_frames(scenes, SETTINGS, c, lambda k, r: got.setdefault(k, r))
    assert sorted(got) == list(range(9)) and run.switched_at == 4 and run.switch_reason == "measured dearer"
    for k in range(4, 9):
        assert "keys" not in got[k].stats and np.array_equal(got[k].beauty, render(scenes[k], SETTINGS, aovs=()).beauty)
    explicit = replace(c, source="explicit")  # asked for: kept whatever the measurement
    run = render_frames(scenes, SETTINGS, explicit, lambda k, r: None)
    assert run.switched_at is None and run.keys == [0, 4, 8]


def test_grids_pay_compares_frames_between_grids_with_key_frames():
    class Path:
        report = PathReport(keys=[0, 4], made=[0, 1, 2, 3], frame_ms=[10.0, 5.0, 5.0, 5.0], grid_ms=[40.0, 40.0])

    assert grids_pay(Path)[0]  # 5 ms against 40 + 10 ms
    Path.report = PathReport(keys=[0, 4], made=[0, 1, 2, 3], frame_ms=[10.0, 60.0, 60.0, 60.0], grid_ms=[40.0, 40.0])
    ok, why = grids_pay(Path)
    assert not ok and "60 ms" in why and "50 ms" in why
    Path.report = PathReport(keys=[0, 4], made=[0, 1, 2, 3], frame_ms=[10.0, 5.0, 5.0, 5.0], grid_ms=[40.0, 40.0], test_ms=300.0)
    assert not grids_pay(Path)[0]  # the tests count against the frames between grids


# -- the command line --------------------------------------------------------------------------------------
def _animate(tmp_path, name, *extra):
    out = tmp_path / name / "f_##.exr"
    report = tmp_path / f"{name}.json"
    args = ["animate", "--device", "cpu", "--precision", "float32", "--method", "grid", "--width", "48", "--height", "24",
            "--samples", "4", "--from", "50,0.45pi,0", "--to", "40,0.42pi,0.6", "--frames", "5", "--out", str(out),
            "--report", str(report), *extra]  # fmt: skip
    assert main(args) == 0
    return out.parent, json.loads(report.read_text())


def _pixels(folder, k):
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(folder / f"f_{k:02d}.exr"))
    try:
        return np.asarray(inp.read_image(0, 0, 0, 4, "float"))
    finally:
        inp.close()


def test_animate_auto_says_its_choice_and_equals_exact_where_it_chooses_exact(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(choose, "_tables", {choose.TABLE_PATH: _table(_row(replace(SETTINGS, width=48, height=24, samples=4), interp=500.0))})
    auto, rep = _animate(tmp_path, "auto")
    out = capsys.readouterr().out
    assert "sequence exact frames (auto: a frame between grids measured 500 ms" in out
    assert rep["sequence_choice"]["sequence"] == "exact" and rep["sequence_choice"]["source"] == "auto" and "path" not in rep
    exact, rep_e = _animate(tmp_path, "exact", "--sequence", "exact")
    assert "sequence exact frames (explicit: asked for)" in capsys.readouterr().out
    for k in range(5):
        assert np.array_equal(_pixels(auto, k), _pixels(exact, k)), k
    grids, rep_g = _animate(tmp_path, "grids", "--sequence", "grids", "--frames-per-grid", "2")
    assert rep_g["path"]["grids"] == [0, 2, 4] and "stored grids (explicit" in capsys.readouterr().out
    assert read_exr_header(str(grids / "f_01.exr"))["stats"]["keys"] == [0, 2]


def test_animate_refuses_what_cannot_be(tmp_path, capsys):
    base = ["animate", "--device", "cpu", "--width", "32", "--height", "16", "--frames", "3"]
    assert main([*base, "--method", "grid", "--sequence", "exact", "--error-bound", "0.01"]) == 2
    assert "leave it out for exact frames" in capsys.readouterr().err
    assert main([*base, "--sequence", "grids"]) == 2
    assert "stored grids need the adaptive grid" in capsys.readouterr().err
    assert main([*base, "--sequence", "often"]) == 2
    assert "invalid choice" in capsys.readouterr().err
    assert main([*base, "--method", "grid", "--sequence", "grids", "--camera-velocity", "0,0,0.2"]) == 2
    assert "moving camera" in capsys.readouterr().err



def test_the_shipped_table_holds_what_choose_reads():
    """kernels/data/sequence.json (bench/sequence_cost.py --table-out): every row has the fields
    the choice reads, each a measurement (positive), each naming its commit."""
    table = choose.sequence_table()
    assert table["classes"], "kernels/data/sequence.json holds no measurements"
    for cls, entry in table["classes"].items():
        assert entry["rows"] and entry.get("card")
        for row in entry["rows"]:
            for key in ("exact_frame_ms", "interp_frame_ms", "grid_ms", "key_frame_ms", "exact_total_ms", "bound_total_ms", "bound"):
                assert row[key] > 0, (cls, key)
            for key in ("summary_ms", "test_ms"):
                assert row[key] >= 0, (cls, key)
            assert row["precision"] in ("float32", "float64") and row["samples"] >= 1 and row["frames_per_grid"] >= 1
            assert row["frames"] >= 3 and isinstance(row["commit"], str) and row["commit"]
            assert row["interp_frame_ms"] == max(row["interp_bound_ms"], row["interp_spaced_ms"])
