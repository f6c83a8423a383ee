"""The engine session: frames rendered with set-up kept on the device equal fresh renders, results
are the caller's own, textures follow their content, and sequences are written in the background."""

from __future__ import annotations

import glob
import json
import math
import os
from dataclasses import replace

import numpy as np
import pytest

from kernels import Camera, RenderSettings, preset, render
from kernels.cli import main
from kernels.io import ExrWriter, OutputError, read_exr_header
from kernels.session import Session

W, H = 64, 32


def _path(k):
    sc = preset("thesis")
    sc.camera = Camera(50.0 - 3.0 * k, (0.45 - 0.01 * k) * math.pi, 0.2 * k)
    return sc


@pytest.mark.parametrize("method", ["grid", "pixel"])
def test_session_frames_equal_fresh_renders(method):
    """Three frames of a moving camera through one session: every channel bitwise equal to a
    render without a session; the textures are built once and the grid's buffers reused."""
    settings = RenderSettings(width=W, height=H, device="cpu", precision="float32", method=method)
    session = Session()
    kept = []
    for k in range(3):
        got = render(_path(k), settings, session=session)
        want = render(_path(k), settings)
        assert np.array_equal(got.beauty, want.beauty), k
        assert got.aovs.keys() == want.aovs.keys()
        for name in want.aovs:
            assert np.array_equal(got.aovs[name], want.aovs[name]), (k, name)
        kept.append(got.beauty.copy())
        assert np.array_equal(kept[0], render(_path(0), settings, session=session, aovs=()).beauty) or k == 0
    assert session.textures.misses == 4  # sky, disk texture, temperature table, black-body table
    assert session.textures.hits >= 4 * 3
    assert session.frames >= 5


def test_results_are_the_callers_own():
    """On the CPU a device array's numpy() is a view: a session must not hand out its buffers."""
    settings = RenderSettings(width=W, height=H, device="cpu", precision="float32", method="grid")
    session = Session()
    first = render(_path(0), settings, session=session)
    before = first.beauty.copy(), first.aovs["fate"].copy()
    render(_path(2), settings, session=session)
    assert np.array_equal(first.beauty, before[0]) and np.array_equal(first.aovs["fate"], before[1])


@pytest.mark.parametrize("device", ["cpu", "cuda:0"])
def test_host_buffers_are_reused_only_once_let_go(device):
    """The pool a frame leaves the device by (page-locked on CUDA; the logic is the same on the
    CPU): a buffer whose array the caller still holds, even through a reshaped view, is never
    written again; once dropped it is reused; beyond the limit a fresh copy is made."""
    import warp as wp

    from kernels.results import HostBuffers

    if device != "cpu" and not wp.is_cuda_available():
        pytest.skip("no CUDA device")
    pool = HostBuffers(limit=2)
    src = wp.array(np.arange(8, dtype=np.float32), device=device)
    held = pool.copy(src).reshape(2, 4)
    src.fill_(7.0)
    second = pool.copy(src)
    assert pool.allocated == 2 and held.ravel().tolist() == list(range(8)) and second.tolist() == [7.0] * 8
    third = pool.copy(src)  # both buffers held: a copy of its own, outside the pool
    assert pool.allocated == 2 and not np.shares_memory(third, held) and not np.shares_memory(third, second)
    del second
    src.fill_(3.0)
    again = pool.copy(src)
    assert pool.allocated == 2 and again.tolist() == [3.0] * 8 and held.ravel().tolist() == list(range(8))
    del held, again
    pool.copy(src)
    assert pool.allocated == 2
    small = HostBuffers(limit=1, shapes=1)
    kept = small.copy(src)
    small.copy(wp.array(np.ones(3, dtype=np.float32), device=device))  # another shape: the first pool is dropped
    assert len(small._pools) == 1 and kept.tolist() == [3.0] * 8  # a dropped buffer lives on while held
    for n in (4, 5, 6):  # the device scratch of half conversions is bounded the same way
        small.half(wp.zeros(n, dtype=wp.vec4f, device=device))
    assert len(small._half) == 1


@pytest.mark.parametrize("method", ["grid", "pixel"])
def test_half_beauty_is_what_the_exr_stores(tmp_path, method):
    """A beauty converted to float16 on the device equals numpy's rounding of the float32 beauty
    bitwise, and an EXR written from it has the same bytes as one written from float32."""
    settings = RenderSettings(width=W, height=H, device="cpu", precision="float32", method=method)
    session = Session()
    full = render(_path(1), settings, session=session, aovs=())
    half = render(_path(1), settings, session=session, aovs=(), beauty_dtype="float16")
    assert half.beauty.dtype == np.float16 and half.beauty.shape == full.beauty.shape
    assert np.array_equal(half.beauty.view(np.uint16), full.beauty.astype(np.float16).view(np.uint16))
    from kernels.io import write_exr

    write_exr(str(tmp_path / "a.exr"), full.beauty, None, {"k": 1})
    write_exr(str(tmp_path / "b.exr"), half.beauty, None, {"k": 1})
    assert (tmp_path / "a.exr").read_bytes() == (tmp_path / "b.exr").read_bytes()
    with pytest.raises(ValueError, match="beauty_dtype"):
        render(_path(1), settings, session=session, beauty_dtype="float64")


