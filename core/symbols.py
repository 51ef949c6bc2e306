"""Symbols and functions that model expressions use beyond plain parameters.

- :data:`TIME` (``t`` [s]) and the node quantities ``NODE.phi`` [rad] and ``NODE.w`` [rad/s];
- ``ELEMENT.tau`` [N·m], the torque an element passes to its b end (probes only);
- constraint forces λ of constraint rows (element torques of gears, couplings, prescribed
  motions), which the runtime computes from the full-coordinate equations;
- element states ``ELEMENT.NAME`` (continuous states an element integrates, such as a
  variator's film twist) and, for the discrete behaviour of hybrid elements, the mode
  ``ELEMENT.mode``, the holding torque ``ELEMENT.hold``, the flags ``ELEMENT.slipped`` and
  ``ELEMENT.switched`` and the speed tolerance :data:`STILL`, which the runtime provides;
- table look-ups, as SymPy functions that every printer knows: :class:`Interp1` (linear
  interpolation in a 1-D table, held constant beyond its ends) and :class:`Interp2`
  (bilinear in a 2-D map), with the derivative of a 1-D table, :class:`Interp1Slope`;
- :class:`Modulo`, the floored remainder of ``mod(x, y)`` (and of periodic tables, whose
  argument is wrapped into their x range).

The time helpers ``step``, ``ramp``, ``pulse`` and ``sine`` are Piecewise/sin expressions in
:data:`TIME`, built by :func:`time_helper`.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import sympy as sp

from .units import Dim

TIME = sp.Symbol("t")


def angle_of(node: str) -> sp.Symbol:
    return sp.Symbol(f"{node}.phi")


def speed_of(node: str) -> sp.Symbol:
    return sp.Symbol(f"{node}.w")


def torque_of(element: str) -> sp.Symbol:
    return sp.Symbol(f"{element}.tau")


def mode_of(element: str) -> sp.Symbol:
    """The discrete mode of a hybrid element: the index of one of its modes."""
    return sp.Symbol(f"{element}.mode")


def state_of(element: str, name: str) -> sp.Symbol:
    """A continuous state of an element (``ELEMENT.NAME``, e.g. ``cvu.twist``)."""
    return sp.Symbol(f"{element}.{name}")


def hold_of(element: str) -> sp.Symbol:
    """The torque [N·m] the element would pass to its b end if it were locked now (its
    lockable row in its hold mode): what a stick-slip rule compares with the capacity."""
    return sp.Symbol(f"{element}.hold")


def slipped_of(element: str) -> sp.Symbol:
    """1 when the element left a locking mode at the current instant, else 0."""
    return sp.Symbol(f"{element}.slipped")


def switched_of(element: str) -> sp.Symbol:
    """1 when the element changed mode at the current instant, else 0."""
    return sp.Symbol(f"{element}.switched")


# Speeds within this of 0 count as 0 [rad/s]: SPEED_TOLERANCE times the largest |ω| (at
# least 1 rad/s), which the runtime computes from the state. No model name holds an '@'.
STILL = sp.Symbol("@still")

# The mesh phase φ [rad] in an attribute that varies over one mesh cycle (a mesh's ``k``
# and ``te0``): ``phase`` in the model text; the element replaces it by its own phase.
MESH_PHASE = sp.Symbol("@phase")


def constraint_force(element: str, row: int = 0) -> sp.Symbol:
    """λ of the ``row``-th constraint row of ``element`` [N·m for rotational rows]."""
    return sp.Symbol(f"{element}.lambda{row}")


@dataclass(frozen=True)
class Table:
    """A 1-D table y(x) (``z`` is None) or a 2-D map z(x, y); values in SI units.

    ``x`` (and ``y`` for a map) are strictly increasing; ``z[i][j]`` is the value at
    (x[i], y[j]).
    """

    name: str
    x: tuple[float, ...]
    y: tuple[float, ...]
    z: tuple[tuple[float, ...], ...] | None
    x_dim: Dim
    y_dim: Dim
    z_dim: Dim | None
    periodic: bool = False  # repeats its x range: x is wrapped into [x[0], x[-1])

    @property
    def period(self) -> float:
        """The length of the x range [x unit, SI]; 0 for a one-row table."""
        return self.x[-1] - self.x[0]

    @property
    def is_map(self) -> bool:
        return self.z is not None

    @property
    def value_dim(self) -> Dim:
        return self.z_dim if self.z_dim is not None else self.y_dim


class Interp1(sp.Function):
    """Interp1(k, x): table number k (an Integer) at x, linear, constant beyond the ends."""

    nargs = 2

    def fdiff(self, argindex: int = 2):
        if argindex != 2:
            raise sp.ArgumentIndexError(self, argindex)
        return Interp1Slope(*self.args)


class Interp1Slope(sp.Function):
    """d/dx of Interp1(k, x): the slope of the segment containing x (0 beyond the ends)."""

    nargs = 2

    def fdiff(self, argindex: int = 2):
        return sp.Integer(0)  # piecewise constant


class Interp2(sp.Function):
    """Interp2(k, x, y): map number k at (x, y), bilinear, clamped to the map's range."""

    nargs = 3


