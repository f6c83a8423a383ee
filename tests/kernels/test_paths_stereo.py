"""Stereo sequences on the adaptive grid (kernels/stereo.py: each eye an ordinary render of its own
camera, so the grid method serves it): the grid's eyes see the disparity of eyes built by hand and
traced per pixel, and a sequence's pairs rendered through one session are the eyes rendered alone."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from scipy.spatial.transform import Rotation

from kernels import Camera, Disk, RenderSettings, Scene, render
from kernels.paths.schedule import camera_path
from kernels.session import Session
from kernels.stereo import Stereo, eye_view, render_stereo

SCENE = Scene(spin=0.9, camera=Camera(50.0, 0.45 * math.pi, 0.0), disk=Disk(6.0, 40.0))
GRID = RenderSettings(width=64, height=32, projection="pinhole", fov_deg=30.0, device="cpu", precision="float32", method="grid")
IPD = 2.0  # M: a few pixels of disparity at 64 px
ROW = 14  # a row through the shadow, the disk's near side across it


def _varpi(r: float, theta: float, a: float) -> float:
    delta = r * r - 2.0 * r + a * a
    sigma2 = (r * r + a * a) ** 2 - a * a * delta * math.sin(theta) ** 2
    return math.sqrt(sigma2 / (r * r + a * a * math.cos(theta) ** 2)) * math.sin(theta)


def _hand_eye(sign: float, settings: RenderSettings) -> tuple[Scene, RenderSettings]:
    """A parallel eye built by hand (as tests/kernels/test_stereo.py builds it): φ moved by
    ±(IPD/2)/ϖ, the camera's axes turned back by the same angle about the hole's axis."""
    c = SCENE.camera
    dphi = sign * 0.5 * IPD / _varpi(c.r, c.theta, SCENE.spin)
    look = Rotation.from_rotvec(dphi * np.array([-math.cos(c.theta), 0.0, math.sin(c.theta)])).as_matrix()
    return replace(SCENE, camera=Camera(c.r, c.theta, c.phi + dphi)), replace(settings, look=tuple(look.ravel()))


def _edge_x(disk_r: np.ndarray, level: float = 8.0) -> float:
    row = disk_r[: disk_r.size // 2]
    i = int(np.nonzero((row[:-1] >= level) & (row[1:] < level) & (row[1:] > 0.0))[0][0])
    return i + 0.5 + (row[i] - level) / (row[i] - row[i + 1])


def test_grid_eyes_see_the_disparity_of_hand_built_eyes_traced_per_pixel():
    pair = render_stereo(SCENE, GRID, Stereo(ipd=IPD, convergence_mode="parallel"), "eyes")
    assert all(r.metadata["method"] == "grid" for r in pair.values())
    x = {eye: _edge_x(pair[eye].aovs["disk.r"][ROW]) for eye in pair}
    pixel = replace(GRID, method="pixel", precision="float64")
    ref = {eye: _edge_x(render(*_hand_eye(s, pixel)).aovs["disk.r"][ROW]) for eye, s in (("left", -1.0), ("right", 1.0))}
    # The grid interpolates the disk radius between pixel corners: its edge lies a little off the
    # per-pixel one (measured 0.092 px for the mono camera), and an eye's by the same offset.
    mono = _edge_x(render(SCENE, GRID).aovs["disk.r"][ROW]) - _edge_x(render(SCENE, pixel).aovs["disk.r"][ROW])
    assert abs(mono) < 0.15
    for eye in pair:
        assert abs((x[eye] - ref[eye]) - mono) < 0.02, (eye, x[eye], ref[eye], mono)
    # Measured: 4.797 px on the grid, 4.789 px per pixel.
    assert abs((x["left"] - x["right"]) - (ref["left"] - ref["right"])) < 0.02
    assert x["left"] - x["right"] > 1.0  # a disparity of pixels, not round-off


def test_a_stereo_sequence_through_one_session_is_its_eyes_rendered_alone():
    """Frames of a path as stereo pairs on the grid with one session (textures, buffers and each
    eye's grid kept between frames): every eye bitwise the render of its camera in a fresh session."""
    settings = replace(GRID, samples=4)
    rig = Stereo(ipd=IPD)
    session = Session()
    for cam in camera_path(Camera(50.0, 0.45 * math.pi, 0.0), Camera(46.0, 0.44 * math.pi, 0.2), 3):
        scene = replace(SCENE, camera=cam)
        pair = render_stereo(scene, settings, rig, "eyes", session=session, aovs=("fate",))
        for eye in ("left", "right"):
            alone = render(*eye_view(scene, settings, eye, rig), aovs=("fate",))
            assert np.array_equal(pair[eye].beauty, alone.beauty), (cam, eye)
            assert np.array_equal(pair[eye].aovs["fate"], alone.aovs["fate"])
        assert not np.array_equal(pair["left"].beauty, pair["right"].beauty)
