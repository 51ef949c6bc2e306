"""Explicit integrators over a batch, each member with its own time and step size.

``dopri5``: Dormand–Prince 5(4), FSAL, with Hairer's error norm, step-size control
(h ← h·min(10, max(0.2, 0.9·err^(−1/5))), no growth right after a rejection), starting step
and 4th-order continuous extension for output between steps. ``dop853``: Dormand–Prince
8(5,3) on the same loop (exponent −1/8, Hairer's DOP853 error norm from its 5th- and
3rd-order estimates), its 7th-order continuous extension made (3 more stages) only for the
members whose step holds an output row or an event. ``rk4``: the classical
Runge–Kutta method with steps of exactly ``dt`` (shortened only to end at a stop or an
event); output between step ends from the step's cubic Hermite interpolant.

Members advance together, one step attempt per iteration, but every member has its own
step size and error test, so a member of a batch follows exactly the steps it would take
alone. Each member stops exactly at its *stops* (times where the equations change:
discontinuities of the sources, the end); at a stop other than the end, ``on_stop`` may
replace the state before integration continues. The stages of a step that ends at a stop
are evaluated at times below it (clamped to the stop's left neighbour), so a source that
jumps at the stop does not leak into the step before it. ``runtime/c/ptmc_integrate.c``
implements the same algorithm for one member, as does :mod:`ptmc.runtime.integrate_one`,
which runs a single member with events.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ..core.constants import (
    ATOL,
    DIVERGENCE_BOUND,
    LOCATE_ITERATIONS,
    LOCATE_ROUNDING,
    LOCATE_TOLERANCE,
    MAX_STEPS,
    RTOL,
    SLIVER,
    STEP_FACTOR_MAX,
    STEP_FACTOR_MIN,
    STEP_SAFETY,
    STEP_UNDERFLOW,
    TIME_TOLERANCE,
)
from ..core.errors import IntegrationError, Interrupted, SimulationError
from ..core.tableaus import DOP853, DOPRI5
from .columns import ALL, Columns
from .monitor import current

# The pairs (core/tableaus.py: the same data the C engine is generated from).
C, A, E, _, _D = DOPRI5.arrays()
D = _D[0]
C8, A8, E8, E83, D8 = DOP853.arrays()
S8 = DOP853.stages  # k[0..12]; k[12] = f(t + h, y_new); 3 more stages for dense output
METHODS = ("dopri5", "dop853", "rk4")

Rhs = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]  # (members, t, y) → y'


@dataclass(frozen=True)
class Options:
    method: str = "dopri5"   # "dopri5", "dop853" or "rk4"
    rtol: float = RTOL
    atol: float = ATOL
    dt: float | None = None  # rk4 step [s]
    max_steps: int = MAX_STEPS
    columns: Columns = ALL   # what the results hold (runtime/columns.py)


@dataclass
class Trajectory:
    """States on the output grid: ``y[member, k]`` at ``grid[k]``; step statistics.

    With events (a single member): ``modes[k]`` the hybrid modes of grid row k, and
    ``event_rows``: (t, y before, modes before, y after, modes after) at every event.
    """

    grid: np.ndarray
    y: np.ndarray
    steps: np.ndarray
    rejected: np.ndarray
    evaluations: np.ndarray
    modes: np.ndarray | None = None
    event_rows: list = field(default_factory=list)


class Events(Protocol):
    """Discrete behaviour of a single member (see :mod:`ptmc.runtime.hybrid`)."""

    modes: np.ndarray

    def values(self, t: float, y: np.ndarray) -> np.ndarray:
        """Event functions; an event is a crossing from ≥ 0 to < 0 (or > 0 to ≤ 0)."""

    def handle(self, t: float, y: np.ndarray) -> np.ndarray:
        """The state after the mode changes at a located event."""

    def at_stop(self, t: float, y: np.ndarray) -> tuple[np.ndarray, bool]:
        """(state, whether anything discrete happened) at a stop before the end."""




@dataclass(frozen=True)
class Watch:
    """What the integrator checks after every step, and the words for its messages:
    ``labels`` name the state components (``wheel.w``), ``bound`` is the largest |value|
    each may take before the solution counts as diverged (inf: not checked)."""

    labels: tuple[str, ...]
    bound: np.ndarray

    def label(self, component: int) -> str:
        return self.labels[component] if component < len(self.labels) else f"y[{component}]"




def integrate(rhs: Rhs, y0: np.ndarray, grid: np.ndarray, stops: np.ndarray,
              options: Options, on_stop: Callable | None = None,
              events: Events | None = None, watch: Watch | None = None) -> Trajectory:
    """Integrate from t = grid[0] to stops[:, -1].

    ``y0``: (batch, N). ``grid``: output times, increasing, shared by all members.
    ``stops``: (batch, S) increasing stop times per member, padded with +inf, each row
    containing the end time. ``on_stop(members, t, y) → y`` is called at stops before the end.
    ``events`` (a batch of one): after every accepted step its event functions are
    checked; the first crossing is located on the step's continuous extension to
    LOCATE_TOLERANCE, the step is cut there and ``events.handle`` gives the new state.
    ``watch`` names the components and bounds them: a state that becomes non-finite or
    passes its bound, or equations that give a non-finite rate, stop the integration with
    an :class:`IntegrationError` that says when and where. RK4 takes steps of exactly
    ``dt`` (shortened only to end at a stop or an event); output rows between step ends
    come from the step's cubic Hermite interpolant. Any :class:`SimulationError` raised
    here carries ``trajectory`` (the rows computed so far, NaN beyond) and ``filled`` (how
    many grid rows of each member were reached).
    """
    if watch is None:
        watch = Watch((), np.full(y0.shape[1], np.inf))
    state = _Progress(grid, y0.shape, events)
    try:
        try:
            if events is not None and y0.shape[0] == 1 and options.method in ("dopri5", "rk4"):
                from .integrate_one import integrate_one  # the single-member loop
                return integrate_one(_one_member(rhs, events), y0, grid, stops, options,
                                     events, watch, state)
            return _integrate(rhs, y0, grid, stops, options, on_stop, events, watch, state)
        except KeyboardInterrupt:  # Ctrl-C: stop here, keep the rows computed so far
            reached = state.time
            raise Interrupted(f"interrupted at t = {reached:.9g} s of "
                              f"{float(np.max(stops[np.isfinite(stops)])):g} s",
                              time=reached) from None
    except SimulationError as err:
        err.trajectory = state.trajectory()
        err.filled = state.g.copy()
        raise


def _one_member(rhs: Rhs, events: Events) -> Callable[[float, np.ndarray], np.ndarray]:
    """(t, y) → y' for a single member: the events' own ``rhs_one`` when they have one."""
    own = getattr(events, "rhs_one", None)
    if own is not None:
        return own
    members = np.zeros(1, dtype=int)
    return lambda t, y: rhs(members, np.array([t]), y[None])[0]


class _Progress:
    """The output of a run as far as it got (kept when an error interrupts it)."""

    def __init__(self, grid, shape, events):
        batch, size = shape
        self.grid = grid
        self.out = np.full((batch, len(grid), size), np.nan)
        self.g = np.zeros(batch, dtype=int)  # next grid index per member
        self.steps = np.zeros(batch, dtype=int)
        self.rejected = np.zeros(batch, dtype=int)
        self.evaluations = np.zeros(batch, dtype=int)
        self.row_modes = None
        self.time = float(grid[0])  # the time reached by the slowest member [s]
        self.event_rows: list = []
        if events is not None:
            self.row_modes = np.zeros((len(grid), len(events.modes)))

    def trajectory(self) -> Trajectory:
        return Trajectory(self.grid, self.out, self.steps, self.rejected, self.evaluations,
                          self.row_modes, self.event_rows)


def _integrate(rhs, y0, grid, stops, options, on_stop, events, watch, state):
    if events is not None and y0.shape[0] != 1:
        raise ValueError("events are handled one member at a time")
    if options.method not in METHODS:
        raise ValueError(f"unknown method '{options.method}' (dopri5, dop853 or rk4)")
    batch, size = y0.shape
    t_end = np.max(stops[np.isfinite(stops)], initial=grid[0])
    out, g = state.out, state.g
    steps, rejected, evaluations = state.steps, state.rejected, state.evaluations
    members = np.arange(batch)
    t = np.full(batch, float(grid[0]))
    y = y0.astype(float).copy()
    check = _Checks(watch, batch)
    check.state(members, t, y)
    f = rhs(members, t, y)
    evaluations += 1
    check.rates(members, t, f)
    _fill_at(out, grid, g, members, t, y)
    stop_k = np.zeros(batch, dtype=int)
    done = np.zeros(batch, dtype=bool)
    rk4 = options.method == "rk4"
    dop853 = options.method == "dop853"
    exponent = DOP853.exponent if dop853 else DOPRI5.exponent
    if rk4:
        if not options.dt or options.dt <= 0:
            raise ValueError("rk4 needs a positive step dt")
        h = np.full(batch, float(options.dt))
    else:
        h = _initial_step(rhs, members, t, y, f, stops[:, 0] - t, options,
                          -1 / exponent)
        evaluations += 1
    just_rejected = np.zeros(batch, dtype=bool)
    scale_t = max(abs(t_end), 1.0)
    row_modes, event_rows, g_prev = state.row_modes, state.event_rows, None
    if events is not None:
        row_modes[: g[0]] = events.modes
        g_prev = _restart_values(events, float(t[0]), y[0])

    monitor = current()
    while not done.all():
        idx = np.flatnonzero(~done)
        state.time = float(np.min(t[idx]))
        if monitor is not None:
            monitor.time = state.time
            if monitor.stopping:
                raise KeyboardInterrupt
        over = idx[steps[idx] + rejected[idx] > options.max_steps]
        if over.size:
            check.too_many(int(over[0]), t, h, options.max_steps, t_end)
        t_i, y_i, f_i = t[idx], y[idx], f[idx]
        t_stop = stops[idx, stop_k[idx]]
        # RK4 steps of exactly dt (options.dt), DOPRI5 its controlled steps, both shortened
        # only to end at the next stop
        t_target = t_stop
        h_i = np.minimum(h[idx], t_target - t_i)
        # a step that would leave a sliver before the target goes all the way to it
        hits = (t_target - t_i) - h_i <= SLIVER * h_i
        h_i = np.where(hits, t_target - t_i, h_i)
        small = ~(h_i > STEP_UNDERFLOW * scale_t)
        if np.any(small):
            check.underflow(int(idx[np.flatnonzero(small)[0]]), t, h_i[small][0])
        # a step that ends at a stop sees the equations just before it
        t_limit = np.where(hits & (t_target == t_stop), np.nextafter(t_stop, -np.inf), np.inf)
        if rk4:
            y_new, f_new = _rk4_step(rhs, idx, t_i, y_i, f_i, h_i, t_limit)
            evaluations[idx] += 4
            accept = np.ones(len(idx), dtype=bool)
            dense = None
        else:
            step = _dop853_step if dop853 else _dopri_step
            y_new, f_new, err, dense, worst = step(rhs, idx, t_i, y_i, f_i, h_i, options,
                                                   t_limit)
            evaluations[idx] += S8 - 1 if dop853 else 6
            finite = np.isfinite(err)
            check.limiting[idx] = worst
            check.nonfinite_step[idx] = ~finite
            # a step whose stages are not finite is rejected and shortened the most
            accept = finite & (err <= 1.0)
            fac = np.clip(STEP_SAFETY * np.where(err > 0, err, 1e-10) ** exponent,
                          STEP_FACTOR_MIN, STEP_FACTOR_MAX)
            fac = np.where(finite, fac, STEP_FACTOR_MIN)
            fac = np.where(accept & just_rejected[idx], np.minimum(fac, 1.0), fac)
            h[idx] = h_i * fac
            just_rejected[idx] = ~accept
        rejected[idx[~accept]] += 1
        if not accept.any():
            continue
        acc = idx[accept]
        t_new = t_i[accept] + h_i[accept]
        t_new = np.where(hits[accept], t_target[accept], t_new)
        check.state(acc, t_new, y_new[accept])
        check.rates(acc, t_new, f_new[accept])
        if events is not None:
            # like the stages, a step that ends at a stop sees the equations just before it
            t_end_step = float(min(t_new[0], t_limit[accept][0]))
            g1 = events.values(t_end_step, y_new[0])
            crossed = _crossed(g_prev, g1)
            if crossed.any():
                if dop853:
                    dense = _dop853_dense(rhs, dense, accept)
                    evaluations[acc] += 3
                interp = _interpolant(float(t_i[0]), float(h_i[0]), y_i[0], f_i[0],
                                      y_new[0], f_new[0], dense)
                t_ev = min(_locate(events, interp, j, float(t_i[0]), t_end_step, g_prev[j])
                           for j in np.flatnonzero(crossed))
                y_ev = interp(t_ev)
                first = g[0]
                if dense is not None:
                    _fill_dense(out, grid, g, acc, t_i[accept], h_i[accept],
                                np.array([t_ev]), [d[accept] for d in dense])
                else:
                    _fill_interp(out, grid, g, t_ev, interp)
                row_modes[first: g[0]] = events.modes
                before = events.modes.copy()
                y_after = events.handle(t_ev, y_ev)
                event_rows.append((t_ev, y_ev, before, y_after, events.modes.copy()))
                t[0], y[0] = t_ev, y_after
                f[0] = rhs(acc, np.array([t_ev]), y_after[None])[0]
                evaluations[0] += 1
                steps[0] += 1
                first = g[0]
                _fill_at(out, grid, g, acc, t[acc], y[acc])
                row_modes[first: g[0]] = events.modes
                g_prev = _restart_values(events, t_ev, y_after)
                continue
            g_prev = g1
        first = g[0] if events is not None else 0
        if dop853:  # the continuous extension, for the members with a row in the step
            need = np.zeros(len(idx), dtype=bool)
            need[accept] = _row_inside(grid, g, acc, t_new)
            dense = _dop853_dense(rhs, dense, need) if need.any() else None
            evaluations[idx[need]] += 3
        if dense is not None:
            _fill_dense(out, grid, g, acc, t_i[accept], h_i[accept], t_new,
                        [d[accept] for d in dense])
        else:
            _fill_hermite(out, grid, g, acc, t_i[accept], h_i[accept], t_new, y_i[accept],
                          f_i[accept], y_new[accept], f_new[accept])
        t[acc], y[acc], f[acc] = t_new, y_new[accept], f_new[accept]
        steps[acc] += 1
        at_stop = acc[hits[accept] & (t_target[accept] == t_stop[accept])]
        finished = at_stop[np.isinf(_next_stop(stops, stop_k, at_stop))]
        middle = np.setdiff1d(at_stop, finished)
        if middle.size:
            if events is not None:
                row_modes[first: g[0]] = events.modes
                first = g[0]
                before = events.modes.copy()
                y_after, changed = events.at_stop(float(t[0]), y[0])
                if changed:
                    event_rows.append((float(t[0]), y[0].copy(), before, y_after,
                                       events.modes.copy()))
                y[0] = y_after
                g_prev = _restart_values(events, float(t[0]), y[0])
            elif on_stop is not None:
                y[middle] = on_stop(middle, t[middle], y[middle])
            if events is not None or on_stop is not None:
                f[middle] = rhs(middle, t[middle], y[middle])
                evaluations[middle] += 1
                check.rates(middle, t[middle], f[middle])
            stop_k[middle] += 1
        _fill_at(out, grid, g, acc, t[acc], y[acc])
        if events is not None:
            row_modes[first: g[0]] = events.modes
        done[finished] = True
    return state.trajectory()


class _Checks:
    """The integrator's checks of a batch and its failure messages (see :class:`Watch`)."""

    def __init__(self, watch: Watch, batch: int):
        self.watch = watch
        self.batch = batch
        self.limiting = np.zeros(batch, dtype=int)      # component with the largest error
        self.nonfinite_step = np.zeros(batch, dtype=bool)  # last attempt had NaN/inf stages

    def _member(self, b: int) -> str:
        return f" (parameter set {b})" if self.batch > 1 else ""

    def _fail(self, message: str, reason: str, b: int, t: float, component: int):
        raise IntegrationError(message + self._member(b), reason, time=float(t),
                               component=self.watch.label(component))

    def state(self, members, t, y) -> None:
        bad = ~np.isfinite(y) | (np.abs(y) > self.watch.bound)
        if not bad.any():
            return
        r, i = (int(v[0]) for v in np.nonzero(bad))
        value, label = y[r, i], self.watch.label(i)
        if np.isfinite(value):
            self._fail(f"the solution diverges: {label} reached {value:.3g} at "
                       f"t = {t[r]:.9g} s (beyond {DIVERGENCE_BOUND:g}, which no powertrain "
                       "reaches)", "diverged", int(members[r]), t[r], i)
        self._fail(f"the state became non-finite at t = {t[r]:.9g} s ({label} is {value})",
                   "not finite", int(members[r]), t[r], i)

    def rates(self, members, t, f) -> None:
        bad = ~np.isfinite(f)
        if not bad.any():
            return
        r, i = (int(v[0]) for v in np.nonzero(bad))
        self._fail(f"the equations are not finite at t = {t[r]:.9g} s: the rate of "
                   f"{self.watch.label(i)} is {f[r, i]}", "equations not finite",
                   int(members[r]), t[r], i)

    def underflow(self, b: int, t, h: float) -> None:
        label = self.watch.label(int(self.limiting[b]))
        if self.nonfinite_step[b]:
            self._fail(f"the equations are not finite near t = {t[b]:.9g} s (every step "
                       f"tried gave non-finite values, down to {h:.3g} s)",
                       "equations not finite", b, t[b], int(self.limiting[b]))
        self._fail(f"the step size fell to {h:.3g} s at t = {t[b]:.9g} s: the error of "
                   f"{label} cannot be controlled there", "step underflow", b, t[b],
                   int(self.limiting[b]))

    def too_many(self, b: int, t, h, max_steps: int, t_end: float) -> None:
        label = self.watch.label(int(self.limiting[b]))
        self._fail(f"more than {max_steps} steps: stopped at t = {t[b]:.9g} s of "
                   f"{t_end:g} s with steps of {h[b]:.3g} s (limited by {label})",
                   "too many steps", b, t[b], int(self.limiting[b]))


