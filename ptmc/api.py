"""The Python API: ``ptmc.load(path)`` → :class:`Model`.

:func:`load` runs the pipeline (``ptmc/driver.py``) once per model content: its results are
kept in the cache of compiled models (``ptmc/model_cache.py``), so loading an unchanged
model again reads them back and imports no SymPy until a symbolic result is asked for.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from .core.diagnostics import Diagnostic, Span
from .core.errors import IntegrationError, ModalError, ModelError, UsageError

if TYPE_CHECKING:
    import numpy as np
    import sympy as sp

    from .compiler.equations import Equations
    from .compiler.reduction import ReducedSystem
    from .core.ir import System
    from .driver import Compilation
    from .model_cache import Entry
    from .runtime.modal import Mode
    from .runtime.results import Results
    from .simulation import Compiled

Override = float | int | str  # an SI number, or text with a unit: "1500 N*m/deg"

# RK4 is stable for an undamped mode ω while ω·dt < 2√2 (its stability region's extent on
# the imaginary axis).
RK4_LIMIT = 2 * math.sqrt(2)


@dataclass(frozen=True)
class StateMatrices:
    """Reduced M, C, K of one gear state (SymPy, in the parameter symbols)."""

    model: str
    state: str
    coordinates: tuple[str, ...]
    M: sp.ImmutableMatrix
    C: sp.ImmutableMatrix
    K: sp.ImmutableMatrix
    eliminated: dict[str, sp.Expr]
    parameters: dict[str, tuple[float, str]]  # name → (SI value, SI unit)

    def numeric(self) -> dict[str, np.ndarray]:
        """M, C, K as float arrays at the model's parameter values."""
        import numpy as np
        import sympy as sp
        values = {sp.Symbol(n): v for n, (v, _) in self.parameters.items()}
        return {name: np.array(m.xreplace(values).evalf().tolist(), dtype=float).reshape(m.shape)
                for name, m in (("M", self.M), ("C", self.C), ("K", self.K))}


def _summarize(compilation: Compilation) -> dict[str, Any]:
    """What commands need of a compiled model without its symbolic parts (plain data and
    located warnings; no SymPy object), kept in the model's cache entry."""
    system = compilation.system
    return {
        "name": system.name, "description": system.description,
        "states": system.state_names,
        "coordinates": {name: tuple(r.coordinates) for name, r in compilation.reduced.items()},
        "nodes": tuple(n.name for n in system.nodes),
        "massless": tuple(n.name for n in system.nodes
                          if n.name in compilation.assembly.massless),
        "elements": tuple(e.name for e in system.elements),
        "kinds": {e.name: e.kind for e in system.elements},
        "probes": tuple(p.name for p in system.probes),
        "probe_units": {p.name: p.unit for p in system.probes},
        "parameters": {p.name: (float(p.value), p.unit) for p in system.parameters},
        "warnings": tuple(system.warnings),
    }


