"""kernels/autoprecision.py: the precision rule, checked on scenes the extremes matrix did not use,
and where it shows (render metadata, the CLI)."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import pytest

from bench import extremes as X
from bench.errors import REFERENCE
from kernels import Camera, Disk, RenderSettings, Scene, ValidationError, validate
from kernels.autoprecision import PIXEL_FRACTION, RULE_PATH, choose, predicted_error, rule_table
from kernels.cli import main
from kernels.metric import horizon_radius
from kernels.pipeline import render
from kernels.projection import look_matrix
from kernels.session import Session

ROOT = Path(__file__).resolve().parents[2]


def _pinhole(width: int, height: int, fov: float, **kw) -> RenderSettings:
    return RenderSettings(width=width, height=height, projection="pinhole", fov_deg=fov, device="cpu", samples=1, **kw)


# Scenes the matrix did not use (its spins are 0, ±0.5, 0.9, 0.99, 0.999, 0.9999; its θ 1e-4, 0.01,
# 0.2, 0.7, 1.2, π/2; its radii r+ + 0.05 ... 1e4 in 6 log steps; its views 64x32 and 32x32):
UNSEEN = {
    # far and narrow, as a far camera's narrow shot (r = 1e4, 0.25°, docs/TRADEOFF.md): pixels of 3.6e-5 rad
    "far-narrow": (Scene(spin=0.7, camera=Camera(5000.0, 1.0, 0.3), disk=Disk(None, 25.0)), _pinhole(48, 24, 0.1)),
    # just outside the horizon near the equator, a 10° view out of the hole's shadow (yaw 180°):
    # every ray escapes, after a long climb out
    "near-horizon-out": (Scene(spin=0.8, camera=Camera(horizon_radius(0.8) + 0.08, 1.5, 0.0), disk=None),
                         _pinhole(48, 24, 10.0, look=look_matrix(180.0, 0.0, 0.0))),
    # an ordinary shot
    "ordinary": (Scene(spin=0.3, camera=Camera(30.0, 1.35, 0.0), disk=Disk(None, 18.0)), _pinhole(48, 24, 40.0)),
}


def _measure(scene: Scene, settings: RenderSettings, precision: str, tolerance: float, ref) -> dict:
    v = X.trace_view(scene, replace(settings, precision=precision, tolerance=tolerance), Session())
    return {**X.health(v, scene.spin), **X.compare(v, ref)}


@pytest.fixture(scope="module")
def unseen():
    out = {}
    for name, (scene, settings) in UNSEEN.items():
        ref = X.trace_view(scene, replace(settings, precision=REFERENCE["precision"], tolerance=REFERENCE["tolerance"]), Session())
        c = choose(scene, replace(settings, precision="auto"))
        out[name] = (scene, settings, ref, c, _measure(scene, settings, c.precision, c.tolerance, ref))
    return out


@pytest.mark.parametrize("name", UNSEEN)
def test_auto_choice_keeps_the_image_within_a_pixel(unseen, name):
    """Measured against the float64 1e-12 reference on a scene the rule was not derived from: the
    image moves by less than the pixel (p99), no fate changes off the edges, no extra unresolved
    rays, nothing non-finite."""
    scene, settings, ref, c, m = unseen[name]
    assert c.safe and c.source == "auto", c
    assert m["image_shift_p99_rad"] < c.pixel_rad, (name, c, m)
    assert m["fate_mismatch_off_edge_fraction"] == 0.0 and m["nonfinite"] == 0, m
    assert m["unresolved_fraction"] <= X.health(ref, scene.spin)["unresolved_fraction"], m


def test_the_rule_rejects_what_really_fails(unseen):
    """Not vacuous: near the horizon, looking out, float32 at 1e-3 (the tolerance of the shipped
    'final' preset) moves the image by more than a pixel (measured: 2.7 px), and the rule picked
    something else, which holds (test above)."""
    scene, settings, ref, c, _ = unseen["near-horizon-out"]
    m = _measure(scene, settings, "float32", 1e-3, ref)
    assert m["image_shift_p99_rad"] > c.pixel_rad, m
    assert not choose(scene, replace(settings, precision="float32", tolerance=1e-3)).safe
    assert (c.precision, c.tolerance) != ("float32", 1e-3)


def test_explicit_precision_is_kept_and_warned_about_when_unsafe(unseen):
    scene, settings, *_ = unseen["near-horizon-out"]
    c = choose(scene, replace(settings, precision="float32", tolerance=1e-3))
    assert (c.precision, c.tolerance, c.source, c.safe) == ("float32", 1e-3, "explicit", False)
    assert c.warning and "auto would pick" in c.warning
    ok = choose(scene, replace(settings, precision="float64", tolerance=1e-10))
    assert ok.safe and ok.warning is None


@pytest.mark.parametrize("source", ["preset", "default"])
def test_a_presets_or_the_defaults_unsafe_precision_is_replaced(unseen, source):
    scene, settings, *_ = unseen["near-horizon-out"]
    c = choose(scene, replace(settings, precision="float32", tolerance=1e-3), source=source)
    auto = choose(scene, replace(settings, precision="auto"))
    assert (c.precision, c.tolerance, c.source) == (auto.precision, auto.tolerance, source) and c.safe
    kept = choose(scene, replace(settings, precision="float64", tolerance=1e-10), source=source)
    assert (kept.precision, kept.tolerance, kept.safe) == ("float64", 1e-10, True)


def test_a_camera_below_the_equator_reads_its_mirror_image():
    """The metric and the disk are symmetric about the equator and the matrix measured θ ≤ π/2:
    a camera at π − θ gets the prediction and the choice of the camera at θ."""
    scene, settings = UNSEEN["ordinary"]
    mirror = replace(scene, camera=Camera(scene.camera.r, math.pi - scene.camera.theta, scene.camera.phi))
    above, below = choose(scene, replace(settings, precision="auto")), choose(mirror, replace(settings, precision="auto"))
    assert below.predicted_rad is not None and below.safe
    assert (below.precision, below.tolerance, below.predicted_rad) == (above.precision, above.tolerance, above.predicted_rad)


def test_a_sequence_gets_the_choice_of_its_most_demanding_frame():
    """A sequence keeps one precision (its session and grids are per precision): the choice its
    most demanding frame needs, which is then safe for every frame; not vacuous, the two frames
    alone choose differently."""
    from kernels.autoprecision import settle_frames

    near, settings = UNSEEN["near-horizon-out"]
    ordinary = replace(UNSEEN["ordinary"][0], camera=Camera(30.0, 1.35, 0.0))
    auto = replace(settings, precision="auto")
    alone = [choose(sc, auto) for sc in (ordinary, near)]
    cost = rule_table()["relative_cost"]
    assert len({(c.precision, c.tolerance) for c in alone}) == 2, alone
    demanding = max(alone, key=lambda c: cost[f"{c.precision}@{c.tolerance:g}"])
    for frames in ([ordinary, near], [near, ordinary]):
        got, c = settle_frames(frames, auto)
        assert (c.precision, c.tolerance) == (demanding.precision, demanding.tolerance) == (got.precision, got.tolerance)
        for sc in frames:
            err, _why = predicted_error(c.precision, c.tolerance, sc.camera.r, sc.camera.theta)
            assert err is not None and err <= c.bound_rad, (sc.camera, err, c)


def test_outside_the_matrix_nothing_is_claimed():
    scene = Scene(spin=0.5, camera=Camera(5.0e4, 1.0, 0.0), disk=None)
    c = choose(scene, _pinhole(32, 16, 0.01, precision="auto"))
    assert not c.safe and c.precision == "float64" and "outside the extremes matrix" in c.reason
    assert predicted_error("float32", 5e-3, 50.0, 1.0)[0] is None  # looser than any tolerance measured


def test_shipped_rule_is_the_committed_matrix_summarised():
    """kernels/data/precision.json is bench/extremes.py's table of the matrix JSON in docs/bench
    (same commit and date), not hand-written."""
    table = rule_table()
    matrices = sorted((ROOT / "docs" / "bench").glob("*_cpu_extremes.json"))
    assert matrices, "no committed CPU extremes matrix"
    for m in matrices:
        report = json.loads(m.read_text())
        if report["commit"] == table["commit"] and report["created"] == table["created"]:
            assert json.loads(json.dumps(X.rule_table(report), default=float)) == json.loads(Path(RULE_PATH).read_text())
            return
    pytest.fail(f"no docs/bench matrix has the rule's commit {table['commit']} / {table['created']}")


def test_render_records_the_choice():
    scene = Scene(spin=0.5, camera=Camera(40.0, 1.3, 0.0), disk=None)
    res = render(scene, RenderSettings(width=16, height=8, device="cpu", precision="auto", samples=1), aovs=())
    c = res.metadata["precision_choice"]
    assert c["source"] == "auto" and c["safe"] and c["precision"] in ("float32", "float64")
    assert res.metadata["settings"]["precision"] == c["precision"]


def test_validate_accepts_auto_and_names_it():
    validate(Scene(), RenderSettings(width=8, height=4, precision="auto"))
    with pytest.raises(ValidationError, match="float32, float64 or auto"):
        validate(Scene(), RenderSettings(width=8, height=4, precision="float16"))


def test_cli_prints_the_choice_and_warns_about_an_unsafe_explicit_one(tmp_path, capsys):
    base = ["render", "--width", "32", "--height", "16", "--device", "cpu", "--samples", "1", "--no-disk",
            "--camera", "5000,1.0,0", "--projection", "pinhole", "--fov", "0.02"]  # fmt: skip
    assert main([*base, "--out", str(tmp_path / "a.png")]) == 0
    out = capsys.readouterr()
    assert "precision float64, tolerance 1e-08 (default: " in out.out and "warning" not in out.err
    assert main([*base, "--precision", "auto", "--out", str(tmp_path / "a.png")]) == 0
    out = capsys.readouterr()
    assert "(auto: " in out.out and "warning" not in out.err
    assert main([*base, "--precision", "float32", "--tolerance", "1e-3", "--out", str(tmp_path / "b.png")]) == 0
    out = capsys.readouterr()
    assert "precision float32, tolerance 0.001 (explicit" in out.out and "warning:" in out.err


# --- the rule's bound, on a made-up table --------------------------------------------------


def _table(shifts: dict, thetas=(0.1, 1.571), columns=((1.5, 40.0), (60.0, 200.0))) -> dict:
    """A precision table (kernels/data/precision.json's layout) whose every cell of setting
    ``key`` moved the image by ``shifts[key]`` rad (a list of rows: columns × θ, or one number)."""
    def cell(shift):
        return {"image_shift_p99_rad": shift, "sky_angle_p99_rad": 0.0, "fate_off_edge": 0.0, "unresolved_excess": 0.0,
                "nonfinite": 0, "cells": 1, "sky_views": 1}  # fmt: skip

    worst = {}
    for key, s in shifts.items():
        rows = s if isinstance(s, list) else [[s] * len(thetas)] * len(columns)
        worst[key] = [[cell(x) for x in row] for row in rows]
    cost = {"float32@0.001": 1.0, "float32@1e-05": 2.0, "float64@1e-10": 10.0}
    return {"settings": list(shifts), "relative_cost": {k: cost[k] for k in shifts}, "r_columns": [list(c) for c in columns],
            "thetas": list(thetas), "worst": worst}  # fmt: skip


PIXEL = math.pi / 32  # an equirect 64x32 image's pixel: π/H (closed form)
EQUIRECT = RenderSettings(width=64, height=32, device="cpu")
AT = Scene(spin=0.9, camera=Camera(50.0, 1.2, 0.0), disk=Disk(None, 20.0))


@pytest.mark.parametrize("pixels, safe", [(0.25, True), (0.5, True), (math.nextafter(0.5, 1.0), False), (0.75, False), (0.99, False)])
def test_a_setting_is_safe_up_to_exactly_half_a_pixel(pixels, safe):
    """The rule (docs/PRECISION.md): a setting is safe where it moved the image by at most half a
    pixel. Half a pixel itself is safe; anything more is not, whether the setting was asked for
    (kept, flagged), a tier's (replaced) or the automatic choice's candidate (passed over)."""
    assert PIXEL_FRACTION == 0.5
    shift = pixels * PIXEL if pixels != math.nextafter(0.5, 1.0) else math.nextafter(0.5 * PIXEL, 1.0)
    table = _table({"float32@0.001": shift, "float64@1e-10": 1e-9})
    explicit = choose(AT, replace(EQUIRECT, precision="float32", tolerance=1e-3), table=table)
    assert explicit.pixel_rad == PIXEL and explicit.bound_rad == 0.5 * PIXEL
    assert (explicit.precision, explicit.safe, explicit.predicted_rad) == ("float32", safe, shift)
    tier = choose(AT, replace(EQUIRECT, precision="float32", tolerance=1e-3), source="preset", table=table)
    auto = choose(AT, replace(EQUIRECT, precision="auto"), table=table)
    for c in (tier, auto):
        assert c.safe and (c.precision, c.tolerance) == (("float32", 1e-3) if safe else ("float64", 1e-10)), c


def test_the_pixel_of_a_pinhole_is_its_tangent_extent():
    """2 tan(fov/2) / W at the image centre: half of it is the bound."""
    s = RenderSettings(width=80, height=40, projection="pinhole", fov_deg=30.0, device="cpu", precision="float32", tolerance=1e-3)
    pixel = 2.0 * math.tan(math.radians(15.0)) / 80
    for shift, safe in ((0.5 * pixel * (1 - 1e-9), True), (0.5 * pixel * (1 + 1e-9), False)):
        c = choose(AT, s, table=_table({"float32@0.001": shift, "float64@1e-10": 0.0}))
        assert c.safe == safe and c.pixel_rad == pytest.approx(pixel, rel=1e-12)


def test_the_cells_around_the_camera_are_read_and_a_tolerance_by_the_next_looser_one():
    """The worst of the cells around (r, θ) (the bracketing radius columns and angles, θ and π − θ
    alike) decides; a tolerance between measured ones is judged by the next looser one."""
    bad = 0.6 * PIXEL
    rows = [[0.0, 0.0], [0.0, 0.0]]
    # columns: r 1.5..40 and 60..200 (r = 50 between them: both read; r = 30 in the first alone);
    # θ nodes 0.1 and 1.571 (θ = 1.2 between them: both read; θ = 0.1 the first alone)
    for (i, j), r, theta, safe in (((0, 1), 50.0, 1.2, False), ((1, 0), 30.0, 1.2, True), ((0, 0), 30.0, 0.1, False),
                                   ((1, 1), 50.0, math.pi - 1.2, False), ((1, 1), 30.0, 0.1, True), ((0, 1), 30.0, 0.1, True),
                                   ((0, 0), 30.0, math.pi - 0.1, False), ((1, 0), 50.0, math.pi - 0.1, False)):  # fmt: skip
        shifts = [list(row) for row in rows]
        shifts[i][j] = bad
        table = _table({"float32@0.001": shifts, "float64@1e-10": 0.0})
        sc = replace(AT, camera=Camera(r, theta, 0.0))
        assert choose(sc, replace(EQUIRECT, precision="float32", tolerance=1e-3), table=table).safe == safe, (i, j, r, theta)
    table = _table({"float32@0.001": 0.0, "float32@1e-05": bad, "float64@1e-10": 0.0})
    for tol, safe in ((1e-3, True), (1e-4, True), (1e-5, False), (1e-6, False), (2e-3, None)):
        c = choose(AT, replace(EQUIRECT, precision="float32", tolerance=tol), table=table)
        assert c.safe == bool(safe) and (c.predicted_rad is None) == (safe is None), tol


def test_a_moving_cameras_pixel_is_smaller_by_its_boost():
    """A camera moving at β magnifies the ZAMO frame's directions towards its motion by up to
    γ(1 + β) (docs/MOTION.md): its pixel, and the bound, shrink by that factor."""
    beta = 0.6
    moving = replace(AT, camera=Camera(50.0, 1.2, 0.0, velocity=(0.0, 0.0, beta)))
    c = choose(moving, replace(EQUIRECT, precision="float32", tolerance=1e-3), table=_table({"float32@0.001": 0.0, "float64@1e-10": 0.0}))
    gamma = 1.0 / math.sqrt(1.0 - beta * beta)
    assert c.pixel_rad == pytest.approx(PIXEL / (gamma * (1.0 + beta)), rel=1e-12)
    shift = 0.5 * PIXEL / (gamma * (1.0 + beta)) * 1.01  # within half the camera's pixel at rest, not moving
    table = _table({"float32@0.001": shift, "float64@1e-10": 0.0})
    assert choose(AT, replace(EQUIRECT, precision="float32", tolerance=1e-3), table=table).safe
    assert not choose(moving, replace(EQUIRECT, precision="float32", tolerance=1e-3), table=table).safe


def test_auto_keeps_a_given_tolerance_and_says_when_nothing_is_safe():
    """``auto`` with the user's tolerance chooses the precision alone (judged at that tolerance);
    where no measured setting is safe it takes the most accurate one and says it is not safe."""
    table = _table({"float32@0.001": 0.0, "float32@1e-05": 0.0, "float64@1e-10": 0.0})
    c = choose(AT, replace(EQUIRECT, precision="auto", tolerance=1e-5), table=table)
    assert (c.precision, c.tolerance, c.safe) == ("float32", 1e-5, True)
    c = choose(AT, replace(EQUIRECT, precision="auto"), table=table)
    assert (c.precision, c.tolerance, c.safe) == ("float32", 1e-3, True)  # the cheapest
    bad = _table({"float32@0.001": PIXEL, "float32@1e-05": PIXEL, "float64@1e-10": PIXEL})
    c = choose(AT, replace(EQUIRECT, precision="auto"), table=bad)
    assert (c.precision, c.tolerance, c.safe) == ("float64", 1e-10, False) and c.warning


@pytest.mark.parametrize("flaw", ["fate_off_edge", "unresolved_excess", "nonfinite"])
def test_a_setting_that_changed_fates_is_not_safe_whatever_its_shift(flaw):
    """A matrix cell where the setting changed a fate off the edges, left more rays unresolved than
    the reference or gave a non-finite value rules it out (however little the image moved)."""
    table = _table({"float32@0.001": 0.0, "float64@1e-10": 0.0})
    table["worst"]["float32@0.001"][0][1][flaw] = 1 if flaw == "nonfinite" else 1e-4
    c = choose(AT, replace(EQUIRECT, precision="float32", tolerance=1e-3), table=table)
    assert not c.safe and c.predicted_rad == math.inf, c
    auto = choose(AT, replace(EQUIRECT, precision="auto"), table=table)
    assert (auto.precision, auto.tolerance, auto.safe) == ("float64", 1e-10, True)
    clean = _table({"float32@0.001": 0.0, "float64@1e-10": 0.0})
    assert choose(AT, replace(EQUIRECT, precision="float32", tolerance=1e-3), table=clean).safe
