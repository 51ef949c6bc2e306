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

from dataclasses import dataclass
from types import ModuleType

import numpy as np

from .constraints import eliminate
from .integrate import Options, integrate
from .results import Results


class SimulationError(RuntimeError):
    """A simulation could not be set up or run (message names the node or element)."""


@dataclass(frozen=True)
class Configuration:
    """Numeric reduction of one set of active rows, for every batch member."""

    active: np.ndarray     # indices of the active rows
    survivors: np.ndarray  # indices of the reduced coordinates
    kinds: tuple[str, ...]  # kind of each active row
    T: np.ndarray          # (batch, n, n_r)
    U: np.ndarray          # (batch, n, m)
    M: np.ndarray          # (batch, n, n)
    MU: np.ndarray         # (batch, n, m)
    reduce: np.ndarray     # (batch, n_r, n): (TᵀMT)⁻¹ Tᵀ
    lam: np.ndarray        # (batch, m, n): pinv(Gᵀ), λ = lam (M q̈ − f)
    inverse_mass: np.ndarray | None  # (batch, n) when M is diagonal and nothing is active
    prescribed: np.ndarray  # positions (within active) of prescribed rows
    has_angle: np.ndarray   # per active row: r is a known angle


def configure(module: ModuleType, p: np.ndarray, state: str) -> Configuration:
    """Reduce the rows active in ``state`` (rigid and prescribed rows always are)."""
    states = dict(module.STATES)
    if state not in states:
        raise SimulationError(f"no state '{state}' (states: {', '.join(states)})")
    locked = set(states[state])
    active = np.array([k for k, kind in enumerate(module.ROW_KINDS)
                       if kind != "lockable" or k in locked], dtype=int)
    G = module.constraint_matrix(p)[:, active, :]
    elim = eliminate(G, module.ELIMINATION_PRIORITY)
    M = module.mass(p)
    T, U = elim.T, elim.U
    Mr = np.einsum("bji,bjk,bkl->bil", T, M, T)
    _check_mass(module, Mr, elim.survivors, state)
    reduce = np.linalg.solve(Mr, np.swapaxes(T, 1, 2))
    n = M.shape[1]
    lam = np.linalg.pinv(np.swapaxes(G, 1, 2)) if active.size else np.zeros((len(p), 0, n))
    diagonal = not active.size and bool(np.all(M == M * np.eye(n)))
    kinds = tuple(module.ROW_KINDS[k] for k in active)
    return Configuration(
        active, elim.survivors, kinds, T, U, M, np.einsum("bij,bjk->bik", M, U), reduce, lam,
        1.0 / np.diagonal(M, axis1=1, axis2=2) if diagonal else None,
        np.array([k for k, kind in enumerate(kinds) if kind == "prescribed"], dtype=int),
        np.array([module.ROW_HAS_ANGLE[k] for k in active], dtype=bool))


def _check_mass(module, Mr, survivors, state):
    for b in range(Mr.shape[0]):
        eig = np.linalg.eigvalsh(Mr[b]) if Mr.shape[1] else np.array([1.0])
        if eig.min() <= 1e-12 * max(eig.max(), 1e-300):
            names = [module.COORDINATES[i] for i in survivors]
            raise SimulationError(f"in state '{state}' the mass matrix of parameter set {b} is "
                                  f"singular (coordinates {', '.join(names)}): a massless node "
                                  "is not removed by a constraint")


