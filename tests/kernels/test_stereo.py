"""Stereo eyes and ODS (kernels/stereo.py) against single-camera renders from the eyes' positions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import reference_kerr as ref
from kernels import Camera, Disk, RenderSettings, Scene, ValidationError, render
from kernels.stereo import Stereo, blender_eye, eye_view, ods_rays, render_stereo
from kernels.variant import resolve_variant

SCENE = Scene(spin=0.9, camera=Camera(50.0, 0.45 * math.pi, 0.0), disk=Disk(6.0, 40.0))
PINHOLE = RenderSettings(width=64, height=32, projection="pinhole", fov_deg=30.0, device="cpu")
EQUIRECT = RenderSettings(width=64, height=32, projection="equirect", device="cpu")
IPD = 2.0  # M: a few pixels of disparity at 64 px (the thesis' IPD of 0.0136 M would be 0.03 px)
ROW = 14  # a row through the shadow: the disk's near side runs across it on both sides


def _varpi(r: float, theta: float, a: float) -> float:
    """ϖ = Σ sinθ / ρ, written out independently of kernels.metric."""
    delta = r * r - 2.0 * r + a * a
    sigma2 = (r * r + a * a) ** 2 - a * a * delta * math.sin(theta) ** 2
    return math.sqrt(sigma2 / (r * r + a * a * math.cos(theta) ** 2)) * math.sin(theta)


def _hand_eye(sign: float) -> tuple[Scene, RenderSettings]:
    """The parallel eye built by hand: φ moved by ±(IPD/2)/ϖ, the camera's axes turned back by
    the same angle about the hole's z axis, whose components in (forward, right, up) at θ are
    (−cosθ, 0, sinθ); that basis is left-handed, so the turn by −δφ reads +δφ in components."""
    c = SCENE.camera
    dphi = sign * 0.5 * IPD / _varpi(c.r, c.theta, SCENE.spin)
    axis = np.array([-math.cos(c.theta), 0.0, math.sin(c.theta)])
    look = Rotation.from_rotvec(dphi * axis).as_matrix()
    scene = Scene(spin=SCENE.spin, camera=Camera(c.r, c.theta, c.phi + dphi), disk=SCENE.disk)
    return scene, RenderSettings(**{**PINHOLE.__dict__, "look": tuple(look.ravel())})


def _edge_x(disk_r: np.ndarray, level: float = 8.0) -> float:
    """Sub-pixel x (pixel units, centres at i + ½) where the disk radius falls through ``level``
    going right along the left half of the row: the disk's inner part left of the shadow."""
    row = disk_r[: disk_r.size // 2]
    i = int(np.nonzero((row[:-1] >= level) & (row[1:] < level) & (row[1:] > 0.0))[0][0])
    return i + 0.5 + (row[i] - level) / (row[i] - row[i + 1])


def test_ipd_zero_is_mono_bitwise():
    mono = render(SCENE, PINHOLE)
    pair = render_stereo(SCENE, PINHOLE, Stereo(ipd=0.0), "eyes")
    for eye in ("left", "right"):
        assert np.array_equal(pair[eye].beauty, mono.beauty)
        assert all(np.array_equal(pair[eye].aovs[k], mono.aovs[k]) for k in mono.aovs)


def test_parallel_disparity_matches_single_cameras_at_the_eyes():
    pair = render_stereo(SCENE, PINHOLE, Stereo(ipd=IPD, convergence_mode="parallel"), "eyes")
    x = {eye: _edge_x(pair[eye].aovs["disk.r"][ROW]) for eye in pair}
    ref = {eye: _edge_x(render(*_hand_eye(s)).aovs["disk.r"][ROW]) for eye, s in (("left", -1.0), ("right", 1.0))}
    disparity = x["left"] - x["right"]
    # The same feature, the same place: the eyes are the hand-built cameras up to O(IPD²/r).
    assert abs(x["left"] - ref["left"]) < 0.01 and abs(x["right"] - ref["right"]) < 0.01
    # Parallel eyes see a near point further right with the left eye; its size is about
    # f·IPD/Z (flat space, Z ≈ the camera's distance r to the disk's inner part).
    focal_px = 0.5 * PINHOLE.width / math.tan(math.radians(PINHOLE.fov_deg) / 2.0)
    flat = focal_px * IPD / SCENE.camera.r
    assert 0.5 * flat < disparity < 1.5 * flat, (disparity, flat)


def test_far_sky_parallax_is_the_closed_form_lensing():
    """a = 0: the far sky seen by each parallel eye at r = 50, 45° off the hole, is where
    Schwarzschild's orbit integral (tests/reference_kerr.py, Darwin's form) sends a photon from
    that eye, with the eye built here as a flat translation by ±IPD/2 along the camera's right
    vector and the camera's axes kept. The eyes then disagree by the lensing parallax (0.20 px at
    48 px across 90°), which an eye frame turned the wrong way (its δφ = IPD/2/r, 0.6 px each)
    or an offset of the wrong sign would change by more than a pixel."""
    w, h = 48, 24
    scene = Scene(spin=0.0, camera=Camera(50.0, 0.45 * math.pi, 0.0), disk=None)
    st = RenderSettings(width=w, height=h, projection="pinhole", fov_deg=90.0, device="cpu", precision="float64", tolerance=1e-10)
    pair = render_stereo(scene, st, Stereo(ipd=IPD, convergence_mode="parallel"), "eyes")
    th, ph = scene.camera.theta, scene.camera.phi
    e_r = np.array([math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), math.cos(th)])
    e_th = np.array([math.cos(th) * math.cos(ph), math.cos(th) * math.sin(ph), -math.sin(th)])
    e_ph = np.array([-math.sin(ph), math.cos(ph), 0.0])
    axes = np.stack([-e_r, e_ph, -e_th], 1)  # forward, right, up as Cartesian columns
    cols = list(range(4)) + list(range(w - 4, w))
    x = (np.array(cols) + 0.5) * 2.0 / w - 1.0  # tan of the angle off the axis: 90° across
    pixel = math.radians(90.0) / w
    sky = {}
    for eye, s in (("left", -1.0), ("right", 1.0)):
        origin = scene.camera.r * e_r + s * 0.5 * IPD * e_ph
        r_o = float(np.linalg.norm(origin))
        got, want = [], []
        for j in range(h):
            y = 0.5 - (j + 0.5) / h  # up is +, rows run down; square pixels: h/w of the width
            for k, i in enumerate(cols):
                look = axes @ np.array([1.0, x[k], y * 2.0 * h / w])
                look /= np.linalg.norm(look)
                out = origin / r_o
                cos_psi = float(-look @ out)  # angle off the direction to the hole
                b = r_o * math.sqrt(1.0 - cos_psi**2) / math.sqrt(1.0 - 2.0 / r_o)  # static observer
                tang = look - (look @ out) * out
                tang /= np.linalg.norm(tang)
                sweep = ref._sweep_to_turning_point(b, 0.0) + (1.0 if cos_psi > 0 else -1.0) * ref._sweep_to_turning_point(b, 1.0 / r_o)
                want.append(out * math.cos(sweep) + tang * math.sin(sweep))  # the asymptote's direction
                t_inf, p_inf = pair[eye].aovs["sky.theta"][j, i], pair[eye].aovs["sky.phi"][j, i]
                got.append([math.sin(t_inf) * math.cos(p_inf), math.sin(t_inf) * math.sin(p_inf), math.cos(t_inf)])
        sky[eye] = np.array(got), np.array(want)
        assert np.all(pair[eye].aovs["fate"][:, cols] == 0)
        err = np.arccos(np.clip((sky[eye][0] * sky[eye][1]).sum(-1), -1.0, 1.0))
        assert err.max() < 1e-4, err.max()  # measured 2.6e-5 rad: the escape tail beyond r = 1000
    angle = lambda u, v: np.arccos(np.clip((u * v).sum(-1), -1.0, 1.0))  # noqa: E731
    parallax_ref = angle(sky["left"][1], sky["right"][1])
    parallax = angle(sky["left"][0], sky["right"][0])
    assert np.abs(parallax - parallax_ref).max() < 1e-4
    assert 0.1 * pixel < parallax_ref.mean() < 0.3 * pixel  # 0.20 px: real, and no orientation error's 1.2 px


