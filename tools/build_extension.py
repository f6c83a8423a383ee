"""Build the Blender extension zips (one per platform) with the warp-lang wheels bundled.

    .venv/bin/python tools/build_extension.py [--platforms linux-x64 ...] [--output-dir dist]

1. ``pip download`` warp-lang==1.19.0 for each platform into ./wheels (not committed);
2. write the manifest's ``wheels`` list (the repository's manifest too, when building every platform);
3. stage the extension (manifest, ``__init__.py``, ``kerr_addon/``, ``kernels/``, the wheels) and run
   Blender's ``blender_ext.py build --split-platforms`` on it, then ``validate`` each zip.

Exit status 3 means the wheels could not be fetched (no network and no pip cache).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WARP = "warp-lang==1.19.0"
# Blender platform -> wheel platform tags pip may accept for it (newest glibc/macOS last).
PLATFORM_TAGS = {
    "linux-x64": ["manylinux2014_x86_64", "manylinux_2_28_x86_64"],
    "linux-arm64": ["manylinux2014_aarch64", "manylinux_2_28_aarch64", "manylinux_2_34_aarch64"],
    "windows-x64": ["win_amd64"],
    "macos-arm64": ["macosx_11_0_arm64", "macosx_12_0_arm64", "macosx_13_0_arm64", "macosx_14_0_arm64"],
}
STAGED = ("__init__.py", "kerr_addon", "kernels")
EXIT_NO_WHEELS = 3


def blender_ext() -> str:
    import bpy

    root = os.path.dirname(bpy.__file__)  # <site-packages>/bpy/<ver>/scripts/modules/bpy
    return os.path.normpath(os.path.join(root, "..", "..", "addons_core", "bl_pkg", "cli", "blender_ext.py"))


def fetch_wheel(platform: str, wheels_dir: str) -> str:
    """Download warp-lang's wheel for one Blender platform; returns its file name."""
    cmd = [sys.executable, "-m", "pip", "download", WARP, "--no-deps", "--only-binary=:all:", "--dest", wheels_dir,
           "--python-version", "3.11", "--implementation", "py", "--abi", "none", "--quiet"]  # fmt: skip
    for tag in PLATFORM_TAGS[platform]:
        cmd += ["--platform", tag]
    before = set(os.listdir(wheels_dir))
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"pip could not fetch {WARP} for {platform}: {done.stderr.strip().splitlines()[-1:]}")
    candidates = [f for f in os.listdir(wheels_dir) if f.startswith("warp_lang-1.19.0-") and f.endswith(".whl")
                  and any(f.endswith(f"-{tag}.whl") for tag in PLATFORM_TAGS[platform])]  # fmt: skip
    if not candidates:
        raise RuntimeError(f"no {WARP} wheel for {platform} (got {sorted(set(os.listdir(wheels_dir)) - before)})")
    return sorted(candidates)[-1]


def set_manifest_lists(text: str, wheels: list[str], platforms: list[str]) -> str:
    """Replace the top-level ``wheels`` and ``platforms`` arrays of the manifest's TOML text."""

    def array(key, values):
        items = "".join(f'  "{v}",\n' for v in values)
        return f"{key} = [\n{items}]"

    for key, values in (("wheels", wheels), ("platforms", platforms)):
        pattern = re.compile(rf"^{key}\s*=\s*\[[^\]]*\]", re.M)
        if pattern.search(text):
            text = pattern.sub(lambda _m: array(key, values), text, count=1)
        else:
            head, sep, tail = text.partition("\n[")  # before the first table
            text = f"{head.rstrip()}\n\n{array(key, values)}\n{sep}{tail}"
    return text


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--platforms", nargs="+", choices=sorted(PLATFORM_TAGS), default=sorted(PLATFORM_TAGS))
    ap.add_argument("--output-dir", default=os.path.join(REPO, "dist"))
    ap.add_argument("--wheels-dir", default=os.path.join(REPO, "wheels"))
    args = ap.parse_args(argv)
    os.makedirs(args.wheels_dir, exist_ok=True)
    try:
        wheels = {p: fetch_wheel(p, args.wheels_dir) for p in args.platforms}
    except RuntimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_NO_WHEELS
    wheel_paths = [f"./wheels/{wheels[p]}" for p in args.platforms]
    manifest_path = os.path.join(REPO, "blender_manifest.toml")
    with open(manifest_path, encoding="utf-8") as f:
        manifest = set_manifest_lists(f.read(), wheel_paths, list(args.platforms))
    if set(args.platforms) == set(PLATFORM_TAGS):  # the committed manifest lists every platform's wheel
        with open(manifest_path, "w", encoding="utf-8") as f:
            f.write(manifest)

    tool = blender_ext()
    os.makedirs(args.output_dir, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="kerr_ext_") as stage:
        for name in STAGED:
            src = os.path.join(REPO, name)
            if os.path.isdir(src):
                shutil.copytree(src, os.path.join(stage, name), ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
            else:
                shutil.copy2(src, stage)
        os.makedirs(os.path.join(stage, "wheels"))
        for w in wheels.values():
            src, dst = os.path.join(args.wheels_dir, w), os.path.join(stage, "wheels", w)
            try:
                os.link(src, dst)  # the wheels are ~150 MB each: avoid a copy where possible
            except OSError:
                shutil.copy2(src, dst)
        with open(os.path.join(stage, "blender_manifest.toml"), "w", encoding="utf-8") as f:
            f.write(manifest)
        before = set(os.listdir(args.output_dir))
        build = [sys.executable, tool, "build", "--source-dir", stage, "--output-dir", args.output_dir, "--split-platforms"]
        if subprocess.run(build).returncode != 0:
            return 1
    built = sorted(set(os.listdir(args.output_dir)) - before) or sorted(os.listdir(args.output_dir))
    for name in built:
        if name.endswith(".zip"):
            if subprocess.run([sys.executable, tool, "validate", os.path.join(args.output_dir, name)]).returncode != 0:
                return 1
            print(f"built {os.path.join(args.output_dir, name)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
