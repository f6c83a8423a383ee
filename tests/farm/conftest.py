"""Fixtures for the farm tests: a small saved shot on "shared storage" and the OpenJD runtime."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys

import pytest

bpy = pytest.importorskip("bpy")

import kerr_addon  # noqa: E402  (after bpy)
from kerr_addon import presets  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
STANDIN_BIN = os.path.join(REPO, "tests", "farm", "bin")
FRAMES = (1, 6)
BAKE_W, BAKE_H = 128, 64
RENDER_W, RENDER_H = 32, 16


def openjd_exe() -> str | None:
    """The ``openjd`` of this Python's environment (requirements-dev.txt installs openjd-cli)."""
    exe = os.path.join(os.path.dirname(sys.executable), "openjd")
    return exe if os.path.isfile(exe) else shutil.which("openjd")


@pytest.fixture
def addon():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    kerr_addon.register()
    yield bpy.context.scene
    kerr_addon.unregister()


def _no_stamps(render) -> None:
    """No date, time or render time in the output's metadata: two renders of a frame have the same bytes."""
    for name in dir(render):
        if name.startswith("use_stamp") and isinstance(getattr(render, name), bool):
            setattr(render, name, False)


@pytest.fixture
def shot(addon, tmp_path):
    """Frames 1-6 of a camera moving in r, θ and φ (a grid every 3 frames: keys 1, 4, 6), a 128x64
    full-sky bake on the CPU, a tiny Cycles render, saved as <shared>/shot.blend with a
    blend-relative bake folder and output."""
    scene = addon
    assert bpy.ops.kerr.add_black_hole() == {"FINISHED"}
    k = scene.kerr
    k.bake_width, k.bake_height, k.bake_mode, k.device = BAKE_W, BAKE_H, "FULL_SKY", "CPU"
    k.sequence_method, k.precision, k.sequence_frames_per_grid = "GRIDS", "FLOAT32", 3
    k.bake_folder = "//kerr_bake/"
    scene.frame_start, scene.frame_end = FRAMES
    for f, r, theta, phi in ((1, 50.0, 0.40, 0.0), (6, 40.0, 0.45, 0.4)):
        presets.place_scene_camera(scene, r, theta * math.pi, phi)
        scene.camera.keyframe_insert("location", frame=f)
        scene.camera.keyframe_insert("rotation_euler", frame=f)
    scene.render.engine = "CYCLES"
    scene.cycles.samples, scene.cycles.device, scene.cycles.use_denoising = 1, "CPU", False
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = RENDER_W, RENDER_H, 100
    scene.view_settings.view_transform = "Standard"
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.filepath = "//render/shot_"
    _no_stamps(scene.render)
    shared = tmp_path / "shared"
    shared.mkdir()
    assert bpy.ops.wm.save_as_mainfile(filepath=str(shared / "shot.blend")) == {"FINISHED"}
    return scene, shared


class OpenJD:
    """``openjd check`` / ``openjd run`` with the blender stand-in first on PATH; each run's
    stand-in processes log their arguments, traces and Warp launches to ``self.log``."""

    def __init__(self, exe: str, log: str):
        self.exe, self.log = exe, log

    def env(self, **extra) -> dict:
        return {**os.environ, "PATH": STANDIN_BIN + os.pathsep + os.environ.get("PATH", ""),
                "KERR_STANDIN_PYTHON": sys.executable, "KERR_STANDIN_LOG": self.log, **extra}  # fmt: skip

    def check(self, template) -> subprocess.CompletedProcess:
        return subprocess.run([self.exe, "check", str(template)], capture_output=True, text=True, timeout=120)

    def run(self, bundle, step: str, *args: str, **env) -> subprocess.CompletedProcess:
        cmd = [self.exe, "run", str(bundle / "template.yaml"), "--step", step, "-p", f"file://{bundle / 'parameters.yaml'}", *args]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=self.env(**env), cwd=str(bundle))
        assert done.returncode == 0, done.stdout[-6000:] + done.stderr[-3000:]
        return done

    def entries(self) -> list[dict]:
        with open(self.log) as f:
            return [json.loads(line) for line in f]


@pytest.fixture
def openjd(tmp_path):
    exe = openjd_exe()
    if exe is None:
        pytest.skip("openjd-cli is not installed (pip install -r requirements-dev.txt)")
    return OpenJD(exe, str(tmp_path / "standin.jsonl"))


def read_pixels(path):
    """Float pixels of an EXR (OpenImageIO, independent of Blender's loader)."""
    import numpy as np
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    try:
        spec = inp.spec()
        return np.asarray(inp.read_image(0, 0, 0, spec.nchannels, "float"))
    finally:
        inp.close()


@pytest.fixture
def pixels():
    return read_pixels
