"""The operator path and the API path give the same image (MolecularNodes' op-vs-API tests).

What the Bake Sky operator writes must equal ``kernels.render`` called on the engine input that
the bridge builds from the same Blender scene: channel by channel, bitwise after the EXR's
half-float rounding of the beauty (its documented format), and with the same content hash.
"""

from __future__ import annotations

import bpy
import numpy as np
import pytest

from kerr_addon import bake, bridge, world
from kerr_addon.engine import api


@pytest.mark.parametrize("method", ["GRID", "PIXEL"])
def test_bake_sky_operator_writes_what_render_returns(hole_scene, helpers, method):
    k = hole_scene.kerr
    k.method = method
    k.disk_opacity = 0.7 if method == "GRID" else 1.0  # the see-through path through the operator too
    inp = bridge.bake_input(hole_scene)
    want = api().render(inp.scene, inp.settings).beauty
    assert bpy.ops.kerr.bake_sky() == {"FINISHED"}
    path = bpy.path.abspath(hole_scene.world.node_tree.nodes[world.NODE_ENV].image.filepath)
    got = helpers.read_rgba(path)
    assert got.shape == want.shape == (helpers.BAKE_H, helpers.BAKE_W, 4)
    assert np.isfinite(want).all() and want[..., :3].max() > 0.0
    for c, name in enumerate("RGBA"):
        np.testing.assert_array_equal(got[..., c], want[..., c].astype(np.float16).astype(np.float32), err_msg=name)
    assert bake.baked_hash(path) == inp.content_hash()
