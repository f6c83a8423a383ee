"""Which pixels edge anti-aliasing supersamples (kernels/antialias.py), against a numpy
re-implementation of the classification in its module docstring.

Per-pixel renders: a pixel is an edge pixel where its 3×3 neighbourhood holds more than one ray
fate (a 360° image wraps left-right, not top-bottom). Grid frames: a pixel's class is the set of
images its leaf block's four corners show (each corner's fate, and on the disk the parity of its
image: the sign of p_θ at the hit), in front and behind a see-through disk; an edge pixel is one
whose class holds more than one image in front or behind, or differs from that of one of its
four neighbours (left, right, above, below).

The images here are 64x32 and fully refined (the finest level is the coarsest: one-pixel leaf
blocks whose corners are the lattice points at the pixel's corners), so the classes follow from
the grid's points alone. What the renders say is compared with that: the number of edge pixels
the supersampling reports, and the pixels whose colour the supersampling changed (a subset: an
edge pixel whose rays all see the same colour, inside the shadow, keeps it).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from kernels import Camera, RenderSettings, preset, render
from kernels.enums import Fate
from kernels.grid.key import grid_levels
from kernels.paths.schedule import PathRenderer
from kernels.projection import look_matrix

SCENE = replace(preset("thesis"), camera=Camera(40.0, 0.46 * math.pi, 0.2))
THROUGH = replace(SCENE, disk=replace(SCENE.disk, opacity=0.5))
PINHOLE = RenderSettings(width=64, height=32, projection="pinhole", fov_deg=50.0, device="cpu", precision="float32",
                         method="grid", min_level=5, max_level=5)  # fmt: skip
EQUIRECT = RenderSettings(width=64, height=32, device="cpu", precision="float32", method="grid", min_level=5, max_level=5)
SEAM = replace(EQUIRECT, look=look_matrix(180.0, 0.0, 0.0))  # the hole on the 360° image's seam (column W is column 0)
SAMPLES = 16


def image_class(fate: np.ndarray, p_theta: np.ndarray) -> np.ndarray:
    """Bit index of a ray's image: 2·fate, + 1 on the disk where p_θ < 0."""
    return 2 * fate + ((fate == Fate.DISK) & (p_theta < 0.0))


def corner_classes(points: np.ndarray, width: int, height: int, wraps: bool) -> np.ndarray:
    """(H, W) class bits of each pixel from the lattice points at its four corners."""
    gw = width if wraps else width + 1
    p = points.reshape(height + 1, gw)
    bits = (1 << image_class(p["fate"], p["hit"][..., 3])) | (1 << (8 + image_class(p["behind_fate"], p["behind_hit"][..., 3])))
    right = np.roll(bits, -1, axis=1)[:, :width] if wraps else bits[:, 1:]
    left = bits[:, :width]
    return left[:-1] | right[:-1] | left[1:] | right[1:]


def neighbours_differ(c: np.ndarray, wraps: bool) -> np.ndarray:
    """Where a pixel's value differs from one of its four neighbours'."""
    out = np.zeros(c.shape, dtype=bool)
    out[1:] |= c[1:] != c[:-1]  # the pixel above
    out[:-1] |= c[:-1] != c[1:]  # the pixel below
    if wraps:
        out |= (c != np.roll(c, 1, axis=1)) | (c != np.roll(c, -1, axis=1))
    else:
        out[:, 1:] |= c[:, 1:] != c[:, :-1]
        out[:, :-1] |= c[:, :-1] != c[:, 1:]
    return out


def grid_edges(classes: np.ndarray, wraps: bool) -> np.ndarray:
    front, behind = classes & 255, classes >> 8
    several = ((front & (front - 1)) != 0) | ((behind & (behind - 1)) != 0)
    return several | neighbours_differ(classes, wraps)


def pixel_edges(fate: np.ndarray, wraps: bool) -> np.ndarray:
    """3×3 neighbourhoods holding more than one fate."""
    h, w = fate.shape
    pad = np.pad(fate, 1, mode="edge")
    if wraps:
        pad[:, 0], pad[:, -1] = pad[:, -2], pad[:, 1]  # column −1 is column W − 1, column W is column 0
    out = np.zeros(fate.shape, dtype=bool)
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            out |= pad[dy : dy + h, dx : dx + w] != fate
    return out


def _supersampled(scene, settings):
    one = render(scene, settings, aovs=())
    aa = render(scene, replace(settings, samples=SAMPLES), aovs=())
    return np.any(one.beauty != aa.beauty, axis=-1), aa.stats["aa_edge_pixels"], one.beauty


def _sideways(c: np.ndarray, wraps: bool) -> np.ndarray:
    """Where a pixel's value differs from its left or right neighbour's."""
    return np.vstack([neighbours_differ(row[None], wraps) for row in c])


@pytest.mark.parametrize("scene, settings", [(SCENE, PINHOLE), (SCENE, EQUIRECT), (SCENE, SEAM), (THROUGH, PINHOLE)],
                         ids=["pinhole", "equirect", "seam", "see-through"])  # fmt: skip
