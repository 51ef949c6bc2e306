"""What both code generators share: the functions to emit, their arguments, CSE.

Every generated function is described by a :class:`Function`: a name, the expressions it
computes (in :class:`~ptmc.compiler.equations.Equations` symbols) and where each result
goes. The backends (:mod:`emit_python`, :mod:`emit_c`) differ only in how they print a
symbol, a table look-up and an assignment; the expressions, their order and the common
subexpressions are decided here, once.

Argument symbols map to ``(array, index)``: ``q`` angles and ``w`` speeds of the full
coordinates, ``p`` parameters, ``lam`` constraint forces (one per row), ``t`` time.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from ..core.symbols import TIME, angle_of, constraint_force, mode_of, speed_of
from .equations import Equations

GENERATOR_VERSION = "2"  # bump when generated code changes for the same model


@dataclass(frozen=True)
class Function:
    """One generated function: ``name(args) -> results``.

    ``results`` are (target, expression) pairs; a target is an index path into the output
    array (``(i,)`` or ``(i, j)``). ``shape`` is the output's shape per batch member.
    """

    name: str
    args: tuple[str, ...]
    shape: tuple[int, ...]
    results: tuple[tuple[tuple[int, ...], sp.Expr], ...]
    doc: str


def argument_symbols(eqs: Equations) -> dict[sp.Symbol, tuple[str, int]]:
    """Symbol → (argument array, index)."""
    table: dict[sp.Symbol, tuple[str, int]] = {TIME: ("t", -1)}
    for i, c in enumerate(eqs.coordinates):
        table[angle_of(c)] = ("q", i)
        table[speed_of(c)] = ("w", i)
    for k, prm in enumerate(eqs.parameters):
        table[prm.symbol] = ("p", k)
    for k, hybrid in enumerate(eqs.hybrids):
        table[mode_of(hybrid.element)] = ("mode", k)
    counts: dict[str, int] = {}
    for r, row in enumerate(eqs.rows):
        k = counts.get(row.element, 0)
        counts[row.element] = k + 1
        table[constraint_force(row.element, k)] = ("lam", r)
    return table


def functions(eqs: Equations) -> tuple[Function, ...]:
    """The functions every backend emits, in order."""
    n, m = eqs.n, len(eqs.rows)
    zero = sp.S.Zero
    motion = []
    for r, row in enumerate(eqs.rows):
        motion += [((0, r), row.angle if row.angle is not None else zero),
                   ((1, r), row.speed), ((2, r), row.accel)]
    initial = [((0, i), e) for i, e in enumerate(eqs.initial_phi) if e is not None]
    initial += [((1, i), e) for i, e in enumerate(eqs.initial_w) if e is not None]
    return (
        Function("mass", ("p",), (n, n), tuple(((i, j), e) for (i, j), e in eqs.mass),
                 "full-coordinate mass matrix M [kg*m^2]"),
        Function("mass_entries", ("p",), (len(eqs.mass),),
                 tuple(((k,), e) for k, (_, e) in enumerate(eqs.mass)),
                 "the nonzero entries of M, at MASS_POSITIONS [kg*m^2]"),
        Function("forces", ("t", "q", "w", "p", "mode"), (n,),
                 tuple(((i,), e) for i, e in enumerate(eqs.forces)),
                 "generalized forces f = -K q - C w + sources [N*m]"),
        Function("constraint_matrix", ("p",), (m, n),
                 tuple(((r, i), c) for r, row in enumerate(eqs.rows)
                       for i, c in row.coefficients),
                 "constraint rows G (one per row, full coordinates)"),
        Function("constraint_motion", ("t", "p"), (3, m), tuple(motion),
                 "prescribed motion of each row: r (angle rows only), r', r''"),
        Function("powers", ("t", "q", "w", "p", "mode"), (2 + len(eqs.hybrids),),
                 (((0,), eqs.power_in), ((1,), eqs.power_dissipated),
                  *(((2 + k,), h.dissipation) for k, h in enumerate(eqs.hybrids))),
                 "power of the torque sources, power dissipated, then the power each "
                 "hybrid element dissipates [W]: the rates of the energy states"),
        Function("potential", ("q", "p", "mode"), (1,), (((0,), eqs.potential),),
                 "potential energy [J]"),
        Function("outputs", ("t", "q", "w", "lam", "p", "mode"), (len(eqs.outputs),),
                 tuple(((k,), o.expr) for k, o in enumerate(eqs.outputs)),
                 "element torques [N*m], then probes"),
        Function("initial", ("p",), (2, n), tuple(initial),
                 "given initial angles and speeds (0 where not given)"),
        Function("breakpoints", ("p",), (len(eqs.breakpoints),),
                 tuple(((k,), b) for k, b in enumerate(eqs.breakpoints)),
                 "times at which the sources are not smooth [s]"),
        Function("hybrid_values", ("t", "q", "w", "p", "mode"), (len(eqs.hybrids), 6),
                 tuple(((k, j), e) for k, h in enumerate(eqs.hybrids)
                       for j, e in enumerate((h.x, h.x_rate, h.capacity, h.peak, h.half_lash,
                                              h.dissipation))),
                 "per hybrid element: x (w_rel or lash deflection), dx/dt, capacity [N*m], "
                 "peak, half backlash, dissipated power [W]"),
        Function("schedule_times", ("p",), (len(eqs.schedules),),
                 tuple(((k,), s.time) for k, s in enumerate(eqs.schedules)),
                 "times of the scheduled actions [s]"),
        Function("bounded_values", ("p",), (len(eqs.bounds),),
                 tuple(((k,), b.expr) for k, b in enumerate(eqs.bounds)),
                 "values that must stay in range (BOUNDS), for parameter sets given at run "
                 "time"),
    )


def derived_parameters(eqs: Equations) -> list[tuple[int, sp.Expr]]:
    """(index, definition) of every parameter defined from others, in declaration order.

    The runtime recomputes them for each batch member unless the member overrides them, so
    that ``k3 = 2*k2`` follows a swept ``k2``.
    """
    return [(k, prm.definition) for k, prm in enumerate(eqs.parameters)
            if isinstance(prm.definition, sp.Basic) and prm.definition.free_symbols
            and not prm.overridden]


# CSE temporaries are named ``cse.0``, ``cse.1``, …: a model name cannot contain a dot, so no
# parameter, node or element symbol can ever be mistaken for one (a parameter called ``_x0``
# once was). The printers spell them as locals (``_x0`` in Python, ``x0`` in C) that no
# model name reaches either: model symbols are printed only as array elements (``p[3]``).
TEMPORARY_PREFIX = "cse."


def temporary_index(symbol: sp.Symbol) -> int | None:
    """k for the CSE temporary ``cse.k``, else None."""
    name = symbol.name
    if name.startswith(TEMPORARY_PREFIX) and name[len(TEMPORARY_PREFIX):].isdigit():
        return int(name[len(TEMPORARY_PREFIX):])
    return None


def common_subexpressions(exprs: list[sp.Expr]) -> tuple[list[tuple[sp.Symbol, sp.Expr]],
                                                          list[sp.Expr]]:
    """SymPy CSE over all results of one function, with deterministic temporaries."""
    if not exprs:
        return [], []
    replacements, reduced = sp.cse(exprs, symbols=sp.numbered_symbols(TEMPORARY_PREFIX),
                                   order="canonical")
    return replacements, reduced
