"""kernels/paths/plan.py: a sequence's plan, grids and frames as files, in the engine."""

from __future__ import annotations

import math
import os
import shutil
from dataclasses import replace

import numpy as np
import pytest

from kernels import Camera, RenderSettings, preset, render
from kernels.api import camera_path
from kernels.io import read_exr_header
from kernels.paths import plan as seq
from kernels.tracer import Tracer

SETTINGS = RenderSettings(width=64, height=32, device="cpu", precision="float32", method="grid", samples=4)
START, END = Camera(50.0, 0.40 * math.pi, 0.0), Camera(40.0, 0.45 * math.pi, 0.4)


def _frames(settings=SETTINGS, n=5, **scene):
    """n frames down the path START → END; a frame's content hash is its inputs' repr (as the
    add-on's covers everything its image depends on)."""
    base = replace(preset("thesis"), **scene)
    out = {}
    for f, cam in enumerate(camera_path(START, END, n)):
        sc = replace(base, camera=cam)
        out[f + 1] = {"sky": seq.FrameInput(sc, settings, f"{sc} {settings}", {"note": f})}
    return out


def _pixels(path):
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    try:
        return np.asarray(inp.read_image(0, 0, 0, 4, "float"))
    finally:
        inp.close()


@pytest.fixture
def traces(monkeypatch):
    """Rays traced by grid builds and probes (not the frames' edge pixels, traced per frame)."""
    calls = []
    trace = Tracer.trace

    def counting(self, looks, *a, **kw):
        import sys

        if not sys._getframe(1).f_globals["__name__"].endswith(".antialias"):
            calls.append(int(looks.shape[0]))
        return trace(self, looks, *a, **kw)

    monkeypatch.setattr(Tracer, "trace", counting)
    return calls


def _bake(folder, frames, bound=None, per_grid=None):
    plan = seq.write_plan(str(folder), frames, bound, per_grid)
    seq.bake_grids(plan)
    seq.bake_frames(plan)
    return plan


@pytest.mark.parametrize("min_level", [None, 0], ids=["default levels", "min_level 0"])
def test_a_key_frame_is_the_still_of_its_camera_at_min_level_0(tmp_path, min_level):
    """Every frame a key frame: each is the still of its camera, bitwise (as half, the EXR's), edge
    samples included, at the grid levels the settings give — ``min_level = 0`` included, which the
    default coarsest level would replace with another image."""
    s0 = replace(SETTINGS, min_level=min_level)
    frames = _frames(s0, n=3)
    plan = _bake(tmp_path, frames, per_grid=1)
    assert [g["frame"] for g in plan.grids] == [1, 2, 3]
    for f in (1, 3):
        still = render(frames[f]["sky"].scene, s0, aovs=())
        assert still.stats["aa_edge_pixels"] > 50  # (the frame has edges to supersample)
        np.testing.assert_array_equal(_pixels(tmp_path / seq.frame_file("sky", f)), still.beauty.astype(np.float16).astype(np.float32),
                                      err_msg=str(f))  # fmt: skip
    if min_level == 0:
        other = render(frames[1]["sky"].scene, SETTINGS, aovs=()).beauty.astype(np.float16).astype(np.float32)
        assert not np.array_equal(_pixels(tmp_path / seq.frame_file("sky", 1)), other)


def test_a_frame_carries_its_hash_its_header_and_its_plan_entry(tmp_path):
    plan = _bake(tmp_path, _frames(), per_grid=2)
    header = read_exr_header(str(tmp_path / seq.frame_file("sky", 2)))
    assert header[seq.HASH_KEY] == plan.frame_hash(2, "sky") and header["note"] == 1
    assert header[seq.SEQUENCE_KEY] == plan.sequence_entry(2, "sky") == {
        "plan": plan.data["id"], "layer": "sky", "keys": [1, 3], "grids": [plan.grid_entry("sky", 1)["key"], plan.grid_entry("sky", 3)["key"]]}
    assert all(seq.frame_is_done(plan, f, "sky") for f in plan.frames)


THESIS_DISK = preset("thesis").disk
# One input of the rays each (kernels/grid/key.py): the scene's, the settings' (and the settings
# of the first bake where they are not SETTINGS: 64x32's default levels are 5..5).
RAY_INPUTS = {
    "tolerance": ({}, {"tolerance": 1e-4}), "max_steps": ({}, {"max_steps": 5000}), "deform_bound": ({}, {"deform_bound": 0.05}),
    "precision": ({}, {"precision": "float64"}), "min_level 0": ({}, {"min_level": 0}),
    "max_level": ({}, {"min_level": 2, "max_level": 4}, {"min_level": 2}), "projection": ({}, {"projection": "pinhole", "fov_deg": 90.0}),
    "disk": ({"disk": replace(THESIS_DISK, r_out=30.0)}, {}), "see-through": ({"disk": replace(THESIS_DISK, opacity=0.5)}, {}),
    "spin": ({"spin": 0.9}, {}),
}  # fmt: skip


