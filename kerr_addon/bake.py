"""Bakes of the scene's sky: its files, stills, sequences baked frame by frame, and whether the
world shows a current bake.

Three steps with a clear thread boundary: :func:`prepare_still` and :func:`prepare_sequence_frame`
read Blender data (main thread) into jobs, whose work only calls the engine and writes the EXR
(any thread, no ``bpy``: kerr_addon/jobs.py), and ``Job.finish`` points the world at the result
(main thread, kerr_addon/world.py). Operators, the render handler and the demo all go through
here.

Every EXR carries the content hash of what it was baked from (the engine's ``HASH_KEY``) and the
world rotation it needs; :func:`bake_status` compares both with the scene at a frame, for the
panel and for the render handler (a stale sky is re-baked or refused, never rendered silently).
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import tempfile
from dataclasses import dataclass, field

import bpy

from . import bridge, world
from .engine import api
from .jobs import PARAMS_KEY, BakeJob, CameraBake, Job, on_cuda, on_frame

STILL_NAME = "kerr_sky.exr"
CAMERA_NAME = "kerr_camera.exr"  # camera mode: the camera's view (the small full sky is STILL_NAME)
ROTATION_TOL = 1e-5  # largest |ΔR| entry of the world rotation still counted as the same


def bake_folder(bl_scene) -> str:
    """Absolute bake folder ('//' is the .blend file's folder; an unsaved file raises PathError)."""
    return bridge.resolve_path(bl_scene.kerr.bake_folder or "//kerr_bake/", "Bake Folder")


def check_writable(folder: str) -> None:
    """Create the folder and write a probe file in it: an unusable bake folder fails before tracing."""
    try:
        os.makedirs(folder, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".kerr-probe-"):
            pass  # created and removed: the folder takes new files
    except OSError as exc:
        raise bridge.PathError(f"cannot write to the bake folder {folder}: {exc.strerror or exc}") from exc


def sweep_temporaries(folder: str) -> list[str]:
    """Remove the half-written files of bakes that were killed while writing (no partial file
    anywhere after a resume); files another live process is writing are kept."""
    removed = []
    for path in api().stale_temporaries(folder):
        with contextlib.suppress(OSError):
            os.remove(path)
            removed.append(path)
    if removed:
        print(f"Kerr: removed {len(removed)} partial file(s) of an interrupted bake in {folder}", file=sys.stderr, flush=True)
    return removed


def sequence_path(bl_scene, frame: int, layer: str = "sky") -> str:
    """A frame's file of a sequence: the (full or, in camera mode, small) sky, or the camera bake."""
    return os.path.join(bake_folder(bl_scene), api().frame_file(layer, frame))


_headers: dict[tuple[str, int, int], dict | None] = {}  # (path, size, mtime_ns): the panel asks on every redraw
MAX_HEADERS = 4096  # cached headers kept (oldest dropped): a long session of re-bakes stays bounded


def baked_header(path: str) -> dict | None:
    """The ``kerr:*`` header of an existing bake, or None (missing or unreadable file)."""
    try:
        st = os.stat(path)
    except OSError:  # no such file: not baked
        return None
    key = (path, st.st_size, st.st_mtime_ns)
    if key not in _headers:
        try:
            _headers[key] = api().read_exr_header(path)
        except OSError:  # unreadable (truncated, foreign) file: treated as no bake, re-baked or reported stale
            _headers[key] = None
        while len(_headers) > MAX_HEADERS:
            del _headers[next(iter(_headers))]
    return _headers[key]


def baked_hash(path: str) -> str | None:
    """The parameter hash in an existing bake's header, or None (missing or unreadable file)."""
    header = baked_header(path)
    return None if header is None else header.get(api().HASH_KEY)


def is_current(path: str, content_hash: str) -> bool:
    """The EXR at ``path`` was baked exactly (not made from stored grids: no sequence entry) from
    these parameters."""
    header = baked_header(path)
    return header is not None and header.get(api().HASH_KEY) == content_hash and api().SEQUENCE_KEY not in header


def frame_is_current(job: BakeJob | CameraBake) -> bool:
    """Every image of a job is current."""
    return all(is_current(j.path, j.content_hash) for j in job.jobs)


def run_frame(job: BakeJob | CameraBake, frame: int, skip_if_current: bool = False, label: str | None = None):
    """Run the bakes of one frame here (``Job.sync``: a line each in background mode); with
    ``skip_if_current`` an up-to-date EXR is kept as it is. An expected error names the frame;
    a cancel raises RenderCancelled (the previous EXR is kept)."""
    if skip_if_current:
        for one in job.jobs:
            if is_current(one.path, one.content_hash):
                one.skipped = one.done = True
    job.sync(label or f"frame {frame}")
    if job.error is not None:
        raise on_frame(frame, job.error) if isinstance(job.error, bridge.expected_errors()) else job.error
    return job


def new_session():
    """A fresh engine session (device set-up kept between the frames of one sequence)."""
    return api().Session()


# ---------------------------------------------------------------------------------------------
# Jobs of a frame


def prepare(bl_scene, path: str, depsgraph=None, target: str = "sky") -> BakeJob:
    """Read the scene (main thread) into a job baking to ``path``; raises expected errors early:
    bad values, a bake too large for the device's free memory, an unwritable bake folder.
    ``target``: bridge.bake_input's ("full": the full sky at Bake Width × Height)."""
    return _checked([_job(bl_scene, depsgraph, target, path)], os.path.dirname(path))[0]


def _job(bl_scene, depsgraph, target: str, path: str) -> BakeJob:
    inp = bridge.bake_input(bl_scene, depsgraph, target=target)
    bridge.check(inp)
    return BakeJob(inp=inp, path=path, content_hash=inp.content_hash())


def _checked(jobs: list[BakeJob], folder: str) -> list[BakeJob]:
    """The jobs on a device there is (CUDA asked for, none found: the CPU), each fitting in its
    device's free memory, the bake folder writable."""
    for job in jobs:
        job.check_device()
        bridge.check_memory(job.inp)
    check_writable(folder)
    return jobs


def prepare_still(bl_scene, depsgraph=None) -> BakeJob | CameraBake:
    """The current frame's still bake: a :class:`CameraBake` in camera mode (where the camera
    allows: bridge.bake_targets), else the full sky at Bake Width × Height to
    <bake folder>/kerr_sky.exr (the size rule of a sequence's frames: :func:`_prepare_bake`)."""
    folder = bake_folder(bl_scene)
    return _prepare_bake(bl_scene, bl_scene.frame_current, depsgraph, os.path.join(folder, CAMERA_NAME),
                         os.path.join(folder, STILL_NAME))  # fmt: skip


def prepare_sequence_frame(bl_scene, frame: int, depsgraph=None) -> BakeJob | CameraBake:
    """One frame of a sequence baked exactly: in camera mode (where the camera allows) its camera
    bake kerr_camera_####.exr and its small full sky kerr_sky_####.exr, else the full sky at
    Bake Width × Height to kerr_sky_####.exr."""
    return _prepare_bake(bl_scene, frame, depsgraph, sequence_path(bl_scene, frame, "camera"), sequence_path(bl_scene, frame))


def _prepare_bake(bl_scene, frame, depsgraph, camera_path: str, sky_path: str) -> BakeJob | CameraBake:
    """The bakes of a frame, by one rule for stills and sequences (bridge.bake_input's targets):
    a camera bake and the small full sky (Sky Width × Height), or, where the full sky is the
    only image (Full Sky mode, or a camera that needs it), the full sky at Bake Width × Height."""
    try:
        if bridge.bake_targets(bl_scene, depsgraph) == ("sky",):
            return _checked([_job(bl_scene, depsgraph, "full", sky_path)], os.path.dirname(sky_path))[0]
        cam, sky = _checked([_job(bl_scene, depsgraph, t, p) for t, p in (("camera", camera_path), ("sky", sky_path))],
                            os.path.dirname(sky_path))  # fmt: skip
    except bridge.expected_errors() as exc:
        raise on_frame(frame, exc) from exc
    return CameraBake(camera=cam, sky=sky)


def bake_still(bl_scene, depsgraph=None) -> BakeJob | CameraBake:
    """Bake the current frame (camera mode: the camera's view and the small full sky; else the
    full sky to <bake folder>/kerr_sky.exr) and show it in the world."""
    job = run_frame(prepare_still(bl_scene, depsgraph), bl_scene.frame_current)
    job.finish(bl_scene)
    return job


def bake_frame_of_sequence(bl_scene, frame: int, depsgraph=None, key: bool = True, label: str | None = None, session=None,
                           fallback: str | None = None) -> BakeJob | CameraBake:  # fmt: skip
    """Bake one frame of the sequence (skipped when its EXR already has the same parameters).
    ``session``: the engine session of the whole sequence (textures and buffers stay set up);
    ``fallback``: CUDA failed on an earlier frame, this one goes to the CPU at once (the reason)."""
    job = prepare_sequence_frame(bl_scene, frame, depsgraph)
    job.session = session
    if fallback is not None and on_cuda(job.settings()):
        job.to_cpu(fallback)
    run_frame(job, frame, skip_if_current=True, label=label)
    if key:
        world.key_rotation(bl_scene, job, frame)
    return job


# ---------------------------------------------------------------------------------------------
# A sequence, frame by frame


@dataclass(kw_only=True)
class ExactSequence(Job):
    """Bake Animation frame by frame (Sequence "Every Frame", or the per-pixel method): each
    frame's inputs evaluated through the depsgraph on the main thread, its bake run by a job,
    every frame with one engine session (set up once: a fresh set-up per frame on a new worker
    thread grew the process by ~10 MiB a frame through malloc arenas, and cost time); frames
    baked with the same parameters are kept, so an interrupted bake resumes.

    Modal (kerr_addon/operators.py): :meth:`start`, then :meth:`poll` on each timer tick starts
    the next frame's bake on a worker thread. Synchronous: :meth:`run` (background mode: a line
    per frame, Ctrl-C cancels). ``on_frame_done(fraction)`` returning False cancels."""

    scene: object
    frame_start: int
    frame_end: int
    on_frame_done: object = None
    jobs: list = field(default_factory=list)  # every frame's job, in order
    precision_choice: dict | None = None  # the first frame's choice, or the first one not known to be safe
    current: Job | None = None
    index: int = 0
    session: object = None
    _original: int | None = None

    @property
    def frames(self) -> range:
        return range(self.frame_start, self.frame_end + 1)

    @property
    def baked(self) -> int:
        return sum(not j.skipped for j in self.jobs)

    def line(self) -> str:
        return f"{self.baked} baked, {len(self.jobs) - self.baked} already up to date"

    def cancel(self) -> None:
        super().cancel()
        if self.current is not None:
            self.current.cancel()  # the frame in flight stops; finished frames are kept

    def _begin(self) -> None:
        if self.frame_end < self.frame_start:
            raise bridge.PlacementError(f"empty frame range {self.frame_start}..{self.frame_end}")
        sweep_temporaries(bake_folder(self.scene))  # an unusable folder fails before the first frame
        self._original = self.scene.frame_current
        self.session = new_session()

    def _next(self) -> BakeJob | CameraBake:
        """Main thread: the next frame's job, its inputs evaluated at that frame."""
        frame = self.frames[self.index]
        self.scene.frame_set(frame)
        job = prepare_sequence_frame(self.scene, frame, bridge.evaluated_depsgraph())
        job.session = self.session
        if self.fallback is not None and on_cuda(job.settings()):
            job.to_cpu(self.fallback)  # after CUDA failed once, the rest of the sequence is baked on the CPU
        return job

    def _record(self, job: BakeJob | CameraBake) -> None:
        frame = self.frames[self.index]
        world.key_rotation(self.scene, job, frame)
        if job.fallback is not None and self.fallback is None:
            self.fallback = f"{job.fallback.split(': baking')[0]} on frame {frame}"
        c = job.precision_choice
        if c and (self.precision_choice is None or (self.precision_choice.get("safe", True) and not c.get("safe", True))):
            self.precision_choice = c
        job.session = None  # the list handed back does not keep the session's buffers alive
        self.jobs.append(job)
        self.index += 1
        self.fraction = self.index / len(self.frames)
        if self.on_frame_done is not None and self.on_frame_done(self.fraction) is False:
            self.cancel()

    def _end(self, error: BaseException | None = None) -> None:
        if self.session is not None:
            self.session.clear()  # the device memory goes with the bake
            self.session = None
        if self._original is not None:
            self.scene.frame_set(self._original)
        self.error, self.done = error, True

    def start(self) -> None:
        try:
            self._begin()
        except BaseException as exc:  # noqa: BLE001 - the one error path: reported by the operator
            self._end(exc)

    def poll(self) -> None:
        if self.done:
            return
        try:
            job = self.current
            if job is not None:
                job.poll()
                self.compile_message = job.compile_message
                if not job.done:
                    self.fraction = (self.index + job.fraction) / len(self.frames)
                    return
                self.current = None
                if job.error is not None:
                    raise on_frame(self.frames[self.index], job.error) if isinstance(job.error, bridge.expected_errors()) else job.error
                self._record(job)
            self.check()
            if self.index >= len(self.frames):
                self._end()
                return
            job = self._next()
            if frame_is_current(job):
                for one in job.jobs:
                    one.skipped = one.done = True
                self._record(job)
            else:
                self.current = job
                job.start()
        except BaseException as exc:  # noqa: BLE001 - the one error path: reported by the operator
            self._end(exc)

    def run(self) -> None:
        try:
            self._begin()
            for n, frame in enumerate(self.frames):
                self.check()
                label = f"frame {frame} ({n + 1}/{len(self.frames)})"
                job = self._next()
                run_frame(job, frame, skip_if_current=True, label=label)
                if job.skipped and bpy.app.background:
                    print(f"Kerr: {label}: up to date, kept {job.path}", flush=True)
                self._record(job)
            self.check()
        except BaseException as exc:  # noqa: BLE001 - re-raised on the main thread (raise_error)
            self._end(exc)
            return
        self._end()

    def sync(self, label: str) -> Job:
        self.run()  # each frame's inputs are evaluated here, on the main thread
        return self

    def finish(self, bl_scene) -> None:
        camera = next((j.camera.inp.settings for j in self.jobs if isinstance(j, CameraBake)), None)
        world.apply_sequence(bl_scene, bake_folder(bl_scene), self.frame_start, self.frame_end, camera)


def bake_sequence(bl_scene, frame_start: int, frame_end: int, progress=None) -> list[BakeJob | CameraBake]:
    """Bake every frame of [frame_start, frame_end] (resuming: up-to-date frames are skipped) and
    show the sequence in the world; ``progress(fraction)`` after each frame, False cancels."""
    job = ExactSequence(scene=bl_scene, frame_start=frame_start, frame_end=frame_end, on_frame_done=progress)
    job.run()
    job.raise_error()
    job.finish(bl_scene)
    return job.jobs


# ---------------------------------------------------------------------------------------------
# Is the world's sky the one the scene needs?


@dataclass
class BakeStatus:
    current: bool
    message: str  # one line, for the panel and the render error
    path: str | None = None  # the EXR the world shows at that frame


def _json(value):
    return json.loads(json.dumps(value, sort_keys=True, default=str))  # as stored in the EXR header


def bake_status(bl_scene, frame: int, depsgraph=None, eyes: bool = True) -> BakeStatus:
    """Compare the bake the world shows at ``frame`` with the scene at that frame (``depsgraph``:
    evaluated for that frame; None: the scene as it is): content hash and world rotation; in
    camera mode also the camera bake camera rays see; with ``eyes`` and the scene's stereo on, the
    stereo eyes too (a stereo render of mono bakes is not up to date)."""
    camera = world.world_shows_camera(bl_scene)
    if not camera and bridge.orthographic_camera(bl_scene, depsgraph):
        return BakeStatus(False, f"frame {frame}: camera {bl_scene.camera.name!r} is orthographic: its parallel rays would all see "
                                 "one direction of a full-sky bake (one flat colour); set Bake Mode to Camera and bake")  # fmt: skip
    sky_target = "sky" if camera else "full"  # the small sky beside a camera bake, else the full sky
    status = _image_status(bl_scene, frame, depsgraph, world.NODE_ENV, sky_target)
    if status.current and camera:
        cam = _image_status(bl_scene, frame, depsgraph, world.NODE_CAMERA_IMAGE, "camera")
        if not cam.current:
            return cam
    if status.current and eyes:
        from . import stereo  # (stereo.py builds on this module)

        seen = stereo.eyes_status(bl_scene, frame, depsgraph)
        if seen is not None:
            return BakeStatus(seen[0], seen[1], status.path)
    return status


def _image_status(bl_scene, frame: int, depsgraph, node: str, target: str) -> BakeStatus:
    what_image = "camera view" if target == "camera" else "sky"  # a camera bake is no sky (messages, the panel)
    path = world.world_bake_path(bl_scene, frame, node)
    if path is None:
        return BakeStatus(False, "not baked yet: Bake Sky, Bake Animation, or turn on Bake on Render")
    header = baked_header(path)
    if header is None:
        return BakeStatus(False, f"frame {frame}: no baked {what_image} at {path}", path)
    try:
        inp = bridge.bake_input(bl_scene, depsgraph, target=target)
    except bridge.expected_errors() as exc:
        return BakeStatus(False, f"frame {frame}: {bridge.describe_error(exc)}", path)
    if header.get(api().HASH_KEY) != inp.content_hash():
        baked, now = header.get(PARAMS_KEY) or {}, _json(inp.params)
        changed = sorted(key for key in now if baked.get(key) != now[key]) if isinstance(baked, dict) else []
        what = ", ".join(changed) if changed else "the bake's parameters"
        return BakeStatus(False, f"frame {frame}: the baked {what_image} is out of date ({what} changed since the bake)", path)
    rotation = world.world_rotation_at(bl_scene, frame)
    need = inp.placement.mapping_rotation()
    if rotation is None or max(abs(rotation[i][j] - need[i][j]) for i in range(3) for j in range(3)) > ROTATION_TOL:
        return BakeStatus(False, f"frame {frame}: the world's sky rotation is out of date (the black hole or the "
                                 "camera moved since the bake)", path)  # fmt: skip
    return BakeStatus(True, f"frame {frame}: up to date", path)
