"""Render the thesis' disk figure scenes ([Z23] Figs. 4.1, 4.3, 4.5, 4.10) into docs/figures/.

Each PNG stacks two panels of the same scene (the central half of a 360° render, azimuth ±90°,
elevation ±45°): top the thesis' models (its redshift
Eq. 4.5–4.8, temperature Eq. 4.4, log intensity Eq. 4.10, area lensing §4.1.5), bottom the exact
ones (g = p·u_cam/p·u_em for the camera's ZAMO, Page–Thorne for a = 0.999, physical radiance
B(gT)). Scene: camera (50, 0.45π, 0), disk 6–40, M = 3.5e9 M☉, Ṁ = 0.1 M☉/yr, a = 0.999
(docs/DISK.md explains the differences).

    .venv/bin/python -m bench.disk_figures [--width 1024] [--device cpu] [--out docs/figures]
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

from kernels import Camera, Disk, RenderSettings, Scene, render
from kernels.geodesic import DISK
from kernels.io import to_preview, write_png

EXACT_STOPS = 1.0  # PNG exposure of the physical panels (the auto exposure maps the hottest ring to 1)
THESIS = dict(temperature_model="thesis", redshift="thesis", intensity="thesis-log", lensing="thesis-area")
EXACT = dict(temperature_model="page-thorne", redshift="exact", intensity="physical", lensing="coverage")


def scene(disk: Disk, theta: float = 0.45 * math.pi, sky=None) -> Scene:
    return Scene(spin=0.999, camera=Camera(50.0, theta, 0.0), disk=disk, sky=sky, mass_msun=3.5e9, mdot_msun_per_yr=0.1)


def g_map(g: np.ndarray, on: np.ndarray) -> np.ndarray:
    """Diverging false colour of the redshift: red g < 1, white g = 1, blue g > 1 (g ∈ [0.4, 1.6])."""
    t = np.clip((g - 1.0) / 0.6, -1.0, 1.0)[..., None]
    white = np.ones(3)
    red, blue = np.array([0.8, 0.05, 0.02]), np.array([0.02, 0.15, 0.9])
    rgb = np.where(t < 0.0, white + (-t) * (red - white), white + t * (blue - white))
    return np.where(on[..., None], rgb, 0.0).astype(np.float32)


def crop(img: np.ndarray) -> np.ndarray:
    """The central half of the 360° image in each direction (azimuth ±90°, elevation ±45°)."""
    h, w = img.shape[:2]
    return img[h // 4 : h - h // 4, w // 4 : w - w // 4]


def stack(top: np.ndarray, bottom: np.ndarray, exposure_top: float = 0.0, exposure_bottom: float = 0.0) -> np.ndarray:
    top, bottom = crop(top), crop(bottom)
    sep = np.full((4, top.shape[1], 3), 255, np.uint8)
    return np.concatenate([to_preview(top, exposure_top), sep, to_preview(bottom, exposure_bottom)], axis=0)


def save(path: str, img8: np.ndarray) -> None:
    write_png(path, _decode(img8))  # write_png encodes linear → sRGB


def _decode(img8: np.ndarray) -> np.ndarray:
    c = img8.astype(np.float64) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--width", type=int, default=2048, help="360° render width (the figures show its central half)")
    p.add_argument("--device", default=None)
    p.add_argument("--precision", default="float32")
    p.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "..", "docs", "figures"))
    args = p.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    settings = RenderSettings(width=args.width, height=args.width // 2, device=args.device, precision=args.precision)
    t0 = time.perf_counter()

    def shot(disk: Disk, **kw):
        r = render(scene(disk, **kw), settings)
        print(f"  {disk.mode} {disk.redshift} {disk.temperature_model} {disk.intensity}: {time.perf_counter() - t0:.0f} s")
        return r

    # Fig. 4.1: the grid-textured disk; panels show the redshift g (thesis above, exact below).
    thesis = shot(Disk(6.0, 40.0, mode="grid", **THESIS), sky="black")
    exact = shot(Disk(6.0, 40.0, mode="grid", **EXACT), sky="black")
    on = thesis.aovs["fate"] == DISK
    pattern = thesis.beauty[..., :3] / max(float(thesis.beauty[..., :3].max()), 1e-6)
    top = g_map(thesis.aovs["disk.g"], on) * pattern.mean(axis=-1, keepdims=True)
    bottom = g_map(exact.aovs["disk.g"], on) * pattern.mean(axis=-1, keepdims=True)
    save(os.path.join(args.out, "fig4_1_redshift.png"), stack(top, bottom))

    # Fig. 4.3: black-body colour of the temperature, no redshift (thesis Eq. 4.4 vs Page–Thorne).
    thesis = shot(Disk(6.0, 40.0, **{**THESIS, "redshift": "none", "lensing": "coverage"}))
    exact = shot(Disk(6.0, 40.0, **{**EXACT, "redshift": "none"}))
    save(os.path.join(args.out, "fig4_3_temperature.png"), stack(thesis.beauty, exact.beauty, 0.0, EXACT_STOPS))

    # Fig. 4.5: the complete models (redshift, intensity, lensing).
    thesis = shot(Disk(6.0, 40.0, **THESIS))
    exact = shot(Disk(6.0, 40.0, **EXACT))
    save(os.path.join(args.out, "fig4_5_complete.png"), stack(thesis.beauty, exact.beauty, 0.0, EXACT_STOPS))
    for name, r in (("thesis", thesis), ("exact", exact)):
        on = r.aovs["fate"] == DISK
        g = r.aovs["disk.g"][on]
        print(f"  fig 4.5 {name}: g in [{g.min():.3f}, {g.max():.3f}], observed T max {r.aovs['disk.T'].max():.0f} K")

    # Fig. 4.10: a semi-transparent disk (opacity 0.5) over the star field.
    thesis = shot(Disk(6.0, 40.0, opacity=0.5, **THESIS))
    exact = shot(Disk(6.0, 40.0, opacity=0.5, **EXACT))
    save(os.path.join(args.out, "fig4_10_transparent.png"), stack(thesis.beauty, exact.beauty, 0.0, EXACT_STOPS))
    print(f"wrote figures to {os.path.abspath(args.out)} in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
