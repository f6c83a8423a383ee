"""Stereo measurements for docs/STEREO.md: cost of a stereo frame against mono, the disparity of
the disk's inner edge at the thesis scene, and the warped pair's disparity error against the
physical pair (across the image and near the shadow edge).

    python -m bench.stereo --out docs/bench/<day>_cpu_stereo.json [--device cpu] [--size 512x256]

The true disparity of a mono pixel is where its eye sees the same thing, found in the eye's own
render: the same disk point (disk r, φ as a point of the plane) or the same sky direction
(θ∞, φ∞ as a unit vector), searched in a window of rows j−1..j+1 and ±``reach`` columns, then
refined to sub-pixel by one Gauss–Newton step on the eye image's central differences; the
candidate taken is the nearest in the image whose feature lies within 1.5 pixels' change of the
mono pixel's (a farther one can be another lensed image of the same disk point). A match
whose residual is above a tenth of a pixel's change is dropped (another lensed image, an edge).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from dataclasses import replace

import numpy as np

from bench.common import commit, write_json
from kernels import RenderSettings, preset, render
from kernels.enums import Fate
from kernels.stereo import Stereo, render_stereo, render_warped, warped_focal_px

HOLE_UNITS = 10.0  # the horizon's diameter in Blender units
IPD_UNITS = 0.065  # a human interocular distance in the same units (m)


def features(aovs: dict) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) feature vectors (disk point (x, y, 0) in M; sky direction × 100 M) and the fate."""
    fate = aovs["fate"].astype(int)
    r, ph = aovs["disk.r"].astype(np.float64), aovs["disk.phi"].astype(np.float64)
    th, sp = aovs["sky.theta"].astype(np.float64), aovs["sky.phi"].astype(np.float64)
    disk = np.stack([r * np.cos(ph), r * np.sin(ph), np.zeros_like(r)], -1)
    sky = 100.0 * np.stack([np.sin(th) * np.cos(sp), np.sin(th) * np.sin(sp), np.cos(th)], -1)
    return np.where((fate == int(Fate.DISK))[..., None], disk, sky), fate


def true_disparity(mono: dict, eye: dict, reach: int) -> np.ndarray:
    """(H, W): x in the eye's image minus x in the mono image (pixels) of what each mono pixel
    sees on the disk or the sky; NaN where no match (module docstring)."""
    fm, fate_m = features(mono)
    fe, fate_e = features(eye)
    h, w = fate_m.shape
    out = np.full((h, w), np.nan)
    best = np.full((h, w), np.inf)
    pick = np.zeros((h, w, 2), int)
    jj, ii = np.mgrid[0:h, 0:w]
    step_m = np.maximum(np.linalg.norm(np.gradient(fm, axis=1), axis=-1), np.linalg.norm(np.gradient(fm, axis=0), axis=-1))
    offsets = sorted(((dj, di) for dj in (-1, 0, 1) for di in range(-reach, reach + 1)), key=lambda o: (abs(o[1]), abs(o[0])))
    for dj, di in offsets:  # the nearest candidate in the image that is within a pixel's change: not another lensed image
        j2, i2 = jj + dj, ii + di
        ok = (j2 >= 1) & (j2 < h - 1) & (i2 >= 1) & (i2 < w - 1) & ~np.isfinite(best)
        j2c, i2c = np.clip(j2, 0, h - 1), np.clip(i2, 0, w - 1)
        same = ok & (fate_e[j2c, i2c] == fate_m) & np.isin(fate_m, (int(Fate.DISK), int(Fate.ESCAPED)))
        dist = np.where(same, np.linalg.norm(fe[j2c, i2c] - fm, axis=-1), np.inf)
        take = dist <= 1.5 * step_m
        best[take] = dist[take]
        pick[take] = np.stack([j2c, i2c], -1)[take]
    found = np.isfinite(best)
    pj, pi = pick[..., 0], pick[..., 1]
    gx = 0.5 * (fe[pj, np.minimum(pi + 1, w - 1)] - fe[pj, np.maximum(pi - 1, 0)])
    gy = 0.5 * (fe[np.minimum(pj + 1, h - 1), pi] - fe[np.maximum(pj - 1, 0), pi])
    jac = np.stack([gx, gy], -1)  # (H, W, 3, 2)
    res = fm - fe[pj, pi]
    jtj = np.einsum("...ka,...kb->...ab", jac, jac)
    jtr = np.einsum("...ka,...k->...a", jac, res)
    det = jtj[..., 0, 0] * jtj[..., 1, 1] - jtj[..., 0, 1] ** 2
    good = found & (det > 1e-18)
    dx = np.where(good, (jtj[..., 1, 1] * jtr[..., 0] - jtj[..., 0, 1] * jtr[..., 1]) / np.where(good, det, 1.0), 0.0)
    dy = np.where(good, (jtj[..., 0, 0] * jtr[..., 1] - jtj[..., 0, 1] * jtr[..., 0]) / np.where(good, det, 1.0), 0.0)
    step = np.linalg.norm(gx, axis=-1)
    after = np.linalg.norm(res - gx * dx[..., None] - gy * dy[..., None], axis=-1)
    good &= (np.abs(dx) <= 1.0) & (np.abs(dy) <= 1.0) & (after <= 0.1 * np.maximum(step, 1e-12))
    out[good] = (pi + dx - ii)[good]
    return out


