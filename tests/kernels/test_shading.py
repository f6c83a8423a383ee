"""Disk shading through the whole engine (kernels/shading.py, docs/DISK.md) against references
written independently here: closed-form redshifts, host-side Planck/CIE luminances, the no-disk
render for what lies behind a see-through disk, and a supersampled texture reference.

Images are tiny (≤ 128×64, CPU) so that the module runs in well under a minute on two cores.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from kernels import Camera, Disk, RenderSettings, Scene, render
from kernels import color, disk
from kernels.cli import main
from kernels.geodesic import DISK, ESCAPED
from kernels.pixel import shade
from kernels.projection import Projection
from kernels.resolved import resolve
from kernels.textures import SceneTextures
from kernels.tracer import Tracer
from kernels.scene import ValidationError, validate
from kernels.variant import resolve_variant


def _trace_and_shade(scene, settings):
    """Engine run keeping the ray constants: (RayBatch.numpy(), rgba (n, 4), (g, T) (n, 2))."""
    res = resolve(scene, resolve_variant("cpu", settings.precision), settings.resolved_tolerance(), settings.max_steps)
    projection = Projection.of(settings)
    batch = Tracer(res).trace(projection.pixel_looks(res.variant))
    rgba, disk_aov = shade(SceneTextures(res), batch, projection)
    return batch.numpy(), rgba.numpy(), disk_aov.numpy()


def _luminance(rgb):
    """Y of linear sRGB ([sRGB]: the middle row of the RGB → XYZ matrix)."""
    return rgb[..., 0] * 0.2126729 + rgb[..., 1] * 0.7151522 + rgb[..., 2] * 0.0721750


# --- redshift -------------------------------------------------------------------------------


def test_face_on_schwarzschild_redshift_through_the_engine():
    """Camera far out on the axis looking down at the disk, a = 0: g = √(1 − 3/r) ([Cun75]),
    here divided by the static camera's √(1 − 2/r_o) (the camera sits at finite distance)."""
    r_o = 1.0e4
    scene = Scene(spin=0.0, camera=Camera(r_o, 1.0e-6, 0.0), disk=Disk(6.0, 40.0), sky="black")
    fov = math.degrees(2.0 * math.atan(45.0 / r_o))
    settings = RenderSettings(width=24, height=24, projection="pinhole", fov_deg=fov, device="cpu")
    res = render(scene, settings)
    on = res.aovs["fate"] == DISK
    assert on.sum() > 150
    r = res.aovs["disk.r"][on].astype(np.float64)
    g = res.aovs["disk.g"][on].astype(np.float64)
    np.testing.assert_allclose(g, np.sqrt(1.0 - 3.0 / r), rtol=2e-4)
    np.testing.assert_allclose(g, np.sqrt(1.0 - 3.0 / r) / math.sqrt(1.0 - 2.0 / r_o), rtol=2e-6)
    T = disk.disk_temperature(r, 0.0, scene.mass_msun, scene.mdot_msun_per_yr)
    np.testing.assert_allclose(res.aovs["disk.T"][on], g * T, rtol=1e-5)
    assert np.all(res.aovs["disk.g"][~on] == 0.0) and np.all(res.aovs["disk.T"][~on] == 0.0)


