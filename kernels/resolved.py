"""The scene resolved once: every derived quantity that the tracer, the shading and the grid read.

``resolve`` computes the horizon, ISCO, photon-orbit radii, the disk's radii, the tracer's stop
and escape radii and the ISCO orbit's constants from a validated :class:`~kernels.scene.Scene`
for one variant; nothing downstream recomputes them from the raw scene.
"""

from __future__ import annotations

from dataclasses import dataclass

from .disk import emitter_angmom, emitter_energy
from .metric import photon_orbit_radius
from .scene import Scene, hole_radii
from .variant import Variant

R_ESCAPE_MIN = 1000.0  # rays beyond max(R_ESCAPE_MIN, 10 r_cam) have escaped (weak-field tail added)


@dataclass(frozen=True)
class Resolved:
    """A scene with its derived radii (units of M), traced with ``variant`` at ``tolerance``."""

    scene: Scene
    variant: Variant
    tolerance: float
    max_steps: int
    spin: float
    r_plus: float  # outer horizon
    r_isco: float  # innermost stable circular orbit along +φ (the disk's sense)
    r_photon_prograde: float  # circular photon orbits along and against +φ
    r_photon_retrograde: float
    disk_radii: tuple[float, float] | None  # (r_in, r_out) of the disk, None without one
    r_stop: float  # a ray inside r_stop has crossed the horizon
    r_escape: float  # a ray beyond r_escape has escaped
    e_isco: float  # E and L of the ISCO orbit (plunging gas)
    l_isco: float

    @property
    def has_disk(self) -> bool:
        return self.disk_radii is not None

    @property
    def r_in(self) -> float:
        """The disk's inner radius; 0 without a disk (the tracer's "no disk" is r_out < r_in)."""
        return self.disk_radii[0] if self.disk_radii is not None else 0.0

    @property
    def r_out(self) -> float:
        return self.disk_radii[1] if self.disk_radii is not None else -1.0

    @property
    def through(self) -> bool:
        """Trace through the disk (a see-through disk, ``Disk.opacity`` < 1, [Z23] §4.2.5)."""
        d = self.scene.disk
        return d is not None and float(d.opacity) < 1.0

    def radii(self) -> dict[str, float]:
        """The characteristic radii, for panels and metadata."""
        return {
            "r_plus": self.r_plus, "r_isco": self.r_isco, "r_photon_prograde": self.r_photon_prograde,
            "r_photon_retrograde": self.r_photon_retrograde, "r_stop": self.r_stop, "r_escape": self.r_escape,
        }  # fmt: skip


def resolve(scene: Scene, variant: Variant, tolerance: float | None = None, max_steps: int = 20000) -> Resolved:
    """Resolve ``scene`` (validated) for ``variant``; ``tolerance`` None: the precision's default."""
    a = float(scene.spin)
    r_cam = float(scene.camera.r)
    r_plus, r_isco = hole_radii(a)
    r_ph = photon_orbit_radius(abs(a), prograde=True)  # innermost photon orbit, co-rotating
    return Resolved(
        scene=scene,
        variant=variant,
        tolerance=variant.constants.default_tolerance if tolerance is None else float(tolerance),
        max_steps=int(max_steps),
        spin=a,
        r_plus=r_plus,
        r_isco=r_isco,
        r_photon_prograde=photon_orbit_radius(a, prograde=True),
        r_photon_retrograde=photon_orbit_radius(a, prograde=False),
        disk_radii=scene.disk_radii(r_isco),
        # No ray that reaches r_stop moving inwards can turn back: r_stop < r_ph, and below r_cam.
        r_stop=r_plus + 0.5 * min(r_ph - r_plus, r_cam - r_plus),
        r_escape=max(R_ESCAPE_MIN, 10.0 * r_cam),
        e_isco=float(emitter_energy(r_isco, a)),
        l_isco=float(emitter_angmom(r_isco, a)),
    )
