"""Small numeric routines that more than one stage needs (the symbolic reduction's check
and the runtime's share the mass-matrix test)."""

from __future__ import annotations

import numpy as np

from .constants import MASS_PIVOT_TOLERANCE


def mass_pivots(M: np.ndarray) -> np.ndarray:
    """For a batch of symmetric matrices (·, n, n): the index of the first coordinate whose
    Cholesky pivot fails the MASS_PIVOT_TOLERANCE test, or −1 where M factors."""
    M = np.asarray(M, dtype=float)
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
