"""In process: what the fault suite (tests/soak) relies on, checked directly."""

from __future__ import annotations

import os

import numpy as np
import pytest

import bpy
import kernels.io
from kerr_addon import bake
from kerr_addon.engine import api


def test_a_killed_writers_temporary_is_swept_and_a_live_ones_kept(hole_scene):
    folder = bake.bake_folder(hole_scene)
    os.makedirs(folder)
    dead = os.path.join(folder, "kerr_sky_0002.exr.tmp999999999-1.exr")  # no such pid
    live = os.path.join(folder, f"kerr_sky_0003.exr.tmp{os.getppid()}-1.exr")  # a running process
    for p in (dead, live):
        open(p, "wb").write(b"\0" * 100)
    hole_scene.frame_start = hole_scene.frame_end = 1
    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}
    assert not os.path.exists(dead) and os.path.exists(live)


def _fail_on_close(monkeypatch):
    """Make every image write fail when its file is closed, as a full disk does when the file's
    end is written; returns the engine's io module."""
    io = kernels.io
    oiio = io._oiio()

    class Failing:
        def __init__(self, real):
            self.real = real

        def __getattr__(self, name):
            return getattr(self.real, name)

        def close(self):
            self.real.close()
            return False

    create = oiio.ImageOutput.create
    monkeypatch.setattr(oiio.ImageOutput, "create", staticmethod(lambda p: Failing(create(p))))
    return io


def test_a_failed_write_leaves_no_temporary(tmp_path, monkeypatch):
    io = _fail_on_close(monkeypatch)
    path = str(tmp_path / "x.exr")
    with pytest.raises(io.OutputError):
        io.write_exr(path, np.zeros((4, 8, 4), np.float32))
    assert os.listdir(tmp_path) == []


def test_a_failed_write_keeps_the_previous_result(tmp_path, monkeypatch):
    """A frame that fails to write leaves the one written before it as it was, byte for byte."""
    io = kernels.io
    path = str(tmp_path / "x.exr")
    io.write_exr(path, np.full((4, 8, 4), 0.5, np.float32))
    before = open(path, "rb").read()
    _fail_on_close(monkeypatch)
    with pytest.raises(io.OutputError):
        io.write_exr(path, np.zeros((4, 8, 4), np.float32))
    assert open(path, "rb").read() == before and os.listdir(tmp_path) == ["x.exr"]


def test_cuda_out_of_memory_mid_sequence_goes_to_the_cpu(hole_scene, helpers, monkeypatch, capfd):
    """Simulated: the engine's render raises a CUDA out-of-memory error on its first call (no GPU
    here; the real CUDA path is not exercised). Frames agree with a CPU bake exactly."""
    scene = hole_scene
    scene.frame_start, scene.frame_end = 1, 2
    scene.kerr.device = "CPU"
    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}
    paths = [bake.sequence_path(scene, f) for f in (1, 2)]
    cpu = [helpers.read_rgba(p) for p in paths]
    for p in paths:
        os.remove(p)
    k = api()
    real, devices = k.render, []

    def render(scene_, settings, *a, **kw):
        devices.append(settings.device)
        if len(devices) == 1:
            raise RuntimeError("Warp CUDA error 2: out of memory (cudaMalloc on device 'cuda:0')")
        return real(scene_, settings, *a, **kw)

    monkeypatch.setattr(k, "render", render)
    scene.kerr.device = "AUTO"
    capfd.readouterr()
    jobs = bake.bake_sequence(scene, 1, 2)
    assert "CUDA failed (Warp CUDA error 2: out of memory" in capfd.readouterr().err
    assert devices == [None, "cpu", "cpu"]  # frame 1 retried on the CPU, frame 2 sent there at once
    assert all(j.fallback for j in jobs)
    for p, ref in zip(paths, cpu):
        np.testing.assert_array_equal(helpers.read_rgba(p), ref)


def test_a_scene_error_is_not_retried_on_the_cpu(hole_scene, monkeypatch):
    k = api()
    calls = []

    def render(*a, **kw):
        calls.append(1)
        raise k.ValidationError("spin must satisfy |a| < 1")

    monkeypatch.setattr(k, "render", render)
    hole_scene.kerr.device = "AUTO"
    with pytest.raises(k.ValidationError):
        bake.bake_sequence(hole_scene, 1, 1)
    assert calls == [1]
