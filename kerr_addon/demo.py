"""Headless demo: a black hole shot, baked in camera mode and rendered with Cycles.

The shot (``SHOT``): a hole of spin a = 0.95 and M = 3.5·10⁹ M☉ seen from r = 60 M, 6° above
its disk (ISCO to 14 M), through a 55 mm lens: the shadow, the photon ring around it, the far side
of the disk lensed over the top and under the bottom of the shadow, and the near side crossing in
front. The camera's right is the disk's direction of orbit (+φ, the spin's sense), so the gas in
front of the hole moves left to right and the side coming towards the camera, Doppler-bright, is
the left one.
The disk is the physical one: Page–Thorne temperature (Ṁ = 10⁻³ M☉/yr: a peak of about 7100 K,
warm white, falling to 3000 K at 14 M, where the disk ends: cooler gas is all but dark),
exact redshift, blackbody colour at the automatic exposure + ``SHOT["exposure"]`` stops (where the
approaching side stays below white), tone-mapped by the AgX view transform.

The bake follows the scene camera (Bake Mode Camera: the camera's own view at the render's pixel
density plus a margin, and the small full sky for everything else), on the adaptive grid with
edge anti-aliasing (16 rays per edge pixel).

    .venv/bin/python -m kerr_addon.demo --out out [--width 960] [--samples 16] [--device AUTO]

Writes ``<out>/demo.blend`` (the bakes next to it, in ``<out>/kerr_bake/``) and ``<out>/demo.png``.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

import bpy
from mathutils import Matrix, Vector

# The composition (module docstring).
SHOT = {
    "spin": 0.95,
    "r": 60.0,  # camera distance, M
    "elevation_deg": 6.0,  # above the disk plane
    "r_out": 14.0,  # disk from the ISCO to r_out, M
    "mass_msun": 3.5e9,
    "mdot_msun_per_yr": 1.0e-3,
    "exposure": 0.5,  # stops, on the automatic exposure
    "lens_mm": 55.0,
    "shift_x": -0.04,  # lens shift (fraction of the sensor width): the disk's bright left lobe and the shadow share the frame
    "edge_samples": 16,  # anti-aliasing: rays per edge pixel
}


def apply_shot(scene, shot: dict | None = None) -> None:
    """The shot (``SHOT``, updated by ``shot``) on a scene whose black hole is set: the hole, its
    physical disk (the engine's thesis preset's options, the shot's radii, rates and exposure),
    the camera-mode bake on the adaptive grid with edge anti-aliasing, Bake on Render (so that the
    first F12 bakes what it renders), and the scene camera (created if there is none) placed and
    framed. What *Add Black Hole* sets up (kerr_addon/operators.py)."""
    from . import bridge
    from .engine import api

    shot = {**SHOT, **(shot or {})}
    k = scene.kerr
    bridge.set_disk_properties(k, api().preset("thesis").disk)  # the physical disk and its options
    k.spin = shot["spin"]
    k.disk_inner_isco, k.disk_r_out = True, shot["r_out"]
    k.mass_msun, k.mdot_msun_per_yr = shot["mass_msun"], shot["mdot_msun_per_yr"]
    k.disk_exposure, k.disk_auto_exposure = shot["exposure"], True
    k.bake_mode = "CAMERA"  # what the camera sees at its pixel density (+ the small full sky)
    k.method, k.samples = "GRID", shot["edge_samples"]
    k.bake_on_render = True  # F12 and `blender -b file.blend -a` bake (or reuse) each frame's sky
    if scene.camera is None:
        cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
        scene.collection.objects.link(cam)
        scene.camera = cam
    place_camera(scene, shot)


def build_scene(out: str, width: int = 960, device: str = "AUTO", shot: dict | None = None, bake: bool = True):
    """Factory-empty file with the shot's black hole, camera and render settings, camera-mode
    bakes made (unless not ``bake``); saved to out/demo.blend. Returns (scene, path of the .blend,
    bake seconds)."""
    from . import register

    shot = {**SHOT, **(shot or {})}
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.context.preferences.filepaths.save_version = 0  # no demo.blend1 next to demo.blend
    register()
    scene = bpy.context.scene
    os.makedirs(out, exist_ok=True)
    blend = os.path.abspath(os.path.join(out, "demo.blend"))
    bpy.ops.wm.save_as_mainfile(filepath=blend)  # first, so '//kerr_bake/' lies next to it
    bpy.ops.kerr.add_black_hole()  # the shot (apply_shot), as a user's first Add Black Hole
    apply_shot(scene, shot)  # the shot's changes (--shot)
    k = scene.kerr
    assert k.disk_model == "BLACKBODY", k.disk_model
    k.device = device
    set_render(scene, width)
    if not bake:
        return scene, blend, 0.0
    t0 = time.perf_counter()
    if bpy.ops.kerr.bake_sky() != {"FINISHED"}:
        raise RuntimeError("bake failed")
    bake_s = time.perf_counter() - t0
    print(f"demo: camera bake {scene.render.resolution_x}x{scene.render.resolution_y} (+{k.camera_margin} px margin) and "
          f"{k.sky_width}x{k.sky_height} sky, {k.disk_model.lower()} disk, exposure {k.disk_exposure:+g} stops"
          f"{' auto' if k.disk_auto_exposure else ''}, {k.samples} edge samples, in {bake_s:.1f} s")  # fmt: skip
    return scene, blend, bake_s


def place_camera(scene, shot: dict) -> None:
    """The scene camera at the shot's distance and elevation above the disk (φ = 0), looking at
    the hole, its up along the spin axis (world +Z)."""
    from . import presets

    k = scene.kerr
    hole, cam = k.black_hole, scene.camera
    theta = 0.5 * math.pi - math.radians(shot["elevation_deg"])
    pos = presets.camera_location(hole.matrix_world, k.units_per_m, shot["r"], theta, 0.0)
    target = hole.matrix_world.translation
    cam.matrix_world = Matrix.Translation(pos) @ presets.look_rotation(pos, target, Vector((0.0, 0.0, 1.0))).to_4x4()
    cam.data.type = "PERSP"
    cam.data.lens = shot["lens_mm"]
    cam.data.sensor_fit = "HORIZONTAL"
    cam.data.shift_x, cam.data.shift_y = shot["shift_x"], 0.0
    cam.data.clip_end = max(cam.data.clip_end, 10.0 * shot["r"] * k.units_per_m)


def set_render(scene, width: int) -> None:
    """16:9 frame of ``width`` pixels (the camera bake traces these pixels), Cycles on the CPU,
    PNG, AgX (the disk is scene-referred: its approaching side peaks above 1)."""
    scene.render.resolution_x, scene.render.resolution_y = width, width * 9 // 16
    scene.render.resolution_percentage = 100
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.use_denoising = False  # the world is an anti-aliased bake: nothing to denoise
    scene.render.image_settings.file_format = "PNG"
    scene.view_settings.view_transform = "AgX"


def render(scene, out: str, samples: int = 16) -> tuple[str, float]:
    """One Cycles frame of the baked scene to out/demo.png; returns (path, seconds)."""
    scene.cycles.samples = samples
    png = os.path.abspath(os.path.join(out, "demo.png"))
    scene.render.filepath = png
    scene.kerr.bake_on_render = False  # the still was just baked; keep the file's setting for -a below
    t0 = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    scene.kerr.bake_on_render = True
    dt = time.perf_counter() - t0
    print(f"demo: rendered {png} ({scene.render.resolution_x} px, {samples} samples) in {dt:.1f} s")
    return png, dt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="out")
    ap.add_argument("--width", type=int, default=960, help="render width in pixels (16:9); the camera bake traces it")
    ap.add_argument("--samples", type=int, default=16, help="Cycles samples per pixel")
    ap.add_argument("--device", choices=("AUTO", "CPU", "CUDA"), default="AUTO")
    ap.add_argument("--shot", action="append", default=[], metavar="KEY=VALUE", help=f"change the shot: {', '.join(SHOT)}")
    args = ap.parse_args(argv)
    shot = {}
    for item in args.shot:
        key, _, value = item.partition("=")
        if key not in SHOT:
            ap.error(f"--shot: unknown key {key!r} (one of {', '.join(SHOT)})")
        try:
            shot[key] = type(SHOT[key])(float(value))
        except ValueError:
            ap.error(f"--shot {key}: not a number: {value!r}")
    if args.width < 16 or args.samples < 1:
        ap.error("--width must be at least 16 and --samples at least 1")
    scene, blend, _bake_s = build_scene(args.out, args.width, args.device, shot)
    render(scene, args.out, args.samples)
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    print(f"demo: wrote {blend}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
