"""Transient simulation over a generated Python module (the ``python`` backend).

The integrator state of every batch member is y = [q (n), ω (n), W_in, E_diss]: every
node's angle and speed, the work of the sources and the dissipated energy. In a
configuration (gear state) with active constraint rows G q = r(t),

    q = T q_r + U r,   (Tᵀ M T) q̈_r = Tᵀ (f − M U r̈),   q̈ = T q̈_r + U r̈,

so constraints hold exactly along the solution (Runge–Kutta methods preserve linear
invariants) and are re-imposed, momentum-consistently, at every stop. The constraint forces
λ solve Gᵀ λ = M q̈ − f (least squares); they give the torques of gears, couplings and
prescribed motions and the power of prescribed motions. Mirrors ``runtime/c/ptmc_motion.c``.
"""

from __future__ import annotations

import functools
import math
from types import ModuleType

import numpy as np

from ..core.constants import (
    GRID_END_TOLERANCE,
    ROW_ALL,
    ROW_CONSTRAINT_FORCES,
    ROW_KINETIC,
    ROW_OUTPUTS,
    ROW_POTENTIAL,
    TIME_TOLERANCE,
)
from ..core.errors import IntegrationError, Interrupted, SimulationError, UsageError, option
from . import exponential
from .columns import ALL, Columns, energy_keys, signal_layout
from .hybrid import HybridEvents
from .integrate import DIVERGENCE_BOUND, Options, Trajectory, Watch, integrate
from .monitor import current
from .results import Results
from .system import PythonSystem, initial_state

__all__ = ["PythonSystem", "SimulationError", "simulate"]

DEFAULT_INTERVALS = 500  # output intervals over t_end when dt_out is not given
BYTES_PER_VALUE = 8  # a double
# The largest results a run may produce (grid rows × columns × members × 8 bytes). A run
# holds them about twice (the integrator's states, the Results), and a CSV of them takes
# about 2.5 times as many bytes: beyond this a run is a usage error before it starts.
MAX_OUTPUT_BYTES = 2 * 1024**3


def is_hybrid(module: ModuleType) -> bool:
    """Whether a run needs events: hybrid elements other than dogs held by the gear state,
    synchronising dogs, or schedules."""
    return bool(module.SCHEDULE) or any(module.AUTOMATIC)


def simulate(module: ModuleType, params: np.ndarray, t_end: float, *, dt_out: float | None,
             options: Options, state: str | None = None, batch: bool = False) -> Results:
    """Run the generated module's equations for every row of ``params`` (see
    :func:`_simulate`). numpy's floating-point warnings are off: the integrator checks the
    state and the equations for non-finite values itself and says where they arise."""
    with np.errstate(all="ignore"):
        return _simulate(module, params, t_end, dt_out=dt_out, options=options, state=state,
                         batch=batch)


