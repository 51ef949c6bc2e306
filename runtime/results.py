"""Simulation results: a time grid and named signals, for one run or a batch.

Columns (SI units): ``NODE.phi`` [rad] and ``NODE.w`` [rad/s] for every node (``MASS.x``
[m] and ``MASS.v`` [m/s] for a mass),
``ELEMENT.tau`` [N·m] for every element and source (the torque it applies to its b end;
for a prescribed speed or angle, the reaction torque on its node), then the probes.
Energies [J] are kept beside them: kinetic, potential, dissipated, input (work of the
sources).

For a single run every signal has shape (rows,); for a batch (batch, rows).
"""

from __future__ import annotations

import csv
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .files import atomic_open, write_atomic

ENERGY_NAMES = ("kinetic", "potential", "dissipated", "input")
CSV_BLOCK_ROWS = 4096  # rows formatted at a time when a CSV is written to a file


@dataclass(repr=False)
class Results:
    """The results of :meth:`ptmc.Model.simulate`: the time grid ``time`` [s] and the
    signals by column name (``results["engine.w"]``, or :meth:`speed`, :meth:`angle`,
    :meth:`torque`, :meth:`probe`), in SI units (:attr:`units`); the energies, the
    parameter values of the run, its event log (time, element, from, to) and warnings.
    A batch (``batch``) has one row of every signal per parameter set."""

    model: str
    backend: str
    time: np.ndarray
    columns: dict[str, np.ndarray]          # in CSV order
    units: dict[str, str]
    energies: dict[str, np.ndarray]
    parameters: dict[str, np.ndarray | float]
    nodes: tuple[str, ...]
    elements: tuple[str, ...]
    probes: tuple[str, ...]
    batch: bool = False
    metadata: dict[str, Any] = field(default_factory=dict)
    events: list[tuple[float, str, str, str]] = field(default_factory=list)
    warnings: list = field(default_factory=list)  # located Diagnostics about the run

    def __repr__(self) -> str:
        rows = len(self.time)
        span = f", t = {self.time[0]:.6g} … {self.time[-1]:.6g} s" if rows else ""
        runs = ""
        if self.batch:
            first = next(iter(self.columns.values()), None)
            runs = f"batch of {np.shape(first)[0] if first is not None else 0} runs, "
        events = (f"; {_count(len(self.events), 'event')}" if not self.batch else "")
        return (f"<Results '{self.model}' ({self.backend} backend): {runs}"
                f"{_count(rows, 'row')}{span}; {_count(len(self.columns), 'signal')} "
                f"({_count(len(self.nodes), 'node')}, {_count(len(self.elements), 'element')},"
                f" {_count(len(self.probes), 'probe')}){events}>")

    # --- access ------------------------------------------------------------------------

    def __getitem__(self, name: str) -> np.ndarray:
        """The signal ``name`` (``"time"``, ``"NODE.w"``, ``"ELEMENT.tau"``, a probe)."""
        if name == "time":
            return self.time
        if name in self.columns:
            return self.columns[name]
        raise KeyError(f"no signal '{name}' (signals: time, {', '.join(self.columns)})")

    def angle(self, node: str) -> np.ndarray:
        """θ [rad] of a node; x [m] of a mass."""
        return self[f"{node}.x" if f"{node}.x" in self.columns else f"{node}.phi"]

    def speed(self, node: str) -> np.ndarray:
        """ω [rad/s] of a node; v [m/s] of a mass."""
        return self[f"{node}.v" if f"{node}.v" in self.columns else f"{node}.w"]

    def torque(self, element: str) -> np.ndarray:
        """The torque [N·m] that ``element`` (or a source) applies to its b end."""
        return self[f"{element}.tau"]

    def probe(self, name: str) -> np.ndarray:
        """The probe ``name``, in the SI unit :attr:`units` gives."""
        return self[name]

    @property
    def angles(self) -> dict[str, np.ndarray]:
        """Every node's angle [rad], by node name (those the results hold)."""
        return {n: self.angle(n) for n in self.nodes
                if f"{n}.phi" in self.columns or f"{n}.x" in self.columns}

    @property
    def speeds(self) -> dict[str, np.ndarray]:
        """Every node's speed [rad/s], by node name (those the results hold)."""
        return {n: self.speed(n) for n in self.nodes
                if f"{n}.w" in self.columns or f"{n}.v" in self.columns}

    @property
    def torques(self) -> dict[str, np.ndarray]:
        """Every element's and source's torque [N·m], by name (those the results hold)."""
        return {e: self.torque(e) for e in self.elements if f"{e}.tau" in self.columns}

    def member(self, k: int) -> Results:
        """Member k of a batch as a single-run Results."""
        if not self.batch:
            raise ValueError("not a batch")
        pick = {name: values[k] for name, values in self.columns.items()}
        energies = {name: values[k] for name, values in self.energies.items()}
        params = {n: float(np.asarray(v)[k]) for n, v in self.parameters.items()}
        meta = {key: (value[k] if isinstance(value, np.ndarray) and value.ndim else value)
                for key, value in self.metadata.items()}
        return Results(self.model, self.backend, self.time, pick, self.units, energies, params,
                       self.nodes, self.elements, self.probes, False, meta)

    # --- analysis ----------------------------------------------------------------------

    def spectrum(self, column: str, *, t_from: float | None = None,
                 t_to: float | None = None, window: str = "hann",
                 orders_of: str | None = None, peaks: int = 10):
        """The single-sided amplitude spectrum of a column over [t_from, t_to) [s] (event
        rows dropped, mean removed, window gain corrected; see :mod:`ptmc.runtime.spectrum`),
        or with ``orders_of=NODE`` its order spectrum over NODE's angle. Returns a
        :class:`~ptmc.runtime.spectrum.Spectrum` (``x``, ``amplitude``, ``peaks``)."""
        from ..core.errors import UsageError
        from .spectrum import column_unit, spectrum
        if self.batch:
            raise UsageError("a batch holds several runs: take the spectrum of one, "
                             "results.member(k).spectrum(…)")
        if column not in self.columns:
            raise UsageError(f"no column '{column}' (columns: {', '.join(self.columns)})")
        angle = None
        if orders_of is not None:
            if orders_of not in self.nodes:
                raise UsageError(f"no node '{orders_of}' (nodes: {', '.join(self.nodes)})")
            angle = self.angle(orders_of)
        unit = self.units.get(column) or column_unit(column)
        return spectrum(self.time, self.columns[column], column=column, unit=unit,
                        t_from=t_from, t_to=t_to, window=window, angle=angle,
                        reference=orders_of, peaks=peaks)

    # --- export ------------------------------------------------------------------------

    def plot(self, path: str | Path | None = None, *, signals: str | list[str] | None = None,
             speed_unit: str = "rad/s", angle_unit: str = "rad", events: bool = True,
             title: str | None = None):
        """Plot the run (needs matplotlib) and return the Figure; write a PNG to ``path``
        if given. ``signals``: comma-separated name patterns (``"engine.w,wheel*.w"``);
        default: speeds of nodes with inertia, torques of elements that carry load, and
        the probes. ``speed_unit`` ``"rad/s"`` or ``"rpm"``, ``angle_unit`` ``"rad"`` or
        ``"deg"``; ``events`` marks and labels the event times. See :mod:`.plot`."""
        from .plot import plot_results
        return plot_results(self, path, signals=signals, speed_unit=speed_unit,
                            angle_unit=angle_unit, events=events, title=title)

    def events_csv(self, path: str | Path | None = None) -> str:
        """The event log as CSV ``time,element,from,to``; the text, written to ``path``
        (atomically: a failed write leaves any previous file as it was)."""
        lines = ["time,element,from,to"]
        lines += [f"{_number(t)},{element},{a},{b}" for t, element, a, b in self.events]
        text = "\n".join(lines) + "\n"
        if path is not None:
            write_atomic(path, text)
        return text

    def to_csv(self, path: str | Path | None = None, *, energies: bool = False) -> str | None:
        """CSV (header ``time``, the columns, optionally ``energy.*``; a batch gets a
        leading ``member`` column): the text when ``path`` is None, else written to
        ``path``, block by block through a temporary file that replaces it when complete
        (a failed or killed write leaves any previous file as it was); returns None then."""
        if path is None:
            return "".join(self.csv_blocks(energies))
        with atomic_open(path, "w", encoding="utf-8", newline="") as fh:
            for block in self.csv_blocks(energies):
                fh.write(block)
        return None

    def csv_blocks(self, energies: bool = False) -> Iterator[str]:
        """The text of :meth:`to_csv` in pieces: the header line, then blocks of at most
        :data:`CSV_BLOCK_ROWS` rows (for writing a large table without holding it)."""
        names = list(self.columns)
        energy_names = list(self.energies) if energies else []
        extra = [f"energy.{e}" for e in energy_names]
        header = (["member"] if self.batch else []) + ["time"] + names + extra
        yield ",".join(header) + "\n"
        members = range(len(next(iter(self.columns.values())))) if self.batch else [None]
        for k in members:
            cols = [self.time] + [self.columns[n] if k is None else self.columns[n][k]
                                  for n in names]
            cols += [self.energies[e] if k is None else self.energies[e][k]
                     for e in energy_names]
            prefix = "" if k is None else f"{k},"
            for start in range(0, len(self.time), CSV_BLOCK_ROWS):
                table = np.column_stack([c[start:start + CSV_BLOCK_ROWS] for c in cols])
                yield "".join(prefix + ",".join(_number(x) for x in row) + "\n"
                              for row in table)

    def to_npz(self, path: str | Path) -> None:
        """Write every signal, the energies and the parameters to a NumPy .npz archive
        (atomically, as :meth:`to_csv`)."""
        arrays = {"time": self.time, **self.columns,
                  **{f"energy.{k}": v for k, v in self.energies.items()},
                  **{f"param.{k}": np.asarray(v) for k, v in self.parameters.items()}}
        with atomic_open(path, "wb") as fh:
            np.savez(fh, **arrays)

    def to_pandas(self):
        """A pandas DataFrame indexed by time (by member and time for a batch)."""
        try:
            import pandas as pd
        except ImportError as err:
            raise ImportError("to_pandas() needs pandas: pip install pandas") from err
        if not self.batch:
            return pd.DataFrame(self.columns, index=pd.Index(self.time, name="time"))
        frames = {k: pd.DataFrame({n: v[k] for n, v in self.columns.items()},
                                  index=pd.Index(self.time, name="time"))
                  for k in range(len(next(iter(self.columns.values()))))}
        return pd.concat(frames, names=["member"])


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"


def _number(x: float) -> str:
    return repr(float(x) + 0.0)  # no "-0.0"


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Columns of a results CSV (as written by :meth:`Results.to_csv` or the C program)."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], np.array(rows[1:], dtype=float)
    return {name: body[:, k] for k, name in enumerate(header)}
