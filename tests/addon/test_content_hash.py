"""The bake's content hash: every input that changes the image changes it, nothing else does;
resume re-bakes exactly the frames whose inputs changed."""

from __future__ import annotations

import math
import os
import shutil

import bpy
import numpy as np
import pytest
from mathutils import Euler

from kerr_addon import bake, bridge, presets, properties, world

# Properties that do not change the baked image (where it goes, where it runs, the viewport), and
# the Quality selector, which only sets other properties (those are hashed themselves).
# How Bake Animation makes a sequence (stored grids, their error bound or spacing) is not in a frame's
# hash either: a frame made from grids carries its plan entry in the header (kerr:sequence) instead.
# stereo: whether eyes are baked too; the World's mono bake does not depend on it (the eyes have their own hash).
# objects_enabled: whether scene objects are lensed at render time (docs/OBJECTS.md); the sky's bake does not depend on it.
NOT_HASHED = {"black_hole", "device", "bake_folder", "bake_on_render", "preview_enabled", "preview_width", "quality",
              "sequence_method", "sequence_error_bound", "sequence_frames_per_grid", "stereo", "objects_enabled"}  # fmt: skip


def _write_image(path, value, size=(8, 4)):
    import OpenImageIO as oiio

    w, h = size
    spec = oiio.ImageSpec(w, h, 3, "float")
    out = oiio.ImageOutput.create(str(path))
    assert out is not None and out.open(str(path), spec), oiio.geterror()
    out.write_image(np.full((h, w, 3), value, np.float32))
    out.close()
    return str(path)


def _hash(scene):
    """The hashes of everything a bake of ``scene`` writes (camera mode: the camera's view and the
    small full sky)."""
    return tuple(bridge.bake_input(scene, target=t).content_hash() for t in bridge.bake_targets(scene))


def _changed(value, prop):
    """A different, still representable value of ``prop``."""
    if prop.type == "BOOLEAN":
        return not value
    if prop.type == "ENUM":
        return next(item.identifier for item in prop.enum_items if item.identifier != value)
    if prop.type == "INT":
        return value + 1
    if prop.type == "FLOAT" and prop.array_length:
        return tuple(min(c + 0.1, 1.0) if c < 0.9 else c - 0.1 for c in value)
    if prop.type == "FLOAT":
        up = value * 1.25 + 0.125
        return up if up <= prop.hard_max else 0.5 * (value + prop.hard_min)  # a factor: inside its range
    raise AssertionError(f"no rule for {prop.identifier} ({prop.type})")


def _context(scene, name, files):
    """Put the scene where ``name`` matters (an option only read in some mode)."""
    k = scene.kerr
    needs = {
        "disk_r_in": {"disk_inner_isco": False},
        "disk_plunging_temperature": {"disk_plunging_temperature_auto": False},
        "tolerance": {"tolerance_auto": False},
        "grid_min_level": {"grid_min_level_auto": False},
        "grid_max_level": {"grid_max_level_auto": False},
        "deform_bound": {"deform_bound_auto": False},
        "disk_texture": {"disk_model": "TEXTURE", "disk_texture": files["a"]},
        "disk_emission_map": {"disk_model": "BLACKBODY", "disk_texture": files["a"]},
        "sky_image": {"sky_source": "IMAGE", "sky_image": files["a"]},
        "bake_width": {"bake_mode": "FULL_SKY"},  # the full sky's size in Full Sky mode,
        "bake_height": {"bake_mode": "FULL_SKY"},  # sky_width/sky_height in Camera mode
        "camera_orbit": {"camera_motion": "ORBIT"},  # camera motion (kerr_addon/motion.py): each option in its mode
        "camera_time_scale": {"camera_motion": "ANIMATION"},
        "camera_velocity": {"camera_motion": "MANUAL"},
    }
    for key, value in needs.get(name, {}).items():
        setattr(k, key, value)
    if name in ("camera_motion", "camera_orbit"):  # Rest → Orbit: a camera in the equatorial plane
        presets.place_scene_camera(scene, 50.0, 0.5 * math.pi, 0.0)
    if name == "camera_time_scale":  # a camera keyed to move (a still one has no speed to scale)
        cam = scene.camera
        for f, dx in ((1, 0.0), (11, 0.5)):
            cam.location.x += dx
            cam.keyframe_insert("location", frame=f)
        scene.frame_set(5)


