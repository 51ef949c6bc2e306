"""Global assembly in full coordinates: M, C, K scattered sparsely from element contributions.

The full coordinates are the nodes in declaration order. Matrices are dicts
``{(i, j): expr}`` holding only nonzero entries, so a long chain assembles in linear time.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field

import sympy as sp

from ..core.errors import ModelError
from ..core.ir import System, evaluate
from ..core.symbols import speed_of
from ..elements import ConstraintRow, Contribution, element_kind
from ..elements.base import ElementState, LocalMatrix
from ..elements.hybrid import Discrete

SparseMatrix = dict[tuple[int, int], sp.Expr]


@dataclass(frozen=True)
class Assembly:
    """Full-coordinate equations M q̈ + C q̇ + K q = 0 plus constraint rows.

    ``elimination_order`` ranks the coordinates for constraint elimination: earlier ones
    are eliminated first (see :func:`elimination_order`).
    """

    coordinates: tuple[str, ...]
    M: SparseMatrix
    C: SparseMatrix
    K: SparseMatrix
    constraints: tuple[ConstraintRow, ...]
    elimination_order: tuple[str, ...]
    massless: frozenset[str]
    forces: dict[int, sp.Expr] = field(default_factory=dict)  # explicit generalized forces
    power_in: sp.Expr = sp.Integer(0)  # power of the torque sources [W]
    torques: dict[str, sp.Expr] = field(default_factory=dict)  # element → its .tau
    potential: sp.Expr = sp.Integer(0)    # stored energy [J]
    dissipation: sp.Expr = sp.Integer(0)  # dissipated power [W]
    # the linear part for simulation: without elements whose matrices only linearise a
    # nonlinear law (backlash), which enters through ``forces`` instead
    C_sim: SparseMatrix | None = None
    K_sim: SparseMatrix | None = None
    discrete: tuple[tuple[str, Discrete], ...] = ()  # (element, its modes and rules)
    states: tuple[tuple[str, ElementState], ...] = ()  # (element, a continuous state)
    element_dissipation: dict[str, sp.Expr] = field(default_factory=dict)  # per element [W]
    # (element, why its node-coordinate M, C, K cannot represent it): no free vibration
    no_free_vibration: tuple[tuple[str, str], ...] = ()
    # (element, its named regimes: conditions on the angles), see Contribution.regimes
    regimes: tuple[tuple[str, tuple[tuple[str, sp.Basic], ...]], ...] = ()
    # (results column ELEMENT.NAME, expression, SI unit): an element's further outputs
    outputs: tuple[tuple[str, sp.Expr, str], ...] = ()

    def index(self, name: str) -> int:
        return self.coordinates.index(name)


def contributions(system: System) -> list[Contribution]:
    """Every element's contribution, in declaration order."""
    return [element_kind(e.kind).contribute(e) for e in system.elements]


