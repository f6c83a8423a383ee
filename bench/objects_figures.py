"""Figures of docs/OBJECTS.md: a planet behind a spinning hole and a moon beside its disk,
rendered by Cycles with the add-on's defaults, objects lensed (after) and not (before).

    .venv/bin/python -m bench.objects_figures [--width 480 --height 270 --samples 32] [--out docs/figures]

Writes objects_before.png, objects_after.png and objects_mask.png (the engine's object mask:
red where a pixel's rays meet an object, grey where they may show one, black where the disk or
the horizon stops them first) and prints the object pass's stats. Pip ``bpy``, CPU.
"""

from __future__ import annotations

import argparse
import math
import os
import time

import bpy
import numpy as np

import kerr_addon
from bench.common import ROOT
from kerr_addon import objects, presets


def emissive(name, color, strength):
    mat = bpy.data.materials.new(name)
    nt = mat.node_tree
    nt.nodes.remove(nt.nodes["Principled BSDF"])
    em = nt.nodes.new("ShaderNodeEmission")
    em.inputs[0].default_value, em.inputs[1].default_value = (*color, 1.0), strength
    nt.links.new(em.outputs[0], nt.nodes["Material Output"].inputs[0])
    return mat


def checker(name, a, b, scale):
    """A diffuse checker material (its lensed image shows how the surface is mapped)."""
    mat = bpy.data.materials.new(name)
    nt = mat.node_tree
    bsdf = nt.nodes["Principled BSDF"]
    tex = nt.nodes.new("ShaderNodeTexChecker")
    tex.inputs["Color1"].default_value, tex.inputs["Color2"].default_value = (*a, 1.0), (*b, 1.0)
    tex.inputs["Scale"].default_value = scale
    nt.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    return mat


def build(width: int, height: int, samples: int, folder: str):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    kerr_addon.register()
    scene = bpy.context.scene
    bpy.ops.kerr.add_black_hole()
    k = scene.kerr
    k.spin, k.units_per_m, k.device, k.bake_folder = 0.9, 1.0, "CPU", folder + "/"
    k.disk_r_out = 18.0
    k.bake_on_render = True
    cam = scene.camera
    cam.data.lens = 40.0
    cam.data.clip_end = 1e4
    presets.place_scene_camera(scene, 50.0, 0.47 * math.pi, 0.0)
    bpy.context.view_layer.update()
    u = np.array(cam.location) / np.linalg.norm(cam.location)
    across = np.cross(u, [0.0, 0.0, 1.0])
    across /= np.linalg.norm(across)
    up = np.cross(across, u)
    bpy.ops.mesh.primitive_uv_sphere_add(segments=96, ring_count=48, radius=4.0, location=tuple(-30.0 * u + 2.0 * across + 1.0 * up))
    planet = bpy.context.object
    planet.name = "Planet"
    planet.data.materials.append(checker("Planet", (0.9, 0.5, 0.2), (0.2, 0.3, 0.8), 8.0))
    bpy.ops.object.shade_smooth()
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=4, radius=1.6, location=tuple(22.0 * u - 9.0 * across - 0.5 * up))
    moon = bpy.context.object
    moon.name = "Moon"
    moon.data.materials.append(checker("Moon", (0.8, 0.8, 0.8), (0.3, 0.3, 0.3), 6.0))
    bpy.ops.object.shade_smooth()
    bpy.ops.mesh.primitive_cube_add(size=0.8, location=tuple(35.0 * u + 4.0 * across + 2.5 * up))
    beacon = bpy.context.object
    beacon.name = "Beacon"
    beacon.data.materials.append(emissive("Beacon", (0.2, 1.0, 0.4), 20.0))
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 4.0
    scene.collection.objects.link(sun)
    sun.rotation_euler = (0.9, 0.0, math.atan2(u[1], u[0]) + 1.2)
    scene.render.engine = "CYCLES"
    scene.cycles.device, scene.cycles.samples, scene.cycles.use_denoising = "CPU", samples, False
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = width, height, 100
    scene.render.image_settings.file_format = "PNG"
    return scene


def mask_png(path: str, scene) -> None:
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(objects.map_paths(scene)["mask"])
    m = np.asarray(inp.read_image(0, 0, 0, 4, "float"))
    inp.close()
    img = np.stack([0.35 * m[..., 0] + 0.65 * m[..., 1], 0.35 * m[..., 0], 0.35 * m[..., 0]], -1)
    out = oiio.ImageOutput.create(path)
    out.open(path, oiio.ImageSpec(img.shape[1], img.shape[0], 3, "uint8"))
    out.write_image((np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8))
    out.close()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=int, default=480)
    ap.add_argument("--height", type=int, default=270)
    ap.add_argument("--samples", type=int, default=32)
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "figures"))
    args = ap.parse_args(argv)
    bake = os.path.join(ROOT, "out", "objects_figures")
    scene = build(args.width, args.height, args.samples, bake)
    for name, on in (("objects_before.png", False), ("objects_after.png", True)):
        scene.kerr.objects_enabled = on
        scene.render.filepath = os.path.join(args.out, name)
        t = time.perf_counter()
        bpy.ops.render.render(write_still=True)
        print(f"{name}: {time.perf_counter() - t:.1f} s, objects {objects.mode(scene) if on else 'off'}", flush=True)
    mask_png(os.path.join(args.out, "objects_mask.png"), scene)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
