"""What a grid depends on, resolved once: its levels, its bounds, and its key.

A grid's traced values depend on the spin, the camera (all of it but φ), the disk's radii and
transparency, the integrator (precision, tolerance, step limit), the projection and the grid's
own levels, bounds, sample offset and edge dilation — not on the camera's φ: the metric is
stationary and axisymmetric, so a camera turned by Δφ about the spin axis sees every geodesic
turned with it, and a frame is made from the same grid with φ∞ and the disk's φ offset by Δφ.
Nor on the device (the values agree to round-off), the disk's colouring or the sky, which only
frame generation reads. An orbit at fixed r and θ needs one grid.

:func:`grid_key` is the one statement of that dependence: a still's session reuses its grid
when the key is unchanged (kernels/pipeline.py), a camera path shares one grid between frames of
equal keys (kernels/paths/schedule.py), a stored grid is filed under the hash of its key
(kernels/grid/store.py, kernels/paths/plan.py) and the viewport's node grids share the key but
for the camera (kernels/viewport/cache.py). :func:`grid_levels` is the one reading of the
settings' grid levels (None: the default; 0 is a level).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass

from ..projection import Projection
from ..resolved import Resolved
from ..scene import RenderSettings, ValidationError
from .levels import default_deform_bound, default_levels, nearest_disk_distance

FORMAT = 3  # of grid keys and stored grids; 2: the whole projection; 3: the whole camera but φ


def grid_levels(settings: RenderSettings) -> tuple[int, int]:
    """(min_level, max_level) of the grid ``settings`` ask for: each the settings' own where it is
    given (0 is a level), else :func:`~kernels.grid.levels.default_levels`'."""
    lo, hi = default_levels(settings)
    return (lo if settings.min_level is None else settings.min_level, hi if settings.max_level is None else settings.max_level)


def grid_bounds(res: Resolved, projection: Projection, deform_bound: float | None = None,
                disk_bound: float | None = None) -> tuple[float, float]:  # fmt: skip
    """(deform_bound, disk_bound) in radians and M: ``deform_bound`` None is one pixel's angle
    (kernels/grid/levels.py), ``disk_bound`` None the deformation bound seen as a length on the
    disk where it is nearest the camera. Raises ValidationError for a bound that is no angle."""
    if deform_bound is None:
        deform_bound = default_deform_bound(projection)
    if not (deform_bound >= 0.0 and math.isfinite(deform_bound)):
        raise ValidationError(f"deform_bound must be a finite number >= 0 (radians), got {deform_bound!r}")
    if disk_bound is None:
        disk_bound = float(deform_bound) * nearest_disk_distance(res.scene.camera, res.r_in, res.r_out)
    return float(deform_bound), float(disk_bound)


@dataclass(frozen=True)
class GridSpec:
    """A grid before it is allocated: the attributes :func:`grid_key` reads of an
    :class:`~kernels.grid.AdaptiveGrid`, resolved from a scene and settings."""

    resolved: Resolved
    projection: Projection
    min_level: int
    max_level: int
    deform_bound: float
    disk_bound: float
    sample_offset: float = 0.0
    dilate_disk_edge: bool = True

    @classmethod
    def of(cls, res: Resolved, settings: RenderSettings) -> GridSpec:
        """The grid a render, a path or a stored sequence traces for ``settings`` (default bounds
        where the settings give none, lattice on pixel corners, disk edges dilated)."""
        projection = Projection.of(settings, res.scene.camera.velocity)  # a moving camera's boosted looks
        lo, hi = grid_levels(settings)
        return cls(res, projection, lo, hi, *grid_bounds(res, projection, settings.deform_bound))

    @property
    def variant(self):
        return self.resolved.variant

    @property
    def through(self) -> bool:
        return self.resolved.through


UNKEYED_WHEN_NONE = ("ortho_scale",)  # projection fields added since FORMAT 3: absent from the keys where unset (no grid re-traced)


def grid_key(grid) -> dict:
    """Everything the traced values of ``grid`` (an AdaptiveGrid or a :class:`GridSpec`) depend
    on, JSON-friendly (module docstring)."""
    res = grid.resolved
    return {
        "format": FORMAT,
        "spin": res.spin,
        "camera": {f.name: _plain(getattr(res.scene.camera, f.name)) for f in dataclasses.fields(res.scene.camera) if f.name != "phi"},
        "disk_radii": list(res.disk_radii) if res.disk_radii is not None else None,
        "through": bool(grid.through),
        "precision": grid.variant.precision,
        "tolerance": res.tolerance,
        "max_steps": res.max_steps,
        # The whole projection: a grid traced for another lens, sensor, shift, margin or camera
        # orientation holds other rays.
        "projection": {f.name: _plain(getattr(grid.projection, f.name)) for f in dataclasses.fields(grid.projection)
                       if not (f.name in UNKEYED_WHEN_NONE and getattr(grid.projection, f.name) is None)},
        "levels": [grid.min_level, grid.max_level],
        "deform_bound": grid.deform_bound,
        "disk_bound": grid.disk_bound,
        "sample_offset": grid.sample_offset,
        "dilate_disk_edge": grid.dilate_disk_edge,
    }


CAMERA_PARTS = ("camera", "disk_bound")  # what a key holds of the camera's position (disk_bound: from its distance)


def lattice_key(key: dict) -> dict:
    """``key`` without the camera: what the grids of every camera position share (the
    viewport's node grids, kernels/viewport/cache.py)."""
    return {name: value for name, value in key.items() if name not in CAMERA_PARTS}


def _plain(value):
    """A field as JSON: enums by label, tuples as lists."""
    if hasattr(value, "label"):
        return value.label
    return list(value) if isinstance(value, tuple) else value


def content_hash(key: dict) -> str:
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()


__all__ = ["FORMAT", "GridSpec", "content_hash", "grid_bounds", "grid_key", "grid_levels", "lattice_key"]