def _restart_values(events: Events, t: float, y: np.ndarray) -> np.ndarray:
    """The event functions where integration (re)starts, negative ones taken as 0.

    A rule decides on a boundary by a rate (a lash at δ = b/2 separating), so its mode's
    event function may start a rounding amount below 0. Counted from 0, a return across
    the boundary within the next step (−, +, − at the step's ends and inside) is still a
    crossing; counted from its negative value it would be missed and the element would
    stay in a mode that is no longer valid."""
    return np.maximum(events.values(t, y), 0.0)


def _crossed(g0: np.ndarray, g1: np.ndarray) -> np.ndarray:
    """Components that went from ≥ 0 to < 0, or from > 0 to ≤ 0."""
    return ((g0 >= 0) & (g1 < 0)) | ((g0 > 0) & (g1 <= 0))


def _interpolant(t0, h, y0, f0, y1, f1, dense):
    """y(t) on [t0, t0 + h]: the step's continuous extension (DOPRI5) or, for RK4, the
    cubic Hermite polynomial through the step's ends."""
    if dense is not None:
        if len(dense) == 5:  # dopri5 (inline: event location calls it many times)
            r1, r2, r3, r4, r5 = (d[0] for d in dense)

            def at(t):
                th = (t - t0) / h
                return r1 + th * (r2 + (1 - th) * (r3 + th * (r4 + (1 - th) * r5)))
            return at
        rows = [d[:1] for d in dense]

        def at8(t):
            return _dense_at(rows, np.array([(t - t0) / h]))[0]
        return at8

    def hermite(t):
        th = (t - t0) / h
        h00, h10 = (1 + 2 * th) * (1 - th) ** 2, th * (1 - th) ** 2
        h01, h11 = th**2 * (3 - 2 * th), th**2 * (th - 1)
        return h00 * y0 + h10 * h * f0 + h01 * y1 + h11 * h * f1
    return hermite


