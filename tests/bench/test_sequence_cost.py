"""bench/sequence_cost.py at CI size: every part runs on the CPU and writes what its readers take
(kernels/paths/choose.py reads the table), the table keeps other device classes and rows, and the
GPU runner's command lines parse."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

from bench import sequence_cost
from kernels.paths import choose
from kernels.scene import RenderSettings

ROOT = Path(__file__).resolve().parents[2]


def test_a_tiny_run_of_every_part_writes_the_table_choose_reads(tmp_path):
    table = tmp_path / "sequence.json"
    other = {"precision": "float32", "samples": 1, "width": 9, "height": 9}  # another size measured before: kept
    table.write_text(json.dumps({"classes": {"NVIDIA Test": {"card": "NVIDIA Test", "rows": []},
                                             "cpu": {"card": "old", "rows": [other]}}}))  # fmt: skip
    out = tmp_path / "run.json"
    argv = ["--device", "cpu", "--sizes", "32x16", "--precisions", "float32", "--samples", "1", "--frames", "4",
            "--frames-per-grid", "2", "--pan-frames", "2", "--stereo-frames", "1", "--out", str(out), "--table-out", str(table)]  # fmt: skip
    assert sequence_cost.main(argv) == 0
    report = json.loads(out.read_text())
    assert report["device_class"] == "cpu" and report["commit"]
    (cal,) = report["calibration"]
    assert len(cal["exact"]["frame_ms"]) == len(cal["bound"]["frame_ms"]) == 4
    assert cal["spaced"]["keys"] == [0, 2, 3] and cal["bound"]["error_vs_exact"]["mean_abs_255"] >= 0.0
    assert {r["kind"] for r in report["pans"]} == {"pan", "zoom"}
    for r in report["pans"]:
        assert r["grid_a_frame"]["error_vs_exact"]["mean_abs_255"] == 0.0  # a grid a frame: each its exact frame
        assert r["sphere"]["total_ms"] > 0 and r["sphere"]["node_theta"] == r["sphere"]["camera_theta"]
    assert [(r["method"], r["precision"]) for r in report["stereo"]] == [("grid", "float32"), ("grid", "float64"), ("pixel", "float64")]
    written = json.loads(table.read_text())
    assert "NVIDIA Test" in written["classes"]
    rows = written["classes"]["cpu"]["rows"]
    assert other in rows and len(rows) == 2
    new = next(r for r in rows if r["width"] == 32)
    assert new["commit"] == report["commit"] and new["interp_frame_ms"] == max(new["interp_bound_ms"], new["interp_spaced_ms"])
    st = RenderSettings(width=32, height=16, device="cpu", precision="float32", method="grid", samples=1)
    c = choose.choose_measured(st, 10, table=written)
    assert c.measured == new and str(new["width"]) in c.reason
    again = tmp_path / "again.json"  # the rows of a saved report, nothing measured
    assert sequence_cost.main(["--table-from", str(out), "--table-out", str(again), "--out", str(tmp_path / "x.json")]) == 0
    assert json.loads(again.read_text())["classes"]["cpu"]["rows"] == [new]


def test_the_gpu_runners_sequence_steps_parse():
    text = (ROOT / "bench" / "gpu" / "run.sh").read_text(encoding="utf-8").replace("\\\n", " ")
    lines = re.findall(r"python3 -m bench\.sequence_cost (.*?)(?: ;;|$)", text, re.M)
    assert len(lines) >= 4
    parser = sequence_cost.make_parser()
    for line in lines:
        argv = [a.replace("$D", "cuda:0").replace("$R", "/tmp/r") for a in shlex.split(line.replace('"', ""))]
        args = parser.parse_args(argv)
        assert args.device == "cuda:0" and args.out.startswith("/tmp/r/")
        assert set(args.parts.split(",")) <= {"calibrate", "pans", "stereo"}
