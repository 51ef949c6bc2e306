"""Helpers of the facade for the frequency-domain analyses: option checks and the pieces
that join the compiler's symbolic results to the runtime's numeric analyses."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .core.errors import UsageError
from .core.lazy import lazy

if TYPE_CHECKING:
    from .runtime.modal import Mode

np = lazy("numpy")  # imported on first use: `ptmc --help` needs none


def check_count(value: int | None, option: str) -> None:
    """A count option (``--max-modes``, ``--peaks``) must be a positive integer."""
    if value is not None and value < 1:
        raise UsageError(f"{option} must be a positive integer, not {value}")


def transformation(model, state: str | None) -> np.ndarray:
    """T of ``state`` as a float array (full coordinates × reduced coordinates)."""
    from .core.ir import evaluate
    reduced = model.reduced(state)
    values = model.system.values()
    index = {q: j for j, q in enumerate(reduced.coordinates)}
    T = np.zeros((len(reduced.full_coordinates), len(reduced.coordinates)))
    for i, q in enumerate(reduced.full_coordinates):
        for s, c in reduced.T[q].items():
            T[i, index[s]] = evaluate(c, values)
    return T


def node_shapes(model, state: str | None, modes: list[Mode]) -> tuple[list[str], np.ndarray]:
    """(nodes in declaration order, one row per mode: the amplitude of every node, the
    eliminated ones through q = T q_r, normalised to a largest |amplitude| of 1 and
    positive there)."""
    reduced = model.reduced(state)
    T = transformation(model, state)
    rows = []
    for m in modes:
        full = T @ np.array([m.shape[q] for q in reduced.coordinates])
        peak = float(np.max(np.abs(full))) if full.size else 0.0
        if peak > 0:
            lead = int(np.flatnonzero(np.abs(full) >= peak * (1 - 1e-9))[0])
            full = full / full[lead]
        rows.append(full + 0.0)
    return list(reduced.full_coordinates), np.array(rows).reshape(len(modes), -1)
