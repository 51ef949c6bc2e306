"""What can go wrong while a simulation runs, as one family of exceptions.

Every runtime failure is a :class:`SimulationError` (exit status 1 in the CLI). It says when
(``time`` [s]), where (``element``: the element whose declaration the CLI points at;
``schedule``: the index of the scheduled action that caused it; ``component``: the state
component, e.g. ``wheel.w``) and why (the message). ``results`` holds the rows computed
before the failure (a :class:`~ptmc.runtime.results.Results`), or None when there are none.
"""

from __future__ import annotations

from typing import Any


class SimulationError(RuntimeError):
    """A simulation could not be set up or run (the message names the node or element)."""

    def __init__(self, message: str, element: str | None = None, *,
                 schedule: int | None = None, time: float | None = None,
                 component: str | None = None):
        super().__init__(message)
        self.element = element
        self.schedule = schedule
        self.time = time
        self.component = component
        self.results: Any = None  # the rows computed before the failure (Results)

    def reword(self, message: str) -> None:
        """Replace the message, keeping where and when (the runtime adds the likely cause)."""
        self.args = (message,)


class IntegrationError(SimulationError):
    """The integration could not go on: the state diverged or became non-finite, the
    equations gave a non-finite value, the step size underflowed, or too many steps.
    ``reason`` is one of :data:`REASONS`."""

    REASONS = ("diverged", "not finite", "equations not finite", "step underflow",
               "too many steps")

    def __init__(self, message: str, reason: str = "step underflow", **where):
        super().__init__(message, **where)
        self.reason = reason


class ConstraintError(SimulationError):
    """The active constraints cannot be eliminated: degenerate for some parameter set, or a
    tie-up (conflicting rigid constraints that hold nodes still, e.g. two gears engaged at
    once). ``rows``: the constraint rows involved (indices)."""

    def __init__(self, message: str, element: str | None = None, *,
                 rows: tuple[int, ...] = (), **where):
        super().__init__(message, element, **where)
        self.rows = rows


class ZenoError(SimulationError):
    """Events of one element accumulate: chattering or a Zeno model. ``element``: its
    name (the CLI points at its declaration)."""
