"""The error-bound schedule and the frames between grids against independent references
(kernels/paths/schedule.py; docs/PATHS.md).

Nothing here reads the schedule's own report: every error is measured on the rendered frames
against an exact per-pixel render of the same camera (``method="pixel"``: one geodesic per
pixel, the schedule's probes are a subset of those rays), and the schedule's key frames are
compared with a re-implementation of its rule in numpy on those measurements. The frames a grid
makes for its own camera are compared bitwise with the still of that camera.

At 64x32 with ``probes`` = every pixel, the schedule's probe error and the mean |ΔsRGB| of the
whole frame are the same number, so the re-implemented rule must give the very key frames.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from kernels import Camera, RenderSettings, preset, render
from kernels.grid.store import GridMemory
from kernels.io import to_preview
from kernels.paths.schedule import PathRenderer, camera_path
from kernels.quality import DEFAULT_ERROR_BOUND
from kernels.session import Session

W, H = 64, 32
SETTINGS = RenderSettings(width=W, height=H, device="cpu", precision="float32", method="grid", projection="pinhole", fov_deg=40.0)
EXACT = replace(SETTINGS, method="pixel")
BOUND = 1.0 / 255.0
N = 17
# r, θ and φ change together: the two grids of every span are traced at different φ.
START, END = Camera(50.0, 0.40 * math.pi, 0.3), Camera(25.0, 0.48 * math.pi, 1.3)


def srgb(img: np.ndarray) -> np.ndarray:
    """8-bit sRGB levels / 255 of a linear RGB(A) image (the rule's unit: mean |ΔsRGB| over RGB)."""
    return to_preview(np.asarray(img, dtype=np.float64)).astype(np.float64) / 255.0


def error(frame: np.ndarray, exact: np.ndarray) -> float:
    return float(np.abs(srgb(frame) - srgb(exact)).mean())


def render_keys(scenes, keys, memory, settings=SETTINGS):
    """Every frame of ``scenes`` rendered from the grids of ``keys`` (beauty, by frame)."""
    path = PathRenderer(scenes, settings, grids=memory)
    out = {}
    path.render(keys, lambda k, res: out.setdefault(k, res.beauty.copy()), aovs=())
    return out


@pytest.fixture(scope="module")
def sweep():
    scenes = [replace(preset("thesis"), camera=c) for c in camera_path(START, END, N)]
    memory = GridMemory()  # grids traced once, shared by the schedule and the references
    path = PathRenderer(scenes, SETTINGS, probes=W * H, grids=memory)
    keys = path.schedule(error_bound=BOUND)
    frames = render_keys(scenes, keys, memory)
    exact = {k: render(sc, EXACT, aovs=()).beauty for k, sc in enumerate(scenes)}
    stills = {}
    return {"scenes": scenes, "memory": memory, "keys": keys, "frames": frames, "exact": exact, "stills": stills}


def _still(sweep, k):
    if k not in sweep["stills"]:
        sweep["stills"][k] = render(sweep["scenes"][k], SETTINGS, aovs=()).beauty
    return sweep["stills"][k]


def _middle_error(sweep, i, j):
    """The error the span (i, j) adds at its middle frame: the frame made from grids i and j (a
    path of the three frames i, m, j: a frame depends only on its two grids and its camera)
    against its exact render, less the larger of the two grids' own frames' errors."""
    scenes, memory, exact = sweep["scenes"], sweep["memory"], sweep["exact"]
    m = (i + j) // 2
    made = render_keys([scenes[i], scenes[m], scenes[j]], [0, 2], memory)
    own = max(error(_still(sweep, x), exact[x]) for x in (i, j))
    return m, error(made[1], exact[m]) - own


def test_the_schedule_is_its_rule_on_exact_renders(sweep):
    """The key frames are those of the rule (docs/PATHS.md) applied to measured frames: both
    ends; a span (i, j) of more than one step is split at m = ⌊(i + j)/2⌋ when its middle
    frame's error against the exact render exceeds the worse of its grids' own frames' errors by
    more than the bound, and each half is judged again. Every kept span's middle frame is within
    the bound; every split was needed."""
    decided = []

    def split(i, j):
        if j - i < 2:
            return []
        m, added = _middle_error(sweep, i, j)
        decided.append((i, j, added))
        if added <= BOUND:
            return []
        return split(i, m) + [m] + split(m, j)

    want = sorted({0, N - 1} | set(split(0, N - 1)))
    assert all(abs(added - BOUND) > 1e-6 for _i, _j, added in decided), decided  # no decision on a tie
    assert len(want) >= 5 and any(j - i >= 4 for i, j in zip(want, want[1:])), want  # the path tests splits and kept spans at several depths
    assert sweep["keys"] == want, (sweep["keys"], decided)


def test_with_fewer_probes_the_rule_reads_the_probe_pixels(sweep):
    """With a sparse set of probe pixels (a quarter here) the rule is the same on the errors of
    those pixels of the measured frames (the renderer's ``probe_pixels``, drawn once per path);
    and without a bound the schedule's bound is one 8-bit level (kernels/quality.py)."""
    scenes, memory, exact = sweep["scenes"], sweep["memory"], sweep["exact"]
    path = PathRenderer(scenes, SETTINGS, probes=W * H // 4, seed=3, grids=memory)
    pixels = path.probe_pixels
    assert len(pixels) == W * H // 4 and len(np.unique(pixels)) == len(pixels)

    def err(frame, k):
        return float(np.abs(srgb(frame).reshape(-1, 3)[pixels] - srgb(exact[k]).reshape(-1, 3)[pixels]).mean())

    def split(i, j):
        if j - i < 2:
            return []
        m = (i + j) // 2
        made = render_keys([scenes[i], scenes[m], scenes[j]], [0, 2], memory)
        added = err(made[1], m) - max(err(_still(sweep, x), x) for x in (i, j))
        assert abs(added - BOUND) > 1e-6, (i, j, added)
        return split(i, m) + [m] + split(m, j) if added > BOUND else []

    assert path.schedule(error_bound=BOUND) == sorted({0, N - 1} | set(split(0, N - 1)))
    assert DEFAULT_ERROR_BOUND == 1.0 / 255.0
    assert PathRenderer(scenes, SETTINGS, probes=W * H, grids=memory).schedule() == sweep["keys"]


def test_every_kept_span_of_the_rendered_path_keeps_the_bound(sweep):
    """On the frames the scheduled path renders (not the schedule's probes): each span's middle
    frame adds at most the bound to the worse of its two key frames' own errors."""
    keys, frames, exact = sweep["keys"], sweep["frames"], sweep["exact"]
    for i, j in zip(keys, keys[1:]):
        if j - i < 2:
            continue
        m = (i + j) // 2
        own = max(error(frames[x], exact[x]) for x in (i, j))
        assert error(frames[m], exact[m]) - own <= BOUND, (i, m, j)


def test_key_frames_and_the_last_frame_are_the_stills_of_their_cameras(sweep):
    """A grid's own frame is the still of its camera, bitwise: the first frame of each span (the
    first grid at α = 0), and the path's last frame (the last span's second grid at α = 1),
    each grid turned by its own φ offset from the frame's camera."""
    frames = sweep["frames"]
    assert len(frames) == N
    for k in sweep["keys"]:
        assert np.array_equal(frames[k], _still(sweep, k)), k


def test_frames_between_grids_stay_near_the_exact_render(sweep):
    """Every frame between two grids (not only the middles the rule judges) is near its exact
    render: within 3 bounds of its span's worse key frame (measured here: at most 1.0/255 over;
    a grid turned by the other grid's φ offset moves the picture by pixels: 10/255 and more)."""
    keys, frames, exact = sweep["keys"], sweep["frames"], sweep["exact"]
    for i, j in zip(keys, keys[1:]):
        own = max(error(frames[x], exact[x]) for x in (i, j))
        for k in range(i + 1, j):
            assert error(frames[k], exact[k]) - own <= 3.0 * BOUND, (i, k, j)


def test_scheduling_and_rendering_in_one_pass_makes_the_same_frames(sweep):
    """``PathRenderer.run`` (the schedule's test frames output rather than made again) gives the
    key frames and, bitwise, the frames of ``schedule`` then ``render``, in order; by frames per
    grid as well."""
    scenes, memory = sweep["scenes"], sweep["memory"]
    for kw, keys in (({"error_bound": BOUND}, sweep["keys"]), ({"frames_per_grid": 5}, [0, 5, 10, 15, 16])):
        path = PathRenderer(scenes, SETTINGS, probes=W * H, grids=memory)
        order, out = [], {}
        got = path.run(lambda k, res: (order.append(k), out.setdefault(k, res.beauty.copy())), aovs=(), **kw)
        assert got == keys and order == list(range(N)), kw
        want = sweep["frames"] if "error_bound" in kw else render_keys(scenes, keys, memory)
        for k in range(N):
            assert np.array_equal(out[k], want[k]), (kw, k)
        if "error_bound" in kw:  # every test frame that is an output frame is output, not made again: all
            # but the middles of the spans that were split (one a key frame beyond the two ends)
            assert path.report.reused_frames == path.report.test_frames - (len(keys) - 2) > 0


def test_frames_per_grid_spaces_the_grids_uniformly(sweep):
    path = PathRenderer(sweep["scenes"], SETTINGS, grids=sweep["memory"])
    for k, want in ((1, list(range(N))), (4, [0, 4, 8, 12, 16]), (5, [0, 5, 10, 15, 16]), (16, [0, 16]), (40, [0, 16])):
        assert path.schedule(frames_per_grid=k) == want, k
    assert path.report.probes == []  # a uniform spacing judges nothing


# --- where a frame lies between its grids ---------------------------------------------------

SKY_ONLY = replace(RenderSettings(width=W, height=H, device="cpu", precision="float32", method="grid"))  # equirect: the whole sky


def _no_disk(r, theta, phi):
    return replace(preset("thesis"), disk=None, camera=Camera(r, theta, phi))


def test_a_frame_lies_where_its_camera_projects_on_its_grids_segment():
    """A frame between grids i and j is made at α, its camera's projection on the segment between
    theirs in (ln r, θ). Without a disk the frame depends on the grids and α alone (the sky is
    shaded from the direction), so: a camera at the (ln r, θ) of a key frame, φ turned, is that
    grid's still (α = 0 or 1, whatever its place in the path); the midpoint in (ln r, θ) gives the
    same frame whether or not it is the middle frame of the path, and the same as a camera off
    the segment that projects on its midpoint."""
    (r0, t0), (r1, t1) = (40.0, 0.42 * math.pi), (20.0, 0.47 * math.pi)
    mid = (math.sqrt(r0 * r1), 0.5 * (t0 + t1))
    d = np.array([math.log(r1 / r0), t1 - t0])
    n = np.array([-d[1], d[0]]) / np.linalg.norm(d) * 0.3 * np.linalg.norm(d)  # perpendicular to the segment
    off = (mid[0] * math.exp(n[0]), mid[1] + n[1])
    memory = GridMemory()
    a, b = _no_disk(r0, t0, 0.0), _no_disk(r1, t1, 0.5)
    # frames: the ends, a camera at a's (r, θ) turned, at the midpoint, at b's turned, off the segment
    path = [a, _no_disk(r0, t0, 0.7), _no_disk(*mid, 0.2), _no_disk(r1, t1, 0.9), _no_disk(*off, 0.2), b]
    got = render_keys(path, [0, 5], memory, SKY_ONLY)
    for k, key in ((1, a), (3, b)):  # the still of the turned camera from the key frame's grid, turned (a session reuses it)
        session = Session()
        render(key, SKY_ONLY, aovs=(), session=session)
        assert np.array_equal(got[k], render(path[k], SKY_ONLY, aovs=(), session=session).beauty), k
    assert not np.array_equal(got[2], got[1]) and not np.array_equal(got[2], got[3])
    np.testing.assert_array_equal(got[4], got[2])  # projects on the midpoint too
    alone = render_keys([a, path[2], b], [0, 2], memory, SKY_ONLY)  # the midpoint as the path's middle frame
    np.testing.assert_array_equal(alone[1], got[2])
