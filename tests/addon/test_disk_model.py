"""The physical (blackbody) disk in the add-on: defaults, presets, bakes, hash, invalid combinations, panels."""

from __future__ import annotations

import bpy
import numpy as np
import pytest

import kernels.scene
from kerr_addon import bake, bridge, panels, properties, world
from kerr_addon.engine import api

NEW_PROPS = (
    "disk_opacity", "temperature_model", "redshift_model", "intensity_model", "disk_exposure", "disk_auto_exposure",
    "lensing_model", "texture_filter", "disk_plunging", "disk_plunging_temperature_auto", "disk_plunging_temperature",
    "disk_emission_map", "grid_min_level_auto", "grid_min_level", "grid_max_level_auto", "grid_max_level",
    "deform_bound_auto", "deform_bound",
)  # fmt: skip


def test_new_properties_have_descriptions_units_and_animation(addon):
    props = properties.KerrSceneProperties.bl_rna.properties
    for name in NEW_PROPS:
        assert props[name].description.strip(), name
    for name in ("disk_exposure", "disk_opacity", "disk_plunging_temperature", "mass_msun", "mdot_msun_per_yr"):
        assert props[name].is_animatable, name
    for name in ("temperature_model", "redshift_model", "disk_auto_exposure", "grid_min_level", "deform_bound"):
        assert not props[name].is_animatable, name
    assert props["disk_opacity"].subtype == "FACTOR" and props["disk_opacity"].hard_max == 1.0
    assert props["disk_plunging_temperature"].unit == "TEMPERATURE"
    assert props["deform_bound"].subtype == "ANGLE"
    assert props["disk_exposure"].soft_min >= -10.0 and props["disk_exposure"].soft_max <= 10.0
    limit = kernels.scene.MAX_EXPOSURE_STOPS  # beyond it the bake refuses the value, not clamped
    assert props["disk_exposure"].soft_max <= limit < props["disk_exposure"].hard_max


def test_every_engine_disk_option_has_an_enum_item(addon):
    """The enum tables in bridge cover exactly the engine's choices and the properties' items."""
    sc = kernels.scene
    engine_choices = {
        "mode": sc.DISK_MODES, "temperature_model": sc.TEMPERATURE_MODELS, "redshift": sc.REDSHIFT_MODELS,
        "intensity": sc.INTENSITY_MODELS, "lensing": sc.LENSING_MODELS, "texture_filter": sc.TEXTURE_FILTERS,
    }  # fmt: skip
    props = properties.KerrSceneProperties.bl_rna.properties
    for field, (prop, table) in bridge.DISK_ENUMS.items():
        assert sorted(table.values()) == sorted(engine_choices[field]), field
        assert sorted(table) == sorted(item.identifier for item in props[prop].enum_items), prop


def test_new_black_holes_and_presets_use_the_blackbody_disk(hole_scene):
    scene = hole_scene
    k = scene.kerr
    assert k.disk_model == "BLACKBODY"
    inp = bridge.bake_input(scene)
    default = api().Disk()
    assert inp.scene.disk.mode == "blackbody"
    for field in ("temperature_model", "redshift", "intensity", "exposure", "auto_exposure", "lensing",
                  "texture_filter", "opacity", "plunging", "plunging_temperature"):  # fmt: skip
        assert getattr(inp.scene.disk, field) == getattr(default, field), field
    assert inp.settings.min_level is None and inp.settings.max_level is None and inp.settings.deform_bound is None
    for name in ("thesis", "schwarzschild", "edge-on"):
        k.disk_model, k.disk_exposure, k.disk_opacity, k.redshift_model = "GRID", 3.0, 0.5, "NONE"
        assert bpy.ops.kerr.apply_preset(preset=name) == {"FINISHED"}
        assert k.disk_model == "BLACKBODY" == api().preset(name).disk.mode.upper()
        assert (k.disk_exposure, k.disk_opacity, k.redshift_model) == (0.0, 1.0, "EXACT")


