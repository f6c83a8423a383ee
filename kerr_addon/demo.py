"""Headless demo: a black hole scene baked and rendered with Cycles.

The thesis scene (a = 0.999, camera at r = 50 M, θ = 0.45π) with the physical disk: Page–Thorne
temperature for M = 3.5·10⁹ M☉, Ṁ = 0.1 M☉/yr, exact redshift, blackbody colour at the automatic
exposure (0 stops: a resting black body at the disk's peak temperature has luminance 1; the
approaching, Doppler-boosted side reaches ≈1.7), tone-mapped by the AgX view transform.

    .venv/bin/python -m kerr_addon.demo --out out [--bake-width 1024] [--width 640] [--samples 16]

Writes ``<out>/demo.blend`` (the sky bake next to it, in ``<out>/kerr_bake/``) and ``<out>/demo.png``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import bpy


def build_scene(out: str, bake_width: int = 1024, device: str = "AUTO"):
    """Factory-empty file with the thesis black hole, its camera and a baked sky; saved to out/demo.blend."""
    from . import register

    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.context.preferences.filepaths.save_version = 0  # no demo.blend1 next to demo.blend
    register()
    scene = bpy.context.scene
    os.makedirs(out, exist_ok=True)
    blend = os.path.abspath(os.path.join(out, "demo.blend"))
    bpy.ops.wm.save_as_mainfile(filepath=blend)  # first, so '//kerr_bake/' lies next to it
    bpy.ops.kerr.add_black_hole()
    bpy.ops.kerr.apply_preset(preset="thesis")
    k = scene.kerr
    assert k.disk_model == "BLACKBODY", k.disk_model  # the presets render the physical disk
    k.disk_exposure, k.disk_auto_exposure = 0.0, True
    k.bake_mode = "FULL_SKY"  # camera bakes for the demo: issue 11 item 6, not yet measured
    k.bake_width, k.bake_height = bake_width, bake_width // 2
    k.device = device
    k.bake_on_render = True  # `blender -b demo.blend -a` re-bakes (or reuses) every frame's sky
    scene.camera.data.lens = 24.0
    scene.camera.data.clip_end = 1000.0
    t0 = time.perf_counter()
    if bpy.ops.kerr.bake_sky() != {"FINISHED"}:
        raise RuntimeError("bake failed")
    print(f"demo: baked {k.bake_width}x{k.bake_height} sky ({k.disk_model.lower()} disk, exposure "
          f"{k.disk_exposure:+g} stops{' auto' if k.disk_auto_exposure else ''}) in {time.perf_counter() - t0:.1f} s")
    return scene, blend


def render(scene, out: str, width: int = 640, samples: int = 16) -> str:
    scene.render.engine = "CYCLES"
    scene.cycles.samples = samples
    scene.cycles.device = "CPU"
    scene.render.resolution_x, scene.render.resolution_y = width, width * 9 // 16
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.view_settings.view_transform = "AgX"  # the disk is scene-referred (peaks above 1): tone-map it
    png = os.path.abspath(os.path.join(out, "demo.png"))
    scene.render.filepath = png
    scene.kerr.bake_on_render = False  # the still was just baked; keep the file's setting for -a below
    t0 = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    scene.kerr.bake_on_render = True
    print(f"demo: rendered {png} ({width} px, {samples} samples) in {time.perf_counter() - t0:.1f} s")
    return png


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="out")
    ap.add_argument("--bake-width", type=int, default=1024)
    ap.add_argument("--width", type=int, default=640, help="render width in pixels (16:9)")
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("--device", choices=("AUTO", "CPU", "CUDA"), default="AUTO")
    args = ap.parse_args(argv)
    scene, blend = build_scene(args.out, args.bake_width, args.device)
    render(scene, args.out, args.width, args.samples)
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    print(f"demo: wrote {blend}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
