"""The object pass (kernels/objects/) against references written here or in tests/reference_kerr.py.

- a = 0, a sphere straight behind the hole: which pixels see it (the Einstein ring and its
  higher orders) from the Schwarzschild orbit equation u'' = 3u² − u, integrated in this file
  (vectorised RK4 over the pixels' angles), every pixel within one pixel of the reference's edges;
  and no pixel inside the shadow (Synge's angle) sees it;
- a sphere in front of the hole covers the shadow;
- a = 0.9: rays' hit points on a plane behind the hole against the float64 scipy integrator of
  tests/reference_kerr.py (its Hamiltonian system, a plane event added here), within the pass's
  own promise (a tenth of the pixel's footprint);
- a southern camera sees the mirror image of what its northern mirror sees of the mirrored mesh;
- bad meshes and an object inside the horizon are refused.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import warp as wp

import reference_kerr as ref
from kernels import Camera, Disk, RenderSettings, Scene
from kernels.objects import EXIT, HIT, NONE, ObjectPass, ObjectsError, SceneMesh, exit_sphere_radius, trace_objects
from kernels.pipeline import resolve_render
from kernels.projection import Projection

PRECISION = "float64"


def uv_sphere(centre, radius, nu=96, nv=48):
    """A closed UV sphere whose faces lie outside the sphere of ``radius`` by at most its
    facets' sagitta (vertices on the sphere)."""
    th = np.linspace(0.0, np.pi, nv + 1)
    ph = np.linspace(0.0, 2.0 * np.pi, nu, endpoint=False)
    T, P = np.meshgrid(th, ph, indexing="ij")
    pts = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1).reshape(-1, 3) * radius + centre
    i, j = np.meshgrid(np.arange(nv), np.arange(nu), indexing="ij")
    a, b = i * nu + j, i * nu + (j + 1) % nu
    c, d = a + nu, b + nu
    faces = np.concatenate([np.stack([a, c, b], -1).reshape(-1, 3), np.stack([b, c, d], -1).reshape(-1, 3)])
    return pts, faces


def pinhole_alpha(width: int, fov_deg: float) -> np.ndarray:
    """Angle of each pixel centre's ray from the optical axis (square pinhole frame, written here)."""
    t = math.tan(math.radians(fov_deg) / 2.0)
    x = (2.0 * (np.arange(width) + 0.5) / width - 1.0) * t
    X, Y = np.meshgrid(x, -x)
    return np.arctan(np.hypot(X, Y))


def schwarzschild_hits(alpha: np.ndarray, r0: float, centre_x: float, radius: float, dphi: float = 2.0e-4) -> np.ndarray:
    """Whether the ray leaving a static camera at r0 (on +x) at angle ``alpha`` from the direction
    to the hole passes through the ball of ``radius`` about (centre_x, 0, 0), by RK4 in φ on the
    orbit equation u'' = 3u² − u (M = 1) [Dar59], all angles at once. The ball's centre lies on the
    axis, so it meets every orbital plane in a disc about (centre_x, 0)."""
    b = r0 * np.maximum(np.sin(alpha), 1e-9) / math.sqrt(1.0 - 2.0 / r0)  # impact parameter of the static observer's ray
    u = np.full(alpha.shape, 1.0 / r0)
    w = np.sqrt(np.maximum(1.0 / b**2 - u**2 * (1.0 - 2.0 * u), 0.0))  # du/dφ > 0: inwards
    hit = np.zeros(alpha.shape, bool)
    live = np.ones(alpha.shape, bool)

    def f(u, w):
        return w, 3.0 * u * u - u

    phi = 0.0
    while live.any() and phi < 4.0 * math.pi:
        k1 = f(u, w)
        k2 = f(u + 0.5 * dphi * k1[0], w + 0.5 * dphi * k1[1])
        k3 = f(u + 0.5 * dphi * k2[0], w + 0.5 * dphi * k2[1])
        k4 = f(u + dphi * k3[0], w + dphi * k3[1])
        u = np.where(live, u + dphi / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]), u)
        w = np.where(live, w + dphi / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]), w)
        phi += dphi
        r = 1.0 / np.clip(u, 1e-9, None)
        x, y = r * math.cos(phi), r * math.sin(phi)
        inside = (x - centre_x) ** 2 + y**2 <= radius**2
        hit |= live & inside & (u > 0.0)
        live &= ~hit & (u > 0.0) & (u < 0.5)  # escaped, or inside the horizon
    return hit


