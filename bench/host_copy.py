"""How fast a frame leaves the device: the ways of copying a 4K RGBA beauty to the host, side by
side in one run (the frame should stay on the device until it is written, then go in one
copy, in the output's format).

    python -m bench.host_copy --device cuda:0 --width 4096 --height 2048 --out out/host_copy.json

Cases, each warm, best of ``--repeat``:
  numpy            ``wp.array.numpy()`` as ``to_host`` does: a fresh pageable host array each frame
  pinned           ``wp.copy`` into a page-locked host buffer allocated once, read as a numpy view
  pinned_half      float32 → float16 on the device, then into a pinned half buffer (half the bytes)
  pinned_then_own  pinned, then ``np.copy`` into a fresh array the caller may keep
  pinned_alloc     allocating the pinned buffer itself (what a pool of them avoids per frame)
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np
import warp as wp

from bench.common import commit
from kernels.transfer import to_half  # the conversion a render uses


def best_ms(fn, repeat: int, device) -> float:
    times = []
    for _ in range(repeat):
        wp.synchronize_device(device)
        t = time.perf_counter()
        fn()
        wp.synchronize_device(device)
        times.append(1e3 * (time.perf_counter() - t))
    return min(times)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--width", type=int, default=4096)
    p.add_argument("--height", type=int, default=2048)
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    wp.init()
    dev = wp.get_device(args.device)
    n = args.width * args.height
    src = wp.array(np.random.default_rng(1).random((n, 4), dtype=np.float32), dtype=wp.vec4f, device=dev)
    half = wp.empty(n, dtype=wp.vec4h, device=dev)
    pinned = wp.empty(n, dtype=wp.vec4f, device="cpu", pinned=dev.is_cuda)
    pinned_h = wp.empty(n, dtype=wp.vec4h, device="cpu", pinned=dev.is_cuda)
    to_half(src, half)  # compile before timing

    def copy_half():
        to_half(src, half)
        wp.copy(pinned_h, half)

    cases = {
        "numpy": lambda: src.numpy(),
        "pinned": lambda: wp.copy(pinned, src),
        "pinned_half": copy_half,
        "pinned_then_own": lambda: (wp.copy(pinned, src), wp.synchronize_device(dev), np.copy(pinned.numpy())),
        "pinned_alloc": lambda: wp.empty(n, dtype=wp.vec4f, device="cpu", pinned=dev.is_cuda),
    }
    got = {name: best_ms(fn, args.repeat, dev) for name, fn in cases.items()}
    mb = n * 16 / 2**20
    report = {"device": args.device, "card": dev.name, "commit": commit(), "width": args.width, "height": args.height,
              "beauty_mib": mb, "best_ms": got, "repeat": args.repeat,
              "gib_per_s": {k: mb / 1024 / (v / 1e3) for k, v in got.items() if k != "pinned_alloc"}}  # fmt: skip
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w", encoding="utf-8") as f:
        json.dump(report, f, indent=1)
    for k, v in got.items():
        print(f"{k:16s} {v:8.2f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
