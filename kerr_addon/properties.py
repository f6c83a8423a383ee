"""``Scene.kerr``: the black hole, its disk, the sky and the bake settings, as Blender properties.

Physical quantities are animatable (keyframe the spin, the accretion rate, the disk radii...);
choices of file, device and quality are not. Numbers have soft limits only (the UI's slider range):
a value the engine cannot use (spin ±1, zero Units per M, a 0×0 bake) is refused with a message
when baking, naming the frame where it is keyframed, instead of being clamped to something else. Radii are in units of the hole's mass M
(geometrised units, G = c = 1); "Blender units per M" ties them to the scene's lengths.
"""

from __future__ import annotations

import bpy
from bpy.props import (
    BoolProperty,
    EnumProperty,
    FloatProperty,
    FloatVectorProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)

from . import motion, presets
from .engine import api

STATIC = set()  # options for properties a user would not keyframe
# File paths accept "//" (the .blend file's folder); Blender before 4.5 has no such option (its
# path properties take "//" without being told).
PATH_OPTIONS = {"PATH_SUPPORTS_BLEND_RELATIVE"} if bpy.app.version >= (4, 5, 0) else set()


def _poll_empty(_self, obj) -> bool:
    return obj.type == "EMPTY"


def _redraw(_self, context) -> None:
    screen = getattr(context, "screen", None)
    for area in screen.areas if screen else ():
        if area.type == "VIEW_3D":
            area.tag_redraw()


DISK_MODELS = (
    ("BLACKBODY", "Blackbody", "Physical disk: each radius glows as a black body at its temperature, shifted by the "
     "redshift towards the camera (the approaching side is brighter and bluer)"),
    ("GRID", "Grid", "Flat colour with a grid of radius and azimuth lines (shows the lensing)"),
    ("FLAT", "Flat", "One flat colour"),
    ("TEXTURE", "Texture", "Image mapped by azimuth (u = φ/2π) and radius (v from inner to outer radius)"),
)  # fmt: skip

TEMPERATURE_MODELS = (
    ("PAGE_THORNE", "Page–Thorne", "Novikov–Thorne/Page–Thorne thin disk for the hole's spin, mass and "
     "accretion rate"),
    ("THESIS", "Thesis (Schwarzschild)", "The thesis' non-rotating formula (Eq. 4.4), for comparison; emits "
     "from r = 6 M"),
)  # fmt: skip

REDSHIFT_MODELS = (
    ("EXACT", "Exact", "Exact Doppler and gravitational shift between the orbiting gas and the camera"),
    ("THESIS", "Thesis", "The thesis' approximation (Eq. 4.5–4.8), for comparison only"),
    ("NONE", "None", "No shift: the gas's own (proper) temperature"),
)

INTENSITY_MODELS = (
    ("PHYSICAL", "Physical", "Radiance of the shifted black body (brightness ∝ g⁴ F), scaled by the exposure"),
    ("THESIS_LOG", "Thesis Log", "The thesis' logarithmic attenuation (Eq. 4.10), for comparison"),
)

LENSING_MODELS = (
    ("COVERAGE", "Coverage", "Surface brightness is conserved; lensing only changes how much disk a pixel sees"),
    ("THESIS_AREA", "Thesis Area", "The thesis' area magnification as a brightness factor (§4.1.5), for comparison"),
)

TEXTURE_FILTERS = (
    ("FOOTPRINT", "Footprint", "Average the disk texture over each pixel's footprint (summed-area table, no aliasing)"),
    ("POINT", "Point", "One texture sample per pixel (can alias where the disk is minified)"),
)

SKY_SOURCES = (
    ("STARS", "Stars", "Built-in procedural star field"),
    ("GRID", "Grid", "Built-in celestial coordinate grid, 10° spacing"),
    ("BLACK", "Black", "No sky: only the disk and its images"),
    ("IMAGE", "Image", "An equirectangular image (u = φ/2π, v = θ/π in the black hole's frame)"),
)

