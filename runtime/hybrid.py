"""Discrete behaviour: one generic loop over the modes, events and rules of hybrid elements.

Each element kind declares its modes, event functions and ordered rules as data
(:mod:`ptmc.elements.hybrid`); the generated module prints them (``event_values``,
``rule_when``, ``rule_hold`` and the tables HYBRIDS, MODE_*, RULE_*). This module runs them
and knows nothing of any kind. One :class:`HybridEvents` drives one batch member
(``PythonSystem`` of batch size 1):

- event functions stay ≥ 0 while every element's mode is valid; the integrator locates a
  crossing and calls :meth:`HybridEvents.handle`;
- at an event, a stop or a schedule time the rules settle: element by element, in
  declaration order, the first automatic rule that applies from its mode, whose ``when``
  holds (with the speed tolerance and the flags *slipped* — it left a locking mode at this
  instant — and *switched* — it changed at this instant) and, if it has one, whose holding
  torque condition holds (the torque it would pass if locked, from a trial configuration
  with the element in its hold mode, computed only then), switches it; this repeats until
  no element changes. More than MAX_ITERATIONS rounds at one instant, or more than
  ZENO_EVENTS changes of one element within ZENO_WINDOW, is a chattering (Zeno) error that
  names the element;
- a scheduled ``engage``/``disengage`` applies the element's first rule for that command;
  a scheduled gear state commands ``engage`` to every element with commands whose row it
  locks and ``disengage`` to the others;
- a change into a locking mode re-imposes the constraints momentum-consistently; the
  kinetic energy an *impulsive* rule loses that way is booked to the element.

The C runtime (``runtime/c/``) runs the same loop over the same generated tables.
"""

from __future__ import annotations

import numpy as np

from ..core.constants import (
    MAX_ITERATIONS,
    SPEED_TOLERANCE,
    TIME_TOLERANCE,
    ZENO_EVENTS,
    ZENO_WINDOW,
)
from ..core.errors import ConstraintError, ZenoError
from .single import FLOAT_FAILURES, Member
from .system import PythonSystem, locks, mode_name

AUTOMATIC, ENGAGE, DISENGAGE = 0, 1, 2  # rule commands (codegen.COMMAND_CODES)