def _kerr_circular_g(r, a, b, r_o, th_o):
    """Independent reference: g = (p·u_cam)/(p·u_em) from the BL metric components.

    Emitter u = u^t (1, 0, 0, Ω), Ω = 1/(r^{3/2} + a), u^t from g_μν u^μ u^ν = −1 on the equator;
    camera ZAMO u = (1/α)(1, 0, 0, ω) with α² = −g_tt + ω² g_φφ, ω = −g_tφ/g_φφ at (r_o, θ_o);
    p = (−1, ·, ·, b)."""

    def metric(r, th):
        s2, c2 = math.sin(th) ** 2, math.cos(th) ** 2
        rho2 = r * r + a * a * c2
        gtt = -(1.0 - 2.0 * r / rho2)
        gtp = -2.0 * a * r * s2 / rho2
        gpp = (r * r + a * a + 2.0 * a * a * r * s2 / rho2) * s2
        return gtt, gtp, gpp

    gtt, gtp, gpp = metric(r, 0.5 * np.pi)
    Om = 1.0 / (r**1.5 + a)
    ut = 1.0 / np.sqrt(-(gtt + 2.0 * gtp * Om + gpp * Om * Om))
    p_u_em = ut * (-1.0 + b * Om)
    Gtt, Gtp, Gpp = metric(r_o, th_o)
    w = -Gtp / Gpp
    alpha = math.sqrt(-Gtt + w * w * Gpp)  # −g_tt − ω²g_φφ + 2ω²g_φφ with g_tφ = −ω g_φφ
    p_u_cam = (-1.0 + b * w) / alpha
    return p_u_cam / p_u_em


@pytest.mark.parametrize("a", (0.9, -0.6))
def test_redshift_vs_kerr_circular_orbit_formula(a):
    cam = (30.0, 0.47 * np.pi, 0.0)
    scene = Scene(spin=a, camera=Camera(*cam), disk=Disk(None, 20.0), sky="black")
    settings = RenderSettings(width=64, height=32, device="cpu")
    d, _, gT = _trace_and_shade(scene, settings)
    on = d["fate"] == DISK
    assert on.sum() > 25
    r, b = d["hit"][on, 0], d["consts"][on, 0]
    ref = _kerr_circular_g(r, a, b, cam[0], cam[1])
    np.testing.assert_allclose(gT[on, 0], ref, rtol=1e-6)
    assert gT[on, 0].max() > 1.05 and gT[on, 0].min() < 0.8  # both Doppler sides in view


def test_thesis_redshift_option_matches_host_formula():
    scene = Scene(spin=0.9, camera=Camera(30.0, 0.47 * np.pi, 0.0), disk=Disk(None, 20.0, redshift="thesis"))
    d, _, gT = _trace_and_shade(scene, RenderSettings(width=64, height=32, device="cpu"))
    on = d["fate"] == DISK
    r, b = d["hit"][on, 0], d["consts"][on, 0]
    delta = r * r - 2.0 * r + 0.81
    sigma2 = (r * r + 0.81) ** 2 - 0.81 * delta
    alpha, omega, varpi = r * np.sqrt(delta / sigma2), 1.8 * r / sigma2, np.sqrt(sigma2) / r
    n_phi = alpha * b / (varpi * (1.0 - omega * b))
    np.testing.assert_allclose(gT[on, 0], disk.thesis_redshift_g(r, 0.9, n_phi), rtol=1e-5)


def test_plunging_flow_inside_the_isco():
    a = 0.5
    r_isco = disk.isco_radius(a)
    cam = Camera(30.0, 0.4 * np.pi, 0.0)
    settings = RenderSettings(width=64, height=32, device="cpu")
    dark = Scene(spin=a, camera=cam, disk=Disk(2.5, 20.0))
    lit = Scene(spin=a, camera=cam, disk=Disk(2.5, 20.0, plunging=True, plunging_temperature=5000.0))
    d, rgba0, gT0 = _trace_and_shade(dark, settings)
    _, rgba1, gT1 = _trace_and_shade(lit, settings)
    inner = (d["fate"] == DISK) & (d["hit"][:, 0] < r_isco)
    assert inner.sum() > 0
    assert np.all(gT0[inner] == 0.0) and np.all(rgba0[inner, :3] == 0.0)
    r, b, p_r = d["hit"][inner, 0], d["consts"][inner, 0], d["hit"][inner, 2]
    alpha_o, omega_o = _zamo(30.0, 0.4 * np.pi, a)
    g_ref = disk.plunging_redshift_g(r, a, b, p_r, alpha_o, omega_o)
    np.testing.assert_allclose(gT1[inner, 0], g_ref, rtol=1e-6)
    np.testing.assert_allclose(gT1[inner, 1], 5000.0 * g_ref, rtol=1e-5)
    assert np.all(np.isfinite(rgba1)) and _luminance(rgba1[inner, :3]).min() > 0.0


