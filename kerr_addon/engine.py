"""The add-on's one import of the engine: :func:`api` is ``kernels.api``, imported on first use.

Inside the installed extension the engine is the sibling package of ``kerr_addon`` (the
extension root is installed under a package name it does not choose, so the import is relative);
in tests, scripts and ``python -m kerr_addon`` on a checkout, ``kerr_addon`` is a top-level
package and the engine is ``kernels`` beside it on ``sys.path``. The engine is imported lazily, so
that registering the add-on stays fast and loads no Warp; before it is, Warp's kernel cache is
pointed at the extension's user directory (:func:`set_cache_env`). No ``bpy`` at import: the
farm's steps run from a plain Python.
"""

from __future__ import annotations

import os

_api = None


def api():
    """``kernels.api`` (module docstring), imported once with Warp's kernel cache set."""
    global _api
    if _api is None:
        set_cache_env()
        if extension_package() is not None:
            from ..kernels import api as module  # installed extension: <ext pkg>.kernels
        else:
            from kernels import api as module  # a checkout: the repository root on sys.path
        _api = module
    return _api


def extension_package() -> str | None:
    """``__package__`` of the extension root, or None when ``kerr_addon`` is not inside one."""
    return __package__.rpartition(".")[0] or None  # "<ext pkg>.kerr_addon" -> "<ext pkg>"


def set_cache_env() -> None:
    """Point Warp's kernel cache at the extension's user directory, unless the environment
    already chose one (``KERR_WARP_CACHE``: farms share one; docs/farm.md) or this is no
    extension (Warp's default cache). Read by kernels/__init__.py at import; main thread."""
    pkg = extension_package()
    if pkg is None or "KERR_WARP_CACHE" in os.environ:
        return
    import bpy  # an extension runs inside Blender

    try:
        os.environ["KERR_WARP_CACHE"] = bpy.utils.extension_path_user(pkg, path="warp_cache", create=True)
    except ValueError:  # loaded as a legacy add-on, not as an extension: Warp's default cache
        return


__all__ = ["api", "extension_package", "set_cache_env"]
