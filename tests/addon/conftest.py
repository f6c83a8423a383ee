"""Fixtures for the add-on tests: the pip ``bpy`` module, a fresh factory file per test."""

from __future__ import annotations

import pytest

bpy = pytest.importorskip("bpy")

import kerr_addon  # noqa: E402  (after bpy)

BAKE_W, BAKE_H = 64, 32


@pytest.fixture
def fresh():
    """Factory settings with an empty scene, add-on not registered."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    yield bpy.context.scene


@pytest.fixture
def addon(fresh):
    kerr_addon.register()
    yield fresh
    kerr_addon.unregister()


@pytest.fixture
def hole_scene(addon, tmp_path):
    """A black hole with a camera at the thesis position, small CPU bakes into ``tmp_path``."""
    scene = addon
    assert bpy.ops.kerr.add_black_hole(demo_shot=False) == {"FINISHED"}  # the thesis camera (20 mm), Bake on Render off
    k = scene.kerr
    k.bake_width, k.bake_height = BAKE_W, BAKE_H
    k.bake_mode = "FULL_SKY"  # the full-sky tests; camera-mode tests switch to CAMERA
    k.sequence_method = "EXACT"  # sequences baked frame by frame; the stored-grid tests (test_sequence.py) switch to GRIDS
    k.device = "CPU"
    k.bake_folder = str(tmp_path / "bake") + "/"
    return scene


def tiny_cycles(scene, width=64, height=32, samples=4):
    scene.render.engine = "CYCLES"
    scene.cycles.samples = samples
    scene.cycles.device = "CPU"
    scene.cycles.use_denoising = False
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = "Standard"
    scene.render.image_settings.file_format = "OPEN_EXR"


def read_rgba(path):
    """Linear float pixels of an EXR, row 0 = top (OpenImageIO, independent of Blender's loader)."""
    import numpy as np
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    try:
        return np.asarray(inp.read_image(0, 0, 0, 4, "float"))
    finally:
        inp.close()


def render_views(path):
    """{view: RGBA} of a multi-view EXR as Blender writes it: one part per view (Blender 5), or one
    part whose second view's channels are ``right.*`` (Blender 4.2, as the add-on's bakes)."""
    import numpy as np
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    out, part = {}, 0
    while inp.seek_subimage(part, 0):
        view = inp.spec().getattribute("view")
        if view is None:  # one part holding every view
            inp.close()
            return bake_views(path)
        out[view] = np.asarray(inp.read_image(part, 0, 0, 4, "float"))
        part += 1
    inp.close()
    return out


def bake_views(path):
    """{"left", "right": RGBA} of a stereo bake (one part, the right eye's channels ``right.*``)."""
    import numpy as np
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    spec = inp.spec()
    px = np.asarray(inp.read_image(0, 0, 0, spec.nchannels, "float"))
    inp.close()
    ch = list(spec.channelnames)
    pick = lambda names: np.stack([px[..., ch.index(n)] for n in names], -1)  # noqa: E731
    return {"left": pick(["R", "G", "B", "A"]), "right": pick(["right.R", "right.G", "right.B", "right.A"])}


class RecordingLayout:
    """Stands in for ``bpy.types.UILayout`` headless: records label texts, the properties drawn
    (``props``: property names) and the operator buttons (``ops``), accepts the rest."""

    def __init__(self, labels=None, props=None, ops=None):
        self.labels = [] if labels is None else labels
        self.props = [] if props is None else props
        self.ops = [] if ops is None else ops  # (operator idname, its text= or None)
        self.alert = self.active = self.use_property_split = self.use_property_decorate = False
        self.scale_y = 1.0

    def label(self, text="", **_kw):
        self.labels.append(text)

    def _child(self, *_a, **_kw):
        return RecordingLayout(self.labels, self.props, self.ops)

    column = row = box = _child

    def prop(self, _data, name, **_kw):
        self.props.append(name)

    def operator(self, idname, **kw):
        self.ops.append((idname, kw.get("text")))

    def operator_menu_enum(self, *_a, **_kw):
        return None


class Helpers:
    """Shared helpers, handed to tests as the ``helpers`` fixture (``--import-mode=importlib``
    does not make conftest importable)."""

    BAKE_W, BAKE_H = BAKE_W, BAKE_H
    tiny_cycles = staticmethod(tiny_cycles)
    read_rgba = staticmethod(read_rgba)
    render_views = staticmethod(render_views)
    bake_views = staticmethod(bake_views)
    RecordingLayout = RecordingLayout


@pytest.fixture
def helpers():
    return Helpers
