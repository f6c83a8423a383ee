"""Adaptive grid behaviour pinned on the benchmark scenes (presets thesis, edge-on, close).

At 512×256, float32, CPU, default levels and bound (one pixel): the number of rays the grid
traces must stay in a ±3% band around the measured count, and its image must stay within
1.5× the measured mean |sRGB| difference from the per-pixel render (sRGB encoded here from the
linear beauty, clipped to [0, 1], ×255).

Why 512×256 and not smaller: the coarsest level (2112 rays here) is fixed by the geometry, so
the band must be narrow relative to the refined rays. Halving ``interpolation_error`` (the
mutation the issue found unnoticed) gives −5.5% rays on thesis and −10.6% on close at this
size, but only −1.4% / −6.3% at 256×128 (edge-on, whose refinement is set by the disk edges,
moves by −0.4% at either size). Measured 2026-12-16, CPU, warp 1.19.0.
"""

from __future__ import annotations

import numpy as np
import pytest

from kernels import RenderSettings, preset, render

W, H = 512, 256

# scene: (measured rays traced, measured mean |ΔsRGB|·255 grid vs per-pixel)
MEASURED = {
    "thesis": (8151, 0.398),
    "edge-on": (5157, 0.416),
    "close": (11919, 0.518),
}
RAY_BAND = 0.03
IMAGE_FACTOR = 1.5


def srgb(linear):
    """IEC 61966-2-1 transfer function on [0, 1]."""
    c = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1.0 / 2.4) - 0.055)


_RENDERS: dict = {}


def renders(name):
    if name not in _RENDERS:
        scene = preset(name)
        base = dict(width=W, height=H, precision="float32", device="cpu")
        _RENDERS[name] = (
            render(scene, RenderSettings(**base, method="grid")),
            render(scene, RenderSettings(**base, method="pixel")),
        )
    return _RENDERS[name]


@pytest.mark.parametrize("name", list(MEASURED))
def test_rays_traced_in_band(name):
    grid, _ = renders(name)
    measured = MEASURED[name][0]
    got = grid.stats["rays_traced"]
    assert abs(got / measured - 1.0) <= RAY_BAND, (name, got, measured)


@pytest.mark.parametrize("name", list(MEASURED))
def test_image_error_against_per_pixel(name):
    grid, pixel = renders(name)
    err = 255.0 * np.mean(np.abs(srgb(grid.beauty[..., :3]) - srgb(pixel.beauty[..., :3])))
    bound = IMAGE_FACTOR * MEASURED[name][1]
    assert err <= bound, (name, err, bound)
