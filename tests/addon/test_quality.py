"""The Quality tiers mean what they say (kernels/quality.py, kernels/data/quality.json from
bench/tiers.py): each sets the knobs it names, monotone in measured time and error at the sizes
users render, its label turns Custom once a knob is edited, the panel shows what each tier sets and
its time and error measured nearest this bake on this device, and Esc stops a bake within a second
at every tier."""

from __future__ import annotations

import threading
import time

import bpy
import pytest

from kerr_addon import bake, bridge, panels, presets
from kerr_addon.engine import api


def test_choosing_a_tier_sets_its_knobs_and_changes_the_bake(hole_scene):
    k = hole_scene.kerr
    hashes = set()
    for level in ("DRAFT", "PREVIEW", "FINAL", "REFERENCE"):
        k.quality = level
        knobs = api().quality.knobs(level.lower())
        assert k.method == knobs["method"].upper() and k.precision == knobs["precision"].upper(), level
        assert k.samples == int(knobs.get("samples", 1))
        assert k.grid_max_level_auto == (knobs.get("max_level") is None)
        assert k.quality == level  # setting the tier's own knobs keeps its label
        hashes.add(bridge.bake_input(hole_scene).content_hash())
        assert presets.quality_summary(level)
    assert len(hashes) == 4  # four different bakes
    k.quality = "CUSTOM"
    assert k.method == "PIXEL"  # Custom keeps the knobs as they are


@pytest.mark.parametrize("edit", [("samples", 7), ("precision", "FLOAT64"), ("tolerance_auto", False), ("grid_max_level_auto", False),
                                  ("method", "PIXEL")])  # fmt: skip
def test_editing_a_knob_makes_the_label_custom(hole_scene, edit):
    k = hole_scene.kerr
    k.quality = "DRAFT"
    name, value = edit
    if name == "precision" and k.precision == "FLOAT64":
        value = "FLOAT32"
    if name == "method" and k.method == "PIXEL":
        value = "GRID"
    if isinstance(value, bool):
        value = not getattr(k, name)  # a change, whatever the tier set
    setattr(k, name, value)
    assert k.quality == "CUSTOM", edit
    knobs = api().quality.knobs("draft")
    assert (k.method.lower(), k.precision.lower()) != (knobs["method"], knobs["precision"]) or name not in ("method", "precision")
    k.quality = "DRAFT"
    k.samples = int(knobs["samples"])  # set to what the tier sets: still the tier
    assert k.quality == "DRAFT"


@pytest.mark.parametrize("kind", ["cpu", "cuda"])
def test_shipped_tiers_are_monotone_at_the_sizes_users_render(kind):
    """draft < preview < final < reference in measured time, the reverse in error, on every shot
    measured on each device kind with that kind's tiers (the CPU's; a GPU's own, bench/tiers.py
    --device-tiers): a 1920x1080 camera bake (with its margin) and a 4096x2048 sky."""
    quality = api().quality
    q = quality.load()
    blocks = [b for b in q["measured"] if quality.device_kind(b["device"]) == kind]
    assert {(b["shot"], b["width"], b["height"]) for b in blocks} >= {("camera", 1952, 1112), ("sky", 4096, 2048)}
    presets = quality.presets(device=kind)
    assert (kind == "cpu") == (presets is q["presets"])  # the GPU's ladder is its own
    tiers = quality.TIERS
    for b in blocks:
        t = [b["tiers"][n] for n in tiers]
        assert all(x["wall_ms"] < y["wall_ms"] for x, y in zip(t, t[1:])), (b["shot"], [x["wall_ms"] for x in t])
        assert all(x["srgb_mean_abs"] > y["srgb_mean_abs"] for x, y in zip(t, t[1:])), (b["shot"], [x["srgb_mean_abs"] for x in t])
        for name in tiers[:-1]:
            assert 255 * b["tiers"][name]["srgb_mean_abs"] <= presets[name]["budget_255"], (b["shot"], name)


def test_a_tier_is_the_one_of_the_device_the_bake_runs_on(hole_scene, monkeypatch):
    """Where the bake runs on a GPU its tier sets the GPU's knobs (quality.json ``by_device``), and
    a change of Device sets the tier's knobs again (a GPU missing here: the CPU's, the bake's own
    fallback), keeping the tier's label; Custom keeps the knobs."""
    quality = api().quality
    k = hole_scene.kerr
    runs_on = {"CPU": "cpu", "CUDA": "cuda:0", "AUTO": "cuda:0"}

    def sets(want):  # Blender keeps floats in single precision
        return all(presets._same(presets.knobs_of(k)[name], value) for name, value in want.items())

    monkeypatch.setattr(presets, "device_of", lambda k: runs_on[k.device])
    k.device = "CPU"
    k.quality = "DRAFT"
    assert sets(quality.knobs("draft", device="cpu"))
    k.device = "CUDA"
    assert k.quality == "DRAFT" and sets(quality.knobs("draft", device="cuda:0"))
    assert quality.knobs("draft", device="cuda:0") != quality.knobs("draft", device="cpu")  # the shipped ladders differ
    k.device = "CPU"
    assert k.quality == "DRAFT" and sets(quality.knobs("draft", device="cpu"))
    k.quality = "CUSTOM"
    before = presets.knobs_of(k)
    k.device = "CUDA"
    assert k.quality == "CUSTOM" and presets.knobs_of(k) == before


def test_panel_shows_what_each_tier_sets_and_its_measured_cost_and_error(hole_scene, helpers):
    scene = hole_scene
    k = scene.kerr
    k.bake_mode = "CAMERA"
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 1920, 1080, 100
    k.quality = "FINAL"
    layout = helpers.RecordingLayout()
    panels.draw_quality(layout, scene)
    text = "\n".join(layout.labels)
    q = api().quality
    for name in q.TIERS:
        assert f"{name.title()}: {q.describe(name)}" in text, name
    assert "▸ Final: " in text
    assert "Camera view 1952x1112: " in text and "for 1952x1112 camera view on cpu" in text, text
    assert "s for " in text and "/255 mean" in text and "error 0 (it is the reference)" in text