def test_off_axis_convergence_moves_disparity_by_the_shift():
    """Off-axis eyes differ from parallel ones by their frustum shifts only: the disparity drops
    by f·IPD/D (zero disparity at D)."""
    par = render_stereo(SCENE, PINHOLE, Stereo(ipd=IPD, convergence_mode="parallel"), "eyes")
    off = render_stereo(SCENE, PINHOLE, Stereo(ipd=IPD, convergence_mode="off-axis", convergence=50.0), "eyes")
    d_par = _edge_x(par["left"].aovs["disk.r"][ROW]) - _edge_x(par["right"].aovs["disk.r"][ROW])
    d_off = _edge_x(off["left"].aovs["disk.r"][ROW]) - _edge_x(off["right"].aovs["disk.r"][ROW])
    focal_px = 0.5 * PINHOLE.width / math.tan(math.radians(PINHOLE.fov_deg) / 2.0)
    assert d_par - d_off == pytest.approx(focal_px * IPD / 50.0, abs=0.05)


def test_toe_in_turns_each_eye_towards_the_axis():
    st = Stereo(ipd=IPD, convergence_mode="toe-in", convergence=25.0)
    _, left = eye_view(SCENE, PINHOLE, "left", st)
    _, par = eye_view(SCENE, PINHOLE, "left", Stereo(ipd=IPD, convergence_mode="parallel"))
    fwd_toe, fwd_par = np.reshape(left.look, (3, 3))[:, 0], np.reshape(par.look, (3, 3))[:, 0]
    turn = math.atan2(np.cross(fwd_par, fwd_toe) @ np.reshape(par.look, (3, 3))[:, 2], fwd_par @ fwd_toe)
    assert abs(turn) == pytest.approx(math.atan(0.5 * IPD / 25.0), rel=1e-12)
    assert fwd_toe @ np.reshape(par.look, (3, 3))[:, 1] > 0.0  # the left eye turns right