@pytest.fixture(scope="module")
def baked(tmp_path_factory):
    """A folder with the plan, grids and frames of ``_frames()`` at two frames per grid."""
    folder = tmp_path_factory.mktemp("baked")
    _bake(folder, _frames(), per_grid=2)
    return folder


@pytest.mark.parametrize("change", list(RAY_INPUTS))
def test_a_stored_grid_of_other_inputs_is_traced_again(tmp_path, baked, traces, change):
    """A grid is found by its key: changing one input of its rays alone traces every grid anew (a
    stored grid of the old inputs would make a wrong frame), and the frames are those of a fresh
    bake of the new inputs in another folder, bitwise; the sky alone traces nothing."""
    scene, settings, *base = RAY_INPUTS[change]
    if base:
        _bake(tmp_path / "a", _frames(replace(SETTINGS, **base[0])), per_grid=2)
    else:
        shutil.copytree(baked, tmp_path / "a")
    traces.clear()
    frames = _frames(replace(SETTINGS, **settings), **scene)
    p = seq.Progress()
    plan = seq.write_plan(str(tmp_path / "a"), frames, None, 2, p)
    seq.bake_grids(plan, progress=p)
    assert p.grids_built == 3 and traces
    seq.bake_frames(plan, progress=p)
    assert p.grids_built == 3 and p.frames_made == 5
    _bake(tmp_path / "b", frames, per_grid=2)
    for f in plan.frames:
        name = seq.frame_file("sky", f)
        np.testing.assert_array_equal(_pixels(tmp_path / "a" / name), _pixels(tmp_path / "b" / name), err_msg=f"{change} {f}")
    traces.clear()
    p = seq.Progress()
    plan = seq.write_plan(str(tmp_path / "a"), _frames(replace(SETTINGS, **(base[0] if base else {})), sky="builtin:grid"), None, 2, p)
    seq.bake_grids(plan, progress=p)
    assert p.grids_built == 0 and traces == []


def test_a_new_spacing_is_a_new_plan_and_its_frames_are_made_again(tmp_path):
    """Frames per grid alone changes the plan (its id); a frame made under the old plan is made
    again (its header names the old plan), from the grids the new plan names."""
    old = _bake(tmp_path, _frames(), per_grid=2)
    p = seq.Progress()
    new = seq.write_plan(str(tmp_path), _frames(), None, 4, p)
    assert new.data["id"] != old.data["id"] and new.data["runs"][0]["keys"] == [1, 5]
    assert not seq.frame_is_done(new, 2, "sky")
    seq.bake_frames(new, progress=p)
    assert p.frames_made == 5 and p.grids_built == 0  # grids 1 and 5 were stored by the first plan


def test_resuming_under_another_bound_makes_the_new_plans_frames(tmp_path):
    """The error bound alone changes the plan; resuming the frames step under the new plan makes
    every frame whose span changed again, and the folder then holds the frames of a fresh bake of
    the new plan, bitwise (a frame kept from the old plan would be another span's blend)."""
    frames = _frames(n=9)
    old = _bake(tmp_path / "a", frames, bound=2.0 / 255.0)
    new = seq.write_plan(str(tmp_path / "a"), frames, 0.5 / 255.0)
    assert new.data["id"] != old.data["id"]
    assert old.data["runs"][0]["keys"] == [1, 9] and len(new.data["runs"][0]["keys"]) > 3  # measured: [1, 5, 7, 8, 9]
    assert not any(seq.frame_is_done(new, f, "sky") for f in range(2, 9))
    seq.bake_frames(new)
    fresh = _bake(tmp_path / "b", frames, bound=0.5 / 255.0)
    assert fresh.data["runs"] == new.data["runs"]
    for f in new.frames:
        name = seq.frame_file("sky", f)
        np.testing.assert_array_equal(_pixels(tmp_path / "a" / name), _pixels(tmp_path / "b" / name), err_msg=str(f))