def test_final_reports_the_tolerance_it_traces_with(hole_scene, monkeypatch):
    """A tier whose precision the extremes matrix finds unsafe for the camera is raised
    (kernels/autoprecision.py, as ``--quality`` does) and the panel says so, with the reason,
    instead of showing the tier's knobs as if they were used: here a Final of float32 at 1e-3
    (the tier before bench/tiers.py), safe for a 64-pixel sky, not for a 4096-pixel one."""
    q = api().quality
    real = q.knobs
    monkeypatch.setattr(q, "knobs", lambda name, path=q.QUALITY_PATH, device=None: {**real(name, path, device), "precision": "float32",
                        "tolerance": 1e-3} if name == "final" else real(name, path, device))  # fmt: skip
    k = hole_scene.kerr
    k.quality = "FINAL"
    assert k.quality == "FINAL" and k.tolerance_auto is False
    for size, raised in (((64, 32), False), ((4096, 2048), True)):
        k.bake_width, k.bake_height = size
        inp = bridge.bake_input(hole_scene)
        used = inp.checked[0]
        assert ((used.precision, used.resolved_tolerance()) != ("float32", pytest.approx(1e-3, rel=1e-6))) is raised, size
        lines = presets.quality_lines(hole_scene)
        assert any("this camera is traced at" in line for line in lines) is raised, (size, lines)


@pytest.mark.parametrize("level", ["DRAFT", "PREVIEW", "FINAL", "REFERENCE"])
def test_esc_stops_a_1920x1080_bake_within_a_second_at_every_tier(hole_scene, level):
    """The modal operator's Esc cancels the job; the engine stops within a chunk's time (its CPU
    chunks are timed: kernels/tracer.py), whatever the tier: Reference needed 11.6 s before."""
    scene = hole_scene
    k = scene.kerr
    k.bake_mode = "CAMERA"
    k.quality = level
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 1920, 1080, 100
    job = bake.prepare_still(scene, bridge.evaluated_depsgraph())
    job.start()
    for after in (0.25,):  # soon after tracing began: Draft takes under 2 s on an idle 2-core CPU
        t0 = time.perf_counter()
        while not job.done and (job.camera.fraction < 0.01 or time.perf_counter() - t0 < after):
            time.sleep(0.02)  # tracing under way (past the kernels' wait), then a moment more
        assert not job.done, "the bake finished before the cancel: make it larger"
        t1 = time.perf_counter()
        job.cancel()
        job.join(30.0)
        latency = time.perf_counter() - t1
    assert isinstance(job.camera.error, api().RenderCancelled) or isinstance(job.error, api().RenderCancelled), (job.error, job.camera.error)
    assert latency < 1.0, f"{level}: {latency:.2f} s to stop"


# Made-up tiers (the rule, not the shipped values): every knob at a value that is neither the
# add-on's default nor the state the scene is put in first; ``min_level = 0`` among them. The
# precisions and tolerances are ones the precision rule keeps for a 64x32 sky (a tier's unsafe
# precision would be raised by the bake); the floats are float32 numbers (Blender stores them so).
TIER = {"method": "grid", "precision": "float32", "tolerance": 2.0**-20, "samples": 9, "min_level": 0, "max_level": 4, "deform_bound": 2.0**-6}
BARE = {"method": "grid", "precision": "float32"}  # the rest left to the engine
OTHER = {"method": "PIXEL", "precision": "FLOAT64", "tolerance_auto": False, "tolerance": 2.0**-23, "samples": 2,
         "grid_min_level_auto": False, "grid_min_level": 3, "grid_max_level_auto": False, "grid_max_level": 5,
         "deform_bound_auto": False, "deform_bound": 0.2}  # fmt: skip


def test_a_tier_sets_every_knob_it_names_whatever_was_set_before(hole_scene, monkeypatch):
    """Choosing a tier sets each of the engine's knobs (kernels/quality.KNOBS) to the tier's value,
    read back from what the bake would render with; a knob the tier leaves to the engine turns its
    Auto on (the engine's default: None, samples 1, the precision's default tolerance)."""
    from kernels import quality
    from kernels.scene import DEFAULT_TOLERANCE

    table = {"presets": {name: {"knobs": dict(TIER)} for name in quality.TIERS}}
    table["presets"]["draft"]["knobs"] = dict(BARE)
    monkeypatch.setitem(quality._tables, quality.QUALITY_PATH, table)
    k = hole_scene.kerr

    def knobs():
        s = bridge.bake_input(hole_scene).settings
        return {name: getattr(s, name) for name in quality.KNOBS}

    bare = {**{name: None for name in quality.KNOBS}, **BARE, "samples": 1, "tolerance": DEFAULT_TOLERANCE["float32"]}
    for level, want in (("FINAL", TIER), ("DRAFT", bare), ("PREVIEW", TIER)):
        k.quality = "CUSTOM"
        for name, value in OTHER.items():
            setattr(k, name, value)
        k.quality = level
        assert knobs() == want, level
    k.quality = "CUSTOM"  # Custom keeps the knobs as they are
    assert knobs() == TIER


def test_level_0_of_the_advanced_knobs_is_level_0(hole_scene):
    k = hole_scene.kerr
    k.quality = "CUSTOM"
    k.method = "GRID"
    k.grid_min_level_auto = False
    k.grid_min_level = 0
    assert bridge.bake_input(hole_scene).settings.min_level == 0
