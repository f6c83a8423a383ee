"""Bakes off the main thread: one job protocol, one error path, one device fallback, Ctrl-C.

A :class:`Job` does its engine work in :meth:`Job.work` on a worker thread (no ``bpy`` there):
the main thread reads ``fraction``, ``done`` and :meth:`Job.line`, may :meth:`Job.cancel`, and
calls :meth:`Job.poll` on each timer tick (a job that evaluates frames on the main thread does
that there) and :meth:`Job.finish` once it is done, to show the result in Blender. The modal
operators (kerr_addon/operators.py) drive any job this way; :func:`run_sync` runs one to the end
where there is no window to return to (scripts, ``blender -b``: progress lines on stdout, Ctrl-C
cancels). Whatever the job, an exception ends up in ``error`` and is re-raised on the main thread
(:meth:`Job.raise_error`), and a CUDA failure the CPU can stand in for (``kernels.api.device_failure``)
runs the work again on the CPU, once, saying so (:meth:`Job.run`).

:class:`BakeJob` renders one image to its EXR (atomically, after a complete render: a cancelled
or failed bake leaves the previous image in place); :class:`CameraBake` is camera mode's two.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass, field

from . import bridge, warmup, world
from .engine import api

PROGRESS_S = 2.0  # background mode: seconds between progress lines
PARAMS_KEY = "bake_params"  # EXR header keys (kerr:*) beside the engine's content hash: the hashed parameters
MAPPING_KEY = "blender_mapping_euler"  # (says what changed when a bake is stale) and the world rotation it needs


STILL_TEXTURES = 2  # skies (texels and summed-area table) kept between still bakes
_still_textures = None


def still_session():
    """A fresh engine session for a still bake that shares one texture cache with the other
    stills (the sky's texels and summed-area table, ~100 MB for the built-in stars, built once:
    it took ~0.5 s that a cancel could not interrupt; camera mode's two bakes see the same sky)."""
    global _still_textures
    session = api().Session()
    if _still_textures is None:
        _still_textures = type(session.textures)(STILL_TEXTURES)
    session.textures = _still_textures
    return session


def drop_still_textures() -> None:
    """Let go of the still bakes' shared textures (the add-on unregistered, another file loaded)."""
    global _still_textures
    if _still_textures is not None:
        _still_textures.clear()
    _still_textures = None


def on_cuda(settings) -> bool:
    """The settings ask for CUDA (explicitly, or AUTO, which takes CUDA where there is one)."""
    return settings.device is None or str(settings.device).startswith("cuda")


def on_frame(frame: int, exc: BaseException) -> BaseException:
    """The same expected error, its message naming the frame (a keyframed value can be out of range
    on one frame only)."""
    message = bridge.describe_error(exc)
    return type(exc)(message if message.startswith(f"frame {frame}: ") else f"frame {frame}: {message}")


@dataclass(kw_only=True)
class Job:
    """One bake run off the main thread (module docstring). Subclasses give :meth:`work`, the
    settings the work runs with (:meth:`settings`, for the device fallback) and their lines."""

    fraction: float = 0.0
    error: BaseException | None = None
    done: bool = False
    compile_message: str | None = None  # set while the work waits for kernels to compile
    fallback: str | None = None  # why the work ran on the CPU instead of CUDA (None: it did not)
    _cancel: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None

    # -- what a job is ----------------------------------------------------------------------
    def work(self) -> None:
        raise NotImplementedError

    def settings(self):
        """The engine settings of the work (their device is the one the fallback replaces)."""
        raise NotImplementedError

    def use_device(self, device: str) -> None:
        """Run the rest of the work on ``device``."""
        raise NotImplementedError

    def line(self) -> str:
        """What the job has done, one line (the status bar, the operator's report)."""
        return f"{100 * self.fraction:.0f}%"

    def finish(self, bl_scene) -> None:
        """Main thread, after the work succeeded: show its result in Blender."""

    def poll(self) -> None:
        """Main thread, on each timer tick of a modal operator."""

    # -- cancelling and progress -------------------------------------------------------------
    def cancel(self) -> None:
        self._cancel.set()

    @property
    def cancelled(self) -> bool:
        return self._cancel.is_set()

    def progress(self, fraction: float) -> bool:
        """The engine's progress callback: False once cancelled (the engine stops)."""
        self.fraction = max(self.fraction, float(fraction))
        return not self.cancelled

    def check(self) -> None:
        if self.cancelled:
            raise api().RenderCancelled("bake cancelled")

    def wait_for_kernels(self, settings) -> None:
        """Wait for the kernels of ``settings``' device and precision (kerr_addon/warmup.py);
        Esc stops the wait (RenderCancelled)."""
        warmup.ready_for(settings, lambda: self.cancelled, self._compiling)

    def _compiling(self, message: str) -> None:
        self.compile_message = message

    # -- the thread, the error path and the fallback -----------------------------------------
    def start(self) -> None:
        self._thread = threading.Thread(target=self.run, name="kerr-bake", daemon=True)
        self._thread.start()

    def join(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)

    def run(self) -> None:
        """The work, with the one CUDA → CPU fallback; exceptions are kept in ``error`` for the
        main thread (:meth:`raise_error`)."""
        try:
            try:
                self.work()
            except BaseException as exc:  # noqa: BLE001 - a CUDA failure is retried on the CPU, the rest re-raised
                if not (on_cuda(self.settings()) and api().device_failure(exc)):
                    raise
                self.to_cpu(f"CUDA failed ({bridge.describe_error(exc)})")
                self.work()
        except BaseException as exc:  # noqa: BLE001 - handed to the main thread, re-raised or reported there
            self.error = exc
        finally:
            self.done = True

    def to_cpu(self, reason: str) -> None:
        """Bake on the CPU instead (the device is in no content hash: the same key, the same frame
        within the CPU/CUDA agreement of docs/RELIABILITY.md); says so on stderr."""
        self.use_device(api().FALLBACK_DEVICE)
        self.fraction = 0.0  # the work starts again (what is done is kept)
        self.fallback = f"{reason}: baking on the CPU"
        print(f"Kerr: {self.name()}: {self.fallback}", file=sys.stderr, flush=True)

    def check_device(self) -> None:
        """Before the work: a device that is not there (CUDA asked for, none found) is the CPU."""
        s = self.settings()
        _variant, why = api().fallback_variant(s.device, s.precision)
        if why is not None:
            self.to_cpu(why)

    def name(self) -> str:
        return "bake"

    def raise_error(self) -> None:
        if self.error is not None:
            raise self.error

    def sync(self, label: str) -> Job:
        """Run to the end here (:func:`run_sync`, progress lines under ``label``); a job done
        already (an up-to-date frame) is left as it is."""
        return self if self.done else run_sync(self, label)

    # -- background mode's lines -------------------------------------------------------------
    def begin_line(self) -> str | None:
        return None

    def progress_line(self, elapsed: float) -> str:
        return self.line()

    def end_line(self) -> str | None:
        return None

    def changed(self) -> object:
        """A value that changes where a progress line is due at once (default: never)."""
        return None


def run_sync(job: Job, label: str) -> Job:
    """Run ``job`` to its end on this thread's watch: in the UI in place; in background mode on a
    worker thread while this thread prints ``label``'s progress lines and, on the main thread,
    turns Ctrl-C into a cancel. Returns the job (its ``error`` kept, not raised)."""
    import bpy

    if not bpy.app.background:
        job.run()
        return job
    if (line := job.begin_line()) is not None:
        print(f"Kerr: {label}: {line}", flush=True)
    t0 = last = time.perf_counter()
    seen = job.changed()
    with sigint_cancels(job):
        job.start()
        while not job.done:
            job.join(0.1)
            now = time.perf_counter()
            if not job.done and (now - last >= PROGRESS_S or job.changed() != seen):
                last, seen = now, job.changed()
                print(f"Kerr: {label}: {job.progress_line(now - t0)}", flush=True)
        job.join()
    if (line := job.end_line()) is not None:
        print(f"Kerr: {label}: {line}", flush=True)
    return job


@contextlib.contextmanager
def sigint_cancels(job: Job):
    """While the block runs, Ctrl-C (SIGINT) cancels ``job`` instead of being ignored (Blender's
    background handler only flags its own render loop) or interrupting at a random point.
    A second Ctrl-C gives SIGINT back to the previous handler. Main thread only (else no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGINT)
    raw = _raw_sigint() if previous is None else None  # a handler installed outside Python (Blender's)

    def on_sigint(_signum, _frame):
        if job.cancelled:
            _restore_sigint(previous, raw)
            return
        print("Kerr: Ctrl-C: cancelling the bake (Ctrl-C again to interrupt)", flush=True)
        job.cancel()

    signal.signal(signal.SIGINT, on_sigint)
    try:
        yield
    finally:
        _restore_sigint(previous, raw)


def _libc():
    libc = ctypes.CDLL(None) if os.name == "posix" else ctypes.cdll.msvcrt
    libc.signal.restype = ctypes.c_void_p
    libc.signal.argtypes = (ctypes.c_int, ctypes.c_void_p)
    return libc


def _raw_sigint():
    """The C-level SIGINT handler (Blender installs one in background mode; Python cannot see it)."""
    try:
        libc = _libc()
    except (OSError, AttributeError):  # no C library to ask: the handler becomes the default one after the bake
        return None
    old = libc.signal(signal.SIGINT, None)  # SIG_DFL for an instant, to read the current handler
    libc.signal(signal.SIGINT, old)
    return old


def _restore_sigint(previous, raw) -> None:
    signal.signal(signal.SIGINT, previous if previous is not None else signal.SIG_DFL)
    if raw is not None:
        _libc().signal(signal.SIGINT, raw)


# ---------------------------------------------------------------------------------------------
# One image, and camera mode's two


@dataclass(kw_only=True)
class BakeJob(Job):
    """One bake: the engine's inputs (checked: bridge.check) and the EXR path."""

    inp: bridge.BakeInput
    path: str
    content_hash: str
    skipped: bool = False
    rays: int = 0  # geodesics traced (after the run)
    seconds: float = 0.0  # wall time of the engine render (after the run)
    session: object | None = None  # kernels.Session shared by the frames of a sequence (None: a fresh one)
    precision_choice: dict | None = None  # the engine's metadata["precision_choice"] (kernels/autoprecision.py)

    def settings(self):
        return self.inp.settings

    @property
    def what(self) -> str:
        """What the image is, in messages: "sky" (an equirectangular full sky) or "camera view"."""
        return "sky" if self.inp.settings.projection == "equirect" else "camera view"

    def use_device(self, device: str) -> None:
        if self.session is not None:
            self.session.clear()  # let go of what the failed device holds
        self.inp = self.inp.on_device(device)

    def name(self) -> str:
        return os.path.basename(self.path)

    def work(self) -> None:
        """Render and write the EXR."""
        k = api()
        settings, choice = self.inp.checked
        self.wait_for_kernels(settings)
        t0 = time.perf_counter()
        session = self.session if self.session is not None else still_session()
        result = k.render(self.inp.scene, settings, progress=self.progress, session=session, aovs=(), choice=choice)
        self.seconds = time.perf_counter() - t0
        self.rays = int(result.stats.get("rays_traced", settings.width * settings.height))
        self.precision_choice = result.metadata.get("precision_choice")
        metadata = {
            **{key: v for key, v in result.metadata.items() if key != "stats"},
            k.HASH_KEY: self.content_hash,
            PARAMS_KEY: self.inp.params,
            MAPPING_KEY: list(self.inp.placement.mapping_euler()),
        }
        k.write_exr(self.path, result.beauty, None, metadata)
        self.fraction = 1.0

    @property
    def jobs(self) -> tuple[BakeJob, ...]:
        return (self,)

    def begin_line(self) -> str:
        s = self.inp.settings
        return f"baking {s.width}x{s.height} ({s.method}, {s.precision}) to {self.path}"

    def progress_line(self, elapsed: float) -> str:
        s = self.inp.settings
        rate = f", {self.fraction * s.width * s.height / elapsed:.3g} px/s" if self.fraction > 0 and elapsed > 0 else ""
        return f"{100 * self.fraction:3.0f}% after {elapsed:.1f} s{rate}"

    def end_line(self) -> str | None:
        if self.error is None:
            rate = self.rays / self.seconds if self.seconds > 0 else float("nan")
            return f"100% in {self.seconds:.1f} s, {self.rays} rays ({rate:.3g} rays/s)"
        if isinstance(self.error, api().RenderCancelled):
            return f"cancelled, the previous {self.what} is kept"
        return None

    def line(self) -> str:
        s = self.inp.settings
        return f"baked {s.width}x{s.height} {self.what} to {self.path}"

    def finish(self, bl_scene) -> None:
        """A still: the world shows it."""
        world.apply_still(bl_scene, self)


@dataclass(kw_only=True)
class CameraBake(Job):
    """Camera mode's two bakes of one frame, one after the other with one progress: the camera's
    view (kerr_camera*.exr) and the small full sky (kerr_sky*.exr)."""

    camera: BakeJob
    sky: BakeJob

    @property
    def jobs(self) -> tuple[BakeJob, BakeJob]:
        return (self.camera, self.sky)

    @property
    def inp(self) -> bridge.BakeInput:
        return self.camera.inp

    @property
    def path(self) -> str:
        return self.camera.path

    def settings(self):
        return self.camera.inp.settings

    what = "camera view and sky"

    def use_device(self, device: str) -> None:
        for job in self.jobs:
            job.use_device(device)

    def name(self) -> str:
        return self.camera.name()

    def cancel(self) -> None:
        super().cancel()
        for job in self.jobs:
            job.cancel()

    def progress(self, fraction: float) -> bool:  # (not used: each bake reports its own)
        return not self.cancelled

    def work(self) -> None:
        for job in self.jobs:
            if not job.done:  # after a fallback, what is left
                job.work()
                job.done = True

    def sync(self, label: str) -> Job:
        """Each bake on its own (its lines, its fallback), the camera's view first."""
        for name, job in zip((f"{label} camera", f"{label} sky"), self.jobs):
            job.sync(name)
            if job.error is not None:
                self.error = job.error
                break
        self.fallback = next((j.fallback for j in self.jobs if j.fallback), None)
        self.done = True
        return self

    def poll(self) -> None:
        self.fraction = 0.5 * (self.camera.fraction + self.sky.fraction)
        self.compile_message = self.camera.compile_message or self.sky.compile_message

    @property
    def rays(self) -> int:
        return self.camera.rays + self.sky.rays

    @property
    def seconds(self) -> float:
        return self.camera.seconds + self.sky.seconds

    @property
    def skipped(self) -> bool:
        return self.camera.skipped and self.sky.skipped

    @property
    def precision_choice(self) -> dict | None:
        """The camera view's precision choice, or the sky's where only that one is not known to be safe."""
        choices = [j.precision_choice for j in self.jobs if j.precision_choice]
        return next((c for c in choices if not c.get("safe", True)), choices[0] if choices else None)

    @property
    def session(self):
        return self.camera.session

    @session.setter
    def session(self, value) -> None:
        for job in self.jobs:
            job.session = value

    def line(self) -> str:
        return f"{self.camera.line()} and {os.path.basename(self.sky.path)}"

    def finish(self, bl_scene) -> None:
        """A still: camera rays see the camera bake, every other ray the small full sky."""
        world.apply_camera_still(bl_scene, self)


__all__ = ["MAPPING_KEY", "PARAMS_KEY", "PROGRESS_S", "BakeJob", "CameraBake", "Job", "drop_still_textures", "on_cuda", "on_frame",
           "run_sync", "sigint_cancels", "still_session"]  # fmt: skip
