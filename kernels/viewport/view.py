"""A free view of the hole and the lattice of grid positions around it (no Warp).

A :class:`View` is what one redraw of the viewport shows: the eye's Boyer–Lindquist (r, θ, φ), its
orientation in the ZAMO frame there (``look``: rows in (forward, right, up), as
kernels/projection.py) and a pinhole frustum (size, horizontal field of view, lens shift).
:func:`view_from_matrices` makes one from 4×4 view and projection matrices in OpenGL conventions
(Blender's ``RegionView3D.view_matrix`` / ``window_matrix``) and the hole's world matrix.

Only r and θ change the geodesics (the metric is stationary and axisymmetric): φ is an offset of
φ∞ and of the disk's φ, the orientation a rotation of the look directions, and a moving eye's
velocity (``velocity``, docs/MOTION.md) the boost of its look directions into the ZAMO frame: the
360° grids, traced at rest, are resampled through it. Grids are therefore
traced at the nodes of a lattice in (ln r, θ) ([Z23] §9.2.2 proposes the four grids around the
camera): node (i, j) at ln r = i·h_r, θ = (j + ½)·h_θ with h_θ = π/n_θ, n_θ even, so that no node
lies on the spin axis nor in the disk plane. A view in the cell (i, j) … (i + 1, j + 1) is
interpolated bilinearly from the cell's four corner grids with weights from its fractional
position (a, b) in the cell.

Spacing. The error a frame between grids adds grows about linearly with their spacing (measured
on camera paths: docs/BENCHMARKS.md, and for the lattice by tools/replay_nav.py --convergence in
docs/VIEWPORT.md), so :meth:`ViewLattice.for_error_bound` scales a spacing measured to add
``MEASURED_ERROR`` at ``MEASURED_SPACING`` linearly to the bound asked for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..motion import check_velocity
from ..projection import check_look
from ..quality import DEFAULT_ERROR_BOUND  # the interpolation's added error, as the camera paths' bound
from ..scene import ValidationError

MAX_COARSE = 4  # the coarsest fallback lattice: every 4th node
SNAP = 1e-9  # cell fractions this close to 0 or 1 are snapped: a view on a node is that node's grid
# Measured (docs/VIEWPORT.md; docs/bench/2026-12-16_cpu_viewport_convergence.json: tools/replay_nav.py
# --convergence, CPU, 96x54 views, 256-row grids, six views of the recorded navigation): the mean
# sRGB error a view in the middle of a cell adds over a view on a node (both against exact
# per-pixel renders) for cells of (h_r, h_θ) below. Measured order 1.14-1.16 per halving, so the
# linear model errs on the safe side for smaller bounds.
MEASURED_SPACING = (0.05, math.pi / 64)
MEASURED_ERROR = 3.35 / 255.0


@dataclass(frozen=True)
class View:
    """One redraw's camera (module docstring). ``fov_deg``: horizontal; ``shift_x``/``shift_y``:
    lens shift as fractions of the frame's width (Blender's shift with a horizontal fit)."""

    r: float
    theta: float
    phi: float
    width: int
    height: int
    fov_deg: float = 50.0
    look: tuple[float, ...] | None = None
    shift_x: float = 0.0
    shift_y: float = 0.0
    velocity: tuple[float, float, float] | None = None  # the eye's β relative to its ZAMO (docs/MOTION.md)

    def check(self) -> None:
        """ValidationError for a view the engine cannot draw (NaN, a zero-sized frame ...)."""
        for name in ("r", "theta", "phi", "fov_deg", "shift_x", "shift_y"):
            if not math.isfinite(getattr(self, name)):
                raise ValidationError(f"view {name} must be finite, got {getattr(self, name)!r}")
        if not (isinstance(self.width, (int, np.integer)) and isinstance(self.height, (int, np.integer))) or self.width < 1 or self.height < 1:
            raise ValidationError(f"view size must be positive integers, got {self.width!r}x{self.height!r}")
        if not 0.0 < self.fov_deg < 180.0:
            raise ValidationError(f"view field of view must lie in (0, 180) degrees, got {self.fov_deg}")
        if not 0.0 <= self.theta <= math.pi:
            raise ValidationError(f"view theta must lie in [0, pi], got {self.theta}")
        try:
            check_look(self.look)
            check_velocity(self.velocity)
        except ValueError as e:
            raise ValidationError(f"view {e}") from None


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def view_from_matrices(view_matrix, window_matrix, hole_matrix, units_per_m: float, width: int, height: int) -> View:
    """The :class:`View` of an OpenGL-style perspective view (4×4 ``view_matrix``: world → eye,
    the eye looking along −Z with +Y up; ``window_matrix``: eye → clip) of a hole whose world
    matrix is ``hole_matrix`` (its +Z the spin axis, +X the direction φ = 0; scale ignored), at
    ``units_per_m`` world units per M, drawn at ``width`` × ``height`` pixels.

    The frustum: x_ndc = P₀₀·x/(−z) + …, so the half-width tangent is 1/P₀₀ and the off-centre
    terms P₀₂, P₁₂ are the lens shift (P₀₂/P₀₀, P₁₂/P₁₁ in tangent units). ValidationError for a
    non-perspective matrix, the eye at the centre or a non-positive scale."""
    V = np.asarray(view_matrix, dtype=np.float64).reshape(4, 4)
    P = np.asarray(window_matrix, dtype=np.float64).reshape(4, 4)
    H = np.asarray(hole_matrix, dtype=np.float64).reshape(4, 4)
    if not (units_per_m > 0.0 and math.isfinite(units_per_m)):
        raise ValidationError(f"units per M must be positive, got {units_per_m}")
    if not (np.isfinite(V).all() and np.isfinite(P).all() and np.isfinite(H).all()):
        raise ValidationError("view, projection or hole matrix is not finite")
    if abs(P[3, 2] + 1.0) > 1e-6 or P[0, 0] <= 0.0 or P[1, 1] <= 0.0:
        raise ValidationError("the view is not a perspective projection (orthographic views have no eye position)")
    inv = np.linalg.inv(V)
    eye, axes = inv[:3, 3], inv[:3, :3]  # columns: the eye's +X (right), +Y (up), +Z (back) in world
    axes = np.stack([_unit(axes[:, 0]), _unit(axes[:, 1]), _unit(axes[:, 2])], axis=1)
    rot = np.stack([_unit(H[:3, 0]), _unit(H[:3, 1]), _unit(H[:3, 2])], axis=1)  # the hole's axes (scale ignored)
    p = rot.T @ (eye - H[:3, 3])
    dist = float(np.linalg.norm(p))
    if dist == 0.0:
        raise ValidationError("the view's eye sits exactly at the black hole's centre")
    theta = math.acos(max(-1.0, min(1.0, p[2] / dist)))
    phi = math.atan2(p[1], p[0])
    st, ct, sp, cp = math.sin(theta), math.cos(theta), math.sin(phi), math.cos(phi)
    e_r, e_th, e_ph = np.array([st * cp, st * sp, ct]), np.array([ct * cp, ct * sp, -st]), np.array([-sp, cp, 0.0])
    zamo = rot @ np.stack([-e_r, e_ph, -e_th], axis=1)  # columns forward, right, up (world)
    cam = np.stack([-axes[:, 2], axes[:, 0], axes[:, 1]], axis=1)  # the eye's forward, right, up (world)
    look = zamo.T @ cam  # rows (forward, right, up) of the ZAMO frame; columns the eye's axes
    u, _s, vt = np.linalg.svd(look)  # re-orthonormalise float32 matrices
    look = u @ vt
    tan_half = 1.0 / P[0, 0]
    return View(
        r=dist / units_per_m, theta=theta, phi=phi, width=int(width), height=int(height),
        fov_deg=math.degrees(2.0 * math.atan(tan_half)), look=tuple(float(x) for x in look.ravel()),
        shift_x=float(P[0, 2]) / 2.0, shift_y=float(P[1, 2]) * float(P[0, 0]) / (2.0 * float(P[1, 1])),
    )  # fmt: skip


def view_matrix_looking_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = np.array([0.0, 0.0, 1.0])) -> np.ndarray:
    """A 4×4 OpenGL view matrix (world → eye) of an eye at ``eye`` looking at ``target``."""
    f = _unit(np.asarray(target, float) - np.asarray(eye, float))
    s = np.cross(f, up)
    if np.linalg.norm(s) < 1e-9:
        s = np.cross(f, np.array([0.0, 1.0, 0.0]))
    s = _unit(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ np.asarray(eye, float)
    return m


def perspective_matrix(fov_deg: float, aspect: float, near: float = 0.1, far: float = 1000.0) -> np.ndarray:
    """A 4×4 OpenGL projection of horizontal field of view ``fov_deg`` and width/height ``aspect``."""
    t = math.tan(math.radians(fov_deg) / 2.0)
    m = np.zeros((4, 4))
    m[0, 0], m[1, 1] = 1.0 / t, aspect / t
    m[2, 2], m[2, 3], m[3, 2] = (far + near) / (near - far), 2.0 * far * near / (near - far), -1.0
    return m


@dataclass(frozen=True)
class ViewLattice:
    """Grid positions in (ln r, θ) (module docstring): spacing ``h_r`` in ln r and π/``n_theta``
    in θ (``n_theta`` even)."""

    h_r: float = MEASURED_SPACING[0]
    n_theta: int = 64

    def __post_init__(self):
        if not (self.h_r > 0.0 and math.isfinite(self.h_r)):
            raise ValidationError(f"lattice spacing in ln r must be positive, got {self.h_r!r}")
        if not (isinstance(self.n_theta, (int, np.integer)) and self.n_theta >= 2 and self.n_theta % 2 == 0):
            raise ValidationError(f"lattice rows in theta must be an even integer >= 2, got {self.n_theta!r}")

    @property
    def h_theta(self) -> float:
        return math.pi / self.n_theta

    @classmethod
    def for_error_bound(cls, error_bound: float = DEFAULT_ERROR_BOUND) -> ViewLattice:
        """The lattice whose cells add at most ``error_bound`` (mean sRGB, 0..1) by the linear
        error model of the module docstring; the θ rows rounded to an even count."""
        if not (error_bound > 0.0 and math.isfinite(error_bound)):
            raise ValidationError(f"error bound must be a positive number, got {error_bound!r}")
        scale = error_bound / MEASURED_ERROR
        n_theta = max(2, 2 * math.ceil(math.pi / (MEASURED_SPACING[1] * scale) / 2.0))
        return cls(h_r=MEASURED_SPACING[0] * scale, n_theta=n_theta)

    def node(self, i: int, j: int) -> tuple[float, float]:
        """(r, θ) of node (i, j)."""
        return math.exp(i * self.h_r), (j + 0.5) * self.h_theta

    def cell(self, r: float, theta: float, s: int = 1) -> tuple[int, int, float, float]:
        """(i, j, a, b): the cell (i, j) … (i + s, j + s) of the lattice of every s-th node
        (s = 1: the lattice itself; coarser cells are the fallback while fine grids are missing)
        holding (r, θ), and the fractions (a, b) ∈ [0, 1]² of the way across it. Views nearer a
        pole than the first row lie in the edge cell with b clamped (drawn from the edge row)."""
        x = math.log(r) / self.h_r / s
        y = (theta / self.h_theta - 0.5) / s
        i = math.floor(x)
        j = min(max(math.floor(y), 0), (self.n_theta - 1) // s - 1)
        a, b = x - i, min(max(y - j, 0.0), 1.0)
        a = 0.0 if a < SNAP else (1.0 if a > 1.0 - SNAP else a)
        b = 0.0 if b < SNAP else (1.0 if b > 1.0 - SNAP else b)
        return s * i, s * j, a, b

    def corners(self, r: float, theta: float, s: int = 1) -> list[tuple[tuple[int, int], float]]:
        """The four corner nodes of the view's cell (of every s-th node) with their bilinear
        weights, in the order (i, j), (i + s, j), (i, j + s), (i + s, j + s)."""
        i, j, a, b = self.cell(r, theta, s)
        return [((i, j), (1.0 - a) * (1.0 - b)), ((i + s, j), a * (1.0 - b)), ((i, j + s), (1.0 - a) * b), ((i + s, j + s), a * b)]

    def coarse_steps(self) -> list[int]:
        """The coarser lattices (every s-th node) the fallback may use: s = 2 and 4 where a cell
        still spans θ (coarser cells add more error than the nearest grid: measured on the
        replay, docs/VIEWPORT.md)."""
        out, s = [], 2
        while (self.n_theta - 1) // s >= 1 and s <= MAX_COARSE:
            out.append(s)
            s *= 2
        return out

    def distance(self, node: tuple[int, int], r: float, theta: float) -> float:
        """Distance from (r, θ) to a node in cell units (ln r / h_r, θ / h_θ)."""
        nr, nt = self.node(*node)
        return math.hypot(math.log(r / nr) / self.h_r, (theta - nt) / self.h_theta)


__all__ = [
    "DEFAULT_ERROR_BOUND",
    "View",
    "ViewLattice",
    "perspective_matrix",
    "view_from_matrices",
    "view_matrix_looking_at",
]
