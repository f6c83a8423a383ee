"""Measurements live apart from the product: nothing in the engine or the add-on imports bench/,
the extension does not ship it, and bench/ reaches its own modules by import, not by sys.path."""

from __future__ import annotations

import ast
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_the_product_imports_no_measurement_code():
    product = [p for d in ("kernels", "kerr_addon") for p in (ROOT / d).rglob("*.py")]
    assert product
    offenders = [str(p.relative_to(ROOT)) for p in product if "bench" in _imports(p)]
    assert not offenders, offenders


def test_the_extension_leaves_bench_out():
    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text(encoding="utf-8"))
    assert "/bench/" in manifest["build"]["paths_exclude_pattern"]


def test_bench_patches_no_import_path():
    offenders = []
    for p in sorted((ROOT / "bench").rglob("*.py")):
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Attribute) and node.attr == "path" and isinstance(node.value, ast.Name) and node.value.id == "sys":
                offenders.append(f"{p.relative_to(ROOT)}:{node.lineno}")
    assert not offenders, offenders
