"""The content hash resolves what matters: spins that differ in the fourth digit, and a file
edited to the same size (found surviving in the mutation report, docs/MUTATION.md, B4 and B6)."""

from __future__ import annotations

import os
import time

import numpy as np

from kerr_addon import bridge


def _write(path, value):
    import OpenImageIO as oiio

    spec = oiio.ImageSpec(8, 4, 3, "float")
    spec.attribute("compression", "none")  # the size does not depend on the pixels
    out = oiio.ImageOutput.create(str(path))
    assert out is not None and out.open(str(path), spec), oiio.geterror()
    out.write_image(np.full((4, 8, 3), value, np.float32))
    out.close()


def _hash(scene):
    return bridge.bake_input(scene).content_hash()


def test_spins_close_to_extremal_bake_apart(hole_scene):
    """a = 0.999 and 0.9999 differ in the shadow's size by a few per cent: two bakes."""
    k = hole_scene.kerr
    k.spin = 0.999
    h = _hash(hole_scene)
    k.spin = 0.9999
    assert _hash(hole_scene) != h


def test_a_file_edited_to_the_same_size_changes_the_hash(hole_scene, tmp_path):
    path = tmp_path / "sky.exr"
    _write(path, 0.25)
    k = hole_scene.kerr
    k.sky_source = "IMAGE"
    k.sky_image = str(path)
    before = _hash(hole_scene)
    size = os.path.getsize(path)
    time.sleep(0.01)
    _write(path, 0.75)
    assert os.path.getsize(path) == size  # the same size, another content
    assert _hash(hole_scene) != before
