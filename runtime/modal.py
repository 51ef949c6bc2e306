"""Free-vibration analysis of M q̈ + C q̇ + K q = 0 in reduced coordinates.

Coordinates that no entry of M, C or K couples form independent blocks; each block is
analysed on its own, so that subsystems at very different scales do not share one rounding
level. Within a block the coordinates are balanced by exact powers of two (unit diagonal
mass) and K and C are normalised by a power of two, so that no intermediate quantity
overflows; frequencies are scaled back only at the end. A result that is still not a
finite double, or an eigenvalue that double precision cannot resolve, is a
:class:`ModalError`, never a plausible number.

Undamped: the generalized symmetric eigenproblem K φ = ω² M φ gives natural frequencies
f = ω/2π [Hz] and mode shapes.

*Rigid-body modes* are decided from the structure of K, not from the size of ω² against the
largest one: they span the null space of the Jacobi-scaled stiffness D^-1/2 K D^-1/2
(D = |diag K|, so that every coordinate's own stiffness is 1), i.e. its eigenvalues κ with
|κ| ≤ :data:`RIGID_TOLERANCE`. A soft connection therefore counts as long as its stiffness
is above the rounding level of the stiffnesses at its own ends, however soft it is against
the rest of the model. Rigid-body modes are reported at exactly 0 Hz; the other modes are
the eigenpairs of K φ = ω² M φ restricted to the M-orthogonal complement of that null space.

*Instability*: K is indefinite when D^-1/2 K D^-1/2 has an eigenvalue κ < −RIGID_TOLERANCE
(Sylvester's law of inertia: as many modes have ω² < 0); such a mode diverges (negative
stiffness) and has no frequency. With damping, a mode is also unstable when one of its
damped eigenvalues has Re λ > :data:`GROWTH_TOLERANCE`·|λ| (negative damping). Unstable
modes carry ``unstable = True`` and their growth rate σ = max Re λ [1/s] (√(−ω²) without
damping); an unstable mode is never reported at 0 Hz.

Damped: in the undamped modal coordinates M = I, K = diag(ω²) and C becomes ΦᵀCΦ. Modes
that ΦᵀCΦ does not couple (classical damping: proportional, or one mode per block) solve
their scalar λ² + c λ + ω² = 0 in closed form: ω_n = ω, ζ = c/(2ω), at any scale. Modes
coupled by non-proportional damping take the eigenvalues λ of the first-order form
[[0, I], [−diag(ω²), −ΦᵀCΦ]] (rigid-body positions removed: each gives λ = 0), each
refined by Newton's method on the quadratic eigenproblem and reported only when its
estimated relative error is within :data:`ACCURACY_LIMIT`; they are matched to the undamped
modes by the modal assurance criterion, so that frequencies and damping ratios stay paired
with their shapes even under heavy, non-proportional damping (a negative-stiffness mode
takes a growing real eigenvalue). For a complex pair: ω_n = |λ|, ζ = −Re λ/|λ|, damped
frequency Im λ/2π. For two real eigenvalues (overdamped, not oscillatory): ω_n = √(λ₁λ₂),
ζ = −(λ₁+λ₂)/(2ω_n) ≥ 1 and no damped frequency; a rigid-body mode has neither.

Shapes are normalised so that the largest |component| is 1 and that component is positive
(the first one in coordinate order when several tie).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from scipy.optimize import linear_sum_assignment
from scipy.sparse.csgraph import connected_components

from ..core.errors import ModalError
from .modal_banded import banded_modes

RIGID_TOLERANCE = 1e-13
"""Rigid-body and negative-stiffness modes: eigenvalues κ of the Jacobi-scaled stiffness
D^-1/2 K D^-1/2 (D = |diag K|: each coordinate's own stiffness is 1) with |κ| at most this
are the null space of K (rigid-body modes, 0 Hz), below −RIGID_TOLERANCE they are negative
stiffness (unstable). About 500 ε: the rounding level of that eigenproblem, so a mode counts
as elastic while its stiffness is above ~1e-13 of the stiffness of its own coordinates."""

COUPLING_TOLERANCE = 1e-13
"""An entry of the modal damping matrix ΦᵀCΦ at most this times its own rounding scale
|Φ|ᵀ|C||Φ| (entry by entry: ~n ε of it is noise of the transformation) is set to zero."""

GROWTH_TOLERANCE = 1e-9
"""A damped eigenvalue λ grows (unstable mode) when Re λ > GROWTH_TOLERANCE·|λ|, i.e. a
damping ratio below −1e-9 (and, for modes coupled by non-proportional damping, Re λ above
the eigenvalue's own error estimate): slower growth, an e-fold in more than ~1e8 periods,
is below what the analysis resolves."""

ACCURACY_LIMIT = 1e-6
"""The largest estimated relative error of a damped eigenvalue of modes coupled by
non-proportional damping that is still reported (16 ε times the eigenvalue's condition
number in the quadratic eigenproblem); beyond it a ModalError says that double precision
cannot resolve the damped modes. A rigid-body mode's decay only needs its sign."""

REFINE_BELOW = 1e-12  # first-order relative error below which no Newton step is taken
_ERROR_FACTOR = 16.0  # safety factor on first-order error estimates (ε times a condition)
_EPS = float(np.finfo(float).eps)


@dataclass(frozen=True)
class Mode:
    """One mode. Frequencies in Hz; ``None`` where a quantity does not exist.

    ``unstable``: the mode grows (``growth_rate_per_s`` = σ = max Re λ > 0, [1/s]);
    ``instability`` says why: ``"negative stiffness"`` (ω² < 0: no frequency at all) or
    ``"negative damping"``. An unstable mode is never at 0 Hz: its ``frequency_hz`` is
    ``None`` unless it has a real, nonzero undamped frequency.
    """

    index: int
    frequency_hz: float | None
    damped_frequency_hz: float | None
    damping_ratio: float | None
    natural_frequency_hz: float | None  # |λ|/2π of the damped system (= frequency_hz if undamped)
    shape: Mapping[str, float]
    unstable: bool = False
    growth_rate_per_s: float | None = None
    instability: str | None = None

    @property
    def rigid(self) -> bool:
        """Whether this is a rigid-body mode (0 Hz, not unstable)."""
        return not self.unstable and self.frequency_hz == 0.0

    def as_dict(self) -> dict:
        """The mode as plain data: the entry of ``ptmc modes --json`` (see the README)."""
        return {
            "index": self.index,
            "frequency_hz": self.frequency_hz,
            "damped_frequency_hz": self.damped_frequency_hz,
            "damping_ratio": self.damping_ratio,
            "natural_frequency_hz": self.natural_frequency_hz,
            "unstable": self.unstable,
            "growth_rate_per_s": self.growth_rate_per_s,
            "instability": self.instability,
            "shape": dict(self.shape),
        }


def largest_participation(mode: Mode, share: float = 0.5) -> list[str]:
    """The coordinates whose |shape component| is at least ``share`` of the largest one,
    largest first."""
    ranked = sorted(mode.shape.items(), key=lambda item: -abs(item[1]))
    return [q for q, v in ranked if abs(v) >= share * abs(ranked[0][1])] if ranked else []


def describe_instability(modes: list[Mode]) -> str | None:
    """One line naming every unstable mode, its growth rate and where it is largest; None
    when all modes are stable."""
    parts = []
    for m in modes:
        if m.unstable:
            parts.append(f"mode {m.index} grows at σ = {m.growth_rate_per_s:.6g} 1/s "
                         f"({m.instability}), largest in "
                         f"{', '.join(largest_participation(m))}")
    return "; ".join(parts) if parts else None


def modal_analysis(M: np.ndarray, C: np.ndarray, K: np.ndarray,
                   coordinates: tuple[str, ...] | list[str]) -> list[Mode]:
    """Modes sorted by signed undamped ω²: negative-stiffness modes (fastest growth first),
    then rigid-body modes (at 0 Hz), then elastic modes by frequency."""
    coordinates = tuple(coordinates)
    n = len(coordinates)
    if n == 0:
        return []
    M, C, K = (_symmetric(np.asarray(x, dtype=float).reshape(n, n), name)
               for x, name in ((M, "mass"), (C, "damping"), (K, "stiffness")))
    pattern = (M != 0) | (C != 0) | (K != 0)
    count, labels = connected_components(pattern, directed=False)
    raw: list[_RawMode] = []
    for b in range(count):
        block = np.flatnonzero(labels == b)
        names = tuple(coordinates[i] for i in block)
        with np.errstate(all="ignore"):   # overflow and the like are checked for, not warned
            found = _block_modes(M[np.ix_(block, block)], C[np.ix_(block, block)],
                                 K[np.ix_(block, block)], names)
        for r in found:
            full = np.zeros(n)
            full[block] = r.shape
            raw.append(_RawMode(r.kind, r.omega, r.values, full))
    raw.sort(key=_sort_key)
    modes = []
    index = {q: i for i, q in enumerate(coordinates)}
    for i, r in enumerate(raw):
        shape = _normalised_shape(r.shape, coordinates, index)
        modes.append(_make_mode(i + 1, r, shape))
    return modes


# ---- one block ------------------------------------------------------------------------

@dataclass
class _RawMode:
    kind: str            # "negative", "rigid" or "elastic" (sign of the undamped ω²)
    omega: float         # undamped ω [rad/s] (elastic), √(−ω²) (negative), 0 (rigid)
    values: tuple        # (ω_n, ω_d, ζ, growth) [rad/s, rad/s, -, 1/s], None where absent
    shape: np.ndarray    # in the block's (or, once merged, all) original coordinates


def _sort_key(r: _RawMode):
    if r.kind == "negative":
        return (0, -r.omega)
    return (1, 0.0) if r.kind == "rigid" else (2, r.omega)


def _symmetric(A: np.ndarray, name: str) -> np.ndarray:
    if not np.all(np.isfinite(A)):
        raise ModalError(f"the {name} matrix has entries that are not finite numbers")
    # (halves first: no overflow near the largest double; symmetric entries kept exactly)
    return np.where(A == A.T, A, A / 2 + A.T / 2)


def _block_modes(M, C, K, names) -> list[_RawMode]:
    n = len(names)
    diag = np.diag(M)
    if not np.all(diag > 0):
        raise ModalError("the mass matrix is not positive definite", _worst(names, -diag))
    banded = banded_modes(M, C, K, GROWTH_TOLERANCE)  # long chains: no dense eigenproblem
    if banded is not None:
        return [_RawMode("elastic", w, v, shape) for w, v, shape in banded]
    # balance by powers of two (exact): unit diagonal mass, ψ = 2^-a φ
    _, e = np.frexp(diag)
    a = -(e // 2)
    Mt = np.ldexp(M, a[:, None] + a[None, :])
    Kh, ek = _normalised(K, a)
    Ch, ec = _normalised(C, a)

    # null space and inertia of K from its Jacobi scaling (each coordinate's own stiffness)
    own = np.abs(np.diag(K))
    rowmax = np.max(np.abs(K), axis=1)
    ref = np.where(own > 0, own, np.where(rowmax > 0, rowmax, 1.0))
    s = 1.0 / np.sqrt(ref)
    Kj = (K * s[:, None]) * s[None, :]
    kappa, V = np.linalg.eigh(Kj / 2 + Kj.T / 2)
    null = np.abs(kappa) <= RIGID_TOLERANCE
    negative = int(np.count_nonzero(kappa < -RIGID_TOLERANCE))
    r = int(np.count_nonzero(null))

    if r:
        Z = np.ldexp(V[:, null] * s[:, None], -a[:, None])  # null vectors, balanced coordinates
        Z /= np.max(np.abs(Z), axis=0)
        g, W = np.linalg.eigh(Z.T @ Mt @ Z)
        Zo = Z @ W / np.sqrt(g)  # M-orthonormal rigid shapes
        if r < n:
            Qf, _ = np.linalg.qr(Mt @ Zo, mode="complete")
            Q = Qf[:, r:]   # orthonormal basis of the M-orthogonal complement
    else:
        Zo = np.zeros((n, 0))
        Q = np.eye(n)
    mu = np.zeros(0)
    Psi = Zo
    if r < n:
        mu, Y = _elastic(Q.T @ Kh @ Q, Q.T @ Mt @ Q, negative, names)
        Psi = np.hstack([Zo, Q @ Y])
    kinds = ["rigid"] * r + ["negative"] * negative + ["elastic"] * (n - r - negative)
    w2 = np.concatenate([np.zeros(r), mu])  # ω² = w2 · 2^ek
    omega = [0.0 if k == "rigid" else _root(abs(m), ek) for k, m in zip(kinds, w2, strict=True)]
    shapes = np.ldexp(Psi, a[:, None])
    for k, w in zip(kinds, omega, strict=True):
        if not math.isfinite(w):
            raise ModalError(f"a natural frequency ({'√(−ω²)' if k == 'negative' else 'ω'}) "
                             "exceeds the range of double precision", names)
    values = _damped(Psi, Ch, ec, w2, ek, kinds, omega, names)
    return [_RawMode(k, w, v, shapes[:, i])
            for i, (k, w, v) in enumerate(zip(kinds, omega, values, strict=True))]


def _normalised(A: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, int]:
    """(Â, E) with A_ij·2^(a_i+a_j) = Â_ij·2^E and max |Â| in [1/2, 1); E = 0 for A = 0."""
    if not np.any(A):
        return np.zeros_like(A), 0
    mantissa, e = np.frexp(A)
    total = e + a[:, None] + a[None, :]
    E = int(np.max(total[A != 0]))
    return np.ldexp(mantissa, total - E), E


def _root(m: float, e: int) -> float:
    """√(m·2^e) without forming m·2^e."""
    return float(np.ldexp(math.sqrt(m * (2.0 if e % 2 else 1.0)), e // 2))


def _elastic(Kq, Mq, negative, names):
    """Eigenpairs of Kq y = μ Mq y (ascending μ, Yᵀ Mq Y = I) whose signs agree with the
    inertia of K: ``negative`` negative ones, then positive ones.

    When K is positive definite here and μ spans more than :data:`_GRADED`, the low modes
    come from the inverse problem Mq y = (1/μ) Kq y, where they are the largest
    eigenvalues: each μ from the problem that resolves it better (below or above the
    geometric mean of the range)."""
    Kq, Mq = Kq / 2 + Kq.T / 2, Mq / 2 + Mq.T / 2
    try:
        mu, Y = scipy.linalg.eigh(Kq, Mq)
    except (np.linalg.LinAlgError, ValueError):
        raise ModalError("the mass matrix is not positive definite", names) from None
    if negative == 0 and len(mu) > 1 and mu[0] < mu[-1] / _GRADED:
        try:
            nu, Yr = scipy.linalg.eigh(Mq, Kq)
        except (np.linalg.LinAlgError, ValueError):
            nu = None
        if nu is not None and np.all(nu > 0):
            nu, Yr = nu[::-1], Yr[:, ::-1]  # descending ν: the same order as ascending μ
            low = mu * mu < mu[-1] / nu[0]  # μ below the geometric mean of its range
            mu = np.where(low, 1.0 / nu, mu)
            Y = np.where(low[None, :], Yr / np.sqrt(nu)[None, :], Y)
    if np.any(mu[:negative] >= 0) or np.any(mu[negative:] <= 0) or not np.all(np.isfinite(mu)):
        raise ModalError("the stiffness spans too many decades: the sign of a mode's ω² is "
                         "below the rounding level of double precision", names)
    return mu, Y


_GRADED = 1e8  # μ_max/μ_min beyond which the low modes come from the inverse problem


def _worst(names, score) -> tuple[str, ...]:
    order = np.argsort(-np.asarray(score), kind="stable")
    return tuple(names[i] for i in order)


# ---- damping ----------------------------------------------------------------------------

def _damped(Psi, Ch, ec, w2, ek, kinds, omega, names):
    """Per mode (ω_n, ω_d, ζ, growth) in rad/s, 1/s; None where a quantity does not exist."""
    n = len(kinds)
    Cm = Psi.T @ Ch @ Psi
    Cm = Cm / 2 + Cm.T / 2
    noise = np.abs(Psi).T @ np.abs(Ch) @ np.abs(Psi)  # each entry's rounding scale
    Cm[np.abs(Cm) <= COUPLING_TOLERANCE * noise] = 0.0
    out: list[tuple | None] = [None] * n
    count, labels = connected_components(Cm != 0, directed=False)
    for g in range(count):
        group = np.flatnonzero(labels == g)
        if len(group) == 1:
            i = int(group[0])
            out[i] = _scalar(float(Cm[i, i]), ec, float(w2[i]), ek, kinds[i])
        else:
            for i, v in zip(group, _coupled(Cm[np.ix_(group, group)], ec, w2[group], ek,
                                             [kinds[i] for i in group],
                                             np.array([omega[i] for i in group]), names),
                            strict=True):
                out[i] = v
    for v in out:
        if v is not None and not all(x is None or math.isfinite(x) for x in v):
            raise ModalError("a damped eigenvalue exceeds the range of double precision",
                             names)
    return out


def _scalar(c: float, ec: int, w2: float, ek: int, kind: str) -> tuple:
    """λ² + c·2^ec λ + w2·2^ek = 0 of one uncoupled mode in closed form, through ω and
    ζ = c/(2ω) so that nothing overflows: ω_n = ω; complex λ = ω(−ζ ± i√(1−ζ²)); real
    λ = −ω(ζ ± |ζ|√(1−1/ζ²)); with negative stiffness (ω² = −w²) the positive root."""
    if kind == "rigid":   # roots 0 and −c: grows when the damping is negative
        return (0.0, None, None, None) if c >= 0 else (None, None, None,
                                                         float(np.ldexp(-c, ec)))
    w = _root(abs(w2), ek)
    if c == 0.0:
        return (w, w, 0.0, None) if kind == "elastic" else (None, None, None, w)
    wm, we = np.frexp(w)
    ratio = float(np.ldexp(c / wm, ec - int(we)))  # c/ω (= 2ζ), never formed as c·2^ec
    if kind == "negative":
        x = math.hypot(ratio, 2.0)
        return (None, None, None, w * (2.0 / (ratio + x) if ratio >= 0 else (x - ratio) / 2))
    zeta = ratio / 2
    if abs(zeta) < 1:
        growth = -zeta * w if zeta < -GROWTH_TOLERANCE else None
        return (w, w * math.sqrt((1 - zeta) * (1 + zeta)), zeta, growth)
    # overdamped: roots −ω(ζ ± |ζ|√(1 − 1/ζ²)); the one of larger modulus grows if ζ ≤ −1
    growth = -zeta * w * (1 + math.sqrt(1 - 1 / zeta / zeta)) if zeta < 0 else None
    return (w, None, zeta, growth)


def _coupled(Cm, ec, w2, ek, kinds, omega, names) -> list[tuple]:
    """Modes coupled by non-proportional damping. Every rigid-body mode contributes λ = 0
    (its position); the other eigenvalues are those of the first-order form in the elastic
    positions and all velocities, scaled by λ = 2^g ν, each refined by Newton's method on
    the quadratic λ² + λ ΦᵀCΦ + diag(ω²) itself (whose condition, unlike the first-order
    form's, does not grow with the spread of the damping), then assigned to the undamped
    modes by MAC."""
    m = len(kinds)
    rigid = np.array([k == "rigid" for k in kinds])
    el, rg = np.flatnonzero(~rigid), np.flatnonzero(rigid)
    ne = len(el)
    nonzero = np.abs(w2[el])
    if nonzero.size and np.any(nonzero):
        g = -((-(_exponent(float(np.max(nonzero))) + ek)) // 2)
    else:
        g = _exponent(float(np.max(np.abs(Cm)))) + ec
    velocities = np.concatenate([el, rg])
    with np.errstate(over="ignore"):
        Ws = np.ldexp(w2, ek - 2 * g)
        Cs = np.ldexp(Cm, ec - g)
    size = 2 * ne + len(rg)
    A = np.zeros((size, size))
    A[:ne, ne:2 * ne] = np.eye(ne)
    A[ne:2 * ne, :ne] = -np.diag(Ws[el])
    A[ne:, ne:] = -Cs[np.ix_(velocities, velocities)]
    if not np.all(np.isfinite(A)):
        raise ModalError("damping and stiffness differ by more decades than double "
                         "precision spans", names)
    # balanced (as LAPACK does): the error estimate ε‖B‖κ(ν) of the matrix actually solved
    B, T = scipy.linalg.matrix_balance(A, permute=False)
    nu, left, balanced = scipy.linalg.eig(B, left=True, right=True)
    scaling = np.diag(T)  # without permutation the balancing is a diagonal scaling
    right = scaling[:, None] * balanced
    dot = np.abs(np.einsum("ij,ij->j", np.conj(left), right))
    lengths = np.linalg.norm(left, axis=0) * np.linalg.norm(balanced, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        first = _ERROR_FACTOR * _EPS * np.linalg.norm(B) * np.where(dot > 0, lengths / dot,
                                                                   np.inf)
    # each eigenvalue as λ = τ·2^e (|τ| ~ 1), with its relative error estimate; Newton
    # steps only where the first-order estimate is not already far inside the limit (each
    # costs a dense solve: doing it for every mode of a long chain was O(m⁴))
    c_norm = float(np.linalg.norm(Cm, 2)) if Cm.size else 0.0
    c_top = float(np.max(np.abs(Cm))) if Cm.size else 0.0
    taus, exps, errs, shapes = [], [], [], []
    for k in range(size):
        x = np.zeros(m, dtype=complex)
        x[el] = right[:ne, k]
        x[rg] = right[2 * ne:, k] / nu[k] if nu[k] != 0 else right[2 * ne:, k]
        if abs(nu[k]) <= first[k] or not np.any(x):
            taus.append(0j), exps.append(0), errs.append(0.0), shapes.append(x)
            continue   # zero (an undamped rigid-body combination)
        iterate = not first[k] <= REFINE_BELOW * abs(nu[k])
        tau, e, x, err = _refine(complex(nu[k]), g, x, Cm, ec, w2, ek, c_norm, c_top, iterate)
        taus.append(tau), exps.append(e), errs.append(err), shapes.append(x)
    for _ in rg:       # the rigid-body positions
        taus.append(0j), exps.append(0), errs.append(0.0), shapes.append(None)
    tau, exps, errs = np.array(taus), np.array(exps), np.array(errs)
    zero = tau == 0
    modulus = np.abs(tau)
    oscillatory = ~zero & (tau.imag > errs * modulus)
    real = zero | (np.abs(tau.imag) <= errs * modulus)

    cross = np.zeros((m, len(tau)))
    for k, x in enumerate(shapes):
        if x is not None:
            cross[:, k] = np.abs(x) ** 2 / max(float(np.sum(np.abs(x) ** 2)), 1e-300)
    with np.errstate(over="ignore", under="ignore"):
        state = np.ldexp(modulus, exps - g)
    penalty = _freq_penalty(np.asarray(omega)[:, None] / float(np.ldexp(1.0, g)),
                            state[None, :])
    cost = 1.0 - cross + penalty
    positions = [int(k) for k in np.flatnonzero([x is None for x in shapes])]

    def value(k: int) -> float:   # the real eigenvalue k, as a float [1/s]
        return float(np.ldexp(tau[k].real, int(exps[k])))

    def resolved(k: int, limit: float = ACCURACY_LIMIT) -> int:
        """k, when its estimated relative error is within limit (a reported figure), else
        a ModalError."""
        if not zero[k] and not errs[k] <= limit:
            raise ModalError("the damped modes cannot be resolved in double precision (the "
                             "damping spans too many decades against the stiffness)", names)
        return k

    def grows(k: int) -> bool:
        return bool(tau[k].real > max(GROWTH_TOLERANCE, errs[k]) * modulus[k])

    result: list[tuple | None] = [None] * m
    pairs = np.flatnonzero(oscillatory)
    # a complex λ needs xᴴKx > 0: negative-stiffness modes take real eigenvalues only
    free = [int(i) for i in el if kinds[i] != "negative"]
    if len(pairs) > len(free):
        raise ModalError("the damped eigenvalues cannot be paired with the modes", names)
    if len(pairs):
        rows, cols = linear_sum_assignment(cost[np.ix_(free, pairs)])
        for i, c in zip(rows, cols, strict=True):
            k = resolved(int(pairs[c]))
            wn = float(np.ldexp(modulus[k], int(exps[k])))
            growth = value(k) if grows(k) else None
            result[free[i]] = (wn, float(np.ldexp(tau[k].imag, int(exps[k]))),
                               float(-tau[k].real / modulus[k]), growth)
    rest = [i for i in range(m) if result[i] is None]
    slots = [i for i in rest for _ in range(1 if rigid[i] else 2)]
    reals = [int(k) for k in np.flatnonzero(real) if k not in positions]
    if len(reals) != len(slots):
        raise ModalError("the damped eigenvalues cannot be paired with the modes", names)
    got: dict[int, list[int]] = {i: [] for i in rest}
    # each negative-stiffness mode has a growing real eigenvalue (as many as K has negative
    # eigenvalues when C ≥ 0): those go to them first
    negative = [i for i in rest if kinds[i] == "negative"]
    growing = [k for k in reals if grows(k)]
    if negative and len(growing) >= len(negative):
        rows, cols = linear_sum_assignment(cost[np.ix_(negative, growing)])
        for r, c in zip(rows, cols, strict=True):
            got[negative[r]].append(growing[c])
            slots.remove(negative[r])
            reals.remove(growing[c])
    if slots:
        rows, cols = linear_sum_assignment(cost[np.ix_(slots, reals)])
        for r, c in zip(rows, cols, strict=True):
            got[slots[r]].append(reals[c])
    for i in rest:
        ks = got[i]
        for k in ks:   # a rigid-body mode reports a number only when it grows: its sign
            resolved(k, ACCURACY_LIMIT if not rigid[i] or grows(k) else 0.5)
        growing = [k for k in ks if grows(k)]
        growth = max(value(k) for k in growing) if growing else None
        if rigid[i]:
            result[i] = (0.0, None, None, None) if growth is None else (None, None, None,
                                                                         growth)
            continue
        ka, kb = ks
        product = tau[ka].real * tau[kb].real
        if zero[ka] or zero[kb] or product <= 0 or kinds[i] == "negative":
            if growth is None:
                raise ModalError("the damped modes cannot be resolved in double precision",
                                 names)
            result[i] = (None, None, None, growth)
            continue
        wn = _root(abs(product), int(exps[ka] + exps[kb]))
        _, we = np.frexp(wn)
        zeta = -sum(float(np.ldexp(tau[k].real / np.frexp(wn)[0], int(exps[k] - we)))
                    for k in ks) / 2
        result[i] = (wn, None, zeta, growth)
    return result


def _exponent(x: float) -> int:
    return int(np.frexp(x)[1])


def _refine(nu: complex, g: int, x: np.ndarray, Cm, ec, w2, ek, c_norm: float,
            c_top: float, iterate: bool = True):
    """Newton's method on (λ² I + λ C + W) x = 0 from λ = ν·2^g, in the eigenvalue's own
    scale λ = τ·2^e (the coefficients normalised to at most 1, as exact powers of two);
    without ``iterate`` only the error estimate of ν itself. ``c_norm``, ``c_top``: ‖ΦᵀCΦ‖₂
    and max |ΦᵀCΦ|.
    Returns (τ, e, x, relative error estimate κ·max(η, 16ε)) with the condition
    κ = (|τ|²α₂ + |τ|‖α₁‖ + ‖α₀‖)‖x‖² / (|τ| |xᵀ(2τα₂ + α₁)x|) and backward error η."""
    m = len(x)
    e = _exponent(abs(nu)) + g
    top_c = _exponent(c_top) + ec if c_top > 0 else -10**6
    top_w = _exponent(float(np.max(np.abs(w2)))) + ek if np.any(w2) else -10**6
    D = max(0, top_c - e, top_w - 2 * e)
    a2 = float(np.ldexp(1.0, -D))
    a1 = np.ldexp(Cm, ec - e - D) if iterate else None
    a0 = np.ldexp(w2, ek - 2 * e - D)
    scale = float(np.ldexp(1.0, _exponent(abs(nu))))
    tau = complex(nu.real / scale, nu.imag / scale)
    j = int(np.argmax(np.abs(x)))
    x = x / x[j]
    unit = np.zeros(m + 1, dtype=complex)
    unit[j] = 1.0
    identity = np.eye(m) if iterate else None
    for _ in range(8 if iterate else 0):
        P = a2 * tau * tau * identity + tau * a1 + np.diag(a0)
        J = np.zeros((m + 1, m + 1), dtype=complex)
        J[:m, :m] = P
        J[:m, m] = (2 * a2 * tau * identity + a1) @ x
        J[m] = unit
        try:
            step = np.linalg.solve(J, -np.concatenate([P @ x, [0.0]]))
        except np.linalg.LinAlgError:
            break
        if not np.all(np.isfinite(step)):
            break
        x, tau = x + step[:m], tau + step[m]
        if abs(step[m]) <= 2 * _EPS * abs(tau):
            break
    # α₁x as ΦᵀCΦ·x scaled by its power of two, exactly as ldexp(ΦᵀCΦ)·x (no m×m temporary)
    a1x = np.ldexp(Cm @ x.real, ec - e - D) + 1j * np.ldexp(Cm @ x.imag, ec - e - D)
    residual = a2 * tau * tau * x + tau * a1x + a0 * x
    # perturbations: normwise in I and ΦᵀCΦ (computed by a transformation), entrywise in
    # diag(ω²) (each ω² from its own eigenproblem, rigid-body zeros exact)
    length = float(np.linalg.norm(x))
    dense = (a2 * abs(tau) ** 2 + abs(tau) * float(np.ldexp(c_norm, ec - e - D))) * length
    eta = float(np.linalg.norm(residual)) / (dense + float(np.linalg.norm(np.abs(a0)
                                                                          * np.abs(x))))
    slope = abs(x @ (2 * a2 * tau * x + a1x)) * abs(tau)
    terms = dense * length + float(np.sum(np.abs(a0) * np.abs(x) ** 2))
    kappa = terms / slope if slope > 0 else np.inf
    moved = abs(tau - complex(nu.real / scale, nu.imag / scale)) / abs(tau) if tau else np.inf
    err = kappa * max(eta, _ERROR_FACTOR * _EPS) if moved <= 0.5 else np.inf
    return tau, e, x, float(err)


def _freq_penalty(w_undamped: np.ndarray, w_state: np.ndarray) -> np.ndarray:
    """A small tie-breaker between modes of equal MAC (degenerate shapes): relative
    frequency distance, scaled well below the MAC's range."""
    top = np.maximum(w_undamped, w_state)
    return 1e-3 * np.divide(np.abs(w_undamped - w_state), top, out=np.zeros(np.broadcast(
        w_undamped, w_state).shape), where=top > 0)


# ---- results ----------------------------------------------------------------------------

def _make_mode(index: int, r: _RawMode, shape: dict[str, float]) -> Mode:
    wn, wd, zeta, growth = r.values
    hz = 1 / (2 * math.pi)
    if r.kind == "negative":
        sigma = float(growth if growth is not None else r.omega)
        return Mode(index, None, None, None, None, shape, True, sigma, "negative stiffness")
    if r.kind == "rigid":
        if growth is not None:
            return Mode(index, None, None, None, None, shape, True, float(growth),
                        "negative damping")
        return Mode(index, 0.0, None, None, 0.0, shape)
    return Mode(index, float(r.omega * hz), None if wd is None else float(wd * hz),
                None if zeta is None else float(zeta), None if wn is None else float(wn * hz),
                shape, growth is not None, None if growth is None else float(growth),
                "negative damping" if growth is not None else None)


class Shape(Mapping):
    """A mode shape as a read-only mapping coordinate → component, over one array (a
    dict per mode of a 2,000-coordinate chain was 4 million entries). Compares equal to a
    dict with the same items."""

    __slots__ = ("_index", "_names", "_values")

    def __init__(self, names: tuple[str, ...], index: dict[str, int], values: np.ndarray):
        self._names, self._index, self._values = names, index, values

    def __getitem__(self, coordinate: str) -> float:
        return float(self._values[self._index[coordinate]])

    def __iter__(self):
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)

    def __repr__(self) -> str:
        return repr(dict(self))


def _normalised_shape(v: np.ndarray, coordinates: tuple[str, ...],
                      index: dict[str, int]) -> Shape:
    peak = float(np.max(np.abs(v)))
    if peak == 0.0:
        return Shape(coordinates, index, np.zeros(len(coordinates)))
    lead = int(np.flatnonzero(np.abs(v) >= peak * (1 - 1e-9))[0])
    v = np.clip(v / v[lead], -1.0, 1.0)  # near-ties may exceed the lead by an ulp
    return Shape(coordinates, index, v + 0.0)  # (+ 0.0: no negative zeros)
