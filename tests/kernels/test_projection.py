"""Camera projections against closed forms written here independently: Blender's view plane
(``BKE_camera_params_compute_viewplane``) for perspective cameras, Cycles' fisheye functions for
panoramic ones; and a perspective bake against a full-sky bake sampled the way Blender does."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kernels import RenderSettings, preset, render
from kernels.projection import Projection, look_matrix
from kernels.variant import resolve_variant

V64 = resolve_variant("cpu", "float64")


def centres(w, h):
    x, y = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    return np.stack([x.ravel(), y.ravel()], axis=-1)


def looks(settings, xy=None):
    p = Projection.of(settings)
    return p.looks_at(centres(p.width, p.height) if xy is None else xy, V64)


def blender_view_plane(w, h, lens, sensor_x, sensor_y, fit, shift_x, shift_y, aspx=1.0, aspy=1.0):
    """Blender's perspective view plane at unit distance: (xmin, xmax, ymin, ymax) as tangents.
    Transcribed from the algorithm of BKE_camera_params_compute_viewplane (clip_start = 1)."""
    ycor = aspy / aspx
    sensor = sensor_y if fit == "vertical" else sensor_x  # BKE_camera_sensor_size: AUTO takes the width
    if fit == "auto":
        fit = "horizontal" if aspx * w >= aspy * h else "vertical"
    viewfac = w if fit == "horizontal" else ycor * h
    pixsize = sensor / lens / viewfac
    dx, dy = shift_x * viewfac, shift_y * viewfac
    return ((-0.5 * w + dx) * pixsize, (0.5 * w + dx) * pixsize, (-0.5 * ycor * h + dy) * pixsize, (0.5 * ycor * h + dy) * pixsize)


def plane_looks(plane, w, h):
    """Unit (forward, right, up) through pixel centres of a view plane, row 0 at the top."""
    xmin, xmax, ymin, ymax = plane
    xy = centres(w, h)
    px = xmin + (xmax - xmin) * xy[:, 0] / w
    py = ymax - (ymax - ymin) * xy[:, 1] / h
    d = np.stack([np.ones_like(px), px, py], axis=-1)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


@pytest.mark.parametrize(
    "w,h,fit,shift,aspect",
    [
        (40, 30, "auto", (0.0, 0.0), (1.0, 1.0)),
        (30, 40, "auto", (0.1, -0.2), (1.0, 1.0)),  # portrait: AUTO fits the height with the sensor width
        (40, 30, "vertical", (0.25, 0.0), (1.0, 1.0)),
        (40, 30, "horizontal", (0.0, 0.3), (2.0, 1.0)),  # wide pixels
        (36, 40, "auto", (-0.1, 0.05), (1.0, 1.25)),  # tall pixels make the frame taller than wide
    ],
)
def test_perspective_matches_blenders_view_plane(w, h, fit, shift, aspect):
    lens, sx, sy = 35.0, 36.0, 24.0
    s = RenderSettings(
        width=w, height=h, projection="pinhole", lens_mm=lens, sensor_width_mm=sx, sensor_height_mm=sy, sensor_fit=fit,
        shift_x=shift[0], shift_y=shift[1], pixel_aspect=aspect[0] / aspect[1],
    )  # fmt: skip
    expected = plane_looks(blender_view_plane(w, h, lens, sx, sy, fit, *shift, *aspect), w, h)
    np.testing.assert_allclose(looks(s), expected, atol=1e-12)


def test_fov_spans_the_fitted_axis_and_the_default_is_horizontal():
    s = RenderSettings(width=40, height=20, projection="pinhole", fov_deg=50.0)
    edge = looks(s, np.array([[0.0, 10.0], [40.0, 10.0], [20.0, 0.0]]))
    assert math.degrees(math.atan2(edge[1, 1], edge[1, 0]) - math.atan2(edge[0, 1], edge[0, 0])) == pytest.approx(50.0, abs=1e-9)
    v = RenderSettings(width=40, height=20, projection="pinhole", fov_deg=50.0, sensor_fit="vertical")
    top, bottom = looks(v, np.array([[20.0, 0.0], [20.0, 20.0]]))
    assert math.degrees(math.atan2(top[2], top[0]) - math.atan2(bottom[2], bottom[0])) == pytest.approx(50.0, abs=1e-9)


def test_margin_continues_the_frame_outwards():
    frame = RenderSettings(width=40, height=30, projection="pinhole", lens_mm=30.0, shift_x=0.1)
    wide = RenderSettings(width=48, height=38, projection="pinhole", lens_mm=30.0, shift_x=0.1, margin=4)
    xy = centres(40, 30)
    np.testing.assert_allclose(looks(wide, xy + 4.0), looks(frame, xy), atol=1e-13)
    assert Projection.of(wide).pixel_angle == pytest.approx(Projection.of(frame).pixel_angle, rel=1e-14)


def cycles_fisheye(u, v, kind, fov, lens=None, sensor_w=None, sensor_h=None):
    """Cycles' fisheye_to_direction / fisheye_equisolid_to_direction in its camera space
    (x forward, −y right, z up), mapped to (forward, right, up)."""
    if kind == "equidistant":
        uu, vv = (u - 0.5) * 2.0, (v - 0.5) * 2.0
        r = np.hypot(uu, vv)
        theta = r * fov * 0.5
    else:
        uu, vv = (u - 0.5) * sensor_w, (v - 0.5) * sensor_h
        r = np.hypot(uu, vv)
        theta = 2.0 * np.arcsin(r / (2.0 * lens))
    phi = np.arccos(np.where(r != 0.0, uu / np.where(r == 0, 1, r), 0.0))
    phi = np.where(vv < 0.0, -phi, phi)
    d = np.stack([np.cos(theta), -np.cos(phi) * np.sin(theta), np.sin(phi) * np.sin(theta)], axis=-1)
    return np.stack([d[:, 0], -d[:, 1], d[:, 2]], axis=-1)


def test_fisheye_equidistant_matches_cycles():
    w, h, fov = 40, 30, 180.0
    s = RenderSettings(width=w, height=h, projection="fisheye-equidistant", fov_deg=fov, shift_x=0.05)
    xy = centres(w, h)
    u, v = xy[:, 0] / w + 0.05, 1.0 - xy[:, 1] / h
    inside = np.hypot(2 * u - 1, 2 * v - 1) <= 1.0
    np.testing.assert_allclose(looks(s)[inside], cycles_fisheye(u, v, "equidistant", math.radians(fov))[inside], atol=1e-12)


def test_fisheye_equisolid_matches_cycles():
    w, h, lens = 40, 30, 10.5
    s = RenderSettings(width=w, height=h, projection="fisheye-equisolid", lens_mm=lens, sensor_fit="auto")
    xy = centres(w, h)
    u, v = xy[:, 0] / w, 1.0 - xy[:, 1] / h
    sensor_w, sensor_h = 36.0, 36.0 * h / w  # Cycles: AUTO on a wide frame fits the width
    expected = cycles_fisheye(u, v, "equisolid", None, lens, sensor_w, sensor_h)
    inside = np.hypot((u - 0.5) * sensor_w, (v - 0.5) * sensor_h) <= 2.0 * lens
    np.testing.assert_allclose(looks(s)[inside], expected[inside], atol=1e-12)
    assert np.all(np.isfinite(looks(s))) and np.allclose(np.linalg.norm(looks(s), axis=1), 1.0)


@pytest.mark.parametrize("projection", ["pinhole", "fisheye-equidistant", "fisheye-equisolid"])
def test_pixel_angle_is_the_angle_of_the_central_pixel(projection):
    s = RenderSettings(width=64, height=48, projection=projection, fov_deg=90.0, pixel_aspect=1.2)
    n = looks(s, np.array([[32.0, 24.0], [33.0, 24.0], [32.0, 25.0]]))
    smallest = min(math.acos(min(1.0, n[0] @ n[1])), math.acos(min(1.0, n[0] @ n[2])))
    assert Projection.of(s).pixel_angle == pytest.approx(smallest, rel=1e-3)


def test_look_turns_the_camera():
    base = RenderSettings(width=41, height=31, projection="pinhole", fov_deg=60.0)
    centre = np.array([[20.5, 15.5]])
    for (yaw, pitch, roll), expected in (((90, 0, 0), (0, 1, 0)), ((0, 90, 0), (0, 0, 1)), ((-90, 0, 0), (0, -1, 0))):
        s = RenderSettings(**{**base.__dict__, "look": look_matrix(yaw, pitch, roll)})
        np.testing.assert_allclose(looks(s, centre)[0], expected, atol=1e-12)
    rolled = RenderSettings(**{**base.__dict__, "look": look_matrix(0, 0, 90)})
    half = math.radians(30.0)  # rolled by 90°, the frame's right edge looks 30° up
    np.testing.assert_allclose(looks(rolled, np.array([[41.0, 15.5]]))[0], (math.cos(half), 0.0, math.sin(half)), atol=1e-12)
    m = np.array(look_matrix(30, -20, 10)).reshape(3, 3)
    turned = RenderSettings(**{**base.__dict__, "look": tuple(m.ravel())})
    np.testing.assert_allclose(looks(turned), looks(base) @ m.T, atol=1e-12)


def bilinear_equirect(image, n):
    """Sample an equirect image (row 0 = up) along unit (forward, right, up) the way Blender's
    Environment Texture does with Linear interpolation: texel centres at +½, u wraps."""
    h, w = image.shape[:2]
    x = (np.arctan2(n[:, 1], n[:, 0]) / (2 * np.pi) + 0.5) * w - 0.5
    y = np.arccos(np.clip(n[:, 2], -1, 1)) / np.pi * h - 0.5
    x0, y0 = np.floor(x).astype(int), np.clip(np.floor(y).astype(int), 0, h - 2)
    fx, fy = x - x0, np.clip(y - y0, 0, 1)
    c = [image[np.clip(y0 + j, 0, h - 1), (x0 + i) % w] for j in (0, 1) for i in (0, 1)]
    return c, (1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy


def test_perspective_bake_equals_the_full_sky_bake_sampled_as_blender_does():
    """The camera bake traces the same geodesics as the full-sky bake; they differ by the full-sky
    texture's bilinear interpolation only. Compared on what the rays hit — the sky direction
    (θ∞, φ∞) of escaped rays, the disk point (r, φ) of disk rays — where all four equirect texels
    share the camera pixel's fate (a colour comparison would measure the star field's aliasing,
    not the projection)."""
    scene = preset("thesis")
    names = ("fate", "sky.theta", "sky.phi", "disk.r", "disk.phi")
    sky = render(scene, RenderSettings(width=512, height=256, device="cpu"), aovs=names)
    cam = RenderSettings(width=48, height=36, projection="pinhole", lens_mm=50.0, sensor_fit="auto", shift_x=0.1,
                         look=look_matrix(8.0, 3.0, 20.0), device="cpu")  # fmt: skip
    bake = render(scene, cam, aovs=names)
    n = looks(cam)
    fates, *_ = bilinear_equirect(sky.aovs["fate"], n)
    fate = bake.aovs["fate"].ravel()

    def unit(theta, phi):
        return np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], axis=-1)

    def disk_point(r, phi):
        return np.stack([r * np.cos(phi), r * np.sin(phi)], axis=-1)

    def interpolated(values):  # bilinear, as the Environment Texture
        c, *w = bilinear_equirect(values, n)
        return sum(ci * wi[:, None] for ci, wi in zip(c, w))

    errors = {}
    for g in (0, 2):
        ok = (fate == g) & np.all([f == g for f in fates], axis=0)
        if g == 0:
            a = interpolated(unit(sky.aovs["sky.theta"], sky.aovs["sky.phi"]))  # unit vectors: φ∞ wraps
            a /= np.linalg.norm(a, axis=1, keepdims=True)
            b = unit(bake.aovs["sky.theta"].ravel(), bake.aovs["sky.phi"].ravel())
            err = np.arccos(np.clip(np.sum(a * b, axis=1), -1, 1)) / (math.pi / 256)  # in sky texels
        else:
            a = interpolated(disk_point(sky.aovs["disk.r"], sky.aovs["disk.phi"]))
            b = disk_point(bake.aovs["disk.r"].ravel(), bake.aovs["disk.phi"].ravel())
            err = np.linalg.norm(a - b, axis=1)  # M
        assert ok.sum() > 0.2 * fate.size
        errors[g] = err[ok]
    # Measured (512x256 sky, 48x36 50 mm frame, shifted and turned): sky median 0.0072, p95 0.031
    # sky texels (beyond p95, the near-shadow images, which bilinear texels cannot follow: p99 7.5,
    # the full-sky bake's own error); disk median 0.020 M, p99 0.10 M, max 0.14 M.
    sky_err, disk_err = errors[0], errors[2]
    assert np.median(sky_err) < 0.03 and np.percentile(sky_err, 95) < 0.15
    assert np.median(disk_err) < 0.08 and np.percentile(disk_err, 99) < 0.4 and disk_err.max() < 0.5
