"""CPU and CUDA agree (runs where a CUDA device is present; skipped otherwise)."""

from __future__ import annotations

import numpy as np
import pytest

from kernels import RenderSettings, preset, render
from kernels.variant import available_devices

CUDA = [d for d in available_devices() if d.startswith("cuda")]
pytestmark = pytest.mark.skipif(not CUDA, reason="no CUDA device")


@pytest.mark.parametrize("precision, r_rel", [("float64", 1e-9), ("float32", 2e-3)])
@pytest.mark.parametrize("scene", ["thesis", "edge-on", "close"])
def test_cpu_and_cuda_agree(precision, r_rel, scene):
    """Same kernel source on both devices: identical classification away from edges, hit radii
    equal to rounding (float64) or to the float32 integrator's own error (fused multiply-adds
    and transcendental functions differ between the CPU and CUDA back ends)."""
    s = preset(scene)
    cpu = render(s, RenderSettings(width=128, height=64, precision=precision, device="cpu"))
    gpu = render(s, RenderSettings(width=128, height=64, precision=precision, device=CUDA[0]))
    f_cpu, f_gpu = cpu.aovs["fate"], gpu.aovs["fate"]
    assert np.mean(f_cpu != f_gpu) < 2e-3
    both = (f_cpu == 2) & (f_gpu == 2)
    if both.any():
        rel = np.abs(cpu.aovs["disk.r"][both].astype(np.float64) / gpu.aovs["disk.r"][both] - 1)
        assert np.percentile(rel, 99) < r_rel
    sky = (f_cpu == 0) & (f_gpu == 0)
    assert np.percentile(np.abs(cpu.aovs["sky.theta"][sky] - gpu.aovs["sky.theta"][sky]), 99) < 10 * r_rel + 1e-6