def _blender_eye_matrix(ipd, conv, mode, pivot, left):
    """The eye's 4x4 model matrix in the camera's local frame (x right, y up, camera looking
    along −z), composed as Blender's camera_stereo3d_model_matrix does it (blenkernel camera.cc):
    a pivot eye is the camera; else fac ½ (centre) or 1, signed + for the left eye; toe-in
    composes rot·translate·rot (left/right pivot) or [rot | translate] (centre) with the turn
    about y of atan(IPD/2/D) per rot; parallel and off-axis only translate by −IPD·fac_signed."""
    if (pivot == "left" and left) or (pivot == "right" and not left):
        return np.eye(4)
    fac = 0.5 if pivot == "center" else 1.0
    signed = fac if left else -fac

    def translate(x):
        m = np.eye(4)
        m[0, 3] = x
        return m

    if mode != "toe-in":
        return translate(-ipd * signed)
    if pivot == "center":
        fac, signed = -fac, -signed
    angle = math.atan(0.5 * ipd / conv) / fac * signed
    rot = np.eye(4)
    rot[:3, :3] = Rotation.from_rotvec([0.0, -angle, 0.0]).as_matrix()  # forward (−z) turns to +x for angle > 0
    if pivot == "center":
        return translate(ipd * signed) @ rot
    return rot @ translate(-ipd * signed) @ rot


