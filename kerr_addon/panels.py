"""UI: the same sections in the World properties tab and in the 3D Viewport sidebar ("Kerr" tab)."""

from __future__ import annotations

import math
import textwrap

import bpy

from . import animation, bake, bridge, handlers, motion, objects, operators, presets, stereo
from .engine import api


def camera_lines(scene) -> list[str]:
    """The camera's Boyer–Lindquist position and the hole's radii, for the panel (units of M)."""
    k = scene.kerr
    try:
        inp = bridge.bake_input(scene)
    except bridge.expected_errors() as exc:
        return [f"Camera: {bridge.describe_error(exc)}"]
    p = inp.placement
    lines = [f"Camera: r = {p.r:.4g} M, θ = {math.degrees(p.theta):.2f}°, φ = {math.degrees(p.phi):.2f}°"]
    radii = api().hole_radii(float(k.spin))
    if radii is None:
        lines.append(f"Spin a = {k.spin:g} is outside |a| < 1: the bake refuses it")
        return lines
    lines.append(f"Horizon r₊ = {radii['r_plus']:.4g} M")
    lines.append(f"ISCO r = {radii['isco_pro']:.4g} M (prograde), {radii['isco_retro']:.4g} M (retrograde)")
    lines.append(f"Photon orbits r = {radii['photon_pro']:.4g} M (prograde), {radii['photon_retro']:.4g} M (retrograde)")
    return lines


def status_of(scene) -> bake.BakeStatus | None:
    """Whether the world's bake matches the scene at the current frame (None: no black hole)."""
    if scene.kerr.black_hole is None:
        return None
    return bake.bake_status(scene, scene.frame_current)


EEVEE_ENGINES = ("BLENDER_EEVEE", "BLENDER_EEVEE_NEXT")
EEVEE = "BLENDER_EEVEE" if bpy.app.version >= (5, 0, 0) else "BLENDER_EEVEE_NEXT"  # this Blender's name for it (4.2-4.5: Next)
SOFTWARE_GL = ("llvmpipe", "softpipe", "swrast", "software")


def software_gl() -> bool | None:
    """Blender draws with a software OpenGL (no GPU); None where it cannot be asked (background mode)."""
    try:
        import gpu

        name = gpu.platform.renderer_get().lower()
    except (ImportError, SystemError, RuntimeError, AttributeError):
        return None
    return any(word in name for word in SOFTWARE_GL)


def engine_advice(scene) -> tuple[str, bool] | None:
    """(a line about the render engine, whether it is a warning) for the Bake panel: EEVEE draws
    the Kerr sky as Cycles does, but without a GPU its shader compile, render samples and world
    probe cost most of its frame (docs/ADDON.md, "Render engines")."""
    if scene.render.engine not in EEVEE_ENGINES:
        return None
    soft = software_gl()
    samples = getattr(scene.eevee, "taa_render_samples", 0)
    probe = getattr(scene.world, "probe_resolution", None) if scene.world is not None else None
    where = "here it draws on software OpenGL (no GPU)" if soft else "without a GPU it draws on software OpenGL"
    line = (f"EEVEE: the Kerr sky is a baked, anti-aliased background that Cycles draws the same; {where}: "
            f"{samples} render samples{f' and a {probe} px world probe' if probe else ''} took 22 s a frame at 480x270 "
            "on a 2-core CPU (1 sample: 8 s), Cycles 2.6 s (docs/ADDON.md, Render engines)")  # fmt: skip
    return line, bool(soft)


def draw_status(layout, scene) -> None:
    failure = handlers.last_failure()
    if failure is not None:
        row = layout.row()
        row.alert = True
        row.label(text=f"Last render stopped: {failure}", icon="CANCEL")
    status = status_of(scene)
    if status is None:
        return
    row = layout.row()
    if status.current:
        row.label(text="Bake: " + status.message, icon="CHECKMARK")
    elif scene.kerr.bake_on_render:
        row.label(text="Bake: " + status.message + " (re-baked at render)", icon="INFO")
    else:
        row.alert = True
        row.label(text="Bake: " + status.message, icon="ERROR")


def bake_sizes(scene) -> str:
    """One line: what a bake of this scene writes and at what size (one rule for Bake Sky, Bake
    Animation and Bake on Render: bridge.bake_input's targets)."""
    k = scene.kerr
    if bridge.bake_targets(scene) == ("sky",):
        why = ""
        if k.bake_mode == "CAMERA":
            cam = scene.camera
            why = " (no scene camera)" if cam is None else f" (camera {cam.name!r} needs the full sky)"
        return f"Bakes the full sky at {k.bake_width}x{k.bake_height}{why}"
    r = scene.render
    pct = r.resolution_percentage / 100.0
    w, h, m = max(1, int(r.resolution_x * pct)), max(1, int(r.resolution_y * pct)), int(k.camera_margin)
    return f"Bakes the camera view at {w + 2 * m}x{h + 2 * m} ({w}x{h} + {m} px margin) and the full sky at {k.sky_width}x{k.sky_height}"


