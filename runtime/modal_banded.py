"""Free vibration of long chains: the banded path of :mod:`.modal`.

A block of at least :data:`BANDED_FROM` coordinates with a diagonal mass matrix and
stiffness and damping of bandwidth at most :data:`MAX_BANDWIDTH` (a chain of inertias, a
lumped shaft line) is solved without any dense eigenproblem:

- undamped: K̃ = D^-1/2 K D^-1/2 (D = M, diagonal) keeps K's bandwidth; LAPACK's banded
  symmetric solver gives ω² and the shapes φ = D^-1/2 y (M-orthonormal) in O(n²·b) instead
  of the O(n³) of a dense one. The path is taken only when the Jacobi-scaled stiffness is
  clearly positive definite (no rigid-body or negative-stiffness mode: those, and graded
  spectra, take the dense path with its careful null-space logic);
- damped: each mode's eigenvalue of (λ²M + λC + K) x = 0 by Rayleigh-functional inverse
  iteration from its undamped shape: x ← (λ²M + λC + K)⁻¹(2λM + C)x, λ ← the root of
  xᵀ(λ²M + λC + K)x = 0 nearest the last one (complex-symmetric, so xᵀ, not xᴴ), one
  banded solve per step. The start is the root of the undamped shape's own quadratic.

Every result is checked, not trusted: the residual of the eigenpair, that it still looks
like the mode it started from (M-weighted MAC ≥ :data:`MIN_MAC`) and that no two modes
found the same eigenvalue; any failure (an overdamped start, no convergence) returns None
and the dense path of :mod:`.modal` decides instead.
"""

from __future__ import annotations

import cmath

import numpy as np
import scipy.linalg

BANDED_FROM = 200      # coordinates from which a banded block avoids dense eigenproblems
MAX_BANDWIDTH = 8      # half-bandwidth of K and C up to which it does
MIN_MAC = 0.5          # a damped shape must keep this M-weighted MAC with its start
_POSITIVE = 1e-9       # smallest eigenvalue of the Jacobi-scaled K the path accepts
_GRADED = 1e8          # ω² spread beyond which the dense path's inverse problem is needed
_ITERATIONS = 40
_EPS = float(np.finfo(float).eps)


def bandwidth(*matrices: np.ndarray) -> int:
    """The largest |i − j| of a nonzero entry in any of the matrices."""
    width = 0
    for A in matrices:
        i, j = np.nonzero(A)
        if i.size:
            width = max(width, int(np.max(np.abs(i - j))))
    return width


def _lower_band(A: np.ndarray, b: int) -> np.ndarray:
    """LAPACK's lower symmetric band storage: band[i − j, j] = A[i, j] for i ≥ j."""
    n = len(A)
    band = np.zeros((b + 1, n))
    for k in range(b + 1):
        band[k, :n - k] = np.diagonal(A, -k)
    return band


def _full_band(A: np.ndarray, b: int) -> np.ndarray:
    """LAPACK's general band storage with b sub- and super-diagonals: band[b + i − j, j]."""
    n = len(A)
    band = np.zeros((2 * b + 1, n))
    for k in range(-b, b + 1):
        d = np.diagonal(A, k)
        if k >= 0:
            band[b - k, k:] = d
        else:
            band[b - k, :n + k] = d
    return band


def banded_modes(M: np.ndarray, C: np.ndarray, K: np.ndarray, growth_tolerance: float
                 ) -> list[tuple[float, tuple, np.ndarray]] | None:
    """Per mode, in ascending frequency: (ω [rad/s], (ω_n, ω_d, ζ, growth), shape), or
    None when the block does not qualify or a check fails (see the module docstring).
    A mode grows when Re λ > growth_tolerance·|λ|."""
    n = len(M)
    mass = np.diag(M)
    if n < BANDED_FROM or np.count_nonzero(M) != np.count_nonzero(mass):
        return None
    b = bandwidth(C, K)
    own = np.diag(K)
    if b > MAX_BANDWIDTH or not np.all(mass > 0) or not np.all(own > 0):
        return None
    with np.errstate(all="ignore"):
        s = 1.0 / np.sqrt(own)
        jacobi = _lower_band(K * s[:, None] * s[None, :], b)
        try:
            smallest = scipy.linalg.eig_banded(jacobi, lower=True, eigvals_only=True,
                                               select="i", select_range=(0, 0))
        except (np.linalg.LinAlgError, ValueError):
            return None
        if not smallest[0] > _POSITIVE:
            return None
        r = 1.0 / np.sqrt(mass)
        try:
            mu, Y = scipy.linalg.eig_banded(_lower_band(K * r[:, None] * r[None, :], b),
                                            lower=True)
        except (np.linalg.LinAlgError, ValueError):
            return None
    if not (mu[0] > 0 and mu[-1] < _GRADED * mu[0] and np.all(np.isfinite(mu))):
        return None
    shapes = Y * r[:, None]
    omega = np.sqrt(mu)
    if not np.any(C):
        return [(float(w), (float(w), float(w), 0.0, None), shapes[:, i])
                for i, w in enumerate(omega)]
    values = _damped(M, C, K, shapes, b, growth_tolerance)
    if values is None:
        return None
    return [(float(w), v, shapes[:, i]) for i, (w, v) in enumerate(zip(omega, values,
                                                                          strict=True))]


