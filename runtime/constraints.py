"""Numeric constraint elimination for one configuration, for a batch of parameter sets.

The active rows G (m × n) with motion r(t) are reduced by Gauss–Jordan elimination in row
order; each row eliminates, among the coordinates it still involves, the first in the
model's elimination priority (massless nodes, then nodes with inertia, ``keep`` nodes last;
later-declared first) — the rule of the symbolic reduction, so both agree on which
coordinates survive. The result is

    q = T q_r + U r,      T: n × n_r,  U: n × m

A row that reduces to zero is redundant (its column of U is zero). A coefficient counts as
zero when it vanishes relative to the sum of the magnitudes of the terms that formed it (the
test of the symbolic reduction): a coefficient nothing was subtracted from is zero only if
it is 0, so a gear ratio of 1e12 keeps the 1 at its other end. The pivot structure is
taken from the first batch member; a member for which a pivot vanishes is an error.
This mirrors ``runtime/c/ptmc_config.c`` (``ptmc_eliminate``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.constants import PIVOT_TOLERANCE
from ..core.errors import ConstraintError


@dataclass(frozen=True)
class Elimination:
    survivors: np.ndarray  # indices of the reduced coordinates, in coordinate order
    T: np.ndarray          # (batch, n, n_r)
    U: np.ndarray          # (batch, n, m)
    fixing: tuple[int, ...] = ()  # rows that, reduced, held their pivot coordinate alone

    @property
    def identity(self) -> bool:
        return self.U.shape[2] == 0


def eliminate(G: np.ndarray, priority: tuple[int, ...] | list[int]) -> Elimination:
    """Eliminate the rows of G (batch, m, n) in order; see the module docstring."""
    batch, m, n = G.shape
    if m == 0:
        eye = np.broadcast_to(np.eye(n), (batch, n, n)).copy()
        return Elimination(np.arange(n), eye, np.zeros((batch, n, 0)))
    rank = np.empty(n, dtype=int)
    rank[list(priority)] = np.arange(n)
    A = G.astype(float).copy()
    B = np.broadcast_to(np.eye(m), (batch, m, m)).copy()
    pivots: list[tuple[int, int]] = []  # (row, column)
    fixing: list[int] = []
    for i in range(m):
        size = np.abs(A[:, i, :])  # Σ |terms| of each coefficient of the reduced row
        for r, c in pivots:
            factor = A[:, i, c].copy()
            A[:, i, :] -= factor[:, None] * A[:, r, :]
            B[:, i, :] -= factor[:, None] * B[:, r, :]
            size += np.abs(factor)[:, None] * np.abs(A[:, r, :])
        live = np.flatnonzero(np.abs(A[0, i, :]) > PIVOT_TOLERANCE * size[0])
        if live.size == 0:
            continue  # redundant row
        c = int(live[np.argmin(rank[live])])
        if live.size == 1:
            fixing.append(i)
        head = A[:, i, c].copy()
        small = np.abs(head) <= PIVOT_TOLERANCE * size[:, c]
        if np.any(small):
            raise ConstraintError(f"for parameter set {int(np.flatnonzero(small)[0])} the "
                                  "constraints are degenerate (a pivot vanishes)")
        A[:, i, :] /= head[:, None]
        B[:, i, :] /= head[:, None]
        for r, _ in pivots:
            factor = A[:, r, c].copy()
            A[:, r, :] -= factor[:, None] * A[:, i, :]
            B[:, r, :] -= factor[:, None] * B[:, i, :]
        pivots.append((i, c))
    eliminated = {c: r for r, c in pivots}
    survivors = np.array([j for j in range(n) if j not in eliminated], dtype=int)
    T = np.zeros((batch, n, len(survivors)))
    U = np.zeros((batch, n, m))
    for k, s in enumerate(survivors):
        T[:, s, k] = 1.0
    for c, r in eliminated.items():
        T[:, c, :] = -A[:, r, survivors]
        U[:, c, :] = B[:, r, :]
    return Elimination(survivors, T, U, tuple(fixing))


def tie_up(G: np.ndarray, fixing: tuple[int, ...]) -> tuple[list[int], list[int]] | None:
    """(rows, coordinates) of a tie-up among the rows of G (m, n), or None.

    A row that, reduced by the rows before it, holds a coordinate alone fixes it. That is
    right when its group of rows (rows that share coordinates) reaches ground: a row with a
    single coordinate (a locked brake, a prescribed motion). Otherwise the group's rigid
    constraints conflict (different ratios around a loop, two gears engaged at once) and
    hold its nodes still: a tie-up. Mirrors ``ptmc_tie_up`` in ``runtime/c/ptmc_config.c``.
    """
    m, n = G.shape
    parent = list(range(n))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    members = [np.flatnonzero(G[r] != 0) for r in range(m)]
    for cols in members:
        for j in cols[1:]:
            parent[root(int(j))] = root(int(cols[0]))
    grounded = {root(int(cols[0])) for cols in members if len(cols) == 1}
    for r in fixing:
        group = root(int(members[r][0]))
        if group not in grounded:
            rows = [k for k, cols in enumerate(members)
                    if len(cols) and root(int(cols[0])) == group]
            nodes = [j for j in range(n) if root(j) == group]
            return rows, nodes
    return None
