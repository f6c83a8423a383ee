"""The one translation between Blender's scene and the engine (``kernels``).

Geometry. The black hole is an Empty: its location is the centre, its local +Z the spin axis
(θ = 0), its local +X the direction φ = 0. The scene camera at local position p (Blender units)
sits at Boyer–Lindquist r = |p| / (Blender units per M), θ = angle from local +Z,
φ = atan2(p_y, p_x). The Empty's scale is ignored; the length scale is the explicit property.

Frames. The engine's equirectangular bake looks along the camera frame (forward = −e_r towards
the hole, right = +e_φ, up = −e_θ towards the spin axis' north); its centre is "forward". Blender's
Environment Texture (equirectangular) shows its centre along world +X, with right = −Y and
up = +Z. The Mapping node in front of it (type VECTOR) rotates each world direction d into the
texture's frame: R d, with R = [X, −Y, Z] · [forward, right, up]ᵀ (both frames have
forward × right = −up, so R is a proper rotation).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass, replace

import bpy
import numpy as np
from mathutils import Matrix, Vector

from . import motion
from .engine import api

# Bumped when the meaning of a baked image (or of its content hash) changes for the same parameters.
BAKE_FORMAT = 5  # 2: the physical (blackbody) disk and its options; 3: file inputs hashed by content; 4: grid bakes anti-aliased (samples); 5: frames made from stored grids anti-aliased too

# ---------------------------------------------------------------------------------------------
# Camera geometry


@dataclass
class CameraPlacement:
    r: float  # units of M
    theta: float  # radians from the spin axis (local +Z)
    phi: float  # radians, atan2(y, x) in the Empty's frame
    frame_world: Matrix  # 3x3, columns (forward, right, up) in world coordinates

    def mapping_rotation(self) -> Matrix:
        """Rotation R taking world directions into the Environment Texture's frame (module doc)."""
        tex = Matrix(((1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, 1.0)))  # columns X, −Y, Z
        return tex @ self.frame_world.transposed()

    def mapping_euler(self) -> tuple[float, float, float]:
        e = self.mapping_rotation().to_euler("XYZ")  # the Mapping node's rotation order
        return (e.x, e.y, e.z)


class PlacementError(ValueError):
    """The scene has no usable black hole / camera arrangement."""


def hole_local(hole_matrix: Matrix, location: Vector) -> tuple[Vector, Matrix]:
    """(a world position in the Empty's local frame, Blender units; the Empty's rotation): its scale
    is ignored (module docstring)."""
    loc, rot, _scale = hole_matrix.decompose()
    rot3 = rot.to_matrix()
    return rot3.transposed() @ (Vector(location) - loc), rot3


def place_camera(hole_matrix: Matrix, camera_location: Vector, units_per_m: float) -> CameraPlacement:
    """Camera (r, θ, φ) and its frame from the Empty's world matrix and the camera's world position."""
    if not units_per_m > 0.0:
        raise PlacementError(f"Blender units per M must be positive, got {units_per_m}")
    p, rot3 = hole_local(hole_matrix, camera_location)  # camera in the Empty's local frame
    dist = p.length
    if dist == 0.0:
        raise PlacementError("the camera sits exactly at the black hole's centre")
    theta = math.acos(max(-1.0, min(1.0, p.z / dist)))
    phi = math.atan2(p.y, p.x)
    st, ct, sp, cp = math.sin(theta), math.cos(theta), math.sin(phi), math.cos(phi)
    e_r = Vector((st * cp, st * sp, ct))
    e_theta = Vector((ct * cp, ct * sp, -st))
    e_phi = Vector((-sp, cp, 0.0))
    local = Matrix((-e_r, e_phi, -e_theta)).transposed()  # columns forward, right, up
    return CameraPlacement(dist / units_per_m, theta, phi, rot3 @ local)


# ---------------------------------------------------------------------------------------------
# Scene -> engine