@pytest.mark.parametrize("pivot", ["center", "left", "right"])
@pytest.mark.parametrize("mode", ["parallel", "off-axis", "toe-in"])
def test_eyes_are_blenders_rig(mode, pivot):
    """Each eye's position, turn and lens shift are those of Blender's stereo camera: its model
    matrix (above) and camera_stereo3d_shift_x (IPD/sensor_x · lens/D · fac, in units of the
    fitted sensor: here a vertical fit on a 36 x 24 mm sensor, where that is not IPD/D)."""
    conv = 25.0
    rig = Stereo(ipd=IPD, convergence_mode=mode, convergence=conv, pivot=pivot)
    settings = RenderSettings(**{**PINHOLE.__dict__, "lens_mm": 30.0, "sensor_fit": "vertical"})
    for eye in ("left", "right"):
        left = eye == "left"
        m = _blender_eye_matrix(IPD, conv, mode, pivot, left)
        offset, turn, fac = blender_eye(rig, eye, conv)
        to_ours = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # (x, y, z) -> (forward, right, up)
        np.testing.assert_allclose(offset, to_ours @ m[:3, 3], atol=1e-12)
        fwd = to_ours @ m[:3, :3] @ np.array([0.0, 0.0, -1.0])
        assert math.atan2(fwd[1], fwd[0]) == pytest.approx(turn, abs=1e-12)
        sc, st = eye_view(SCENE, settings, eye, rig)
        moved = not ((pivot == "left" and left) or (pivot == "right" and not left))
        fac_signed = (0.5 if pivot == "center" else 1.0) * (1.0 if left else -1.0)
        want = IPD / 36.0 * (30.0 / conv) * fac_signed if mode == "off-axis" and moved else 0.0
        assert st.shift_x == pytest.approx(want, abs=1e-15)
        assert (sc.camera != SCENE.camera) == moved


def test_warped_ipd_zero_is_mono_bitwise():
    mono = render(SCENE, PINHOLE)
    pair = render_stereo(SCENE, PINHOLE, Stereo(ipd=0.0), "warped")
    for eye in ("left", "right"):
        assert np.array_equal(pair[eye].beauty, mono.beauty)


@pytest.mark.parametrize("mode", ["parallel", "off-axis"])
def test_warped_disk_edge_moves_as_in_the_physical_pair(mode):
    """The warp moves the disk's inner part by what the two physical eyes see: at IPD 2 M the
    parallel eyes see it 2.39 px either way, the warp (depth = affine length along the axis)
    2.30 px; off-axis at D = r = 50 both put it within 0.1 px of the mono image. The 0.1 px is the
    measured gap between the flat depth and the lensed one (docs/STEREO.md)."""
    rig = Stereo(ipd=IPD, convergence_mode=mode)
    eyes = render_stereo(SCENE, PINHOLE, rig, "eyes")
    warped = render_stereo(SCENE, PINHOLE, rig, "warped")
    x_mono = _edge_x(render(SCENE, PINHOLE).aovs["disk.r"][ROW])
    i = int(x_mono)
    for eye in ("left", "right"):
        physical = _edge_x(eyes[eye].aovs["disk.r"][ROW]) - x_mono
        shift = warped[eye].aovs["disparity"][ROW, i : i + 2].mean()
        assert abs(shift - physical) < 0.15, (eye, shift, physical)
        x_warped = _edge_x(_warped_disk_r(warped[eye].aovs["disparity"][ROW], render(SCENE, PINHOLE).aovs["disk.r"][ROW]))
        assert abs(x_warped - x_mono - shift) < 0.1  # the image moved where its disparity says
    if mode == "parallel":
        assert _edge_x(eyes["left"].aovs["disk.r"][ROW]) > x_mono + 1.0  # the left eye sees a near point further right


def _warped_disk_r(shift_row, disk_r_row):
    """disk r of a row moved by its shift, linear between pixel centres (what the warp does to colour)."""
    x = np.arange(disk_r_row.size) + 0.5 + shift_row
    keep = disk_r_row > 0.0
    return np.interp(np.arange(disk_r_row.size) + 0.5, x[keep], disk_r_row[keep], left=0.0, right=0.0)


