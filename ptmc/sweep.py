"""Parameter sweeps on Dask distributed: :meth:`ptmc.Model.sweep` and ``ptmc sweep``.

A sweep is a set of parameter sets (*members*): the full-factorial product of a value list
per parameter, or a list of sets. The client computes every member's parameter row (SI,
derived parameters following, bounds checked as for ``simulate``), builds the model's code
once (the numpy module and, for the ``c`` backend, the compiled library in ptmc's cache)
and sends the generated code to the workers once (``Client.scatter``); each worker loads it
once per process (the C library through the same content-keyed cache) and runs chunks of
members as batches (:func:`run_chunk`). A chunk that fails is run again member by member,
so a member that fails is reported with its parameters and error and the others are
kept. Workers: a ``LocalCluster`` over all cores by default (one single-threaded worker
process per core), or an existing scheduler's address, or a given ``Client``.

The result, :class:`SweepResult`, is one labelled dataset: every results column (and the
energies) as member × time on the output grid (event rows are not part of a sweep), the
parameter values as coordinates along ``member``; a failed member's rows are NaN.
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .core.errors import PtmcError, UsageError
from .core.naming import content_hash
from .runtime.columns import energy_names, select_columns, signal_layout

CHUNKS_PER_WORKER = 4  # chunks per worker: load balance against per-task overhead


@dataclass
class Failure:
    """A member that failed: its index, its parameter values (SI) and the error."""

    member: int
    parameters: dict[str, float]
    error: str

    def describe(self, units: Mapping[str, str] | None = None) -> str:
        units = units or {}
        values = ", ".join(f"{k}={v:g}" + (f" {units[k]}" if units.get(k) not in (None, "",
                                                                                   "1") else "")
                           for k, v in self.parameters.items())
        return f"member {self.member} ({values}): {self.error}"


@dataclass
class SweepResult:
    """One labelled dataset: ``time`` [s] (T,), ``parameters`` name → (members,) SI values,
    ``columns`` name → (members, T) SI signals (NaN for a failed member), ``units``,
    ``failures``, ``metadata`` (backend, method, tolerances, workers, seconds)."""

    model: str
    time: np.ndarray
    parameters: dict[str, np.ndarray]
    columns: dict[str, np.ndarray]
    units: dict[str, str]
    failures: list[Failure] = field(default_factory=list)
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def members(self) -> int:
        return len(next(iter(self.parameters.values()))) if self.parameters else 0

    def __repr__(self) -> str:
        return (f"SweepResult(model={self.model!r}, members={self.members}, "
                f"rows={len(self.time)}, columns={len(self.columns)}, "
                f"failed={len(self.failures)})")

    def to_xarray(self):
        """An ``xarray.Dataset`` (dims ``member``, ``time``; the parameters and ``failed``
        as coordinates along ``member``; units in each variable's attributes)."""
        import xarray as xr
        failed = np.zeros(self.members, dtype=bool)
        errors = [""] * self.members
        for f in self.failures:
            failed[f.member] = True
            errors[f.member] = f.error
        coords = {"member": np.arange(self.members), "time": ("time", self.time, {"units": "s"})}
        for name, values in self.parameters.items():
            coords[name] = ("member", values, {"units": self.units.get(name, "")})
        coords["failed"] = ("member", failed)
        coords["error"] = ("member", np.array(errors, dtype=str))
        data = {name: (("member", "time"), v, {"units": self.units.get(name, "")})
                for name, v in self.columns.items()}
        attrs = {"model": self.model, **{k: str(v) for k, v in self.metadata.items()}}
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def save(self, path: str | os.PathLike) -> None:
        """Write ``.nc`` (netCDF through xarray; needs it installed) or ``.npz`` (arrays
        ``time``, ``param.NAME``, ``column.NAME``, ``failed``, ``error``, ``units``)."""
        from .runtime.files import atomic_path
        path = os.fspath(path)
        if path.endswith(".nc"):
            try:
                dataset = self.to_xarray()
            except ImportError:
                raise UsageError(f"{path}: netCDF output needs xarray (pip install "
                                 "'ptmc[sweep]'); or write .npz") from None
            with atomic_path(path) as tmp:
                dataset.to_netcdf(tmp)
            return
        if not path.endswith(".npz"):
            raise UsageError(f"{path}: a sweep is written to .nc or .npz")
        failed = np.zeros(self.members, dtype=bool)
        errors = np.array([""] * self.members, dtype=object)
        for f in self.failures:
            failed[f.member], errors[f.member] = True, f.error
        arrays = {"time": self.time, "failed": failed, "error": errors.astype(str),
                  "units": np.array([f"{k}={v}" for k, v in self.units.items()], dtype=str),
                  **{f"param.{k}": v for k, v in self.parameters.items()},
                  **{f"column.{k}": v for k, v in self.columns.items()}}
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, **arrays)


