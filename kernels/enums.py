"""Every option of the engine as one ``IntEnum``: its user-facing names and its kernel values.

Each member's ``label`` is the string users write (``Scene``/``RenderSettings`` fields, the CLI,
EXR headers); its integer value is what kernels compare against. Kernels get the values as Warp
constants made from the enum by :func:`warp_constants` (e.g. ``ESCAPED, HORIZON, DISK, UNRESOLVED
= warp_constants(Fate)``), so a value is written exactly once, here.
"""

from __future__ import annotations

import enum

import warp as wp


class Option(enum.IntEnum):
    """An option with a user-facing label per member (lower case, ``_`` written ``-``)."""

    @property
    def label(self) -> str:
        return self.name.lower().replace("_", "-")

    @classmethod
    def labels(cls) -> tuple[str, ...]:
        """The users' names, in value order."""
        return tuple(m.label for m in cls)

    @classmethod
    def parse(cls, label: str) -> Option:
        """The member named ``label``; ValueError naming the choices otherwise."""
        for m in cls:
            if m.label == label:
                return m
        raise ValueError(f"{cls.__name__} must be one of {', '.join(cls.labels())}, got {label!r}")


class Fate(Option):
    """How a traced ray ended (the ``fate`` AOV)."""

    ESCAPED = 0
    HORIZON = 1
    DISK = 2
    UNRESOLVED = 3


class Projection(Option):
    """Camera projection (kernels/projection.py)."""

    EQUIRECT = 0
    PINHOLE = 1  # perspective: fov or lens over sensor, sensor fit, shift, pixel aspect
    FISHEYE_EQUIDISTANT = 2  # Cycles' panoramic camera: θ proportional to the radius (fov)
    FISHEYE_EQUISOLID = 3  # Cycles' panoramic camera: r = 2 f sin(θ/2) (lens over sensor)
    ORTHOGRAPHIC = 4  # parallel rays from a plane of origins (Blender's orthographic camera): per pixel


class SensorFit(Option):
    """Which image axis the sensor (or field of view) spans, as Blender's camera defines it:
    AUTO the larger of the frame's width and height (pixel aspect included)."""

    AUTO = 0
    HORIZONTAL = 1
    VERTICAL = 2


class Method(Option):
    """One geodesic per pixel, or the adaptive grid [VE21]."""

    PIXEL = 0
    GRID = 1


class DiskMode(Option):
    """Disk colouring: the artist modes, or the observed black body (docs/DISK.md)."""

    FLAT = 0
    GRID = 1
    TEXTURE = 2
    BLACKBODY = 3


class TemperatureModel(Option):
    PAGE_THORNE = 0  # [PT74] for the scene's spin, M, Ṁ
    THESIS = 1  # [Z23] Eq. 4.4, Schwarzschild


class Redshift(Option):
    EXACT = 0  # g = p·u_cam / p·u_em for the camera's ZAMO [Cun75]
    THESIS = 1  # [Z23] Eq. 4.5–4.8 (comparison only)
    NONE = 2


class Intensity(Option):
    PHYSICAL = 0  # radiance of B(gT) in cd/m² times the exposure
    THESIS_LOG = 1  # [Z23] Eq. 4.10


class Lensing(Option):
    COVERAGE = 0  # radiance conserved; the footprint sets coverage and filtering
    THESIS_AREA = 1  # [Z23] §4.1.5 area magnification as a brightness factor


class TextureFilter(Option):
    """Texture sampling: summed-area table over the pixel footprint ([Z23] §4.2.4), or bilinear."""

    FOOTPRINT = 0
    POINT = 1


class BlockState(Option):
    """State of a block of the adaptive grid (kernels/grid/)."""

    ABSENT = -1  # its parent is a leaf
    LEAF = 0
    REFINED = 1
    REFINED_DISK_EDGE = 2  # refined by a disk-edge rule ([Z23] §4.2.3)


def warp_constants(option: type[Option]) -> tuple:
    """One ``wp.constant`` per member, in definition order, for kernels to compare against."""
    return tuple(wp.constant(int(m)) for m in option)


__all__ = [
    "BlockState",
    "DiskMode",
    "Fate",
    "Intensity",
    "Lensing",
    "Method",
    "Option",
    "Projection",
    "Redshift",
    "SensorFit",
    "TemperatureModel",
    "TextureFilter",
    "warp_constants",
]
