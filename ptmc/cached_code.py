"""The generated code of a model with a cache entry (``ptmc/model_cache.py``).

The numpy module's source and the C files are taken from the entry when it holds them;
otherwise they are generated from the model's equations, as :class:`~ptmc.simulation.
Compiled` does, and added to the entry. Either way the numpy module and the C library are
then loaded through their own verified caches (``runtime/cache.py``,
``runtime/cbackend.py``), so an unchanged model simulates without any symbolic work.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cached_property
from typing import TYPE_CHECKING

from .runtime.cache import load_module
from .simulation import Compiled, _identifier

if TYPE_CHECKING:
    from .compiler.equations import Equations
    from .model_cache import Entry


class CachedCompiled(Compiled):
    """:class:`~ptmc.simulation.Compiled` whose generated sources come from a cache entry.

    ``equations`` builds the model's equations (only called when a source must be made);
    ``name`` is the model name, which names the module and the library.
    """

    def __init__(self, name: str, entry: Entry, equations: Callable[[], Equations]):
        # Compiled.__init__ is not called: ``eqs`` is made on demand instead
        self._name = name
        self._entry = entry
        self._make_equations = equations

    @property
    def eqs(self) -> Equations:  # type: ignore[override]
        """The model's equations (built, or read back, on first use)."""
        return self._make_equations()

    @cached_property
    def _python(self) -> dict[str, str]:
        """{"source": the numpy module's text, "key": its cache key}."""
        found = self._entry.get("python")
        if isinstance(found, dict) and {"source", "key"} <= set(found):
            return found
        from .compiler.codegen import GENERATOR_VERSION
        from .compiler.emit_python import emit_python
        from .core.naming import content_hash
        source = emit_python(self.eqs)
        made = {"source": source, "key": content_hash(source, GENERATOR_VERSION)}
        self._entry.put(python=made)
        return made

    @cached_property
    def python_source(self) -> str:
        return self._python["source"]

    @cached_property
    def module(self):
        return load_module(self._python["source"], self._python["key"], _identifier(self._name))

    @cached_property
    def c_files(self) -> dict[str, str]:
        """The generated C files {name: text}."""
        return self._c["files"]

    @cached_property
    def _c(self) -> dict:
        """{"files": {name: text}, "generator": the generator's version}."""
        found = self._entry.get("c")
        if isinstance(found, dict) and {"files", "generator"} <= set(found):
            return found
        from .compiler.codegen import GENERATOR_VERSION
        from .compiler.emit_c import emit_c
        made = {"files": emit_c(self.eqs), "generator": GENERATOR_VERSION}
        self._entry.put(c=made)
        return made

    @cached_property
    def c_library(self):
        from .runtime.cbackend import CLibrary
        return CLibrary.build(self._c["files"], self._name, self._c["generator"])
