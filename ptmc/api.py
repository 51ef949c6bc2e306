"""The Python API: ``ptmc.load(path)`` → :class:`Model`.

:func:`load` runs the pipeline (``ptmc/driver.py``) once per model content: its results are
kept in the cache of compiled models (``ptmc/model_cache.py``), so loading an unchanged
model again reads them back and imports no SymPy until a symbolic result is asked for.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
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
class CampbellDiagram:
    """Natural frequencies per state against the reference speed, with the crossings of the
    order lines (critical speeds)."""

    model: str
    reference: str
    orders: list[float]
    speed_rpm: np.ndarray
    frequencies: dict[str, list[tuple[int, float]]]   # state → (mode index, f [Hz])
    crossings: list

    def as_dict(self) -> dict:
        return {"model": self.model, "reference": self.reference, "orders": self.orders,
                "speed_rpm": [float(self.speed_rpm.min()), float(self.speed_rpm.max())],
                "states": [{"state": s, "modes": [{"index": i, "frequency_hz": f}
                                                  for i, f in modes]}
                           for s, modes in self.frequencies.items()],
                "crossings": [c.as_dict() for c in self.crossings]}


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


def _operating_angles(system: System) -> dict[str, float]:
    """Node → its initial angle [rad] (0 where none is given)."""
    from .core.ir import evaluate
    values = system.values()
    angles = {n.name: 0.0 for n in system.nodes}
    for ic in system.initial:
        if ic.phi is not None:
            angles[ic.node] = evaluate(ic.phi, values)
    return angles


def _regimes(compilation: Compilation) -> dict[str, str]:
    """Element → the first of its named regimes that holds at the initial angles."""
    if not compilation.assembly.regimes:
        return {}
    from .core.symbols import angle_of
    system = compilation.system
    known = {**system.values(),
             **{angle_of(q): v for q, v in _operating_angles(system).items()}}
    return {name: next((label for label, cond in regimes if bool(cond.xreplace(known))),
                       regimes[-1][0])
            for name, regimes in compilation.assembly.regimes}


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
        "regimes": _regimes(compilation),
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

    def reduced(self, state: str | None = None, at: float | None = None) -> ReducedSystem:
        """The reduced system of ``state`` (default: the first declared state), frozen at
        time ``at`` [s] when given (time-varying gear ratios take their value there)."""
        reduced = self.compilation.reduced[self._state_name(state)]
        return reduced if at is None else reduced.at(float(at), self.system.tables)

    def free_vibration(self, state: str | None = None, at: float | None = None
                       ) -> ReducedSystem:
        """The reduced system that ``matrices`` and ``modes`` describe: ``reduced(state,
        at)``, refused (ModelError at the element) when an element's behaviour is not a
        constant M, C, K over the node angles, and (UsageError) when the system varies in
        time and no time ``at`` is given to freeze it at."""
        for name, why in self.compilation.assembly.no_free_vibration:
            element = self.system.element(name)
            raise ModelError.at(element.span, f"no free-vibration analysis with "
                                f"{element.kind} '{name}': {why}")
        import sympy as sp

        from .core.symbols import TIME
        reduced = self._at_operating_point(self.reduced(state, at))
        if reduced.varies:
            varying = [f"{e.kind} '{e.name}'" for e in self.system.elements
                       if any(isinstance(v, sp.Basic) and v.has(TIME)
                              for v in e.attrs.values())]
            raise UsageError(f"state '{reduced.state}' varies in time (through "
                             f"{', '.join(varying)}): give the time T [s] to freeze it at "
                             f"(--at T; at=T in the API)")
        return reduced

    def operating_angles(self) -> dict[str, float]:
        """Node → the angle [rad] free vibration is taken at: its initial angle (0 where
        none is given). It matters only where a stiffness depends on the angles (the
        stages of a clutch damper)."""
        return _operating_angles(self.system)

    def regimes(self) -> dict[str, str]:
        """Element → the named regime (e.g. a damper's stage) it is in at the operating
        angles, for the elements whose stiffness depends on the angles."""
        found = self._summary.get("regimes")
        return dict(found) if found is not None else _regimes(self.compilation)

    def _at_operating_point(self, reduced: ReducedSystem) -> ReducedSystem:
        """``reduced`` with every Piecewise whose conditions depend on node angles replaced
        by its branch at the operating angles (a damper's stage stiffness, symbolically)."""
        import dataclasses

        import sympy as sp

        from .core.symbols import angle_of
        angles = {angle_of(q): v for q, v in self.operating_angles().items()}
        if not any(m.free_symbols & angles.keys() for m in (reduced.M, reduced.C, reduced.K)):
            return reduced
        known = {**self.system.values(), **angles}

        def branch(pw: sp.Piecewise) -> sp.Expr:
            for expr, cond in pw.args:
                if cond is sp.true or bool(cond.xreplace(known)):
                    return expr
            return sp.Integer(0)

        def settle(e: sp.Expr) -> sp.Expr:
            return e.replace(lambda x: isinstance(x, sp.Piecewise)
                             and any(c.free_symbols & angles.keys() for _, c in x.args),
                             branch)
        M, C, K = (m.applyfunc(settle) for m in (reduced.M, reduced.C, reduced.K))
        return dataclasses.replace(reduced, M=M, C=C, K=K)

    def matrices(self, state: str | None = None, at: float | None = None) -> StateMatrices:
        """The reduced M, C, K of ``state`` (SymPy), with what each eliminated coordinate
        equals and the parameter values; frozen at time ``at`` [s] where they vary in
        time."""
        import sympy as sp
        r = self.free_vibration(state, at)
        eliminated = {q: sum((c * sp.Symbol(s) for s, c in combo.items()), sp.Integer(0))
                      for q, combo in r.eliminated.items()}
        return StateMatrices(self.name, r.state, r.coordinates, r.M, r.C, r.K, eliminated,
                             self.parameters)

    def numeric_matrices(self, state: str | None = None, at: float | None = None
                         ) -> tuple[np.ndarray, ...]:
        """(M, C, K) of ``state`` as float arrays at the parameter values, in the order of
        :meth:`coordinates` [kg·m², N·m·s/rad, N·m/rad]; frozen at time ``at`` [s] where
        they vary in time (see :meth:`free_vibration`)."""
        name = self._state_name(state)
        if at is not None:
            return self.free_vibration(name, at).numeric(self.system.values())
        if self._compilation is None and self._entry is not None:
            found = self._entry.get(f"numeric:{name}")
            if found is not None:
                return found
        found = self.free_vibration(name).numeric(self.system.values())
        if self._entry is not None:
            self._entry.put(**{f"numeric:{name}": found})
        return found

    def modes(self, state: str | None = None, at: float | None = None, *,
              t: float | None = None, equilibrium: bool = False) -> list[Mode]:
        """The modes of ``state`` (frozen at time ``at`` [s] where it varies in time). An
        unstable state does not raise: its unstable modes are flagged (``Mode.unstable``,
        ``Mode.growth_rate_per_s``; see ``runtime/modal.py``). Modes that double precision
        cannot resolve raise ModelError, located at the node of the coordinate most
        involved. With ``t`` [s] or ``equilibrium``, the modes of the system linearised at
        that operating point (see :meth:`linearize`)."""
        from .runtime.modal import modal_analysis
        name = self._state_name(state)
        if t is not None or equilibrium:
            M, C, K = self.linear_system(name, t=t, equilibrium=equilibrium).reduced
        else:
            M, C, K = self.numeric_matrices(name, at)
        try:
            return modal_analysis(M, C, K, self.coordinates(name))
        except ModalError as err:
            nodes = {n.name: n for n in self.system.nodes}
            where = next((nodes[q].span for q in err.coordinates if q in nodes), None)
            involved = f" (coordinates {', '.join(err.coordinates)})" if err.coordinates else ""
            raise ModelError.at(where, f"cannot compute the modes of state '{name}': "
                                       f"{err}{involved}") from None

    def operating_point(self, state: str | None = None, *, t: float | None = None,
                        equilibrium: bool = False) -> dict:
        """The operating point of the linear analyses: the initial state (default), the
        state a simulation reaches at time ``t`` [s], or the static equilibrium (see
        ``ptmc/linear.py``)."""
        from .linear import operating_point
        self.reduced(state)
        return operating_point(self, state, time=t, equilibrium=equilibrium)

    def linear_system(self, state: str | None = None, *, t: float | None = None,
                      equilibrium: bool = False):
        """The :class:`~ptmc.runtime.frequency.LinearSystem` of ``state`` at an operating
        point (see :meth:`operating_point`): full and reduced M, C, K with the Jacobians of
        the explicit torques, the inputs and outputs."""
        from .linear import linear_system
        return linear_system(self, state, self.operating_point(state, t=t,
                                                               equilibrium=equilibrium))

    def frf(self, input: str, output: str, frequency_hz, *, state: str | None = None,
            t: float | None = None, equilibrium: bool = False):
        """The frequency response H(jω) = c(K − ω²M + jωC)⁻¹b (+ d) from ``input`` (a
        torque source [N·m], or a prescribed angle [rad] or speed [rad/s]) to ``output``
        (``NODE.phi``, ``NODE.w``, ``ELEMENT.tau``, a probe) at the frequencies [Hz] (all
        positive): a :class:`~ptmc.runtime.frequency.FrequencyResponse` (``magnitude`` in
        ``unit``, ``phase_deg``, complex ``response``)."""
        from .runtime.frequency import frequency_response
        return frequency_response(self.linear_system(state, t=t, equilibrium=equilibrium),
                                  input, output, frequency_hz)

    def linearize(self, state: str | None = None, *, t: float | None = None,
                  equilibrium: bool = False, inputs: list[str] | None = None,
                  outputs: list[str] | None = None):
        """Reduced M, C, K at an operating point and the state space (A, B, C, D) of the
        inputs and outputs: a :class:`~ptmc.linear.Linearization`; its
        ``state_space()`` is a ``scipy.signal.StateSpace``."""
        from .linear import linearize
        return linearize(self, state, self.operating_point(state, t=t,
                                                           equilibrium=equilibrium),
                         inputs, outputs)

    def campbell(self, orders, speed_rpm, of: str, states=None):
        """The Campbell diagram of the gear ``states`` (default: all) against the speed of
        node ``of`` [rpm]: a :class:`CampbellDiagram` with every elastic mode's undamped
        natural frequency [Hz] and the critical speeds n = 60·f/k where order k meets it
        within ``speed_rpm`` (see ``runtime/orders.py``)."""
        import numpy as np

        from .runtime.orders import check_orders, crossings
        self._check_node(of, "--of")
        orders = check_orders([float(k) for k in orders])
        speeds = np.asarray(speed_rpm, dtype=float).ravel()
        if not speeds.size or not np.all(np.isfinite(speeds)) or np.any(speeds < 0):
            raise UsageError("the speeds must be finite and not negative [rpm]")
        names = [self.reduced(s).state for s in (states or self.states)]
        frequencies = {s: [(m.index, m.frequency_hz) for m in self.modes(s)
                           if not m.unstable and not m.rigid and m.frequency_hz]
                       for s in names}
        return CampbellDiagram(self.name, of, orders, speeds, frequencies,
                               crossings(frequencies, orders, float(speeds.min()),
                                         float(speeds.max())))

    def order_response(self, excitations, speed_rpm, of: str, *, state: str | None = None,
                       outputs: list[str] | None = None, t: float | None = None,
                       equilibrium: bool = False):
        """The steady-state response to harmonic torques A·sin(k·θ + φ) of the orders k of
        node ``of``'s angle θ (``excitations``: :class:`~ptmc.runtime.orders.Excitation` or
        (target, order, amplitude [N·m], phase [deg]) tuples; a target is a node or a
        torque source) over ``speed_rpm`` [rpm]: a
        :class:`~ptmc.runtime.orders.OrderResponse` of ``outputs`` (default: every element
        torque and node speed)."""
        import numpy as np

        from .runtime.orders import Excitation, check_orders, order_response
        self._check_node(of, "--of")
        found = [e if isinstance(e, Excitation) else Excitation(*e) for e in excitations]
        if not found:
            raise UsageError("no excitation given")
        for e in found:
            if not (math.isfinite(e.amplitude) and math.isfinite(e.phase_deg)):
                raise UsageError(f"excitation at '{e.target}': amplitude and phase must be "
                                 "finite numbers")
        check_orders(sorted({e.order for e in found}), "excitation")
        speeds = np.asarray(speed_rpm, dtype=float).ravel()
        if not speeds.size or not np.all(np.isfinite(speeds)) or np.any(speeds <= 0):
            raise UsageError("the speeds must be positive finite numbers [rpm]")
        system = self.linear_system(state, t=t, equilibrium=equilibrium)
        if outputs is None:
            outputs = [f"{e.name}.tau" for e in self.system.elements]
            outputs += [f"{n.name}.w" for n in self.system.nodes]
        return order_response(system, of, speeds, found, list(outputs))

    def _check_node(self, node: str, option: str) -> None:
        names = [n.name for n in self.system.nodes]
        if node not in names:
            raise UsageError(f"{option} {node}: no node '{node}' (nodes: {', '.join(names)})")

    def matrices_json(self, state: str | None = None, numeric: bool = False,
                      at: float | None = None) -> dict:
        """The document of ``ptmc matrices --format json`` (see the README)."""
        from .compiler import printing
        return printing.json_document(self.system, self.free_vibration(state, at), numeric)

    def modes_json(self, state: str | None = None, at: float | None = None, *,
                   t: float | None = None, equilibrium: bool = False) -> dict:
        """``{"model", "state", "regimes", "stable", "modes": [Mode.as_dict()]}``;
        ``stable`` is false when any mode is unstable."""
        modes = self.modes(state, at, t=t, equilibrium=equilibrium)
        return {"model": self.name, "state": self._state_name(state),
                "regimes": self.regimes(),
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
        is the model name, capped in length (``core.naming.file_stem``). The ``c`` target
        is the model's ``.c`` and ``.h`` plus ptmc's engine (``ptmc_engine.c``,
        ``ptmc_engine.h``), which the model is built with."""
        if target == "python":
            from .core.naming import file_stem
            return {f"{file_stem(self.name)}.py": self.compiled.python_source}
        if target == "c":
            from .runtime.cengine import engine_files
            files = getattr(self.compiled, "c_files", None)
            if files is None:
                from .compiler.emit_c import emit_c
                files = emit_c(self.equations)
            return {**files, **engine_files()}
        raise UsageError(f"unknown target '{target}' (python or c)")

    def export_fmu(self, path: str | Path) -> Path:
        """Write an FMI 2.0 FMU of the model, for model exchange and co-simulation, to
        ``path`` (a ``.fmu`` zip): every parameter (SI unit, start, description), the
        ``input torque`` sources as inputs [N*m], every results column as an output, the
        engine's state vector as continuous states and the hybrid elements' event functions
        as event indicators (model exchange), a binary for this platform built with the
        system C compiler. Needs the fmpy package (its FMI headers)."""
        from . import __version__
        from .runtime.fmu import build_fmu
        return build_fmu(self, path, self.compiled.c_files, __version__)

    def sweep(self, params, t_end: float, *, backend: str = "c", dt_out: float | None = None,
              method: str = "dopri5", rtol: float = 1e-6, atol: float = 1e-9,
              dt: float | None = None, state: str | None = None, client=None,
              scheduler: str | None = None, workers: int | None = None,
              progress: bool = False, columns: str | Sequence[str] | None = None):
        """Simulate many parameter sets on Dask distributed; a :class:`ptmc.sweep.SweepResult`.

        ``params``: a mapping of parameter names to value lists (SI; the full-factorial
        product, the last name varying fastest) or a list of mappings (the listed sets).
        ``client``: a ``distributed.Client`` to use; otherwise ``scheduler`` (an address)
        or a new LocalCluster of ``workers`` single-threaded processes (default: every
        core), closed at the end. Each member runs from t = 0 to ``t_end`` [s] with the
        options of :meth:`simulate` on the output grid (no event rows); one that fails is
        in ``failures`` with its parameters and error, the others are kept. ``progress``:
        a bar over the members on a terminal. ``columns``: the columns to compute and keep
        (as in :meth:`simulate`; energies as ``energy.NAME``); None: all."""
        from .sweep import sweep
        return sweep(self, params, t_end, backend=backend, dt_out=dt_out, method=method,
                     rtol=rtol, atol=atol, dt=dt, state=state, client=client,
                     scheduler=scheduler, workers=workers, progress=progress,
                     columns=columns)

    def simulate(self, t_end: float, *, backend: str = "c",
                 params: Mapping[str, object] | None = None, dt_out: float | None = None,
                 method: str = "dopri5", rtol: float = 1e-6, atol: float = 1e-9,
                 dt: float | None = None, state: str | None = None,
                 progress: bool = False, columns: str | Sequence[str] | None = None) -> Results:
        """Simulate from t = 0 to ``t_end`` [s]. ``params`` maps parameter names to SI
        numbers or to arrays (a batch: one run per element, stacked results).
        ``method``: "dopri5" (adaptive Dormand–Prince 5(4)), "dop853" (adaptive
        Dormand–Prince 8(5,3), for tight tolerances), "rk4" (fixed step ``dt`` [s]) or
        "exponential" (exact steps of a linear time-invariant model, the sources as
        polynomials of degree 4 per step to ``rtol``; no stability limit, so stiff chains
        cost nothing; a usage error naming what is not linear for other models).
        ``progress``: a progress bar (tqdm, on standard error) when that is a terminal and
        the run lasts longer than about a second. ``columns``: the columns to compute and
        keep, as names or patterns (``"*.w"``, ``["shaft.tau", "energy.*"]``; a string may
        list several, comma-separated), the time always; None (the default): every signal
        and energy. The outputs of the elements, the kinetic and the potential energy are
        computed only when a column asked for needs them, so a run that keeps only angles
        and speeds makes its rows for the cost of a copy. Ctrl-C (SIGINT) stops the run within a
        fraction of a second in either backend with :class:`~ptmc.Interrupted`, whose
        ``results`` holds the rows computed so far.

        A run that cannot go on raises :class:`~ptmc.SimulationError` (an
        :class:`~ptmc.IntegrationError` when the solution diverges or the equations stop
        being finite), saying when, where and the likely cause; its ``results`` holds the
        rows computed until then."""
        from .simulation import run
        try:
            results = run(self.compiled, t_end, backend=backend, params=params,
                          dt_out=dt_out, method=method, rtol=rtol, atol=atol, dt=dt,
                          state=state, progress=progress, columns=columns)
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
                try:  # (a run that kept only some columns may not have these speeds)
                    speeds = [results.speed(p) if p is not None else None for p in (a, b)]
                    end = [0.0 if s is None else float(np.asarray(s)[member][-1]
                                                       if results.batch else s[-1])
                           for s in speeds]
                    slip = f"w_rel = {end[1] - end[0]:.6g} rad/s at "
                except KeyError:
                    slip = ""
                prefix = f"parameter set {member}: " if results.batch else ""
                found.append(Diagnostic(
                    self._arming_schedule(element, t), f"{prefix}the command to engage "
                    f"'{element}' at t = {t:.9g} s never completed: it was still waiting for "
                    f"equal speeds when the run ended ({slip}"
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
