"""Tracing batches of rays on the device: the kernel's structs, ``trace_kernel``, :class:`Tracer`.

``trace_kernel(looks, params, offset, rays)`` traces one ray per thread (kernels/geodesic.py) with
the scene's :data:`TraceParams` and writes one :data:`RayRecord` per ray. Both structs exist per
precision (:class:`~kernels.variant.PrecisionStruct`); the adaptive grid stores the same records
at its lattice points, so a new per-ray output is one field here and one line in the kernel.
"""

from __future__ import annotations

import math
import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import warp as wp

from .geodesic import DISK, ESCAPED, end_record, hamiltonian_rel, trace_ray
from .resolved import Resolved
from .variant import MODULE_OPTIONS, ScalarTypes, Variant, init_warp, precision_kernel, precision_struct

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)


class RenderCancelled(RuntimeError):
    """The progress callback asked to stop."""


@precision_struct
def TraceParams(t: ScalarTypes):
    class TraceParams:
        """Everything a ray needs besides its look direction (radii in units of M)."""

        a: t.scalar  # spin
        r_cam: t.scalar  # camera position (Boyer–Lindquist)
        th_cam: t.scalar
        ph_cam: t.scalar
        r_in: t.scalar  # disk radii (r_out < r_in: no disk)
        r_out: t.scalar
        tol: t.scalar  # per-step error bound
        r_stop: t.scalar  # horizon: the ray ends inside r_stop
        r_esc: t.scalar  # escape: the ray ends beyond r_esc
        h_min: t.scalar  # smallest step
        sin2_floor: t.scalar  # floor of sin²θ in b/sin²θ
        max_steps: int
        through: int  # ≠ 0: a see-through disk, the ray goes on past its first hit
        south: int  # ≠ 0: the camera is south of the equator, th_cam = π − θ: rays traced mirrored (store_ray)

    return TraceParams


@precision_struct
def RayRecord(t: ScalarTypes):
    class RayRecord:
        """The result of one ray (undefined values are 0; ``fate`` disambiguates)."""

        fate: wp.int32  # kernels.enums.Fate
        steps: wp.int32  # accepted integration steps
        sky: t.vec2  # (θ∞, φ∞ ∈ [0, 2π)) if escaped
        hit: t.vec4  # (r, φ ∈ [0, 2π), p_r, p_θ) at the disk
        consts: t.vec2  # (b, q)
        length: t.scalar  # affine parameter travelled (E = 1)
        ham: t.scalar  # relative |H| at the end
        final: t.vec5  # end state (r, θ, φ, p_r, p_θ)
        # Behind a see-through disk: what the ray meets after its first disk hit; for every other
        # ray (and every ray of an opaque disk) the same as fate, sky, hit.
        behind_fate: wp.int32
        behind_sky: t.vec2
        behind_hit: t.vec4

    return RayRecord


RECORD_FIELDS = ("fate", "steps", "sky", "hit", "consts", "length", "ham", "final")
BEHIND_FIELDS = ("behind_fate", "behind_sky", "behind_hit")


@wp.func
def mirrored_end(fate: int, sky: Any, hit: Any, y: Any):
    """A ray's sky, disk hit and end state seen through the equatorial mirror θ → π − θ,
    p_θ → −p_θ (the Kerr metric and the disk are symmetric under it)."""
    pi = type(y[0])(wp.pi)
    if fate == ESCAPED:
        sky = wp.vector(pi - sky[0], sky[1])
    if fate == DISK:
        hit = wp.vector(hit[0], hit[1], hit[2], -hit[3])
    return sky, hit, wp.vector(y[0], pi - y[1], y[2], y[3], -y[4])


@wp.func
def store_ray(look: Any, params: Any, i: int, rays: wp.array(dtype=Any)):
    """Trace one ray along ``look`` (fwd, right, up) with ``params`` and write ``rays[i]``.

    A camera south of the equator (``params.south``) is traced as its mirror image in the north
    (θ → π − θ, up → −up) and the results mirrored back: float32 resolves θ next to 0 to 1e-45 but
    next to π only to one ulp of π (2.4e-7 rad), and rays that turn close to the south axis lost
    accuracy (sky errors to 4.5e-3 rad) and stalled for up to 10⁴ steps (tests/kernels/test_pole_rays.py)."""
    a = params.a
    look_t = look
    if params.south != 0:
        look_t = wp.vector(look[0], look[1], -look[2])
    fate, steps, y, b, q, sigma, y_hit, fate2, y2 = trace_ray(look_t, params)
    sky, hit = end_record(fate, y, y_hit, a, b)
    ham = hamiltonian_rel(y, a, b, q, params.sin2_floor)
    sky2, hit2 = sky, hit
    if params.through != 0:
        sky2, hit2 = end_record(fate2, y2, y2, a, b)
    if params.south != 0:
        sky, hit, y = mirrored_end(fate, sky, hit, y)
        sky2, hit2, y2 = mirrored_end(fate2, sky2, hit2, y2)
    rays[i].fate = fate
    rays[i].steps = steps
    rays[i].sky = sky
    rays[i].hit = hit
    rays[i].consts = wp.vector(b, q)
    rays[i].length = sigma
    rays[i].ham = ham
    rays[i].final = y
    if params.through != 0:
        rays[i].behind_fate = fate2
        rays[i].behind_sky = sky2
        rays[i].behind_hit = hit2
    else:
        rays[i].behind_fate = fate
        rays[i].behind_sky = sky
        rays[i].behind_hit = hit


