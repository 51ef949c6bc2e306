"""Transient simulation over a generated Python module (the ``python`` backend).

The integrator state of every batch member is y = [q (n), ω (n), W_in, E_diss]: every
node's angle and speed, the work of the sources and the dissipated energy. In a
configuration (gear state) with active constraint rows G q = r(t),

    q = T q_r + U r,   (Tᵀ M T) q̈_r = Tᵀ (f − M U r̈),   q̈ = T q̈_r + U r̈,

so constraints hold exactly along the solution (Runge–Kutta methods preserve linear
invariants) and are re-imposed, momentum-consistently, at every stop. The constraint forces
λ solve Gᵀ λ = M q̈ − f (least squares); they give the torques of gears, couplings and
prescribed motions and the power of prescribed motions. Mirrors ``ptmc_runtime.c``.
"""

from __future__ import annotations

from types import ModuleType

import numpy as np

from .integrate import Options, integrate
from .results import Results
from .system import PythonSystem, SimulationError, initial_state

__all__ = ["PythonSystem", "SimulationError", "simulate"]


def simulate(module: ModuleType, params: np.ndarray, t_end: float, *, dt_out: float | None,
             options: Options, state: str | None = None, batch: bool = False) -> Results:
    """Run the generated module's equations for every row of ``params``."""
    if not t_end > 0:
        raise SimulationError("t_end must be positive")
    p = np.atleast_2d(np.asarray(params, dtype=float))
    unsupported = [name for name, logic, _ in module.HYBRIDS if logic != "dog"]
    if unsupported or module.SCHEDULE:
        raise SimulationError("simulating " + (f"hybrid element '{unsupported[0]}'"
                                               if unsupported else "schedules")
                              + " is not supported yet")
    state = state or module.STATES[0][0]
    system = PythonSystem(module, p, state)
    y0 = initial_state(system)
    grid = output_grid(t_end, dt_out)
    stops = stop_times(module.breakpoints(p), t_end)
    if options.method == "rk4" and not options.dt:
        raise SimulationError("the rk4 method needs a step: --dt")
    trajectory = integrate(system.rhs, y0, grid, stops, options, on_stop=system.project)
    return _results(system, trajectory, "python", batch, options)


def output_grid(t_end: float, dt_out: float | None) -> np.ndarray:
    """0, dt_out, 2 dt_out, … and t_end (default: 500 intervals)."""
    dt_out = dt_out or t_end / 500
    if not dt_out > 0:
        raise SimulationError("dt_out must be positive")
    count = int(np.floor(t_end / dt_out * (1 + 1e-12)))
    grid = np.arange(count + 1) * dt_out
    if t_end - grid[-1] > 1e-9 * dt_out:
        grid = np.append(grid, t_end)
    return grid


def stop_times(breakpoints: np.ndarray, t_end: float) -> np.ndarray:
    """Per member: its breakpoints strictly inside (0, t_end), then t_end; padded with inf."""
    rows = []
    for row in np.atleast_2d(breakpoints):
        inside = np.unique(row[(row > 0) & (row < t_end * (1 - 1e-12))])
        rows.append(np.append(inside, t_end))
    width = max(len(r) for r in rows)
    return np.array([np.pad(r, (0, width - len(r)), constant_values=np.inf) for r in rows])


def _results(system: PythonSystem, trajectory, backend: str, batch: bool,
             options: Options) -> Results:
    mod, n = system.module, system.n
    y = trajectory.y  # (batch, rows, N)
    B, R, _ = y.shape
    grid = trajectory.grid
    outputs = np.empty((B, R, len(mod.OUTPUTS)))
    kinetic = np.empty((B, R))
    potential = np.empty((B, R))
    for b in range(B):  # one member at a time: its rows share its matrices
        q, w = y[b, :, :n], y[b, :, n:2 * n]
        member = np.array([b])  # broadcasts over the rows
        p = np.broadcast_to(system.p[b], (R, system.p.shape[1]))
        qdd, f, _ = system.accelerations(member, grid, q, w, p)
        lam = np.zeros((R, mod.N_ROWS))
        if system.config.active.size:
            lam[:, system.config.active] = system.constraint_forces(member, q, qdd, f)
        modes = np.broadcast_to(system.modes, (R, mod.N_HYBRID))
        outputs[b] = mod.outputs(grid, q, w, lam, p, modes)
        M = system.config.M[min(b, system.config.M.shape[0] - 1)]
        kinetic[b] = 0.5 * np.einsum("ri,ij,rj->r", w, M, w)
        potential[b] = mod.potential(q, p, modes)[:, 0]
    energies = {"kinetic": kinetic, "potential": potential,
                "dissipated": y[:, :, 2 * n + 1], "input": y[:, :, 2 * n]}
    columns: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    for i, node in enumerate(mod.COORDINATES):
        columns[f"{node}.phi"], units[f"{node}.phi"] = y[:, :, i], "rad"
        columns[f"{node}.w"], units[f"{node}.w"] = y[:, :, n + i], "rad/s"
    for k, name in enumerate(mod.OUTPUTS):
        columns[name], units[name] = outputs[:, :, k], mod.OUTPUT_UNITS[k]
    elements = tuple(o[:-4] for o in mod.OUTPUTS if o.endswith(".tau"))
    probes = tuple(o for o in mod.OUTPUTS if not o.endswith(".tau"))
    if not batch:
        columns = {k: v[0] for k, v in columns.items()}
        energies = {k: v[0] for k, v in energies.items()}
    params = {name: (system.p[:, k] if batch else float(system.p[0, k]))
              for k, name in enumerate(mod.PARAMETERS)}
    meta = {"steps": trajectory.steps if batch else int(trajectory.steps[0]),
            "rejected": trajectory.rejected if batch else int(trajectory.rejected[0]),
            "evaluations": trajectory.evaluations if batch else int(trajectory.evaluations[0]),
            "method": options.method, "rtol": options.rtol, "atol": options.atol}
    return Results(mod.MODEL, backend, trajectory.grid, columns, units, energies, params,
                   tuple(mod.COORDINATES), elements, probes, batch, meta)
