"""Curated mutation testing of the engine's physics, colour, shading and grid rules, its sequences
(schedule, stored grids, plans, resume), quality tiers, precision rule, edge classes and viewport blend.

Each mutation is a small, plausible bug: (module file, function, exact source snippet, its
replacement, description, the test selection that should kill it). They are applied one at a
time to a temporary copy of the repository (``shutil.copytree`` into a temp dir; the working
tree is never touched), the selected tests run there with a timeout, and the outcome is

    killed     the selection failed (or timed out: reported as ``killed (timeout)``)
    survived   the selection passed with the bug in place
    not found  the function or the snippet is not where the list says (code moved: re-anchor
               the entry; the harness searches every ``kernels/*.py`` for the function first)
    error      pytest could not run the selection (collection/usage error) or the unmutated
               baseline of the selection already fails

Snippets are located inside the named function's source (``ast``), so the list survives code
moving between modules as long as function names and bodies stay; a snippet must occur exactly
once in the function. Warp recompiles each module a mutant touches (~20–60 s on CPU), so each
entry names a small selection.

Usage (from the repository root):

    python tools/mutate.py --check             # locate every snippet, run nothing
    python tools/mutate.py                     # run all, write docs/mutation.json + docs/MUTATION.md
    python tools/mutate.py --only G3,R1        # some mutants (report merged into the existing JSON)
    python tools/mutate.py --module grid       # one module
    make mutate

The report keeps, per mutant, the outcome, the seconds it took and the pytest tail; the markdown
table is regenerated from the JSON (kill rate per module; survivors with the reason written in
the entry's ``note`` when it is known to be equivalent or accepted).
"""

from __future__ import annotations

import argparse
import ast
import datetime as _dt
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
IGNORE = shutil.ignore_patterns(".git", ".venv", "out", "dist", "__pycache__", ".pytest_cache", "*.blend", "*.exr")

if __package__:  # python -m tools.mutate
    from .mutants import MUTATIONS, Mutation
else:  # python tools/mutate.py: this folder is the first entry of sys.path
    from mutants import MUTATIONS, Mutation

# ---------------------------------------------------------------------------------------------
# Locating snippets


def _function_segment(source: str, name: str):
    """(start, end) character offsets of function ``name`` in ``source`` (first match), else None;
    ``Class.method`` names a method of one class (where several classes define the name)."""
    if name == "<module>":
        return 0, len(source)
    tree = ast.parse(source)
    lines = source.splitlines(keepends=True)
    offsets = [0]
    for ln in lines:
        offsets.append(offsets[-1] + len(ln))
    scope = tree
    if "." in name:
        cls, name = name.split(".", 1)
        scope = next((n for n in ast.walk(tree) if isinstance(n, ast.ClassDef) and n.name == cls), None)
        if scope is None:
            return None
    for node in ast.walk(scope):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name == name:
            start = node.decorator_list[0].lineno if node.decorator_list else node.lineno
            return offsets[start - 1], offsets[node.end_lineno]
    return None


def locate(root: Path, m: Mutation):
    """(path relative to root, absolute offset of the snippet) or (None, reason)."""
    candidates = [m.file] + sorted(
        str(p.relative_to(root)) for top in ("kernels", "kerr_addon", "bench") for p in (root / top).rglob("*.py")
        if str(p.relative_to(root)) != m.file
    )  # fmt: skip
    reasons = []
    for rel in candidates:
        path = root / rel
        if not path.exists():
            continue
        src = path.read_text(encoding="utf-8")
        seg = _function_segment(src, m.function)
        if seg is None:
            continue
        body = src[seg[0] : seg[1]]
        count = body.count(m.snippet)
        if count == 1:
            return rel, seg[0] + body.index(m.snippet)
        reasons.append(f"{rel}:{m.function}: snippet found {count}×")
        if m.function == "<module>":
            continue
    if not reasons:
        return None, f"function {m.function!r} not found in kernels/"
    return None, "; ".join(reasons)


# ---------------------------------------------------------------------------------------------
# Running


@dataclass
class Outcome:
    id: str
    module: str
    function: str
    description: str
    tests: str
    status: str
    seconds: float = 0.0
    file: str = ""
    detail: str = ""
    note: str = ""
    extra: dict = field(default_factory=dict)


