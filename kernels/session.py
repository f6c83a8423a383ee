"""An engine session: what stays on the device between the frames of one bake, sequence or preview.

A :class:`Session` keeps device textures and tables by the content of their inputs (the sky and
its summed-area table, the built-in star field, the black-body table, the disk's temperature
table and texture: kernels/textures.TextureCache) and work buffers by shape (look directions,
ray records, the adaptive grid's lattice and the frame's outputs), so that a frame after the
first costs its kernels and one copy of what the caller asked for. Compiled kernels stay loaded
by Warp for the process.

    session = Session()
    for scene in frames:
        result = render(scene, settings, session=session, aovs=())   # beauty only (kernels/pipeline.py)

Results never alias a session's work buffers: every array handed out is the caller's own copy
(from a CUDA device, in a page-locked host buffer that is reused only once the caller has let
go of the array: kernels/results.HostBuffers).
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Callable

from .results import HostBuffers
from .textures import TextureCache


class Session:
    """Set-up kept across renders (module docstring). ``max_textures`` and ``max_buffers`` bound
    what it holds: the least recently used entries are dropped beyond them. ``host_buffers``:
    page-locked host buffers per image shape that a caller may hold at once."""

    def __init__(self, max_textures: int = 16, max_buffers: int = 8, host_buffers: int = 3):
        self.textures = TextureCache(max_textures)
        self.max_buffers = int(max_buffers)
        self._buffers: OrderedDict[tuple, object] = OrderedDict()
        self.host = HostBuffers(host_buffers)  # page-locked buffers frames leave a CUDA device by (0: none)
        self.frames = 0

    def buffer(self, key: tuple, build: Callable[[], object]):
        """The work buffer of ``key`` (shape, device, precision ...), built on first use."""
        if key in self._buffers:
            self._buffers.move_to_end(key)
            return self._buffers[key]
        value = build()
        self._buffers[key] = value
        while len(self._buffers) > self.max_buffers:
            self._buffers.popitem(last=False)
        return value

    def clear(self) -> None:
        """Drop everything held on the device."""
        self.textures.clear()
        self._buffers.clear()
        self.host.clear()


__all__ = ["Session"]
