"""Expression AST → SymPy, with dimension checking.

The AST is walked node by node; model text is never evaluated or ``sympify``-ed. Literals
become exact SymPy rationals times the exact SI factor of their unit, parameter references
become the parameter's SymPy symbol.

Work is bounded (see :mod:`ptmc.core.limits` and :mod:`ptmc.dsl.folding`): every constant an
expression folds to must be a finite real within the range of a double, powers are checked
before they are computed, and chains of ``+ -`` and ``* /`` are built in one step each, not
recursively, so a sum of thousands of terms is fine.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from fractions import Fraction

import sympy as sp

from ..core.diagnostics import Span, did_you_mean
from ..core.errors import ModelError
from ..core.symbols import (
    TIME,
    Interp1,
    Interp2,
    Modulo,
    Table,
    angle_of,
    mode_of,
    speed_of,
    time_helper,
    torque_of,
)
from ..core.units import (
    ANGLE,
    ANGULAR_SPEED,
    DIMENSIONLESS,
    FREQUENCY,
    LENGTH,
    TORQUE,
    UNITS,
    Dim,
    dim_out_of_range,
    parse_unit,
)
from ..core.units import TIME as TIME_DIM
from ..elements.dog import ENGAGED  # the mode of a dog or coupling that locks its row
from . import ast, folding
from .folding import OutOfRange


@dataclass(frozen=True)
class Quantity:
    """A SymPy expression and its dimension."""

    expr: sp.Expr
    dim: Dim


@dataclass(frozen=True)
class _Function:
    arity: tuple[int, int | None]  # min, max (None: any)
    build: Callable[..., sp.Expr]
    rule: str  # "dimensionless" | "same" | "sqrt" | "atan2" | "sign" | "mod"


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
    # sign(x): −1, 0 or 1 (dimensionless, for x of any unit); mod(x, y) = x − y·⌊x/y⌋,
    # in [0, y) for y > 0 (the unit of x; y of the same dimension, not 0)
    "sign": _Function((1, 1), sp.sign, "sign"),
    "mod": _Function((2, 2), Modulo, "mod"),
}

CONSTANTS: dict[str, sp.Expr] = {"pi": sp.pi}

# name: (fewest arguments, most arguments, dimension of each argument)
TIME_HELPERS: dict[str, tuple[int, int, tuple[Dim, ...]]] = {
    "step": (1, 1, (TIME_DIM,)),
    "ramp": (2, 2, (TIME_DIM, TIME_DIM)),
    "pulse": (2, 3, (TIME_DIM, TIME_DIM, TIME_DIM)),
    "sine": (1, 2, (FREQUENCY, DIMENSIONLESS)),
}

_NODE_QUANTITIES = {"phi": (angle_of, ANGLE), "w": (speed_of, ANGULAR_SPEED)}
_RELATIVE_QUANTITIES = {"phi_rel": (angle_of, ANGLE), "w_rel": (speed_of, ANGULAR_SPEED)}
# a mass's coordinate is its position x [m], its speed v [m/s] (the same symbols)
_MASS_QUANTITIES = {"x": (angle_of, LENGTH), "v": (speed_of, LENGTH / TIME_DIM)}


@dataclass(frozen=True)
class Scope:
    """What an expression may refer to besides parameters and literals.

    ``time``: ``t`` and the time helpers (sources, probes); ``nodes``: ``NODE.phi`` and
    ``NODE.w`` of these nodes; ``torques``: ``NAME.tau`` of these elements (probes);
    ``tables``: table and map names, callable as functions; ``relative``: elements whose
    ``NAME.phi_rel`` (θ_b − θ_a) and ``NAME.w_rel`` (ω_b − ω_a) may be used. ``where`` words
    the place for messages ("a parameter", "a source").
    """

    where: str = "a parameter or attribute"
    time: bool = False
    nodes: frozenset[str] = frozenset()
    torques: frozenset[str] = frozenset()
    engaged: frozenset[str] = frozenset()  # dogs and couplings: NAME.engaged is 1 or 0
    masses: frozenset[str] = frozenset()  # of ``nodes``, the masses: NAME.x and NAME.v
    tables: Mapping[str, tuple[int, Table]] = field(default_factory=dict)
    # two-port elements (a, b ports; None: ground): NAME.phi_rel = θ_b − θ_a, NAME.w_rel
    relative: Mapping[str, tuple[str | None, str | None]] = field(default_factory=dict)
    # named quantities of the place (a mesh stiffness's ``phase``); they hide parameters
    variables: Mapping[str, Quantity] = field(default_factory=dict)


PARAMETERS_ONLY = Scope()


class ExpressionBuilder:
    """Turns expression ASTs into :class:`Quantity` objects.

    ``names`` maps a parameter name to its symbol and dimension; ``scope`` says what else may
    be referred to. Constant times at which the expression stops being smooth (the edges of
    step, ramp and pulse) are collected in :attr:`breakpoints`.
    """

    def __init__(self, names: Mapping[str, Quantity], *, all_names: frozenset[str] = frozenset(),
                 declared_later: Mapping[str, str] | None = None,
                 failed: frozenset[str] = frozenset(), scope: Scope = PARAMETERS_ONLY):
        self.names = names
        self.all_names = all_names or frozenset(names)
        self.declared_later = declared_later or {}
        self.failed = failed  # names whose own declaration had an error: no second report
        self.scope = scope
        self.breakpoints: list[sp.Expr] = []
        self.ramps: list[tuple[ast.Call, sp.Expr, sp.Expr]] = []  # (call, t0, t1): checked later
        # (call, width, period) of periodic pulses: 0 < width < period is checked later
        self.pulses: list[tuple[ast.Call, sp.Expr, sp.Expr]] = []

    def build(self, node: ast.Expr) -> Quantity:
        method = getattr(self, f"_{type(node).__name__.lower()}")
        q = method(node)
        expr = q.expr
        if isinstance(node, ast.Number) and expr.is_Rational:
            return q  # checked by _number
        if expr.is_Number or not (expr.free_symbols or expr.has(Interp1, Interp2)):
            try:  # a constant: it must be a finite real double
                folding.check(expr)
            except OutOfRange as err:
                raise ModelError.at(node.span, f"{_quote(node.span)} is {err}") from None
        return q

    def _number(self, node: ast.Number) -> Quantity:
        try:
            value = folding.literal(node.text)
        except OutOfRange as err:
            raise ModelError.at(node.span, f"the number {_quote(node.span)} is {err}") from None
        if node.unit is None:
            return Quantity(value, DIMENSIONLESS)
        unit = parse_unit(node.unit.text, node.unit.span, self.all_names)
        value = value * unit.factor
        if value.is_Rational:
            try:
                folding.check(value)
            except OutOfRange as err:
                raise ModelError.at(node.span, f"{_quote(node.span)} is {err}") from None
        return Quantity(value, unit.dim)

    def _name(self, node: ast.Name) -> Quantity:
        if node.name in self.scope.variables:
            return self.scope.variables[node.name]
        if node.name in self.names:
            return self.names[node.name]
        if node.name in self.failed:
            raise ModelError([])
        if node.name in CONSTANTS:
            return Quantity(CONSTANTS[node.name], DIMENSIONLESS)
        if node.name == "t":
            if not self.scope.time:
                raise ModelError.at(node.span, f"'t' (time) cannot be used in "
                                               f"{self.scope.where}")
            return Quantity(TIME, TIME_DIM)
        if node.name in FUNCTIONS or node.name in TIME_HELPERS:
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
        base, attr = node.base.name, node.attr.name
        if base in self.scope.masses:
            if attr not in _MASS_QUANTITIES:
                raise ModelError.at(node.attr.span, f"a mass has 'x' (position) and 'v' "
                                                    f"(speed), not '{attr}'")
            symbol, dim = _MASS_QUANTITIES[attr]
            return Quantity(symbol(base), dim)
        if base in self.scope.nodes and attr in _NODE_QUANTITIES:
            symbol, dim = _NODE_QUANTITIES[attr]
            return Quantity(symbol(base), dim)
        if base in self.scope.torques and attr == "tau":
            return Quantity(torque_of(base), TORQUE)
        if base in self.scope.relative and attr in _RELATIVE_QUANTITIES:
            of, dim = _RELATIVE_QUANTITIES[attr]
            a, b = self.scope.relative[base]
            zero = sp.Integer(0)
            return Quantity((of(b) if b else zero) - (of(a) if a else zero), dim)
        if base in self.scope.engaged and attr == "engaged":
            engaged = sp.Piecewise((1, sp.Eq(mode_of(base), ENGAGED)), (0, True))
            return Quantity(engaged, DIMENSIONLESS)
        if not (self.scope.nodes or self.scope.torques or self.scope.engaged
                or self.scope.relative):
            raise ModelError.at(node.span, f"'{base}.{attr}' is a quantity of the simulation; "
                                           f"{self.scope.where} may use only parameters and "
                                           "literals")
        if base in self.scope.nodes:
            raise ModelError.at(node.attr.span, f"a node has 'phi' (angle) and 'w' (speed), "
                                                f"not '{attr}'")
        if base in self.scope.torques or base in self.scope.relative:
            has = (["'tau' (its torque)"] if base in self.scope.torques else []) + (
                ["'phi_rel' and 'w_rel' (θ_b − θ_a, ω_b − ω_a)"]
                if base in self.scope.relative else [])
            raise ModelError.at(node.attr.span, f"element '{base}' has {' and '.join(has)}, "
                                                f"not '{attr}'")
        if base in self.scope.engaged:
            raise ModelError.at(node.attr.span, f"a dog clutch or coupling has 'engaged' (and "
                                                f"'tau' in probes), not '{attr}'")
        known = sorted(self.scope.nodes | self.scope.torques | self.scope.engaged
                       | set(self.scope.relative))
        raise ModelError.at(node.base.span, f"unknown node or element '{base}'"
                            + did_you_mean(base, known))

    def _unary(self, node: ast.Unary) -> Quantity:
        negative = False
        while isinstance(node, ast.Unary):  # a run of signs, without recursion
            negative ^= node.op == "-"
            node = node.operand
        q = self.build(node)
        return Quantity(-q.expr if negative else q.expr, q.dim)

    def _binary(self, node: ast.Binary) -> Quantity:
        if node.op in "+-":
            return self._sum(node)
        if node.op in "*/":
            return self._product(node)
        assert node.op == "^"
        return self._power(node)

    def _sum(self, node: ast.Binary) -> Quantity:
        first, links = _chain(node, "+-")
        a = self.build(first)
        terms = [a.expr]
        for op, right, partial in links:
            b = self.build(right)
            if not a.dim.compatible(b.dim):
                raise ModelError.at(partial.span, f"cannot {'add' if op == '+' else 'subtract'}"
                                                  f" {describe_dim(a.dim)} and "
                                                  f"{describe_dim(b.dim)}")
            terms.append(b.expr if op == "+" else -b.expr)
        return Quantity(sp.Add(*terms), a.dim)

    def _product(self, node: ast.Binary) -> Quantity:
        first, links = _chain(node, "*/")
        q = self.build(first)
        factors, dim = [q.expr], q.dim
        for op, right, partial in links:
            b = self.build(right)
            if op == "/" and b.expr == 0:
                raise ModelError.at(right.span, "division by zero")
            factors.append(b.expr if op == "*" else 1 / b.expr)
            dim = dim * b.dim if op == "*" else dim / b.dim
            self._check_dim(dim, partial.span)
        return Quantity(sp.Mul(*factors), dim)

    def _power(self, node: ast.Binary) -> Quantity:
        a, b = self.build(node.left), self.build(node.right)
        if not b.dim.dimensionless:
            raise ModelError.at(node.right.span, f"an exponent must be dimensionless, "
                                                 f"not {describe_dim(b.dim)}")
        dim = a.dim
        if not (a.dim.dimensionless and a.dim.A == 0):
            if not b.expr.is_Rational:
                raise ModelError.at(node.right.span, "a quantity with a unit can only be raised "
                                                     "to a constant power")
            dim = a.dim ** Fraction(int(b.expr.p), int(b.expr.q))
            self._check_dim(dim, node.span)
        try:
            return Quantity(folding.power(a.expr, b.expr), dim)
        except OutOfRange as err:
            where = node.right.span if a.expr.free_symbols else node.span
            raise ModelError.at(where, f"{_quote(where)} is {err}") from None

    @staticmethod
    def _check_dim(dim: Dim, span: Span) -> None:
        problem = dim_out_of_range(dim)
        if problem:
            raise ModelError.at(span, f"the unit of {_quote(span)} {problem}")

    def _call(self, node: ast.Call) -> Quantity:
        name = node.func.name
        if name in self.scope.tables:
            return self._lookup(node, *self.scope.tables[name])
        if name in TIME_HELPERS:
            return self._time_helper(node)
        fn = FUNCTIONS.get(name)
        if fn is None:
            known = [*FUNCTIONS, *TIME_HELPERS, *self.scope.tables]
            raise ModelError.at(node.func.span, f"unknown function '{name}'"
                                + did_you_mean(name, known))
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
            return Quantity(_apply(fn.build, args, node), DIMENSIONLESS)
        if fn.rule == "sign":
            return Quantity(_apply(fn.build, args, node), DIMENSIONLESS)
        if fn.rule == "mod" and args[1].expr.is_number and args[1].expr.is_zero:
            raise ModelError.at(node.args[1].span, f"mod() by zero: the divisor "
                                                   f"{_quote(node.args[1].span)} is 0")
        if fn.rule in ("same", "atan2", "mod"):
            for arg, q in zip(node.args[1:], args[1:], strict=True):
                if not q.dim.compatible(args[0].dim):
                    raise ModelError.at(arg.span, f"the arguments of {name}() must have the "
                                                  f"same dimension: {describe_dim(args[0].dim)} "
                                                  f"and {describe_dim(q.dim)}")
            dim = DIMENSIONLESS if fn.rule == "atan2" else args[0].dim
            return Quantity(_apply(fn.build, args, node), dim)
        assert fn.rule == "sqrt"
        dim = args[0].dim ** Fraction(1, 2)
        self._check_dim(dim, node.span)
        return Quantity(_apply(sp.sqrt, args, node), dim)

    def _lookup(self, node: ast.Call, index: int, table: Table) -> Quantity:
        want = [table.x_dim, table.y_dim] if table.is_map else [table.x_dim]
        kind = "map" if table.is_map else "table"
        if len(node.args) != len(want):
            raise ModelError.at(node.span, f"{kind} '{table.name}' takes {len(want)} "
                                           f"argument{'s' if len(want) > 1 else ''}, "
                                           f"got {len(node.args)}")
        args = [self.build(a) for a in node.args]
        for arg, q, dim in zip(node.args, args, want, strict=True):
            if not q.dim.compatible(dim):
                raise ModelError.at(arg.span, f"{kind} '{table.name}' is indexed by "
                                              f"{describe_dim(dim)}, not "
                                              f"{describe_dim(q.dim)}")
        # a table of time has kinks at its points: the integrator should stop there
        for q, axis in zip(args, (table.x, table.y), strict=False):
            if q.expr == TIME:
                self.breakpoints.extend(sp.Float(v) for v in axis)
        func = Interp2 if table.is_map else Interp1
        exprs = [q.expr for q in args]
        if table.periodic:  # x wrapped into [x0, x0 + period): x0 + mod(x − x0, period)
            x0 = sp.Float(table.x[0]) if table.x[0] != 0 else sp.Integer(0)
            exprs[0] = x0 + Modulo(exprs[0] - x0, sp.Float(table.period))
        return Quantity(func(sp.Integer(index), *exprs), table.value_dim)

    def _time_helper(self, node: ast.Call) -> Quantity:
        name = node.func.name
        if not self.scope.time:
            raise ModelError.at(node.func.span, f"{name}() is a function of time and cannot "
                                                f"be used in {self.scope.where}")
        lo, hi, dims = TIME_HELPERS[name]
        if not lo <= len(node.args) <= hi:
            want = f"{lo}" if lo == hi else f"{lo} or {hi}"
            raise ModelError.at(node.span, f"{name}() takes {want} arguments, "
                                           f"got {len(node.args)}")
        args = []
        for arg, dim in zip(node.args, dims, strict=False):
            q = self.build(arg)
            if not q.dim.compatible(dim):
                raise ModelError.at(arg.span, f"argument of {name}() must be "
                                              f"{describe_dim(dim)}, not {describe_dim(q.dim)}")
            if q.expr.free_symbols - {p.expr for p in self.names.values()}:
                raise ModelError.at(arg.span, f"the arguments of {name}() must be constant "
                                              "(parameters and literals)")
            args.append(q.expr)
        if name == "pulse" and len(args) == 3:
            self.pulses.append((node, args[1], args[2]))
        expr, edges = time_helper(name, args)
        self.breakpoints.extend(edges)
        if name == "ramp":
            self.ramps.append((node, args[0], args[1]))
        return Quantity(expr, DIMENSIONLESS)


def _chain(node: ast.Binary, ops: str) -> tuple[ast.Expr, list[tuple[str, ast.Expr, ast.Binary]]]:
    """A left-nested chain ``x0 op1 x1 op2 x2 …`` of operators in ``ops``: x0 and, in
    order, (op, operand, the partial chain up to that operand)."""
    links = []
    while isinstance(node, ast.Binary) and node.op in ops:
        links.append((node.op, node.right, node))
        node = node.left
    links.reverse()
    return node, links


def _apply(function: Callable[..., sp.Expr], args: list[Quantity], node: ast.Call) -> sp.Expr:
    """``function`` of the arguments; a SymPy failure (a comparison of values it cannot
    order, say) is a located error, not a traceback."""
    try:
        return function(*[q.expr for q in args])
    except (TypeError, ValueError, ArithmeticError, RecursionError):
        raise ModelError.at(node.span, f"{_quote(node.span)} is not a finite number") from None


_QUOTE_WIDTH = 40  # characters of an expression quoted in a message


def _quote(span: Span) -> str:
    """The source text of ``span`` in quotes, shortened to _QUOTE_WIDTH characters."""
    text = span.text
    return f"'{text}'" if len(text) <= _QUOTE_WIDTH else f"'{text[:_QUOTE_WIDTH - 1]}…'"


def describe_dim(dim: Dim) -> str:
    """Words for a dimension in messages: ``a quantity in kg*m^2``."""
    unit = dim.si_unit()
    return "a dimensionless number" if unit in ("1", "rad") else f"a quantity in {unit}"
