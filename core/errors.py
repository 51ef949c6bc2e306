"""Every error ptmc reports, as one hierarchy with a common base, :class:`PtmcError`.

- :class:`ModelError`: a problem in a model (syntax, names, units, values, topology),
  carrying located :class:`~ptmc.core.diagnostics.Diagnostic` objects. CLI exit status 1.
- :class:`UsageError`: how ptmc was called (options, overrides, files); exit status 2.
  :class:`CompilerError`: no usable C compiler, or the generated C did not compile.
- :class:`OutputError`: a file that could not be written (exit status 1).
- :class:`ModalError`: modes that cannot be computed in double precision.
- :class:`SimulationError` and its kinds: what goes wrong while a simulation runs (exit
  status 1). It says when (``time`` [s]), where (``element``: the element whose declaration
  the CLI points at; ``schedule``: the index of the scheduled action that caused it;
  ``component``: the state component, e.g. ``wheel.w``) and why (the message). ``results``
  holds the rows computed before the failure (a :class:`~ptmc.runtime.results.Results`), or
  None when there are none.

:class:`DiagnosticSink` collects the errors and warnings of one stage.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path
from typing import Any

from .diagnostics import Diagnostic, Span

# How messages name the options of a call: as the Python API's keywords (the default) or,
# while the command line runs (:func:`cli_spelling`), as its flags.
_CLI_SPELLING: ContextVar[bool] = ContextVar("ptmc_cli_spelling", default=False)
_OPTIONS = {  # key: (the API's words, the CLI's)
    "t_end": ("t_end", "--t-end"), "dt_out": ("dt_out", "--dt-out"), "dt": ("dt", "--dt"),
    "rtol": ("rtol", "--rtol"), "atol": ("atol", "--atol"), "method": ("method", "--method"),
    "state": ("state", "--state"), "signals": ("signals", "--signals"),
    "columns": ("columns", "--columns"),
    "speed_unit": ("speed_unit", "--speed-unit"), "angle_unit": ("angle_unit", "--angle-unit"),
    "python backend": ("backend='python'", "--backend python"),
}


@contextmanager
def cli_spelling() -> Iterator[None]:
    """Within this block messages name options as the command line's flags."""
    token = _CLI_SPELLING.set(True)
    try:
        yield
    finally:
        _CLI_SPELLING.reset(token)


def option(key: str) -> str:
    """The option ``key`` (``dt_out``, ``python backend``) as the caller spells it."""
    api, cli = _OPTIONS[key]
    return cli if _CLI_SPELLING.get() else api


def override(name: str, raw: object = "…") -> str:
    """A parameter override as the caller wrote it: ``params['k2'] = '1 kg'`` in the API,
    ``-p k2=1 kg`` on the command line."""
    if _CLI_SPELLING.get():
        return f"-p {name}={raw}"
    return f"params['{name}']" + ("" if raw == "…" else f" = {raw!r}")


class PtmcError(Exception):
    """The base of every error ptmc raises on purpose."""


class ModelError(PtmcError):
    """A problem in a model: syntax, names, units, topology. Exit status 1 in the CLI."""

    def __init__(self, diagnostics: list[Diagnostic] | Diagnostic):
        if isinstance(diagnostics, Diagnostic):
            diagnostics = [diagnostics]
        self.diagnostics: tuple[Diagnostic, ...] = tuple(diagnostics)
        super().__init__(self.render())

    @classmethod
    def at(cls, span: Span | None, message: str, *notes: tuple[Span, str]) -> ModelError:
        """An error with one diagnostic at ``span`` (None: not located), with notes."""
        return cls(Diagnostic(span, message, tuple(notes)))

    @property
    def first(self) -> Diagnostic:
        """The first diagnostic (the one a single-error caller reports)."""
        return self.diagnostics[0]

    def render(self) -> str:
        """Every diagnostic as ``file:line:col: error: …`` with its source line."""
        return "\n".join(d.render() for d in self.diagnostics)


class UsageError(PtmcError):
    """A problem with how ptmc was called (options, overrides, files). Exit status 2."""


class CompilerError(UsageError):
    """No usable C compiler, or the generated C did not compile."""


class OutputError(PtmcError):
    """A file that could not be written: ``could not write FILE: reason`` (exit status 1;
    not a problem of the model, but of where its results go)."""

    def __init__(self, path: str | Path, reason: str):
        self.path, self.reason = str(path), reason
        super().__init__(f"could not write {path}: {reason}")


class ModalError(PtmcError):
    """The modes cannot be computed in double precision (or the matrices are not finite or
    M is not positive definite). ``coordinates``: those of the independent block concerned
    (for a mass matrix that is not positive definite, the worst diagonal entry first)."""

    def __init__(self, message: str, coordinates: tuple[str, ...] = ()):
        super().__init__(message)
        self.coordinates = coordinates


class SimulationError(PtmcError):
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


class Interrupted(SimulationError):
    """The run was stopped before its end: Ctrl-C (SIGINT), or a monitor's stop request
    (:mod:`ptmc.runtime.monitor`). ``results`` holds the rows computed so far (a single
    run), ``time`` the time reached [s]."""


class ZenoError(SimulationError):
    """Events of one element accumulate: chattering or a Zeno model. ``element``: its
    name (the CLI points at its declaration)."""


class DiagnosticSink:
    """Collects errors during a stage so that one run reports as many as it can, and the
    warnings: located remarks about a model that is valid but probably not what was meant
    (a node connected to nothing, a parameter never used)."""

    def __init__(self) -> None:
        self.diagnostics: list[Diagnostic] = []
        self.warnings: list[Diagnostic] = []

    def warn(self, span: Span | None, message: str, *notes: tuple[Span, str]) -> None:
        self.warnings.append(Diagnostic(span, message, tuple(notes), severity="warning"))

    def error(self, span: Span | None, message: str, *notes: tuple[Span, str]) -> None:
        self.diagnostics.append(Diagnostic(span, message, tuple(notes)))

    def add(self, err: ModelError) -> None:
        self.diagnostics.extend(err.diagnostics)

    def raise_if_any(self) -> None:
        if self.diagnostics:
            raise ModelError(self.diagnostics)
