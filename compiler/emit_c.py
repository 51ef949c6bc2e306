"""C backend: a model's C99 file and header, for the model-independent engine.

The ``.c`` file describes the model for ptmc's C engine (``runtime/c/``, compiled once per
version and flags, linked with the model): its sizes and metadata as static const data
(names, constraint rows, the hybrid elements' modes, events and rules as the tables of
:class:`~ptmc.compiler.codegen.HybridTables`, the scheduled actions), its lookup tables,
the model functions of :func:`~ptmc.compiler.codegen.functions` (printed by SymPy's C99
printer, subclassed only to map symbols onto array elements, print table look-ups and keep
numbers exact, with CSE temporaries as ``const`` locals), ``derive``, one ``ptmc_model``
value holding all of it, the ABI functions ``ptmc_<model>_…`` (thin calls of the engine)
and a ``main()``. The prefix is :func:`symbol_prefix` (a model name longer than
``STEM_LENGTH`` characters is capped there and in the file names, see :func:`file_stem`).
Nothing of the engine is pasted into it.

Safety: C identifiers come only from ``[A-Za-z0-9_]``; model text (names, units, the
description) reaches the C code only as string literals whose every character outside a
small safe set is an octal escape, and comments only through :func:`comment_text`, which
cannot close a comment, start a trigraph or splice a line. Same equations → same bytes.
"""

from __future__ import annotations

import math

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
    hybrid_tables,
    row_lossy,
    symbol_text,
)
from .equations import Equations

ENGINE_HEADER = "ptmc_engine.h"  # the engine's header, beside the model's files
ROW_KINDS = {"rigid": 0, "lockable": 1, "prescribed": 2}   # PTMC_ROW_*
ACTIONS = {"state": 0, "engage": 1, "disengage": 2}        # PTMC_SCHEDULE_*
# The model functions the engine calls, in the order of ptmc_model's function pointers
# (codegen's dense ``mass`` and ``bounded_values`` are not among them: the engine builds M
# by rows from ``mass_entries``; parameter sets are checked before they reach it).
C_FUNCTIONS = ("mass_entries", "forces", "state_rates", "constraint_matrix",
               "constraint_rate", "constraint_motion", "powers", "potential", "outputs",
               "initial", "initial_states", "breakpoints", "event_values", "rule_when",
               "rule_hold", "schedule_times", "reaction_defect")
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
        return symbol_text(self.arguments, expr, "x")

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

    def _print_Modulo(self, expr) -> str:
        # the floored remainder (numpy.mod), not C's fmod, which keeps the sign of x
        return f"ptmc_mod({self._print(expr.args[0])}, {self._print(expr.args[1])})"

    def _print_sign(self, expr) -> str:
        # a double (SymPy's C printing, (x > 0) - (x < 0), is an int: 1/2*sign(x) would
        # divide integers), NaN for NaN as numpy.sign
        x = self._print(expr.args[0])
        return f"(({x}) > 0 ? 1.0 : (({x}) < 0 ? -1.0 : ({x}) * 0.0))"

    def _print_Float(self, expr) -> str:
        return c_double(float(expr))

    def _logic(self, expr, operator: str) -> str:
        # every operand in parentheses: no reliance on && binding tighter than || (and no
        # -Wparentheses warning)
        return f" {operator} ".join(f"({self._print(a)})" for a in expr.args)

    def _print_And(self, expr) -> str:
        return self._logic(expr, "&&")

    def _print_Or(self, expr) -> str:
        return self._logic(expr, "||")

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

    def _print_BooleanTrue(self, expr) -> str:  # C99 has no 'true' without <stdbool.h>
        return "1"

    def _print_BooleanFalse(self, expr) -> str:
        return "0"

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
        raise ValueError(f"the C engine needs the model functions {', '.join(missing)}")
    bodies = [_function(available[name], printer) for name in C_FUNCTIONS]
    bodies.append(_derive(eqs, printer))
    parts = [
        _banner(eqs, stem),
        f'#include "{stem}.h"\n\n#include <math.h>\n#include <stddef.h>\n',
        _metadata(eqs),
        _tables(eqs, printer.used_tables),
        "/* ==== model functions ==== */\n" + "\n".join(bodies),
        _definition(eqs),
        _abi(prefix),
    ]
    source = "\n".join(p.rstrip() + "\n" for p in parts if p)
    return {f"{stem}.c": source, f"{stem}.h": _header(eqs, prefix)}