def _simulate(module: ModuleType, params: np.ndarray, t_end: float, *, dt_out: float | None,
              options: Options, state: str | None = None, batch: bool = False) -> Results:
    """Run the generated module's equations for every row of ``params``.

    Models without events run as one vectorised batch. Hybrid models run one member at a
    time, each with its own events; a single run then has two rows at every event time
    (before and after) besides the output grid, a batch only the grid rows.
    """
    if not t_end > 0:
        raise SimulationError("t_end must be positive")
    p = np.atleast_2d(np.asarray(params, dtype=float))
    state = state or module.STATES[0][0]
    check_output(module, t_end, dt_out, len(p))
    grid = output_grid(t_end, dt_out)
    if options.method == "rk4" and not options.dt:
        raise SimulationError(f"the rk4 method needs a step: {option('dt')}")
    if options.method == "exponential":
        return simulate_exponential(module, p, t_end, grid, options, state, batch, "python")
    if not is_hybrid(module):
        system = PythonSystem(module, p, state)
        y0 = initial_state(system)
        stops = stop_times(module.breakpoints(p), t_end)
        try:
            trajectory = integrate(system.rhs, y0, grid, stops, options,
                                   on_stop=system.project, watch=watch(module))
        except SimulationError as err:
            if not batch and hasattr(err, "trajectory"):  # keep the rows reached
                reached = int(err.filled[0])
                rows = _member_rows(system, 0, grid[:reached], err.trajectory.y[0][:reached],
                                    None, options.columns.parts)
                err.results = _assemble(module, p, grid, [rows], err.trajectory, "python",
                                        False, options)
            raise
        rows = [_member_rows(system, b, grid, trajectory.y[b], None, options.columns.parts)
                for b in range(len(p))]
        return _assemble(module, system.p, grid, rows, trajectory, "python", batch, options)
    monitor = current()
    runs = []
    for b in range(len(p)):
        if monitor is not None:
            monitor.start_member(b)
        runs.append(_hybrid_member(module, p[b:b + 1], state, grid, t_end, options, batch))
    rows = [run[0] for run in runs]
    stats = Trajectory(grid, None, *(np.array([getattr(r[1], k)[0] for r in runs])
                                      for k in ("steps", "rejected", "evaluations")))
    result = _assemble(module, p, grid, rows, stats, "python", batch, options)
    if batch:
        result.metadata["events"] = [run[2] for run in runs]
    else:
        result.events = runs[0][2]
    return result


def _hybrid_member(module: ModuleType, p: np.ndarray, state: str, grid: np.ndarray,
                   t_end: float, options: Options, grid_only: bool = False):
    """One member with events: (rows, trajectory, event log); the rows of the grid alone
    when ``grid_only`` (a batch)."""
    system = PythonSystem(module, p, state)
    events = HybridEvents(system, module.schedule_times(p)[0])
    y0 = initial_state(system)[0]
    y0 = events.settle(0.0, y0, log=False)
    y0 = system.project(None, np.zeros(1), y0[None])[0]
    start = []  # the event rows of scheduled actions at 0, which act on the start
    if np.any(np.abs(events.schedule_times) <= TIME_TOLERANCE):
        before, modes = y0, events.modes.copy()
        y0, changed = events.at_stop(0.0, y0)
        start = [(0.0, before, modes, y0, events.modes.copy())] if changed else []
    stops = stop_times(np.concatenate([module.breakpoints(p), module.schedule_times(p)],
                                      axis=1), t_end)
    try:
        trajectory = integrate(events.rhs, y0[None], grid, stops, options, events=events,
                               watch=watch(module))
    except SimulationError as err:
        if not grid_only and hasattr(err, "trajectory"):  # keep the rows reached
            reached = int(err.filled[0])
            partial = err.trajectory
            rows = _merged_rows(system, grid[:reached], partial.y[0][:reached],
                                partial.modes[:reached], start + partial.event_rows,
                                options.columns.parts)
            err.results = _assemble(module, p, grid, [rows], partial, "python", False,
                                    options)
            err.results.events = list(events.log)
        raise
    if grid_only:
        return (_member_rows(system, 0, grid, trajectory.y[0], trajectory.modes,
                             options.columns.parts), trajectory, list(events.log))
    rows = _merged_rows(system, grid, trajectory.y[0], trajectory.modes,
                        start + trajectory.event_rows, options.columns.parts)
    return rows, trajectory, list(events.log)


