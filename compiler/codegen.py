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

import functools
import weakref
from dataclasses import dataclass

import sympy as sp
from sympy.functions.elementary.piecewise import piecewise_fold

from ..core.symbols import (
    STILL,
    TIME,
    angle_of,
    constraint_force,
    hold_of,
    mode_of,
    slipped_of,
    speed_of,
    state_of,
    switched_of,
)
from ..elements.hybrid import DISENGAGE, ENGAGE
from .equations import Equations

GENERATOR_VERSION = "7"  # bump when generated code changes for the same model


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
    """Symbol → (argument array, index); index -1 for the scalars ``t`` and ``still``."""
    table: dict[sp.Symbol, tuple[str, int]] = {TIME: ("t", -1), STILL: ("still", -1)}
    for i, c in enumerate(eqs.coordinates):
        table[angle_of(c)] = ("q", i)
        table[speed_of(c)] = ("w", i)
    for i, s in enumerate(eqs.element_states):
        table[state_of(s.element, s.name)] = ("z", i)
    for k, prm in enumerate(eqs.parameters):
        table[prm.symbol] = ("p", k)
    for k, hybrid in enumerate(eqs.hybrids):
        for array, symbol in (("mode", mode_of), ("hold", hold_of), ("slipped", slipped_of),
                              ("switched", switched_of)):
            table[symbol(hybrid.element)] = (array, k)
    counts: dict[str, int] = {}
    for r, row in enumerate(eqs.rows):
        k = counts.get(row.element, 0)
        counts[row.element] = k + 1
        table[constraint_force(row.element, k)] = ("lam", r)
    return table


@dataclass(frozen=True)
class HybridTables:
    """The hybrid elements' modes, events and rules as flat tables, printed alike by both
    generators (Python tuples, C static arrays); the runtimes read nothing else.

    Per element k: its name, lockable row (-1: none), its modes at ``mode_start[k]`` …
    ``mode_start[k + 1]`` of ``mode_names``/``mode_locks``, its hold mode (-1: none), its
    initial modes in a state that does not lock it and in one that does, its event slots at
    ``event_start[k]`` … ``event_start[k + 1]`` of ``event_values()``, whether it changes
    mode by itself. Per rule: its element, its command (:data:`COMMAND_CODES`), the modes it
    applies from as a bit mask, its target, whether it needs the holding torque, whether it
    is impulsive; rules of one element are contiguous and in order.
    """

    names: tuple[str, ...]
    rows: tuple[int, ...]
    mode_start: tuple[int, ...]
    mode_names: tuple[str, ...]
    mode_locks: tuple[bool, ...]
    hold_mode: tuple[int, ...]
    unlocked: tuple[int, ...]
    locked: tuple[int, ...]
    event_start: tuple[int, ...]
    automatic: tuple[bool, ...]
    rule_element: tuple[int, ...]
    rule_command: tuple[int, ...]
    rule_source: tuple[int, ...]
    rule_target: tuple[int, ...]
    rule_needs_hold: tuple[bool, ...]
    rule_impulsive: tuple[bool, ...]

    @property
    def events(self) -> int:
        return self.event_start[-1]


COMMAND_CODES = {None: 0, ENGAGE: 1, DISENGAGE: 2}  # a rule's command: automatic, engage, …


def hybrid_tables(eqs: Equations) -> HybridTables:
    names, rows, mode_start, mode_names, mode_locks = [], [], [0], [], []
    hold, unlocked, locked, event_start, automatic = [], [], [], [0], []
    element, command, source, target, needs_hold, impulsive = [], [], [], [], [], []
    for k, h in enumerate(eqs.hybrids):
        d = h.discrete
        names.append(h.element)
        rows.append(h.row)
        mode_names += [m.name for m in d.modes]
        mode_locks += [m.locks for m in d.modes]
        mode_start.append(len(mode_names))
        hold.append(-1 if d.hold_mode is None else d.hold_mode)
        unlocked.append(d.unlocked)
        locked.append(d.locked)
        event_start.append(event_start[-1] + d.events)
        automatic.append(d.automatic)
        everything = (1 << len(d.modes)) - 1
        for tr in d.transitions:
            element.append(k)
            command.append(COMMAND_CODES[tr.command])
            source.append(everything if tr.source is None else sum(1 << m for m in tr.source))
            target.append(tr.target)
            needs_hold.append(tr.hold is not None)
            impulsive.append(tr.impulsive)
    return HybridTables(*(tuple(x) for x in (
        names, rows, mode_start, mode_names, mode_locks, hold, unlocked, locked, event_start,
        automatic, element, command, source, target, needs_hold, impulsive)))


def _event_values(eqs: Equations) -> list[tuple[tuple[int, ...], sp.Expr]]:
    """Slot j of element k: its current mode's j-th event function (1 where the mode has
    fewer), as one Piecewise over the mode."""
    out, slot = [], 0
    for h in eqs.hybrids:
        d, mode = h.discrete, mode_of(h.element)
        for j in range(d.events):
            pieces = [(m.events[j], sp.Eq(mode, i)) for i, m in enumerate(d.modes)
                      if j < len(m.events)]
            out.append(((slot,), sp.Piecewise(*pieces, (sp.Integer(1), True))))
            slot += 1
    return out


