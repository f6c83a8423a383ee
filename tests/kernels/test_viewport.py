"""Free movement in the viewport (docs/VIEWPORT.md): four-grid frames, the lattice, the builder thread."""

from __future__ import annotations

import math
import threading
import time
from dataclasses import replace

import numpy as np
import pytest
import warp as wp

from kernels import Camera, RenderSettings, preset, render
from kernels.color import srgb_encode
from kernels.enums import Projection as ProjectionKind
from kernels.grid import GridFrame
from kernels.io import to_preview
from kernels.projection import Projection, look_matrix
from kernels.scene import ValidationError
from kernels.viewport import View, ViewLattice, ViewportEngine, perspective_matrix, view_from_matrices, view_matrix_looking_at
from kernels.viewport.engine import view_grids
from kernels.viewport.frame import draw_view

GRID = RenderSettings(width=256, height=128, projection="equirect", precision="float32", device="cpu")
LATTICE = ViewLattice(0.2, 16)
W, H = 48, 27


@pytest.fixture(scope="module")
def engine():
    eng = ViewportEngine(preset("thesis"), GRID, LATTICE, max_grids=12)
    yield eng
    eng.close()


def _ready(eng, view):
    eng.update(view)
    eng.update(view)  # the view stopped: only its own cell is asked for
    assert eng.builder.wait_idle(120.0)
    res = eng.update(view)
    assert res.hit
    return res


def _launch(eng, view, grids_weights):
    """The view kernel with explicit (stored grid, weight) slots (four)."""
    v = eng.variant
    rgba, display, _h = eng._out(view.width, view.height)
    proj = Projection(ProjectionKind.PINHOLE, view.width, view.height, fov_deg=view.fov_deg, look=view.look)
    ds = eng._ds
    ds.r_cam, ds.th_cam = wp.float64(view.r), wp.float64(view.theta)
    draw_view(v, proj, view_grids(v, grids_weights, view.phi), eng._sky, ds, rgba, display)
    return rgba.numpy().reshape(view.height, view.width, 4).copy()


def test_lattice_nodes_snap_to_one_corner():
    for i, j in ((0, 0), (19, 6), (-3, 14), (25, 7)):
        r, th = LATTICE.node(i, j)
        weights = [w for _n, w in LATTICE.corners(r, th)]
        assert sorted(weights) == [0.0, 0.0, 0.0, 1.0]
        assert [n for n, w in LATTICE.corners(r, th) if w == 1.0] == [(i, j)]
    assert sum(w for _n, w in LATTICE.corners(47.0, 1.3)) == pytest.approx(1.0)
    with pytest.raises(ValidationError):
        ViewLattice(0.2, 15)  # an odd row count would put a node in the disk plane


def test_corner_weights_reproduce_the_view_position():
    """Bilinear weights have linear precision: Σ wₖ (ln rₖ, θₖ) over a cell's corner nodes is the
    view's (ln r, θ), on the lattice and on the coarser fallback lattices, and the corners
    bracket it."""
    rng = np.random.default_rng(3)
    for s in (1, 2, 4):
        for r, th in zip(np.exp(rng.uniform(math.log(6.0), math.log(400.0), 40)), rng.uniform(0.15, math.pi - 0.15, 40)):
            corners = LATTICE.corners(r, th, s)
            nodes = np.array([LATTICE.node(*n) for n, _w in corners])
            w = np.array([w for _n, w in corners])
            assert np.all(w >= 0.0) and abs(w.sum() - 1.0) < 1e-12
            got = w @ np.stack([np.log(nodes[:, 0]), nodes[:, 1]], -1)
            # a view nearer a pole than the first row is drawn from the edge row (θ clamped)
            lo, hi = nodes[:, 1].min(), nodes[:, 1].max()
            assert abs(got[0] - math.log(r)) < 1e-9 and abs(got[1] - min(max(th, lo), hi)) < 1e-9, (s, r, th)
            assert nodes[:, 0].min() <= r * (1 + 1e-12) and nodes[:, 0].max() >= r * (1 - 1e-12)


