"""The panel: the camera's r, θ, φ in M and degrees, the hole's radii, and
whether the bake is up to date."""

from __future__ import annotations

import math

import bpy
import pytest

from kernels import metric
from kerr_addon import panels, presets


class RecordingLayout:
    """Stands in for ``bpy.types.UILayout`` headless: records label texts, accepts the rest."""

    def __init__(self, labels=None):
        self.labels = [] if labels is None else labels
        self.alert = self.active = self.use_property_split = self.use_property_decorate = False
        self.scale_y = 1.0

    def label(self, text="", **_kw):
        self.labels.append(text)

    def _child(self, *_a, **_kw):
        return RecordingLayout(self.labels)

    column = row = box = _child

    def prop(self, *_a, **_kw):
        return None

    operator = operator_menu_enum = prop


def _labels(scene):
    layout = RecordingLayout()
    panels.draw_black_hole(layout, scene)
    return layout.labels


def test_panel_shows_camera_position_radii_and_bake_state(hole_scene):
    scene = hole_scene
    presets.place_scene_camera(scene, 32.0, math.radians(70.0), math.radians(-30.0))
    bpy.context.view_layer.update()
    text = "\n".join(_labels(scene))
    assert "Camera: r = 32 M, θ = 70.00°, φ = -30.00°" in text
    k = metric  # the closed forms themselves
    a = scene.kerr.spin
    assert f"Horizon r₊ = {k.horizon_radius(a):.4g} M" in text
    assert f"ISCO r = {k.isco_radius(a):.4g} M (prograde), {k.isco_radius(a, prograde=False):.4g} M (retrograde)" in text
    assert f"{k.photon_orbit_radius(a):.4g} M (prograde)" in text
    assert "not baked yet" in text
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    assert "Bake: frame 1: up to date" in _labels(scene)
    presets.place_scene_camera(scene, 31.0, math.radians(70.0), math.radians(-30.0))
    bpy.context.view_layer.update()
    assert any("out of date (camera changed" in t for t in _labels(scene))


@pytest.mark.parametrize("spin", [1.0, -1.2])
def test_panel_says_an_unusable_spin_is_refused(hole_scene, spin):
    hole_scene.kerr.spin = spin
    assert any("outside |a| < 1" in t for t in _labels(hole_scene))


def test_the_bake_panel_shows_auto_sequences_choice_and_reason(hole_scene):
    """Sequence Auto: the panel says which way Bake Animation will make the frames and why
    (kerr_addon/animation.py; the reason is the engine's, kernels/paths/choose.py)."""
    scene = hole_scene
    scene.kerr.sequence_method = "AUTO"
    scene.frame_start, scene.frame_end = 1, 10
    layout = RecordingLayout()
    panels.draw_bake(layout, scene)
    text = " ".join(layout.labels)
    assert "Auto: Every Frame" in text and "measured" in text, text
    scene.kerr.method = "PIXEL"
    layout = RecordingLayout()
    panels.draw_bake(layout, scene)
    assert "per-pixel method has no grids" in " ".join(layout.labels)