def test_blackbody_bake_differs_from_grid_and_is_redshifted(hole_scene, helpers):
    h = helpers
    scene = hole_scene
    k = scene.kerr
    assert bpy.ops.kerr.apply_preset(preset="thesis") == {"FINISHED"}
    k.sky_source = "BLACK"
    k.bake_width, k.bake_height = 128, 64
    images = {}
    for model in ("BLACKBODY", "GRID"):
        k.disk_model = model
        job = bake.bake_still(scene)
        images[model] = h.read_rgba(job.path)
        assert bake.baked_hash(job.path) == job.content_hash
    assert np.abs(images["BLACKBODY"] - images["GRID"])[..., :3].max() > 0.1
    # The blackbody disk: the approaching side (the disk orbits +φ: it approaches from the camera's
    # left, bake columns left of the centre, in the lower half = the near side of the disk) is
    # brighter and bluer than the receding side.
    rgb = images["BLACKBODY"][..., :3]
    near = rgb[36:48]
    lum = near @ np.array([0.2126, 0.7152, 0.0722])
    left, right = near[:, 32:60], near[:, 68:96]
    lum_l, lum_r = lum[:, 32:60], lum[:, 68:96]
    assert lum_l.max() > 1.2 * lum_r.max()
    blue_l = (left[..., 2] / np.maximum(left[..., 0], 1e-9))[lum_l > 0.05 * lum_l.max()].mean()
    blue_r = (right[..., 2] / np.maximum(right[..., 0], 1e-9))[lum_r > 0.05 * lum_r.max()].mean()
    assert blue_l > blue_r


def test_hash_covers_every_disk_and_grid_parameter(hole_scene):
    scene = hole_scene
    k = scene.kerr
    base = bridge.bake_input(scene).content_hash()
    changes = {
        "disk_exposure": 1.0, "disk_auto_exposure": False, "disk_opacity": 0.5, "temperature_model": "THESIS",
        "redshift_model": "THESIS", "intensity_model": "THESIS_LOG", "lensing_model": "THESIS_AREA",
        "texture_filter": "POINT", "disk_plunging": True, "mass_msun": 1e8, "mdot_msun_per_yr": 1.0,
        "disk_model": "FLAT",
    }  # fmt: skip
    for name, value in changes.items():
        old = getattr(k, name)
        setattr(k, name, value)
        assert bridge.bake_input(scene).content_hash() != base, name
        setattr(k, name, old)
        assert bridge.bake_input(scene).content_hash() == base, name
    for auto, name, value in (("disk_plunging_temperature_auto", "disk_plunging_temperature", 5000.0),
                              ("grid_min_level_auto", "grid_min_level", 2), ("grid_max_level_auto", "grid_max_level", 5),
                              ("deform_bound_auto", "deform_bound", 0.02)):  # fmt: skip
        setattr(k, name, value)
        assert bridge.bake_input(scene).content_hash() == base, f"{name} counts only without {auto}"
        setattr(k, auto, False)
        assert bridge.bake_input(scene).content_hash() != base, name
        setattr(k, auto, True)


def test_exposure_changes_the_hash_and_the_bake(hole_scene, helpers):
    h = helpers
    scene = hole_scene
    first = bake.bake_still(scene)
    before = h.read_rgba(first.path)
    scene.kerr.disk_exposure = 1.0
    second = bake.bake_still(scene)
    assert second.content_hash != first.content_hash
    after = h.read_rgba(second.path)
    disk = before[..., :3].sum(axis=-1) > 0.05  # (star field pixels stay the same)
    ratio = after[..., :3][disk].sum() / before[..., :3][disk].sum()
    assert 1.5 < ratio < 2.05  # +1 stop doubles the disk (its edge pixels also hold some sky)


def test_keyframed_exposure_is_evaluated_per_frame(hole_scene):
    scene = hole_scene
    k = scene.kerr
    for frame, stops in ((1, -1.0), (5, 2.0)):
        k.disk_exposure = stops
        scene.keyframe_insert("kerr.disk_exposure", frame=frame)
    exposures = []
    for frame in (1, 5):
        scene.frame_set(frame)
        exposures.append(bake.prepare(scene, "/unused.exr", bridge.evaluated_depsgraph()).inp.scene.disk.exposure)
    assert exposures == pytest.approx([-1.0, 2.0])


