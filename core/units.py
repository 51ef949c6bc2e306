"""Units and dimensions.

Every literal's unit is converted to SI at elaboration. A :class:`Dim` holds exponents of
mass, length, time and plane angle. Angle follows SI (radian is dimensionless) for
*checking*: ``N*m/rad`` and ``N*m`` are compatible, so a mesh's ``k·r²`` is a torsional
stiffness. The angle exponent is kept only to print SI units the way engineers write them
(``N*m/rad``, ``rad/s``). Conversion factors are exact SymPy numbers (``deg`` = π/180).

Unit syntax (no spaces inside): ``NAME``, ``NAME^INT``, products ``*``, quotients ``/``
(left to right) and one level of parentheses: ``N*m/(rev/min)``; ``1`` is dimensionless (for
the columns of a CSV table). A unit power is at most
:data:`~ptmc.core.limits.MAX_UNIT_POWER` in magnitude and every exponent of a dimension at
most :data:`~ptmc.core.limits.MAX_DIM_EXPONENT` (numerator and denominator).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from fractions import Fraction

import sympy as sp

from .diagnostics import Span, did_you_mean
from .errors import ModelError
from .limits import MAX_DIM_EXPONENT, MAX_NESTING, MAX_UNIT_POWER


@dataclass(frozen=True)
class Dim:
    """Exponents of kilogram, metre, second and radian."""

    M: Fraction = Fraction(0)
    L: Fraction = Fraction(0)
    T: Fraction = Fraction(0)
    A: Fraction = Fraction(0)

    def __mul__(self, other: Dim) -> Dim:
        return Dim(self.M + other.M, self.L + other.L, self.T + other.T, self.A + other.A)

    def __truediv__(self, other: Dim) -> Dim:
        return Dim(self.M - other.M, self.L - other.L, self.T - other.T, self.A - other.A)

    def __pow__(self, p: Fraction | int) -> Dim:
        p = Fraction(p)
        return Dim(self.M * p, self.L * p, self.T * p, self.A * p)

    def compatible(self, other: Dim) -> bool:
        """Equal in SI base dimensions (the angle exponent is not checked)."""
        return (self.M, self.L, self.T) == (other.M, other.L, other.T)

    @property
    def dimensionless(self) -> bool:
        return self.compatible(DIMENSIONLESS)

    @property
    def integral(self) -> bool:
        return all(x.denominator == 1 for x in (self.M, self.L, self.T, self.A))

    def si_unit(self) -> str:
        """The SI unit as an engineer writes it: ``N*m/rad``, ``kg*m^2``, ``N*s/m``, ``Pa``
        (a pressure or modulus), ``1``."""
        m, length, t, a = self.M, self.L, self.T, self.A
        if (m, length, t, a) == (1, -1, -2, 0):
            return "Pa"
        num: list[str] = []
        den: list[str] = []
        if m >= 1 and t <= -1:  # express through newtons: N = kg*m/s^2
            newtons = min(m, -t / 2) if t <= -2 else Fraction(1)
            num.append(_power("N", newtons))
            m, length, t = m - newtons, length - newtons, t + 2 * newtons
        for symbol, exp in (("kg", m), ("m", length), ("s", t), ("rad", a)):
            if exp > 0:
                num.append(_power(symbol, exp))
            elif exp < 0:
                den.append(_power(symbol, -exp))
        text = "*".join(num) if num else "1"
        if den:
            text += "/" + (den[0] if len(den) == 1 else "(" + "*".join(den) + ")")
        return text if (num or den) else "1"


def dim_out_of_range(dim: Dim) -> str | None:
    """Why the exponents of ``dim`` are out of range (words after "the unit of X"), or None."""
    for symbol, exp in (("kg", dim.M), ("m", dim.L), ("s", dim.T), ("rad", dim.A)):
        if abs(exp) > MAX_DIM_EXPONENT or exp.denominator > MAX_DIM_EXPONENT:
            shown = f"{float(exp):.3g}" if abs(exp) > 10**6 else str(exp)
            return (f"has {symbol} to the power {shown}; a unit's exponents are at most "
                    f"{MAX_DIM_EXPONENT} in magnitude, with denominators up to "
                    f"{MAX_DIM_EXPONENT}")
    return None


def _power(symbol: str, exp: Fraction) -> str:
    if exp == 1:
        return symbol
    return f"{symbol}^{exp}" if exp.denominator == 1 else f"{symbol}^({exp})"


DIMENSIONLESS = Dim()
MASS = Dim(M=Fraction(1))
LENGTH = Dim(L=Fraction(1))
TIME = Dim(T=Fraction(1))
ANGLE = Dim(A=Fraction(1))
INERTIA = MASS * LENGTH**2
TORQUE = INERTIA / TIME**2
TORSIONAL_STIFFNESS = TORQUE / ANGLE
TORSIONAL_DAMPING = TORQUE * TIME / ANGLE
FORCE = MASS * LENGTH / TIME**2
LINEAR_STIFFNESS = FORCE / LENGTH
LINEAR_DAMPING = FORCE * TIME / LENGTH
ANGULAR_SPEED = ANGLE / TIME
FREQUENCY = DIMENSIONLESS / TIME


@dataclass(frozen=True)
class Unit:
    """An SI conversion factor (exact) and a dimension."""

    factor: sp.Expr
    dim: Dim

    def __mul__(self, other: Unit) -> Unit:
        return Unit(self.factor * other.factor, self.dim * other.dim)

    def __truediv__(self, other: Unit) -> Unit:
        return Unit(self.factor / other.factor, self.dim / other.dim)

    def __pow__(self, p: int) -> Unit:
        return Unit(self.factor**p, self.dim**p)


def _u(factor, dim: Dim) -> Unit:
    return Unit(sp.nsimplify(factor) if not isinstance(factor, sp.Basic) else factor, dim)


_R = sp.Rational
INCH = _R(254, 10**4)  # m, exactly
POUND = _R(45359237, 10**8)  # kg, exactly
POUND_FORCE = POUND * _R(980665, 10**5)  # N: a pound under standard gravity
UNITS: dict[str, Unit] = {
    # length
    "m": _u(1, LENGTH), "mm": _u(_R(1, 1000), LENGTH), "cm": _u(_R(1, 100), LENGTH),
    "um": _u(_R(1, 10**6), LENGTH), "km": _u(1000, LENGTH),
    # mass
    "kg": _u(1, MASS), "g": _u(_R(1, 1000), MASS),
    # time
    "s": _u(1, TIME), "ms": _u(_R(1, 1000), TIME), "us": _u(_R(1, 10**6), TIME),
    "min": _u(60, TIME), "h": _u(3600, TIME),
    # angle and rotational speed
    "rad": _u(1, ANGLE), "deg": _u(sp.pi / 180, ANGLE), "rev": _u(2 * sp.pi, ANGLE),
    "rpm": _u(sp.pi / 30, ANGULAR_SPEED),
    # frequency
    "Hz": _u(1, FREQUENCY),
    # force, energy, power, pressure
    "N": _u(1, FORCE), "kN": _u(1000, FORCE),
    "J": _u(1, FORCE * LENGTH), "kJ": _u(1000, FORCE * LENGTH),
    "W": _u(1, FORCE * LENGTH / TIME), "kW": _u(1000, FORCE * LENGTH / TIME),
    "Pa": _u(1, FORCE / LENGTH**2), "kPa": _u(1000, FORCE / LENGTH**2),
    "MPa": _u(10**6, FORCE / LENGTH**2), "GPa": _u(10**9, FORCE / LENGTH**2),
    "bar": _u(10**5, FORCE / LENGTH**2),
    # imperial (international yard and pound, 1959; standard gravity 9.80665 m/s^2)
    "in": _u(INCH, LENGTH), "ft": _u(12 * INCH, LENGTH),
    "lb": _u(POUND, MASS), "lbf": _u(POUND_FORCE, FORCE),
    "psi": _u(POUND_FORCE / INCH**2, FORCE / LENGTH**2),
    "hp": _u(550 * 12 * INCH * POUND_FORCE, FORCE * LENGTH / TIME),  # mechanical horsepower
}
# ``r`` (revolution) is a unit only before a '/', as in ISO's r/min: alone it is too easily
# a parameter glued to a unit (2 N*m*r).
REVOLUTION_BEFORE_SLASH = "r"
# SI prefixes: a did-you-mean never offers the same unit with another prefix (GPa → Pa is
# a factor 1e9), nor one that differs from the name only in a prefix's case (mpa → MPa).
PREFIXES = ("T", "G", "M", "k", "h", "c", "m", "u", "n", "p")

# Common ways of writing a unit that ptmc does not accept, and what to write instead.
_ALIASES = {
    "Nm": "N*m", "nm": "N*m", "kgm2": "kg*m^2", "kgm^2": "kg*m^2", "sec": "s",
    "RPM": "rpm", "rev_min": "rpm", "hz": "Hz", "degree": "deg", "degrees": "deg",
    "radian": "rad", "radians": "rad", "mu": "um", "micron": "um", "Nms": "N*m*s",
    "kNm": "kN*m", "Nmm": "N*mm", "inch": "in", "inches": "in", "feet": "ft", "foot": "ft",
    "lbs": "lb", "lbm": "lb", "lbft": "lbf*ft", "lb_ft": "lbf*ft", "ftlb": "lbf*ft",
    "lbin": "lbf*in", "HP": "hp", "bhp": "hp", "rps": "rev/s", "gpa": "GPa", "kpa": "kPa",
}

_TOKEN = re.compile(r"\s*(?:(?P<name>[A-Za-z_][A-Za-z0-9_]*)|(?P<op>[*/^()])|(?P<int>-?\d+))")


def parse_unit(text: str, span: Span, known_names: frozenset[str] = frozenset()) -> Unit:
    """Parse the unit of a literal; errors point at the offending part of ``text``.

    ``known_names`` (the model's parameter names) improve the message when a parameter was
    glued to a unit, as in ``2 N*m*k`` for ``2 N*m * k``.
    """
    unit = _PARSED.get(text)
    if unit is None:
        unit = _UnitParser(text, span, known_names).parse()
        if len(_PARSED) < _PARSED_SIZE:
            _PARSED[text] = unit
    return unit


_PARSED: dict[str, Unit] = {}  # unit text → Unit, for the units that parsed without error
_PARSED_SIZE = 4096


class _UnitParser:
    def __init__(self, text: str, span: Span, known_names: frozenset[str]):
        self.text, self.span, self.known = text, span, known_names
        self.tokens: list[tuple[str, str, int]] = []
        pos = 0
        while pos < len(text):
            m = _TOKEN.match(text, pos)
            if not m or m.end() == pos:
                raise self._error(pos, 1, f"unexpected '{text[pos]}' in unit '{text}'")
            kind = m.lastgroup or ""
            self.tokens.append((kind, m.group(kind), m.start(kind)))
            pos = m.end()
        self.i = 0

    def _error(self, offset: int, length: int, message: str) -> ModelError:
        return ModelError.at(self.span.shifted(offset, length), message)

    def _peek(self) -> tuple[str, str, int] | None:
        return self.tokens[self.i] if self.i < len(self.tokens) else None

    def parse(self) -> Unit:
        unit = self._product()
        if self._peek() is not None:
            _, value, pos = self._peek()
            raise self._error(pos, len(value), f"unexpected '{value}' in unit '{self.text}'")
        return unit

    def _product(self, depth: int = 0) -> Unit:
        unit = self._factor(depth)
        while (tok := self._peek()) and tok[1] in "*/":
            self.i += 1
            rhs = self._factor(depth)
            unit = unit * rhs if tok[1] == "*" else unit / rhs
            self._check_dim(unit)
        return unit

    def _check_dim(self, unit: Unit) -> None:
        problem = dim_out_of_range(unit.dim)
        if problem:
            raise self._error(0, len(self.text), f"unit '{self.text}' {problem}")

    def _factor(self, depth: int) -> Unit:
        tok = self._peek()
        if tok is None:
            raise self._error(len(self.text), 1, f"unit '{self.text}' is incomplete")
        kind, value, pos = tok
        self.i += 1
        if value == "(":
            if depth >= MAX_NESTING:
                raise self._error(pos, 1, f"parentheses in unit '{self.text}' are nested more "
                                          f"than {MAX_NESTING} deep")
            unit = self._product(depth + 1)
            close = self._peek()
            if close is None or close[1] != ")":
                raise self._error(pos, 1, f"unclosed '(' in unit '{self.text}'")
            self.i += 1
        elif kind == "name":
            after = self._peek()
            if value == REVOLUTION_BEFORE_SLASH and after is not None and after[1] == "/":
                unit = UNITS["rev"]
            else:
                unit = self._lookup(value, pos)
        elif value == "1":  # dimensionless, as in csv("f.csv", "rpm", "1", "N*m") or 1/s
            unit = Unit(sp.Integer(1), DIMENSIONLESS)
        else:
            raise self._error(pos, len(value), f"unexpected '{value}' in unit '{self.text}'")
        if (tok := self._peek()) and tok[1] == "^":
            self.i += 1
            exp = self._peek()
            if exp is None or exp[0] != "int":
                raise self._error(tok[2], 1, "a unit power must be an integer, e.g. m^2")
            self.i += 1
            digits = exp[1].lstrip("-").lstrip("0") or "0"
            if len(digits) > len(str(MAX_UNIT_POWER)) or int(digits) > MAX_UNIT_POWER:
                raise self._error(exp[2], len(exp[1]), f"a unit power is at most "
                                  f"{MAX_UNIT_POWER} in magnitude, not {exp[1][:20]}")
            unit = unit ** (-int(digits) if exp[1].startswith("-") else int(digits))
            self._check_dim(unit)
        return unit

    def _lookup(self, name: str, pos: int) -> Unit:
        if name in UNITS:
            return UNITS[name]
        if name in _ALIASES:
            hint = f"; write '{_ALIASES[name]}'"
        elif name in self.known:
            hint = (f"; '{name}' is a parameter: put a space before '*' or '/' to multiply "
                    f"by it, e.g. '2 N*m * {name}'")
        elif name == REVOLUTION_BEFORE_SLASH:
            hint = "; 'r' is a revolution only in 'r/min' or 'r/s': write 'rev'"
        elif len(name) > 1 and name[0] in PREFIXES and name[1:] in UNITS:
            hint = (f"; ptmc has no '{name[1:]}' with the prefix '{name[0]}': give the value "
                    f"in '{name[1:]}'")
        else:
            hint = did_you_mean(name, [u for u in UNITS if not _other_prefix(name, u)])
        raise self._error(pos, len(name), f"unknown unit '{name}'{hint}")


def _other_prefix(name: str, unit: str) -> bool:
    """Whether ``unit`` is a unit that ``name`` could be with another SI prefix: ``Pa`` or
    ``kPa`` for ``GPa``, ``MPa`` for ``mpa`` (m and M are both prefixes), ``N`` for ``KN``
    (K is no prefix: it stands for k). Suggesting it would change the magnitude."""
    def splits(text: str, typed: bool) -> set[tuple[str, str]]:
        out = {("", text.lower())}
        for letter, rest in ((text[:1], text[1:]),) if len(text) > 1 else ():
            if letter in PREFIXES:
                out.add((letter, rest.lower()))
            elif typed:  # a letter that is a prefix in the other case means that prefix
                other = [p for p in (letter.lower(), letter.upper()) if p in PREFIXES]
                if len(other) == 1:
                    out.add((other[0], rest.lower()))
        return out
    return any(p != q and b == c for p, b in splits(name, True) for q, c in splits(unit, False))


def format_si(value: float, dim: Dim) -> str:
    """``value`` with its SI unit, for messages and listings."""
    unit = dim.si_unit()
    return f"{value:g}" if unit == "1" else f"{value:g} {unit}"