def members(params: Mapping[str, Sequence[float]] | Sequence[Mapping[str, float]]
            ) -> tuple[list[str], np.ndarray]:
    """(names, values (members, names)): the full-factorial product of a mapping of value
    lists, in order (the last name varies fastest), or the listed sets of a sequence of
    mappings (every set naming the same parameters)."""
    if isinstance(params, Mapping):
        names = list(params)
        lists = [np.atleast_1d(np.asarray(params[k], dtype=float)) for k in names]
        if not names or any(v.size == 0 for v in lists):
            raise UsageError("a sweep needs at least one value of every parameter it varies")
        rows = list(itertools.product(*lists))
        return names, np.array(rows, dtype=float).reshape(len(rows), len(names))
    sets = list(params)
    if not sets:
        raise UsageError("a sweep needs at least one parameter set")
    names = list(sets[0])
    for k, s in enumerate(sets):
        if set(s) != set(names):
            raise UsageError(f"parameter set {k} names {sorted(s)}, set 0 names {sorted(names)}")
    return names, np.array([[float(s[n]) for n in names] for s in sets], dtype=float)


# --- the workers' side ------------------------------------------------------------------


_LOADED: dict[str, tuple] = {}  # per worker process: content key → (module, library)


def _loaded(payload: dict) -> tuple:
    """The generated module and C library of a payload, loaded once per worker process
    (the C library through ptmc's content-keyed cache: compiled at most once)."""
    key = payload["key"] + payload["backend"]
    if key not in _LOADED:
        from .runtime.cache import load_module
        module = load_module(payload["python"], payload["key"], payload["identifier"])
        library = None
        if payload["backend"] == "c":
            from .runtime.cbackend import CLibrary
            library = CLibrary.build(payload["c_files"], payload["model"],
                                     payload["generator"])
        _LOADED[key] = (module, library)
    return _LOADED[key]


def run_chunk(payload: dict, first: int, rows: np.ndarray) -> list[tuple]:
    """Run members ``first …`` (their parameter rows, SI, derived included) as one batch;
    if it fails, one by one. Returns ``(member, signals (columns, T) or None, error)``."""
    module, library = _loaded(payload)
    try:
        signals = _batch(payload, module, library, rows)
        return [(first + b, signals[:, b], None) for b in range(len(rows))]
    except (PtmcError, ArithmeticError, ValueError) as err:
        if len(rows) == 1:
            return [(first, None, str(err))]
    return [item for b in range(len(rows))
            for item in run_chunk(payload, first + b, rows[b:b + 1])]


def _batch(payload, module, library, rows: np.ndarray) -> np.ndarray:
    from .runtime.integrate import Options
    from .runtime.simulate import simulate as simulate_python
    o = payload["options"]
    options = Options(method=o["method"], rtol=o["rtol"], atol=o["atol"], dt=o["dt"],
                      columns=select_columns(module, o["columns"], o["method"]))
    kwargs = {"dt_out": o["dt_out"], "options": options, "state": o["state"], "batch": True}
    if library is None:
        results = simulate_python(module, rows, o["t_end"], **kwargs)
    else:
        results = library.simulate(module, rows, o["t_end"], **kwargs)
    names = payload["columns"]
    return np.stack([_signal(results, n) for n in names])  # (columns, batch, T)


def _signal(results, name: str) -> np.ndarray:
    if name.startswith("energy.") and name not in results.columns:
        return results.energies[name.removeprefix("energy.")]
    return results[name]


# --- the client's side ------------------------------------------------------------------


def sweep(model, params, t_end: float, *, backend: str = "c", dt_out: float | None = None,
          method: str = "dopri5", rtol: float = 1e-6, atol: float = 1e-9,
          dt: float | None = None, state: str | None = None, client=None,
          scheduler: str | None = None, workers: int | None = None,
          progress: bool = False, columns=None) -> SweepResult:
    """See :meth:`ptmc.Model.sweep`."""
    import time as _time

    from .simulation import BACKENDS, check_options, parameter_matrix
    if backend not in BACKENDS:
        raise UsageError(f"unknown backend '{backend}' (backends: {', '.join(BACKENDS)})")
    check_options(t_end, dt_out, method, rtol, atol, dt)
    names, values = members(params)
    compiled = model.compiled
    if state is not None and state not in dict(compiled.module.STATES):
        raise UsageError(f"no state '{state}' (states: "
                         f"{', '.join(s for s, _ in compiled.module.STATES)})")
    p, _ = parameter_matrix(compiled, {n: values[:, k] for k, n in enumerate(names)})
    chosen = select_columns(compiled.module, columns, method)  # (a usage error here)
    payload = _payload(model, backend, t_end, dt_out, method, rtol, atol, dt, state)
    payload["options"]["columns"] = sorted(chosen.chosen) if chosen.chosen is not None else None
    payload["columns"] = [n for n in payload["columns"] if chosen.wants(n)]
    started = _time.perf_counter()
    own = None
    if client is None:
        client, own = _client(scheduler, workers)
    try:
        n_workers = max(len(client.scheduler_info().get("workers", {})), 1)
        size = max(1, math.ceil(len(p) / (n_workers * CHUNKS_PER_WORKER)))
        # one object under a key of its own: a dict given to scatter is scattered value by
        # value under its keys ("grid", "options", …), which two sweeps on one cluster
        # share, so a worker could run one sweep's chunks with the other's grid; and a
        # content-hashed key races with the release of an earlier sweep's equal payload
        [shared] = client.scatter([payload], broadcast=True, hash=False)
        futures = [client.submit(run_chunk, shared, b, p[b:b + size], pure=False)
                   for b in range(0, len(p), size)]
        outcome = _gather(client, futures, progress, len(p))
    finally:
        if own is not None:
            own()
    return _assemble(model, payload, names, values, outcome, {
        "backend": backend, "method": method, "rtol": rtol, "atol": atol,
        "workers": n_workers, "chunk": size,
        "seconds": round(_time.perf_counter() - started, 3)})


