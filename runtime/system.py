"""The equations of a generated module, reduced for one configuration, for a batch.

The integrator state of every batch member is y = [q (n), ω (n), z (n_z), W_in, E_diss,
E_k…]: every node's angle and speed, the element states, the work of the sources, the
dissipated energy and the energy dissipated by each hybrid element. In a configuration with
active constraint rows G q = r(t),

    q = T q_r + U r,   (Tᵀ M T) q̈_r = Tᵀ (f − M U r̈ₑ),   q̈ = T q̈_r + U r̈ₑ,   r̈ₑ = r̈ − Ġ ω,

so constraints hold exactly along the solution (Runge–Kutta methods preserve linear
invariants) and are re-imposed, momentum-consistently, at every stop and event. The
constraint forces λ solve Gᵀ λ = M q̈ − f (least squares); they give the torques of gears,
couplings, stuck clutches and prescribed motions, and the power of prescribed motions.
A configuration is the set of active rows: rigid and prescribed rows always, lockable rows
while their element is in a mode that locks them (the generated MODE_LOCKS). Rows whose
coefficients vary in time (a gear ratio n(t)) hold at the velocity level (Ġ ≠ 0): their
angles are integrated, not constrained, and a configuration with one is reduced again at
every evaluation.

A row with a reaction defect D (a lossy gear: its reaction on the driven side is scaled by
the efficiency) reacts with (G + D)ᵀλ. The ideal solution (q̈₀, λ₀) is corrected, per
evaluation, by the small linear system of those rows: with u = T(TᵀMT)⁻¹TᵀDᵀ (the
accelerations per unit λ of their defect forces) and μ = pinv(Gᵀ)(M u − Dᵀ),
(I − μ) λ_L = λ₀_L, q̈ = q̈₀ + u λ_L, and f gains Dᵀλ_L, so λ = pinv(Gᵀ)(M q̈ − f) holds
for every row. The defect forces' power −λ·Dω is booked as the element's dissipation.
Mirrors the C runtime (``runtime/c/``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import ModuleType

import numpy as np

from ..core.constants import CONSISTENCY_TOLERANCE
from ..core.errors import ConstraintError, SimulationError
from ..core.numerics import mass_pivots
from .constraints import eliminate, tie_up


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
    varies: bool = False    # some active row's coefficients vary in time: reduce at each t
    lossy: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # lossy rows
    # (their positions within active)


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


def state_modes(module: ModuleType, state: str) -> np.ndarray:
    """Initial modes from a gear state: each hybrid element's mode for a state that locks
    it (LOCKED: a dog engaged) or does not (UNLOCKED: a clutch free); the rules settle
    them at t = 0."""
    states = dict(module.STATES)
    if state not in states:
        raise SimulationError(f"no state '{state}' (states: {', '.join(states)})")
    locked = set(states[state])
    return np.array([module.LOCKED[k] if row >= 0 and row in locked else module.UNLOCKED[k]
                     for k, row in enumerate(module.HYBRID_ROWS)], dtype=float)


def locks(module: ModuleType, k: int, mode: float) -> bool:
    """Whether hybrid element k's lockable row is active in this mode."""
    return bool(module.MODE_LOCKS[module.MODE_START[k] + int(mode)])


def mode_name(module: ModuleType, k: int, mode: float) -> str:
    """The name of hybrid element k's mode in event logs."""
    return module.MODE_NAMES[module.MODE_START[k] + int(mode)]


def active_rows(module: ModuleType, modes: np.ndarray) -> tuple[int, ...]:
    """Rigid and prescribed rows, and the lockable rows of elements in a locking mode."""
    locked = {row for k, (row, mode) in enumerate(zip(module.HYBRID_ROWS, modes, strict=True))
              if row >= 0 and locks(module, k, mode)}
    return tuple(k for k, kind in enumerate(module.ROW_KINDS)
                 if kind != "lockable" or k in locked)


