"""A moving camera (kernels/motion.py, the boost in kernels/projection.py, docs/MOTION.md) against
closed forms written independently here: the Schwarzschild shadow's size aberrated, the disk's g
of a moving observer from the photon's and the emitter's 4-vectors, a far camera's sky as flat
space aberrates it (directions to the weak-field deflection 4M/b, radiance × D⁴), a blackbody
sky's colour at D·T, the circular orbit's velocity of [BPT72]; and a camera at rest unchanged.

The boost reference is a 4×4 Lorentz matrix acting on the photon's 4-momentum (the engine uses
the 3-vector aberration formula). Images are small (CPU, float64).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from kernels import Camera, Disk, RenderSettings, Scene, render
from kernels import color, disk
from kernels.cli import main
from kernels.motion import MotionError, check_velocity, circular_orbit_velocity, orbit_range, zamo_velocity
from kernels.projection import Projection
from kernels.resolved import resolve
from kernels.scene import ValidationError, validate
from kernels.stereo import Stereo, render_stereo
from kernels.variant import resolve_variant

ESCAPED, HORIZON, DISK = 0, 1, 2
V64 = resolve_variant("cpu", "float64")


# ---------------------------------------------------------------------------------------------
# Independent references


def frame_components(velocity):
    """β along (forward, right, up) = (−e_r, e_φ, −e_θ) of (β_r, β_θ, β_φ)."""
    b_r, b_th, b_ph = velocity
    return np.array([-b_r, b_ph, -b_th])


def lorentz(beta_vec):
    """The 4×4 boost taking 4-vectors of a frame moving with ``beta_vec`` to the frame it moves in."""
    b = np.asarray(beta_vec, np.float64)
    b2 = b @ b
    g = 1.0 / math.sqrt(1.0 - b2)
    m = np.eye(4)
    m[0, 0] = g
    m[0, 1:] = m[1:, 0] = g * b
    m[1:, 1:] += (g - 1.0) * np.outer(b, b) / b2
    return m


def zamo_look(velocity, looks_cam):
    """(N_F, E_c/E_F) of camera-frame looks N_c (n, 3): the photon's k_c = (1, −N_c) boosted."""
    n = np.atleast_2d(looks_cam)
    k = np.concatenate([np.ones((len(n), 1)), -n], axis=1) @ lorentz(frame_components(velocity)).T
    return -k[:, 1:] / np.linalg.norm(k[:, 1:], axis=1, keepdims=True), 1.0 / k[:, 0]


def pinhole_looks(width, height, fov_deg):
    """Camera-frame looks (forward, right, up) through the pixel centres of a square-pixel pinhole
    whose fov spans the width, row-major."""
    t = math.tan(math.radians(fov_deg) / 2.0)
    x = (np.arange(width) + 0.5) / width * 2.0 - 1.0
    y = 1.0 - (np.arange(height) + 0.5) / height * 2.0
    px, py = np.meshgrid(x * t, y * t * height / width)
    n = np.stack([np.ones_like(px), px, py], -1).reshape(-1, 3)
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def equirect_looks(width, height):
    psi = 2.0 * math.pi * ((np.arange(width) + 0.5) / width - 0.5)
    th = math.pi * (np.arange(height) + 0.5) / height
    psi, th = np.meshgrid(psi, th)
    return np.stack([np.sin(th) * np.cos(psi), np.sin(th) * np.sin(psi), np.cos(th)], -1).reshape(-1, 3)


def zamo(r, theta, a):
    """(α, ω, ϖ) of the ZAMO at (r, θ), Boyer–Lindquist ([BPT72] Eq. 3.2, written out again)."""
    s2 = math.sin(theta) ** 2
    rho2 = r * r + (a * math.cos(theta)) ** 2
    delta = r * r - 2.0 * r + a * a
    big_a = (r * r + a * a) ** 2 - a * a * delta * s2
    return math.sqrt(rho2 * delta / big_a), 2.0 * a * r / big_a, math.sqrt(big_a / rho2 * s2)


