"""Discrete behaviour: the modes of hybrid elements, their events and transitions.

One :class:`HybridEvents` drives one batch member (``PythonSystem`` of batch size 1). Rules
(the classical event-driven stick-slip model; codes in :mod:`ptmc.runtime.modes`; ω_rel =
ω_b − ω_a; τ the torque a stuck or engaged element passes to b, −λ of its row; cap its
capacity; peak its static factor):

friction (clutch, brake)
    free while cap ≤ 0; on becoming engaged it slides in the direction of ω_rel, or sticks
    if ω_rel = 0 and |τ| ≤ peak·cap in the stuck configuration. Sliding, it tries to stick
    when ω_rel crosses 0: stuck if |τ| ≤ peak·cap, else it slides on the other way (and
    keeps a direction it was given at that instant). Stuck,
    it slips when |τ| > peak·cap, in the direction τ cannot hold (backward for τ > 0), and
    an element that slipped at an instant does not stick again at that instant.
one_way
    overrunning (free) while ω_rel > 0; locks when ω_rel reaches 0 unless the torque that
    holds it would be negative beyond the parallel friction, τ < −peak·max(cap, 0); locked,
    it releases when τ < −peak·max(cap, 0).
dog (dog clutch, coupling)
    engaged or disengaged by gear states and schedules; engaging locks at once (an
    impulsive, momentum-conserving lock whose kinetic-energy loss is reported as the
    element's dissipation) or, with sync, waits (armed) until ω_rel crosses 0.
lash
    contact on the positive side beyond +b/2, on the negative side beyond −b/2, gap between;
    at a boundary the sign of δ̇ decides.

Event functions are positive while a mode is valid (two per element), and each rule
switches exactly where its event function changes sign, so a located crossing (taken on its
far side) always switches. At an event, stop or schedule time the rules are applied one
element at a time until nothing changes; more than
MAX_ITERATIONS rounds at one instant, or more than ZENO_EVENTS events of one element within
ZENO_WINDOW, is a chattering (Zeno) error naming the element. The C runtime
(``runtime/c/ptmc_hybrid.c``) implements the same rules.
"""

from __future__ import annotations

import numpy as np

from ..core.constants import (
    LASH_TOLERANCE,
    MAX_ITERATIONS,
    SPEED_TOLERANCE,
    TIME_TOLERANCE,
    ZENO_EVENTS,
    ZENO_WINDOW,
)
from ..core.errors import ConstraintError, ZenoError
from .modes import (
    ARMED,
    BACKWARD,
    CONTACT_NEG,
    CONTACT_POS,
    DISENGAGED,
    ENGAGED,
    FORWARD,
    FREE,
    GAP,
    STUCK,
    mode_name,
)
from .system import PythonSystem

X, X_RATE, CAP, PEAK, HALF, POWER = range(6)  # columns of hybrid_values()




