"""Fault-and-soak suite for sequence bakes (docs/RELIABILITY.md): soak, SIGKILL + resume, full disk, two
writers, CUDA failure → CPU. Every bake runs in its own child process (the pip ``bpy`` module,
background mode), as on a farm; the parent only starts, kills and checks, and writes a JSON report.

    python -m bench.soak --size full --out docs/soak.json      # make soak (on demand, minutes)
    python -m bench.soak --size ci                             # what tests/soak runs (small)

Every bake is the same scene: the default black hole, CPU, 64×32, spin keyed 0 → 0.99 over frames
1 … SPAN (so every frame differs and a frame's image does not depend on which range is baked).
The soak's folder is the reference the other cases are compared with: every file checked must
have the reference's header (``kerr:*``, which holds no time) and pixels, exactly.

Limits: the GPU path is not exercised here (no CUDA on the CI machine): the CUDA failure is
simulated in the child (the engine's render raises a CUDA out-of-memory error on its first call);
CUDA "unavailable" is real on a machine without CUDA.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SPAN = 1000  # spin keyed at frame 1 (0.0) and frame SPAN (0.99) in every bake
WIDTH, HEIGHT = 64, 32
FRAME_RE = re.compile(r"^kerr_sky_(\d{4})\.exr$")
SIZES = {  # per case: the CI run (~1 min on 2 cores) and the full one (make soak)
    "ci": dict(soak=100, warmup=20, soak_bound_mib=25.0, drift=2.0, kill_frames=40, kills=3,
               disk_frames=10, disk_fit=4, writers=(1, 24, 13, 36), device_frames=4),
    "full": dict(soak=1000, warmup=50, soak_bound_mib=50.0, drift=1.5, kill_frames=200, kills=10,
                 disk_frames=30, disk_fit=12, writers=(1, 120, 61, 180), device_frames=10),
}
CUDA_OOM = "Warp CUDA error 2: out of memory (cudaMalloc of 268435456 bytes on device 'cuda:0')"


# ---------------------------------------------------------------------------------------------
# The child: one bake of frames [start, end] in one process


def child(args) -> int:
    import bpy

    import kerr_addon
    from kerr_addon import bake, bridge

    bpy.ops.wm.read_factory_settings(use_empty=True)
    kerr_addon.register()
    scene = bpy.context.scene
    bpy.ops.kerr.add_black_hole()
    k = scene.kerr
    k.bake_mode = "FULL_SKY"  # sequences of full-sky bakes at Bake Width x Height (camera mode bakes stills only)
    k.bake_width, k.bake_height, k.device, k.bake_folder = args.width, args.height, args.device, args.folder
    scene.frame_start, scene.frame_end = args.start, args.end
    for frame, spin in ((1, 0.0), (SPAN, 0.99)):
        k.spin = spin
        scene.keyframe_insert("kerr.spin", frame=frame)
    if args.fault == "cuda-oom-first":
        from kerr_addon.engine import api

        engine = api()
        real, calls = engine.render, []

        def render(scene_, settings, *a, **kw):
            calls.append(settings.device)
            if len(calls) == 1:
                raise RuntimeError(CUDA_OOM)
            return real(scene_, settings, *a, **kw)

        engine.render = render
    trace = open(args.trace, "w") if args.trace else None
    t0 = time.perf_counter()

    def progress(fraction):
        if trace is not None:
            trace.write(json.dumps({"t": time.perf_counter() - t0, "rss_mib": rss_mib(), "fraction": fraction}) + "\n")
            trace.flush()
        return True

    try:
        jobs = bake.bake_sequence(scene, args.start, args.end, progress=progress)
    except bridge.expected_errors() as exc:
        print(f"SOAK-ERROR {bridge.describe_error(exc)}", file=sys.stderr, flush=True)
        return 3
    fell_back = [j for j in jobs if getattr(j, "fallback", None)]  # (absent in engines without the CUDA → CPU fallback)
    print(f"SOAK-DONE baked={sum(not j.skipped for j in jobs)} skipped={sum(j.skipped for j in jobs)} "
          f"fallbacks={len(fell_back)}", flush=True)
    return 0


def rss_mib() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


# ---------------------------------------------------------------------------------------------
# The parent: start, kill, check


def child_cmd(folder, start, end, trace=None, device="CPU", fault=None):
    cmd = [sys.executable, "-m", "bench.soak", "--child", "--folder", os.path.join(folder, ""),
           "--start", str(start), "--end", str(end), "--device", device, "--width", str(WIDTH), "--height", str(HEIGHT)]
    return cmd + (["--trace", trace] if trace else []) + (["--fault", fault] if fault else [])


class Child:
    """A child bake; its stdout and stderr collected line by line on threads."""

    def __init__(self, cmd, quiet=False):
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (REPO, os.environ.get("PYTHONPATH")) if p))
        out = subprocess.DEVNULL if quiet else subprocess.PIPE
        self.proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.PIPE, text=True, env=env, cwd=REPO)
        self.out, self.err = [], []
        self.done_frames = 0  # "100% in" lines: a frame's EXR is complete on disk
        self._threads = [threading.Thread(target=self._read, args=(s, b), daemon=True)
                         for s, b in ((self.proc.stdout, self.out), (self.proc.stderr, self.err)) if s is not None]
        for t in self._threads:
            t.start()

    def _read(self, stream, lines):
        for line in stream:
            lines.append(line)
            if "100% in" in line or "up to date, kept" in line:
                self.done_frames += 1

    def wait(self, timeout=600):
        rc = self.proc.wait(timeout)
        for t in self._threads:
            t.join(10)
        return rc

    def baked(self) -> list[int]:
        return [int(m.group(1)) for line in self.out if (m := re.search(r"Kerr: frame (\d+) \(\d+/\d+\): 100% in", line))]

    def log(self) -> str:
        return "".join(self.out[-20:] + self.err[-20:])


def run_child(cmd, timeout=600, quiet=False) -> Child:
    c = Child(cmd, quiet)
    c.wait(timeout)
    return c


def frame_files(folder):
    """(complete frames {frame: (inode, mtime_ns, size)}, other files: names)."""
    frames, other = {}, []
    for name in sorted(os.listdir(folder)) if os.path.isdir(folder) else []:
        m = FRAME_RE.match(name)
        if m:
            st = os.stat(os.path.join(folder, name))
            frames[int(m.group(1))] = (st.st_ino, st.st_mtime_ns, st.st_size)
        else:
            other.append(name)
    return frames, other


def read_frame(path):
    import numpy as np
    import OpenImageIO as oiio

    from kernels.io import read_exr_header

    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise OSError(f"unreadable EXR {path}: {oiio.geterror()}")
    try:
        pixels = inp.read_image(0, 0, 0, 4, "float")
        if pixels is None:
            raise OSError(f"truncated EXR {path}: {inp.geterror()}")
        pixels = np.asarray(pixels)
    finally:
        inp.close()
    return read_exr_header(path), pixels


def compare(folder, ref, frames) -> dict:
    """Every frame of ``frames`` in ``folder``: readable, header and pixels equal to ``ref``'s."""
    import numpy as np

    bad, missing = [], []
    for f in frames:
        name = f"kerr_sky_{f:04d}.exr"
        path = os.path.join(folder, name)
        if not os.path.exists(path):
            missing.append(f)
            continue
        try:
            h, p = read_frame(path)
        except OSError as exc:
            bad.append(f"{f}: {exc}")
            continue
        rh, rp = read_frame(os.path.join(ref, name))
        if h != rh:
            bad.append(f"{f}: header differs in {sorted(k for k in set(h) | set(rh) if h.get(k) != rh.get(k))}")
        elif p.shape != rp.shape or not np.array_equal(p, rp):
            bad.append(f"{f}: pixels differ")
    return {"checked": len(frames) - len(missing), "missing": missing, "bad": bad}


