"""First bake on an empty Warp kernel cache, with and without the shipped (AOT) kernels.

    python -m bench.first_bake --device cuda:0 --out out/first_bake.json [--build] [--no-jit | --no-shipped]

Needs only numpy and Warp. Each case runs in its own process with a fresh, empty kernel cache
(``KERR_WARP_CACHE`` pointed at a new temporary directory), so nothing compiled earlier counts:

* ``shipped``: ``kernels.aot.install`` (copy the bundle's binaries into the cache), the
  render's precision's modules loaded in parallel (as the add-on's warm-up does before a bake of
  that precision), then a grid render twice: the first bake and a warm one;
* ``jit`` (unless ``--no-jit``): no bundle, so Warp compiles; the same renders.

``--build`` first makes the bundle (``python -m kernels.aot build``) for the device under test
(CPU code, or CUBIN for this GPU's architecture only, which is what the timing needs) into a
temporary directory; otherwise ``--bundle`` (default ``kernels/_aot``) must hold one.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

from bench.common import commit

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import kernels
from kernels import aot
import warp as wp
device, bundle, width, height, precision = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
t_import = time.perf_counter() - t0
t = time.perf_counter()
status = aot.install(device, bundle)
t_install = time.perf_counter() - t
t = time.perf_counter()
aot.load(device, precision=precision)  # what a bake of this precision waits for (kerr_addon/warmup.py)
t_load = time.perf_counter() - t
settings = kernels.RenderSettings(width=width, height=height, method="grid", precision=precision, device=device)
renders = []
for _ in range(2):
    t = time.perf_counter()
    kernels.render(kernels.preset("thesis"), settings)
    wp.synchronize()
    renders.append(time.perf_counter() - t)
print(json.dumps({"device_name": wp.get_device(device).name, "import_s": t_import, "install_s": t_install,
    "load_s": t_load, "first_render_s": renders[0], "warm_render_s": renders[1],
    "first_bake_s": t_install + t_load + renders[0], "extra_s": t_install + t_load + renders[0] - renders[1],
    "shipped": status.shipped, "ptx": status.ptx, "compiled": status.to_compile, "note": status.note}))
"""


def child_env(cache: str) -> dict:
    """The environment of a child process: this checkout first on the path, its own kernel cache."""
    path = os.pathsep.join(filter(None, [REPO, os.environ.get("PYTHONPATH")]))
    return dict(os.environ, KERR_WARP_CACHE=cache, PYTHONPATH=path)


def run_case(device: str, bundle: str, args) -> dict:
    with tempfile.TemporaryDirectory(prefix="kerr_cache_") as cache:
        env = child_env(cache)
        done = subprocess.run([sys.executable, "-c", CHILD, device, bundle, str(args.width), str(args.height), args.precision],
                              capture_output=True, text=True, env=env, cwd=REPO)  # fmt: skip
    if done.returncode != 0:
        raise RuntimeError(f"case failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", required=True)
    ap.add_argument("--bundle", default=os.path.join(REPO, "kernels", "_aot"))
    ap.add_argument("--build", action="store_true", help="build a bundle for this device first")
    ap.add_argument("--no-jit", action="store_true", help="skip the case without shipped kernels")
    ap.add_argument("--no-shipped", action="store_true", help="skip the case with shipped kernels")
    ap.add_argument("--width", type=int, default=64)
    ap.add_argument("--height", type=int, default=32)
    ap.add_argument("--precision", default="float32")
    args = ap.parse_args(argv)
    report = {"device": args.device, "commit": commit(), "width": args.width, "height": args.height, "precision": args.precision}
    with tempfile.TemporaryDirectory(prefix="kerr_bundle_") as tmp:
        bundle = args.bundle
        if args.build and not args.no_shipped:
            bundle = os.path.join(tmp, "aot")
            cmd = [sys.executable, "-m", "kernels.aot", "build", "--out", bundle]
            if args.device == "cpu":
                cmd += ["--cuda-arch", "--ptx-arch"]
            else:
                import warp as wp

                arch = wp.get_device(args.device).arch
                cmd += ["--no-cpu", "--cuda-arch", str(arch), "--ptx-arch"]
            with tempfile.TemporaryDirectory(prefix="kerr_cache_") as cache:
                env = child_env(cache)
                done = subprocess.run(cmd, env=env, cwd=REPO, capture_output=True, text=True)
            if done.returncode != 0:
                print(done.stderr[-3000:], file=sys.stderr)
                return 1
            report["build"] = done.stdout.strip().splitlines()[-1]
        if not args.no_shipped:
            report["shipped"] = run_case(args.device, bundle, args)
        if not args.no_jit:
            report["jit"] = run_case(args.device, os.path.join(tmp, "none"), args)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w", encoding="utf-8") as f:
        json.dump(report, f, indent=1)
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
