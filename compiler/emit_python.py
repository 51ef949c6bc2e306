"""Python backend: one standalone module (numpy only), vectorised over a batch.

Every function takes arrays whose first axis is the batch: angles ``q`` and speeds ``w`` of
shape (batch, n), parameters ``p`` of shape (batch, n_p), constraint forces ``lam`` of shape
(batch, m), time ``t`` a float or an array of shape (batch,). Expressions are printed by
SymPy's NumPy printer (subclassed only to map symbols onto array columns and to print table
look-ups); model text never reaches the module except as ``repr`` string literals. Each
function also has a scalar twin ``NAME_one`` for one member (:mod:`emit_scalar`).
"""

from __future__ import annotations

import sympy as sp
from sympy.printing.numpy import NumPyPrinter

from .codegen import (
    GENERATOR_VERSION,
    Function,
    HybridTables,
    RuntimeHelperCalls,
    argument_symbols,
    common_subexpressions,
    derived_parameters,
    functions,
    hybrid_tables,
    outputs_with_constraint_forces,
    row_lossy,
    symbol_text,
)
from .emit_scalar import SCALAR_HELPERS, ScalarPrinter, scalar_function
from .equations import Equations
from .linear_form import linear_form


class ModulePrinter(RuntimeHelperCalls, NumPyPrinter):
    """NumPy printer that prints argument symbols as batch columns (``q[:, 3]``)."""

    def __init__(self, symbols: dict[sp.Symbol, tuple[str, int]]):
        super().__init__({"fully_qualified_modules": True, "allow_unknown_functions": False})
        self.arguments = symbols

    def _print_Symbol(self, expr: sp.Symbol) -> str:
        return symbol_text(self.arguments, expr, "_x")

    def _print_Integer(self, expr) -> str:
        # beyond 2**53 as a float: numpy cannot mix a Python int past int64 into float
        # arithmetic (1e19 N*m would overflow), and a double is what the value becomes
        value = int(expr)
        return str(value) if abs(value) < 2**53 else repr(float(value))

    def _print_Min(self, expr) -> str:
        return self._nested("numpy.minimum", expr.args)

    def _print_Max(self, expr) -> str:
        return self._nested("numpy.maximum", expr.args)

    def _print_Piecewise(self, expr) -> str:
        # nested numpy.where, not SymPy's numpy.select: the same first-true-branch choice,
        # without select's per-call broadcasting of every branch (10x slower on small
        # batches, where the hybrid runtime calls these functions one member at a time)
        pieces = list(expr.args)
        if pieces[-1].cond == sp.true:
            text = self._print(pieces.pop().expr)
        else:
            text = "numpy.nan"
        for piece in reversed(pieces):
            text = f"numpy.where({self._print(piece.cond)}, {self._print(piece.expr)}, {text})"
        return text

    def _nested(self, func: str, args) -> str:
        text = self._print(args[-1])
        for arg in reversed(args[:-1]):
            text = f"{func}({self._print(arg)}, {text})"
        return text



def emit_python(eqs: Equations) -> str:
    """The source text of the generated module. Same equations → same bytes."""
    printer = ModulePrinter(argument_symbols(eqs))
    scalar = ScalarPrinter(argument_symbols(eqs))
    out = [_header(eqs), _metadata(eqs), _RUNTIME_HELPERS, SCALAR_HELPERS]
    for fn in functions(eqs):
        replacements, reduced = common_subexpressions([e for _, e in fn.results])
        out.append(_function(fn, printer, replacements, reduced))
        out.append(scalar_function(fn, replacements, reduced, scalar))
    out.append(_derive(eqs, printer))
    out.append(_linear(eqs, printer))
    if not eqs.hybrids and not eqs.schedules:
        out.append(_SOLVE_IVP)
    return "\n".join(out).rstrip() + "\n"


