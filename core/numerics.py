"""Small numeric routines that more than one stage needs (the symbolic reduction's check
and the runtime's share the mass-matrix test)."""

from __future__ import annotations

import numpy as np

from .constants import MASS_PIVOT_TOLERANCE


def mass_pivots(M: np.ndarray) -> np.ndarray:
    """For a batch of symmetric matrices (·, n, n): the index of the first coordinate whose
    Cholesky pivot fails the MASS_PIVOT_TOLERANCE test, or −1 where M factors."""
    M = np.asarray(M, dtype=float)
    fast = _factored(M)
    if fast is not None:
        return fast
    L = np.zeros_like(M)
    bad = np.full(M.shape[0], -1)
    with np.errstate(all="ignore"):
        for a in range(M.shape[1]):
            for b in range(a + 1):
                acc = M[:, a, b] - np.sum(L[:, a, :b] * L[:, b, :b], axis=1)
                if b < a:
                    L[:, a, b] = acc / L[:, b, b]
                    continue
                fails = ~(acc > MASS_PIVOT_TOLERANCE * M[:, a, a]) & (bad < 0)
                bad[fails] = a
                L[:, a, a] = np.sqrt(np.where(acc > 0, acc, 1.0))  # (failed: keep finite)
    return bad


def _factored(M: np.ndarray) -> np.ndarray | None:
    """All −1 when LAPACK's Cholesky factors every member with every pivot L_aa² above the
    tolerance (the common case, in O(n³/3) flops instead of the loop's n² array calls);
    None when the loop must find the failing coordinate."""
    if M.shape[1] == 0:
        return np.full(M.shape[0], -1)
    diagonal = np.diagonal(M, axis1=1, axis2=2)
    with np.errstate(all="ignore"):
        if not np.all(np.isfinite(M)) or not np.all(diagonal > 0):
            return None
        # scaled to unit diagonal, so that no pivot overflows or underflows (the test is
        # relative to each coordinate's own entry, which scaling by D^-1/2 keeps)
        s = 1.0 / np.sqrt(diagonal)
        try:
            L = np.linalg.cholesky(M * s[:, :, None] * s[:, None, :])
        except np.linalg.LinAlgError:
            return None
    pivots = np.diagonal(L, axis1=1, axis2=2) ** 2
    return np.full(M.shape[0], -1) if np.all(pivots > MASS_PIVOT_TOLERANCE) else None
