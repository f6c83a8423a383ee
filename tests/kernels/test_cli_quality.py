"""``render --quality``: the tier sets every knob it names, and a knob given on the command line
wins over the tier wherever it stands (kernels/quality.py, kernels/cli.py).

The tiers here are made up for the test (every knob at a value that is neither the engine's nor
the command line's default, ``min_level = 0`` among them), so the test checks the rule, not the
shipped tiers' values. The settings are the ones the render receives: ``api.render`` is replaced
by a stand-in that keeps them (nothing is traced). The tiers' precisions and tolerances are ones
the precision rule keeps at this size (kernels/autoprecision.py; a tier's unsafe precision would
be replaced), and a tolerance left to the engine arrives as the precision's default."""

from __future__ import annotations

import pytest

from kernels import cli, quality
from kernels.scene import DEFAULT_TOLERANCE

TIER = {"method": "grid", "precision": "float32", "tolerance": 1e-6, "samples": 9, "min_level": 0, "max_level": 4, "deform_bound": 0.0123}
BARE = {"method": "grid", "precision": "float32"}  # the rest left to the engine (samples: 1, not the command line's 16)
# An explicit value per knob, unlike the tier's: flag, its text, the setting it gives.
EXPLICIT = {
    "method": ("--method", "pixel", "pixel"), "precision": ("--precision", "float64", "float64"),
    "tolerance": ("--tolerance", "1e-5", 1e-5), "samples": ("--samples", "4", 4), "min_level": ("--min-level", "2", 2),
    "max_level": ("--max-level", "5", 5), "deform_bound": ("--deform-bound", "0.05", 0.05),
}  # fmt: skip
BASE = ["render", "--width", "64", "--height", "32", "--device", "cpu", "--out", "unused.exr"]


class Rendered(Exception):
    """Raised by the stand-in for ``api.render`` with the settings it was given."""


@pytest.fixture
def tiers(monkeypatch):
    table = {"presets": {name: {"knobs": dict(TIER)} for name in quality.TIERS}}
    table["presets"]["draft"]["knobs"] = dict(BARE)
    monkeypatch.setitem(quality._tables, quality.QUALITY_PATH, table)

    def render(scene, settings, **kw):
        raise Rendered(settings)

    monkeypatch.setattr(cli.api, "render", render)


def settings_of(argv):
    with pytest.raises(Rendered) as got:
        cli.main(argv)
    return got.value.args[0]


def _knobs(settings) -> dict:
    return {k: getattr(settings, k) for k in quality.KNOBS}


def test_the_tier_sets_every_knob_it_names(tiers, capsys):
    assert _knobs(settings_of(BASE + ["--quality", "final"])) == TIER
    assert _knobs(settings_of(BASE + ["--quality", "draft"])) == {**{k: None for k in quality.KNOBS}, **BARE, "samples": 1, "tolerance": DEFAULT_TOLERANCE["float32"]}


@pytest.mark.parametrize("knob", list(EXPLICIT))
def test_an_explicit_flag_wins_over_the_tier_in_any_order(tiers, capsys, knob):
    flag, text, value = EXPLICIT[knob]
    want = {**TIER, knob: value}
    if knob == "method":  # a per-pixel render: the tier's grid knobs are the tier's, not the user's (kept, unread)
        want = {**TIER, "method": "pixel"}
    for argv in (
        BASE + ["--quality", "final", flag, text],
        BASE + [flag, text, "--quality", "final"],
        [BASE[0], flag, text] + BASE[1:] + ["--quality", "final"],  # right after the command
        BASE + ["--quality=final", f"{flag}={text}"],
        BASE + [f"{flag}={text}", "--quality", "final"],
    ):
        assert _knobs(settings_of(argv)) == want, argv


def test_two_explicit_flags_and_the_tier_for_the_rest(tiers, capsys):
    argv = BASE + ["--samples", "4", "--quality", "final", "--min-level", "2"]
    assert _knobs(settings_of(argv)) == {**TIER, "samples": 4, "min_level": 2}


def test_min_level_0_from_the_command_line_is_level_0(tiers, capsys):
    argv = BASE + ["--quality", "draft", "--min-level", "0"]
    s = settings_of(argv)
    assert s.min_level == 0 and s.max_level is None


def test_an_explicit_precision_is_kept_where_the_tiers_own_is_replaced(tiers, capsys, monkeypatch):
    """A tier's precision is a default the precision rule may raise for the camera; one given on the
    command line is the user's: kept, with a warning (kernels/autoprecision.py). float32 at 1e-3
    moves a 4096x2048 sky by more than half a pixel at r = 50 (safe at 64x32)."""
    big = ["render", "--width", "4096", "--height", "2048", "--device", "cpu", "--out", "unused.exr"]
    table = quality._tables[quality.QUALITY_PATH]
    table["presets"]["reference"]["knobs"] = {"method": "pixel", "precision": "float32", "tolerance": 1e-3}
    small = settings_of(BASE + ["--quality", "reference"])
    assert (small.precision, small.tolerance) == ("float32", 1e-3)  # safe here: kept
    raised = settings_of(big + ["--quality", "reference"])
    assert (raised.precision, raised.tolerance) != ("float32", 1e-3)
    capsys.readouterr()
    for argv in (big + ["--quality", "reference", "--precision", "float32"], big + ["--precision", "float32", "--quality", "reference"]):
        kept = settings_of(argv)
        assert (kept.precision, kept.tolerance) == ("float32", 1e-3), argv
        assert "warning:" in capsys.readouterr().err


