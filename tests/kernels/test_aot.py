"""kernels.aot: a bundle built from one package loads in another without compiling; every
engine kernel has its overloads before the first load (one compile per module), each
precision's in a module of its own (a render compiles its own precision only)."""

from __future__ import annotations

import importlib
import importlib.util
import json
import os
import sys

import numpy as np
import pytest
import warp as wp

from kernels import aot
from kernels.variant import PRECISIONS

TINY = '''
import warp as wp

@wp.kernel
def twice(a: wp.array(dtype=Any)):
    i = wp.tid()
    a[i] = a[i] * a.dtype(2.0)

for _t in (wp.float32, wp.float64):
    wp.overload(twice, {"a": wp.array(dtype=_t)})
'''.replace("dtype=Any", "dtype=typing.Any").replace("import warp as wp", "import typing\nimport warp as wp", 1)


def tiny_module(root, package: str, source: str = TINY):
    """A throwaway Warp module ``<package>.tiny`` written under ``root``."""
    (root / package).mkdir()
    (root / package / "__init__.py").write_text("")
    (root / package / "tiny.py").write_text(source)
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))
    py = importlib.import_module(f"{package}.tiny")
    return py, py.twice.module


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """An empty kernel cache for this test (Warp reads the setting at each load)."""
    wp.init()  # a first init would put the cache in a version subdirectory of the path
    path = tmp_path / "cache"
    path.mkdir()
    monkeypatch.setattr(wp.config, "kernel_cache_dir", str(path))
    return path


def test_engine_kernels_are_overloaded_at_import_one_module_per_precision():
    """Every generic kernel has its overloads before the first load (one compile per module), and
    a precision-generic kernel's two precisions are modules of their own, so that a render
    compiles only its own precision's code."""
    modules = aot.engine_modules()
    names = {aot.short_name(m) for m in modules}
    for base in ("tracer", "pixel", "grid.frame", "grid.refine", "grid.lattice", "paths.interpolate"):
        assert {f"{base}.{p}" for p in PRECISIONS} <= names, base
    generic = [k for m in modules for k in m.kernels.values() if k.is_generic]
    assert generic
    for kernel in generic:  # registered at import (variant.PrecisionKernel, wp.overload)
        assert kernel.overloads, kernel.key
    for p in PRECISIONS:
        other = [q for q in PRECISIONS if q != p]
        chosen = {aot.short_name(m) for m in aot.engine_modules(p)}
        assert chosen == {n for n in names if n.rpartition(".")[2] not in other}
        assert f"tracer.{p}" in chosen and "grid.lattice" in chosen


FLOAT32_RENDER = """
import json, kernels
from kernels import aot
kernels.render(kernels.preset("thesis"), kernels.RenderSettings(width=32, height=16, device="cpu", precision="float32", method="grid"))
print(json.dumps(sorted(aot.short_name(m) for m in aot.engine_modules() if m.execs)))
"""