def _locate(events: Events, interp, j: int, ta: float, tb: float, ga: float) -> float:
    """The time at which event function j crosses, by the Illinois method on
    [ta, tb] with g_j(ta) on the valid side; returns the crossed side's end, where g_j < 0
    if it is anywhere (a value of exactly 0 is still valid: the rules switch below it)."""
    gb = float(events.values(tb, interp(tb))[j])
    side = 0
    for _ in range(LOCATE_ITERATIONS):
        if tb - ta <= max(LOCATE_TOLERANCE, LOCATE_ROUNDING * abs(tb)):
            break
        tm = tb - gb * (tb - ta) / (gb - ga) if gb != ga else 0.5 * (ta + tb)
        if not ta < tm < tb:
            tm = 0.5 * (ta + tb)
        gm = float(events.values(tm, interp(tm))[j])
        if gm < 0:  # (ga >= 0 throughout)
            tb, gb = tm, gm
            if side == -1:
                ga /= 2
            side = -1
        else:
            ta, ga = tm, gm
            if side == 1:
                gb /= 2
            side = 1
    return tb


def _fill_interp(out, grid, g, t1, interp):
    """Rows for grid times strictly before t1 within the current step (member 0)."""
    while g[0] < len(grid) and grid[g[0]] < t1 - TIME_TOLERANCE * max(1.0, abs(t1)):
        out[0, g[0]] = interp(grid[g[0]])
        g[0] += 1


