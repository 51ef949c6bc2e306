"""C backend: one C99 translation unit and its header (libc and libm only).

The ``.c`` file holds, in order: the model's sizes and metadata as static const data (with
the hybrid elements' mode logics, lockable rows and sync flags, and the scheduled actions),
its tables, the model functions of :func:`~ptmc.compiler.codegen.functions` (printed by
SymPy's C99 printer, subclassed only to map symbols onto array elements, print table
look-ups and keep numbers exact, with CSE temporaries as ``const`` locals), ``derive``,
and the runtime: the template files under ``runtime/c/`` (the C twin of the Python
runtime: system, configurations, equations of motion, hybrid events, integrators,
simulation, ``main``), pasted verbatim except
that the prefix ``ptmc_model_`` becomes ``ptmc_<model>_`` (:func:`symbol_prefix`; a model
name longer than :data:`STEM_LENGTH` characters is capped there and in the file names, see
:func:`file_stem`). The ``.h`` is ``runtime/c/ptmc_model.h`` with the same prefix.

Safety: C identifiers come only from ``[A-Za-z0-9_]``; model text (names, units, the
description) reaches the C code only as string literals whose every character outside a
small safe set is an octal escape, and comments only through :func:`comment_text`, which
cannot close a comment, start a trigraph or splice a line. Same equations → same bytes.
"""

from __future__ import annotations

import math
from importlib import resources

import sympy as sp
from sympy.printing.c import C99CodePrinter

from ..core.naming import file_stem, symbol_prefix
from .codegen import (
    GENERATOR_VERSION,
    Function,
    argument_symbols,
    common_subexpressions,
    derived_parameters,
    functions,
    temporary_index,
)
from .equations import Equations

RUNTIME_FILES = ("ptmc_runtime.c", "ptmc_config.c", "ptmc_motion.c", "ptmc_hybrid.c",
                 "ptmc_integrate.c", "ptmc_simulate.c", "ptmc_main.c")
HEADER_TEMPLATE = "ptmc_model.h"
TABLES_TEMPLATE = "ptmc_tables.c"
PLACEHOLDER = "ptmc_model_"
ROW_KINDS = {"rigid": 0, "lockable": 1, "prescribed": 2}
LOGICS = {"friction": 0, "one_way": 1, "dog": 2, "lash": 3}  # PTMC_LOGIC_* of the runtime
ACTIONS = {"state": 0, "engage": 1, "disengage": 2}        # PTMC_SCHEDULE_*
# The model functions the C runtime calls (codegen's dense ``mass`` is not among them: the
# runtime builds M by rows from ``mass_entries`` and the static mass positions).
C_FUNCTIONS = ("mass_entries", "forces", "constraint_matrix", "constraint_motion", "powers",
               "potential", "outputs", "initial", "breakpoints", "hybrid_values",
               "schedule_times")
_MAX_LITERAL = 4000  # bytes; C99 compilers need only accept 4095 (-pedantic warns beyond)


_SAFE_LITERAL = set("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789"
                    " _.,:;=+-*/^()[]<>!#$%&'{}|~@")


def c_string(text: str) -> str:
    """A C string literal of ``text`` (UTF-8); every byte outside a safe set is an octal
    escape, so no quote, backslash, '?' (trigraphs) or control character appears raw."""
    out = []
    for byte in text.encode("utf-8"):
        ch = chr(byte)
        out.append(ch if ch in _SAFE_LITERAL else f"\\{byte:03o}")
    return '"' + "".join(out) + '"'


def c_char_array(name: str, text: str) -> str:
    """``static const char name[] = …;`` as a string literal, or as a list of character
    codes when the text is too long for a portable literal."""
    data = text.encode("utf-8")
    if len(data) <= _MAX_LITERAL:
        return f"static const char {name}[] = {c_string(text)};"
    codes = ", ".join(str(b) for b in data)
    return f"static const char {name}[] = {{{codes}, 0}};"


_SAFE_COMMENT = set("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789"
                    " _.,:;=+-*/^()[]<>!#$%&'{}|~@\"")


def comment_text(text: str) -> str:
    """Model text made safe inside a ``/* */`` comment: one line, no backslash or '?', and
    no ``*/`` or ``/*``."""
    safe = "".join(ch if ch in _SAFE_COMMENT else "_" for ch in text)
    while "*/" in safe or "/*" in safe:
        safe = safe.replace("*/", "* /").replace("/*", "/ *")
    return safe


