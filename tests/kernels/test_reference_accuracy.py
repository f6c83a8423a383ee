"""Engine rays against the independent float64 scipy integrator (tests/reference_kerr.py).

A few hundred rays (a few thousand with ``-m slow``) over spins 0 … 0.9999 and −0.9, cameras
from r = 3 to 10⁴, inclinations from 0.02 rad off the north pole to π − 0.01, in both precisions
at their default tolerances (1e-5 float32, 1e-8 float64). Compared ray by ray:

* the fate (escaped / horizon / disk / unresolved) must agree for every ray;
* disk hits: |r/r_ref − 1| and the wrapped |φ − φ_ref|;
* escaped rays: the great-circle distance between the engine's (θ∞, φ∞) and the reference's,
  which compares both sky angles at once, φ∞ wrapped (the reference is integrated to
  r = 1e6, so the bending it leaves out is ≈ b/r² < 1e-10 rad);
* disk hits lie on the equator: |θ − π/2| of the engine's end state (the Newton landing of
  ``land_on_equator``);
* meridional rays (b = 0) from near-polar cameras that cross the spin axis.

Each bound is ≤ 10× the value measured on the same rays (written next to it; measured
2026-12-16, CPU, warp 1.19.0) and is applied to the median, the 90th percentile and the
maximum: errors are heavy-tailed (rays near the photon shell amplify integration error), so
the maximum alone would let a systematic loss of accuracy through.

The engine's escape tail: beyond r_esc = max(1000, 10 r_cam) the engine adds only the
Schwarzschild weak-field bending (kernels/geodesic.py ``escape_direction``); the frame-dragging
drift still to come, Δφ ≈ a/r_esc² (∫ 2a/r³ dr, b-independent), is not added. Measured: the
float64 sky error is up to 1.23 × |a|/r_esc² (median ≈ 0.9) for spinning holes with r_esc = 1000
(≈ 9e-7 rad at a = 0.999), independent of the tolerance (same at 1e-11), and ≤ 2.8e-8 (4.0e-8 in
the slow sweep) where |a|/r_esc² < 1e-8. The float64 sky bounds are therefore set on the rays where that tail is
negligible; ``test_sky_angles_asymptotic_float64`` (strict xfail) states the full requirement
and fails loudly once the tail is fixed, so that these bounds get tightened.

Run as a script to print the measured errors these bounds come from:
``python tests/kernels/test_reference_accuracy.py [--slow]`` (from the repository root).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np
import pytest

import reference_kerr as ref
from kernels import isco_radius

FATES = {"escaped": 0, "horizon": 1, "disk": 2, "unresolved": 3}
R_OUT = 40.0
REF_R_ESCAPE = 1.0e6  # reference integrates this far: bending left out ≈ b/r² < 1e-10 rad
SEED = 19
SLOW_FACTOR = 10  # the slow sweep traces 10× the rays of each configuration
TAIL_FREE = 1.0e-8  # rays whose |a|/r_esc² is below this: the sky error is integration error


def engine_r_escape(r_cam):
    """The engine's escape radius (kernels/render.py Tracer: max(R_ESCAPE_MIN = 1000, 10 r_cam))."""
    return max(1000.0, 10.0 * r_cam)


@dataclass(frozen=True)
class Config:
    spin: float
    r: float
    theta: float
    cone: float  # half-angle of the look cone around forward, rad (π: the whole sky)
    n: int  # rays in the default run
    label: str

    @property
    def camera(self):
        return (self.r, self.theta, 0.3)

    @property
    def disk(self):
        return (float(isco_radius(self.spin)), R_OUT)


CONFIGS = (
    Config(0.0, 30.0, 0.45 * math.pi, 1.2, 22, "a=0 r=30 i=81deg"),
    Config(0.5, 50.0, 0.30 * math.pi, 0.9, 22, "a=0.5 r=50 i=54deg"),
    Config(0.9, 15.0, 0.49 * math.pi, 2.0, 22, "a=0.9 r=15 near edge-on"),
    Config(0.999, 50.0, 0.45 * math.pi, 0.9, 24, "thesis a=0.999 r=50"),
    Config(0.9999, 3.0, 0.45 * math.pi, math.pi, 24, "a=0.9999 close r=3"),
    Config(0.9999, 1.0e3, 0.40 * math.pi, 0.06, 22, "a=0.9999 far r=1e3"),
    Config(-0.9, 4.0, 0.30 * math.pi, math.pi, 24, "a=-0.9 close r=4"),
    Config(-0.9, 100.0, 0.02, 0.5, 22, "a=-0.9 r=100 near north pole"),
    Config(0.999, 20.0, math.pi - 0.01, 1.5, 22, "a=0.999 r=20 near south pole"),
    Config(0.7, 1.0e4, 0.25 * math.pi, 0.006, 22, "a=0.7 far r=1e4"),
    Config(0.999, 8.0, 0.10 * math.pi, math.pi, 24, "a=0.999 r=8 i=18deg"),
)