def has_events(eqs: Equations) -> bool:
    """Whether a run needs events (``runtime.simulate.is_hybrid`` on the equations): a
    hybrid element that changes mode by itself, or schedules."""
    return bool(eqs.schedules) or any(h.discrete.automatic for h in eqs.hybrids)


def _header(eqs: Equations, prefix: str) -> str:
    upper = prefix.upper()
    n, nz, outputs, hybrids = eqs.n, len(eqs.element_states), len(eqs.outputs), len(eqs.hybrids)
    return "\n".join([
        f"/* Generated by ptmc (generator {GENERATOR_VERSION}) from model "
        f"{comment_text(eqs.model)}. Do not edit.",
        " *",
        " * The model's ABI: each function calls the ptmc engine (ptmc_engine.h documents",
        " * them, the state layout and the result rows) with this model's description. */",
        f"#ifndef {upper}H",
        f"#define {upper}H",
        "",
        f'#include "{ENGINE_HEADER}"',
        "",
        "#ifdef __cplusplus",
        'extern "C" {',
        "#endif",
        "",
        f"#define {upper}N_COORDINATES {n}",
        f"#define {upper}N_PARAMETERS {len(eqs.parameters)}",
        f"#define {upper}N_OUTPUTS {outputs}",
        f"#define {upper}N_STATES {len(eqs.states)}",
        f"#define {upper}N_ELEMENT_STATES {nz}",
        f"#define {upper}N_HYBRIDS {hybrids}",
        f"#define {upper}STATE_SIZE {2 * n + nz + 2 + hybrids}  /* q, w, z, W_in, E_diss, E_k */",
        f"#define {upper}N_COLUMNS {1 + 2 * n + nz + outputs + 4 + hybrids}     /* of a row */",
        "",
        "/* The model's description and its entry points into the engine. */",
        "/* (the engine's types under this model's names, as before the engine was shared) */",
        f"typedef ptmc_info {prefix}model_info;",
        f"typedef ptmc_result {prefix}result;",
        f"typedef ptmc_system {prefix}system;",
        *(_signature(prefix, returns, name, parameters) + ";"
          for returns, name, parameters, _ in ABI),
        "",
        "#ifdef __cplusplus",
        "}",
        "#endif",
        "",
        f"#endif /* {upper}H */",
        "",
    ])


# The model's ABI: (return type, name after the prefix, parameters, body). Each is a thin
# call of the engine with the model's description (D); ptmc_engine.h documents them.
D = "&model_definition"
ABI = (
    ("const ptmc_model *", "definition", "void", f"return {D};"),
    ("const ptmc_info *", "info", "void", "return &model_info;"),
    ("const char *", "mode_name", "int element, int mode",
     f"return ptmc_mode_name({D}, element, mode);"),
    ("void ", "derive", "double *p, const int *fixed", "model_derive(p, fixed);"),
    ("int ", "simulate", "const double *p, double t_end, double dt_out, int method, "
     "double rtol, double atol, double dt, int state, long max_steps, ptmc_result **result",
     f"return ptmc_simulate({D}, p, t_end, dt_out, method, rtol, atol, dt,\n"
     "                         state, max_steps, result);"),
    ("void ", "free_result", "ptmc_result *result", "ptmc_free_result(result);"),
    ("int ", "check", "const double *p, int state, int member, char *message, size_t size",
     f"return ptmc_check({D}, p, state, member, message, size);"),
    ("ptmc_system *", "system_new",
     "const double *p, int state, int *status, char *message, size_t size",
     f"return ptmc_system_new({D}, p, state, status, message, size);"),
    ("void ", "system_free", "ptmc_system *system", "ptmc_system_free(system);"),
    ("int ", "initial_state", "ptmc_system *system, double *y, char *message, size_t size",
     "return ptmc_initial_state(system, y, message, size);"),
    ("int ", "set_modes",
     "ptmc_system *system, const double *modes, char *message, size_t size",
     "return ptmc_set_modes(system, modes, message, size);"),
    ("void ", "rhs", "ptmc_system *system, double t, const double *y, double *dydt",
     "ptmc_rhs(system, t, y, dydt);"),
    ("void ", "outputs", "ptmc_system *system, double t, const double *y, double *row",
     "ptmc_outputs(system, t, y, row);"),
    ("void ", "project", "ptmc_system *system, double t, double *y",
     "ptmc_project(system, t, y);"),
)


