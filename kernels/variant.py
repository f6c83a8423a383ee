"""The precision/device choice, made once and passed down explicitly.

A :class:`Variant` names a device (``cpu``, ``cuda:N``) and a scalar precision (``float32``,
``float64``) and carries what depends on them: the Warp scalar and vector types, the precision's
numerical constants (step floor, sin²θ floor, default and smallest tolerance) and the
per-precision kernel structs (:class:`PrecisionStruct`). ``resolve_variant`` turns a device and
precision request into one; ``select_variant`` takes names such as ``"cuda_float64"`` in order of
preference (Mitsuba's ``set_variant`` is the model). Both raise :class:`VariantError` listing what
is available.
"""

from __future__ import annotations

import inspect
import os
import sys
import threading
from dataclasses import dataclass
from typing import Callable, NamedTuple

import warp as wp


class VariantError(ValueError):
    """The requested device or precision is not available."""


class ScalarTypes(NamedTuple):
    """The Warp types of one precision: scalar and vectors of 2 to 5 components."""

    scalar: type
    vec2: type
    vec3: type
    vec4: type
    vec5: type
    name: str  # "float32" or "float64"


class PrecisionConstants(NamedTuple):
    """Numerical constants of one precision (units of M where they have one)."""

    h_min: float  # smallest integration step in ζ
    sin2_floor: float  # floor of sin²θ in the b/sin²θ terms: |sinθ| of 1e-6 / 1e-10 is "on the axis"
    default_tolerance: float  # per-step error bound of the integrator
    min_tolerance: float  # below it the precision's rounding dominates the step control


vec5f = wp.types.vector(5, wp.float32)
vec5d = wp.types.vector(5, wp.float64)

TYPES = {
    "float32": ScalarTypes(wp.float32, wp.vec2f, wp.vec3f, wp.vec4f, vec5f, "float32"),
    "float64": ScalarTypes(wp.float64, wp.vec2d, wp.vec3d, wp.vec4d, vec5d, "float64"),
}
CONSTANTS = {
    "float32": PrecisionConstants(h_min=1.0e-9, sin2_floor=1.0e-12, default_tolerance=1.0e-5, min_tolerance=1.0e-7),
    "float64": PrecisionConstants(h_min=1.0e-14, sin2_floor=1.0e-20, default_tolerance=1.0e-8, min_tolerance=1.0e-13),
}
PRECISIONS = tuple(TYPES)

# Warp's default CPU flags less -march=native: LLVM's generic target for the architecture (x86-64,
# aarch64). The flags are part of every module's hash, for its CUDA binaries too: with the host's
# own features the hash (and the cache entries, and a CPU frame's bits) would change from machine
# to machine, so shipped kernels would match only where they were built, and two CPU farm workers
# could render the same frame differently.
PORTABLE_CPU_FLAGS = "-mllvm=-inline-threshold=9000 -mllvm=-inline-cold-callsite-threshold=3000 -mllvm=-slp-recursion-max-depth=4"
# Every kernel module's options: forward kernels only (nothing is differentiated: no adjoint code
# to compile) and the portable CPU target. Set first thing in each module: wp.set_module_options.
MODULE_OPTIONS = {"enable_backward": False, "cpu_compiler_flags": PORTABLE_CPU_FLAGS}


class PrecisionStruct:
    """A Warp struct declared once and built for each precision (``warp.fem``'s dynamic structs
    are the model): ``declare(types)`` returns a class annotated with the types of a
    :class:`ScalarTypes`; ``struct[precision]`` (or ``variant.struct(struct)``) is its Warp struct,
    named ``<Name>_<precision>`` so both live in one module."""

    def __init__(self, declare: Callable[[ScalarTypes], type]):
        self.name = declare.__name__
        self._structs = {}
        (arg,) = inspect.signature(declare).parameters
        for precision, types in TYPES.items():
            cls = declare(types)
            # Annotations are strings under ``from __future__ import annotations``: evaluate them
            # here, where the declaring function's argument is known.
            scope = {**sys.modules[declare.__module__].__dict__, arg: types}
            cls.__annotations__ = {
                k: eval(v, scope) if isinstance(v, str) else v for k, v in cls.__dict__.get("__annotations__", {}).items()
            }
            cls.__name__ = cls.__qualname__ = f"{self.name}_{precision}"
            cls.__module__ = declare.__module__
            self._structs[precision] = wp.struct(cls)

    def __getitem__(self, precision: str):
        return self._structs[precision]

    def items(self):
        return self._structs.items()

    def precision_of(self, array: wp.array) -> str:
        """The precision whose struct ``array`` holds (ValueError for another dtype)."""
        for precision, struct in self._structs.items():
            if array.dtype is struct:
                return precision
        raise ValueError(f"an array of {self.name} records expected, got one of {array.dtype}")