def _linear(eqs: Equations, printer: ModulePrinter) -> str:
    """The affine form of the motion (compiler/linear_form.py) for the exponential
    integrator: LTI_REASON ('' when the model is linear and time-invariant), the Jacobian's
    positions and ``lti_jacobian``, the inputs' targets and ``lti_inputs`` (numpy only: the
    C backend runs this integrator's steps from the matrices the runtime builds)."""
    form = linear_form(eqs)
    lines = [f"LTI_REASON = {form.reason!r}",
             f"LTI_JACOBIAN_POSITIONS = {tuple(ij for ij, _ in form.jacobian)!r}",
             f"LTI_FORCE_TARGETS = {form.force_targets!r}",
             f"LTI_POWER_STATES = {form.power_states!r}",
             f"LTI_POWER_QUADRATIC_POSITIONS = {tuple(ij for ij, _ in form.power_quadratic)!r}"]
    text = "\n" + "\n".join(lines) + "\n"
    for fn in (Function("lti_jacobian", ("p", "mode"), (len(form.jacobian),),
                        tuple(((k,), e) for k, (_, e) in enumerate(form.jacobian)),
                        "entries of d(f, z')/d(q, w, z) at LTI_JACOBIAN_POSITIONS"),
               Function("lti_power_quadratic", ("p", "mode"), (len(form.power_quadratic),),
                        tuple(((k,), e) for k, (_, e) in enumerate(form.power_quadratic)),
                        "the power's quadratic coefficients at LTI_POWER_QUADRATIC_POSITIONS"),
               Function("lti_inputs", ("t", "p", "mode"), (len(form.inputs),),
                        tuple(((k,), e) for k, e in enumerate(form.inputs)),
                        "the inputs u(t): forcing (LTI_FORCE_TARGETS), then the power's "
                        "coefficients (LTI_POWER_STATES)")):
        replacements, reduced = common_subexpressions([e for _, e in fn.results])
        text += _function(fn, printer, replacements, reduced)
    return text


def _derive(eqs: Equations, printer: ModulePrinter) -> str:
    lines = ["def derive(p, fixed):",
             '    """Parameters defined from others, recomputed in order unless fixed[k]."""',
             "    p = numpy.array(numpy.asarray(p, dtype=float).T)"]
    for k, expr in derived_parameters(eqs):
        lines.append(f"    if not fixed[{k}]:")
        lines.append(f"        p[{k}] = {printer.doprint(expr)}")
    lines.append("    return numpy.ascontiguousarray(p.T)")
    return "\n" + "\n".join(lines) + "\n"


def _header(eqs: Equations) -> str:
    params = "\n".join(f"    {k:3d}  {p.name} [{p.unit}] = {p.value!r}"
                       for k, p in enumerate(eqs.parameters)) or "    (none)"
    coords = "\n".join(f"    {i:3d}  {c}" for i, c in enumerate(eqs.coordinates))
    outputs = "\n".join(f"    {k:3d}  {o.name} [{o.unit}]" for k, o in enumerate(eqs.outputs))
    doc = (f"Generated by ptmc (generator {GENERATOR_VERSION}) from model {eqs.model!r}. "
           "Do not edit.\n\n"
           "Full coordinates (columns of q and w, angles in rad, speeds in rad/s):\n"
           f"{coords}\n\nParameters (columns of p, SI units, defaults):\n{params}\n\n"
           f"Outputs (columns of outputs()):\n{outputs or '    (none)'}\n\n"
           "Every function takes arrays whose first axis is the batch and returns one;\n"
           "NAME_one is NAME for one member on floats (sequences in, a flat list out).\n")
    return repr_docstring(doc) + "\n\nimport numpy\n"


def repr_docstring(text: str) -> str:
    """A module docstring that no model text can close early."""
    body = text.replace("\\", "\\\\").replace('"""', '\\"\\"\\"')
    return f'"""{body}"""'


# The hybrid tables (codegen.HybridTables) as module constants: HYBRIDS (the element names),
# HYBRID_ROWS, and each other field in capitals (MODE_START, MODE_NAMES, … RULE_IMPULSIVE).
TABLE_CONSTANTS = {field: {"names": "HYBRIDS", "rows": "HYBRID_ROWS"}.get(field, field.upper())
                   for field in HybridTables.__dataclass_fields__}


