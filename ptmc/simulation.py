"""Simulation through the API: parameter batches, backends, results.

A backend turns the model's :class:`~ptmc.compiler.equations.Equations` into something that
runs: ``python`` imports the generated numpy module, ``c`` compiles the generated C99 with
the system compiler and calls it in-process through ctypes. Both take the same parameter
matrix and return the same :class:`~ptmc.runtime.results.Results`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from .core.constants import MIN_RTOL
from .core.errors import UsageError, override
from .core.naming import content_hash
from .runtime.cache import load_module
from .runtime.cengine import engine_files  # noqa: F401  (re-exported for emit)
from .runtime.columns import select_columns
from .runtime.integrate import Options
from .runtime.monitor import monitoring, sigint_stops
from .runtime.results import Results
from .runtime.simulate import check_output
from .runtime.simulate import simulate as simulate_python

if TYPE_CHECKING:
    from .compiler.equations import Equations

BACKENDS = ("c", "python")
METHODS = ("dopri5", "dop853", "rk4", "exponential")
# Option names as the API spells them; the CLI passes its own (--t-end, …).
API_NAMES = {"t_end": "t_end", "dt_out": "dt_out", "rtol": "rtol", "atol": "atol", "dt": "dt",
             "method": "method"}


class Compiled:
    """The generated code of one model, created on first use and cached on disk."""

    def __init__(self, eqs: Equations):
        self.eqs = eqs

    @cached_property
    def python_source(self) -> str:
        from .compiler.emit_python import emit_python  # SymPy: imported only when needed
        return emit_python(self.eqs)

    @cached_property
    def module(self):
        from .compiler.codegen import GENERATOR_VERSION
        key = content_hash(self.python_source, GENERATOR_VERSION)
        return load_module(self.python_source, key, _identifier(self.eqs.model))

    @cached_property
    def default_parameters(self) -> np.ndarray:
        """The parameter matrix (1, n_p) of the model's own values, derived ones computed
        (read-only: :func:`parameter_matrix` hands out copies)."""
        module = self.module
        p = module.derive(np.array([module.DEFAULTS], dtype=float),
                          [False] * len(module.PARAMETERS))
        p.flags.writeable = False
        return p

    @cached_property
    def c_files(self) -> dict[str, str]:
        """The model's generated ``.c`` and ``.h`` (:func:`~ptmc.compiler.emit_c.emit_c`)."""
        from .compiler.emit_c import emit_c
        return emit_c(self.eqs)

    @cached_property
    def c_library(self):
        return build_c_library(self.eqs, self.c_files)


def build_c_library(eqs: Equations, files: dict[str, str] | None = None):
    """The model's C library: emitted by the compiler (unless ``files`` are given),
    compiled (or found in the cache) and loaded by the runtime (imported here: only the C
    backend needs them)."""
    from .compiler.codegen import GENERATOR_VERSION
    from .compiler.emit_c import emit_c
    from .runtime.cbackend import CLibrary
    return CLibrary.build(files or emit_c(eqs), eqs.model, GENERATOR_VERSION)


def parameter_matrix(compiled: Compiled, params: Mapping | None) -> tuple[np.ndarray, bool]:
    """(p of shape (batch, n_p), is_batch) from the defaults and ``params`` (SI numbers or
    arrays of them; all arrays of one length). Derived parameters follow their inputs."""
    module = compiled.module
    if not params:  # the model's own values: derived once per compiled model
        return compiled.default_parameters.copy(), False
    names = list(module.PARAMETERS)
    params = dict(params)
    unknown = [k for k in params if k not in names]
    if unknown:
        raise UsageError(f"the model has no parameter '{unknown[0]}'"
                         + (f" (parameters: {', '.join(names)})" if names else ""))
    sizes = {np.size(v) for v in params.values() if np.ndim(v) > 0}
    if len(sizes) > 1:
        raise UsageError(f"parameter arrays differ in length: {sorted(sizes)}")
    batch = bool(sizes)
    count = sizes.pop() if sizes else 1
    p = np.tile(np.array(module.DEFAULTS, dtype=float), (count, 1))
    fixed = [False] * len(names)
    for name, value in params.items():
        value = _si(name, value, module.PARAMETER_UNITS[names.index(name)])
        try:
            column = np.broadcast_to(np.asarray(value, dtype=float), (count,))
        except (TypeError, ValueError):
            raise UsageError(f"{override(name)}: expected SI numbers or text with a unit "
                             f"('1500 N*m/deg'), got {value!r}") from None
        if not np.all(np.isfinite(column)):
            raise UsageError(f"parameter '{name}': values must be finite")
        k = names.index(name)
        p[:, k] = column
        fixed[k] = True
    p = module.derive(p, fixed)
    if params:
        _check_bounds(module, p, batch)
    return p, batch


