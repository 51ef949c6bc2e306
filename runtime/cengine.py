"""The C engine: ptmc's model-independent C runtime, as source files and as a cached object.

The engine is ``ptmc_engine.h`` (with the numerical constants of
:mod:`ptmc.core.constants` generated into it) and ``ptmc_engine.c``, the parts under
``runtime/c/`` in order. ``ptmc emit --target c`` writes both beside a model's files; the
``c`` backend compiles the engine once per ptmc version, compiler and flags into an object
file in the cache (verified by its SHA-256 like every cache entry) and links each model's
small ``.c`` with it.
"""

from __future__ import annotations

from importlib import resources

from ..core.constants import c_defines
from ..core.tableaus import c_tableaus

HEADER = "ptmc_engine.h"
SOURCE = "ptmc_engine.c"
PARTS = ("ptmc_tables.c", "ptmc_system.c", "ptmc_motion.c", "ptmc_hybrid.c",
         "ptmc_integrate.c", "ptmc_simulate.c", "ptmc_main.c", "ptmc_step.c",
         "ptmc_exchange.c", "ptmc_linear.c")
_PREAMBLE = """/* ptmc engine (generated from ptmc's runtime/c/ parts; do not edit). */
#include "ptmc_engine.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
"""


def _part(name: str) -> str:
    return resources.files(__package__).joinpath("c", name).read_text(encoding="utf-8")


def engine_files() -> dict[str, str]:
    """``{"ptmc_engine.h": text, "ptmc_engine.c": text}``: the same bytes for one version."""
    header = _part(HEADER).replace("/* @CONSTANTS@ */", c_defines().rstrip())
    source = "\n".join([_PREAMBLE, *(_part(name).rstrip() + "\n" for name in PARTS)])
    source = source.replace("/* @TABLEAUS@ */", c_tableaus().rstrip())
    return {HEADER: header, SOURCE: source}
