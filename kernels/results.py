"""What a render returns: :class:`RenderResult`, its AOV names, statistics and metadata."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .resolved import Resolved
from .scene import RenderSettings, describe
from .variant import device_name

AOV_NAMES = ("fate", "sky.theta", "sky.phi", "disk.r", "disk.phi", "steps", "hamiltonian", "disk.g", "disk.T")


@dataclass
class RenderResult:
    beauty: np.ndarray  # (H, W, 4) float32, linear scene-referred RGBA
    aovs: dict[str, np.ndarray]  # name -> (H, W) float32
    metadata: dict[str, Any] = field(default_factory=dict)
    stats: dict[str, Any] = field(default_factory=dict)


def to_host(arr) -> np.ndarray:
    """A host copy of a Warp array that the caller owns (on the CPU ``numpy()`` is a view of the
    device buffer, which a session reuses for its next frame)."""
    a = arr.numpy()
    return a.copy() if arr.device.is_cpu else a


def render_metadata(res: Resolved, settings: RenderSettings, disk_info: dict, stats: dict, **extra) -> dict:
    """The EXR-header/metadata dict shared by the per-pixel and grid renderers."""
    return {
        **describe(res.scene, settings, res.disk_radii),
        **extra,
        "variant": str(res.variant),
        "device_name": device_name(res.variant),
        "r_stop": res.r_stop,
        "r_escape": res.r_escape,
        **disk_info,
        "stats": stats,
    }


__all__ = ["AOV_NAMES", "RenderResult", "render_metadata", "to_host"]
