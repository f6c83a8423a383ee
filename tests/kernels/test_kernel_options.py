"""Kernel options (kernels/variant.py: register caps and block sizes for CUDA launches) and the
CPU's spread of small ray batches over its cores (kernels/tracer.py)."""

from __future__ import annotations

import numpy as np
import pytest

from kernels import RenderSettings, preset
from kernels.projection import pixel_looks
from kernels.resolved import resolve
from kernels.tracer import Tracer, cpu_chunk, cpu_count, trace_kernel
from kernels.variant import KernelOptions, kernel_options, parse_kernel_options, resolve_variant, set_kernel_options


def test_kernel_options_parse():
    got = parse_kernel_options("trace_kernel=regs:128,block:64; trace_count_kernel=block:128;frame_kernel=regs:0")
    assert got == {
        "trace_kernel": KernelOptions(128, 64),
        "trace_count_kernel": KernelOptions(None, 128),
        "frame_kernel": KernelOptions(None, None),
    }
    assert parse_kernel_options("") == {}
    for bad in ("trace_kernel", "trace_kernel=regs128", "trace_kernel=threads:64", "trace_kernel=regs:-1", "=regs:1"):
        with pytest.raises(ValueError):
            parse_kernel_options(bad)
    with pytest.raises(ValueError):
        KernelOptions(max_registers=0)
    with pytest.raises(ValueError):
        KernelOptions(block_dim=True)


def test_a_register_cap_builds_a_kernel_of_its_own_and_the_cpu_traces_the_same_rays():
    """A cap compiles the same source into a module of its own (named for it) on first use, once;
    set_kernel_options returns what it replaced; on the CPU (which has no registers to cap) the
    trace is the default build's, bitwise."""
    tracer = Tracer(resolve(preset("thesis"), resolve_variant("cpu", "float32"), 1e-5))
    looks = pixel_looks(tracer.variant, RenderSettings(width=16, height=8, device="cpu", precision="float32"))
    want = tracer.trace(looks).numpy()
    shipped, before = kernel_options("trace_kernel"), trace_kernel["float32"]  # the engine's own (DEFAULT_KERNEL_OPTIONS)
    default = trace_kernel.kernel("float32", KernelOptions())
    old = set_kernel_options("trace_kernel", max_registers=96, block_dim=64)
    try:
        assert old == shipped and kernel_options("trace_kernel") == KernelOptions(96, 64)
        capped = trace_kernel["float32"]
        assert capped is not default and capped is trace_kernel.kernel("float32", KernelOptions(96))
        assert capped.module.name.endswith(".float32.r96") and default.module.name.endswith(".float32")
        got = tracer.trace(looks).numpy()
    finally:
        assert set_kernel_options("trace_kernel") == KernelOptions(96, 64)
    assert trace_kernel["float32"] is before
    for name, value in want.items():
        assert np.array_equal(got[name], value, equal_nan=True), name


def test_small_batches_are_spread_over_every_core():
    """A grid level of a few thousand rays was one launch on one core; now every core gets some,
    several chunks each, and large batches keep chunks of at most 32768 rays."""
    cores = cpu_count()
    for n in (1, 300, 2000, 30000, 10**6):
        c = cpu_chunk(n)
        assert 256 <= c <= 32768
        if n >= 256 * cores:
            assert -(-n // c) >= cores, (n, c)


def test_the_engines_register_caps_are_cuda_builds_shipped_for_cuda_only():
    """DEFAULT_KERNEL_OPTIONS' caps (measured on an H100: kernels/variant.py) are builds of their own
    that a CUDA launch takes and the CPU never loads: the CPU launches the default build, the
    shipped CPU kernels hold no capped module, the CUDA bundle holds them (kernels/aot.py)."""
    from kernels import aot
    from kernels.variant import DEFAULT_KERNEL_OPTIONS

    assert DEFAULT_KERNEL_OPTIONS["trace_kernel"].max_registers
    cpu = resolve_variant("cpu", "float64")
    assert trace_kernel.for_variant(cpu) is trace_kernel.kernel("float64", KernelOptions())
    cpu_names = {m.name for m in aot.engine_modules()}
    cuda_names = {m.name for m in aot.engine_modules(cuda=True)}
    capped = cuda_names - cpu_names
    assert trace_kernel.kernel("float64").module.name in capped and not any(aot.loaded_by(n, "float32") for n in capped if ".float64." in n)
    assert all(n.rpartition(".")[2].startswith("r") for n in capped) and cpu_names < cuda_names
