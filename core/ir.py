"""The System IR: what a model means, independent of how it was written.

Produced by :func:`ptmc.dsl.elaborate.elaborate`, consumed by assembly and everything after.
All dataclasses are frozen; SymPy expressions are in the parameter symbols and in SI units.

Sign convention: every coordinate is positive in its own drive direction; the
relative angle of a two-port element is θ_b − θ_a and its torque acts +τ on b, −τ on a.
``None`` as a port means ground.
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from .diagnostics import Diagnostic, SourceFile, Span
from .symbols import Table
from .units import Dim

GROUND = "ground"


@dataclass(frozen=True)
class Parameter:
    """A named model parameter. ``value`` is in SI units of ``dim``."""

    name: str
    symbol: sp.Symbol
    value: float
    dim: Dim
    definition: sp.Expr  # in terms of earlier parameters' symbols
    doc: str | None
    span: Span
    overridden: bool = False
    input: bool = False  # ``NAME.tau`` of an ``input torque`` source (an FMU input)

    @property
    def unit(self) -> str:
        """The SI unit of ``value``, e.g. ``N*m/rad``."""
        return self.dim.si_unit()


@dataclass(frozen=True)
class Node:
    """A rotational coordinate θ [rad] with inertia J [kg·m²] and viscous loss c to ground
    [N·m·s/rad], or a translational one (a mass). A node whose total inertia is zero is
    massless."""

    name: str
    inertia: sp.Expr
    damping: sp.Expr
    doc: str | None
    span: Span
    # a mass (``mass NAME m = …``): the coordinate is a position x [m], its speed v [m/s],
    # ``inertia`` a mass [kg], ``damping`` a viscous loss [N·s/m]; results NAME.x, NAME.v
    translational: bool = False


@dataclass(frozen=True)
class Element:
    """An element instance: its kind (a key of the element registry), its ports (node names,
    ``None`` for ground) and its attributes as SymPy expressions in SI units."""

    name: str
    kind: str
    ports: tuple[str | None, ...]
    attrs: Mapping[str, sp.Expr]
    span: Span
    attr_spans: Mapping[str, Span] = field(default_factory=dict)
    doc: str | None = None

    def attr(self, name: str) -> sp.Expr:
        return self.attrs[name]


@dataclass(frozen=True)
class GearState:
    """A named configuration: the set of lockable elements that are locked in it."""

    name: str
    locked: frozenset[str]
    span: Span | None
    doc: str | None = None


@dataclass(frozen=True)
class InitialCondition:
    """Initial angle [rad] and/or speed [rad/s] of a node (None: not given, 0 by default)."""

    node: str
    phi: sp.Expr | None
    w: sp.Expr | None
    span: Span


@dataclass(frozen=True)
class Probe:
    """An extra output: an expression of time, node angles and speeds, element torques."""

    name: str
    expr: sp.Expr
    dim: Dim
    span: Span
    doc: str | None = None

    @property
    def unit(self) -> str:
        return self.dim.si_unit()


@dataclass(frozen=True)
class Schedule:
    """At ``time`` [s]: ``action`` (state, engage or disengage) on ``target``."""

    time: sp.Expr
    action: str
    target: str
    span: Span


@dataclass(frozen=True)
class System:
    """A whole elaborated model."""

    name: str
    description: str | None
    parameters: tuple[Parameter, ...]
    nodes: tuple[Node, ...]
    elements: tuple[Element, ...]
    states: tuple[GearState, ...]
    keep: tuple[str, ...] = ()
    files: tuple[SourceFile, ...] = ()
    tables: tuple[Table, ...] = ()
    initial: tuple[InitialCondition, ...] = ()
    probes: tuple[Probe, ...] = ()
    breakpoints: tuple[sp.Expr, ...] = ()  # constant times where sources are not smooth
    schedules: tuple[Schedule, ...] = ()
    warnings: tuple[Diagnostic, ...] = ()  # located remarks on a valid model

    def parameter(self, name: str) -> Parameter:
        return next(p for p in self.parameters if p.name == name)

    def node(self, name: str) -> Node:
        return next(n for n in self.nodes if n.name == name)

    def element(self, name: str) -> Element:
        return next(e for e in self.elements if e.name == name)

    def state(self, name: str) -> GearState:
        return next(s for s in self.states if s.name == name)

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.states)

    def values(self) -> dict[sp.Symbol, float]:
        """Parameter symbol → SI value, for numeric evaluation."""
        return {p.symbol: p.value for p in self.parameters}


def evaluate(expr: sp.Expr, values: Mapping[sp.Symbol, float]) -> float:
    """The float value of ``expr`` with parameters replaced by ``values``.

    Computed by SymPy to 15 digits. Where that fails on huge intermediate values (SymPy's
    arbitrary-precision floats give up on, e.g., sin(exp(1e300))), the expression is
    evaluated in IEEE doubles instead, so the result may be ±inf or nan: callers check
    finiteness. Raises ValueError if the value is complex or still symbolic.
    """
    if not isinstance(expr, sp.Basic):
        return float(expr)
    if expr.is_Rational or expr.is_Float:
        return float(expr)
    try:
        result = expr.xreplace(values)
        number = complex(result.evalf() if isinstance(result, sp.Basic) else result)
    except TypeError:  # still symbolic
        raise ValueError(f"{_short(expr)} is not a finite real number") from None
    except (ArithmeticError, RecursionError, ValueError):
        return _ieee(expr, values)
    if cmath.isnan(number):
        return math.nan
    if number.imag != 0:
        raise ValueError(f"{_short(expr)} is not a finite real number")
    return number.real


_IEEE_FUNCTIONS = {sp.exp: math.exp, sp.sin: math.sin, sp.cos: math.cos, sp.tan: math.tan}


def _ieee(expr: sp.Expr, values: Mapping[sp.Symbol, float]) -> float:
    """``expr`` in IEEE double arithmetic: overflow gives ±inf, an undefined value nan."""
    if expr.is_Number or expr.is_NumberSymbol:
        return float(expr)
    if expr.is_Symbol:
        if expr not in values:
            raise ValueError(f"{expr} is not a finite real number")
        return float(values[expr])
    args = [_ieee(a, values) for a in expr.args]
    with np.errstate(all="ignore"):
        if expr.is_Add:
            return float(np.sum(args))
        if expr.is_Mul:
            return float(np.prod(args))
        if expr.is_Pow:
            base, exponent = args
            if base < 0 and exponent != int(exponent):
                raise ValueError(f"{_short(expr)} is not a finite real number")
            return float(np.power(base, exponent))
        if expr.func in _IEEE_FUNCTIONS:
            try:
                return _IEEE_FUNCTIONS[expr.func](args[0])
            except OverflowError:
                return math.inf
            except ValueError:  # sin(inf)
                return math.nan
        if isinstance(expr, sp.Abs):
            return abs(args[0])
        if isinstance(expr, sp.atan2):
            return math.atan2(*args)
        if isinstance(expr, sp.Min | sp.Max):
            if any(math.isnan(a) for a in args):
                return math.nan
            return (min if isinstance(expr, sp.Min) else max)(args)
    raise ValueError(f"{_short(expr)} cannot be evaluated")


def _short(expr: sp.Expr) -> str:
    text = str(expr)
    return text if len(text) <= 60 else text[:59] + "…"