class HybridEvents:
    """The event functions, rules and log of one member (see the module docstring)."""

    def __init__(self, system: PythonSystem, schedule_times: np.ndarray):
        if len(system.p) != 1:
            raise ValueError("hybrid events are handled one member at a time")
        self.system = system
        self.module = mod = system.module
        self.names = list(mod.HYBRIDS)
        self.schedule_times = np.asarray(schedule_times, dtype=float)
        self.log: list[tuple[float, str, str, str]] = []
        self._recent: dict[int, list[float]] = {}
        self.n = system.n
        count = len(self.names)
        # the rules of each element, in order: (index, command, source mask, target, hold)
        self.rules: list[list[tuple[int, int, int, int, bool]]] = [[] for _ in range(count)]
        for r, k in enumerate(mod.RULE_ELEMENT):
            self.rules[k].append((r, mod.RULE_COMMAND[r], mod.RULE_SOURCE[r],
                                  mod.RULE_TARGET[r], mod.RULE_NEEDS_HOLD[r]))
        self.impulsive = np.array(mod.RULE_IMPULSIVE, dtype=bool)
        self.slipped = np.zeros((1, count))
        self.switched = np.zeros((1, count))
        self.member = Member(system)
        # the right-hand side on a float t and a 1-D state, for the single-member loop
        self.rhs_one = self.member.rhs
        self._when: tuple | None = None  # (arguments, rule conditions) of this round

    def rhs(self, members, t, y):
        """The integrator's right-hand side for the only member (the fast path)."""
        return self.member.rhs(float(t[0]), y[0])[None]


    @property
    def modes(self) -> np.ndarray:
        return self.system.modes

    # --- what the generated functions need -------------------------------------------

    def _arguments(self, t: float, y: np.ndarray):
        """(t, q, ω, z, p, modes, λ of every row) at (t, y) in the current configuration."""
        sys = self.system
        q, w, z = sys.split(y[None])
        ts = np.array([t])
        lam = np.zeros((1, self.module.N_ROWS))
        if sys.config.active.size:
            qdd, f, _, c = sys.accelerations(None, ts, q, w, z)
            lam[:, c.active] = sys.constraint_forces(None, q, qdd, f, c)
        return ts, q, w, z, sys.p, sys.mode_matrix(1), lam

    def values(self, t: float, y: np.ndarray) -> np.ndarray:
        """The event functions of every element in its current mode (≥ 0 while valid)."""
        args = self.member.arguments(t, y)
        if args is not None:
            try:
                return np.array(self.module.event_values_one(*args), dtype=float)
            except FLOAT_FAILURES:
                pass
        return self.module.event_values(*self._arguments(t, y))[0]

    def _still(self, y: np.ndarray) -> np.ndarray:
        """Speeds within this of 0 count as 0: SPEED_TOLERANCE times the largest |ω|
        (at least 1 rad/s)."""
        top = float(np.max(np.abs(y[self.n:2 * self.n]), initial=0.0))
        return np.array([SPEED_TOLERANCE * max(1.0, top)])

    # --- the rules ---------------------------------------------------------------------

    def _next_rule(self, k: int, t: float, y: np.ndarray,
                   command: int) -> tuple[int, int] | None:
        """(rule index, target mode) of element k's first rule for ``command`` that applies
        now, or None."""
        mode = int(self.modes[k])
        candidates = [rule for rule in self.rules[k]
                      if rule[1] == command and rule[2] >> mode & 1]
        if not candidates:
            return None
        if self._when is None:  # the conditions hold for the round: t, y, modes, flags
            self._when = self._conditions(t, y)
        args, when = self._when
        hold = None
        for index, _, _, target, needs_hold in candidates:
            if not when[index]:
                continue
            if needs_hold:
                if hold is None:
                    hold = self._holding(k, t, y)
                if not self._hold(args, hold)[index]:
                    continue
            return index, target
        return None

    def _conditions(self, t: float, y: np.ndarray) -> tuple:
        """(the generated functions' arguments, every rule's ``when``) at (t, y) in the
        current modes, on floats where they can be."""
        still = self._still(y)
        args = self.member.arguments(t, y)
        if args is not None:
            try:
                when = self.module.rule_when_one(*args, float(still[0]),
                                                 self.slipped[0].tolist(),
                                                 self.switched[0].tolist())
                return args, when
            except FLOAT_FAILURES:
                pass
        args = self._arguments(t, y)
        return args, self.module.rule_when(*args, still, self.slipped, self.switched)[0]

    def _hold(self, args: tuple, hold: np.ndarray):
        """Every rule's condition in the holding torques ``hold`` (1, n_hybrid)."""
        if not isinstance(args[0], np.ndarray):
            try:
                return self.module.rule_hold_one(*args, hold[0].tolist())
            except FLOAT_FAILURES:
                t, q, w, z, p, modes, lam = args
                args = (np.array([t]), np.array([q]), np.array([w]), np.array([z]),
                        np.array([p]), np.array([modes]), np.array([lam]))
        return self.module.rule_hold(*args, hold)[0]

    def _holding(self, k: int, t: float, y: np.ndarray) -> np.ndarray:
        """Holding torques (one per element; element k's filled): the torque it would pass
        to b in its hold mode, from the trial configuration with it there."""
        sys, mod = self.system, self.module
        saved = self.modes.copy()
        trial = saved.copy()
        trial[k] = mod.HOLD_MODE[k]
        sys.set_modes(trial)
        try:
            projected = sys.project(None, np.array([t]), y[None])[0]
            lam = self._arguments(t, projected)[-1][0]
        finally:
            sys.set_modes(saved)
        hold = np.zeros((1, len(self.names)))
        hold[0, k] = -lam[mod.HYBRID_ROWS[k]]
        return hold

    def handle(self, t: float, y: np.ndarray) -> np.ndarray:
        """Apply the rules at a located event."""
        return self.settle(t, y)

    def at_stop(self, t: float, y: np.ndarray) -> tuple[np.ndarray, bool]:
        """Scheduled actions due at t, then the rules, then re-projection."""
        count = len(self.log)
        due = np.abs(self.schedule_times - t) <= TIME_TOLERANCE * max(1.0, abs(t))
        for index in np.flatnonzero(due):
            y = self._schedule(int(index), t, y)
        y = self.settle(t, y)
        y = self.system.project(None, np.array([t]), y[None])[0]
        return y, len(self.log) > count

    def _schedule(self, index: int, t: float, y: np.ndarray) -> np.ndarray:
        """A scheduled action: the command rules of the element it names, or, for a gear
        state, engage or disengage of every element with commands as the state locks it."""
        mod = self.module
        action, target = mod.SCHEDULE[index]
        if action == "state":
            locked = set(dict(mod.STATES)[mod.STATES[target][0]])
            orders = [(k, ENGAGE if mod.HYBRID_ROWS[k] in locked else DISENGAGE)
                      for k in range(len(self.names)) if self._commanded(k)]
        else:
            orders = [(target, ENGAGE if action == "engage" else DISENGAGE)]
        new = self.modes.copy()
        rules: dict[int, int] = {}
        self._when = None
        for k, command in orders:
            found = self._next_rule(k, t, y, command)
            if found is not None:
                rules[k], new[k] = found
        self._when = None
        try:
            return self._apply(t, y, new, rules)
        except ConstraintError as err:  # a tie-up: located at the schedule line
            words = mod.STATES[target][0] if action == "state" else self.names[target]
            err.schedule, err.time = index, t
            err.reword(f"at t = {t:.9g} s the scheduled '{action} {words}' makes {err}")
            raise

    def _commanded(self, k: int) -> bool:
        return any(rule[1] != AUTOMATIC for rule in self.rules[k])

    def settle(self, t: float, y: np.ndarray, log: bool = True) -> np.ndarray:
        """Apply the automatic rules until no element changes; returns the state."""
        self.slipped[:] = 0.0
        self.switched[:] = 0.0
        for _ in range(MAX_ITERATIONS):
            changed = False
            self._when = None
            for k in range(len(self.names)):
                found = self._next_rule(k, t, y, AUTOMATIC)
                if found is None or found[1] == int(self.modes[k]):
                    continue
                index, target = found
                if locks(self.module, k, self.modes[k]) and not locks(self.module, k, target):
                    self.slipped[0, k] = 1.0
                self.switched[0, k] = 1.0
                modes = self.modes.copy()
                modes[k] = target
                try:
                    y = self._apply(t, y, modes, {k: index}, log=log)
                except ConstraintError as err:  # a tie-up: located at the element
                    err.element, err.time = self.names[k], t
                    err.reword(f"at t = {t:.9g} s '{self.names[k]}' turning "
                               f"{mode_name(self.module, k, target)} makes {err}")
                    raise
                changed = True
                break
            if not changed:
                return y
        k = self._busiest()
        raise ZenoError(f"element '{self.names[k]}' keeps switching modes at t = {t:.9g} s "
                        f"(more than {MAX_ITERATIONS} changes at one instant)", self.names[k],
                        time=t)

    def _apply(self, t: float, y: np.ndarray, modes: np.ndarray, rules: dict[int, int],
               log: bool = True) -> np.ndarray:
        """Switch to ``modes`` (``rules``: element → the rule that moved it); the state is
        re-imposed momentum-consistently, and the kinetic energy an impulsive rule loses is
        booked to its element (the first such one)."""
        sys, e = self.system, self.system.energy
        old = self.modes.copy()
        kinetic_before = self._kinetic(y)
        sys.set_modes(modes)
        y = sys.project(None, np.array([t]), y[None])[0].copy()
        impulsive = [k for k, r in rules.items() if self.impulsive[r] and modes[k] != old[k]]
        if impulsive:
            loss = max(kinetic_before - self._kinetic(y), 0.0)
            y[e + 1] += loss
            y[e + 2 + impulsive[0]] += loss
        if log:
            for k in np.flatnonzero(modes != old):
                a, b = (mode_name(self.module, int(k), m) for m in (old[k], modes[k]))
                if a != b:
                    self.log.append((t, self.names[k], a, b))
                self._count(int(k), t)
        return y

    def _kinetic(self, y: np.ndarray) -> float:
        w = y[self.n:2 * self.n]
        M = self.system.config.M[0]
        return 0.5 * float(w @ M @ w)

    def _count(self, k: int, t: float) -> None:
        recent = self._recent.setdefault(k, [])
        recent.append(t)
        while recent and recent[0] < t - ZENO_WINDOW:
            recent.pop(0)
        if len(recent) > ZENO_EVENTS:
            raise ZenoError(f"element '{self.names[k]}' chatters: {len(recent)} mode changes "
                            f"within {ZENO_WINDOW:g} s up to t = {t:.9g} s (Zeno behaviour)",
                            self.names[k], time=t)

    def _busiest(self) -> int:
        if not self._recent:
            return 0
        return max(self._recent, key=lambda k: len(self._recent[k]))