def test_every_image_input_changes_the_hash_one_at_a_time(hole_scene, tmp_path):
    """Property-based over ``Scene.kerr``: each property but NOT_HASHED, changed alone, changes the
    hash (a new property must be added to the hash or to NOT_HASHED, knowingly)."""
    files = {"a": _write_image(tmp_path / "a.exr", 0.25), "b": _write_image(tmp_path / "b.exr", 0.75)}
    rna = properties.KerrSceneProperties.bl_rna.properties
    names = [p.identifier for p in rna if p.identifier not in ("rna_type", "name")]
    assert NOT_HASHED <= set(names)
    unchanged = []
    for name in names:
        if name in NOT_HASHED:
            continue
        bpy.ops.wm.read_factory_settings(use_empty=True)  # hole_scene's add-on stays registered
        scene = bpy.context.scene
        assert bpy.ops.kerr.add_black_hole() == {"FINISHED"}
        _context(scene, name, files)
        before = _hash(scene)
        if rna[name].type == "STRING":
            setattr(scene.kerr, name, files["b"])
        else:
            setattr(scene.kerr, name, _changed(getattr(scene.kerr, name), rna[name]))
        if _hash(scene) == before:
            unchanged.append(name)
    assert unchanged == []


@pytest.mark.parametrize("move", ["r", "theta", "phi", "hole-tilt", "hole-spin-axis-turn", "units-per-m"])
def test_moving_the_camera_or_the_hole_changes_the_hash(hole_scene, move):
    scene = hole_scene
    before = _hash(scene)
    r, theta, phi = 50.0, 0.45 * math.pi, 0.0
    hole = scene.kerr.black_hole
    if move == "r":
        presets.place_scene_camera(scene, r + 1.0, theta, phi)
    elif move == "theta":
        presets.place_scene_camera(scene, r, theta - 0.01, phi)
    elif move == "phi":
        presets.place_scene_camera(scene, r, theta, phi + 0.01)
    elif move == "hole-tilt":
        hole.rotation_euler = Euler((0.05, 0.0, 0.0))
    elif move == "hole-spin-axis-turn":
        hole.rotation_euler = Euler((0.0, 0.0, 0.05))  # about its own spin axis: φ of the camera changes
    elif move == "units-per-m":
        scene.kerr.units_per_m *= 1.01
    bpy.context.view_layer.update()
    assert _hash(scene) != before


def test_file_inputs_are_hashed_by_content_not_path(hole_scene, tmp_path):
    scene = hole_scene
    k = scene.kerr
    (tmp_path / "one").mkdir()
    sky = _write_image(tmp_path / "one" / "sky.exr", 0.5)
    k.sky_source = "IMAGE"
    k.sky_image = sky
    h = _hash(scene)
    copy = tmp_path / "two" / "other-name.exr"
    os.makedirs(copy.parent)
    shutil.copy2(sky, copy)  # a copied project (cp -a keeps the mtime; the path differs)
    k.sky_image = str(copy)
    assert _hash(scene) == h
    os.utime(copy, ns=(1, 1))  # touched, same bytes
    assert _hash(scene) == h
    _write_image(copy, 0.6)  # same size, other pixels
    assert _hash(scene) != h


def test_blend_relative_paths_are_accepted_and_survive_a_copied_project(addon, tmp_path):
    scene = addon
    rna = properties.KerrSceneProperties.bl_rna.properties
    for name in ("bake_folder", "sky_image", "disk_texture"):  # no "does not support '//'" warning (4.5+: before, none to give)
        assert bpy.app.version < (4, 5, 0) or rna[name].is_path_supports_blend_relative, name
    project = tmp_path / "project"
    project.mkdir()
    _write_image(project / "sky.exr", 0.5)
    assert bpy.ops.kerr.add_black_hole() == {"FINISHED"}
    k = scene.kerr
    k.bake_width, k.bake_height, k.device = 64, 32, "CPU"
    k.sky_source, k.sky_image, k.bake_folder = "IMAGE", "//sky.exr", "//kerr_bake/"
    bpy.ops.wm.save_as_mainfile(filepath=str(project / "shot.blend"))
    assert bake.bake_folder(scene) == str(project / "kerr_bake")
    h = _hash(scene)
    copied = tmp_path / "elsewhere" / "project"
    shutil.copytree(project, copied)  # cp -a of the whole project
    bpy.ops.wm.open_mainfile(filepath=str(copied / "shot.blend"))
    scene = bpy.context.scene
    assert bridge.bake_input(scene).scene.sky == str(copied / "sky.exr")
    assert _hash(scene) == h
    assert bake.bake_folder(scene) == str(copied / "kerr_bake")


