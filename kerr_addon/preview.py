"""Viewport preview: the lensed sky seen from the current 3D view, at the viewport's resolution.

Every redraw of a perspective 3D view turns its view and window matrices into an engine view
(``kernels.viewport.view_from_matrices``: position r, θ, φ in the hole's frame, orientation, the
frustum with its lens shift) and asks the scene's ``kernels.viewport.ViewportEngine`` for the
frame: interpolated from the four grids around the view, grids built ahead of the motion on the
engine's own thread, never waited for (docs/VIEWPORT.md). The frame is drawn, sRGB-encoded, with
the GPU module's ``IMAGE`` shader in a ``SpaceView3D`` ``'WINDOW'``/``'POST_PIXEL'`` handler; a
timer redraws while the builder still has grids to make. The engine is made on a worker thread
(it loads, or once compiles, its kernels): until then the viewport says so.

Camera preview (docs/VIEWPORT.md): with ``Scene.kerr_camera_preview`` on (in any scene), a
``frame_change_post`` handler (added only then) draws the scene camera's view at the current frame (evaluated: keyframes, constraints)
into the image ``KERR_CAMERA_PREVIEW`` (the render's resolution × percentage) through the same engine, so scrubbing the timeline updates
it (Image Editor, or an image plane); in the 3D view's camera view the viewport shows the same.

Nothing draws in background mode (no GPU); the logic (:func:`view_of`, :func:`engine_for`,
:func:`update`, :func:`camera_view`, :func:`on_frame_change`) needs no GPU and is tested headless.
"""

from __future__ import annotations

import threading
from dataclasses import replace

import bpy
import numpy as np
from bpy.app.handlers import persistent

from . import bridge, handlers, warmup
from .engine import api

POLL_S = 0.05  # redraw period while grids are being built
CAMERA_IMAGE = "KERR_CAMERA_PREVIEW"


class _State:
    handle = None
    engine = None  # kernels.viewport.ViewportEngine of ``key``
    key: tuple | None = None
    starting: threading.Thread | None = None
    start_error: str | None = None
    texture = None
    error: str | None = None
    message: str | None = None


S = _State()


def parameters_key(inp: bridge.BakeInput) -> str:
    """Hash of everything but the camera (its position and velocity): a change means the engine's
    grids are for other inputs."""
    params = {key: v for key, v in inp.params.items() if key not in ("camera", "camera_velocity")}
    return bridge.BakeInput(None, None, None, params).content_hash()


def preview_input(scene, position) -> bridge.BakeInput:
    """Engine inputs of the scene seen from ``position`` (validated; raises the expected errors)."""
    inp = bridge.bake_input(scene, camera_location=position)
    bridge.check(inp)
    return inp


def grid_settings(inp: bridge.BakeInput, height: int):
    """The 360° grids' settings: the scene's device and tolerance, single precision, ``height`` rows."""
    s = inp.settings
    return api().RenderSettings(width=2 * height, height=height, projection="equirect", precision="float32", device=s.device,
                            max_steps=s.max_steps, method="grid")  # fmt: skip


def view_of(scene, view_matrix, window_matrix, width: int, height: int):
    """The engine view of a 3D view (its matrices, the region's size) in ``scene``'s hole frame."""
    k = scene.kerr
    hole = bridge.hole_object(scene)
    return api().view_from_matrices(
        np.array(view_matrix), np.array(window_matrix), np.array(hole.matrix_world), float(k.units_per_m), int(width), int(height)
    )  # fmt: skip


def engine_for(scene, view, wait: bool = False):
    """The engine of ``scene``'s parameters (all but the camera) for views like ``view``; made on a
    worker thread (None until it is ready, unless ``wait``). A parameter change drops the old one."""
    inp = preview_input(scene, _position(scene))
    vp = api()
    key = (parameters_key(inp), vp.grid_height_for(view))
    if S.key != key:
        _drop_engine(wait=False)  # the drawing thread waits neither for a build nor for a start
        S.key, S.start_error = key, None
        settings = grid_settings(inp, key[1])

        def start():
            try:
                warmup.ready_for(settings)
                eng = vp.ViewportEngine(inp.scene, settings)
                if S.key == key:
                    S.engine = eng
                else:
                    eng.close()
            except BaseException as exc:  # noqa: BLE001 - shown in the viewport by the main thread
                S.start_error = bridge.describe_error(exc) if isinstance(exc, bridge.expected_errors()) else repr(exc)

        S.starting = threading.Thread(target=start, name="kerr-viewport-engine", daemon=True)
        S.starting.start()
    if wait and S.starting is not None:
        S.starting.join()
    if S.start_error:
        raise api().ValidationError(S.start_error)
    return S.engine