def _zamo(r, th, a):
    delta = r * r - 2.0 * r + a * a
    rho2 = r * r + a * a * math.cos(th) ** 2
    sigma2 = (r * r + a * a) ** 2 - a * a * delta * math.sin(th) ** 2
    return math.sqrt(rho2 * delta / sigma2), 2.0 * a * r / sigma2


# --- colour and intensity -------------------------------------------------------------------


def test_pixel_radiance_is_the_blackbody_at_gT_and_side_ratio():
    """Beauty luminance = Y[B(gT)]/Y[B(T_peak)] (auto exposure), with Y integrated here on the
    host from Planck × CIE ([CIE31]) and T from the host Page–Thorne formula; the approaching
    and receding sides then have the luminance ratio of B(g₁T₁) and B(g₂T₂)."""
    scene = Scene(spin=0.0, camera=Camera(50.0, 0.45 * np.pi, 0.0), disk=Disk(6.0, 40.0), sky="black")
    res = render(scene, RenderSettings(width=128, height=64, device="cpu"))
    on = (res.aovs["fate"] == DISK) & (res.aovs["disk.r"] > 8.0)
    r = res.aovs["disk.r"][on].astype(np.float64)
    g = res.aovs["disk.g"][on].astype(np.float64)
    T = disk.disk_temperature(r, 0.0, scene.mass_msun, scene.mdot_msun_per_yr)
    T_peak = res.metadata["disk_peak_temperature_K"]
    assert T_peak == pytest.approx(disk.disk_temperature(9.5509, 0.0, scene.mass_msun, 0.1), rel=1e-6)
    y_ref = color.blackbody_xyz(g * T)[..., 1] / color.blackbody_xyz(T_peak)[..., 1]
    y = _luminance(res.beauty[..., :3][on].astype(np.float64))
    np.testing.assert_allclose(y, y_ref, rtol=2e-3)
    hi, lo = np.argmax(g), np.argmin(g)
    assert g[hi] > 1.1 and g[lo] < 0.8
    assert y[hi] / y[lo] == pytest.approx(y_ref[hi] / y_ref[lo], rel=4e-3)
    # chromaticity of a pixel = the Planckian locus at gT
    rgb = res.beauty[..., :3][on][hi].astype(np.float64)
    xyz = rgb @ np.linalg.inv(color.XYZ_TO_LINEAR_SRGB).T
    np.testing.assert_allclose(xyz[:2] / xyz.sum(), color.blackbody_chromaticity(g[hi] * T[hi]), atol=2e-4)


def test_exposure_and_thesis_log_intensity():
    cam = Camera(50.0, 0.45 * np.pi, 0.0)
    settings = RenderSettings(width=48, height=24, device="cpu")
    base = render(Scene(spin=0.0, camera=cam, disk=Disk(6.0, 40.0), sky="black"), settings)
    up = render(Scene(spin=0.0, camera=cam, disk=Disk(6.0, 40.0, exposure=2.0), sky="black"), settings)
    on = base.aovs["fate"] == DISK
    np.testing.assert_allclose(up.beauty[on, :3], 4.0 * base.beauty[on, :3], rtol=1e-5, atol=1e-30)
    absolute = render(Scene(spin=0.0, camera=cam, disk=Disk(6.0, 40.0, auto_exposure=False), sky="black"), settings)
    ratio = _luminance(absolute.beauty[on, :3]) / _luminance(base.beauty[on, :3])
    np.testing.assert_allclose(ratio, color.blackbody_xyz(base.metadata["disk_peak_temperature_K"])[1], rtol=1e-4)
    log = render(Scene(spin=0.0, camera=cam, disk=Disk(6.0, 40.0, intensity="thesis-log"), sky="black"), settings)
    T_obs = base.aovs["disk.T"][on].astype(np.float64)
    expect = color.thesis_log_attenuation(
        color.blackbody_xyz(T_obs)[..., 1], color.blackbody_xyz(base.metadata["disk_peak_temperature_K"])[1]
    )
    np.testing.assert_allclose(_luminance(log.beauty[on, :3]), expect, rtol=2e-3, atol=1e-6)