def test_warped_sky_parallax_from_the_thin_lens():
    """The warped sky's disparity at the image sides of the closed-form scene above (a = 0, 45° off
    the hole, parallel eyes, IPD 2 M) is the thin lens' 0.16 px against the physical pair's 0.20
    (Schwarzschild's orbit integral), not the 0 of a sky at infinity; near the shadow the sky
    moves with the hole (zero disparity beside it for D = r)."""
    scene = Scene(spin=0.0, camera=Camera(50.0, 0.45 * math.pi, 0.0), disk=None)
    st = RenderSettings(width=48, height=24, projection="pinhole", fov_deg=90.0, device="cpu", precision="float64", tolerance=1e-10)
    pair = render_stereo(scene, st, Stereo(ipd=IPD, convergence_mode="parallel"), "warped")
    d = pair["left"].aovs["disparity"] - pair["right"].aovs["disparity"]
    sides = np.concatenate([d[:, :4], d[:, -4:]], 1)
    assert 0.12 < sides.mean() < 0.22, sides.mean()  # physical 0.20 mean (the test above); the thin lens: 0.155
    off = render_stereo(scene, st, Stereo(ipd=IPD), "warped")  # off-axis, D = r
    fate = render(scene, st).aovs["fate"]
    hole = fate == 1
    near = hole.copy()
    near[:, 1:] |= hole[:, :-1]
    near[:, :-1] |= hole[:, 1:]
    ring = near & (fate == 0)  # sky pixels beside the shadow, left and right of it
    flat_far = -st.width / 2 * IPD / 50.0  # f·(IPD/2)/D · 2 with f = 24 px: a sky at infinity
    assert np.abs(off["left"].aovs["disparity"] - off["right"].aovs["disparity"])[ring].max() < 0.5 * abs(flat_far)


def test_warped_refuses_what_it_cannot_warp():
    with pytest.raises(ValidationError, match="pinhole"):
        render_stereo(SCENE, EQUIRECT, Stereo(ipd=1.0), "warped")
    with pytest.raises(ValidationError, match="toe-in"):
        render_stereo(SCENE, PINHOLE, Stereo(ipd=1.0, convergence_mode="toe-in"), "warped")