def test_sphere_behind_the_hole_is_a_ring_at_the_orbit_equations_radius():
    r0, width, fov = 30.0, 81, 36.0
    centre_x, radius = -20.0, 3.0
    pts, faces = uv_sphere(np.array([centre_x, 0.0, 0.0]), radius)
    scene = Scene(spin=0.0, camera=Camera(r0, 0.5 * math.pi, 0.0), disk=None)
    settings = RenderSettings(width=width, height=width, projection="pinhole", fov_deg=fov, precision=PRECISION, device="cpu", samples=1)
    maps = trace_objects(scene, settings, SceneMesh.build(pts, faces, names=("ball",)))
    engine = maps.centre_kind == HIT
    alpha = pinhole_alpha(width, fov)
    pixel = 2.0 * math.tan(math.radians(fov) / 2.0) / width  # pixel angle at the centre (upper bound elsewhere)
    ref_hit = schwarzschild_hits(alpha, r0, centre_x, radius)
    near_edge = schwarzschild_hits(alpha - pixel, r0, centre_x, radius) != ref_hit
    near_edge |= schwarzschild_hits(alpha + pixel, r0, centre_x, radius) != ref_hit
    assert ref_hit.sum() > 200 and engine.sum() > 200  # a ring of many pixels, not a speck
    wrong = (engine != ref_hit) & ~near_edge
    assert not wrong.any(), f"{wrong.sum()} pixels disagree with the orbit equation farther than a pixel from an edge"
    # The ring's radius: mean angle of its pixels, within a pixel of the reference's.
    assert abs(alpha[engine].mean() - alpha[ref_hit].mean()) < pixel
    # The shadow ([Syn66]: sin α = 3√3 √(1 − 2/r0) / r0) holds no object pixel.
    alpha_shadow = math.asin(3.0 * math.sqrt(3.0) * math.sqrt(1.0 - 2.0 / r0) / r0)
    assert (alpha < alpha_shadow).sum() > 20
    assert not (engine & (alpha < alpha_shadow)).any()
    assert not np.isin(maps.centre_kind[alpha < alpha_shadow], [HIT, EXIT]).any()


def test_sphere_in_front_of_the_hole_covers_the_shadow():
    r0, width, fov = 50.0, 41, 30.0
    pts, faces = uv_sphere(np.array([40.0, 0.0, 0.0]), 5.0, 48, 24)  # 10 M in front of the camera: 30° across
    scene = Scene(spin=0.9, camera=Camera(r0, 0.5 * math.pi, 0.0), disk=Disk(r_in=None, r_out=20.0))
    settings = RenderSettings(width=width, height=width, projection="pinhole", fov_deg=fov, precision=PRECISION, device="cpu", samples=4)
    maps = trace_objects(scene, settings, SceneMesh.build(pts, faces, names=("moon",)))
    alpha = pinhole_alpha(width, fov)
    covered = alpha < math.radians(25.0)
    assert covered.sum() > 100
    assert (maps.centre_kind[covered] == HIT).all() and (maps.obj[covered] == 0).all()
    assert np.allclose(maps.hit[covered], 1.0)
    # Its hit points lie on the sphere's near face, in front of the hole: origin + distance·direction.
    o = maps.origin[covered][:, :3].astype(np.float64)
    assert (o[:, 0] > 40.0).all() and np.allclose(np.linalg.norm(o - [40.0, 0.0, 0.0], axis=1), 5.0, atol=0.05)


