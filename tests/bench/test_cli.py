"""``python -m bench`` and ``python -m bench.tradeoff``: bad input exits 2 with one line and
writes nothing; a tiny benchmark run writes JSON that names its device, card and commit."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from bench import tradeoff
from bench.common import run_cli
from bench.pixel import SWEEP, make_parser, run_bench

ROOT = Path(__file__).resolve().parents[2]


def _bench(argv) -> int:
    return run_cli(make_parser(), run_bench, argv)


@pytest.mark.parametrize(("main", "args"), [(_bench, ["--repeat", "0"]), (_bench, ["--width", "-4"]), (tradeoff.main, ["--frames", "x"])])
def test_bench_and_tradeoff_refuse_empty_counts(tmp_path, capsys, main, args):
    out = tmp_path / "b.json"
    assert main([*args, "--device", "cpu", "--quick", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error: argument --") and args[0] in err[-1], err
    assert not out.exists()


def test_bad_device_in_a_real_process_has_no_traceback(tmp_path):
    out = tmp_path / "b.json"
    p = subprocess.run([sys.executable, "-m", "bench", "--device", "tpu:0", "--out", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert p.returncode == 2, p.stderr
    assert "Traceback" not in p.stderr and p.stderr.strip().splitlines()[-1].startswith("error:"), p.stderr
    assert not out.exists()


def test_a_tiny_benchmark_names_what_it_measured(tmp_path):
    out = tmp_path / "b.json"
    assert _bench(["--device", "cpu", "--width", "32", "--height", "16", "--repeat", "1", "--pixel-only", "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    assert report["device"] == "cpu" and report["card"] and report["warp"]
    assert report["commit"] and report["commit"] != "unknown"  # this is a git checkout
    rows = report["results"]
    assert [(r["scene"], r["precision"], r["tolerance"]) for r in rows] == [(s, p, t) for s in ("thesis", "thesis-nodisk") for p, t in SWEEP]
    for r in rows:
        assert r["trace_ms"] > 0.0 and r["render_wall_ms"] > 0.0 and r["accuracy_vs"] == {"precision": "float64", "tolerance": 1e-12}
        assert r["rays_per_s"] > 0 and r["mean_steps"] > 0
        assert 0.0 <= r["accuracy"]["fate_mismatch_fraction"] < 0.05
    tight = [r for r in rows if (r["precision"], r["tolerance"]) == ("float64", 1e-10)]
    assert all(r["accuracy"]["fate_mismatch_fraction"] == 0.0 for r in tight)  # 1e-10 against 1e-12: no pixel changes fate
    assert "grid" not in report
