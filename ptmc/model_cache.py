"""The cache of compiled models: what the pipeline made of a model, kept on disk by content.

Parsing, elaboration, assembly and reduction are pure functions of the model's text, the
files it includes, the CSV tables it reads, the parameter overrides and ptmc itself. Their
results, and later the model's generated Python and C, are kept in
``<cache folder>/models/<key>.entry`` (the cache folder of :mod:`ptmc.runtime.cache`), so a
command on an unchanged model does no symbolic work and imports no SymPy.

**Key**: the SHA-256 of the entry format, ptmc's version, a fingerprint of ptmc's own code
(the bytes of every file of its packages), the Python version, where lark and SymPy are
installed (path, size and time of their ``__init__``), the model reference as given and as
an absolute path, the working directory, the main file's text and the overrides (only plain
numbers and strings; other overrides are not cached).

**Files**: every other file that the compile read (included models, CSV tables) is
recorded in the entry with the SHA-256 of its bytes; before the entry is used each one is
read again, with the same rules as the compile, and compared. A changed, missing or
unreadable file makes the entry unusable: the model is compiled again.

**Integrity**, as for the compiled C libraries: an entry is written to a temporary file and
renamed into place (:func:`~ptmc.runtime.files.write_atomic`); its header records the
SHA-256 of itself and of each part, checked before anything is unpickled; an entry that
does not match, does not parse or does not unpickle is ignored and recomputed (and
replaced). The cache is an optimisation, never a reason to fail: a cache folder that cannot
be created or written means no caching, silently. The folder holds at most
:data:`MAX_ENTRIES` entries; beyond that the least recently used go.

Unpickling executes what the entry says, so the entry must come from ptmc: the folder is
the user's own cache folder, the same trust as the compiled libraries loaded from it.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import sys
from collections.abc import Mapping
from importlib.util import find_spec
from pathlib import Path
from typing import Any

from . import __version__

FORMAT = "ptmc-model-cache/1"
MAX_ENTRIES = 256  # entries kept in the folder; the least recently used beyond are removed
MAX_PART_BYTES = 64 * 2**20  # a part larger than this is not cached
SUFFIX = ".entry"
# ptmc's packages: a change to any file in them (code, grammar, bundled models) is a new key
PACKAGES = ("ptmc", "ptmc.core", "ptmc.elements", "ptmc.dsl", "ptmc.compiler", "ptmc.runtime",
            "ptmc.stdlib_models")
CODE_SUFFIXES = (".py", ".lark", ".ptm", ".c", ".h")
LIBRARIES = ("lark", "sympy")  # third-party libraries whose version the results depend on
_PLAIN = (str, int, float, bool)


def folder() -> Path | None:
    """The folder of model entries, created if missing; None if it cannot be used."""
    from .runtime.cache import configured_cache_dir
    path = configured_cache_dir() / "models"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    return path if os.access(path, os.W_OK | os.X_OK) else None


_FINGERPRINT: list[str] = []


def code_fingerprint() -> str:
    """The SHA-256 of every file of ptmc's packages (names and bytes) and of where the
    libraries it depends on for its results are installed; computed once per process."""
    if _FINGERPRINT:
        return _FINGERPRINT[0]
    digest = hashlib.sha256()
    for package in PACKAGES:
        spec = find_spec(package)
        locations = list(spec.submodule_search_locations or []) if spec else []
        # a package's own folder only (a source checkout appends its root to ptmc's path)
        for folder_path in _code_folders(Path(locations[0])) if locations else ():
            for path in sorted(folder_path.iterdir()):
                if path.suffix in CODE_SUFFIXES and path.is_file():
                    digest.update(f"{package}/{path.name}\0".encode())
                    digest.update(path.read_bytes())
                    digest.update(b"\0")
    for library in LIBRARIES:
        spec = find_spec(library)
        origin = spec.origin if spec else None
        stamp = os.stat(origin) if origin else None
        digest.update(f"{library}:{origin}:{stamp and stamp.st_size}:"
                      f"{stamp and stamp.st_mtime_ns}\0".encode())
    _FINGERPRINT.append(digest.hexdigest())
    return _FINGERPRINT[0]


def _code_folders(root: Path) -> list[Path]:
    """A package folder and its subfolders that hold code but are no packages of their own
    (the C runtime's ``c/``)."""
    return [root, *(p for p in sorted(root.iterdir()) if p.is_dir() and p.name == "c")]


def _hash(*parts: str) -> str:
    digest = hashlib.sha256()
    for part in parts:
        digest.update(part.encode("utf-8", "surrogatepass"))
        digest.update(b"\0")
    return digest.hexdigest()


class Entry:
    """One model's cache entry: the files it depends on and its parts (pickled values).

    ``hit`` tells whether it was found valid on disk; ``parts`` holds the verified bytes of
    each part. :meth:`get` unpickles a part (None if absent or unusable); :meth:`put`
    adds parts and rewrites the entry (best effort: a failure leaves the cache as it was).
    """

    def __init__(self, path: Path, main: tuple[str, str] | None, files=(), parts=None,
                 hit: bool = False):
        self.path = path
        self.main = main  # (absolute path, SHA-256) of the main file when it is on disk
        self.files: list[tuple[str, str]] = list(files)
        self.parts: dict[str, bytes] = dict(parts or {})
        self.hit = hit

    def get(self, name: str) -> Any:
        data = self.parts.get(name)
        if data is None:
            return None
        try:
            return pickle.loads(data)
        except Exception:  # damaged despite its digest, or from other code: recompute
            self.parts.pop(name, None)
            return None

    def put(self, **values: Any) -> None:
        """Add (or replace) parts and write the entry."""
        for name, value in values.items():
            try:
                data = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
            except Exception:  # e.g. too deeply nested to pickle: keep it out
                continue
            if len(data) <= MAX_PART_BYTES:
                self.parts[name] = data
        self._write()

    def _write(self) -> None:
        from .runtime.files import write_atomic
        names = sorted(self.parts)
        header = json.dumps({"files": self.files,
                             "parts": [[n, len(self.parts[n]),
                                        hashlib.sha256(self.parts[n]).hexdigest()]
                                       for n in names]}, ensure_ascii=True)
        head = f"{FORMAT} {_hash(header)}\n{header}\n".encode()
        try:
            write_atomic(self.path, head + b"".join(self.parts[n] for n in names))
        except OSError:
            return
        if not self.hit:
            self.hit = True
            _prune(self.path.parent)


def lookup(reference: str, overrides: Mapping[str, object] | None) -> Entry | None:
    """The entry for compiling ``reference`` with ``overrides``: valid (``hit``) or empty,
    to be filled; None when this compile cannot be cached. Reading the main file raises
    what compiling it would (UsageError: it cannot be read)."""
    from .dsl.includes import read_source
    overrides = dict(overrides or {})
    if not all(isinstance(k, str) and type(v) in _PLAIN for k, v in overrides.items()):
        return None
    source = read_source(reference)
    where = folder()
    if where is None:
        return None
    stdlib = reference.startswith("stdlib:")
    absolute = "" if stdlib else os.path.abspath(reference)
    key = _hash(FORMAT, __version__, code_fingerprint(), sys.version, reference, absolute,
                os.getcwd(), source.text, repr(sorted(overrides.items())))
    main = None if stdlib else (absolute, hashlib.sha256(source.text.encode()).hexdigest())
    path = where / f"{key[:32]}{SUFFIX}"
    return _read(path, main) or Entry(path, main)


def _read(path: Path, main: tuple[str, str] | None) -> Entry | None:
    """The valid entry at ``path``, or None."""
    try:
        with open(path, "rb") as fh:
            data = fh.read()
        first, header, body = data.split(b"\n", 2)
        fmt, digest = first.decode().split(" ")
        if fmt != FORMAT or digest != _hash(header.decode()):
            return None
        doc = json.loads(header)
        files = [(str(p), str(h)) for p, h in doc["files"]]
        parts, offset = {}, 0
        for name, length, sha in doc["parts"]:
            chunk = body[offset:offset + length]
            offset += length
            if len(chunk) != length or hashlib.sha256(chunk).hexdigest() != sha:
                return None
            parts[str(name)] = chunk
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if not all(_unchanged(p, h) for p, h in files):
        return None
    try:
        os.utime(path)  # recently used: pruned last
    except OSError:
        pass
    return Entry(path, main, files, parts, hit=True)


def _unchanged(path: str, digest: str) -> bool:
    """Whether the file at ``path`` still holds bytes with SHA-256 ``digest``."""
    from .core.limits import MAX_CSV_BYTES, MAX_MODEL_BYTES
    from .dsl.includes import FileProblem, read_file
    try:
        data = read_file(Path(path), max(MAX_MODEL_BYTES, MAX_CSV_BYTES))
    except FileProblem:
        return False
    return hashlib.sha256(data).hexdigest() == digest


def record(entry: Entry, reads: list[tuple[str, str]]) -> bool:
    """Set the entry's files from what a compile read; False (do not store) when the main
    file the compile read is not the one the key was made from (it changed meanwhile)."""
    if entry.main is not None and entry.main not in reads:
        return False
    entry.files = sorted(set(reads) - {entry.main})
    return True


def _prune(where: Path) -> None:
    """Keep at most MAX_ENTRIES entries: remove the least recently used beyond."""
    try:
        entries = [(p.stat().st_mtime_ns, p) for p in where.iterdir() if p.suffix == SUFFIX]
    except OSError:
        return
    if len(entries) <= MAX_ENTRIES:
        return
    for _, path in sorted(entries)[:len(entries) - MAX_ENTRIES]:
        try:
            path.unlink()
        except OSError:
            pass


def prime_parser() -> None:
    """Load the parser's tables from the cache folder (checked by their SHA-256), or build
    them and save them there, so that this process does not build them if they are
    already saved."""
    from .dsl import parser
    if parser.parser_ready():
        return
    where = folder()
    if where is None:
        return
    path = where / f"lark-{parser.parser_key()}.tables"
    try:
        data = path.read_bytes()
        first, payload = data.split(b"\n", 1)
        if first.decode() == f"{FORMAT} {hashlib.sha256(payload).hexdigest()}" and \
                parser.install_parser(payload):
            return
    except (OSError, ValueError):
        pass
    payload = parser.serialized_parser()
    from .runtime.files import write_atomic
    try:
        write_atomic(path, f"{FORMAT} {hashlib.sha256(payload).hexdigest()}\n".encode()
                     + payload)
    except OSError:
        pass
