"""Exact steps for linear time-invariant models: the method ``exponential``.

For a model the compiler found linear and time-invariant (``LTI_REASON`` empty, see
``compiler/linear_form.py``) the motion in the full coordinates is x' = A x + B u(t), with
x = [q, ω, z], A = [[0, I, 0], [R J_f], [J_z]] (R: accelerations per unit generalised
force in the gear state's configuration, R = T (TᵀMT)⁻¹Tᵀ), B the inputs' columns, and u(t)
the inputs (torque sources, preloads). Over a step [t, t + L] the inputs are represented
by their interpolating polynomial at the NODES Gauss–Legendre points, and the step is
exact for that polynomial:

    x(t + σL) = Φ(σL) x(t) + Γ(σ) u_nodes,

with Φ and Γ blocks of the exponential of one augmented matrix (the polynomial generated
by a chain of integrators). The step has no stability limit: stiff modes cost nothing. The
error is the inputs' representation alone; a step is halved until each input's polynomial
matches it at two check points to ``rtol`` of the input's largest value, and steps end at
the output rows and at the sources' breakpoints (where inputs jump or kink).

The work of the sources, W' = sᵀ Π s + Σ π_j(t) x_j + π_0(t) (s: the states it involves;
a torque linear in a speed makes the quadratic part), is integrated by the Gauss rule on
the same nodes, with those states at the nodes from rows of Φ(c L) and Γ(c). The
dissipated energy follows from the balance, E_diss = W + E(0) − E_k − E_p: for the exact
flow of a linear model that balance holds identically, so the dissipation is as accurate
as the states (and the balance is no check of this method's accuracy).

Linear systems, step matrices and plans are cached by what they follow from (the
generated module, whose name holds its source's hash, the parameters, modes and
configuration, the step length, the grid): the same run again, or one with other inputs
but the same matrices, skips the exponentials. The step loop runs in numpy here and in C
(``ptmc_linear_run`` of the engine, over each column's band) for the C backend; both take
the same plan.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from functools import cached_property
from types import ModuleType

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

from ..core.constants import TIME_TOLERANCE
from ..core.errors import IntegrationError, UsageError
from .system import PythonSystem

NODES = 5          # Gauss–Legendre points per step: inputs as polynomials of degree 4
CHECKS = (0.005, 0.995)  # where a step's input polynomial is compared with the inputs
MAX_HALVINGS = 24  # an output interval split into at most 2**24 steps
CACHE_SIZE = 32    # step-matrix sets kept (one per distinct (A, B, length))
DENSE_UP_TO = 100  # augmented size up to which the node rows come from whole exponentials
DROP = 1e-18       # entries of a step matrix below this fraction of its largest are skipped

_c, _w = np.polynomial.legendre.leggauss(NODES)
GAUSS_C, GAUSS_W = (_c + 1) / 2, _w / 2          # on [0, 1]
_VANDERMONDE_INV = np.linalg.inv(np.vander(GAUSS_C, NODES, increasing=True))
# u(σ) = Σ_a coef_a σ^a, coef = _VANDERMONDE_INV @ u_nodes; at the check points:
_AT_CHECKS = np.vander(np.array(CHECKS), NODES, increasing=True) @ _VANDERMONDE_INV


def lti_reason(module: ModuleType) -> str:
    """Why the module cannot run with the exponential method ('' when it can)."""
    reason = getattr(module, "LTI_REASON", "the module predates the exponential method")
    if not reason and (module.SCHEDULE or any(module.AUTOMATIC)):
        reason = "it has events"
    return reason


def require_lti(module: ModuleType) -> None:
    reason = lti_reason(module)
    if reason:
        raise UsageError(f"the exponential method needs a linear time-invariant model, and "
                         f"'{module.MODEL}' is not: {reason}; use dopri5 or dop853")


@dataclass(frozen=True, eq=False)
class LinearSystem:
    """One member's x' = A x + B u_f(t) (u_f: the forcing inputs) and its power's states."""

    A: np.ndarray        # (nx, nx)
    B: np.ndarray        # (nx, mf)
    power_states: np.ndarray  # (ns,) the states the power involves (S)
    power_inputs: np.ndarray  # (mp,) position in S of each π_j input's state
    quadratic: np.ndarray     # (ns, ns): the power's quadratic part is sᵀ Π s, s = x[S]
    constant_power: bool      # the last input is π_0
    nz: int = 0               # element states (x = [q, ω, z])
    key: tuple = ()           # what A and B follow from: module, parameters, modes, rows