def looks_in_cone(rng, n, cone):
    """n unit look directions (fwd, right, up), uniform in solid angle within ``cone`` of forward."""
    cos_psi = rng.uniform(math.cos(cone), 1.0, n)
    sin_psi = np.sqrt(1.0 - cos_psi**2)
    az = rng.uniform(0.0, 2.0 * math.pi, n)
    return np.stack([cos_psi, sin_psi * np.cos(az), sin_psi * np.sin(az)], 1)


def ray_sets(factor):
    """[(config, looks)] with ``factor`` × the default number of rays per configuration."""
    rng = np.random.default_rng(SEED)
    return [(cfg, looks_in_cone(rng, cfg.n * factor, cfg.cone)) for cfg in CONFIGS]


def reference_trace(cfg, looks):
    """Reference result dicts for each look (fwd, right, up): N = (N_r, N_θ, N_φ) = (−fwd, −up, right)."""
    return [ref.trace(cfg.spin, cfg.camera, (-f, -up, rt), disk=cfg.disk, r_escape=REF_R_ESCAPE) for f, rt, up in looks]


def great_circle(t1, p1, t2, p2):
    """Angle between celestial directions (θ1, φ1), (θ2, φ2): haversine, accurate for small angles."""
    h = np.sin(0.5 * (t1 - t2)) ** 2 + np.sin(t1) * np.sin(t2) * np.sin(0.5 * (p1 - p2)) ** 2
    return 2.0 * np.arcsin(np.sqrt(np.clip(h, 0.0, 1.0)))


def wrapped(d):
    """|d| with d wrapped to [−π, π)."""
    return np.abs((np.asarray(d) + math.pi) % (2.0 * math.pi) - math.pi)


def compare(cfg, d, refs):
    """Per-ray errors of an engine trace ``d`` (conftest ``trace`` dict) against ``refs``;
    nan where a quantity does not apply (or the fates differ)."""
    n = len(refs)
    out = {k: np.full(n, np.nan) for k in ("r_rel", "phi_err", "sky_err", "theta_eq")}
    out["fate_ref"] = np.array([FATES[x["fate"]] for x in refs])
    out["fate"] = d["fate"].astype(int)
    out["tail"] = np.full(n, abs(cfg.spin) / engine_r_escape(cfg.r) ** 2)
    hit, sky, final = (d[k].astype(np.float64) for k in ("hit", "sky", "final"))
    for k, x in enumerate(refs):
        if out["fate"][k] != out["fate_ref"][k]:
            continue
        if out["fate"][k] == FATES["disk"]:
            out["r_rel"][k] = abs(hit[k, 0] / x["r_hit"] - 1.0)
            out["phi_err"][k] = wrapped(hit[k, 1] - x["phi_hit"])
            out["theta_eq"][k] = abs(final[k, 1] - 0.5 * math.pi)
        elif out["fate"][k] == FATES["escaped"]:
            out["sky_err"][k] = great_circle(sky[k, 0], sky[k, 1], x["theta_inf"], x["phi_inf"])
    out["sky_tail_free"] = np.where(out["tail"] < TAIL_FREE, out["sky_err"], np.nan)
    return out


def concat(results):
    return {k: np.concatenate([r[k] for r in results]) for k in results[0]}


def stats(v):
    v = v[np.isfinite(v)]
    return float(np.median(v)), float(np.percentile(v, 90)), float(v.max()), v.size