def _rules(eqs: Equations, part: str) -> list[tuple[tuple[int, ...], sp.Expr]]:
    """Every rule's ``when`` (or ``hold``) condition, as 1/0, in table order."""
    conditions = [tr.when if part == "when" else (tr.hold if tr.hold is not None else sp.true)
                  for h in eqs.hybrids for tr in h.discrete.transitions]
    return [((k,), _indicator(c)) for k, c in enumerate(conditions)]


def _indicator(condition) -> sp.Expr:
    """1 where ``condition`` holds, else 0. A condition that holds a Piecewise (a
    mode-dependent torque compared with a level) is folded first into the Piecewise of its
    cases, each case's condition then a plain one, so that the indicator is a Piecewise
    over those cases of 1/0 indicators: SymPy's constructor, given the unfolded condition,
    folds it, rewrites the result as ITE and solves that as a set of intervals (~0.9 s for
    the rules of the synchronised gearbox, twice per build)."""
    if condition is sp.true or condition is True:
        return sp.Integer(1)
    if condition is sp.false or condition is False:
        return sp.Integer(0)
    if isinstance(condition, sp.Basic) and condition.has(sp.Piecewise):
        folded = piecewise_fold(condition)
        if isinstance(folded, sp.Piecewise):
            return sp.Piecewise(*((_indicator(case), where) for case, where in folded.args))
        condition = folded
    return sp.Piecewise((sp.Integer(1), condition), (sp.Integer(0), True))


def row_lossy(eqs: Equations) -> tuple[int, ...]:
    """Per constraint row: the hybrid index of the element whose reaction defect it has
    (a lossy gear books its loss to that element), or -1 for a row without one."""
    hybrid = {h.element: k for k, h in enumerate(eqs.hybrids)}
    return tuple(hybrid[row.element] if row.defect else -1 for row in eqs.rows)


def outputs_with_constraint_forces(eqs: Equations) -> tuple[int, ...]:
    """The outputs (indices) whose expressions hold a constraint force: only these need the
    accelerations solved for λ when a row is made (a gear's torque; a shaft's does not)."""
    forces = {s for s, (array, _) in argument_symbols(eqs).items() if array == "lam"}
    return tuple(k for k, o in enumerate(eqs.outputs) if o.expr.free_symbols & forces)


# functions(eqs) per Equations object (both emitters ask for them; a cold C run emits the
# Python module and the C file from the same equations): id → (weak reference, functions)
_FUNCTIONS: dict[int, tuple[weakref.ref, tuple[Function, ...]]] = {}


def functions(eqs: Equations) -> tuple[Function, ...]:
    """The functions every backend emits, in order (made once per Equations object)."""
    key = id(eqs)
    hit = _FUNCTIONS.get(key)
    if hit is not None and hit[0]() is eqs:
        return hit[1]
    made = _functions(eqs)
    _FUNCTIONS[key] = (weakref.ref(eqs, lambda _, key=key: _FUNCTIONS.pop(key, None)), made)
    return made