class HybridEvents:
    """The event functions, rules and log of one member (see the module docstring)."""

    def __init__(self, system: PythonSystem, schedule_times: np.ndarray):
        if len(system.p) != 1:
            raise ValueError("hybrid events are handled one member at a time")
        self.system = system
        self.module = mod = system.module
        self.names = [name for name, _, _ in mod.HYBRIDS]
        self.logic = [logic for _, logic, _ in mod.HYBRIDS]
        self.rows = [row for _, _, row in mod.HYBRIDS]
        self.sync = list(mod.SYNC)
        self.schedule_times = np.asarray(schedule_times, dtype=float)
        self.arm_sign = np.ones(len(self.names))
        self.log: list[tuple[float, str, str, str]] = []
        self._recent: dict[int, list[float]] = {}
        self.n = system.n

    @property
    def modes(self) -> np.ndarray:
        return self.system.modes

    # --- quantities --------------------------------------------------------------------

    def _quantities(self, t: float, y: np.ndarray):
        """(hybrid values (n_h, 6), torque τ on b of every locked element) at (t, y)."""
        sys, n = self.system, self.n
        q, w = y[None, :n], y[None, n:2 * n]
        ts = np.array([t])
        values = self.module.hybrid_values(ts, q, w, sys.p, sys.mode_matrix(1))[0]
        tau = np.zeros(len(self.names))
        if sys.config.active.size:
            qdd, f, _ = sys.accelerations(None, ts, q, w)
            lam_active = sys.constraint_forces(None, q, qdd, f)[0]
            lam = np.zeros(self.module.N_ROWS)
            lam[sys.config.active] = lam_active
            for k, row in enumerate(self.rows):
                if row >= 0:
                    tau[k] = -lam[row]
        return values, tau

    def values(self, t: float, y: np.ndarray) -> np.ndarray:
        """Two event functions per element, positive while its mode is valid."""
        values, tau = self._quantities(t, y)
        g = np.ones((len(self.names), 2))
        for k, logic in enumerate(self.logic):
            mode = int(self.modes[k])
            x, cap, peak, half = values[k, X], values[k, CAP], values[k, PEAK], values[k, HALF]
            if logic == "friction":
                g[k] = {FREE: (-cap, 1.0), FORWARD: (x, cap), BACKWARD: (-x, cap),
                        STUCK: (peak * cap - abs(tau[k]), cap)}[mode]
            elif logic == "one_way":
                g[k, 0] = x if mode == FREE else tau[k] + peak * max(cap, 0.0)
            elif logic == "dog":
                g[k, 0] = self.arm_sign[k] * x if mode == ARMED else 1.0
            else:  # lash
                g[k] = {GAP: (half - x, x + half), CONTACT_POS: (x - half, 1.0),
                        CONTACT_NEG: (-half - x, 1.0)}[mode]
        return g.ravel()

    # --- transitions -------------------------------------------------------------------

    def handle(self, t: float, y: np.ndarray) -> np.ndarray:
        """Apply the rules at a located event."""
        return self.settle(t, y)

    def at_stop(self, t: float, y: np.ndarray) -> tuple[np.ndarray, bool]:
        """Scheduled actions due at t, then the rules, then re-projection."""
        before = self.modes.copy()
        count = len(self.log)
        due = np.abs(self.schedule_times - t) <= TIME_TOLERANCE * max(1.0, abs(t))
        for k in np.flatnonzero(due):
            y = self._schedule(int(k), t, y)
        y = self.settle(t, y, initial_modes=before)
        y = self.system.project(None, np.array([t]), y[None])[0]
        return y, len(self.log) > count

    def _schedule(self, index: int, t: float, y: np.ndarray) -> np.ndarray:
        action, target = self.module.SCHEDULE[index]
        new = self.modes.copy()
        if action == "state":  # engages the dogs it locks (a synchronising one waits)
            locked = set(dict(self.module.STATES)[self.module.STATES[target][0]])
            for k, logic in enumerate(self.logic):
                if logic == "dog" and self.rows[k] not in locked:
                    new[k] = DISENGAGED
                elif logic == "dog" and int(self.modes[k]) == DISENGAGED:
                    new[k] = ARMED if self.sync[k] else ENGAGED
        elif action == "engage":
            new[target] = ARMED if self.sync[target] else ENGAGED
        else:
            new[target] = DISENGAGED
        for k in np.flatnonzero(new != self.modes):
            if self.logic[k] == "dog" and new[k] == ARMED:
                values, _ = self._quantities(t, y)
                x = values[k, X]
                if abs(x) <= self._speed_tolerance(y):
                    new[k] = ENGAGED  # already synchronous
                else:
                    self.arm_sign[k] = 1.0 if x > 0 else -1.0
        try:
            return self._apply(t, y, new)
        except ConstraintError as err:  # a tie-up: located at the schedule line
            words = self.module.STATES[target][0] if action == "state" else self.names[target]
            err.schedule, err.time = index, t
            err.reword(f"at t = {t:.9g} s the scheduled '{action} {words}' makes {err}")
            raise

    def settle(self, t: float, y: np.ndarray, initial_modes: np.ndarray | None = None,
               log: bool = True) -> np.ndarray:
        """Apply the rules until no element changes; returns the (projected) state."""
        slipped: set[int] = set()
        switched: set[int] = set()
        for _ in range(MAX_ITERATIONS):
            changed = False
            for k in range(len(self.names)):
                new = self._rule(k, t, y, slipped, switched)
                if new is not None and new != int(self.modes[k]):
                    if int(self.modes[k]) == STUCK and new != STUCK:
                        slipped.add(k)
                    switched.add(k)
                    modes = self.modes.copy()
                    modes[k] = new
                    try:
                        y = self._apply(t, y, modes, log=log)
                    except ConstraintError as err:  # a tie-up: located at the element
                        err.element, err.time = self.names[k], t
                        err.reword(f"at t = {t:.9g} s '{self.names[k]}' turning "
                                   f"{mode_name(self.logic[k], new)} makes {err}")
                        raise
                    changed = True
                    break
            if not changed:
                return y
        k = self._busiest()
        raise ZenoError(f"element '{self.names[k]}' keeps switching modes at t = {t:.9g} s "
                        f"(more than {MAX_ITERATIONS} changes at one instant)", self.names[k])

    def _rule(self, k: int, t: float, y: np.ndarray, slipped: set[int],
              switched: set[int]) -> int | None:
        logic, mode = self.logic[k], int(self.modes[k])
        values, tau = self._quantities(t, y)
        x, x_rate, cap, peak, half = (values[k, j] for j in (X, X_RATE, CAP, PEAK, HALF))
        still = self._speed_tolerance(y)
        if logic == "lash":
            if abs(x - half) <= LASH_TOLERANCE * max(1.0, abs(half)):
                return CONTACT_POS if x_rate > 0 else GAP
            if abs(x + half) <= LASH_TOLERANCE * max(1.0, abs(half)):
                return CONTACT_NEG if x_rate < 0 else GAP
            return CONTACT_POS if x > half else (CONTACT_NEG if x < -half else GAP)
        if logic == "dog":
            return ENGAGED if mode == ARMED and self.arm_sign[k] * x <= still else None
        if logic == "one_way":
            hold = peak * max(cap, 0.0)
            if mode == FREE and x <= still:
                return STUCK if self._holding_torque(k, t, y) + hold >= 0 else FREE
            if mode == STUCK and tau[k] + hold < 0:
                return FREE
            return None
        # friction
        if cap <= 0:
            return FREE
        if mode == STUCK:
            # exactly the event function's sign: a located crossing always switches
            if abs(tau[k]) > peak * cap:
                return BACKWARD if tau[k] > 0 else FORWARD
            return None
        if mode == FREE and abs(x) > still:
            return FORWARD if x > 0 else BACKWARD
        at_rest = mode == FREE or (mode == FORWARD and x <= still) or (
            mode == BACKWARD and x >= -still)
        if at_rest and k not in slipped:  # try to stick; else slide on the other way
            needed = self._holding_torque(k, t, y)
            if abs(needed) <= peak * cap:
                return STUCK
            if mode == FREE:
                return BACKWARD if needed > 0 else FORWARD
            if k not in switched:  # ω_rel reached 0 sliding: on the other way
                return BACKWARD if mode == FORWARD else FORWARD
        return None

    def _holding_torque(self, k: int, t: float, y: np.ndarray) -> float:
        """τ element k would pass to b if it were locked now."""
        saved = self.modes.copy()
        trial = saved.copy()
        trial[k] = STUCK
        self.system.set_modes(trial)
        try:
            projected = self.system.project(None, np.array([t]), y[None])[0]
            _, tau = self._quantities(t, projected)
        finally:
            self.system.set_modes(saved)
        return float(tau[k])

    def _apply(self, t: float, y: np.ndarray, modes: np.ndarray, log: bool = True) -> np.ndarray:
        """Switch to ``modes``; locking elements conserve momentum and dissipate the kinetic
        energy difference, booked to the elements that lock."""
        sys, n = self.system, self.n
        old = self.modes.copy()
        locking = [k for k in np.flatnonzero(modes != old)
                   if self.logic[k] != "lash" and int(modes[k]) == STUCK]
        kinetic_before = self._kinetic(y)
        sys.set_modes(modes)
        y = sys.project(None, np.array([t]), y[None])[0].copy()
        if locking:
            loss = max(kinetic_before - self._kinetic(y), 0.0)
            y[2 * n + 1] += loss
            y[2 * n + 2 + locking[0]] += loss
        if log:
            for k in np.flatnonzero(modes != old):
                a, b = mode_name(self.logic[k], int(old[k])), mode_name(self.logic[k],
                                                                         int(modes[k]))
                if a != b:
                    self.log.append((t, self.names[k], a, b))
                self._count(int(k), t)
        return y

    def _kinetic(self, y: np.ndarray) -> float:
        w = y[self.n:2 * self.n]
        M = self.system.config.M[0]
        return 0.5 * float(w @ M @ w)

    def _speed_tolerance(self, y: np.ndarray) -> float:
        top = float(np.max(np.abs(y[self.n:2 * self.n]), initial=0.0))
        return SPEED_TOLERANCE * max(1.0, top)

    def _count(self, k: int, t: float) -> None:
        recent = self._recent.setdefault(k, [])
        recent.append(t)
        while recent and recent[0] < t - ZENO_WINDOW:
            recent.pop(0)
        if len(recent) > ZENO_EVENTS:
            raise ZenoError(f"element '{self.names[k]}' chatters: {len(recent)} mode changes "
                            f"within {ZENO_WINDOW:g} s up to t = {t:.9g} s (Zeno behaviour)",
                            self.names[k])

    def _busiest(self) -> int:
        if not self._recent:
            return 0
        return max(self._recent, key=lambda k: len(self._recent[k]))