def c_double(value: float) -> str:
    """A C double constant with exactly this value."""
    value = float(value)
    if math.isnan(value):
        return "NAN"
    if math.isinf(value):
        return "HUGE_VAL" if value > 0 else "-HUGE_VAL"
    return repr(value)


class ModelPrinter(C99CodePrinter):
    """C99 printer that prints argument symbols as array elements (``q[3]``), CSE
    temporaries as locals (``x4``), table look-ups as calls of the runtime's helpers, and
    every number exactly. Anything else it cannot print is an error (``strict``)."""

    def __init__(self, symbols: dict[sp.Symbol, tuple[str, int]], tables: tuple):
        # no math macros (M_PI_2, M_SQRT2, …): C99 does not define them
        super().__init__({"strict": True, "allow_unknown_functions": False, "math_macros": {}})
        self.arguments = symbols
        self.tables = tables
        self.used_tables: set[int] = set()
        self.used_helpers: set[str] = set()

    def _print_Symbol(self, expr: sp.Symbol) -> str:
        if expr in self.arguments:
            array, index = self.arguments[expr]
            return "t" if array == "t" else f"{array}[{index}]"
        k = temporary_index(expr)
        if k is not None:
            return f"x{k}"
        raise ValueError(f"symbol {expr} has no place in the generated code")

    def _table(self, k: sp.Expr, helper: str) -> int:
        index = int(k)
        if not 0 <= index < len(self.tables):
            raise ValueError(f"no table {index}")
        self.used_tables.add(index)
        self.used_helpers.add(helper)
        return index

    def _print_Interp1(self, expr) -> str:
        k = self._table(expr.args[0], "INTERP1")
        n = len(self.tables[k].x)
        return (f"ptmc_interp1(model_table{k}_x, model_table{k}_y, {n}, "
                f"{self._print(expr.args[1])})")

    def _print_Interp1Slope(self, expr) -> str:
        k = self._table(expr.args[0], "INTERP1_SLOPE")
        n = len(self.tables[k].x)
        return (f"ptmc_interp1_slope(model_table{k}_x, model_table{k}_y, {n}, "
                f"{self._print(expr.args[1])})")

    def _print_PulseEdge(self, expr) -> str:
        self.used_helpers.add("PULSE")
        return f"ptmc_pulse_edge({', '.join(self._print(a) for a in expr.args)})"

    def _print_PulseTrain(self, expr) -> str:
        self.used_helpers.add("PULSE")
        return f"ptmc_pulse({', '.join(self._print(a) for a in expr.args)})"

    def _print_Interp2(self, expr) -> str:
        k = self._table(expr.args[0], "INTERP2")
        table = self.tables[k]
        return (f"ptmc_interp2(model_table{k}_x, {len(table.x)}, model_table{k}_y, "
                f"{len(table.y)}, model_table{k}_z, {self._print(expr.args[1])}, "
                f"{self._print(expr.args[2])})")

    def _print_Float(self, expr) -> str:
        return c_double(float(expr))

    def _print_Integer(self, expr) -> str:
        value = int(expr)
        return str(value) if abs(value) < 2**31 else c_double(float(value))

    def _print_NumberSymbol(self, expr) -> str:  # pi, E, … as exact doubles (no M_PI in C99)
        return c_double(float(expr))

    _print_Pi = _print_NumberSymbol
    _print_Exp1 = _print_NumberSymbol

    def _print_Pow(self, expr) -> str:
        if expr.exp == 2:  # as numpy's x**2: one multiplication
            base = self.parenthesize(expr.base, 60)
            return f"({base}*{base})"
        return super()._print_Pow(expr)

    def _print_Piecewise(self, expr) -> str:
        """Nested conditional expressions on one line; NAN where no piece applies."""
        text = "NAN"
        for value, cond in reversed(expr.args):
            if cond == sp.true:
                text = self._print(value)
            else:
                text = f"(({self._print(cond)}) ? ({self._print(value)}) : ({text}))"
        return text


