"""The fault-and-soak suite (bench/soak.py, docs/RELIABILITY.md) at CI size on small bakes, one report.

About a minute on 2 cores: a 100-frame soak in one process (the reference for the rest), 3
SIGKILLs + resume of a 40-frame bake, a full tmpfs mid-sequence, two overlapping writers, and
the CUDA failure → CPU fallback (simulated: no GPU here). ``make soak`` runs the full sizes.
"""

from __future__ import annotations

import json

import pytest

from bench import soak

pytest.importorskip("bpy")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    work = tmp_path_factory.mktemp("soak")
    result = soak.run_suite("ci", str(work))
    (work / "report.json").write_text(json.dumps(result, indent=1))
    return result


def _case(report, name):
    case = dict(report["cases"][name])
    return case, json.dumps({k: v for k, v in case.items() if k != "rss_every_10"}, indent=1)


def test_soak_memory_and_time_per_frame_stay_flat(report):
    c, text = _case(report, "soak")
    assert c["exit"] == 0 and c["frames"] == 100, text
    assert c["growth_after_warmup_mib"] <= c["bound_mib"], text
    assert c["median_frame_s_late"] <= c["drift_bound"] * c["median_frame_s_early"] + 0.01, text


def test_kill_and_resume_gives_the_uninterrupted_frames(report):
    c, text = _case(report, "kill")
    assert c["kills"] == 3 and c["final_exit"] == 0, text
    assert not c["complete_frames_rebaked"] and not c["files_left_other_than_frames"], text
    assert c["files_checked"] == c["frames"] and not c["bad"], text


def test_full_disk_names_the_frame_keeps_the_rest_and_resumes(report):
    c, text = _case(report, "disk")
    if c.get("skipped"):
        pytest.skip(c["skipped"])
    assert c["first_exit"] == 3 and c["failed_frame"] == c["room_for_frames"] + 1, text
    assert f"frame {c['failed_frame']}: cannot write" in c["error"], text
    assert not c["other_files_after_failure"] and not c["bad_before"], text
    assert c["resume_exit"] == 0 and c["kept_frames_untouched"] and not c["bad"] and not c["missing"], text


def test_two_writers_on_one_folder(report):
    c, text = _case(report, "writers")
    assert c["exits"] == [0, 0] and not c["other_files"] and not c["missing"] and not c["bad"], text


def test_cuda_failure_falls_back_to_the_cpu_with_a_message(report):
    c, text = _case(report, "device")
    for name in ("oom_mid_bake", "cuda_unavailable"):
        assert c[name]["ok"], text
    assert "CUDA failed" in c["oom_mid_bake"]["first_message"], text