class _Band:
    """A banded matrix in LAPACK's general band storage, and its product with a vector."""

    def __init__(self, A: np.ndarray, b: int):
        self.b, self.data = b, _full_band(A, b)

    def __matmul__(self, x: np.ndarray) -> np.ndarray:
        b, n = self.b, len(x)
        y = self.data[b] * x
        for k in range(1, b + 1):   # A[i, i + k] = data[b - k, i + k], A[i + k, i] likewise
            y[:n - k] += self.data[b - k, k:] * x[k:]
            y[k:] += self.data[b + k, :n - k] * x[:n - k]
        return y


def _damped(M, C, K, shapes, b, growth_tolerance) -> list[tuple] | None:
    """(ω_n, ω_d, ζ, growth) per mode by Rayleigh-functional inverse iteration, or None."""
    Ms, Cs, Ks = (_Band(A, b) for A in (M, C, K))
    Mb, Cb, Kb = Ms.data, Cs.data, Ks.data
    gbsv = scipy.linalg.get_lapack_funcs("gbsv", dtype=complex)
    work = np.zeros((3 * b + 1, len(M)), dtype=complex)  # gbsv's storage: b rows on top
    scale = (float(np.max(np.abs(M))), float(np.max(np.sum(np.abs(C), axis=1))),
             float(np.max(np.sum(np.abs(K), axis=1))))
    found = []
    for i in range(shapes.shape[1]):
        phi = shapes[:, i]
        lam = _start(phi @ (Ms @ phi), phi @ (Cs @ phi), phi @ (Ks @ phi))
        if lam is None:
            return None
        x = phi.astype(complex)
        for _ in range(_ITERATIONS):
            work[b:] = lam * lam * Mb + lam * Cb + Kb
            _, _, y, info = gbsv(b, b, work, 2 * lam * (Ms @ x) + Cs @ x,
                                 overwrite_ab=True, overwrite_b=True)
            if info != 0 or not np.all(np.isfinite(y)):   # singular at λ: converged
                break
            x = y / y[int(np.argmax(np.abs(y)))]
            new = _nearest(x @ (Ms @ x), x @ (Cs @ x), x @ (Ks @ x), lam)
            done = abs(new - lam) <= 4 * _EPS * abs(new)
            lam = new
            if done:
                break
        Mx, Cx, Kx = Ms @ x, Cs @ x, Ks @ x
        residual = np.max(np.abs(lam * lam * Mx + lam * Cx + Kx))
        size = (abs(lam) ** 2 * scale[0] + abs(lam) * scale[1] + scale[2]) * np.max(np.abs(x))
        mac = abs(phi @ Mx) ** 2 / ((phi @ (Ms @ phi)) * float(np.real(np.conj(x) @ Mx)))
        if not (residual <= 1e3 * _EPS * size and mac >= MIN_MAC and lam.imag > 0):
            return None
        found.append(complex(lam))
    lams = np.array(found)
    order = np.argsort(lams.imag)
    gaps = np.abs(np.diff(lams[order]))
    if gaps.size and not np.all(gaps > 1e-10 * np.abs(lams[order][1:])):
        return None   # two modes found the same eigenvalue
    out = []
    for lam in lams:
        modulus = abs(lam)
        growth = float(lam.real) if lam.real > growth_tolerance * modulus else None
        out.append((float(modulus), float(lam.imag), float(-lam.real / modulus), growth))
    return out


def _start(a: float, c: float, k: float) -> complex | None:
    """The root with Im > 0 of a·λ² + c·λ + k = 0 (None when both roots are real)."""
    disc = c * c - 4 * a * k
    if not disc < 0:
        return None
    return complex(-c / (2 * a), np.sqrt(-disc) / (2 * a))


def _nearest(a: complex, c: complex, k: complex, last: complex) -> complex:
    """The root of a·λ² + c·λ + k = 0 nearest ``last``."""
    root = cmath.sqrt(c * c - 4 * a * k)
    roots = ((-c + root) / (2 * a), (-c - root) / (2 * a))
    return min(roots, key=lambda z: abs(z - last))
