"""gymnax, imported without its render-only plotting imports.

gymnax imports every env module, and its Pong, Catch and MetaMaze import pyplot and seaborn at
the top for rendering only: ~3 s of a run's start-up. While gymnax imports, those names are
stand-ins that import the real module on first use; afterwards the real ones import as usual.
(importlib's LazyLoader does not do: `import x` itself reads x.__spec__ and runs it.)
"""

from __future__ import annotations

import importlib
import sys
import types

_RENDER_ONLY = ("matplotlib.pyplot", "seaborn")


class _OnFirstUse(types.ModuleType):
    def __getattr__(self, attr):
        return getattr(importlib.import_module(self.__name__), attr)


def gymnax():
    """The gymnax module."""
    if "gymnax" in sys.modules:
        return sys.modules["gymnax"]
    stand_ins = [n for n in _RENDER_ONLY if n not in sys.modules]
    sys.modules.update({n: _OnFirstUse(n) for n in stand_ins})
    try:
        import gymnax
    finally:
        for n in stand_ins:
            if isinstance(sys.modules.get(n), _OnFirstUse):
                del sys.modules[n]
    return gymnax