@dataclass
class BakeInput:
    scene: object  # kernels.Scene
    settings: object  # kernels.RenderSettings
    placement: CameraPlacement
    params: dict  # JSON-friendly description of everything that determines the image
    checked: tuple | None = None  # (settings, precision choice) as check() validated and settled them: what the bake renders

    def content_hash(self) -> str:
        blob = json.dumps(self.params, sort_keys=True, default=str).encode()
        return hashlib.sha256(blob).hexdigest()

    def on_device(self, device: str) -> BakeInput:
        """The same bake on ``device`` (the device is in no content hash)."""
        checked = None if self.checked is None else (replace(self.checked[0], device=device), self.checked[1])
        return replace(self, settings=replace(self.settings, device=device), checked=checked)


DEVICES = {"AUTO": None, "CPU": "cpu", "CUDA": "cuda:0"}


_digests: dict[tuple[str, int, int], str] = {}  # (real path, size, mtime_ns) -> SHA-256 of the bytes


def file_digest(path: str) -> dict:
    """What a file input contributes to the content hash: the SHA-256 of its bytes and its size.

    Not its path: a copied or moved project (``cp -a``, another machine, a farm's mount point)
    hashes the same and reuses its bakes. The digest is cached per (path, size, mtime), so an
    unchanged file is read once per session; an edited file gets a new digest.
    """
    try:
        st = os.stat(path)
    except OSError:
        return {"missing": os.path.basename(path)}  # the bake itself then reports the missing file
    key = (os.path.realpath(path), st.st_size, st.st_mtime_ns)
    digest = _digests.get(key)
    if digest is None:
        h = hashlib.sha256()
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        digest = _digests[key] = h.hexdigest()
    return {"sha256": digest, "size": st.st_size}


class StaleBake(ValueError):
    """The world's baked sky does not match the scene at the frame being rendered."""


class PathError(ValueError):
    """A path property cannot be resolved (a '//' path in a file that was never saved)."""


def resolve_path(value: str, what: str) -> str:
    """Absolute path of a path property; '//' is the folder of the saved .blend file.

    An unsaved file has no such folder (Blender would put it in its temporary folder, deleted on
    exit, and the reopened file would render without its bake): refuse with what to do instead.
    """
    if value.startswith("//") and not bpy.data.filepath:
        raise PathError(
            f"{what} '{value}' is relative to the .blend file, which is not saved yet: save the file first "
            "or choose an absolute folder"
        )
    return os.path.normpath(os.path.abspath(bpy.path.abspath(value)))


def hole_object(bl_scene):
    k = bl_scene.kerr
    if k.black_hole is not None:
        return k.black_hole
    raise PlacementError("no black hole: set one in the Kerr panel or use Add Black Hole")


# Blender enum identifier <-> engine string, per disk option (kernels.scene.Disk field).
DISK_ENUMS = {
    "mode": ("disk_model", {"BLACKBODY": "blackbody", "GRID": "grid", "FLAT": "flat", "TEXTURE": "texture"}),
    "temperature_model": ("temperature_model", {"PAGE_THORNE": "page-thorne", "THESIS": "thesis"}),
    "redshift": ("redshift_model", {"EXACT": "exact", "THESIS": "thesis", "NONE": "none"}),
    "intensity": ("intensity_model", {"PHYSICAL": "physical", "THESIS_LOG": "thesis-log"}),
    "lensing": ("lensing_model", {"COVERAGE": "coverage", "THESIS_AREA": "thesis-area"}),
    "texture_filter": ("texture_filter", {"FOOTPRINT": "footprint", "POINT": "point"}),
}


def engine_disk(k):
    """The engine's ``Disk`` from ``Scene.kerr`` (``k``), or None without a disk."""
    k_mod = api()
    if not k.disk_enabled:
        return None
    enums = {field: table[getattr(k, prop)] for field, (prop, table) in DISK_ENUMS.items()}
    texture = None
    if k.disk_model == "TEXTURE" or (k.disk_model == "BLACKBODY" and k.disk_emission_map):
        if not k.disk_texture:
            what = "disk model 'Texture'" if k.disk_model == "TEXTURE" else "the disk's emission map"
            raise k_mod.ValidationError(f"{what} needs a disk texture image")
        texture = resolve_path(k.disk_texture, "Disk Texture")
    return k_mod.Disk(
        r_in=None if k.disk_inner_isco else float(k.disk_r_in),
        r_out=float(k.disk_r_out),
        color=tuple(float(c) for c in k.disk_color),
        texture=texture,
        exposure=float(k.disk_exposure),
        auto_exposure=bool(k.disk_auto_exposure),
        opacity=float(k.disk_opacity),
        plunging=bool(k.disk_plunging),
        plunging_temperature=None if k.disk_plunging_temperature_auto else float(k.disk_plunging_temperature),
        **enums,
    )