def assemble(system: System) -> Assembly:
    """Scatter nodes and element contributions into full-coordinate M, C, K."""
    coords = tuple(n.name for n in system.nodes)
    index = {name: i for i, name in enumerate(coords)}
    acc: dict[str, defaultdict[tuple[int, int], sp.Expr]] = {
        key: defaultdict(lambda: sp.S.Zero) for key in ("M", "C", "K", "C_sim", "K_sim")}
    for i, node in enumerate(system.nodes):
        acc["M"][(i, i)] += node.inertia
        acc["C"][(i, i)] += node.damping
        acc["C_sim"][(i, i)] += node.damping
    rows: list[ConstraintRow] = []
    forces: defaultdict[int, sp.Expr] = defaultdict(lambda: sp.S.Zero)
    power_terms: list[sp.Expr] = []
    potential_terms: list[sp.Expr] = []
    # viscous losses of the nodes themselves, c·ω²
    dissipation_terms = [n.damping * speed_of(n.name) ** 2 for n in system.nodes
                         if n.damping != 0]
    torques: dict[str, sp.Expr] = {}
    discrete: list[tuple[str, Discrete]] = []
    states: list[tuple[str, ElementState]] = []
    element_dissipation: dict[str, sp.Expr] = {}
    no_free_vibration: list[tuple[str, str]] = []
    regimes = []
    outputs: list[tuple[str, sp.Expr, str]] = []
    for element, contribution in zip(system.elements, contributions(system), strict=True):
        slots = [index.get(p) if p is not None else None for p in contribution.ports]
        for key, local in (("M", contribution.mass), ("C", contribution.damping),
                           ("K", contribution.stiffness)):
            if local is not None:
                _scatter(acc[key], local, slots)
                if contribution.linear and key != "M":
                    _scatter(acc[f"{key}_sim"], local, slots)
        if contribution.discrete is not None:
            _check_rules(element, contribution)
            discrete.append((element.name, contribution.discrete))
        states.extend((element.name, s) for s in contribution.states)
        rows.extend(contribution.constraints)
        for node, force in contribution.forces:
            forces[index[node]] += force
        power_terms.append(contribution.power_in)
        potential_terms.append(contribution.potential)
        dissipation_terms.append(contribution.dissipation)
        element_dissipation[element.name] = contribution.dissipation
        torques[element.name] = contribution.torque
        outputs.extend((f"{element.name}.{name}", expr, unit)
                       for name, expr, unit in contribution.outputs)
        if contribution.regimes:
            regimes.append((element.name, contribution.regimes))
        if contribution.no_free_vibration is not None:
            no_free_vibration.append((element.name, contribution.no_free_vibration))
    matrices = {key: {ij: v for ij, v in m.items() if v != 0} for key, m in acc.items()}
    values = system.values()
    massless = frozenset(name for i, name in enumerate(coords)
                         if evaluate(matrices["M"].get((i, i), sp.Integer(0)), values) == 0.0)
    order = elimination_order(coords, massless, frozenset(system.keep))
    # one Add of all terms: summing one by one is quadratic in the number of elements
    return Assembly(coords, matrices["M"], matrices["C"], matrices["K"], tuple(rows), order,
                    massless, dict(forces), sp.Add(*power_terms), torques,
                    sp.Add(*potential_terms), sp.Add(*dissipation_terms),
                    matrices["C_sim"], matrices["K_sim"], tuple(discrete), tuple(states),
                    element_dissipation, tuple(no_free_vibration), tuple(regimes),
                    tuple(outputs))


def _check_rules(element, contribution) -> None:
    """An element kind whose rule set is incomplete is an error when a model uses it."""
    lockable = any(row.lockable for row in contribution.constraints)
    problems = contribution.discrete.check(element.kind, lockable)
    if problems:
        raise ModelError.at(element.span, f"element kind '{element.kind}' cannot be "
                                          f"simulated: {'; '.join(problems)}")


def _scatter(target: defaultdict, local: LocalMatrix, slots: list[int | None]) -> None:
    for r, i in enumerate(slots):
        if i is None:
            continue  # ground: the row and column drop out
        for c, j in enumerate(slots):
            if j is not None and local[r][c] != 0:
                target[(i, j)] += local[r][c]


def elimination_order(coords: tuple[str, ...], massless: frozenset[str],
                      keep: frozenset[str]) -> tuple[str, ...]:
    """The order in which a rigid constraint picks the coordinate it eliminates.

    1. massless nodes first (they carry no inertia of their own);
    2. then nodes with inertia;
    3. nodes listed in ``keep`` last;
    and within each group the node declared later goes first, so that the upstream
    (earlier-declared) coordinate of a gear pair survives.
    """
    def rank(item: tuple[int, str]) -> tuple[int, int]:
        i, name = item
        group = 2 if name in keep else (0 if name in massless else 1)
        return group, -i

    return tuple(name for _, name in sorted(enumerate(coords), key=rank))