def _fill_hermite(out, grid, g, members, t0, h, t1, y0, f0, y1, f1):
    """Rows for grid times strictly inside (t0, t1) of an RK4 step, from the cubic Hermite
    polynomial through the step's ends (the interpolant that locates RK4's events)."""
    for _ in range(len(grid)):
        pending = g[members] < len(grid)
        k = np.minimum(g[members], len(grid) - 1)
        inside = pending & (grid[k] < t1 - TIME_TOLERANCE * np.maximum(1.0, np.abs(t1)))
        if not inside.any():
            return
        th = ((grid[k] - t0) / h)[inside][:, None]
        hh = h[inside][:, None]
        h00, h10 = (1 + 2 * th) * (1 - th) ** 2, th * (1 - th) ** 2
        h01, h11 = th**2 * (3 - 2 * th), th**2 * (th - 1)
        row = (h00 * y0[inside] + h10 * hh * f0[inside] + h01 * y1[inside]
               + h11 * hh * f1[inside])
        sel = members[inside]
        out[sel, g[sel]] = row
        g[sel] += 1


def _next_stop(stops: np.ndarray, stop_k: np.ndarray, members: np.ndarray) -> np.ndarray:
    k = stop_k[members] + 1
    ok = k < stops.shape[1]
    nxt = np.full(len(members), np.inf)
    nxt[ok] = stops[members[ok], k[ok]]
    return nxt


