"""The on-disk cache of generated and compiled code.

``$XDG_CACHE_HOME/ptmc`` (default ``~/.cache/ptmc``), or ``$PTMC_CACHE_DIR``. Entries are
named by a content hash of what they were made from, written to a temporary file and
renamed into place (:mod:`ptmc.runtime.files`), so concurrent runs never see a partial
file and agree on the result.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path
from types import ModuleType

from ..compiler.emit_c import file_stem
from .files import write_atomic

__all__ = ["cache_dir", "load_module", "write_atomic"]


def cache_dir() -> Path:
    root = os.environ.get("PTMC_CACHE_DIR")
    if root:
        path = Path(root)
    else:
        base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        path = Path(base) / "ptmc"
    path.mkdir(parents=True, exist_ok=True)
    return path


def load_module(source: str, key: str, name: str) -> ModuleType:
    """Import generated Python source from the cache (written there first if missing).
    ``name`` is the model name; its file stem is capped in length."""
    stem = f"{file_stem(name)}_{key}"
    path = cache_dir() / f"{stem}.py"
    if not path.exists() or path.read_text() != source:
        write_atomic(path, source)
    module_name = f"_ptmc_generated_{stem}"
    if module_name in sys.modules:
        return sys.modules[module_name]
    spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    sys.modules[module_name] = module
    return module