def _block(shot, width, height, device, wall_ms, err_255):
    projection = "equirect" if shot == "sky" else "pinhole"
    tiers = {name: {"wall_ms": wall_ms * (i + 1), "srgb_mean_abs": err_255 / (i + 1) / 255.0} for i, name in enumerate(quality.TIERS)}
    return {"shot": shot, "width": width, "height": height, "device": device, "projection": projection, "tiers": tiers}


def test_a_tiers_summary_line_is_its_measurement(monkeypatch):
    """The one line the panel and the CLI show: the tier's time and mean error measured on the
    block nearest the image (a camera view's with a camera view's, then the nearest pixel count) of
    this device kind, and where; another kind's block only where this kind was never measured, and
    it says so."""
    measured = [_block("camera", 1952, 1112, "cpu", 3200.0, 0.06), _block("sky", 4096, 2048, "cpu", 7100.0, 0.03),
                _block("sky", 1024, 512, "cpu", 500.0, 0.16)]  # fmt: skip
    table = {"presets": {name: {"knobs": dict(TIER)} for name in quality.TIERS}, "measured": measured}
    monkeypatch.setitem(quality._tables, quality.QUALITY_PATH, table)
    assert quality.summary("draft", 1952, 1112, "cpu", "pinhole") == "3.2 s for 1952x1112 camera view on cpu, error 0.06/255 mean"
    assert quality.summary("preview", 4000, 2000, "cpu", "equirect") == "14 s for 4096x2048 sky on cpu, error 0.01/255 mean"
    assert quality.summary("final", 900, 450, "cpu", "equirect") == "1.5 s for 1024x512 sky on cpu, error 0.05/255 mean"
    assert quality.summary("draft", 640, 360, "cpu", "pinhole").endswith("1952x1112 camera view on cpu, error 0.06/255 mean")
    assert quality.summary("reference", 4096, 2048, "cuda:0", "equirect") == \
        "28 s for 4096x2048 sky on cpu (not measured on this device), error 0 (it is the reference)"
    table["measured"] = measured + [_block("sky", 4096, 2048, "cuda:0", 40.0, 0.03)]
    assert quality.summary("draft", 1920, 1080, "cuda:0", "pinhole") == "0.04 s for 4096x2048 sky on cuda:0, error 0.03/255 mean"
    with pytest.raises(ValueError, match="unknown quality tier"):
        quality.knobs("best")


GPU_TIER = {"method": "pixel", "precision": "float64", "tolerance": 1e-9, "samples": 25, "min_level": None, "max_level": None, "deform_bound": None}


def test_a_device_kind_with_tiers_of_its_own_gets_them(tiers):
    """by_device (bench/tiers.py --device-tiers): a CUDA device's tiers are its own, the CPU's stay
    the file's; a kind the file has none for gets the file's."""
    assert quality.knobs("final", device="cuda:0") == TIER  # no GPU tiers in the file yet
    table = quality._tables[quality.QUALITY_PATH]
    table["by_device"] = {"cuda": {"presets": {name: {"knobs": dict(GPU_TIER)} for name in quality.TIERS}}}
    for device in ("cuda", "cuda:0", "cuda:1"):
        assert quality.knobs("final", device=device) == GPU_TIER, device
    for device in ("cpu", None):
        assert quality.knobs("final", device=device) == TIER, device
    assert quality.describe("final", device="cuda:0") == "one geodesic per pixel, float64 at tolerance 1e-09, up to 25 rays per edge pixel"


def test_the_command_lines_tier_is_the_one_of_the_device_it_renders_on(tiers, monkeypatch):
    """``--quality`` takes the tiers of the device the render resolves to (Auto: the first GPU)."""
    table = quality._tables[quality.QUALITY_PATH]
    table["by_device"] = {"cuda": {"presets": {name: {"knobs": dict(GPU_TIER)} for name in quality.TIERS}}}
    seen = []

    class Variant:
        def __init__(self, device):
            self.device = device

    def resolve(device=None, precision=None):
        seen.append(device)
        return Variant("cuda:0" if device in (None, "auto", "cuda", "cuda:0") else "cpu")

    monkeypatch.setattr(cli.api, "resolve_variant", resolve)
    for argv, want in ((["render", "--quality", "final"], GPU_TIER), (["render", "--quality", "final", "--device", "cpu"], TIER),
                       (["render", "--quality", "final", "--device", "cuda:0", "--samples", "3"], {**GPU_TIER, "samples": 3})):  # fmt: skip
        args = cli.make_parser().parse_args(argv)
        cli.apply_quality(args, argv)
        assert _knobs(cli.build_settings(args)) == want, argv
    assert seen == [None, "cpu", "cuda:0"]