def cartesian(theta, phi, looks):
    """Looks (forward, right, up) at (θ, φ) as unit vectors of the hole's Cartesian frame."""
    st, ct, sp, cp = math.sin(theta), math.cos(theta), math.sin(phi), math.cos(phi)
    e_r = np.array([st * cp, st * sp, ct])
    e_th = np.array([ct * cp, ct * sp, -st])
    e_ph = np.array([-sp, cp, 0.0])
    return -looks[:, :1] * e_r + looks[:, 1:2] * e_ph - looks[:, 2:] * e_th


# ---------------------------------------------------------------------------------------------
# Input


@pytest.mark.parametrize("bad", [(0.9, 0.5, 0.0), (1.0, 0.0, 0.0), (0.0, float("nan"), 0.0), (0.1, 0.2), "fast"])
def test_a_velocity_is_slower_than_light(bad):
    sc = Scene(camera=Camera(30.0, 1.0, 0.0, velocity=bad))
    with pytest.raises(ValidationError, match="velocity") as e:
        validate(sc, RenderSettings(width=8, height=4))
    if bad == (0.9, 0.5, 0.0):
        assert "1.02956" in str(e.value)  # |β| named


def test_cli_refuses_bad_motion(capsys):
    assert main(["render", "--camera-velocity", "0.9,0.5,0", "--width", "8", "--height", "4", "--out", "x.png"]) == 2
    assert "|beta| = 1.02956" in capsys.readouterr().err
    assert main(["render", "--camera-velocity", "0.1,0.2", "--out", "x.png"]) == 2
    assert "BR,BTH,BPH" in capsys.readouterr().err
    assert main(["render", "--camera-orbit", "prograde", "--out", "x.png"]) == 2  # the preset's camera is off the equator
    err = capsys.readouterr().err
    assert "theta = pi/2" in err and "r > " in err and err.count("\n") == 1
    assert main(["render", "--spin", "0", "--camera", "2.5,0.5pi,0", "--no-disk", "--camera-orbit", "retrograde", "--out", "x.png"]) == 2
    assert "they exist for r > 3" in capsys.readouterr().err
    assert main(["render", "--camera-orbit", "prograde", "--camera-velocity", "0,0,0.1", "--out", "x.png"]) == 2
    assert "not both" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------------
# The circular orbit and coordinate velocities


@pytest.mark.parametrize("a", [0.0, 0.5, 0.999, -0.7])
@pytest.mark.parametrize("orbit", ["prograde", "retrograde"])
def test_circular_orbit_velocity_is_bardeen_press_teukolsky(a, orbit):
    """v = ±(r² ∓ 2a√r + a²)/(√Δ (r^{3/2} ± a)) ([BPT72]: the orbit's speed in the locally
    nonrotating frame); at a = 0 it is 1/√(r − 2), 1/2 at r = 6; it reaches 1 at the photon orbit."""
    s = 1.0 if orbit == "prograde" else -1.0
    for r in (orbit_range(a, orbit) * 1.0001, 6.5, 12.0, 400.0):
        delta = r * r - 2.0 * r + a * a
        want = s * (r * r - s * 2.0 * a * math.sqrt(r) + a * a) / (math.sqrt(delta) * (r**1.5 + s * a))
        got = circular_orbit_velocity(a, r, 0.5 * math.pi, orbit)
        assert got[:2] == (0.0, 0.0) and got[2] == pytest.approx(want, rel=1e-12)
        if a == 0.0:
            assert abs(got[2]) == pytest.approx(1.0 / math.sqrt(r - 2.0), rel=1e-12)
    assert abs(circular_orbit_velocity(a, orbit_range(a, orbit) * (1.0 + 1e-9), 0.5 * math.pi, orbit)[2]) == pytest.approx(1.0, abs=1e-3)
    with pytest.raises(MotionError, match=r"exist for r > "):
        circular_orbit_velocity(a, orbit_range(a, orbit) * 0.99, 0.5 * math.pi, orbit)
    with pytest.raises(MotionError, match="equator"):
        circular_orbit_velocity(a, 10.0, 1.5, orbit)