def soak(work, cfg) -> dict:
    ref = os.path.join(work, "reference")
    trace = os.path.join(work, "soak_trace.jsonl")
    t0 = time.perf_counter()
    # stdout to /dev/null, as a farm's log often is: the growth once seen here (a new malloc arena when the
    # next frame's worker thread starts before the last one has released its own) showed only when
    # printing cost nothing; with stdout on a pipe the same bake on main did not grow.
    c = run_child(child_cmd(ref, 1, cfg["soak"], trace=trace), timeout=3600, quiet=True)
    wall = time.perf_counter() - t0
    rows = [json.loads(line) for line in open(trace)] if os.path.exists(trace) else []
    n, w = len(rows), cfg["warmup"]
    out = {"frames": n, "exit": c.proc.returncode, "wall_s": round(wall, 1), "warmup_frames": w,
           "bound_mib": cfg["soak_bound_mib"], "drift_bound": cfg["drift"]}
    if c.proc.returncode != 0 or n < w + 8:
        out.update(ok=False, log=c.log())
        return out
    rss = [r["rss_mib"] for r in rows]
    dt = [rows[0]["t"]] + [b["t"] - a["t"] for a, b in zip(rows, rows[1:])]
    after = rss[w - 1:]
    growth = max(after) - after[0]
    q = max(4, (n - w) // 4)
    early, late = statistics.median(dt[w:w + q]), statistics.median(dt[-q:])
    slope = _slope(list(range(w, n + 1)), after)
    out.update(
        rss_first_mib=round(rss[0], 1), rss_at_warmup_mib=round(after[0], 1), rss_max_after_warmup_mib=round(max(after), 1),
        rss_end_mib=round(rss[-1], 1), growth_after_warmup_mib=round(growth, 2), slope_mib_per_frame=round(slope, 4),
        first_frame_s=round(dt[0], 2), median_frame_s_early=round(early, 4), median_frame_s_late=round(late, 4),
        drift=round(late / early, 3) if early > 0 else None,
        rss_every_10=[round(x, 1) for x in rss[::10]],
    )
    out["ok"] = growth <= cfg["soak_bound_mib"] and late <= cfg["drift"] * early + 0.01
    return out


def _slope(x, y):
    mx, my = statistics.fmean(x), statistics.fmean(y)
    den = sum((a - mx) ** 2 for a in x)
    return sum((a - mx) * (b - my) for a, b in zip(x, y)) / den if den else 0.0


def kill_resume(work, cfg, seed=17) -> dict:
    """Bake frames 1…K, SIGKILL at random moments, resume; then once more to the end."""
    rng = random.Random(seed)
    K, ref, folder = cfg["kill_frames"], os.path.join(work, "reference"), os.path.join(work, "killed")
    kills, rebaked_complete, partial_seen, runs = [], [], 0, 0
    while len(kills) < cfg["kills"]:
        before, _ = frame_files(folder)
        if len(before) >= K:
            break
        c = Child(child_cmd(folder, 1, K))
        left = cfg["kills"] - len(kills)  # spread the kills over what is left, so few land after the last frame
        target = rng.randint(0, max(0, (K - len(before)) // (left + 1)))  # frames this run completes before the kill
        pause = rng.uniform(0.0, 0.06)  # then a random moment inside the next frame (render, write, keying)
        while c.proc.poll() is None and c.done_frames < len(before) + target:
            time.sleep(0.005)
        time.sleep(pause)
        killed = c.proc.poll() is None
        if killed:
            c.proc.send_signal(signal.SIGKILL)
        c.wait()
        runs += 1
        after, other = frame_files(folder)
        rebaked_complete += [f for f, st in before.items() if after.get(f) != st]
        partial_seen += sum(".tmp" in name for name in other)
        if killed:
            kills.append({"after_frames": len(after), "new_frames": len(after) - len(before),
                          "temporaries_left": [n for n in other if ".tmp" in n]})
    before, _ = frame_files(folder)
    c = run_child(child_cmd(folder, 1, K))
    runs += 1
    after, other = frame_files(folder)
    rebaked_complete += [f for f, st in before.items() if after.get(f) != st]
    check = compare(folder, ref, range(1, K + 1))
    out = {"frames": K, "kills": len(kills), "runs": runs, "seed": seed, "final_exit": c.proc.returncode,
           "kill_points": kills, "temporaries_left_by_kills": partial_seen, "files_left_other_than_frames": other,
           "complete_frames_rebaked": sorted(set(rebaked_complete)), "files_checked": check["checked"],
           "missing": check["missing"], "bad": check["bad"]}
    out["ok"] = (c.proc.returncode == 0 and len(kills) == cfg["kills"] and not other and not rebaked_complete
                 and not check["missing"] and not check["bad"])
    if not out["ok"]:
        out["log"] = c.log()
    return out


def _mount_small(path, size_kib) -> str | None:
    """A small filesystem at ``path``: tmpfs with a size limit (root), else None."""
    os.makedirs(path, exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_kib}k", "tmpfs", path], capture_output=True, text=True)
    return f"tmpfs size={size_kib}k" if r.returncode == 0 else None


def disk_full(work, cfg) -> dict:
    """A bake folder on a small tmpfs that fills after ``disk_fit`` frames; then space comes back."""
    D, fit, ref = cfg["disk_frames"], cfg["disk_fit"], os.path.join(work, "reference")
    mnt = os.path.join(work, "small_fs")
    how = _mount_small(mnt, 2048)
    if how is None:
        return {"ok": None, "skipped": "cannot mount a tmpfs here (not root?)"}
    try:
        folder = os.path.join(mnt, "bake")
        os.makedirs(folder)
        frame_size = max(os.path.getsize(os.path.join(ref, f"kerr_sky_{f:04d}.exr")) for f in range(1, D + 1))
        page = 4096
        per_frame = -(-frame_size // page) * page
        st = os.statvfs(mnt)
        free = st.f_bavail * st.f_frsize
        filler = os.path.join(mnt, "filler")
        with open(filler, "wb") as fh:  # leave room for ``fit`` frames and half of the next one
            fh.write(b"\0" * max(0, free - fit * per_frame - per_frame // 2))
        c1 = run_child(child_cmd(folder, 1, D))
        error = next((line.strip() for line in c1.err if line.startswith("SOAK-ERROR")), "")
        m = re.search(r"frame (\d+)", error)
        failed_frame = int(m.group(1)) if m else None
        frames1, other1 = frame_files(folder)
        check1 = compare(folder, ref, sorted(frames1))
        os.remove(filler)  # space is back
        c2 = run_child(child_cmd(folder, 1, D))
        frames2, other2 = frame_files(folder)
        kept = all(frames2.get(f) == st for f, st in frames1.items())
        check2 = compare(folder, ref, range(1, D + 1))
        out = {"filesystem": how, "frames": D, "frame_bytes": frame_size, "room_for_frames": fit,
               "first_exit": c1.proc.returncode, "error": error[len("SOAK-ERROR "):], "failed_frame": failed_frame,
               "frames_written_before": sorted(frames1), "other_files_after_failure": other1,
               "intact_before": check1["checked"], "bad_before": check1["bad"],
               "resume_exit": c2.proc.returncode, "resume_baked": c2.baked(), "kept_frames_untouched": kept,
               "other_files_after_resume": other2, "files_checked": check1["checked"] + check2["checked"],
               "missing": check2["missing"], "bad": check2["bad"]}
        out["ok"] = (c1.proc.returncode == 3 and failed_frame == fit + 1 and sorted(frames1) == list(range(1, fit + 1))
                     and not other1 and not check1["bad"] and c2.proc.returncode == 0 and kept and not other2
                     and not check2["missing"] and not check2["bad"] and c2.baked() == list(range(fit + 1, D + 1)))
        if not out["ok"]:
            out["log"] = c1.log() + c2.log()
        return out
    finally:
        subprocess.run(["umount", mnt], capture_output=True)


def two_writers(work, cfg) -> dict:
    """Two processes bake overlapping ranges into one folder at the same time (a retried farm task)."""
    a0, a1, b0, b1 = cfg["writers"]
    ref, folder = os.path.join(work, "reference"), os.path.join(work, "writers")
    ca, cb = Child(child_cmd(folder, a0, a1)), Child(child_cmd(folder, b0, b1))
    ra, rb = ca.wait(), cb.wait()
    frames, other = frame_files(folder)
    every = range(min(a0, b0), max(a1, b1) + 1)
    check = compare(folder, ref, every)
    both = sorted(set(ca.baked()) & set(cb.baked()))
    out = {"ranges": [[a0, a1], [b0, b1]], "exits": [ra, rb], "baked": [len(ca.baked()), len(cb.baked())],
           "overlap": max(0, min(a1, b1) - max(a0, b0) + 1), "overlap_baked_by_both": len(both),
           "other_files": other, "files_checked": check["checked"], "missing": check["missing"], "bad": check["bad"]}
    out["ok"] = ra == 0 and rb == 0 and not other and not check["missing"] and not check["bad"]
    if not out["ok"]:
        out["log"] = ca.log() + cb.log()
    return out


def device_faults(work, cfg) -> dict:
    """CUDA out of memory on the first render (simulated) and CUDA not available (real here)."""
    D, ref = cfg["device_frames"], os.path.join(work, "reference")
    out = {"gpu_path_exercised": False, "tolerance_vs_gpu": "tests/kernels/test_device.py: fate differs in < 0.2 % "
           "of pixels, mean |Δbeauty| < 1e-3 (not measured here: no CUDA)"}
    for name, device, fault in (("oom_mid_bake", "AUTO", "cuda-oom-first"), ("cuda_unavailable", "CUDA", None)):
        folder = os.path.join(work, f"device_{name}")
        c = run_child(child_cmd(folder, 1, D, device=device, fault=fault))
        messages = [line.strip() for line in c.err if "baking on the CPU" in line]
        check = compare(folder, ref, range(1, D + 1))
        r = {"exit": c.proc.returncode, "messages": len(messages), "first_message": messages[0] if messages else None,
             "files_checked": check["checked"], "missing": check["missing"], "bad": check["bad"]}
        r["ok"] = c.proc.returncode == 0 and bool(messages) and not check["missing"] and not check["bad"]
        if not r["ok"]:
            r["log"] = c.log()
        out[name] = r
    out["ok"] = out["oom_mid_bake"]["ok"] and out["cuda_unavailable"]["ok"]
    return out


CASES = {"soak": soak, "kill": kill_resume, "disk": disk_full, "writers": two_writers, "device": device_faults}


def run_suite(size="ci", work=None, cases=tuple(CASES), keep=False) -> dict:
    cfg = SIZES[size]
    own = work is None
    work = work or tempfile.mkdtemp(prefix="kerr-soak-")
    report = {"size": size, "width": WIDTH, "height": HEIGHT, "span": SPAN, "host_cpus": os.cpu_count(),
              "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "cases": {}}
    t0 = time.perf_counter()
    try:
        for name in ("soak", *[c for c in cases if c != "soak"]):  # the soak bakes the reference
            t = time.perf_counter()
            report["cases"][name] = CASES[name](work, cfg)
            report["cases"][name]["case_wall_s"] = round(time.perf_counter() - t, 1)
            print(f"soak: {name}: {'ok' if report['cases'][name].get('ok') else report['cases'][name].get('ok')}"
                  f" in {report['cases'][name]['case_wall_s']} s", file=sys.stderr, flush=True)
    finally:
        if own and not keep:
            shutil.rmtree(work, ignore_errors=True)
    report["wall_s"] = round(time.perf_counter() - t0, 1)
    report["ok"] = all(c.get("ok") is not False for c in report["cases"].values())
    return report


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--folder"), ap.add_argument("--start", type=int), ap.add_argument("--end", type=int)
    ap.add_argument("--device", default="CPU"), ap.add_argument("--trace"), ap.add_argument("--fault")
    ap.add_argument("--width", type=int, default=WIDTH), ap.add_argument("--height", type=int, default=HEIGHT)
    ap.add_argument("--size", choices=sorted(SIZES), default="ci")
    ap.add_argument("--case", action="append", choices=sorted(CASES), help="run only these (default: all)")
    ap.add_argument("--work", help="work folder (kept); default: a temporary one, removed")
    ap.add_argument("--out", help="write the JSON report here")
    args = ap.parse_args(argv)
    if args.child:
        return child(args)
    report = run_suite(args.size, args.work, tuple(args.case or CASES))
    text = json.dumps(report, indent=1)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text + "\n")
    print(text)
    return 0 if report["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
