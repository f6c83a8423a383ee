"""The Quality tiers set the knobs the measured presets name (kernels/data/quality.json)."""

from __future__ import annotations

from kerr_addon import bridge, presets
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
        hashes.add(bridge.bake_input(hole_scene).content_hash())
        assert presets.quality_summary(level)
    assert len(hashes) == 4  # four different bakes
    k.quality = "CUSTOM"
    assert k.method == "PIXEL"  # Custom keeps the knobs as they are


def test_a_tier_unsafe_for_the_camera_is_raised_not_warned(hole_scene):
    """A tier's precision is a default: where the extremes matrix finds it moves the image by more
    than half a pixel for this camera (kernels/autoprecision.py), the bake uses the rule's choice,
    as ``--quality`` does in the CLI, instead of baking with a warning; where it is safe it is kept.
    Final (float32 at 1e-3) is safe for a 64-pixel sky but not for a 4096-pixel one."""
    from kernels import autoprecision

    k = hole_scene.kerr
    k.quality = "FINAL"
    knobs = api().quality.knobs("final")
    tier = (knobs["precision"], knobs["tolerance"])
    got = {}
    for size in ((64, 32), (4096, 2048)):
        k.bake_width, k.bake_height = size
        inp = bridge.bake_input(hole_scene)
        as_tier = autoprecision.choose(inp.scene, inp.settings.__class__(**{**inp.settings.__dict__, "precision": tier[0], "tolerance": tier[1]}))
        assert autoprecision.choose(inp.scene, inp.settings).safe, size  # what the bake traces with is safe
        got[size] = ((inp.settings.precision, inp.settings.tolerance), as_tier.safe)
    assert got[(64, 32)] == (tier, True)  # kept where safe
    assert got[(4096, 2048)][1] is False and got[(4096, 2048)][0] != tier  # raised where not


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
