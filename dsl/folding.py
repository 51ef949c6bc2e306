"""Bounded constant arithmetic for expressions: literals, range checks and powers.

SymPy folds constants exactly, and exact arithmetic has no bounds: ``10^10^10`` or
``1 mm^99999999`` would compute numbers with billions of digits. The helpers here keep every
constant within the range of a double (|x| ≤ 1.8e308; a nonzero exact rational at least
2.2e-308) and real, and compute a power exactly only while that is cheap (the result needs
at most :data:`~ptmc.core.limits.MAX_EXACT_BITS` bits), in floating point otherwise. Normal
values stay exact: ``0.25`` is 1/4, ``30 deg`` is π/6.

Each function raises :class:`OutOfRange` with the reason; the expression builder turns it
into a located error.
"""

from __future__ import annotations

import cmath
import math
import re

import sympy as sp

from ..core.limits import (
    LARGEST,
    MAX_EXACT_BITS,
    MAX_LITERAL_DIGITS,
    MAX_SYMBOLIC_EXPONENT,
    SMALLEST,
)

_LOG10_2 = math.log10(2)
_LOG10_LARGEST = math.log10(LARGEST)
_LOG10_SMALLEST = math.log10(SMALLEST)
_NON_FINITE = (sp.nan, sp.zoo, sp.oo, -sp.oo)
_LITERAL = re.compile(r"(\d*)(?:\.(\d*))?(?:[eE]([+-]?)(\d+))?\Z")
_MAX_EXPONENT_DIGITS = 6  # an exponent field longer than this is far out of range


class OutOfRange(ArithmeticError):
    """A constant that is not a finite real double, or a power too large to compute."""


def literal(text: str) -> sp.Rational:
    """The exact value of a number literal (``12``, ``0.25``, ``4e8``, ``.5``, ``1.2E-3``).

    At most MAX_LITERAL_DIGITS significant digits; the value must lie in the range of a
    double. No string-to-integer conversion of unbounded length is made.
    """
    match = _LITERAL.match(text)
    if match is None:  # the lexer only passes literals; keep a clear message anyway
        raise OutOfRange(f"'{text}' is not a number")
    whole, frac = match.group(1), match.group(2) or ""
    sign, exponent = match.group(3) or "", match.group(4) or "0"
    digits = whole + frac
    stripped = digits.lstrip("0")
    if not stripped:
        return sp.Integer(0)
    significant = stripped.rstrip("0")
    if len(significant) > MAX_LITERAL_DIGITS:
        raise OutOfRange(f"longer than {MAX_LITERAL_DIGITS} significant digits (it has "
                         f"{len(significant)}); write an exponent, e.g. 1.5e20")
    exponent = exponent.lstrip("0") or "0"
    if len(exponent) > _MAX_EXPONENT_DIGITS:
        raise _too_small(None) if sign == "-" else _too_large(None)
    e = int(sign + exponent)
    lead = len(digits) - len(stripped)  # zeros before the first significant digit
    magnitude = e + len(whole) - lead - 1  # decimal exponent of the first significant digit
    if magnitude > _LOG10_LARGEST + 1:
        raise _too_large(magnitude)
    if magnitude < _LOG10_SMALLEST - 1:
        raise _too_small(magnitude)
    scale = e + (len(stripped) - len(significant)) - len(frac)
    mantissa = int(significant)
    value = sp.Rational(mantissa * 10**scale, 1) if scale >= 0 else \
        sp.Rational(mantissa, 10**-scale)
    check(value)
    return value


def check(value: sp.Expr) -> None:
    """Raise OutOfRange unless a constant ``value`` is a finite real within a double's range.

    An exact rational is checked by its size first, so that checking costs nothing even for
    a huge one; other constants (π/6, sqrt(2), exp(3)) are evaluated to 15 digits.
    """
    if value in _NON_FINITE:
        raise OutOfRange("not a finite number")
    if value.is_Rational:
        if value.p == 0:
            return
        estimate = (abs(value.p).bit_length() - value.q.bit_length()) * _LOG10_2
        if estimate > _LOG10_LARGEST + 1 or estimate < _LOG10_SMALLEST - 1:
            raise (_too_large if estimate > 0 else _too_small)(estimate)
        magnitude = abs(float(value))  # correctly rounded; inf when too large
        if magnitude > LARGEST:
            raise _too_large(estimate)
        if magnitude < SMALLEST:
            raise _too_small(estimate)
        return
    number = numeric(value)
    if abs(number) > LARGEST:
        raise _too_large(None)


def numeric(value: sp.Expr) -> float:
    """The float value of a constant expression; OutOfRange if it is not finite and real."""
    try:
        z = complex(value.evalf() if isinstance(value, sp.Basic) else value)
    except (TypeError, ValueError, ArithmeticError, RecursionError):
        raise OutOfRange("not a finite number") from None
    if cmath.isnan(z):
        raise OutOfRange("not a finite number")
    if z.imag != 0:
        raise OutOfRange("not a real number")
    if math.isinf(z.real):
        raise _too_large(None)
    return z.real


def power(base: sp.Expr, exponent: sp.Expr) -> sp.Expr:
    """``base ** exponent`` with bounded work.

    A constant exponent of an expression in parameters is at most MAX_SYMBOLIC_EXPONENT in
    magnitude (``(a+b)^n`` is expanded in the matrices). A constant power is checked against
    the range of a double before it is computed, and computed in floating point when the
    exact result would need more than MAX_EXACT_BITS bits.
    """
    if exponent.free_symbols:
        return base**exponent
    b = numeric(exponent)
    if base.free_symbols:
        if abs(b) > MAX_SYMBOLIC_EXPONENT:
            raise OutOfRange(f"an exponent of an expression in parameters is at most "
                             f"{MAX_SYMBOLIC_EXPONENT} in magnitude, not {b:g}")
        return base**exponent
    a = numeric(base)
    if a == 0:
        if b < 0:
            raise OutOfRange("division by zero (zero to a negative power)")
        return base**exponent
    estimate = b * math.log10(abs(a))
    if estimate > _LOG10_LARGEST + 1:
        raise _too_large(estimate)
    if estimate < _LOG10_SMALLEST - 1:
        raise _too_small(estimate)
    exact_bits = abs(b) * (_bits(base) if base.is_Rational else math.inf)
    if exponent.is_Rational and exact_bits <= MAX_EXACT_BITS:
        return base**exponent
    if base.is_Float or exponent.is_Float:
        return base**exponent  # SymPy floats: bounded precision
    if not base.is_Rational and abs(b) <= MAX_SYMBOLIC_EXPONENT:
        return base**exponent  # e.g. pi^3, sqrt(2)^4: small enough to keep exact
    try:
        result = a**b
    except OverflowError:
        raise _too_large(estimate) from None
    if isinstance(result, complex):
        raise OutOfRange("not a real number")
    return sp.Float(result)


def _bits(value: sp.Rational) -> int:
    return abs(value.p).bit_length() + value.q.bit_length()


def _too_large(log10: float | None) -> OutOfRange:
    about = f"about 1e+{log10:.0f}, " if log10 is not None and log10 < 1e15 else ""
    return OutOfRange(f"too large ({about}beyond the range of a double, {LARGEST:.2g})")


def _too_small(log10: float | None) -> OutOfRange:
    about = f"about 1e{log10:.0f}, " if log10 is not None and log10 > -1e15 else ""
    return OutOfRange(f"too small ({about}below the smallest normal double, {SMALLEST:.2g}; "
                      "write 0 for zero)")