def precision_struct(declare: Callable[[ScalarTypes], type]) -> PrecisionStruct:
    """Decorator form of :class:`PrecisionStruct`."""
    return PrecisionStruct(declare)


@dataclass(frozen=True)
class KernelOptions:
    """How a CUDA kernel is compiled and launched (ignored on the CPU, where a launch runs one
    thread after the other on the calling core): ``max_registers`` caps the registers a thread
    may use (CUDA ``__maxnreg__``; None: the compiler's choice), ``block_dim`` the threads per
    block (None: Warp's 256). Fewer registers let more warps share an SM (65536 registers: 242 a
    thread hold 8 warps, 128 hold 16) at the price of spills to local memory; smaller blocks
    spread a launch of few threads over more SMs. Neither changes what a kernel computes."""

    max_registers: int | None = None
    block_dim: int | None = None

    def __post_init__(self):
        for name in ("max_registers", "block_dim"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 1024):
                raise ValueError(f"kernel option {name} must be an integer in 1..1024 or None, got {v!r}")

    def label(self) -> str:
        parts = [f"regs={self.max_registers}" if self.max_registers else "", f"block={self.block_dim}" if self.block_dim else ""]
        return ",".join(p for p in parts if p) or "default"


KERNEL_OPTIONS_ENV = "KERR_KERNEL_OPTIONS"
# The engine's own choices by kernel name, on CUDA (the CPU launches the default builds), from
# bench/perf_sweep.py on an H100 (docs/bench/2026-12-22_h100_perf_sweep_9b53b4b.json, each variant
# against the default in one process): trace_kernel capped at 128 registers (236 for float64, 127
# for float32 without a cap): per-pixel float64 1e-8 at 4096x2048 89.8 -> 65.3 ms, float32 and the
# grid's edge rays unchanged; frame_kernel (a still's grid frame) at 128 (from 254): 3.80 -> 2.64 ms.
# Block sizes stay Warp's (a block size is a module build per size; the caps are modules of their
# own, which kernels/aot.py ships for CUDA: PrecisionKernel.kernels(cuda=True)).
DEFAULT_KERNEL_OPTIONS: dict[str, KernelOptions] = {
    "trace_kernel": KernelOptions(max_registers=128),
    "frame_kernel": KernelOptions(max_registers=128),
}
_KERNEL_OPTIONS: dict[str, KernelOptions] = {}  # set_kernel_options and $KERR_KERNEL_OPTIONS
_KERNEL_OPTIONS_LOCK = threading.Lock()


def parse_kernel_options(spec: str) -> dict[str, KernelOptions]:
    """``"trace_kernel=regs:128,block:128;trace_count_kernel=block:64"`` → options by kernel name
    (the Python function's name). Raises ValueError on anything else."""
    out: dict[str, KernelOptions] = {}
    for item in filter(None, (part.strip() for part in spec.split(";"))):
        name, sep, opts = item.partition("=")
        if not sep or not name.strip():
            raise ValueError(f"{KERNEL_OPTIONS_ENV}: {item!r} is not <kernel>=regs:N,block:N")
        values: dict[str, int | None] = {}
        for opt in filter(None, (o.strip() for o in opts.split(","))):
            key, sep, value = opt.partition(":")
            field = {"regs": "max_registers", "block": "block_dim"}.get(key.strip())
            if not sep or field is None or not value.strip().isdigit():
                raise ValueError(f"{KERNEL_OPTIONS_ENV}: {opt!r} in {item!r} is not regs:N or block:N")
            values[field] = int(value) or None  # 0: the default
        out[name.strip()] = KernelOptions(**values)
    return out


def kernel_options(name: str) -> KernelOptions:
    """The options of kernel ``name``: :func:`set_kernel_options`'s or ``$KERR_KERNEL_OPTIONS``'s,
    else ``DEFAULT_KERNEL_OPTIONS``'."""
    return _KERNEL_OPTIONS.get(name) or DEFAULT_KERNEL_OPTIONS.get(name, _DEFAULT_OPTIONS)


def set_kernel_options(name: str, options: KernelOptions | None = None, **fields) -> KernelOptions:
    """Set (``options`` or its fields as keywords) or, with neither, reset kernel ``name``'s
    options for the process (to ``DEFAULT_KERNEL_OPTIONS``'); returns the previous ones. Kernels launched through
    :meth:`PrecisionKernel.launch` (or looked up by ``kernel[precision]``) use them from the next
    launch on; a CUDA graph recorded before keeps the kernels it recorded."""
    with _KERNEL_OPTIONS_LOCK:
        old = kernel_options(name)
        new = options if options is not None else (KernelOptions(**fields) if fields else None)
        if new is None:
            _KERNEL_OPTIONS.pop(name, None)
        else:
            _KERNEL_OPTIONS[name] = new
        return old