def simulate_exponential(module: ModuleType, p: np.ndarray, t_end: float, grid: np.ndarray,
                         options: Options, state: str, batch: bool, backend: str,
                         member_rows=None) -> Results:
    """Every member with exact steps (:mod:`runtime.exponential`). ``member_rows(system, b,
    lin, plan, matrices, x0, grid, columns)`` runs one member's steps and makes its rows,
    raising the IntegrationError of :func:`check_rows` for a row past the divergence bound
    (default: in numpy, :func:`exponential_rows`; the C backend passes the engine's)."""
    exponential.require_lti(module)
    system = PythonSystem(module, p, state)
    y0 = initial_state(system)
    stops = stop_times(module.breakpoints(p), t_end)
    n_x = 2 * module.N + module.N_STATES
    rows, counts = [], []
    monitor = current()
    for b in range(len(p)):
        if monitor is not None:
            monitor.start_member(b)
        lin = exponential.linear_system(system, b)
        plan = exponential.plan(module, system.p[b:b + 1], system.mode_matrix(1), lin, grid,
                                stops[b], options.rtol)
        matrices = [exponential.step_matrices(lin, L) for L in plan.lengths]
        try:
            member = (member_rows or exponential_rows)(system, b, lin, plan, matrices,
                                                       y0[b, :n_x], grid, options.columns)
        except Interrupted as err:  # Ctrl-C in the C loop: the rows reached
            if not batch and hasattr(err, "rows"):
                reached = len(err.rows["time"])
                stats = Trajectory(grid, None, *(np.array([v]) for v in (len(plan.kind), 0, 0)))
                err.results = _assemble(module, system.p, grid[:reached], [err.rows], stats,
                                        backend, False, options)
            raise
        rows.append(member)
        counts.append((len(plan.kind), plan.halvings, plan.samples))
    steps, halvings, samples = (np.array(c) for c in zip(*counts, strict=True))
    trajectory = Trajectory(grid, None, steps, halvings, samples)
    return _assemble(module, system.p, grid, rows, trajectory, backend, batch, options)


def exponential_rows(system: PythonSystem, b: int, lin, plan, matrices, x0: np.ndarray,
                     grid: np.ndarray, columns: Columns = ALL) -> dict:
    """Member b's rows by the numpy step loop (the row parts of ``columns``); the dissipated
    energy from the balance (when the parts hold the kinetic and the potential energy)."""
    parts = columns.parts
    states = exponential.steps_numpy(matrices, plan, lin, x0, len(grid))
    n_x, e = len(x0), system.energy
    y = np.zeros((len(grid), system.size))
    y[:, :n_x], y[:, e] = states[:, :-1], states[:, -1]
    check_rows(system.module, grid, y, b if len(system.p) > 1 else None)
    member = _member_rows(system, b, grid, y, None, parts)
    if parts & ROW_KINETIC and parts & ROW_POTENTIAL:
        energies = member["energies"]
        total = energies["kinetic"] + energies["potential"]
        energies["dissipated"] = y[:, e + 1] = energies["input"] + total[0] - total
    return member


def check_rows(module: ModuleType, grid: np.ndarray, y: np.ndarray, member) -> None:
    """An angle or speed past DIVERGENCE_BOUND, or non-finite, in a row of states ``y``: an
    IntegrationError (exact steps have no stability limit: the model's own motion grows)."""
    n = 2 * module.N
    states = y[:, :n]
    if not states.size or (np.max(states) <= DIVERGENCE_BOUND
                           and np.min(states) >= -DIVERGENCE_BOUND):  # (False for a NaN)
        return
    bad = ~np.isfinite(y[:, :n]) | (np.abs(y[:, :n]) > DIVERGENCE_BOUND)
    r, i = (int(v[0]) for v in np.nonzero(bad))
    label = state_labels(module)[i]
    which = f" (parameter set {member})" if member is not None else ""
    raise IntegrationError(f"the solution diverges: {label} reached {y[r, i]:.3g} at t = "
                           f"{grid[r]:.9g} s (beyond {DIVERGENCE_BOUND:g}){which}",
                           "diverged" if np.isfinite(y[r, i]) else "not finite",
                           time=float(grid[r]), component=label)