def test_four_grid_blend_at_a_corner_is_that_grid_bitwise(engine):
    """At a node the blend is that node's grid bitwise: zero-weight grids add exactly nothing, in
    any slot (the kernel skips them), and a fate seen by one grid takes its values unchanged."""
    view = View(50.0, 0.45 * math.pi, 0.4, W, H, 50.0, look=look_matrix(8.0, -4.0, 2.0))
    res = _ready(engine, view)
    grids = [engine.cache.get((engine.geo, n)) for n, _w in LATTICE.corners(view.r, view.theta)]
    assert len({id(g) for g in grids}) == 4
    inside = engine.frame_host(linear=True)
    for k, g in enumerate(grids):
        r, th = LATTICE.node(*g.node)
        at = replace(view, r=r, theta=th)
        res = engine.update(at)
        assert res.nodes == [(g.node, 1.0)]
        alone = engine.frame_host(linear=True)
        slots = [(h, 1.0 if h is g else 0.0) for h in grids[k:] + grids[:k]][::-1]  # g in another slot
        assert np.array_equal(_launch(engine, at, slots), alone)
        assert not np.array_equal(alone, inside)
        display = engine.frame_host()
        np.testing.assert_allclose(display[..., :3], srgb_encode(alone[..., :3]), atol=2e-6)  # the device twin


def test_single_grid_on_its_own_image_matches_grid_frame(engine):
    """Sampling a grid at continuous points (kernels/frames/sample.seam_points) reproduces
    GridFrame's pixel-centre sampling when the view is the grid's own equirect image: equal to
    float32 round-off of the look → image-point round trip (≈1e-5 px)."""
    view = View(50.0, 0.45 * math.pi, 0.0, W, H, 50.0)
    _ready(engine, view)
    node = LATTICE.corners(view.r, view.theta)[0][0]
    g = engine.cache.get((engine.geo, node))
    v = engine.variant
    n = GRID.width * GRID.height
    rgba, display = wp.zeros(n, dtype=wp.vec4f), wp.zeros(n, dtype=wp.vec4f)
    proj = Projection(ProjectionKind.EQUIRECT, GRID.width, GRID.height)
    r, th = LATTICE.node(*node)
    ds = engine._ds
    ds.r_cam, ds.th_cam = wp.float64(r), wp.float64(th)
    draw_view(v, proj, view_grids(v, [(g, 1.0)], 0.0), engine._sky, ds, rgba, display)
    ours = rgba.numpy().reshape(GRID.height, GRID.width, 4)

    class _Grid:  # GridFrame reads these attributes of an AdaptiveGrid
        variant, width, height = v, GRID.width, GRID.height

    frame = GridFrame.__new__(GridFrame)
    frame.grid, frame.textures = _Grid, engine.textures
    frame.rgba, frame.aov = wp.zeros(n, dtype=wp.vec4f), wp.zeros((11, n), dtype=wp.float32)
    frame.view = lambda: g.view(v, 0.0)  # the stored grid as GridFrame reads its own
    frame.background, frame.magnify_sky, frame.phi_offset = "footprint", False, 0.0
    frame.generate()
    ref = frame.beauty()
    d = np.abs(to_preview(ours).astype(int) - to_preview(ref).astype(int))
    assert d.mean() < 0.01 and (d > 1).mean() < 1e-3, (d.mean(), (d > 1).mean())