def emit_c(eqs: Equations) -> dict[str, str]:
    """``{"<stem>.c": text, "<stem>.h": text}`` for the model. Same equations → same bytes."""
    stem = file_stem(eqs.model)
    prefix = symbol_prefix(eqs.model)
    printer = ModelPrinter(argument_symbols(eqs), eqs.tables)
    available = {fn.name: fn for fn in functions(eqs)}
    missing = [name for name in C_FUNCTIONS if name not in available]
    if missing:
        raise ValueError(f"the C runtime needs the model functions {', '.join(missing)}")
    bodies = [_function(available[name], printer) for name in C_FUNCTIONS]
    bodies.append(_derive(eqs, printer))
    parts = [
        _banner(eqs, stem),
        f'#include "{stem}.h"\n\n'
        "#include <math.h>\n#include <stdarg.h>\n#include <stdio.h>\n#include <stdlib.h>\n"
        "#include <string.h>\n",
        _sizes(eqs),
        _metadata(eqs),
        _tables(eqs, printer.used_tables),
        "".join(f"#define PTMC_USE_{h}\n" for h in sorted(printer.used_helpers)),
        _template(TABLES_TEMPLATE),
        "/* ==== model functions ==== */\n" + "\n".join(bodies),
        *(_template(name) for name in RUNTIME_FILES),
    ]
    source = "\n".join(p.rstrip() + "\n" for p in parts if p).replace(PLACEHOLDER, prefix)
    return {f"{stem}.c": source, f"{stem}.h": _header(eqs, prefix)}


def has_events(eqs: Equations) -> bool:
    """Whether a run needs events (``runtime.simulate.is_hybrid`` on the equations): hybrid
    elements other than dogs held by the gear state, synchronising dogs, or schedules."""
    return bool(eqs.schedules) or any(h.logic != "dog" for h in eqs.hybrids)


def _template(name: str) -> str:
    return resources.files("ptmc.runtime").joinpath("c", name).read_text(encoding="utf-8")


def _header(eqs: Equations, prefix: str) -> str:
    upper = prefix.upper()
    n, outputs, hybrids = eqs.n, len(eqs.outputs), len(eqs.hybrids)
    macros = "\n".join([
        f"/* Sizes of model {comment_text(eqs.model)}. */",
        f"#define {upper}N_COORDINATES {n}",
        f"#define {upper}N_PARAMETERS {len(eqs.parameters)}",
        f"#define {upper}N_OUTPUTS {outputs}",
        f"#define {upper}N_STATES {len(eqs.states)}",
        f"#define {upper}N_HYBRIDS {hybrids}",
        f"#define {upper}STATE_SIZE {2 * n + 2 + hybrids}     /* q, w, W_in, E_diss, E_k */",
        f"#define {upper}N_COLUMNS {1 + 2 * n + outputs + 4 + hybrids}     /* of a result row */",
    ])
    text = _template(HEADER_TEMPLATE).replace("/* @MODEL_MACROS@ */", macros)
    text = text.replace("PTMC_MODEL_H", f"{upper}H").replace(PLACEHOLDER, prefix)
    banner = (f"/* Generated by ptmc (generator {GENERATOR_VERSION}) from model "
              f"{comment_text(eqs.model)}. Do not edit. */\n")
    return banner + text


def _banner(eqs: Equations, stem: str) -> str:
    lines = [f"Generated by ptmc (generator {GENERATOR_VERSION}) from model "
             f"{comment_text(eqs.model)}. Do not edit.",
             comment_text(eqs.description or ""), "",
             "Build the standalone program (CSV on stdout; --help lists the options):",
             f"    cc -O2 -std=c99 -o {stem} {stem}.c -lm",
             "or a shared library with the ABI of " + f"{stem}.h:",
             f"    cc -O2 -std=c99 -shared -fPIC -DPTMC_NO_MAIN -o lib{stem}.so {stem}.c -lm",
             "", "Full coordinates (q[i], w[i]: angle [rad], speed [rad/s]):"]
    lines += [f"    {i:3d}  {comment_text(c)}" for i, c in enumerate(eqs.coordinates)]
    lines += ["", "Parameters (p[k], SI units, defaults):"]
    lines += [f"    {k:3d}  {comment_text(p.name)} [{comment_text(p.unit)}] = {c_double(p.value)}"
              for k, p in enumerate(eqs.parameters)] or ["    (none)"]
    lines += ["", "Outputs (columns after q and w):"]
    lines += [f"    {k:3d}  {comment_text(o.name)} [{comment_text(o.unit)}]"
              for k, o in enumerate(eqs.outputs)] or ["    (none)"]
    lines += ["", "States (index: name):"]
    lines += [f"    {k:3d}  {comment_text(s)}" for k, (s, _) in enumerate(eqs.states)]
    body = "\n".join((" * " + line).rstrip() for line in lines)
    return "/*\n" + body + "\n */\n"


