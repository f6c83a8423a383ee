"""Shared helpers for engine tests: trace arbitrary look directions with the engine."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from kernels import Camera, Disk, Scene
from kernels.resolved import resolve
from kernels.tracer import Tracer
from kernels.variant import resolve_variant


def cuda_available() -> bool:
    from kernels.variant import available_devices

    return any(d.startswith("cuda") for d in available_devices())


def look_from_frame(n_r, n_theta, n_phi):
    """(fwd, right, up) from look-direction components in (e_r, e_θ, e_φ)."""
    return np.stack([-np.asarray(n_r), np.asarray(n_phi), -np.asarray(n_theta)], axis=-1)


def trace(spin, camera, looks, disk=None, precision="float64", tol=None, device="cpu", max_steps=20000):
    """Trace (n, 3) looks (fwd, right, up) with the engine; returns RayBatch.numpy()."""
    tol = tol if tol is not None else {"float32": 1e-5, "float64": 1e-8}[precision]
    scene = Scene(
        spin=spin,
        camera=Camera(*camera),
        disk=None if disk is None else Disk(r_in=disk[0], r_out=disk[1]),
    )
    variant = resolve_variant(device, precision)
    looks = np.atleast_2d(np.asarray(looks, dtype=np.float64))
    looks = looks / np.linalg.norm(looks, axis=1, keepdims=True)
    arr = wp.array(looks, dtype=variant.vec3, device=variant.device)
    return Tracer(resolve(scene, variant, tol, max_steps)).trace(arr).numpy()


@pytest.fixture
def tracer():
    return trace
