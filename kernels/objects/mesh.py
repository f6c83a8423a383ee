"""The scene's triangles as a ``wp.Mesh`` in the hole's frame, and the object pass's memory
(the package docstring: kernels/objects/__init__.py)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import warp as wp

from ..antialias import rays_per_side


@dataclass
class SceneMesh:
    """Triangles of the scene's objects in the hole's frame (units of M) with the object of each
    triangle, as a ``wp.Mesh`` on ``device`` (built once per set of objects)."""

    points: np.ndarray  # (V, 3) float32
    faces: np.ndarray  # (F, 3) int32
    face_object: np.ndarray  # (F,) int32
    names: tuple[str, ...]
    device: str
    mesh: Any = field(default=None, repr=False)
    face_object_device: Any = field(default=None, repr=False)

    @classmethod
    def build(cls, points, faces, face_object=None, names=(), device: str = "cpu") -> SceneMesh:
        """Check and upload the triangles. ValueError for malformed input (non-finite points,
        indices out of range, no triangles)."""
        pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
        tri = np.ascontiguousarray(np.asarray(faces, dtype=np.int64).reshape(-1, 3))
        if len(tri) == 0:
            raise ValueError("the scene mesh has no triangles")
        if not np.all(np.isfinite(pts)):
            raise ValueError("the scene mesh has non-finite vertex positions")
        if tri.min() < 0 or tri.max() >= len(pts):
            raise ValueError(f"the scene mesh's triangles index vertices 0..{len(pts) - 1}, found {tri.min()}..{tri.max()}")
        fo = np.zeros(len(tri), np.int32) if face_object is None else np.ascontiguousarray(np.asarray(face_object, np.int32).reshape(-1))
        if len(fo) != len(tri):
            raise ValueError(f"{len(fo)} object indices for {len(tri)} triangles")
        m = cls(pts.astype(np.float32), tri.astype(np.int32), fo, tuple(names), device)
        m.mesh = wp.Mesh(points=wp.array(m.points, dtype=wp.vec3f, device=device), indices=wp.array(m.faces.reshape(-1), dtype=wp.int32, device=device))
        m.face_object_device = wp.array(fo, dtype=wp.int32, device=device)
        return m

    @property
    def n_triangles(self) -> int:
        return int(len(self.faces))

    def radii(self) -> tuple[float, float]:
        """(smallest, largest) distance of a vertex from the hole's centre (units of M): a lower
        bound of the nearest point of any triangle, and the farthest."""
        r = np.linalg.norm(self.points.astype(np.float64), axis=1)
        return float(r.min()), float(r.max())

    def object_spheres(self, max_spheres: int = 64) -> np.ndarray:
        """(n, 4) float32 bounding spheres (centre, radius) holding each object's triangles, widened
        by float32 rounding; one sphere round everything beyond ``max_spheres`` objects."""
        p = self.points.astype(np.float64)
        ids = np.unique(self.face_object)
        groups = [self.faces[self.face_object == i].reshape(-1) for i in ids] if len(ids) <= max_spheres else [self.faces.reshape(-1)]
        out = []
        for g in groups:
            q = p[np.unique(g)]
            c = 0.5 * (q.min(axis=0) + q.max(axis=0))
            r = float(np.linalg.norm(q - c, axis=1).max())
            out.append((*c, r * (1.0 + 1.0e-6) + 1.0e-6 * (np.abs(c).max() + 1.0)))
        return np.asarray(out, np.float32)

    def objects_inside(self, r: float) -> list[str]:
        """Names of the objects with a vertex inside radius ``r`` (the horizon)."""
        inside = np.linalg.norm(self.points.astype(np.float64), axis=1) <= r
        if not inside.any():
            return []
        hit = np.unique(self.face_object[inside[self.faces].any(axis=1)])
        return [self.names[i] if i < len(self.names) else f"object {i}" for i in hit]

    @staticmethod
    def memory_bytes(n_vertices: int, n_triangles: int) -> int:
        """Device bytes of a mesh of this size: points, indices, the object per triangle and the
        BVH (about two nodes of 32 bytes and two bounds of 24 bytes per triangle)."""
        return int(12 * n_vertices + 16 * n_triangles + 2 * (32 + 24) * n_triangles)


def object_pass_bytes(width: int, height: int, samples: int, precision: str, n_vertices: int, n_triangles: int, edge_fraction: float = 0.1) -> int:
    """Device bytes an object pass of a width × height frame needs (records, looks, maps, the
    sub-samples of an ``edge_fraction`` of the pixels, the mesh): for the budget check before a
    bake."""
    n = int(width) * int(height)
    rec = 64 if precision == "float32" else 72
    look = 12 if precision == "float32" else 24
    k = rays_per_side(samples)
    sub = int(n * edge_fraction) * k * k if k > 1 else 0
    return (n + sub) * (rec + look + 32) + n * 16 + SceneMesh.memory_bytes(n_vertices, n_triangles)


def check_objects_memory(width: int, height: int, samples: int, precision: str, device: str, n_vertices: int, n_triangles: int) -> None:
    """Raise BudgetError if an object pass (:func:`object_pass_bytes`) would not fit in the free
    memory of ``device`` (a CUDA device's, else the host's), before anything is allocated."""
    from ..memory import USABLE_FRACTION, BudgetError, available_ram, device_free

    need = object_pass_bytes(width, height, samples, precision, n_vertices, n_triangles)
    free = device_free(device) if str(device).startswith("cuda") else available_ram()
    if free is not None and need > USABLE_FRACTION * free:
        raise BudgetError(
            f"the object pass of a {width}x{height} frame with {n_triangles} triangles needs about {need / 2**30:.1f} GiB "
            f"but {device} has {free / 2**30:.1f} GiB free: lower the resolution or the samples, or hide objects"
        )


__all__ = ["SceneMesh", "check_objects_memory", "object_pass_bytes"]