def _fill_at(out, grid, g, members, t, y):
    """Rows for grid times equal to t (to rounding), from the state y at t."""
    for _ in range(len(grid)):
        pending = g[members] < len(grid)
        if not pending.any():
            return
        k = np.minimum(g[members], len(grid) - 1)
        here = pending & (np.abs(grid[k] - t) <= TIME_TOLERANCE * np.maximum(1.0, np.abs(t)))
        if not here.any():
            return
        sel = members[here]
        out[sel, g[sel]] = y[here]
        g[sel] += 1


def _fill_dense(out, grid, g, members, t0, h, t1, dense):
    """Rows for grid times strictly inside (t0, t1), from the continuous extension."""
    for _ in range(len(grid)):
        pending = g[members] < len(grid)
        k = np.minimum(g[members], len(grid) - 1)
        inside = pending & (grid[k] < t1 - TIME_TOLERANCE * np.maximum(1.0, np.abs(t1)))
        if not inside.any():
            return
        row = _dense_at([d[inside] for d in dense], ((grid[k] - t0) / h)[inside])
        sel = members[inside]
        out[sel, g[sel]] = row
        g[sel] += 1


def _row_inside(grid, g, members, t1) -> np.ndarray:
    """Per member: whether its next grid row lies strictly before t1 (to rounding)."""
    k = np.minimum(g[members], len(grid) - 1)
    return (g[members] < len(grid)) & (
        grid[k] < t1 - TIME_TOLERANCE * np.maximum(1.0, np.abs(t1)))