def disk_params(disk) -> dict:
    """The content-hash entry of a ``kernels.Disk``: every field, files by content."""
    d = {name: getattr(disk, name) for name in disk.__dataclass_fields__ if name != "texture"}
    d["color"] = list(disk.color)
    d["texture"] = file_digest(disk.texture) if disk.texture else None
    return d


def set_disk_properties(k, disk) -> None:
    """The inverse of :func:`engine_disk` (presets): ``Scene.kerr`` from a ``kernels.Disk``."""
    k.disk_enabled = disk is not None
    if disk is None:
        return
    k.disk_inner_isco = disk.r_in is None
    if disk.r_in is not None:
        k.disk_r_in = disk.r_in
    k.disk_r_out = disk.r_out
    for field, (prop, table) in DISK_ENUMS.items():
        value = getattr(disk, field)
        item = next((ident for ident, v in table.items() if v == value), None)
        if item is None:
            raise ValueError(f"the add-on has no {prop} for the engine's {field} {value!r}")
        setattr(k, prop, item)
    k.disk_color = disk.color
    k.disk_exposure = disk.exposure
    k.disk_auto_exposure = disk.auto_exposure
    k.disk_opacity = disk.opacity
    k.disk_plunging = disk.plunging
    k.disk_plunging_temperature_auto = disk.plunging_temperature is None
    if disk.plunging_temperature is not None:
        k.disk_plunging_temperature = disk.plunging_temperature
    k.disk_emission_map = disk.mode == "blackbody" and disk.texture is not None


SENSOR_FITS = {"AUTO": "auto", "HORIZONTAL": "horizontal", "VERTICAL": "vertical"}
LENS_TYPE_KEY = "kerr_lens_type"  # a camera's own lens type while a render lenses objects through it (kerr_addon/objects.py)


def lens_type(data) -> str:
    """The camera data's lens type: while a render shows lensed objects the camera is Cycles'
    custom camera (kerr_addon/objects.py) and the lens it had is kept in ``kerr_lens_type``."""
    if data.type == "CUSTOM" and LENS_TYPE_KEY in data:
        return str(data[LENS_TYPE_KEY])
    return data.type
FISHEYES = {"FISHEYE_EQUIDISTANT": "fisheye-equidistant", "FISHEYE_EQUISOLID": "fisheye-equisolid"}


def camera_projection(cam_eval, render, placement: CameraPlacement, margin: int, units_per_m: float = 1.0) -> dict | None:
    """The engine's projection settings of a Blender camera object (evaluated) for a camera bake
    (kernels/projection.py follows Blender's view plane and Cycles' fisheyes): the render's
    resolution × percentage plus ``margin`` pixels a side, pixel aspect, lens, sensor and fit,
    shift, and the camera's rotation in its ZAMO frame (columns: the camera's −Z, +X, +Y in the
    frame (forward, right, up)); an orthographic camera's Orthographic Scale in M (its rays are
    parallel, each from its own origin on the view plane: kernels/projection.py). None where a
    camera bake cannot stand in for the full sky (equirectangular and the other panoramas but the
    fisheyes): those bake the full sky."""
    data = cam_eval.data
    kind = None
    if lens_type(data) == "PERSP":
        kind = "pinhole"
    elif lens_type(data) == "ORTHO":
        kind = "orthographic"
    elif lens_type(data) == "PANO":
        kind = FISHEYES.get(getattr(data, "panorama_type", None))
    if kind is None:
        return None
    pct = render.resolution_percentage / 100.0
    w = max(1, int(render.resolution_x * pct))
    h = max(1, int(render.resolution_y * pct))
    rot = cam_eval.matrix_world.to_3x3().normalized()
    axes = Matrix((-rot.col[2], rot.col[0], rot.col[1])).transposed()  # columns forward, right, up (world)
    look = placement.frame_world.transposed() @ axes
    out = {
        "projection": kind, "width": w + 2 * margin, "height": h + 2 * margin, "margin": int(margin),
        "sensor_fit": SENSOR_FITS[data.sensor_fit], "sensor_width_mm": float(data.sensor_width),
        "sensor_height_mm": float(data.sensor_height), "shift_x": float(data.shift_x), "shift_y": float(data.shift_y),
        "pixel_aspect": float(render.pixel_aspect_x) / float(render.pixel_aspect_y),
        "look": tuple(round(float(look[i][j]), 9) for i in range(3) for j in range(3)),
    }  # fmt: skip
    if kind == "orthographic":
        out["ortho_scale"] = float(data.ortho_scale) / float(units_per_m)
    elif kind == "fisheye-equidistant":
        out["fov_deg"] = math.degrees(float(data.fisheye_fov))
    else:
        out["lens_mm"] = float(data.fisheye_lens if kind == "fisheye-equisolid" else data.lens)
        if kind == "fisheye-equisolid":
            out["fov_deg"] = math.degrees(float(data.fisheye_fov))
    return out


