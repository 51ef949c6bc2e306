"""The simulation equations: what both code generators print.

From the System and its full-coordinate Assembly this builds, in SymPy,

    M(p) q̈ = f(t, q, ω, p) + Gᵀ(p) λ,     G q = r(t)  (active rows)

with f = −K q − C ω + the explicit forces of the elements (sources), the constraint rows
with their prescribed motion (ṙ, r̈, and r for a prescribed angle), the outputs (every
element's torque, then the probes), the energy terms and the initial conditions. Symbols:
``t``; ``NODE.phi``/``NODE.w`` for q, ω; the parameter symbols; ``ELEMENT.lambdaK`` for the
constraint forces (outputs only); ``ELEMENT.NAME`` for element states z, with ż given by
their rates. The hybrid elements carry their modes and rules
(:class:`~ptmc.elements.hybrid.Discrete`) as data, which both generators print. Probes that
name ``ELEMENT.tau`` have it substituted.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from ..core.ir import Parameter, System
from ..core.symbols import TIME, Interp1, Interp2, Table, angle_of, speed_of, torque_of
from ..elements import NODE_ATTRIBUTES, element_kind
from ..elements.hybrid import Discrete
from .assembly import Assembly


@dataclass(frozen=True)
class Row:
    """One constraint row Σ c_i q_i = r(t). ``kind``: rigid, lockable or prescribed.

    A row whose coefficients vary in time (a gear ratio n(t)) ``varies``: it holds at the
    velocity level, Σ c_i(t) ω_i = ṙ, with the ċ_i ω_i term in the accelerations; the angles
    it connects are integrated, not constrained."""

    element: str
    coefficients: tuple[tuple[int, sp.Expr], ...]
    kind: str
    speed: sp.Expr
    accel: sp.Expr
    angle: sp.Expr | None
    defect: tuple[tuple[int, sp.Expr], ...] = ()  # extra reaction per unit λ (lossy gears)

    @property
    def varies(self) -> bool:
        return any(isinstance(c, sp.Basic) and c.has(TIME) for _, c in self.coefficients)


@dataclass(frozen=True)
class HybridSpec:
    """A hybrid element: its lockable row (-1: none), its modes and rules, and the power it
    dissipates [W] (the rate of its ``energy.dissipated.NAME``)."""

    element: str
    row: int
    discrete: Discrete
    dissipation: sp.Expr


@dataclass(frozen=True)
class StateSpec:
    """A continuous element state: ``element.name`` (its results column), ż, z(0), unit."""

    element: str
    name: str
    rate: sp.Expr
    initial: sp.Expr
    unit: str

    @property
    def column(self) -> str:
        return f"{self.element}.{self.name}"


@dataclass(frozen=True)
class ScheduleSpec:
    """At ``time``: ``action`` on ``target`` (a state index, or a hybrid index)."""

    time: sp.Expr
    action: str
    target: int


@dataclass(frozen=True)
class Output:
    name: str
    expr: sp.Expr
    unit: str


@dataclass(frozen=True)
class Bound:
    """A value that must stay in range (an inertia, stiffness, radius): what it is in words
    (``the torsional stiffness 'k' of shaft 's'``), its expression in the parameters, its
    bound (``non-negative`` or ``positive``) and SI unit. Checked for parameter sets given
    at run time (elaboration checks the model's own values)."""

    what: str
    expr: sp.Expr
    bound: str
    unit: str


@dataclass(frozen=True)
class Equations:
    model: str
    description: str | None
    coordinates: tuple[str, ...]
    parameters: tuple[Parameter, ...]
    tables: tuple[Table, ...]
    mass: tuple[tuple[tuple[int, int], sp.Expr], ...]
    forces: tuple[sp.Expr, ...]
    rows: tuple[Row, ...]
    elimination_priority: tuple[int, ...]  # coordinate indices, eliminated first → last
    states: tuple[tuple[str, tuple[int, ...]], ...]  # state → lockable rows it locks
    outputs: tuple[Output, ...]
    power_in: sp.Expr
    power_dissipated: sp.Expr
    potential: sp.Expr
    initial_phi: tuple[sp.Expr | None, ...]
    initial_w: tuple[sp.Expr | None, ...]
    breakpoints: tuple[sp.Expr, ...]
    hybrids: tuple[HybridSpec, ...] = ()
    schedules: tuple[ScheduleSpec, ...] = ()
    bounds: tuple[Bound, ...] = ()
    element_states: tuple[StateSpec, ...] = ()
    translational: tuple[str, ...] = ()  # coordinates that are masses: x [m], v [m/s]
    # what ``forces`` are made of: f_i = source_forces[i] − Σ_j K_ij q_j − Σ_j C_ij w_j
    stiffness: tuple[tuple[tuple[int, int], sp.Expr], ...] = ()
    damping: tuple[tuple[tuple[int, int], sp.Expr], ...] = ()
    source_forces: tuple[sp.Expr, ...] = ()

    @property
    def n(self) -> int:
        return len(self.coordinates)


def build_equations(system: System, assembly: Assembly) -> Equations:
    coords = assembly.coordinates
    index = {q: i for i, q in enumerate(coords)}
    q = [angle_of(c) for c in coords]
    w = [speed_of(c) for c in coords]
    terms: list[list[sp.Expr]] = [[assembly.forces.get(i, sp.S.Zero)] for i in range(len(coords))]
    for (i, j), k in assembly.K_sim.items():
        terms[i].append(-k * q[j])
    for (i, j), c in assembly.C_sim.items():
        terms[i].append(-c * w[j])
    forces = [sp.Add(*t) for t in terms]

    rows = tuple(
        Row(r.element, tuple((index[n], c) for n, c in r.terms),
            "prescribed" if r.prescribed else ("lockable" if r.lockable else "rigid"),
            r.speed, r.accel, r.angle, tuple((index[n], d) for n, d in r.defect))
        for r in assembly.constraints)
    states = tuple(
        (s.name, tuple(k for k, r in enumerate(assembly.constraints)
                       if r.lockable and r.element in s.locked))
        for s in system.states)

    torques = {torque_of(name): expr for name, expr in assembly.torques.items()}
    outputs = [Output(f"{e.name}.tau", assembly.torques[e.name],
                      element_kind(e.kind).torque_unit) for e in system.elements]
    outputs += [Output(name, expr, unit) for name, expr, unit in assembly.outputs]
    outputs += [Output(p.name, p.expr.xreplace(torques), p.unit) for p in system.probes]

    row_of = {r.element: k for k, r in enumerate(assembly.constraints) if r.lockable}
    hybrids = tuple(HybridSpec(name, row_of.get(name, -1), d,
                               assembly.element_dissipation.get(name, sp.S.Zero))
                    for name, d in assembly.discrete)
    element_states = tuple(StateSpec(name, s.name, s.rate, s.initial, s.unit)
                           for name, s in assembly.states)
    hybrid_index = {h.element: k for k, h in enumerate(hybrids)}
    state_index = {s.name: k for k, s in enumerate(system.states)}
    schedules = tuple(
        ScheduleSpec(s.time, s.action,
                     state_index[s.target] if s.action == "state" else hybrid_index[s.target])
        for s in system.schedules)

    bounds = tuple(_bounds(system))
    given = {ic.node: ic for ic in system.initial}
    initial_phi = tuple(given[c].phi if c in given else None for c in coords)
    initial_w = tuple(given[c].w if c in given else None for c in coords)
    return Equations(
        system.name, system.description, coords, system.parameters, system.tables,
        tuple(sorted(assembly.M.items())), tuple(forces), rows,
        tuple(index[c] for c in assembly.elimination_order), states, tuple(outputs),
        assembly.power_in, assembly.dissipation, assembly.potential, initial_phi, initial_w,
        system.breakpoints, hybrids, schedules, bounds, element_states,
        tuple(n.name for n in system.nodes if n.translational),
        tuple(sorted(assembly.K_sim.items())), tuple(sorted(assembly.C_sim.items())),
        tuple(assembly.forces.get(i, sp.S.Zero) for i in range(len(coords))))


def _bounds(system: System):
    """Every attribute with a bound whose value depends on parameters (and nothing else)."""
    parameters = {p.symbol for p in system.parameters}
    owners = [(f"inertia '{n.name}'", NODE_ATTRIBUTES, {"J": n.inertia, "c": n.damping})
              for n in system.nodes]
    owners += [(f"{e.kind} '{e.name}'", element_kind(e.kind).attributes, e.attrs)
               for e in system.elements]
    for owner, specs, values in owners:
        for spec in specs:
            expr = values.get(spec.name)
            if (spec.bound is None or not isinstance(expr, sp.Basic) or not expr.free_symbols
                    or not expr.free_symbols <= parameters or expr.has(Interp1, Interp2)):
                continue
            yield Bound(f"{spec.described} of {owner}", expr, spec.bound, spec.dim.si_unit())
