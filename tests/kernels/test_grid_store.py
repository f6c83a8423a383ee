"""Symmetry and stored grids: a camera turned about the spin axis reuses its grid (φ∞ and the
disk's φ offset), and a grid saved and loaded makes the same frame."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from kernels import Camera, RenderSettings, preset, render
from kernels.grid import AdaptiveGrid, GridFrame, default_levels
from kernels.grid.store import GridFileError, load, save
from kernels.pipeline import resolve_render
from kernels.session import Session
from kernels.textures import SceneTextures
from kernels.tracer import Tracer

W, H = 128, 64


def _orbit(phi, mode="blackbody", opacity=1.0):
    sc = preset("thesis")
    sc.camera = Camera(30.0, 0.46 * math.pi, phi)
    sc.disk = replace(sc.disk, mode=mode, opacity=opacity)
    return sc


def _wrapped(a, b):
    return np.abs((a - b + math.pi) % (2.0 * math.pi) - math.pi)


@pytest.mark.parametrize("mode, opacity", [("blackbody", 1.0), ("grid", 1.0), ("grid", 0.6)])
def test_an_orbit_needs_one_grid(mode, opacity):
    """Frames at φ = 0.7 and 4.0 from the grid traced at φ = 0 equal fresh traces there: the same
    fates, φ∞ and the disk's φ to float64 rounding, the image to 1/255 at the few pixels where a
    refinement threshold flipped (the φ-dependent grid pattern shows the disk's φ is turned; seen
    through a see-through disk, so is the disk image behind it)."""
    settings = RenderSettings(width=W, height=H, device="cpu", precision="float64", method="grid")
    session = Session()
    first = render(_orbit(0.0, mode, opacity), settings, session=session)
    assert first.stats["grid_reused"] is False and first.stats["trace_ms"] > 0.0
    for phi in (0.7, 4.0):
        got = render(_orbit(phi, mode, opacity), settings, session=session)
        want = render(_orbit(phi, mode, opacity), settings)
        assert got.stats["grid_reused"] is True and got.stats["trace_ms"] == 0.0
        assert got.metadata["grid"]["phi_offset"] == phi
        fate = want.aovs["fate"]
        assert np.mean(got.aovs["fate"] != fate) < 0.002
        same = got.aovs["fate"] == fate
        esc = same & (fate == 0)
        on_disk = same & (fate == 2)
        assert esc.sum() > 1000 and on_disk.sum() > 300
        assert _wrapped(got.aovs["sky.phi"][esc], want.aovs["sky.phi"][esc]).max() < 1e-5
        assert _wrapped(got.aovs["disk.phi"][on_disk], want.aovs["disk.phi"][on_disk]).max() < 1e-5
        assert np.abs(got.aovs["disk.r"][on_disk] - want.aovs["disk.r"][on_disk]).max() < 1e-4
        diff = np.abs(got.beauty - want.beauty)[..., :3].max(axis=-1)
        assert np.mean(diff > 1.0 / 255.0) < 0.003, np.mean(diff > 1.0 / 255.0)


def test_moving_in_r_or_theta_traces_again():
    settings = RenderSettings(width=W, height=H, device="cpu", precision="float32", method="grid")
    session = Session()
    render(_orbit(0.0), settings, session=session)
    sc = _orbit(0.0)
    sc.camera.r = 31.0
    assert render(sc, settings, session=session).stats["grid_reused"] is False
    sc.camera.theta = 0.45 * math.pi
    assert render(sc, settings, session=session).stats["grid_reused"] is False
    sc.spin = 0.9
    assert render(sc, settings, session=session).stats["grid_reused"] is False
    sc.camera.phi = 1.0
    assert render(sc, settings, session=session).stats["grid_reused"] is True


def _grid_and_frame(scene, settings):
    res = resolve_render(scene, settings)
    lo, hi = default_levels(settings)
    grid = AdaptiveGrid(Tracer(res), settings, lo, hi)
    return grid, GridFrame(grid, SceneTextures(res))


def test_a_saved_grid_makes_the_same_frame(tmp_path):
    settings = RenderSettings(width=W, height=H, device="cpu", precision="float32", method="grid")
    grid, frame = _grid_and_frame(_orbit(0.3), settings)
    grid.build()
    frame.generate()
    path = str(tmp_path / "grids" / "g.npz")
    h = save(grid, path)
    again, frame2 = _grid_and_frame(_orbit(0.3), settings)
    assert not again.is_current
    load(path, again)
    assert again.is_current and again.built_hash == h and again.rays_per_level == grid.rays_per_level
    frame2.generate()
    assert np.array_equal(frame2.beauty(), frame.beauty())
    other, _ = _grid_and_frame(replace(_orbit(0.3), camera=Camera(31.0, 0.46 * math.pi, 0.3)), settings)
    with pytest.raises(GridFileError, match=r"another scene \(differs in camera.r, disk_bound\)"):
        load(path, other)
    (tmp_path / "bad.npz").write_bytes(b"not a grid")
    with pytest.raises(GridFileError, match="cannot read"):
        load(str(tmp_path / "bad.npz"), again)
    with np.load(path) as z:  # the right scene's key, but block states cut short
        parts = {k: z[k] for k in z.files}
    parts["block_state"] = parts["block_state"][:-1]
    np.savez(tmp_path / "short.npz", **parts)
    with pytest.raises(GridFileError, match="do not fit"):
        load(str(tmp_path / "short.npz"), again)
    frame2.generate()  # the grid loaded before is intact
    assert np.array_equal(frame2.beauty(), frame.beauty())


def _yaw(deg):
    """A rotation about the camera's up axis, row-major (fwd, right, up)."""
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)