def bake_targets(bl_scene, depsgraph=None) -> tuple[str, ...]:
    """What a bake of ``bl_scene`` writes: ("sky",) in Full Sky mode or for a camera that needs
    the full sky, else ("camera", "sky") (the camera image and the small full sky)."""
    if bl_scene.kerr.bake_mode != "CAMERA" or bl_scene.camera is None:
        return ("sky",)
    cam = bl_scene.camera
    cam_eval = cam.evaluated_get(depsgraph) if depsgraph is not None else cam
    if cam_eval.type != "CAMERA":
        return ("sky",)
    data = cam_eval.data
    lens = lens_type(data)
    supported = lens in ("PERSP", "ORTHO") or (lens == "PANO" and getattr(data, "panorama_type", None) in FISHEYES)
    return ("camera", "sky") if supported else ("sky",)


def orthographic_camera(bl_scene, depsgraph=None) -> bool:
    """The scene camera is orthographic: its rays are parallel, so it needs a camera bake (a
    full-sky bake would show every camera ray one direction: one flat colour)."""
    cam = bl_scene.camera
    if cam is None:
        return False
    cam_eval = cam.evaluated_get(depsgraph) if depsgraph is not None else cam
    return cam_eval.type == "CAMERA" and lens_type(cam_eval.data) == "ORTHO"