def _dense_at(dense, theta: np.ndarray) -> np.ndarray:
    """The continuous extension at θ = (t − t0)/h per member: dopri5's 5 coefficient rows
    (r1 + θ(r2 + (1−θ)(r3 + θ(r4 + (1−θ) r5)))) or dop853's y0 and F0…F6
    (y0 + θ(F0 + (1−θ)(F1 + θ(F2 + …)))), in the C engine's order of operations."""
    th = theta[:, None]
    if len(dense) == 5:
        r1, r2, r3, r4, r5 = dense
        return r1 + th * (r2 + (1 - th) * (r3 + th * (r4 + (1 - th) * r5)))
    y0, *F = dense
    acc = F[6]
    for j in range(5, -1, -1):
        acc = F[j] + (th if j % 2 else 1 - th) * acc
    return y0 + th * acc


def _norm(x: np.ndarray, scale: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean((x / scale) ** 2, axis=1))


def _initial_step(rhs, members, t, y, f, span, options, order=5):
    """Hairer's starting step size (Solving ODE I, II.4)."""
    scale = options.atol + options.rtol * np.abs(y)
    d0, d1 = _norm(y, scale), _norm(f, scale)
    h0 = np.where((d0 < 1e-5) | (d1 < 1e-5), 1e-6, 0.01 * d0 / np.where(d1 > 0, d1, 1.0))
    h0 = np.minimum(h0, span)
    f1 = rhs(members, t + h0, y + h0[:, None] * f)
    d2 = _norm(f1 - f, scale) / h0
    top = np.maximum(d1, d2)
    h1 = np.where(top <= 1e-15, np.maximum(1e-6, h0 * 1e-3),
                  (0.01 / np.where(top > 0, top, 1.0)) ** (1 / order))
    return np.minimum(np.minimum(100 * h0, h1), span)


