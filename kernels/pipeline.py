"""The render pipeline: the one entry point above the tracer, the per-pixel shading and the grid.

``render(scene, settings)`` validates, resolves the scene once (kernels/resolved.py), loads its
textures (kernels/textures.py) and renders it per pixel (kernels/pixel.py) or through the
adaptive grid (kernels/grid/), returning a :class:`~kernels.results.RenderResult`.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Callable, Iterable

import warp as wp

from .antialias import supersample_edges, supersample_grid_edges
from .autoprecision import AUTO, PrecisionChoice, settle
from .enums import Method
from .grid import AdaptiveGrid, GridFrame, check_levels, grid_levels
from .pixel import batch_aovs, shade
from .projection import Projection, device_rays
from .resolved import Resolved, resolve
from .results import RenderResult, half_beauty, render_metadata, to_host
from .session import Session
from .stats import frame_stats, ray_stats
from .scene import METHODS, RenderSettings, Scene, ValidationError, validate
from .textures import SceneTextures
from .tracer import RayBatch, Tracer
from .variant import resolve_variant

Progress = Callable[[float], bool] | None


def resolve_render(scene: Scene, settings: RenderSettings, validated: bool = False) -> Resolved:
    """Validate ``scene`` and ``settings`` (unless ``validated`` already) and resolve the scene for
    the settings' variant. Raises ValidationError or VariantError."""
    if not validated:
        validate(scene, settings)
    variant = resolve_variant(settings.device, settings.precision)
    return resolve(scene, variant, settings.resolved_tolerance(), settings.max_steps)


def prepare(scene: Scene, settings: RenderSettings, source: str | None = None) -> tuple[RenderSettings, PrecisionChoice]:
    """(``settings`` with the precision and tolerance chosen for ``scene``, the choice:
    kernels/autoprecision.py), validated; what :func:`render` starts from. ``source``: whose
    precision ``settings`` carry (autoprecision's: "preset" for a quality tier's). Raises
    ValidationError."""
    settled, choice = settle(scene, settings, source)  # validates what it was given
    given = None if settings.precision == AUTO else (settings.precision, settings.resolved_tolerance())
    if (settled.precision, settled.tolerance) != given:
        validate(scene, settled)  # another precision or tolerance than the one validated: checked once more
    return settled, choice


def render(
    scene: Scene,
    settings: RenderSettings,
    progress: Progress = None,
    *,
    session: Session | None = None,
    aovs: Iterable[str] | None = None,
    beauty_dtype: str = "float32",
    choice: PrecisionChoice | None = None,
) -> RenderResult:
    """Render ``scene`` (per pixel, or with the adaptive grid when ``settings.method == "grid"``).

    ``session``: set-up kept between renders (kernels/session.py; None: a fresh one, kept for
    this render only). ``aovs``: the AOV images to return (None: all the method has; ``()``:
    none, the beauty alone is copied from the device). ``beauty_dtype`` "float16": the beauty is
    converted on the device and handed over as float16, as an EXR stores it (half the bytes to
    copy; the same file bytes). Raises ValidationError, VariantError, SkyError or RenderCancelled
    (``progress`` returned False).

    ``settings.precision`` "auto": precision and tolerance chosen from the camera's distance and
    pixel (kernels/autoprecision.py); the choice, and a warning where an explicit precision is not
    known to be safe for the scene, are in ``metadata["precision_choice"]``. ``choice``: that
    choice made already (``settings`` settled and validated by :func:`prepare`, as a caller that
    checks its inputs before it starts a render has them): nothing is checked again."""
    half = half_beauty(beauty_dtype)
    if choice is None:
        settings, choice = prepare(scene, settings)
    res = resolve_render(scene, settings, validated=True)
    if settings.projection == "orthographic":  # parallel rays, each from its own origin (kernels/projection.py)
        rays = orthographic_rays(res, settings)
        result = render_pixels(res, settings, progress, session=session, aovs=aovs, half=half, rays=rays)
    elif Method.parse(settings.method) == Method.GRID:
        result = render_grid(
            scene, settings, *grid_levels(settings), settings.deform_bound, progress, session=session, aovs=aovs, half=half,
            resolved=res,
        )  # fmt: skip
    else:
        result = render_pixels(res, settings, progress, session=session, aovs=aovs, half=half)
    result.metadata["precision_choice"] = choice.as_dict()
    return result


