"""The whole pipeline on one screen. Each stage is a pure function of the one before.

    text ──parse──▶ Program ──elaborate──▶ System ──assemble──▶ Assembly ──reduce──▶ per
    state ReducedSystem (matrices, modes) ──equations──▶ Equations ──emit──▶ generated files
    (numpy module; model C + the C engine) ──load──▶ a runnable backend

:func:`compile_model` runs the symbolic stages (what ``check``, ``matrices`` and ``modes``
need); :func:`run_chain` runs them all and returns every stage, for inspection, debugging
and tests. The API (:mod:`ptmc.api`) runs the same stages lazily, each on first use.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from .compiler.assembly import Assembly, assemble
from .compiler.equations import Equations, build_equations
from .compiler.reduction import ReducedSystem, reduce_state
from .core.ir import System
from .core.naming import file_stem
from .dsl.elaborate import Override, elaborate
from .dsl.includes import Program, load_program


@dataclass(frozen=True)
class Compilation:
    """The symbolic stages of one run of the pipeline."""

    program: Program                  # 1. parsed files, includes spliced in
    system: System                    # 2. names bound, SI units, dimensions checked
    assembly: Assembly                # 3. full-coordinate M, C, K, rows, modes and rules
    reduced: dict[str, ReducedSystem]  # 4. per gear state: q = T q_r, reduced M, C, K


@dataclass(frozen=True)
class Chain:
    """Every stage, from the text to a runnable backend."""

    compilation: Compilation  # 1–4
    equations: Equations      # 5. the simulation equations both generators print
    emitted: dict[str, str]   # 6. file name → text: the numpy module, model .c/.h, engine
    loaded: Any               # 7. the numpy module (python) or the C library (c); or None


def compile_model(reference: str, overrides: Mapping[str, Override] | None = None
                  ) -> Compilation:
    """Run the symbolic stages on a model file (a path or ``stdlib:NAME``)."""
    program = load_program(reference)
    system = elaborate(program, overrides)
    assembly = assemble(system)
    reduced = {state.name: reduce_state(system, assembly, state) for state in system.states}
    return Compilation(program, system, assembly, reduced)


def run_chain(reference: str, overrides: Mapping[str, Override] | None = None,
              backend: str | None = "python") -> Chain:
    """Run every stage; ``backend`` (python, c or None) says what to load."""
    from .compiler.emit_c import emit_c
    from .compiler.emit_python import emit_python
    from .runtime.cengine import engine_files
    from .simulation import Compiled, build_c_library

    compilation = compile_model(reference, overrides)
    equations = build_equations(compilation.system, compilation.assembly)
    emitted = {f"{file_stem(equations.model)}.py": emit_python(equations),
               **emit_c(equations), **engine_files()}
    loaded = {"python": lambda: Compiled(equations).module,
              "c": lambda: build_c_library(equations), None: lambda: None}[backend]()
    return Chain(compilation, equations, emitted, loaded)
