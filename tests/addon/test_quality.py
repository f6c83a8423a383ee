"""The Quality tiers set the knobs the measured presets name (kernels/data/quality.json)."""

from __future__ import annotations

from kerr_addon import bridge, presets


def test_choosing_a_tier_sets_its_knobs_and_changes_the_bake(hole_scene):
    k = hole_scene.kerr
    hashes = set()
    for level in ("DRAFT", "PREVIEW", "FINAL", "REFERENCE"):
        k.quality = level
        knobs = presets.quality_table()["presets"][level.lower()]["knobs"]
        assert k.method == knobs["method"].upper() and k.precision == knobs["precision"].upper(), level
        assert k.samples == int(knobs.get("samples", 1))
        assert k.grid_max_level_auto == (knobs.get("max_level") is None)
        hashes.add(bridge.bake_input(hole_scene).content_hash())
        assert presets.quality_summary(level)
    assert len(hashes) == 4  # four different bakes
    k.quality = "CUSTOM"
    assert k.method == "PIXEL"  # Custom keeps the knobs as they are
