"""The integrator of :mod:`ptmc.runtime.integrate` for a single member with events.

Models with events run one member at a time. The batch loop spends most of its time on
numpy's bookkeeping for one row (index arrays, masks, fancy assignment), so this loop takes
the same steps with the time and step size as floats and the state as a 1-D array: the same
DOPRI5/RK4 arithmetic on the same operands in the same order (the stage sums by the same dot
product), the same step-size control, stops, event location on the continuous extension,
output rows and checks, and the same :class:`~ptmc.core.errors.SimulationError`s with the
rows reached. ``runtime/c/ptmc_integrate.c`` is the same algorithm in C.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ..core.constants import (
    SLIVER,
    STEP_FACTOR_MAX,
    STEP_FACTOR_MIN,
    STEP_SAFETY,
    STEP_UNDERFLOW,
    TIME_TOLERANCE,
)
from .integrate import (
    A,
    C,
    D,
    E,
    _Checks,
    _crossed,
    _fill_hermite,
    _fill_interp,
    _initial_step,
    _interpolant,
    _locate,
    _Progress,
    _restart_values,
    _rk4_step,
)
from .monitor import current


def _fifth_root_inverse(x: np.ndarray) -> np.ndarray:
    """x^(-1/5) by numpy on an array, as the batch loop's step-size factor."""
    return x ** -0.2


# the tableau as the dot products of the batch loop's stage sums take it, times as floats
_A_ROWS = [None] + [A[s].reshape(1, s) for s in range(1, 7)]
_E_ROW, _D_ROW = E.reshape(1, 7), D.reshape(1, 7)
_C = [float(c) for c in C]

RhsOne = Callable[[float, np.ndarray], np.ndarray]  # (t, y) → y' for the only member


def integrate_one(rhs: RhsOne, y0: np.ndarray, grid: np.ndarray, stops: np.ndarray,
                  options, events, watch, state: _Progress):
    """As :func:`ptmc.runtime.integrate._integrate` for one member (``y0`` of shape (1, N),
    ``stops`` (1, S)) with ``events``; ``rhs(t, y)`` on floats and 1-D arrays. The counters
    and rows reached are kept in ``state`` also when an error stops the run."""
    counters = [0, 0, 0, 0]  # next grid row, steps, rejected, evaluations
    rows = _DenseRows(state.out, grid)
    try:
        return _run(rhs, y0, grid, stops, options, events, watch, state, counters, rows)
    finally:
        rows.flush()
        state.g[0], state.steps[0], state.rejected[0], state.evaluations[0] = counters


class _DenseRows:
    """Output rows from the steps' continuous extensions, evaluated for many steps at once
    (the same elementwise arithmetic as one step at a time)."""

    BATCH = 256  # steps kept before their rows are evaluated

    def __init__(self, out: np.ndarray, grid: np.ndarray):
        self.out, self.grid = out, grid
        self.pending: list[tuple] = []  # (first row, end row, t0, h, dense)

    def add(self, first: int, end: int, t0: float, h: float, dense) -> None:
        self.pending.append((first, end, t0, h, dense))
        if len(self.pending) >= self.BATCH:
            self.flush()

    def flush(self) -> None:
        pending, self.pending = self.pending, []
        if not pending:
            return
        counts = np.array([end - first for first, end, *_ in pending])
        step = np.repeat(np.arange(len(pending)), counts)
        index = np.concatenate([np.arange(first, end) for first, end, *_ in pending])
        t0 = np.array([p[2] for p in pending])[step]
        h = np.array([p[3] for p in pending])[step]
        r1, r2, r3, r4, r5 = (np.stack([p[4][i] for p in pending])[step] for i in range(5))
        theta = ((self.grid[index] - t0) / h)[:, None]
        self.out[0, index] = r1 + theta * (r2 + (1 - theta) * (r3 + theta * (
            r4 + (1 - theta) * r5)))


