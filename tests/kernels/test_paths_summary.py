"""The disk summary and shadow stretch of frames between grids (kernels/paths/summary.py): edges
found where an independent per-pixel trace puts them, a deterministic build, the measured order
of convergence to exact frames, the disk-plane crossing and bad paths."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from bench.errors import image_error
from kernels import Camera, RenderSettings, preset, render
from kernels.cli import main
from kernels.geodesic import HORIZON
from kernels.grid import AdaptiveGrid, default_levels
from kernels.paths import BlendFrame
from kernels.paths.schedule import PathRenderer
from kernels.paths.summary import DiskSummary, summary_origin
from kernels.pipeline import resolve_render
from kernels.projection import Projection
from kernels.scene import ValidationError
from kernels.tracer import Tracer

SETTINGS = RenderSettings(width=256, height=128, device="cpu", precision="float32", method="grid")


def _scene(r, theta, phi=0.0, disk=True):
    sc = preset("thesis")
    sc.camera = Camera(r, theta, phi)
    if not disk:
        sc.disk = None
    return sc


def _summary(sc, angles=64):
    res = resolve_render(sc, SETTINGS)
    lo, hi = default_levels(SETTINGS)
    g = AdaptiveGrid(Tracer(res), SETTINGS, lo, hi).build()
    origin = summary_origin(Projection.of(SETTINGS).pixel_looks(res.variant).numpy(), SETTINGS.width)
    return DiskSummary(g, origin, angles=angles).build()


def test_the_shadow_edge_lies_where_a_per_pixel_trace_puts_it():
    """The walks' first transition (out of the horizon) against the horizon's edge in the fate
    image of one geodesic per pixel (kernels.pixel, no grid), read along the same line. The
    reference is quantised to pixel squares (up to ±0.7 px along a diagonal, rms about 0.4 px);
    measured (256x128, r = 20, no disk, 64 walks): bias 0.034 px, rms 0.48 px, worst 1.02 px
    (512x256: 0.041, 0.47, 0.90). Bounds: bias 0.15 px, rms 0.6 px, worst 1.25 px."""
    sc = _scene(20.0, 0.45 * math.pi, disk=False)
    s = _summary(sc).host()
    fate = render(sc, replace(SETTINGS, method="pixel"), aovs=["fate"]).aovs["fate"]
    ox, oy = summary_origin(Projection.of(SETTINGS).pixel_looks(resolve_render(sc, SETTINGS).variant).numpy(), SETTINGS.width)
    n, cap = len(s["count"]), len(s["radius"]) // len(s["count"])
    rho = np.arange(0.0, 30.0, 0.01)
    d = []
    for k in range(n):
        psi = 2.0 * math.pi * k / n
        x = np.floor(ox + rho * math.cos(psi)).astype(int) % SETTINGS.width
        y = np.clip(np.floor(oy + rho * math.sin(psi)).astype(int), 0, SETTINGS.height - 1)
        assert s["count"][k] >= 1 and s["label"][k * cap] // 4 == HORIZON
        d.append(s["radius"][k * cap] - rho[np.argmax(fate[y, x] != HORIZON)])
    d = np.array(d)
    assert abs(d.mean()) < 0.15 and np.sqrt(np.mean(d * d)) < 0.6 and np.abs(d).max() < 1.25, d


def test_the_summary_build_is_deterministic():
    """Two builds of one grid, and the build of a second grid traced for the same scene, give the
    same walks bit for bit."""
    sc = _scene(50.0, 0.45 * math.pi)
    first = _summary(sc)
    again = first.build().host()
    other = _summary(sc).host()
    for name, v in first.host().items():
        assert np.array_equal(v, again[name]) and np.array_equal(v, other[name]), name
    assert first.overflow() == 0 and first.host()["count"].max() >= 3  # shadow edge, disk in and out


def test_summary_options_are_checked():
    g = _summary(_scene(50.0, 0.45 * math.pi)).grid
    for kw in ({"angles": 0}, {"samples": 2.5}, {"max_segments": True}):
        with pytest.raises(ValidationError, match="disk summary"):
            DiskSummary(g, (128.5, 64.5), **kw)


def test_with_the_warp_the_ends_are_still_the_grids_own_frames():
    """α = 0 and α = 1 read each grid at the pixel itself: bitwise the grids' own frames, AOVs too."""
    scenes = [_scene(50.0, th, 0.2) for th in np.linspace(0.45, 0.43, 3) * math.pi]
    path = PathRenderer(scenes, SETTINGS)
    warp = path._stretch(0, 2)
    assert warp.enabled == 1
    for k, alpha in ((0, 0.0), (2, 1.0)):
        own = path.frame(k, k, k)
        beauty, aovs = own.beauty(), own.aovs()
        between = BlendFrame(path.grid(0), path.grid(2), path._textures(k), warp=warp)
        between.generate(alpha)
        assert np.array_equal(between.beauty(), beauty)
        for name, img in between.aovs().items():
            assert np.array_equal(img, aovs[name]), name


