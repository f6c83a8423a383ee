"""Geodesic engine against independent references (see tests/reference_kerr.py) and invariants."""

from __future__ import annotations

import math

import numpy as np
import pytest

import reference_kerr as ref
from kernels import horizon_radius, isco_radius

RNG = np.random.default_rng(20231006)


def independent_invariants(a, final, consts):
    """Relative H = ½ g^{μν} p_μ p_ν (p_t = −1, p_φ = b) and Carter Q from end states, written with
    the inverse BL metric (not the engine's R/Θ form)."""
    r, th, _, pr, pth = final.T
    b, q = consts.T
    s2, c2 = np.sin(th) ** 2, np.cos(th) ** 2
    rho2 = r * r + a * a * c2
    delta = r * r - 2 * r + a * a
    sig2 = (r * r + a * a) ** 2 - a * a * delta * s2
    g_tt = -sig2 / (rho2 * delta)
    g_tp = -2 * a * r / (rho2 * delta)
    g_pp = (delta - a * a * s2) / (rho2 * delta * s2)
    terms = np.stack([g_tt, -2 * g_tp * b, g_pp * b * b, delta / rho2 * pr * pr, pth * pth / rho2])
    h_rel = np.abs(terms.sum(0)) / np.abs(terms).sum(0)
    carter = pth * pth + c2 * (b * b / s2 - a * a)
    q_rel = np.abs(carter - q) / (np.abs(q) + b * b + a * a)
    return h_rel, q_rel


@pytest.mark.parametrize(
    "precision, tol",
    [("float64", 1e-8), ("float64", 1e-11), ("float32", 1e-5)],
)
def test_conservation_along_rays(tracer, precision, tol):
    """H = 0 and Carter Q are preserved; E = 1 and L_z = b are constants of the formulation.

    The step control bounds each step's local error by ``tol`` (scaled), so a ray's invariants
    may drift by up to about tol per accepted step; float32 adds rounding of ~ε per step.
    """
    eps = np.finfo(precision).eps
    for a, cam in ((0.999, (50.0, 0.45 * math.pi, 0.0)), (-0.9, (6.0, 0.3 * math.pi, 0.0)), (0.5, (3.0, 1.2, 0.0))):
        looks = RNG.normal(size=(400, 3))
        d = tracer(a, cam, looks, disk=(isco_radius(a), 40.0), precision=precision, tol=tol)
        ok = d["fate"] != 3
        h_rel, q_rel = independent_invariants(a, d["final"][ok].astype(np.float64), d["consts"][ok].astype(np.float64))
        bound = d["steps"][ok] * (tol + 10 * eps)
        assert np.all(h_rel < bound), (a, precision, np.max(h_rel / bound))
        assert np.all(q_rel < bound), (a, precision, np.max(q_rel / bound))
        # The engine's own |H| AOV (normalised by the magnitudes of the R/Θ-form terms, so not
        # numerically equal to h_rel) obeys the same bound.
        assert np.all(d["ham"][ok] < bound)


def test_float64_path_is_not_downcast(tracer):
    """φ = 1 + 2⁻³⁰ is exact in float64, rounds to 1 in float32; an a = 0 radial ray keeps φ."""
    phi = 1.0 + 2.0**-30
    d = tracer(0.0, (20.0, 0.5 * math.pi, phi), [[-1.0, 0.0, 0.0]], precision="float64")
    assert d["fate"][0] == 0
    assert d["final"][0, 2] == phi
    assert d["sky"][0, 1] == pytest.approx(phi, abs=1e-12)