BAKE_MODES = (
    ("CAMERA", "Camera", "Trace what the scene camera sees at its resolution and projection; a small full-sky bake "
     "serves everything else (reflections, lighting). An equirectangular panorama bakes the full sky at Width x Height; "
     "an orthographic camera bakes its parallel rays per pixel"),
    ("FULL_SKY", "Full Sky", "Trace the whole sky as one equirectangular image at the Width x Height below"),
)
METHODS = (
    ("GRID", "Adaptive Grid", "Trace rays only where the sky is distorted and interpolate (20-100x fewer rays at 1024-4096 px: docs/BENCHMARKS.md, "
     "within 1/255 of per-pixel)"),
    ("PIXEL", "Per Pixel", "One geodesic per pixel (reference quality)"),
)  # fmt: skip

SEQUENCE_METHODS = (  # numbered: files saved before Auto keep their choice
    ("AUTO", "Auto", "Every frame exact unless stored grids are measured cheaper for this device, size, precision and "
     "spacing (the engine's measurements, kernels/data/sequence.json); the choice and its reason are shown below", 2),
    ("GRIDS", "Stored Grids", "Bake Animation traces grids at a few frames, chosen so that the frames interpolated between "
     "them stay within the error bound, and makes every frame from the two grids around it (adaptive grid method "
     "only; the per-pixel method bakes every frame)", 0),
    ("EXACT", "Every Frame", "Bake Animation traces every frame on its own: no interpolation error", 1),
)  # fmt: skip

PRECISIONS = (
    ("FLOAT64", "Double", "64-bit floating point: accurate near the photon sphere"),
    ("FLOAT32", "Single", "32-bit floating point: faster on consumer GPUs, less accurate near the shadow edge"),
)

DEVICES = (
    ("AUTO", "Automatic", "First CUDA GPU if there is one, else the CPU"),
    ("CPU", "CPU", "Always the CPU"),
    ("CUDA", "CUDA GPU", "The first CUDA GPU (fails with a message if there is none)"),
)


def _apply_quality(self, _context) -> None:
    """Quality's update: set the knobs of the chosen tier. A module-level function, not a lambda
    in the annotation: Blender evaluates the (postponed) annotation in a namespace of its own, and
    a lambda made there cannot see this module's names when it is called."""
    presets.apply_quality(self, self.quality)


def _device_changed(self, _context) -> None:
    """Device's update: a tier's knobs are the device's (kernels/quality.py), so the tier is applied
    again; Custom keeps the knobs."""
    presets.apply_quality(self, self.quality)


def _knob_edited(self, _context) -> None:
    """A knob under Advanced changed: the Quality tier's label becomes Custom unless the knobs
    are still the tier's (kerr_addon/presets.py)."""
    presets.knob_edited(self)


def _error_bound_get(self) -> float:
    """Sequence Error Bound: as set, else the engine's default (kernels/quality.py)."""
    value = self.get("sequence_error_bound")
    return api().DEFAULT_ERROR_BOUND if value is None else float(value)


def _error_bound_set(self, value: float) -> None:
    self["sequence_error_bound"] = float(value)  # where Blender stores the property itself: older files keep theirs


