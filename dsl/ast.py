"""Abstract syntax tree of the .ptm language: frozen dataclasses, every node with a span.

The AST is what the text says, nothing more: names are not resolved and units are not
converted. :mod:`ptmc.dsl.elaborate` turns it into the :class:`ptmc.core.ir.System` IR.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..core.diagnostics import SourceFile, Span


@dataclass(frozen=True)
class Ident:
    """A name as written, with its location."""

    name: str
    span: Span


# --- expressions -------------------------------------------------------------------------


@dataclass(frozen=True)
class Number:
    """A numeric literal, optionally with a unit written right after it (``0.25 kg*m^2``)."""

    text: str
    unit: UnitText | None
    span: Span


@dataclass(frozen=True)
class UnitText:
    """The unit of a literal as written (``N*m/(rev/min)``); parsed by :mod:`ptmc.core.units`."""

    text: str
    span: Span


@dataclass(frozen=True)
class Name:
    """A reference to a parameter or a constant such as ``pi``."""

    name: str
    span: Span


@dataclass(frozen=True)
class Member:
    """``base.attr``, e.g. ``engine.speed``: node quantities, for sources and probes."""

    base: Ident
    attr: Ident
    span: Span


@dataclass(frozen=True)
class Unary:
    op: str  # "-" or "+"
    operand: Expr
    span: Span


@dataclass(frozen=True)
class Binary:
    op: str  # "+", "-", "*", "/", "^"
    left: Expr
    right: Expr
    span: Span


@dataclass(frozen=True)
class Call:
    func: Ident
    args: tuple[Expr, ...]
    span: Span


Expr = Number | Name | Member | Unary | Binary | Call


@dataclass(frozen=True)
class ListValue:
    """``[v1, v2, …] unit`` as an attribute value (one value per cylinder, say); the unit,
    if written, multiplies every item."""

    items: tuple[Expr, ...]
    unit: UnitText | None
    span: Span


# --- statements --------------------------------------------------------------------------


@dataclass(frozen=True)
class Attr:
    """``name = value`` inside a node or element declaration."""

    name: Ident
    value: Expr
    span: Span


@dataclass(frozen=True)
class ModelDecl:
    name: Ident
    doc: str | None
    span: Span


@dataclass(frozen=True)
class IncludeDecl:
    path: str
    path_span: Span
    span: Span


@dataclass(frozen=True)
class ParamDecl:
    name: Ident
    value: Expr
    doc: str | None
    span: Span


@dataclass(frozen=True)
class NodeDecl:
    """``inertia NAME J = …, c = …  "doc"``."""

    kind: Ident
    name: Ident
    attrs: tuple[Attr, ...]
    doc: str | None
    span: Span


@dataclass(frozen=True)
class ElementDecl:
    """``KIND NAME a -- b attr = …, …  "doc"``; either end may be ``ground``."""

    kind: Ident
    name: Ident
    ports: tuple[Ident, ...]
    attrs: tuple[Attr, ...]
    doc: str | None
    span: Span
    at: bool = False  # written ``KIND NAME at NODE …`` (one node, acting against ground)


@dataclass(frozen=True)
class StateClause:
    """``lock C1, C2`` or ``open C3`` inside a state declaration."""

    action: Ident
    targets: tuple[Ident, ...]
    span: Span


@dataclass(frozen=True)
class StateDecl:
    name: Ident
    clauses: tuple[StateClause, ...]
    doc: str | None
    span: Span


@dataclass(frozen=True)
class KeepDecl:
    """``keep a, b``: coordinates a rigid constraint should eliminate last."""

    names: tuple[Ident, ...]
    span: Span


@dataclass(frozen=True)
class SourceDecl:
    """``torque NAME at NODE = …``, ``torque NAME a -- b = …``, ``speed|angle NAME at NODE = …``."""

    kind: Ident
    name: Ident
    ports: tuple[Ident, ...]  # one node (``at``) or two (``a -- b``)
    value: Expr
    doc: str | None
    span: Span
    input: bool = False  # ``input torque …``: an FMU input, the value its start


@dataclass(frozen=True)
class InitialDecl:
    """``initial NODE phi = …, w = …``."""

    node: Ident
    attrs: tuple[Attr, ...]
    doc: str | None
    span: Span


@dataclass(frozen=True)
class ProbeDecl:
    """``probe NAME = expression``: an extra output column."""

    name: Ident
    value: Expr
    doc: str | None
    span: Span


@dataclass(frozen=True)
class TableFile:
    """``csv("file.csv", "unit", …)`` as the body of a table or map."""

    func: Ident
    args: tuple[tuple[str, Span], ...]
    span: Span


@dataclass(frozen=True)
class TableDecl:
    """``table NAME = [x, y; …]`` (1-D) or ``map NAME = [_, y…; x, z…; …]`` (2-D), inline
    or from a CSV file."""

    kind: Ident
    name: Ident
    rows: tuple[tuple[Expr, ...], ...] | None
    file: TableFile | None
    doc: str | None
    span: Span
    periodic: Span | None = None  # where ``periodic`` is written; None: not periodic


@dataclass(frozen=True)
class ScheduleDecl:
    """``at TIME: state NAME`` / ``at TIME: engage NAME`` / ``at TIME: disengage NAME``."""

    time: Expr
    action: Ident
    target: Ident
    doc: str | None
    span: Span


@dataclass(frozen=True)
class FreeDecl:
    """``free a, b``: the subsystems of these nodes are free bodies on purpose."""

    names: tuple[Ident, ...]
    span: Span


Statement = (ModelDecl | IncludeDecl | ParamDecl | NodeDecl | ElementDecl | StateDecl | KeepDecl
             | FreeDecl | SourceDecl | InitialDecl | ProbeDecl | TableDecl | ScheduleDecl)


@dataclass(frozen=True)
class Module:
    """One parsed file."""

    source: SourceFile
    statements: tuple[Statement, ...]