_DEFAULT_OPTIONS = KernelOptions()
_KERNEL_OPTIONS.update(parse_kernel_options(os.environ.get(KERNEL_OPTIONS_ENV, "")))


class PrecisionKernel:
    """A kernel written once for both precisions and compiled per precision, each into a Warp
    module of its own (``<python module>.float32``, ``.float64``). Warp compiles a module's
    kernels together, so with both overloads in one module a float32 render compiled the float64
    code too; now a render loads, and where nothing is cached compiles, its precision's only.
    ``overloads(types)`` gives the argument types for a :class:`ScalarTypes` (a dict, or a list of
    dicts for several overloads); ``kernel[precision]`` is the Warp kernel to launch.

    A register cap (:class:`KernelOptions`, :func:`set_kernel_options`) compiles the same source
    into a module of its own, ``<python module>.<precision>.r<N>``, built on first use;
    :meth:`launch` also applies the block size. The default options use the modules above."""

    def __init__(self, func: Callable, overloads: Callable[[ScalarTypes], dict | list[dict]], grid_stride: bool | None = None):
        self.__name__ = func.__name__
        self.__doc__ = func.__doc__
        self._func = func
        self._overloads = overloads
        self._grid_stride = grid_stride
        self._kernels = {}
        self._capped: dict[tuple[str, int], wp.Kernel] = {}
        self._lock = threading.Lock()
        for precision in TYPES:
            self._kernels[precision] = self._build(precision, None)

    def _build(self, precision: str, max_registers: int | None) -> wp.Kernel:
        module = f"{self._func.__module__}.{precision}" + (f".r{max_registers}" if max_registers else "")
        wp.set_module_options(MODULE_OPTIONS, module=module)
        kernel = wp.kernel(self._func, module=module, cuda_max_registers=max_registers, grid_stride=self._grid_stride)
        specs = self._overloads(TYPES[precision])
        for spec in [specs] if isinstance(specs, dict) else specs:
            wp.overload(kernel, spec)
        return kernel

    def kernel(self, precision: str, options: KernelOptions | None = None) -> wp.Kernel:
        """The Warp kernel of ``precision`` compiled for ``options`` (None: this kernel's current
        options, :func:`kernel_options`)."""
        regs = (kernel_options(self.__name__) if options is None else options).max_registers
        if not regs:
            return self._kernels[precision]
        with self._lock:
            k = self._capped.get((precision, regs))
            if k is None:
                k = self._capped[(precision, regs)] = self._build(precision, regs)
            return k

    def __getitem__(self, precision: str) -> wp.Kernel:
        return self.kernel(precision)

    def for_variant(self, variant: Variant) -> wp.Kernel:
        """The Warp kernel a launch on ``variant`` takes: on CUDA this kernel's options' build, on
        the CPU the default build (a register cap means nothing there)."""
        return self.kernel(variant.precision) if variant.is_cuda else self._kernels[variant.precision]

    def launch(self, variant: Variant, dim, inputs, outputs=(), max_blocks: int = 0, stream=None) -> None:
        """``wp.launch`` of this kernel for ``variant`` with its :class:`KernelOptions` (on CUDA:
        the register cap's build and the block size; on the CPU the default build).
        ``max_blocks`` > 0 (CUDA): at most that many blocks, each thread looping over the launch
        (Warp's grid-stride loop, for a kernel declared ``grid_stride=True``: what it computes
        does not change)."""
        opts = kernel_options(self.__name__)
        if variant.is_cuda:
            wp.launch(
                self.kernel(variant.precision, opts), dim=dim, inputs=inputs, outputs=list(outputs), device=variant.device,
                block_dim=opts.block_dim or 256, max_blocks=max_blocks, stream=stream,
            )  # fmt: skip
        else:
            wp.launch(self._kernels[variant.precision], dim=dim, inputs=inputs, outputs=list(outputs), device=variant.device, stream=stream)

    def kernels(self, cuda: bool = False) -> list[wp.Kernel]:
        """The default builds of both precisions; ``cuda``: also the builds this kernel's default
        options (``DEFAULT_KERNEL_OPTIONS``) launch on CUDA (what kernels/aot.py ships for a GPU)."""
        out = list(self._kernels.values())
        regs = DEFAULT_KERNEL_OPTIONS.get(self.__name__, _DEFAULT_OPTIONS).max_registers
        if cuda and regs:
            out += [self.kernel(precision, KernelOptions(max_registers=regs)) for precision in TYPES]
        return out


