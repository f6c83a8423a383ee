"""The first render looks like the README's demo (docs/figures/demo.png): *Add Black Hole* sets up
the demo's shot (kerr_addon/demo.py ``SHOT``: lens, framing, exposure, disk) and Bake on Render, so
that the next F12 bakes and renders it."""

from __future__ import annotations

import math
import os

import bpy
import numpy as np
import pytest

from kerr_addon import bake, bridge, demo

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DEMO_PNG = os.path.join(REPO, "docs", "figures", "demo.png")


def _check_shot(scene):
    k, cam = scene.kerr, scene.camera
    shot = demo.SHOT
    assert cam is not None and cam.data.type == "PERSP"
    assert cam.data.lens == pytest.approx(shot["lens_mm"]) and cam.data.shift_x == pytest.approx(shot["shift_x"])
    assert cam.data.sensor_fit == "HORIZONTAL"
    p = bridge.bake_input(scene).placement
    assert p.r == pytest.approx(shot["r"], rel=1e-5)
    assert math.degrees(0.5 * math.pi - p.theta) == pytest.approx(shot["elevation_deg"], abs=1e-4)
    assert k.spin == pytest.approx(shot["spin"]) and k.disk_r_out == pytest.approx(shot["r_out"]) and k.disk_inner_isco
    assert k.disk_model == "BLACKBODY" and k.disk_auto_exposure and k.disk_exposure == pytest.approx(shot["exposure"])
    assert (k.mass_msun, k.mdot_msun_per_yr) == (pytest.approx(shot["mass_msun"]), pytest.approx(shot["mdot_msun_per_yr"]))
    assert (k.bake_mode, k.method, k.samples) == ("CAMERA", "GRID", shot["edge_samples"])
    assert k.bake_on_render  # F12 bakes what it renders


def test_add_black_hole_sets_up_the_demo_shot_in_an_empty_scene(addon, capfd):
    assert bpy.ops.kerr.add_black_hole() == {"FINISHED"}
    _check_shot(addon)
    assert "Kerr: save the file before the first render or bake" in capfd.readouterr().out  # the '//kerr_bake/' folder


def test_add_black_hole_frames_the_startup_files_camera(fresh):
    """The factory startup file has a camera 11 units from the origin looking at the cube: the
    demo shot moves it (one undo step; Demo Shot off in the redo panel keeps it)."""
    import kerr_addon

    bpy.ops.wm.read_factory_settings(use_empty=False)
    kerr_addon.register()
    try:
        scene = bpy.context.scene
        cam = scene.camera
        assert cam is not None and cam.data.lens == 50.0
        assert bpy.ops.kerr.add_black_hole() == {"FINISHED"}
        assert scene.camera == cam
        _check_shot(scene)
        bpy.ops.wm.read_factory_settings(use_empty=False)  # the add-on stays registered
        scene = bpy.context.scene
        where = scene.camera.matrix_world.copy()
        assert bpy.ops.kerr.add_black_hole(demo_shot=False) == {"FINISHED"}
        assert scene.camera.matrix_world == where and scene.camera.data.lens == 50.0
    finally:
        kerr_addon.unregister()


def _read(path):
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    try:
        return np.asarray(inp.read_image(0, 0, 0, 3, "float"))
    finally:
        inp.close()


def test_add_black_hole_then_f12_renders_the_readmes_demo(addon, tmp_path):
    """At the README figure's 720x405 with Cycles, the first F12 after Add Black Hole is that
    figure: the same lens, framing, exposure and disk (mean |ΔsRGB| of the 2x2-averaged frames,
    measured 0.0011, and 0.3 % of the pixels dark in one and not the other; the hole as Add Black
    Hole made it before, a 20 mm lens from r = 50 M on the 6–40 M disk, measured 0.063 and 46 %)."""
    scene = addon
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "first.blend"))  # the '//kerr_bake/' folder
    assert bpy.ops.kerr.add_black_hole() == {"FINISHED"}
    figure = _read(DEMO_PNG)
    h, w = figure.shape[:2]
    scene.kerr.device = "CPU"
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = w, h, 100
    scene.render.engine = "CYCLES"  # the README's renderer (the factory default is EEVEE: the panel advises)
    scene.cycles.samples, scene.cycles.device, scene.cycles.use_denoising = 4, "CPU", False
    scene.render.image_settings.file_format = "PNG"
    out = tmp_path / "f12.png"
    scene.render.filepath = str(out)
    bpy.ops.render.render(write_still=True)
    assert bake.bake_status(scene, scene.frame_current).current
    frame = _read(out)
    assert frame.shape == figure.shape

    def box(a):
        return a[: h // 2 * 2, : w // 2 * 2].reshape(h // 2, 2, w // 2, 2, 3).mean(axis=(1, 3))

    diff = np.abs(box(frame) - box(figure))
    assert diff.mean() < 0.015, diff.mean()
    dark_f, dark_d = box(frame).max(-1) < 0.02, box(figure).max(-1) < 0.02  # the shadow (and the black sky between stars)
    assert np.mean(dark_f != dark_d) < 0.02


def test_the_kerr_world_sizes_cycles_importance_map_and_the_panel_advises_on_eevee(hole_scene, helpers):
    """Profiled (bench/render_engines.py, docs/ADDON.md "Render engines"): Cycles' Automatic world
    importance map cost 10 s of a 480x270 frame against 2.6 s at the sky's width; EEVEE without a
    GPU spends its frame on render samples and the world probe. The first bake sizes the map, once
    (a hand-set one is kept); the Bake panel says what EEVEE costs there."""
    from kerr_addon import panels, world

    scene = hole_scene
    w = scene.world.cycles
    assert w.sampling_method == "AUTOMATIC"
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    assert (w.sampling_method, w.sample_map_resolution) == ("MANUAL", scene.kerr.bake_width if scene.kerr.bake_width >= 256 else 256)
    w.sampling_method = "AUTOMATIC"  # the artist's choice after the add-on's: kept
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    assert w.sampling_method == "AUTOMATIC" and scene.world.get(world.SAMPLING_KEY)
    scene.render.engine = "CYCLES"
    layout = helpers.RecordingLayout()
    panels.draw_bake(layout, scene)
    assert not any(t.startswith("EEVEE") for t in layout.labels)
    scene.render.engine = panels.EEVEE_ENGINES[0] if bpy.app.version >= (4, 3, 0) else panels.EEVEE_ENGINES[1]
    layout = helpers.RecordingLayout()
    panels.draw_bake(layout, scene)
    assert any(t.startswith("EEVEE: the Kerr sky is a baked, anti-aliased background") for t in layout.labels), layout.labels
