"""The orthographic projection (kernels/projection.py): parallel rays from a plane of origins,
checked against references that share none of its code: Schwarzschild's capture radius for rays
of a known impact parameter, and each pixel traced on its own as the one pixel of a 1×1 pinhole
camera standing at the pixel's origin, looking along the camera's forward."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from kernels.pipeline import render
from kernels.scene import Camera, Disk, RenderSettings, Scene, ValidationError

AOVS = ("fate", "sky.theta", "sky.phi", "disk.r")


def _basis(theta, phi):
    """(forward, right, up) = (−e_r, e_φ, −e_θ) at (θ, φ) as flat vectors (Boyer–Lindquist read as
    spherical coordinates)."""
    st, ct, sp, cp = math.sin(theta), math.cos(theta), math.sin(phi), math.cos(phi)
    e_r = np.array([st * cp, st * sp, ct])
    e_t = np.array([ct * cp, ct * sp, -st])
    e_p = np.array([-sp, cp, 0.0])
    return -e_r, e_p, -e_t


def _viewplane(s: RenderSettings, x: float, y: float) -> tuple[float, float]:
    """Blender's orthographic view plane (BKE_camera_params_compute_viewplane) at continuous pixel
    (x, y) of the frame inside the margin, y down: (right, up) in M."""
    m = s.margin
    winx, winy = s.width - 2 * m, s.height - 2 * m
    ycor = 1.0 / s.pixel_aspect
    fit = s.sensor_fit
    if fit == "auto":
        fit = "horizontal" if winx >= ycor * winy else "vertical"
    viewfac = winx if fit == "horizontal" else ycor * winy
    pix = s.ortho_scale / viewfac
    xmin, ymax = -0.5 * winx + s.shift_x * viewfac, 0.5 * ycor * winy + s.shift_y * viewfac
    return (xmin + (x - m)) * pix, (ymax - (y - m) * ycor) * pix


def _look_towards(direction):
    """A rotation (rows in forward, right, up) whose forward column is ``direction``."""
    f = np.asarray(direction, float) / np.linalg.norm(direction)
    helper = np.array([0.0, 0.0, 1.0]) if abs(f[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    r = np.cross(helper, f)
    r /= np.linalg.norm(r)
    u = np.cross(f, r)
    return tuple(np.stack([f, r, u], -1).ravel())


def test_schwarzschild_rays_within_the_capture_impact_parameter_fall_in():
    """a = 0, camera at r = 1000 M on the hole's line of sight: the ray at plane offset d starts at
    R = √(r² + d²), parallel to the line, at sin α = d/R to its radial direction, so its impact
    parameter is b = R sin α / √(1 − 2M/R) = d/√(1 − 2M/R); it is captured iff b < 3√3 M."""
    scene = Scene(spin=0.0, camera=Camera(1000.0, 0.5 * math.pi, 0.0), disk=None, sky="builtin:black")
    w = 401
    s = RenderSettings(width=w, height=3, projection="orthographic", ortho_scale=0.05 * w, method="pixel", precision="float64",
                       tolerance=1e-10, device="cpu")  # fmt: skip
    fate = render(scene, s, aovs=("fate",)).aovs["fate"][1]  # the middle row: offsets along the camera's right
    d = (np.arange(w) + 0.5) * 0.05 - 0.025 * w
    R = np.sqrt(1000.0**2 + d * d)
    b = np.abs(d) / np.sqrt(1.0 - 2.0 / R)
    crit = 3.0 * math.sqrt(3.0)
    sure = np.abs(b - crit) > 2e-3
    assert sure.sum() > w - 4
    np.testing.assert_array_equal(fate[sure] == 1, (b < crit)[sure])  # 1: horizon, 0: escaped
    assert (fate[sure] == 1).sum() == pytest.approx(2 * crit / 0.05, abs=2)


@pytest.mark.parametrize("velocity", [None, (0.3, -0.1, 0.35)], ids=["at-rest", "moving"])
def test_each_pixel_is_the_ray_of_a_pinhole_at_its_origin(velocity):
    """Kerr a = 0.9, a camera at (30, 1.2, 0.3) turned away from the hole, a shifted, vertically
    fitted view plane with non-square pixels and a margin, a disk in view; every pixel against a
    1×1 pinhole camera at the pixel's origin on Blender's view plane (computed here from Blender's
    formula), looking along the camera's forward carried there. A moving camera: the plane is its
    rest frame's (the ZAMO measures an offset d as d + (γ − 1)(d·B̂)B̂) and each origin's camera
    moves with the camera's velocity carried to it."""
    from kernels.projection import look_matrix

    cam = Camera(30.0, 1.2, 0.3, velocity=velocity)
    scene = Scene(spin=0.9, camera=cam, disk=Disk(None, 20.0, mode="grid"), sky="builtin:grid")
    look = look_matrix(12.0, -8.0, 5.0)
    s = RenderSettings(width=10, height=8, margin=1, projection="orthographic", ortho_scale=9.0, sensor_fit="vertical",
                       pixel_aspect=1.3, shift_x=0.07, shift_y=-0.04, look=look, method="pixel", precision="float64",
                       tolerance=1e-10, device="cpu")  # fmt: skip
    got = render(scene, s, aovs=AOVS).aovs
    R = np.asarray(look).reshape(3, 3)
    F = np.stack(_basis(cam.theta, cam.phi), -1)  # flat vectors of the camera's ZAMO axes (columns)
    fwd_c, right_c, up_c = (F @ R[:, k] for k in range(3))
    x_cam = cam.r * -F[:, 0]
    beta = None if velocity is None else np.asarray(velocity, float)
    fates = set()
    for j in range(s.height):
        for i in range(s.width):
            px, py = _viewplane(s, i + 0.5, j + 0.5)
            d = R[:, 1] * px + R[:, 2] * py
            if beta is not None:  # velocity (e_r, e_θ, e_φ) in (forward, right, up): (−β_r, β_φ, −β_θ)
                b = np.array([-beta[0], beta[2], -beta[1]])
                g = 1.0 / math.sqrt(1.0 - b @ b)
                bh = b / np.linalg.norm(b)
                d = d + (g - 1.0) * (d @ bh) * bh
            pos = x_cam + F @ d
            r = float(np.linalg.norm(pos))
            th, ph = math.acos(pos[2] / r), math.atan2(pos[1], pos[0])
            Fo = np.stack(_basis(th, ph), -1)
            q = Fo.T @ F  # the camera's ZAMO components into the origin's
            v_o = None
            if beta is not None:
                vb = q @ np.array([-beta[0], beta[2], -beta[1]])  # back to (e_r, e_θ, e_φ)
                v_o = (float(-vb[0]), float(-vb[2]), float(vb[1]))
            one = RenderSettings(width=1, height=1, projection="pinhole", fov_deg=1.0, look=_look_towards(q @ R[:, 0]),
                                 method="pixel", precision="float64", tolerance=1e-10, device="cpu")  # fmt: skip
            ref = render(replace(scene, camera=Camera(r, th, ph, velocity=v_o)), one, aovs=AOVS).aovs
            assert np.allclose(fwd_c, F @ R[:, 0])
            f = int(ref["fate"][0, 0])
            fates.add(f)
            assert int(got["fate"][j, i]) == f, (i, j)
            if f == 0:
                assert abs(got["sky.theta"][j, i] - ref["sky.theta"][0, 0]) < 1e-5, (i, j)
                dphi = (got["sky.phi"][j, i] - ref["sky.phi"][0, 0] + math.pi) % (2 * math.pi) - math.pi
                assert abs(dphi) < 1e-5, (i, j)
            elif f == 2:
                assert got["disk.r"][j, i] == pytest.approx(ref["disk.r"][0, 0], rel=1e-5), (i, j)
    assert {0, 2} <= fates, fates  # the sky and the disk both seen


