"""Viewport preview: the lensed sky seen from the current 3D view, drawn over the viewport.

A low-resolution equirectangular bake is rendered (worker thread) from the view's position
whenever the view has moved and the last render is at least ``THROTTLE_S`` old; every redraw then
resamples it along the view's own rays (a rotation of the view needs no new render) and draws the
result with the GPU module's image shader. Nothing here runs in background mode (no GPU).
"""

from __future__ import annotations

import sys
import time

import bpy
import numpy as np

from . import bake, bridge

THROTTLE_S = 0.3
POLL_S = 0.1
MOVE_EPS = 1e-4  # Blender units: smaller moves of the view reuse the last preview bake
DRAW_WIDTH = 192  # pixels across the viewport of the resampled preview


class _State:
    handle = None
    job: bake.BakeJob | None = None
    job_position = None
    bake_pixels: np.ndarray | None = None  # (H, W, 4), row 0 = top
    rotation: np.ndarray | None = None
    position = None
    last_start = 0.0
    texture = None
    texture_key = None
    error: str | None = None


S = _State()


def _start_job(scene, position) -> None:
    """Start a preview bake from ``position`` (main thread reads the scene; the engine runs apart)."""
    k = scene.kerr
    try:
        inp = bridge.bake_input(scene, camera_location=position)
    except bridge.expected_errors() as exc:
        S.error = bridge.describe_error(exc)
        return
    inp.settings.width = int(k.preview_width)
    inp.settings.height = max(int(k.preview_width) // 2, 1)
    inp.settings.precision = "float32"
    inp.settings.tolerance = None
    job = _PreviewJob(inp, "", "")
    S.job, S.job_position, S.last_start, S.error = job, position.copy(), time.monotonic(), None
    job.start()
    if not bpy.app.timers.is_registered(_poll):
        bpy.app.timers.register(_poll, first_interval=POLL_S)


class _PreviewJob(bake.BakeJob):
    """A bake kept in memory (no EXR)."""

    pixels: np.ndarray | None = None

    def run(self) -> None:
        try:
            result = bridge.engine().render(self.inp.scene, self.inp.settings, progress=self.progress)
            self.pixels = result.beauty
        except BaseException as exc:  # noqa: BLE001 - shown in the viewport by the main thread
            self.error = exc
        finally:
            self.done = True


def _poll():
    """Timer: collect a finished preview bake and redraw the viewports."""
    job = S.job
    if job is None:
        return None
    if not job.done:
        return POLL_S
    S.job = None
    if job.error is None:
        S.bake_pixels, S.position = job.pixels, S.job_position
        S.rotation = np.array(job.inp.placement.mapping_rotation())
    elif isinstance(job.error, bridge.expected_errors()):
        S.error = bridge.describe_error(job.error)
    else:
        print(f"Kerr preview failed: {job.error!r}", file=sys.stderr)
        S.error = type(job.error).__name__
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                area.tag_redraw()
    return None


def preview_image(bake_pixels: np.ndarray, rotation: np.ndarray, inv_view_proj: np.ndarray, width: int, height: int):
    """The viewport's (height, width, 4) sRGB-encoded preview from an equirect bake (row 0 = top)."""
    dirs = bridge.look_directions_world(inv_view_proj, width, height)
    rgba = bridge.sample_bake(bake_pixels, rotation, dirs).astype(np.float32)
    rgb = np.clip(rgba[..., :3], 0.0, 1.0)
    srgb = np.where(rgb <= 0.0031308, 12.92 * rgb, 1.055 * np.power(rgb, 1.0 / 2.4) - 0.055)
    return np.concatenate([srgb, np.ones_like(srgb[..., :1])], axis=-1)


def draw() -> None:
    context = bpy.context
    scene = context.scene
    if scene is None or not scene.kerr.preview_enabled or scene.kerr.black_hole is None:
        return
    rv3d, region = context.region_data, context.region
    if rv3d is None or region is None:
        return
    position = rv3d.view_matrix.inverted().translation
    moved = S.position is None or (position - S.position).length > MOVE_EPS
    if moved and S.job is None and time.monotonic() - S.last_start > THROTTLE_S:
        _start_job(scene, position)
    elif moved and S.job is None and not bpy.app.timers.is_registered(_retry):
        bpy.app.timers.register(_retry, first_interval=THROTTLE_S)
    if S.bake_pixels is None:
        return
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
    shader = gpu.shader.from_builtin("IMAGE")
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


def _retry():
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                area.tag_redraw()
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
    S.job = S.bake_pixels = S.rotation = S.position = S.texture = S.texture_key = None