def orthographic_rays(res: Resolved, settings: RenderSettings):
    """The device rays (looks, origins, E_c/E_F) of an orthographic camera (Projection.orthographic_rays),
    every origin checked to lie between the resolved stop and escape radii (a ray that starts
    inside r_stop is taken as captured, one beyond r_escape as escaped): ValidationError otherwise."""
    cam = res.scene.camera
    proj = Projection.of(settings, cam.velocity)
    dirs, origins, rot = proj.orthographic_rays(cam)
    lo, hi = float(origins[:, 0].min()), float(origins[:, 0].max())
    if lo <= res.r_stop:
        raise ValidationError(
            f"the orthographic view plane ({settings.ortho_scale:g} M across) passes within r = {lo:.4g} M of the hole, inside "
            f"r = {res.r_stop:.4g} M where rays count as captured: make the Orthographic Scale smaller or move the camera back"
        )  # fmt: skip
    if hi >= res.r_escape:
        raise ValidationError(f"the orthographic view plane ({settings.ortho_scale:g} M across) reaches r = {hi:.4g} M, beyond "
                              f"r = {res.r_escape:.4g} M where rays count as escaped: make the Orthographic Scale smaller")  # fmt: skip
    return device_rays(dirs, origins, rot, res.variant, cam.velocity)


def render_pixels(
    res: Resolved, settings: RenderSettings, progress: Progress = None, *, session: Session | None = None,
    aovs: Iterable[str] | None = None, rays: tuple[wp.array, wp.array] | None = None, half: bool = False,
) -> RenderResult:  # fmt: skip
    """Render a resolved scene with one geodesic per pixel (validated ``settings``).

    ``rays``: (looks, origins) or (looks, origins, doppler), a look direction and a camera
    (r, θ, φ) per pixel (the ODS eyes of kernels/stereo.py) instead of the projection's looks from
    the scene's camera, and a moving camera's E_c/E_F per pixel (None or left out: at rest); no
    edge supersampling then (``settings.samples`` must be 1). A moving camera's looks are boosted
    and its pixels' redshifts get E_c/E_F (docs/MOTION.md)."""
    session = Session() if session is None else session
    t0 = time.perf_counter()
    textures = SceneTextures(res, cache=session.textures)  # loads textures first: a bad sky fails before tracing
    projection = Projection.of(settings, res.scene.camera.velocity)
    v = res.variant
    n = projection.width * projection.height
    if rays is None:
        looks, origins = session.buffer(("looks", v.device, v.precision, projection), lambda: projection.pixel_looks(v)), None
        doppler = session.buffer(("doppler", v.device, v.precision, projection), lambda: projection.pixel_doppler(v)) if projection.moving else None
    elif settings.samples != 1:
        raise ValueError("per-ray origins have no edge supersampling: samples must be 1")
    else:
        looks, origins, doppler = (*rays, None)[:3]
    batch = session.buffer(("rays", v.device, v.precision, n, res.through), lambda: RayBatch.allocate(n, v, res.through))
    shaded = session.buffer(
        ("shade", v.device, n), lambda: (wp.empty(n, dtype=wp.vec4f, device=v.device), wp.empty(n, dtype=wp.vec2f, device=v.device))
    )  # fmt: skip
    tracer = Tracer(res)
    t1 = time.perf_counter()
    tracer.trace(looks, progress, out=batch, origins=origins)
    t2 = time.perf_counter()
    rgba, disk_aov = shade(textures, batch, projection, out=shaded, doppler=doppler)
    aa = supersample_edges(tracer, textures, batch, projection, rgba, settings.samples) if settings.samples > 1 else {}
    beauty = to_host(rgba, session.host, half).reshape(settings.height, settings.width, 4)
    t3 = time.perf_counter()
    images = batch_aovs(batch, settings.height, settings.width, disk_aov, aovs)
    stats = ray_stats(batch.rays, n)
    stats.update(setup_ms=1e3 * (t1 - t0), trace_ms=1e3 * (t2 - t1), shade_ms=1e3 * (t3 - t2), **aa)
    stats["total_ms"] = 1e3 * (time.perf_counter() - t0)
    session.frames += 1
    metadata = render_metadata(res, settings, textures.info, stats)
    return RenderResult(beauty=beauty, aovs=images, metadata=metadata, stats=stats)


