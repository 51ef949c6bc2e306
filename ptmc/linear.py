"""The linear(ised) system of a gear state at an operating point, for the frequency-domain
analyses (``frf``, ``linearize``, ``order-response``, the ``modes`` of an operating point).

M, C, K are those of free vibration (couplings locked as the state says, backlash taken in
contact; a mesh whose stiffness varies over the mesh cycle, without backlash, by the
Jacobian of its force at the point — k at the point's mesh phase, with the slope of k(φ) —
instead of the cycle mean of free vibration), plus the **Jacobians of the explicit
torques** — torque sources that depend on angles or speeds (and tables and maps of them),
and the sliding torque of an open friction element whose μ depends on the slip speed — at
the operating point:

    K += −∂f/∂q,   C += −∂f/∂q̇     (f: the generalized forces of those torques)

The Jacobians are **symbolic** (SymPy derivatives of the model's own expressions, evaluated
at the point; a 1-D table's derivative is its segment's slope), except through a 2-D map,
whose derivative is a central difference of its bilinear interpolation. Hybrid elements are
in their mode at the point: friction and dogs stuck/engaged where the state locks them,
otherwise sliding in the direction of their slip speed (free at zero slip); backlash in
contact on the positive side.

The operating point (time t, every node's angle and speed) is, by choice:

- ``"initial"`` (default): t = 0, the initial conditions of the model (angles and speeds 0
  where not given);
- ``time=T``: the state a simulation (default options, C backend where available) reaches at
  time T (the gear state is the one asked for; a schedule that changed it is ignored);
- ``"equilibrium"``: the static equilibrium at t = 0 under the torques there with every
  speed 0: Kr q_r = Tᵀ f(q, 0), by Newton's method.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import sympy as sp

from .analysis import transformation
from .core.constants import SPEED_TOLERANCE
from .core.errors import UsageError
from .core.ir import evaluate
from .core.symbols import (
    STILL,
    TIME,
    Interp1,
    Interp1Slope,
    Interp2,
    angle_of,
    constraint_force,
    mode_of,
    slipped_of,
    speed_of,
    switched_of,
    torque_of,
)
from .elements import element_kind
from .runtime.frequency import Input, LinearSystem, Output

JACOBIAN_STEP = 1e-6
"""Relative step (of max(1, |x|)) of the central differences through 2-D maps."""
MAX_SETTLE_ROUNDS = 50  # rule rounds at the operating point (as the runtimes' Zeno guard)


def linear_system(model, state: str | None = None, point: dict | None = None) -> LinearSystem:
    """The :class:`~ptmc.runtime.frequency.LinearSystem` of ``state`` at ``point`` (from
    :func:`operating_point`; default: the initial one)."""
    reduced = model.reduced(state)
    system, assembly = model.system, model.compilation.assembly
    gear = system.state(reduced.state)
    point = point if point is not None else operating_point(model, state)
    values = system.values()
    full = assembly.coordinates
    index = {q: i for i, q in enumerate(full)}
    n = len(full)

    def matrix(sparse) -> np.ndarray:
        out = np.zeros((n, n))
        for (i, j), v in sparse.items():
            out[i, j] = evaluate(v, values)
        return out

    M, C, K = matrix(assembly.M), matrix(assembly.C), matrix(assembly.K)
    dC, dK = np.zeros((n, n)), np.zeros((n, n))
    modes = _modes(model, gear, point)
    where = {**values, **modes, **point["symbols"]}
    # constraint forces enter the torques linearly: any value will do where an expression
    # holding one is evaluated for a derivative (that of an open clutch's lock row, say)
    counts: dict[str, int] = {}
    for r in assembly.constraints:
        where[constraint_force(r.element, counts.get(r.element, 0))] = 0.0
        counts[r.element] = counts.get(r.element, 0) + 1
    contributions = {e.name: element_kind(e.kind).contribute(e) for e in system.elements}
    # explicit torques not already in K and C: their Jacobians; and those of elements whose
    # forces replace their local K and C at an operating point (less those K and C)
    for c in contributions.values():
        if not (c.linear or c.operating_forces):
            continue
        for node, force in c.forces:
            dq, dw = _gradient(force.xreplace(modes), full, where, system.tables)
            dK[index[node]] -= dq
            dC[index[node]] -= dw
        if c.operating_forces:
            for local, target in ((c.stiffness, dK), (c.damping, dC)):
                for p, row in zip(c.ports, local or (), strict=False):
                    for q, entry in zip(c.ports, row, strict=True):
                        if p is not None and q is not None:
                            target[index[p], index[q]] -= evaluate(entry, values)
    rows = [r for r in assembly.constraints if not r.lockable or r.element in gear.locked]
    G = np.zeros((len(rows), n))
    lambdas = []
    seen: dict[str, int] = {}
    for k, r in enumerate(rows):
        for q, coeff in r.terms:
            G[k, index[q]] += evaluate(coeff, values)
    for r in assembly.constraints:
        number = seen.get(r.element, 0)
        seen[r.element] = number + 1
        if any(r is x for x in rows):
            lambdas.append(constraint_force(r.element, number))
    T = transformation(model, state)
    inputs: dict[str, Input] = {}
    for e in system.elements:
        if e.kind == "torque":
            vector = np.zeros(n)
            a, b = e.ports
            for port, sign in ((a, -1.0), (b, 1.0)):
                if port is not None:
                    vector[index[port]] += sign
            inputs[e.name] = Input(e.name, "torque", vector)
        elif e.kind in ("angle", "speed"):
            k = next(k for k, r in enumerate(rows) if r.element == e.name)
            kept = [index[q] for q in reduced.coordinates]
            inputs[e.name] = Input(e.name, e.kind, _motion(G, kept, k, e.name))
    outputs: dict[str, Output] = {}
    for q in full:
        unit = np.zeros(n)
        unit[index[q]] = 1.0
        outputs[f"{q}.phi"] = Output(f"{q}.phi", "rad", unit, np.zeros(n), np.zeros(len(rows)))
        outputs[f"{q}.w"] = Output(f"{q}.w", "rad/s", np.zeros(n), unit, np.zeros(len(rows)))
    torques: dict[str, Output] = {}
    for e in system.elements:
        c = contributions[e.name]
        expr = c.torque.xreplace(modes)
        if c.linear or c.operating_forces:
            dq, dw = _gradient(expr, full, where, system.tables)
        else:   # backlash in contact: the torque on b of its linear(ised) local matrices
            dq, dw = _local_row(c, index, values)
        present = expr.free_symbols if isinstance(expr, sp.Basic) else set()
        force = np.array([evaluate(sp.diff(expr, lam), where) if lam in present else 0.0
                          for lam in lambdas])
        direct = {e.name: 1.0} if e.kind == "torque" else {}
        torques[e.name] = Output(f"{e.name}.tau", "N*m", dq, dw, force, direct)
        outputs[f"{e.name}.tau"] = torques[e.name]
    for p in system.probes:
        outputs[p.name] = _probe(p, torques, full, where, system.tables, len(rows), n)
    # the reduced matrices: the symbolic ones at the parameter values, plus Tᵀ J T
    Mr, Cr, Kr = reduced.numeric(values)
    if dC.any():
        Cr = Cr + T.T @ dC @ T
    if dK.any():
        Kr = Kr + T.T @ dK @ T
    return LinearSystem(model.name, reduced.state, reduced.coordinates, full, T, M, C + dC,
                        K + dK, G, inputs, outputs, point, (Mr, Cr, Kr))


def _modes(model, gear, point) -> dict[sp.Symbol, float]:
    """Every hybrid element's mode symbol → its mode at the point: the element's starting
    mode for the gear state (locked or not), then its own rules applied at the point as the
    runtimes apply them, leaving out the rules that need the holding torque or a command
    (nothing here is element-specific: the modes and rules are the element's data)."""
    symbols = point["symbols"]
    values = {**model.system.values(), **symbols}
    speeds = [abs(v) for k, v in symbols.items() if str(k).endswith(".w")]
    flags = {STILL: SPEED_TOLERANCE * max([1.0, *speeds])}
    out = {}
    for name, discrete in model.compilation.assembly.discrete:
        mode = discrete.locked if name in gear.locked else discrete.unlocked
        flags.update({slipped_of(name): 0.0, switched_of(name): 0.0})
        for _ in range(MAX_SETTLE_ROUNDS):
            target = _first_rule(discrete, mode, name, {**values, **flags})
            if target is None or target == mode:
                break
            mode = target
        out[mode_of(name)] = float(mode)
    return out


def _first_rule(discrete, mode: int, name: str, where: dict) -> int | None:
    """The target of the first automatic rule without a holding-torque condition whose
    condition holds at ``where`` (rules that still name unknown symbols are passed over)."""
    where = {**where, mode_of(name): mode}
    for rule in discrete.transitions:
        if rule.hold is not None or not rule.applies(mode, None):
            continue
        condition = rule.when.xreplace(where)
        if condition in (sp.true, sp.false):
            if condition is sp.true:
                return rule.target
            continue
        try:
            if bool(condition.xreplace(
                    {s: 0.0 for s in condition.free_symbols if ".lambda" in str(s)})):
                return rule.target
        except TypeError:  # still symbolic
            continue
    return None


def _motion(G: np.ndarray, kept: list[int], row: int, name: str) -> np.ndarray:
    """g of prescribed-motion row ``row``: G g = e_row, zero in the surviving coordinates
    ``kept`` (so that q_r stays the surviving nodes' angles)."""
    free = [i for i in range(G.shape[1]) if i not in kept]
    target = np.zeros(G.shape[0])
    target[row] = 1.0
    g = np.zeros(G.shape[1])
    solution, *_ = np.linalg.lstsq(G[:, free], target, rcond=None)
    g[free] = solution
    if not np.allclose(G @ g, target, atol=1e-9 * max(1.0, float(np.max(np.abs(G))))):
        raise UsageError(f"the prescribed motion '{name}' conflicts with the other "
                         "constraints of the state")
    return g


def _local_row(c, index: dict[str, int], values) -> tuple[np.ndarray, np.ndarray]:
    """−(K_e, C_e) row of the b port: the torque on b of a linearised element."""
    n = len(index)
    out = []
    for local in (c.stiffness, c.damping):
        row = np.zeros(n)
        if local is not None:
            for port, entry in zip(c.ports, local[1], strict=True):
                if port is not None:
                    row[index[port]] -= evaluate(entry, values)
        out.append(row)
    return out[0], out[1]


def _probe(p, torques, full, where, tables, rows: int, n: int) -> Output:
    dq, dw = _gradient(p.expr, full, where, tables)
    force, direct = np.zeros(rows), {}
    for name, y in torques.items():
        symbol = torque_of(name)
        if not p.expr.has(symbol):
            continue
        weight = _value(sp.diff(p.expr, symbol), where, tables)
        dq, dw, force = dq + weight * y.angle, dw + weight * y.speed, force + weight * y.force
        for k, v in y.direct.items():
            direct[k] = direct.get(k, 0.0) + weight * v
    return Output(p.name, p.unit, dq, dw, force, direct)


# ---- derivatives ----------------------------------------------------------------------------

def _gradient(expr: sp.Expr, full, where, tables) -> tuple[np.ndarray, np.ndarray]:
    """(∂expr/∂q, ∂expr/∂q̇) over the full coordinates at ``where``. An expression linear in
    the angles and speeds (a spring's or shaft's torque) gives its coefficients directly;
    any other is differentiated symbol by symbol."""
    n = len(full)
    dq, dw = np.zeros(n), np.zeros(n)
    if not isinstance(expr, sp.Basic):
        return dq, dw
    slots = {}
    names = {s.name: s for s in expr.free_symbols if isinstance(s, sp.Symbol)}
    for i, node in enumerate(full):
        for target, symbol in ((dq, angle_of(node)), (dw, speed_of(node))):
            if symbol.name in names:
                slots[names[symbol.name]] = (target, i)
    if not slots:
        return dq, dw
    linear = _linear_terms(expr, tuple(slots))
    if linear is not None:
        for symbol, coeff in linear.items():
            target, i = slots[symbol]
            target[i] += _value(coeff, where, tables)
        return dq, dw
    for symbol, (target, i) in slots.items():
        target[i] = _derivative(expr, symbol, where, tables)
    return dq, dw


def _linear_terms(expr: sp.Expr, symbols: tuple) -> dict | None:
    """{symbol: coefficient} when ``expr`` is a sum of terms each a coefficient free of the
    symbols times one of them (or free of them); None otherwise."""
    found: dict = {}
    for term in sp.Add.make_args(sp.expand(expr)):
        coeff, rest = term.as_independent(*symbols, as_Add=False)
        if rest == 1:
            continue
        if rest not in symbols:
            return None
        found[rest] = found.get(rest, 0) + coeff
    return found


def _derivative(expr: sp.Expr, symbol: sp.Symbol, where, tables) -> float:
    """∂expr/∂symbol at ``where``: symbolic (the symbol taken real, so that |x| has the
    derivative sign(x)); a central difference through 2-D maps, or where SymPy leaves a
    derivative it cannot evaluate."""
    if not expr.has(Interp2):
        x = sp.Dummy(str(symbol), real=True)
        d = sp.diff(expr.xreplace({symbol: x}), x)
        if not d.has(sp.Derivative, sp.Subs):
            try:
                return _value(d, {**where, x: where.get(symbol, 0.0)}, tables)
            except UsageError:
                pass
    x = float(where.get(symbol, 0.0))
    h = JACOBIAN_STEP * max(1.0, abs(x))
    up = _value(expr, {**where, symbol: x + h}, tables)
    down = _value(expr, {**where, symbol: x - h}, tables)
    return (up - down) / (2 * h)


def _value(expr: sp.Expr, where, tables) -> float:
    """The value of ``expr`` at ``where`` (parameters, t, angles, speeds, modes), tables
    interpolated as the runtime does."""
    if not isinstance(expr, sp.Basic):
        return float(expr)
    expr = expr.xreplace(where)
    if not isinstance(expr, sp.Basic):
        return float(expr)
    if expr.has(Interp1, Interp1Slope, Interp2):
        expr = expr.replace(lambda e: isinstance(e, (Interp1, Interp1Slope, Interp2)),
                            lambda e: sp.Float(_table(e, where, tables)))
    try:
        value = evaluate(expr, {})
    except ValueError:
        value = math.nan
    if not np.isfinite(value):
        raise UsageError(f"an expression of the model is not a finite number at the "
                         f"operating point ({expr})")
    return value


def _table(e, where, tables) -> float:
    args = [_value(a, where, tables) for a in e.args[1:]]
    table = tables[int(e.args[0])]
    x = np.asarray(table.x, float)
    if isinstance(e, Interp1):
        return float(np.interp(args[0], x, np.asarray(table.y, float)))
    if isinstance(e, Interp1Slope):
        if args[0] < x[0] or args[0] > x[-1] or len(x) < 2:
            return 0.0
        k = min(int(np.searchsorted(x, args[0], side="right")) - 1, len(x) - 2)
        return float((table.y[k + 1] - table.y[k]) / (x[k + 1] - x[k]))
    y = np.asarray(table.y, float)
    z = np.asarray(table.z, float)
    xa, ya = float(np.clip(args[0], x[0], x[-1])), float(np.clip(args[1], y[0], y[-1]))
    i = min(max(int(np.searchsorted(x, xa, side="right")) - 1, 0), max(len(x) - 2, 0))
    j = min(max(int(np.searchsorted(y, ya, side="right")) - 1, 0), max(len(y) - 2, 0))
    if len(x) == 1 or len(y) == 1:
        return float(z.ravel()[0])
    u = (xa - x[i]) / (x[i + 1] - x[i])
    v = (ya - y[j]) / (y[j + 1] - y[j])
    return float((1 - u) * (1 - v) * z[i, j] + u * (1 - v) * z[i + 1, j]
                 + (1 - u) * v * z[i, j + 1] + u * v * z[i + 1, j + 1])


# ---- operating points -----------------------------------------------------------------------

def operating_point(model, state: str | None = None, *, time: float | None = None,
                    equilibrium: bool = False) -> dict:
    """``{"kind", "t", "phi": {node: rad}, "w": {node: rad/s}, "symbols": {…}}`` (see the
    module docstring)."""
    if time is not None and equilibrium:
        raise UsageError("give either a time (--t) or --equilibrium, not both")
    system = model.system
    nodes = [n.name for n in system.nodes]
    if time is not None:
        if not np.isfinite(time) or time < 0:
            raise UsageError(f"--t must be a time ≥ 0 [s], not {time:g}")
        phi, w, t, kind = _simulated(model, state, time)
    else:
        values = system.values()
        given = {ic.node: ic for ic in system.initial}
        phi = {q: evaluate(given[q].phi, values) if q in given and given[q].phi is not None
               else 0.0 for q in nodes}
        w = {q: evaluate(given[q].w, values) if q in given and given[q].w is not None
             else 0.0 for q in nodes}
        t, kind = 0.0, "initial"
        if equilibrium:
            phi, w, kind = _equilibrium(model, state), {q: 0.0 for q in nodes}, "equilibrium"
    return _point(kind, t, phi, w)


def _point(kind, t, phi, w) -> dict:
    symbols = {TIME: float(t)}
    symbols.update({angle_of(q): float(v) for q, v in phi.items()})
    symbols.update({speed_of(q): float(v) for q, v in w.items()})
    return {"kind": kind, "t": float(t), "phi": dict(phi), "w": dict(w), "symbols": symbols}


def _simulated(model, state, time):
    nodes = [n.name for n in model.system.nodes]
    if time == 0:
        results = None
    else:
        try:
            results = model.simulate(time, state=state, rtol=1e-9, atol=1e-12)
        except UsageError:
            raise
        except Exception:  # no C compiler and the like: the Python backend
            results = model.simulate(time, state=state, backend="python", rtol=1e-9,
                                     atol=1e-12)
    if results is None:
        point = operating_point(model, state)
        return point["phi"], point["w"], 0.0, "simulated"
    phi = {q: float(results.angle(q)[-1]) for q in nodes}
    w = {q: float(results.speed(q)[-1]) for q in nodes}
    return phi, w, float(results.time[-1]), "simulated"


def _equilibrium(model, state, iterations: int = 50) -> dict[str, float]:
    """Newton on Tᵀ(f(T q_r) − K T q_r) = 0 at t = 0, speeds 0."""
    nodes = [n.name for n in model.system.nodes]
    reduced = model.reduced(state)
    T = transformation(model, state)
    x = np.zeros(T.shape[1])
    for _ in range(iterations):
        phi = dict(zip(nodes, T @ x, strict=True))
        point = _point("equilibrium", 0.0, phi, {q: 0.0 for q in nodes})
        lin = linear_system(model, state, point)
        Kr = T.T @ lin.K @ T
        residual = T.T @ (_forces(model, lin, point) - _stiffness(model) @ (T @ x))
        try:
            if np.linalg.cond(Kr) > 1e12:
                raise np.linalg.LinAlgError
            step = np.linalg.solve(Kr, residual)
        except np.linalg.LinAlgError:
            raise UsageError(f"state '{reduced.state}' has no static equilibrium: its "
                             "stiffness is singular there (a rigid-body mode: nothing holds "
                             "the drive against the loads); use --t T instead") from None
        x = x + step
        if np.linalg.norm(step) <= 1e-12 * max(1.0, float(np.linalg.norm(x))):
            return dict(zip(nodes, T @ x, strict=True))
    raise UsageError(f"the static equilibrium of state '{reduced.state}' was not found "
                     f"in {iterations} Newton steps")


def _stiffness(model) -> np.ndarray:
    assembly, values = model.compilation.assembly, model.system.values()
    K = np.zeros((len(assembly.coordinates),) * 2)
    for (i, j), v in assembly.K.items():
        K[i, j] = evaluate(v, values)
    return K


def _forces(model, lin: LinearSystem, point) -> np.ndarray:
    """The explicit torques' generalized forces at the point (full coordinates)."""
    system, assembly = model.system, model.compilation.assembly
    gear = system.state(lin.state)
    modes = _modes(model, gear, point)
    where = {**system.values(), **modes, **point["symbols"]}
    index = {q: i for i, q in enumerate(assembly.coordinates)}
    f = np.zeros(len(index))
    for e in system.elements:
        c = element_kind(e.kind).contribute(e)
        if c.linear:
            for node, force in c.forces:
                f[index[node]] += _value(force.xreplace(modes), where, system.tables)
    return f


# ---- linearisation -------------------------------------------------------------------------

@dataclass(frozen=True)
class Linearization:
    """Reduced M, C, K at an operating point (with the Jacobians of the explicit torques,
    ``dK`` and ``dC``, already added), and a state space of the chosen inputs and outputs
    (see :mod:`ptmc.runtime.frequency` for its states and units)."""

    model: str
    state: str
    coordinates: tuple[str, ...]
    operating_point: dict
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    dC: np.ndarray
    dK: np.ndarray
    inputs: tuple[str, ...]
    input_units: tuple[str, ...]
    outputs: tuple[str, ...]
    output_units: tuple[str, ...]
    states: tuple[str, ...]
    A: np.ndarray
    B: np.ndarray
    C_out: np.ndarray
    D: np.ndarray
    omitted: tuple[str, ...] = ()   # default outputs left out: not proper

    def state_space(self):
        """The realisation as a ``scipy.signal.StateSpace``."""
        import scipy.signal
        return scipy.signal.StateSpace(self.A, self.B, self.C_out, self.D)

    def as_dict(self) -> dict:
        point = self.operating_point
        return {
            "model": self.model, "state": self.state, "coordinates": list(self.coordinates),
            "operating_point": {"kind": point["kind"], "t": point["t"],
                                "phi": point["phi"], "w": point["w"]},
            "jacobians": "symbolic (central differences through 2-D maps)",
            "M": self.M.tolist(), "C": self.C.tolist(), "K": self.K.tolist(),
            "dC": self.dC.tolist(), "dK": self.dK.tolist(),
            "inputs": [{"name": n, "unit": u} for n, u in zip(self.inputs, self.input_units,
                                                              strict=True)],
            "outputs": [{"name": n, "unit": u} for n, u in zip(self.outputs,
                                                               self.output_units, strict=True)],
            "omitted_outputs": list(self.omitted),
            "states": list(self.states),
            "A": self.A.tolist(), "B": self.B.tolist(), "C_ss": self.C_out.tolist(),
            "D": self.D.tolist(),
        }

    def npz_arrays(self) -> dict[str, np.ndarray]:
        return {"M": self.M, "C": self.C, "K": self.K, "dC": self.dC, "dK": self.dK,
                "A": self.A, "B": self.B, "C_ss": self.C_out, "D": self.D,
                "coordinates": np.array(self.coordinates, dtype=str),
                "states": np.array(self.states, dtype=str),
                "inputs": np.array(self.inputs, dtype=str),
                "outputs": np.array(self.outputs, dtype=str)}


def linearize(model, state: str | None, point: dict, inputs: list[str] | None = None,
              outputs: list[str] | None = None) -> Linearization:
    """The :class:`Linearization` of ``state`` at ``point``. Default inputs: every torque
    source and prescribed motion; default outputs: every node speed, element torque and
    probe that has a proper state-space form (the others are listed in ``omitted``)."""
    lin = linear_system(model, state, point)
    Mr, Cr, Kr = lin.reduced
    _, C0, K0 = model.reduced(state).numeric(model.system.values())
    names_in = list(inputs) if inputs else list(lin.inputs)
    omitted: list[str] = []
    if outputs:
        names_out = list(outputs)
    else:
        names_out = [f"{q}.w" for q in lin.full_coordinates]
        names_out += [f"{e.name}.tau" for e in model.system.elements]
        names_out += [p.name for p in model.system.probes]
        proper = []
        for name in names_out:
            try:
                lin.state_space(names_in, [name])
                proper.append(name)
            except UsageError:
                omitted.append(name)
        names_out = proper
    A, B, Cm, D, states = lin.state_space(names_in, names_out)
    return Linearization(
        model.name, lin.state, lin.coordinates, point, Mr, Cr, Kr, Cr - C0, Kr - K0,
        tuple(names_in), tuple(lin.input(n).unit for n in names_in), tuple(names_out),
        tuple(lin.output(n).unit for n in names_out), tuple(states), A, B, Cm, D,
        tuple(omitted))
