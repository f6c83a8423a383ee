"""Compile every Warp module of an engine checkout (any commit) to sm_90 CUBIN, with NVRTC and no
GPU, into Warp's kernel cache at $WARP_CACHE_PATH: a GPU machine given that cache (and
``wp.config.cuda_output = "cubin"``) runs the old engine without compiling. It finds the modules
itself, as kernels.aot.engine_modules does, because an old checkout has no kernels.aot.

    WARP_CACHE_PATH=.device/before/cache python tools/device/compile_commit.py .device/before [--workers 2]
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys
import time
from concurrent.futures import ThreadPoolExecutor


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", help="the checkout whose kernels/ package is compiled")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    if not os.environ.get("WARP_CACHE_PATH"):
        print("set WARP_CACHE_PATH to the cache folder to fill", file=sys.stderr)
        return 2
    sys.path.insert(0, os.path.abspath(args.root))
    import warp as wp

    wp.init()
    pkg = importlib.import_module("kernels")
    names = ["kernels"] + [i.name for i in pkgutil.walk_packages(pkg.__path__, "kernels.") if not i.name.endswith("__main__")]
    modules = {}
    for name in names:
        for v in vars(importlib.import_module(name)).values():
            if isinstance(v, wp.Kernel):
                modules[v.module.name] = v.module
    for m in modules.values():
        m.get_module_hash(m.options["block_dim"])  # hash once, before threads share the modules
    t = time.perf_counter()
    with ThreadPoolExecutor(args.workers) as pool:
        list(pool.map(lambda m: wp.compile_aot_module(m, arch=90, use_ptx=False), modules.values()))
    print(f"compiled {sorted(modules)} for sm_90 in {time.perf_counter() - t:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