def _signature(prefix: str, returns: str, name: str, parameters: str, width: int = 90) -> str:
    """``returns prefix+name(parameters)``, wrapped at ``width`` with continuation lines
    aligned after the parenthesis."""
    head = f"{returns}{prefix}{name}("
    lines, line = [], head
    for k, parameter in enumerate(parameters.split(", ")):
        piece = parameter + (", " if k < parameters.count(", ") else ")")
        if len(line) + len(piece.rstrip()) > width and line.strip() != head.strip():
            lines.append(line.rstrip())
            line = " " * len(head)
        line += piece
    return "\n".join([*lines, line])


def _abi(prefix: str) -> str:
    """The model's ABI functions: thin calls of the engine with its description."""
    lines = ["/* ==== the model's ABI (ptmc_engine.h documents each function) ==== */"]
    for returns, name, parameters, body in ABI:
        lines += [_signature(prefix, returns, name, parameters), "{", f"    {body}", "}"]
    lines += ["", "#ifndef PTMC_NO_MAIN",
              f"int main(int argc, char **argv) {{ return ptmc_main({D}, argc, argv); }}",
              "#endif"]
    return "\n".join(lines) + "\n"


def _definition(eqs: Equations) -> str:
    """The model's ``ptmc_info`` and ``ptmc_model`` values (field order of ptmc_engine.h)."""
    n, nz = eqs.n, len(eqs.element_states)
    tables = hybrid_tables(eqs)
    info = ", ".join([
        "model_name", "model_description", c_string(GENERATOR_VERSION), str(n),
        str(len(eqs.parameters)), str(len(eqs.outputs)), str(len(eqs.rows)),
        str(len(eqs.states)), str(1 + 2 * n + nz + len(eqs.outputs) + 4 + len(eqs.hybrids)),
        "model_coordinates", "model_parameters", "model_parameter_units", "model_defaults",
        "model_outputs_names", "model_output_units", "model_states", str(len(eqs.hybrids)),
        "model_hybrid_names", str(int(has_events(eqs))), str(nz), "model_element_states",
        "model_element_state_units", "model_translational"])
    sizes = [n, len(eqs.parameters), len(eqs.rows), len(eqs.hybrids), nz, len(eqs.outputs),
             len(eqs.breakpoints), len(eqs.states), len(eqs.schedules), len(eqs.mass),
             tables.events, len(tables.rule_target),
             int(all(i == j for (i, j), _ in eqs.mass))]
    fields = ["&model_info", *map(str, sizes),
              "model_state_start", "model_state_locks", "model_row_kinds",
              "model_row_has_angle", "model_row_varies", "model_row_elements",
              "model_mass_rows", "model_mass_columns", "model_elimination_priority",
              "model_given_phi", "model_given_w", "model_hybrid_rows", "model_mode_start",
              "model_mode_locks", "model_hold_mode", "model_unlocked", "model_locked",
              "model_mode_names", "model_event_start", "model_automatic", "model_rule_element",
              "model_rule_command", "model_rule_source", "model_rule_target",
              "model_rule_needs_hold",
              "model_rule_impulsive", "model_schedule_actions", "model_schedule_targets",
              "model_row_lossy",
              *(f"model_{name}" for name in C_FUNCTIONS), "model_derive"]
    body = ",\n    ".join(fields)
    return (f"/* ==== the model, for the engine ==== */\n"
            f"static const ptmc_info model_info = {{{info}}};\n\n"
            f"static const ptmc_model model_definition = {{\n    {body},\n}};\n")