def _plane_event_trace(a, camera, look, x_plane):
    """The reference photon (tests/reference_kerr.py's Hamiltonian system, DOP853) traced until it
    crosses the plane x = r sinθ cosφ = x_plane (flat-spherical drawing of Boyer–Lindquist, as the
    engine's object pass uses); returns the crossing point or None (horizon / escape first)."""
    from scipy import integrate

    p0 = ref.look_to_momentum(a, camera, look)
    y0 = np.r_[0.0, camera[0], camera[1], camera[2], p0]
    r_stop = ref.horizon_stop_radius(a)

    def plane(_l, y):
        return y[1] * math.sin(y[2]) * math.cos(y[3]) - x_plane

    def horizon(_l, y):
        return y[1] - r_stop

    def escape(_l, y):
        return y[1] - 2000.0

    for ev in (plane, horizon, escape):
        ev.terminal = True
    sol = integrate.solve_ivp(lambda l, y: -ref.hamilton_rhs(a, y), (0.0, 1e5), y0, method="DOP853", rtol=1e-11, atol=1e-12, events=[plane, horizon, escape])
    if not sol.t_events[0].size:
        return None
    r, th, ph = sol.y_events[0][0][1:4]
    return np.array([r * math.sin(th) * math.cos(ph), r * math.sin(th) * math.sin(ph), r * math.cos(th)])