def test_reversal_never_blocks(engine):
    """With the builder stuck in a build, every update still returns (from the nearest stored
    grids), through a move into new cells and a reversal; released, the builder fills them in."""
    base = View(50.0, 0.45 * math.pi, 0.0, W, H, 50.0)
    _ready(engine, base)
    engine.builder.gate = threading.Event()  # the next build waits: a slow builder
    path = [replace(base, r=50.0 * math.exp(0.06 * k)) for k in range(8)] + [replace(base, r=50.0 * math.exp(0.06 * (7 - k))) for k in range(8)]
    times, hits, drawn = [], [], []

    def navigate():
        for view in path:
            t0 = time.perf_counter()
            res = engine.update(view)
            times.append(time.perf_counter() - t0)
            hits.append(res.hit)
            drawn.append(res.rgba is not None)

    try:
        nav = threading.Thread(target=navigate, daemon=True)
        nav.start()
        nav.join(60.0)  # an update that waited for the stuck build would never return
        assert not nav.is_alive() and len(times) == len(path)
        assert all(drawn)  # every redraw drew, from what is stored
        assert engine.builder.building is not None  # the builder was stuck in a build throughout
        assert not all(hits)  # the path left the stored cell: those frames used the fallback
        assert engine.cache.lock_wait_s < 0.05
    finally:
        engine.builder.gate.set()
        engine.builder.gate = None
    assert engine.builder.wait_idle(120.0)
    _ready(engine, path[3])  # asked for again, built, and drawn from its own cell


def test_view_from_matrices():
    eye = 30.0 * np.array([math.sin(1.2) * math.cos(0.5), math.sin(1.2) * math.sin(0.5), math.cos(1.2)])
    vm, pm = view_matrix_looking_at(eye, np.zeros(3)), perspective_matrix(60.0, 2.0)
    pm[0, 2] = 0.2  # an off-centre frustum: a lens shift of 0.1 frame widths
    v = view_from_matrices(vm, pm, np.eye(4), 1.0, 64, 32)
    assert (v.r, v.theta, v.phi, v.fov_deg) == pytest.approx((30.0, 1.2, 0.5, 60.0))
    np.testing.assert_allclose(np.reshape(v.look, (3, 3)), np.eye(3), atol=1e-9)  # looking at the hole, up = north
    assert v.shift_x == pytest.approx(0.1) and v.shift_y == 0.0
    hole = np.eye(4)
    hole[:3, 3] = (5.0, 0.0, 0.0)
    hole[:3, :3] *= 3.0  # the Empty's scale is ignored; units per M set the length
    v2 = view_from_matrices(vm, pm, hole, 2.0, 64, 32)
    assert v2.r == pytest.approx(np.linalg.norm(eye - hole[:3, 3]) / 2.0)
    with pytest.raises(ValidationError):
        view_from_matrices(vm, np.diag([1.0, 1.0, -0.01, 1.0]), np.eye(4), 1.0, 64, 32)  # orthographic


def test_bad_views_are_refused(engine):
    with pytest.raises(ValidationError, match="horizon"):
        engine.update(View(1.0, 1.0, 0.0, W, H))
    with pytest.raises(ValidationError, match="finite"):
        engine.update(View(float("nan"), 1.0, 0.0, W, H))
    with pytest.raises(ValidationError, match="size"):
        engine.update(View(50.0, 1.0, 0.0, 0, H))


def _exact(view):
    s = RenderSettings(width=view.width, height=view.height, projection="pinhole", fov_deg=view.fov_deg, look=view.look,
                       precision="float32", device="cpu", method="pixel")  # fmt: skip
    return render(replace(preset("thesis"), camera=Camera(view.r, view.theta, view.phi)), s, aovs=()).beauty


