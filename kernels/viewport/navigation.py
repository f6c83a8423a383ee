"""A recorded navigation for measurements and tests: view matrices as a viewport produces them.

:func:`recorded_navigation` returns ``n`` OpenGL view matrices (world → eye; the hole at the
origin, its spin axis +Z, 1 world unit = 1 M) of an artist flying around the hole, in four legs:
an orbit at r = 50 above the disk plane, a pass across the disk plane (θ from 0.45π to 0.60π at
r = 50, outside the disk), a quick reversal (back to 0.45π at three times the speed, then still)
and a dolly in to r = 6. The eye looks at the hole with a slow sway (the orientation is free).
:func:`views` converts them with :func:`~kernels.viewport.view.view_from_matrices`, as the add-on
converts Blender's.
"""

from __future__ import annotations

import math

import numpy as np

from .view import View, perspective_matrix, view_from_matrices, view_matrix_looking_at

LEGS = ("orbit", "disk-pass", "reversal", "dolly")


def _eye(r: float, theta: float, phi: float) -> np.ndarray:
    return r * np.array([math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)])


def navigation_positions(n: int = 300) -> list[tuple[str, float, float, float]]:
    """(leg, r, θ, φ) of each of ``n`` redraws (module docstring)."""
    k = [n // 4, n // 4, n // 4, n - 3 * (n // 4)]
    out = []
    for t in np.linspace(0.0, 1.0, k[0], endpoint=False):
        out.append(("orbit", 50.0, 0.45 * math.pi, 0.8 * math.pi * t))
    phi0 = 0.8 * math.pi
    for t in np.linspace(0.0, 1.0, k[1], endpoint=False):  # across the plane, beyond r_out = 40
        out.append(("disk-pass", 50.0, (0.45 + 0.15 * t) * math.pi, phi0))
    for t in np.linspace(0.0, 1.0, k[2], endpoint=False):  # back at three times the speed, then still
        out.append(("reversal", 50.0, (0.60 - 0.15 * min(1.0, 3.0 * t)) * math.pi, phi0))
    for t in np.linspace(0.0, 1.0, k[3]):
        out.append(("dolly", 50.0 * (6.0 / 50.0) ** t, 0.45 * math.pi, phi0 + 0.1 * t))
    return out


def recorded_navigation(n: int = 300, fov_deg: float = 50.0, aspect: float = 16.0 / 9.0) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(leg, view matrix, projection matrix) of each redraw (module docstring)."""
    proj = perspective_matrix(fov_deg, aspect)
    out = []
    for k, (leg, r, theta, phi) in enumerate(navigation_positions(n)):
        eye = _eye(r, theta, phi)
        sway = 0.08 * r * np.array([math.sin(0.05 * k), math.cos(0.07 * k), 0.5 * math.sin(0.03 * k)])
        out.append((leg, view_matrix_looking_at(eye, sway), proj))
    return out


def views(n: int = 300, width: int = 160, height: int = 90, fov_deg: float = 50.0) -> list[tuple[str, View]]:
    """The recorded navigation as :class:`View` s at ``width`` × ``height``."""
    hole = np.eye(4)
    return [(leg, view_from_matrices(vm, pm, hole, 1.0, width, height)) for leg, vm, pm in recorded_navigation(n, fov_deg, width / height)]


__all__ = ["LEGS", "navigation_positions", "recorded_navigation", "views"]
