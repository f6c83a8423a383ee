"""Build the Blender extension zips (one per platform) with the warp-lang wheels bundled.

    .venv/bin/python tools/build_extension.py [--platforms linux-x64 ...] [--output-dir dist]

1. ``pip download`` warp-lang==1.19.0 for each platform into ./wheels (not committed);
2. write the manifest's ``wheels`` list (the repository's manifest too, when building every platform);
3. compile the kernels ahead of time (``python -m kernels.aot build`` in a fresh process with a
   scratch kernel cache): CPU code for this machine's platform, CUBIN for ``--cuda-arch`` and PTX
   for ``--ptx-arch`` (NVRTC inside Warp: no GPU needed, but slow on few cores; ``--no-cuda``
   skips it, ``--cuda-bundle DIR`` takes it from a bundle built elsewhere with
   ``python -m kernels.aot build --no-cpu``, ``--no-aot`` skips the bundle);
4. per platform, stage the extension (manifest, ``__init__.py``, ``kerr_addon/``, ``kernels/`` with
   that platform's part of the bundle in ``kernels/_aot/``, its wheel) and run Blender's
   ``blender_ext.py build --split-platforms`` on it, then ``validate`` the zip and print what the
   compiled kernels add to it.

A platform gets the CPU code only if it is the build machine's; CUDA code goes to every platform
Warp runs CUDA on (not macOS). Exit status 3 means the wheels could not be fetched (no network and
no pip cache).
"""

from __future__ import annotations

import argparse
import json
import os
import platform as host
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile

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
CUDA_PLATFORMS = ("linux-x64", "linux-arm64", "windows-x64")  # Warp has no CUDA on macOS
AOT_DIR = os.path.join("kernels", "_aot")  # kernels.aot.BUNDLE_DIR inside the extension


def child_env(cache: str) -> dict:
    """The environment of a child process: this checkout first on the path, its own kernel cache."""
    path = os.pathsep.join(filter(None, [REPO, os.environ.get("PYTHONPATH")]))
    return dict(os.environ, KERR_WARP_CACHE=cache, PYTHONPATH=path)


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


def host_platform() -> str | None:
    machine = {"x86_64": "x64", "amd64": "x64", "aarch64": "arm64", "arm64": "arm64"}.get(host.machine().lower())
    system = {"linux": "linux", "win32": "windows", "darwin": "macos"}.get(sys.platform)
    return f"{system}-{machine}" if machine and system else None


def build_bundle(out_dir: str, cuda_archs: list[int], ptx_archs: list[int], cuda: bool) -> dict:
    """Compile every kernel into ``out_dir`` (kernels.aot's bundle) in a fresh process."""
    cmd = [sys.executable, "-m", "kernels.aot", "build", "--out", out_dir]
    cmd += ["--cuda-arch", *map(str, cuda_archs), "--ptx-arch", *map(str, ptx_archs)] if cuda else ["--cuda-arch", "--ptx-arch"]
    with tempfile.TemporaryDirectory(prefix="kerr_cache_") as cache:  # an empty cache: compile everything
        env = child_env(cache)
        if subprocess.run(cmd, env=env, cwd=REPO).returncode != 0:
            raise RuntimeError("compiling the kernels ahead of time failed")
    with open(os.path.join(out_dir, "manifest.json"), encoding="utf-8") as f:
        return json.load(f)


def merge_cuda(bundle: str, manifest: dict, cuda_bundle: str, keep_cuda: bool = False) -> dict:
    """Add the CUDA part of a bundle built elsewhere (``python -m kernels.aot build --no-cpu`` on a
    machine with more cores) to ``bundle``; both must come from the same sources and Warp. With
    ``keep_cuda`` the CUDA code already in ``bundle`` stays (another group of architectures)."""
    with open(os.path.join(cuda_bundle, "manifest.json"), encoding="utf-8") as f:
        other = json.load(f)
    for key in ("format", "warp", "source", "cpu_compiler_flags"):
        if other.get(key) != manifest.get(key):
            raise RuntimeError(f"--cuda-bundle {cuda_bundle} differs in {key}: {other.get(key)} != {manifest.get(key)}")
    entries = {e["key"]: e for e in manifest["modules"] if keep_cuda and e["target"] == "cuda"}
    for e in other["modules"]:
        if e["target"] == "cuda":
            shutil.copytree(os.path.join(cuda_bundle, e["key"]), os.path.join(bundle, e["key"]), dirs_exist_ok=True)
            files = sorted(set(entries.get(e["key"], {}).get("files", [])) | set(e["files"]))
            entries[e["key"]] = dict(e, files=files)
    archs = {k: sorted(set(manifest[k] if keep_cuda else []) | set(other[k])) for k in ("cubin_archs", "ptx_archs")}
    merged = dict(manifest, **archs, modules=[e for e in manifest["modules"] if e["target"] != "cuda"] + list(entries.values()))
    with open(os.path.join(bundle, "manifest.json"), "w", encoding="utf-8") as f:
        json.dump(merged, f, indent=1)
    return merged


def platform_bundle(bundle: str, manifest: dict, platform: str, dest: str) -> int:
    """Copy the part of ``bundle`` that ``platform`` can use into ``dest``; returns the file count."""
    targets = {"cpu"} if platform == host_platform() else set()
    if platform in CUDA_PLATFORMS:
        targets.add("cuda")
    entries = [e for e in manifest["modules"] if e["target"] in targets]
    if not entries:
        return 0
    os.makedirs(dest)
    for e in entries:
        os.makedirs(os.path.join(dest, e["key"]), exist_ok=True)
        for name in e["files"]:
            shutil.copy2(os.path.join(bundle, e["key"], name), os.path.join(dest, e["key"], name))
    part = dict(manifest, modules=entries, platform=platform)
    if "cuda" not in targets:
        part.update(cubin_archs=[], ptx_archs=[])
    with open(os.path.join(dest, "manifest.json"), "w", encoding="utf-8") as f:
        json.dump(part, f, indent=1)
    return sum(len(e["files"]) for e in entries)