def test_a_frames_inputs_alone_make_a_new_plan_and_that_frame_again(tmp_path, traces):
    """A frame's content hash alone (here: the disk's exposure, which no grid depends on) changes
    the plan; no grid is traced again, and the frames step makes the frames again, as a fresh bake
    of the new inputs makes them."""
    old = _bake(tmp_path / "a", _frames(), per_grid=2)
    brighter = _frames(disk=replace(THESIS_DISK, exposure=1.5))
    traces.clear()
    p = seq.Progress()
    new = seq.write_plan(str(tmp_path / "a"), brighter, None, 2, p)
    assert new.data["id"] != old.data["id"] and new.grids == old.grids
    assert not any(seq.frame_is_done(new, f, "sky") for f in new.frames)
    seq.bake_frames(new, progress=p)
    assert (p.grids_built, p.frames_made, traces) == (0, 5, [])
    _bake(tmp_path / "b", brighter, per_grid=2)
    for f in new.frames:
        name = seq.frame_file("sky", f)
        np.testing.assert_array_equal(_pixels(tmp_path / "a" / name), _pixels(tmp_path / "b" / name), err_msg=str(f))
    again = seq.write_plan(str(tmp_path / "a"), brighter, None, 2)  # the same inputs: the same plan, every frame done
    assert again.data["id"] == new.data["id"] and all(seq.frame_is_done(again, f, "sky") for f in again.frames)


@pytest.mark.parametrize("change", [{"tolerance": 1e-4}, {"samples": 1}, {"max_steps": 5000}], ids=["tolerance", "samples", "max_steps"])
def test_frames_of_other_settings_are_their_own_run(tmp_path, change):
    """A sequence whose settings change after frame 2 is two runs, each scheduled and made with
    its own frames' settings: frames 3–5 are those of a bake of frames 3–5 alone, bitwise (a
    frame made with its run's first frame's settings would carry its own content hash)."""
    frames = _frames()
    other = _frames(replace(SETTINGS, **change))
    mixed = {f: (frames[f] if f <= 2 else other[f]) for f in frames}
    plan = _bake(tmp_path / "a", mixed, per_grid=2)
    assert [(r["first"], r["last"]) for r in plan.data["runs"]] == [(1, 2), (3, 5)]
    _bake(tmp_path / "b", {f: other[f] for f in (3, 4, 5)}, per_grid=2)
    for f in (3, 4, 5):
        name = seq.frame_file("sky", f)
        np.testing.assert_array_equal(_pixels(tmp_path / "a" / name), _pixels(tmp_path / "b" / name), err_msg=str(f))


def test_a_lost_grid_is_traced_again_where_its_plan_says(tmp_path):
    """The frames step traces a missing grid at the frame its entry names: the frames equal the
    first bake's, bitwise."""
    plan = _bake(tmp_path, _frames(), per_grid=2)
    first = {f: _pixels(tmp_path / seq.frame_file("sky", f)) for f in plan.frames}
    os.remove(tmp_path / plan.grid_entry("sky", 3)["file"])
    for f in (2, 3, 4):
        os.remove(tmp_path / seq.frame_file("sky", f))
    p = seq.bake_frames(seq.load_plan(str(tmp_path)))
    assert (p.grids_built, p.frames_made) == (1, 3)
    for f in plan.frames:
        np.testing.assert_array_equal(_pixels(tmp_path / seq.frame_file("sky", f)), first[f], err_msg=str(f))


def test_an_orbit_is_one_grid(tmp_path, traces):
    """Frames that differ in φ alone share one grid: one entry, one file."""
    base = preset("thesis")
    frames = {f: {"sky": seq.FrameInput(replace(base, camera=Camera(40.0, 0.45 * math.pi, 0.3 * f)), SETTINGS, f"orbit {f}")}
              for f in range(1, 5)}  # fmt: skip
    plan = _bake(tmp_path, frames)
    assert len(plan.grids) == 1 and plan.grids[0]["frames"] == plan.data["runs"][0]["keys"] == [1, 4]
    assert len(os.listdir(tmp_path / seq.GRID_FOLDER)) == 1


def test_a_path_through_the_horizon_names_its_frames(tmp_path, traces):
    base = replace(preset("thesis"), disk=None)
    frames = {f + 1: {"sky": seq.FrameInput(replace(base, camera=Camera(30.0, 0.5 * math.pi, phi)), SETTINGS, str(f))}
              for f, phi in enumerate((0.0, math.pi))}  # fmt: skip
    with pytest.raises(ValueError, match="frames 1–2: the camera path passes through the horizon"):
        seq.write_plan(str(tmp_path), frames)
    frames[2]["sky"] = replace(frames[2]["sky"], scene=replace(base, camera=Camera(1.0, 0.5 * math.pi, 0.0)))
    with pytest.raises(ValueError, match="frame 2: camera r = 1.0 is at or inside the horizon"):
        seq.write_plan(str(tmp_path), frames)
    assert traces == []