def _payload(model, backend, t_end, dt_out, method, rtol, atol, dt, state) -> dict:
    from .compiler.codegen import GENERATOR_VERSION
    from .runtime.simulate import output_grid
    compiled = model.compiled
    module = compiled.module
    payload = {"model": model.name, "python": compiled.python_source,
               "identifier": "".join(ch if ch.isalnum() else "_" for ch in model.name),
               "generator": GENERATOR_VERSION, "backend": backend,
               "grid": output_grid(t_end, dt_out),
               "options": {"t_end": t_end, "dt_out": dt_out, "method": method, "rtol": rtol,
                           "atol": atol, "dt": dt, "state": state}}
    payload["key"] = content_hash(payload["python"], GENERATOR_VERSION)
    if backend == "c":
        payload["c_files"] = compiled.c_files
        compiled.c_library  # noqa: B018  (compiled once, into the cache the workers share)
    # the columns of a results row, as runtime/simulate.py names them, then the energies
    ordered = {name: unit for name, _, _, unit in signal_layout(module)}
    ordered.update({name: "J" for name in energy_names(module)})
    payload["columns"] = list(ordered)
    payload["units"] = ordered
    return payload


def _client(scheduler: str | None, workers: int | None):
    """A Client of the scheduler at ``scheduler``, or of a new LocalCluster (one
    single-threaded worker process per core, or ``workers``); and how to close it."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise UsageError("sweeps run on Dask distributed, which is not installed: pip "
                         "install 'ptmc[sweep]'") from None
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=30)
        except (OSError, TimeoutError, ValueError) as err:
            raise UsageError(f"--scheduler {scheduler}: cannot connect ({err})") from None
        return client, client.close
    count = workers or os.cpu_count() or 1
    import logging  # the nanny's shutdown chatter ("still alive after 4 s, killing")
    logging.getLogger("distributed").setLevel(logging.ERROR)
    cluster = LocalCluster(n_workers=count, threads_per_worker=1, processes=True,
                           dashboard_address=None)
    client = Client(cluster)

    def close() -> None:
        client.close()
        cluster.close()

    return client, close


def _gather(client, futures, progress: bool, total: int) -> list[tuple]:
    from distributed import as_completed

    from .runtime.monitor import _is_terminal
    bar = None
    if progress and _is_terminal():
        try:
            from tqdm import tqdm
            bar = tqdm(total=total, unit="member", desc="sweep", leave=False, ncols=80,
                       nrows=24, delay=1.0)
        except ImportError:
            bar = None
    out: list[tuple] = []
    try:
        for future in as_completed(futures):
            items = future.result()
            out += items
            if bar is not None:
                bar.update(len(items))
    except KeyboardInterrupt:
        for future in futures:
            future.cancel()
        raise
    finally:
        if bar is not None:
            bar.close()
    return out


def _assemble(model, payload, names, values, outcome, metadata) -> SweepResult:
    grid = payload["grid"]
    count = len(values)
    columns = {n: np.full((count, len(grid)), np.nan) for n in payload["columns"]}
    failures = []
    for member, signals, error in sorted(outcome, key=lambda item: item[0]):
        if signals is None:
            failures.append(Failure(member, {n: float(values[member, k])
                                             for k, n in enumerate(names)}, error))
            continue
        for k, n in enumerate(payload["columns"]):
            columns[n][member] = signals[k]
    units = dict(payload["units"])
    units.update({n: model.parameters[n][1] for n in names})
    parameters = {n: values[:, k].copy() for k, n in enumerate(names)}
    return SweepResult(model.name, grid, parameters, columns, units, failures, metadata)
