"""Analyses over a reference speed: the Campbell diagram and the steady-state response to
engine orders.

Reference speed n [rpm] of a reference node; an *order* k is k cycles per revolution of that
node, so order k at speed n is the frequency f = k·n/60 [Hz].

**Campbell diagram.** The natural frequencies of each gear state (those of the linear(ised)
state: they do not depend on the reference speed) against n, with the order lines
f = k·n/60. A *critical speed* is where an order line crosses a natural frequency f_i:
n = 60·f_i/k [rpm], listed when it lies in the speed range. The undamped natural
frequencies f (``ptmc modes``' first column) are used; rigid-body and unstable modes have
none.

**Order response.** Excitation torques T(θ) = A·sin(k·θ + φ) [N·m], θ the reference node's
angle (θ = 2π·n/60·t at steady speed n), each at a node (reacting on ground) or as a torque
source's torque; amplitude A and phase φ per order and per node, constant or a table over
the reference speed (linear between its rows, held beyond its ends). For every speed and order
the steady state is the linear response at f = k·n/60 (all excitations of that order
together, with their phases); each output's complex amplitude per order Y_k(n). Over the
orders:

- ``sum``: Σ_k |Y_k| — the bound that the superposed periodic response reaches when the
  order phases align (the usual "vibratory torque" of a torsional analysis);
- ``peak``: max over one period of |Σ_k Im(Y_k e^{jkθ})|, the exact amplitude of the
  superposition (the period is the least common multiple of the orders' periods;
  sampled at PEAK_SAMPLES points per revolution of the reference, exact to ~1e-4 relative).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from ..core.errors import UsageError

PEAK_SAMPLES = 720   # samples per reference revolution for the exact peak
MAX_CYCLE = 64       # at most this many reference revolutions per period of the orders


@dataclass(frozen=True)
class Crossing:
    state: str
    mode: int
    order: float
    frequency_hz: float
    speed_rpm: float

    def as_dict(self) -> dict:
        return {"state": self.state, "mode": self.mode, "order": self.order,
                "frequency_hz": self.frequency_hz, "speed_rpm": self.speed_rpm}


def crossings(frequencies: dict[str, list[tuple[int, float]]], orders: list[float],
              low_rpm: float, high_rpm: float) -> list[Crossing]:
    """Critical speeds n = 60·f/k in [low, high] for every state's (mode, f [Hz]) and every
    order k, sorted by speed."""
    found = []
    for state, modes in frequencies.items():
        for index, f in modes:
            for k in orders:
                n = 60.0 * f / k
                if low_rpm <= n <= high_rpm:
                    found.append(Crossing(state, index, k, f, n))
    return sorted(found, key=lambda c: (c.speed_rpm, c.state, c.mode))


def check_orders(orders: list[float], option: str = "--orders") -> list[float]:
    if not orders or any(not math.isfinite(k) or k <= 0 for k in orders):
        raise UsageError(f"{option}: the orders must be positive numbers")
    if len(set(orders)) != len(orders):
        raise UsageError(f"{option}: an order is given twice")
    return sorted(orders)


# ---- order response ---------------------------------------------------------------------

@dataclass(frozen=True)
class Excitation:
    """A harmonic torque A·sin(k·θ + φ) at ``target`` (a node, or a torque source).

    Constant A [N·m] and φ [deg]; or, with ``speed_rpm`` (increasing speeds [rpm]), a table
    of them over the reference speed (``amplitude_table``, ``phase_table``): linear
    interpolation between its rows, its end values beyond them."""

    target: str
    order: float
    amplitude: float     # [N·m]
    phase_deg: float = 0.0
    speed_rpm: tuple[float, ...] = ()
    amplitude_table: tuple[float, ...] = ()
    phase_table: tuple[float, ...] = ()

    @property
    def complex(self) -> complex:
        return self.amplitude * complex(math.cos(math.radians(self.phase_deg)),
                                        math.sin(math.radians(self.phase_deg)))

    def at(self, speed_rpm: float) -> complex:
        """The complex amplitude A·e^{jφ} [N·m] at a reference speed [rpm]."""
        if not self.speed_rpm:
            return self.complex
        a = float(np.interp(speed_rpm, self.speed_rpm, self.amplitude_table))
        p = math.radians(float(np.interp(speed_rpm, self.speed_rpm, self.phase_table)))
        return a * complex(math.cos(p), math.sin(p))


def excitation_table(target: str, order: float, rows: list[tuple[float, float, float]]
                     ) -> Excitation:
    """An :class:`Excitation` from rows (speed [rpm], amplitude [N·m], phase [deg]); the
    speeds must differ (they are sorted)."""
    rows = sorted(rows)
    speeds = [r[0] for r in rows]
    if len(set(speeds)) != len(speeds):
        raise UsageError(f"excitation at '{target}', order {order:g}: a speed is given "
                         "twice")
    return Excitation(target, order, max(abs(r[1]) for r in rows), 0.0, tuple(speeds),
                      tuple(r[1] for r in rows), tuple(r[2] for r in rows))


@dataclass
class OrderResponse:
    """Per output: complex amplitudes per order over the speeds, and their superposition."""

    model: str
    state: str
    reference: str
    speed_rpm: np.ndarray
    orders: list[float]
    excitations: list[Excitation]
    units: dict[str, str]
    amplitudes: dict[str, np.ndarray]   # output → (orders × speeds) complex
    peak_values: dict[str, np.ndarray] = field(default_factory=dict)

    def sum(self, output: str) -> np.ndarray:
        """Σ_k |Y_k| per speed."""
        return np.sum(np.abs(self.amplitudes[output]), axis=0)

    def peak(self, output: str) -> np.ndarray:
        """max over a period of |Σ_k Im(Y_k e^{jkθ})| per speed."""
        if output not in self.peak_values:
            self.peak_values[output] = superposed_peak(self.orders, self.amplitudes[output])
        return self.peak_values[output]

    def peaks(self, output: str, count: int = 10) -> list[tuple[float, float]]:
        """(speed [rpm], Σ|Y_k|) at the local maxima over the speed range (the ends count
        when they are the largest value), largest first."""
        return local_maxima(self.speed_rpm, self.sum(output), count)

    def as_dict(self, peaks: int = 10) -> dict:
        return {
            "model": self.model, "state": self.state, "reference": self.reference,
            "speed_rpm": [float(x) for x in self.speed_rpm], "orders": self.orders,
            "excitation": [_excitation_dict(e) for e in self.excitations],
            "responses": {
                name: {"unit": self.units[name],
                       "sum": [float(x) for x in self.sum(name)],
                       "peak": [float(x) for x in self.peak(name)],
                       "orders": {_order_key(k): [float(abs(x)) for x in row]
                                  for k, row in zip(self.orders, self.amplitudes[name],
                                                    strict=True)},
                       "peaks": [{"speed_rpm": s, "amplitude": a}
                                 for s, a in self.peaks(name, peaks)]}
                for name in self.amplitudes},
        }


def _excitation_dict(e: Excitation) -> dict:
    if e.speed_rpm:
        return {"at": e.target, "order": e.order, "speed_rpm": list(e.speed_rpm),
                "amplitude": list(e.amplitude_table), "phase_deg": list(e.phase_table)}
    return {"at": e.target, "order": e.order, "amplitude": e.amplitude,
            "phase_deg": e.phase_deg}


def _order_key(k: float) -> str:
    return f"{k:g}"


def local_maxima(x: np.ndarray, y: np.ndarray, count: int) -> list[tuple[float, float]]:
    if not len(y) or not np.max(y) > 0:
        return []   # no response at all: no peak
    inner = [k for k in range(1, len(y) - 1) if y[k] > y[k - 1] and y[k] >= y[k + 1]]
    top = int(np.argmax(y))
    if top in (0, len(y) - 1) and top not in inner:
        inner.append(top)
    ranked = sorted(inner, key=lambda k: -y[k])[:count]
    return [(float(x[k]), float(y[k])) for k in ranked]


def superposed_peak(orders: list[float], Y: np.ndarray) -> np.ndarray:
    """max_θ |Σ_k Im(Y_k e^{jkθ})| per column of Y (orders × speeds)."""
    fractions = [Fraction(k).limit_denominator(1000) for k in orders]
    cycle = math.lcm(*(f.denominator for f in fractions))  # revolutions per period
    if cycle > MAX_CYCLE:
        raise UsageError(f"the orders {', '.join(f'{k:g}' for k in orders)} repeat only "
                         f"after {cycle} revolutions (more than {MAX_CYCLE}): give orders "
                         "that are multiples of a simpler fraction")
    theta = np.linspace(0.0, 2 * np.pi * cycle, PEAK_SAMPLES * cycle, endpoint=False)
    phases = np.exp(1j * np.outer(theta, [float(f) for f in fractions]))  # samples × orders
    out = np.empty(Y.shape[1])
    chunk = max(1, 2_000_000 // max(1, len(theta)))
    for start in range(0, Y.shape[1], chunk):
        block = Y[:, start:start + chunk]
        out[start:start + chunk] = np.max(np.abs((phases @ block).imag), axis=0)
    return out


def order_response(system, reference: str, speed_rpm: np.ndarray,
                   excitations: list[Excitation], outputs: list[str]) -> OrderResponse:
    """The response of ``system`` (a :class:`~ptmc.runtime.frequency.LinearSystem`) over the
    speeds [rpm] of node ``reference`` (see the module docstring)."""
    index = {q: i for i, q in enumerate(system.full_coordinates)}
    n = len(index)
    orders = sorted({e.order for e in excitations})
    ys = [system.output(name) for name in outputs]
    amplitudes = {name: np.zeros((len(orders), len(speed_rpm)), complex) for name in outputs}
    for e in excitations:
        if e.target not in index:
            source = system.inputs.get(e.target)
            if source is None or source.kind != "torque":
                raise UsageError(f"excitation at '{e.target}': not a node or a torque "
                                 "source of the model")
    for i, k in enumerate(orders):
        mine = [e for e in excitations if e.order == k]
        for j, speed in enumerate(speed_rpm):
            force = np.zeros(n, complex)
            direct: dict[str, complex] = {}
            for e in mine:
                u = e.at(float(speed))
                if e.target in index:
                    force[index[e.target]] += u
                else:
                    force = force + system.inputs[e.target].vector * u
                    direct[e.target] = direct.get(e.target, 0) + u
            f = k * speed / 60.0
            Q, lam = system.harmonic(f, force)
            for name, y in zip(outputs, ys, strict=True):
                amplitudes[name][i, j] = system.value(y, f, Q, lam, direct)
    return OrderResponse(system.model, system.state, reference, np.asarray(speed_rpm, float),
                         orders, list(excitations), {y.name: y.unit for y in ys}, amplitudes)