def test_frames_converge_to_exact_renders_as_the_lattice_is_refined():
    """The error a view in the middle of a cell adds over a view on a node (both against the exact
    per-pixel render of the view) shrinks as the lattice is refined, at least at first order (the
    disk's and the shadow's edges cross-fade over a band proportional to the spacing). Measured
    here 1.7 and 4.6 per halving; python -m bench.replay_nav --convergence over six views 1.16 and 1.14
    (docs/VIEWPORT.md)."""
    base = View(30.0, 0.42 * math.pi, 0.2, 40, 24, 50.0)
    added = []
    for k in range(3):
        lat = ViewLattice(0.2 / 2**k, 16 * 2**k)
        eng = ViewportEngine(preset("thesis"), GRID, lat, max_grids=8)
        try:
            i, j, _a, _b = lat.cell(base.r, base.theta)
            (r0, t0), (r1, t1) = lat.node(i, j), lat.node(i + 1, j + 1)
            err = []
            for r, th in ((math.sqrt(r0 * r1), 0.5 * (t0 + t1)), (r0, t0)):
                view = replace(base, r=r, theta=th)
                _ready(eng, view)
                d = np.abs(to_preview(eng.frame_host(linear=True)).astype(float) - to_preview(_exact(view)).astype(float))
                err.append(d.mean())
            added.append(err[0] - err[1])
        finally:
            eng.close()
    assert added[0] > added[1] > added[2] > 0.0, added
    orders = [math.log2(a / b) for a, b in zip(added, added[1:])]
    assert min(orders) >= 1.0, (added, orders)


class _OneCorner:
    """The engine's lattice, but every view's cell is the one node ``node`` at weight 1: the
    engine then draws the view (its own camera, its own redshift) from that node's grid alone."""

    def __init__(self, lattice, node):
        self._lattice, self._node = lattice, node

    def corners(self, r, theta, s=1):
        return [(self._node, 1.0)]

    def __getattr__(self, name):
        return getattr(self._lattice, name)


FINE = ViewLattice(0.02, 160)  # nodes close enough that colours are nearly linear in the photon across a cell


def _smooth_disk_texture() -> np.ndarray:
    """A disk texture smooth in both u = φ/2π and v (r): its colour follows the blended hit's φ
    and r, which the black body's does not (it is axisymmetric)."""
    v, u = np.meshgrid(np.linspace(0.0, 1.0, 32), np.linspace(0.0, 1.0, 128, endpoint=False), indexing="ij")
    return np.stack([0.5 + 0.4 * np.sin(2 * np.pi * u), 0.2 + 0.6 * v, 0.5 + 0.4 * np.cos(2 * np.pi * u)], -1).astype(np.float32)


@pytest.mark.parametrize("mode", ["blackbody", "texture", "see-through"])
def test_between_nodes_the_photons_are_blended_not_one_grids(mode):
    """Between lattice nodes the view shades one photon per pixel blended from the four grids
    (docs/VIEWPORT.md): its colour is, to second order in the grids' differences, the bilinear
    blend of the four colours the view gets from each grid alone (made by the engine with one
    grid, weight 1, the view's own camera). The weights are the closed form of the cell, in
    (ln r, θ). On disk pixels and on sky pixels each, the blend of the single-grid views is
    several times nearer the view than any single-grid view is, and than the four views at equal
    weights are (measured: at most 0.27 and 0.19 of those; a view that shades one grid's photon is
    that grid's view there). The black-body disk reads the photon's r and redshift; a smooth
    texture also its φ; a see-through disk blends what each grid sees behind it."""
    i, j = math.floor(math.log(50.0) / FINE.h_r), math.floor(0.45 * FINE.n_theta - 0.5)  # the cell at r = 50, θ = 0.45π
    x, y = i + 0.2, j + 0.8  # in cell units (ln r / h_r, θ / h_θ − ½): inside the cell, four unequal weights
    a, b = x - i, y - j
    weights = {(i, j): (1 - a) * (1 - b), (i + 1, j): a * (1 - b), (i, j + 1): (1 - a) * b, (i + 1, j + 1): a * b}
    view = View(math.exp(x * FINE.h_r), (y + 0.5) * FINE.h_theta, 0.4, W, H, 50.0, look=look_matrix(8.0, -4.0, 2.0))
    scene = preset("thesis")
    if mode == "texture":
        scene = replace(scene, disk=replace(scene.disk, mode="texture", texture=_smooth_disk_texture()))
    if mode == "see-through":  # the disk over what lies behind it, point-sampled per grid
        scene = replace(scene, disk=replace(scene.disk, opacity=0.5))
    engine = ViewportEngine(scene, GRID, FINE, max_grids=8)
    try:
        res = _ready(engine, view)
        assert sorted(n for n, _w in res.nodes) == sorted(weights)
        blended = engine.frame_host(linear=True)[..., :3]
        alone = {}
        lattice = engine.lattice
        try:
            for node in weights:
                engine.lattice = _OneCorner(lattice, node)
                res = engine.update(view)
                assert res.hit and res.nodes == [(node, 1.0)]
                alone[node] = engine.frame_host(linear=True)[..., :3]
        finally:
            engine.lattice = lattice
    finally:
        engine.close()
    mix = sum(w * alone[n] for n, w in weights.items())
    fate = render(replace(scene, camera=Camera(view.r, view.theta, view.phi)),
                  RenderSettings(width=W, height=H, projection="pinhole", fov_deg=50.0, look=view.look, precision="float32",
                                 device="cpu", method="pixel"), aovs=("fate",)).aovs["fate"]  # fmt: skip
    same = np.ones(fate.shape, dtype=bool)  # away from the edges: the pixel and its 8 neighbours see one fate
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            same &= np.roll(np.roll(fate, dy, 0), dx, 1) == fate
    same[[0, -1]], same[:, [0, -1]] = False, False
    for name, where in (("disk", same & (fate == 2)), ("sky", same & (fate == 0))):
        assert where.sum() > 40, name
        d_mix = float(np.abs(blended - mix)[where].mean())
        d_one = min(float(np.abs(blended - alone[n])[where].mean()) for n in weights)
        d_equal = float(np.abs(blended - sum(alone.values()) / 4.0)[where].mean())  # the four grids at equal weights
        assert d_mix < 0.4 * d_one and d_mix < 0.4 * d_equal, (name, d_mix, d_one, d_equal)