def _metadata(eqs: Equations) -> str:
    hybrid = hybrid_tables(eqs)
    tables = ", ".join(
        f"(numpy.array({list(t.x)!r}), numpy.array({list(t.y)!r}), "
        + (f"numpy.array({[list(r) for r in t.z]!r})" if t.z is not None else "None") + ")"
        for t in eqs.tables)
    lines = [
        f"MODEL = {eqs.model!r}",
        f"DESCRIPTION = {eqs.description!r}",
        f"COORDINATES = {tuple(eqs.coordinates)!r}",
        f"TRANSLATIONAL = {tuple(eqs.translational)!r}",
        f"PARAMETERS = {tuple(p.name for p in eqs.parameters)!r}",
        f"PARAMETER_UNITS = {tuple(p.unit for p in eqs.parameters)!r}",
        f"DEFAULTS = {tuple(p.value for p in eqs.parameters)!r}",
        f"ROW_ELEMENTS = {tuple(r.element for r in eqs.rows)!r}",
        f"ROW_KINDS = {tuple(r.kind for r in eqs.rows)!r}",
        f"ROW_HAS_ANGLE = {tuple(r.angle is not None for r in eqs.rows)!r}",
        f"ELIMINATION_PRIORITY = {tuple(eqs.elimination_priority)!r}",
        f"MASS_POSITIONS = {tuple(ij for ij, _ in eqs.mass)!r}",
        f"STATES = {tuple(eqs.states)!r}",
        f"OUTPUTS = {tuple(o.name for o in eqs.outputs)!r}",
        f"OUTPUT_UNITS = {tuple(o.unit for o in eqs.outputs)!r}",
        f"OUTPUTS_WITH_CONSTRAINT_FORCES = {outputs_with_constraint_forces(eqs)!r}",
        f"GIVEN_PHI = {tuple(e is not None for e in eqs.initial_phi)!r}",
        f"GIVEN_W = {tuple(e is not None for e in eqs.initial_w)!r}",
        f"N = {eqs.n}",
        f"N_PARAMS = {len(eqs.parameters)}",
        f"N_ROWS = {len(eqs.rows)}",
        f"N_OUTPUTS = {len(eqs.outputs)}",
        f"N_BREAKPOINTS = {len(eqs.breakpoints)}",
        f"ELEMENT_STATES = {tuple((s.column, s.unit) for s in eqs.element_states)!r}",
        f"N_STATES = {len(eqs.element_states)}",
        f"ROW_VARIES = {tuple(r.varies for r in eqs.rows)!r}",
        f"ROW_LOSSY = {row_lossy(eqs)!r}",
        f"SCHEDULE = {tuple((s.action, s.target) for s in eqs.schedules)!r}",
        f"MOTIONLESS = {_motionless(eqs)!r}",
        f"N_HYBRID = {len(eqs.hybrids)}",
        *(f"{constant} = {getattr(hybrid, field)!r}"
          for field, constant in TABLE_CONSTANTS.items()),
        f"BOUNDS = {tuple((b.what, b.bound, b.unit) for b in eqs.bounds)!r}",
        f"_TABLES = ({tables}{',' if len(eqs.tables) == 1 else ''})",
    ]
    return "\n".join(lines) + "\n"


def _motionless(eqs: Equations) -> bool:
    """No row prescribes a motion and every row's r, ṙ and r̈ are 0 (constraint_motion is
    zero): the runtime may leave it out."""
    zero = sp.S.Zero
    return all(r.kind != "prescribed" and r.speed == zero and r.accel == zero
               and (r.angle is None or r.angle == zero) for r in eqs.rows)


# For models without hybrid elements or schedules: the whole motion as one first-order
# system in scipy.integrate.solve_ivp's convention (fixed text, like the helpers above).
_SOLVE_IVP = '''

def initial_state(p=DEFAULTS):
    """y(0) for :func:`rhs`: the given initial angles and speeds, the others solved from
    the constraint rows (least squares in the coordinates not given), then the element
    states' initial values. ``p``: the parameter values in PARAMETERS order."""
    P = numpy.asarray(p, dtype=float)[None]
    q, w = initial(P)[0]
    if N_ROWS:
        G = constraint_matrix(0.0, P)[0]
        r, rdot, _ = constraint_motion(0.0, P)[0]
        for values, given, target in ((q, GIVEN_PHI, r), (w, GIVEN_W, rdot)):
            free = ~numpy.array(given, dtype=bool)
            rest = target - G[:, ~free] @ values[~free]
            values[free] = numpy.linalg.lstsq(G[:, free], rest, rcond=None)[0]
    return numpy.concatenate([q, w, initial_states(P)[0]])


def rhs(t, y, p=DEFAULTS):
    """dy/dt for scipy.integrate.solve_ivp: y = (angles q [rad], speeds w [rad/s] of every
    coordinate in COORDINATES order, then the element states). The constraint rows hold at
    the acceleration level, M q'' = f + G^T lam with G q'' = r'' - G' w (a KKT solve), so
    start from :func:`initial_state`. ``p``: the parameter values in PARAMETERS order (after
    changing one that others derive from, pass derive(numpy.array([p]), [False] * N_PARAMS)[0]).

    Example::

        import numpy
        from scipy.integrate import solve_ivp
        import model  # this file
        solution = solve_ivp(model.rhs, (0.0, 1.0), model.initial_state(), rtol=1e-8,
                             atol=1e-10, args=(model.DEFAULTS,))
        speeds = solution.y[model.N:2 * model.N]
    """
    P = numpy.asarray(p, dtype=float)[None]
    T = numpy.full(1, float(t))
    q, w, z = y[None, :N], y[None, N:2 * N], y[None, 2 * N:]
    modes = numpy.zeros((1, 0))
    f = forces(T, q, w, z, P, modes)[0]
    M = mass(P)[0]
    if N_ROWS:
        G = constraint_matrix(T, P)[0]
        accel = constraint_motion(T, P)[0][2] - constraint_rate(T, P)[0] @ w[0]
        kkt = numpy.block([[M, G.T], [G, numpy.zeros((N_ROWS, N_ROWS))]])
        qdd = numpy.linalg.solve(kkt, numpy.concatenate([f, accel]))[:N]
    else:
        qdd = numpy.linalg.solve(M, f)
    return numpy.concatenate([w[0], qdd, state_rates(T, q, w, z, P, modes)[0]])
'''