def bake_input(bl_scene, depsgraph=None, camera=None, camera_location=None, target: str = "sky") -> BakeInput:
    """Translate ``bl_scene`` (with its ``Scene.kerr`` properties) into engine inputs.

    ``target`` (one size rule for stills and sequences): "full" (or "sequence"): the
    equirectangular full sky where it is the only image, at Bake Width × Height (Full Sky mode,
    or a camera that needs the full sky: bake_targets); "sky": the small full sky beside a camera
    bake (Sky Width × Height in Camera mode; Bake Width × Height in Full Sky mode); "camera": the
    scene camera's own view (camera_projection), which camera mode bakes with "sky".
    With a ``depsgraph``, the evaluated (animated) values of that depsgraph are used: this is how
    a frame's bake is deterministic in background renders. ``camera_location`` overrides the
    viewer position (the viewport preview).
    """
    k_mod = api()
    scene_eval = bl_scene.evaluated_get(depsgraph) if depsgraph is not None else bl_scene
    k = scene_eval.kerr
    hole = hole_object(bl_scene)
    hole_eval = hole.evaluated_get(depsgraph) if depsgraph is not None else hole
    cam_eval = None
    scene_camera = camera_location is None or target == "camera"  # not a viewport's free position (at rest)
    if scene_camera:
        cam = camera or bl_scene.camera
        if cam is None:
            raise PlacementError("the scene has no camera")
        cam_eval = cam.evaluated_get(depsgraph) if depsgraph is not None else cam
        if camera_location is None:
            camera_location = cam_eval.matrix_world.translation
    placement = place_camera(hole_eval.matrix_world, camera_location, k.units_per_m)
    view = {"projection": "equirect", "width": int(k.bake_width), "height": int(k.bake_height)}
    if k.bake_mode == "CAMERA" and target == "sky":
        view.update(width=int(k.sky_width), height=int(k.sky_height))
    if target == "camera":
        view = camera_projection(cam_eval, scene_eval.render, placement, int(k.camera_margin), float(k.units_per_m))
        if view is None:
            raise PlacementError(f"camera {cam_eval.name!r} needs a full-sky bake (equirectangular or another panorama)")

    disk = engine_disk(k)
    if k.sky_source == "IMAGE":
        if not k.sky_image:
            raise k_mod.SkyError("sky source 'Image' needs a sky image")
        sky = resolve_path(k.sky_image, "Sky Image")
    else:
        sky = "builtin:" + k.sky_source.lower()
    velocity = None
    if scene_camera:
        frame = float(scene_eval.frame_current) + float(getattr(scene_eval, "frame_subframe", 0.0))
        velocity = motion.camera_velocity(bl_scene, k, placement, cam, frame)
    if velocity is not None:
        speed = math.sqrt(sum(float(v) * float(v) for v in velocity))
        if not speed < 1.0:
            how = f"Camera Motion {k.camera_motion.title()!r}"
            if k.camera_motion == "ANIMATION":
                how += f" at Time Scale {k.camera_time_scale:g} M per frame"
            given = ", ".join(f"{float(v):.4g}" for v in velocity)
            raise k_mod.ValidationError(
                f"frame {scene_eval.frame_current}: the camera's velocity ({given}) has |beta| = {speed:.4g} >= 1 ({how}): "
                "a camera moves slower than light"
            )  # fmt: skip
    scene = k_mod.Scene(
        spin=float(k.spin),
        camera=k_mod.Camera(r=placement.r, theta=placement.theta, phi=placement.phi, velocity=velocity),
        disk=disk,
        sky=sky,
        mass_msun=float(k.mass_msun),
        mdot_msun_per_yr=float(k.mdot_msun_per_yr),
    )
    settings = k_mod.RenderSettings(
        **view,
        precision=k.precision.lower(),
        device=DEVICES[k.device],
        tolerance=None if k.tolerance_auto else float(k.tolerance),
        max_steps=int(k.max_steps),
        method=k.method.lower(),
        min_level=None if k.grid_min_level_auto else int(k.grid_min_level),
        max_level=None if k.grid_max_level_auto else int(k.grid_max_level),
        deform_bound=None if k.deform_bound_auto else float(k.deform_bound),
        samples=int(k.samples),
    )
    if view["projection"] == "orthographic":  # parallel rays, each its own origin: per pixel, no edge supersampling
        settings = replace(settings, method="pixel", samples=1, min_level=None, max_level=None, deform_bound=None)
    checked = None
    if k.quality != "CUSTOM":
        # A Quality tier's precision is a default, not the artist's explicit choice: where the
        # extremes matrix finds it unsafe for this camera it is raised (kernels/autoprecision.py),
        # as the CLI does for --quality, instead of baking with a warning.
        settings, choice = k_mod.prepare(scene, settings, source="preset")
        checked = (settings, choice)
    params = {
        "format": BAKE_FORMAT,
        "spin": scene.spin,
        "camera": [float(f"{scene.camera.r:.6g}"), round(scene.camera.theta, 6), round(scene.camera.phi, 6)],
        "disk": None if disk is None else disk_params(disk),
        "sky": file_digest(sky) if k.sky_source == "IMAGE" else sky,
        "mass_msun": scene.mass_msun,
        "mdot_msun_per_yr": scene.mdot_msun_per_yr,
        "settings": settings_params(settings),
    }  # The device is left out: it does not change the image beyond round-off. The camera is rounded to
    # 6 digits (r) and 1e-6 rad (1/1000 of a pixel at 4096 px), above the noise of Blender's float32
    # matrices: a camera parented to the hole and turned with it keeps its bake (only the world turns).
    if velocity is not None and any(float(v) != 0.0 for v in velocity):  # a camera at rest hashes as before (kerr_addon/motion.py)
        params["camera_velocity"] = [round(float(v), 6) for v in velocity]
    return BakeInput(scene, settings, placement, params, checked)


