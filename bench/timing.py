"""Timing helper shared by the benchmark scripts (run as ``python bench/NAME.py``)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")

# The clock of best_of: wall time; bench/performance.py --clock cpu sets time.process_time
# (the CPU time of the whole process, all its threads), steadier on a shared machine.
CLOCK: Callable[[], float] = time.perf_counter


def best_of(fn: Callable[[], T], repeat: int) -> tuple[float, T]:
    """(the best time of `repeat` calls [s] on CLOCK, the last call's value)."""
    best, value = float("inf"), None
    for _ in range(repeat):
        start = CLOCK()
        value = fn()
        best = min(best, CLOCK() - start)
    return best, value
