"""Kernels ready before the first bake, and never a silent wait while they compile.

The engine's Warp kernels are loaded once per device and process: from the compiled kernels
shipped in the extension (``kernels/_aot``, copied into the extension's kernel cache by
``kernels.aot.install``), else compiled by Warp — minutes on a GPU, tens of seconds on a CPU, once
per kernel cache. One :class:`Warmup` per device does this on a daemon thread, one precision at a
time (each precision's kernels are modules of their own: a float32 bake waits for float32 code
only), the precision first asked for first:

* when the add-on is enabled in the UI, a one-shot timer starts it for the default device (the
  first CUDA device, else the CPU), float32 first, so the cache is warm by the time the user
  clicks Bake;
* every bake waits for its precision (:func:`wait_ready`) before rendering; while it compiles, the bake says
  so (:attr:`kernels.aot.KernelStatus.message`) and Esc stops the waiting (the bake is cancelled;
  the compile goes on in the background and lands in the cache).

A compile cannot be interrupted inside Warp, so ``unregister`` only removes the pending timer;
a running warm-up thread ends on its own. In background mode (``blender -b``, the pip ``bpy``
module) nothing starts at enable time: the first bake loads the kernels and prints the message.
"""

from __future__ import annotations

import os
import threading

import bpy

from .engine import api, set_cache_env

POLL_S = 0.1  # how often a waiting bake looks at its cancel flag
ENABLE_DELAY_S = 2.0  # after enabling, let Blender finish drawing before importing Warp


class Warmup:
    """Install the shipped kernels and load the engine's modules on one device (a thread), the
    modules of ``first`` precision first, then the other's."""

    def __init__(self, device: str, first: str = "float32"):
        precisions = api().PRECISIONS
        self.device = device
        self.order = (first,) + tuple(p for p in precisions if p != first)
        self.status = None  # kernels.aot.KernelStatus, once the install step ran
        self.error: BaseException | None = None
        self.ready_for = {p: threading.Event() for p in precisions}  # set when that precision is done (or failed)
        self.ready = threading.Event()  # set when all is done (successfully or not)
        self.started = threading.Event()  # set when ``status`` is known
        self._thread = threading.Thread(target=self._run, name=f"kerr-warmup-{device}", daemon=True)

    def start(self) -> Warmup:
        self._thread.start()
        return self

    def compiling(self, precision: str) -> bool:
        return self.status is not None and self.status.needs_compile and not self.ready_for[precision].is_set()

    def _run(self) -> None:
        try:
            aot = api().aot
            self.status = aot.install(self.device, os.environ.get("KERR_AOT_DIR", aot.BUNDLE_DIR))
            self.started.set()
            if self.status.needs_compile:
                print(self.status.message(), flush=True)
            for precision in self.order:
                aot.load(self.device, precision=precision)
                self.ready_for[precision].set()
        except BaseException as exc:  # noqa: BLE001 - handed to the bake that waits, reported there
            self.error = exc
        finally:
            self.started.set()
            for event in self.ready_for.values():
                event.set()
            self.ready.set()


_lock = threading.Lock()
_warmups: dict[str, Warmup] = {}


def warmup(device: str, precision: str = "float32") -> Warmup:
    """The device's warm-up, started on first request (``device`` as the engine resolves it) with
    ``precision``'s modules first."""
    with _lock:
        w = _warmups.get(device)
        if w is None or (w.error is not None and w.ready.is_set()):  # a failed one is retried
            w = _warmups[device] = Warmup(device, precision).start()
        return w


def wait_ready(device: str, cancelled=lambda: False, on_compile=None, precision: str = "float32") -> bool:
    """Block until ``device``'s kernels of ``precision`` are loaded; False if ``cancelled()`` turned
    true first. ``on_compile(message)`` is called once if they have to be compiled. Re-raises a
    failure."""
    w = warmup(device, precision)
    told = False
    while not w.ready_for[precision].wait(POLL_S):
        if not told and w.compiling(precision):
            told = True
            if on_compile is not None:
                on_compile(w.status.message())
        if cancelled():
            return False
    if w.error is not None:
        raise w.error
    return True


def ready_for(settings, cancelled=lambda: False, on_compile=None) -> None:
    """Wait for the kernels of the device ``settings`` (a ``kernels.RenderSettings``) renders on;
    raises ``RenderCancelled`` if ``cancelled()`` turned true first. Every engine render of the
    add-on goes through here, so none launches a kernel before :func:`kernels.aot.install`."""
    k = api()
    v = k.resolve_variant(settings.device, settings.precision)
    if not wait_ready(v.device, cancelled, on_compile, v.precision):
        raise k.RenderCancelled("cancelled while the kernels compiled (they go on compiling)")


def default_device() -> str:
    return api().resolve_variant(None, "float32").device


def _start_default() -> None:
    """Timer callback (main thread): the extension's cache path, then the thread."""
    set_cache_env()
    threading.Thread(target=lambda: warmup(default_device()), name="kerr-warmup-start", daemon=True).start()
    return None  # one shot


def register(background: bool | None = None) -> None:
    background = bpy.app.background if background is None else background
    if not background and not bpy.app.timers.is_registered(_start_default):
        bpy.app.timers.register(_start_default, first_interval=ENABLE_DELAY_S)


def unregister() -> None:
    if bpy.app.timers.is_registered(_start_default):
        bpy.app.timers.unregister(_start_default)