def test_coordinate_velocity_in_the_zamo_frame():
    """An orbit's coordinate velocity dφ/dt = Ω is the orbit's ZAMO velocity; a camera at fixed
    coordinates of a spinning hole moves against the frame dragging, β_φ = −ϖω/α (in
    Schwarzschild: at rest); a radial coordinate velocity is a proper one over the lapse."""
    a, r = 0.8, 9.0
    big_omega = 1.0 / (r**1.5 + a)
    assert zamo_velocity(a, r, 0.5 * math.pi, 0.0, 0.0, big_omega) == pytest.approx(circular_orbit_velocity(a, r, 0.5 * math.pi), abs=1e-14)
    alpha, omega, varpi = zamo(r, 1.1, a)
    assert zamo_velocity(a, r, 1.1, 0.0, 0.0, 0.0) == pytest.approx((0.0, 0.0, -varpi * omega / alpha), abs=1e-15)
    assert zamo_velocity(0.0, 10.0, 1.0, 0.0, 0.0, 0.0) == (0.0, 0.0, 0.0)
    # Schwarzschild, radial: dl/dτ = (dr/√(1 − 2/r))/(√(1 − 2/r) dt)
    assert zamo_velocity(0.0, 10.0, 1.0, -0.3, 0.0, 0.0)[0] == pytest.approx(-0.3 / (1.0 - 0.2), rel=1e-14)
    with pytest.raises(ValidationError, match="velocity"):  # inside the ergosphere no camera is static
        validate(Scene(spin=0.99, camera=Camera(1.9, 0.5 * math.pi, 0.0, velocity=zamo_velocity(0.99, 1.9, 0.5 * math.pi, 0, 0, 0)), disk=None),
                 RenderSettings(width=8, height=4))  # fmt: skip


# ---------------------------------------------------------------------------------------------
# Closed forms through whole renders


@pytest.mark.parametrize("beta", [0.5, -0.5, 0.0])
def test_the_shadow_is_aberrated(beta):
    """a = 0, r = 30, no disk, moving straight at (β > 0) or away from the hole: the shadow's
    angular radius follows cos ψ' = (cos ψ + β)/(1 + β cos ψ), sin ψ = 3√3/r·√(1 − 2/r)
    ([Syn66] and the aberration formula). Every pixel centre inside ψ' is in the shadow and every
    one outside it escapes, but for those within half a pixel of the edge."""
    r = 30.0
    psi = math.asin(3.0 * math.sqrt(3.0) / r * math.sqrt(1.0 - 2.0 / r))
    psi_b = math.acos((math.cos(psi) + beta) / (1.0 + beta * math.cos(psi)))
    w = h = 97
    fov = math.degrees(3.0 * psi_b)
    sc = Scene(spin=0.0, camera=Camera(r, 0.5 * math.pi, 0.3, velocity=(-beta, 0.0, 0.0)), disk=None, sky="builtin:black")
    res = render(sc, RenderSettings(width=w, height=h, projection="pinhole", fov_deg=fov, device="cpu", samples=1))
    fate = res.aovs["fate"].ravel()
    chi = np.arccos(np.clip(pinhole_looks(w, h, fov)[:, 0], -1.0, 1.0))  # camera-frame angle from the hole
    pixel = math.radians(fov) / w
    wrong = (fate == HORIZON) != (chi < psi_b)
    assert np.all(np.abs(chi[wrong] - psi_b) < 0.5 * pixel), (beta, np.abs(chi[wrong] - psi_b).max() / pixel)
    assert set(np.unique(fate)) == {ESCAPED, HORIZON}
    inside = chi[fate == HORIZON].max()
    outside = chi[fate == ESCAPED].min()
    assert outside - pixel < psi_b < inside + pixel  # the measured edge, within a pixel