def test_an_orthographic_plane_through_the_hole_is_refused():
    scene = Scene(spin=0.5, camera=Camera(20.0, 1.0, 0.0), disk=None)
    s = RenderSettings(width=16, height=8, projection="orthographic", ortho_scale=60.0, method="pixel", device="cpu",
                       look=(0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0))  # fmt: skip  (turned 90°: the plane holds the hole)
    with pytest.raises(ValidationError, match="orthographic view plane .* passes within r ="):
        render(scene, s)
    for bad, match in ((dict(ortho_scale=None), "needs ortho_scale > 0"), (dict(method="grid"), "one geodesic per pixel"),
                       (dict(samples=4), "no edge anti-aliasing")):  # fmt: skip
        with pytest.raises(ValidationError, match=match):
            render(scene, replace(s, **{"look": None, "ortho_scale": 4.0, **bad}))
    with pytest.raises(ValidationError, match="ortho_scale is the orthographic"):
        render(scene, RenderSettings(width=8, height=4, ortho_scale=3.0, device="cpu"))


def test_the_command_line_renders_and_refuses_orthographic_views(tmp_path, capsys):
    from kernels.cli import main

    small = ["--width", "16", "--height", "8", "--device", "cpu", "--precision", "float32"]
    out = tmp_path / "o.exr"
    assert main(["render", *small, "--projection", "orthographic", "--ortho-scale", "30", "--samples", "1", "--out", str(out)]) == 0
    assert out.is_file()
    for args, message in ((["--projection", "orthographic", "--samples", "1"], "needs ortho_scale > 0"),
                          (["--projection", "orthographic", "--ortho-scale", "30"], "no edge anti-aliasing"),
                          (["--projection", "orthographic", "--ortho-scale", "30", "--samples", "1", "--fov", "40"], "--fov does not apply"),
                          (["--projection", "pinhole", "--ortho-scale", "30"], "--ortho-scale does not apply")):  # fmt: skip
        capsys.readouterr()
        assert main(["render", *small, *args, "--out", str(tmp_path / "bad.exr")]) == 2, args
        assert message in capsys.readouterr().err, args
