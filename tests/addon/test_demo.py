"""The demo shot (kerr_addon/demo.py) reads as a black hole: checked on a small render against the
engine's own classification of the same camera's rays."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import kerr_addon  # noqa: E402
from kerr_addon import bridge, demo  # noqa: E402
from kerr_addon.engine import api  # noqa: E402

WIDTH = 128  # the demo's 16:9 frame at 128×72


@pytest.fixture(scope="module")
def shot(tmp_path_factory):
    """The demo built, baked and rendered at WIDTH (4 Cycles samples), its PNG as floats in
    [0, 1], and per pixel of the frame the engine's fate and disk redshift g of the camera's rays."""
    import OpenImageIO as oiio

    out = str(tmp_path_factory.mktemp("demo"))
    scene, _blend, _bake_s = demo.build_scene(out, WIDTH, "CPU")
    png, _render_s = demo.render(scene, out, samples=4)
    inp = oiio.ImageInput.open(png)
    assert inp is not None, oiio.geterror()
    try:
        rgb = np.asarray(inp.read_image(0, 0, 0, 3, "float"))
    finally:
        inp.close()
    k_mod = api()
    cam = bridge.bake_input(scene, target="camera")
    r = k_mod.render(cam.scene, replace(cam.settings, method="pixel", samples=1), aovs=("fate", "disk.g"))
    m = cam.settings.margin
    h, w = rgb.shape[:2]
    crop = (slice(m, m + h), slice(m, m + w))
    kerr = scene.kerr
    yield {"rgb": rgb, "fate": r.aovs["fate"][crop], "g": r.aovs["disk.g"][crop], "kerr": kerr}
    kerr_addon.unregister()  # build_scene registered the add-on; the other tests register their own
    bpy.ops.wm.read_factory_settings(use_empty=True)


def test_demo_bakes_in_camera_mode_with_edge_antialiasing(shot):
    k = shot["kerr"]
    assert (k.bake_mode, k.method, k.disk_model) == ("CAMERA", "GRID", "BLACKBODY")
    assert k.samples >= 16 and k.disk_auto_exposure


def test_demo_shows_the_shadow_dark_in_the_frame(shot):
    fate, rgb = shot["fate"], shot["rgb"]
    horizon = fate == 1
    inner = horizon.copy()  # the shadow 2 px away from its edge (Cycles' pixel filter is 1.5 px wide)
    for ax in (0, 1):
        for d in (-2, -1, 1, 2):
            inner &= np.roll(horizon, d, axis=ax)
    assert horizon.mean() > 0.03, horizon.mean()  # measured 0.050 of the frame; inside it at most 1/255
    assert rgb[inner].max() < 0.05


def test_demo_shows_the_far_side_of_the_disk_lensed_over_the_shadow(shot):
    fate, rgb = shot["fate"], shot["rgb"]
    rows, cols = np.nonzero(fate == 1)
    c = int(np.round(cols.mean()))
    top = rows.min()
    above = fate[:top, c]
    assert np.any(above == 2), "no disk above the shadow"
    j = np.nonzero(above == 2)[0]
    assert rgb[j, c].max() > 0.15  # lit, not lost in the dark: measured 0.25 (the sky's p99: 0.03)


def test_demo_approaching_side_is_on_the_left_and_brighter(shot):
    fate, g, rgb = shot["fate"], shot["g"], shot["rgb"]
    disk = fate == 2
    w = fate.shape[1]
    cols = np.arange(w)[None, :].repeat(fate.shape[0], 0)
    c = int(np.round(np.nonzero(fate == 1)[1].mean()))
    left, right = disk & (cols < c), disk & (cols > c)
    assert g[left].max() > 1.0 > g[right].max(), (g[left].max(), g[right].max())  # blueshift only on the left
    assert g[left].mean() > g[right].mean() + 0.2, (g[left].mean(), g[right].mean())
    lum = rgb @ np.array([0.2126, 0.7152, 0.0722])
    assert lum[left].mean() > 2.0 * lum[right].mean(), (lum[left].mean(), lum[right].mean())  # measured 0.38 / 0.030


def test_demo_has_no_saturated_white(shot):
    rgb = shot["rgb"]
    assert rgb.max() < 250 / 255, rgb.max()  # measured 243/255
