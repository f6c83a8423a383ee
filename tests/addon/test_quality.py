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