def _merged_rows(system: PythonSystem, grid: np.ndarray, y: np.ndarray, modes: np.ndarray,
                 event_rows: list, parts: int = ROW_ALL) -> dict:
    """One member's rows: the grid's and two at every event (before, after), in order of
    time; a grid row at an event time gives way to the event's two rows."""
    keep = np.ones(len(grid), dtype=bool)
    for row in event_rows:
        te = row[0]
        keep &= ~(np.abs(grid - te) <= TIME_TOLERANCE * max(1.0, abs(te)))
    count = int(keep.sum()) + 2 * len(event_rows)
    if not count:
        empty = np.zeros((0, system.size))
        return _member_rows(system, 0, np.zeros(0), empty, np.zeros((0, len(system.modes))),
                            parts)
    times = np.concatenate([grid[keep], [t for row in event_rows for t in (row[0], row[0])]])
    extra = [v for row in event_rows for v in (row[1], row[3])]
    states = np.concatenate([y[keep], np.reshape(extra, (-1, y.shape[1]))])
    extra = [m for row in event_rows for m in (row[2], row[4])]
    mode_rows = np.concatenate([modes[keep], np.reshape(extra, (-1, modes.shape[1]))])
    order = np.concatenate([np.full(int(keep.sum()), 2), np.tile([0, 1], len(event_rows))])
    rank = np.lexsort((order, times))
    return _member_rows(system, 0, times[rank], states[rank], mode_rows[rank], parts)


def state_labels(module: ModuleType) -> tuple[str, ...]:
    """The names of the integrator's state components in messages: NODE.phi, NODE.w,
    ELEMENT.STATE, energy.input, energy.dissipated, energy.dissipated.ELEMENT (as the C
    runtime's ptmc_component_label)."""
    coords = module.COORDINATES
    masses = frozenset(getattr(module, "TRANSLATIONAL", ()))  # x [m], v [m/s]
    return (tuple(f"{c}.x" if c in masses else f"{c}.phi" for c in coords)
            + tuple(f"{c}.v" if c in masses else f"{c}.w" for c in coords)
            + tuple(column for column, _ in module.ELEMENT_STATES)
            + ("energy.input", "energy.dissipated")
            + tuple(f"energy.dissipated.{name}" for name in module.HYBRIDS))


def watch(module: ModuleType) -> Watch:
    """Angles and speeds bounded by DIVERGENCE_BOUND; energies only checked for finiteness."""
    labels = state_labels(module)
    bound = np.full(len(labels), np.inf)
    bound[:2 * module.N] = DIVERGENCE_BOUND
    return Watch(labels, bound)


def _member_rows(system: PythonSystem, b: int, times: np.ndarray, y: np.ndarray,
                 modes: np.ndarray | None, parts: int = ROW_ALL) -> dict:
    """Outputs and energies of one member's rows, each row in its own modes; of the outputs
    and the kinetic and potential energy only the row ``parts`` (``ROW_*``; the others are
    left unset, as in C)."""
    mod = system.module
    R = len(times)
    outputs = np.empty((R, len(mod.OUTPUTS)))
    kinetic = np.empty(R)
    potential = np.empty(R)
    if modes is None or not R or not np.shape(modes)[1]:
        groups = [(system.modes if modes is None or not R else np.asarray(modes)[0],
                   np.arange(R))]
    else:
        # the rows of each set of modes, the sets in order of first appearance
        keys, first, inverse = np.unique(np.asarray(modes).reshape(R, -1), axis=0,
                                          return_index=True, return_inverse=True)
        inverse = inverse.reshape(-1)
        groups = [(keys[u], np.flatnonzero(inverse == u)) for u in np.argsort(first)]
    saved = system.modes.copy()
    member = np.array([b])  # broadcasts over the rows
    for group_modes, idx in groups if R and parts & ROW_ALL else ():
        system.set_modes(group_modes)
        q, w, z = system.split(y[idx])
        p = np.broadcast_to(system.p[b], (len(idx), system.p.shape[1]))
        mm = np.broadcast_to(system.modes, (len(idx), mod.N_HYBRID))
        if parts & ROW_OUTPUTS:
            lam = np.zeros((len(idx), mod.N_ROWS))
            if parts & ROW_CONSTRAINT_FORCES and system.config.active.size:
                # λ from the accelerations (rows set by the modes), for outputs that hold it
                qdd, f, _, c = system.accelerations(member, times[idx], q, w, z, p)
                lam[:, c.active] = system.constraint_forces(member, q, qdd, f, c)
            outputs[idx] = mod.outputs(times[idx], q, w, z, lam, p, mm)
        if parts & ROW_KINETIC:
            M = system.config.M[min(b, system.config.M.shape[0] - 1)]
            kinetic[idx] = 0.5 * np.sum((w @ M) * w, axis=1)
        if parts & ROW_POTENTIAL:
            potential[idx] = mod.potential(q, z, p, mm)[:, 0]
    system.set_modes(saved)
    e = system.energy
    energies = {"kinetic": kinetic, "potential": potential, "dissipated": y[:, e + 1],
                "input": y[:, e]}
    for k, name in enumerate(mod.HYBRIDS):
        energies[f"dissipated.{name}"] = y[:, e + 2 + k]
    return {"time": np.asarray(times), "y": y, "outputs": outputs, "energies": energies}


