"""Statistics of a render reduced on the device: fate counts and step counts, a few numbers back.

``ray_stats`` counts the fates and steps of traced records (every ray, or the grid's traced
points); ``frame_stats`` those of a grid frame's pixels (its dominant fate and interpolated steps).
Threads add into ``BINS`` rows of partial sums (thread i into row i mod BINS), so that millions
of atomics do not queue on one address; the host adds the rows.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import warp as wp

from .enums import Fate
from .tracer import RayRecord
from .variant import MODULE_OPTIONS, precision_kernel

wp.set_module_options(MODULE_OPTIONS)  # forward only, portable CPU target (variant.py)

N_FATES = len(Fate)
BINS = 1024


@precision_kernel(lambda t: {"rays": wp.array(dtype=RayRecord[t.name])})
def ray_stats_kernel(
    rays: wp.array(dtype=Any), point_level: wp.array(dtype=wp.int32), masked: int,
    counts: wp.array2d(dtype=wp.int64), steps_max: wp.array(dtype=wp.int32),
):  # fmt: skip
    """counts[bin, fate] += 1 and counts[bin, N_FATES] += steps for each record (with ``masked``,
    only those whose ``point_level`` ≥ 0); steps_max[bin] = the largest step count."""
    i = wp.tid()
    if masked != 0:
        if point_level[i] < 0:
            return
    r = rays[i]
    b = i % BINS
    wp.atomic_add(counts, b, r.fate, wp.int64(1))
    wp.atomic_add(counts, b, N_FATES, wp.int64(r.steps))
    wp.atomic_max(steps_max, b, r.steps)


@wp.kernel
def frame_stats_kernel(aov: wp.array2d(dtype=wp.float32), counts: wp.array2d(dtype=wp.int64), steps: wp.array2d(dtype=wp.float64)):
    """The grid frame's AOV rows 0 (dominant fate) and 5 (interpolated steps): fate counts, the sum
    of steps (steps[bin, 0]) and their largest value (steps[bin, 1])."""
    t = wp.tid()
    b = t % BINS
    wp.atomic_add(counts, b, int(aov[0, t]), wp.int64(1))
    s = wp.float64(aov[5, t])
    wp.atomic_add(steps, b, 0, s)
    wp.atomic_max(steps, b, 1, s)


def _fractions(counts: np.ndarray, n: int) -> dict[str, float]:
    n = max(n, 1)
    return {f"{f.label}_fraction": float(counts[int(f)]) / n for f in Fate}


def ray_stats(rays: wp.array, n: int, point_level: wp.array | None = None) -> dict[str, Any]:
    """Fate fractions, mean and largest steps of the first ``n`` records (with ``point_level``:
    of the traced lattice points among them)."""
    dev = rays.device
    counts = wp.zeros((BINS, N_FATES + 1), dtype=wp.int64, device=dev)
    steps_max = wp.zeros(BINS, dtype=wp.int32, device=dev)
    masked = point_level is not None
    level = point_level if masked else wp.zeros(1, dtype=wp.int32, device=dev)
    wp.launch(ray_stats_kernel[RayRecord.precision_of(rays)], dim=n, inputs=[rays, level, int(masked)], outputs=[counts, steps_max], device=dev)
    c = counts.numpy().sum(axis=0)
    total = int(c[:N_FATES].sum())
    s = _fractions(c, total)
    s["mean_steps"] = float(c[N_FATES]) / total if total else 0.0
    s["max_steps"] = int(steps_max.numpy().max())
    return s


def frame_stats(aov: wp.array) -> dict[str, Any]:
    """Fate fractions and steps of a grid frame's pixels (``GridFrame.aov``)."""
    dev = aov.device
    n = aov.shape[1]
    counts = wp.zeros((BINS, N_FATES), dtype=wp.int64, device=dev)
    steps = wp.zeros((BINS, 2), dtype=wp.float64, device=dev)
    wp.launch(frame_stats_kernel, dim=n, inputs=[aov], outputs=[counts, steps], device=dev)
    s = _fractions(counts.numpy().sum(axis=0), n)
    st = steps.numpy()
    s["mean_steps"] = float(st[:, 0].sum()) / n if n else 0.0
    s["max_steps"] = int(st[:, 1].max())
    return s


__all__ = ["frame_stats", "ray_stats"]