def _bake_then_break(scene, helpers, breaks, message):
    """Bake, make the scene invalid with ``breaks``: the operator reports ``message`` (no exception
    escapes into Blender) and the previous bake stays, file and world image."""
    h = helpers
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    img = scene.world.node_tree.nodes[world.NODE_ENV].image
    path = bpy.path.abspath(img.filepath)
    previous, previous_hash = h.read_rgba(path), bake.baked_hash(path)
    breaks(scene.kerr)
    # bpy.ops turns an operator's ERROR report into RuntimeError for scripts; in the UI it is a
    # message in the status bar. Either way the operator reported and returned CANCELLED.
    with pytest.raises(RuntimeError, match=f"Kerr: frame 1: {message}"):
        bpy.ops.kerr.bake_sky()
    np.testing.assert_array_equal(h.read_rgba(path), previous)
    assert bake.baked_hash(path) == previous_hash and img.name == world.IMAGE_STILL
    assert scene.world.node_tree.nodes[world.NODE_ENV].image == img
    return path, previous_hash


def test_thesis_temperature_on_a_small_disk_is_reported_and_keeps_the_previous_bake(hole_scene, helpers):
    def breaks(k):
        k.disk_inner_isco = False
        k.disk_r_in, k.disk_r_out, k.temperature_model = 3.0, 5.5, "THESIS"

    path, previous_hash = _bake_then_break(hole_scene, helpers, breaks, r"the thesis temperature model starts at r = 6")
    hole_scene.kerr.temperature_model = "PAGE_THORNE"  # the same disk with the exact temperature is fine
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    assert bake.baked_hash(path) != previous_hash


def test_see_through_disk_with_the_grid(hole_scene, helpers):
    """Opacity < 1 with Method Grid bakes the see-through disk (the grid renders transparency)."""
    scene = hole_scene
    k = scene.kerr
    assert k.method == "GRID"
    k.sky_source = "GRID"  # something to see through the disk
    opaque = helpers.read_rgba(bake.bake_still(scene).path)
    k.disk_opacity = 0.5
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    see_through = helpers.read_rgba(bpy.path.abspath(scene.world.node_tree.nodes[world.NODE_ENV].image.filepath))
    assert np.abs(see_through - opaque)[..., :3].max() > 0.05


def test_bad_grid_levels_are_reported_before_tracing(hole_scene):
    k = hole_scene.kerr
    k.grid_min_level_auto = k.grid_max_level_auto = False
    k.grid_min_level, k.grid_max_level = 4, 9  # 32 rows -> level 5 is one pixel
    with pytest.raises(RuntimeError, match=r"Kerr: frame 1: grid levels must satisfy"):
        bpy.ops.kerr.bake_sky()
    k.grid_max_level = 5
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}


def test_missing_emission_map_is_reported(hole_scene):
    hole_scene.kerr.disk_emission_map = True
    with pytest.raises(RuntimeError, match=r"Kerr: .*emission map needs a disk texture"):
        bpy.ops.kerr.bake_sky()


class _Layout:
    """Stands in for bpy.types.UILayout: records the properties a panel draws."""

    def __init__(self, log):
        self.log = log
        self.active = self.enabled = self.alert = True
        self.use_property_split = self.use_property_decorate = False
        self.scale_y = 1.0

    def prop(self, data, name, **_kw):
        assert name in data.bl_rna.properties, name
        self.log.append(name)

    def column(self, **_kw):
        return _Layout(self.log)

    row = box = column

    def label(self, text="", **_kw):
        self.log.append("label:" + text)

    def operator(self, idname, **_kw):
        self.log.append("op:" + idname)

    def operator_menu_enum(self, idname, prop, **_kw):
        self.log.append("op:" + idname)


def test_panels_draw_every_new_property(hole_scene):
    scene = hole_scene
    k = scene.kerr
    log = []
    k.disk_plunging = k.disk_emission_map = True
    k.disk_opacity = 0.5
    for _key, _label, draw_fn, _options, _parent in panels.SECTIONS:
        draw_fn(_Layout(log), scene)
    missing = [name for name in NEW_PROPS if name not in log]
    assert missing == []
    assert not any("Per Pixel" in entry for entry in log if entry.startswith("label:"))  # the grid is see-through
    parents = {cls.bl_idname: getattr(cls, "bl_parent_id", None) for cls in panels.CLASSES}
    assert parents["KERR_PT_world_disk_emission"] == "KERR_PT_world_disk"
    assert parents["KERR_PT_view3d_quality_grid"] == "KERR_PT_view3d_quality"
