"""Celestial sky: equirectangular images indexed by (θ∞, φ∞), and built-in procedural skies.

Convention: u = φ∞/2π, v = θ∞/π, row 0 at θ∞ = 0 (the spin axis' north). Images are linear,
scene-referred RGB float32 arrays of shape (H, W, 3).
"""

from __future__ import annotations

import functools
import math
import os

import numpy as np

BUILTIN_SKIES = ("stars", "grid", "black")


class SkyError(ValueError):
    """The sky image could not be read or has an unusable shape."""


def load_sky(source: str | os.PathLike | np.ndarray | None, height: int = 1024) -> np.ndarray:
    """Return the sky as float32 (H, W, 3) linear RGB.

    ``source`` is an array, a file readable by OpenImageIO (EXR/HDR/PNG/JPEG...), the name of a
    built-in sky (``stars``, ``grid``, ``black``, ``blackbody:T[:Y]``, optionally prefixed
    ``builtin:``), or None for the default star field.
    """
    if source is None:
        return star_field(height)
    if isinstance(source, np.ndarray):
        return _as_rgb(source, "sky array")
    name = os.fspath(source)
    key = name.removeprefix("builtin:")
    if key in BUILTIN_SKIES and not os.path.exists(name):
        return {"stars": star_field, "grid": coordinate_grid, "black": _black}[key](height)
    if is_blackbody_sky(key) and not os.path.exists(name):
        return blackbody_sky(key, height)[0]
    return _as_rgb(read_image(name), name)


def read_image(path: str) -> np.ndarray:
    """Read an image with OpenImageIO as float32 (H, W, C); PNG/JPEG are linearised (sRGB)."""
    if not os.path.isfile(path):
        raise SkyError(f"sky image not found: {path}")
    import OpenImageIO as oiio  # imported lazily: Blender ships its own build

    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise SkyError(f"cannot read sky image {path}: {oiio.geterror() or 'unsupported format'}")
    try:
        spec = inp.spec()
        pixels = inp.read_image(0, 0, 0, spec.nchannels, "float")
        colorspace = spec.get_string_attribute("oiio:ColorSpace", "").lower()
    finally:
        inp.close()
    if pixels is None:
        raise SkyError(f"cannot read sky image {path}: {oiio.geterror()}")
    pixels = np.asarray(pixels, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels)
    if "srgb" in colorspace or path.lower().endswith((".png", ".jpg", ".jpeg")):
        pixels = srgb_to_linear(pixels)
    return pixels


def _as_rgb(img: np.ndarray, what: str) -> np.ndarray:
    img = np.asarray(img, dtype=np.float32)
    if img.ndim == 2:
        img = img[:, :, None]
    if img.ndim != 3 or img.shape[0] < 2 or img.shape[1] < 2 or img.shape[2] < 1:
        raise SkyError(f"{what}: expected an (H, W, C) image, got shape {img.shape}")
    if img.shape[2] < 3:
        img = np.repeat(img[:, :, :1], 3, axis=2)
    img = np.ascontiguousarray(img[:, :, :3])
    if not np.all(np.isfinite(img)):
        raise SkyError(f"{what}: contains NaN or Inf pixels")
    return img


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """Inverse sRGB transfer function. [sRGB] §5.2."""
    c = np.clip(c, 0.0, None)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)


def _directions(height: int) -> tuple[np.ndarray, np.ndarray]:
    width = 2 * height
    theta = (np.arange(height) + 0.5) / height * np.pi
    phi = (np.arange(width) + 0.5) / width * 2.0 * np.pi
    return np.meshgrid(theta, phi, indexing="ij")


def _black(height: int) -> np.ndarray:
    return np.zeros((height, 2 * height, 3), np.float32)


def _cached(fn):
    """Memoise a built-in sky generator (deterministic, ~1 s of numpy at 2048×1024); callers get a
    read-only view, so a cached image cannot be changed by accident."""
    cached = functools.lru_cache(maxsize=4)(fn)

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        img = cached(*args, **kwargs)
        view = img.view()
        view.flags.writeable = False
        return view

    return wrapper


