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


def shared(a: np.ndarray) -> np.ndarray:
    """``a[:1]`` when every batch member has the same values (stored once), else ``a``."""
    return a[:1] if a.shape[0] > 1 and np.array_equal(a, np.broadcast_to(a[:1], a.shape)) else a


def take(a: np.ndarray, members) -> np.ndarray:
    """The rows of ``a`` for ``members`` (``a`` itself when stored once for all)."""
    return a if a.shape[0] == 1 or members is None else a[members]


def matvec(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Batched A·x with broadcasting over a shared A of leading size 1."""
    return np.matmul(A, x[..., None])[..., 0]


@dataclass(frozen=True)
class Configuration:
    """Numeric reduction of one set of active rows, for every batch member.

    Arrays have a leading batch axis of the batch size, or of 1 when all members share them
    (the constraint rows and masses rarely depend on swept parameters). With no active row
    and a diagonal M the reduction is the identity and only ``inverse_mass`` is kept.
    """

    active: np.ndarray     # indices of the active rows
    survivors: np.ndarray  # indices of the reduced coordinates
    kinds: tuple[str, ...]  # kind of each active row
    M: np.ndarray          # (·, n, n)
    inverse_mass: np.ndarray | None  # (·, n), when the reduction is the identity
    T: np.ndarray | None   # (·, n, n_r)
    U: np.ndarray | None   # (·, n, m)
    MU: np.ndarray | None  # (·, n, m)
    reduce: np.ndarray | None  # (·, n_r, n): (TᵀMT)⁻¹ Tᵀ
    lam: np.ndarray | None     # (·, m, n): pinv(Gᵀ), λ = lam (M q̈ − f)
    prescribed: np.ndarray  # positions (within active) of prescribed rows
    has_angle: np.ndarray   # per active row: r is a known angle


def mass_matrix(module: ModuleType, p: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """(M, its diagonal when M is diagonal) with the shared-batch convention."""
    entries = shared(module.mass_entries(p))
    n = module.N
    positions = module.MASS_POSITIONS
    M = np.zeros((entries.shape[0], n, n))
    for k, (i, j) in enumerate(positions):
        M[:, i, j] = entries[:, k]
    if all(i == j for i, j in positions):
        diagonal = np.zeros((entries.shape[0], n))
        for k, (i, _) in enumerate(positions):
            diagonal[:, i] = entries[:, k]
        return M, diagonal
    return M, None


def configure(module: ModuleType, p: np.ndarray, state: str) -> Configuration:
    """Reduce the rows active in ``state`` (rigid and prescribed rows always are)."""
    states = dict(module.STATES)
    if state not in states:
        raise SimulationError(f"no state '{state}' (states: {', '.join(states)})")
    locked = set(states[state])
    active = np.array([k for k, kind in enumerate(module.ROW_KINDS)
                       if kind != "lockable" or k in locked], dtype=int)
    kinds = tuple(module.ROW_KINDS[k] for k in active)
    prescribed = np.array([k for k, kind in enumerate(kinds) if kind == "prescribed"], dtype=int)
    has_angle = np.array([module.ROW_HAS_ANGLE[k] for k in active], dtype=bool)
    M, diagonal = mass_matrix(module, p)
    n = module.N
    if not active.size:
        _check_mass(module, M, np.arange(n), state)
        inverse = 1.0 / diagonal if diagonal is not None else None
        reduce = np.linalg.inv(M) if diagonal is None else None
        return Configuration(active, np.arange(n), kinds, M, inverse, None, None, None,
                             reduce, None, prescribed, has_angle)
    G = shared(module.constraint_matrix(p)[:, active, :])
    elim = eliminate(G, module.ELIMINATION_PRIORITY)
    T, U = elim.T, elim.U
    Tt = np.swapaxes(T, 1, 2)
    Mr = Tt @ M @ T
    _check_mass(module, Mr, elim.survivors, state)
    reduce = np.linalg.solve(Mr, np.broadcast_to(Tt, (Mr.shape[0], *Tt.shape[1:])))
    lam = np.linalg.pinv(np.swapaxes(G, 1, 2))
    return Configuration(active, elim.survivors, kinds, M, None, T, U, M @ U, reduce, lam,
                         prescribed, has_angle)


def _check_mass(module, Mr, survivors, state):
    for b in range(Mr.shape[0]):
        eig = np.linalg.eigvalsh(Mr[b]) if Mr.shape[1] else np.array([1.0])
        if eig.min() <= 1e-12 * max(eig.max(), 1e-300):
            names = [module.COORDINATES[i] for i in survivors]
            raise SimulationError(f"in state '{state}' the mass matrix of parameter set {b} is "
                                  f"singular (coordinates {', '.join(names)}): a massless node "
                                  "is not removed by a constraint")


class PythonSystem:
    """The equations of a generated module for a batch of parameter sets.

    ``members`` arguments select batch members (an index array, one per row of q and ω);
    ``None`` means all members in order, which avoids copying per-member arrays.
    """

    def __init__(self, module: ModuleType, p: np.ndarray, state: str):
        self.module = module
        self.p = p
        self.n = module.N
        self.config = configure(module, p, state)
        self._dy: np.ndarray | None = None

    def _params(self, members) -> np.ndarray:
        return self.p if members is None else self.p[members]

    def accelerations(self, members, t, q, w, p=None):
        """(q̈, f, motion of the active rows or None) at (t, q, ω); ``p`` defaults to the
        members' parameters (one row per row of q)."""
        c, mod = self.config, self.module
        p = self._params(members) if p is None else p
        f = mod.forces(t, q, w, p)
        if c.T is None:
            if c.inverse_mass is not None:
                return f * take(c.inverse_mass, members), f, None
            return matvec(take(c.reduce, members), f), f, None
        motion = mod.constraint_motion(t, p)[:, :, c.active]
        rdd = motion[:, 2]
        g = f - matvec(take(c.MU, members), rdd)
        ar = matvec(take(c.reduce, members), g)
        qdd = matvec(take(c.T, members), ar) + matvec(take(c.U, members), rdd)
        return qdd, f, motion

    def constraint_forces(self, members, q, qdd, f):
        c = self.config
        if c.lam is None:
            return np.zeros((len(q), 0))
        return matvec(take(c.lam, members), matvec(take(c.M, members), qdd) - f)

    def rhs(self, members, t, y):
        n = self.n
        if members is not None and len(members) == len(self.p):
            members = None  # everyone, in order: no per-member copies
        q, w = y[:, :n], y[:, n:2 * n]
        qdd, f, motion = self.accelerations(members, t, q, w)
        powers = self.module.powers(t, q, w, self._params(members))
        dy = np.empty_like(y)
        dy[:, :n] = w
        dy[:, n:2 * n] = qdd
        dy[:, 2 * n] = powers[:, 0]
        dy[:, 2 * n + 1] = powers[:, 1]
        if motion is not None and self.config.prescribed.size:
            lam = self.constraint_forces(members, q, qdd, f)
            k = self.config.prescribed
            dy[:, 2 * n] += np.sum(lam[:, k] * motion[:, 1, k], axis=1)
        return dy

    def project(self, members, t, y):
        """Re-impose the constraints on positions and speeds, momentum-consistently:
        q_r = (TᵀMT)⁻¹TᵀM(q − U r), q = T q_r + U r (likewise for ω with ṙ)."""
        c, n = self.config, self.n
        if c.T is None:
            return y
        p = self._params(members)
        motion = self.module.constraint_motion(t, p)[:, :, c.active]
        G = self.module.constraint_matrix(p)[:, c.active, :]
        q, w = y[:, :n], y[:, n:2 * n]
        r = np.where(c.has_angle[None, :], motion[:, 0], matvec(G, q))
        out = y.copy()
        out[:, :n] = self._project(members, q, r)
        out[:, n:2 * n] = self._project(members, w, motion[:, 1])
        return out

    def _project(self, members, values, target):
        c = self.config
        U = take(c.U, members)
        base = values - matvec(U, target)
        reduced = matvec(take(c.reduce, members), matvec(take(c.M, members), base))
        return matvec(take(c.T, members), reduced) + matvec(U, target)


def initial_state(system: PythonSystem) -> np.ndarray:
    """y at t = 0: the reduced coordinates take their initial conditions (0 where none is
    given); eliminated ones follow from the constraints. A given value that contradicts
    them is an error naming the node."""
    mod, c, n = system.module, system.config, system.n
    batch = len(system.p)
    given = mod.initial(system.p)
    phi0, w0 = given[:, 0], given[:, 1]
    y = np.zeros((batch, 2 * n + 2))
    if c.T is None:
        y[:, :n], y[:, n:2 * n] = phi0, w0
        return y
    motion = mod.constraint_motion(np.zeros(batch), system.p)[:, :, c.active]
    G = mod.constraint_matrix(system.p)[:, c.active, :]
    prescribed = np.array([kind == "prescribed" for kind in c.kinds], dtype=bool)
    # the angle of a prescribed speed starts at the node's own initial angle
    r = np.where(c.has_angle[None, :], motion[:, 0],
                 np.where(prescribed[None, :], matvec(G, phi0), 0.0))
    for k, (values, mask, target, what) in enumerate((
            (phi0, mod.GIVEN_PHI, r, "angle"), (w0, mod.GIVEN_W, motion[:, 1], "speed"))):
        full = matvec(c.T, values[:, c.survivors]) + matvec(c.U, target)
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
        outputs[b] = mod.outputs(grid, q, w, lam, p)
        M = system.config.M[min(b, system.config.M.shape[0] - 1)]
        kinetic[b] = 0.5 * np.einsum("ri,ij,rj->r", w, M, w)
        potential[b] = mod.potential(q, p)[:, 0]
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