def test_camera_frame_conventions(tracer):
    """forward = −e_r, right = +e_φ, up = −e_θ: far from an a = 0 hole rays barely bend."""
    cam = (1.0e4, 0.5 * math.pi, 0.0)
    looks = [[-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]
    d = tracer(0.0, cam, looks)
    assert np.all(d["fate"] == 0)
    th, ph = d["sky"][:, 0], d["sky"][:, 1]
    eps = 1e-3  # deflection ≲ 4M/b with b ≈ 10⁴ M, plus the finite start radius
    assert th[0] == pytest.approx(0.5 * math.pi, abs=1e-9) and min(ph[0], 2 * math.pi - ph[0]) < 1e-9
    assert th[1] == pytest.approx(0.5 * math.pi, abs=eps) and ph[1] == pytest.approx(0.5 * math.pi, abs=eps)
    assert th[2] == pytest.approx(0.5 * math.pi, abs=eps) and ph[2] == pytest.approx(1.5 * math.pi, abs=eps)
    assert th[3] < eps  # up = north (θ = 0)
    assert th[4] > math.pi - eps


@pytest.mark.parametrize("r_o", [1.0e3, 40.0])
def test_schwarzschild_deflection(tracer, r_o):
    """a = 0 in-plane rays: swept azimuth vs the exact quadrature of the orbit equation."""
    psi = np.radians([20.0, 40.0, 70.0, 100.0, 140.0, 170.0])
    if r_o < 100:
        psi = np.radians([15.0, 25.0, 40.0, 70.0, 120.0])
    looks = np.stack([np.cos(psi), np.sin(psi), np.zeros_like(psi)], 1)
    b_static = r_o * np.sin(psi) / math.sqrt(1 - 2 / r_o)  # |b|; looking right gives b < 0
    keep = b_static > math.sqrt(27) * 1.01
    d = tracer(0.0, (r_o, 0.5 * math.pi, 0.0), looks[keep], tol=1e-10)
    assert np.all(d["fate"] == 0)
    for k, b in enumerate(b_static[keep]):
        if psi[keep][k] < 0.5 * math.pi:
            sweep = ref.schwarzschild_sweep(b, r_o)  # inward first, through the turning point
        else:
            continue
        assert d["consts"][k, 0] == pytest.approx(-b, rel=1e-12)
        got = d["sky"][k, 1]  # the backward ray sweeps towards +φ
        # Beyond r_esc the engine adds the weak-field tail of the deflection to first order in M/r;
        # the neglected higher orders are O(M b/r_esc³) (measured: ≈ 1.5 b/r_esc³).
        r_esc = max(1000.0, 10 * r_o)
        bound = 3 * b / r_esc**3 + 1e-9
        assert abs((got - sweep + math.pi) % (2 * math.pi) - math.pi) < bound, (b, got, sweep % (2 * math.pi))


@pytest.mark.parametrize("r_o", [2.6, 4.0, 10.0, 50.0])
def test_synge_shadow_radius(tracer, r_o):
    """a = 0, static (= ZAMO) observer: the shadow's angular radius, [Syn66]."""
    lo, hi = np.zeros(1), np.full(1, math.pi)  # angle from forward: lo in the shadow, hi outside
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        look = np.stack([np.cos(mid), np.sin(mid), np.zeros_like(mid)], 1)
        fate = tracer(0.0, (r_o, 0.5 * math.pi, 0.0), look, tol=1e-10)["fate"]
        inside = fate == 1
        lo = np.where(inside, mid, lo)
        hi = np.where(inside, hi, mid)
    assert 0.5 * (lo + hi)[0] == pytest.approx(ref.synge_shadow_angle(r_o), abs=1e-7)


def _bisect_edge(tracer, a, cam, edges, tol, iters=34):
    """For each edge look direction e, bisect s along c + s(e − c), c = centre of the curve."""
    c = edges.mean(0)
    c /= np.linalg.norm(c)
    lo = np.full(len(edges), 0.5)
    hi = np.full(len(edges), 1.5)
    for _ in range(iters):
        s = 0.5 * (lo + hi)
        looks = c + s[:, None] * (edges - c)
        fate = tracer(a, cam, looks, tol=tol)["fate"]
        assert np.all(fate != 3)
        lo = np.where(fate == 1, s, lo)
        hi = np.where(fate == 1, hi, s)
    s = 0.5 * (lo + hi)
    ang = np.arccos(np.clip(np.sum(normalise(c + s[:, None] * (edges - c)) * normalise(edges), 1), -1, 1))
    return ang


def normalise(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


@pytest.mark.parametrize(
    "a, r_o, theta_o",
    [(0.5, 50.0, 0.5 * math.pi), (0.9, 50.0, 0.25 * math.pi), (0.999, 50.0, 0.5 * math.pi),
     (0.999, 10.0, 0.45 * math.pi), (-0.7, 20.0, 0.1 * math.pi)],
)  # fmt: skip
def test_kerr_shadow_matches_finite_distance_critical_curve(tracer, a, r_o, theta_o):
    """Shadow edge located by bisection vs the analytic curve of a finite-distance ZAMO [GPL14]."""
    curve = ref.critical_curve_finite(a, r_o, theta_o, n=24)  # (N_r, N_θ, N_φ)
    edges = normalise(np.stack([-curve[:, 0], curve[:, 2], -curve[:, 1]], 1))  # (fwd, right, up)
    err = _bisect_edge(tracer, a, (r_o, theta_o, 0.0), edges, tol=1e-10)
    # The bisection resolves 2⁻³⁴ of the search interval; integrator error near the photon
    # shell is amplified by the orbit's instability, hence microradian, not 1e-10, accuracy.
    assert err.max() < 2e-6, err.max()


@pytest.mark.parametrize(
    "a, cam, precision, tol, rel_bound",
    [
        # float64 at 1e-8: hit r within 8.2e-8 relative over 250 rays (test_reference_accuracy.py)
        (0.94, (50.0, 0.45 * math.pi, 0.0), "float64", 1e-8, 1e-6),
        (0.999, (15.0, 0.3 * math.pi, 1.0), "float64", 1e-10, 5e-7),
        (-0.5, (30.0, 0.42 * math.pi, 0.0), "float64", 1e-8, 1e-6),
        (0.94, (50.0, 0.45 * math.pi, 0.0), "float32", 1e-5, 5e-3),
    ],
)
def test_disk_hits_match_scipy_reference(tracer, a, cam, precision, tol, rel_bound):
    """Random rays towards the disk: fate, hit radius and φ vs an independent float64 integrator."""
    disk = (isco_radius(a), 40.0)
    n = 24
    # Aim below the hole, where the near side of the disk is, plus some at the far side's image.
    looks = np.stack([np.ones(n), RNG.uniform(-0.6, 0.6, n), RNG.uniform(-0.8, 0.15, n)], 1)
    d = tracer(a, cam, looks, disk=disk, precision=precision, tol=tol)
    looks = normalise(looks)
    hits = 0
    for k in range(n):
        N = (-looks[k, 0], -looks[k, 2], looks[k, 1])  # (N_r, N_θ, N_φ)
        rr = ref.trace(a, cam, N, disk=disk)
        fate = {"escaped": 0, "horizon": 1, "disk": 2, "unresolved": 3}[rr["fate"]]
        assert d["fate"][k] == fate, (k, rr)
        if fate == 2:
            hits += 1
            assert d["hit"][k, 0] == pytest.approx(rr["r_hit"], rel=rel_bound)
            dphi = (d["hit"][k, 1] - rr["phi_hit"] + math.pi) % (2 * math.pi) - math.pi
            assert abs(dphi) < 5 * rel_bound
        elif fate == 0:  # this reference stops at a finite radius: tight sky checks are in test_reference_accuracy.py
            dth = abs(d["sky"][k, 0] - rr["theta_inf"])
            assert dth < max(5 * rel_bound, 1e-4)
    assert hits >= n // 3


def test_float32_agrees_with_float64(tracer):
    """Same rays in both precisions (thesis scene): classification and hit radius."""
    a, cam, disk = 0.999, (50.0, 0.45 * math.pi, 0.0), (6.0, 40.0)
    looks = np.stack([np.ones(3000), RNG.uniform(-1.0, 1.0, 3000), RNG.uniform(-1.0, 0.6, 3000)], 1)
    d64 = tracer(a, cam, looks, disk=disk, precision="float64", tol=1e-10)
    d32 = tracer(a, cam, looks, disk=disk, precision="float32", tol=1e-5)
    assert np.mean(d32["fate"] != d64["fate"]) < 0.005
    both = (d32["fate"] == 2) & (d64["fate"] == 2)
    rel = np.abs(d32["hit"][both, 0] / d64["hit"][both, 0] - 1)
    assert np.percentile(rel, 99) < 2e-3 and rel.max() < 1e-2
    sky = (d32["fate"] == 0) & (d64["fate"] == 0)
    assert np.percentile(np.abs(d32["sky"][sky, 0] - d64["sky"][sky, 0]), 99) < 1e-3


@pytest.mark.parametrize("precision, tol, smooth_bound", [("float64", 1e-8, 1e-6), ("float32", 1e-5, 2e-3)])
def test_disk_edge_is_not_jagged(tracer, precision, tol, smooth_bound):
    """Hit radius along a line of pixels crossing the outer edge is smooth ([Z23] §4.2.2).

    Taking the start of the crossing step as the hit point makes r jump by a step length
    (~M); the Newton landing leaves only integrator error.
    """
    a, cam, disk = 0.999, (50.0, 0.45 * math.pi, 0.0), (6.0, 40.0)
    t = np.linspace(-0.75, -0.45, 400)  # tan of the angle below forward: crosses r = 40 on the near side
    looks = np.stack([np.ones_like(t), np.full_like(t, 0.1), t], 1)
    d = tracer(a, cam, looks, disk=disk, precision=precision, tol=tol)
    on = d["fate"] == 2
    assert 50 < on.sum() < 380, on.sum()  # the line does cross the edge
    r = d["hit"][on, 0].astype(np.float64)
    assert r.max() > 39.5
    x = t[on]
    fit = np.polynomial.Polynomial.fit(x, r, 5)
    assert np.max(np.abs(fit(x) - r)) / 40.0 < smooth_bound


def _camera_r(spec, a):
    return horizon_radius(a) + 0.05 if spec == "near" else spec


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_extremes_sweep(precision, record_property):
    """Spins, camera latitudes and distances at the edges of the domain: no NaN/Inf, every ray
    classified, unresolved fraction reported and bounded."""
    from kernels import Camera, Disk, RenderSettings, Scene, render

    worst = {}
    sky = np.random.default_rng(1).uniform(size=(8, 16, 3))
    for a in (0.0, 0.5, 0.9, 0.99, 0.999, 0.9999, -0.9):
        for theta in (1e-4, math.pi / 4, math.pi / 2, math.pi - 1e-4):
            for r_spec in ("near", 3.0, 50.0, 1.0e4):
                r = _camera_r(r_spec, a)
                r_in = isco_radius(a)
                disk = Disk(r_in, 40.0)
                if theta == math.pi / 2 and r_in <= r <= 40.0:
                    disk = None  # the camera would sit inside the disk (rejected by validation)
                scene = Scene(spin=a, camera=Camera(r, theta, 0.3), disk=disk, sky=sky)
                res = render(scene, RenderSettings(width=24, height=12, precision=precision, device="cpu"))
                fate = res.aovs["fate"]
                assert np.isfinite(res.beauty).all()
                assert set(np.unique(fate)) <= {0.0, 1.0, 2.0, 3.0}
                esc = fate == 0
                assert np.isfinite(res.aovs["sky.theta"][esc]).all() and np.isfinite(res.aovs["sky.phi"][esc]).all()
                assert np.all((res.aovs["sky.theta"][esc] >= 0) & (res.aovs["sky.theta"][esc] <= math.pi))
                on = fate == 2
                assert np.all((res.aovs["disk.r"][on] >= r_in * (1 - 1e-6)) & (res.aovs["disk.r"][on] <= 40.0 * (1 + 1e-6)))
                worst[(a, theta, r_spec)] = res.stats["unresolved_fraction"]
    frac = np.array(list(worst.values()))
    record_property("unresolved_fraction_max", float(frac.max()))
    record_property("unresolved_fraction_mean", float(frac.mean()))
    print(f"{precision}: unresolved fraction mean {frac.mean():.2e}, max {frac.max():.2e} at {max(worst, key=worst.get)}")
    assert frac.max() <= 0.01


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("theta", [0.0, math.pi])
def test_camera_exactly_on_the_axis(tracer, precision, theta):
    """θ = π rounds sin θ to 1e-16, not 0: every ray must still be resolved, with b = 0."""
    looks = RNG.normal(size=(200, 3))
    d = tracer(0.999, (50.0, theta, 0.0), looks, disk=(isco_radius(0.999), 40.0), precision=precision)
    assert np.all(d["fate"] != 3)
    assert np.all(d["consts"][:, 0] == 0.0)
    assert np.all(np.isfinite(d["sky"]))


@pytest.mark.parametrize("theta, theta_near", [(0.0, 1e-7), (math.pi, math.pi - 1e-7)])
def test_axis_camera_is_continuous_with_a_camera_beside_it(tracer, theta, theta_near):
    """The on-axis start (ray turned into its meridional plane) sees what a camera 1e-7 rad off
    the axis sees, ray for ray."""
    looks = RNG.normal(size=(300, 3))
    on = tracer(0.9, (30.0, theta, 0.4), looks)
    near = tracer(0.9, (30.0, theta_near, 0.4), looks)
    same = (on["fate"] == near["fate"])
    assert np.mean(same) > 0.99
    esc = same & (on["fate"] == 0)
    t1, p1, t2, p2 = on["sky"][esc, 0], on["sky"][esc, 1], near["sky"][esc, 0], near["sky"][esc, 1]
    h = np.sin(0.5 * (t1 - t2)) ** 2 + np.sin(t1) * np.sin(t2) * np.sin(0.5 * (p1 - p2)) ** 2
    assert np.max(2 * np.arcsin(np.sqrt(h))) < 1e-4
