"""bench/tiers.py's quality.json: a device kind's own tiers (``--device-tiers``) are added beside
the file's without touching them; the file's own kind is refused; measurements of that kind are
replaced, the others kept. From made-up measurements (no rendering)."""

from __future__ import annotations

import pytest

from bench import tiers as bt
from kernels.quality import TIERS
from kernels.scene import ValidationError


def _report(device, ms, reverse=False):
    """Made-up measurements: slower candidates err less; ``reverse``: in the opposite order of the
    candidates (another device's ladder)."""
    cands = list(bt.CANDIDATES + bt.PER_PIXEL_CANDIDATES)
    if reverse:
        cands.reverse()
    rows = [{"knobs": dict(k), "wall_ms": ms * (i + 1), "error": {"srgb_mean_abs": 0.5 / (i + 1) / 255, "fate_mismatch_off_edge": 0.0}}
            for i, k in enumerate(cands)]  # fmt: skip
    shots = [{"shot": s, "width": w, "height": h, "projection": p, "scene": s, "rows": rows, "reference": {"wall_ms": 1e6}}
             for s, w, h, p in (("camera", 1952, 1112, "pinhole"), ("sky", 4096, 2048, "equirect"))]  # fmt: skip
    return {"device": device, "card": device.upper(), "commit": "abc", "created": "now", "shots": shots}


def test_device_tiers_join_the_file_and_keep_its_own():
    cpu = _report("cpu", 1000.0)
    base = bt.quality_file(cpu, bt.derive(cpu["shots"]))
    gpu = _report("cuda:0", 10.0, reverse=True)
    derived = bt.derive(gpu["shots"])
    assert derived != bt.derive(cpu["shots"])
    q = bt.quality_file(gpu, derived, base, device_tiers=True)
    assert q["presets"] == base["presets"] and q["derived_on"] == base["derived_on"]
    assert {n: p["knobs"] for n, p in q["by_device"]["cuda"]["presets"].items()} == {n: t["knobs"] for n, t in derived.items()}
    assert q["by_device"]["cuda"]["derived_on"]["device"] == "cuda:0"
    assert sorted((m["device"], m["shot"]) for m in q["measured"]) == [("cpu", "camera"), ("cpu", "sky"), ("cuda:0", "camera"), ("cuda:0", "sky")]
    for m in q["measured"]:  # each block holds its own device's tiers
        got = derived if m["device"] == "cuda:0" else bt.derive(cpu["shots"])
        rows = {bt._key(r["knobs"]): r for r in (gpu if m["device"] == "cuda:0" else cpu)["shots"][0 if m["shot"] == "camera" else 1]["rows"]}
        for name in TIERS[:-1]:
            assert m["tiers"][name]["wall_ms"] == rows[bt._key(got[name]["knobs"])]["wall_ms"], (m["device"], m["shot"], name)
    again = bt.quality_file(gpu, derived, q, device_tiers=True)  # derived again: its blocks replaced, not added
    assert len(again["measured"]) == 4
    with pytest.raises(ValidationError, match="derived on cpu"):
        bt.quality_file(_report("cpu", 1.0), derived, base, device_tiers=True)
    with pytest.raises(ValidationError, match="--quality-in"):
        bt.quality_file(gpu, derived, None, device_tiers=True)
