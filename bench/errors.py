"""How far a render is from its reference: the measures every benchmark and sweep here shares.

- :data:`REFERENCE`: the render every accuracy figure is measured against (float64, tolerance
  1e-12, one geodesic per pixel), traced in the same run as what it judges.
- :func:`image_error`: of a beauty, |Δ| of the 8-bit sRGB previews as written by
  ``kernels.io.to_preview`` (values in 0..1): mean, p99 and PSNR (dB).
- :func:`angle_between`: the great-circle angle between two sky directions, by the haversine form.
- :func:`off_edge`: the pixels whose 3×3 neighbourhood has one fate (a fate change there is a
  wrong image, not an edge moved by a fraction of a pixel).
"""

from __future__ import annotations

import math

import numpy as np

from kernels.io import to_preview

REFERENCE = {"method": "pixel", "precision": "float64", "tolerance": 1e-12, "samples": 1}


def image_error(test: np.ndarray, reference: np.ndarray) -> dict[str, float]:
    """Mean / p99 |Δ| and PSNR (dB) between the 8-bit sRGB previews, values scaled to 0..1."""
    a = to_preview(test).astype(np.float64) / 255.0
    b = to_preview(reference).astype(np.float64) / 255.0
    d = np.abs(a - b)
    mse = float(np.mean(d * d))
    return {
        "mean_abs": float(d.mean()),
        "p99_abs": float(np.percentile(d, 99.0)),
        "psnr_db": float("inf") if mse == 0.0 else 10.0 * math.log10(1.0 / mse),
    }


def angle_between(t1, p1, t2, p2) -> np.ndarray:
    """Great-circle angle in float64 by the haversine form (arccos of a dot product loses half the
    digits for small angles: in float32 it reported 2.6e-4 rad for directions equal to 3e-7)."""
    t1, p1, t2, p2 = (np.asarray(x, np.float64) for x in (t1, p1, t2, p2))
    h = np.sin(0.5 * (t1 - t2)) ** 2 + np.sin(t1) * np.sin(t2) * np.sin(0.5 * (p1 - p2)) ** 2
    return 2.0 * np.arcsin(np.sqrt(np.clip(h, 0.0, 1.0)))


def off_edge(fate: np.ndarray) -> np.ndarray:
    """Pixels whose 3×3 neighbourhood has one fate (columns wrap: a 360° image)."""
    same = np.ones(fate.shape, bool)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            nb = np.roll(fate, dx, 1)
            nb = np.roll(nb, dy, 0) if dy else nb
            same &= nb == fate
    same[0, :] = same[-1, :] = False  # rows do not wrap
    return same


__all__ = ["REFERENCE", "angle_between", "image_error", "off_edge"]
