"""The first bake never waits silently: the warm-up says when kernels compile, Esc stops the
wait, and enabling the add-on in the UI schedules a background warm-up that unregister removes."""

from __future__ import annotations

import threading
import time

import bpy
import pytest

import kerr_addon
from kerr_addon import bridge, warmup


class FakeStatus:
    needs_compile = True

    def message(self):
        return "Kerr: compiling kernels for this CPU, once: 8 modules"


class FakeAot:
    """kernels.aot whose load blocks until released (a compile that takes as long as the test wants)."""

    BUNDLE_DIR = "/nonexistent"

    def __init__(self):
        self.release = threading.Event()

    def install(self, device, bundle_dir):
        return FakeStatus()

    def load(self, device):
        assert self.release.wait(30)


@pytest.fixture
def fake_aot(monkeypatch):
    fake = FakeAot()
    monkeypatch.setattr(bridge, "engine_aot", lambda: fake)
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


def test_bake_cancelled_while_compiling(fake_aot, hole_scene):
    from kerr_addon import bake

    job = bake.prepare(hole_scene, str(hole_scene.kerr.bake_folder) + "sky.exr")
    threading.Timer(0.3, job.cancel).start()
    job.run()
    assert isinstance(job.error, bridge.engine().RenderCancelled)
    assert job.compile_message.startswith("Kerr: compiling kernels")


def test_enable_schedules_the_warmup_and_disable_removes_it(fresh):
    warmup.register(background=False)
    assert bpy.app.timers.is_registered(warmup._start_default)
    warmup.unregister()
    assert not bpy.app.timers.is_registered(warmup._start_default)
    kerr_addon.register()  # background mode (pip bpy): nothing scheduled
    assert not bpy.app.timers.is_registered(warmup._start_default)
    kerr_addon.unregister()
