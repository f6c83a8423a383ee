"""Rays that pass close to the spin axis from a camera south of the equator (tracer.store_ray
traces such a camera as its northern mirror image): against the independent float64 scipy
integrator (tests/reference_kerr.py), and their step counts.

Before the mirror, float32 could not resolve θ next to π (one ulp of π is 2.4e-7 rad): a ray
turning within ~1e-4 of the south axis took up to 10⁴ steps and came out up to 4.5e-3 rad off,
and one 1024×512 grid from θ = 0.505π took 15× its northern mirror's trace time (9.4 s against
0.6 s on the shared CPU; 0.12 s after).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
import warp as wp

import reference_kerr as ref
from kernels import Camera, RenderSettings, Scene, preset, render
from kernels.pipeline import resolve_render
from kernels.tracer import RayBatch, Tracer

SPIN = 0.999
EPS = np.array([1e-7, 3e-7, 1e-6, 2e-5, 1e-4, 1e-3])  # the look's angle off the meridian


def unit(theta, phi):
    return np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], -1)


def near_axis_looks(up: float) -> np.ndarray:
    """Looks (fwd, right, up) almost along ±e_θ, ``EPS`` off the camera's meridian plane."""
    looks = np.stack([np.full_like(EPS, 1e-3), EPS, np.full_like(EPS, up)], 1)
    return looks / np.linalg.norm(looks, axis=1)[:, None]


@functools.lru_cache(maxsize=None)
def reference(theta: float, up: float) -> list[dict]:
    """The scipy integrator's rays for ``near_axis_looks(up)`` from (50, θ, 0.3), once per camera."""
    return [ref.trace(SPIN, (50.0, theta, 0.3), (-f, -u, r), r_escape=1.0e6) for f, r, u in near_axis_looks(up)]


def engine_rays(camera, looks, precision):
    res = resolve_render(Scene(spin=SPIN, camera=Camera(*camera), disk=None), RenderSettings(width=4, height=2, precision=precision, device="cpu"))
    fl = np.float64 if precision == "float64" else np.float32
    batch = RayBatch.allocate(len(looks), res.variant, res.through)
    Tracer(res).trace(wp.array(looks.astype(fl), dtype=res.variant.types.vec3, device="cpu"), None, out=batch)
    return batch.rays.numpy()


@pytest.mark.parametrize("theta, up", [(0.505 * math.pi, -1.0), (0.495 * math.pi, 1.0)])
@pytest.mark.parametrize("precision, bound", [("float32", 3.5e-5), ("float64", 4e-6)])
def test_rays_turning_close_to_the_axis(theta, up, precision, bound):
    """Sky directions within 10× the largest measured error (float32 3.5e-6 rad, float64 4.0e-7,
    at both poles) and no more than 100 steps (measured 67; before, 9994 in float32 from the south
    and errors to 4.5e-3 rad, and 2.3e-2 .. 6.9e-2 rad from either side for rays turning at
    sinθ 1e-7 .. 3e-7, inside float32's sin²θ floor: geodesic.camera_ray now traces those as
    crossing the axis)."""
    camera = (50.0, theta, 0.3)
    looks = near_axis_looks(up)
    refs = reference(theta, up)
    assert {x["fate"] for x in refs} == {"escaped"}
    rays = engine_rays(camera, looks, precision)
    assert (rays["fate"] == 0).all()
    # Only where the reference holds its own Carter q: for the ray turning at sinθ ~1e-7 it drifts
    # by 1e-7 (1e-5 at 1e-8; from a camera 0.01 rad off the axis by 1e-3, and its answer moves with
    # its tolerance); such rays are compared between the engine's two precisions only, below.
    healthy = np.array([x["dQ"] < 1e-8 for x in refs])
    assert healthy.sum() >= len(EPS) - 1, [x["dQ"] for x in refs]
    want = unit(np.array([x["theta_inf"] for x in refs]), np.array([x["phi_inf"] for x in refs]))
    got = unit(rays["sky"][:, 0].astype(float), rays["sky"][:, 1].astype(float))
    err = np.arccos(np.clip((got * want).sum(1), -1.0, 1.0))
    assert err[healthy].max() < bound, err
    other = engine_rays(camera, looks, "float64" if precision == "float32" else "float32")
    twin = unit(other["sky"][:, 0].astype(float), other["sky"][:, 1].astype(float))
    assert np.arccos(np.clip((got * twin).sum(1), -1.0, 1.0)).max() < 3.5e-5
    if precision == "float32":
        assert rays["steps"].max() <= 100, rays["steps"]


def test_a_grid_from_below_the_disk_traces_like_its_mirror():
    """The grid's lattice includes the look straight down the south axis: from θ = 0.505π it
    traced rays of 10⁴ steps (float32); now its steps match the mirror camera's at 0.495π."""
    settings = RenderSettings(width=128, height=64, method="grid", precision="float32", device="cpu", samples=1)
    steps = {}
    for th in (0.495, 0.505):
        r = render(Scene(spin=SPIN, camera=Camera(50.0, th * math.pi, 0.0), disk=preset("thesis").disk), settings, aovs=())
        steps[th] = r.stats["grid_max_steps"]
    assert steps[0.505] <= 2 * steps[0.495], steps


def test_rays_from_a_camera_next_to_the_axis_that_pass_it():
    """A camera 1e-4 rad off the axis (the extremes matrix's θ = 1e-4 cells, r = 61 M): the equirect's
    rows nearest the poles look past the axis. Against the scipy integrator, float32 is within
    3× its measured worst (7.2e-3 rad: rays passing within sinθ 1e-6 are traced as crossing the
    axis, geodesic.camera_ray); traced through the floored b/sin²θ terms instead they came out up to
    2.4 rad off (a 1e-6-wide criterion on the look alone, tried and measured). float64 within 4e-6."""
    from kernels.projection import Projection
    from kernels.variant import resolve_variant

    camera = (61.2424162039599, 1e-4, 0.0)
    proj = Projection.of(RenderSettings(width=64, height=32, projection="equirect", device="cpu"))
    looks = proj.pixel_looks(resolve_variant("cpu", "float64")).numpy().reshape(32, 64, 3)[[0, 1, 30, 31], ::4].reshape(-1, 3)
    refs = [ref.trace(SPIN, camera, (-f, -u, r), r_escape=1.0e6) for f, r, u in looks]
    assert {x["fate"] for x in refs} == {"escaped"} and max(x["dQ"] for x in refs) < 1e-9
    want = unit(np.array([x["theta_inf"] for x in refs]), np.array([x["phi_inf"] for x in refs]))
    for precision, bound in (("float32", 2e-2), ("float64", 4e-6)):
        rays = engine_rays(camera, looks, precision)
        got = unit(rays["sky"][:, 0].astype(float), rays["sky"][:, 1].astype(float))
        err = np.arccos(np.clip((got * want).sum(1), -1.0, 1.0))
        assert (rays["fate"] == 0).all() and err.max() < bound, (precision, err.max())
