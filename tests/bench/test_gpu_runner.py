"""bench/gpu/run.sh: its steps are the ones bench/gpu/README.md lists, each runs a bench module or
tool that exists, and away from the GPU machine (no ``$OUT``) it refuses with a usage line."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RUN = ROOT / "bench" / "gpu" / "run.sh"


def _steps_in_script() -> set[str]:
    body = RUN.read_text(encoding="utf-8").split('for s in "$@"; do', 1)[1]
    return set(re.findall(r"^    ([a-z][a-z-]*)\)", body, re.M))


def _steps_in_readme() -> set[str]:
    text = (ROOT / "bench" / "gpu" / "README.md").read_text(encoding="utf-8")
    return set(re.findall(r"^\| `([a-z-]+)` \|", text, re.M))


def test_the_readme_lists_the_scripts_steps():
    assert _steps_in_script() == _steps_in_readme() != set()


def test_every_module_a_step_runs_exists():
    text = RUN.read_text(encoding="utf-8")
    modules = set(re.findall(r"python3 -m (bench(?:\.[a-z_]+)?|kernels)\b", text))
    assert modules >= {"bench", "bench.tradeoff", "bench.extremes"}
    for m in modules:
        path = ROOT / m.replace(".", "/")
        assert path.with_suffix(".py").is_file() or (path / "__main__.py").is_file(), m
    for script in re.findall(r"python3 ((?:tools|tests)/[\w/]+\.py)", text):
        assert (ROOT / script).is_file(), script


@pytest.mark.skipif(shutil.which("bash") is None, reason="no bash")
def test_without_out_it_refuses_with_a_usage_line():
    env = {k: v for k, v in os.environ.items() if k != "OUT"}
    done = subprocess.run(["bash", str(RUN), "bench"], capture_output=True, text=True, env=env, timeout=30)
    assert done.returncode == 2 and done.stderr.startswith("usage: "), done.stderr
    assert subprocess.run(["bash", "-n", str(RUN)], timeout=30).returncode == 0