def configure(module: ModuleType, p: np.ndarray, rows: tuple[int, ...],
              state: str = "", t: np.ndarray | float = 0.0) -> Configuration:
    """Reduce the given active rows for every member of ``p`` at time ``t`` (it matters only
    when a row's coefficients vary in time); ``state`` words messages."""
    active = np.array(rows, dtype=int)
    kinds = tuple(module.ROW_KINDS[k] for k in active)
    prescribed = np.array([k for k, kind in enumerate(kinds) if kind == "prescribed"], dtype=int)
    has_angle = np.array([module.ROW_HAS_ANGLE[k] for k in active], dtype=bool)
    varies = any(module.ROW_VARIES[k] for k in active)
    M, diagonal = mass_matrix(module, p)
    n = module.N
    if not active.size:
        _check_mass(module, M, np.arange(n), state)
        inverse = 1.0 / diagonal if diagonal is not None else None
        reduce = np.linalg.inv(M) if diagonal is None else None
        return Configuration(active, np.arange(n), kinds, M, inverse, None, None, None,
                             reduce, None, prescribed, has_angle)
    times = np.broadcast_to(np.asarray(t, dtype=float), (len(p),))
    G = module.constraint_matrix(times, p)[:, active, :]
    G = G if varies else shared(G)
    elim = eliminate(G, module.ELIMINATION_PRIORITY)
    jam = tie_up(G[0], elim.fixing)
    if jam is not None:
        rows, nodes = jam
        raise ConstraintError(tie_up_message(module, [int(active[r]) for r in rows], nodes),
                              rows=tuple(int(active[r]) for r in rows))
    T, U = elim.T, elim.U
    Tt = np.swapaxes(T, 1, 2)
    Mr = Tt @ M @ T
    _check_mass(module, Mr, elim.survivors, state)
    reduce = np.linalg.solve(Mr, np.broadcast_to(Tt, (Mr.shape[0], *Tt.shape[1:])))
    lam = np.linalg.pinv(np.swapaxes(G, 1, 2))
    lossy = np.array([k for k, r in enumerate(active) if module.ROW_LOSSY[r] >= 0], dtype=int)
    return Configuration(active, elim.survivors, kinds, M, None, T, U, M @ U, reduce, lam,
                         prescribed, has_angle, varies, lossy)


def tie_up_message(module: ModuleType, rows: list[int], nodes: list[int]) -> str:
    """Words for a tie-up (as the C runtime's ptmc_tie_up): the elements of its rows in
    row order, the nodes it holds in coordinate order."""
    elements = list(dict.fromkeys(module.ROW_ELEMENTS[r] for r in rows))
    held = [module.COORDINATES[i] for i in nodes]
    return (f"a tie-up: the rigid constraints of {', '.join(elements)} conflict and hold "
            f"{', '.join(held)} still")


def _check_mass(module, Mr, survivors, state):
    if not Mr.shape[1]:
        return
    failed = np.flatnonzero(mass_pivots(Mr) >= 0)
    if failed.size:
        names = [module.COORDINATES[i] for i in survivors]
        raise SimulationError(f"in state '{state}' the mass matrix of parameter set "
                              f"{int(failed[0])} is singular (coordinates {', '.join(names)}): "
                              "a massless node is not removed by a constraint")


