"""Background mode: progress lines on stdout, Ctrl-C cancels and keeps the sky."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import bpy

from kerr_addon import bake, jobs

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_background_bake_prints_progress_lines(hole_scene, monkeypatch, capfd):
    assert bpy.app.background
    monkeypatch.setattr(jobs, "PROGRESS_S", 0.0)  # a line per poll, however short the bake
    capfd.readouterr()
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    out = capfd.readouterr().out
    assert "Kerr: frame 1: baking 64x32 (grid, float64)" in out
    assert "Kerr: frame 1: 100% in " in out and " rays/s)" in out
    hole_scene.frame_start, hole_scene.frame_end = 1, 2
    assert bpy.ops.kerr.bake_animation() == {"FINISHED"}
    out = capfd.readouterr().out
    assert "Kerr: frame 1 (1/2): baking" in out and "Kerr: frame 2 (2/2): 100% in " in out


CHILD = textwrap.dedent(
    """
    import sys
    sys.path.insert(0, {repo!r})
    import bpy
    import kerr_addon
    from kerr_addon import bake
    bpy.ops.wm.read_factory_settings(use_empty=True)
    kerr_addon.register()
    scene = bpy.context.scene
    bpy.ops.kerr.add_black_hole()
    k = scene.kerr
    k.bake_mode = "FULL_SKY"  # new holes bake the camera; this test times the full sky
    k.bake_width, k.bake_height, k.device, k.bake_folder = 64, 32, "CPU", {folder!r}
    bpy.ops.kerr.bake_sky()
    print("FIRST", bake.baked_hash({path!r}), flush=True)
    k.spin, k.method, k.bake_width, k.bake_height = 0.5, "PIXEL", 1024, 512  # several seconds on a CPU
    print("RESULT", bpy.ops.kerr.bake_sky(), flush=True)
    print("AFTER", bake.baked_hash({path!r}), flush=True)
    kerr_addon.unregister()  # pip bpy 4.2.0 segfaults at exit while a property with a Python callback is registered
    """
)


def test_sigint_cancels_a_background_bake_and_keeps_the_previous_sky(tmp_path):
    folder = str(tmp_path / "bake") + "/"
    path = os.path.join(folder, bake.STILL_NAME)
    code = CHILD.format(repo=REPO, folder=folder, path=path)
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    try:
        for line in proc.stdout:
            lines.append(line)
            if "baking 1024x512" in line:
                time.sleep(0.5)
                sent = time.perf_counter()
                proc.send_signal(signal.SIGINT)
                break
        rest, _ = proc.communicate(timeout=120)
    finally:
        proc.kill()
    log = "".join(lines) + rest
    assert proc.returncode == 0, log
    assert "cancelled, the previous sky is kept" in log
    assert time.perf_counter() - sent < 30, log
    first = next(line.split()[1] for line in log.splitlines() if line.startswith("FIRST"))
    after = next(line.split()[1] for line in log.splitlines() if line.startswith("AFTER"))
    assert "RESULT {'CANCELLED'}" in log and after == first