def test_a_moving_observers_disk_g_is_the_rest_g_times_the_doppler_factor():
    """Kerr, a camera off the equator moving obliquely: each disk pixel's g (AOV ``disk.g``) is
    p·u_obs/p·u_em with u_obs = γ(e_0̂ + βB̂) and a Keplerian emitter at the hit's r
    ([Cun75]): the rest ZAMO's g times γ(1 + β N_F·B̂), the Doppler factor of the photon's
    arrival direction N_F in the ZAMO frame (written out here, not read from the engine)."""
    a, r_cam, th_cam = 0.9, 15.0, 0.42 * math.pi
    velocity = (0.25, -0.15, 0.35)
    w, h, fov = 48, 32, 80.0
    sc = Scene(spin=a, camera=Camera(r_cam, th_cam, 0.0, velocity=velocity), disk=Disk(None, 12.0), sky="builtin:black")
    res = render(sc, RenderSettings(width=w, height=h, projection="pinhole", fov_deg=fov, device="cpu", samples=1))
    fate = res.aovs["fate"].ravel()
    on = fate == DISK
    assert on.sum() > 200
    n_f, _ = zamo_look(velocity, pinhole_looks(w, h, fov)[on])
    alpha, omega, varpi = zamo(r_cam, th_cam, a)
    n_phi = -n_f[:, 1]  # the photon moves along n = −N; N_φ = right
    e_f = 1.0 / (alpha + omega * varpi * n_phi)  # p_t = −1
    b = e_f * varpi * n_phi
    bvec = frame_components(velocity)
    beta = np.linalg.norm(bvec)
    gamma = 1.0 / math.sqrt(1.0 - beta * beta)
    doppler = gamma * (1.0 + n_f @ bvec)
    r = res.aovs["disk.r"].ravel()[on].astype(np.float64)
    big_omega = 1.0 / (r**1.5 + a)
    g_tt, g_tp, g_pp = -(1.0 - 2.0 / r), -2.0 * a / r, r * r + a * a + 2.0 * a * a / r  # equator
    u_t = 1.0 / np.sqrt(-(g_tt + 2.0 * big_omega * g_tp + big_omega**2 * g_pp))
    g_rest = e_f / (u_t * (1.0 - big_omega * b))
    got = res.aovs["disk.g"].ravel()[on]
    np.testing.assert_allclose(got, g_rest * doppler, rtol=2e-5)
    assert doppler.max() - doppler.min() > 0.25 and abs(doppler - 1.0).max() > 0.3  # the motion matters
    t_proper = disk.disk_temperature(r, a, sc.mass_msun, sc.mdot_msun_per_yr)  # [PT74] on the host
    np.testing.assert_allclose(res.aovs["disk.T"].ravel()[on], got * t_proper, rtol=1e-4)  # observed T = g·T


def test_a_far_camera_moving_sideways_sees_the_aberrated_sky():
    """r = 1e4, moving along e_φ at β = 0.6: each pixel's sky direction is where flat space's
    aberration sends its look (N_F as a direction of the hole's frame), to within the weak-field
    deflection 4M/b of the ray's impact parameter b = r sin χ; its radiance is the sky's there ×
    D⁴, D = E_c/E_F (an image sky keeps its hue)."""
    r, th, ph = 1.0e4, 0.5 * math.pi, 0.7
    velocity = (0.0, 0.0, 0.6)
    w, h = 96, 48
    hh = 256
    tt, pp = np.meshgrid((np.arange(hh) + 0.5) / hh * math.pi, (np.arange(2 * hh) + 0.5) / (2 * hh) * 2.0 * math.pi, indexing="ij")

    def smooth(t, p):
        return np.stack([0.5 + 0.3 * np.sin(t) * np.cos(p), 0.5 + 0.3 * np.cos(t), 0.5 + 0.3 * np.sin(t) * np.sin(p)], -1)

    sky = smooth(tt, pp).astype(np.float32)
    sc = Scene(spin=0.6, camera=Camera(r, th, ph, velocity=velocity), disk=None, sky=sky)
    res = render(sc, RenderSettings(width=w, height=h, device="cpu", samples=1))
    n_f, d = zamo_look(velocity, equirect_looks(w, h))
    want = cartesian(th, ph, n_f)
    t_aov, p_aov = res.aovs["sky.theta"].ravel().astype(np.float64), res.aovs["sky.phi"].ravel().astype(np.float64)
    got = np.stack([np.sin(t_aov) * np.cos(p_aov), np.sin(t_aov) * np.sin(p_aov), np.cos(t_aov)], -1)
    chi = np.arccos(np.clip(n_f[:, 0], -1.0, 1.0))  # from the hole, in the ZAMO frame
    far = chi > math.radians(5.0)
    off = np.arccos(np.clip(np.sum(got * want, -1), -1.0, 1.0))
    bound = 4.0 / (r * np.sin(chi)) + 1e-5  # float32 AOVs
    assert np.all(off[far] <= bound[far])
    assert np.median(off[far]) > 1e-5  # the bound is not idle: lensing is there, and far below the aberration
    aberration = np.arccos(np.clip(np.sum(cartesian(th, ph, equirect_looks(w, h)) * want, -1), -1.0, 1.0))
    assert aberration.max() > 0.5
    beauty = res.beauty[..., :3].reshape(-1, 3).astype(np.float64)
    expect = smooth(t_aov, p_aov) * (d**4)[:, None]
    np.testing.assert_allclose(beauty[far], expect[far], rtol=2e-4)  # the sky texture's bilinear lookup
    assert d.max() / d.min() > 3.9  # γ(1 + β)/(γ(1 − β)) = 4 across the image