@_cached
def coordinate_grid(height: int = 1024, spacing_deg: float = 10.0) -> np.ndarray:
    """Lines of constant θ∞ and φ∞ every ``spacing_deg`` on quadrant-coloured backgrounds.

    Shows the lensing map directly: each quadrant of φ∞ has its own tint, the north and south
    hemispheres differ in brightness, lines are about two pixels wide.
    """
    theta, phi = _directions(height)
    step = np.radians(spacing_deg)
    px = np.pi / height  # angular pixel size
    dt = np.abs((theta + 0.5 * step) % step - 0.5 * step)
    dp = np.abs((phi + 0.5 * step) % step - 0.5 * step) * np.sin(theta)
    line = np.clip(1.5 - np.minimum(dt, dp) / px, 0.0, 1.0)
    quadrant = (phi // (0.5 * np.pi)).astype(int) % 4
    tints = np.array([[0.9, 0.25, 0.2], [0.2, 0.7, 0.25], [0.25, 0.35, 0.9], [0.85, 0.75, 0.2]])
    base = tints[quadrant] * np.where(theta < 0.5 * np.pi, 0.35, 0.18)[..., None]
    img = base * (1.0 - line[..., None]) + line[..., None]
    return img.astype(np.float32)


@_cached
def star_field(height: int = 1024, n_stars: int = 9000, seed: int = 7) -> np.ndarray:
    """Deterministic star field with a faint galactic band, uniform over the sphere.

    Star brightness follows a power law (many faint, few bright), colours span blackbody-like
    tints; each star is a small Gaussian splat widened by 1/sinθ in φ to stay round on the sky.
    """
    return _star_field(height, n_stars, seed)[0]


@_cached
def star_field_temperature(height: int = 1024, n_stars: int = 9000, seed: int = 7) -> np.ndarray:
    """(H, W) float32 colour temperature (K) of :func:`star_field`'s texels: each star, the band
    and the background are black bodies of the temperature nearest their tint in chromaticity
    (:func:`tint_temperature`), and a texel's is the luminance-weighted mean of what it holds
    (a moving camera shifts their colours to g·T, docs/MOTION.md)."""
    return _star_field(height, n_stars, seed, temperature=True)[1]


BAND_TINT = (1.0, 0.92, 0.8)
BACKGROUND = (0.0006, 0.0007, 0.001)
STAR_TINTS = ((1.0, 0.75, 0.55), (1.0, 0.9, 0.8), (1.0, 1.0, 1.0), (0.75, 0.85, 1.0))
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])  # [sRGB] the Y row of linear sRGB → XYZ