def _sizes(eqs: Equations) -> str:
    return "\n".join([
        "/* ==== model sizes ==== */",
        f"#define PTMC_N {eqs.n}    /* nodes: full coordinates */",
        f"#define PTMC_NP {len(eqs.parameters)}    /* parameters */",
        f"#define PTMC_NR {len(eqs.rows)}    /* constraint rows */",
        f"#define PTMC_NH {len(eqs.hybrids)}    /* hybrid elements (modes) */",
        f"#define PTMC_NSCH {len(eqs.schedules)}    /* scheduled actions */",
        f"#define PTMC_EVENTS {int(has_events(eqs))}    /* whether a run has events */",
        f"#define PTMC_NO {len(eqs.outputs)}    /* outputs */",
        f"#define PTMC_NB {len(eqs.breakpoints)}    /* breakpoints */",
        f"#define PTMC_NS {len(eqs.states)}    /* states */",
        f"#define PTMC_NM {len(eqs.mass)}    /* nonzero entries of M */",
        f"#define PTMC_MASS_DIAGONAL {int(all(i == j for (i, j), _ in eqs.mass))}",
        f"#define PTMC_GENERATOR {c_string(GENERATOR_VERSION)}",
    ]) + "\n"


def _array(ctype: str, name: str, items: list[str]) -> str:
    """A static const array; a dummy element when the list is empty (C has no empty
    arrays)."""
    values = items or ['""' if ctype.startswith("char") else "0"]
    return f"static const {ctype}{name}[{len(values)}] = {{{', '.join(values)}}};"


def _metadata(eqs: Equations) -> str:
    starts, locks = [0], []
    for _, rows in eqs.states:
        locks += [str(r) for r in rows]
        starts.append(len(locks))
    lines = [
        "/* ==== model metadata ==== */",
        c_char_array("model_name", eqs.model),
        c_char_array("model_description", eqs.description or ""),
        _array("char *const ", "model_coordinates", [c_string(c) for c in eqs.coordinates]),
        _array("char *const ", "model_parameters", [c_string(p.name) for p in eqs.parameters]),
        _array("char *const ", "model_parameter_units",
               [c_string(p.unit) for p in eqs.parameters]),
        _array("double ", "model_defaults", [c_double(p.value) for p in eqs.parameters]),
        _array("char *const ", "model_outputs_names", [c_string(o.name) for o in eqs.outputs]),
        _array("char *const ", "model_output_units", [c_string(o.unit) for o in eqs.outputs]),
        _array("char *const ", "model_states", [c_string(s) for s, _ in eqs.states]),
        "/* rows locked by state s: model_state_locks[model_state_start[s] .. [s + 1]) */",
        _array("int ", "model_state_start", [str(k) for k in starts]),
        _array("int ", "model_state_locks", locks),
        "/* per constraint row: 0 rigid, 1 lockable, 2 prescribed; whether r is an angle */",
        _array("int ", "model_row_kinds", [str(ROW_KINDS[r.kind]) for r in eqs.rows]),
        _array("int ", "model_row_has_angle", [str(int(r.angle is not None)) for r in eqs.rows]),
        "/* the element of each constraint row (messages) */",
        _array("char *const ", "model_row_elements", [c_string(r.element) for r in eqs.rows]),
        "/* positions (row, column) of the entries of M, by rows */",
        _array("int ", "model_mass_rows", [str(i) for (i, _), _ in eqs.mass]),
        _array("int ", "model_mass_columns", [str(j) for (_, j), _ in eqs.mass]),
        "/* coordinates in the order constraints eliminate them */",
        _array("int ", "model_elimination_priority", [str(i) for i in eqs.elimination_priority]),
        "/* which initial angles and speeds the model gives */",
        _array("int ", "model_given_phi", [str(int(e is not None)) for e in eqs.initial_phi]),
        _array("int ", "model_given_w", [str(int(e is not None)) for e in eqs.initial_w]),
        "/* hybrid elements: name, mode logic (PTMC_LOGIC_*), lockable row (-1: none), sync */",
        _array("char *const ", "model_hybrid_names", [c_string(h.element) for h in eqs.hybrids]),
        _array("int ", "model_hybrid_logic", [str(LOGICS[h.logic]) for h in eqs.hybrids]),
        _array("int ", "model_hybrid_rows", [str(h.row) for h in eqs.hybrids]),
        _array("int ", "model_hybrid_sync", [str(int(h.sync)) for h in eqs.hybrids]),
        "/* scheduled actions (PTMC_SCHEDULE_*) and their targets (a state, a hybrid) */",
        _array("int ", "model_schedule_actions", [str(ACTIONS[a.action]) for a in eqs.schedules]),
        _array("int ", "model_schedule_targets", [str(a.target) for a in eqs.schedules]),
    ]
    return "\n".join(lines) + "\n"