def render_grid(
    scene: Scene,
    settings: RenderSettings,
    min_level: int,
    max_level: int,
    deform_bound: float | None = None,
    progress: Progress = None,
    *,
    background: str = "footprint",
    magnify_sky: bool = False,
    sample_offset: float = 0.0,
    disk_bound: float | None = None,
    dilate_disk_edge: bool = True,
    session: Session | None = None,
    aovs: Iterable[str] | None = None,
    half: bool = False,
    resolved: Resolved | None = None,
) -> RenderResult:
    """Render ``scene`` through an adaptive grid ([VE21]); same result fields as ``render``
    (``half``: a float16 beauty; ``resolved``: the scene validated and resolved already).

    ``deform_bound`` in radians (None: ``grid.default_deform_bound``); ``background`` "footprint"
    (summed-area table over the pixel footprint) or "point" (bilinear at the pixel centre, as the
    per-pixel renderer); ``sample_offset`` ½ puts lattice points on pixel centres (verification).
    ``settings.samples`` > 1: the frame's edge pixels are supersampled with exact rays
    (kernels/antialias.py).

    Raises ValidationError, VariantError, SkyError or RenderCancelled.
    """
    session = Session() if session is None else session
    checked = settings if settings.method in METHODS else replace(settings, method=METHODS[0])
    res = resolve_render(scene, checked) if resolved is None else resolved
    check_levels(settings, min_level, max_level)
    t0 = time.perf_counter()
    textures = SceneTextures(res, cache=session.textures)
    tracer = Tracer(res)
    v = res.variant
    key = ("grid", v.device, v.precision, Projection.of(settings, scene.camera.velocity), min_level, max_level, float(sample_offset), res.through)
    grid = session.buffer(
        key, lambda: AdaptiveGrid(tracer, settings, min_level, max_level, deform_bound, disk_bound, sample_offset, dilate_disk_edge)
    )  # fmt: skip
    grid.retarget(tracer, deform_bound, disk_bound, dilate_disk_edge)
    frame = session.buffer(key + ("frame", background, bool(magnify_sky)), lambda: GridFrame(grid, textures, background, magnify_sky))
    frame.grid, frame.textures = grid, textures
    t1 = time.perf_counter()
    reused = grid.is_current  # the session's grid holds this scene already, up to the camera's φ
    if not reused:
        grid.build(progress)
    frame.phi_offset = float(scene.camera.phi) - grid.built_phi
    frame.generate(progress)
    aa = supersample_grid_edges(tracer, textures, frame, settings.samples, progress) if settings.samples > 1 else {}
    beauty = frame.beauty(session.host, half)
    images = frame.aovs(aovs, session.host)
    stats = {f"grid_{k}": v for k, v in ray_stats(grid.points, grid.n_points, grid.point_level).items()}
    stats.update(frame_stats(frame.aov))
    stats.update(grid.stats())
    stats.update(setup_ms=1e3 * (t1 - t0), frame_ms=frame.frame_ms, trace_ms=0.0 if reused else grid.grid_build_ms)
    stats.update(aa)
    stats["grid_reused"] = reused
    stats["total_ms"] = 1e3 * (time.perf_counter() - t0)
    session.frames += 1
    metadata = render_metadata(
        res, settings, textures.info, stats, method="grid",
        grid={
            "min_level": min_level, "max_level": max_level, "deform_bound": grid.deform_bound,
            "disk_bound": grid.disk_bound, "sample_offset": grid.sample_offset, "background": background,
            "magnify_sky": bool(magnify_sky), "dilate_disk_edge": grid.dilate_disk_edge,
            "finest_block_px": grid.finest_px, "rays_per_level": stats["rays_per_level"], "through": grid.through,
            "hash": grid.built_hash, "reused": reused, "phi_offset": frame.phi_offset,
        },
    )  # fmt: skip
    return RenderResult(beauty=beauty, aovs=images, metadata=metadata, stats=stats)


__all__ = ["orthographic_rays", "prepare", "render", "render_grid", "render_pixels", "resolve_render"]