_RUNTIME_HELPERS = '''
def _pulse_edge(t0, period, width, k):
    """t0 + k*period + width [s], in this order (the C runtime's ptmc_pulse_edge)."""
    start = t0 + k * period
    return start + width


def _pulse_train(t, t0, width, period):
    """Periodic pulse: 1 from each rising edge until its falling edge (_pulse_edge)."""
    t = numpy.asarray(t, dtype=float)
    with numpy.errstate(invalid="ignore", divide="ignore"):
        k = numpy.floor((t - t0) / period)
        k = numpy.where(t < _pulse_edge(t0, period, 0.0, k), k - 1, k)
        k = numpy.where(t >= _pulse_edge(t0, period, 0.0, k + 1), k + 1, k)
        on = (t >= t0) & (t < _pulse_edge(t0, period, width, k))
    return numpy.where(on, 1.0, 0.0)


def _interp1(k, x):
    """Table k at x: linear, constant beyond the ends."""
    xs, ys, _ = _TABLES[k]
    return numpy.interp(x, xs, ys)


def _interp1_slope(k, x):
    """Slope of table k at x (0 beyond the ends)."""
    xs, ys, _ = _TABLES[k]
    if len(xs) < 2:
        return numpy.zeros_like(numpy.asarray(x, dtype=float))
    slopes = numpy.diff(ys) / numpy.diff(xs)
    i = numpy.searchsorted(xs, x, side="right") - 1
    inside = (i >= 0) & (i < len(slopes))
    return numpy.where(inside, slopes[numpy.clip(i, 0, len(slopes) - 1)], 0.0)


def _interp2(k, x, y):
    """Map k at (x, y): bilinear, clamped to the map's range."""
    xs, ys, zs = _TABLES[k]
    zs = numpy.asarray(zs)
    x = numpy.clip(x, xs[0], xs[-1])
    y = numpy.clip(y, ys[0], ys[-1])
    i = numpy.clip(numpy.searchsorted(xs, x, side="right") - 1, 0, max(len(xs) - 2, 0))
    j = numpy.clip(numpy.searchsorted(ys, y, side="right") - 1, 0, max(len(ys) - 2, 0))
    i1 = numpy.minimum(i + 1, len(xs) - 1)
    j1 = numpy.minimum(j + 1, len(ys) - 1)
    wx = numpy.where(xs[i1] > xs[i], xs[i1] - xs[i], 1.0)
    wy = numpy.where(ys[j1] > ys[j], ys[j1] - ys[j], 1.0)
    dx = numpy.where(xs[i1] > xs[i], (x - xs[i]) / wx, 0.0)
    dy = numpy.where(ys[j1] > ys[j], (y - ys[j]) / wy, 0.0)
    return ((1 - dx) * (1 - dy) * zs[i, j] + dx * (1 - dy) * zs[i1, j]
            + (1 - dx) * dy * zs[i, j1] + dx * dy * zs[i1, j1])
'''


def _function(fn: Function, printer: ModulePrinter, replacements, reduced) -> str:
    """One function (``replacements``, ``reduced``: the common subexpressions of its
    results). Inside, arrays are transposed to (column, batch) so that every column is
    contiguous (elementwise numpy is several times faster on contiguous rows); the result
    is returned with the batch axis first, as the docstring says."""
    targets = [t for t, _ in fn.results]
    shape = ", ".join(map(str, fn.shape))
    lines = [f"def {fn.name}({', '.join(fn.args)}):",
             f'    """{fn.doc}; shape (batch, {shape})."""',
             "    batch = p.shape[0]"]
    for arg in fn.args:
        if arg not in ("t", "still"):
            lines.append(f"    {arg} = numpy.ascontiguousarray(numpy.asarray({arg}, "
                         f"dtype=float).T)")
    lines.append(f"    out = numpy.zeros(({shape}, batch))")
    for symbol, expr in replacements:
        lines.append(f"    {printer.doprint(symbol)} = {printer.doprint(expr)}")
    for target, expr in zip(targets, reduced, strict=True):
        index = ", ".join(str(i) for i in target)
        lines.append(f"    out[{index}] = {printer.doprint(expr)}")
    # the batch axis first (numpy.moveaxis(out, -1, 0), as a plain transpose: cheaper)
    axes = ", ".join(str(a) for a in (len(fn.shape), *range(len(fn.shape))))
    lines.append(f"    return out.transpose({axes})")
    return "\n" + "\n".join(lines) + "\n"