def _star_field(height: int, n_stars: int, seed: int, temperature: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
    """(image, its colour temperature map or None) of :func:`star_field`."""
    rng = np.random.default_rng(seed)
    width = 2 * height
    theta, phi = _directions(height)
    # Galactic band: a great circle tilted by 60° to the equator, with soft mottling.
    n = np.array([np.sin(np.radians(60.0)), 0.0, np.cos(np.radians(60.0))])
    d = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], -1)
    lat = np.arcsin(np.clip(d @ n, -1.0, 1.0))
    mottle = 0.6 + 0.4 * np.sin(3.0 * phi + 2.0 * np.cos(5.0 * theta)) * np.cos(7.0 * theta - phi)
    band = 0.012 * np.exp(-((lat / 0.18) ** 2)) * mottle
    img = np.empty((height, width, 3), np.float32)
    img[...] = (band[..., None] * np.array(BAND_TINT) + np.array(BACKGROUND))

    # Stars uniform on the sphere.
    cos_t = rng.uniform(-1.0, 1.0, n_stars)
    st_theta = np.arccos(cos_t)
    st_phi = rng.uniform(0.0, 2.0 * np.pi, n_stars)
    flux = 0.02 * rng.pareto(1.6, n_stars) + 0.01
    tint = np.array(STAR_TINTS)
    kind = rng.integers(0, len(tint), n_stars)
    colour = tint[kind] * flux[:, None]

    sigma_px = 0.8
    rows = st_theta / np.pi * height - 0.5
    cols = st_phi / (2.0 * np.pi) * width - 0.5
    stretch = 1.0 / np.maximum(np.sin(st_theta), 0.15)  # stars near the poles stay slightly oval
    half_w = np.ceil(3.0 * sigma_px * stretch).astype(int)
    offs = np.arange(-3, 4)
    # Splat on a (7 × K) window per star, K large enough for the widest stretch.
    k = int(min(half_w.max(), width // 4))
    ocol = np.arange(-k, k + 1)
    rr = np.rint(rows)[:, None, None].astype(int) + offs[None, :, None]
    cc = np.rint(cols)[:, None, None].astype(int) + ocol[None, None, :]
    dy = rr - rows[:, None, None]
    dx = (cc - cols[:, None, None]) / stretch[:, None, None]
    w = np.exp(-0.5 * (dx * dx + dy * dy) / sigma_px**2)
    w *= np.abs(ocol)[None, None, :] <= half_w[:, None, None]
    w /= w.sum(axis=(1, 2), keepdims=True)
    valid = (rr >= 0) & (rr < height)
    rr_b, cc_b = np.broadcast_arrays(rr, cc % width)
    sel = valid & (w > 1e-6)
    for c in range(3):
        np.add.at(img[:, :, c], (rr_b[sel], cc_b[sel]), (w * colour[:, c, None, None])[sel])
    if not temperature:
        return img, None
    t_band, t_bg = tint_temperature(BAND_TINT), tint_temperature(BACKGROUND)
    y_band = band * float(LUMINANCE @ BAND_TINT)
    y_bg = float(LUMINANCE @ BACKGROUND)
    num = y_band * t_band + y_bg * t_bg
    den = y_band + y_bg
    y_star = colour @ LUMINANCE
    t_star = np.array([tint_temperature(t) for t in STAR_TINTS])[kind]
    np.add.at(num, (rr_b[sel], cc_b[sel]), (w * (y_star * t_star)[:, None, None])[sel])
    np.add.at(den, (rr_b[sel], cc_b[sel]), (w * y_star[:, None, None])[sel])
    return img, (num / den).astype(np.float32)


@functools.lru_cache(maxsize=64)
def tint_temperature(rgb: tuple[float, float, float]) -> float:
    """The temperature (K) of the black body whose linear sRGB chromaticity (r, g, b)/(r + g + b)
    is nearest that of ``rgb``, on kernels/color.blackbody_lut's nodes from 1000 K to 40000 K."""
    log10T, chroma, _ = _blackbody_nodes()
    t = np.asarray(rgb, np.float64) / float(np.sum(rgb))
    return float(10.0 ** log10T[np.argmin(((chroma - t) ** 2).sum(-1))])


@functools.lru_cache(maxsize=1)
def _blackbody_nodes():
    from . import color

    log10T, rgb, log10Y = color.blackbody_lut(1000.0, 40000.0, 4096)
    return log10T, rgb / rgb.sum(-1, keepdims=True), log10Y


def blackbody_sky(spec: str, height: int = 1024) -> tuple[np.ndarray, float]:
    """The uniform sky ``blackbody:T`` or ``blackbody:T:Y``: every direction the colour of a black
    body at T K (linear sRGB, kernels/color.py) with luminance Y (default 1, the disk's peak at
    automatic exposure). Returns (image, T). SkyError for a bad T or Y."""
    parts = spec.split(":")
    try:
        if len(parts) not in (2, 3) or parts[0] != "blackbody":
            raise ValueError
        T = float(parts[1])
        Y = float(parts[2]) if len(parts) == 3 else 1.0
    except ValueError:
        raise SkyError(f"a blackbody sky is blackbody:T or blackbody:T:Y (K, luminance), got {spec!r}") from None
    if not (math.isfinite(T) and 100.0 <= T <= 1.0e6) or not (math.isfinite(Y) and Y >= 0.0):
        raise SkyError(f"{spec!r}: T must lie in 100..1e6 K and the luminance Y be >= 0")
    from . import color

    rgb = color.blackbody_linear_srgb(T)
    rgb = np.asarray(rgb, np.float64) / float(LUMINANCE @ rgb) * Y
    img = np.empty((height, 2 * height, 3), np.float32)
    img[...] = rgb.astype(np.float32)
    return img, T


def is_blackbody_sky(name: str) -> bool:
    return name.removeprefix("builtin:").startswith("blackbody:")


def load_sky_temperature(source, height: int = 1024) -> np.ndarray | None:
    """(H, W) float32 colour temperature (K) of the texels of ``source`` as :func:`load_sky`
    makes it, where it has one: the built-in stars (:func:`star_field_temperature`) and a
    blackbody sky (its T); None for any other (an image sky keeps its hue, docs/MOTION.md)."""
    if source is None:
        return star_field_temperature(height)
    if isinstance(source, np.ndarray):
        return None
    name = os.fspath(source)
    key = name.removeprefix("builtin:")
    if os.path.exists(name):
        return None
    if key == "stars":
        return star_field_temperature(height)
    if is_blackbody_sky(key):
        _, T = blackbody_sky(key, height)
        return np.full((height, 2 * height), T, np.float32)
    return None