def shadow_edges(fate: np.ndarray) -> np.ndarray:
    """(H, 2): x of the left and right shadow edge per row (pixel boundaries; NaN: no shadow)."""
    hor = fate == int(Fate.HORIZON)
    out = np.full((fate.shape[0], 2), np.nan)
    for j, row in enumerate(hor):  # measurement only (not a render path): one row at a time
        idx = np.nonzero(row)[0]
        if idx.size:
            out[j] = idx[0], idx[-1] + 1.0
    return out


def stats(a: np.ndarray) -> dict:
    a = a[np.isfinite(a)]
    if a.size == 0:
        return {"n": 0}
    return {"n": int(a.size), "mean": float(a.mean()), "mean_abs": float(np.abs(a).mean()),
            "median_abs": float(np.median(np.abs(a))), "p99_abs": float(np.percentile(np.abs(a), 99)), "max_abs": float(np.abs(a).max())}


def near_shadow(fate: np.ndarray, px: int) -> np.ndarray:
    hor = fate == int(Fate.HORIZON)
    near = hor.copy()
    for _ in range(px):
        grown = near.copy()
        grown[1:] |= near[:-1]
        grown[:-1] |= near[1:]
        grown[:, 1:] |= near[:, :-1]
        grown[:, :-1] |= near[:, 1:]
        near = grown
    return near & ~hor


