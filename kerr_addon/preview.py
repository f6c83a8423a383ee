"""Viewport preview: the lensed sky seen from the current 3D view, drawn over the viewport.

A low-resolution equirectangular bake is rendered (worker thread) from the view's position
whenever the view has moved or a parameter changed (:func:`needs_update`) and the last render is
at least ``THROTTLE_S`` old; every redraw then resamples it along the view's own rays (a rotation
of the view needs no new render) and draws the result, sRGB-encoded, with the GPU module's
``IMAGE`` shader in a ``SpaceView3D`` ``'WINDOW'``/``'POST_PIXEL'`` handler. Perspective views only.
Nothing here runs in background mode (no GPU): ``register`` adds no handler there. The logic
(:func:`view_position`, :func:`preview_input`, :func:`render_preview`, :func:`preview_image`) needs no
GPU and is tested headless.
"""

from __future__ import annotations

import sys
import time

import bpy
import numpy as np
from mathutils import Matrix, Vector

from . import bake, bridge, warmup

THROTTLE_S = 0.3
POLL_S = 0.1
MOVE_EPS = 1e-4  # Blender units: smaller moves of the view reuse the last preview bake
DRAW_WIDTH = 192  # pixels across the viewport of the resampled preview


class _State:
    handle = None
    job: bake.BakeJob | None = None
    job_position = None
    job_key: str | None = None
    bake_pixels: np.ndarray | None = None  # (H, W, 4), row 0 = top
    rotation: np.ndarray | None = None
    position = None
    key: str | None = None  # parameters (all but the camera) of the shown bake
    last_start = 0.0
    texture = None
    texture_key = None
    error: str | None = None


S = _State()


def view_position(view_matrix) -> Vector:
    """World position of a perspective 3D view's eye (the view matrix maps world to eye space)."""
    return Matrix(view_matrix).inverted().translation