def _position(scene):
    """A valid viewer position for the engine's inputs, 100 M up the spin axis (the inputs'
    camera is not used: every view is free; a view's own position is checked per redraw)."""
    from mathutils import Vector

    m = bridge.hole_object(scene).matrix_world
    return m.translation + m.to_3x3().normalized() @ Vector((0.0, 0.0, 100.0 * float(scene.kerr.units_per_m)))


def update(scene, view, wait: bool = False):
    """The host frame (H, W, 4) sRGB-encoded, row 0 = top, of ``view``, or None with
    ``S.message`` saying why (the engine is starting, the first grid is being traced). Expected
    errors (a view inside the horizon, bad parameters) are kept in ``S.error``, never raised."""
    S.error = S.message = None
    try:
        eng = engine_for(scene, view, wait)
        if eng is None:
            S.message = "Kerr preview: loading kernels"
            return None
        res = eng.update(view)
    except bridge.expected_errors() as exc:
        S.error = bridge.describe_error(exc)
        return None
    if res.rgba is None:
        S.message = f"Kerr preview: {res.message}"
        return None
    return eng.frame_host(copy=False)  # valid until the next update; drawing copies it


def camera_view(scene, depsgraph=None, width: int | None = None):
    """The engine view of ``scene``'s camera (evaluated in ``depsgraph``) at the render's aspect,
    ``width`` pixels across (None: the render resolution × percentage)."""
    cam = scene.camera
    if cam is None:
        raise bridge.PlacementError("the scene has no camera")
    depsgraph = depsgraph or bpy.context.evaluated_depsgraph_get()
    cam_eval = cam.evaluated_get(depsgraph)
    r = scene.render
    pct = r.resolution_percentage / 100.0
    w, h = max(1, int(r.resolution_x * pct)), max(1, int(r.resolution_y * pct))
    if width is not None:
        w, h = int(width), max(1, round(int(width) * h / w))
    window = cam_eval.calc_matrix_camera(depsgraph, x=w, y=h, scale_x=r.pixel_aspect_x, scale_y=r.pixel_aspect_y)
    return view_of(scene, cam_eval.matrix_world.inverted(), window, w, h)


@persistent
def on_frame_change(scene, depsgraph=None) -> None:
    """frame_change_post: with the camera preview on, the camera's view at this frame into the
    image ``CAMERA_IMAGE`` (module docstring). Expected errors go to ``S.error`` (the panel)."""
    if not getattr(scene, "kerr_camera_preview", False) or scene.kerr.black_hole is None or scene.camera is None:
        return
    if handlers.R.active:
        return  # a render (or a farm's -a) is running: its frames are baked, not previewed
    try:
        view = camera_view(scene, depsgraph)  # the render's resolution × percentage
        if scene.kerr.camera_motion != "REST":  # the camera's velocity: the rest grids resampled through its boost
            view = replace(view, velocity=bridge.bake_input(scene, depsgraph).scene.camera.velocity)
    except bridge.expected_errors() as exc:
        S.error = bridge.describe_error(exc)
        return
    frame = update(scene, view)
    if frame is None:
        return
    img = bpy.data.images.get(CAMERA_IMAGE)
    if img is None or tuple(img.size) != (view.width, view.height):
        if img is not None:
            bpy.data.images.remove(img)
        img = bpy.data.images.new(CAMERA_IMAGE, view.width, view.height, alpha=True, float_buffer=True)
        img.colorspace_settings.name = "Non-Color"  # the pixels are sRGB-encoded already
    img.pixels.foreach_set(np.ascontiguousarray(frame[::-1], dtype=np.float32).ravel())  # Blender rows start at the bottom
    img.update()
    _tag_redraw()


def _tag_redraw() -> None:
    wm = bpy.context.window_manager
    for window in wm.windows if wm is not None else ():
        for area in window.screen.areas:
            if area.type in ("VIEW_3D", "IMAGE_EDITOR"):
                area.tag_redraw()


def _poll():
    """Timer: redraw while the engine is starting or its builder still has grids to make."""
    eng = S.engine
    if (S.starting is not None and S.starting.is_alive()) or (eng is not None and not eng.builder.idle):
        _tag_redraw()
        return POLL_S
    _tag_redraw()
    return None


_retry = _poll  # the name tests/addon/test_registration.py checks for a timer left behind