def output_columns(module: ModuleType) -> int:
    """Values per result row: time, q and ω of every node, the element states, the outputs,
    the energies (kinetic, potential, dissipated, input and one per hybrid element)."""
    return (1 + 2 * module.N + module.N_STATES + len(module.OUTPUTS) + 4
            + module.N_HYBRID)


def check_output(module: ModuleType, t_end: float, dt_out: float | None,
                 members: int = 1) -> None:
    """Before any integration: a :class:`UsageError` when the model has no nodes, or when
    the results of ``members`` runs on the output grid would exceed
    :data:`MAX_OUTPUT_BYTES` (rows × columns × members × 8 bytes)."""
    if module.N == 0:
        raise UsageError("the model has no nodes to simulate")
    _check_size(t_end, _interval(t_end, dt_out), output_columns(module), members)


def output_grid(t_end: float, dt_out: float | None, columns: int = 1,
                members: int = 1) -> np.ndarray:
    """0, dt_out, 2 dt_out, … and t_end (default: 500 intervals); a :class:`UsageError`
    when ``members`` results of ``columns`` values per row would be too large (see
    :func:`check_output`)."""
    dt_out = _interval(t_end, dt_out)
    _check_size(t_end, dt_out, columns, members)
    count = int(np.floor(t_end / dt_out * (1 + TIME_TOLERANCE)))
    grid = np.arange(count + 1) * dt_out
    if t_end - grid[-1] > GRID_END_TOLERANCE * dt_out:
        grid = np.append(grid, t_end)
    return grid


def _interval(t_end: float, dt_out: float | None) -> float:
    """The output interval [s]: ``dt_out``, or t_end/500 when it is None or 0."""
    dt_out = dt_out or t_end / DEFAULT_INTERVALS
    if not dt_out > 0:
        raise SimulationError("dt_out must be positive")
    return dt_out


def _check_size(t_end: float, dt_out: float, columns: int, members: int) -> None:
    if not math.isfinite(t_end):
        raise UsageError(f"t_end must be finite, not {t_end}")
    rows = (math.floor(t_end / dt_out * (1 + TIME_TOLERANCE)) + 2 if t_end / dt_out < 1e300
            else math.inf)
    size = rows * columns * members * BYTES_PER_VALUE
    if size > MAX_OUTPUT_BYTES:
        runs = f" × {members} runs" if members > 1 else ""
        count = "more than 1e+300" if math.isinf(rows) else f"{rows:.3g}"
        amount = "unbounded" if math.isinf(size) else format_bytes(size)
        raise UsageError(
            f"the output would have {count} rows × {columns} columns{runs} "
            f"({amount}, more than the limit of {format_bytes(MAX_OUTPUT_BYTES)}); "
            f"use a larger output interval {option('dt_out')} or a shorter {option('t_end')}")