@precision_kernel(lambda t: {"looks": wp.array(dtype=t.vec3), "params": TraceParams[t.name], "rays": wp.array(dtype=RayRecord[t.name])})
def trace_kernel(looks: wp.array(dtype=Any), params: Any, offset: int, rays: wp.array(dtype=Any)):
    """Ray ``offset + tid`` along ``looks[i]`` (fwd, right, up) into ``rays[i]``."""
    i = wp.tid() + offset
    store_ray(looks[i], params, i, rays)


@precision_kernel(lambda t: {"looks": wp.array(dtype=t.vec3), "params": wp.array(dtype=TraceParams[t.name]), "rays": wp.array(dtype=RayRecord[t.name])}, grid_stride=True)
def trace_count_kernel(
    looks: wp.array(dtype=Any), params: wp.array(dtype=Any), count: wp.array(dtype=wp.int32), rays: wp.array(dtype=Any)
):  # fmt: skip
    """As :func:`trace_kernel` from offset 0 for the first ``count[0]`` looks: a count made on the
    device, so that the grid's build launches its levels without reading their sizes back. The
    parameters are ``params[0]``, on the device too, so that a captured build (CUDA graph)
    replays for another camera. Compiled with a grid-stride loop: a launch over many candidates
    may cap its blocks (:meth:`Tracer.trace_counted`)."""
    i = wp.tid()
    if i >= count[0]:
        return
    store_ray(looks[i], params[0], i, rays)


@precision_kernel(lambda t: {"looks": wp.array(dtype=t.vec3), "origins": wp.array(dtype=t.vec3), "params": TraceParams[t.name], "rays": wp.array(dtype=RayRecord[t.name])})
def trace_origins_kernel(
    looks: wp.array(dtype=Any), origins: wp.array(dtype=Any), params: Any, offset: int, rays: wp.array(dtype=Any)
):
    """As :func:`trace_kernel`, each ray from its own ZAMO camera at ``origins[i]`` = (r, θ, φ)
    (kernels/stereo.py: ODS eyes); ``looks[i]`` are in that camera's frame. The scene's stop and
    escape radii stay those of ``params`` (resolved for the mono camera)."""
    i = wp.tid() + offset
    p = params
    o = origins[i]
    p.r_cam = o[0]
    p.th_cam = o[1]
    p.south = 0
    if o[1] > type(o[1])(0.5) * type(o[1])(wp.pi):
        p.th_cam = type(o[1])(wp.pi) - o[1]
        p.south = 1
    p.ph_cam = o[2]
    store_ray(looks[i], p, i, rays)


@dataclass
class RayBatch:
    """Per-ray results on the device: ``rays`` holds at least ``n`` :data:`RayRecord` s."""

    n: int
    rays: wp.array
    through: bool = False

    @classmethod
    def allocate(cls, n: int, variant: Variant, through: bool = False) -> RayBatch:
        return cls(n=n, rays=wp.empty(n, dtype=variant.struct(RayRecord), device=variant.device), through=bool(through))

    def numpy(self) -> dict[str, np.ndarray]:
        """Host copies of the records' fields (the behind fields only ``through``)."""
        rec = self.rays.numpy()[: self.n]
        keys = RECORD_FIELDS + (BEHIND_FIELDS if self.through else ())
        return {k: np.ascontiguousarray(rec[k]) for k in keys}


