"""kernels/paths/plan.py: a sequence's plan, grids and frames as files, in the engine."""

from __future__ import annotations

import math
import os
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


def test_a_key_frame_is_the_still_of_its_camera_at_min_level_0(tmp_path):
    """Every frame a key frame: each is the still of its camera, bitwise (as half, the EXR's), at
    the grid levels the settings give — ``min_level = 0`` included, which the default coarsest
    level would replace with another image."""
    s0 = replace(SETTINGS, min_level=0)
    frames = _frames(s0, n=3)
    plan = _bake(tmp_path, frames, per_grid=1)
    assert [g["frame"] for g in plan.grids] == [1, 2, 3]
    for f in (1, 3):
        still = render(frames[f]["sky"].scene, s0, aovs=()).beauty.astype(np.float16).astype(np.float32)
        np.testing.assert_array_equal(_pixels(tmp_path / seq.frame_file("sky", f)), still, err_msg=str(f))
    other = render(frames[1]["sky"].scene, SETTINGS, aovs=()).beauty.astype(np.float16).astype(np.float32)
    assert not np.array_equal(_pixels(tmp_path / seq.frame_file("sky", 1)), other)


def test_a_frame_carries_its_hash_its_header_and_its_plan_entry(tmp_path):
    plan = _bake(tmp_path, _frames(), per_grid=2)
    header = read_exr_header(str(tmp_path / seq.frame_file("sky", 2)))
    assert header[seq.HASH_KEY] == plan.frame_hash(2, "sky") and header["note"] == 1
    assert header[seq.SEQUENCE_KEY] == plan.sequence_entry(2, "sky") == {
        "plan": plan.data["id"], "layer": "sky", "keys": [1, 3], "grids": [plan.grid_entry("sky", 1)["key"], plan.grid_entry("sky", 3)["key"]]}
    assert all(seq.frame_is_done(plan, f, "sky") for f in plan.frames)


@pytest.mark.parametrize("change", ["tolerance", "max_steps", "deform_bound", "disk"])
def test_a_stored_grid_of_other_inputs_is_traced_again(tmp_path, traces, change):
    """A grid is found by its key: changing one input of its rays alone traces every grid anew (a
    stored grid of the old inputs would make a wrong frame); the sky alone traces nothing."""
    _bake(tmp_path, _frames(), per_grid=2)
    traces.clear()
    if change == "disk":
        frames = _frames(disk=replace(preset("thesis").disk, r_out=30.0))
    else:
        frames = _frames({"tolerance": replace(SETTINGS, tolerance=1e-4), "max_steps": replace(SETTINGS, max_steps=5000),
                          "deform_bound": replace(SETTINGS, deform_bound=0.05)}[change])  # fmt: skip
    p = seq.Progress()
    plan = seq.write_plan(str(tmp_path), frames, None, 2, p)
    seq.bake_grids(plan, progress=p)
    assert p.grids_built == 3 and traces
    traces.clear()
    p = seq.Progress()
    plan = seq.write_plan(str(tmp_path), _frames(sky="builtin:grid"), None, 2, p)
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