class KerrSceneProperties(bpy.types.PropertyGroup):
    black_hole: PointerProperty(
        name="Black Hole",
        type=bpy.types.Object,
        poll=_poll_empty,
        description="Empty marking the black hole: its location is the centre, its local +Z the spin axis",
        options=STATIC,
    )
    units_per_m: FloatProperty(
        name="Units per M",
        description="Blender length of one gravitational radius M (GM/c²): sets the camera's distance r in units of M",
        default=0.1,
        soft_min=1e-3,
        soft_max=100.0,
        subtype="DISTANCE",
        unit="LENGTH",
        precision=4,
    )
    spin: FloatProperty(
        name="Spin",
        description="Dimensionless spin a/M of the black hole; negative values spin clockwise about local +Z",
        default=0.999,
        soft_min=-0.999,
        soft_max=0.999,
        subtype="FACTOR",
        precision=4,
        step=1,
    )
    mass_msun: FloatProperty(
        name="Mass",
        description="Mass M of the black hole in solar masses (sets the disk's temperature scale)",
        default=3.5e9,
        soft_min=1.0,
        soft_max=1e11,
        precision=3,
    )
    mdot_msun_per_yr: FloatProperty(
        name="Accretion Rate",
        description="Accretion rate in solar masses per year (sets the disk's brightness and temperature)",
        default=0.1,
        soft_min=1e-6,
        soft_max=10.0,
        precision=4,
    )
    disk_enabled: BoolProperty(
        name="Accretion Disk",
        description="Render a thin, opaque accretion disk in the equatorial plane (local XY of the Empty)",
        default=True,
    )
    disk_inner_isco: BoolProperty(
        name="Inner Radius at ISCO",
        description="Start the disk at the innermost stable circular orbit of the current spin",
        default=True,
    )
    disk_r_in: FloatProperty(
        name="Inner Radius",
        description="Inner radius of the disk in units of M (must lie outside the horizon)",
        default=6.0,
        soft_min=1.0,
        soft_max=100.0,
        precision=3,
    )
    disk_r_out: FloatProperty(
        name="Outer Radius",
        description="Outer radius of the disk in units of M",
        default=40.0,
        soft_min=2.0,
        soft_max=1000.0,
        precision=2,
    )
    disk_model: EnumProperty(
        name="Disk Model", description="How the disk is shaded", items=DISK_MODELS, default="BLACKBODY", options=STATIC
    )
    disk_opacity: FloatProperty(
        name="Opacity",
        description="Opacity of the disk: below 1 it is alpha-blended over what lies behind it (the sky and the "
        "lensed images of the hole and the disk)",
        default=1.0,
        min=0.0,
        max=1.0,
        subtype="FACTOR",
    )
    temperature_model: EnumProperty(
        name="Temperature",
        description="Temperature profile of the disk across its radius (Blackbody model)",
        items=TEMPERATURE_MODELS,
        default="PAGE_THORNE",
        options=STATIC,
    )
    redshift_model: EnumProperty(
        name="Redshift",
        description="Frequency shift g between the gas and the camera; the observed temperature is g·T "
        "(Blackbody model)",
        items=REDSHIFT_MODELS,
        default="EXACT",
        options=STATIC,
    )
    intensity_model: EnumProperty(
        name="Intensity",
        description="How bright the disk is for its observed temperature (Blackbody model)",
        items=INTENSITY_MODELS,
        default="PHYSICAL",
        options=STATIC,
    )
    disk_exposure: FloatProperty(
        name="Exposure",
        description="Brightness of the disk in stops (each +1 doubles it); with Auto Exposure relative to a "
        "resting black body at the disk's peak temperature, else relative to 1 cd/m² (Blackbody model)",
        default=0.0,
        soft_min=-10.0,
        soft_max=10.0,
        step=10,
        precision=2,
    )
    disk_auto_exposure: BoolProperty(
        name="Auto Exposure",
        description="Scale the disk so that its hottest gas at rest has luminance 1 (fixed per scene, so animations "
        "do not flicker); off: absolute radiance in cd/m², usually far too bright without a large negative exposure",
        default=True,
        options=STATIC,
    )
    lensing_model: EnumProperty(
        name="Lensing",
        description="How the lensing of the disk's area enters its brightness",
        items=LENSING_MODELS,
        default="COVERAGE",
        options=STATIC,
    )
    texture_filter: EnumProperty(
        name="Texture Filter",
        description="Filtering of the disk texture",
        items=TEXTURE_FILTERS,
        default="FOOTPRINT",
        options=STATIC,
    )
    disk_plunging: BoolProperty(
        name="Plunging Flow",
        description="Gas between the inner radius and the ISCO spirals in on plunging orbits and glows "
        "(needs an inner radius inside the ISCO); off: nothing emits inside the ISCO",
        default=False,
        options=STATIC,
    )
    disk_plunging_temperature_auto: BoolProperty(
        name="Automatic Plunging Temperature",
        description="The plunging gas glows at the disk's peak temperature",
        default=True,
        options=STATIC,
    )
    disk_plunging_temperature: FloatProperty(
        name="Plunging Temperature",
        description="Temperature of the plunging gas inside the ISCO, in kelvin (its own, before the redshift)",
        default=10000.0,
        soft_min=1000.0,
        soft_max=100000.0,
        subtype="TEMPERATURE",
        unit="TEMPERATURE",
        precision=0,
        step=10000,
    )
    disk_emission_map: BoolProperty(
        name="Emission Map",
        description="Multiply the blackbody emission by the disk texture (a density or brightness variation map)",
        default=False,
        options=STATIC,
    )
    disk_color: FloatVectorProperty(
        name="Disk Colour",
        description="Linear RGB colour of the Grid and Flat disk models",
        size=3,
        default=(1.0, 0.55, 0.25),
        min=0.0,
        soft_max=1.0,
        subtype="COLOR",
    )
    disk_texture: StringProperty(
        name="Disk Texture",
        description="Image for the Texture disk model, or the Blackbody model's emission map "
        "(u = azimuth φ/2π, v = radius from inner to outer)",
        subtype="FILE_PATH",
        options=PATH_OPTIONS,
    )
    sky_source: EnumProperty(
        name="Sky", description="Celestial sphere behind the black hole", items=SKY_SOURCES, default="STARS", options=STATIC
    )
    sky_image: StringProperty(
        name="Sky Image",
        description="Equirectangular sky image (EXR, HDR, PNG, JPEG) in the black hole's frame; row 0 is local +Z",
        subtype="FILE_PATH",
        options=PATH_OPTIONS,
    )
    bake_mode: EnumProperty(
        name="Bake Mode",
        description="What the bake traces: the scene camera's own view, or the full sky",
        items=BAKE_MODES,
        default="FULL_SKY",  # files from before camera bakes keep theirs; Add Black Hole picks CAMERA
        options=STATIC,
    )
    sky_width: IntProperty(
        name="Sky Width",
        description="Camera mode: width in pixels of the small full-sky bake that reflections, refraction and lighting see",
        default=1024,
        soft_min=64,
        soft_max=8192,
        subtype="PIXEL",
        options=STATIC,
    )
    sky_height: IntProperty(
        name="Sky Height",
        description="Camera mode: height in pixels of the small full-sky bake (normally half the width)",
        default=512,
        soft_min=32,
        soft_max=4096,
        subtype="PIXEL",
        options=STATIC,
    )
    camera_margin: IntProperty(
        name="Margin",
        description="Camera mode: extra pixels traced on every side of the frame, for motion blur and overscan",
        default=16,
        min=0,
        soft_max=256,
        subtype="PIXEL",
        options=STATIC,
    )
    bake_width: IntProperty(
        name="Width",
        description="Width in pixels of the baked equirectangular sky",
        default=1024,
        soft_min=64,
        soft_max=8192,
        subtype="PIXEL",
        options=STATIC,
    )
    bake_height: IntProperty(
        name="Height",
        description="Height in pixels of the baked equirectangular sky (normally half the width)",
        default=512,
        soft_min=32,
        soft_max=4096,
        subtype="PIXEL",
        options=STATIC,
    )
    sequence_method: EnumProperty(
        name="Sequence", description="How Bake Animation makes the frames of a sequence", items=SEQUENCE_METHODS,
        default="AUTO", options=STATIC,
    )  # fmt: skip
    sequence_error_bound: FloatProperty(
        name="Error Bound",
        description="Stored grids (and Auto, where it picks them): the mean sRGB error (0 to 1; 1/255 is one 8-bit level) that interpolating between grids "
        "may add to a frame, judged by the engine on a few thousand exactly traced pixels; smaller traces more grids. "
        "Until set: the engine's default",
        get=_error_bound_get,
        set=_error_bound_set,
        soft_min=1e-4,
        soft_max=0.05,
        precision=5,
        options=STATIC,
    )
    sequence_frames_per_grid: IntProperty(
        name="Frames per Grid",
        description="Stored grids (and Auto, where it picks them): a grid every this many frames instead of the error bound (the thesis' uniform "
        "spacing); 0 uses the error bound",
        default=0,
        soft_min=0,
        soft_max=100,
        options=STATIC,
    )
    samples: IntProperty(
        name="Edge Samples",
        description="Anti-aliasing (both methods): up to this many rays (k x k) for pixels where neighbouring rays end differently "
        "(the shadow's and the disk's edges); 1 turns the anti-aliasing off",
        default=16,
        min=1,
        max=1024,
        soft_max=256,
        options=STATIC,
        update=_knob_edited,
    )
    quality: EnumProperty(
        name="Quality",
        description="A measured tier of the knobs under Advanced (kernels/data/quality.json); Custom keeps them as set",
        items=presets.quality_items,
        default=0,  # Custom (a dynamic enum's default is its index)
        options=STATIC,
        update=_apply_quality,
    )
    method: EnumProperty(
        name="Method", description="How rays are distributed over the image", items=METHODS, default="GRID", options=STATIC,
        update=_knob_edited,
    )
    precision: EnumProperty(
        name="Precision", description="Floating-point precision of the geodesic integration", items=PRECISIONS,
        default="FLOAT64", options=STATIC,
        update=_knob_edited,
    )  # fmt: skip
    device: EnumProperty(
        name="Device", description="Where the geodesics are traced (a Quality tier sets this device's knobs)", items=DEVICES,
        default="AUTO", options=STATIC, update=_device_changed,
    )
    tolerance_auto: BoolProperty(
        name="Automatic Tolerance",
        description="Use the engine's default integration tolerance for the chosen precision",
        default=True,
        options=STATIC,
        update=_knob_edited,
    )
    tolerance: FloatProperty(
        name="Tolerance",
        description="Relative error tolerance per integration step (smaller is more accurate and slower)",
        default=1e-8,
        soft_min=1e-13,
        soft_max=1e-2,
        precision=10,
        options=STATIC,
        update=_knob_edited,
    )
    grid_min_level_auto: BoolProperty(
        name="Automatic Coarsest Level",
        description="Let the adaptive grid choose its coarsest level (blocks of at most 64 pixels and 5.6°)",
        default=True,
        options=STATIC,
        update=_knob_edited,
    )
    grid_min_level: IntProperty(
        name="Coarsest Level",
        description="Adaptive grid: coarsest level l (2^l rows of blocks over the image height); lower starts "
        "with bigger blocks and traces fewer rays, but can miss small features",
        default=3,
        min=0,
        max=16,
        soft_max=12,
        options=STATIC,
        update=_knob_edited,
    )
    grid_max_level_auto: BoolProperty(
        name="Automatic Finest Level",
        description="Let the adaptive grid refine down to one-pixel blocks",
        default=True,
        options=STATIC,
        update=_knob_edited,
    )
    grid_max_level: IntProperty(
        name="Finest Level",
        description="Adaptive grid: finest level (one-pixel blocks at log2 of the image height, e.g. 9 for 512 "
        "rows); lower is faster and blurrier",
        default=9,
        min=0,
        max=16,
        soft_max=14,
        options=STATIC,
        update=_knob_edited,
    )
    deform_bound_auto: BoolProperty(
        name="Automatic Deformation Bound",
        description="Refine the grid wherever interpolation would misplace the sky by more than one pixel",
        default=True,
        options=STATIC,
        update=_knob_edited,
    )
    deform_bound: FloatProperty(
        name="Deformation Bound",
        description="Adaptive grid: largest angle by which interpolating a block may misplace the sky before the "
        "block is refined (smaller is more accurate and traces more rays)",
        default=0.00614,
        soft_min=0.0,
        soft_max=0.1,
        subtype="ANGLE",
        unit="ROTATION",
        precision=4,
        options=STATIC,
        update=_knob_edited,
    )
    max_steps: IntProperty(
        name="Max Steps",
        description="Integration steps per ray before it is given up as unresolved",
        default=20000,
        soft_min=100,
        soft_max=200000,
        options=STATIC,
    )
    bake_folder: StringProperty(
        name="Bake Folder",
        description="Folder of the baked sky images ('//' is the folder of the .blend file; save the file first, "
        "or use an absolute folder)",
        default="//kerr_bake/",
        subtype="DIR_PATH",
        options=PATH_OPTIONS,
    )
    stereo: EnumProperty(
        name="Stereo",
        description="Follow Multi-View: with Stereoscopy on (Stereo 3D) bakes also render each eye from the camera's "
        "stereo settings and lay them under the render through the compositor (the World stays mono for lighting). "
        "Mono: bake the World alone",
        items=(("AUTO", "Follow Multi-View", "Per-eye backgrounds when the scene renders stereo"), ("OFF", "Mono", "No per-eye bakes")),
        default="AUTO",
        options=STATIC,
    )
    bake_on_render: BoolProperty(
        name="Bake on Render",
        description="Bake each frame's sky just before it renders (for background and render-farm renders); "
        "frames already baked with the same parameters are reused. Off: a sky that no longer matches the "
        "frame stops the render with an error",
        default=False,
        options=STATIC,
    )
    objects_enabled: BoolProperty(
        name="Lens Objects",
        description="Scene objects are lensed by the hole when Cycles renders (a custom camera starts each camera ray "
        "where the engine's geodesic meets them; Blender 4.5+, CPU or OptiX); elsewhere the shadow and the disk hide "
        "the objects behind them. Camera bake mode only",
        default=True,
        options=STATIC,
    )
    preview_enabled: BoolProperty(
        name="Viewport Preview",
        description="Draw the lensed sky seen from the current 3D view, at low resolution, over the viewport",
        default=False,
        options=STATIC,
        update=_redraw,
    )
    preview_width: IntProperty(
        name="Preview Resolution",
        description="Width in pixels of the preview's equirectangular bake (height is half)",
        default=128,
        min=16,
        max=1024,
        subtype="PIXEL",
        options=STATIC,
    )

    # The camera's motion relative to its local (ZAMO) frame (kerr_addon/motion.py, docs/MOTION.md)
    camera_motion: EnumProperty(
        name="Camera Motion",
        description="How the camera moves: it sees the sky and the disk aberrated (crowded towards its motion), "
        "Doppler-shifted and beamed",
        items=motion.MODES,
        default="REST",
        options=STATIC,
    )
    camera_orbit: EnumProperty(
        name="Orbit", description="The sense of the circular orbit", items=motion.ORBITS, default="PROGRADE", options=STATIC
    )
    camera_time_scale: FloatProperty(
        name="Time Scale",
        description="From Animation: M of coordinate time per frame (GM/c³ of the hole's mass per frame); the camera's "
        "speed from its keyframes is its distance per frame over this",
        default=10.0,
        min=0.0,
        soft_min=0.01,
        soft_max=1000.0,
        precision=3,
    )
    camera_velocity: FloatVectorProperty(
        name="Velocity",
        description="Manual: the camera's velocity relative to its local (ZAMO) frame, in units of c, along e_r "
        "(away from the hole), e_θ (towards the Empty's −Z) and e_φ (the hole's rotation direction); |β| < 1",
        size=3,
        default=(0.0, 0.0, 0.0),
        soft_min=-0.99,
        soft_max=0.99,
        precision=4,
        step=1,
    )

CLASSES = (KerrSceneProperties,)


def register() -> None:
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.kerr = PointerProperty(type=KerrSceneProperties, description="Kerr black hole settings")


def unregister() -> None:
    del bpy.types.Scene.kerr
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
