"""Dump the renders that tools/render_hashes.py fingerprints (beauty and every AOV, float32) to
one .npz, from the engine under ``--root`` (the code today, or an old checkout such as the
lent-GPU stage's /tmp/before), so two engines can be compared by size, not only by hash
(tools/device/render_diff.py). Needs only numpy and Warp.

    python3 tools/device/render_dump.py --root /tmp/before --cubin --device cuda:0 --out /tmp/before.npz
"""

from __future__ import annotations

import argparse
import os
import sys


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--root", default=os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))),
                   help="the engine's checkout (its kernels/ and tools/render_hashes.py are used)")  # fmt: skip
    p.add_argument("--device", default="cpu")
    p.add_argument("--size", default="128x64", help="WIDTHxHEIGHT (render_hashes' default)")
    p.add_argument("--cubin", action="store_true", help="load CUBIN compiled ahead (the old checkout's kernel cache)")
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    root = os.path.abspath(args.root)
    sys.path[:0] = [root, os.path.join(root, "tools")]
    import numpy as np
    import warp as wp

    if args.cubin:
        wp.config.cuda_output = "cubin"
    import render_hashes as H  # the checkout's own list of scenes, methods and precisions
    from kernels import RenderSettings, render

    if hasattr(H, "install_shipped_kernels"):
        H.install_shipped_kernels(args.device)
    w, h = (int(x) for x in args.size.lower().split("x"))
    arrays = {}
    for name in H.SCENES:
        for method in H.METHODS:
            for precision in H.PRECISIONS:
                res = render(H.scene_of(name), RenderSettings(width=w, height=h, method=method, precision=precision, device=args.device))
                key = f"{name}/{method}/{precision}"
                arrays[f"{key}:beauty"] = np.asarray(res.beauty, np.float32)
                arrays.update({f"{key}:{k}": np.asarray(v, np.float32) for k, v in res.aovs.items()})
    np.savez(args.out, **arrays)
    print(f"wrote {args.out}: {len(arrays)} channels from {root}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