def run_selection(root: Path, tests: str, timeout: float, env: dict):
    """(returncode or None on timeout, seconds, tail of the output)."""
    cmd = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *tests.split()]
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True, timeout=timeout)
        rc, out = p.returncode, p.stdout + p.stderr
    except subprocess.TimeoutExpired as e:
        rc, out = None, (e.stdout or b"").decode() if isinstance(e.stdout, bytes) else (e.stdout or "")
    lines = [ln for ln in out.splitlines() if ln.strip() and not ln.startswith("Warp ")]
    return rc, time.perf_counter() - t0, "\n".join(lines[-6:])


def run(mutations, timeout, baseline=True, log=print):
    env = dict(os.environ)
    env.setdefault("PYTHONDONTWRITEBYTECODE", "1")
    results = []
    with tempfile.TemporaryDirectory(prefix="kerr-mutate-") as tmp:
        work = Path(tmp) / "repo"
        shutil.copytree(ROOT, work, ignore=IGNORE)
        baseline_ok = {}
        if baseline:
            for sel in sorted({m.tests for m in mutations}):
                rc, secs, tail = run_selection(work, sel, timeout, env)
                baseline_ok[sel] = rc == 0
                log(f"baseline {'ok' if rc == 0 else 'FAILS'} ({secs:.0f} s): {sel}")
        for m in mutations:
            rel, where = locate(work, m)
            out = Outcome(m.id, m.module, m.function, m.description, m.tests, "", note=m.note)
            if rel is None:
                out.status, out.detail = "not found", where
                results.append(out)
                log(f"{m.id:4s} not found   {where}")
                continue
            out.file = rel
            if baseline and not baseline_ok.get(m.tests, True):
                out.status, out.detail = "error", "unmutated baseline of the selection fails"
                results.append(out)
                continue
            path = work / rel
            original = path.read_text(encoding="utf-8")
            path.write_text(original[:where] + m.replacement + original[where + len(m.snippet) :], encoding="utf-8")
            try:
                rc, secs, tail = run_selection(work, m.tests, timeout, env)
            finally:
                path.write_text(original, encoding="utf-8")
            out.seconds = round(secs, 1)
            out.detail = tail
            if rc is None:
                out.status = "killed (timeout)"
            elif rc == 0:
                out.status = "survived"
            elif rc == 1:
                out.status = "killed"
            else:
                out.status = f"error (pytest exit {rc})"
            results.append(out)
            log(f"{m.id:4s} {out.status:16s} {secs:5.0f} s  {m.description}")
    return results


# ---------------------------------------------------------------------------------------------
# Reports


