"""Reading model files and resolving ``include``.

``include "file.ptm"`` is relative to the including file; ``include "stdlib:name.ptm"``
reads the bundled library (:mod:`ptmc.stdlib_models`). A file is included once even if
several files include it; an include cycle is an error located at the include that closes it.

Only regular files are read (never a FIFO, a device or a directory; a FIFO is never opened
for reading in a way that could block), each at most
:data:`~ptmc.core.limits.MAX_MODEL_BYTES`; an included file must end in ``.ptm``, includes
nest at most :data:`~ptmc.core.limits.MAX_INCLUDE_DEPTH` files deep, and a bundled model is
named without a folder. A file that is not UTF-8 text, or holds NUL or other control
characters, is "not a ptm model file": the error names it and quotes nothing of it.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import stat
from collections.abc import Iterator
from contextvars import ContextVar
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

from ..core.diagnostics import SourceFile
from ..core.errors import ModelError, UsageError
from ..core.limits import MAX_INCLUDE_DEPTH, MAX_MODEL_BYTES, MODEL_SUFFIX

if TYPE_CHECKING:
    from . import ast

STDLIB_PREFIX = "stdlib:"

# While a compile records what it reads (the facade's cache of compiled models), every file
# read by read_file: (absolute path, SHA-256 of its bytes).
_READS: ContextVar[list[tuple[str, str]] | None] = ContextVar("ptmc_reads", default=None)


@contextlib.contextmanager
def recording_reads() -> Iterator[list[tuple[str, str]]]:
    """Within the block, every model and CSV file read from disk is appended to the list
    it yields, as (absolute path, SHA-256 hex digest of the bytes read)."""
    reads: list[tuple[str, str]] = []
    token = _READS.set(reads)
    try:
        yield reads
    finally:
        _READS.reset(token)


@dataclass(frozen=True)
class Program:
    """The main module and, in order, every statement after includes are spliced in."""

    main: ast.Module
    statements: tuple[ast.Statement, ...]
    files: tuple[SourceFile, ...]


def stdlib_names() -> list[str]:
    """File names of the bundled models."""
    root = resources.files("ptmc.stdlib_models")
    return sorted(p.name for p in root.iterdir() if p.name.endswith(".ptm"))


def read_source(reference: str) -> SourceFile:
    """Read a model given as a path or ``stdlib:NAME``. Raises UsageError if it can't."""
    try:
        return _read(reference, None)
    except FileProblem as err:
        raise UsageError(f"cannot read model '{reference}': {err}") from None


def load_program(reference: str) -> Program:
    """Parse ``reference`` and everything it includes."""
    from .parser import parse  # lark: imported only when something is parsed
    main = parse(read_source(reference))
    statements: list[ast.Statement] = []
    files: list[SourceFile] = []
    _splice(main, statements, files, stack=[_identity(reference, None)], seen=set())
    return Program(main, tuple(statements), tuple(files))


def _splice(module: ast.Module, out: list[ast.Statement], files: list[SourceFile],
            stack: list[str], seen: set[str]) -> None:
    from . import ast  # the AST's classes: not needed to read a file (the model cache)
    files.append(module.source)
    seen.add(stack[-1])
    for stmt in module.statements:
        if not isinstance(stmt, ast.IncludeDecl):
            out.append(stmt)
            continue
        identity = _identity(stmt.path, module.source.name)
        if identity in stack:
            chain = " → ".join(Path(p).name for p in [*stack[stack.index(identity):], identity])
            raise ModelError.at(stmt.path_span, f"include cycle: {chain}")
        if identity in seen:
            continue
        if len(stack) > MAX_INCLUDE_DEPTH:
            raise ModelError.at(stmt.path_span, f"includes nested too deeply: more than "
                                f"{MAX_INCLUDE_DEPTH} files, each included by the one before")
        try:
            source = _read(stmt.path, module.source.name, include=True)
        except FileProblem as err:
            raise ModelError.at(stmt.path_span, f"cannot include '{stmt.path}': {err}") from None
        from .parser import parse
        _splice(parse(source), out, files, [*stack, identity], seen)


