"""Constraint elimination per gear state: q = T·q_r, reduced M_r = Tᵀ M T (and C, K).

The constraint rows active in a state (rigid gears always, couplings when the state locks
them) are processed in declaration order. Each row, with the coordinates eliminated so far
substituted, eliminates the coordinate that comes first in the assembly's
``elimination_order`` among those it still involves; a row that reduces to 0 = 0 is
redundant (a consistent gear loop). A row that leaves a single coordinate fixes it at zero:
correct when the constraints reach ground (a locked brake), a jam otherwise: conflicting
ratios around a loop. The reduced mass matrix must be positive definite; when it is not,
the massless nodes responsible are named.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, replace

import numpy as np
import sympy as sp

from ..core.constants import MASS_PIVOT_TOLERANCE, PIVOT_TOLERANCE
from ..core.errors import ModelError
from ..core.ir import GearState, System, evaluate
from ..core.numerics import mass_pivots
from ..core.symbols import TIME, Table, frozen
from ..elements import ConstraintRow
from .assembly import Assembly, SparseMatrix

Combination = dict[str, sp.Expr]  # coordinate → coefficient


@dataclass(frozen=True)
class ReducedSystem:
    """The equations of one gear state in reduced coordinates.

    ``T`` maps every full coordinate to its expression in the reduced coordinates (a
    surviving coordinate maps to itself). M, C, K are symbolic, in the parameter symbols.
    """

    state: str
    coordinates: tuple[str, ...]
    full_coordinates: tuple[str, ...]
    T: dict[str, Combination]
    M: sp.ImmutableMatrix
    C: sp.ImmutableMatrix
    K: sp.ImmutableMatrix

    @property
    def eliminated(self) -> dict[str, Combination]:
        """The eliminated coordinates and what they equal."""
        return {q: combo for q, combo in self.T.items() if q not in self.coordinates}

    @property
    def varies(self) -> bool:
        """Whether M, C or K depend on time (a time-varying gear ratio)."""
        return any(m.has(TIME) for m in (self.M, self.C, self.K))

    def at(self, t: float, tables: tuple[Table, ...]) -> ReducedSystem:
        """This system frozen at time ``t`` [s] (itself when nothing varies)."""
        if not self.varies:
            return self
        T = {q: {s: frozen(c, t, tables) for s, c in combo.items()}
             for q, combo in self.T.items()}
        M, C, K = (m.applyfunc(lambda e: frozen(e, t, tables)) for m in (self.M, self.C, self.K))
        return replace(self, T=T, M=M, C=C, K=K)

    def numeric(self, values: dict[sp.Symbol, float]) -> tuple[np.ndarray, ...]:
        """(M, C, K) as float arrays for the given parameter values."""
        return tuple(_numeric(m, values) for m in (self.M, self.C, self.K))


def reduce_state(system: System, assembly: Assembly, state: GearState) -> ReducedSystem:
    """Eliminate the constraints active in ``state`` and reduce M, C, K."""
    rows = [r for r in assembly.constraints if not r.lockable or r.element in state.locked]
    # a time-varying ratio is judged (pivots, the mass matrix) at t = 0; the runtimes
    # check the mass matrix again wherever they reduce
    values = system.values()
    try:
        eliminated = _eliminate(system, assembly, rows, values)
    except ModelError as err:  # a jam: say which declared state has it
        first = err.first
        raise ModelError.at(first.span, f"in state '{state.name}': {first.message}",
                            *first.notes) from None
    survivors = tuple(q for q in assembly.coordinates if q not in eliminated)
    T: dict[str, Combination] = {}
    for q in assembly.coordinates:
        T[q] = eliminated[q] if q in eliminated else {q: sp.Integer(1)}
    index = {q: i for i, q in enumerate(survivors)}
    n = len(survivors)
    reduced = [_project(m, assembly.coordinates, T, index, n)
               for m in (assembly.M, assembly.C, assembly.K)]
    result = ReducedSystem(state.name, survivors, assembly.coordinates, T, *reduced)
    _check_mass_matrix(system, assembly, result.at(0.0, system.tables), values)
    return result


def _eliminate(system: System, assembly: Assembly, rows: list[ConstraintRow],
               values: dict[sp.Symbol, float]) -> dict[str, Combination]:
    def value(e: sp.Expr) -> float:  # a time-varying ratio is judged at t = 0
        return evaluate(frozen(e, 0.0, system.tables), values)

    rank = {q: i for i, q in enumerate(assembly.elimination_order)}
    eliminated: dict[str, Combination] = {}
    fixing: list[tuple[ConstraintRow, str]] = []
    for row in rows:
        combined: defaultdict[str, sp.Expr] = defaultdict(lambda: sp.S.Zero)
        sizes: defaultdict[str, float] = defaultdict(float)  # Σ |contributions|, per coordinate
        for q, coeff in row.terms:
            for s, c in eliminated.get(q, {q: sp.Integer(1)}).items():
                term = coeff * c
                combined[s] += term
                sizes[s] += abs(value(term))
        live = {q: sp.cancel(c) for q, c in combined.items()
                if not _is_zero(c, value, sizes[q])}
        if not live:
            continue  # redundant: already implied by the rows before it
        pivot = min(live, key=rank.__getitem__)
        head = live.pop(pivot)
        solution = {q: sp.cancel(-c / head) for q, c in live.items()}
        for combo in eliminated.values():
            if pivot in combo:
                factor = combo.pop(pivot)
                for q, c in solution.items():
                    combo[q] = sp.cancel(combo.get(q, sp.Integer(0)) + factor * c)
                for q in [q for q, c in combo.items() if c == 0]:
                    del combo[q]
        eliminated[pivot] = solution
        if not solution:
            fixing.append((row, pivot))
    _check_jams(system, rows, fixing)
    return eliminated




def _is_zero(expr: sp.Expr, value, scale: float) -> bool:
    """Whether a coefficient of a substituted row vanishes: exactly, or numerically by
    cancellation, |value| ≤ PIVOT_TOLERANCE × ``scale`` where ``scale`` is the sum of the
    magnitudes of the terms that were added to form it. A coefficient that is one term (no
    cancellation) is zero only if its value is, however small it is next to the others: a
    gear ratio of 1e12 leaves the coefficient 1 of its other end."""
    if expr == 0:
        return True
    return abs(value(expr)) <= PIVOT_TOLERANCE * scale


def _check_jams(system: System, rows: list[ConstraintRow],
                fixing: list[tuple[ConstraintRow, str]]) -> None:
    """A row that fixes a coordinate with no ground in its constraint group is a jam."""
    if not fixing:
        return
    parent: dict[str, str] = {}

    def find(x: str) -> str:
        while parent.setdefault(x, x) != x:
            x = parent[x]
        return x

    ground = "\0ground"
    for row in rows:
        members = [q for q, _ in row.terms] + ([ground] if row.grounded else [])
        for other in members[1:]:
            parent[find(other)] = find(members[0])
    for row, coordinate in fixing:
        if find(coordinate) == find(ground):
            continue
        group = find(coordinate)
        loop = [r.element for r in rows if find(r.terms[0][0]) == group]
        nodes = sorted({q for r in rows for q, _ in r.terms if find(q) == group})
        element = system.element(row.element)
        raise ModelError.at(
            element.span,
            f"inconsistent rigid constraints: with '{row.element}' the constraints "
            f"{', '.join(loop)} force {', '.join(nodes)} to stand still "
            f"(conflicting ratios around a loop)")


def _project(matrix: SparseMatrix, coords: tuple[str, ...], T: dict[str, Combination],
             index: dict[str, int], n: int) -> sp.ImmutableMatrix:
    acc: defaultdict[tuple[int, int], sp.Expr] = defaultdict(lambda: sp.S.Zero)
    for (i, j), value in matrix.items():
        for a, ta in T[coords[i]].items():
            for b, tb in T[coords[j]].items():
                acc[(index[a], index[b])] += ta * value * tb
    entries = {ij: sp.expand(v) for ij, v in acc.items()}
    return sp.ImmutableSparseMatrix(n, n, {ij: v for ij, v in entries.items() if v != 0})


def _numeric(matrix: sp.MatrixBase, values: dict[sp.Symbol, float]) -> np.ndarray:
    out = np.zeros(matrix.shape)
    known: dict[sp.Expr, float] = {}  # a chain repeats a few entries (k, -k, 2k) n times
    for (i, j), v in matrix.todok().items():
        value = known.get(v)
        if value is None:
            value = known[v] = evaluate(v, values)
        out[i, j] = value
    return out


def _check_mass_matrix(system: System, assembly: Assembly, reduced: ReducedSystem,
                       values: dict[sp.Symbol, float]) -> None:
    """The reduced M must factor by the scale-invariant rule of the runtimes
    (core/numerics.py, ``mass_pivots``: every Cholesky pivot above MASS_PIVOT_TOLERANCE
    times its coordinate's own diagonal entry), so that inertias of very different sizes are
    no error. A matrix that fails is singular or indefinite; the error names the nodes that
    move in its directions of zero or negative kinetic energy, located at the first."""
    n = len(reduced.coordinates)
    if n == 0:
        return
    M = _numeric(reduced.M, values)
    M = M / 2 + M.T / 2
    if not np.all(np.isfinite(M)):
        names = [q for i, q in enumerate(reduced.coordinates) if not np.all(np.isfinite(M[i]))]
        raise _mass_error(system, names, f"in state '{reduced.state}' the mass matrix of "
                          f"{_listed(names)} is not finite")
    if mass_pivots(M[None])[0] < 0:
        return
    # directions of (near-)zero or negative kinetic energy, in the scaled matrix
    diagonal = np.abs(np.diag(M))
    scale = 1 / np.sqrt(np.where(diagonal > 0, diagonal, 1.0))
    eigenvalues, vectors = np.linalg.eigh(M * scale[:, None] * scale[None, :])
    weak = eigenvalues <= MASS_PIVOT_TOLERANCE
    weak[0] = True
    index = {s: i for i, s in enumerate(reduced.coordinates)}
    moving: set[str] = set()
    for k in np.flatnonzero(weak):
        v = vectors[:, k] * scale
        amplitude = {q: abs(sum(evaluate(c, values) * v[index[s]] for s, c in combo.items()))
                     for q, combo in reduced.T.items()}
        peak = max(amplitude.values())
        moving |= {q for q, x in amplitude.items() if x > 1e-6 * peak}
    massless = [q for q in assembly.coordinates if q in moving and q in assembly.massless]
    if massless:
        many = len(massless) > 1
        raise _mass_error(
            system, massless,
            f"in state '{reduced.state}' the mass matrix is singular: massless node"
            f"{'s' if many else ''} {_listed(massless)} {'are' if many else 'is'} not removed "
            f"by any rigid constraint (give {'them' if many else 'it'} an inertia J, or tie "
            f"{'them' if many else 'it'} rigidly to a node that has one)")
    names = [q for q in assembly.coordinates if q in moving]
    raise _mass_error(
        system, names,
        f"in state '{reduced.state}' the mass matrix is singular or too ill-conditioned for "
        f"double precision: a motion of {_listed(names)} carries less than "
        f"{MASS_PIVOT_TOLERANCE:g} of their inertia in the coordinates "
        f"{', '.join(reduced.coordinates)} (other coordinates, chosen with 'keep', may "
        "resolve it)")


def _listed(names: list[str]) -> str:
    return ", ".join(f"'{q}'" for q in names)


def _mass_error(system: System, names: list[str], message: str) -> ModelError:
    nodes = {node.name: node for node in system.nodes}
    where = next((nodes[q].span for q in names if q in nodes), None)
    return ModelError.at(where, message)