class Model:
    """A compiled model: its states, parameters, per-state matrices and modes, its
    generated code and its simulation. Made by :func:`load`.

    What the commands need of it (names, states, coordinates, warnings, the numeric
    matrices of a state, the generated code) comes from the cache of compiled models when
    the model is unchanged; the symbolic parts (:attr:`compilation`, :attr:`system`,
    :meth:`reduced`, :meth:`matrices`, :attr:`equations`) are read back, or recomputed,
    on first use.
    """

    def __init__(self, compilation: Compilation | None = None,
                 overrides: Mapping[str, Override] | None = None, *,
                 reference: str | None = None, entry: Entry | None = None,
                 summary: dict[str, Any] | None = None):
        if compilation is None and (summary is None or reference is None):
            raise TypeError("Model needs a compilation, or a cache entry's summary and the "
                            "model reference")
        self._compilation = compilation
        self.overrides = dict(overrides or {})
        self._reference = reference if reference is not None else \
            compilation.system.files[0].name
        self._entry = entry
        self._summary = summary if summary is not None else _summarize(compilation)
        self._equations: Equations | None = None
        self._compiled: Compiled | None = None

    def __repr__(self) -> str:
        def count(n: int, noun: str) -> str:
            return f"{n} {noun}{'' if n == 1 else 's'}"
        s = self._summary
        return (f"<Model '{s['name']}': {count(len(s['nodes']), 'node')}, "
                f"{count(len(s['elements']), 'element')}, "
                f"{count(len(s['parameters']), 'parameter')}, "
                f"{count(len(s['probes']), 'probe')}; states: {', '.join(s['states'])}>")

    # --- what a model is ---------------------------------------------------------------

    @property
    def compilation(self) -> Compilation:
        """Every intermediate of the pipeline (``ptmc/driver.py``): read back from the
        cache entry, or compiled again, on first use."""
        if self._compilation is None:
            found = self._entry.get("compilation") if self._entry is not None else None
            if found is None:
                from .driver import compile_model
                found = compile_model(self._reference, self.overrides)
                if self._entry is not None:
                    self._entry.put(compilation=found)
            self._compilation = found
        return self._compilation

    @property
    def system(self) -> System:
        """The elaborated model (``core/ir.py``): names bound, SI units, SymPy values."""
        return self.compilation.system

    @property
    def name(self) -> str:
        """The model's name (its ``model`` line, else the file name)."""
        return self._summary["name"]

    @property
    def description(self) -> str | None:
        """The text of the ``model`` line, if any."""
        return self._summary["description"]

    @property
    def states(self) -> tuple[str, ...]:
        """The gear states, in declaration order (``('default',)`` without any)."""
        return tuple(self._summary["states"])

    @property
    def nodes(self) -> tuple[str, ...]:
        """The node names, in declaration order."""
        return tuple(self._summary["nodes"])

    @property
    def elements(self) -> tuple[str, ...]:
        """The element and source names, in declaration order."""
        return tuple(self._summary["elements"])

    @property
    def probes(self) -> tuple[str, ...]:
        """The probe names, in declaration order."""
        return tuple(self._summary["probes"])

    @property
    def warnings(self) -> tuple[Diagnostic, ...]:
        """Located warnings about the model (a node connected to nothing, a parameter
        never used, …); ``render()`` words each one."""
        return tuple(self._summary["warnings"])

    @property
    def parameters(self) -> dict[str, tuple[float, str]]:
        """name → (SI value, SI unit)."""
        return dict(self._summary["parameters"])

    def _state_name(self, state: str | None) -> str:
        name = state if state is not None else self.states[0]
        if name not in self._summary["coordinates"]:
            raise UsageError(f"model '{self.name}' has no state '{name}' "
                             f"(states: {', '.join(self.states)})")
        return name

    def coordinates(self, state: str | None = None) -> tuple[str, ...]:
        """The reduced coordinates (surviving nodes) of ``state`` (default: the first)."""
        return tuple(self._summary["coordinates"][self._state_name(state)])

    # --- matrices and modes ----------------------------------------------------------------

    def reduced(self, state: str | None = None) -> ReducedSystem:
        """The reduced system of ``state`` (default: the first declared state)."""
        return self.compilation.reduced[self._state_name(state)]

    def matrices(self, state: str | None = None) -> StateMatrices:
        """The reduced M, C, K of ``state`` (SymPy), with what each eliminated coordinate
        equals and the parameter values."""
        import sympy as sp
        r = self.reduced(state)
        eliminated = {q: sum((c * sp.Symbol(s) for s, c in combo.items()), sp.Integer(0))
                      for q, combo in r.eliminated.items()}
        return StateMatrices(self.name, r.state, r.coordinates, r.M, r.C, r.K, eliminated,
                             self.parameters)

    def numeric_matrices(self, state: str | None = None) -> tuple[np.ndarray, ...]:
        """(M, C, K) of ``state`` as float arrays at the parameter values, in the order of
        :meth:`coordinates` [kg·m², N·m·s/rad, N·m/rad]."""
        name = self._state_name(state)
        if self._compilation is None and self._entry is not None:
            found = self._entry.get(f"numeric:{name}")
            if found is not None:
                return found
        found = self.reduced(name).numeric(self.system.values())
        if self._entry is not None:
            self._entry.put(**{f"numeric:{name}": found})
        return found

    def modes(self, state: str | None = None) -> list[Mode]:
        """The modes of ``state``. An unstable state does not raise: its unstable modes are
        flagged (``Mode.unstable``, ``Mode.growth_rate_per_s``; see ``runtime/modal.py``).
        Modes that double precision cannot resolve raise ModelError, located at the node of
        the coordinate most involved."""
        from .runtime.modal import modal_analysis
        name = self._state_name(state)
        M, C, K = self.numeric_matrices(name)
        try:
            return modal_analysis(M, C, K, self.coordinates(name))
        except ModalError as err:
            nodes = {n.name: n for n in self.system.nodes}
            where = next((nodes[q].span for q in err.coordinates if q in nodes), None)
            involved = f" (coordinates {', '.join(err.coordinates)})" if err.coordinates else ""
            raise ModelError.at(where, f"cannot compute the modes of state '{name}': "
                                       f"{err}{involved}") from None

    def matrices_json(self, state: str | None = None, numeric: bool = False) -> dict:
        """The document of ``ptmc matrices --format json`` (see the README)."""
        from .compiler import printing
        return printing.json_document(self.system, self.reduced(state), numeric)

    def modes_json(self, state: str | None = None) -> dict:
        """``{"model", "state", "stable", "modes": [Mode.as_dict()]}``; ``stable`` is false
        when any mode is unstable."""
        modes = self.modes(state)
        return {"model": self.name, "state": self._state_name(state),
                "stable": not any(m.unstable for m in modes),
                "modes": [m.as_dict() for m in modes]}

    # --- generated code and simulation ---------------------------------------------------

    @property
    def equations(self) -> Equations:
        """The simulation equations (full coordinates), built on first use."""
        if self._equations is None:
            from .compiler.equations import build_equations
            self._equations = build_equations(self.system, self.compilation.assembly)
        return self._equations

    @property
    def compiled(self) -> Compiled:
        """The model's generated code (numpy module, C library), made on first use; taken
        from the cache entry when it holds it."""
        if self._compiled is None:
            if self._entry is not None:
                from .cached_code import CachedCompiled
                self._compiled = CachedCompiled(self.name, self._entry, lambda: self.equations)
            else:
                from .simulation import Compiled
                self._compiled = Compiled(self.equations)
        return self._compiled

    def emit(self, target: str) -> dict[str, str]:
        """Generated code: {file name: text} for target ``python`` or ``c``. The file stem
        is the model name, capped in length (``core.naming.file_stem``)."""
        if target == "python":
            from .core.naming import file_stem
            return {f"{file_stem(self.name)}.py": self.compiled.python_source}
        if target == "c":
            files = getattr(self.compiled, "c_files", None)
            if files is None:
                from .compiler.emit_c import emit_c
                files = emit_c(self.equations)
            return dict(files)
        raise UsageError(f"unknown target '{target}' (python or c)")

    def simulate(self, t_end: float, *, backend: str = "c",
                 params: Mapping[str, object] | None = None, dt_out: float | None = None,
                 method: str = "dopri5", rtol: float = 1e-6, atol: float = 1e-9,
                 dt: float | None = None, state: str | None = None) -> Results:
        """Simulate from t = 0 to ``t_end`` [s]. ``params`` maps parameter names to SI
        numbers or to arrays (a batch: one run per element, stacked results).

        A run that cannot go on raises :class:`~ptmc.SimulationError` (an
        :class:`~ptmc.IntegrationError` when the solution diverges or the equations stop
        being finite), saying when, where and the likely cause; its ``results`` holds the
        rows computed until then."""
        from .simulation import run
        try:
            results = run(self.compiled, t_end, backend=backend, params=params,
                          dt_out=dt_out, method=method, rtol=rtol, atol=atol, dt=dt,
                          state=state)
        except IntegrationError as err:
            err.reword(f"{err}; {self._likely_cause(err.reason, method, dt, state)}")
            raise
        results.warnings = self._pending_commands(results)
        results.metadata.setdefault("massless", tuple(self._summary["massless"]))
        return results

    def _pending_commands(self, results: Results) -> list[Diagnostic]:
        """A warning, at its schedule line, for every engage command still waiting for
        synchronisation when the run ended."""
        logs = results.metadata.get("events") if results.batch else [results.events]
        found = []
        for member, log in enumerate(logs or []):
            last = {element: (t, new) for t, element, _, new in log}
            for element, (t, mode) in last.items():
                if mode != "armed":
                    continue
                a, b = self.system.element(element).ports
                import numpy as np
                speeds = [results.speed(p) if p is not None else None for p in (a, b)]
                end = [0.0 if s is None else float(np.asarray(s)[member][-1] if results.batch
                                                   else s[-1]) for s in speeds]
                prefix = f"parameter set {member}: " if results.batch else ""
                found.append(Diagnostic(
                    self._arming_schedule(element, t), f"{prefix}the command to engage "
                    f"'{element}' at t = {t:.9g} s never completed: it was still waiting for "
                    f"equal speeds when the run ended (w_rel = {end[1] - end[0]:.6g} rad/s at "
                    f"t = {float(results.time[-1]):.9g} s)", severity="warning"))
        return found

    def _arming_schedule(self, element: str, t: float) -> Span | None:
        """The schedule line whose action at t armed the element."""
        from .core.ir import evaluate
        values = self.system.values()
        for s in self.system.schedules:
            if s.action == "engage" and s.target != element:
                continue
            if s.action == "state" and element not in self.system.state(s.target).locked:
                continue
            if s.action != "disengage" and abs(evaluate(s.time, values) - t) <= 1e-9:
                return s.span
        return None

    def _likely_cause(self, reason: str, method: str, dt: float | None,
                      state: str | None) -> str:
        """Words for why an integration failed, for its message."""
        import numpy as np
        if reason in ("diverged", "not finite"):
            fastest = self._fastest_mode_hz(state)
            if method == "rk4" and fastest and dt and dt * 2 * np.pi * fastest > RK4_LIMIT:
                limit = RK4_LIMIT / (2 * np.pi * fastest)
                return (f"likely cause: a step too large for RK4: the fastest mode of state "
                        f"'{self.reduced(state).state}' is at {fastest:.6g} Hz, for which RK4 "
                        f"needs dt < {limit:.3g} s (dt is {dt:g} s); take a smaller dt, or "
                        "dopri5")
            return ("likely cause: an unstable element (a negative stiffness or damping, "
                    "perhaps from a parameter value) or a source that feeds energy in "
                    "without bound")
        if reason == "equations not finite":
            return ("likely cause: an expression that is not finite there (a division by "
                    "zero, the square root of a negative number, an overflow)")
        return ("likely cause: a discontinuity that is not declared (a source that switches "
                "with the motion: use a clutch, brake or lash element for that), or "
                "tolerances too tight for the model")

    def _fastest_mode_hz(self, state: str | None) -> float | None:
        """The highest undamped frequency of a state [Hz] (None if it cannot be had)."""
        import numpy as np
        import scipy.linalg
        try:
            M, _, K = self.numeric_matrices(state)
            if not M.size:
                return None
            top = float(np.max(scipy.linalg.eigh(K, M, eigvals_only=True)))
        except (np.linalg.LinAlgError, ValueError, UsageError):
            return None
        return float(np.sqrt(top) / (2 * np.pi)) if top > 0 else None

    def with_params(self, params: Mapping[str, Override]) -> Model:
        """The same model file recompiled with these overrides on top of the current ones."""
        return load(self._reference, {**self.overrides, **params})


def load(path: str, params: Mapping[str, Override] | None = None) -> Model:
    """Compile the model at ``path`` (or ``stdlib:NAME``) with optional parameter overrides
    (SI numbers, or text with a unit such as ``"1500 N*m/deg"``).

    An unchanged model (the same files, overrides and ptmc) is read back from the cache of
    compiled models (``ptmc/model_cache.py``) instead of being compiled again."""
    from . import model_cache
    reference = str(path)
    entry = model_cache.lookup(reference, params)
    if entry is not None and entry.hit:
        summary = entry.get("summary")
        if summary is not None:
            return Model(None, params, reference=reference, entry=entry, summary=summary)
        entry = model_cache.Entry(entry.path, entry.main)  # unusable: made anew
    model_cache.prime_parser()
    from .driver import compile_model
    from .dsl.includes import recording_reads
    with recording_reads() as reads:
        compilation = compile_model(reference, params)
    model = Model(compilation, params, reference=reference)
    if entry is not None and model_cache.record(entry, reads):
        entry.put(summary=model._summary, compilation=compilation)
        model._entry = entry
    return model