def timed(fn, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(1e3 * (time.perf_counter() - t0))
    return float(np.median(times)), out


def measure(scene, settings, ipd: float, repeat: int, timings_only: bool = False) -> dict:
    """Cost of mono, physical eyes and warped stereo; with the disparities and the warped pair's
    errors unless ``timings_only`` (the host-side search of :func:`true_disparity` visits
    3 × (2·reach + 1) offsets over the whole image: hours at 4096×2048 for an IPD of 2 M)."""
    rig = Stereo(ipd=ipd)  # off-axis, convergence at the camera's r: zero disparity at the hole
    mono_ms, mono = timed(lambda: render(scene, settings), repeat)
    eyes_ms, eyes = timed(lambda: render_stereo(scene, settings, rig, "eyes"), repeat)
    warped_ms, warped = timed(lambda: render_stereo(scene, settings, rig, "warped"), repeat)
    fate = mono.aovs["fate"].astype(int)
    rays = {"mono": int(fate.size), "eyes": 2 * int(fate.size), "warped": int(fate.size)}
    ms = {"mono": mono_ms, "eyes": eyes_ms, "warped": warped_ms,
          "warped_trace": warped["left"].stats["trace_ms"], "warped_warp": warped["left"].stats["warp_ms"]}  # fmt: skip
    if timings_only:
        return {"ipd_M": ipd, "rays": rays, "ms": ms}
    thesis_bg = render_warped(scene, settings, rig, background="infinity")  # the thesis' constant sky offset
    f = warped_focal_px(settings)
    reach = int(math.ceil(f * 0.5 * ipd / 5.0)) + 3  # the largest disparity: a disk point 5 M away
    near = near_shadow(fate, 3)
    disk, sky = fate == int(Fate.DISK), fate == int(Fate.ESCAPED)
    out = {"ipd_M": ipd, "focal_px": f, "rays": rays, "ms": ms, "eyes": {}}
    for eye in ("left", "right"):
        true = true_disparity(mono.aovs, eyes[eye].aovs, reach)
        est = warped[eye].aovs["disparity"]
        err = est - true
        err_inf = thesis_bg[eye].aovs["disparity"] - true
        inner = disk & (mono.aovs["disk.r"] < scene.disk.r_in + 0.5)
        edges_phys = shadow_edges(eyes[eye].aovs["fate"].astype(int))
        edges_mono = shadow_edges(fate)
        j = np.arange(fate.shape[0])
        edge_shift = np.full_like(edges_mono, np.nan)
        for k in range(2):  # the warp moves the edge by the disparity of the shadow pixel at it
            ok = np.isfinite(edges_mono[:, k])
            x = np.clip(edges_mono[ok, k].astype(int) - k, 0, fate.shape[1] - 1)
            edge_shift[ok, k] = edges_mono[ok, k] + est[j[ok], x]
        out["eyes"][eye] = {
            "true_disparity": {"disk": stats(true[disk]), "sky": stats(true[sky]), "disk_inner_edge": stats(true[inner]),
                               "near_shadow_3px": stats(true[near])},
            "warped_error": {"disk": stats(err[disk & ~near]), "sky": stats(err[sky & ~near]), "disk_inner_edge": stats(err[inner]),
                             "near_shadow_3px": stats(err[near]), "all": stats(err)},
            "warped_error_sky_at_infinity": {"sky": stats(err_inf[sky & ~near]), "near_shadow_3px": stats(err_inf[near & sky])},
            "matched_fraction": float(np.isfinite(true[disk | sky]).mean()),
            "shadow_edge_px": {"physical_minus_mono": stats((edges_phys - edges_mono).ravel()),
                               "warped_minus_physical": stats((edge_shift - edges_phys).ravel())},
            "beauty_mean_abs": {"warped_vs_physical": float(np.abs(warped[eye].beauty - eyes[eye].beauty)[..., :3].mean()),
                                "mono_vs_physical": float(np.abs(mono.beauty - eyes[eye].beauty)[..., :3].mean())},
        }
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True)
    p.add_argument("--device", default="cpu")
    p.add_argument("--size", default="512x256")
    p.add_argument("--fov", type=float, default=30.0)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--timings-only", action="store_true", help="cost only, no disparity analysis (for large sizes)")
    a = p.parse_args(argv)
    w, h = (int(v) for v in a.size.split("x"))
    scene = preset("thesis")
    settings = RenderSettings(width=w, height=h, projection="pinhole", fov_deg=a.fov, device=a.device)
    r_plus = 1.0 + math.sqrt(1.0 - scene.spin**2)
    units_per_m = HOLE_UNITS / (2.0 * r_plus)
    human = IPD_UNITS / units_per_m
    small = replace(settings, width=16, height=8)
    for mode in ("eyes", "warped"):  # compile outside the timings
        render_stereo(scene, small, Stereo(ipd=1.0), mode)
    result = {
        "what": "stereo cost and disparity, bench/stereo.py", "created": time.strftime("%Y-%m-%d"),
        "commit": commit(),
        "device": a.device, "cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
        "scene": "thesis preset (a = 0.999, camera (50, 0.45 pi, 0), disk 6-40 M)",
        "settings": {"width": w, "height": h, "projection": "pinhole", "fov_deg": a.fov, "precision": settings.precision},
        "rig": "off-axis, convergence at the camera's r (zero disparity at the hole), pivot center",
        "hole_units": HOLE_UNITS, "units_per_m": units_per_m, "ipd_units": IPD_UNITS,
        "runs": [measure(scene, settings, ipd, a.repeat, a.timings_only) for ipd in (human, 2.0)],
    }
    write_json(a.out, result)
    print(json.dumps({k: result[k] for k in ("device", "settings")}))
    for run in result["runs"]:
        if a.timings_only:
            print(f"ipd {run['ipd_M']:.4g} M: ms {run['ms']}")
            continue
        e = run["eyes"]["left"]
        print(f"ipd {run['ipd_M']:.4g} M: ms mono {run['ms']['mono']:.0f} eyes {run['ms']['eyes']:.0f} warped {run['ms']['warped']:.0f}; "
              f"inner edge disparity {e['true_disparity']['disk_inner_edge']}; warped error disk {e['warped_error']['disk']} "
              f"sky {e['warped_error']['sky']} near shadow {e['warped_error']['near_shadow_3px']}; edges {e['shadow_edge_px']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