# Bounds (median, p90, max); measured values in the comment, same order.
BOUNDS = {
    "default": {
        "float64": {
            "r_rel": (1e-8, 5e-8, 5e-7),  # 2.66e-9, 1.15e-8, 8.18e-8 (118 hits)
            "phi_err": (5e-9, 5e-8, 2e-6),  # 1.23e-9, 9.22e-9, 4.63e-7
            "sky_tail_free": (5e-8, 1e-7, 2e-7),  # 8.39e-9, 2.21e-8, 2.84e-8 (38 rays)
            "sky_err": (2e-6, 4e-6, 5e-6),  # 4.43e-7, 8.63e-7, 1.23e-6 (117 rays; the tail, see above)
            "theta_eq": (1e-13, 1e-11, 5e-11),  # 1.22e-15, 1.09e-12, 9.61e-12
        },
        "float32": {
            "r_rel": (5e-6, 3e-5, 3e-4),  # 1.57e-6, 7.11e-6, 6.67e-5
            "phi_err": (3e-6, 2e-5, 1e-3),  # 6.08e-7, 3.94e-6, 2.91e-4
            "sky_err": (2e-5, 5e-5, 1e-3),  # 5.03e-6, 1.35e-5, 2.03e-4
            "theta_eq": (1e-7, 2e-7, 1e-6),  # 4.37e-8, 4.37e-8, 1.63e-7 (ulp(π/2) = 1.19e-7)
        },
    },
    "slow": {
        "float64": {
            "r_rel": (1e-8, 1e-7, 1e-5),  # 3.23e-9, 1.77e-8, 2.82e-6 (1173 hits)
            "phi_err": (1e-8, 5e-8, 1e-5),  # 2.03e-9, 1.07e-8, 1.61e-6
            "sky_tail_free": (5e-8, 1e-7, 3e-7),  # 9.51e-9, 2.34e-8, 4.02e-8 (413 rays)
            "sky_err": (2e-6, 4e-6, 2e-5),  # 4.36e-7, 8.59e-7, 2.81e-6 (1195 rays)
            "theta_eq": (1e-13, 5e-12, 5e-11),  # 2.00e-15, 6.00e-13, 9.89e-12
        },
        "float32": {
            "r_rel": (5e-6, 5e-5, 1e-2),  # 1.72e-6, 1.03e-5, 2.19e-3
            "phi_err": (5e-6, 3e-5, 5e-3),  # 9.51e-7, 5.81e-6, 8.34e-4
            "sky_err": (2e-5, 5e-5, 3e-2),  # 5.71e-6, 1.14e-5, 7.09e-3
            "theta_eq": (1e-7, 2e-7, 1e-6),  # 4.37e-8, 4.37e-8, 1.63e-7
        },
    },
}


def _results(factor, trace_fn):
    """{precision: concatenated compare() over all configurations}; the reference runs once."""
    per = {"float32": [], "float64": []}
    for cfg, looks in ray_sets(factor):
        refs = reference_trace(cfg, looks)
        for p in per:
            per[p].append(compare(cfg, trace_fn(cfg.spin, cfg.camera, looks, disk=cfg.disk, precision=p), refs))
    return {p: concat(v) for p, v in per.items()}


_CACHE: dict = {}


@pytest.fixture
def default_results(tracer):
    """The default set, traced once per session (the ``tracer`` fixture is function-scoped)."""
    if "default" not in _CACHE:
        _CACHE["default"] = _results(1, tracer)
    return _CACHE["default"]


def _check(res, bounds, precision):
    failures = []
    for key, bound in bounds[precision].items():
        got = stats(res[key])
        for name, g, b in zip(("median", "p90", "max"), got[:3], bound):
            if not g <= b:
                failures.append(f"{key} {name} {g:.3e} > {b:.1e}")
    assert not failures, f"{precision}: " + "; ".join(failures)


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_fates_agree_with_reference(default_results, precision):
    res = default_results[precision]
    bad = np.nonzero(res["fate"] != res["fate_ref"])[0]
    assert bad.size == 0, (bad, res["fate"][bad], res["fate_ref"][bad])
    # The set exercises every outcome that matters: sky, shadow and disk.
    assert set(np.unique(res["fate_ref"])) == {0, 1, 2}


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_disk_hits_and_sky_angles_match_reference(default_results, precision):
    """r, φ of the hits and (θ∞, φ∞) on the sphere, at ≤ 10× the measured error (BOUNDS)."""
    _check(default_results[precision], BOUNDS["default"], precision)


@pytest.mark.parametrize("precision, bound", [("float64", 5e-11), ("float32", 1e-6)])
def test_disk_hits_land_on_the_equator(default_results, precision, bound):
    """The crossing is solved to θ = π/2 (measured max |θ − π/2|: 9.6e-12 float64, 1.6e-7
    float32, i.e. float32 rounding of π/2), and the hit radius then agrees with the reference.

    This is what ``land_on_equator``'s stopping tolerance (|θ − π/2| ≤ 1e-3·tol) controls;
    loosened 10⁵-fold (≤ 1e2·tol) the Newton iteration may stop 1e-6 (float64) / 1e-3 (float32)
    off the plane, and this test fails (checked by editing kernels/geodesic.py; see
    docs/MUTATION.md)."""
    res = default_results[precision]
    th = res["theta_eq"][np.isfinite(res["theta_eq"])]
    assert th.size > 100 and th.max() <= bound, th.max()
    r_med = stats(res["r_rel"])[0]
    assert r_med <= BOUNDS["default"][precision]["r_rel"][0], r_med


