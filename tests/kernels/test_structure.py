"""The engine's shape: per-precision structs keep float64, enums are the one source of option values,
variants fall back in order, kernels take few parameters and no module imports in a circle."""

from __future__ import annotations

import ast
import math
import pathlib

import numpy as np
import pytest
import warp as wp

from kernels import Camera, Disk, Scene
from kernels import enums, geodesic, scene
from kernels.grid import refine
from kernels.resolved import resolve
from kernels.shading import BLACKBODY, F_POINT, I_THESIS_LOG, L_THESIS_AREA, R_NONE
from kernels.tracer import RayRecord, TraceParams, Tracer
from kernels.variant import VariantError, resolve_variant, select_variant

KERNELS = pathlib.Path(__file__).resolve().parents[2] / "kernels"
EXACT64 = 1.0 + 2.0**-30  # exact in float64, rounds to 1 in float32


@wp.kernel
def _params_out(p: TraceParams["float64"], out: wp.array(dtype=wp.float64)):
    out[0] = p.a - wp.float64(1.0)
    out[1] = p.r_cam - wp.float64(50.0)


@wp.kernel
def _record_roundtrip(rays: wp.array(dtype=RayRecord["float64"]), tiny: wp.float64, out: wp.array(dtype=wp.float64)):
    r = rays[0]
    r.length = r.length + tiny
    rays[0] = r
    out[0] = rays[0].length - wp.float64(1.0)


def test_float64_survives_the_structs():
    """A value exact in float64 but not in float32 reaches the kernel unrounded through the
    ``TraceParams`` of a float64 tracer, and a ``RayRecord`` field keeps it."""
    sc = Scene(spin=0.5, camera=Camera(50.0 * EXACT64, 0.45 * math.pi, 0.0), disk=None)
    tracer = Tracer(resolve(sc, resolve_variant("cpu", "float64"), 1e-8))
    tracer.params.a = wp.float64(EXACT64)  # spin 1 + 2⁻³⁰ is no scene, but a faithful probe of the field
    out = wp.zeros(2, dtype=wp.float64, device="cpu")
    wp.launch(_params_out, dim=1, inputs=[tracer.params], outputs=[out], device="cpu")
    assert out.numpy()[0] == 2.0**-30
    assert out.numpy()[1] == 50.0 * 2.0**-30
    rec = wp.zeros(1, dtype=RayRecord["float64"], device="cpu").numpy()
    rec["length"][0] = 1.0
    rays = wp.array(rec, dtype=RayRecord["float64"], device="cpu")
    wp.launch(_record_roundtrip, dim=1, inputs=[rays, wp.float64(2.0**-30)], outputs=[out], device="cpu")
    assert out.numpy()[0] == 2.0**-30


def test_float32_structs_are_float32():
    """The float32 variant's structs hold float32: the same probe rounds away."""
    sc = Scene(spin=0.5, camera=Camera(50.0, 0.45 * math.pi, 0.0), disk=None)
    tracer = Tracer(resolve(sc, resolve_variant("cpu", "float32"), 1e-5))
    assert tracer.params.a == np.float32(0.5)
    assert RayRecord["float32"].vars["length"].type is wp.float32
    assert RayRecord["float64"].vars["length"].type is wp.float64


def test_warp_constants_come_from_the_enums():
    assert (geodesic.ESCAPED, geodesic.HORIZON, geodesic.DISK, geodesic.UNRESOLVED) == tuple(int(f) for f in enums.Fate)
    assert (refine.ABSENT, refine.LEAF, refine.REFINED, refine.REFINED_DISK_EDGE) == (-1, 0, 1, 2)
    assert BLACKBODY == enums.DiskMode.BLACKBODY and R_NONE == enums.Redshift.NONE
    assert I_THESIS_LOG == enums.Intensity.THESIS_LOG and L_THESIS_AREA == enums.Lensing.THESIS_AREA
    assert F_POINT == enums.TextureFilter.POINT
    # The users' names are the enums' labels (scene tuples, CLI choices, validation messages).
    assert set(scene.DISK_MODES) == {"blackbody", "flat", "grid", "texture"}
    assert scene.REDSHIFT_MODELS == ("exact", "thesis", "none")
    assert scene.TEMPERATURE_MODELS == ("page-thorne", "thesis")
    assert scene.INTENSITY_MODELS == ("physical", "thesis-log")
    assert enums.Lensing.parse("thesis-area") is enums.Lensing.THESIS_AREA
    with pytest.raises(ValueError, match="must be one of coverage, thesis-area"):
        enums.Lensing.parse("area")


def test_select_variant_takes_the_first_available():
    v = select_variant("cuda:7_float64", "cpu_float32")
    assert (v.device, v.precision) == ("cpu", "float32")
    assert v.constants.default_tolerance == 1e-5 and v.struct(TraceParams) is TraceParams["float32"]
    with pytest.raises(VariantError, match="available: cpu_float32, cpu_float64"):
        select_variant("cuda:7_float64")
    with pytest.raises(VariantError, match="not <device>_<precision>"):
        select_variant("cpu_half")


