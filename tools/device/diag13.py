"""Lent-GPU diagnostic (session 13): do the two trace kernels (trace_kernel, params by value;
trace_count_kernel, params and count on the device) give the same rays bitwise on this device?
On an H200 the grid built without readbacks (trace_count_kernel) differed from the one built with
them (trace_kernel) in steps and sky angles, with the same fates.   python3 tools/device/diag13.py cuda:0"""
import os
import sys

sys.path.insert(0, os.getcwd())
import numpy as np  # noqa: E402
import warp as wp  # noqa: E402

from kernels import RenderSettings, preset  # noqa: E402
from kernels.projection import pixel_looks  # noqa: E402
from kernels.resolved import resolve  # noqa: E402
from kernels.tracer import RayBatch, TraceParams, Tracer  # noqa: E402
from kernels.variant import resolve_variant  # noqa: E402

device = sys.argv[1] if len(sys.argv) > 1 else "cuda:0"
for precision in ("float32", "float64"):
    v = resolve_variant(device, precision)
    tracer = Tracer(resolve(preset("thesis"), v, 1e-8 if precision == "float64" else 1e-5))
    looks = pixel_looks(v, RenderSettings(width=256, height=128, device=device, precision=precision))
    n = looks.shape[0]
    a = tracer.trace(looks).numpy()
    params = wp.empty(1, dtype=v.struct(TraceParams), device=v.device)
    params.fill_(tracer.params)
    count = wp.array([n], dtype=wp.int32, device=v.device)
    b = tracer.trace_counted(looks, count, RayBatch.allocate(n, v, through=tracer.through), params).numpy()
    for name in a:
        x, y = np.asarray(a[name], np.float64).reshape(n, -1), np.asarray(b[name], np.float64).reshape(n, -1)
        same = (x == y) | (np.isnan(x) & np.isnan(y))
        rel = np.abs(x - y) / np.maximum(np.abs(x), 1e-300)
        print(f"{precision} {name}: {int((~same.all(axis=1)).sum())} of {n} rays differ, max rel {np.nanmax(np.where(same, 0, rel)):.3g}")
