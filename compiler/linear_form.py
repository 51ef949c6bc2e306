"""The affine form of a model's motion, for the exponential integrator.

A model is *linear and time-invariant* (LTI) when, in the full coordinates and for its gear
state, its generalised forces f and element-state rates ż are affine in the state
x = [q, ω, z] with coefficients that are constant in time, its mass matrix is constant, its
rigid rows have constant coefficients and prescribe no motion, and no element switches
modes by itself. Then

    M q̈ = f = J_f x + Σ_k e_k u_k(t),   ż = J_z x + Σ_k e_k u_k(t),

with J = ∂(f, ż)/∂x (expressions of the parameters only) and inputs u_k(t) (the parts of f
and ż at x = 0: torque sources, preloads), and the sources' power is at most quadratic,
P_in = Σ_{i≤j} c_ij x_i x_j + Σ_j π_j(t) x_j + π_0(t) with constant c_ij (a load −c ω has
the power −c ω²). The runtime (``runtime/exponential.py``) integrates such a
model exactly but for the polynomial representation of the inputs on each step.

The check is symbolic: an expression e is affine in x when the state enters it only through
sums, products and integer powers (a polynomial in x: no table, map, mod, sign or
Piecewise of the state) and every ∂e/∂x_j is free of x and of t.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from ..core.symbols import TIME, angle_of, speed_of, state_of
from .equations import Equations


@dataclass(frozen=True)
class LinearForm:
    """``reason``: empty when the model is LTI, else why not (for the message). Otherwise:

    - ``jacobian``: ((row, column), expression) of J; rows 0…n−1 are the forces on the
      coordinates, n… the element-state rates; columns index x = [q (n), ω (n), z].
    - ``inputs``: the expressions u_k(t) — first the forcing inputs, then the power inputs.
    - ``force_targets``: per forcing input, the row (as in ``jacobian``) it acts on.
    - ``power_states``: per power input, the state index j of its π_j (−1: π_0).
    - ``power_quadratic``: ((i, j), c_ij) with i ≤ j, the power's quadratic terms.
    """

    reason: str
    jacobian: tuple[tuple[tuple[int, int], sp.Expr], ...] = ()
    inputs: tuple[sp.Expr, ...] = ()
    force_targets: tuple[int, ...] = ()
    power_states: tuple[int, ...] = ()
    power_quadratic: tuple[tuple[tuple[int, int], sp.Expr], ...] = ()


def linear_form(eqs: Equations) -> LinearForm:
    """The model's affine form, or the first reason it has none."""
    reason = _structural_reason(eqs)
    if reason:
        return LinearForm(reason)
    x = ([angle_of(c) for c in eqs.coordinates] + [speed_of(c) for c in eqs.coordinates]
         + [state_of(s.element, s.name) for s in eqs.element_states])
    position = {s: j for j, s in enumerate(x)}
    state = frozenset(x)
    for (i, j), m in eqs.mass:
        if m.free_symbols & (state | {TIME}):
            return LinearForm(f"its mass matrix depends on the motion or on time "
                              f"(entry {eqs.coordinates[i]}, {eqs.coordinates[j]})")
    what = ([f"the forces on '{c}'" for c in eqs.coordinates]
            + [f"the rate of '{s.column}'" for s in eqs.element_states])
    n = eqs.n
    # the forces' stiffness and damping terms give their entries directly (a long chain's
    # thousands of them need no differentiation); the sources and rates are analysed
    linear: dict[tuple[int, int], sp.Expr] = {}
    for (i, j), v in [*((ij, -k) for ij, k in eqs.stiffness),
                      *(((i, n + j), -c) for (i, j), c in eqs.damping)]:
        if sp.sympify(v).free_symbols & (state | {TIME}):
            return LinearForm(f"{what[i]} are not linear in the motion with constant "
                              "coefficients")
        linear[(i, j)] = linear.get((i, j), sp.S.Zero) + v
    inputs, targets = [], []
    for row, expr in enumerate([*eqs.source_forces, *(s.rate for s in eqs.element_states)]):
        split = _affine(sp.sympify(expr), state, position, constant_coefficients=True)
        if split is None:
            verb = "are" if row < n else "is"
            return LinearForm(f"{what[row]} {verb} not linear in the motion with constant "
                              "coefficients")
        coefficients, rest = split
        for j, c in coefficients:
            linear[(row, j)] = linear.get((row, j), sp.S.Zero) + c
        if rest != 0:
            inputs.append(rest)
            targets.append(row)
    jacobian = [(ij, v) for ij, v in sorted(linear.items()) if v != 0]
    power = _quadratic(sp.sympify(eqs.power_in), state, position)
    if power is None:
        return LinearForm("the power of its sources is not a quadratic form of the motion "
                          "with constant coefficients")
    quadratic, coefficients, rest = power
    powers = [j for j, _ in coefficients]
    inputs += [c for _, c in coefficients]
    if rest != 0:
        inputs.append(rest)
        powers.append(-1)
    return LinearForm("", tuple(jacobian), tuple(inputs), tuple(targets), tuple(powers),
                      tuple(quadratic))