def format_bytes(size: float) -> str:
    """``size`` [bytes] with a binary prefix: ``512 B``, ``2 GiB``, ``7.28 TiB``."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if size < 1024 or unit == "PiB":
            return f"{size:.3g} {unit}"
        size /= 1024
    raise AssertionError("unreachable")


def stop_times(breakpoints: np.ndarray, t_end: float) -> np.ndarray:
    """Per member: its breakpoints strictly inside (0, t_end), then t_end; padded with inf."""
    breakpoints = np.atleast_2d(breakpoints)
    if not breakpoints.size or not np.any((breakpoints > 0)
                                          & (breakpoints < t_end * (1 - TIME_TOLERANCE))):
        return np.full((len(breakpoints), 1), float(t_end))  # (most runs: none inside)
    rows = []
    for row in breakpoints:
        inside = np.unique(row[(row > 0) & (row < t_end * (1 - TIME_TOLERANCE))])
        rows.append(np.append(inside, t_end))
    width = max(len(r) for r in rows)
    return np.array([np.pad(r, (0, width - len(r)), constant_values=np.inf) for r in rows])


def _assemble(module: ModuleType, p: np.ndarray, grid: np.ndarray, rows: list[dict],
              trajectory, backend: str, batch: bool, options: Options) -> Results:
    """Results from the rows of every member (grid rows only for a batch), with the columns
    ``options.columns`` asks for."""
    mod = module
    layout, energy_names, elements, probes = _layout(module, options.columns)
    if batch:
        keep = [np.isin(r["time"], grid) & _first_of_duplicates(r["time"]) for r in rows]
        rows = [{k: (v[m] if k != "energies" else {e: x[m] for e, x in v.items()})
                 for k, v in r.items()} for r, m in zip(rows, keep, strict=True)]
    time = rows[0]["time"]

    def stack(part: str, k) -> np.ndarray:  # column k of a part of every member's rows
        if not batch:
            return rows[0][part][k] if part == "energies" else rows[0][part][:, k]
        return np.stack([r[part][k] if part == "energies" else r[part][:, k] for r in rows])

    columns = {name: stack(part, k) for name, part, k, _ in layout}
    units = {name: unit for name, _, _, unit in layout}
    energies = {e: stack("energies", e) for e in energy_names}
    params = {name: (p[:, k] if batch else float(p[0, k]))
              for k, name in enumerate(mod.PARAMETERS)}
    pick = (lambda a: np.asarray(a)) if batch else (lambda a: int(np.asarray(a)[0]))
    meta = {"steps": pick(trajectory.steps), "rejected": pick(trajectory.rejected),
            "evaluations": pick(trajectory.evaluations),
            "method": options.method}
    if options.method == "rk4":  # the step taken (shortened only to end at stops, events)
        meta["dt"] = options.dt
    else:
        meta.update(rtol=options.rtol, atol=options.atol)
    return Results(mod.MODEL, backend, time, columns, units, energies, params,
                   tuple(mod.COORDINATES), elements, probes, batch, meta)


@functools.lru_cache(maxsize=64)  # (per module and choice of columns; both immutable)
def _layout(module: ModuleType, chosen: Columns) -> tuple[tuple, tuple, tuple, tuple]:
    """The results' columns in order, (name, part of the rows, index, unit) for those
    ``chosen``; the energies kept; the elements with a torque; the probes."""
    wants = chosen.wants
    return (tuple(c for c in signal_layout(module) if wants(c[0])),
            tuple(e for e in energy_keys(module) if wants(f"energy.{e}")),
            tuple(o[:-4] for o in module.OUTPUTS if o.endswith(".tau")),
            tuple(o for o in module.OUTPUTS if not o.endswith(".tau")))


def _first_of_duplicates(times: np.ndarray) -> np.ndarray:
    keep = np.ones(len(times), dtype=bool)
    keep[1:] = times[1:] != times[:-1]
    return keep
