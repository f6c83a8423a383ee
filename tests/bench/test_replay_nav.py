"""bench/replay_nav.py refuses bad arguments with one line and writes nothing."""

from __future__ import annotations

from bench import replay_nav


def test_replay_tool_refuses_bad_arguments(tmp_path, capsys):
    for argv in (["--width", "0"], ["--h-r", "-1"], ["--n-theta", "7"], ["--fps", "0"]):
        assert replay_nav.main([*argv, "--out", str(tmp_path / "r.json")]) == 2
        err = capsys.readouterr().err
        assert err.startswith("replay_nav: ") and err.count("\n") == 1
    assert not (tmp_path / "r.json").exists()