class Tracer:
    """Traces rays of one resolved scene from its camera (kernels/resolved.py)."""

    def __init__(self, resolved: Resolved):
        init_warp()
        self.resolved = resolved
        self.variant = resolved.variant
        self.through = resolved.through
        self.params = self._params()

    def _params(self):
        res = self.resolved
        v = self.variant
        T = v.scalar
        c = res.scene.camera
        p = v.struct(TraceParams)()
        south = c.theta > 0.5 * math.pi  # traced as its northern mirror image (store_ray)
        p.a, p.r_cam, p.th_cam, p.ph_cam = T(res.spin), T(c.r), T(math.pi - c.theta if south else c.theta), T(c.phi)
        p.south = int(south)
        p.r_in, p.r_out, p.tol = T(res.r_in), T(res.r_out), T(res.tolerance)
        p.r_stop, p.r_esc = T(res.r_stop), T(res.r_escape)
        p.h_min, p.sin2_floor = T(v.constants.h_min), T(v.constants.sin2_floor)
        p.max_steps = res.max_steps
        p.through = int(self.through)
        return p

    def trace(
        self,
        looks: wp.array,
        progress: Callable[[float], bool] | None = None,
        chunk: int | None = None,
        out: RayBatch | None = None,
        origins: wp.array | None = None,
    ) -> RayBatch:
        """Trace every look direction in ``looks`` (device array of vec3, (fwd, right, up)).

        ``out``: a preallocated batch (``RayBatch.allocate`` with at least as many rays, on this
        tracer's variant and with its ``through``) whose first n = len(looks) entries are written
        and which is returned, so that repeated calls allocate nothing; None: a new batch of n.
        ``origins``: per-ray camera positions (vec3 (r, θ, φ), as many as ``looks``; each ray in
        its own ZAMO frame, :func:`trace_origins_kernel`); None: every ray from the scene's camera.
        Raises ValueError if ``out`` is too small or its ``through`` differs.
        """
        n = looks.shape[0]
        if origins is not None and origins.shape[0] != n:
            raise ValueError(f"{origins.shape[0]} ray origins for {n} look directions")
        if out is None:
            out = RayBatch.allocate(n, self.variant, through=self.through)
        elif out.n < n or out.through != self.through:
            raise ValueError(
                f"out holds {out.n} rays (through={out.through}); tracing needs {n} (through={self.through})"
            )
        dev = self.variant.device
        cpu = not self.variant.is_cuda

        def launch_range(start: int, count: int) -> None:
            if origins is None:
                trace_kernel.launch(self.variant, count, [looks, self.params, start, out.rays])
            else:
                trace_origins_kernel.launch(self.variant, count, [looks, origins, self.params, start, out.rays])

        if cpu and chunk is None:  # chunks timed to CPU_CHUNK_S: a cancel acts within about that, whatever a ray costs
            if n > 0:
                run_timed_chunks(n, launch_range, progress)
            wp.synchronize_device(dev)
            return out
        if chunk is None:
            chunk = n if progress is None else max(1 << 20, n // 16)
        starts = list(range(0, n, chunk))

        def launch(start: int) -> None:
            launch_range(start, min(chunk, n - start))

        if cpu and len(starts) > 1:
            run_on_cores(starts, launch, progress)
        else:
            for k, s in enumerate(starts):
                launch(s)
                if progress is not None:
                    wp.synchronize_device(dev)
                    if progress((k + 1) / len(starts)) is False:
                        raise RenderCancelled("render cancelled")
        wp.synchronize_device(dev)
        return out

    def trace_counted(self, looks: wp.array, count: wp.array, out: RayBatch, params: wp.array, max_blocks: int = 0) -> RayBatch:
        """Trace the first ``count[0]`` of ``looks`` (a device count, not read back) into ``out``
        (as many rays as ``looks``), asynchronously: one launch over every look, the surplus
        threads return at once. Nothing waits for the device. ``params``: a one-element device array holding
        :attr:`params` (not passed by value, so that a captured launch reads the current camera).
        ``max_blocks`` > 0 (CUDA): the launch's blocks capped, each thread looping over looks
        (:meth:`~kernels.variant.PrecisionKernel.launch`), so that a launch over many candidates
        of which few are counted does not schedule a block for each 256 of them."""
        if out.n < looks.shape[0] or out.through != self.through:
            raise ValueError(f"out holds {out.n} rays (through={out.through}); {looks.shape[0]} looks (through={self.through})")
        trace_count_kernel.launch(self.variant, looks.shape[0], [looks, params, count, out.rays], max_blocks=max_blocks)
        return out


def run_on_cores(starts: list[int], launch: Callable[[int], None], progress: Callable[[float], bool] | None = None) -> None:
    """``launch(start)`` for every start, one thread per core (Warp's CPU kernels run on the
    calling thread and release the GIL); ``progress`` is told the fraction done after each, in
    order, and False cancels the rest (RenderCancelled)."""
    with ThreadPoolExecutor(max_workers=max(1, min(len(starts), cpu_count()))) as pool:
        futures = [pool.submit(launch, s) for s in starts]
        for k, f in enumerate(futures):
            f.result()
            if progress is not None and progress((k + 1) / len(starts)) is False:
                for g in futures:
                    g.cancel()
                raise RenderCancelled("render cancelled")


CPU_CHUNK_S = 0.15  # seconds a CPU chunk of rays is sized to take (one chunk per core is in flight when a cancel comes)
CPU_FIRST_CHUNK = 512  # rays of each core's first chunk, before any rate is known
CPU_CHUNK_RANGE = (64, 1 << 17)  # rays a timed chunk may hold


def run_timed_chunks(n: int, launch: Callable[[int, int], None], progress: Callable[[float], bool] | None = None,
                     target_s: float = CPU_CHUNK_S, stats: dict | None = None) -> None:  # fmt: skip
    """``launch(start, count)`` over [0, n), one thread per core, in chunks sized from the rays per
    second each core has measured so far so that a chunk takes about ``target_s`` (the first
    ``CPU_FIRST_CHUNK`` rays; float64 at tolerance 1e-12 traces ~2000 rays/s a core, float32 on the
    grid 50× more, so no fixed chunk serves both), and at most :func:`cpu_chunk` (every core gets
    several). ``progress`` is told the fraction done (from
    this thread, every ~50 ms and at the end); False cancels: the chunks in flight finish (about
    ``target_s``) and RenderCancelled is raised. ``stats`` (optional) gets the chunks' sizes and
    seconds. The rays do not depend on the chunking (each ray is traced on its own)."""
    lock = threading.Lock()
    state = {"next": 0, "done": 0, "rate": None, "stop": False, "error": None}
    lo, hi = CPU_CHUNK_RANGE
    spread = cpu_chunk(n)  # a few chunks a core at least, so that slow rays on one core do not hold up the rest

    def take() -> tuple[int, int] | None:
        with lock:
            if state["stop"] or state["next"] >= n:
                return None
            rate = state["rate"]
            size = min(spread, CPU_FIRST_CHUNK if rate is None else int(min(hi, max(lo, rate * target_s))))
            start = state["next"]
            count = min(size, n - start)
            state["next"] += count
            return start, count

    def work() -> None:
        try:
            while (job := take()) is not None:
                t0 = time.perf_counter()
                launch(*job)
                dt = time.perf_counter() - t0
                with lock:
                    state["done"] += job[1]
                    rate = job[1] / max(dt, 1e-6)  # one core's rays per second, this chunk
                    state["rate"] = rate if state["rate"] is None else 0.5 * (state["rate"] + rate)
                    if stats is not None:
                        stats.setdefault("chunks", []).append((job[1], dt))
        except BaseException as exc:  # noqa: BLE001 - re-raised on the calling thread
            with lock:
                state["error"], state["stop"] = exc, True

    threads = [threading.Thread(target=work, name="kerr-trace", daemon=True) for _ in range(max(1, min(cpu_count(), -(-n // lo))))]
    for t in threads:
        t.start()
    cancelled = False
    while any(t.is_alive() for t in threads):
        next(t for t in threads if t.is_alive()).join(0.05)
        if progress is not None and not cancelled and progress(min(state["done"], n - 1) / n) is False:
            with lock:
                state["stop"] = cancelled = True
    for t in threads:
        t.join()
    if state["error"] is not None:
        raise state["error"]
    if cancelled:
        raise RenderCancelled("render cancelled")
    if progress is not None and progress(1.0) is False:
        raise RenderCancelled("render cancelled")
CPU_CHUNK_MAX = 32768  # rays per CPU launch at most (progress is told after each)
CPU_CHUNKS_PER_CORE = 4  # so that a core whose rays are slow does not hold up the others


def cpu_chunk(n: int) -> int:
    """Rays per CPU launch for a batch of ``n``: every core gets work however small the batch
    (a grid level of 2 k rays was one launch on one core), a few chunks a core to even out rays
    of unequal length, at most ``CPU_CHUNK_MAX``."""
    per = -(-max(1, n) // (cpu_count() * CPU_CHUNKS_PER_CORE))
    return max(256, min(CPU_CHUNK_MAX, per))


def cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


__all__ = ["CPU_CHUNK_S", "RayBatch", "RayRecord", "RenderCancelled", "TraceParams", "Tracer", "run_timed_chunks", "trace_kernel",
           "trace_origins_kernel"]  # fmt: skip
