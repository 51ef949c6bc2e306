"""Warnings: located remarks about a model that is valid but probably not what was meant.

Elaboration calls :func:`lint` once the System's parts are built. Each remark is a
:class:`~ptmc.core.diagnostics.Diagnostic` of severity ``warning``, in source order:

- a node that no element or source names (connected to nothing);
- a subsystem (nodes joined by elements) that reaches neither ground (an element to
  ``ground``, a node's own viscous loss ``c``) nor a source (a torque, a prescribed speed
  or angle): it only moves as its initial conditions say. ``free NODE`` declares such a
  subsystem a free body on purpose and silences the warning;
- an empty model (no nodes);
- ``ramp(t0, t1)`` with t1 before t0 (it acts as a step at t0);
- a parameter that nothing uses (directly, or through a parameter that is used).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping

import sympy as sp

from ..core.diagnostics import Diagnostic, Span
from ..core.ir import Element, Node, Parameter, evaluate
from . import ast

SOURCES = ("torque", "speed", "angle")


def lint(statements: tuple[ast.Statement, ...], nodes: list[Node], elements: list[Element],
         parameters: list[Parameter], free: Mapping[str, Span],
         ramps: list[tuple[ast.Call, sp.Expr, sp.Expr]], values: Mapping[sp.Symbol, float],
         model_span: Span | None) -> list[Diagnostic]:
    """The warnings of an elaborated model (see the module docstring)."""
    found: list[Diagnostic] = []
    if not nodes:
        found.append(_warning(model_span, "the model is empty: it declares no nodes"))
    found += _topology(nodes, elements, free)
    found += _ramps(ramps, values)
    found += _unused(statements, parameters)
    return sorted(found, key=_position)


def _warning(span: Span | None, message: str) -> Diagnostic:
    return Diagnostic(span, message, severity="warning")


def _position(d: Diagnostic) -> tuple:
    return (0, "", 0, 0) if d.span is None else (1, d.span.source.name, d.span.line,
                                                 d.span.col)


# --- topology -----------------------------------------------------------------------------


def _topology(nodes: list[Node], elements: list[Element], free: Mapping[str, Span]
              ) -> list[Diagnostic]:
    names = [n.name for n in nodes]
    parent = {n: n for n in names}

    def root(x: str) -> str:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    named: set[str] = set()
    anchored: set[str] = {n.name for n in nodes if n.damping != 0}  # loss to ground
    for e in elements:
        ports = [p for p in e.ports if p is not None]
        named.update(ports)
        for p in ports[1:]:
            parent[root(p)] = root(ports[0])
        if e.kind in SOURCES or None in e.ports:
            anchored.update(ports)
    anchored_roots = {root(n) for n in anchored}
    free_roots = {root(n) for n in free if n in parent}
    found, reported = [], set()
    for node in nodes:
        if node.name in free:
            continue
        if node.name not in named:
            found.append(_warning(node.span, f"node '{node.name}' is connected to nothing (no "
                                             "element or source names it)"))
            continue
        group = root(node.name)
        if group in anchored_roots or group in free_roots or group in reported:
            continue
        reported.add(group)
        members = [n for n in names if root(n) == group]
        listed = ", ".join(f"'{n}'" for n in members)
        many = len(members) > 1
        found.append(_warning(
            node.span, f"{'nodes' if many else 'node'} {listed} {'are' if many else 'is'} "
            f"connected neither to ground nor to any source: {'they move' if many else 'it moves'}"
            f" only as {'their' if many else 'its'} initial conditions say; if this is a free "
            f"body on purpose, say so with 'free {node.name}'"))
    return found


# --- ramps ---------------------------------------------------------------------------------


def _ramps(ramps: list[tuple[ast.Call, sp.Expr, sp.Expr]], values: Mapping[sp.Symbol, float]
           ) -> list[Diagnostic]:
    found = []
    for call, t0, t1 in ramps:
        try:
            start, end = evaluate(t0, values), evaluate(t1, values)
        except ValueError:
            continue
        if end < start:
            found.append(_warning(call.span, f"ramp({start:g} s, {end:g} s) ends before it "
                                             f"starts: it acts as a step at {start:g} s"))
    return found


# --- parameters ----------------------------------------------------------------------------


def _unused(statements: tuple[ast.Statement, ...], parameters: list[Parameter]
            ) -> list[Diagnostic]:
    """Parameters that no expression outside parameter declarations uses, directly or
    through parameters that are used."""
    definitions: dict[str, set[str]] = {}
    spans: dict[str, Span] = {}
    used: set[str] = set()
    for stmt in statements:
        if isinstance(stmt, ast.ParamDecl):
            definitions[stmt.name.name] = set(_names(stmt.value))
            spans.setdefault(stmt.name.name, stmt.name.span)
        else:
            used.update(_names(stmt))
    for prm in reversed(parameters):  # a parameter is defined from earlier ones
        if prm.name in used:
            used.update(definitions.get(prm.name, ()))
    return [_warning(spans.get(prm.name, prm.span), f"parameter '{prm.name}' is never used")
            for prm in parameters if prm.name not in used and not prm.input]


def _names(node: object) -> Iterable[str]:
    """Every ``ast.Name`` referenced in an AST node (walked without recursion)."""
    stack = [node]
    while stack:
        item = stack.pop()
        if isinstance(item, ast.Name):
            yield item.name
        elif isinstance(item, tuple | list):
            stack.extend(item)
        elif dataclasses.is_dataclass(item) and not isinstance(item, ast.Ident | Span):
            stack.extend(getattr(item, f.name) for f in dataclasses.fields(item))