# --- lensing --------------------------------------------------------------------------------


def test_thesis_area_magnification_face_on():
    """[Z23] §4.1.5 area factor μ = Ω_pixel L²/(A cos ι), far away and face-on at a = 0, against
    the lens map written here: rays of impact parameter b = √q reach the disk at r(b), so
    μ = (b db)/(r dr cos ι) with cos ι = (b/r)√(1 − 2/r) (static observer at the hit), i.e.
    μ = (db/dr)/√(1 − 2/r) > 1; the default (coverage) keeps the conserved radiance B(gT)."""
    r_o = 1.0e4
    fov = math.degrees(2.0 * math.atan(45.0 / r_o))
    settings = RenderSettings(width=48, height=48, projection="pinhole", fov_deg=fov, device="cpu")
    cam = Camera(r_o, 1.0e-6, 0.0)
    plain = Scene(spin=0.0, camera=cam, disk=Disk(6.0, 40.0), sky="black")
    d, rgba, _ = _trace_and_shade(plain, settings)
    _, rgba_area, _ = _trace_and_shade(
        Scene(spin=0.0, camera=cam, disk=Disk(6.0, 40.0, lensing="thesis-area"), sky="black"), settings
    )
    on = (d["fate"] == DISK) & (d["hit"][:, 0] > 12.0) & (d["hit"][:, 0] < 35.0)
    mu = _luminance(rgba_area[on, :3]) / _luminance(rgba[on, :3])
    r, b = d["hit"][on, 0], np.sqrt(d["consts"][on, 1])
    db_dr = np.polyval(np.polyder(np.polyfit(r, b, 4)), r)
    np.testing.assert_allclose(mu, db_dr / np.sqrt(1.0 - 2.0 / r), rtol=0.03)
    assert np.median(mu) > 1.02


# --- transparency ---------------------------------------------------------------------------


def test_see_through_disk_blends_over_what_lies_behind():
    cam = Camera(50.0, 0.47 * np.pi, 0.0)
    settings = RenderSettings(width=96, height=48, device="cpu")
    sky = "grid"
    opaque = Scene(spin=0.7, camera=cam, disk=Disk(6.0, 30.0), sky=sky)
    half = Scene(spin=0.7, camera=cam, disk=Disk(6.0, 30.0, opacity=0.25), sky=sky)
    none = Scene(spin=0.7, camera=cam, disk=None, sky=sky)
    d_o, rgba_o, _ = _trace_and_shade(opaque, settings)
    d_h, rgba_h, _ = _trace_and_shade(half, settings)
    d_n, rgba_n, _ = _trace_and_shade(none, settings)
    for k in ("fate", "hit", "sky", "consts", "length", "final"):  # the first-hit outputs are unchanged
        np.testing.assert_array_equal(d_h[k], d_o[k])
    # behind the disk: the same geodesic as without a disk (it does not bend rays)
    once = (d_o["fate"] == DISK) & (d_h["behind_fate"] != DISK)
    assert once.sum() > 40 and np.any(d_h["behind_fate"] == DISK)  # also rays seeing the disk twice
    np.testing.assert_array_equal(d_h["behind_fate"][once], d_n["fate"][once])
    esc = once & (d_n["fate"] == ESCAPED)
    np.testing.assert_allclose(d_h["behind_sky"][esc], d_n["sky"][esc], atol=1e-6)
    np.testing.assert_allclose(rgba_h[once, :3], 0.25 * rgba_o[once, :3] + 0.75 * rgba_n[once, :3], rtol=1e-4, atol=1e-5)
    off = d_o["fate"] != DISK
    np.testing.assert_array_equal(rgba_h[off], rgba_o[off])


