"""Ahead-of-time compiled kernels: build them into a bundle, install them into Warp's kernel cache.

A Warp module is compiled as one unit: every overload of every kernel in it (both precisions
here), for one target (the CPU, or one CUDA architecture) and one ``block_dim``. Warp names the
result after the module and a hash of its content and options::

    <kernel cache>/wp_<module name>_<hash7>/wp_<module name>_<hash7>.<target suffix>
    target suffix: cpu<LLVM version, triple>.o | sm86.cubin | sm90.ptx      (+ one .meta per module)

The hash does not depend on the Python package the engine is imported under (``kernels`` in the
repository, ``bl_ext.<repo>.kerr_black_hole.kernels`` in Blender) but the names do. So the bundle
stores each file under ``<module name without the package>_<hash7>`` (``grid.frame_d62161e``), and
:func:`install` copies what matches the running engine into the kernel cache under the names Warp
looks for; Warp then finds them as cached binaries and compiles nothing. What does not match (an
edited kernel, another Warp, a CPU target or GPU the bundle lacks) is compiled as before.

CPU code: Warp compiles with ``-march=native`` unless told otherwise, and then names the object
after the build machine's instruction set, so nothing built elsewhere would match. The bundle is
built for LLVM's generic target (:func:`portable_cpu_flags`, recorded in its manifest), and
:func:`install` gives the engine's modules the same flags (a per-module option: other Warp users in
the same process keep theirs).

CUDA code: CUBIN per architecture and PTX for newer cards, made by NVRTC inside Warp's library;
no GPU and no CUDA toolkit are needed to build them. Warp on its own would look for PTX of its
default architecture when the driver is newer than its CUDA and for CUBIN otherwise, so
:func:`install` loads the CUBIN of the device's architecture (else the newest PTX it can run)
explicitly with ``wp.load_aot_module``. The variant is the one a launch without ``block_dim``
uses (256 on CUDA, 1 on the CPU), so later launches find it loaded.

Build a bundle (``tools/build_extension.py`` runs this in a fresh process)::

    python -m kernels.aot build --out kernels/_aot [--cuda-arch 75 80 86 89 90] [--ptx-arch 90] [--no-cpu]
    python -m kernels.aot update DIR      # a CUDA bundle: recompile only the modules changed since

Per-module compile times (fresh cache, serial, then all modules in parallel)::

    python -m kernels.aot compile-report --out out/compile_report.json [--device cpu]
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import json
import os
import platform
import shutil
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import warp as wp

from .variant import PORTABLE_CPU_FLAGS, PRECISIONS, PrecisionKernel

PACKAGE = __package__ or __name__.rpartition(".")[0]  # "kernels", or "<extension package>.kernels" inside Blender
BUNDLE_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "_aot")  # inside the extension
MANIFEST = "manifest.json"
BUNDLE_FORMAT = 1

CUBIN_ARCHS = (75, 80, 86, 89, 90)  # Turing .. Hopper; NVRTC of CUDA 13 starts at sm_75
PTX_ARCHS = (90,)  # JIT-compiled by the driver on newer cards (Blackwell: sm_100, sm_120)
CPU_BLOCK_DIM = 1  # a CPU launch without block_dim loads this variant
SKIPPED_SUBMODULES = ("__main__",)  # runs the command line on import


# ---------------------------------------------------------------------------------------------
# The engine's Warp modules


def engine_modules(precision: str | None = None, cuda: bool = False) -> list:
    """Every Warp module of this package that holds kernels, found by importing its submodules
    (so a new kernel module needs no list to be kept here), in name order: a module's
    precision-generic kernels (variant.PrecisionKernel) are in ``<module>.float32`` and
    ``<module>.float64``, the rest in the module's own. ``precision``: only what a render of that
    precision launches (the precision-free modules and that precision's). ``cuda``: also the
    builds that kernels' default options launch on CUDA only (variant.DEFAULT_KERNEL_OPTIONS)."""
    pkg = importlib.import_module(PACKAGE)
    names = [PACKAGE]
    for info in __import__("pkgutil").walk_packages(pkg.__path__, PACKAGE + "."):
        if info.name.rpartition(".")[2] not in SKIPPED_SUBMODULES:
            names.append(info.name)
    modules = {}
    for name in sorted(names):
        for v in vars(importlib.import_module(name)).values():
            for k in v.kernels(cuda) if isinstance(v, PrecisionKernel) else [v] if isinstance(v, wp.Kernel) else []:
                modules[k.module.name] = k.module
    return [modules[name] for name in sorted(modules) if loaded_by(name, precision)]


def _cuda_only(module) -> bool:
    """A register-capped build (``<module>.<precision>.r<N>``, variant.PrecisionKernel): launched on CUDA only."""
    last = module.name.rpartition(".")[2]
    return last[:1] == "r" and last[1:].isdigit()


def loaded_by(name: str, precision: str | None) -> bool:
    """Whether a render of ``precision`` (None: of either) can load the Warp module ``name``: the
    precision-free modules and that precision's (``<module>.float32`` / ``.float64``, and their
    register-capped builds ``….r<N>``)."""
    head, _, last = name.rpartition(".")
    if last[:1] == "r" and last[1:].isdigit():
        name = head
    return precision is None or name.rpartition(".")[2] not in PRECISIONS or name.endswith("." + precision)


def short_name(module, package: str = PACKAGE) -> str:
    """The module's name inside the package: ``grid.frame``."""
    if module.name == package:
        return "__init__"
    if not module.name.startswith(package + "."):
        raise ValueError(f"Warp module {module.name} is not in package {package}")
    return module.name[len(package) + 1 :]


def overload_count(module) -> int:
    """Compiled kernel instances: one per non-generic kernel, one per overload of a generic one."""
    return sum(len(k.overloads) if k.is_generic else 1 for k in module.kernels.values())


def portable_cpu_flags() -> str:
    """The engine modules' CPU compiler flags: the generic target (variant.PORTABLE_CPU_FLAGS)."""
    return PORTABLE_CPU_FLAGS


def set_cpu_flags(modules, flags: str | None) -> None:
    """Give the engine's modules these CPU compiler flags (before their first load)."""
    if flags is None:
        return
    for m in modules:
        if m.options.get("cpu_compiler_flags") != flags:
            wp.set_module_options({"cpu_compiler_flags": flags}, module=m)


def _block_dim(module, device) -> int:
    return CPU_BLOCK_DIM if device.is_cpu else module.options["block_dim"]


def _key(module, block_dim: int, package: str = PACKAGE) -> str:
    return f"{short_name(module, package)}_{module.get_module_hash(block_dim).hex()[:7]}"


def _binary_suffix(module, device, block_dim: int) -> str:
    """What Warp appends to the module identifier for ``device``'s binary (``.cpu115a1a1f.o``)."""
    ident = module.get_module_identifier(block_dim)
    name = module._get_compile_output_name(device, block_dim=block_dim)  # Warp 1.19's own naming
    return name[len(ident) :]


# ---------------------------------------------------------------------------------------------
# Run time: from the bundle into the kernel cache


@dataclass
class KernelStatus:
    """Where each engine module's binary for one device comes from."""

    device: str
    cached: list[str] = field(default_factory=list)  # already in the kernel cache
    shipped: list[str] = field(default_factory=list)  # copied from the bundle just now
    ptx: list[str] = field(default_factory=list)  # loaded from the bundle's PTX (driver JIT)
    to_compile: list[str] = field(default_factory=list)  # Warp compiles these on first use
    note: str = ""  # why the bundle did not serve, if it did not

    @property
    def needs_compile(self) -> bool:
        return bool(self.to_compile)

    def pending(self, precision: str | None = None) -> list[str]:
        """The modules still to compile; with ``precision``, only those a render of that precision
        can load (:func:`loaded_by`)."""
        return [m for m in self.to_compile if loaded_by(m, precision)]

    def message(self, precision: str | None = None) -> str:
        """What the user is told; with ``precision``, counting what a render of it compiles at most
        (a render loads only the modules it launches, when it first launches them)."""
        what = "this GPU" if self.device.startswith("cuda") else "this CPU"
        pending = self.pending(precision)
        if not pending:
            return f"Kerr: kernels for {what} ready"
        n = len(pending)
        why = f" ({self.note})" if self.note else ""
        count = f"{n} module{'s' * (n != 1)}" if precision is None else f"up to {n} module{'s' * (n != 1)} for a {precision} render"
        return f"Kerr: compiling kernels for {what}, once: {count}{why}"


def read_manifest(bundle_dir: str = BUNDLE_DIR) -> dict | None:
    path = os.path.join(bundle_dir, MANIFEST)
    if not os.path.exists(path):
        return None
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def _copy_atomic(src: str, dst: str) -> None:
    """Copy so that a worker sharing the cache never sees half a file."""
    tmp = f"{dst}.tmp{os.getpid()}"
    shutil.copyfile(src, tmp)
    os.replace(tmp, dst)


def install(device=None, bundle_dir: str = BUNDLE_DIR, modules=None, package: str = PACKAGE) -> KernelStatus:
    """Put the bundle's binaries for ``device`` into Warp's kernel cache: CPU objects under the
    names Warp looks for; CUDA CUBIN (else PTX) copied there and loaded (:func:`_load_cuda`).

    Must run before the engine's first launch in this process: it sets the modules' CPU flags
    to the bundle's. Cheap when everything is cached already (hashing only). Without a bundle
    (a repository checkout) it only reports what Warp will compile.
    """
    wp.init()
    device = wp.get_device(device)
    modules = engine_modules(cuda=device.is_cuda) if modules is None else modules
    manifest = read_manifest(bundle_dir)
    status = KernelStatus(str(device))
    if manifest is None:
        status.note = "no compiled kernels shipped"
    elif manifest.get("warp") != wp.__version__ or manifest.get("format") != BUNDLE_FORMAT:
        status.note = f"shipped kernels are for Warp {manifest.get('warp')}, this is {wp.__version__}"
        manifest = None
    else:
        set_cpu_flags(modules, manifest.get("cpu_compiler_flags"))
    cache = wp.config.kernel_cache_dir
    for m in modules:
        bd = _block_dim(m, device)
        ident, key = m.get_module_identifier(bd), _key(m, bd, package)
        suffix = _binary_suffix(m, device, bd)
        dest = os.path.join(cache, ident)
        binary, meta = os.path.join(dest, ident + suffix), os.path.join(dest, ident + ".meta")
        if os.path.exists(binary) and os.path.exists(meta):
            status.cached.append(m.name)
            continue
        src = os.path.join(bundle_dir, key)
        if manifest is not None and device.is_cpu:
            if os.path.exists(os.path.join(src, key + suffix)):
                os.makedirs(dest, exist_ok=True)
                _copy_atomic(os.path.join(src, key + ".meta"), meta)
                _copy_atomic(os.path.join(src, key + suffix), binary)  # Warp finds it at the first launch
                status.shipped.append(m.name)
                continue
        elif manifest is not None:
            how = _load_cuda(m, device, src, key, dest, ident, manifest)
            if how is not None:
                getattr(status, how).append(m.name)
                continue
        status.to_compile.append(m.name)
    if status.to_compile and manifest is not None and not status.note:
        status.note = "no shipped binary matches this device"
    return status


def _load_cuda(m, device, src: str, key: str, dest: str, ident: str, manifest: dict) -> str | None:
    """Load the bundle's CUBIN for the device's architecture, else its newest PTX the device
    can run; returns "shipped", "ptx" or None (nothing fits). Warp itself would look for PTX of
    its default architecture when the driver is newer than its CUDA (13.4), CUBIN otherwise; a
    CUBIN for the exact architecture loads on either driver and needs no JIT, so it comes first."""
    candidates = [(device.arch, False, "shipped")] if device.arch in manifest.get("cubin_archs", ()) else []
    candidates += [(a, True, "ptx") for a in sorted(manifest.get("ptx_archs", ()), reverse=True) if a <= device.arch]
    for arch, ptx, how in candidates:
        name = f".sm{arch}.{'ptx' if ptx else 'cubin'}"
        if not os.path.exists(os.path.join(src, key + name)):
            continue
        os.makedirs(dest, exist_ok=True)
        for suffix in (".meta", name):
            if not os.path.exists(os.path.join(dest, ident + suffix)):
                _copy_atomic(os.path.join(src, key + suffix), os.path.join(dest, ident + suffix))
        wp.load_aot_module(m, device, arch=arch, module_dir=dest, use_ptx=ptx)
        return how
    return None


def load(device=None, modules=None, max_workers: int | None = None, precision: str | None = None) -> float:
    """Load (compiling what is not cached) the engine's modules on ``device``, in parallel: all,
    or ``modules``, or those a render of ``precision`` uses (:func:`engine_modules`); returns the
    seconds it took. ``max_workers`` None: one thread per CPU core."""
    device = wp.get_device(device)
    modules = engine_modules(precision, cuda=device.is_cuda) if modules is None else modules
    workers = (os.cpu_count() or 1) if max_workers is None else max_workers
    t0 = time.perf_counter()
    wp.force_load(device=device, modules=modules, max_workers=min(workers, len(modules)))
    return time.perf_counter() - t0


def prepare(device=None, bundle_dir: str = BUNDLE_DIR, max_workers: int | None = None) -> KernelStatus:
    """:func:`install`, then :func:`load` whatever is left: the engine is then ready to render."""
    status = install(device, bundle_dir)
    load(device, max_workers=max_workers)
    return status


# ---------------------------------------------------------------------------------------------
# Build time


def build(out_dir: str, cpu: bool = True, cubin_archs=CUBIN_ARCHS, ptx_archs=PTX_ARCHS,
          max_workers: int | None = None, modules=None, package: str = PACKAGE) -> dict:  # fmt: skip
    """Compile every engine module into a bundle at ``out_dir`` (replaced); returns its manifest.

    Everything is compiled afresh into a scratch kernel cache (Warp's own is left as it was), so
    run it in a process that has not launched the engine's kernels yet. CPU code is for this
    machine's platform only.
    """
    wp.init()
    modules = engine_modules(cuda=bool(cubin_archs or ptx_archs)) if modules is None else modules
    flags = portable_cpu_flags()
    set_cpu_flags(modules, flags)
    saved = wp.config.kernel_cache_dir
    with tempfile.TemporaryDirectory(prefix="kerr_aot_") as scratch:
        wp.config.kernel_cache_dir = scratch
        try:
            return _build(out_dir, modules, package, flags, cpu, cubin_archs, ptx_archs, max_workers)
        finally:
            wp.config.kernel_cache_dir = saved


def _build(out_dir, modules, package, flags, cpu, cubin_archs, ptx_archs, max_workers) -> dict:
    for m in modules:
        if m.execs:
            raise RuntimeError(f"{m.name} is loaded already: build the bundle in a fresh process")
    workers = max_workers or os.cpu_count() or 1
    timings: dict[str, float] = {}
    cpu_modules = [m for m in modules if not _cuda_only(m)]  # the register-capped builds are CUDA's alone
    if cpu:
        timings["cpu"] = load("cpu", cpu_modules, workers)
    jobs = [(m, a, False) for m in modules for a in cubin_archs] + [(m, a, True) for m in modules for a in ptx_archs]
    for m in modules:
        m.get_module_hash(m.options["block_dim"])  # hash once, before threads share the module

    def cuda_job(job):
        m, arch, ptx = job
        wp.compile_aot_module(m, arch=arch, use_ptx=ptx)

    t0 = time.perf_counter()
    with ThreadPoolExecutor(max_workers=workers) as pool:
        list(pool.map(cuda_job, jobs))
    if jobs:
        timings["cuda"] = time.perf_counter() - t0

    shutil.rmtree(out_dir, ignore_errors=True)
    os.makedirs(out_dir)
    cache = wp.config.kernel_cache_dir
    entries = []
    targets = ([("cpu", CPU_BLOCK_DIM)] if cpu else []) + ([("cuda", None)] if jobs else [])
    for m in modules:
        for target, bd in targets:
            if target == "cpu" and _cuda_only(m):
                continue
            bd = m.options["block_dim"] if bd is None else bd
            ident, key = m.get_module_identifier(bd), _key(m, bd, package)
            src, dst = os.path.join(cache, ident), os.path.join(out_dir, key)
            os.makedirs(dst, exist_ok=True)
            files = []
            for name in sorted(os.listdir(src)):
                if name.endswith((".o", ".cubin", ".ptx", ".meta")):
                    shutil.copyfile(os.path.join(src, name), os.path.join(dst, key + name[len(ident) :]))
                    files.append(key + name[len(ident) :])
            entries.append({"module": short_name(m, package), "target": target, "block_dim": bd, "key": key,
                            "kernels": overload_count(m), "files": files})  # fmt: skip
    manifest = {
        "format": BUNDLE_FORMAT,
        "warp": wp.__version__,
        "source": source_digest(),
        "platform": f"{sys.platform}-{platform.machine().lower()}" if cpu else None,
        "cpu_compiler_flags": flags,
        "cubin_archs": list(cubin_archs),
        "ptx_archs": list(ptx_archs),
        "build_seconds": timings,
        "modules": entries,
    }
    with open(os.path.join(out_dir, MANIFEST), "w", encoding="utf-8") as f:
        json.dump(manifest, f, indent=1)
    return manifest


def update(bundle_dir: str, max_workers: int | None = None, modules=None, package: str = PACKAGE) -> list[str]:
    """Recompile, into an existing CUDA bundle (``build --no-cpu``), only the modules whose hash
    changed since it was built, for the same architectures, and remove the modules the engine no
    longer has; returns the recompiled names. A kernel change touches one or two modules: minutes
    instead of the whole build's hour on two cores."""
    manifest = read_manifest(bundle_dir)
    if manifest is None or manifest.get("platform") is not None:
        raise RuntimeError(f"{bundle_dir} is not a CUDA-only bundle (python -m {PACKAGE}.aot build --no-cpu)")
    if manifest.get("warp") != wp.__version__ or manifest.get("format") != BUNDLE_FORMAT:
        raise RuntimeError(f"{bundle_dir} was built by Warp {manifest.get('warp')}: build it again")
    entries = {e["module"]: e for e in manifest["modules"]}
    modules = engine_modules(cuda=True) if modules is None else modules
    name = lambda m: short_name(m, package)  # noqa: E731
    changed = [m for m in modules if entries.get(name(m), {}).get("key") != _key(m, m.options["block_dim"], package)]
    if changed:
        with tempfile.TemporaryDirectory(prefix="kerr_aot_update_") as part:
            out = os.path.join(part, "bundle")
            new = build(out, False, manifest["cubin_archs"], manifest["ptx_archs"], max_workers, changed, package)
            for e in new["modules"]:
                if e["module"] in entries:
                    shutil.rmtree(os.path.join(bundle_dir, entries[e["module"]]["key"]), ignore_errors=True)
                shutil.copytree(os.path.join(out, e["key"]), os.path.join(bundle_dir, e["key"]))
                entries[e["module"]] = e
    names = {name(m) for m in modules}
    for k in sorted(set(entries) - names):  # a module no longer in the engine (renamed, split)
        shutil.rmtree(os.path.join(bundle_dir, entries[k]["key"]), ignore_errors=True)
    manifest["modules"] = [entries[k] for k in sorted(entries) if k in names]
    if package == PACKAGE:
        manifest["source"] = source_digest()
    with open(os.path.join(bundle_dir, MANIFEST), "w", encoding="utf-8") as f:
        json.dump(manifest, f, indent=1)
    return [name(m) for m in changed]


def source_digest() -> str:
    """SHA-256 of the engine's Python sources: bundles built from the same sources may be merged
    (CPU code built here, CUDA code built on a machine with more cores)."""
    root = os.path.dirname(os.path.abspath(__file__))
    h = hashlib.sha256()
    for d, dirs, files in sorted(os.walk(root)):
        dirs[:] = sorted(x for x in dirs if x not in ("_aot", "__pycache__"))
        for name in sorted(f for f in files if f.endswith(".py")):
            path = os.path.join(d, name)
            h.update(os.path.relpath(path, root).replace(os.sep, "/").encode())
            with open(path, "rb") as f:
                h.update(f.read())
    return h.hexdigest()


def bundle_bytes(bundle_dir: str) -> int:
    return sum(os.path.getsize(os.path.join(d, f)) for d, _, fs in os.walk(bundle_dir) for f in fs)


# ---------------------------------------------------------------------------------------------
# Compile report


def compile_report(device: str = "cpu", max_workers: int | None = None) -> dict:
    """Compile each engine module alone into an empty cache (serial: each module's own time),
    then all of them again in parallel into another; Warp's kernel cache is left as it was."""
    wp.init()
    device = wp.get_device(device)
    modules = engine_modules()
    set_cpu_flags(modules, portable_cpu_flags())
    saved = wp.config.kernel_cache_dir
    rows = []
    try:
        with tempfile.TemporaryDirectory(prefix="kerr_compile_") as tmp:
            wp.config.kernel_cache_dir = os.path.join(tmp, "serial")
            for m in modules:
                t0 = time.perf_counter()
                wp.force_load(device=device, modules=[m], max_workers=0)
                seconds = time.perf_counter() - t0
                bd = _block_dim(m, device)
                ident = m.get_module_identifier(bd)
                binary = os.path.join(wp.config.kernel_cache_dir, ident, ident + _binary_suffix(m, device, bd))
                rows.append({"module": short_name(m), "kernels": len(m.kernels), "instances": overload_count(m),
                             "seconds": round(seconds, 3), "binary_bytes": os.path.getsize(binary)})  # fmt: skip
            for m in modules:
                m.unload()
            wp.config.kernel_cache_dir = os.path.join(tmp, "parallel")
            workers = max_workers or os.cpu_count() or 1
            parallel = load(device, modules, workers)
            for m in modules:
                m.unload()  # the next launch loads from the user's cache again
    finally:
        wp.config.kernel_cache_dir = saved
    return {
        "device": str(device),
        "device_name": device.name,
        "warp": wp.__version__,
        "cpu_compiler_flags": portable_cpu_flags() if device.is_cpu else None,
        "modules": rows,
        "serial_seconds": round(sum(r["seconds"] for r in rows), 3),
        "parallel_seconds": round(parallel, 3),
        "parallel_workers": workers,
    }


def nvrtc_report(arch: int = 90, ptx: bool = False) -> dict:
    """Each engine module compiled alone to CUDA code for ``arch`` by NVRTC (no GPU needed; it is
    what Warp runs on the host's CPU when a GPU finds no cached binary), into a scratch cache: the
    seconds and bytes per module. A render that finds nothing compiled loads its modules one after
    another at their first launch, so its wait is the sum over the modules it uses."""
    wp.init()
    modules = engine_modules()
    saved = wp.config.kernel_cache_dir
    rows = []
    try:
        with tempfile.TemporaryDirectory(prefix="kerr_nvrtc_") as tmp:
            wp.config.kernel_cache_dir = tmp
            for m in modules:
                t0 = time.perf_counter()
                wp.compile_aot_module(m, arch=arch, use_ptx=ptx)
                seconds = time.perf_counter() - t0
                ident = m.get_module_identifier(m.options["block_dim"])
                binary = os.path.join(tmp, ident, f"{ident}.sm{arch}.{'ptx' if ptx else 'cubin'}")
                rows.append({"module": short_name(m), "instances": overload_count(m), "seconds": round(seconds, 3),
                             "binary_bytes": os.path.getsize(binary)})  # fmt: skip
    finally:
        wp.config.kernel_cache_dir = saved
    return {"compiler": "nvrtc", "arch": arch, "ptx": ptx, "warp": wp.__version__, "cpu_count": os.cpu_count(),
            "modules": rows, "serial_seconds": round(sum(r["seconds"] for r in rows), 3)}  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog=f"python -m {PACKAGE}.aot", description="Ahead-of-time compiled kernels.")
    sub = ap.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="compile every engine module into a bundle directory")
    b.add_argument("--out", required=True)
    b.add_argument("--no-cpu", action="store_true", help="CUDA code only (another platform's bundle)")
    b.add_argument("--cuda-arch", type=int, nargs="*", default=list(CUBIN_ARCHS), help="CUBIN architectures")
    b.add_argument("--ptx-arch", type=int, nargs="*", default=list(PTX_ARCHS), help="PTX architectures")
    b.add_argument("--workers", type=int, default=None)
    u = sub.add_parser("update", help="recompile into a CUDA bundle only the modules changed since it was built")
    u.add_argument("bundle")
    u.add_argument("--workers", type=int, default=None)
    r = sub.add_parser("compile-report", help="each module's compile time, as JSON")
    r.add_argument("--out", required=True)
    r.add_argument("--device", default="cpu")
    r.add_argument("--workers", type=int, default=None)
    r.add_argument("--nvrtc-arch", type=int, default=None,
                   help="instead: each module's CUDA compile for this architecture by NVRTC, no GPU needed")
    args = ap.parse_args(argv)
    if args.command == "build":
        manifest = build(args.out, not args.no_cpu, args.cuda_arch, args.ptx_arch, args.workers)
        print(f"bundle {args.out}: {len(manifest['modules'])} module variants, {bundle_bytes(args.out)} bytes, "
              f"build {manifest['build_seconds']}")  # fmt: skip
        return 0
    if args.command == "update":
        changed = update(args.bundle, args.workers)
        print(f"bundle {args.bundle}: recompiled {', '.join(changed) or 'nothing (up to date)'}")
        return 0
    report = nvrtc_report(args.nvrtc_arch) if args.nvrtc_arch else compile_report(args.device, args.workers)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w", encoding="utf-8") as f:
        json.dump(report, f, indent=1)
    if args.nvrtc_arch:
        for row in report["modules"]:
            print(f"{row['module']:18s} {row['instances']:2d} kernels {row['seconds']:7.2f} s {row['binary_bytes']:9d} B")
        print(f"serial {report['serial_seconds']:.2f} s (NVRTC, sm_{args.nvrtc_arch}, {report['cpu_count']} cores here)")
        return 0
    for row in report["modules"]:
        print(f"{row['module']:14s} {row['instances']:2d} kernels {row['seconds']:7.2f} s {row['binary_bytes']:9d} B")
    print(f"serial {report['serial_seconds']:.2f} s, parallel ({report['parallel_workers']} workers) "
          f"{report['parallel_seconds']:.2f} s on {report['device_name']}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