def precision_kernel(overloads: Callable[[ScalarTypes], dict | list[dict]], grid_stride: bool | None = None) -> Callable[[Callable], PrecisionKernel]:
    """Decorator form of :class:`PrecisionKernel`: ``@precision_kernel(lambda t: {...})``;
    ``grid_stride=True``: compiled with Warp's grid-stride loop (launches may cap their blocks)."""
    return lambda func: PrecisionKernel(func, overloads, grid_stride)


_initialised = False


def init_warp() -> None:
    """Initialise Warp once (configured in ``kernels/__init__``)."""
    global _initialised
    if _initialised:
        return
    wp.init()
    _initialised = True


def available_devices() -> list[str]:
    init_warp()
    return [d.alias for d in wp.get_devices()]


@dataclass(frozen=True)
class Variant:
    device: str
    precision: str

    @property
    def types(self) -> ScalarTypes:
        return TYPES[self.precision]

    @property
    def constants(self) -> PrecisionConstants:
        return CONSTANTS[self.precision]

    @property
    def scalar(self):
        return self.types.scalar

    @property
    def vec2(self):
        return self.types.vec2

    @property
    def vec3(self):
        return self.types.vec3

    @property
    def vec4(self):
        return self.types.vec4

    @property
    def vec5(self):
        return self.types.vec5

    def struct(self, struct: PrecisionStruct):
        """The Warp struct of ``struct`` for this variant's precision."""
        return struct[self.precision]

    @property
    def is_cuda(self) -> bool:
        return self.device.startswith("cuda")

    def __str__(self) -> str:
        return f"{self.device}_{self.precision}"


def resolve_variant(device: str | None = None, precision: str = "float64") -> Variant:
    """Pick the device (``None``/``auto``: first CUDA device if any, else ``cpu``) and precision."""
    if precision not in PRECISIONS:
        raise VariantError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    devices = available_devices()
    if device in (None, "", "auto"):
        device = next((d for d in devices if d.startswith("cuda")), "cpu")
    elif device == "cuda":
        device = "cuda:0"
    if device not in devices:
        raise VariantError(f"device {device!r} is not available; available: {', '.join(devices)}")
    return Variant(device=device, precision=precision)


def available_variants() -> list[str]:
    """Every ``<device>_<precision>`` name this machine can run."""
    return [f"{d}_{p}" for d in available_devices() for p in PRECISIONS]


def select_variant(*names: str) -> Variant:
    """The first available of ``names`` (``<device>_<precision>``: ``cuda_float64``,
    ``cuda:1_float32``, ``cpu_float64``, ``auto_float32``), in order of preference."""
    if not names:
        raise VariantError(f"no variant named; available: {', '.join(available_variants())}")
    for name in names:
        device, sep, precision = str(name).rpartition("_")
        if not sep or precision not in PRECISIONS:
            raise VariantError(f"variant {name!r} is not <device>_<precision>; available: {', '.join(available_variants())}")
        try:
            return resolve_variant(device, precision)
        except VariantError:
            continue
    raise VariantError(f"none of {', '.join(names)} is available; available: {', '.join(available_variants())}")


FALLBACK_DEVICE = "cpu"  # where a render goes when the device it asks for is not there (or fails: kernels/api.py)


def fallback_variant(device: str | None, precision: str = "float64") -> tuple[Variant, str | None]:
    """The variant a render that asks for ``device`` runs on: that device where it is available,
    else the CPU (:func:`select_variant`'s order); and why it is not ``device`` (None: it is)."""
    v = select_variant(f"{device or 'auto'}_{precision}", f"{FALLBACK_DEVICE}_{precision}")
    if device in (None, "", "auto") or v.device == ("cuda:0" if device == "cuda" else device):
        return v, None
    return v, f"device {device!r} is not available"


_STREAM_LOCKS: dict[str, threading.Lock] = {}
_STREAM_LOCKS_GUARD = threading.Lock()


def device_stream_lock(device: str) -> threading.Lock:
    """The lock of work that sets or records ``device``'s current stream. Warp's ScopedStream and
    graph capture act on the device, not on the calling thread: while one thread records, any
    launch, fill or allocation another thread sends to the current stream would join the graph.
    The viewport's grid builder holds it while it builds on its stream; a grid build holds it
    while it records its graph."""
    key = str(device)
    with _STREAM_LOCKS_GUARD:
        return _STREAM_LOCKS.setdefault(key, threading.Lock())


def device_name(variant: Variant) -> str:
    """Human-readable name of the device, e.g. the GPU model or the CPU."""
    dev = wp.get_device(variant.device)
    if dev.is_cuda:
        return str(dev.name)
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "CPU"
