"""Device-side conversion of a frame to the format it is stored in, before it leaves the device.

An EXR beauty is stored as half (kernels/io.write_exr): converting on the device halves the bytes
copied to the host (docs/BENCHMARKS.md). The rounding is IEEE round-to-nearest-even with overflow to
infinity on both back ends, as numpy's and OpenEXR's, so a file written from the half copy has the
same bytes as one written from float32 (tests/kernels/test_session.py).
"""

from __future__ import annotations

import warp as wp

from .variant import MODULE_OPTIONS

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)


@wp.kernel
def half_kernel(src: wp.array(dtype=wp.vec4f), dst: wp.array(dtype=wp.vec4h)):
    i = wp.tid()
    dst[i] = wp.vec4h(src[i])


def to_half(src: wp.array, out: wp.array | None = None) -> wp.array:
    """``src`` (vec4f) as vec4h on its device, into ``out`` (same length) or a new array."""
    out = wp.empty(src.shape, dtype=wp.vec4h, device=src.device) if out is None else out
    wp.launch(half_kernel, dim=src.shape[0], inputs=[src], outputs=[out], device=src.device)
    return out


__all__ = ["half_kernel", "to_half"]