def test_kerr_hit_points_on_a_plane_match_the_reference_integrator():
    a, camera = 0.9, (40.0, 0.42 * math.pi, 0.3)
    x_plane, half = -15.0, 60.0
    pts = np.array([[x_plane, -half, -half], [x_plane, half, -half], [x_plane, half, half], [x_plane, -half, half]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    scene = Scene(spin=a, camera=Camera(*camera), disk=None)
    settings = RenderSettings(width=256, height=256, projection="pinhole", fov_deg=30.0, precision=PRECISION, device="cpu")
    res = resolve_render(scene, settings)
    op = ObjectPass(res, Projection.of(settings), SceneMesh.build(pts, faces, names=("wall",)))
    # Rays passing the hole at 4.5 .. 12 M on both sides and above and below (strong bending).
    rng = np.random.default_rng(3)
    ang = np.radians(rng.uniform(6.5, 17.0, 12))
    turn = rng.uniform(0.0, 2.0 * math.pi, 12)
    N = np.stack([-np.cos(ang), np.sin(ang) * np.cos(turn), np.sin(ang) * np.sin(turn)], -1)  # (N_r, N_θ, N_φ): at the hole
    looks = np.stack([-N[:, 0], N[:, 2], -N[:, 1]], -1)  # (fwd, right, up) = (−N_r, N_φ, −N_θ)
    recs = op.trace(wp.array(looks, dtype=wp.vec3d, device="cpu")).numpy()
    checked = 0
    for look_n, rec in zip(N, recs):
        want = _plane_event_trace(a, camera, look_n, x_plane)
        if want is None:
            assert rec["kind"] == NONE
            continue
        assert rec["kind"] == HIT, f"the reference meets the plane at {want}, the engine's ray does not"
        got = rec["origin"].astype(np.float64) + rec["distance"] * rec["direction"].astype(np.float64)
        bound = float(op.params.chord_tol) * max(float(rec["length"]), 1.0) + 1e-4  # the pass's promise at that distance (float32 points)
        assert np.linalg.norm(got - want) < bound, (got, want, bound)
        checked += 1
    assert checked >= 6


def test_southern_camera_sees_the_mirror_image():
    pts, faces = uv_sphere(np.array([-12.0, 3.0, 4.0]), 2.5, 32, 16)
    mirrored = pts * [1.0, 1.0, -1.0]
    settings = RenderSettings(width=33, height=25, projection="pinhole", fov_deg=50.0, precision=PRECISION, device="cpu")
    north = trace_objects(Scene(spin=0.7, camera=Camera(30.0, 0.4 * math.pi, 0.0), disk=None), settings, SceneMesh.build(pts, faces))
    south = trace_objects(Scene(spin=0.7, camera=Camera(30.0, 0.6 * math.pi, 0.0), disk=None), settings, SceneMesh.build(mirrored, faces[:, ::-1]))
    assert (north.centre_kind == HIT).sum() > 10
    assert np.array_equal(north.centre_kind, south.centre_kind[::-1])
    hit = north.centre_kind == HIT
    on_n = north.origin[hit][:, :3]
    on_s = south.origin[::-1][hit][:, :3] * [1.0, 1.0, -1.0]
    assert np.abs(on_n - on_s).max() < 1e-4


def test_exit_rays_carry_on_straight_beyond_the_bending_bound():
    """A far wall (beyond the sphere where the rest of every ray's bending is under a tenth of a
    pixel) is met by EXIT rays; each one's straight direction is its sky direction (the tracer's,
    with its own weak-field tail) to within the bending left beyond its exit point, 2M/r."""
    from kernels.tracer import Tracer

    pts = np.array([[-5000.0, -9000.0, -9000.0], [-5000.0, 9000.0, -9000.0], [-5000.0, 9000.0, 9000.0], [-5000.0, -9000.0, 9000.0]])
    scene = Scene(spin=0.5, camera=Camera(30.0, 0.45 * math.pi, 0.0), disk=None)
    settings = RenderSettings(width=31, height=31, projection="pinhole", fov_deg=60.0, precision=PRECISION, device="cpu", samples=1)
    maps = trace_objects(scene, settings, SceneMesh.build(pts, [[0, 1, 2], [0, 2, 3]]))
    ex = maps.centre_kind == EXIT
    assert ex.sum() > 100
    r_exit = np.linalg.norm(maps.origin[ex][:, :3].astype(np.float64), axis=1)
    bound = exit_sphere_radius(Projection.of(settings).pixel_angle)
    assert (r_exit >= bound).all() and (r_exit <= 1.5 * bound).all()  # the step that crossed it (h ≤ r/2)
    res = resolve_render(scene, settings)
    sky = Tracer(res).trace(Projection.of(settings).pixel_looks(res.variant)).numpy()["sky"].reshape(31, 31, 2)[ex]
    want = np.stack([np.sin(sky[:, 0]) * np.cos(sky[:, 1]), np.sin(sky[:, 0]) * np.sin(sky[:, 1]), np.cos(sky[:, 0])], -1)
    got = maps.direction[ex][:, :3].astype(np.float64)
    angle = np.arccos(np.clip((got * want).sum(1) / np.linalg.norm(got, axis=1), -1.0, 1.0))
    assert (angle <= 2.0 / r_exit + 1e-6).all(), (angle.max(), (2.0 / r_exit).min())  # float32 directions


def test_bad_meshes_are_refused():
    with pytest.raises(ValueError, match="no triangles"):
        SceneMesh.build(np.zeros((3, 3)), np.zeros((0, 3)))
    with pytest.raises(ValueError, match="non-finite"):
        SceneMesh.build([[0, 0, 0], [1, 0, 0], [0, float("nan"), 0]], [[0, 1, 2]])
    with pytest.raises(ValueError, match="index vertices"):
        SceneMesh.build([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 3]])
    pts, faces = uv_sphere(np.array([1.0, 0.0, 0.0]), 1.5, 8, 4)
    scene = Scene(spin=0.5, camera=Camera(30.0, 0.45 * math.pi, 0.0), disk=None)
    settings = RenderSettings(width=8, height=8, projection="pinhole", precision=PRECISION, device="cpu")
    with pytest.raises(ObjectsError, match="'probe' reaches inside the horizon"):
        trace_objects(scene, settings, SceneMesh.build(pts, faces, names=("probe",)))