def linear_system(system: PythonSystem, b: int) -> LinearSystem:
    """A and B of member b from the generated Jacobian and the configuration's reduction
    (kept for the next run with the same module, parameters and configuration)."""
    p, modes = system.p[b:b + 1], system.mode_matrix(1)
    c = system.at(np.array([b]), 0.0)
    key = (system.module.__name__, p.tobytes(), modes.tobytes(), c.active.tobytes())
    hit = _systems.get(key)
    if hit is None:
        hit = _linear_system(system, b, key)
        _remember(_systems, key, hit)
    else:
        _systems.move_to_end(key)
    return hit


def _linear_system(system: PythonSystem, b: int, key: tuple) -> LinearSystem:
    mod, n, nz = system.module, system.n, system.nz
    nx = 2 * n + nz
    p = system.p[b:b + 1]
    modes = system.mode_matrix(1)
    J = np.zeros((n + nz, nx))
    for (i, j), v in zip(mod.LTI_JACOBIAN_POSITIONS, mod.lti_jacobian(p, modes)[0],
                         strict=True):
        J[i, j] = v
    c = system.at(np.array([b]), 0.0)

    def mine(a: np.ndarray) -> np.ndarray:  # member b's entry (one stored for all: the 0th)
        return a[min(b, a.shape[0] - 1)]

    # R: accelerations per unit generalised force, q̈ = R f
    if c.T is not None:
        R = mine(c.T) @ mine(c.reduce)
    elif c.inverse_mass is not None:
        R = np.diag(mine(c.inverse_mass))
    else:
        R = mine(c.reduce)
    A = np.zeros((nx, nx))
    A[:n, n:2 * n] = np.eye(n)
    A[n:2 * n] = R @ J[:n]
    A[2 * n:] = J[n:]
    targets = mod.LTI_FORCE_TARGETS
    B = np.zeros((nx, len(targets)))
    for col, row in enumerate(targets):
        if row < n:
            B[n:2 * n, col] = R[:, row]
        else:
            B[n + row, col] = 1.0  # an element state's rate (row n + k → x index 2n + k)
    powers = np.array(mod.LTI_POWER_STATES, dtype=int)
    constant = bool(len(powers)) and powers[-1] < 0
    linear = powers[:-1] if constant else powers
    pairs = mod.LTI_POWER_QUADRATIC_POSITIONS
    S = np.array(sorted({*linear.tolist(), *(i for ij in pairs for i in ij)}), dtype=int)
    at = {j: a for a, j in enumerate(S.tolist())}
    quadratic = np.zeros((len(S), len(S)))
    for (i, j), v in zip(pairs, mod.lti_power_quadratic(p, modes)[0], strict=True):
        quadratic[at[i], at[j]] += v
    return LinearSystem(A, B, S, np.array([at[j] for j in linear.tolist()], dtype=int),
                        quadratic, constant, nz, key)


def interleaved(nx: int, n: int) -> np.ndarray:
    """The state order [q_0, ω_0, q_1, ω_1, …, z] (from [q, ω, z], n coordinates): a
    coordinate's angle and speed side by side, so that a chain's step matrix is banded."""
    pairs = np.stack([np.arange(n), n + np.arange(n)], axis=1).ravel()
    return np.concatenate([pairs, np.arange(2 * n, nx)]).astype(int)


