"""Reading model files and resolving ``include``.

``include "file.ptm"`` is relative to the including file; ``include "stdlib:name.ptm"``
reads the bundled library (:mod:`ptmc.stdlib_models`). A file is included once even if
several files include it; an include cycle is an error located at the include that closes it.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from . import ast
from .diagnostics import ModelError, SourceFile, UsageError
from .parser import parse

STDLIB_PREFIX = "stdlib:"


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
    except (OSError, UnicodeDecodeError) as err:
        raise UsageError(f"cannot read model '{reference}': {_reason(err)}") from None


def load_program(reference: str) -> Program:
    """Parse ``reference`` and everything it includes."""
    main = parse(read_source(reference))
    statements: list[ast.Statement] = []
    files: list[SourceFile] = []
    _splice(main, statements, files, stack=[_identity(reference, None)], seen=set())
    return Program(main, tuple(statements), tuple(files))


def _splice(module: ast.Module, out: list[ast.Statement], files: list[SourceFile],
            stack: list[str], seen: set[str]) -> None:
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
        try:
            source = _read(stmt.path, module.source.name)
        except (OSError, UnicodeDecodeError) as err:
            raise ModelError.at(stmt.path_span, f"cannot include '{stmt.path}': "
                                f"{_reason(err)}") from None
        _splice(parse(source), out, files, [*stack, identity], seen)


def _resolve(reference: str, including: str | None) -> tuple[str, Path | None]:
    """(display name, filesystem path or None for a stdlib entry)."""
    if reference.startswith(STDLIB_PREFIX):
        name = reference[len(STDLIB_PREFIX):]
        if not name.endswith(".ptm"):
            name += ".ptm"
        return STDLIB_PREFIX + name, None
    path = Path(reference)
    if including is not None and not path.is_absolute():
        if including.startswith(STDLIB_PREFIX):
            return _resolve(STDLIB_PREFIX + reference, None)
        path = Path(including).parent / path
    return str(path), path


def _identity(reference: str, including: str | None) -> str:
    name, path = _resolve(reference, including)
    return name if path is None else str(path.resolve())


def _read(reference: str, including: str | None) -> SourceFile:
    name, path = _resolve(reference, including)
    if path is None:
        entry = resources.files("ptmc.stdlib_models").joinpath(name[len(STDLIB_PREFIX):])
        if not entry.is_file():
            raise FileNotFoundError(2, "no such model in the bundled library "
                                       f"(available: {', '.join(stdlib_names())})")
        return SourceFile(name, entry.read_text(encoding="utf-8"))
    if path.is_dir():
        raise IsADirectoryError(21, "is a directory")
    return SourceFile(name, path.read_text(encoding="utf-8"))


def _reason(err: Exception) -> str:
    if isinstance(err, UnicodeDecodeError):
        return "not a UTF-8 text file"
    return getattr(err, "strerror", None) or str(err)