def test_a_blackbody_skys_colour_moves_to_g_t():
    """The uniform sky blackbody:5800 seen by a far camera moving at β = 0.6: every pixel is the
    black body at D·T with luminance D⁴ (the sky is at rest for the camera's ZAMO; the colour of
    luminance 1 from kernels/color's Planck → CIE → sRGB on the host)."""
    velocity = (0.0, 0.0, 0.6)
    w, h = 48, 24
    sc = Scene(spin=0.0, camera=Camera(1.0e4, 0.5 * math.pi, 0.0, velocity=velocity), disk=None, sky="builtin:blackbody:5800")
    res = render(sc, RenderSettings(width=w, height=h, device="cpu", samples=1))
    _, d = zamo_look(velocity, equirect_looks(w, h))
    esc = res.aovs["fate"].ravel() == ESCAPED
    rgb = color.blackbody_linear_srgb(5800.0 * d)
    y = rgb @ np.array([0.2126, 0.7152, 0.0722])
    expect = np.clip(rgb / y[:, None], 0.0, None) * (d**4)[:, None]
    got = res.beauty[..., :3].reshape(-1, 3)
    np.testing.assert_allclose(got[esc], expect[esc], rtol=2e-3, atol=1e-6)
    ratio = got[esc][:, 2] / got[esc][:, 0]  # blue over red: bluer ahead, redder behind
    assert ratio[np.argmax(d[esc])] > 1.5 * ratio[np.argmin(d[esc])]


# ---------------------------------------------------------------------------------------------
# At rest nothing changes; every path carries the motion


def test_zero_velocity_is_the_rest_camera_bitwise():
    sc = Scene(spin=0.9, camera=Camera(20.0, 0.45 * math.pi, 0.0), disk=Disk(None, 15.0, opacity=0.7))
    st = RenderSettings(width=48, height=24, device="cpu", samples=4)
    a = render(sc, st)
    b = render(replace(sc, camera=replace(sc.camera, velocity=(0.0, 0.0, 0.0))), st)
    assert np.array_equal(a.beauty, b.beauty)
    assert all(np.array_equal(a.aovs[k], b.aovs[k]) for k in a.aovs)
    assert "velocity" not in a.metadata["camera"] and "velocity" not in b.metadata["camera"]
    assert Projection.of(st, (0.0, 0.0, 0.0)) == Projection.of(st)


def test_edge_supersampling_shades_subpixels_with_their_own_doppler():
    """A moving camera's edge pixels (k = 2) are the box filter of the 2W × 2H image's pixels
    (the same rays, each with its own E_c/E_F); the others are the one-ray image's."""
    v = (-0.4, 0.2, 0.3)
    sc = Scene(spin=0.0, camera=Camera(12.0, 0.5 * math.pi, 0.0, velocity=v), disk=None, sky="builtin:grid")
    base = RenderSettings(width=40, height=30, projection="pinhole", fov_deg=90.0, device="cpu")
    aa = render(sc, replace(base, samples=4))
    one = render(sc, replace(base, samples=1))
    fine = render(sc, replace(base, width=80, height=60, samples=1)).beauty.reshape(30, 2, 40, 2, 4).mean(axis=(1, 3))
    edge = np.any(aa.beauty != one.beauty, axis=-1)
    assert 20 < edge.sum() < 600
    np.testing.assert_allclose(aa.beauty[edge], fine[edge], rtol=1e-5, atol=1e-7)


