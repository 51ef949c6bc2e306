"""Scalar twins of the generated numpy functions, for one batch member.

The hybrid runtime integrates one member at a time, where numpy's per-call overhead on
arrays of one element dominates (a dozen microseconds per function for a few flops). Every
function ``NAME`` of the generated module therefore also comes as ``NAME_one``: the same
expressions and the same common subexpressions, printed by SymPy's Python code printer on
plain floats (``math``), with arguments that are sequences of floats (``q[3]``), ``t`` and
``still`` floats, and the result a flat list in row-major order of the function's shape.

The results equal the numpy function's: the same IEEE operations in the same order
(tables, pulses and ``mod`` call the very numpy helpers of the module). Where plain floats
would raise instead of giving inf or NaN (a division by zero, ``math.sqrt`` of a negative
number, an overflow) or turn complex (a negative base to a fractional power), the runtime
calls the numpy function instead, so its checks word the failure as before.
"""

from __future__ import annotations

import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from .codegen import Function, RuntimeHelperCalls, symbol_text


class ScalarPrinter(RuntimeHelperCalls, PythonCodePrinter):
    """Python printer on floats: argument symbols as sequence items (``q[3]``)."""

    def __init__(self, symbols: dict[sp.Symbol, tuple[str, int]]):
        super().__init__({"fully_qualified_modules": True, "allow_unknown_functions": False})
        self.arguments = symbols

    def _print_Symbol(self, expr: sp.Symbol) -> str:
        return symbol_text(self.arguments, expr, "_x")

    def _print_Integer(self, expr) -> str:
        value = int(expr)  # beyond 2**53 as a float, as the numpy printer
        return str(value) if abs(value) < 2**53 else repr(float(value))

    def _print_Pow(self, expr) -> str:
        if expr.exp == 2:  # as numpy's x**2: one multiplication
            base = self.parenthesize(expr.base, 60)
            return f"({base}*{base})"
        return super()._print_Pow(expr)

    def _print_sign(self, expr) -> str:  # numpy.sign: ±1.0, 0.0 at 0, NaN for NaN
        x = self._print(expr.args[0])
        return f"(1.0 if ({x}) > 0 else -1.0 if ({x}) < 0 else ({x}) * 0.0)"

    def _print_Min(self, expr) -> str:  # nested as numpy.minimum (NaN propagates)
        return self._nested("_min", expr.args)

    def _print_Max(self, expr) -> str:
        return self._nested("_max", expr.args)

    def _nested(self, func: str, args) -> str:
        text = self._print(args[-1])
        for arg in reversed(args[:-1]):
            text = f"{func}({self._print(arg)}, {text})"
        return text

    def _logic(self, expr, operator: str) -> str:
        return "(" + f" {operator} ".join(f"({self._print(a)})" for a in expr.args) + ")"

    def _print_And(self, expr) -> str:
        return self._logic(expr, "and")

    def _print_Or(self, expr) -> str:
        return self._logic(expr, "or")

    def _print_Not(self, expr) -> str:
        return f"(not ({self._print(expr.args[0])}))"

    def _print_Piecewise(self, expr) -> str:
        """Nested conditional expressions; NaN where no piece applies (as the numpy
        printer's nested numpy.where)."""
        text = "math.nan"
        for value, cond in reversed(expr.args):
            if cond == sp.true:
                text = self._print(value)
            else:
                text = f"(({self._print(value)}) if ({self._print(cond)}) else ({text}))"
        return text



SCALAR_HELPERS = '''
import math


def _min(a, b):
    """numpy.minimum on floats: NaN if either is NaN."""
    return a if a < b else b if b <= a else a + b


def _max(a, b):
    """numpy.maximum on floats: NaN if either is NaN."""
    return a if a > b else b if b >= a else a + b
'''


def scalar_function(fn: Function, replacements, reduced, printer: ScalarPrinter) -> str:
    """``NAME_one``: ``fn`` for one member on floats (the same common subexpressions)."""
    size = 1
    for extent in fn.shape:
        size *= extent
    lines = [f"def {fn.name}_one({', '.join(fn.args)}):",
             f'    """{fn.name} for one member on floats; a flat list of {size}."""',
             f"    out = [0.0] * {size}"]
    for symbol, expr in replacements:
        lines.append(f"    {printer.doprint(symbol)} = {printer.doprint(expr)}")
    for (target, _), expr in zip(fn.results, reduced, strict=True):
        flat = 0
        for index, extent in zip(target, fn.shape, strict=True):
            flat = flat * extent + index
        lines.append(f"    out[{flat}] = {printer.doprint(expr)}")
    lines.append("    return out")
    return "\n" + "\n".join(lines) + "\n"
