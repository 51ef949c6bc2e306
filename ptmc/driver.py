"""The whole pipeline on one screen. Each stage is a pure function.

    text ──parse──▶ AST ──elaborate──▶ System ──assemble──▶ Assembly ──reduce──▶ per state
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from .compiler.assembly import Assembly, assemble
from .compiler.reduction import ReducedSystem, reduce_state
from .core.ir import System
from .dsl.elaborate import Override, elaborate
from .dsl.includes import Program, load_program


@dataclass(frozen=True)
class Compilation:
    """Every intermediate of one run of the pipeline, for inspection and debugging."""

    program: Program                  # 1. parsed files, includes spliced in
    system: System                    # 2. names bound, SI units, dimensions checked
    assembly: Assembly                # 3. full-coordinate M, C, K and constraint rows
    reduced: dict[str, ReducedSystem]  # 4. per gear state: q = T q_r, reduced M, C, K


def compile_model(reference: str, overrides: Mapping[str, Override] | None = None
                  ) -> Compilation:
    """Run the pipeline on a model file (a path or ``stdlib:NAME``)."""
    program = load_program(reference)
    system = elaborate(program, overrides)
    assembly = assemble(system)
    reduced = {state.name: reduce_state(system, assembly, state) for state in system.states}
    return Compilation(program, system, assembly, reduced)
