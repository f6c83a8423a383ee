"""What a render returns: :class:`RenderResult`, its AOV names, statistics and metadata."""

from __future__ import annotations

import weakref
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import warp as wp

from .resolved import Resolved
from .scene import RenderSettings, describe
from .transfer import to_half
from .variant import device_name

AOV_NAMES = ("fate", "sky.theta", "sky.phi", "disk.r", "disk.phi", "steps", "hamiltonian", "disk.g", "disk.T")


@dataclass
class RenderResult:
    beauty: np.ndarray  # (H, W, 4) linear scene-referred RGBA, float32 (float16 where asked for)
    aovs: dict[str, np.ndarray]  # name -> (H, W) float32
    metadata: dict[str, Any] = field(default_factory=dict)
    stats: dict[str, Any] = field(default_factory=dict)


BEAUTY_DTYPES = ("float32", "float16")


def half_beauty(beauty_dtype: str) -> bool:
    """Whether a ``beauty_dtype`` argument asks for a float16 beauty; ValueError if it is neither."""
    if beauty_dtype not in BEAUTY_DTYPES:
        raise ValueError(f"beauty_dtype must be float32 or float16, got {beauty_dtype!r}")
    return beauty_dtype == "float16"


def to_host(arr, pool: HostBuffers | None = None, half: bool = False) -> np.ndarray:
    """A host copy of a Warp array that the caller owns (on the CPU ``numpy()`` is a view of the
    device buffer, which a session reuses for its next frame). ``pool``: a CUDA array goes into
    one of its page-locked buffers (:class:`HostBuffers`) instead of a fresh pageable array.
    ``half``: an RGBA (vec4f) array is converted to float16 on the device first (kernels/transfer.py),
    so half the bytes cross."""
    if half:
        arr = to_half(arr) if pool is None else pool.half(arr)
    if arr.device.is_cpu:
        return arr.numpy().copy()
    return arr.numpy() if pool is None else pool.copy(arr)


class HostBuffers:
    """Page-locked host buffers that frames leave a CUDA device through (docs/BENCHMARKS.md).

    ``wp.array.numpy()`` copies into a fresh pageable array: the driver stages it through its own
    pinned memory and every frame faults its pages in anew (a 4K RGBA frame is 128 MiB; the cost
    on a GPU: tools/bench_host_copy.py). Here a buffer is allocated once per shape and reused as soon as nothing
    outside holds the array handed out for it (a weak reference tells), so a caller that keeps a
    frame (an EXR written on a background thread, a cached result) never sees it overwritten;
    beyond ``limit`` buffers of one shape in use at once, the copy falls back to ``numpy()``.
    Buffers of the ``shapes`` most recently used shapes are kept (a preview that is resized does
    not pile up page-locked memory; a dropped buffer lives on while a caller holds its array)."""

    def __init__(self, limit: int = 3, shapes: int = 4):
        self.limit = int(limit)
        self.shapes = int(shapes)
        self._pools: OrderedDict[tuple, list[list]] = OrderedDict()  # (dtype, shape, device) -> [[buffer, weakref]]
        self._half: OrderedDict[tuple, wp.array] = OrderedDict()  # (shape, device) -> device vec4h scratch
        self.allocated = 0

    def half(self, arr) -> wp.array:
        """``arr`` (vec4f) converted to vec4h in this pool's device scratch for its shape (valid
        until the next call for that shape: copy it to the host before)."""
        key = (arr.shape, str(arr.device))
        if key not in self._half:
            self._half[key] = wp.empty(arr.shape, dtype=wp.vec4h, device=arr.device)
        self._half.move_to_end(key)
        while len(self._half) > self.shapes:  # as the host buffers: the most recent shapes only
            self._half.popitem(last=False)
        return to_half(arr, self._half[key])

    def copy(self, arr) -> np.ndarray:
        """``arr`` copied into a free buffer (page-locked for a CUDA array), complete when this
        returns."""
        key = (arr.dtype, arr.shape, str(arr.device))
        pool = self._pools.setdefault(key, [])
        self._pools.move_to_end(key)
        while len(self._pools) > self.shapes:
            self._pools.popitem(last=False)
        entry = next((e for e in pool if e[1] is None or e[1]() is None), None)
        if entry is None:
            if len(pool) >= self.limit:
                return arr.numpy().copy() if arr.device.is_cpu else arr.numpy()  # a copy of its own
            entry = [wp.empty(arr.shape, dtype=arr.dtype, device="cpu", pinned=arr.device.is_cuda), None]
            pool.append(entry)
            self.allocated += 1
        wp.copy(entry[0], arr)
        if arr.device.is_cuda:
            wp.synchronize_stream(arr.device.stream)  # the copy into page-locked memory is asynchronous
        view = entry[0].numpy()
        entry[1] = weakref.ref(view)  # alive while the caller holds view or anything made from it
        return view

    def clear(self) -> None:
        self._pools.clear()
        self._half.clear()


def render_metadata(res: Resolved, settings: RenderSettings, disk_info: dict, stats: dict, **extra) -> dict:
    """The EXR-header/metadata dict shared by the per-pixel and grid renderers."""
    return {
        **describe(res.scene, settings, res.disk_radii),
        **extra,
        "variant": str(res.variant),
        "device_name": device_name(res.variant),
        "r_stop": res.r_stop,
        "r_escape": res.r_escape,
        **disk_info,
        "stats": stats,
    }


__all__ = ["AOV_NAMES", "BEAUTY_DTYPES", "HostBuffers", "half_beauty", "RenderResult", "render_metadata", "to_host"]