class PythonSystem:
    """The equations of a generated module for a batch of parameter sets, all members in
    the same configuration (hybrid models are run one member at a time).

    ``members`` arguments select batch members (an index array, one per row of q and ω);
    ``None`` means all members in order, which avoids copying per-member arrays. ``modes``
    holds the current mode of every hybrid element (the same for all members).
    """

    def __init__(self, module: ModuleType, p: np.ndarray, state: str):
        self.module = module
        self.p = p
        self.n = module.N
        self.nz = module.N_STATES
        self.state = state
        self._configs: dict[tuple[int, ...], Configuration] = {}
        self.set_modes(state_modes(module, state))

    @property
    def size(self) -> int:
        """Length of y: q, ω, z, input work, dissipated energy, one energy per hybrid."""
        return 2 * self.n + self.nz + 2 + self.module.N_HYBRID

    @property
    def energy(self) -> int:
        """Index of the first energy state (input work) in y."""
        return 2 * self.n + self.nz

    def split(self, y: np.ndarray):
        """(q, ω, z) of rows of y."""
        n, nz = self.n, self.nz
        return y[:, :n], y[:, n:2 * n], y[:, 2 * n:2 * n + nz]

    def set_modes(self, modes: np.ndarray) -> None:
        """Switch the modes and the configuration they imply (reductions are cached). When
        the configuration cannot be reduced (a tie-up) nothing changes."""
        modes = np.asarray(modes, dtype=float).copy()
        rows = active_rows(self.module, modes)
        if rows not in self._configs:
            self._configs[rows] = configure(self.module, self.p, rows, self.state)
        self.modes = modes
        self._mode_rows: dict[int, np.ndarray] = {}
        self.config = self._configs[rows]

    def mode_matrix(self, count: int) -> np.ndarray:
        """The modes as (count, n_hybrid) rows (a read-only view, kept until they change)."""
        rows = self._mode_rows.get(count)
        if rows is None:
            rows = self._mode_rows[count] = np.broadcast_to(self.modes,
                                                             (count, len(self.modes)))
        return rows

    def _params(self, members) -> np.ndarray:
        return self.p if members is None else self.p[members]

    def at(self, members, t) -> Configuration:
        """The configuration at time t: the cached one, or, when a row's coefficients vary
        in time, its reduction at t for these members."""
        c = self.config
        if not c.varies:
            return c
        p = self._params(members)
        times = np.asarray(t, dtype=float)
        if times.ndim and len(times) != len(p):  # one member at many times (output rows)
            p = np.broadcast_to(p[0], (len(times), p.shape[1]))
        return configure(self.module, p, tuple(c.active), self.state, t)

    def accelerations(self, members, t, q, w, z, p=None):
        """(q̈, f, motion of the active rows or None, configuration) at (t, q, ω, z); ``p``
        defaults to the members' parameters (one row per row of q). f includes the defect
        forces of lossy rows."""
        return self._accelerations(members, t, q, w, z, p)[:4]

    def _accelerations(self, members, t, q, w, z, p=None):
        """accelerations(), and the lossy rows' (λ_L, D) (None when there are none)."""
        mod = self.module
        c = self.at(members, t)
        p = self._params(members) if p is None else p
        f = mod.forces(t, q, w, z, p, self.mode_matrix(len(q)))
        if c.T is None:
            if c.inverse_mass is not None:
                return f * take(c.inverse_mass, members), f, None, c, None
            return matvec(take(c.reduce, members), f), f, None, c, None
        member = None if c.varies else members  # (a fresh reduction holds just these)
        motion = mod.constraint_motion(t, p)[:, :, c.active]
        rdd = motion[:, 2]
        if c.varies:  # the velocity-level rows' Ġ ω term
            rdd = rdd - matvec(mod.constraint_rate(t, p)[:, c.active, :], w)
        g = f - matvec(take(c.MU, member), rdd)
        ar = matvec(take(c.reduce, member), g)
        qdd = matvec(take(c.T, member), ar) + matvec(take(c.U, member), rdd)
        if not c.lossy.size:
            return qdd, f, motion, c, None
        D = mod.reaction_defect(t, q, w, z, p, self.mode_matrix(len(q)))[:, c.active[c.lossy]]
        Dt = np.swapaxes(D, 1, 2)                       # (b, n, L)
        M, lam = take(c.M, member), take(c.lam, member)[:, c.lossy, :]
        u = take(c.T, member) @ (take(c.reduce, member) @ Dt)
        mu = lam @ (M @ u - Dt)                         # (b, L, L)
        lossy = np.linalg.solve(np.eye(len(c.lossy)) - mu,
                                matvec(lam, matvec(M, qdd) - f)[..., None])[..., 0]
        return qdd + matvec(u, lossy), f + matvec(Dt, lossy), motion, c, (lossy, D)

    def constraint_forces(self, members, q, qdd, f, c: Configuration | None = None):
        c = self.config if c is None else c
        if c.lam is None:
            return np.zeros((len(q), 0))
        member = None if c.varies else members
        return matvec(take(c.lam, member), matvec(take(c.M, member), qdd) - f)

    def rhs(self, members, t, y):
        n, nz, e = self.n, self.nz, self.energy
        if members is not None and len(members) == len(self.p):
            members = None  # everyone, in order: no per-member copies
        q, w, z = self.split(y)
        qdd, f, motion, c, losses = self._accelerations(members, t, q, w, z)
        p, modes = self._params(members), self.mode_matrix(len(y))
        dy = np.empty_like(y)
        dy[:, :n] = w
        dy[:, n:2 * n] = qdd
        if nz:
            dy[:, 2 * n:e] = self.module.state_rates(t, q, w, z, p, modes)
        # the energy states' rates: input, dissipated, then per hybrid element
        dy[:, e:] = self.module.powers(t, q, w, z, p, modes)
        if losses is not None:  # the defect forces' power is dissipated in their element
            lossy, D = losses
            loss = -lossy * matvec(D, w)                # (b, L) [W]
            dy[:, e + 1] += loss.sum(axis=1)
            for j, r in enumerate(c.active[c.lossy]):
                dy[:, e + 2 + self.module.ROW_LOSSY[r]] += loss[:, j]
        if motion is not None and c.prescribed.size:
            lam = self.constraint_forces(members, q, qdd, f, c)
            k = c.prescribed
            dy[:, e] += np.sum(lam[:, k] * motion[:, 1, k], axis=1)
        return dy

    def project(self, members, t, y):
        """Re-impose the constraints on positions and speeds, momentum-consistently:
        q_r = (TᵀMT)⁻¹TᵀM(q − U r), q = T q_r + U r (likewise for ω with ṙ). A row
        without a known angle keeps its current value G q (so rows that hold only at the
        velocity level leave the angles as they are)."""
        n = self.n
        c = self.at(members, t)
        if c.T is None:
            return y
        p = self._params(members)
        times = np.broadcast_to(np.asarray(t, dtype=float), (len(p),))
        motion = self.module.constraint_motion(times, p)[:, :, c.active]
        G = self.module.constraint_matrix(times, p)[:, c.active, :]
        q, w = y[:, :n], y[:, n:2 * n]
        r = np.where(c.has_angle[None, :], motion[:, 0], matvec(G, q))
        member = None if c.varies else members
        out = y.copy()
        out[:, :n] = self._project(c, member, q, r)
        out[:, n:2 * n] = self._project(c, member, w, motion[:, 1])
        return out

    @staticmethod
    def _project(c: Configuration, members, values, target):
        U = take(c.U, members)
        base = values - matvec(U, target)
        reduced = matvec(take(c.reduce, members), matvec(take(c.M, members), base))
        return matvec(take(c.T, members), reduced) + matvec(U, target)


