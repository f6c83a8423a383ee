"""Out-of-range values are refused, not clamped; sizes are checked against the
free memory and the bake folder against writing before anything is traced."""

from __future__ import annotations

import os

import bpy
import numpy as np
import pytest

import kernels.memory as budget
import kernels.tracer
from kerr_addon import bake
from kerr_addon.engine import api


@pytest.fixture
def no_trace(monkeypatch):
    """Fails the test if the engine is asked to render (the check must come first)."""
    calls = []
    monkeypatch.setattr(api(), "render", lambda *a, **kw: calls.append(a) or pytest.fail("traced"))
    return calls


@pytest.mark.parametrize(
    "name, value, message",
    [
        ("spin", 1.0, r"spin must satisfy \|a\| < 1 .*got 1\.0"),
        ("spin", -1.0, r"spin must satisfy \|a\| < 1 .*got -1\.0"),
        ("units_per_m", 0.0, r"Blender units per M must be positive, got 0\.0"),
        ("bake_width", 0, r"width = 0 is outside 1\.\.65536"),
        ("bake_height", 0, r"height = 0 is outside 1\.\.65536"),
    ],
)
def test_out_of_range_values_are_refused_not_clamped(hole_scene, helpers, name, value, message):
    scene = hole_scene
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    path = os.path.join(bake.bake_folder(scene), bake.STILL_NAME)
    previous = helpers.read_rgba(path)
    setattr(scene.kerr, name, value)
    assert getattr(scene.kerr, name) == value  # kept as typed, not clamped to something that bakes
    with pytest.raises(RuntimeError, match=f"Kerr: frame 1: {message}"):
        bpy.ops.kerr.bake_sky()
    np.testing.assert_array_equal(helpers.read_rgba(path), previous)


def test_zero_by_zero_is_refused(hole_scene):
    k = hole_scene.kerr
    k.bake_width = k.bake_height = 0
    assert (k.bake_width, k.bake_height) == (0, 0)
    with pytest.raises(RuntimeError, match="width = 0 is outside"):
        bpy.ops.kerr.bake_sky()


def test_keyframed_out_of_range_spin_names_the_frame(hole_scene):
    scene = hole_scene
    scene.frame_start, scene.frame_end = 1, 3
    for frame, a in ((1, 0.5), (3, 1.2)):  # linear: 0.85 at frame 2, 1.2 at frame 3
        scene.kerr.spin = a
        scene.keyframe_insert("kerr.spin", frame=frame)
    with pytest.raises(RuntimeError, match=r"Kerr: frame 3: spin must satisfy \|a\| < 1 .*got 1\.2"):
        bpy.ops.kerr.bake_animation()
    assert os.path.isfile(bake.sequence_path(scene, 2))  # frames before the bad one are baked
    assert not os.path.exists(bake.sequence_path(scene, 3))


def test_a_bake_too_large_for_the_memory_is_refused_with_the_size_that_fits(hole_scene, monkeypatch, no_trace):
    monkeypatch.setattr(budget, "available_ram", lambda: 2 * 2**30)
    k = hole_scene.kerr
    for w, h in ((16384, 8192), (65536, 512)):
        k.bake_width, k.bake_height = w, h
        with pytest.raises(RuntimeError, match=rf"Kerr: frame 1: a {w}x{h} bake needs about .* GiB .* but the CPU "
                                               r"has 2\.0 GiB of RAM available; the largest bake of this shape that "
                                               r"fits is (\d+)x(\d+)") as info:  # fmt: skip
            bpy.ops.kerr.bake_sky()
        fw, fh = (int(v) for v in str(info.value).rsplit(" ", 1)[1].rstrip(".").split("x"))
        assert abs(fw / fh - w / h) < 0.02 * w / h
        budget.check(fw, fh, "grid", "float64", "cpu", ram=2 * 2**30)  # it does fit
        with pytest.raises(budget.BudgetError):
            budget.check(fw + 16, fh + max(1, 16 * fh // fw), "grid", "float64", "cpu", ram=2 * 2**30)
    assert no_trace == []


def test_estimate_follows_the_engine_record_size():
    """The estimate uses the engine's own record (a device array of it has that many bytes per ray);
    float32 roughly halves the bake."""
    import warp as wp

    rec = kernels.tracer.RayRecord["float64"]
    assert budget.record_bytes("float64") == wp.zeros(10, dtype=rec, device="cpu").capacity // 10
    dev64, host64 = budget.bytes_per_pixel("pixel", "float64", through=False)
    dev32, host32 = budget.bytes_per_pixel("pixel", "float32", through=False)
    assert dev64 == 3 * 8 + budget.record_bytes("float64") + 16 + 8
    assert (dev32 + host32) < 0.7 * (dev64 + host64)


def test_unwritable_bake_folder_is_reported_before_tracing(hole_scene, tmp_path, no_trace):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    hole_scene.kerr.bake_folder = str(blocker / "bake") + "/"
    with pytest.raises(RuntimeError, match=r"Kerr: frame 1: cannot write to the bake folder .*a-file/bake"):
        bpy.ops.kerr.bake_sky()
    with pytest.raises(RuntimeError, match="cannot write to the bake folder"):
        bpy.ops.kerr.bake_animation()
    assert no_trace == []