@dataclass(frozen=True, eq=False)
class StepMatrices:
    """The matrices of one step length L: x⁺ = phi x + gamma u, and the states the power
    involves at the Gauss nodes, s = P x + Q u (rows (node, state)); u stacked (node, input)."""

    phi: np.ndarray
    gamma: np.ndarray
    P: np.ndarray
    Q: np.ndarray
    n: int  # coordinates: x = [q (n), ω (n), z]

    @cached_property
    def banded(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The C step loop's one product a step: F = [[phi, gamma], [P, Q]] with the state
        in :func:`interleaved` order (rows and columns), by columns, and per column the
        rows [lo, hi) outside which its entries are below DROP of F's largest. Over a
        step the motion of a long chain reaches only a few neighbours, so in that order
        phi is banded and a step touches a band instead of the whole matrix. The
        entries left out sum, in any row, to less than 1 % of the dense product's own
        rounding error bound (n ε ‖F‖ ‖x‖ with DROP < ε/100)."""
        order = interleaved(len(self.phi), self.n)
        F = np.block([[self.phi[np.ix_(order, order)], self.gamma[order]],
                      [self.P[:, order], self.Q]])
        big = np.abs(F) > DROP * max(float(np.max(np.abs(F), initial=0.0)), 1e-300)
        rows = np.arange(F.shape[0])[:, None]
        lo = np.where(big.any(axis=0), np.where(big, rows, F.shape[0]).min(axis=0), 0)
        hi = np.where(big.any(axis=0), np.where(big, rows, -1).max(axis=0) + 1, 0)
        return np.asfortranarray(F), lo.astype(np.intc), hi.astype(np.intc)


def fused_bands(matrices: list[StepMatrices]) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                       np.ndarray]:
    """The C step loop's arrays for a plan's step matrices: every length class's F by
    columns, one after the other, their [lo, hi) rows, and the :func:`interleaved` order
    (C ints); kept for the next run with the same matrices (a repeated run)."""
    key = tuple(matrices)  # StepMatrices hash by identity; the key keeps them alive
    hit = _fused.get(key)
    if hit is not None:
        _fused.move_to_end(key)
        return hit
    banded = [m.banded for m in matrices]
    made = (np.concatenate([F.ravel(order="F") for F, _, _ in banded]),
            np.concatenate([low for _, low, _ in banded]),
            np.concatenate([high for _, _, high in banded]),
            interleaved(len(matrices[0].phi), matrices[0].n).astype(np.intc))
    for a in made:
        a.flags.writeable = False
    _remember(_fused, key, made)
    return made


_cache: OrderedDict = OrderedDict()
_plans: OrderedDict = OrderedDict()
_systems: OrderedDict = OrderedDict()
_fused: OrderedDict = OrderedDict()
PLAN_CACHE_VALUES = 4_000_000  # a plan is kept when it holds fewer values than this


def clear_caches() -> None:
    """Forget the linear systems, step matrices and plans (a benchmark's cold runs)."""
    _cache.clear()
    _plans.clear()
    _systems.clear()
    _fused.clear()


def _remember(cache: OrderedDict, key, value) -> None:
    cache[key] = value
    if len(cache) > CACHE_SIZE:
        cache.popitem(last=False)


def step_matrices(lin: LinearSystem, length: float) -> StepMatrices:
    key = (lin.key, length)
    hit = _cache.get(key)
    if hit is not None:
        _cache.move_to_end(key)
        return hit
    made = _step_matrices(lin, length)
    _remember(_cache, key, made)
    return made


def _step_matrices(lin: LinearSystem, L: float) -> StepMatrices:
    nx, mf = lin.B.shape
    q = NODES
    # d/dσ [x; g_0 … g_{q-1}] = [[L A, L B, 0 …], [0, 0, I, …], …, [0 …]] [x; g]: g_0 is the
    # input polynomial Σ_a coef_a σ^a when g_a(0) = a! coef_a
    size = nx + q * mf
    aug = np.zeros((size, size))
    aug[:nx, :nx] = L * lin.A
    aug[:nx, nx:nx + mf] = L * lin.B
    for a in range(q - 1):
        rows = slice(nx + a * mf, nx + (a + 1) * mf)
        aug[rows, nx + (a + 1) * mf:nx + (a + 2) * mf] = np.eye(mf)
    # u_nodes (node l, input k) → g(0): g_a = a! Σ_l V⁻¹[a, l] u_l
    to_g = np.kron(np.diag([math.factorial(a) for a in range(q)]) @ _VANDERMONDE_INV,
                   np.eye(mf))

    def at(sigma: float) -> tuple[np.ndarray, np.ndarray]:
        E = scipy.linalg.expm(aug * sigma)
        return E[:nx, :nx], E[:nx, nx:] @ to_g

    phi, gamma = at(1.0)
    S = lin.power_states
    if len(S) and size > DENSE_UP_TO:
        # only rows S of e^{aug·c} at the nodes: (e^{augᵀ·c} e_S)ᵀ, by the action of the
        # exponential on |S| vectors (a long chain's aug is sparse) instead of q more
        # exponentials of the whole matrix
        units = np.zeros((size, len(S)))
        units[S, np.arange(len(S))] = 1.0
        transposed = scipy.sparse.csr_matrix(aug.T)
        rows = [scipy.sparse.linalg.expm_multiply(transposed * c, units).T for c in GAUSS_C]
        P = np.concatenate([r[:, :nx] for r in rows])
        Q = np.concatenate([r[:, nx:] @ to_g for r in rows])
    elif len(S):
        inner = [at(c) for c in GAUSS_C]
        P = np.concatenate([e[0][S] for e in inner])
        Q = np.concatenate([e[1][S] for e in inner])
    else:
        P, Q = np.zeros((0, nx)), np.zeros((0, q * mf))
    return StepMatrices(phi, gamma, P, Q, (nx - lin.nz) // 2)


@dataclass(frozen=True)
class Plan:
    """The steps of one member: start time, step-length index, grid row recorded after the
    step (−1: none), the forcing inputs at the nodes (stacked (node, input)), the power
    inputs weighted by L·w (stacked (node, state of S)), the constant power's contribution,
    the Gauss weights L·w_l."""

    lengths: tuple[float, ...]
    kind: np.ndarray     # (K,) int
    record: np.ndarray   # (K,) int
    forcing: np.ndarray  # (K, q·mf)
    power: np.ndarray    # (K, q·mp)
    constant: np.ndarray  # (K,)
    weights: np.ndarray   # (K, q): L·w_l, the Gauss weights of the power's quadratic part
    halvings: int
    samples: int


def plan(module: ModuleType, p: np.ndarray, modes: np.ndarray, lin: LinearSystem,
         grid: np.ndarray, stops: np.ndarray, rtol: float) -> Plan:
    """The steps over ``grid`` (ending at every grid time and at every stop), each output
    interval halved until the inputs are represented to ``rtol`` (see the module text).
    A run again with the same inputs (the generated module, whose name holds its source's
    hash, parameters, modes, grid, stops, rtol) and power terms reuses its plan."""
    key = (module.__name__, p.tobytes(), modes.tobytes(), len(grid), grid[-1],
           grid[1] if len(grid) > 1 else 0.0, stops.tobytes(), rtol,
           lin.power_states.tobytes(), lin.power_inputs.tobytes(), lin.B.shape)
    hit = _plans.get(key)
    if hit is not None:
        _plans.move_to_end(key)
        return hit
    made = _plan(module, p, modes, lin, grid, stops, rtol)
    if made.forcing.size + made.power.size < PLAN_CACHE_VALUES:
        _remember(_plans, key, made)
    return made


def _plan(module: ModuleType, p: np.ndarray, modes: np.ndarray, lin: LinearSystem,
          grid: np.ndarray, stops: np.ndarray, rtol: float) -> Plan:
    inside = stops[np.isfinite(stops) & (stops > 0) & (stops < grid[-1])]
    ends = grid
    if len(inside):
        ends = np.union1d(grid, inside)
        ends = ends[np.concatenate([[True], np.diff(ends) > TIME_TOLERANCE * np.maximum(
            1.0, np.abs(ends[1:]))])]
    starts, widths = ends[:-1], np.diff(ends)
    # every interval as one step first; the failing ones halved, level by level
    u = _sample(module, p, modes, starts, widths, with_checks=True)
    samples = u.shape[0] * u.shape[1]
    flat = u.reshape(u.shape[0] * u.shape[1], u.shape[2])
    # (a reduction per input: numpy's along axis 0 is slow for few columns)
    scale = np.array([np.abs(flat[:, k]).max() for k in range(flat.shape[1])])
    bad = _misfit(u, rtol, scale)
    pieces = {}  # interval → (its steps' starts, their length, their node samples)
    level, pending = 0, np.flatnonzero(bad)
    while len(pending):
        level += 1
        if level > MAX_HALVINGS:
            k = pending[0]
            raise IntegrationError(
                f"the inputs cannot be represented to rtol {rtol:g} near t = "
                f"{starts[k]:.9g} s even with steps of {widths[k] / 2 ** MAX_HALVINGS:.3g} s "
                "(a jump that is not a breakpoint of a source?)", "step underflow",
                time=float(starts[k]))
        count = 2 ** level
        h = np.repeat(widths[pending] / count, count)
        t0 = np.repeat(starts[pending], count) + np.tile(np.arange(count), len(pending)) * h
        sub = _sample(module, p, modes, t0, h, with_checks=True)
        samples += sub.shape[0] * sub.shape[1]
        failed = _misfit(sub, rtol, scale).reshape(len(pending), count).any(axis=1)
        for j, k in enumerate(pending):
            if not failed[j]:
                part = slice(j * count, (j + 1) * count)
                pieces[int(k)] = (t0[part], h[part], sub[part, :NODES])
        pending = pending[failed]
    halvings = sum(len(v[0]) - 1 for v in pieces.values())
    u = u[:, :NODES]
    h = widths
    record = np.arange(1, len(starts) + 1) if ends is grid else np.searchsorted(grid, ends[1:])
    if len(inside):
        on_grid = np.abs(grid[np.minimum(record, len(grid) - 1)] - ends[1:]) <= \
            TIME_TOLERANCE * np.maximum(1.0, ends[1:])
        record = np.where(on_grid, record, -1)
    if pieces:  # the refined intervals' steps in place of theirs; only the last records
        order = sorted(pieces)
        counts = np.ones(len(starts), dtype=int)
        counts[order] = [len(pieces[k][0]) for k in order]
        position = np.cumsum(counts) - counts
        total = int(counts.sum())
        keep = np.ones(len(starts), dtype=bool)
        keep[order] = False
        new_u = np.empty((total, NODES, u.shape[2]))
        new_h = np.empty(total)
        new_record = np.full(total, -1)
        new_u[position[keep]] = u[keep]
        new_h[position[keep]] = h[keep]
        new_record[position[keep]] = record[keep]
        for k in order:
            at = slice(position[k], position[k] + counts[k])
            new_u[at], new_h[at] = pieces[k][2], pieces[k][1]
            new_record[position[k] + counts[k] - 1] = record[k]
        u, h, record = new_u, new_h, new_record
    mf = lin.B.shape[1]
    forcing = u[:, :, :mf].reshape(len(h), -1)
    mp, ns = len(lin.power_inputs), len(lin.power_states)
    weights = h[:, None] * GAUSS_W[None, :]   # L·w_l per step and node
    power = np.zeros((len(h), NODES, ns))
    power[:, :, lin.power_inputs] = u[:, :, mf:mf + mp] * weights[:, :, None]
    constant = (u[:, :, -1] @ GAUSS_W) * h if lin.constant_power else np.zeros(len(h))
    lengths, kind = _length_classes(h)
    return Plan(tuple(float(v) for v in lengths), kind.astype(np.intc), record.astype(np.intc),
                np.ascontiguousarray(forcing), np.ascontiguousarray(power.reshape(len(h), -1)),
                np.ascontiguousarray(constant), np.ascontiguousarray(weights), halvings,
                samples)


def _sample(module: ModuleType, p: np.ndarray, modes: np.ndarray, t0: np.ndarray,
            h: np.ndarray, with_checks: bool) -> np.ndarray:
    """The inputs at the Gauss nodes (then at the check points) of the steps [t0, t0 + h]:
    (steps, nodes (+ checks), inputs)."""
    sigma = np.concatenate([GAUSS_C, CHECKS]) if with_checks else GAUSS_C
    times = (t0[:, None] + h[:, None] * sigma[None, :]).ravel()
    return np.ascontiguousarray(_inputs(module, p, modes, times)).reshape(len(t0), len(sigma),
                                                                          -1)


def _misfit(u: np.ndarray, rtol: float, scale: np.ndarray) -> np.ndarray:
    """Per step: whether its input polynomial (through the node samples) misses an input at
    a check point by more than rtol of that input's largest value."""
    if not u.shape[2]:
        return np.zeros(u.shape[0], dtype=bool)
    steps, _, m = u.shape
    # (interpolant − input) at the checks, as one product over the flat samples
    misfit = np.kron(np.concatenate([_AT_CHECKS.T, -np.eye(len(CHECKS))]), np.eye(m))
    error = np.abs(u.reshape(steps, -1) @ misfit)
    bad = np.zeros(steps, dtype=bool)
    width = len(CHECKS) * m
    bad[np.flatnonzero(error > np.tile(rtol * scale + 1e-300, len(CHECKS))) // width] = True
    return bad


def _length_classes(h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Step lengths equal up to rounding (grid times are k·dt_out, so their differences
    vary in the last digits) share one matrix set: (representative lengths, class of each
    step). Lengths within 1e-9 of each other form a class; its median represents it (the
    steps still start at their exact times, so the difference does not accumulate)."""
    middle = np.median(h)
    if np.all(np.abs(h - middle) <= 1e-9 * middle):
        return np.array([middle]), np.zeros(len(h), dtype=int)
    order = np.argsort(h, kind="stable")
    sorted_h = h[order]
    new = np.concatenate([[True], sorted_h[1:] > sorted_h[:-1] * (1 + 1e-9)])
    label = np.cumsum(new) - 1
    kind = np.empty(len(h), dtype=int)
    kind[order] = label
    lengths = np.array([np.median(sorted_h[label == g]) for g in range(label[-1] + 1)])
    return lengths, kind


def _inputs(module: ModuleType, p: np.ndarray, modes: np.ndarray,
            times: np.ndarray) -> np.ndarray:
    """The inputs u at ``times`` (rows) for one member's parameters ``p`` (1, n_p)."""
    R = len(times)
    return module.lti_inputs(times, np.broadcast_to(p, (R, p.shape[1])),
                             np.broadcast_to(modes, (R, modes.shape[1])))


def steps_numpy(matrices: list[StepMatrices], steps: Plan, lin: LinearSystem, x0: np.ndarray,
                rows: int) -> np.ndarray:
    """The step loop: (rows, nx + 1) states [x, W] at the recorded grid rows (row 0: x0).

    Only x_{k+1} = Φ x_k + g_k is sequential: the inputs' responses g_k = Γ u_k, and the
    work from the states at the steps' starts, are products over all steps at once."""
    K, nx = len(steps.kind), len(x0)
    g = np.empty((K, nx))
    for c, m in enumerate(matrices):
        mine = steps.kind == c
        g[mine] = steps.forcing[mine] @ m.gamma.T
    starts = np.empty((K + 1, nx))
    starts[0] = x = x0
    phis = [m.phi for m in matrices]
    kind = steps.kind.tolist()
    for k in range(K):
        x = phis[kind[k]] @ x + g[k]
        starts[k + 1] = x
    work = steps.constant.copy()
    if matrices[0].P.shape[0]:
        nodes = np.empty((K, matrices[0].P.shape[0]))
        for c, m in enumerate(matrices):
            mine = steps.kind == c
            nodes[mine] = starts[:-1][mine] @ m.P.T + steps.forcing[mine] @ m.Q.T
        work += np.sum(steps.power * nodes, axis=1)
        if np.any(lin.quadratic):
            s = nodes.reshape(K, NODES, -1)
            work += np.sum(steps.weights * np.einsum("kli,ij,klj->kl", s, lin.quadratic, s),
                           axis=1)
    total = np.concatenate([[0.0], np.cumsum(work)])
    out = np.full((rows, nx + 1), np.nan)
    out[0, :-1], out[0, -1] = x0, 0.0
    recorded = np.flatnonzero(steps.record >= 0)
    out[steps.record[recorded], :-1] = starts[recorded + 1]
    out[steps.record[recorded], -1] = total[recorded + 1]
    return out