def draw_black_hole(layout, scene) -> None:
    k = scene.kerr
    col = layout.column()
    col.use_property_split = True
    col.use_property_decorate = True
    if k.black_hole is None:
        layout.operator(operators.KERR_OT_add_black_hole.bl_idname, icon="ADD")
    col.prop(k, "black_hole")
    col.prop(k, "units_per_m")
    col.prop(k, "spin")
    col.prop(k, "mass_msun")
    col.prop(k, "mdot_msun_per_yr")
    row = layout.row(align=True)
    row.operator_menu_enum(operators.KERR_OT_apply_preset.bl_idname, "preset", text="Preset", icon="PRESET")
    if k.black_hole is not None and scene.camera is not None:
        box = layout.box().column(align=True)
        for line in camera_lines(scene):
            box.label(text=line)
    draw_status(layout, scene)


def draw_disk(layout, scene) -> None:
    k = scene.kerr
    layout.use_property_split = True
    layout.prop(k, "disk_enabled")
    col = layout.column()
    col.active = k.disk_enabled
    col.prop(k, "disk_model")
    col.prop(k, "disk_inner_isco")
    sub = col.column()
    sub.active = not k.disk_inner_isco
    sub.prop(k, "disk_r_in")
    col.prop(k, "disk_r_out")
    if k.disk_model in ("GRID", "FLAT"):
        col.prop(k, "disk_color")
    if k.disk_model == "BLACKBODY":
        col.prop(k, "disk_emission_map")
    uses_texture = k.disk_model == "TEXTURE" or (k.disk_model == "BLACKBODY" and k.disk_emission_map)
    if uses_texture:
        col.prop(k, "disk_texture")
        col.prop(k, "texture_filter")
    col.prop(k, "lensing_model")
    col.prop(k, "disk_opacity")


def draw_disk_emission(layout, scene) -> None:
    k = scene.kerr
    layout.use_property_split = True
    layout.active = k.disk_enabled and k.disk_model == "BLACKBODY"
    layout.prop(k, "temperature_model")
    layout.prop(k, "redshift_model")
    layout.prop(k, "intensity_model")
    layout.prop(k, "disk_exposure")
    layout.prop(k, "disk_auto_exposure")
    layout.prop(k, "disk_plunging")
    sub = layout.column()
    sub.active = k.disk_plunging
    sub.prop(k, "disk_plunging_temperature_auto")
    row = sub.row()
    row.active = k.disk_plunging and not k.disk_plunging_temperature_auto
    row.prop(k, "disk_plunging_temperature")
    if k.disk_plunging and k.disk_inner_isco:
        layout.label(text="Plunging gas needs an inner radius inside the ISCO", icon="INFO")


def draw_sky(layout, scene) -> None:
    k = scene.kerr
    layout.use_property_split = True
    layout.prop(k, "sky_source")
    if k.sky_source == "IMAGE":
        layout.prop(k, "sky_image")


def draw_camera_motion(layout, scene) -> None:
    k = scene.kerr
    layout.use_property_split = True
    layout.prop(k, "camera_motion")
    if k.camera_motion == "ORBIT":
        layout.prop(k, "camera_orbit")
    elif k.camera_motion == "ANIMATION":
        layout.prop(k, "camera_time_scale")
    elif k.camera_motion == "MANUAL":
        layout.prop(k, "camera_velocity")
    if k.black_hole is not None and scene.camera is not None:
        layout.label(text=motion.describe(scene))


def _wrap(text: str, width: int) -> list[str]:
    """A long reason as panel lines."""
    return textwrap.wrap(text, width) or [""]


def draw_bake(layout, scene) -> None:
    k = scene.kerr
    layout.use_property_split = True
    layout.prop(k, "bake_mode")
    col = layout.column(align=True)
    if bridge.bake_targets(scene) == ("camera", "sky"):  # the camera image follows the render's resolution and the camera
        col.prop(k, "sky_width", text="Full Sky X")
        col.prop(k, "sky_height", text="Y")
        layout.prop(k, "camera_margin")
    else:  # the full sky is the only image: Full Sky mode, or a camera that needs it (stills and sequences alike)
        col.prop(k, "bake_width", text="Resolution X")
        col.prop(k, "bake_height", text="Y")
    layout.label(text=bake_sizes(scene), icon="IMAGE_DATA")
    layout.prop(k, "bake_folder")
    row = layout.row(align=True)
    row.scale_y = 1.4
    row.operator(operators.KERR_OT_bake_sky.bl_idname, icon="RENDER_STILL")
    row.operator(operators.KERR_OT_bake_animation.bl_idname, icon="RENDER_ANIMATION")  # its label: F3 finds the same name
    layout.prop(k, "sequence_method")
    if k.sequence_method in ("GRIDS", "AUTO"):
        sub = layout.column(align=True)
        sub.active = k.method == "GRID"  # the per-pixel method bakes every frame
        sub.prop(k, "sequence_error_bound")
        sub.prop(k, "sequence_frames_per_grid")
        if k.camera_motion != "REST":
            layout.label(text="A moving camera bakes every frame (stored grids are for cameras at rest)", icon="INFO")
    if k.sequence_method == "AUTO":  # the choice and its reason, as Bake Animation makes it (kerr_addon/animation.py)
        choice = animation.panel_choice(scene)
        if choice is not None:
            box = layout.box().column(align=True)
            box.label(text="Auto: " + ("Stored Grids" if choice.grids else "Every Frame"), icon="INFO")
            for line in _wrap(choice.reason, 60):
                box.label(text=line)
    layout.prop(k, "bake_on_render")
    advice = engine_advice(scene)
    if advice is not None:
        row = layout.row()
        row.alert = advice[1]
        row.label(text=advice[0], icon="ERROR" if advice[1] else "INFO")
    layout.prop(k, "stereo")
    layout.label(text=stereo.describe(scene))
    draw_status(layout, scene)
    layout.prop(k, "preview_enabled")
    sub = layout.column()
    sub.active = k.preview_enabled
    sub.prop(k, "preview_width")