def write_reports(results, json_path: Path, md_path: Path):
    old = {}
    if json_path.exists():
        old = {r["id"]: r for r in json.loads(json_path.read_text()).get("mutants", [])}
    for r in results:
        old[r.id] = asdict(r)
    order = {m.id: i for i, m in enumerate(MUTATIONS)}
    notes = {m.id: m.note for m in MUTATIONS}
    modules = {m.id: m.module for m in MUTATIONS}
    for r in old.values():  # reasons (and module names) are maintained in MUTATIONS, also for mutants not rerun
        r["note"] = notes.get(r["id"], r.get("note", ""))
        r["module"] = modules.get(r["id"], r["module"])
    mutants = sorted(old.values(), key=lambda r: order.get(r["id"], 1 << 30))
    try:
        import warp

        warp_version = warp.config.version
    except Exception:  # noqa: BLE001  (report metadata only)
        warp_version = "unknown"
    report = {
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "host": platform.node(),
        "python": platform.python_version(),
        "warp": warp_version,
        "mutants": mutants,
    }
    if not results and json_path.exists():  # --report: keep the header of the run that made the data
        prev = json.loads(json_path.read_text())
        report.update({k: prev[k] for k in ("created", "host", "python", "warp") if k in prev})
    json_path.write_text(json.dumps(report, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    md_path.write_text(markdown(report), encoding="utf-8")


def _killed(status):
    return status.startswith("killed")


def markdown(report) -> str:
    mutants = report["mutants"]
    per = {}
    for r in mutants:
        per.setdefault(r["module"], []).append(r)
    out = [
        "# Mutation testing",
        "",
        "Generated by `make mutate` (`python tools/mutate.py`) from `docs/mutation.json`; do not edit",
        "the tables by hand (reasons for survivors live in the `note` of each entry in",
        "`tools/mutate.py`). Each mutant is a small plausible bug applied to a temporary copy of the",
        "repository; its test selection ran there (see the tool's docstring). Scope: kernels/ (metric,",
        "geodesic, disk, color, shading per-hit functions, grid refinement rule, frame interpolation,",
        "blends between grids and the shadow stretch, stereo eyes, edge anti-aliasing and its edge classes),",
        "sequences (the error-bound schedule, frames between grids, stored grids' keys, plans, frame headers",
        "and resume), quality tiers in the CLI and the add-on, the precision rule's bound, the viewport's",
        "blend between lattice nodes, what a bake is keyed on (kerr_addon/bridge.py, bake.py), and a",
        "benchmark that once timed the wrong renders (bench/grid.py). Entries X1–X8 are the bug classes of",
        "an audit whose unseen mutants the suite once let pass (52% caught); the others are this list's own.",
        "Re-anchor after a refactor with `python tools/mutate.py --check`.",
        "",
        f"Last run: {report['created']} on `{report['host']}`, Python {report['python']}, warp {report['warp']}.",
        "",
        "| module | mutants run | killed | survived | not run / not found / error | kill rate |",
        "|---|---|---|---|---|---|",
    ]
    for mod, rs in per.items():
        ran = [r for r in rs if _killed(r["status"]) or r["status"] == "survived"]
        k = sum(_killed(r["status"]) for r in ran)
        s = sum(r["status"] == "survived" for r in ran)
        rate = f"{100.0 * k / len(ran):.0f}%" if ran else "–"
        out.append(f"| {mod} | {len(ran)} | {k} | {s} | {len(rs) - len(ran)} | {rate} |")
    out += ["", "| id | module | function | mutation | tests | outcome | s |", "|---|---|---|---|---|---|---|"]
    for r in mutants:
        tests = r["tests"].replace("tests/kernels/", "")
        if len(tests) > 70:
            tests = tests[:67] + "…"
        out.append(
            f"| {r['id']} | {r['module']} | `{r['function']}` | {r['description'].replace('|', chr(92) + '|')} | {tests} | {r['status']} | {r['seconds']:.0f} |"
        )
    surv = [r for r in mutants if r["status"] == "survived"]
    out += ["", "## Survivors", ""]
    if not surv:
        out.append("None in the last run.")
    for r in surv:
        out.append(f"- **{r['id']}** ({r['module']}.{r['function']}: {r['description']}): {r['note'] or 'not yet explained.'}")
    other = [r for r in mutants if not (_killed(r["status"]) or r["status"] == "survived")]
    if other:
        out += ["", "## Not run, not found or errors", ""]
        for r in other:
            out.append(f"- **{r['id']}** {r['status']}: {r['detail'].splitlines()[-1] if r['detail'] else ''}")
    return "\n".join(out) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", help="comma-separated mutant ids")
    ap.add_argument("--module", help="only mutants of this module (metric, grid.key, paths.schedule, addon.bridge, ...: --list)")
    ap.add_argument("--check", action="store_true", help="locate every snippet in the working tree; run nothing")
    ap.add_argument("--list", action="store_true", help="list the mutants")
    ap.add_argument("--report", action="store_true", help="only regenerate the markdown from the JSON")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per test run (default 600)")
    ap.add_argument("--no-baseline", action="store_true", help="skip running each selection unmutated first")
    ap.add_argument("--json", default=str(ROOT / "docs" / "mutation.json"))
    ap.add_argument("--md", default=str(ROOT / "docs" / "MUTATION.md"))
    args = ap.parse_args(argv)

    ms = MUTATIONS
    if args.only:
        ids = set(args.only.split(","))
        ms = [m for m in ms if m.id in ids]
    if args.module:
        ms = [m for m in ms if m.module == args.module]
    if args.list:
        for m in ms:
            print(f"{m.id:4s} {m.file}:{m.function}: {m.description}  [{m.tests}]")
        return 0
    if args.report:
        write_reports([], Path(args.json), Path(args.md))
        return 0
    if args.check:
        bad = 0
        for m in ms:
            rel, where = locate(ROOT, m)
            if rel is None:
                bad += 1
                print(f"{m.id:4s} NOT FOUND  {where}")
            else:
                print(f"{m.id:4s} ok         {rel}:{m.function}" + ("" if rel == m.file else "  (moved)"))
        return 1 if bad else 0
    results = run(ms, args.timeout, baseline=not args.no_baseline)
    write_reports(results, Path(args.json), Path(args.md))
    k = sum(_killed(r.status) for r in results)
    s = sum(r.status == "survived" for r in results)
    print(f"{k} killed, {s} survived, {len(results) - k - s} other; report: {args.md}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