def settings_params(settings) -> dict:
    """The content-hash entry of RenderSettings: every field but the device, and ``ortho_scale``
    only where it is set (an orthographic camera), so that every other bake keeps the hash it had."""
    return {name: getattr(settings, name) for name in settings.__dataclass_fields__
            if name != "device" and not (name == "ortho_scale" and getattr(settings, name) is None)}  # fmt: skip


def check(inp: BakeInput) -> None:
    """Check, once, what a bake renders, before any tracing starts: the engine's validation with
    the precision settled for the camera (kernels/autoprecision.py) and the adaptive grid's
    levels; kept in ``inp.checked`` for the render. Raises the engine's ValidationError."""
    k = api()
    settings, choice = k.prepare(inp.scene, inp.settings) if inp.checked is None else inp.checked  # a tier's: prepared already
    if settings.method == "grid":
        k.check_levels(settings, *k.grid_levels(settings))
    inp.checked = (settings, choice)


def check_memory(inp: BakeInput) -> None:
    """Raise the engine's BudgetError if the bake would not fit in its device's free memory
    (before the engine allocates: a bake too large for the machine fails at once, with the
    size that fits)."""
    api().check_memory(inp.scene, inp.settings)


def set_quality_knobs(k, knobs: dict) -> None:
    """``Scene.kerr`` (``k``) from a quality tier's knobs (kernels/quality.py): the inverse of
    :func:`bake_input`'s settings; a knob the tier leaves at None turns its Auto on."""
    k.method = knobs["method"].upper()
    k.precision = knobs["precision"].upper()
    k.samples = int(knobs["samples"])
    for knob, auto, prop in (("tolerance", "tolerance_auto", "tolerance"), ("min_level", "grid_min_level_auto", "grid_min_level"),
                             ("max_level", "grid_max_level_auto", "grid_max_level"), ("deform_bound", "deform_bound_auto", "deform_bound")):  # fmt: skip
        setattr(k, auto, knobs[knob] is None)
        if knobs[knob] is not None:
            setattr(k, prop, knobs[knob])


def evaluated_depsgraph(context=None):
    """The context's depsgraph, evaluated with the latest edits of ``Scene.kerr``.

    Edits of add-on properties do not tag the scene for re-evaluation by themselves, so the
    evaluated copy could lag behind the panel: tag the scene first.
    """
    context = context or bpy.context
    context.scene.update_tag()
    return context.evaluated_depsgraph_get()


def describe_error(exc: BaseException) -> str:
    """One-line message for an expected failure (bad parameters, missing files, no device)."""
    msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return msg


def expected_errors() -> tuple[type[BaseException], ...]:
    """Exceptions an operator turns into a report (everything else is a bug and propagates):
    the engine's (bad input, no device, too large, an unusable sequence plan) and the add-on's.
    ``OSError`` covers unreadable files and unwritable folders (``kernels.io.OutputError``)."""
    return api().EXPECTED_ERRORS + (PlacementError, PathError, StaleBake, OSError, motion.MotionError)


def sample_bake(bake: np.ndarray, rotation: np.ndarray, dirs_world: np.ndarray) -> np.ndarray:
    """Look up world directions in an equirect bake (row 0 = top), as the world shader does.

    ``rotation`` is :meth:`CameraPlacement.mapping_rotation`; returns (…, C) nearest samples.
    """
    d = dirs_world @ rotation.T  # texture frame: forward = +X, right = −Y, up = +Z
    fwd, right, up = d[..., 0], -d[..., 1], d[..., 2]
    psi = np.arctan2(right, fwd)  # azimuth, positive to the right
    vartheta = np.arccos(np.clip(up, -1.0, 1.0))  # polar angle from "up"
    h, w = bake.shape[:2]
    i = np.clip(((psi / (2.0 * np.pi) + 0.5) * w).astype(np.int64), 0, w - 1)
    j = np.clip((vartheta / np.pi * h).astype(np.int64), 0, h - 1)
    return bake[j, i]
