"""Edge anti-aliasing converges to the 16×16-supersampled box-filtered per-pixel reference."""

from __future__ import annotations

import numpy as np
import pytest

from kernels import RenderSettings, preset, render
from kernels.antialias import rays_per_side

REF = 16  # rays per side of the reference


def reference(scene, settings):
    """The per-pixel renderer at 16× the resolution (its pixel centres are each pixel's 16×16
    sub-pixel lattice), box-filtered; and the edge pixels (the 256 rays do not share one fate)."""
    big = render(scene, RenderSettings(**{**settings.__dict__, "width": settings.width * REF, "height": settings.height * REF,
                                          "samples": 1}), aovs=("fate",))  # fmt: skip
    h, w = settings.height, settings.width
    rgb = big.beauty[..., :3].reshape(h, REF, w, REF, 3).mean(axis=(1, 3))
    fate = big.aovs["fate"].reshape(h, REF, w, REF)
    edge = fate.min(axis=(1, 3)) != fate.max(axis=(1, 3))
    return rgb, edge


def test_rays_per_side():
    assert [rays_per_side(s) for s in (1, 3, 4, 15, 16, 256)] == [1, 1, 2, 3, 4, 16]


def test_edge_error_falls_as_samples_grow():
    scene = preset("thesis")
    scene.sky = "builtin:black"  # only the discontinuities alias: shadow and disk edges
    settings = RenderSettings(width=32, height=16, projection="pinhole", fov_deg=30.0, device="cpu", precision="float32")
    ref, edge = reference(scene, settings)
    assert edge.sum() > 40
    errors, rays = [], []
    for samples in (1, 4, 16, 64):
        r = render(scene, RenderSettings(**{**settings.__dict__, "samples": samples}), aovs=())
        errors.append(float(np.abs(r.beauty[..., :3] - ref)[edge].mean()))
        rays.append(r.stats.get("aa_rays", 0))
    # Measured (32x16, fov 30°, float32, 84 edge pixels): mean edge error 0.112, 0.052, 0.017,
    # 0.0065 for 1, 4, 16, 64 samples (0, 504, 2016, 8064 extra rays).
    assert all(b < 0.75 * a for a, b in zip(errors, errors[1:])), errors
    assert errors[-1] < 0.15 * errors[0], errors
    assert rays[0] == 0 and rays[1] < rays[2] < rays[3]


def test_antialiasing_is_off_by_default_in_the_engine_and_changes_edge_pixels_only():
    scene = preset("thesis")
    s = RenderSettings(width=32, height=16, projection="pinhole", fov_deg=30.0, device="cpu", precision="float32")
    one = render(scene, s, aovs=("fate",))
    aa = render(scene, RenderSettings(**{**s.__dict__, "samples": 16}), aovs=())
    assert "aa_rays" not in one.stats and aa.stats["aa_rays"] == 16 * aa.stats["aa_edge_pixels"]
    f = one.aovs["fate"]
    pad = np.pad(f, 1, mode="edge")
    mixed = np.zeros_like(f, bool)
    for dy in range(3):
        for dx in range(3):
            mixed |= pad[dy : dy + f.shape[0], dx : dx + f.shape[1]] != f
    changed = np.any(one.beauty != aa.beauty, axis=-1)
    assert np.all(mixed[changed]) and mixed.sum() == aa.stats["aa_edge_pixels"]
