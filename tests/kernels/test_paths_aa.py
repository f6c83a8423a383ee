"""Edge anti-aliasing of frames made from grids (kernels/paths/, kernels/antialias.py): a frame
between two grids converges to the 16×16-supersampled, box-filtered per-pixel reference of its
own camera as samples grow; samples 1 leaves frames as they were; key frames equal the exact grid
render with the same anti-aliasing."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from kernels import Camera, RenderSettings, preset, render
from kernels.paths import BlendFrame
from kernels.paths.schedule import PathRenderer

REF = 16  # rays per side of the reference
SETTINGS = RenderSettings(width=32, height=16, projection="pinhole", fov_deg=30.0, device="cpu", precision="float32", method="grid")


def _scene(theta, phi=0.3):
    """The thesis scene on a black sky (only the shadow's and the disk's edges alias), the camera
    turned in φ (the grids' φ offsets are exercised)."""
    sc = preset("thesis")
    sc.sky = "builtin:black"
    sc.camera = Camera(50.0, theta, phi)
    return sc


@pytest.fixture(scope="module")
def path():
    """Three frames down the thesis path's θ (0.45π → 0.43π at r = 50), keys 0 and 2: frame 1 is
    made at α = ½ through the disk summary's warp. Its reference: the per-pixel renderer at 16×
    the resolution, box-filtered, and the edge pixels (whose 256 reference rays do not share one
    fate)."""
    scenes = [_scene(th) for th in np.linspace(0.45, 0.43, 3) * math.pi]
    big = render(scenes[1], replace(SETTINGS, method="pixel", width=SETTINGS.width * REF, height=SETTINGS.height * REF), aovs=("fate",))
    h, w = SETTINGS.height, SETTINGS.width
    ref = big.beauty[..., :3].reshape(h, REF, w, REF, 3).mean(axis=(1, 3))
    fate = big.aovs["fate"].reshape(h, REF, w, REF)
    edge = fate.min(axis=(1, 3)) != fate.max(axis=(1, 3))
    return scenes, ref, edge


def test_the_edges_of_a_frame_between_grids_converge_to_its_reference(path):
    scenes, ref, edge = path
    assert edge.sum() > 40
    errors, rays = [], []
    renderer = PathRenderer(scenes, SETTINGS)
    for samples in (1, 4, 16, 64, 256):
        renderer.settings = replace(SETTINGS, samples=samples)  # the grids do not depend on samples: traced once
        bf = renderer.frame(1, 0, 2)
        assert bf.warp.enabled == 1 and bf._made[0] == 0.5  # a warped frame at mid-span
        errors.append(float(np.abs(bf.beauty()[..., :3] - ref)[edge].mean()))
        rays.append(bf.aa_stats.get("aa_rays", 0))
    assert renderer.report.aa_rays == sum(rays)
    # Measured (32x16, fov 30°, float32, 84 reference edge pixels, 165 found): mean edge error
    # 0.085, 0.047, 0.0134, 0.0072, 0.0 for 1, 4, 16, 64, 256 samples.
    assert all(b < 0.75 * a for a, b in zip(errors, errors[1:])), errors
    assert rays[0] == 0 and rays[1] < rays[2] < rays[3] < rays[4]
    # 256 samples: 16×16 rays per edge pixel are the reference's own rays only if they are traced
    # from frame 1's camera (not a key frame's) and every reference edge pixel was found.
    assert errors[-1] < 1e-6, errors


def test_samples_1_leaves_the_frames_as_they_were(path):
    """samples 1: every frame of the path is bitwise the BlendFrame made directly from the same
    grids and warp (no anti-aliasing code runs), AOVs too, and no AA stats; with samples 16 only
    edge pixels change, and the AOVs not at all."""
    scenes = path[0]
    one = PathRenderer(scenes, SETTINGS)
    aa = PathRenderer(scenes, replace(SETTINGS, samples=16))
    got = {}
    one.render([0, 2], lambda k, res: got.setdefault(k, res), aovs=None)
    assert one.report.aa_rays == 0 and not any(s.startswith("aa_") for r in got.values() for s in r.stats)
    for k, alpha in ((0, 0.0), (1, 0.5), (2, 1.0)):
        phi = scenes[k].camera.phi
        a, b = one.grid(0), one.grid(2)
        bf = BlendFrame(a, b, one._textures(k), warp=None if alpha in (0.0, 1.0) else one._stretch(0, 2))
        bf.generate(alpha, phi - a.built_phi, phi - b.built_phi)
        assert np.array_equal(got[k].beauty, bf.beauty()), k
        for name, img in bf.aovs().items():
            assert np.array_equal(got[k].aovs[name], img), (k, name)
        smooth = aa.frame(k, 0, 2)
        changed = np.any(smooth.beauty() != bf.beauty(), axis=-1)
        assert 0 < changed.sum() <= smooth.aa_stats["aa_edge_pixels"], k
        for name, img in bf.aovs().items():
            assert np.array_equal(smooth.aovs()[name], img), (k, name)


def test_key_frames_with_aa_are_the_exact_grid_render_with_aa(path):
    """α = 0 and α = 1 read each grid at the pixel itself, so their classes, edge pixels and
    sub-pixel rays are the still's: bitwise the grid render of that frame with the same samples."""
    scenes = path[0]
    s = replace(SETTINGS, samples=16)
    renderer = PathRenderer(scenes, s)
    frames = {}
    renderer.render([0, 2], lambda k, res: frames.setdefault(k, res), aovs=())
    for k in (0, 2):
        still = render(scenes[k], s, aovs=())
        assert frames[k].stats["alpha"] == (0.0 if k == 0 else 1.0)
        assert frames[k].stats["aa_edge_pixels"] == still.stats["aa_edge_pixels"] > 0
        assert np.array_equal(frames[k].beauty, still.beauty), k
    assert renderer.report.aa_rays == sum(f.stats["aa_rays"] for f in frames.values())