def _stamps(paths):
    return [(os.stat(p).st_ino, os.stat(p).st_mtime_ns) for p in paths]


def _key_spin(scene, values):
    k = scene.kerr
    for frame, a in values.items():
        k.spin = a
        scene.keyframe_insert("kerr.spin", frame=frame)
    for fc in world.action_fcurves(scene):  # Blender 4.2 to 5.x
        for kp in fc.keyframe_points:
            kp.interpolation = "CONSTANT"


def test_resume_rebakes_exactly_the_frames_whose_inputs_changed(hole_scene):
    """A resume that skipped every existing file, whatever its hash, went unnoticed."""
    scene = hole_scene
    scene.frame_start, scene.frame_end = 1, 3
    _key_spin(scene, {1: 0.0, 2: 0.5, 3: 0.9})
    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}
    paths = [bake.sequence_path(scene, f) for f in (1, 2, 3)]
    first = _stamps(paths)

    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}  # nothing changed: nothing re-baked
    assert _stamps(paths) == first

    _key_spin(scene, {3: 0.8})  # the key of frame 3 only
    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}
    second = _stamps(paths)
    assert second[:2] == first[:2] and second[2] != first[2]
    scene.frame_set(3)
    assert (bake.baked_hash(paths[2]),) == _hash(scene)

    scene.kerr.disk_exposure += 1.0  # not animated: every frame's image changes
    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}
    third = _stamps(paths)
    assert all(a != b for a, b in zip(second, third))


@pytest.mark.parametrize(
    "change",
    ["lens", "shift_x", "sensor_fit", "resolution", "percentage", "pixel_aspect", "turn", "fisheye"],
)
def test_the_scene_cameras_projection_changes_the_camera_bake_only(hole_scene, change):
    """Camera mode: the camera's lens, sensor fit, shift, resolution × percentage, pixel aspect
    and orientation change the camera bake's hash, not the full sky's; a fisheye stays a camera bake."""
    scene = hole_scene
    scene.kerr.bake_mode = "CAMERA"
    cam, render = scene.camera, scene.render
    before = _hash(scene)
    if change == "lens":
        cam.data.lens *= 1.1
    elif change == "shift_x":
        cam.data.shift_x = 0.05
    elif change == "sensor_fit":
        cam.data.sensor_fit = "VERTICAL"
    elif change == "resolution":
        render.resolution_x += 2
    elif change == "percentage":
        render.resolution_percentage = 50
    elif change == "pixel_aspect":
        render.pixel_aspect_x = 1.5
    elif change == "turn":
        cam.rotation_euler.z += 0.01
    elif change == "fisheye":
        cam.data.type, cam.data.panorama_type = "PANO", "FISHEYE_EQUISOLID"
    bpy.context.view_layer.update()
    after = _hash(scene)
    assert len(after) == 2 and after[0] != before[0] and after[1] == before[1]


def test_equirectangular_cameras_bake_the_full_sky_and_orthographic_ones_their_view(hole_scene):
    scene = hole_scene
    scene.kerr.bake_mode = "CAMERA"
    assert bridge.bake_targets(scene) == ("camera", "sky")
    scene.camera.data.type, scene.camera.data.panorama_type = "PANO", "EQUIRECTANGULAR"
    assert bridge.bake_targets(scene) == ("sky",)
    scene.camera.data.type = "ORTHO"  # parallel rays from the view plane, per pixel (kernels/projection.py)
    assert bridge.bake_targets(scene) == ("camera", "sky")
    cam = bridge.bake_input(scene, target="camera")
    before = cam.content_hash()
    scene.camera.data.ortho_scale *= 2.0  # the plane's size changes the image
    assert bridge.bake_input(scene, target="camera").content_hash() != before
    scene.camera.data.type = "PERSP"
    assert "ortho_scale" not in bridge.bake_input(scene, target="camera").params["settings"]  # other cameras hash as before
