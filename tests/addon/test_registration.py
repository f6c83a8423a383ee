"""Registration, properties, manifest."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile

import bpy
import pytest

import kerr_addon
from kerr_addon import operators, panels, properties

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BLENDER_EXT = os.path.join(os.path.dirname(bpy.__file__), "..", "..", "addons_core", "bl_pkg", "cli", "blender_ext.py")


def _snapshot():
    h = bpy.app.handlers
    return {
        "types": sorted(n for n in dir(bpy.types) if n.startswith("KERR_") or n == "KerrSceneProperties"),
        "scene_kerr": hasattr(bpy.types.Scene, "kerr"),
        "ops": hasattr(bpy.ops.kerr, "bake_sky") and "kerr" in dir(bpy.ops) and bool(dir(bpy.ops.kerr)),
        "handlers": {n: len(getattr(h, n)) for n in ("render_init", "render_complete", "render_cancel",
                                                       "frame_change_post", "frame_change_pre", "render_pre")},
        "add_menu": len(bpy.types.VIEW3D_MT_add._dyn_ui_initialize()),
        "timers": [bpy.app.timers.is_registered(f) for f in (kerr_addon.preview._poll, kerr_addon.preview._retry)],
    }  # fmt: skip


def test_register_unregister_leaves_nothing_behind(fresh):
    before = _snapshot()
    kerr_addon.register()
    during = _snapshot()
    assert during["scene_kerr"] and "KERR_OT_bake_sky" in during["types"]
    assert during["handlers"]["frame_change_post"] == before["handlers"]["frame_change_post"] + 1
    assert during["add_menu"] == before["add_menu"] + 1
    kerr_addon.unregister()
    assert _snapshot() == before
    kerr_addon.register()  # and again: registration is repeatable
    kerr_addon.unregister()
    assert _snapshot() == before


def _rna_props(rna):
    return [p for p in rna.properties if p.identifier not in ("rna_type", "name")]


def test_every_property_has_a_description(addon):
    rnas = [properties.KerrSceneProperties.bl_rna]
    for cls in operators.CLASSES:
        op_rna = getattr(bpy.ops.kerr, cls.bl_idname.split(".")[1]).get_rna_type()
        assert op_rna.description.strip(), cls.__name__  # the operator's tooltip (docstring)
        rnas.append(op_rna)
    missing = [f"{r.identifier}.{p.identifier}" for r in rnas for p in _rna_props(r) if not p.description.strip()]
    assert missing == []
    assert bpy.types.Scene.bl_rna.properties["kerr"].description


def test_physical_properties_are_animatable_and_have_units(addon):
    props = properties.KerrSceneProperties.bl_rna.properties
    for name in ("spin", "mass_msun", "mdot_msun_per_yr", "disk_r_in", "disk_r_out", "disk_color", "units_per_m"):
        assert props[name].is_animatable, name
    for name in ("bake_width", "device", "bake_folder", "sky_image"):
        assert not props[name].is_animatable, name
    assert props["units_per_m"].unit == "LENGTH"
    assert props["disk_color"].subtype == "COLOR"
    assert props["spin"].soft_max < 1.0 <= props["spin"].hard_max  # |a| >= 1 is refused at bake, not clamped


def test_panels_in_world_tab_and_sidebar(addon):
    spaces = {(c.bl_space_type, getattr(c, "bl_context", None), getattr(c, "bl_category", None)) for c in panels.CLASSES}
    assert ("PROPERTIES", "world", None) in spaces
    assert ("VIEW_3D", None, "Kerr") in spaces
    for cls in panels.CLASSES:
        assert hasattr(bpy.types, cls.__name__)


def _run_blender_ext(*args):
    return subprocess.run([sys.executable, BLENDER_EXT, *args], capture_output=True, text=True, cwd=REPO)


def test_manifest_validates():
    out = _run_blender_ext("validate", REPO)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "Success" in out.stdout


def test_build_extension_for_this_platform(tmp_path):
    """Builds the installable zip for this machine (needs the warp-lang wheel: network or pip cache)."""
    if not os.environ.get("KERR_TEST_BUILD"):
        pytest.skip("set KERR_TEST_BUILD=1 to fetch the warp-lang wheel and build the extension zip")
    out = subprocess.run(
        [sys.executable, os.path.join(REPO, "tools", "build_extension.py"), "--platforms", "linux-x64", "--no-cuda",
         "--output-dir", str(tmp_path / "dist"), "--wheels-dir", os.environ.get("KERR_WHEELS_DIR", str(tmp_path))],
        capture_output=True, text=True, cwd=REPO,
    )  # fmt: skip
    if out.returncode == 3:
        pytest.skip("warp-lang wheels could not be fetched: " + out.stderr.strip().splitlines()[-1])
    assert out.returncode == 0, out.stdout + out.stderr
    zips = list((tmp_path / "dist").glob("*.zip"))
    assert len(zips) == 1 and "linux_x64" in zips[0].name
    check = _run_blender_ext("validate", str(zips[0]))
    assert check.returncode == 0, check.stdout + check.stderr
    with zipfile.ZipFile(zips[0]) as z:  # this platform's CPU kernels, compiled ahead of time
        assert any(n.endswith(".o") for n in z.namelist() if n.startswith("kernels/_aot/"))