def initial_state(system: PythonSystem) -> np.ndarray:
    """y at t = 0: the reduced coordinates take their initial conditions (0 where none is
    given); eliminated ones follow from the constraints. A given value that contradicts
    them is an error naming the node. Element states start at their initial values."""
    mod, n = system.module, system.n
    batch = len(system.p)
    c = system.at(None, np.zeros(batch))
    given = mod.initial(system.p)
    phi0, w0 = given[:, 0], given[:, 1]
    y = np.zeros((batch, system.size))
    if system.nz:
        y[:, 2 * n:system.energy] = mod.initial_states(system.p)
    if c.T is None:
        y[:, :n], y[:, n:2 * n] = phi0, w0
        return y
    motion = mod.constraint_motion(np.zeros(batch), system.p)[:, :, c.active]
    G = mod.constraint_matrix(np.zeros(batch), system.p)[:, c.active, :]
    prescribed = np.array([kind == "prescribed" for kind in c.kinds], dtype=bool)
    # the angle of a prescribed speed starts at the node's own initial angle; a row that
    # holds only at the velocity level leaves the angles as given
    keep = prescribed | np.array([mod.ROW_VARIES[k] for k in c.active], dtype=bool)
    r = np.where(c.has_angle[None, :], motion[:, 0],
                 np.where(keep[None, :], matvec(G, phi0), 0.0))
    for k, (values, mask, target, what) in enumerate((
            (phi0, mod.GIVEN_PHI, r, "angle"), (w0, mod.GIVEN_W, motion[:, 1], "speed"))):
        full = matvec(c.T, values[:, c.survivors]) + matvec(c.U, target)
        _check_consistent(mod, values, full, mask, what)
        y[:, k * n:(k + 1) * n] = full
    return y


def _check_consistent(mod, values, full, mask, what):
    given = np.array(mask, dtype=bool)
    bad = given[None, :] & (np.abs(full - values)
                            > CONSISTENCY_TOLERANCE * np.maximum(1.0, np.abs(full)))
    if bad.any():
        b, i = (int(x[0]) for x in np.nonzero(bad))
        raise SimulationError(
            f"the initial {what} of '{mod.COORDINATES[i]}' ({values[b, i]:.6g}) contradicts "
            f"the constraints, which make it {full[b, i]:.6g}")


