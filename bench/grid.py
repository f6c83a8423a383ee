"""Adaptive grid against the per-pixel reference: rays, image error and timings ([VE21], [Z23] §8.1).

``bench_grid`` renders four scenes (:func:`bench_scenes`: thesis, near edge-on, close without a
disk, and the thesis scene with a see-through disk, opacity ½, [Z23] §4.2.5: the grid also
stores what lies behind the disk) both ways at the same resolution and reports, per scene: rays
traced (grid, per pixel, ratio, per level), the sRGB error of the grid frame against the
per-pixel image (``bench.errors.image_error``: mean and 99th percentile of |Δ| over 8-bit sRGB
values in 0..1, and PSNR), for the footprint-filtered frame and for point sampling (which
isolates the grid's interpolation error from anti-aliasing), and the grid build and frame
generation times (device-synchronised, after a warm-up, best of ``repeat``). Part of
``python -m bench`` (bench/pixel.py); figures in docs/BENCHMARKS.md.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Callable

import numpy as np

from bench.errors import image_error
from kernels.grid import AdaptiveGrid, GridFrame, check_levels, default_deform_bound, default_levels
from kernels.pipeline import render
from kernels.resolved import resolve
from kernels.scene import Camera, RenderSettings, Scene, preset
from kernels.session import Session
from kernels.textures import SceneTextures
from kernels.tracer import Tracer
from kernels.variant import device_name, resolve_variant


def bench_scenes() -> dict[str, Scene]:
    """thesis; near edge-on θ = 0.495π; close r = 5, a = 0.999, no disk; and the thesis scene
    with disk opacity ½ (see-through)."""
    thesis = preset("thesis")
    edge_on = replace(preset("thesis"), camera=Camera(50.0, 0.495 * math.pi, 0.0))
    close = replace(preset("thesis"), camera=Camera(5.0, 0.45 * math.pi, 0.0), disk=None)
    see_through = replace(thesis, disk=replace(thesis.disk, opacity=0.5))
    return {"thesis": thesis, "edge-on": edge_on, "close": close, "see-through": see_through}


def render_wall_ms(scene: Scene, settings: RenderSettings, repeat: int, moving: bool = True) -> dict[str, float]:
    """End-to-end ``render()`` wall time, best of ``repeat`` (ms), beauty only: with a warm engine
    session and the same camera every call (a grid render reuses its grid: what a still's
    re-render pays), with the camera moved a little every call (the grid is built again: what an
    animation pays per frame after the first) and without a session (every call sets up anew, as
    a lone render does). ``moving`` False leaves the moved camera out (a per-pixel render keeps
    nothing that a camera move would invalidate)."""
    session = Session()
    step = iter(range(1, 1 << 30))

    def moved() -> Scene:
        cam = scene.camera
        return replace(scene, camera=replace(cam, r=cam.r * (1.0 + 1e-6 * next(step))))

    for s in (scene, moved(), moved()) if moving else (scene,):  # warm-up: textures, buffers, kernels, the grid build's graph
        render(s, settings, session=session, aovs=())

    last = {}

    def timed(make: Callable[[], Scene], sess: Session | None) -> float:
        s = make()
        t0 = time.perf_counter()
        res = render(s, settings, aovs=(), session=sess)
        ms = 1e3 * (time.perf_counter() - t0)
        last["rays"] = int(res.stats.get("rays_traced", settings.width * settings.height))
        return ms

    out = {"render_wall_ms": _best_ms(lambda: timed(lambda: scene, session), repeat)}
    if moving:
        out["render_wall_moving_ms"] = _best_ms(lambda: timed(moved, session), repeat)
    out["render_wall_no_session_ms"] = _best_ms(lambda: timed(lambda: scene, None), repeat)
    out["render_rays"] = last["rays"]  # what the timed renders traced: a grid's rays, or one a pixel
    return out


def _best_ms(fn, repeat: int) -> float:
    best = math.inf
    for _ in range(max(1, repeat)):
        best = min(best, fn())
    return best


def bench_grid(
    device: str | None = None,
    width: int = 1024,
    height: int = 512,
    repeat: int = 3,
    *,
    precision: str = "float32",
    min_level: int | None = None,
    max_level: int | None = None,
    deform_bound: float | None = None,
) -> dict:
    """Benchmark grid vs per-pixel rendering of :func:`bench_scenes`; returns a JSON-ready dict.

    Defaults: ``grid.default_levels`` (one-pixel finest blocks, coarsest 64 pixels),
    deform_bound = ``default_deform_bound`` (one pixel's angle).
    """
    variant = resolve_variant(device, precision)
    settings = RenderSettings(width=width, height=height, device=variant.device, precision=precision)
    lo, hi = default_levels(settings)
    max_level = hi if max_level is None else max_level
    min_level = lo if min_level is None else min_level
    check_levels(settings, min_level, max_level)
    bound = default_deform_bound(settings) if deform_bound is None else float(deform_bound)
    out: dict = {
        "device": variant.device,
        "device_name": device_name(variant),
        "precision": precision,
        "width": width,
        "height": height,
        "min_level": min_level,
        "max_level": max_level,
        "deform_bound": bound,
        "repeat": repeat,
        "scenes": {},
    }
    for name, scene in bench_scenes().items():
        t0 = time.perf_counter()
        ref = render(scene, settings)
        pixel_total_ms = 1e3 * (time.perf_counter() - t0)
        res = resolve(scene, variant, settings.resolved_tolerance(), settings.max_steps)
        textures = SceneTextures(res)
        grid = AdaptiveGrid(Tracer(res), settings, min_level, max_level, bound)
        frame = GridFrame(grid, textures, background="footprint")
        point = GridFrame(grid, textures, background="point")
        for _ in range(2):  # warm-up: kernel compilation, first-touch allocation, the build's graph (CUDA)
            grid.build()
        frame.generate()

        def build_ms() -> float:
            grid.build()
            return grid.grid_build_ms

        def frame_ms() -> float:
            frame.generate()
            return frame.frame_ms

        best_build = _best_ms(build_ms, repeat)
        best_frame = _best_ms(frame_ms, repeat)
        # the grid's own settings (without method="grid" these walls once timed per-pixel renders)
        grid_settings = replace(settings, method="grid", min_level=min_level, max_level=max_level, deform_bound=bound)
        walls = render_wall_ms(scene, grid_settings, repeat)
        point.generate()
        n_pix = width * height
        out["scenes"][name] = {
            "rays_pixel": n_pix,
            "rays_grid": grid.rays_traced,
            "rays_ratio": n_pix / max(grid.rays_traced, 1),
            "rays_per_level": {str(lv): n for lv, n in zip(grid.levels, grid.rays_per_level)},
            "error_footprint": image_error(frame.beauty(), ref.beauty),
            "error_point": image_error(point.beauty(), ref.beauty),
            "fate_mismatch_fraction": float(np.mean(frame.aovs()["fate"] != ref.aovs["fate"])),
            "grid_build_ms": best_build,
            "frame_ms": best_frame,
            **walls,
            "grid_captured": grid.captured,
            "pixel_trace_ms": ref.stats["trace_ms"],
            "pixel_total_ms": pixel_total_ms,
        }
        r = out["scenes"][name]
        print(
            f"grid {name} {variant.device} {precision} {width}x{height}: build {best_build:.2f} ms, frame {best_frame:.2f} ms, "
            f"render() {walls['render_wall_ms']:.1f} ms with a session, {walls['render_wall_moving_ms']:.1f} moving "
            f"({walls['render_wall_no_session_ms']:.0f} without), {r['rays_ratio']:.1f}x fewer rays, "
            f"error {255 * r['error_footprint']['mean_abs']:.3f}/255",
            flush=True,
        )
    return out


__all__ = ["bench_grid", "bench_scenes", "render_wall_ms"]