def aot_bytes(zip_path: str) -> tuple[int, int]:
    """(compressed, uncompressed) bytes of the compiled kernels inside an extension zip."""
    with zipfile.ZipFile(zip_path) as z:
        infos = [i for i in z.infolist() if "/_aot/" in f"/{i.filename}"]
    return sum(i.compress_size for i in infos), sum(i.file_size for i in infos)


def stage_and_build(tool: str, stage: str, manifest: str, wheel: str, output_dir: str) -> str | None:
    """Stage one platform's extension in ``stage`` (which may hold its ``kernels/_aot`` already)
    and build its zip; returns the zip's path (None if Blender's tool failed)."""
    os.makedirs(stage, exist_ok=True)
    for name in STAGED:
        src = os.path.join(REPO, name)
        if os.path.isdir(src):
            ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "_aot")  # a stale local bundle stays out
            shutil.copytree(src, os.path.join(stage, name), ignore=ignore, dirs_exist_ok=True)
        else:
            shutil.copy2(src, stage)
    os.makedirs(os.path.join(stage, "wheels"))
    dst = os.path.join(stage, "wheels", os.path.basename(wheel))
    try:
        os.link(wheel, dst)  # the wheels are ~150 MB each: avoid a copy where possible
    except OSError:
        shutil.copy2(wheel, dst)
    with open(os.path.join(stage, "blender_manifest.toml"), "w", encoding="utf-8") as f:
        f.write(manifest)
    before = set(os.listdir(output_dir))
    build = [sys.executable, tool, "build", "--source-dir", stage, "--output-dir", output_dir, "--split-platforms"]
    if subprocess.run(build).returncode != 0:
        return None
    built = [n for n in sorted(set(os.listdir(output_dir)) - before) if n.endswith(".zip")]
    if not built:  # rebuilt over an existing zip of the same name
        tag = re.sub(r"\W", "_", re.search(r'^platforms = \[\s*"([^"]+)"', manifest, re.M).group(1))
        built = [n for n in os.listdir(output_dir) if n.endswith(f"{tag}.zip")]
    return os.path.join(output_dir, built[0])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--platforms", nargs="+", choices=sorted(PLATFORM_TAGS), default=sorted(PLATFORM_TAGS))
    ap.add_argument("--output-dir", default=os.path.join(REPO, "dist"))
    ap.add_argument("--wheels-dir", default=os.path.join(REPO, "wheels"))
    ap.add_argument("--no-aot", action="store_true", help="ship no compiled kernels (compile on first use)")
    ap.add_argument("--no-cuda", action="store_true", help="compiled kernels for the CPU only")
    ap.add_argument("--cuda-arch", type=int, nargs="+", default=[75, 80, 86, 89, 90], help="CUBIN architectures")
    ap.add_argument("--ptx-arch", type=int, nargs="+", default=[90], help="PTX architectures (for newer GPUs)")
    ap.add_argument("--cuda-bundle", nargs="+", default=[],
                    help="CUDA code built elsewhere (kernels.aot build --no-cpu), one or more bundles: used, not rebuilt")  # fmt: skip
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
    with tempfile.TemporaryDirectory(prefix="kerr_ext_") as work:
        bundle, manifest_aot = os.path.join(work, "aot"), None
        if not args.no_aot:
            try:
                cuda = not (args.no_cuda or args.cuda_bundle)
                if cuda:
                    print(
                        f"compiling the CUDA kernels for sm_{', sm_'.join(map(str, args.cuda_arch))} and PTX "
                        f"{', '.join(map(str, args.ptx_arch))} with NVRTC (no GPU needed) on {os.cpu_count()} cores: every "
                        "module for one architecture took 4.3 min on 2 cores; EXTENSION_FLAGS=--no-cuda skips it, "
                        "--cuda-bundle DIR uses CUDA code built before (python -m kernels.aot build --no-cpu; docs/BENCHMARKS.md)",
                        flush=True,
                    )
                manifest_aot = build_bundle(bundle, args.cuda_arch, args.ptx_arch, cuda)
                for i, other in enumerate(args.cuda_bundle):  # e.g. one per group of architectures
                    manifest_aot = merge_cuda(bundle, manifest_aot, other, keep_cuda=i > 0)
            except RuntimeError as exc:
                print(f"error: {exc}", file=sys.stderr)
                return 1
        for platform in args.platforms:
            stage = os.path.join(work, platform)
            files = platform_bundle(bundle, manifest_aot, platform, os.path.join(stage, AOT_DIR)) if manifest_aot else 0
            print(f"{platform}: {files} compiled-kernel files")
            text = set_manifest_lists(manifest, [f"./wheels/{wheels[platform]}"], [platform])
            zip_path = stage_and_build(tool, stage, text, os.path.join(args.wheels_dir, wheels[platform]), args.output_dir)
            if zip_path is None:
                return 1
            if subprocess.run([sys.executable, tool, "validate", zip_path]).returncode != 0:
                return 1
            packed, raw = aot_bytes(zip_path)
            print(f"built {zip_path} ({os.path.getsize(zip_path) / 1e6:.1f} MB; compiled kernels "
                  f"{packed / 1e6:.2f} MB in the zip, {raw / 1e6:.2f} MB unpacked)")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
