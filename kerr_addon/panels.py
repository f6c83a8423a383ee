"""UI: the same sections in the World properties tab and in the 3D Viewport sidebar ("Kerr" tab)."""

from __future__ import annotations

import bpy

from . import operators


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
    if k.disk_model == "TEXTURE":
        col.prop(k, "disk_texture")
    else:
        col.prop(k, "disk_color")


def draw_sky(layout, scene) -> None:
    k = scene.kerr
    layout.use_property_split = True
    layout.prop(k, "sky_source")
    if k.sky_source == "IMAGE":
        layout.prop(k, "sky_image")


def draw_bake(layout, scene) -> None:
    k = scene.kerr
    layout.use_property_split = True
    col = layout.column(align=True)
    col.prop(k, "bake_width", text="Resolution X")
    col.prop(k, "bake_height", text="Y")
    layout.prop(k, "bake_folder")
    row = layout.row(align=True)
    row.scale_y = 1.4
    row.operator(operators.KERR_OT_bake_sky.bl_idname, icon="RENDER_STILL")
    row.operator(operators.KERR_OT_bake_animation.bl_idname, text="Bake Animation", icon="RENDER_ANIMATION")
    layout.prop(k, "bake_on_render")
    layout.prop(k, "preview_enabled")
    sub = layout.column()
    sub.active = k.preview_enabled
    sub.prop(k, "preview_width")


def draw_quality(layout, scene) -> None:
    k = scene.kerr
    layout.use_property_split = True
    layout.prop(k, "method")
    layout.prop(k, "precision")
    layout.prop(k, "device")
    layout.prop(k, "tolerance_auto")
    sub = layout.column()
    sub.active = not k.tolerance_auto
    sub.prop(k, "tolerance")
    layout.prop(k, "max_steps")


SECTIONS = (
    ("BLACK_HOLE", "Kerr Black Hole", draw_black_hole, set()),
    ("DISK", "Accretion Disk", draw_disk, set()),
    ("SKY", "Sky", draw_sky, {"DEFAULT_CLOSED"}),
    ("BAKE", "Bake", draw_bake, set()),
    ("QUALITY", "Quality", draw_quality, {"DEFAULT_CLOSED"}),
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
        parent = None
        for key, label, draw_fn, options in SECTIONS:
            idname = f"KERR_PT_{place.lower()}_{key.lower()}"

            ns = {"bl_idname": idname, "bl_label": label, "bl_options": options, "draw": _draw_with(draw_fn), **attrs}
            if parent is not None:
                ns["bl_parent_id"] = parent
            else:
                ns["poll"] = classmethod(lambda cls, context: context.scene is not None)
            cls = type(idname, (bpy.types.Panel,), ns)
            classes.append(cls)
            parent = parent or idname
    return tuple(classes)


CLASSES = _make_panels()


def register() -> None:
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister() -> None:
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