def _combine(coefficients: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Σ_s coefficients[s]·k[s]: np.tensordot(coefficients, k, axes=1), the same dot
    product (so the same rounding) without tensordot's per-call overhead, which dominates
    for the single-member runs of models with events."""
    s = len(coefficients)
    return np.dot(coefficients.reshape(1, s), k[:s].reshape(s, -1)).reshape(k.shape[1:])


def _dopri_step(rhs, idx, t, y, f, h, options, t_limit):
    hh = h[:, None]
    k = np.empty((7, *y.shape))
    k[0] = f
    for s in range(1, 7):
        ys = y + hh * _combine(A[s], k)
        k[s] = rhs(idx, np.minimum(t + C[s] * h, t_limit), ys)
    y_new = y + hh * _combine(A[6], k)
    err_vec = hh * _combine(E, k)
    scale = options.atol + options.rtol * np.maximum(np.abs(y), np.abs(y_new))
    with np.errstate(invalid="ignore", over="ignore"):
        ratio = np.abs(err_vec / scale)
        err = _norm(err_vec, scale)
    # the component that limits the step (the first non-finite one, if any)
    worst = np.argmax(np.where(np.isfinite(ratio), ratio, np.inf), axis=1)
    ydiff = y_new - y
    bspl = hh * k[0] - ydiff
    dense = (y, ydiff, bspl, ydiff - hh * k[6] - bspl, hh * _combine(D, k))
    return y_new, k[6], err, dense, worst


def _dop853_step(rhs, idx, t, y, f, h, options, t_limit):
    """One Dormand–Prince 8(5,3) step: y_new, f(y_new), Hairer's DOP853 error norm
    |h|·E5/√(n(E5 + 0.01·E3)), the limiting component and what the continuous extension
    needs (made only where a row or an event asks, :func:`_dop853_dense`)."""
    hh = h[:, None]
    k = np.empty((len(C8), *y.shape))
    k[0] = f
    for s in range(1, S8):
        ys = y + hh * _combine(A8[s], k)
        k[s] = rhs(idx, np.minimum(t + C8[s] * h, t_limit), ys)
    y_new = ys
    scale = options.atol + options.rtol * np.maximum(np.abs(y), np.abs(y_new))
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        err5 = _combine(E8, k) / scale
        err3 = _combine(E83, k) / scale
        e5, e3 = np.sum(err5 * err5, axis=1), np.sum(err3 * err3, axis=1)
        both = e5 + 0.01 * e3
        err = np.where((e5 == 0) & (e3 == 0), 0.0,
                       np.abs(h) * e5 / np.sqrt(both * y.shape[1]))
        ratio = np.abs(err5)
    worst = np.argmax(np.where(np.isfinite(ratio), ratio, np.inf), axis=1)
    return y_new, k[S8 - 1], err, (idx, t, h, y, y_new, k, t_limit), worst


def _dop853_dense(rhs, lazy, need: np.ndarray) -> tuple:
    """dop853's continuous extension (y0, F0…F6; rows of the attempted members, zero where
    ``need`` is false) from 3 more stages of the members that need it."""
    idx, t, h, y, y_new, k, t_limit = lazy
    m = need
    hh = h[m][:, None]
    km = k[:, m]
    for s in range(S8, len(C8)):
        km[s] = rhs(idx[m], np.minimum(t[m] + C8[s] * h[m], t_limit[m]),
                    y[m] + hh * _combine(A8[s], km))
    dy = y_new[m] - y[m]
    parts = [y[m], dy, hh * km[0] - dy, 2 * dy - hh * (km[S8 - 1] + km[0]),
             *(hh * _combine(row, km) for row in D8)]
    out = []
    for part in parts:
        full = np.zeros_like(y)
        full[m] = part
        out.append(full)
    return tuple(out)


def _rk4_step(rhs, idx, t, y, f, h, t_limit):
    hh = h[:, None]
    k1 = f
    k2 = rhs(idx, np.minimum(t + h / 2, t_limit), y + hh / 2 * k1)
    k3 = rhs(idx, np.minimum(t + h / 2, t_limit), y + hh / 2 * k2)
    k4 = rhs(idx, np.minimum(t + h, t_limit), y + hh * k3)
    y_new = y + hh / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y_new, rhs(idx, np.minimum(t + h, t_limit), y_new)
