"""The mean of an attribute over one mesh cycle (a mesh stiffness that varies with angle).

An attribute that varies over the mesh cycle is an expression of :data:`MESH_PHASE`
φ ∈ [0, 2π) [rad]. Free vibration takes its cycle mean

    k̄ = (1/2π)·∫₀^{2π} k(φ) dφ,

computed by the midpoint rule on a uniform grid of :data:`CYCLE_POINTS` intervals joined
with the points of every table the expression looks up at φ (directly or through a
periodic table's wrap). That is exact for a table (linear between its points, held beyond
its ends; a jump, at the wrap of a periodic table, falls on an interval end), spectrally
accurate for smooth periodic expressions (the integrand is periodic), and within about
jump/CYCLE_POINTS for an expression with jumps (``sign``, ``mod``) inside an interval.
The mean stays symbolic in the parameters the expression uses.
"""

from __future__ import annotations

import math

import sympy as sp

from .symbols import MESH_PHASE, Interp1, Modulo, Table, looked_up

CYCLE_POINTS = 1024  # midpoint-rule intervals over one mesh cycle (before table points)
TWO_PI = 2 * math.pi
MEAN_ROUNDING = 1e-12  # relative size of the quadrature's rounding in a symbolic mean


def _table_points(expr: sp.Expr, tables: tuple[Table, ...]) -> set[float]:
    """Phases in (0, 2π) where a table that ``expr`` looks up at φ has a point."""
    points: set[float] = set()
    for call in expr.atoms(Interp1):
        table = tables[int(call.args[0])]
        arg = call.args[1]
        if arg == MESH_PHASE:  # the table at φ
            points.update(x for x in table.x if 0 < x < TWO_PI)
        elif arg.has(Modulo) and arg.has(MESH_PHASE) and table.periodic:
            # a periodic table at φ: x0 + mod(φ − x0, P), points at x_i + m·P
            period = table.period
            for x in table.x:
                m = math.floor(-x / period)
                while x + m * period < TWO_PI:
                    if 0 < x + m * period < TWO_PI:
                        points.add(x + m * period)
                    m += 1
    return points


def cycle_mean(expr: sp.Expr, tables: tuple[Table, ...]) -> sp.Expr:
    """(1/2π)·∫₀^{2π} expr dφ over the mesh phase (see the module docstring); ``expr``
    itself when it does not depend on the phase."""
    if not isinstance(expr, sp.Basic) or not expr.has(MESH_PHASE):
        return expr
    grid = {TWO_PI * i / CYCLE_POINTS for i in range(CYCLE_POINTS + 1)}
    phases = sorted(grid | _table_points(expr, tables))
    middles = [(a + b) / 2 for a, b in zip(phases, phases[1:], strict=False)]
    values = [looked_up(expr.xreplace({MESH_PHASE: sp.Float(p)}), tables) for p in middles]
    if all(v.is_number for v in values) and len({float(v) for v in values}) == 1:
        return sp.Float(float(values[0]))  # a constant table: exactly its value
    terms = [(b - a) * v for a, b, v in zip(phases, phases[1:], values, strict=False)]
    mean = sp.Add(*terms) / TWO_PI
    return sp.Float(float(mean)) if mean.is_number else _tidy(sp.expand(mean))


def _tidy(mean: sp.Expr) -> sp.Expr:
    """The expanded mean with the rounding of the quadrature cleaned off its coefficients:
    terms below MEAN_ROUNDING of the largest dropped, and coefficients within MEAN_ROUNDING
    of a simple fraction (denominator at most 1000) made that fraction (the mean of
    k0·(1 + ε·cos φ) is k0, not 0.999999999999999·k0 − 1.3e-16·ε·k0)."""
    terms = sp.Add.make_args(mean)
    coefficients = [t.as_coeff_Mul() for t in terms]
    largest = max(abs(float(c)) for c, _ in coefficients)
    kept = []
    for c, rest in coefficients:
        value = float(c)
        if abs(value) < MEAN_ROUNDING * largest:
            continue
        simple = sp.Rational(value).limit_denominator(1000)
        kept.append((simple if abs(simple - value) <= MEAN_ROUNDING * abs(value) else c) * rest)
    return sp.Add(*kept)