def test_resolved_scene_has_the_closed_form_radii():
    res = resolve(Scene(spin=0.0, camera=Camera(30.0, 1.0, 0.0), disk=Disk(None, 20.0)), resolve_variant("cpu", "float64"))
    assert res.r_plus == 2.0 and abs(res.r_isco - 6.0) < 1e-12
    assert abs(res.r_photon_prograde - 3.0) < 1e-12 and abs(res.r_photon_retrograde - 3.0) < 1e-12
    assert res.disk_radii == (res.r_isco, 20.0) and res.r_escape == 1000.0
    assert res.r_plus < res.r_stop < res.r_photon_prograde
    assert abs(res.e_isco - math.sqrt(8.0 / 9.0)) < 1e-12  # E of the Schwarzschild ISCO [BPT72]


def _kernel_modules():
    return sorted(p for p in KERNELS.rglob("*.py"))


def _module_name(path: pathlib.Path) -> str:
    rel = path.relative_to(KERNELS.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _is_kernel_decorator(d: ast.expr) -> bool:
    """``@wp.kernel``, ``@wp.kernel(...)`` or ``@precision_kernel(...)``."""
    f = d.func if isinstance(d, ast.Call) else d
    return (isinstance(f, ast.Attribute) and f.attr == "kernel") or (isinstance(f, ast.Name) and f.id == "precision_kernel")


def test_no_kernel_takes_more_than_eight_parameters():
    for path in _kernel_modules():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef) and any(_is_kernel_decorator(d) for d in node.decorator_list):
                assert len(node.args.args) <= 8, f"{path.name}:{node.name} takes {len(node.args.args)} parameters"


def test_no_import_circle_in_kernels():
    """Imports between engine modules form a DAG, those inside functions (lazy ones) included: a
    lazy import only hides a circle (a package's ``__init__`` is an edge to each module it
    re-exports)."""
    graph: dict[str, set[str]] = {}
    for path in _kernel_modules():
        name = _module_name(path)
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):  # lazy imports too
            if isinstance(node, ast.ImportFrom) and node.level > 0:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
                if node.module is None:  # from . import x, y
                    deps.update(f"{target}.{a.name}" for a in node.names)
                else:
                    deps.add(target)
        graph[name] = {d for d in deps if d != name}
    graph = {k: {d for d in v if d in graph} for k, v in graph.items()}
    state: dict[str, int] = {}

    def visit(n, trail):
        if state.get(n) == 1:
            raise AssertionError("import circle: " + " -> ".join(trail[trail.index(n) :] + [n]))
        if state.get(n) == 2:
            return
        state[n] = 1
        for d in sorted(graph[n]):
            # A submodule importing its own package's __init__ only finds what is already
            # defined; a package's __init__ importing its submodules is not a circle with them.
            if n.startswith(d + ".") and d in graph:
                continue
            visit(d, trail + [n])
        state[n] = 2

    for n in sorted(graph):
        visit(n, [])


def test_every_engine_module_compiles_forward_code_only():
    """No engine kernel is differentiated, so no module may carry Warp's adjoint code: it more than
    doubles the compile (CPU: tracer 30 s -> 14 s, grid.frame 56 s -> 21 s, docs/BENCHMARKS.md)
    that every fresh kernel cache pays. A new kernel module must set the option too."""
    from kernels import aot
    from kernels.variant import PORTABLE_CPU_FLAGS

    modules = aot.engine_modules()
    assert len(modules) >= 10
    assert [m.name for m in modules if m.options.get("enable_backward", True)] == []
    # one CPU target on every machine: the hashes (and the shipped kernels' names) do not vary
    assert [m.name for m in modules if m.options.get("cpu_compiler_flags") != PORTABLE_CPU_FLAGS] == []


def _imports_of(path: pathlib.Path):
    """(line, what) of every import and ``importlib.import_module`` call in a module."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            yield from ((node.lineno, a.name) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            yield node.lineno, "." * node.level + (node.module or "")
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "import_module":
            yield node.lineno, "importlib.import_module(...)"


def test_the_addon_imports_the_engine_in_one_place():
    """kerr_addon/engine.py alone imports the engine (kernels.api: relative inside the installed
    extension, absolute on a checkout); every other add-on module goes through it, and nothing
    imports modules by name."""
    addon = KERNELS.parent / "kerr_addon"
    found = []
    for path in sorted(addon.rglob("*.py")):
        for line, what in _imports_of(path):
            if what.lstrip(".").split(".")[0] == "kernels" or what.startswith("importlib"):
                found.append((path.relative_to(KERNELS.parent).as_posix(), what))
    assert found == [("kerr_addon/engine.py", "..kernels"), ("kerr_addon/engine.py", "kernels")], found


def test_no_module_is_over_700_lines():
    root = KERNELS.parent
    long = {p.relative_to(root).as_posix(): n for d in ("kernels", "kerr_addon") for p in (root / d).rglob("*.py")
            if (n := len(p.read_text().splitlines())) > 700}  # fmt: skip
    assert long == {}, long
