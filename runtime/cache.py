"""The on-disk cache of generated and compiled code.

``$XDG_CACHE_HOME/ptmc`` (default ``~/.cache/ptmc``), or ``$PTMC_CACHE_DIR``. Entries are
named by a content hash of what they were made from, written to a temporary file and
renamed into place (:mod:`ptmc.runtime.files`), so concurrent runs never see a partial
file and agree on the result. Nothing found there is trusted: a generated module is
compared with the text it should hold, a compiled library with the SHA-256 recorded when
it was built (``runtime/cbackend.py``), and an entry that does not match is made again.

A cache folder that cannot be created or written (a read-only disk, ``/proc/...``) is
replaced, for the rest of the process, by a temporary folder (removed at exit), with a
one-line note on stderr; the cache is an optimisation, never a reason to fail.
"""

from __future__ import annotations

import atexit
import errno
import importlib.util
import os
import shutil
import sys
import tempfile
from pathlib import Path
from types import ModuleType

from ..core.naming import file_stem
from .files import reason, write_atomic

__all__ = ["cache_dir", "load_module", "write_atomic"]


def configured_cache_dir() -> Path:
    """The cache folder the environment asks for (it may not exist yet)."""
    root = os.environ.get("PTMC_CACHE_DIR")
    if root:
        return Path(root)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "ptmc"


def cache_dir() -> Path:
    """The cache folder, created if missing; a temporary one when it cannot be used."""
    path = configured_cache_dir()
    try:
        path.mkdir(parents=True, exist_ok=True)
        if not os.access(path, os.W_OK | os.X_OK):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(path))
    except OSError as err:
        return fallback_dir(path, err)
    return path


def fallback_dir(configured: Path, err: OSError) -> Path:
    """The temporary cache folder that replaces ``configured`` for the rest of this
    process, since ``err`` (creating it or writing there failed); the first time, a note on
    stderr says why."""
    key = str(configured)
    if key not in _FALLBACKS:
        path = Path(tempfile.mkdtemp(prefix="ptmc-cache-"))
        atexit.register(shutil.rmtree, path, ignore_errors=True)
        print(f"ptmc: note: cannot use the cache folder {configured} ({reason(err)}); using "
              f"{path} for this run (set PTMC_CACHE_DIR to a writable folder)",
              file=sys.stderr)
        _FALLBACKS[key] = path
    return _FALLBACKS[key]


_FALLBACKS: dict[str, Path] = {}  # configured cache folder → its temporary replacement


def load_module(source: str, key: str, name: str) -> ModuleType:
    """Import generated Python source from the cache (written there first if missing or
    different). ``name`` is the model name; its file stem is capped in length."""
    stem = f"{file_stem(name)}_{key}"
    module_name = f"_ptmc_generated_{stem}"
    if module_name in sys.modules:
        return sys.modules[module_name]
    path = cache_dir() / f"{stem}.py"
    if not _holds(path, source):
        try:
            write_atomic(path, source)
        except OSError as err:  # e.g. the disk is full: the module does not need the file
            path = fallback_dir(path.parent, err) / path.name
            write_atomic(path, source)
    # compiled from the text just checked, not from a __pycache__ file nobody verified
    code = compile(source, str(path), "exec", dont_inherit=True)
    spec = importlib.util.spec_from_loader(module_name, loader=None, origin=str(path))
    module = importlib.util.module_from_spec(spec)
    module.__file__ = str(path)
    exec(code, module.__dict__)
    sys.modules[module_name] = module
    return module


def _holds(path: Path, text: str) -> bool:
    """Whether the file at ``path`` holds exactly ``text``."""
    try:
        return path.read_text(encoding="utf-8") == text
    except (OSError, UnicodeDecodeError):
        return False
