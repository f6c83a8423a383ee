"""Bitwise fingerprints of frames made from grids, to show that a refactor of frame generation
changes no pixel: what tools/render_hashes.py does not render.

    python tools/frame_hashes.py --out before.json --arrays before.npz
    python tools/frame_hashes.py --compare before.json --arrays-before before.npz --arrays after.npz

On the CPU at small sizes, in both precisions:

- stills through the grid with the options render_hashes.py leaves at their defaults: the thesis'
  lensing factor, a point-sampled and a magnified sky, edge anti-aliasing (4 rays, and 16: the
  CPU's adaptive mode), a 360° still, a texture on the disk, a grid reused with the camera turned
  in φ;
- path frames (kernels.paths.schedule.PathRenderer) between two key frames at α = 0, ¼, ½, ¾, 1,
  the camera turned in φ, an opaque and a see-through disk, with and without edge anti-aliasing,
  warped and cross-faded, a 360° path;
- viewport frames (kernels.viewport.ViewportEngine) on a lattice node, on a cell's edge (two
  grids) and inside a cell (four), looking at the hole, aside, and away from it (across the 360°
  grids' seam), opaque and see-through: the linear and the display frame;
- moving cameras (docs/MOTION.md; ``--only moving``): grid stills with ``Camera.velocity``
  (opaque and see-through, edge anti-aliasing of 16 rays, the thesis' lensing factor, a
  point-sampled and a magnified sky, 360°, a texture) and viewport frames with
  ``View.velocity`` on a node, an edge and in a cell.

Each entry is a SHA-256 of the beauty and of every AOV channel (raw float32 bytes). With
``--arrays`` the images themselves are saved (npz), and a comparison given ``--arrays-before``
reports the largest difference of every channel that differs. Exit 1 on any difference.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import sys
from dataclasses import replace

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from kernels import Camera, RenderSettings, preset, render  # noqa: E402
from kernels.cli import camera_path, install_shipped_kernels  # noqa: E402
from kernels.grid import default_levels  # noqa: E402
from kernels.pipeline import render_grid  # noqa: E402
from kernels.projection import look_matrix  # noqa: E402
from kernels.session import Session  # noqa: E402

PRECISIONS = ("float32", "float64")
STILL = dict(width=64, height=32, method="grid", projection="pinhole", fov_deg=40.0)
PATH = dict(width=64, height=32, method="grid", projection="pinhole", fov_deg=40.0)
PATH_FRAMES = 5  # keys 0 and 4: α = 0, ¼, ½, ¾, 1
VIEW_W, VIEW_H = 48, 27
TEXTURE = np.linspace(0.0, 1.0, 16 * 32 * 3, dtype=np.float32).reshape(16, 32, 3)  # a disk texture (u = φ/2π, v = r)


def digest(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a, dtype=np.float32).tobytes()).hexdigest()[:16]


class Record:
    """Fingerprints (and optionally the images) of every frame, by key and channel."""

    def __init__(self, keep: bool):
        self.hashes: dict[str, dict[str, str]] = {}
        self.arrays: dict[str, np.ndarray] = {}
        self.keep = keep

    def add(self, key: str, channels: dict[str, np.ndarray]) -> None:
        self.hashes[key] = {ch: digest(a) for ch, a in channels.items()}
        if self.keep:
            self.arrays.update({f"{key}:{ch}": np.array(a, dtype=np.float32) for ch, a in channels.items()})
        print(key, self.hashes[key].get("beauty", next(iter(self.hashes[key].values()))), flush=True)


def thesis(opacity: float = 1.0, **disk) -> object:
    s = preset("thesis")
    s.disk = replace(s.disk, opacity=opacity, **disk)
    return s


def stills(rec: Record, device: str) -> None:
    tex = TEXTURE
    cases = {
        "thesis-area": (thesis(lensing="thesis-area"), {}, {}),
        "see-through-thesis-area": (thesis(0.6, lensing="thesis-area"), {}, {}),
        "see-through-point": (thesis(0.6), {}, {"background": "point"}),
        "magnify-sky": (thesis(0.6), {}, {"magnify_sky": True}),
        "see-through-aa": (thesis(0.6), {"samples": 4}, {}),
        "see-through-aa16": (thesis(0.6), {"samples": 16}, {}),
        "equirect-see-through-aa": (thesis(0.6), {"projection": "equirect", "samples": 4}, {}),
        "texture": (thesis(0.6, mode="texture", texture=tex), {}, {}),
    }
    for precision in PRECISIONS:
        for name, (scene, extra, options) in cases.items():
            settings = RenderSettings(**{**STILL, **extra}, precision=precision, device=device)
            lo, hi = default_levels(settings)
            res = render_grid(scene, settings, lo, hi, progress=None, **options)
            rec.add(f"still/{name}/{precision}", {"beauty": res.beauty, **dict(sorted(res.aovs.items()))})
        session = Session()  # one grid, the camera turned: the frame reads it turned by Δφ
        settings = RenderSettings(**{**STILL, "projection": "equirect"}, precision=precision, device=device)
        for phi in (0.0, 0.7):
            scene = thesis(0.6)
            scene.camera = replace(scene.camera, phi=phi)
            res = render(scene, settings, session=session)
            rec.add(f"still/turned-{phi}/{precision}", {"beauty": res.beauty, **dict(sorted(res.aovs.items()))})


def path_scenes(opacity: float, **disk) -> list:
    cams = camera_path(Camera(50.0, 0.45 * math.pi, 0.3), Camera(44.0, 0.43 * math.pi, 0.9), PATH_FRAMES)
    out = []
    for c in cams:
        s = thesis(opacity, **disk)
        s.camera = c
        out.append(s)
    return out


def path_frames(rec: Record, name: str, renderer, samples_list=(1, 4)) -> None:
    from kernels.paths.schedule import _alpha

    last = len(renderer.scenes) - 1
    base = renderer.settings
    for samples in samples_list:
        renderer.settings = replace(base, samples=samples)  # the grids do not depend on samples
        for k in range(last + 1):
            bf = renderer.frame(k, 0, last)
            alpha = _alpha(renderer.scenes, 0, last, k)
            rec.add(f"path/{name}/samples{samples}/frame{k}(alpha={alpha:.4f})", {"beauty": bf.beauty(), **bf.aovs()})
    renderer.settings = base


def paths(rec: Record, device: str) -> None:
    from kernels.paths.schedule import PathRenderer

    for precision in PRECISIONS:
        settings = RenderSettings(**PATH, precision=precision, device=device)
        for opacity in (1.0, 0.6):
            path_frames(rec, f"opacity{opacity}/{precision}", PathRenderer(path_scenes(opacity), settings))
    settings = RenderSettings(**PATH, precision="float32", device=device)
    path_frames(rec, "cross-fade/float32", PathRenderer(path_scenes(0.6), settings, warp=False), (1,))
    path_frames(rec, "thesis-area/float32", PathRenderer(path_scenes(0.6, lensing="thesis-area"), settings), (1,))
    path_frames(rec, "texture/float32", PathRenderer(path_scenes(0.6, mode="texture", texture=TEXTURE), settings), (1,))
    wide = RenderSettings(width=64, height=32, method="grid", projection="equirect", precision="float32", device=device)
    path_frames(rec, "equirect/float32", PathRenderer(path_scenes(0.6), wide), (1,))


def viewport(rec: Record, device: str) -> None:
    from kernels.viewport import View, ViewLattice, ViewportEngine

    lattice = ViewLattice(0.2, 16)
    looks = {"hole": None, "aside": look_matrix(8.0, -4.0, 2.0), "side": look_matrix(35.0, 10.0, 0.0), "away": look_matrix(180.0, 0.0, 0.0)}
    i, j = 20, 7  # the node nearest the thesis camera (r 50, θ 0.45π)
    r0, th0 = lattice.node(i, j)
    r1, th1 = lattice.node(i + 1, j + 1)
    places = {
        "node": (r0, th0),
        "edge": (math.exp(0.5 * (math.log(r0) + math.log(r1))), th0),  # between two nodes: two grids
        "cell": (math.exp(0.3 * math.log(r0) + 0.7 * math.log(r1)), 0.6 * th0 + 0.4 * th1),  # four grids
    }
    cases = [(f"opacity{o}/{p}", thesis(o), p, looks) for p in PRECISIONS for o in (1.0, 0.6)]
    cases.append(("texture/float32", thesis(0.6, mode="texture", texture=TEXTURE), "float32", {k: looks[k] for k in ("hole", "aside")}))
    cases.append(("thesis-area/float32", thesis(0.6, lensing="thesis-area"), "float32", {"hole": None}))
    for name, scene, precision, view_looks in cases:
        grid = RenderSettings(width=128, height=64, projection="equirect", precision=precision, device=device)
        eng = ViewportEngine(scene, grid, lattice, max_grids=8)
        try:
            eng.builder.stop()  # grids are built here, in order, and nothing else is built
            for node in ((i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)):
                eng.cache.put((eng.geo, node), eng.builder._build((eng.geo, node)))
            for pname, (r, th) in places.items():
                for lname, look in view_looks.items():
                    res = eng.update(View(r, th, 0.4, VIEW_W, VIEW_H, 50.0, look=look))
                    assert res.hit and len(res.nodes) == {"node": 1, "edge": 2, "cell": 4}[pname], (pname, res.nodes)
                    rec.add(f"view/{name}/{pname}/{lname}", {"beauty": eng.frame_host(linear=True), "display": eng.frame_host()})
        finally:
            eng.close()


MOVING = (0.12, -0.05, 0.35)  # β (e_r, e_θ, e_φ): towards the hole, up, along the disk's orbit


def moving(rec: Record, device: str) -> None:
    from kernels.viewport import View, ViewLattice, ViewportEngine

    cases = {
        "opaque": (thesis(), {}, {}),
        "see-through": (thesis(0.6), {}, {}),
        "see-through-aa16": (thesis(0.6), {"samples": 16}, {}),
        "opaque-aa16": (thesis(), {"samples": 16}, {}),
        "thesis-area": (thesis(0.6, lensing="thesis-area"), {}, {}),
        "see-through-point": (thesis(0.6), {}, {"background": "point"}),
        "magnify-sky": (thesis(0.6), {}, {"magnify_sky": True}),
        "equirect-see-through-aa16": (thesis(0.6), {"projection": "equirect", "samples": 16}, {}),
        "texture": (thesis(0.6, mode="texture", texture=TEXTURE), {}, {}),
    }
    for precision in PRECISIONS:
        for name, (scene, extra, options) in cases.items():
            if precision == "float64" and name not in ("see-through", "see-through-aa16"):
                continue
            scene.camera = replace(scene.camera, velocity=MOVING)
            settings = RenderSettings(**{**STILL, **extra}, precision=precision, device=device)
            lo, hi = default_levels(settings)
            res = render_grid(scene, settings, lo, hi, progress=None, **options)
            rec.add(f"moving/still/{name}/{precision}", {"beauty": res.beauty, **dict(sorted(res.aovs.items()))})
    lattice = ViewLattice(0.2, 16)
    i, j = 20, 7
    r0, th0 = lattice.node(i, j)
    r1, th1 = lattice.node(i + 1, j + 1)
    places = {
        "node": (r0, th0),
        "edge": (math.exp(0.5 * (math.log(r0) + math.log(r1))), th0),
        "cell": (math.exp(0.3 * math.log(r0) + 0.7 * math.log(r1)), 0.6 * th0 + 0.4 * th1),
    }
    looks = {"hole": None, "aside": look_matrix(8.0, -4.0, 2.0)}
    for precision, opacity in (("float32", 1.0), ("float32", 0.6), ("float64", 0.6)):
        grid = RenderSettings(width=128, height=64, projection="equirect", precision=precision, device=device)
        eng = ViewportEngine(thesis(opacity), grid, lattice, max_grids=8)
        try:
            eng.builder.stop()
            for node in ((i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)):
                eng.cache.put((eng.geo, node), eng.builder._build((eng.geo, node)))
            for pname, (r, th) in places.items():
                for lname, look in looks.items():
                    res = eng.update(View(r, th, 0.4, VIEW_W, VIEW_H, 50.0, look=look, velocity=MOVING))
                    assert res.hit and len(res.nodes) == {"node": 1, "edge": 2, "cell": 4}[pname], (pname, res.nodes)
                    key = f"moving/view/opacity{opacity}/{precision}/{pname}/{lname}"
                    rec.add(key, {"beauty": eng.frame_host(linear=True), "display": eng.frame_host()})
        finally:
            eng.close()


def compare(got: Record, want_path: str, before_arrays: str | None, prefixes: tuple[str, ...] = ()) -> int:
    """Counts of identical and differing channels (``prefixes``: only frames whose keys start so)."""
    with open(want_path) as f:
        want = {k: v for k, v in json.load(f)["frames"].items() if not prefixes or k.startswith(prefixes)}
    before = np.load(before_arrays) if before_arrays else None
    same, bad = 0, []
    for key, chans in want.items():
        for ch, h in chans.items():
            if got.hashes.get(key, {}).get(ch) == h:
                same += 1
            else:
                bad.append(f"{key}:{ch}")
    missing = [k for k in got.hashes if k not in want]
    print(f"{same} channels identical, {len(bad)} differ, of {sum(len(c) for c in want.values())} in {len(want)} frames"
          + (f"; {len(missing)} frames new" if missing else ""))  # fmt: skip
    for name in bad:
        line = f"  differs: {name}"
        if before is not None and name in before and name in got.arrays:
            a, b = before[name].astype(np.float64), got.arrays[name].astype(np.float64)
            if a.shape == b.shape:
                d = np.abs(a - b)
                rel = d / np.maximum(np.abs(a), 1e-30)
                line += f"  max|Δ| {d.max():.3g} (max relative {rel[d > 0].max() if d.any() else 0.0:.3g}), {int((d > 0).sum())} values"
        print(line)
    return 1 if bad else 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--only", choices=("stills", "paths", "viewport", "moving"), action="append", help="a part only (repeatable)")
    p.add_argument("--out", help="write the fingerprints here (JSON)")
    p.add_argument("--arrays", help="save the images here (npz)")
    p.add_argument("--compare", help="compare against this JSON; exit 1 on any difference")
    p.add_argument("--arrays-before", help="the images saved with the JSON compared against: report the differences' size")
    args = p.parse_args(argv)
    install_shipped_kernels(args.device)
    rec = Record(keep=bool(args.arrays))
    parts = {"stills": stills, "paths": paths, "viewport": viewport, "moving": moving}
    for name in args.only or parts:
        parts[name](rec, args.device)
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"device": args.device, "frames": rec.hashes}, f, indent=1)
    if args.arrays:
        np.savez_compressed(args.arrays, **rec.arrays)
    if args.compare:
        prefixes = tuple({"stills": "still/", "paths": "path/", "viewport": "view/", "moving": "moving/"}[n] for n in args.only or ())
        return compare(rec, args.compare, args.arrays_before, prefixes)
    return 0


if __name__ == "__main__":
    sys.exit(main())
