"""The Python API: ``ptmc.load(path)`` → :class:`Model`."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import sympy as sp

from .compiler import printing
from .compiler.equations import Equations, build_equations
from .compiler.reduction import ReducedSystem
from .driver import Compilation, compile_model
from .dsl.diagnostics import UsageError
from .dsl.elaborate import Override
from .runtime.modal import Mode, modal_analysis
from .runtime.results import Results
from .simulation import Compiled, run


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
        values = {sp.Symbol(n): v for n, (v, _) in self.parameters.items()}
        return {name: np.array(m.xreplace(values).evalf().tolist(), dtype=float).reshape(m.shape)
                for name, m in (("M", self.M), ("C", self.C), ("K", self.K))}


class Model:
    """A compiled model: its states, parameters, per-state matrices and modes."""

    def __init__(self, compilation: Compilation, overrides: Mapping[str, Override] | None = None):
        self.compilation = compilation
        self.system = compilation.system
        self.overrides = dict(overrides or {})
        self._equations: Equations | None = None
        self._compiled: Compiled | None = None

    @property
    def name(self) -> str:
        return self.system.name

    @property
    def description(self) -> str | None:
        return self.system.description

    @property
    def states(self) -> tuple[str, ...]:
        return self.system.state_names

    @property
    def parameters(self) -> dict[str, tuple[float, str]]:
        """name → (SI value, SI unit)."""
        return {p.name: (p.value, p.unit) for p in self.system.parameters}

    def reduced(self, state: str | None = None) -> ReducedSystem:
        """The reduced system of ``state`` (default: the first declared state)."""
        name = state if state is not None else self.states[0]
        try:
            return self.compilation.reduced[name]
        except KeyError:
            raise UsageError(f"model '{self.name}' has no state '{name}' "
                             f"(states: {', '.join(self.states)})") from None

    def matrices(self, state: str | None = None) -> StateMatrices:
        r = self.reduced(state)
        eliminated = {q: sum((c * sp.Symbol(s) for s, c in combo.items()), sp.Integer(0))
                      for q, combo in r.eliminated.items()}
        return StateMatrices(self.name, r.state, r.coordinates, r.M, r.C, r.K, eliminated,
                             self.parameters)

    def modes(self, state: str | None = None) -> list[Mode]:
        r = self.reduced(state)
        M, C, K = r.numeric(self.system.values())
        return modal_analysis(M, C, K, r.coordinates)

    def matrices_json(self, state: str | None = None, numeric: bool = False) -> dict:
        return printing.json_document(self.system, self.reduced(state), numeric)

    def modes_json(self, state: str | None = None) -> dict:
        return {"model": self.name, "state": self.reduced(state).state,
                "modes": [m.as_dict() for m in self.modes(state)]}

    @property
    def equations(self) -> Equations:
        """The simulation equations (full coordinates), built on first use."""
        if self._equations is None:
            self._equations = build_equations(self.system, self.compilation.assembly)
        return self._equations

    @property
    def compiled(self) -> Compiled:
        if self._compiled is None:
            self._compiled = Compiled(self.equations)
        return self._compiled

    def emit(self, target: str) -> dict[str, str]:
        """Generated code: {file name: text} for target ``python`` or ``c``. The file stem
        is the model name, capped in length (``compiler.emit_c.file_stem``)."""
        if target == "python":
            from .compiler.emit_c import file_stem
            return {f"{file_stem(self.name)}.py": self.compiled.python_source}
        if target == "c":
            from .compiler.emit_c import emit_c
            return emit_c(self.equations)
        raise UsageError(f"unknown target '{target}' (python or c)")

    def simulate(self, t_end: float, *, backend: str = "c",
                 params: Mapping[str, object] | None = None, dt_out: float | None = None,
                 method: str = "dopri5", rtol: float = 1e-6, atol: float = 1e-9,
                 dt: float | None = None, state: str | None = None) -> Results:
        """Simulate from t = 0 to ``t_end`` [s]. ``params`` maps parameter names to SI
        numbers or to arrays (a batch: one run per element, stacked results)."""
        return run(self.compiled, t_end, backend=backend, params=params, dt_out=dt_out,
                   method=method, rtol=rtol, atol=atol, dt=dt, state=state)

    def with_params(self, params: Mapping[str, Override]) -> Model:
        """The same model file recompiled with these overrides on top of the current ones."""
        return load(self.system.files[0].name, {**self.overrides, **params})


def load(path: str, params: Mapping[str, Override] | None = None) -> Model:
    """Compile the model at ``path`` (or ``stdlib:NAME``) with optional parameter overrides
    (SI numbers, or text with a unit such as ``"1500 N*m/deg"``)."""
    return Model(compile_model(str(path), params), params)