def _functions(eqs: Equations) -> tuple[Function, ...]:
    n, m, nz = eqs.n, len(eqs.rows), len(eqs.element_states)
    zero = sp.S.Zero
    motion = []
    for r, row in enumerate(eqs.rows):
        motion += [((0, r), row.angle if row.angle is not None else zero),
                   ((1, r), row.speed), ((2, r), row.accel)]
    initial = [((0, i), e) for i, e in enumerate(eqs.initial_phi) if e is not None]
    initial += [((1, i), e) for i, e in enumerate(eqs.initial_w) if e is not None]
    tables = hybrid_tables(eqs)
    rules = len(tables.rule_target)
    state = ("t", "q", "w", "z", "p", "mode")
    return (
        Function("mass", ("p",), (n, n), tuple(((i, j), e) for (i, j), e in eqs.mass),
                 "full-coordinate mass matrix M [kg*m^2]"),
        Function("mass_entries", ("p",), (len(eqs.mass),),
                 tuple(((k,), e) for k, (_, e) in enumerate(eqs.mass)),
                 "the nonzero entries of M, at MASS_POSITIONS [kg*m^2]"),
        Function("forces", state, (n,), tuple(((i,), e) for i, e in enumerate(eqs.forces)),
                 "generalized forces f = -K q - C w + sources [N*m]"),
        Function("state_rates", state, (nz,),
                 tuple(((i,), s.rate) for i, s in enumerate(eqs.element_states)),
                 "rates of the element states z (ELEMENT_STATES)"),
        Function("constraint_matrix", ("t", "p"), (m, n),
                 tuple(((r, i), c) for r, row in enumerate(eqs.rows)
                       for i, c in row.coefficients),
                 "constraint rows G (one per row, full coordinates)"),
        Function("constraint_rate", ("t", "p"), (m, n),
                 tuple(((r, i), sp.diff(c, TIME)) for r, row in enumerate(eqs.rows)
                       if row.varies for i, c in row.coefficients if c.has(TIME)),
                 "dG/dt of the rows whose coefficients vary in time (ROW_VARIES)"),
        Function("reaction_defect", state, (m, n),
                 tuple(((r, i), d) for r, row in enumerate(eqs.rows) for i, d in row.defect),
                 "extra reaction per unit constraint force of the rows with a defect "
                 "(ROW_LOSSY): their reaction is (G + D)' lambda"),
        Function("constraint_motion", ("t", "p"), (3, m), tuple(motion),
                 "prescribed motion of each row: r (angle rows only), r', r''"),
        Function("powers", state, (2 + len(eqs.hybrids),),
                 (((0,), eqs.power_in), ((1,), eqs.power_dissipated),
                  *(((2 + k,), h.dissipation) for k, h in enumerate(eqs.hybrids))),
                 "power of the torque sources, power dissipated, then the power each "
                 "hybrid element dissipates [W]: the rates of the energy states"),
        Function("potential", ("q", "z", "p", "mode"), (1,), (((0,), eqs.potential),),
                 "potential energy [J]"),
        Function("outputs", ("t", "q", "w", "z", "lam", "p", "mode"), (len(eqs.outputs),),
                 tuple(((k,), o.expr) for k, o in enumerate(eqs.outputs)),
                 "element torques [N*m], then probes"),
        Function("initial", ("p",), (2, n), tuple(initial),
                 "given initial angles and speeds (0 where not given)"),
        Function("initial_states", ("p",), (nz,),
                 tuple(((i,), s.initial) for i, s in enumerate(eqs.element_states)),
                 "initial values of the element states"),
        Function("breakpoints", ("p",), (len(eqs.breakpoints),),
                 tuple(((k,), b) for k, b in enumerate(eqs.breakpoints)),
                 "times at which the sources are not smooth [s]"),
        Function("event_values", (*state, "lam"), (tables.events,), tuple(_event_values(eqs)),
                 "the hybrid elements' event functions in their current modes (>= 0 while "
                 "the mode is valid), EVENT_START[k] onwards for element k"),
        Function("rule_when", (*state, "lam", "still", "slipped", "switched"), (rules,),
                 tuple(_rules(eqs, "when")), "1 where a rule's condition holds (RULES)"),
        Function("rule_hold", (*state, "lam", "hold"), (rules,), tuple(_rules(eqs, "hold")),
                 "1 where a rule's condition in the holding torque holds (RULES)"),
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


def symbol_text(arguments: dict[sp.Symbol, tuple[str, int]], expr: sp.Symbol,
                temporary: str) -> str:
    """How every generated backend spells a symbol: an argument (``p[3]``, or ``t`` for a
    scalar), or a CSE temporary as ``temporary`` + its number (a local no model name reaches)."""
    if expr in arguments:
        array, index = arguments[expr]
        return array if index < 0 else f"{array}[{index}]"
    k = temporary_index(expr)
    if k is not None:
        return f"{temporary}{k}"
    raise ValueError(f"symbol {expr} has no place in the generated code")


class RuntimeHelperCalls:
    """The calls of the Python backends (numpy module and its scalar twins) to the helpers
    printed into every generated module: table look-ups and periodic pulses."""

    def _print_Interp1(self, expr) -> str:
        return f"_interp1({int(expr.args[0])}, {self._print(expr.args[1])})"

    def _print_Interp1Slope(self, expr) -> str:
        return f"_interp1_slope({int(expr.args[0])}, {self._print(expr.args[1])})"

    def _print_PulseEdge(self, expr) -> str:
        return f"_pulse_edge({', '.join(self._print(a) for a in expr.args)})"

    def _print_PulseTrain(self, expr) -> str:
        return f"_pulse_train({', '.join(self._print(a) for a in expr.args)})"

    def _print_Interp2(self, expr) -> str:
        k, x, y = expr.args
        return f"_interp2({int(k)}, {self._print(x)}, {self._print(y)})"

    def _print_Modulo(self, expr) -> str:
        # the floored remainder, as the C engine's ptmc_mod
        return f"numpy.mod({self._print(expr.args[0])}, {self._print(expr.args[1])})"


def common_subexpressions(exprs: list[sp.Expr]) -> tuple[list[tuple[sp.Symbol, sp.Expr]],
                                                          list[sp.Expr]]:
    """SymPy CSE over all results of one function, with deterministic temporaries (the
    same expressions, from both emitters, are eliminated once: the results are immutable
    SymPy objects, handed out as new lists)."""
    if not exprs:
        return [], []
    replacements, reduced = _cse(tuple(exprs))
    return list(replacements), list(reduced)


@functools.lru_cache(maxsize=128)
def _cse(exprs: tuple[sp.Expr, ...]) -> tuple[tuple, tuple]:
    replacements, reduced = sp.cse(list(exprs), symbols=sp.numbered_symbols(TEMPORARY_PREFIX),
                                   order="canonical")
    return tuple(replacements), tuple(reduced)
