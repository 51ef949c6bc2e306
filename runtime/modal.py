"""Free-vibration analysis of M q̈ + C q̇ + K q = 0 in reduced coordinates.

Undamped: the generalized symmetric eigenproblem K φ = ω² M φ gives natural frequencies
f = ω/2π [Hz] and mode shapes. Modes with ω² below a relative tolerance are rigid-body
modes and reported at exactly 0 Hz.

Damped: the eigenvalues λ of the first-order form [[0, I], [−M⁻¹K, −M⁻¹C]]. Each undamped
mode is matched to a complex pair (or two real eigenvalues) by the modal assurance
criterion, so that frequencies and damping ratios stay paired with their shapes even under
heavy, non-proportional damping. For a complex pair: ω_n = |λ|, ζ = −Re λ/|λ|, damped
frequency Im λ/2π. For two real eigenvalues (overdamped, not oscillatory): ω_n = √(λ₁λ₂),
ζ = −(λ₁+λ₂)/(2ω_n) ≥ 1 and no damped frequency; a rigid-body mode has neither.

Shapes are normalised so that the largest |component| is 1 and that component is positive
(the first one in coordinate order when several tie).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from scipy.optimize import linear_sum_assignment

RIGID_TOLERANCE = 1e-10  # ω² relative to the largest ω² (or to ‖M⁻¹K‖ when all are tiny)


@dataclass(frozen=True)
class Mode:
    """One mode. Frequencies in Hz; ``None`` where a quantity does not exist."""

    index: int
    frequency_hz: float
    damped_frequency_hz: float | None
    damping_ratio: float | None
    natural_frequency_hz: float  # |λ|/2π of the damped system (= frequency_hz if undamped)
    shape: dict[str, float]

    @property
    def rigid(self) -> bool:
        return self.frequency_hz == 0.0

    def as_dict(self) -> dict:
        return {
            "index": self.index,
            "frequency_hz": self.frequency_hz,
            "damped_frequency_hz": self.damped_frequency_hz,
            "damping_ratio": self.damping_ratio,
            "natural_frequency_hz": self.natural_frequency_hz,
            "shape": dict(self.shape),
        }


def modal_analysis(M: np.ndarray, C: np.ndarray, K: np.ndarray,
                   coordinates: tuple[str, ...] | list[str]) -> list[Mode]:
    """Modes sorted by undamped frequency, rigid-body modes first (at 0 Hz)."""
    n = len(coordinates)
    if n == 0:
        return []
    M, C, K = (np.asarray(x, dtype=float) for x in (M, C, K))
    w2, phi = scipy.linalg.eigh((K + K.T) / 2, (M + M.T) / 2)
    scale = max(float(np.max(np.abs(w2))), 0.0)
    rigid = np.abs(w2) <= RIGID_TOLERANCE * scale if scale > 0 else np.ones(n, bool)
    omega = np.where(rigid, 0.0, np.sqrt(np.clip(w2, 0.0, None)))
    order = np.argsort(omega, kind="stable")
    omega, phi, rigid = omega[order], phi[:, order], rigid[order]

    damped = _damped_properties(M, C, K, phi, omega, rigid)
    modes = []
    for i in range(n):
        fn, fd, zeta = damped[i]
        modes.append(Mode(i + 1, float(omega[i] / (2 * np.pi)), fd, zeta, fn,
                          _normalised_shape(phi[:, i], coordinates)))
    return modes


def _normalised_shape(v: np.ndarray, coordinates) -> dict[str, float]:
    peak = float(np.max(np.abs(v)))
    if peak == 0.0:
        return {q: 0.0 for q in coordinates}
    lead = int(np.flatnonzero(np.abs(v) >= peak * (1 - 1e-9))[0])
    v = v / v[lead]
    return {q: float(x) + 0.0 for q, x in zip(coordinates, v, strict=True)}


def _damped_properties(M, C, K, phi, omega, rigid):
    """For each undamped mode: (natural frequency Hz, damped frequency Hz or None, ζ or None)."""
    n = M.shape[0]
    if not np.any(C):
        return [(float(w / (2 * np.pi)), None if r else float(w / (2 * np.pi)),
                 None if r else 0.0) for w, r in zip(omega, rigid, strict=True)]
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    lam, vec = np.linalg.eig(A)
    u = vec[:n, :]
    size = max(float(np.max(np.abs(lam))), 1e-300)
    # A rigid-body mode gives a (nearly defective) double eigenvalue at 0 whose computed
    # values may carry a tiny spurious imaginary part: treat tiny eigenvalues as real.
    tol = 1e-7 * size
    tiny = np.abs(lam) <= tol
    oscillatory = (lam.imag > tol) & ~tiny
    real = (np.abs(lam.imag) <= tol) | tiny

    # Modal assurance criterion of every undamped shape against every state-space shape,
    # mass-weighted: |φᵀMu|² / ((φᵀMφ)(uᴴMu)).
    cross = np.abs(phi.T @ M @ u) ** 2
    norms = np.outer(np.einsum("ij,ik,kj->j", phi, M, phi),
                     np.real(np.einsum("ij,ik,kj->j", np.conj(u), M, u)))
    mac_table = np.divide(cross, norms, out=np.zeros_like(cross), where=norms > 0)
    penalty = _freq_penalty(omega[:, None], np.abs(lam)[None, :])

    result: list[tuple[float, float | None, float | None] | None] = [None] * n
    pairs = np.flatnonzero(oscillatory)
    free = [i for i in range(n) if not rigid[i]]
    if len(pairs):
        cost = (1.0 - mac_table + penalty)[np.ix_(free, pairs)]
        rows, cols = linear_sum_assignment(cost)
        for i, c in zip(rows, cols, strict=True):
            lk = lam[pairs[c]]
            wn = abs(lk)
            result[free[i]] = (wn / (2 * np.pi), lk.imag / (2 * np.pi), -lk.real / wn)
    free = [i for i in range(n) if result[i] is None]
    reals = np.flatnonzero(real)
    if free:
        slots = [i for i in free for _ in range(2)]
        cost = (1.0 - mac_table + penalty)[np.ix_(slots, reals)]
        rows, cols = linear_sum_assignment(cost)
        got: dict[int, list[float]] = {i: [] for i in free}
        for r, c in zip(rows, cols, strict=True):
            got[slots[r]].append(float(lam[reals[c]].real))
        for i, (la, lb) in ((i, got[i]) for i in free):
            product = la * lb
            if rigid[i] or product <= (1e-10 * size) ** 2:
                result[i] = (0.0, None, None)
            else:
                wn = float(np.sqrt(product))
                result[i] = (wn / (2 * np.pi), None, -(la + lb) / (2 * wn))
    return [tuple(float(x) if x is not None else None for x in r) for r in result]


def _freq_penalty(w_undamped: np.ndarray, w_state: np.ndarray) -> np.ndarray:
    """A small tie-breaker between modes of equal MAC (degenerate shapes): relative
    frequency distance, scaled well below the MAC's range."""
    top = np.maximum(w_undamped, w_state)
    return 1e-3 * np.divide(np.abs(w_undamped - w_state), top, out=np.zeros(np.broadcast(
        w_undamped, w_state).shape), where=top > 0)