def _run(rhs, y0, grid, stops, options, events, watch, state, counters, dense_rows):
    out, row_modes, event_rows = state.out, state.row_modes, state.event_rows
    size = y0.shape[1]
    rows = len(grid)
    stop_row = [float(s) for s in stops[0] if math.isfinite(s)]
    t_end = max(stop_row, default=float(grid[0]))
    members = np.arange(1)
    check = _Checks(watch, 1)
    bound = watch.bound
    t = float(grid[0])
    y = y0[0].astype(float).copy()

    # |y| times this is above 1 (or NaN) for every component out of bounds or not finite
    # (a little more than 1/bound, 0 where unbounded: inf·0 is NaN); then the batch test
    inverse_bound = np.where(np.isfinite(bound), (1 + 1e-9) / bound, 0.0)

    def check_state(t, y):
        if not float(np.max(np.abs(y) * inverse_bound)) <= 1.0:
            check.state(members, np.array([t]), y[None])

    def check_rates(t, f):
        if not np.isfinite(f).all():
            check.rates(members, np.array([t]), f[None])

    def fill_at(t, y):
        g = counters[0]
        while g < rows and abs(grid[g] - t) <= TIME_TOLERANCE * max(1.0, abs(t)):
            out[0, g] = y
            g += 1
        counters[0] = g

    def fill_dense(t0, h, t1, dense):
        """The rows of grid times strictly before t1 - tolerance, from the continuous
        extension (evaluated later, many steps at once)."""
        g = counters[0]
        limit = t1 - TIME_TOLERANCE * max(1.0, abs(t1))
        if g >= rows or not grid[g] < limit:
            return
        end = int(np.searchsorted(grid, limit, side="left"))
        dense_rows.add(g, end, t0, h, dense)
        counters[0] = end

    def rhs2(_members, ts, ys):  # the batch signature, for the shared helpers
        return rhs(float(ts[0]), ys[0])[None]

    check_state(t, y)
    f = rhs(t, y)
    counters[3] += 1
    check_rates(t, f)
    fill_at(t, y)
    stop_k = 0
    rk4 = options.method == "rk4"
    if rk4:
        if not options.dt or options.dt <= 0:
            raise ValueError("rk4 needs a positive step dt")
        h = float(options.dt)
    else:
        h = float(_initial_step(rhs2, members, np.array([t]), y[None], f[None],
                                np.array([stop_row[0] - t]), options)[0])
        counters[3] += 1
    just_rejected = False
    scale_t = max(abs(t_end), 1.0)
    row_modes[: counters[0]] = events.modes
    g_prev = _restart_values(events, t, y)
    atol, rtol = options.atol, options.rtol
    k = np.empty((7, size))
    stages = [k[:s] for s in range(7)]
    ratio = None  # error / scale of the last attempt: its largest names the limiting one

    def limiting():
        if ratio is not None:
            size = np.abs(ratio)
            check.limiting[0] = int(np.argmax(np.where(np.isfinite(size), size, np.inf)))

    monitor = current()
    while True:
        state.time = t
        if monitor is not None:
            monitor.time = t
            if monitor.stopping:
                raise KeyboardInterrupt
        if counters[1] + counters[2] > options.max_steps:
            limiting()
            check.too_many(0, np.array([t]), np.array([h]), options.max_steps, t_end)
        t_stop = stop_row[stop_k]
        h_i = min(h, t_stop - t)
        hits = (t_stop - t) - h_i <= SLIVER * h_i
        if hits:
            h_i = t_stop - t
        if not h_i > STEP_UNDERFLOW * scale_t:
            limiting()
            check.underflow(0, np.array([t]), h_i)
        t_limit = float(np.nextafter(t_stop, -np.inf)) if hits else math.inf
        if rk4:
            y_new, f_new = _rk4_step(rhs2, members, np.array([t]), y[None], f[None],
                                     np.array([h_i]), np.array([t_limit]))
            y_new, f_new = y_new[0], f_new[0]
            counters[3] += 4
            accept, dense = True, None
        else:
            k[0] = f
            for s in range(1, 7):
                ys = y + h_i * np.dot(_A_ROWS[s], stages[s]).reshape(size)
                k[s] = rhs(min(t + _C[s] * h_i, t_limit), ys)
            y_new = ys  # the last stage is at the step's end (FSAL)
            err_vec = h_i * np.dot(_E_ROW, k).reshape(size)
            scale = atol + rtol * np.maximum(np.abs(y), np.abs(y_new))
            scaled = ratio = err_vec / scale
            # the batch loop's sqrt(mean(x**2)): the same pairwise sum, divided by the count
            err = math.sqrt(float(np.add.reduce(scaled * scaled)) / size)
            counters[3] += 6
            finite = math.isfinite(err)
            check.nonfinite_step[0] = not finite
            accept = finite and err <= 1.0
            if finite:
                # numpy's power on an array, as the batch loop (its SIMD pow may differ
                # from the float one in the last bit)
                base = np.array([err if err > 0 else 1e-10])
                fac = STEP_SAFETY * float(_fifth_root_inverse(base)[0])
                fac = min(max(fac, STEP_FACTOR_MIN), STEP_FACTOR_MAX)
                if accept and just_rejected:
                    fac = min(fac, 1.0)
            else:
                fac = STEP_FACTOR_MIN
            h = h_i * fac
            just_rejected = not accept
            f_new = k[6].copy()
            if accept:
                ydiff = y_new - y
                bspl = h_i * k[0] - ydiff
                dense = (y, ydiff, bspl, ydiff - h_i * k[6] - bspl,
                         h_i * np.dot(D.reshape(1, 7), k).reshape(size))
        if not accept:
            counters[2] += 1
            continue
        t_new = t_stop if hits else t + h_i
        check_state(t_new, y_new)
        check_rates(t_new, f_new)
        t_end_step = min(t_new, t_limit)
        g1 = events.values(t_end_step, y_new)
        if any((a >= 0 and b < 0) or (a > 0 and b <= 0)  # _crossed, on floats
               for a, b in zip(g_prev.tolist(), g1.tolist(), strict=True)):
            crossed = _crossed(g_prev, g1)
            interp = _interpolant(t, h_i, y, f, y_new, f_new,
                                  None if dense is None else [d[None] for d in dense])
            t_ev = min(_locate(events, interp, j, t, t_end_step, g_prev[j])
                       for j in np.flatnonzero(crossed))
            y_ev = interp(t_ev)
            first = counters[0]
            if dense is not None:
                fill_dense(t, h_i, t_ev, dense)
            else:
                g = state.g
                g[0] = counters[0]
                _fill_interp(out, grid, g, t_ev, interp)
                counters[0] = int(g[0])
            row_modes[first: counters[0]] = events.modes
            before = events.modes.copy()
            y_after = events.handle(t_ev, y_ev)
            event_rows.append((t_ev, y_ev, before, y_after, events.modes.copy()))
            t, y = t_ev, y_after
            f = rhs(t_ev, y_after)
            counters[3] += 1
            counters[1] += 1
            first = counters[0]
            fill_at(t, y)
            row_modes[first: counters[0]] = events.modes
            g_prev = _restart_values(events, t_ev, y_after)
            continue
        g_prev = g1
        first = counters[0]
        if dense is not None:
            fill_dense(t, h_i, t_new, dense)
        else:
            g = state.g
            g[0] = counters[0]
            _fill_hermite(out, grid, g, members, np.array([t]), np.array([h_i]),
                          np.array([t_new]), y[None], f[None], y_new[None], f_new[None])
            counters[0] = int(g[0])
        t, y, f = t_new, y_new, f_new
        counters[1] += 1
        finished = False
        if hits:
            finished = stop_k + 1 >= len(stop_row)
            if not finished:
                row_modes[first: counters[0]] = events.modes
                first = counters[0]
                before = events.modes.copy()
                y_after, changed = events.at_stop(t, y)
                if changed:
                    event_rows.append((t, y.copy(), before, y_after, events.modes.copy()))
                y = y_after
                g_prev = _restart_values(events, t, y)
                f = rhs(t, y)
                counters[3] += 1
                check_rates(t, f)
                stop_k += 1
        fill_at(t, y)
        row_modes[first: counters[0]] = events.modes
        if finished:
            return state.trajectory()