def test_grid_frames_supersample_the_pixels_of_the_classification(scene, settings):
    assert grid_levels(settings) == (5, 5)
    grid = PathRenderer([scene], settings).grid(0)  # the grid a still of these settings traces
    wraps = settings.projection == "equirect"
    classes = corner_classes(grid.points.numpy(), settings.width, settings.height, wraps)
    want = grid_edges(classes, wraps)
    changed, n, beauty = _supersampled(scene, settings)
    assert n == int(want.sum()), (n, int(want.sum()))
    assert not np.any(changed & ~want)  # nothing supersampled outside the classification
    kept = want & ~changed
    assert np.all(beauty[kept][:, :3] == 0.0), int(kept.sum())  # an edge pixel keeps its colour only inside the shadow
    # Not vacuous: pixels that are edges only through the pixel above or below (one image in
    # front and behind, the same class as both side neighbours) — a horizontal edge's rows —
    # and, behind a see-through disk, pixels whose class is mixed behind the disk alone.
    front, behind = classes & 255, classes >> 8
    one_image = ((front & (front - 1)) == 0) & ((behind & (behind - 1)) == 0)
    assert np.sum(changed & one_image & ~_sideways(classes, wraps)) >= 5
    if scene is THROUGH:
        assert np.sum(changed & ((front & (front - 1)) == 0) & ((behind & (behind - 1)) != 0)) > 0
    if settings is SEAM:  # edges across the seam: classes of columns 0 and W - 1 differ
        assert np.sum(classes[:, 0] != classes[:, -1]) >= 2


def _ray_fates(scene, settings):
    """(H, W) fate and fate behind a see-through disk of each pixel's one ray (the tracer's own
    records of the per-pixel renderer's rays)."""
    from kernels.pipeline import resolve_render
    from kernels.projection import Projection
    from kernels.tracer import Tracer

    res = resolve_render(scene, settings)
    rays = Tracer(res).trace(Projection.of(settings).pixel_looks(res.variant)).numpy()
    shape = (settings.height, settings.width)
    behind = rays["behind_fate"] if "behind_fate" in rays else rays["fate"]  # an opaque disk: what lies behind is the front
    return rays["fate"].reshape(shape).astype(int), behind.reshape(shape).astype(int)


@pytest.mark.parametrize("scene, settings", [(SCENE, PINHOLE), (SCENE, EQUIRECT), (SCENE, SEAM), (THROUGH, PINHOLE)],
                         ids=["pinhole", "equirect", "seam", "see-through"])  # fmt: skip
def test_per_pixel_renders_supersample_the_pixels_of_mixed_neighbourhoods(scene, settings):
    """A 3×3 neighbourhood holding more than one fate, in front or behind a see-through disk."""
    s = replace(settings, method="pixel", min_level=None, max_level=None)
    wraps = settings.projection == "equirect"
    fate, behind = _ray_fates(scene, s)
    assert np.array_equal(fate, render(scene, s, aovs=("fate",)).aovs["fate"].astype(int))  # the render's own rays
    pair = 4 * fate + behind
    want = pixel_edges(pair, wraps)
    changed, n, beauty = _supersampled(scene, s)
    assert n == int(want.sum()) and not np.any(changed & ~want)
    assert np.all(beauty[want & ~changed][:, :3] == 0.0)
    sideways = np.vstack([pixel_edges(row[None], wraps) for row in pair])  # the same row only
    assert np.sum(changed & ~sideways) >= 5  # edges found only through the rows above and below
    if scene is THROUGH:
        assert np.sum(want & ~pixel_edges(fate, wraps)) > 0  # edges behind the disk alone


@pytest.mark.parametrize("projection", ["equirect", "pinhole"])
def test_the_classification_of_given_classes_is_the_numpy_one(projection):
    """The device classification (``antialias.class_edge_pixels``) of made-up classes — regions of
    one image each, pixels holding two images in front or behind, and a region boundary on the
    360° image's seam (column W − 1 next to column 0) — flags exactly the numpy rule's pixels."""
    import warp as wp

    from kernels.antialias import class_edge_pixels
    from kernels.projection import Projection

    w, h = 64, 32
    rng = np.random.default_rng(5)
    images = 1 << rng.integers(0, 8, size=(4, 8))  # one image per 8×8 region, in front ...
    classes = np.repeat(np.repeat(images, 8, 0), 8, 1) | (1 << 8)  # ... and one behind
    classes[:, : w // 2] = (1 << 2) | (1 << 10)  # the left half one region: its boundary with the right half is on the seam too
    classes[:, w // 2 :][classes[:, w // 2 :] == classes[0, 0]] = 1 | (1 << 8)
    spots = rng.random((h, w)) < 0.03
    classes[spots] |= 1 << 5  # two images in front
    behind = rng.random((h, w)) < 0.03
    classes[behind] |= 1 << 12  # two images behind a see-through disk
    settings = RenderSettings(width=w, height=h, projection=projection, device="cpu")
    got = class_edge_pixels(wp.array(classes.ravel().astype(np.int32), dtype=wp.int32, device="cpu"), Projection.of(settings))
    want = np.flatnonzero(grid_edges(classes, projection == "equirect"))
    assert np.array_equal(got.pixels.numpy(), want)
    if projection == "equirect":
        seam_only = grid_edges(classes, True) & ~grid_edges(classes, False)
        assert seam_only[:, [0, -1]].sum() >= h  # pixels found only across the seam (measured: 51 of 64)