def draw_objects(layout, scene) -> None:
    """Scene objects lensed by the hole (kerr_addon/objects.py)."""
    layout.use_property_split = True
    layout.prop(scene.kerr, "objects_enabled")
    for i, line in enumerate(objects.describe(scene)):
        layout.label(text=line, icon="INFO" if i == 0 else "BLANK1")


def draw_quality(layout, scene) -> None:
    k = scene.kerr
    layout.use_property_split = True
    layout.prop(k, "quality")
    box = layout.box().column(align=True)
    for line in presets.quality_lines(scene):  # each tier: what it sets, its time and error measured nearest this bake
        box.label(text=line)
    layout.label(text="Advanced")
    layout.prop(k, "method")
    layout.prop(k, "samples")  # edge anti-aliasing, both methods
    layout.prop(k, "precision")
    layout.prop(k, "device")
    layout.prop(k, "tolerance_auto")
    sub = layout.column()
    sub.active = not k.tolerance_auto
    sub.prop(k, "tolerance")
    layout.prop(k, "max_steps")


def draw_quality_grid(layout, scene) -> None:
    k = scene.kerr
    layout.use_property_split = True
    layout.active = k.method == "GRID"
    for auto, value in (("grid_min_level_auto", "grid_min_level"), ("grid_max_level_auto", "grid_max_level"),
                        ("deform_bound_auto", "deform_bound")):  # fmt: skip
        layout.prop(k, auto)
        sub = layout.column()
        sub.active = layout.active and not getattr(k, auto)
        sub.prop(k, value)


# (key, label, draw, bl_options, parent key; None: the top panel "Kerr Black Hole")
SECTIONS = (
    ("BLACK_HOLE", "Kerr Black Hole", draw_black_hole, set(), None),
    ("DISK", "Accretion Disk", draw_disk, set(), "BLACK_HOLE"),
    ("DISK_EMISSION", "Emission", draw_disk_emission, set(), "DISK"),
    ("SKY", "Sky", draw_sky, {"DEFAULT_CLOSED"}, "BLACK_HOLE"),
    ("CAMERA_MOTION", "Camera Motion", draw_camera_motion, {"DEFAULT_CLOSED"}, "BLACK_HOLE"),
    ("BAKE", "Bake", draw_bake, set(), "BLACK_HOLE"),
    ("OBJECTS", "Objects", draw_objects, set(), "BLACK_HOLE"),
    ("QUALITY", "Quality", draw_quality, {"DEFAULT_CLOSED"}, "BLACK_HOLE"),
    ("QUALITY_GRID", "Adaptive Grid", draw_quality_grid, {"DEFAULT_CLOSED"}, "QUALITY"),
)


def _draw_with(draw_fn):
    def draw(self, context):
        draw_fn(self.layout, context.scene)

    return draw


def _make_panels():
    """One panel class per section and place: World properties and the 3D Viewport sidebar."""
    classes = []
    places = (
        ("WORLD", {"bl_space_type": "PROPERTIES", "bl_region_type": "WINDOW", "bl_context": "world"}),
        ("VIEW3D", {"bl_space_type": "VIEW_3D", "bl_region_type": "UI", "bl_category": "Kerr"}),
    )
    for place, attrs in places:
        for key, label, draw_fn, options, parent in SECTIONS:
            idname = f"KERR_PT_{place.lower()}_{key.lower()}"
            ns = {"bl_idname": idname, "bl_label": label, "bl_options": options, "draw": _draw_with(draw_fn), **attrs}
            if parent is not None:
                ns["bl_parent_id"] = f"KERR_PT_{place.lower()}_{parent.lower()}"
            else:
                ns["poll"] = classmethod(lambda cls, context: context.scene is not None)
            classes.append(type(idname, (bpy.types.Panel,), ns))
    return tuple(classes)


CLASSES = _make_panels()


def register() -> None:
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister() -> None:
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