def draw() -> None:
    """SpaceView3D 'WINDOW' 'POST_PIXEL' handler (main thread, GPU context)."""
    context = bpy.context
    scene = context.scene
    if scene is None or not scene.kerr.preview_enabled or scene.kerr.black_hole is None:
        return
    rv3d, region = context.region_data, context.region
    if rv3d is None or region is None:
        return
    if not rv3d.is_perspective:
        _draw_text(region, "Kerr preview: perspective views only")
        return
    try:
        view = view_of(scene, rv3d.view_matrix, rv3d.window_matrix, region.width, region.height)
    except bridge.expected_errors() as exc:
        _draw_text(region, f"Kerr preview: {bridge.describe_error(exc)}")
        return
    frame = update(scene, view)
    if frame is not None:
        _draw_image(region, frame)
    if S.error or S.message:
        _draw_text(region, S.error and f"Kerr preview: {S.error}" or S.message)
    if not bpy.app.timers.is_registered(_poll):
        bpy.app.timers.register(_poll, first_interval=POLL_S)


def _draw_image(region, frame: np.ndarray) -> None:
    import gpu
    from gpu_extras.batch import batch_for_shader

    h, w = frame.shape[:2]
    buf = gpu.types.Buffer("FLOAT", w * h * 4, np.ascontiguousarray(frame[::-1], np.float32).ravel())  # GPU rows start at the bottom
    S.texture = gpu.types.GPUTexture((w, h), format="RGBA16F", data=buf)
    shader = gpu.shader.from_builtin("IMAGE")  # sRGB-encoded texture into the viewport's frame buffer
    rw, rh = region.width, region.height
    batch = batch_for_shader(
        shader,
        "TRIS",
        {"pos": ((0, 0), (rw, 0), (rw, rh), (0, rh)), "texCoord": ((0, 0), (1, 0), (1, 1), (0, 1))},
        indices=((0, 1, 2), (0, 2, 3)),
    )
    shader.bind()
    shader.uniform_sampler("image", S.texture)
    batch.draw(shader)


def _draw_text(region, text: str) -> None:
    import blf

    font = 0
    blf.size(font, 12.0)
    blf.color(font, 1.0, 0.4, 0.3, 1.0)
    blf.position(font, 10.0, 10.0, 0.0)
    blf.draw(font, text)


def _drop_engine(wait: bool = True) -> None:
    """Drop the engine; ``wait`` False (a redraw): an engine still starting closes itself when it
    finds its key replaced, and the builder's build in progress is not waited for."""
    if wait and S.starting is not None:
        S.starting.join()
    if S.engine is not None:
        S.engine.close(wait)
    S.engine = S.key = S.starting = None


def _follow_timeline(on: bool) -> None:
    """Add (or remove) the camera preview's frame_change_post handler: only while some scene has
    the camera preview on, so that an unused preview costs no frame change anything."""
    handlers = bpy.app.handlers.frame_change_post
    if on and on_frame_change not in handlers:
        handlers.append(on_frame_change)
    while not on and on_frame_change in handlers:
        handlers.remove(on_frame_change)


def _camera_preview_changed(self, context) -> None:
    _follow_timeline(any(getattr(sc, "kerr_camera_preview", False) for sc in bpy.data.scenes))
    if self.kerr_camera_preview:
        on_frame_change(self)


@persistent
def on_load_post(_dummy=None) -> None:
    """A file saved with the camera preview on follows its timeline again."""
    _follow_timeline(any(getattr(sc, "kerr_camera_preview", False) for sc in bpy.data.scenes))


def register() -> None:
    bpy.types.Scene.kerr_camera_preview = bpy.props.BoolProperty(
        name="Camera Preview",
        description="While the timeline moves, draw the scene camera's view of the black hole into the image "
        f"{CAMERA_IMAGE} (interpolated from grids built in the background; not a bake)",
        default=False,
        update=_camera_preview_changed,
    )
    if on_load_post not in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.append(on_load_post)
    on_load_post()
    if bpy.app.background:
        return
    S.handle = bpy.types.SpaceView3D.draw_handler_add(draw, (), "WINDOW", "POST_PIXEL")


def unregister() -> None:
    if S.handle is not None:
        bpy.types.SpaceView3D.draw_handler_remove(S.handle, "WINDOW")
        S.handle = None
    if bpy.app.timers.is_registered(_poll):
        bpy.app.timers.unregister(_poll)
    _follow_timeline(False)
    while on_load_post in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(on_load_post)
    _drop_engine()
    del bpy.types.Scene.kerr_camera_preview
    S.texture = S.error = S.message = S.start_error = None

