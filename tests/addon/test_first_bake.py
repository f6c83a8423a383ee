"""The first bake never waits silently: the warm-up says when kernels compile, Esc stops the
wait, and enabling the add-on in the UI schedules a background warm-up that unregister removes."""

from __future__ import annotations

import threading
import time

import bpy
import pytest

import kerr_addon
from kerr_addon import warmup
from kerr_addon.engine import api


class FakeStatus:
    needs_compile = True

    def message(self):
        return "Kerr: compiling kernels for this CPU, once: 8 modules"


class FakeAot:
    """kernels.aot whose load blocks until released (a compile that takes as long as the test wants)."""

    BUNDLE_DIR = "/nonexistent"

    def __init__(self):
        self.release = threading.Event()
        self.loaded = []  # the precisions loaded, in order

    def install(self, device, bundle_dir):
        return FakeStatus()

    def load(self, device, precision=None):
        assert self.release.wait(30)
        self.loaded.append(precision)


class StagedAot(FakeAot):
    """Each precision's modules compile until that precision is released."""

    def __init__(self):
        super().__init__()
        self.released = {"float32": threading.Event(), "float64": threading.Event()}

    def load(self, device, precision=None):
        assert self.released[precision].wait(30)
        self.loaded.append(precision)


@pytest.fixture
def fake_aot(monkeypatch):
    fake = FakeAot()
    monkeypatch.setattr(api(), "aot", fake)
    monkeypatch.setattr(warmup, "_warmups", {})
    yield fake
    fake.release.set()


def test_waiting_for_a_compile_says_so_and_can_be_cancelled(fake_aot):
    said, cancel = [], threading.Event()
    threading.Timer(0.5, cancel.set).start()
    t0 = time.perf_counter()
    assert warmup.wait_ready("cpu", cancel.is_set, said.append) is False
    assert time.perf_counter() - t0 < 5.0  # Esc does not wait for the compile
    assert said == ["Kerr: compiling kernels for this CPU, once: 8 modules"]
    fake_aot.release.set()
    assert warmup.wait_ready("cpu") is True  # the same warm-up finished in the background


def test_a_bake_waits_for_its_own_precision_only(monkeypatch):
    """Each precision's kernels are modules of their own: a float64 bake is ready when the float64
    modules are, while the float32 ones (asked for second) still compile; then they follow."""
    fake = StagedAot()
    monkeypatch.setattr(api(), "aot", fake)
    monkeypatch.setattr(warmup, "_warmups", {})
    try:
        done = threading.Event()
        threading.Thread(target=lambda: warmup.wait_ready("cpu", precision="float64") and done.set(), daemon=True).start()
        time.sleep(0.3)
        assert not done.is_set()
        fake.released["float64"].set()
        assert done.wait(5)
        w = warmup.warmup("cpu")
        assert w.compiling("float32") and not w.ready.is_set()
        fake.released["float32"].set()
        assert warmup.wait_ready("cpu", precision="float32") is True
        assert fake.loaded == ["float64", "float32"]
    finally:
        for event in fake.released.values():
            event.set()


def test_bake_cancelled_while_compiling(fake_aot, hole_scene):
    from kerr_addon import bake

    job = bake.prepare(hole_scene, str(hole_scene.kerr.bake_folder) + "sky.exr")
    threading.Timer(0.3, job.cancel).start()
    job.run()
    assert isinstance(job.error, api().RenderCancelled)
    assert job.compile_message.startswith("Kerr: compiling kernels")


def test_enable_schedules_the_warmup_and_disable_removes_it(fresh):
    warmup.register(background=False)
    assert bpy.app.timers.is_registered(warmup._start_default)
    warmup.unregister()
    assert not bpy.app.timers.is_registered(warmup._start_default)
    kerr_addon.register()  # background mode (pip bpy): nothing scheduled
    assert not bpy.app.timers.is_registered(warmup._start_default)
    kerr_addon.unregister()
