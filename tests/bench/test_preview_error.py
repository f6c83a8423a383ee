"""bench/preview_error.py (the benchmarks' frame error on the device) equals bench.errors'
image_error and kernels.io.to_preview, which it replaces at 4096×2048."""

from __future__ import annotations

import numpy as np
import pytest

from bench.errors import image_error
from bench.preview_error import PreviewErrors, histogram_stats
from kernels.io import to_preview


def _frame(rng, h=48, w=64):
    b = rng.uniform(-0.1, 1.2, size=(h, w, 4)).astype(np.float32)
    b[0, :8, 0] = [0.0031308, np.nextafter(np.float32(0.0031308), 1), 0.5, 1.0, 0.0, 2.0, -1.0, 1e-6]
    return b


def test_previews_and_errors_equal_the_numpy_ones():
    rng = np.random.default_rng(7)
    ref = _frame(rng)
    errs = PreviewErrors("cpu")
    k = errs.add(ref, np.zeros(ref.shape[:2]))
    assert np.array_equal(errs.preview(k), to_preview(ref).reshape(-1, 3))
    for scale in (1.0, 0.97, 0.5):
        test = ref * np.float32(scale) + rng.normal(0.0, 0.01, ref.shape).astype(np.float32)
        fate = (rng.uniform(size=ref.shape[:2]) < 0.1).astype(np.float32)
        got, want = errs.error(k, test, fate), image_error(test, ref)
        assert got["mean_abs"] == pytest.approx(want["mean_abs"], rel=1e-12)
        assert got["p99_abs"] == pytest.approx(want["p99_abs"], rel=1e-12)
        assert got["psnr_db"] == pytest.approx(want["psnr_db"], rel=1e-12)
        assert got["fate_mismatch"] == float(np.mean(fate != 0))


@pytest.mark.parametrize("n", [1, 2, 100, 101, 1001])
def test_histogram_percentile_is_numpys(n):
    rng = np.random.default_rng(n)
    values = rng.integers(0, 6, size=n) ** 2
    got = histogram_stats(np.bincount(values, minlength=256))
    assert got["p99_abs"] == pytest.approx(np.percentile(values / 255.0, 99.0), rel=1e-12, abs=1e-15)
    assert got["mean_abs"] == pytest.approx(np.mean(values / 255.0), rel=1e-12)
