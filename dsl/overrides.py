"""Parameter values given as text with a unit (``"1500 N*m/deg"``): the overrides of
:func:`ptmc.load` and ``-p``, and the run-time parameter values of ``Model.simulate``."""

from __future__ import annotations

import math

from ..core.diagnostics import SourceFile, Span
from ..core.errors import ModelError, UsageError, override
from ..core.ir import evaluate
from ..core.units import Dim, parse_unit
from .expressions import ExpressionBuilder, Quantity, describe_dim
from .parser import parse_expression


def override_quantity(name: str, raw: str, dim: Dim) -> Quantity:
    """The value of parameter ``name`` (of dimension ``dim``) given as text, in SI:
    ``"1500 N*m/deg"``; a number without a unit is taken in SI units. A UsageError says
    what is wrong, naming the override as the caller wrote it."""
    try:
        q = ExpressionBuilder({}).build(parse_expression(raw))
    except ModelError as err:
        raise UsageError(f"{override(name, raw)}: {err.first.message}") from None
    if not _finite_constant(q.expr):
        raise UsageError(f"{override(name, raw)}: the value is not a finite number")
    if q.dim.dimensionless or q.dim.compatible(dim):
        return Quantity(q.expr, dim)
    raise UsageError(f"{override(name, raw)}: '{name}' is {describe_dim(dim)}, but the value "
                     f"is {describe_dim(q.dim)}")


def override_si(name: str, raw: str, unit: str) -> float:
    """:func:`override_quantity` for a parameter whose SI unit is the text ``unit``
    (``"N*m/rad"``, ``"1"``), as a float: a run-time parameter value given with a unit."""
    dim = parse_unit(unit, Span(SourceFile("<unit>", unit), 1, 1, 1, len(unit) + 1)).dim
    return evaluate(override_quantity(name, raw, dim).expr, {})


def _finite_constant(expr) -> bool:
    try:
        return math.isfinite(evaluate(expr, {}))
    except ValueError:
        return False
