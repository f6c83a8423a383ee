"""Frame errors against reference frames kept on the device, for the benchmarks at 4096×2048.

``bench.errors.image_error`` makes both 8-bit sRGB previews on the host and takes |Δ| and its
p99 in float64 there: about 1.5 s a 4096×2048 frame on the 2-core CPU (7 s before the table
encoding of ``kernels.io.srgb8_float32``), so that Table A.1's 200 frames × 13 schedules outlast a
lent-GPU call (one did, with nothing written). Here a reference frame is made its 8-bit preview
once, on the device, and kept there (3 bytes a pixel and 1 of fate: 6.7 GB for 200 frames at
4096×2048); a test frame is encoded the same way on the device and only a 256-bin histogram of
|Δ| (in 1/255 steps, all channels) and a count of differing fates come back. From the histogram the mean, the p99 (numpy's linear
interpolation between order statistics) and the PSNR are those of ``image_error`` exactly: the
encoding is ``kernels.io.to_preview``'s, looked up in the same table (``srgb8_table``) from each
value's float32 bit pattern; checked against it in tests/bench/test_preview_error.py.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from kernels.io import SRGB8_SHIFT, srgb8_table

SHIFT = wp.constant(SRGB8_SHIFT)


@wp.func
def _preview_level(bits: wp.int32, base: wp.array(dtype=wp.int16), step: wp.array(dtype=wp.int16),
                   threshold: wp.array(dtype=wp.int64)) -> wp.int32:  # fmt: skip
    """kernels.io.srgb8_float32 of one channel (its float32 bit pattern), from the same table."""
    i = wp.clamp(bits >> SHIFT, 0, base.shape[0] - 1)
    level = wp.int32(base[i])
    if wp.int64(bits) >= threshold[i]:
        level += wp.int32(step[i])
    return level


@wp.kernel
def _encode_kernel(
    bits: wp.array2d(dtype=wp.int32), base: wp.array(dtype=wp.int16), step: wp.array(dtype=wp.int16),
    threshold: wp.array(dtype=wp.int64), preview: wp.array2d(dtype=wp.uint8),
):  # fmt: skip
    i = wp.tid()
    for c in range(3):
        preview[i, c] = wp.uint8(_preview_level(bits[i, c], base, step, threshold))


@wp.kernel
def _compare_kernel(
    bits: wp.array2d(dtype=wp.int32), fate: wp.array(dtype=wp.float32), ref: wp.array2d(dtype=wp.uint8),
    ref_fate: wp.array(dtype=wp.uint8), base: wp.array(dtype=wp.int16), step: wp.array(dtype=wp.int16),
    threshold: wp.array(dtype=wp.int64), hist: wp.array(dtype=wp.int32), mismatch: wp.array(dtype=wp.int32),
):  # fmt: skip
    i = wp.tid()
    for c in range(3):
        d = wp.abs(_preview_level(bits[i, c], base, step, threshold) - wp.int32(ref[i, c]))
        wp.atomic_add(hist, d, 1)
    if wp.int32(fate[i]) != wp.int32(ref_fate[i]):
        wp.atomic_add(mismatch, 0, 1)


def _bits(beauty: np.ndarray) -> np.ndarray:
    """(H, W, C ≥ 3) beauty as the (H·W, C) int32 bit patterns of its float32 values."""
    b = np.ascontiguousarray(beauty, dtype=np.float32)
    return b.reshape(-1, b.shape[-1]).view(np.int32)


def histogram_stats(hist: np.ndarray) -> dict[str, float]:
    """Mean, p99 (numpy's default linear interpolation) and PSNR of values k/255 counted hist[k]."""
    n = int(hist.sum())
    k = np.arange(hist.size, dtype=np.float64)
    mean = float((hist * k).sum() / n) / 255.0
    mse = float((hist * k * k).sum() / n) / 255.0**2
    cum = np.cumsum(hist)
    pos = 0.99 * (n - 1)
    lo = int(math.floor(pos))
    v_lo = int(np.searchsorted(cum, lo + 1))  # the value at sorted index lo (0-based)
    v_hi = int(np.searchsorted(cum, min(lo + 2, n)))
    p99 = (v_lo + (pos - lo) * (v_hi - v_lo)) / 255.0
    return {"mean_abs": mean, "p99_abs": p99, "psnr_db": float("inf") if mse == 0.0 else 10.0 * math.log10(1.0 / mse)}


class PreviewErrors:
    """Reference frames on ``device`` and the error of a test frame against one of them."""

    def __init__(self, device):
        self.device = wp.get_device(device)
        self.refs: list[tuple[wp.array, wp.array]] = []
        self._table = [wp.array(t, dtype=d, device=self.device) for t, d in zip(srgb8_table(), (wp.int16, wp.int16, wp.int64))]
        self._hist = wp.zeros(256, dtype=wp.int32, device=self.device)
        self._mismatch = wp.zeros(1, dtype=wp.int32, device=self.device)

    def add(self, beauty: np.ndarray, fate: np.ndarray) -> int:
        """Keep a reference frame (its preview and fate); returns its index."""
        px = wp.array(_bits(beauty), dtype=wp.int32, device=self.device)
        preview = wp.empty((px.shape[0], 3), dtype=wp.uint8, device=self.device)
        wp.launch(_encode_kernel, dim=px.shape[0], inputs=[px, *self._table], outputs=[preview], device=self.device)
        fate_u8 = wp.array(np.ascontiguousarray(fate, dtype=np.uint8).ravel(), dtype=wp.uint8, device=self.device)
        self.refs.append((preview, fate_u8))
        return len(self.refs) - 1

    def preview(self, index: int) -> np.ndarray:
        """The reference's 8-bit preview, (H·W, 3) (tests)."""
        return self.refs[index][0].numpy()

    def error(self, index: int, beauty: np.ndarray, fate: np.ndarray) -> dict[str, float]:
        """``image_error`` of ``beauty`` against reference ``index``, and ``fate_mismatch``: the
        fraction of pixels whose fate differs."""
        ref, ref_fate = self.refs[index]
        px = wp.array(_bits(beauty), dtype=wp.int32, device=self.device)
        f = wp.array(np.ascontiguousarray(fate, dtype=np.float32).ravel(), dtype=wp.float32, device=self.device)
        if px.shape[0] != ref.shape[0] or f.shape[0] != ref.shape[0]:
            raise ValueError(f"frame of {px.shape[0]} pixels against a reference of {ref.shape[0]}")
        self._hist.zero_()
        self._mismatch.zero_()
        wp.launch(_compare_kernel, dim=px.shape[0], inputs=[px, f, ref, ref_fate, *self._table], outputs=[self._hist, self._mismatch],
                  device=self.device)  # fmt: skip
        out = histogram_stats(self._hist.numpy().astype(np.int64))
        out["fate_mismatch"] = float(self._mismatch.numpy()[0]) / px.shape[0]
        return out
