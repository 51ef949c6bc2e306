"""The discrete behaviour of an element, as data: its modes, event functions and rules.

An element kind with modes (a clutch, a dog clutch, backlash) describes them here, in its
own module; the runtimes of both backends run one generic loop over the generated data and
never branch on an element kind:

- :class:`Mode`: a name (in event logs), whether the element's lockable constraint row is
  active in it (``locks``), and its **event functions**, SymPy expressions that stay ≥ 0
  while the mode is valid; the integrator stops where one crosses below 0 and the rules
  then apply.
- :class:`Transition`: an ordered rule *from these modes, when this holds, go to that
  mode*. ``when`` is a SymPy condition (of t, angles, speeds, element states, parameters,
  the mode, the element's torque while locked, the speed tolerance ``STILL`` and the flags
  ``slipped``/``switched``); ``hold``, if given, is a further condition in the holding
  torque ``hold_of(element)`` (the torque it would pass if locked now), which the runtime
  computes, by trying the element's ``hold_mode``, only when ``when`` holds. ``command``
  marks a rule that applies only when a schedule commands ``engage`` or ``disengage``.
  ``impulsive``: the change may make speeds jump (a lock at ω_rel ≠ 0): the runtime books
  the kinetic energy that the momentum-consistent projection loses to the element.

At an instant (an event, a stop, a schedule time) the runtime applies, element by element
in declaration order, the first rule whose mode, ``when`` and ``hold`` conditions hold,
and repeats until no element changes (more than ``MAX_ITERATIONS`` rounds: a Zeno error).
:meth:`Discrete.check` refuses an incomplete rule set when the model is compiled.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

ENGAGE, DISENGAGE = "engage", "disengage"
COMMANDS = (ENGAGE, DISENGAGE)  # what schedules may command (``at T: engage NAME``)


@dataclass(frozen=True)
class Mode:
    """One mode: its name in event logs, whether it locks the element's constraint row, and
    its event functions (valid while ≥ 0)."""

    name: str
    locks: bool = False
    events: tuple[sp.Expr, ...] = ()


@dataclass(frozen=True)
class Transition:
    """From ``source`` (mode indices; None: any mode), when ``when`` (and ``hold``, a
    condition in the holding torque) holds, go to ``target``. See the module docstring."""

    source: frozenset[int] | None
    target: int
    when: sp.Basic = sp.true
    hold: sp.Basic | None = None
    command: str | None = None
    impulsive: bool = False

    def applies(self, mode: int, command: str | None) -> bool:
        return self.command == command and (self.source is None or mode in self.source)


def rule(source, target: int, when: sp.Basic = sp.true, hold: sp.Basic | None = None,
         command: str | None = None, impulsive: bool = False) -> Transition:
    """A :class:`Transition` from a mode index, an iterable of them, or None (any)."""
    if isinstance(source, int):
        source = frozenset((source,))
    elif source is not None:
        source = frozenset(source)
    return Transition(source, target, sp.sympify(when), hold, command, impulsive)


@dataclass(frozen=True)
class Discrete:
    """The discrete behaviour of one element: see the module docstring.

    ``unlocked`` and ``locked``: the mode it starts in (before the rules settle at t = 0)
    in a gear state that does not lock it, and in one that does. ``hold_mode``: the
    locking mode the runtime tries to compute the holding torque.
    """

    modes: tuple[Mode, ...]
    transitions: tuple[Transition, ...]
    unlocked: int = 0
    locked: int = 0
    hold_mode: int | None = None

    @property
    def events(self) -> int:
        """Event-function slots: the most any of its modes has."""
        return max((len(m.events) for m in self.modes), default=0)

    @property
    def automatic(self) -> bool:
        """Whether it changes mode by itself (events, rules), not only when commanded."""
        return any(t.command is None for t in self.transitions)

    @property
    def commands(self) -> frozenset[str]:
        return frozenset(t.command for t in self.transitions if t.command is not None)

    def check(self, kind: str, lockable: bool) -> list[str]:
        """What makes the rule set incomplete or inconsistent (empty when it is sound)."""
        n = len(self.modes)
        problems = []
        if n == 0:
            return [f"'{kind}' declares no modes"]
        known = range(n)
        for k, tr in enumerate(self.transitions):
            where = f"rule {k + 1} of '{kind}'"
            if tr.target not in known or (tr.source is not None and not tr.source <= set(known)):
                problems.append(f"{where} names a mode that does not exist")
            if tr.command is not None and tr.command not in COMMANDS:
                problems.append(f"{where} answers an unknown command '{tr.command}'")
            if tr.hold is not None and self.hold_mode is None:
                problems.append(f"{where} needs the holding torque, but no hold mode is given")
        if self.hold_mode is not None and not (0 <= self.hold_mode < n
                                               and self.modes[self.hold_mode].locks):
            problems.append(f"the hold mode of '{kind}' must be one of its locking modes")
        if any(m.locks for m in self.modes) and not lockable:
            problems.append(f"'{kind}' has a locking mode but no lockable constraint row")
        for index in (self.unlocked, self.locked):
            if index not in known:
                problems.append(f"the initial mode {index} of '{kind}' does not exist")
        reachable = {self.unlocked, self.locked} | {t.target for t in self.transitions}
        for k, mode in enumerate(self.modes):
            if k not in reachable:
                problems.append(f"mode '{mode.name}' of '{kind}' is never entered")
            if mode.events and not any(t.command is None and (t.source is None or k in t.source)
                                       for t in self.transitions):
                problems.append(f"mode '{mode.name}' of '{kind}' has event functions but no "
                                "rule leaves it (an event would change nothing)")
        return problems