def _banner(eqs: Equations, stem: str) -> str:
    lines = [f"Generated by ptmc (generator {GENERATOR_VERSION}) from model "
             f"{comment_text(eqs.model)}. Do not edit.",
             comment_text(eqs.description or ""), "",
             "Build the standalone program (CSV on stdout; --help lists the options) with",
             "ptmc's engine beside it (ptmc emit writes ptmc_engine.c and ptmc_engine.h):",
             f"    cc -O2 -std=c99 -o {stem} {stem}.c ptmc_engine.c -lm",
             "or a shared library with the ABI of " + f"{stem}.h:",
             f"    cc -O2 -std=c99 -shared -fPIC -DPTMC_NO_MAIN -o lib{stem}.so {stem}.c "
             "ptmc_engine.c -lm",
             "", "Full coordinates (q[i], w[i]: angle [rad], speed [rad/s]):"]
    lines += [f"    {i:3d}  {comment_text(c)}" for i, c in enumerate(eqs.coordinates)]
    lines += ["", "Parameters (p[k], SI units, defaults):"]
    lines += [f"    {k:3d}  {comment_text(p.name)} [{comment_text(p.unit)}] = {c_double(p.value)}"
              for k, p in enumerate(eqs.parameters)] or ["    (none)"]
    lines += ["", "Element states (z[i]):"]
    lines += [f"    {i:3d}  {comment_text(s.column)} [{comment_text(s.unit)}]"
              for i, s in enumerate(eqs.element_states)] or ["    (none)"]
    lines += ["", "Outputs (columns after q, w and z):"]
    lines += [f"    {k:3d}  {comment_text(o.name)} [{comment_text(o.unit)}]"
              for k, o in enumerate(eqs.outputs)] or ["    (none)"]
    lines += ["", "States (index: name):"]
    lines += [f"    {k:3d}  {comment_text(s)}" for k, (s, _) in enumerate(eqs.states)]
    body = "\n".join((" * " + line).rstrip() for line in lines)
    return "/*\n" + body + "\n */\n"


def _array(ctype: str, name: str, items: list[str]) -> str:
    """A static const array; a dummy element when the list is empty (C has no empty
    arrays)."""
    values = items or ['""' if ctype.startswith("char") else "0"]
    return f"static const {ctype}{name}[{len(values)}] = {{{', '.join(values)}}};"


def _ints(name: str, values) -> str:
    return _array("int ", name, [str(int(v)) for v in values])


def _metadata(eqs: Equations) -> str:
    tables = hybrid_tables(eqs)
    starts, locks = [0], []
    for _, rows in eqs.states:
        locks += [str(r) for r in rows]
        starts.append(len(locks))
    lines = [
        "/* ==== model metadata ==== */",
        c_char_array("model_name", eqs.model),
        c_char_array("model_description", eqs.description or ""),
        _array("char *const ", "model_coordinates", [c_string(c) for c in eqs.coordinates]),
        "/* per coordinate: 1 for a mass (columns NAME.x [m], NAME.v [m/s]) */",
        _ints("model_translational", [c in eqs.translational for c in eqs.coordinates]),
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
        _array("int ", "model_row_varies", [str(int(r.varies)) for r in eqs.rows]),
        "/* per constraint row: the hybrid element of its reaction defect, -1: none */",
        _ints("model_row_lossy", row_lossy(eqs)),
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
        "/* element states: results columns and units */",
        _array("char *const ", "model_element_states",
               [c_string(s.column) for s in eqs.element_states]),
        _array("char *const ", "model_element_state_units",
               [c_string(s.unit) for s in eqs.element_states]),
        "/* hybrid elements: their modes, event slots and rules (ptmc_engine.h, ptmc_model) */",
        _array("char *const ", "model_hybrid_names", [c_string(h) for h in tables.names]),
        _ints("model_hybrid_rows", tables.rows),
        _ints("model_mode_start", tables.mode_start),
        _array("char *const ", "model_mode_names", [c_string(m) for m in tables.mode_names]),
        _ints("model_mode_locks", tables.mode_locks),
        _ints("model_hold_mode", tables.hold_mode),
        _ints("model_unlocked", tables.unlocked),
        _ints("model_locked", tables.locked),
        _ints("model_event_start", tables.event_start),
        _ints("model_automatic", tables.automatic),
        _ints("model_rule_element", tables.rule_element),
        _ints("model_rule_command", tables.rule_command),
        _ints("model_rule_source", tables.rule_source),
        _ints("model_rule_target", tables.rule_target),
        _ints("model_rule_needs_hold", tables.rule_needs_hold),
        _ints("model_rule_impulsive", tables.rule_impulsive),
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
                   "z": "const double *z", "lam": "const double *lam", "p": "const double *p",
                   "mode": "const double *mode", "still": "double still",
                   "slipped": "const double *slipped", "switched": "const double *switched",
                   "hold": "const double *hold"}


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
