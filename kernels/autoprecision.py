"""Precision and tolerance chosen by the scene (docs/TRADEOFF.md), from the extremes matrix.

float32 loses accuracy where the camera's pixels are small: a ray's position is rounded to ~6e-8
of r at every step, which moves its impact parameter by ~1e-7·r and so the picture by an angle of
~1e-7 seen from the camera (the same at r = 40 and at 1e4), more near the axis and the horizon.
The extremes matrix (tools/extremes.py) measures, for every (precision, tolerance) of its
``SETTINGS`` against the float64 1e-12 reference, the *image shift*: the sky-direction error p99
divided by the lens's local magnification (the angle at the camera by which the picture moves;
the raw sky-direction error is unbounded at the shadow's edge, whatever the precision), over
spins a ∈ {0, ±0.5, 0.9, 0.99, 0.999, 0.9999}, radii r₊ + 0.05 .. 1e4, camera angles θ 1e-4 .. π/2
and two views (the whole sky and a narrow one framing the hole). ``kernels/data/precision.json``
is its table (``tools/extremes.py --rule-out``): per setting, radius column and θ, the worst
image shift, the worst change of fate off the edges and the worst excess of unresolved rays, and
each setting's cost relative to the cheapest.

The rule: a setting is *safe* for a camera at (r, θ) whose pixel spans p radians
(:attr:`kernels.projection.Projection.pixel_angle`) when, in the matrix cells around (r, θ) (the
bracketing radius columns and angles; θ and π − θ alike), it moved the image by at most
``PIXEL_FRACTION``·p, changed no fate off the edges and left no more rays unresolved than the
reference. A tolerance between the measured ones is judged by the next looser one measured.
Outside the matrix (r beyond 1e4, θ within 1e-4 of the axis, a tolerance looser than 1e-3) nothing
is known: not safe.

- ``precision="auto"``: the cheapest safe setting (tolerance too, unless given: then the cheaper
  precision that is safe at that tolerance); none safe: the most accurate one measured, said so.
- a preset's precision (``source="preset"``), or the default float64 where the user asked for
  none (``"default"``, the CLI): kept when safe, else replaced by the automatic choice.
- an explicit precision: kept; when it is not safe, :attr:`PrecisionChoice.warning` says so and
  what ``auto`` would pick.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, replace

from .motion import check_velocity, lorentz_gamma
from .projection import Projection
from .scene import RenderSettings, Scene, ValidationError, validate

RULE_PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "precision.json")
AUTO = "auto"
PIXEL_FRACTION = 0.5  # the bound: half a pixel, a margin for scenes between the matrix's cells
SOURCES = ("auto", "preset", "default", "explicit")
_table: dict | None = None


def rule_table(path: str = RULE_PATH) -> dict:
    """The shipped table (read once)."""
    global _table
    if path != RULE_PATH:
        with open(path) as f:
            return json.load(f)
    if _table is None:
        with open(path) as f:
            _table = json.load(f)
    return _table


@dataclass(frozen=True)
class PrecisionChoice:
    """What a render uses and why (recorded as ``metadata["precision_choice"]``)."""

    precision: str
    tolerance: float
    source: str  # auto, preset, default (the engine's float64 where none was asked for), explicit
    r: float  # camera radius (M)
    pixel_rad: float  # the camera's pixel angle
    bound_rad: float  # PIXEL_FRACTION · pixel_rad
    predicted_rad: float | None  # worst matrix sky-direction error p99 at this r; None: not measured
    safe: bool
    reason: str

    def as_dict(self) -> dict:
        return asdict(self)

    @property
    def message(self) -> str:
        """One line for the CLI and the add-on."""
        return f"precision {self.precision}, tolerance {self.tolerance:g} ({self.source}: {self.reason})"

    @property
    def warning(self) -> str | None:
        """Why the choice is not known to be safe (an explicit one, or nothing measured is), else None."""
        return None if self.safe else self.reason


def _settings_of(table: dict) -> list[tuple[str, float]]:
    out = []
    for key in table["settings"]:
        p, t = key.split("@")
        out.append((p, float(t)))
    return out


def _bracket(values: list[tuple[float, float]], x: float) -> tuple[int, int] | None:
    """Indices (lo, hi) of the measured ranges [v0, v1] (ascending) around ``x``; None outside."""
    if x < values[0][0] * (1.0 - 1e-9) or x > values[-1][1] * (1.0 + 1e-9):
        return None
    lo = max(k for k, v in enumerate(values) if v[0] <= x * (1.0 + 1e-9))
    hi = min(k for k, v in enumerate(values) if v[1] >= x * (1.0 - 1e-9))
    return min(lo, hi), max(lo, hi)


def predicted_error(precision: str, tolerance: float, r: float, theta: float, table: dict | None = None) -> tuple[float | None, str]:
    """(the worst image shift p99 in rad that the matrix measured around this camera, or None where
    it measured nothing, inf where the setting changed fates or left rays unresolved; and why) of
    ``precision`` at ``tolerance`` for a camera at (r, θ) (module docstring)."""
    table = rule_table() if table is None else table
    tols = sorted(t for p, t in _settings_of(table) if p == precision and t >= tolerance * (1.0 - 1e-9))
    if not tols:
        return None, f"{precision} at tolerance {tolerance:g} is looser than the extremes matrix measured"
    key = f"{precision}@{tols[0]:g}"
    th = min(theta, math.pi - theta)  # the metric and the disk are symmetric about the equator
    rk = _bracket([tuple(c) for c in table["r_columns"]], r)
    tj = _bracket([(t, t) for t in table["thetas"]], th)
    if rk is None or tj is None:
        return None, f"camera (r = {r:.4g}, theta = {theta:.3g}) lies outside the extremes matrix"
    worst, measured = 0.0, 0
    for row in table["worst"][key][rk[0] : rk[1] + 1]:
        for w in row[tj[0] : tj[1] + 1]:
            if w["fate_off_edge"] > 0.0 or w["unresolved_excess"] > 0.0 or w["nonfinite"]:
                return math.inf, f"{key} changed fates or left rays unresolved near r = {r:.4g} in the extremes matrix"
            measured += w["sky_views"]
            worst = max(worst, w["image_shift_p99_rad"])
    if not measured:
        return None, f"no ray escaped in the extremes matrix's cells around r = {r:.4g}, theta = {theta:.3g}"
    return worst, f"{key}: the image moved up to {worst:.2g} rad (p99) near r = {r:.4g}, theta = {theta:.3g} in the extremes matrix"


def _pixel_angle(settings: RenderSettings, camera=None) -> float:
    """The camera's smallest pixel as an angle of the ZAMO frame the rays are traced in: a moving
    camera's image magnifies the ZAMO's directions towards its motion by up to γ(1 + β), so an
    error of the traced directions moves its image by that much more (docs/MOTION.md)."""
    pixel = float(Projection.of(settings).pixel_angle)
    v = None if camera is None else check_velocity(camera.velocity)
    if v is None:
        return pixel
    beta = math.sqrt(sum(x * x for x in v))
    return pixel / (lorentz_gamma(v) * (1.0 + beta))


def stand_in(settings: RenderSettings) -> RenderSettings:
    """``settings`` with a concrete precision (float64) where it is ``auto``: for validation."""
    return replace(settings, precision="float64") if settings.precision == AUTO else settings


def choose(scene: Scene, settings: RenderSettings, source: str | None = None, table: dict | None = None) -> PrecisionChoice:
    """The precision and tolerance for ``scene`` and ``settings`` (module docstring). ``source``:
    None means "auto" when ``settings.precision`` is ``auto``, else "explicit". Raises
    ValidationError for unusable input."""
    table = rule_table() if table is None else table
    validate(scene, stand_in(settings))
    source = source or (AUTO if settings.precision == AUTO else "explicit")
    if source not in SOURCES:
        raise ValueError(f"source must be one of {SOURCES}, got {source!r}")
    r, theta = float(scene.camera.r), float(scene.camera.theta)
    pixel = _pixel_angle(settings, scene.camera)
    bound = PIXEL_FRACTION * pixel
    common = {"r": r, "pixel_rad": pixel, "bound_rad": bound}
    if settings.precision != AUTO:
        tol = settings.resolved_tolerance()
        err, why = predicted_error(settings.precision, tol, r, theta, table)
        safe = err is not None and err <= bound
        if safe or source == "explicit":
            note = f"{why}, {'within' if safe else 'more than'} half this camera's pixel ({pixel:.2g} rad)"
            if not safe:
                auto = choose(scene, replace(settings, precision=AUTO, tolerance=None), table=table)
                note += f"; --precision auto would pick {auto.precision} at tolerance {auto.tolerance:g}"
            return PrecisionChoice(settings.precision, tol, source, predicted_rad=err, safe=safe, reason=note, **common)
        auto = choose(scene, replace(settings, precision=AUTO, tolerance=None), table=table)
        whose = "the preset's" if source == "preset" else "the default"
        return replace(auto, source=source, reason=f"{whose} {settings.precision} at {tol:g} is not safe here ({why}); {auto.reason}")
    cost = table["relative_cost"]
    candidates = sorted(_settings_of(table), key=lambda pt: cost[f"{pt[0]}@{pt[1]:g}"])
    if settings.tolerance is not None:  # the tolerance is the user's: choose the precision alone
        t = float(settings.tolerance)
        candidates = [(p, t) for p in dict.fromkeys(p for p, _ in candidates)]
    for p, t in candidates:
        try:
            validate(scene, replace(settings, precision=p, tolerance=t))
        except ValidationError:
            continue  # e.g. a tolerance below float32's floor
        err, why = predicted_error(p, t, r, theta, table)
        if err is not None and err <= bound:
            return PrecisionChoice(p, t, source, predicted_rad=err, safe=True,
                                   reason=f"the cheapest measured setting within half a pixel ({pixel:.2g} rad) at r = {r:.4g}: {why}", **common)  # fmt: skip
    p, t = ("float64", float(settings.tolerance)) if settings.tolerance is not None else min(
        _settings_of(table), key=lambda pt: (pt[0] != "float64", pt[1]))  # fmt: skip
    err, why = predicted_error(p, t, r, theta, table)
    return PrecisionChoice(p, t, source, predicted_rad=err, safe=False,
                           reason=f"no measured setting is known to stay within half a pixel ({pixel:.2g} rad) here: the most accurate, {why}", **common)  # fmt: skip


def settle(scene: Scene, settings: RenderSettings, source: str | None = None) -> tuple[RenderSettings, PrecisionChoice]:
    """(``settings`` with the chosen precision and tolerance, the choice)."""
    c = choose(scene, settings, source)
    return replace(settings, precision=c.precision, tolerance=c.tolerance), c


def settle_frames(scenes: list[Scene], settings: RenderSettings, source: str | None = None) -> tuple[RenderSettings, PrecisionChoice]:
    """One choice for a sequence: every frame's, the most expensive of them (a sequence keeps one
    precision: its session, grids and interpolation are per precision)."""
    table = rule_table()
    cost = table["relative_cost"]
    choices = [choose(s, settings, source, table) for s in scenes]

    def rank(c: PrecisionChoice):
        return (c.safe, -cost.get(f"{c.precision}@{c.tolerance:g}", math.inf))

    c = min(choices, key=rank)
    return replace(settings, precision=c.precision, tolerance=c.tolerance), c


__all__ = ["AUTO", "PIXEL_FRACTION", "PrecisionChoice", "choose", "predicted_error", "rule_table", "settle", "settle_frames", "stand_in"]
