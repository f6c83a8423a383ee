"""Camera paths: frames between two grids, and grids spaced by an error bound."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from kernels import Camera, RenderSettings, preset
from kernels.cli import camera_path
from kernels.grid import AdaptiveGrid, GridFrame, default_levels
from kernels.paths import BlendFrame
from kernels.paths.schedule import PathRenderer
from kernels.pipeline import resolve_render
from kernels.scene import ValidationError
from kernels.textures import SceneTextures
from kernels.tracer import Tracer

SETTINGS = RenderSettings(width=256, height=128, device="cpu", precision="float32", method="grid")


def _scene(r, theta, phi=0.0):
    sc = preset("thesis")
    sc.camera = Camera(r, theta, phi)
    return sc


def _grid_frame(sc):
    res = resolve_render(sc, SETTINGS)
    lo, hi = default_levels(SETTINGS)
    g = AdaptiveGrid(Tracer(res), SETTINGS, lo, hi).build()
    f = GridFrame(g, SceneTextures(res))
    return g, f


def test_the_ends_are_the_grids_own_frames():
    """α = 0 and α = 1 give each grid's frame bitwise, also with the camera turned in φ."""
    a_scene, b_scene = _scene(50.0, 0.45 * math.pi, 0.3), _scene(44.0, 0.43 * math.pi, 0.3)
    (ga, fa), (gb, fb) = _grid_frame(a_scene), _grid_frame(b_scene)
    for grid_frame, phi in ((fa, 0.9), (fb, 0.9)):
        grid_frame.phi_offset = phi - 0.3
        grid_frame.generate()
    bf = BlendFrame(ga, gb, SceneTextures(resolve_render(replace(a_scene, camera=Camera(50.0, 0.45 * math.pi, 0.9)), SETTINGS)))
    bf.generate(0.0, 0.6, 0.6)
    assert np.array_equal(bf.beauty(), fa.beauty())
    for name, img in bf.aovs().items():
        assert np.array_equal(img, fa.aovs()[name]), name
    bf.textures = SceneTextures(resolve_render(replace(b_scene, camera=Camera(44.0, 0.43 * math.pi, 0.9)), SETTINGS))
    bf.generate(1.0, 0.6, 0.6)
    assert np.array_equal(bf.beauty(), fb.beauty())
    with pytest.raises(ValueError, match="alpha"):
        bf.generate(1.5)


def _unit(th, ph):
    th, ph = np.asarray(th, np.float64), np.asarray(ph, np.float64)
    return np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1)


def test_between_grids_the_sky_direction_is_the_weighted_mean_of_the_grids():
    """Where both grids see only sky around a pixel, the frame at α reads the direction of
    (1 − α)·u_a + α·u_b, u the grids' own unit sky directions at the pixel (numpy here, from each
    grid's own frame): to float32 rounding, not the unweighted mean (0.02 rad off at α = 0.1)."""
    a_scene, b_scene = _scene(50.0, 0.45 * math.pi, 0.3), _scene(44.0, 0.43 * math.pi, 0.3)
    (ga, fa), (gb, fb) = _grid_frame(a_scene), _grid_frame(b_scene)
    for grid_frame in (fa, fb):
        grid_frame.phi_offset = 0.0
        grid_frame.generate()
    bf = BlendFrame(ga, gb, SceneTextures(resolve_render(a_scene, SETTINGS)))
    alpha = 0.1
    bf.generate(alpha, 0.0, 0.0)
    a, b, c = fa.aovs(), fb.aovs(), bf.aovs()
    sky = np.ones(a["fate"].shape, bool)
    for fate in (a["fate"], b["fate"], c["fate"]):  # escaped (0) in every pixel of the 3x3 around
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                sky &= np.roll(np.roll(fate, dx, 1), dy, 0) == 0
    sky[[0, -1], :] = False
    assert sky.sum() > 10000
    u_a, u_b, u_c = (_unit(x["sky.theta"], x["sky.phi"]) for x in (a, b, c))
    want = (1.0 - alpha) * u_a + alpha * u_b
    want /= np.linalg.norm(want, axis=-1, keepdims=True)
    off = np.arccos(np.clip((u_c * want).sum(-1), -1.0, 1.0))[sky]
    assert off.max() < 1e-5, off.max()
    apart = np.arccos(np.clip((u_a * u_b).sum(-1), -1.0, 1.0))[sky]
    assert np.median(apart) > 0.01  # the grids' directions differ: the weights matter


def test_error_bound_schedules_more_grids_when_tighter():
    scenes = [replace(_scene(50.0, 0.45 * math.pi), camera=c) for c in camera_path(Camera(50.0, 0.45 * math.pi, 0.0), Camera(30.0, 0.40 * math.pi, 1.0), 13)]
    loose = PathRenderer(scenes, SETTINGS, probes=2000)
    keys_loose = loose.schedule(error_bound=8.0 / 255.0)
    tight = PathRenderer(scenes, SETTINGS, probes=2000)
    keys_tight = tight.schedule(error_bound=1.0 / 255.0)
    assert keys_loose[0] == keys_tight[0] == 0 and keys_loose[-1] == keys_tight[-1] == 12
    assert len(keys_tight) > len(keys_loose)
    for p in tight.report.probes:  # every span kept passed its test
        if not p["split"]:
            assert p["error"] - p["baseline"] <= 1.0 / 255.0
    uniform = PathRenderer(scenes, SETTINGS).schedule(frames_per_grid=4)
    assert uniform == [0, 4, 8, 12]
    with pytest.raises(ValidationError, match="not both"):  # neither silently wins over the other
        PathRenderer(scenes, SETTINGS).schedule(error_bound=1.0 / 255.0, frames_per_grid=4)
    frames = []
    tight.render(keys_tight, lambda k, res: frames.append(k), aovs=())
    assert frames == list(range(13))


def test_an_orbit_path_traces_one_grid():
    scenes = [_scene(30.0, 0.46 * math.pi, phi) for phi in np.linspace(0.0, 2.0, 9)]
    path = PathRenderer(scenes, SETTINGS)
    assert path.schedule() == [0, 8] and path.report.probes == []
    path.render(path.report.keys, lambda k, res: None, aovs=())
    assert len(path.report.grid_ms) == 1


def test_a_path_into_the_horizon_names_the_frame():
    scenes = [_scene(r, 0.45 * math.pi) for r in (50.0, 10.0, 0.9)]
    with pytest.raises(ValidationError, match="frame 2: camera r = 0.9 is at or inside the horizon"):
        PathRenderer(scenes, SETTINGS)


def test_a_span_test_reads_the_probe_pixels_of_the_frame_on_its_device():
    """The span test gathers its probe pixels on the frame's device instead of copying the whole
    frame to the host: the same values, bitwise, as the frame's own pixels at those indices."""
    scenes = [replace(_scene(50.0, 0.45 * math.pi), camera=c) for c in camera_path(Camera(50.0, 0.45 * math.pi, 0.0), Camera(40.0, 0.43 * math.pi, 0.4), 5)]
    path = PathRenderer(scenes, SETTINGS, probes=500)
    bf = path._test_frame(2, 0, 4)
    got = path._probe_rgba(bf.rgba)
    assert got.shape == (500, 4)
    assert np.array_equal(got, bf.beauty().reshape(-1, 4)[path.probe_pixels])
