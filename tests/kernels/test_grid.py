"""Adaptive grid ([VE21], [Z23] §4.2): refinement rules, exactness, convergence, footprints.

Small images (128×64) keep the whole module well under a minute on two CPU cores.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import warp as wp

from kernels import RenderSettings, preset, render
from kernels.geodesic import DISK, ESCAPED, HORIZON
from kernels.footprint import sat_box_mean as sky_box_mean
from kernels.footprint import sky_summed_area_table
from kernels.grid import (
    LEAF,
    REFINED,
    REFINED_DISK_EDGE,
    AdaptiveGrid,
    default_levels,
    grid_image,
    pixel_level,
)
from kernels.io import to_preview
from kernels.pipeline import render_grid
from kernels.projection import pixel_looks
from kernels.resolved import resolve
from kernels.tracer import RayBatch, Tracer
from kernels.scene import ValidationError
from kernels.variant import available_devices, resolve_variant

W, H = 128, 64
P = pixel_level(H)  # 6: one-pixel blocks


def _tracer(precision="float64", device="cpu"):
    scene = preset("thesis")  # disk r_in = 6, r_out = 40
    return Tracer(resolve(scene, resolve_variant(device, precision), 1e-8 if precision == "float64" else 1e-5))


def _srgb(beauty):
    return to_preview(beauty).astype(np.float64) / 255.0


@pytest.fixture(scope="module")
def reference():
    """Per-pixel float32 render of the thesis scene, shared by the convergence tests."""
    return render(preset("thesis"), RenderSettings(width=W, height=H, device="cpu", precision="float32"))


# ---------------------------------------------------------------------------------------------
# Refinement rules on synthetic corner values


def _classify_one(fates, sky=None, hit=None, bound=1e-3, disk_bound=1e-2):
    """State of the single level-0 block of a 2×2-pixel pinhole grid with the given corners
    (order 00, 10, 01, 11)."""
    settings = RenderSettings(width=2, height=2, projection="pinhole")
    grid = AdaptiveGrid(_tracer(), settings, 0, 1, bound, disk_bound=disk_bound, dilate_disk_edge=False)
    corners = [0, 2, 6, 8]  # lattice 3×3, corners of the level-0 block (k = 2)
    f = np.zeros(grid.n_points, np.int32)
    s = np.zeros((grid.n_points, 2))
    h = np.zeros((grid.n_points, 4))
    f[corners] = fates
    if sky is not None:
        s[corners] = sky
    if hit is not None:
        h[corners] = hit
    grid.set_points(fate=f, sky=s, hit=h)
    grid.classify(0)
    return int(grid.level_state(0).numpy()[0])


def _affine(c0, dx, dy):
    """Corner values of an affine map (bilinear interpolation is exact for it)."""
    c0, dx, dy = map(np.asarray, (c0, dx, dy))
    return np.array([c0, c0 + dx, c0 + dy, c0 + dx + dy], dtype=np.float64)


def test_mixed_fates_refine():
    assert _classify_one([ESCAPED, ESCAPED, HORIZON, ESCAPED]) == REFINED
    # Some but not all on the disk ([Z23] §4.2.1) is a disk-edge refinement (its neighbours follow).
    assert _classify_one([DISK, ESCAPED, ESCAPED, ESCAPED]) == REFINED_DISK_EDGE
    assert _classify_one([HORIZON] * 4) == LEAF


def test_sky_deformation_bound():
    # Conformal block (orthogonal edges of equal length in the chart θ, sinθ·φ).
    s = math.sin(1.0)
    smooth = _affine([1.0, 2.0], [0.01, 0.004 / s], [-0.004, 0.01 / s])
    assert _classify_one([ESCAPED] * 4, sky=smooth, bound=1e-3) == LEAF
    # Sheared but affine (unequal diagonals, which [VE21]'s rule refines): bilinear is exact.
    sheared = _affine([1.0, 2.0], [0.01, 0.0], [0.008, 0.01 / s])
    assert _classify_one([ESCAPED] * 4, sky=sheared, bound=1e-3) == LEAF
    kinked = smooth.copy()
    kinked[3, 0] += 5e-3  # a corner off the parallelogram by 5× the bound
    assert _classify_one([ESCAPED] * 4, sky=kinked, bound=1e-3) == REFINED
    assert _classify_one([ESCAPED] * 4, sky=kinked, bound=1e-2) == LEAF


def _classify_children(sky_of, fates=None, bound=1e-3):
    """States of the four level-1 children of the refined level-0 block of a 4×4-pixel pinhole
    grid (lattice 5×5; the children are 2 lattice steps wide), sky (θ∞, φ∞) = sky_of(x, y) at
    lattice point (x, y); ``fates`` (5×5) defaults to all escaped. Order: (0,0), (1,0), (0,1), (1,1)."""
    settings = RenderSettings(width=4, height=4, projection="pinhole")
    grid = AdaptiveGrid(_tracer(), settings, 0, 2, bound, dilate_disk_edge=False)
    y, x = np.mgrid[0 : grid.gh, 0 : grid.gw].astype(np.float64)
    th, ph = sky_of(x, y)
    f = np.full((grid.gh, grid.gw), ESCAPED, np.int32) if fates is None else np.asarray(fates, np.int32)
    grid.set_points(fate=f.ravel(), sky=np.stack([th, ph % (2.0 * math.pi)], -1).reshape(-1, 2))
    grid.level_state(0).fill_(REFINED)  # the parent, whatever its corners say
    grid.classify(1)
    return grid.level_state(1).numpy().tolist()


def test_sky_curvature_from_parent_points():
    """Children of a refined block: an affine, strongly sheared sky map (bilinear reproduces it)
    stays coarse, also across φ = 0 ≡ 2π; a curvature its corners cannot see (c_xx, no twist:
    the corners of x² are affine) refines where h²|c_xx|/8 exceeds the bound."""
    h = 0.01  # chart length of one lattice step (half a child)

    def sheared(x, y):
        return 1.0 + h * x + 0.9 * h * y, -0.02 + (0.3 * h * x + h * y) / math.sin(1.0)

    assert _classify_children(sheared) == [LEAF] * 4
    for a, want in ((4e-3, [REFINED] * 4), (4e-4, [LEAF] * 4)):  # h²c_xx = 8a: error a vs 1e-3
        def curved(x, y, a=a):
            th, ph = sheared(x, y)
            return th + a * (x - 2.0) ** 2, ph

        assert _classify_children(curved) == want, a
    # A fate change among the parent's points: no estimate, refine. The top edge's midpoint is a
    # corner of the upper children (mixed fates) and on the middle column the lower ones use.
    fates = np.full((5, 5), ESCAPED)
    fates[0, 2] = HORIZON
    assert _classify_children(sheared, fates) == [REFINED] * 4
    fates = np.full((5, 5), ESCAPED)
    fates[0, 4] = HORIZON  # corner of child (1, 0); on the top row (0, 0) uses, right column (1, 1) uses
    assert _classify_children(sheared, fates) == [REFINED, REFINED, LEAF, REFINED]


def test_sky_deformation_wraps_phi():
    """An affine block straddling φ = 0 ≡ 2π is smooth, not 2π-deformed."""
    sky = _affine([1.0, 2.0 * math.pi - 0.004], [0.0, 0.008], [0.008, 0.0])
    sky[:, 1] %= 2.0 * math.pi
    assert sky[:, 1].max() - sky[:, 1].min() > 6.0  # really on both sides of the seam
    assert _classify_one([ESCAPED] * 4, sky=sky, bound=1e-3) == LEAF


def test_disk_rules():
    def hits(r, phi):
        return np.stack([r, phi, np.zeros(4), np.zeros(4)], axis=1)

    r = np.array([20.0, 20.2, 20.0, 20.2])
    phi = np.array([1.0, 1.0, 1.01, 1.01])
    assert _classify_one([DISK] * 4, hit=hits(r, phi), disk_bound=1e-2) == LEAF
    # A corner within one block (the block's r extent, 0.2) of r_in = 6 or r_out = 40 ([Z23] §4.2.3).
    assert _classify_one([DISK] * 4, hit=hits(r - 13.85, phi)) == REFINED_DISK_EDGE
    assert _classify_one([DISK] * 4, hit=hits(r + 19.65, phi)) == REFINED_DISK_EDGE
    # All on the disk, deformed beyond the disk bound (units of M).
    bent = hits(r, phi)
    bent[3, 1] += 0.01  # moves the corner by ≈ 0.2 M along φ
    assert _classify_one([DISK] * 4, hit=bent, disk_bound=1e-2) == REFINED
    assert _classify_one([DISK] * 4, hit=bent, disk_bound=1.0) == LEAF


def test_equirect_wrap_and_disk_edge_dilation():
    """Column W is column 0; blocks next to a disk-edge block are refined too. (Level 1 of an 8×4
    360° grid: 2 rows of 4 blocks of 2×2 px, lattice 8×5; level 0, one row of blocks from pole to
    pole whose corners are the poles' two directions, refines whatever its corners see.)"""
    settings = RenderSettings(width=8, height=4)
    for dilate, expected in ((False, [LEAF, REFINED_DISK_EDGE, REFINED_DISK_EDGE, LEAF]), (True, [REFINED] + [REFINED_DISK_EDGE] * 2 + [REFINED])):
        grid = AdaptiveGrid(_tracer(), settings, 0, 2, 1.0, dilate_disk_edge=dilate)
        f = np.full((grid.gh, grid.gw), HORIZON, np.int32)
        f[:, 4] = DISK  # shared by blocks 1 and 2 of each row
        grid.set_points(fate=f.ravel())
        grid.classify(0)
        assert grid.level_state(0).numpy().tolist() == [REFINED, REFINED]  # all horizon at its corners
        grid.classify(1)
        assert grid.level_state(1).numpy().tolist() == expected * 2
    f = np.full((grid.gh, grid.gw), HORIZON, np.int32)
    f[:, 0] = ESCAPED  # the right edge of block 3 is column 0
    grid = AdaptiveGrid(_tracer(), settings, 0, 2, 1.0)
    grid.set_points(fate=f.ravel())
    grid.classify(0)
    grid.classify(1)
    assert grid.level_state(1).numpy().tolist() == [REFINED, LEAF, LEAF, REFINED] * 2


def test_trace_into_preallocated_batch():
    """``Tracer.trace(out=...)`` writes the first n rays of a larger batch (the grid allocates one
    for all levels) exactly as a fresh trace does, and refuses a batch that is too small."""
    tracer = _tracer("float32")
    settings = RenderSettings(width=8, height=4, device="cpu", precision="float32")
    looks = pixel_looks(tracer.variant, settings)
    fresh = tracer.trace(looks).numpy()
    out = RayBatch.allocate(2 * looks.shape[0], tracer.variant, through=tracer.through)
    assert tracer.trace(looks, out=out) is out
    for name, want in fresh.items():
        assert np.array_equal(out.numpy()[name][: looks.shape[0]], want), name
    with pytest.raises(ValueError, match="rays"):
        tracer.trace(looks, out=RayBatch.allocate(3, tracer.variant, through=tracer.through))


def _small_grid(tracer, **options):
    """A 96×48 grid of ``tracer``'s scene, levels 2 to the pixel's (the build tests' size)."""
    settings = RenderSettings(width=96, height=48, device=tracer.variant.device, precision=tracer.variant.precision)
    return AdaptiveGrid(tracer, settings, 2, pixel_level(48), **options)


@pytest.mark.parametrize("device", available_devices())
@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_build_without_readbacks_equals_build_with_them(device, precision):
    """The build that keeps each level's size on the device (tracing and scattering over every
    candidate point, the surplus threads returning; CUDA's default) makes the same grid, bitwise,
    as the one that reads each count back and traces exactly that many rays (the CPU's)."""
    tracer = _tracer(precision, device)
    grids = {}
    for readback in (True, False):
        grid = _small_grid(tracer)
        grid.build(readback=readback)
        grids[readback] = (grid.rays_per_level, grid.numpy())
    assert grids[True][0] == grids[False][0] and sum(grids[True][0]) > 0
    for name, want in grids[True][1].items():
        if name == "block_state":
            for level, states in want.items():
                assert np.array_equal(grids[False][1][name][level], states), (name, level)
        else:
            assert np.array_equal(grids[False][1][name], want, equal_nan=True), name


def _same_grid(got, want):
    """Same block states and point levels, and the same records at every traced point (a reused
    grid's untraced points keep what an earlier build left there; nothing reads them)."""
    traced = want["point_level"] >= 0
    for name, value in want.items():
        if name == "block_state":
            for level, states in value.items():
                assert np.array_equal(got[name][level], states), (name, level)
        else:
            assert np.array_equal(got[name][traced], value[traced], equal_nan=True), name


@pytest.mark.parametrize("device", available_devices())
def test_captured_build_traces_each_camera_it_is_replayed_for(device):
    """A build replayed from a captured graph (CUDA's default; on the CPU Warp replays its own
    recording) reads the camera and the refinement bounds from the device, so that one grid
    retargeted along a moving camera makes, bitwise, the grid a fresh build of each camera makes.
    The first build runs directly, the second records, the later ones replay; a change of what
    the loop launches (the disk-edge dilation) records again."""
    scene = preset("thesis")
    cams = [(30.0, 1.45, 0.0), (24.0, 1.35, 0.3), (18.0, 1.50, 0.6), (18.0, 1.50, 0.6)]
    dilate = [True, True, True, False]
    grid = None
    captured, hits = [], []
    for (r, th, ph), dil in zip(cams, dilate):
        cam = replace(scene.camera, r=r, theta=th, phi=ph)
        tracer = Tracer(resolve(replace(scene, camera=cam), resolve_variant(device, "float32"), 1e-5))
        fresh = _small_grid(tracer, dilate_disk_edge=dil).build(readback=True)
        if grid is None:
            grid = _small_grid(tracer, dilate_disk_edge=dil)
        grid.retarget(tracer, dilate_disk_edge=dil).build(readback=False, capture=True)
        assert grid.capture_error is None
        captured.append(grid.captured)
        assert grid.rays_per_level == fresh.rays_per_level and sum(fresh.rays_per_level) > 0
        _same_grid(grid.numpy(), fresh.numpy())
        hits.append(fresh.numpy()["hit"])
    assert captured == [False, True, True, True]
    for a, b in zip(hits[:2], hits[1:3]):  # a replay with the recorded camera's values would differ
        assert not np.array_equal(a, b, equal_nan=True)


@pytest.mark.parametrize("device", available_devices())
@pytest.mark.parametrize("projection", ["equirect", "pinhole"])
def test_rays_traced_up_front_make_the_same_grid(device, projection):
    """A build that traces rays up front (BuildOptions: the lattices of the levels after the
    coarsest, the points a previous build refined, dilated) makes, bitwise, the grid of the level
    loop alone, with and without readbacks, for a camera that moves between builds; every point
    it flags is traced once (by the prefetch or by its level), and a build of an unmoved camera
    predicted from its own last build finds every point traced up front."""
    from kernels.grid.lattice import BuildOptions

    scene = preset("thesis")
    cams = [(50.0, 1.41, 0.0), (47.0, 1.38, 0.1), (47.0, 1.38, 0.1)]
    options = [BuildOptions(dense=2), BuildOptions(dense=9), BuildOptions(predict=0), BuildOptions(dense=1, predict=1, max_blocks=4)]
    settings = RenderSettings(width=96, height=48, device=device, precision="float32", projection=projection)
    grids = {}
    for i, (r, th, ph) in enumerate(cams):
        tracer = Tracer(resolve(replace(scene, camera=replace(scene.camera, r=r, theta=th, phi=ph)), resolve_variant(device, "float32"), 1e-5))
        fresh = AdaptiveGrid(tracer, settings, 2, pixel_level(48))
        fresh.build_options = BuildOptions()
        fresh.build(readback=True)
        want = fresh.numpy()
        for opts in options:
            for readback in (True, False):
                grid = grids.get((opts, readback))
                if grid is None:
                    grid = grids[(opts, readback)] = AdaptiveGrid(tracer, settings, 2, pixel_level(48))
                    grid.build_options = opts
                grid.retarget(tracer).build(readback=readback, capture=False)
                assert grid.rays_per_level == fresh.rays_per_level, (opts, readback)
                _same_grid(grid.numpy(), want)
                assert grid.rays_prefetched > 0 and grid.rays_launched >= sum(fresh.rays_per_level)
                if i == 2 and opts.predict >= 0:  # the camera of the last build: nothing left to trace
                    assert grid.rays_launched == grid.rays_prefetched, (opts, readback)
                if opts.dense >= grid.max_level - grid.min_level:  # every lattice point up front
                    assert grid.rays_launched == grid.rays_prefetched == grid.n_points


def test_build_options_parse():
    from kernels.grid.lattice import BuildOptions

    assert BuildOptions.parse("dense=2, predict=1,max_blocks=-1") == BuildOptions(2, 1, -1)
    assert BuildOptions.parse("") == BuildOptions() and not BuildOptions().prefetches
    with pytest.raises(ValueError, match="dense"):
        BuildOptions.parse("levels=3")


def test_a_build_without_readbacks_tells_progress_its_start_and_end():
    """CUDA's way (no readback between levels): progress hears 0 and 1, and False at the start
    cancels before anything is traced."""
    from kernels.tracer import RenderCancelled

    tracer = _tracer("float32", "cpu")
    grid = _small_grid(tracer)
    heard = []
    grid.build(lambda f: heard.append(f), readback=False, capture=False)
    assert heard == [0.0, 1.0] and grid.is_current
    with pytest.raises(RenderCancelled):
        grid.build(lambda f: False, readback=False)
    assert not grid.is_current


def test_a_build_whose_capture_fails_launches_directly(monkeypatch):
    """A device that cannot record (e.g. no stream-ordered allocator) gets the same grid from
    direct launches, says why in the stats, and does not try to record again."""
    tracer = _tracer("float32", "cpu")
    want = _small_grid(tracer).build(readback=True)
    grid = _small_grid(tracer).build(readback=False, capture=True)
    calls = []

    def refuse(*args, **kwargs):
        calls.append(args)
        raise RuntimeError("capture not supported here")

    monkeypatch.setattr(wp, "capture_begin", refuse)
    for _ in range(2):
        grid.build(readback=False, capture=True)
        assert not grid.captured and grid.stats()["grid_capture_error"] == "RuntimeError: capture not supported here"
        _same_grid(grid.numpy(), want.numpy())
    assert len(calls) == 1


def test_a_build_records_its_graph_only_while_no_other_thread_holds_the_device_stream():
    """Graph capture acts on the device's current stream, not the thread: the recording waits
    while another thread (the viewport's grid builder) holds the device's stream lock, so none of
    that thread's work joins the graph."""
    import threading

    from kernels.variant import device_stream_lock

    tracer = _tracer("float32", "cpu")
    grid = _small_grid(tracer)
    grid.build(readback=False, capture=True)  # direct: the next one records
    lock = device_stream_lock("cpu")
    builder = threading.Thread(target=lambda: grid.build(readback=False, capture=True))
    with lock:
        builder.start()
        builder.join(0.3)
        assert builder.is_alive() and grid._graph is None  # waiting to record
    builder.join(30.0)
    assert not builder.is_alive() and grid.captured and grid.capture_error is None


def test_level_validation():
    with pytest.raises(ValidationError, match="min_level"):
        render_grid(preset("thesis"), RenderSettings(width=W, height=H, device="cpu"), 4, 7)
    with pytest.raises(ValidationError, match="multiple of the coarsest"):
        render_grid(preset("thesis"), RenderSettings(width=100, height=64, device="cpu"), 1, 6)


# ---------------------------------------------------------------------------------------------
# Whole renders


@pytest.mark.parametrize("min_level, bound", [(P, 1.0), (P - 3, 0.0)])
def test_full_refinement_reproduces_per_pixel_exactly(min_level, bound):
    """With lattice points on pixel centres (sample_offset ½) and every block at the finest level
    (uniform: min = max = P; adaptive: bound 0 refines every block whose corners are not all in the
    shadow), frame generation samples exactly the rays of the per-pixel renderer and its bilinear
    weights are one-hot, so fate, (θ∞, φ∞), disk (r, φ) and the point-sampled beauty are bitwise
    equal to ``render`` — 'exactly' means np.array_equal, no tolerance. (Where all four corners are
    in the shadow the block may stay coarse; those pixels are black in both.)"""
    settings = RenderSettings(width=W, height=H, device="cpu", precision="float64")
    ref = render(preset("thesis"), settings)
    res = render_grid(preset("thesis"), settings, min_level, P, bound, sample_offset=0.5, background="point")
    for name in ("fate", "sky.theta", "sky.phi", "disk.r", "disk.phi"):
        assert np.array_equal(res.aovs[name], ref.aovs[name]), name
    assert np.array_equal(res.beauty, ref.beauty)
    assert res.stats["rays_traced"] <= W * (H + 1)


def test_error_shrinks_as_bound_tightens(reference):
    ref = _srgb(reference.beauty)
    settings = RenderSettings(width=W, height=H, device="cpu", precision="float32")
    errors, rays = [], []
    for bound in (0.2, 0.05, 0.01, 0.0):
        res = render_grid(preset("thesis"), settings, P - 4, P, bound, background="point")
        errors.append(np.abs(_srgb(res.beauty) - ref).mean())
        rays.append(res.stats["rays_traced"])
    assert rays == sorted(rays) and rays[0] < rays[-1]
    assert all(e1 < e0 for e0, e1 in zip(errors, errors[1:])), errors


def test_error_shrinks_with_max_level(reference):
    ref = _srgb(reference.beauty)
    settings = RenderSettings(width=W, height=H, device="cpu", precision="float32")
    errors = []
    for max_level in (P - 2, P - 1, P):
        res = render_grid(preset("thesis"), settings, P - 4, max_level, 0.0, background="point")
        errors.append(np.abs(_srgb(res.beauty) - ref).mean())
    assert all(e1 < e0 for e0, e1 in zip(errors, errors[1:])), errors


def test_footprint_filtering_approaches_supersampled_image(reference):
    """The per-pixel image point-samples the sky (stars alias at 128 px width); the footprint
    integral [Cro84] over the same grid is closer to a 4×4-supersampled per-pixel image (box
    filtered in linear RGB) than point sampling from the grid is."""
    settings = RenderSettings(width=W, height=H, device="cpu", precision="float32")
    fine = render(preset("thesis"), RenderSettings(width=4 * W, height=4 * H, device="cpu", precision="float32"))
    truth = _srgb(fine.beauty.reshape(H, 4, W, 4, 4).mean(axis=(1, 3)))
    res = render_grid(preset("thesis"), settings, P - 4, P)
    point = render_grid(preset("thesis"), settings, P - 4, P, background="point")
    assert np.abs(_srgb(res.beauty) - truth).mean() < np.abs(_srgb(point.beauty) - truth).mean()
    assert np.abs(_srgb(res.beauty) - _srgb(reference.beauty)).mean() < 2.0 / 255.0  # measured 1.33/255 (128 px: edges dominate)
    assert np.count_nonzero(res.aovs["fate"] != reference.aovs["fate"]) < 0.01 * W * H
    assert set(res.aovs) >= {"fate", "sky.theta", "sky.phi", "disk.r", "disk.phi", "steps", "hamiltonian"}
    assert sum(res.metadata["grid"]["rays_per_level"].values()) == res.stats["rays_traced"]
    # Far from the hole (looking away from it: the left and right image edges) lensing is weak.
    mag = res.aovs["lensing.magnification"][H // 4 : 3 * H // 4, list(range(4)) + list(range(W - 4, W))]
    assert abs(np.median(mag) - 1.0) < 0.05


def test_grid_image_shows_sampled_points():
    settings = RenderSettings(width=W, height=H, device="cpu", precision="float32")
    grid = AdaptiveGrid(_tracer("float32"), settings, P - 3, P).build()
    img = grid_image(grid)
    level = grid.point_level.numpy().reshape(grid.gh, grid.gw)
    assert img.shape == (H + 1, W, 3)
    assert np.all(img[level < 0] == 0.0)
    fate = grid.numpy()["fate"]
    assert np.all(img[(level >= 0) & (fate == HORIZON)] == [1.0, 0.0, 0.0])
    assert np.count_nonzero(level >= 0) == grid.rays_traced


# ---------------------------------------------------------------------------------------------
# Summed-area table


@wp.kernel
def _box_mean_kernel(sat: wp.array2d(dtype=wp.vec4d), boxes: wp.array(dtype=wp.vec4d), out: wp.array(dtype=wp.vec3f)):
    i = wp.tid()
    b = boxes[i]
    out[i] = sky_box_mean(sat, b[0], b[1], b[2], b[3])


def test_summed_area_table_box_mean_wraps_phi():
    """[Cro84] box means against a brute-force solid-angle-weighted sum over whole texels."""
    rng = np.random.default_rng(3)
    h, w = 16, 32
    tex = rng.random((h, w, 3)).astype(np.float32)
    sat = wp.array(sky_summed_area_table(tex), dtype=wp.vec4d, device="cpu")
    boxes = [(3, 9, 2, 7), (28, 36, 5, 6), (-2, 3, 0, 16)]  # (u0, u1, v0, v1) texels; φ wraps
    out = wp.zeros(len(boxes), dtype=wp.vec3f, device="cpu")
    wp.launch(_box_mean_kernel, dim=len(boxes), inputs=[sat, wp.array(np.array(boxes, float), dtype=wp.vec4d, device="cpu")], outputs=[out], device="cpu")
    theta_edges = np.linspace(0.0, np.pi, h + 1)
    d_omega = np.cos(theta_edges[:-1]) - np.cos(theta_edges[1:])
    for (u0, u1, v0, v1), got in zip(boxes, out.numpy()):
        cols = np.arange(u0, u1) % w
        rows = np.arange(v0, v1)
        wgt = np.broadcast_to(d_omega[rows, None], (len(rows), len(cols)))
        want = (tex[np.ix_(rows, cols)] * wgt[..., None]).sum(axis=(0, 1)) / wgt.sum()
        np.testing.assert_allclose(got, want, rtol=1e-5)


def test_summed_area_table_is_the_running_sums_of_the_weighted_texels():
    """The in-place table (kernels/footprint.py) holds, bitwise, the running sums down the rows and
    then along them of (L·w, w) formed in float64: the sums every frame's footprint reads."""
    from kernels.footprint import weighted_summed_area_table

    rng = np.random.default_rng(5)
    tex = rng.random((24, 40, 3)).astype(np.float32)
    w = rng.random(24) + 0.5
    texel = np.concatenate([tex.astype(np.float64) * w[:, None, None], np.broadcast_to(w[:, None, None], (24, 40, 1))], axis=-1)
    want = np.zeros((25, 41, 4))
    want[1:, 1:] = texel.cumsum(axis=0).cumsum(axis=1)
    assert np.array_equal(weighted_summed_area_table(tex, w), want)


# ---------------------------------------------------------------------------------------------
# CPU / CUDA


@pytest.mark.gpu
@pytest.mark.skipif(not any(d.startswith("cuda") for d in available_devices()), reason="no CUDA device")
def test_cpu_cuda_agree():
    images, rays = [], []
    for device in ("cpu", "cuda:0"):
        settings = RenderSettings(width=W, height=H, device=device, precision="float64")
        res = render_grid(preset("thesis"), settings, P - 4, P)
        images.append(_srgb(res.beauty))
        rays.append(res.stats["rays_traced"])
    # Rounding differs between the devices; a refinement decision near its threshold may flip.
    assert abs(rays[0] - rays[1]) <= 0.01 * rays[0]
    assert np.abs(images[0] - images[1]).mean() < 0.1 / 255.0


# ---------------------------------------------------------------------------------------------
# See-through disk ([Z23] §4.2.5): behind-the-disk values per lattice point


def _see_through(opacity=0.5, mode="blackbody", sky=None):
    """The thesis scene with a blackbody disk of ``opacity`` (``preset`` leaves the mode open)."""
    scene = preset("thesis")
    return replace(scene, sky=scene.sky if sky is None else sky, disk=replace(scene.disk, mode=mode, opacity=opacity))


def _smooth_sky(h=256, n=6):
    """A smooth, bright sky (what lies behind the disk shows; no stars to alias)."""
    t = (np.arange(h) + 0.5) / h * np.pi
    p = (np.arange(2 * h) + 0.5) / h * np.pi
    th, ph = np.meshgrid(t, p, indexing="ij")
    rgb = [0.5 + 0.4 * np.sin(n * th) * np.cos(n * ph), 0.5 + 0.4 * np.cos(n * ph + th), 0.5 + 0.4 * np.sin(2 * th)]
    return 0.3 * np.stack(rgb, -1).astype(np.float32)


def _classify_behind(behind_fates, behind_sky=None, bound=1e-3):
    """``_classify_one`` for a see-through disk: all four corners on the disk (a smooth, affine
    patch), with the given behind fates and behind sky at the corners."""
    settings = RenderSettings(width=2, height=2, projection="pinhole")
    tracer = Tracer(resolve(_see_through(), resolve_variant("cpu", "float64"), 1e-8))
    grid = AdaptiveGrid(tracer, settings, 0, 1, bound, disk_bound=1e-2, dilate_disk_edge=False)
    assert grid.through
    corners = [0, 2, 6, 8]
    n = grid.n_points
    f, bf = np.zeros(n, np.int32), np.zeros(n, np.int32)
    h, bs = np.zeros((n, 4)), np.zeros((n, 2))
    f[corners] = DISK
    h[corners] = np.stack([[20.0, 20.2, 20.0, 20.2], [1.0, 1.0, 1.01, 1.01], np.zeros(4), np.zeros(4)], axis=1)
    bf[corners] = behind_fates
    if behind_sky is not None:
        bs[corners] = behind_sky
    grid.set_points(fate=f, hit=h, behind_fate=bf, behind_sky=bs)
    grid.classify(0)
    return int(grid.level_state(0).numpy()[0])


def test_behind_values_refine_like_the_sky():
    """A block all on the disk that the disk rules leave coarse refines when what lies behind it
    changes fate or would be misplaced by more than the deformation bound ([VE21]'s sky rule on
    the behind values, with the same curvature estimate)."""
    s = math.sin(1.0)
    smooth = _affine([1.0, 2.0], [0.01, 0.004 / s], [-0.004, 0.01 / s])
    assert _classify_behind([ESCAPED] * 4, smooth) == LEAF
    assert _classify_behind([ESCAPED, ESCAPED, HORIZON, ESCAPED], smooth) == REFINED
    assert _classify_behind([HORIZON] * 4) == LEAF
    kinked = smooth.copy()
    kinked[3, 0] += 5e-3
    assert _classify_behind([ESCAPED] * 4, kinked, bound=1e-3) == REFINED
    assert _classify_behind([ESCAPED] * 4, kinked, bound=1e-2) == LEAF


def test_opaque_disk_keeps_the_opaque_path():
    """Opacity 1 traces opaque (the frame then runs the opaque code path; its output was checked
    bitwise against the grid before see-through support) and reports no behind values."""
    settings = RenderSettings(width=W, height=H, device="cpu", precision="float32")
    for opacity, through in ((1.0, False), (0.5, True)):
        grid = AdaptiveGrid(Tracer(resolve(_see_through(opacity), resolve_variant("cpu", "float32"), 1e-5)), settings, P - 3, P)
        assert grid.through is through and grid._batch.through is through
        assert ("behind_sky" in grid.build().numpy()) is through
    res = render_grid(_see_through(1.0), settings, P - 3, P)
    assert res.metadata["grid"]["through"] is False


@pytest.mark.parametrize("min_level, bound", [(P, 1.0), (P - 3, 0.0)])
def test_full_refinement_reproduces_see_through_per_pixel_exactly(min_level, bound):
    """As ``test_full_refinement_reproduces_per_pixel_exactly``, with a see-through disk: the
    behind values of the per-pixel rays and the same blend (kernels/shading.disk_over) give a
    bitwise-equal beauty; disk opacity 0 is the sky behind the disk."""
    settings = RenderSettings(width=W, height=H, device="cpu", precision="float64")
    for opacity in (0.5, 0.0):
        scene = _see_through(opacity)
        ref = render(scene, settings)
        res = render_grid(scene, settings, min_level, P, bound, sample_offset=0.5, background="point")
        for name in ("fate", "sky.theta", "sky.phi", "disk.r", "disk.phi"):
            assert np.array_equal(res.aovs[name], ref.aovs[name]), name
        assert np.array_equal(res.beauty, ref.beauty), opacity


@pytest.fixture(scope="module")
def see_through_renders():
    """256×128 pinhole view of the thesis scene filled by the disk, over a smooth bright sky:
    per-pixel and grid renders (float32) with disk opacity 1, 0.5 and 0, and without a disk."""
    settings = RenderSettings(width=256, height=128, projection="pinhole", fov_deg=90.0, device="cpu", precision="float32")
    sky = _smooth_sky()
    scenes = {op: _see_through(op, sky=sky) for op in (1.0, 0.5, 0.0)}
    scenes[None] = replace(scenes[1.0], disk=None)
    return settings, {op: (render(sc, settings), render_grid(sc, settings, *default_levels(settings))) for op, sc in scenes.items()}


def test_see_through_grid_matches_per_pixel(see_through_renders):
    """Disk opacity ½: the grid frame (sky behind the disk with its footprint filter, disk blended
    over it) is within 1/255 mean sRGB of the per-pixel image, where the blend changes the image
    by far more, with a fraction of the rays."""
    settings, r = see_through_renders
    pix, grid = r[0.5]
    assert np.abs(_srgb(pix.beauty) - _srgb(r[1.0][0].beauty)).mean() > 10.0 / 255.0  # the behind shows
    assert np.abs(_srgb(grid.beauty) - _srgb(pix.beauty)).mean() <= 1.0 / 255.0
    assert grid.stats["through"] and grid.stats["rays_traced"] < settings.width * settings.height / 3
    assert grid.stats["rays_traced"] >= r[1.0][1].stats["rays_traced"]


def test_transparent_disk_shows_the_sky_without_a_disk(see_through_renders):
    """Disk opacity 0: where a ray passes through the disk once and escapes, the grid frame is the
    no-disk frame (the disk bends no ray); a second disk image behind (which the per-pixel
    renderer shows as opaque) is left out by tracing which rays see the disk twice."""
    settings, r = see_through_renders
    scene = _see_through(0.0, sky=_smooth_sky())
    v = resolve_variant("cpu", "float32")
    b = Tracer(resolve(scene, v, settings.resolved_tolerance())).trace(pixel_looks(v, settings)).numpy()
    once = ((b["fate"] == DISK) & (b["behind_fate"] == ESCAPED)).reshape(settings.height, settings.width)
    assert once.mean() > 0.3
    grid0, grid_none = r[0.0][1], r[None][1]
    assert np.abs(_srgb(grid0.beauty) - _srgb(grid_none.beauty))[once].mean() < 0.5 / 255.0
    assert np.abs(_srgb(grid0.beauty) - _srgb(r[None][0].beauty))[once].mean() < 0.5 / 255.0


def test_magnified_sky_stays_finite_where_footprints_collapse():
    """``magnify_sky`` and the magnification AOV: no inf where the four corners of a pixel map to
    (almost) one sky point; μ is capped at MAX_MAGNIFICATION there."""
    from kernels.grid import MAX_MAGNIFICATION, default_levels

    settings = RenderSettings(width=128, height=64, device="cpu", precision="float32", method="grid")
    lo, hi = default_levels(settings)
    res = render_grid(preset("thesis"), settings, lo, hi, None, magnify_sky=True)
    mu = res.aovs["lensing.magnification"]
    assert np.isfinite(res.beauty).all() and np.isfinite(mu).all()
    assert mu.max() <= MAX_MAGNIFICATION
