"""Edge anti-aliasing of the adaptive grid's frames converges to the 16×16-supersampled,
box-filtered per-pixel reference."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from kernels import RenderSettings, preset, render

REF = 16  # rays per side of the reference


@pytest.fixture(scope="module")
def shot():
    """The thesis scene on a black sky (only the shadow's and the disk's edges alias), a 32×16
    pinhole view, the per-pixel renderer at 16× the resolution box-filtered, and the edge pixels
    (whose 256 reference rays do not share one fate)."""
    scene = preset("thesis")
    scene.sky = "builtin:black"
    s = RenderSettings(width=32, height=16, projection="pinhole", fov_deg=30.0, device="cpu", precision="float32", method="grid")
    big = render(scene, replace(s, method="pixel", width=s.width * REF, height=s.height * REF, samples=1), aovs=("fate",))
    h, w = s.height, s.width
    ref = big.beauty[..., :3].reshape(h, REF, w, REF, 3).mean(axis=(1, 3))
    fate = big.aovs["fate"].reshape(h, REF, w, REF)
    edge = fate.min(axis=(1, 3)) != fate.max(axis=(1, 3))
    return scene, s, ref, edge


def test_grid_edge_error_falls_as_samples_grow_and_reaches_the_reference(shot):
    scene, s, ref, edge = shot
    assert edge.sum() > 40
    errors, rays = [], []
    for samples in (1, 4, 16, 64, 256):
        r = render(scene, replace(s, samples=samples), aovs=())
        errors.append(float(np.abs(r.beauty[..., :3] - ref)[edge].mean()))
        rays.append(r.stats.get("aa_rays", 0))
    # Measured (32x16, fov 30°, float32, 84 reference edge pixels, 159 found): mean edge error 0.110,
    # 0.051, 0.0156, 0.0048, 0.0 for 1, 4, 16, 64, 256 samples.
    assert all(b < 0.75 * a for a, b in zip(errors, errors[1:])), errors
    assert rays[0] == 0 and rays[1] < rays[2] < rays[3] < rays[4]
    # 256 samples: 16×16 rays per edge pixel are the reference's own rays, so every edge pixel the
    # detection found equals the reference up to the order of the sum; one it missed would not.
    assert errors[-1] < 1e-6, errors


@pytest.fixture
def aa_mode():
    """Set the supersampling mode for one test (kernels.antialias.set_aa_mode), then restore it."""
    from kernels.antialias import set_aa_mode

    old = set_aa_mode(None)
    yield set_aa_mode
    set_aa_mode(old)


@pytest.mark.parametrize("mode", ["full", "adaptive"])
def test_grid_aa_changes_only_the_pixels_it_supersampled(shot, aa_mode, mode):
    scene, s, _ref, _edge = shot
    aa_mode(mode)
    one = render(scene, replace(s, samples=1), aovs=())
    aa = render(scene, replace(s, samples=16), aovs=())
    assert not any(k.startswith("aa_") for k in one.stats)
    n = aa.stats["aa_edge_pixels"]
    if mode == "full":
        assert aa.stats["aa_rays"] == 16 * n > 0
    else:  # 8 rays first (two rook patterns), the other 8 where they disagree
        assert aa.stats["aa_rays"] == 8 * n + 8 * aa.stats["aa_refined_pixels"] and 0 < aa.stats["aa_refined_pixels"] < n
    changed = np.any(one.beauty != aa.beauty, axis=-1)
    assert 0 < changed.sum() <= n
    assert aa.stats["rays_traced"] == one.stats["rays_traced"]  # the grid itself is unchanged


def test_adaptive_aa_traces_fewer_rays_for_the_same_edge_error(shot, aa_mode):
    """The adaptive mode traces in full only the edge pixels whose first rays disagree; those get
    the full mode's rays and box filter bitwise, and no reference edge pixel (of a black sky: the
    shadow's and the disk's edges) is left with first rays only: the edge error is the full
    mode's (measured: 0.01556 both at 16 samples, with 2272 rays against 2544)."""
    scene, s, ref, edge = shot
    out = {}
    for mode in ("full", "adaptive"):
        aa_mode(mode)
        r = render(scene, replace(s, samples=16), aovs=())
        out[mode] = (r.beauty, float(np.abs(r.beauty[..., :3] - ref)[edge].mean()), r.stats)
    (full, e_full, st_full), (adaptive, e_adaptive, st) = out["full"], out["adaptive"]
    assert st["aa_edge_pixels"] == st_full["aa_edge_pixels"]
    assert st["aa_rays"] <= 0.9 * st_full["aa_rays"], (st["aa_rays"], st_full["aa_rays"])
    same = np.all(full == adaptive, axis=-1)
    assert same[edge].all()  # every reference edge pixel was traced in full
    assert (~same).sum() <= st["aa_edge_pixels"] - st["aa_refined_pixels"]
    assert e_adaptive <= e_full, (e_adaptive, e_full)


def test_adaptive_aa_of_a_moving_camera_shades_each_ray_with_its_own_doppler_factor(shot, aa_mode):
    """A moving camera (docs/MOTION.md): the adaptive mode's rays are the full mode's rays, each
    shaded with its own E_c/E_F, so the pixels it traces in full equal the full mode's bitwise
    (shaded at rest, the disk's pixels would be off by D^4, D between 0.6 and 1.5 here)."""
    scene, s, ref, edge = shot
    moving = replace(scene, camera=replace(scene.camera, velocity=(-0.4, 0.1, 0.35)))
    out = {}
    for mode in ("full", "adaptive"):
        aa_mode(mode)
        out[mode] = render(moving, replace(s, samples=16), aovs=())
    full, adaptive = out["full"], out["adaptive"]
    assert adaptive.stats["aa_mode"] == "adaptive" and adaptive.stats["aa_refined_pixels"] > 0
    same = np.all(full.beauty == adaptive.beauty, axis=-1)
    assert same.sum() >= full.beauty.shape[0] * full.beauty.shape[1] - (adaptive.stats["aa_edge_pixels"] - adaptive.stats["aa_refined_pixels"])


@pytest.mark.parametrize("k", [3, 4, 5, 8, 16])
def test_adaptive_first_pass_holds_rays_in_every_row_and_column(k):
    from kernels.antialias import first_cells

    cells = first_cells(k)
    rows = np.bincount([c // k for c in cells], minlength=k)
    cols = np.bincount([c % k for c in cells], minlength=k)
    want = min(k, max(2, k // 2))
    assert len(set(cells)) == len(cells) == k * want and (rows == want).all() and (cols == want).all()


def test_grid_aa_finds_the_edges_of_a_see_through_disk_behind_it():
    """Behind a see-through disk the shadow's edge is seen through the disk: the pixels there have
    one front fate (disk) and two behind fates, and are supersampled."""
    scene = preset("thesis")
    scene.sky = "builtin:black"
    scene.disk = replace(scene.disk, opacity=0.6)
    s = RenderSettings(width=32, height=16, projection="pinhole", fov_deg=30.0, device="cpu", precision="float32", method="grid")
    opaque = preset("thesis")
    opaque.sky = "builtin:black"
    n_through = render(scene, replace(s, samples=4), aovs=()).stats["aa_edge_pixels"]
    n_opaque = render(opaque, replace(s, samples=4), aovs=()).stats["aa_edge_pixels"]
    assert n_through > n_opaque  # measured: 262 against 159