def _middle_errors(warp):
    """Mean |ΔsRGB| of frame 8 made from grids 8 ± h against its exact grid render, h = 8, 4, 2, 1."""
    scenes = [_scene(r, th) for r, th in zip(np.linspace(50.0, 34.0, 17), np.linspace(0.45, 0.41, 17) * math.pi)]
    exact = render(scenes[8], SETTINGS, aovs=()).beauty
    path = PathRenderer(scenes, SETTINGS, warp=warp)
    return np.array([image_error(path.frame(8, 8 - h, 8 + h).beauty(), exact)["mean_abs"] for h in (8, 4, 2, 1)])


def test_frames_between_grids_converge_with_the_measured_order():
    """Frame 8 of a fly-in (r 50 → 34, θ 0.45π → 0.41π in 17 frames) from grids 8 ± h, h = 8, 4,
    2, 1, against the exact grid render of frame 8 (whose error is 0 at h = 0: α = 0 gives a
    grid's own frame bitwise). Least-squares order of mean |ΔsRGB| in h, measured at 256x128,
    float32: 1.56 with the warp (4.28, 2.68, 0.87, 0.17 /255: the edges move, what is left is the
    interpolation of their positions and of the values), 1.04 without (4.66, 2.85, 1.21, 0.56
    /255: a cross-fading edge errs in proportion to how far it moved). Bands: ±0.25 around each."""
    h = np.log([8.0, 4.0, 2.0, 1.0])
    with_warp, without = _middle_errors(True), _middle_errors(False)
    order_warp = np.polyfit(h, np.log(with_warp), 1)[0]
    order_plain = np.polyfit(h, np.log(without), 1)[0]
    assert 1.31 < order_warp < 1.81, (order_warp, with_warp)
    assert 0.79 < order_plain < 1.29, (order_plain, without)
    assert np.all(np.diff(with_warp) < 0.0) and with_warp[-1] < 0.5 * without[-1], (with_warp, without)


def test_crossing_the_disk_plane_with_the_warp():
    """From above the disk to below it (θ 0.44π → 0.56π at r = 50, 7 frames, the error-bound
    schedule): every frame shows the disk, and where the dominant fate differs from the exact
    frame's is measured (256x128) at most 1.22% of the image with the warp (mean 0.60%), 1.48%
    without (mean 0.80%); bounded at 1.5%, and the warp's mean below the cross-fade's. Near the
    plane the exact frames' direct image thins to a line: a change of topology no warp of two
    grids reproduces, so the error bound must put grids there (it does: keys 0, 3, 6)."""
    scenes = [_scene(50.0, th) for th in np.linspace(0.44, 0.56, 7) * math.pi]
    exact = [render(sc, SETTINGS, aovs=["fate"]).aovs["fate"] for sc in scenes]
    mismatch = {}
    for warp in (True, False):
        path = PathRenderer(scenes, SETTINGS, probes=2000, warp=warp)
        keys = path.schedule()
        assert len(keys) > 2
        m, disk = [], []
        path.render(keys, lambda k, res: (m.append(np.mean(res.aovs["fate"] != exact[k])), disk.append(np.mean(res.aovs["fate"] == 2))), aovs=["fate"])
        assert min(disk) > 0.0
        mismatch[warp] = np.array(m)
    assert mismatch[True].max() < 0.015, mismatch
    assert mismatch[True].mean() < mismatch[False].mean(), mismatch


@pytest.mark.parametrize(
    "frames, message",
    [
        ({"frames": []}, "non-empty JSON list"),
        ([{"camera": [50, 1.4]}], "frame 0 needs"),
        ([{"camera": [50, 1.4, 0]}, {"camera": [50, "1.4", 0]}], "frame 1 needs"),
        ([{"camera": [50, 1.4, 0]}, {"camera": [50, 1.4, 0], "spin": "fast"}], "frame 1: spin"),
        ([{"camera": [50, 1.4, 0]}, {"camera": [50, 1.4, 0], "spin": 1.0}], "frame 1"),
        ([{"camera": [50, 1.4, 0]}, {"camera": [10, 1.4, 0]}, {"camera": [0.9, 1.4, 0]}], "frame 2"),
        ([{"camera": [50, 1.4, 0]}, {"camera": [50, 4.0, 0]}], "frame 1"),
        ([{"camera": [50, 1.4, 0]}, {"camera": [float("nan"), 1.4, 0]}], "frame 1"),
    ],
)
def test_a_bad_path_gives_one_clear_message(tmp_path, capsys, frames, message):
    """animate --path with a bad file (or a frame the engine refuses) exits 2 with one line
    naming the frame, no traceback, and writes no frame."""
    path = tmp_path / "path.json"
    path.write_text(json.dumps(frames))
    out = tmp_path / "f_####.exr"
    rc = main(["animate", "--device", "cpu", "--width", "32", "--height", "16", "--method", "grid", "--path", str(path),
               "--frames-per-grid", "2", "--out", str(out)])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and message in err[0] and "Traceback" not in err[0], err
    assert not list(tmp_path.glob("f_*.exr"))