def _resolve(reference: str, including: str | None) -> tuple[str, Path | None]:
    """(display name, filesystem path or None for a stdlib entry)."""
    if reference.startswith(STDLIB_PREFIX):
        name = reference[len(STDLIB_PREFIX):]
        if not name.endswith(MODEL_SUFFIX):
            name += MODEL_SUFFIX
        return STDLIB_PREFIX + name, None
    path = Path(reference)
    if including is not None and not path.is_absolute():
        if including.startswith(STDLIB_PREFIX):
            return _resolve(STDLIB_PREFIX + reference, None)
        path = Path(including).parent / path
    return str(path), path


def _identity(reference: str, including: str | None) -> str:
    name, path = _resolve(reference, including)
    if path is None:
        return name
    try:
        return os.path.realpath(path)
    except (OSError, ValueError):  # an odd name: reading it fails with the reason
        return str(path)


def _read(reference: str, including: str | None, include: bool = False) -> SourceFile:
    name, path = _resolve(reference, including)
    if path is None:
        return SourceFile(name, _read_stdlib(name[len(STDLIB_PREFIX):]))
    data = read_file(path, MAX_MODEL_BYTES, MODEL_SUFFIX if include else None)
    return SourceFile(name, decode(data, "ptm model"))


def _read_stdlib(name: str) -> str:
    if not stdlib_name_ok(name) or name not in stdlib_names():
        raise FileProblem("no such model in the bundled library "
                          f"(available: {', '.join(stdlib_names())})")
    return resources.files("ptmc.stdlib_models").joinpath(name).read_text(encoding="utf-8")


# --- reading files safely (models here, CSV tables in tables.py) -------------------------------


class FileProblem(Exception):
    """Why a file cannot be read, in words for ``cannot include 'x': …``."""


_CONTROL = re.compile(r"[\x00-\x08\x0e-\x1f\x7f]")  # not tab, line breaks or form feed


def stdlib_name_ok(name: str) -> bool:
    """A name inside the bundled library: no folder, no '..', nothing hidden."""
    return bool(name) and not any(c in name for c in "/\\\0:") and not name.startswith(".")


def read_file(path: Path, limit: int, suffix: str | None = None) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes (whose name ends in ``suffix``
    if given); FileProblem otherwise.

    The file is checked with ``os.stat`` before it is opened, and opened non-blocking, so a
    FIFO or a device is refused without waiting; a file whose size is not what it reads
    (/proc and /sys files) is refused too.
    """
    try:
        before = os.stat(path)
        if stat.S_ISDIR(before.st_mode):
            raise FileProblem("is a directory")
        if not stat.S_ISREG(before.st_mode):
            raise FileProblem("not a regular file")
        if suffix is not None and path.suffix != suffix:
            raise FileProblem(f"not a ptm model file (an included file's name ends in {suffix})")
        if before.st_size > limit:
            raise FileProblem(f"larger than {_size(limit)}")
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        try:
            opened = os.fstat(fd)
            if not stat.S_ISREG(opened.st_mode):
                raise FileProblem("not a regular file")
            with os.fdopen(fd, "rb", closefd=False) as f:
                data = f.read(limit + 1)
        finally:
            os.close(fd)
    except ValueError:  # a NUL character in the name
        raise FileProblem("not a valid file name") from None
    except OSError as err:
        raise FileProblem(err.strerror or type(err).__name__) from None
    if len(data) > limit:
        raise FileProblem(f"larger than {_size(limit)}")
    if len(data) != opened.st_size:
        raise FileProblem("not a regular file (its size is not what it reads: a system file?)")
    reads = _READS.get()
    if reads is not None:
        reads.append((os.path.abspath(path), hashlib.sha256(data).hexdigest()))
    return data


def decode(data: bytes, kind: str) -> str:
    """The UTF-8 text of a file; FileProblem "not a {kind} file" when it is not plain text."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise FileProblem(f"not a {kind} file (not UTF-8 text)") from None
    if _CONTROL.search(text):
        what = "NUL bytes" if "\0" in text else "control characters"
        raise FileProblem(f"not a {kind} file (it holds {what})")
    return text


def _size(limit: int) -> str:
    return f"{limit // 2**20} MiB" if limit >= 2**20 else f"{limit} bytes"
