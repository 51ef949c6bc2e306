"""Limits on what a model may ask of the compiler, so that hostile or mistyped text ends in a
located error quickly instead of a hang, a memory error or a Python recursion error.

Every limit is reported as a located :class:`~ptmc.core.errors.ModelError` (or a
:class:`~ptmc.core.diagnostics.UsageError` for the command line and the API). The table in
docs/language.md ("Limits") lists them; keep both in step.
"""

from __future__ import annotations

import sys

# --- files -------------------------------------------------------------------------------
MAX_MODEL_BYTES = 16 * 2**20   # size of one .ptm file (the main model or an included one)
MAX_CSV_BYTES = 64 * 2**20     # size of one CSV table file
MAX_INCLUDE_DEPTH = 32         # include "a.ptm" → include "b.ptm" → …, files deep
MODEL_SUFFIX = ".ptm"          # the only suffix an included file may have

# --- expressions -------------------------------------------------------------------------
MAX_NESTING = 100              # parentheses, calls, unary signs and '^' nested in one another
MAX_POWER_NESTING = 32         # '^' nested in one another: a^b^c… (SymPy recurses deeply on it)
MAX_EXPRESSION_NODES = 10_000  # numbers, names, operators and calls in one expression
MAX_LITERAL_DIGITS = 100       # significant digits of a number literal
MAX_HINT_NAME = 64             # a longer unknown name gets no "did you mean" hint

# --- numbers -----------------------------------------------------------------------------
LARGEST = sys.float_info.max   # 1.8e308: a constant beyond it is an error (it overflows a double)
SMALLEST = sys.float_info.min  # 2.2e-308: a nonzero exact constant below it is an error
MAX_EXACT_BITS = 4096          # an exact rational power needing more bits is computed in floats
MAX_SYMBOLIC_EXPONENT = 64     # |constant exponent| of an expression in parameters, e.g. (a+b)^64

# --- units -------------------------------------------------------------------------------
MAX_UNIT_POWER = 12            # |N| in a unit power m^N
MAX_DIM_EXPONENT = 64          # |exponent| (and its denominator) of each base dimension