class Modulo(sp.Function):
    """Modulo(x, y) = x − y·⌊x/y⌋: the floored remainder, in [0, y) for y > 0 and in (y, 0]
    for y < 0 (as numpy.mod and Python's %; C's fmod differs for negative x). Its
    derivative is 1 in x (away from the jumps) and −⌊x/y⌋ in y. Evaluated when both
    arguments are numbers (y ≠ 0); printed by both backends."""

    nargs = 2

    @classmethod
    def eval(cls, x, y):
        if x.is_number and y.is_number and y.is_zero is False and x.is_real and y.is_real:
            return x - y * sp.floor(x / y)
        return None

    def fdiff(self, argindex: int = 1):
        if argindex == 1:
            return sp.Integer(1)
        if argindex == 2:
            x, y = self.args
            return -sp.floor(x / y)
        raise sp.ArgumentIndexError(self, argindex)


def frozen(expr: sp.Expr, t: float, tables: tuple[Table, ...]) -> sp.Expr:
    """``expr`` at time ``t`` [s]: :data:`TIME` replaced by ``t`` and every table look-up
    whose arguments are then numbers replaced by its value (linear, clamped like the
    runtimes). What a time-varying gear ratio or capacity is when frozen (``--at T``)."""
    if not isinstance(expr, sp.Basic) or not expr.has(TIME):
        return expr
    return looked_up(expr.xreplace({TIME: sp.Float(t)}), tables)


def looked_up(expr: sp.Expr, tables: tuple[Table, ...]) -> sp.Expr:
    """``expr`` with every table look-up whose arguments are numbers replaced by its value
    (linear, clamped like the runtimes)."""
    if not isinstance(expr, sp.Basic):
        return expr

    def value(call: sp.Function) -> sp.Expr:
        table = tables[int(call.args[0])]
        if isinstance(call, Interp2):
            return sp.Float(_bilinear(table, float(call.args[1]), float(call.args[2])))
        x = min(max(float(call.args[1]), table.x[0]), table.x[-1])
        k = max(0, min(len(table.x) - 2, bisect.bisect_right(table.x, x) - 1))
        x0, x1 = table.x[k], table.x[k + 1] if len(table.x) > 1 else table.x[k]
        y0, y1 = table.y[k], table.y[k + 1] if len(table.y) > 1 else table.y[k]
        if isinstance(call, Interp1Slope):
            return sp.Float((y1 - y0) / (x1 - x0) if x1 != x0 and table.x[0] < float(
                call.args[1]) < table.x[-1] else 0.0)
        return sp.Float(y0 if x1 == x0 else y0 + (y1 - y0) * (x - x0) / (x1 - x0))

    def numeric_call(e: sp.Basic) -> bool:
        return isinstance(e, Interp1 | Interp1Slope | Interp2) and all(
            a.is_number for a in e.args)

    return expr.replace(numeric_call, value)


def _bilinear(table: Table, x: float, y: float) -> float:
    """The map ``table`` at (x, y), bilinear, clamped to its range."""
    def cell(axis: tuple[float, ...], v: float) -> tuple[int, float]:
        v = min(max(v, axis[0]), axis[-1])
        if len(axis) == 1:
            return 0, 0.0
        k = max(0, min(len(axis) - 2, bisect.bisect_right(axis, v) - 1))
        return k, (v - axis[k]) / (axis[k + 1] - axis[k])
    (i, u), (j, w) = cell(table.x, x), cell(table.y, y)
    z = table.z
    i1, j1 = min(i + 1, len(table.x) - 1), min(j + 1, len(table.y) - 1)
    return ((1 - u) * (1 - w) * z[i][j] + u * (1 - w) * z[i1][j]
            + (1 - u) * w * z[i][j1] + u * w * z[i1][j1])