def test_ods_columns_equal_single_cameras_at_each_columns_eye():
    """Each ODS column is what a single camera at that column's eye (origin and orientation of
    the column's middle pixel) sees in that column. Not bitwise: the eye's side vector is
    normalised per pixel, so a column's origins differ in the last bit from row to row."""
    stereo = Stereo(ipd=IPD, convergence_mode="parallel")
    ods = render_stereo(SCENE, EQUIRECT, stereo, "ods")
    _, origins, rot = ods_rays(SCENE, EQUIRECT, "right", stereo, resolve_variant("cpu", "float64"))
    w = EQUIRECT.width
    for col in (12, 40):  # looking past the hole on either side of it
        k = (EQUIRECT.height // 2) * w + col
        cam = Camera(*(float(v) for v in origins[k]))
        single = render(
            Scene(spin=SCENE.spin, camera=cam, disk=SCENE.disk),
            RenderSettings(**{**EQUIRECT.__dict__, "look": tuple(float(v) for v in rot[k].ravel())}),
        )  # fmt: skip
        a, b = ods["right"].aovs, single.aovs
        assert np.array_equal(a["fate"][:, col], b["fate"][:, col])
        for key in ("sky.theta", "sky.phi", "disk.r", "disk.phi"):
            np.testing.assert_allclose(a[key][:, col], b[key][:, col], rtol=0, atol=1e-5)  # float32 AOVs
    assert not np.array_equal(ods["left"].aovs["disk.r"], ods["right"].aovs["disk.r"])


def _rho_delta(r: float, theta: float, a: float) -> tuple[float, float]:
    """ρ and Δ, written out independently of kernels.metric."""
    return math.sqrt(r * r + a * a * math.cos(theta) ** 2), r * r - 2.0 * r + a * a


@pytest.mark.parametrize("merge", [None, (60.0, 75.0)])
@pytest.mark.parametrize("eye, sign", [("left", -1.0), ("right", 1.0)])
def test_ods_eyes_sit_on_the_viewing_circle(eye, sign, merge):
    """Each ODS pixel's eye is IPD/2 to the right (right eye) or left of its view direction, in the
    plane normal to the camera's up (Cycles' spherical stereo: side = D × up), faded towards the
    poles as cos(½π (altitude − from)/(to − from)); built here in the ZAMO frame's right-handed
    (e_r, e_θ, e_φ) with forward = −e_r, up = −e_θ, right = +e_φ, and taken to Boyer–Lindquist
    offsets with ρ, √Δ and ϖ (first order in IPD/r, as the engine: an exact displacement would
    differ by O((IPD/r)²))."""
    lo, hi = (None, None) if merge is None else (math.radians(merge[0]), math.radians(merge[1]))
    stereo = Stereo(ipd=IPD, convergence_mode="parallel", pole_merge_from=lo, pole_merge_to=hi)
    n, origins, _ = ods_rays(SCENE, EQUIRECT, eye, stereo, resolve_variant("cpu", "float64"))
    c = SCENE.camera
    view = np.stack([-n[:, 0], -n[:, 2], n[:, 1]], axis=-1)  # (forward, right, up) -> (r, θ, φ)
    side = np.cross(view, np.array([0.0, -1.0, 0.0]))  # D × up, up = −e_θ
    side /= np.linalg.norm(side, axis=-1, keepdims=True)
    fade = np.ones(len(n))
    if merge is not None:
        altitude = np.abs(np.arcsin(np.clip(n[:, 2], -1.0, 1.0)))
        fade = np.where(altitude > hi, 0.0, np.cos(0.5 * math.pi * np.clip((altitude - lo) / (hi - lo), 0.0, 1.0)))
    d = sign * 0.5 * IPD * fade[:, None] * side
    rho, delta = _rho_delta(c.r, c.theta, SCENE.spin)
    want = np.stack([d[:, 0] * math.sqrt(delta) / rho, d[:, 1] / rho, d[:, 2] / _varpi(c.r, c.theta, SCENE.spin)], axis=-1)
    got = origins - np.array([c.r, c.theta, c.phi])
    scale = np.array([math.sqrt(delta) / rho, 1.0 / rho, 1.0 / _varpi(c.r, c.theta, SCENE.spin)]) * 0.5 * IPD
    assert np.all(np.abs(got - want) <= 1e-9 * scale), np.abs(got - want).max(axis=0) / scale
    forward = int(np.argmax(n[:, 0]))  # looking at the hole: the right eye is towards +φ
    assert np.sign(got[forward, 2]) == sign
    looking_right = int(np.argmax(n[:, 1]))  # looking along +e_φ: the right eye is further out
    assert np.sign(got[looking_right, 0]) == sign


def test_ods_pole_merge_and_ipd_zero():
    v = resolve_variant("cpu", "float64")
    merged = Stereo(ipd=IPD, convergence_mode="parallel", pole_merge_from=math.radians(60), pole_merge_to=math.radians(75))
    _, origins, _ = ods_rays(SCENE, EQUIRECT, "left", merged, v)
    _, plain, _ = ods_rays(SCENE, EQUIRECT, "left", Stereo(ipd=0.0), v)
    alt = np.abs(90.0 - (np.arange(EQUIRECT.height) + 0.5) * 180.0 / EQUIRECT.height)
    rows = origins.reshape(EQUIRECT.height, EQUIRECT.width, 3)
    assert np.array_equal(rows[alt > 75.0], plain.reshape(rows.shape)[alt > 75.0])  # merged at the poles
    assert np.all(np.abs(rows[alt < 60.0][..., 2]) > 0.0)
    zero = render_stereo(SCENE, EQUIRECT, Stereo(ipd=0.0), "ods")
    mono = render(SCENE, EQUIRECT)
    assert np.array_equal(zero["left"].beauty, mono.beauty)


def test_bad_rigs_say_why():
    with pytest.raises(ValidationError, match="ods needs a 360"):
        ods_rays(SCENE, PINHOLE, "left", Stereo(ipd=1.0), resolve_variant("cpu", "float64"))
    with pytest.raises(ValidationError, match="off-axis"):
        eye_view(SCENE, EQUIRECT, "left", Stereo(ipd=1.0))
    fisheye = RenderSettings(**{**PINHOLE.__dict__, "projection": "fisheye-equidistant", "fov_deg": 180.0})
    with pytest.raises(ValidationError, match="no panoramic camera"):
        eye_view(SCENE, fisheye, "left", Stereo(ipd=1.0))
    with pytest.raises(ValidationError, match="pivot"):
        eye_view(SCENE, PINHOLE, "left", Stereo(ipd=1.0, pivot="middle"))
    with pytest.raises(ValidationError, match="ipd"):
        eye_view(SCENE, PINHOLE, "left", Stereo(ipd=-1.0))