def _tables(eqs: Equations, used: set[int]) -> str:
    if not used:
        return ""
    lines = ["/* ==== tables (SI values; maps: z row-major over x, y) ==== */"]
    for k in sorted(used):
        table = eqs.tables[k]
        lines.append(f"/* {comment_text(table.name)} */")
        lines.append(_array("double ", f"model_table{k}_x", [c_double(v) for v in table.x]))
        lines.append(_array("double ", f"model_table{k}_y", [c_double(v) for v in table.y]))
        if table.z is not None:
            lines.append(_array("double ", f"model_table{k}_z",
                                [c_double(v) for row in table.z for v in row]))
    return "\n".join(lines) + "\n"


_ARGUMENT_TYPES = {"t": "double t", "q": "const double *q", "w": "const double *w",
                   "lam": "const double *lam", "p": "const double *p",
                   "mode": "const double *mode"}


def _function(fn: Function, printer: ModelPrinter) -> str:
    replacements, reduced = common_subexpressions([e for _, e in fn.results])
    size = math.prod(fn.shape)
    strides = [math.prod(fn.shape[d + 1:]) for d in range(len(fn.shape))]
    used = {printer.arguments[s][0] for _, e in fn.results for s in e.free_symbols
            if s in printer.arguments}
    args = ", ".join(_ARGUMENT_TYPES[a] for a in fn.args)
    doc = fn.doc.replace("at MASS_POSITIONS", "at model_mass_rows/columns")
    layout = " x ".join(map(str, fn.shape)) + (", row-major" if len(fn.shape) > 1 else "")
    lines = [f"/* {doc}; out: {layout} */",
             f"static void model_{fn.name}({args}, double *out)", "{"]
    targets = {sum(i * s for i, s in zip(t, strides, strict=True)) for t, _ in fn.results}
    if len(targets) < size:
        lines += ["    int k;", f"    for (k = 0; k < {size}; ++k)", "        out[k] = 0.0;"]
    lines += [f"    (void){a};" for a in fn.args if a not in used]
    if size == 0:
        lines.append("    (void)out;")
    for symbol, expr in replacements:
        ctype = "int" if isinstance(expr, sp.logic.boolalg.Boolean) else "double"
        lines.append(f"    const {ctype} {printer.doprint(symbol)} = {printer.doprint(expr)};")
    for (target, _), expr in zip(fn.results, reduced, strict=True):
        index = sum(i * s for i, s in zip(target, strides, strict=True))
        lines.append(f"    out[{index}] = {printer.doprint(expr)};")
    lines.append("}")
    return "\n".join(lines) + "\n"


def _derive(eqs: Equations, printer: ModelPrinter) -> str:
    lines = ["/* parameters defined from others, recomputed in order unless fixed[k] */",
             "static void model_derive(double *p, const int *fixed)", "{"]
    derived = derived_parameters(eqs)
    if not derived:
        lines += ["    (void)p;", "    (void)fixed;"]
    for k, expr in derived:
        lines.append(f"    if (fixed == NULL || !fixed[{k}])")
        lines.append(f"        p[{k}] = {printer.doprint(expr)};")
    lines.append("}")
    return "\n".join(lines) + "\n"