def _structural_reason(eqs: Equations) -> str:
    if eqs.schedules:
        return "it has a schedule"
    for h in eqs.hybrids:
        if h.discrete.automatic:
            return f"'{h.element}' switches modes by itself (events)"
    for row in eqs.rows:
        if row.kind == "prescribed":
            return f"'{row.element}' prescribes a motion"
        if row.varies:
            return f"the coefficients of '{row.element}' vary in time"
        if row.defect:
            return f"'{row.element}' has losses that depend on the direction of power"
    return ""


def _quadratic(expr: sp.Expr, state: frozenset, position: dict):
    """(((i, j), c_ij) for i ≤ j, [(j, π_j(t))], π_0(t)) of expr = Σ c_ij x_i x_j + Σ π_j x_j
    + π_0 with constant c_ij, or None when expr is no such form."""
    used = sorted(expr.free_symbols & state, key=position.__getitem__)
    zero = {s: sp.S.Zero for s in used}
    quadratic, linear = [], []
    for a, si in enumerate(used):
        first = sp.diff(expr, si)
        for sj in used[a:]:
            c = sp.diff(first, sj)
            if c.free_symbols & (state | {TIME}) or c.has(sp.Derivative):
                return None
            if c != 0:
                quadratic.append(((position[si], position[sj]), c if sj != si else c / 2))
        coefficient = first.xreplace(zero)
        if coefficient.free_symbols & state or coefficient.has(sp.Derivative):
            return None
        if coefficient != 0:
            linear.append((position[si], coefficient))
    if not _arithmetic_in(expr, state):
        return None
    return quadratic, linear, expr.xreplace(zero)


def _affine(expr: sp.Expr, state: frozenset, position: dict,
            constant_coefficients: bool) -> tuple[list[tuple[int, sp.Expr]], sp.Expr] | None:
    """(sorted (j, ∂expr/∂x_j), expr at x = 0), or None when expr is not affine in x (or,
    with ``constant_coefficients``, when a coefficient depends on time)."""
    used = sorted(expr.free_symbols & state, key=position.__getitem__)
    coefficients = []
    for s in used:
        c = sp.diff(expr, s)
        banned = state | {TIME} if constant_coefficients else state
        if c.free_symbols & banned or c.has(sp.Derivative):
            return None
        coefficients.append((position[s], c))
    if not _arithmetic_in(expr, state):
        return None
    return coefficients, expr.xreplace({s: sp.S.Zero for s in used})


def _arithmetic_in(expr: sp.Expr, state: frozenset) -> bool:
    """Whether the state enters expr only through sums, products and non-negative integer
    powers (so that expr is a polynomial in it, whose degree the derivatives then bound).
    Rejects what a derivative would not: a table's slope of the state (piecewise constant,
    derivative 0), mod(φ, 2π) (derivative 1), a Piecewise in the state."""
    stack = [expr]
    while stack:
        e = stack.pop()
        if e.is_Symbol or not (e.free_symbols & state):
            continue
        if e.is_Add or e.is_Mul:
            stack.extend(e.args)
        elif (e.is_Pow and e.exp.is_Integer and e.exp >= 0
              and not (e.exp.free_symbols & state)):
            stack.append(e.base)
        else:
            return False
    return True