def _si(name: str, value, unit: str):
    """A run-time parameter value in SI: text with a unit (``"1500 N*m/deg"``, as
    :func:`ptmc.load` takes it) converted, also inside a list or tuple; anything else as
    given."""
    if isinstance(value, str):
        from .dsl.overrides import override_si
        return override_si(name, value, unit)
    if isinstance(value, (list, tuple)) and any(isinstance(v, str) for v in value):
        return [_si(name, v, unit) for v in value]
    return value


def _check_bounds(module, p: np.ndarray, batch: bool) -> None:
    """Parameter sets given at run time bypass elaboration's checks: an inertia, stiffness
    or damping that they make negative (a radius not positive) is a usage error."""
    values = module.bounded_values(p)
    for k, (what, bound, unit) in enumerate(module.BOUNDS):
        column = values[:, k]
        wrong = np.flatnonzero(column <= 0 if bound == "positive" else column < 0)
        if wrong.size:
            b = int(wrong[0])
            member = f"parameter set {b}: " if batch else ""
            rule = "must be positive" if bound == "positive" else "must not be negative"
            raise UsageError(f"{member}{what} {rule} (it is {column[b]:g} {unit})")


def check_options(t_end: float, dt_out: float | None, method: str, rtol: float, atol: float,
                  dt: float | None, names: Mapping[str, str] = API_NAMES) -> None:
    """Refuse, before any work, options that cannot be honoured (UsageError; ``names``
    spells the options in messages)."""
    def number(key: str, value) -> float:
        try:
            return float(value)
        except (TypeError, ValueError):
            raise UsageError(f"{names[key]} must be a number, got {value!r}") from None

    t_end = number("t_end", t_end)
    if not (math.isfinite(t_end) and t_end > 0):
        raise UsageError(f"{names['t_end']} must be a positive, finite time [s], not {t_end:g}")
    if dt_out is not None:
        dt_out = number("dt_out", dt_out)
        if not (math.isfinite(dt_out) and dt_out > 0):
            raise UsageError(f"{names['dt_out']} must be a positive, finite interval [s], "
                             f"not {dt_out:g}")
    if method not in METHODS:
        raise UsageError(f"unknown {names['method']} '{method}' "
                         "(dopri5, dop853, rk4 or exponential)")
    if method == "rk4":
        if dt is None:
            raise UsageError(f"the rk4 method takes a fixed step: give {names['dt']}")
        dt = number("dt", dt)
        if not (math.isfinite(dt) and dt > 0):
            raise UsageError(f"{names['dt']} must be a positive, finite step [s], not {dt:g}")
        if dt > t_end:
            raise UsageError(f"{names['dt']} ({dt:g} s) is longer than the whole run "
                             f"({names['t_end']} {t_end:g} s)")
        return
    if dt is not None:
        raise UsageError(f"{names['dt']} is the fixed step of the rk4 method; {method} "
                         f"chooses its own steps from {names['rtol']} and {names['atol']}")
    rtol, atol = number("rtol", rtol), number("atol", atol)
    if not (math.isfinite(rtol) and MIN_RTOL <= rtol < 1):
        raise UsageError(f"{names['rtol']} must be at least {MIN_RTOL:g} and below 1 "
                         f"(a relative tolerance), not {rtol:g}")
    if not (math.isfinite(atol) and atol > 0):
        raise UsageError(f"{names['atol']} must be a positive, finite tolerance, not {atol:g}")


def run(compiled: Compiled, t_end: float, *, backend: str = "c", params: Mapping | None = None,
        dt_out: float | None = None, method: str = "dopri5", rtol: float = 1e-6,
        atol: float = 1e-9, dt: float | None = None, state: str | None = None,
        progress: bool = False, columns: str | Iterable[str] | None = None) -> Results:
    """Simulate (see :meth:`ptmc.Model.simulate`); ``progress``: a tqdm bar on a terminal
    for runs longer than about a second; ``columns``: the columns to compute and keep
    (:func:`~ptmc.runtime.columns.select_columns`; None: all). Ctrl-C raises
    :class:`~ptmc.core.errors.Interrupted` with the rows computed so far."""
    if backend not in BACKENDS:
        raise UsageError(f"unknown backend '{backend}' (backends: {', '.join(BACKENDS)})")
    check_options(t_end, dt_out, method, rtol, atol, dt)
    p, batch = parameter_matrix(compiled, params)
    options = Options(method=method, rtol=rtol, atol=atol, dt=dt,
                      columns=select_columns(compiled.module, columns, method))
    if state is not None and state not in dict(compiled.module.STATES):
        raise UsageError(f"no state '{state}' (states: "
                         f"{', '.join(s for s, _ in compiled.module.STATES)})")
    check_output(compiled.module, t_end, dt_out, len(p))  # before a C build or a run
    library = compiled.c_library if backend == "c" else None  # built before the bar shows
    with monitoring(t_end, len(p), progress) as monitor:
        if library is None:
            with sigint_stops(monitor):
                return simulate_python(compiled.module, p, t_end, dt_out=dt_out,
                                       options=options, state=state, batch=batch)
        return library.simulate(compiled.module, p, t_end, dt_out=dt_out, options=options,
                                state=state, batch=batch)


def _identifier(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in name) or "model"