def test_a_float32_render_loads_no_float64_code():
    import subprocess

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")])))
    done = subprocess.run([sys.executable, "-c", FLOAT32_RENDER], capture_output=True, text=True, env=env, cwd=root, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    loaded = json.loads(done.stdout.strip().splitlines()[-1])
    assert {"tracer.float32", "grid.frame.float32", "grid.lattice.float32"} <= set(loaded)
    assert [n for n in loaded if n.endswith(".float64")] == []


def test_bundle_from_another_package_loads_cached(tmp_path, cache):
    _, built = tiny_module(tmp_path, "kerr_aot_pkg_a")
    bundle = tmp_path / "bundle"
    manifest = aot.build(str(bundle), cpu=True, cubin_archs=(75,), ptx_archs=(75,), modules=[built],
                         package="kerr_aot_pkg_a")  # fmt: skip
    key = manifest["modules"][0]["key"]
    assert key.startswith("tiny_") and json.loads((bundle / "manifest.json").read_text())["warp"] == wp.__version__
    names = sorted(os.listdir(bundle / key)) + sorted(os.listdir(bundle / manifest["modules"][1]["key"]))
    assert any(n.endswith(".o") for n in names) and any(n.endswith(".sm75.cubin") for n in names)
    assert any(n.endswith(".sm75.ptx") for n in names)  # NVRTC inside Warp: no GPU needed

    py, installed = tiny_module(tmp_path, "kerr_aot_pkg_b")  # same source, another package name
    status = aot.install("cpu", str(bundle), modules=[installed], package="kerr_aot_pkg_b")
    assert status.shipped == [installed.name] and not status.needs_compile
    a = wp.array(np.array([1.0, 1.0 + 2.0**-30]), dtype=wp.float64, device="cpu")
    wp.launch(py.twice, dim=2, inputs=[a], device="cpu")
    assert a.numpy().tolist() == [2.0, 2.0 + 2.0**-29]
    (module_dir,) = [d for d in os.listdir(cache) if d.startswith("wp_kerr_aot_pkg_b.tiny_")]
    assert not any(n.endswith(".cpp") for n in os.listdir(cache / module_dir))  # loaded, not compiled


def test_edited_kernel_or_other_warp_falls_back_to_compiling(tmp_path, cache):
    _, built = tiny_module(tmp_path, "kerr_aot_pkg_c")
    bundle = tmp_path / "bundle"
    aot.build(str(bundle), cpu=True, cubin_archs=(), ptx_archs=(), modules=[built], package="kerr_aot_pkg_c")
    _, edited = tiny_module(tmp_path, "kerr_aot_pkg_d", TINY.replace("2.0", "3.0"))
    status = aot.install("cpu", str(bundle), modules=[edited], package="kerr_aot_pkg_d")
    assert status.to_compile == [edited.name] and "no shipped binary" in status.note
    assert "compiling kernels for this CPU, once" in status.message()

    manifest = json.loads((bundle / "manifest.json").read_text())
    (bundle / "manifest.json").write_text(json.dumps(dict(manifest, warp="0.0.0")))
    _, same = tiny_module(tmp_path, "kerr_aot_pkg_e")
    status = aot.install("cpu", str(bundle), modules=[same], package="kerr_aot_pkg_e")
    assert status.to_compile == [same.name] and "Warp 0.0.0" in status.note


def test_without_a_bundle_install_only_reports(tmp_path, cache):
    _, m = tiny_module(tmp_path, "kerr_aot_pkg_f")
    status = aot.install("cpu", str(tmp_path / "none"), modules=[m], package="kerr_aot_pkg_f")
    assert status.to_compile == [m.name] and status.note == "no compiled kernels shipped"


def test_the_compile_message_counts_what_a_render_of_one_precision_can_load():
    status = aot.KernelStatus("cpu", to_compile=["kernels.grid.lattice", "kernels.tracer.float32", "kernels.tracer.float64",
                                                 "kernels.grid.frame.float64"], note="no compiled kernels shipped")  # fmt: skip
    assert status.pending("float32") == ["kernels.grid.lattice", "kernels.tracer.float32"]
    assert status.message() == "Kerr: compiling kernels for this CPU, once: 4 modules (no compiled kernels shipped)"
    assert status.message("float32") == (
        "Kerr: compiling kernels for this CPU, once: up to 2 modules for a float32 render (no compiled kernels shipped)"
    )
    assert aot.KernelStatus("cuda:0", to_compile=["kernels.tracer.float64"]).message("float32") == "Kerr: kernels for this GPU ready"


def _fake_bundle(path, target, key, **manifest):
    (path / key).mkdir(parents=True)
    (path / key / f"{key}.meta").write_text("{}")
    entry = {"module": "tiny", "target": target, "block_dim": 1, "key": key, "kernels": 2, "files": [f"{key}.meta"]}
    base = {"format": aot.BUNDLE_FORMAT, "warp": wp.__version__, "source": "s", "cpu_compiler_flags": "",
            "cubin_archs": [], "ptx_archs": [], "modules": [entry]}  # fmt: skip
    (path / "manifest.json").write_text(json.dumps(base | manifest))
    return base | manifest


def test_cuda_bundle_update_recompiles_only_changed_modules(tmp_path, cache):
    """NVRTC needs no GPU: a CUDA bundle is built here; after an edit, ``update`` recompiles the
    edited module alone (same architectures) and a current bundle is left as it was."""
    from warp._src import context

    if 90 not in (getattr(context.runtime, "nvrtc_supported_archs", None) or ()):
        pytest.skip("this Warp has no NVRTC for sm_90")
    py, module = tiny_module(tmp_path, "upd_pkg")
    manifest = aot.build(str(tmp_path / "b"), cpu=False, cubin_archs=[90], ptx_archs=[], max_workers=1, modules=[module], package="upd_pkg")
    old_key = manifest["modules"][0]["key"]
    assert aot.update(str(tmp_path / "b"), 1, [module], "upd_pkg") == []
    edited = TINY.replace("a.dtype(2.0)", "a.dtype(3.0)")
    (tmp_path / "upd_pkg" / "tiny.py").write_text(edited)
    importlib.reload(py)
    assert aot.update(str(tmp_path / "b"), 1, [py.twice.module], "upd_pkg") == ["tiny"]
    entry = aot.read_manifest(str(tmp_path / "b"))["modules"][0]
    assert entry["key"] != old_key and entry["files"] and entry["files"][-1].endswith(".sm90.cubin")
    assert os.path.exists(tmp_path / "b" / entry["key"] / entry["files"][-1])
    assert not os.path.exists(tmp_path / "b" / old_key)
    assert aot.update(str(tmp_path / "b"), 1, [], "upd_pkg") == []  # the module left the engine
    assert aot.read_manifest(str(tmp_path / "b"))["modules"] == [] and not os.path.exists(tmp_path / "b" / entry["key"])


def test_cuda_bundle_built_elsewhere_merges_only_from_the_same_sources(tmp_path):
    from tools import build_extension
    here = _fake_bundle(tmp_path / "here", "cpu", "tiny_aaaaaaa")
    _fake_bundle(tmp_path / "gpu", "cuda", "tiny_bbbbbbb", cubin_archs=[90], ptx_archs=[90])
    merged = build_extension.merge_cuda(str(tmp_path / "here"), here, str(tmp_path / "gpu"))
    assert [e["target"] for e in merged["modules"]] == ["cpu", "cuda"] and merged["cubin_archs"] == [90]
    assert (tmp_path / "here" / "tiny_bbbbbbb" / "tiny_bbbbbbb.meta").exists()
    _fake_bundle(tmp_path / "stale", "cuda", "tiny_ccccccc", source="other")
    with pytest.raises(RuntimeError, match="differs in source"):
        build_extension.merge_cuda(str(tmp_path / "here"), here, str(tmp_path / "stale"))


@pytest.mark.parametrize(("arch", "expected"), [(89, ("shipped", 89, False)), (120, ("ptx", 90, True)), (87, None)])
def test_cuda_prefers_the_exact_cubin_then_older_ptx(tmp_path, monkeypatch, arch, expected):
    """No GPU here: a stand-in device and load_aot_module; the choice and the copies are real."""
    src, dest = tmp_path / "bundle" / "tiny_abc", tmp_path / "cache" / "wp_pkg.tiny_abc"
    src.mkdir(parents=True)
    for name in (".meta", ".sm86.cubin", ".sm89.cubin", ".sm90.ptx"):
        (src / f"tiny_abc{name}").write_text(name)
    loaded = []
    monkeypatch.setattr(wp, "load_aot_module", lambda m, d, arch, module_dir, use_ptx: loaded.append((arch, use_ptx)))
    device = type("FakeCuda", (), {"arch": arch, "is_cpu": False, "is_cuda": True})()
    manifest = {"cubin_archs": [86, 89], "ptx_archs": [90]}
    how = aot._load_cuda(None, device, str(src), "tiny_abc", str(dest), "wp_pkg.tiny_abc", manifest)
    if expected is None:
        assert how is None and not loaded
        return
    assert (how, *loaded[0]) == expected
    binary = dest / f"wp_pkg.tiny_abc.sm{expected[1]}.{'ptx' if expected[2] else 'cubin'}"
    assert binary.exists() and (dest / "wp_pkg.tiny_abc.meta").exists()