class PythonSystem:
    """The equations of a generated module for a batch of parameter sets."""

    def __init__(self, module: ModuleType, p: np.ndarray, state: str):
        self.module = module
        self.p = p
        self.n = module.N
        self.config = configure(module, p, state)

    def accelerations(self, members, t, q, w):
        """(q̈, f, r', λ-able) for the given members at (t, q, ω)."""
        c, mod = self.config, self.module
        p = self.p[members]
        f = mod.forces(t, q, w, p)
        if c.inverse_mass is not None:
            return f * c.inverse_mass[members], f, None
        motion = mod.constraint_motion(t, p)[:, :, c.active]
        rdd = motion[:, 2]
        g = f - np.einsum("bij,bj->bi", c.MU[members], rdd)
        ar = np.einsum("bij,bj->bi", c.reduce[members], g)
        qdd = np.einsum("bij,bj->bi", c.T[members], ar) + np.einsum("bij,bj->bi",
                                                                     c.U[members], rdd)
        return qdd, f, motion

    def constraint_forces(self, members, q, qdd, f):
        c = self.config
        if not c.active.size:
            return np.zeros((len(members), 0))
        residual = np.einsum("bij,bj->bi", c.M[members], qdd) - f
        return np.einsum("bij,bj->bi", c.lam[members], residual)

    def rhs(self, members, t, y):
        n = self.n
        q, w = y[:, :n], y[:, n:2 * n]
        qdd, f, motion = self.accelerations(members, t, q, w)
        powers = self.module.powers(t, q, w, self.p[members])
        p_in = powers[:, 0]
        if motion is not None and self.config.prescribed.size:
            lam = self.constraint_forces(members, q, qdd, f)
            k = self.config.prescribed
            p_in = p_in + np.sum(lam[:, k] * motion[:, 1, k], axis=1)
        return np.concatenate([w, qdd, p_in[:, None], powers[:, 1:2]], axis=1)

    def project(self, members, t, y):
        """Re-impose the constraints on positions and speeds, momentum-consistently:
        q_r = (TᵀMT)⁻¹TᵀM(q − U r), q = T q_r + U r (likewise for ω with ṙ)."""
        c, n = self.config, self.n
        if not c.active.size:
            return y
        p = self.p[members]
        motion = self.module.constraint_motion(t, p)[:, :, c.active]
        G = self.module.constraint_matrix(p)[:, c.active, :]
        q, w = y[:, :n], y[:, n:2 * n]
        r = np.where(c.has_angle[None, :], motion[:, 0], np.einsum("bij,bj->bi", G, q))
        out = y.copy()
        out[:, :n] = self._project(members, q, r)
        out[:, n:2 * n] = self._project(members, w, motion[:, 1])
        return out

    def _project(self, members, values, target):
        c = self.config
        U = c.U[members]
        base = values - np.einsum("bij,bj->bi", U, target)
        reduced = np.einsum("bij,bjk,bk->bi", c.reduce[members], c.M[members], base)
        return np.einsum("bij,bj->bi", c.T[members], reduced) + np.einsum("bij,bj->bi", U,
                                                                           target)


def initial_state(system: PythonSystem) -> np.ndarray:
    """y at t = 0: the reduced coordinates take their initial conditions (0 where none is
    given); eliminated ones follow from the constraints. A given value that contradicts
    them is an error naming the node."""
    mod, c, n = system.module, system.config, system.n
    batch = len(system.p)
    given = mod.initial(system.p)
    phi0, w0 = given[:, 0], given[:, 1]
    motion = mod.constraint_motion(np.zeros(batch), system.p)[:, :, c.active]
    G = mod.constraint_matrix(system.p)[:, c.active, :]
    prescribed = np.array([kind == "prescribed" for kind in c.kinds], dtype=bool)
    # the angle of a prescribed speed starts at the node's own initial angle
    r = np.where(c.has_angle[None, :], motion[:, 0],
                 np.where(prescribed[None, :], np.einsum("bij,bj->bi", G, phi0), 0.0))
    y = np.zeros((batch, 2 * n + 2))
    for k, (values, mask, target, what) in enumerate((
            (phi0, mod.GIVEN_PHI, r, "angle"), (w0, mod.GIVEN_W, motion[:, 1], "speed"))):
        full = (np.einsum("bij,bj->bi", c.T, values[:, c.survivors])
                + np.einsum("bij,bj->bi", c.U, target))
        _check_consistent(mod, values, full, mask, what)
        y[:, k * n:(k + 1) * n] = full
    return y


def _check_consistent(mod, values, full, mask, what):
    given = np.array(mask, dtype=bool)
    bad = given[None, :] & (np.abs(full - values) > 1e-9 * np.maximum(1.0, np.abs(full)))
    if bad.any():
        b, i = (int(x[0]) for x in np.nonzero(bad))
        raise SimulationError(
            f"the initial {what} of '{mod.COORDINATES[i]}' ({values[b, i]:.6g}) contradicts "
            f"the constraints, which make it {full[b, i]:.6g}")


def simulate(module: ModuleType, params: np.ndarray, t_end: float, *, dt_out: float | None,
             options: Options, state: str | None = None, batch: bool = False) -> Results:
    """Run the generated module's equations for every row of ``params``."""
    if not t_end > 0:
        raise SimulationError("t_end must be positive")
    p = np.atleast_2d(np.asarray(params, dtype=float))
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
    members = np.repeat(np.arange(B), R)
    t = np.tile(trajectory.grid, B)
    flat = y.reshape(B * R, -1)
    q, w = flat[:, :n], flat[:, n:2 * n]
    qdd, f, _ = system.accelerations(members, t, q, w)
    lam_active = system.constraint_forces(members, q, qdd, f)
    lam = np.zeros((B * R, mod.N_ROWS))
    lam[:, system.config.active] = lam_active
    p = system.p[members]
    outputs = mod.outputs(t, q, w, lam, p).reshape(B, R, -1)
    kinetic = 0.5 * np.einsum("bi,bij,bj->b", w, system.config.M[members], w)
    energies = {"kinetic": kinetic.reshape(B, R),
                "potential": mod.potential(q, p)[:, 0].reshape(B, R),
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
