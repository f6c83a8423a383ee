"""Blender side of the Kerr black-hole renderer: properties, operators, panels, handlers, preview.

The engine (``kernels.api``) is imported in one place, :mod:`.engine`, lazily on the first bake,
so registering the add-on stays fast and does not load Warp; in the UI, :mod:`.warmup` then loads
(or compiles) the kernels on a background thread a moment after the add-on is enabled. The
Blender modules are imported by :func:`register`, so that the farm's steps (``python -m
kerr_addon``) import without ``bpy``.
"""

from __future__ import annotations


def _modules():
    from . import handlers, operators, panels, preview, properties, warmup
    from .farm import scene as farm

    return (properties, operators, farm, panels, handlers, preview, warmup)


def register() -> None:
    for module in _modules():
        module.register()


def unregister() -> None:
    for module in reversed(_modules()):
        module.unregister()