def test_near_a_node_the_view_nears_that_nodes_grid(engine):
    """Continuity into a node: a view 3% of a cell from a node (weights 0.94, 0.03, 0.03, 0.001)
    is, on sky pixels away from edges, within a small part of the four grids' spread of that node's
    grid alone (at the same camera): the sky's directions are blended with the cell's weights, so
    the picture does not jump as the view reaches the node (the fixture's lattice: nodes far
    apart, the sky seen from them differs by pixels near the hole)."""
    i, j, _a, _b = LATTICE.cell(50.0, 0.45 * math.pi)
    r0, t0 = LATTICE.node(i, j)
    view = View(r0 * math.exp(0.03 * LATTICE.h_r), t0 + 0.03 * LATTICE.h_theta, 0.4, W, H, 50.0, look=look_matrix(20.0, -4.0, 2.0))
    _ready(engine, view)
    blended = engine.frame_host(linear=True)[..., :3]
    corners = [n for n, _w in LATTICE.corners(view.r, view.theta)]
    assert corners[0] == (i, j)
    alone = {}
    lattice = engine.lattice
    try:
        for node in corners:
            engine.lattice = _OneCorner(lattice, node)
            assert engine.update(view).nodes == [(node, 1.0)]
            alone[node] = engine.frame_host(linear=True)[..., :3]
    finally:
        engine.lattice = lattice
    fate = _exact_fate(view)
    sky = fate == 0
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            sky &= np.roll(np.roll(fate, dy, 0), dx, 1) == 0
    sky[[0, -1]], sky[:, [0, -1]] = False, False
    assert sky.sum() > 40, sky.sum()
    near = float(np.abs(blended - alone[(i, j)])[sky].mean())
    spread = float(np.abs(sum(alone.values()) / 4.0 - alone[(i, j)])[sky].mean())
    assert near < 0.2 * spread, (near, spread)  # measured 1.0e-4 against 3.2e-3


def _exact_fate(view):
    s = RenderSettings(width=view.width, height=view.height, projection="pinhole", fov_deg=view.fov_deg, look=view.look,
                       precision="float32", device="cpu", method="pixel")  # fmt: skip
    return render(replace(preset("thesis"), camera=Camera(view.r, view.theta, view.phi)), s, aovs=("fate",)).aovs["fate"]