@pytest.mark.xfail(strict=True, reason="escape tail omits the frame-dragging drift a/r_esc² (module docstring)")
def test_sky_angles_asymptotic_float64(default_results):
    """Every escaped float64 ray within 10× the tail-free measured maximum (2.84e-8) of the
    reference's asymptotic direction. Fails today by ≈ |a|/r_esc² (max 1.23e-6 at r_esc = 1000)."""
    sky = default_results["float64"]["sky_err"]
    assert np.nanmax(sky) <= 3e-7, np.nanmax(sky)


# Meridional rays (right = 0, so b = 0 exactly in both codes) from cameras near the poles: many
# pass over the spin axis (engine: ``reflect_pole``; reference: θ followed through the pole) and
# end on the far side (32 of these 72 rays, φ ≈ φ_cam + π). Angles ψ from forward, evenly spaced.
AXIS_CONFIGS = (
    Config(-0.9, 100.0, 0.02, 2.5, 24, "a=-0.9 r=100 north"),
    Config(0.999, 20.0, math.pi - 0.01, 2.5, 24, "a=0.999 r=20 south"),
    Config(0.5, 8.0, 0.05, 2.5, 24, "a=0.5 r=8 north"),
)
# Max errors over those rays; measured in the comment (float64 sky: the escape tail, ≤ |a|/r_esc²).
AXIS_BOUNDS = {
    "float64": {"r_rel": 5e-8, "phi_err": 4e-9, "sky_err": 3e-6, "theta_eq": 5e-11},  # 7.2e-9, 4.4e-10, 8.7e-7, 1.5e-12
    "float32": {"r_rel": 3e-5, "phi_err": 3e-6, "sky_err": 5e-5, "theta_eq": 1e-6},  # 5.3e-6, 3.3e-7, 6.5e-6, 1.6e-7
}


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_rays_through_the_spin_axis_match_reference(tracer, precision):
    if "axis" not in _CACHE:
        sets = []
        for cfg in AXIS_CONFIGS:
            psi = np.linspace(-cfg.cone, cfg.cone, cfg.n)
            looks = np.stack([np.cos(psi), np.zeros_like(psi), np.sin(psi)], 1)
            sets.append((cfg, looks, reference_trace(cfg, looks)))
        _CACHE["axis"] = sets
    res = concat([compare(cfg, tracer(cfg.spin, cfg.camera, looks, disk=cfg.disk, precision=precision), refs)
                  for cfg, looks, refs in _CACHE["axis"]])
    assert np.all(res["fate"] == res["fate_ref"])
    for key, bound in AXIS_BOUNDS[precision].items():
        got = np.nanmax(res[key])
        assert got <= bound, (key, got, bound)


def slow_requested(config):
    """True when the run selects the ``slow`` marker (``-m slow``). pyproject declares the marker
    but does not deselect it, so a plain ``pytest`` would otherwise run the sweeps."""
    expr = config.getoption("markexpr") or ""
    return "slow" in expr and "not slow" not in expr


@pytest.mark.slow
@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_slow_sweep_matches_reference(request, tracer, precision):
    """The same configurations with 10× the rays (≈ 2400; the reference takes ~95 s)."""
    if not slow_requested(request.config):
        pytest.skip("slow sweep: run with -m slow")
    if "slow" not in _CACHE:
        _CACHE["slow"] = _results(SLOW_FACTOR, tracer)
    res = _CACHE["slow"][precision]
    assert np.all(res["fate"] == res["fate_ref"])
    _check(res, BOUNDS["slow"], precision)


def main(argv):
    """Print the measured statistics (python tests/kernels/test_reference_accuracy.py [--slow])."""
    sys.path[:0] = ["tests", "tests/kernels", "."]
    from conftest import trace

    factor = SLOW_FACTOR if "--slow" in argv else 1
    res = _results(factor, trace)
    for p, r in res.items():
        print(f"== {p}: fate mismatches {int(np.sum(r['fate'] != r['fate_ref']))}")
        for key in ("r_rel", "phi_err", "sky_err", "sky_tail_free", "theta_eq"):
            med, p90, mx, n = stats(r[key])
            print(f"   {key:14s} n={n:5d} median {med:.2e} p90 {p90:.2e} max {mx:.2e}")
        ok = np.isfinite(r["sky_err"]) & (r["tail"] >= TAIL_FREE)
        ratio = r["sky_err"][ok] / r["tail"][ok]
        print(f"   sky_err/(|a|/r_esc^2) on tail rays: min {ratio.min():.2f} max {ratio.max():.2f}")


if __name__ == "__main__":
    main(sys.argv[1:])
