"""Printing reduced matrices: canonical text (golden files), aligned text, LaTeX, JSON.

Everything goes through SymPy printers. Entries are expanded and printed with a fixed
(lexicographic) term order, so the same model always prints the same bytes; JSON entries
are strings that ``sympy.sympify`` reads back with the parameter names as symbols.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import sympy as sp
from sympy.printing.latex import LatexPrinter
from sympy.printing.str import StrPrinter

from ..core.ir import System
from .reduction import Combination, ReducedSystem

_STR = StrPrinter({"order": "lex"})
_LATEX = LatexPrinter({"order": "lex"})
MATRIX_NAMES = ("M", "C", "K")


def expr_text(expr: sp.Expr) -> str:
    """Canonical one-line text of an expression."""
    return _STR.doprint(sp.expand(expr))


def combination_text(combo: Combination) -> str:
    """``n*gearbox`` for {gearbox: n}; ``0`` for an empty combination."""
    expr = sum((c * sp.Symbol(q) for q, c in combo.items()), sp.Integer(0))
    return expr_text(expr)


def _matrices(reduced: ReducedSystem) -> dict[str, sp.MatrixBase]:
    return {"M": reduced.M, "C": reduced.C, "K": reduced.K}


def golden_text(system: System, reduced: ReducedSystem) -> str:
    """The canonical listing stored under tests/golden/: one nonzero entry per line."""
    lines = [f"# model {system.name}, state {reduced.state}",
             "coordinates: " + ", ".join(reduced.coordinates)]
    for q, combo in reduced.eliminated.items():
        lines.append(f"eliminated: {q} = {combination_text(combo)}")
    for name, matrix in _matrices(reduced).items():
        for i, a in enumerate(reduced.coordinates):
            for j, b in enumerate(reduced.coordinates):
                if matrix[i, j] != 0:
                    lines.append(f"{name}[{a}, {b}] = {expr_text(matrix[i, j])}")
    return "\n".join(lines) + "\n"


def text_listing(system: System, reduced: ReducedSystem, numeric: bool = False) -> str:
    """Human-readable matrices with aligned columns."""
    values = system.values()
    out = [f"model {system.name}, state {reduced.state}",
           "coordinates: " + ", ".join(reduced.coordinates)]
    for q, combo in reduced.eliminated.items():
        out.append(f"eliminated: {q} = {combination_text(combo)}")
    for name, matrix in zip(MATRIX_NAMES, reduced.numeric(values) if numeric
                            else _matrices(reduced).values(), strict=True):
        cells = [[_cell(matrix[i, j], numeric) for j in range(matrix.shape[1])]
                 for i in range(matrix.shape[0])]
        widths = [max((len(row[j]) for row in cells), default=1) for j in range(len(cells))]
        out.append(f"{name} =")
        for row in cells:
            out.append("  [ " + "  ".join(c.rjust(w) for c, w in zip(row, widths, strict=True))
                       + " ]")
    return "\n".join(out) + "\n"


def _cell(value: Any, numeric: bool) -> str:
    return f"{float(value):.6g}" if numeric else expr_text(value)


def latex_listing(system: System, reduced: ReducedSystem, numeric: bool = False) -> str:
    """The equation of motion's matrices as LaTeX ``bmatrix`` blocks."""
    q = sp.Matrix([sp.Symbol(rf"\theta_{{\mathrm{{{c}}}}}") for c in reduced.coordinates])
    out = [f"% model {system.name}, state {reduced.state}",
           r"\mathbf{q} = " + _LATEX.doprint(q)]
    mats = reduced.numeric(system.values()) if numeric else _matrices(reduced).values()
    for name, matrix in zip(MATRIX_NAMES, mats, strict=True):
        m = sp.Matrix(matrix.tolist()) if numeric else matrix.applyfunc(sp.expand)
        out.append(rf"\mathbf{{{name}}} = " + _LATEX.doprint(sp.Matrix(m)))
    return "\n".join(out) + "\n"


def json_document(system: System, reduced: ReducedSystem, numeric: bool = False) -> dict:
    """The document of ``ptmc matrices --format json``."""
    doc: dict[str, Any] = {
        "model": system.name,
        "state": reduced.state,
        "coordinates": list(reduced.coordinates),
    }
    if numeric:
        for name, m in zip(MATRIX_NAMES, reduced.numeric(system.values()), strict=True):
            doc[name] = np.asarray(m, dtype=float).tolist()
    else:
        for name, m in _matrices(reduced).items():
            doc[name] = [[expr_text(m[i, j]) for j in range(m.shape[1])]
                         for i in range(m.shape[0])]
    doc["eliminated"] = {q: combination_text(c) for q, c in reduced.eliminated.items()}
    doc["parameters"] = {p.name: {"value": p.value, "unit": p.unit} for p in system.parameters}
    return doc