def test_half_beauty_on_cuda_rounds_as_numpy():
    """The CUDA conversion to float16 rounds as numpy does (and so as the CPU's and OpenEXR's)."""
    import warp as wp

    if not wp.is_cuda_available():
        pytest.skip("no CUDA device")
    settings = RenderSettings(width=W, height=H, device="cuda:0", precision="float32", method="grid")
    session = Session()
    full = render(_path(1), settings, session=session, aovs=())
    half = render(_path(1), settings, session=session, aovs=(), beauty_dtype="float16")
    assert np.array_equal(half.beauty.view(np.uint16), full.beauty.astype(np.float16).view(np.uint16))


def test_aovs_only_when_asked_for():
    settings = RenderSettings(width=W, height=H, device="cpu", precision="float64")
    full = render(_path(1), settings)
    none = render(_path(1), settings, aovs=())
    some = render(_path(1), settings, aovs=["disk.T", "fate"])
    assert none.aovs == {} and list(some.aovs) == ["disk.T", "fate"]
    assert np.array_equal(none.beauty, full.beauty)
    for name in some.aovs:
        assert np.array_equal(some.aovs[name], full.aovs[name])


@pytest.mark.parametrize("method", ["grid", "pixel"])
def test_device_statistics_match_the_images(method):
    """Fate fractions and steps reduced on the device equal those counted here from the AOVs."""
    res = render(_path(1), RenderSettings(width=W, height=H, device="cpu", precision="float32", method=method))
    fate, steps = res.aovs["fate"], res.aovs["steps"].astype(np.float64)
    for k, name in enumerate(("escaped", "horizon", "disk", "unresolved")):
        assert res.stats[f"{name}_fraction"] == np.count_nonzero(fate == k) / fate.size, name
    assert res.stats["mean_steps"] == pytest.approx(steps.mean(), rel=1e-12)
    assert res.stats["max_steps"] == int(steps.max())
    assert res.stats["disk_fraction"] > 0.05 and res.stats["horizon_fraction"] > 0.0  # the counts are not trivial


def test_textures_follow_their_content(tmp_path):
    """A sky array or file that changes is loaded again; an unchanged one is not."""
    settings = RenderSettings(width=W, height=H, device="cpu", precision="float32", method="grid")
    session = Session()
    sky = np.full((16, 32, 3), 0.2, np.float32)
    a = render(replace(preset("close"), sky=sky), settings, session=session, aovs=())
    misses = session.textures.misses
    b = render(replace(preset("close"), sky=sky.copy()), settings, session=session, aovs=())
    assert session.textures.misses == misses and np.array_equal(a.beauty, b.beauty)
    c = render(replace(preset("close"), sky=sky * 2.0), settings, session=session, aovs=())
    assert session.textures.misses == misses + 1
    esc = c.beauty[..., 0] > 0
    assert esc.any() and np.allclose(c.beauty[esc, :3], 2.0 * a.beauty[esc, :3], rtol=1e-6)


def test_an_edited_sky_file_and_new_disk_radii_are_loaded_again(tmp_path):
    """A session's textures follow what made them: a sky file rewritten in place (same size, a
    later modification time) and a textured disk given other radii (its summed-area table is
    built over the disk's r range) render as a fresh session does."""
    from kernels.io import write_exr

    settings = RenderSettings(width=W, height=H, device="cpu", precision="float32", method="grid")
    path = str(tmp_path / "sky.exr")
    write_exr(path, np.full((16, 32, 4), 0.2, np.float32), {}, {})
    session = Session()
    render(replace(preset("close"), sky=path), settings, session=session, aovs=())
    st = os.stat(path)
    write_exr(path, np.full((16, 32, 4), 0.6, np.float32), {}, {})
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))  # an edit a second later
    assert os.stat(path).st_size == st.st_size
    again = render(replace(preset("close"), sky=path), settings, session=session, aovs=())
    assert np.array_equal(again.beauty, render(replace(preset("close"), sky=path), settings, aovs=()).beauty)

    texture = np.random.default_rng(5).uniform(0.0, 1.0, (32, 64, 3)).astype(np.float32)
    scene = preset("thesis")
    scene.disk = replace(scene.disk, mode="texture", texture=texture)
    render(scene, settings, session=session, aovs=())
    moved = replace(scene, disk=replace(scene.disk, r_in=9.0, r_out=30.0))
    assert np.array_equal(render(moved, settings, session=session, aovs=()).beauty, render(moved, settings, aovs=()).beauty)


