"""Which columns a run computes: every signal and energy (the default), or those that a list
of names and patterns (``*`` and ``?`` as in file names) picks.

A row always holds the time, the angles and speeds, the element states and the integrated
energies (input, dissipated): the integrator has them. The elements' outputs and probes
(one generated function), the constraint forces (solved from the accelerations; only a
few outputs hold one, such as a gear's torque), the kinetic energy and the potential
energy are computed only when a column asked for needs them (the row parts of
:mod:`ptmc.core.constants`, ``ROW_*``); both backends skip the same parts, and the results
hold exactly the columns asked for.
"""

from __future__ import annotations

import fnmatch
import functools
from collections.abc import Iterable
from dataclasses import dataclass
from types import ModuleType

from ..core.constants import (
    ROW_ALL,
    ROW_CONSTRAINT_FORCES,
    ROW_KINETIC,
    ROW_OUTPUTS,
    ROW_POTENTIAL,
)
from ..core.errors import UsageError, option

__all__ = ["ALL", "Columns", "energy_keys", "energy_names", "select_columns", "signal_layout",
           "signal_names"]


@dataclass(frozen=True)
class Columns:
    """The columns of a run: ``chosen`` names (signals as :class:`Results` names them,
    energies as ``energy.NAME``), or None for all of them; ``parts``: the ``ROW_*`` flags
    of what the rows must compute for them."""

    chosen: frozenset[str] | None = None
    parts: int = ROW_ALL

    def wants(self, name: str) -> bool:
        """Whether the results hold column ``name`` (an energy as ``energy.NAME``)."""
        return self.chosen is None or name in self.chosen

    @property
    def work(self) -> bool:
        """Whether the sources' work is wanted (energy.input, or energy.dissipated, which
        the exact steps take from the balance): the exponential C loop skips it otherwise
        (an explicit method integrates it with the motion at no cost worth saving)."""
        return self.wants("energy.input") or self.wants("energy.dissipated")


ALL = Columns()


@functools.lru_cache(maxsize=64)  # (the module is immutable)
def signal_layout(module: ModuleType) -> tuple[tuple[str, str, int, str], ...]:
    """Every signal column of a run of the generated module, in the results' order, as
    (name, part of a member's rows, index in it, SI unit): each node's angle and speed
    (``.phi``/``.w`` in "y", a mass's ``.x``/``.v``), the element states ("y"), the
    outputs (``ELEMENT.tau``, probes: "outputs")."""
    n = module.N
    masses = frozenset(getattr(module, "TRANSLATIONAL", ()))
    layout = []
    for i, node in enumerate(module.COORDINATES):
        (q, qu), (w, wu) = (((".x", "m"), (".v", "m/s")) if node in masses
                            else ((".phi", "rad"), (".w", "rad/s")))
        layout += [(node + q, "y", i, qu), (node + w, "y", n + i, wu)]
    layout += [(name, "y", 2 * n + i, unit)
               for i, (name, unit) in enumerate(module.ELEMENT_STATES)]
    layout += [(name, "outputs", k, module.OUTPUT_UNITS[k])
               for k, name in enumerate(module.OUTPUTS)]
    return tuple(layout)


def signal_names(module: ModuleType) -> list[str]:
    """The names of :func:`signal_layout`, in order."""
    return [name for name, _, _, _ in signal_layout(module)]


def energy_keys(module: ModuleType) -> tuple[str, ...]:
    """The energies of a run (keys of ``Results.energies``): kinetic, potential,
    dissipated, input and the energy each hybrid element dissipated."""
    return ("kinetic", "potential", "dissipated", "input",
            *(f"dissipated.{name}" for name in module.HYBRIDS))


def energy_names(module: ModuleType) -> list[str]:
    """The energy columns as ``energy.NAME``."""
    return [f"energy.{e}" for e in energy_keys(module)]


def select_columns(module: ModuleType, patterns: str | Iterable[str] | None,
                   method: str = "dopri5") -> Columns:
    """The columns that ``patterns`` pick (a comma-separated string or a list of names and
    patterns; None: all). A pattern that matches no column is a UsageError that lists them.
    With ``method`` "exponential" the dissipated energy comes from the balance, so it needs
    the kinetic and the potential energy."""
    if patterns is None:
        return ALL
    raw = patterns.split(",") if isinstance(patterns, str) else list(patterns)
    if any(not isinstance(p, str) for p in raw):
        raise UsageError(f"{option('columns')}: column names and patterns are text, e.g. "
                         f"'*.w', 'shaft.tau', 'energy.*' (got {patterns!r})")
    return _select(module, tuple(p.strip() for p in raw), method)


@functools.lru_cache(maxsize=64)  # (a repeated run asks again; the module is immutable)
def _select(module: ModuleType, raw: tuple[str, ...], method: str) -> Columns:
    items = [p for p in raw if p]
    if not items:
        raise UsageError(f"{option('columns')}: give at least one column name or pattern")
    names = signal_names(module) + energy_names(module)
    chosen: set[str] = set()
    for pattern in items:
        if pattern == "time":  # always there
            continue
        found = fnmatch.filter(names, pattern)
        if not found:
            raise UsageError(f"{option('columns')}: '{pattern}' matches no column (columns: "
                             f"time, {', '.join(names)})")
        chosen.update(found)
    outputs = chosen & set(module.OUTPUTS)
    parts = ROW_OUTPUTS if outputs else 0
    if outputs & {module.OUTPUTS[k] for k in module.OUTPUTS_WITH_CONSTRAINT_FORCES}:
        parts |= ROW_CONSTRAINT_FORCES
    balance = method == "exponential" and "energy.dissipated" in chosen
    if balance or "energy.kinetic" in chosen:
        parts |= ROW_KINETIC
    if balance or "energy.potential" in chosen:
        parts |= ROW_POTENTIAL
    return Columns(frozenset(chosen), parts)