@pytest.mark.parametrize("change", [{"look": _yaw(5.0)}, {"shift_x": 0.1}, {"sensor_fit": "vertical"}, {"margin": 4}])
def test_a_grid_of_another_camera_projection_is_refused(tmp_path, change):
    """Same scene and size, another orientation, shift, sensor fit or margin: other rays, so the
    stored grid must not serve (its key holds the whole projection)."""
    base = RenderSettings(width=48, height=32, device="cpu", precision="float32", method="grid", projection="pinhole", fov_deg=40.0)
    grid, _ = _grid_and_frame(_orbit(0.3), base)
    grid.build()
    path = str(tmp_path / "g.npz")
    save(grid, path)
    other, _ = _grid_and_frame(_orbit(0.3), replace(base, **change))
    with pytest.raises(GridFileError, match="another scene .*projection"):
        load(path, other)


def test_a_retargeted_grid_saves_what_a_fresh_one_saves(tmp_path):
    """A grid reused for another camera keeps, at points its new build did not trace, what the
    earlier build left; no frame reads them, and the stored file holds zeros there, so the same
    scene's grid is stored with the same bytes however it was made."""
    settings = RenderSettings(width=W, height=H, device="cpu", precision="float32", method="grid")
    far = replace(_orbit(0.3), camera=Camera(60.0, 0.40 * math.pi, 0.3))
    reused, _ = _grid_and_frame(far, settings)
    reused.build()
    fresh, _ = _grid_and_frame(_orbit(0.3), settings)
    fresh.build()
    reused.retarget(fresh.tracer).build()
    untraced = reused.point_level.numpy() < 0
    assert np.array_equal(untraced, fresh.point_level.numpy() < 0)
    left = reused.points.numpy()[untraced]
    assert np.any(left["steps"] != 0), "the far camera's build should have left records where this one traced none"
    save(reused, str(tmp_path / "reused.npz"))
    save(fresh, str(tmp_path / "fresh.npz"))
    with np.load(tmp_path / "reused.npz") as a, np.load(tmp_path / "fresh.npz") as b:
        for name in ("points", "point_level", "block_state"):
            assert a[name].tobytes() == b[name].tobytes(), name
    assert np.array_equal(reused.numpy()["sky"], fresh.numpy()["sky"])
