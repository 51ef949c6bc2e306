"""A module imported on first use, so that importing ptmc's command line stays light.

``np = lazy("numpy")`` at the top of a module that needs NumPy only inside its commands:
the first attribute access (``np.array``) imports it. ``ptmc --help`` then imports none of
the heavy libraries (tests/test_cli_speed.py checks that).
"""

from __future__ import annotations

import importlib
from types import ModuleType


class LazyModule:
    """Stands for a module until an attribute is asked for, then is that module's proxy."""

    def __init__(self, name: str):
        self._name = name
        self._module: ModuleType | None = None

    def __getattr__(self, attribute: str):
        if self._module is None:
            self._module = importlib.import_module(self._name)
        return getattr(self._module, attribute)


def lazy(name: str) -> LazyModule:
    """The module ``name``, imported when first used."""
    return LazyModule(name)