# --- textures -------------------------------------------------------------------------------


def _checker(n=512, k=64):
    i = np.arange(n)
    c = ((i[:, None] // (n // k) + i[None, :] // (n // k)) % 2).astype(np.float32)
    return np.repeat(c[..., None], 3, axis=2)


def test_texture_footprint_filter_reduces_aliasing():
    """[Z23] §4.2.4: the summed-area-table footprint average is closer to a 4×4 supersampled
    reference than point sampling (a 64×64-check texture, heavily minified at 64×32)."""
    tex = _checker()
    cam = Camera(50.0, 0.45 * np.pi, 0.0)

    def shot(filt, w, h):
        scene = Scene(spin=0.5, camera=cam, disk=Disk(6.0, 40.0, mode="texture", texture=tex, texture_filter=filt), sky="black")
        return render(scene, RenderSettings(width=w, height=h, projection="pinhole", fov_deg=70.0, device="cpu", precision="float32"))

    w, h, s = 64, 32, 4
    ref = shot("point", w * s, h * s)
    ref_img = ref.beauty[..., 0].reshape(h, s, w, s).mean(axis=(1, 3))
    cover = (ref.aovs["fate"] == DISK).reshape(h, s, w, s).all(axis=(1, 3))
    point = shot("point", w, h).beauty[..., 0]
    foot = shot("footprint", w, h).beauty[..., 0]
    e_point = np.sqrt(np.mean((point - ref_img)[cover] ** 2))
    e_foot = np.sqrt(np.mean((foot - ref_img)[cover] ** 2))
    assert cover.sum() > 300
    assert e_foot < 0.6 * e_point, (e_foot, e_point)


def test_grid_renderer_writes_the_same_disk_aovs():
    from kernels.grid import pixel_level
    from kernels.pipeline import render_grid

    scene = Scene(spin=0.9, camera=Camera(30.0, 0.47 * np.pi, 0.0), disk=Disk(None, 20.0))
    settings = RenderSettings(width=64, height=32, device="cpu")
    pix = render(scene, settings)
    P = pixel_level(32)
    grid = render_grid(scene, settings, P, P, sample_offset=0.5)  # lattice on pixel centres: the same rays
    on = (pix.aovs["fate"] == DISK) & (grid.aovs["fate"] == DISK)
    assert on.sum() > 40
    for k in ("disk.g", "disk.T"):
        np.testing.assert_allclose(grid.aovs[k][on], pix.aovs[k][on], rtol=1e-5)
    np.testing.assert_allclose(grid.beauty[on], pix.beauty[on], rtol=2e-3, atol=1e-4)


# --- validation and domains -----------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs,message",
    (
        ({"opacity": 1.5}, "opacity must lie in"),
        ({"redshift": "doppler"}, "disk redshift must be one of exact, thesis, none"),
        ({"temperature_model": "nt"}, "disk temperature_model must be one of"),
        ({"intensity": "log"}, "disk intensity must be one of"),
        ({"lensing": "area"}, "disk lensing must be one of"),
        ({"texture_filter": "sat"}, "disk texture_filter must be one of"),
        ({"exposure": float("nan")}, "disk exposure must be finite"),
        ({"plunging_temperature": -1.0}, "plunging_temperature must be positive"),
        ({"mode": "hot"}, "disk mode must be one of blackbody"),
        ({"r_in": 1.2}, "inside the horizon"),
        ({"r_in": 40.0}, "must be smaller than r_out"),
    ),
)
def test_disk_validation_messages(kwargs, message):
    with pytest.raises(ValidationError, match=message):
        validate(Scene(spin=0.5, disk=Disk(**kwargs)), RenderSettings())


def test_see_through_disk_renders_the_blend_with_both_methods():
    """Both methods render a see-through disk as the blend of [Z23] §4.2.5: where a ray meets the
    disk once, opacity × the opaque disk's image + (1 − opacity) × the image without the disk
    (the disk bends no ray). Per pixel: to 0.05/255 mean sRGB (measured 0.003/255, the disk's
    footprint filter); the grid frame, which interpolates each pixel from its block's corners, to
    4/255 (measured 2.0/255 at 64x32), where the opaque disk differs by 31/255 and more."""
    cam = Camera(50.0, 0.47 * np.pi, 0.0)
    settings = RenderSettings(width=64, height=32, projection="pinhole", fov_deg=60.0, device="cpu", precision="float32")
    scenes = {op: Scene(spin=0.7, camera=cam, disk=None if op is None else Disk(6.0, 30.0, opacity=op), sky="grid")
              for op in (1.0, 0.25, None)}  # fmt: skip
    d, _, _ = _trace_and_shade(scenes[0.25], settings)
    once = ((d["fate"] == DISK) & (d["behind_fate"] != DISK)).reshape(settings.height, settings.width)
    assert once.sum() > 300
    for method, within in (("pixel", 0.05), ("grid", 4.0)):
        img = {op: render(sc, replace(settings, method=method), aovs=()).beauty for op, sc in scenes.items()}
        want = 0.25 * img[1.0] + 0.75 * img[None]
        assert np.abs(_srgb8(img[0.25]) - _srgb8(want))[once].mean() <= within, method
        assert np.abs(_srgb8(img[0.25]) - _srgb8(img[1.0]))[once].mean() > 10.0, method  # the behind shows


def _srgb8(img):
    """8-bit sRGB levels of a linear image (0..255, float)."""
    from kernels.io import to_preview

    return to_preview(np.asarray(img, dtype=np.float64)).astype(np.float64)


def test_no_nan_below_the_thesis_formula_domain():
    scene = Scene(spin=0.999, camera=Camera(30.0, 0.45 * np.pi, 0.0), disk=Disk(None, 20.0, temperature_model="thesis"))
    res = render(scene, RenderSettings(width=48, height=24, device="cpu", precision="float32"))
    assert np.all(np.isfinite(res.beauty)) and np.all(np.isfinite(res.aovs["disk.T"]))
    inner = (res.aovs["fate"] == DISK) & (res.aovs["disk.r"] < 6.0)
    assert inner.sum() > 0 and np.all(res.aovs["disk.T"][inner] == 0.0)


@pytest.mark.parametrize(
    "argv",
    (
        ["--redshift", "doppler"],
        ["--disk-opacity", "half"],
        ["--disk-opacity", "2"],
        ["--disk-exposure", "x"],
        ["--temperature-model", "nt"],
    ),
)
def test_cli_rejects_bad_disk_options(argv, tmp_path, capsys):
    code = main(["render", "--width", "8", "--height", "4", "--device", "cpu", "--out", str(tmp_path / "x.png"), *argv])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and err.startswith("error:")


def test_cli_disk_options_reach_the_scene():
    from kernels.cli import build_scene, make_parser

    args = make_parser().parse_args(
        ["render", "--disk-mode", "blackbody", "--redshift", "thesis", "--temperature-model", "thesis", "--intensity", "thesis-log",
         "--disk-exposure", "-1.5", "--disk-opacity", "0.5", "--lensing", "thesis-area", "--plunging",
         "--texture-filter", "point", "--no-auto-exposure", "--mass", "10", "--mdot", "1e-8"]
    )  # fmt: skip
    s = build_scene(args)
    d = s.disk
    assert (d.mode, d.redshift, d.temperature_model, d.intensity) == ("blackbody", "thesis", "thesis", "thesis-log")
    assert (d.exposure, d.opacity, d.lensing, d.plunging, d.texture_filter, d.auto_exposure) == (
        -1.5, 0.5, "thesis-area", True, "point", False
    )  # fmt: skip
    assert (s.mass_msun, s.mdot_msun_per_yr) == (10.0, 1e-8)
