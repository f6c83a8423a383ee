"""kernels/grid/key.py: the one statement of what a grid depends on, and the one reading of its levels."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from kernels import Camera, RenderSettings, preset, render
from kernels.grid import AdaptiveGrid, GridSpec, content_hash, default_levels, grid_key, grid_levels
from kernels.paths.schedule import PathRenderer
from kernels.pipeline import resolve_render
from kernels.tracer import Tracer

SETTINGS = RenderSettings(width=64, height=32, device="cpu", precision="float32", method="grid")


def test_level_zero_is_a_level():
    """``min_level = 0`` is the one-block lattice, not "unset": only None takes the default."""
    lo, hi = default_levels(SETTINGS)
    assert lo > 0  # else the case below would not tell 0 from the default
    assert grid_levels(replace(SETTINGS, min_level=0)) == (0, hi)
    assert grid_levels(replace(SETTINGS, max_level=lo)) == (lo, lo)
    assert grid_levels(SETTINGS) == (lo, hi)


def test_a_path_with_min_level_0_makes_the_still_of_min_level_0():
    """A path's key frame is the still of its camera, bitwise, at the levels the settings give: with
    ``min_level = 0`` its grid starts from the level-0 lattice, as the still's does (the default
    coarsest level would give another image)."""
    scene = preset("thesis")
    scene.camera = Camera(50.0, 0.45 * math.pi, 0.3)
    s0 = replace(SETTINGS, min_level=0)
    still = render(scene, s0, aovs=())
    assert not np.array_equal(still.beauty, render(scene, SETTINGS, aovs=()).beauty)  # level 0 changes this image
    path = PathRenderer([scene, replace(scene, camera=Camera(48.0, 0.45 * math.pi, 0.3))], s0)
    frames = {}
    path.render(path.schedule(frames_per_grid=1), lambda k, res: frames.setdefault(k, res), aovs=())
    assert path.grid(0).min_level == 0 and path.grid(0).levels[0] == 0
    assert np.array_equal(frames[0].beauty, still.beauty)


@pytest.mark.parametrize("look", [None, (100.0, 20.0, 0.0)], ids=["ahead", "turned"])
def test_a_grid_from_level_0_sees_what_the_camera_sees(look):
    """Against the exact per-pixel render of the camera: a 360° grid whose coarsest level is 0 (one
    row of blocks from pole to pole: its corners are the two poles' directions only) shows the hole
    and the disk as a grid from the default levels does, within 1/255 mean sRGB of that grid's own
    error and its fates (measured: from level 0 the hole and the disk were missing: 4 rays, 10.7/255,
    4.7% of the fates wrong)."""
    from kernels.io import to_preview
    from kernels.projection import look_matrix

    scene = replace(preset("thesis"), camera=Camera(50.0, 0.45 * math.pi, 0.3))
    s = SETTINGS if look is None else replace(SETTINGS, look=look_matrix(*look))
    exact = render(scene, replace(s, method="pixel"), aovs=("fate",))

    def errors(res):
        d = to_preview(res.beauty.astype(np.float64)).astype(float) - to_preview(exact.beauty.astype(np.float64)).astype(float)
        return float(np.abs(d).mean()), float(np.mean(res.aovs["fate"] != exact.aovs["fate"]))

    default = errors(render(scene, s, aovs=("fate",)))
    for lo in (0, 1, 2):
        got = errors(render(scene, replace(s, min_level=lo), aovs=("fate",)))
        assert got[0] <= default[0] + 1.0 and got[1] <= default[1] + 0.005, (lo, got, default)


def _key(scene, settings=SETTINGS):
    return content_hash(grid_key(GridSpec.of(resolve_render(scene, settings), settings)))


def test_the_key_changes_with_every_input_of_the_rays_and_no_other():
    """Each input of the traced rays alone changes the key; the camera's φ, the device, the sky
    and the disk's colouring (plunging gas included: the tracer never reads it) do not."""
    base = preset("thesis")
    cam, disk = base.camera, base.disk
    changed = {
        "spin": replace(base, spin=0.9),
        "camera r": replace(base, camera=replace(cam, r=cam.r + 1.0)),
        "camera theta": replace(base, camera=replace(cam, theta=cam.theta + 0.01)),
        "disk r_in": replace(base, disk=replace(disk, r_in=8.0)),
        "disk r_out": replace(base, disk=replace(disk, r_out=30.0)),
        "see-through": replace(base, disk=replace(disk, opacity=0.5)),
        "no disk": replace(base, disk=None),
    }
    keys = {name: _key(sc) for name, sc in changed.items()}
    lo, hi = default_levels(SETTINGS)
    for name, s in {
        "precision": replace(SETTINGS, precision="float64"), "tolerance": replace(SETTINGS, tolerance=1e-4),
        "max steps": replace(SETTINGS, max_steps=5000), "min level": replace(SETTINGS, min_level=lo - 1),
        "max level": replace(SETTINGS, max_level=hi - 1), "deform bound": replace(SETTINGS, deform_bound=0.1),
        "projection": replace(SETTINGS, projection="pinhole", width=48), "look": replace(SETTINGS, projection="pinhole", width=48,
        look=(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)), "fov": replace(SETTINGS, projection="pinhole", width=48, fov_deg=40.0),
        "shift": replace(SETTINGS, projection="pinhole", width=48, shift_x=0.1),
    }.items():  # fmt: skip
        keys[name] = _key(base, s)
    assert len(set(keys.values()) | {_key(base)}) == len(keys) + 1, keys
    same = [
        replace(base, camera=replace(cam, phi=1.0)), replace(base, sky="builtin:grid"),
        replace(base, disk=replace(disk, mode="grid")), replace(base, disk=replace(disk, exposure=2.0)),
        replace(base, disk=replace(disk, plunging=True)),
    ]
    assert [_key(sc) for sc in same] == [_key(base)] * len(same)
    assert _key(base, replace(SETTINGS, samples=4)) == _key(base)  # edge samples are traced per frame, not in the grid
    assert _key(base, replace(SETTINGS, device=None)) == _key(base)
    assert _key(replace(base, disk=replace(disk, opacity=0.3))) == keys["see-through"]  # how see-through: not the rays


def test_the_key_of_the_settings_is_the_built_grids():
    """:meth:`GridSpec.of` (what a plan files a grid under before it is traced) and the built
    grid (what a session compares, what a stored grid is checked against) give one key."""
    scene = preset("thesis")
    s = replace(SETTINGS, min_level=2, deform_bound=0.05)
    res = resolve_render(scene, s)
    lo, hi = grid_levels(s)
    grid = AdaptiveGrid(Tracer(res), s, lo, hi, s.deform_bound).build()
    assert grid_key(grid) == grid_key(GridSpec.of(res, s))
    assert grid.built_hash == content_hash(grid_key(grid)) and grid.is_current


def test_a_bad_deform_bound_is_refused_before_a_trace():
    with pytest.raises(ValueError, match="deform_bound must be a finite number"):
        GridSpec.of(resolve_render(preset("thesis"), SETTINGS), replace(SETTINGS, deform_bound=float("nan")))


def _derived(scene, settings):
    spec = GridSpec.of(resolve_render(scene, settings), settings)
    return spec.deform_bound, spec.disk_bound, spec.resolved.tolerance


# Pairs that differ in one input of the rays alone while every bound the key derives from the
# camera and the settings stays the same (so that the input itself must be in the key).
NEAR_DISK = replace(preset("thesis"), camera=Camera(20.0, 0.490 * math.pi, 0.3))  # inside the disk's radii: the disk bound's distance is 1 M
PINHOLE = replace(SETTINGS, projection="pinhole", width=48, deform_bound=0.01)
PAIRS = {
    "camera theta": ((NEAR_DISK, SETTINGS), (replace(NEAR_DISK, camera=replace(NEAR_DISK.camera, theta=0.495 * math.pi)), SETTINGS)),
    "precision": ((preset("thesis"), replace(SETTINGS, tolerance=1e-6)), (preset("thesis"), replace(SETTINGS, precision="float64", tolerance=1e-6))),
    "fov": ((preset("thesis"), PINHOLE), (preset("thesis"), replace(PINHOLE, fov_deg=40.0))),
    "shift": ((preset("thesis"), PINHOLE), (preset("thesis"), replace(PINHOLE, shift_y=0.05))),
}


@pytest.mark.parametrize("name", list(PAIRS))
def test_one_input_alone_changes_the_key_and_traces_again(name):
    """Each pair differs in that input alone (the derived bounds and the tolerance agree): the keys
    differ, and a path of the second finds no grid of the first in a grid source that holds it."""
    from kernels.grid.store import GridMemory

    (sa, a), (sb, b) = PAIRS[name]
    assert _derived(sa, a) == _derived(sb, b), name
    assert _key(sa, a) != _key(sb, b)
    memory = GridMemory()
    first = PathRenderer([sa], a, grids=memory)
    first.grid(0)
    second = PathRenderer([sb], b, grids=memory)
    second.grid(0)
    assert len(first.report.grid_ms) == len(second.report.grid_ms) == 1  # traced again, not found