@pytest.mark.parametrize("workers", [1, 3])
def test_exr_writer_writes_in_the_background_and_reports_failures(tmp_path, workers):
    img = np.random.default_rng(1).random((8, 16, 4)).astype(np.float32)
    with ExrWriter(depth=1, workers=workers) as w:
        for k in range(6):
            w.submit(str(tmp_path / f"f{k}.exr"), img * k, {"fate": img[..., 0]}, {"frame": k})
    assert w.written == 6
    for k in range(6):
        assert read_exr_header(str(tmp_path / f"f{k}.exr"))["frame"] == k
    blocker = tmp_path / "file"
    blocker.write_text("x")
    w = ExrWriter(workers=workers)
    w.submit(str(blocker / "a.exr"), img)  # a folder that cannot exist
    with pytest.raises(OSError):
        w.close()
    assert not glob.glob(str(tmp_path / "**" / "*.tmp*"), recursive=True)
    assert OutputError is not None


def test_cli_animate_writes_every_frame(tmp_path, capsys):
    out = tmp_path / "anim" / "frame_###.exr"
    report = tmp_path / "report.json"
    code = main([
        "animate", "--device", "cpu", "--precision", "float32", "--method", "grid", "--width", "64", "--height", "32",
        "--from", "50,0.45pi,0", "--to", "40,0.42pi,0.5", "--frames", "4", "--out", str(out), "--aov", "fate",
        "--report", str(report), "--writers", "3",
    ])  # fmt: skip
    assert code == 0
    files = sorted(os.listdir(tmp_path / "anim"))
    assert files == [f"frame_{k:03d}.exr" for k in range(4)]
    r = json.loads(report.read_text())
    assert r["frames"] == 4 and r["wrote"] and len(r["per_frame"]) == 4 and r["fps"] > 0 and r["writers"] == 3
    cams = [read_exr_header(str(tmp_path / "anim" / f))["camera"] for f in files]
    assert cams[0]["r"] == 50.0 and cams[-1]["r"] == 40.0 and cams[-1]["phi"] == 0.5
    assert cams[1]["r"] == pytest.approx(50.0 - 10.0 / 3.0)


def test_cli_animate_refuses_a_path_into_the_horizon(tmp_path, capsys):
    code = main(["animate", "--device", "cpu", "--width", "64", "--height", "32", "--from", "50,0.45pi,0",
                 "--to", "0.5,0.45pi,0", "--frames", "5", "--out", str(tmp_path / "f_##.exr")])  # fmt: skip
    assert code == 2
    assert "frame 4: camera r = 0.5 is at or inside the horizon" in capsys.readouterr().err
    assert not os.listdir(tmp_path)


def test_cli_animate_takes_one_grid_spacing(tmp_path, capsys):
    code = main(["animate", "--device", "cpu", "--width", "64", "--height", "32", "--method", "grid", "--frames", "3",
                 "--error-bound", "0.01", "--frames-per-grid", "2", "--out", str(tmp_path / "f_##.exr")])  # fmt: skip
    assert code == 2
    assert "not both" in capsys.readouterr().err
    assert not os.listdir(tmp_path)
    assert main(["animate", "--device", "cpu", "--width", "64", "--height", "32", "--aov", "fate"]) == 2  # no --out
    assert "add --out" in capsys.readouterr().err
    assert main(["animate", "--device", "cpu", "--width", "64", "--height", "32", "--writers", "2"]) == 2  # no --out
    assert "add --out" in capsys.readouterr().err


def test_cancel_during_frame_generation_is_honoured():
    """A cancel asked for once tracing is done stops the CPU frame between chunks."""
    from kernels import RenderCancelled

    settings = RenderSettings(width=512, height=256, device="cpu", precision="float32", method="grid")
    calls = []

    def progress(fraction):
        calls.append(fraction)
        return fraction < 1.0 or calls.count(1.0) < 2  # the trace's own 1.0, then the first frame chunk

    with pytest.raises(RenderCancelled):
        render(_path(0), settings, progress)
    assert calls.count(1.0) == 2


def test_cli_animate_follows_a_path_file(tmp_path, capsys):
    """--path: one camera (and optionally spin) per frame; a bad entry names its frame."""
    path = tmp_path / "path.json"
    path.write_text(json.dumps([
        {"camera": [50.0, 1.4, 0.0]}, {"camera": [45.0, 1.38, 0.2], "spin": 0.9}, {"camera": [40.0, 1.36, 0.4]},
    ]))  # fmt: skip
    out = tmp_path / "p" / "f_##.exr"
    assert main(["animate", "--device", "cpu", "--precision", "float32", "--width", "64", "--height", "32",
                 "--path", str(path), "--out", str(out)]) == 0  # fmt: skip
    headers = [read_exr_header(str(tmp_path / "p" / f"f_{k:02d}.exr")) for k in range(3)]
    assert [h["camera"]["r"] for h in headers] == [50.0, 45.0, 40.0]
    assert [h["spin"] for h in headers] == [0.999, 0.9, 0.999]
    path.write_text(json.dumps([{"camera": [50.0, 1.4, 0.0]}, {"camera": [45.0, 1.38]}]))
    assert main(["animate", "--device", "cpu", "--width", "64", "--height", "32", "--path", str(path)]) == 2
    assert "frame 1 needs" in capsys.readouterr().err
