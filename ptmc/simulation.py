"""Simulation through the API: parameter batches, backends, results.

A backend turns the model's :class:`~ptmc.compiler.equations.Equations` into something that
runs: ``python`` imports the generated numpy module, ``c`` compiles the generated C99 with
the system compiler and calls it in-process through ctypes. Both take the same parameter
matrix and return the same :class:`~ptmc.runtime.results.Results`.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import cached_property

import numpy as np

from .compiler.codegen import GENERATOR_VERSION, content_hash
from .compiler.emit_python import emit_python
from .compiler.equations import Equations
from .dsl.diagnostics import UsageError
from .runtime.cache import load_module
from .runtime.integrate import Options
from .runtime.results import Results
from .runtime.simulate import check_output
from .runtime.simulate import simulate as simulate_python

BACKENDS = ("c", "python")


class Compiled:
    """The generated code of one model, created on first use and cached on disk."""

    def __init__(self, eqs: Equations):
        self.eqs = eqs

    @cached_property
    def python_source(self) -> str:
        return emit_python(self.eqs)

    @cached_property
    def module(self):
        key = content_hash(self.python_source, GENERATOR_VERSION)
        return load_module(self.python_source, key, _identifier(self.eqs.model))

    @cached_property
    def c_library(self):
        from .runtime.cbackend import CLibrary  # imported here: only the C backend needs it
        return CLibrary.build(self.eqs)


def parameter_matrix(compiled: Compiled, params: Mapping | None) -> tuple[np.ndarray, bool]:
    """(p of shape (batch, n_p), is_batch) from the defaults and ``params`` (SI numbers or
    arrays of them; all arrays of one length). Derived parameters follow their inputs."""
    module = compiled.module
    names = list(module.PARAMETERS)
    params = dict(params or {})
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
        try:
            column = np.broadcast_to(np.asarray(value, dtype=float), (count,))
        except (TypeError, ValueError):
            raise UsageError(f"parameter '{name}': expected SI numbers, got {value!r}") from None
        if not np.all(np.isfinite(column)):
            raise UsageError(f"parameter '{name}': values must be finite")
        k = names.index(name)
        p[:, k] = column
        fixed[k] = True
    return module.derive(p, fixed), batch


def run(compiled: Compiled, t_end: float, *, backend: str = "c", params: Mapping | None = None,
        dt_out: float | None = None, method: str = "dopri5", rtol: float = 1e-6,
        atol: float = 1e-9, dt: float | None = None, state: str | None = None) -> Results:
    if backend not in BACKENDS:
        raise UsageError(f"unknown backend '{backend}' (backends: {', '.join(BACKENDS)})")
    if method not in ("dopri5", "rk4"):
        raise UsageError(f"unknown method '{method}' (dopri5 or rk4)")
    if method == "rk4" and not dt:
        raise UsageError("the rk4 method needs a fixed step: dt")
    if not (t_end and t_end > 0):
        raise UsageError("t_end must be positive")
    p, batch = parameter_matrix(compiled, params)
    options = Options(method=method, rtol=rtol, atol=atol, dt=dt)
    if state is not None and state not in dict(compiled.module.STATES):
        raise UsageError(f"no state '{state}' (states: "
                         f"{', '.join(s for s, _ in compiled.module.STATES)})")
    check_output(compiled.module, t_end, dt_out, len(p))  # before a C build or a run
    if backend == "python":
        return simulate_python(compiled.module, p, t_end, dt_out=dt_out, options=options,
                               state=state, batch=batch)
    return compiled.c_library.simulate(compiled.module, p, t_end, dt_out=dt_out,
                                       options=options, state=state, batch=batch)


def _identifier(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in name) or "model"
