"""EXRs made twice from the same pixels are the same bytes (a farm reruns tasks and compares files)."""

from __future__ import annotations

import time

import numpy as np

from kernels import io


def test_an_exr_written_twice_is_the_same_bytes(tmp_path):
    rng = np.random.default_rng(3)
    beauty = rng.random((6, 10, 4), dtype=np.float32)
    aovs = {"fate": rng.integers(0, 3, (6, 10)).astype(np.float32)}
    paths = [tmp_path / "a.exr", tmp_path / "b.exr", tmp_path / "v.exr", tmp_path / "w.exr"]
    io.write_exr(str(paths[0]), beauty, aovs, {"hash": "x"})
    io.write_multiview_exr(str(paths[2]), {"left": (beauty, aovs), "right": (beauty[::-1].copy(), aovs)})
    time.sleep(1.1)  # OpenImageIO's own date stamp has one-second resolution
    io.write_exr(str(paths[1]), beauty, aovs, {"hash": "x"})
    io.write_multiview_exr(str(paths[3]), {"left": (beauty, aovs), "right": (beauty[::-1].copy(), aovs)})
    assert paths[0].read_bytes() == paths[1].read_bytes()
    assert paths[2].read_bytes() == paths[3].read_bytes()
