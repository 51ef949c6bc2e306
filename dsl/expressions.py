"""Expression AST → SymPy, with dimension checking.

The AST is walked node by node; model text is never evaluated or ``sympify``-ed. Literals
become exact SymPy rationals times the exact SI factor of their unit, parameter references
become the parameter's SymPy symbol.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from fractions import Fraction

import sympy as sp

from . import ast
from .diagnostics import ModelError, did_you_mean
from .units import DIMENSIONLESS, UNITS, Dim, parse_unit


@dataclass(frozen=True)
class Quantity:
    """A SymPy expression and its dimension."""

    expr: sp.Expr
    dim: Dim


@dataclass(frozen=True)
class _Function:
    arity: tuple[int, int | None]  # min, max (None: any)
    build: Callable[..., sp.Expr]
    rule: str  # "dimensionless" | "same" | "sqrt" | "atan2"


FUNCTIONS: dict[str, _Function] = {
    "sqrt": _Function((1, 1), sp.sqrt, "sqrt"),
    "exp": _Function((1, 1), sp.exp, "dimensionless"),
    "sin": _Function((1, 1), sp.sin, "dimensionless"),
    "cos": _Function((1, 1), sp.cos, "dimensionless"),
    "tan": _Function((1, 1), sp.tan, "dimensionless"),
    "atan2": _Function((2, 2), sp.atan2, "atan2"),
    "abs": _Function((1, 1), sp.Abs, "same"),
    "min": _Function((2, None), sp.Min, "same"),
    "max": _Function((2, None), sp.Max, "same"),
}

CONSTANTS: dict[str, sp.Expr] = {"pi": sp.pi}


class ExpressionBuilder:
    """Turns expression ASTs into :class:`Quantity` objects.

    ``names`` maps a parameter name to its symbol and dimension. ``context`` words the
    place the expression appears in, for the message when a node quantity is used where
    only parameters are allowed.
    """

    def __init__(self, names: Mapping[str, Quantity], *, all_names: frozenset[str] = frozenset(),
                 declared_later: Mapping[str, str] | None = None,
                 failed: frozenset[str] = frozenset()):
        self.names = names
        self.all_names = all_names or frozenset(names)
        self.declared_later = declared_later or {}
        self.failed = failed  # names whose own declaration had an error: no second report

    def build(self, node: ast.Expr) -> Quantity:
        method = getattr(self, f"_{type(node).__name__.lower()}")
        return method(node)

    def _number(self, node: ast.Number) -> Quantity:
        value = sp.Rational(node.text)
        if node.unit is None:
            return Quantity(value, DIMENSIONLESS)
        unit = parse_unit(node.unit.text, node.unit.span, self.all_names)
        return Quantity(value * unit.factor, unit.dim)

    def _name(self, node: ast.Name) -> Quantity:
        if node.name in self.names:
            return self.names[node.name]
        if node.name in self.failed:
            raise ModelError([])
        if node.name in CONSTANTS:
            return Quantity(CONSTANTS[node.name], DIMENSIONLESS)
        if node.name in FUNCTIONS:
            raise ModelError.at(node.span, f"'{node.name}' is a function: write "
                                           f"{node.name}(…)")
        if node.name in self.declared_later:
            raise ModelError.at(node.span, f"parameter '{node.name}' is used before it is "
                                           f"declared (at {self.declared_later[node.name]})")
        if node.name in UNITS:
            raise ModelError.at(node.span, f"unknown name '{node.name}'; it is a unit: write "
                                           "units right after the number, without spaces, "
                                           "as in '1 N*m/rad'")
        hint = did_you_mean(node.name, list(self.names) + list(CONSTANTS))
        raise ModelError.at(node.span, f"unknown name '{node.name}'{hint}")

    def _member(self, node: ast.Member) -> Quantity:
        raise ModelError.at(node.span, f"'{node.base.name}.{node.attr.name}' refers to a "
                                       "quantity of the simulation; only parameters and "
                                       "literals may be used here")

    def _unary(self, node: ast.Unary) -> Quantity:
        q = self.build(node.operand)
        return Quantity(-q.expr if node.op == "-" else q.expr, q.dim)

    def _binary(self, node: ast.Binary) -> Quantity:
        a, b = self.build(node.left), self.build(node.right)
        if node.op in "+-":
            if not a.dim.compatible(b.dim):
                raise ModelError.at(node.span, f"cannot {'add' if node.op == '+' else 'subtract'}"
                                               f" {describe_dim(a.dim)} and {describe_dim(b.dim)}")
            return Quantity(a.expr + b.expr if node.op == "+" else a.expr - b.expr, a.dim)
        if node.op == "*":
            return Quantity(a.expr * b.expr, a.dim * b.dim)
        if node.op == "/":
            if b.expr == 0:
                raise ModelError.at(node.right.span, "division by zero")
            return Quantity(a.expr / b.expr, a.dim / b.dim)
        assert node.op == "^"
        if not b.dim.dimensionless:
            raise ModelError.at(node.right.span, f"an exponent must be dimensionless, "
                                                 f"not {describe_dim(b.dim)}")
        if a.dim.dimensionless and a.dim.A == 0:
            return Quantity(a.expr**b.expr, a.dim)
        if not b.expr.is_Rational:
            raise ModelError.at(node.right.span, "a quantity with a unit can only be raised "
                                                 "to a constant power")
        return Quantity(a.expr**b.expr, a.dim ** Fraction(int(b.expr.p), int(b.expr.q)))

    def _call(self, node: ast.Call) -> Quantity:
        name = node.func.name
        fn = FUNCTIONS.get(name)
        if fn is None:
            raise ModelError.at(node.func.span, f"unknown function '{name}'"
                                + did_you_mean(name, FUNCTIONS.keys()))
        lo, hi = fn.arity
        n = len(node.args)
        if n < lo or (hi is not None and n > hi):
            want = f"{lo}" if lo == hi else f"at least {lo}"
            raise ModelError.at(node.span, f"{name}() takes {want} argument"
                                           f"{'s' if lo != 1 else ''}, got {n}")
        args = [self.build(a) for a in node.args]
        if fn.rule == "dimensionless":
            for arg, q in zip(node.args, args, strict=True):
                if not q.dim.dimensionless:
                    raise ModelError.at(arg.span, f"the argument of {name}() must be "
                                                  f"dimensionless, not {describe_dim(q.dim)}")
            return Quantity(fn.build(*[q.expr for q in args]), DIMENSIONLESS)
        if fn.rule in ("same", "atan2"):
            for arg, q in zip(node.args[1:], args[1:], strict=True):
                if not q.dim.compatible(args[0].dim):
                    raise ModelError.at(arg.span, f"the arguments of {name}() must have the "
                                                  f"same dimension: {describe_dim(args[0].dim)} "
                                                  f"and {describe_dim(q.dim)}")
            dim = DIMENSIONLESS if fn.rule == "atan2" else args[0].dim
            return Quantity(fn.build(*[q.expr for q in args]), dim)
        assert fn.rule == "sqrt"
        return Quantity(sp.sqrt(args[0].expr), args[0].dim ** Fraction(1, 2))


def describe_dim(dim: Dim) -> str:
    """Words for a dimension in messages: ``a quantity in kg*m^2``."""
    unit = dim.si_unit()
    return "a dimensionless number" if unit in ("1", "rad") else f"a quantity in {unit}"