def preview_input(scene, position) -> bridge.BakeInput:
    """Engine inputs of a preview bake seen from ``position``: the scene's parameters at the
    preview's resolution, single precision and default tolerance. Raises the expected errors."""
    k = scene.kerr
    inp = bridge.bake_input(scene, camera_location=position)
    inp.settings.width = int(k.preview_width)
    inp.settings.height = max(int(k.preview_width) // 2, 1)
    inp.settings.precision = "float32"
    inp.settings.tolerance = None
    inp.settings.min_level = inp.settings.max_level = None  # the user's levels are for the full bake size
    inp.params["settings"].update(width=inp.settings.width, height=inp.settings.height, precision="float32",
                                  tolerance=None, min_level=None, max_level=None)  # fmt: skip
    bridge.validate(inp)
    return inp


def parameters_key(inp: bridge.BakeInput) -> str:
    """Hash of everything but the camera: a change means the shown preview is stale."""
    params = {key: v for key, v in inp.params.items() if key != "camera"}
    return bridge.BakeInput(None, None, None, params).content_hash()


def render_preview(inp: bridge.BakeInput, progress=None) -> np.ndarray:
    """The preview bake, (H, W, 4) linear RGBA, row 0 = top (no EXR; any thread)."""
    return bridge.engine().render(inp.scene, inp.settings, progress=progress).beauty


def _start_job(scene, position) -> None:
    """Start a preview bake from ``position`` (main thread reads the scene; the engine runs apart)."""
    try:
        inp = preview_input(scene, position)
    except bridge.expected_errors() as exc:
        S.error = bridge.describe_error(exc)
        return
    job = _PreviewJob(inp, "", "")
    S.job, S.job_position, S.job_key = job, position.copy(), parameters_key(inp)
    S.last_start, S.error = time.monotonic(), None
    job.start()
    if not bpy.app.timers.is_registered(_poll):
        bpy.app.timers.register(_poll, first_interval=POLL_S)


class _PreviewJob(bake.BakeJob):
    """A bake kept in memory (no EXR)."""

    pixels: np.ndarray | None = None

    def run(self) -> None:
        try:
            warmup.ready_for(self.inp.settings, lambda: self.cancelled, self._compiling)
            self.pixels = render_preview(self.inp, self.progress)
        except BaseException as exc:  # noqa: BLE001 - shown in the viewport by the main thread
            self.error = exc
        finally:
            self.fraction = 1.0
            self.done = True


def _tag_redraw() -> None:
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                area.tag_redraw()


def _poll():
    """Timer: collect a finished preview bake and redraw the viewports."""
    job = S.job
    if job is None:
        return None
    if not job.done:
        if job.compile_message:
            _tag_redraw()  # show the compile message while the preview waits
        return POLL_S
    S.job = None
    if job.error is None:
        S.bake_pixels, S.position, S.key = job.pixels, S.job_position, S.job_key
        S.rotation = np.array(job.inp.placement.mapping_rotation())
    elif isinstance(job.error, bridge.expected_errors()):
        S.error = bridge.describe_error(job.error)
        S.position, S.key = S.job_position, S.job_key  # do not retry the same failing input on every redraw
    elif isinstance(job.error, bridge.engine().RenderCancelled):
        pass
    else:
        print(f"Kerr preview failed: {job.error!r}", file=sys.stderr)
        S.error = type(job.error).__name__
        S.position, S.key = S.job_position, S.job_key
    _tag_redraw()
    return None


def needs_update(scene, position) -> bool:
    """The shown preview is from elsewhere (moved more than ``MOVE_EPS``) or for other parameters."""
    if S.position is None or (position - S.position).length > MOVE_EPS:
        return True
    try:
        return parameters_key(preview_input(scene, position)) != S.key
    except bridge.expected_errors() as exc:
        S.error = bridge.describe_error(exc)
        return False


def preview_image(bake_pixels: np.ndarray, rotation: np.ndarray, inv_view_proj: np.ndarray, width: int, height: int):
    """The viewport's (height, width, 4) sRGB-encoded preview from an equirect bake (row 0 = top)."""
    dirs = bridge.look_directions_world(inv_view_proj, width, height)
    rgba = bridge.sample_bake(bake_pixels, rotation, dirs).astype(np.float32)
    srgb = bridge.engine_color().srgb_encode(rgba[..., :3]).astype(np.float32)  # clips to [0, 1]
    return np.concatenate([srgb, np.ones_like(srgb[..., :1])], axis=-1)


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
    position = view_position(rv3d.view_matrix)
    if S.job is None and needs_update(scene, position):
        if time.monotonic() - S.last_start > THROTTLE_S:
            _start_job(scene, position)
        elif not bpy.app.timers.is_registered(_retry):
            bpy.app.timers.register(_retry, first_interval=THROTTLE_S)
    if S.bake_pixels is not None:
        _draw_image(rv3d, region)
    if S.error:
        _draw_text(region, f"Kerr preview: {S.error}")
    elif S.job is not None and S.job.compile_message:
        _draw_text(region, S.job.compile_message)  # the preview waits for the kernels (once)


def _draw_image(rv3d, region) -> None:
    import gpu
    from gpu_extras.batch import batch_for_shader

    w = DRAW_WIDTH
    h = max(int(round(w * region.height / max(region.width, 1))), 1)
    key = (tuple(map(tuple, rv3d.perspective_matrix)), w, h, id(S.bake_pixels))
    if key != S.texture_key:
        inv = np.array(rv3d.perspective_matrix.inverted())
        img = preview_image(S.bake_pixels, S.rotation, inv, w, h)[::-1]  # GPU rows start at the bottom
        buf = gpu.types.Buffer("FLOAT", w * h * 4, np.ascontiguousarray(img, np.float32).ravel())
        S.texture = gpu.types.GPUTexture((w, h), format="RGBA16F", data=buf)
        S.texture_key = key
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


def _retry():
    _tag_redraw()
    return None


def register() -> None:
    if bpy.app.background:
        return
    S.handle = bpy.types.SpaceView3D.draw_handler_add(draw, (), "WINDOW", "POST_PIXEL")


def unregister() -> None:
    if S.handle is not None:
        bpy.types.SpaceView3D.draw_handler_remove(S.handle, "WINDOW")
        S.handle = None
    for fn in (_poll, _retry):
        if bpy.app.timers.is_registered(fn):
            bpy.app.timers.unregister(fn)
    if S.job is not None:
        S.job.cancel()
        S.job.join()
    S.job = S.job_position = S.job_key = S.bake_pixels = S.rotation = S.position = S.key = None
    S.texture = S.texture_key = S.error = None
    S.last_start = 0.0