def test_ods_at_zero_ipd_is_the_mono_moving_camera():
    sc = Scene(spin=0.7, camera=Camera(25.0, 0.4 * math.pi, 0.2, velocity=(0.3, 0.1, -0.4)), disk=Disk(None, 18.0))
    st = RenderSettings(width=48, height=24, device="cpu", samples=1)
    mono = render(sc, st)
    pair = render_stereo(sc, st, Stereo(ipd=0.0), "ods")
    for eye in ("left", "right"):
        np.testing.assert_allclose(pair[eye].beauty, mono.beauty, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(pair[eye].aovs["disk.g"], mono.aovs["disk.g"], rtol=1e-6)


def test_eyes_move_with_the_camera():
    """Each eye has the camera's speed (its velocity carried into the eye's ZAMO basis) and sits at
    the offset the ZAMO frame measures: stretched by γ along the motion."""
    from kernels.stereo import eye_view

    v = (0.0, 0.0, 0.6)  # along e_φ = the camera's right: the rig's baseline
    sc = Scene(spin=0.0, camera=Camera(30.0, 0.5 * math.pi, 0.0, velocity=v), disk=None)
    st = RenderSettings(width=32, height=16, projection="pinhole")
    rig = Stereo(ipd=0.02, convergence_mode="parallel")
    left, _ = eye_view(sc, st, "left", rig)
    rest, _ = eye_view(replace(sc, camera=replace(sc.camera, velocity=None)), st, "left", rig)
    assert math.hypot(*left.camera.velocity) == pytest.approx(0.6, rel=1e-12)
    assert left.camera.phi / rest.camera.phi == pytest.approx(1.25, rel=1e-9)  # γ = 1.25


@pytest.mark.parametrize("opacity", [1.0, 0.5])
def test_a_fully_refined_grid_is_the_moving_per_pixel_image(opacity):
    """The grid traces the moving camera's boosted looks and shades each pixel with its own
    E_c/E_F: fully refined on pixel centres (tests/kernels/test_grid.py's exactness check) it is
    the per-pixel image bitwise, disk g included; the moving grid has its own key."""
    from kernels.grid import pixel_level
    from kernels.grid.lattice import grid_key
    from kernels.pipeline import render_grid

    w, h = 64, 32
    p = pixel_level(h)
    sc = Scene(spin=0.9, camera=Camera(25.0, 0.45 * math.pi, 0.0, velocity=(-0.3, 0.1, 0.45)), disk=Disk(None, 20.0, opacity=opacity))
    st = RenderSettings(width=w, height=h, device="cpu", precision="float64", samples=1)
    ref = render(sc, st)
    res = render_grid(sc, st, p, p, 1.0, sample_offset=0.5, background="point")
    for name in ("fate", "sky.theta", "sky.phi", "disk.r", "disk.phi", "disk.g", "disk.T"):
        assert np.array_equal(res.aovs[name], ref.aovs[name]), name
    assert np.array_equal(res.beauty, ref.beauty)
    rest = render_grid(replace(sc, camera=replace(sc.camera, velocity=None)), st, p, p, 1.0, sample_offset=0.5, background="point")
    assert not np.array_equal(rest.beauty, res.beauty)
    assert res.metadata["grid"]["hash"] != rest.metadata["grid"]["hash"]


def test_frames_between_grids_refuse_a_moving_camera():
    from kernels.paths.schedule import PathRenderer

    scenes = [Scene(camera=Camera(30.0, 1.0, 0.1 * k, velocity=(0.0, 0.0, 0.3))) for k in range(3)]
    with pytest.raises(ValidationError, match="frame 0: frames between grids are made for cameras at rest"):
        PathRenderer(scenes, RenderSettings(width=32, height=16, method="grid", device="cpu"))


def test_check_velocity():
    assert check_velocity(None) is None and check_velocity((0, 0, 0)) is None
    assert check_velocity([0.1, 0.2, 0.3]) == (0.1, 0.2, 0.3)


def test_the_viewport_resamples_rest_grids_through_the_boost():
    """A moving eye in the viewport reads the 360° grids traced at rest through its boosted looks
    (kernels/viewport/frame.py): on a lattice node its frame matches the moving camera's exact
    per-pixel render about as well as the rest view matches the rest render. Exact but for the
    grids' interpolation, which the boost magnifies by up to γ(1 + β) towards the motion."""
    from kernels import preset
    from kernels.color import srgb_encode
    from kernels.viewport import View, ViewLattice, ViewportEngine

    grid = RenderSettings(width=256, height=128, projection="equirect", precision="float32", device="cpu")
    lattice = ViewLattice(0.2, 16)
    eng = ViewportEngine(preset("thesis"), grid, lattice, max_grids=4)
    try:
        r, th = lattice.node(19, 7)
        w, h = 64, 36
        errors, built = {}, []
        for v in (None, (-0.5, 0.0, 0.0), (0.0, 0.0, 0.5)):
            view = View(r, th, 0.3, w, h, 60.0, velocity=v)
            eng.update(view)
            assert eng.builder.wait_idle(300.0)
            assert eng.update(view).hit
            got = eng.frame_host(linear=True)[..., :3]
            sc = replace(preset("thesis"), camera=Camera(r, th, 0.3, velocity=v))
            ref = render(sc, RenderSettings(width=w, height=h, projection="pinhole", fov_deg=60.0, device="cpu", precision="float32", samples=16))
            errors[v] = float(np.abs(srgb_encode(got) - srgb_encode(ref.beauty[..., :3])).mean())
            built.append(eng.stats()["grids_built"])
        assert built[1:] == built[:1] * 2  # the rest grids served every velocity: none traced for the moving views
    finally:
        eng.close()
    rest = errors[None]
    assert 0.0 < rest < 3.0 / 255.0
    for v in errors:
        if v is not None:
            beta = math.hypot(*v)
            assert errors[v] <= 1.2 * (1.0 + beta) / math.sqrt(1.0 - beta * beta) * rest, (v, errors)


def test_animate_carries_each_frames_velocity(tmp_path, capsys):
    """``animate --path``: a frame's own velocity or orbit, else the command line's motion (an
    orbit at that frame's r), written into each frame's EXR header; a frame faster than light is
    refused naming it."""
    import json

    from kernels.io import read_exr_header

    path = tmp_path / "path.json"
    frames = [{"camera": [20.0, 0.5 * math.pi, 0.0]}, {"camera": [12.0, 0.5 * math.pi, 0.1], "velocity": [-0.3, 0.0, 0.2]},
              {"camera": [9.0, 0.5 * math.pi, 0.2], "orbit": "retrograde"}]  # fmt: skip
    path.write_text(json.dumps(frames))
    out = tmp_path / "f_##.exr"
    args = ["animate", "--device", "cpu", "--width", "16", "--height", "8", "--samples", "1", "--no-disk", "--spin", "0.5",
            "--path", str(path), "--camera-orbit", "prograde", "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    got = [read_exr_header(str(tmp_path / f"f_{k:02d}.exr"))["camera"].get("velocity") for k in range(3)]
    assert got[0] == pytest.approx(list(circular_orbit_velocity(0.5, 20.0, 0.5 * math.pi, "prograde")))
    assert got[1] == pytest.approx([-0.3, 0.0, 0.2])
    assert got[2] == pytest.approx(list(circular_orbit_velocity(0.5, 9.0, 0.5 * math.pi, "retrograde")))
    frames[1]["velocity"] = [0.8, 0.0, 0.7]
    path.write_text(json.dumps(frames))
    assert main(args) == 2
    assert "frame 1: camera velocity [0.8, 0.0, 0.7] has |beta| = 1.06301" in capsys.readouterr().err


def test_an_orbiting_camera_reuses_its_grid():
    """The velocity's ZAMO components are constant along a circular orbit: the grid of the first
    frame serves the others, turned by Δφ (kernels/grid/store.py)."""
    from kernels.session import Session

    session = Session()
    st = RenderSettings(width=64, height=32, device="cpu", method="grid", samples=1, precision="float32")
    v = circular_orbit_velocity(0.9, 12.0, 0.5 * math.pi)
    reused = [render(Scene(spin=0.9, camera=Camera(12.0, 0.5 * math.pi, 0.3 * k, velocity=v), disk=Disk(14.0, 30.0)), st,
                             session=session, aovs=()).stats["grid_reused"] for k in range(3)]  # fmt: skip
    assert reused == [False, True, True]