# A periodic pulse(t0, width, period) stops the integrator exactly at the edges of its
# first PULSE_PERIODS_RESOLVED periods (the stops are a fixed list in the generated code);
# later edges are found by the step-size control (dopri5) or fall inside a step (rk4).
PULSE_PERIODS_RESOLVED = 100


def pulse_edge_value(t0: float, period: float, width: float, k: float) -> float:
    """t0 + k·period + width [s] in doubles, in this order (as the generated code does)."""
    start = t0 + k * period
    return start + width


def pulse_train_value(t: float, t0: float, width: float, period: float) -> float:
    """The periodic pulse at t, deciding each edge against :func:`pulse_edge_value`."""
    if not t >= t0:
        return 0.0
    k = math.floor((t - t0) / period)
    if t < pulse_edge_value(t0, period, 0.0, k):
        k -= 1
    elif t >= pulse_edge_value(t0, period, 0.0, k + 1):
        k += 1
    return 1.0 if t < pulse_edge_value(t0, period, width, k) else 0.0


class PulseEdge(sp.Function):
    """PulseEdge(t0, period, width, k): the time t0 + k·period + width [s] of an edge of a
    periodic pulse (width 0: the k-th rising edge), computed in doubles in that order by
    every printer. It stays unevaluated, so that the integrator's stop times and
    :class:`PulseTrain` compare the very same doubles: at its stop time the pulse has the
    value after the edge, just before it the value before."""

    nargs = 4

    def _eval_evalf(self, prec):
        if all(a.is_number for a in self.args):
            return sp.Float(pulse_edge_value(*(float(a) for a in self.args)), prec)
        return None


class PulseTrain(sp.Function):
    """PulseTrain(t, t0, width, period): 1 from each rising edge PulseEdge(t0, period, 0, k)
    (k = 0, 1, …) until the falling edge PulseEdge(t0, period, width, k), else 0."""

    nargs = 4

    def fdiff(self, argindex: int = 1):
        return sp.Integer(0)  # piecewise constant

    def _eval_evalf(self, prec):
        if all(a.is_number for a in self.args):
            return sp.Float(pulse_train_value(*(float(a) for a in self.args)), prec)
        return None


def periodic_pulse(t0: sp.Expr, width: sp.Expr, period: sp.Expr
                   ) -> tuple[sp.Expr, list[sp.Expr]]:
    """pulse(t0, width, period): 0 before t0, then 1 for the first ``width`` of every
    ``period`` (t0 + k·period ≤ t < t0 + k·period + width, k = 0, 1, …); and the edges of
    its first PULSE_PERIODS_RESOLVED periods, where the integrator stops."""
    edges = [PulseEdge(t0, period, offset, sp.Integer(k)) for k in range(PULSE_PERIODS_RESOLVED)
             for offset in (sp.Integer(0), width)]
    return PulseTrain(TIME, t0, width, period), edges


def time_helper(name: str, args: list[sp.Expr]) -> tuple[sp.Expr, list[sp.Expr]]:
    """The expression of a time helper and the times at which it is not smooth.

    step(t0): 0 before t0, 1 from t0 on. ramp(t0, t1): 0 before t0, rising linearly to 1 at
    t1, 1 after. pulse(t0, width): 1 for t0 ≤ t < t0 + width, 0 otherwise; pulse(t0, width,
    period): that, repeated every period (:func:`periodic_pulse`).
    sine(f [, phase]): sin(2π·f·t + phase).
    """
    t = TIME
    if name == "step":
        (t0,) = args
        return sp.Piecewise((0, t < t0), (1, True)), [t0]
    if name == "ramp":
        t0, t1 = args
        return sp.Piecewise((0, t < t0), ((t - t0) / (t1 - t0), t < t1), (1, True)), [t0, t1]
    if name == "pulse" and len(args) == 3:
        return periodic_pulse(*args)
    if name == "pulse":
        t0, width = args
        return sp.Piecewise((0, t < t0), (1, t < t0 + width), (0, True)), [t0, t0 + width]
    if name == "sine":
        phase = args[1] if len(args) > 1 else sp.Integer(0)
        return sp.sin(2 * sp.pi * args[0] * t + phase), []
    raise KeyError(name)
