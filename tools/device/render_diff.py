"""How much two engines' renders differ, channel by channel (two tools/device/render_dump.py
files): elements that differ, the largest absolute difference and the largest relative to the
channel's magnitude; for the beauty also in 8-bit sRGB steps. Exit 0 always: a report.

    python3 tools/device/render_diff.py before.npz after.npz [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))


def compare(a: dict, b: dict) -> dict:
    from kernels.io import srgb8_float32

    out = {}
    for key in sorted(set(a) | set(b)):
        if key not in a or key not in b or a[key].shape != b[key].shape:
            out[key] = {"missing_or_reshaped": True}
            continue
        x, y = a[key].astype(np.float64), b[key].astype(np.float64)
        both = np.isfinite(x) & np.isfinite(y)
        same = (x == y) | (np.isnan(x) & np.isnan(y))
        d = np.abs(x - y)[both]
        scale = max(float(np.abs(x[both]).max(initial=0.0)), 1e-30)
        row = {"differ": int((~same).sum()), "of": int(x.size), "max_abs": float(d.max(initial=0.0)),
               "max_rel_to_channel": float(d.max(initial=0.0)) / scale}  # fmt: skip
        if key.endswith(":beauty"):
            s8 = lambda v: srgb8_float32(v[..., :3]).astype(int)  # noqa: E731
            row["srgb8_max_steps"] = int(np.abs(s8(a[key]) - s8(b[key])).max(initial=0))
        out[key] = row
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("before")
    p.add_argument("after")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    with np.load(args.before) as fa, np.load(args.after) as fb:
        rows = compare(dict(fa), dict(fb))
    for key, row in rows.items():
        if row.get("differ", 1):
            print(f"{key:45s} {json.dumps(row)}")
    n = sum(1 for r in rows.values() if r.get("differ", 1))
    print(f"{n} of {len(rows)} channels differ")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
