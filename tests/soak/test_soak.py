"""The fault-and-soak suite (bench/soak.py, docs/RELIABILITY.md) at CI size on small bakes.

About two minutes on 2 cores: a 100-frame soak in one process (the reference for the rest), 3
SIGKILLs + resume of a 40-frame bake, a full tmpfs mid-sequence, two overlapping writers, and
the CUDA failure → CPU fallback (simulated: no GPU here). ``make soak`` runs the full sizes.

The suite's own verdicts (its ``ok`` flags, its comparisons) are not what is asserted here: the
tests read the folders the bakes left and check them themselves. The soak's frames (the reference
of every other case) are checked against a render of the engine from each frame's own header
(the inputs its content hash covers); every other folder's frames against those, header and
pixels, with nothing else left in it; memory and frame times are re-derived from the soak's raw
per-frame trace. The full-disk case's folder lives on a tmpfs the suite unmounts: there the
assertions are on what the harness observed (exit codes, the error line, the frames listed
before and after), not on its verdicts.
"""

from __future__ import annotations

import json
import os
import statistics

import numpy as np
import pytest

from bench import soak

pytest.importorskip("bpy")

CFG = soak.SIZES["ci"]


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    work = tmp_path_factory.mktemp("soak")
    result = soak.run_suite("ci", str(work))
    (work / "report.json").write_text(json.dumps(result, indent=1))
    return result, work


def _case(report, name):
    case = dict(report["cases"][name])
    return case, json.dumps({k: v for k, v in case.items() if k != "rss_every_10"}, indent=1)


def _read(path):
    """(header, pixels) of an EXR, read here (OpenImageIO and the engine's header reader)."""
    import OpenImageIO as oiio

    from kernels.io import read_exr_header

    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, f"unreadable: {path}"
    try:
        pixels = inp.read_image(0, 0, 0, 4, "float")
        assert pixels is not None, f"truncated: {path}"
    finally:
        inp.close()
    return read_exr_header(str(path)), np.asarray(pixels)


def _listing(folder):
    """(frame numbers of the complete frames, every other name) in ``folder``."""
    frames, other = [], []
    for name in sorted(os.listdir(folder)):
        m = soak.FRAME_RE.match(name)
        (frames if m else other).append(int(m.group(1)) if m else name)
    return frames, other


def _same_as_reference(work, folder, frames):
    ref = work / "reference"
    got, other = _listing(work / folder)
    assert got == list(frames) and other == [], (folder, got, other)
    for f in frames:
        name = f"kerr_sky_{f:04d}.exr"
        (h, p), (rh, rp) = _read(work / folder / name), _read(ref / name)
        assert h == rh, (folder, f, sorted(k for k in set(h) | set(rh) if h.get(k) != rh.get(k)))
        assert np.array_equal(p, rp), (folder, f)


def test_the_soaks_frames_are_the_engines_render_of_their_inputs(suite):
    """Every frame of the soak's 100 is there and readable; frames 1, 50 and 100 are, bitwise (as
    half floats, the EXR's), the engine's render of the scene and settings their header records
    (kerr:bake_params, the camera unrounded), so the reference the other cases are compared with
    is itself right. Spin is keyed 0 → 0.99: the three frames differ."""
    from kernels import Camera, Disk, RenderSettings, Scene, render

    report, work = suite
    frames, other = _listing(work / "reference")
    assert frames == list(range(1, CFG["soak"] + 1)) and other == [], other
    images = []
    for f in (1, 50, 100):
        header, pixels = _read(work / "reference" / f"kerr_sky_{f:04d}.exr")
        p = header["bake_params"]
        disk = Disk(**{**p["disk"], "color": tuple(p["disk"]["color"])})
        scene = Scene(spin=p["spin"], camera=Camera(**header["camera"]), disk=disk, sky=p["sky"], mass_msun=p["mass_msun"],
                      mdot_msun_per_yr=p["mdot_msun_per_yr"])  # fmt: skip
        want = render(scene, RenderSettings(**p["settings"], device="cpu"), aovs=()).beauty
        assert np.array_equal(pixels, want.astype(np.float16).astype(np.float32)), f
        images.append(pixels)
    assert not np.array_equal(images[0], images[1]) and not np.array_equal(images[1], images[2])


def test_soak_memory_and_time_per_frame_stay_flat(suite):
    """From the soak's raw trace (RSS and time at the end of each frame): after the warm-up the
    resident memory grows by at most the bound, and the late frames take at most the drift bound
    times the early ones (+10 ms)."""
    report, work = suite
    c, text = _case(report, "soak")
    assert c["exit"] == 0, text
    rows = [json.loads(line) for line in (work / "soak_trace.jsonl").read_text().splitlines()]
    assert len(rows) == CFG["soak"], len(rows)
    w = CFG["warmup"]
    rss = [r["rss_mib"] for r in rows]
    t = [r["t"] for r in rows]
    dt = [b - a for a, b in zip(t, t[1:])]
    assert max(rss[w - 1 :]) - rss[w - 1] <= CFG["soak_bound_mib"], rss[w - 1 :: 10]
    q = max(4, (len(rows) - w) // 4)
    early, late = statistics.median(dt[w - 1 : w - 1 + q]), statistics.median(dt[-q:])
    assert late <= CFG["drift"] * early + 0.01, (early, late)


def test_kill_and_resume_gives_the_uninterrupted_frames(suite):
    """After 3 SIGKILLs at random moments and a resume: frames 1–40, each the soak's, nothing else
    left (no temporaries), and no frame complete before a kill written again."""
    report, work = suite
    c, text = _case(report, "kill")
    assert c["kills"] == 3 and c["final_exit"] == 0, text
    assert not c["complete_frames_rebaked"], text  # (inode, mtime, size) of each complete frame, before and after each run
    _same_as_reference(work, "killed", range(1, CFG["kill_frames"] + 1))


def test_full_disk_names_the_frame_keeps_the_rest_and_resumes(suite):
    report, work = suite
    c, text = _case(report, "disk")
    if c.get("skipped"):
        pytest.skip(c["skipped"])
    fit, frames = CFG["disk_fit"], CFG["disk_frames"]
    assert c["first_exit"] == 3 and c["failed_frame"] == fit + 1, text
    assert f"frame {fit + 1}: cannot write" in c["error"], text
    assert c["frames_written_before"] == list(range(1, fit + 1)) and not c["other_files_after_failure"], text
    assert c["resume_exit"] == 0 and c["resume_baked"] == list(range(fit + 1, frames + 1)), text
    assert c["kept_frames_untouched"] and not c["other_files_after_resume"] and not c["bad"] and not c["missing"], text


def test_two_writers_on_one_folder(suite):
    report, work = suite
    c, text = _case(report, "writers")
    assert c["exits"] == [0, 0] and c["overlap"] > 0, text
    a0, a1, b0, b1 = CFG["writers"]
    _same_as_reference(work, "writers", range(min(a0, b0), max(a1, b1) + 1))


def test_cuda_failure_falls_back_to_the_cpu_with_a_message(suite):
    report, work = suite
    c, text = _case(report, "device")
    for name in ("oom_mid_bake", "cuda_unavailable"):
        assert c[name]["exit"] == 0 and c[name]["messages"] > 0, text
        _same_as_reference(work, f"device_{name}", range(1, CFG["device_frames"] + 1))
    assert "CUDA failed" in c["oom_mid_bake"]["first_message"], text
