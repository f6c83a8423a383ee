"""Kerr Black Hole extension root: registration is delegated to :mod:`.kerr_addon`.

(The repository root is the extension root; ``kernels/`` next to this file is the engine.)
"""


def register():
    from .kerr_addon import register as _register

    _register()


def unregister():
    from .kerr_addon import unregister as _unregister

    _unregister()
