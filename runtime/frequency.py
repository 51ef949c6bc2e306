"""Linear(ised) input-output analysis of a gear state in reduced coordinates: frequency
response and state space.

The equations, in full coordinates q (every node's angle [rad], positive in its own drive
direction) with the active constraint rows G q = r(t) (rigid gears, locked couplings,
prescribed motions) and their forces λ:

    M q̈ + C q̇ + K q = E u_t + Gᵀ λ,     q = T q_r + Σ_m g_m θ_m(t)

``T`` maps the reduced coordinates q_r to all nodes (``q_r`` are the surviving nodes'
angles); ``g_m`` is the motion of every node per radian of the prescribed motion m, zero in
the surviving coordinates. In reduced coordinates (Mr = Tᵀ M T, and so on)

    Mr q̈_r + Cr q̇_r + Kr q_r = Tᵀ E u_t − Tᵀ (M g θ̈ + C g θ̇ + K g θ).

Inputs: a torque source (u in N·m: the torque it applies to its b node, −u on its a node),
or a prescribed motion θ_m (an ``angle`` source: u = θ in rad; a ``speed`` source: u = θ̇ in
rad/s). Outputs y = a_q·q + a_w·q̇ + a_λ·λ + d·u: node angles [rad], node speeds [rad/s],
element torques ``ELEMENT.tau`` [N·m] (the torque it applies to its b end, as in
simulation) and probes, all linear in the deviations from the operating point.

Frequency response: with u = U e^{jωt}, y = H(jω) U e^{jωt},

    H(jω) = c(jω) (Kr − ω² Mr + jω Cr)⁻¹ b(jω) + d(jω),

magnitude |H| in the output's unit per input unit, phase arg H in degrees in (−180, 180]
(positive: the output leads the input).

State space (:meth:`LinearSystem.state_space`): ẋ = A x + B u, y = C x + D u with
x = [q_r, v, θ_m] where v = q̇_r + Mr⁻¹ Tᵀ M g θ̇ (so that no input derivative enters) and
θ_m the angle of each prescribed-motion input, which enters as its *speed* θ̇_m [rad/s]
(for an ``angle`` source too), so that the realisation is proper.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.errors import UsageError

UNITS = {"torque": "N*m", "angle": "rad", "speed": "rad/s"}
"""Input kinds → the unit of u."""

UNBOUNDED = 1e-13
"""A frequency response whose amplification ‖X‖(‖K‖ + ω²‖M‖ + ω‖C‖)/‖b‖ exceeds 1/UNBOUNDED
is an undamped resonance (or a rigid-body mode at 0 Hz) that double precision cannot
resolve: an error, never a huge number."""

PROPER_TOLERANCE = 1e-12
"""An output's coefficient on an input's derivative, relative to its other coefficients,
above which the output is not proper (the state space refuses it)."""


@dataclass(frozen=True)
class Input:
    """One input. ``kind``: ``torque`` (``vector``: the generalized force per N·m, full
    coordinates) or ``angle``/``speed`` (``vector``: g, the full-coordinate motion per rad
    of the prescribed motion)."""

    name: str
    kind: str
    vector: np.ndarray

    @property
    def unit(self) -> str:
        return UNITS[self.kind]


@dataclass(frozen=True)
class Output:
    """One output: y = angle·q + speed·q̇ + force·λ + Σ direct[input]·u (full coordinates,
    active constraint rows)."""

    name: str
    unit: str
    angle: np.ndarray
    speed: np.ndarray
    force: np.ndarray
    direct: dict[str, float] = field(default_factory=dict)


def ratio_unit(output: str, input_: str) -> str:
    """``rad/s`` per ``N*m`` → ``(rad/s)/(N*m)``."""
    def wrap(u: str) -> str:
        return f"({u})" if any(c in u for c in "*/") else (u or "1")
    return f"{wrap(output)}/{wrap(input_)}"


@dataclass
class LinearSystem:
    """The linear(ised) equations of one gear state (numbers, SI units). ``M``, ``C``,
    ``K`` are full-coordinate; :attr:`reduced` gives Tᵀ(·)T."""

    model: str
    state: str
    coordinates: tuple[str, ...]
    full_coordinates: tuple[str, ...]
    T: np.ndarray
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    G: np.ndarray                       # active rows × full coordinates
    inputs: dict[str, Input]
    outputs: dict[str, Output]
    operating_point: dict = field(default_factory=dict)
    given_reduced: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    _pinv: np.ndarray | None = field(default=None, repr=False)

    @property
    def reduced(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Mr, Cr, Kr) = Tᵀ(M, C, K)T (as given, when the caller has them exactly)."""
        if self.given_reduced is not None:
            return self.given_reduced
        T = self.T
        return T.T @ self.M @ T, T.T @ self.C @ T, T.T @ self.K @ T

    def input(self, name: str) -> Input:
        try:
            return self.inputs[name]
        except KeyError:
            raise UsageError(f"no input '{name}' in state '{self.state}' (inputs: torque "
                             f"sources and prescribed motions: "
                             f"{', '.join(self.inputs) or 'none'})") from None

    def output(self, name: str) -> Output:
        try:
            return self.outputs[name]
        except KeyError:
            raise UsageError(f"no output '{name}' (outputs: NODE.phi, NODE.w, "
                             f"ELEMENT.tau and probes, e.g. "
                             f"{', '.join(list(self.outputs)[:6])})") from None

    # ---- frequency response ---------------------------------------------------------------

    def response(self, input_: str, output: str, frequency_hz: np.ndarray) -> np.ndarray:
        """H(jω) at each frequency [Hz] (complex, output unit per input unit)."""
        u, y = self.input(input_), self.output(output)
        f = np.asarray(frequency_hz, dtype=float)
        if f.ndim != 1 or not f.size or not np.all(np.isfinite(f)) or np.any(f <= 0):
            raise UsageError("the frequencies must be positive finite numbers [Hz]")
        out = np.empty(f.size, dtype=complex)
        n = len(self.M)
        for k, fk in enumerate(f):
            w = 2 * np.pi * fk
            if u.kind == "torque":
                force, motion = u.vector.astype(complex), np.zeros(n, complex)
            else:   # prescribed motion: Θ = 1 rad (angle) or 1/(jω) rad (speed)
                theta = 1.0 if u.kind == "angle" else 1.0 / (1j * w)
                force, motion = np.zeros(n, complex), u.vector * theta
            Q, lam = self.harmonic(fk, force, motion)
            out[k] = self.value(y, fk, Q, lam, {u.name: 1.0})
        return out

    def harmonic(self, frequency_hz: float, force: np.ndarray,
                 motion: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The steady state at one frequency [Hz] > 0 under the complex generalized force
        amplitudes ``force`` [N·m] and prescribed motion ``motion`` (full-coordinate angles
        [rad] it imposes): (Q, Λ), the complex amplitudes of every node's angle [rad] and of
        the forces of the active constraint rows [N·m]."""
        n = len(self.M)
        motion = np.zeros(n, complex) if motion is None else motion
        w = 2 * np.pi * frequency_hz
        Mr, Cr, Kr = self.reduced
        Z = self.K - w * w * self.M + 1j * w * self.C
        b = self.T.T @ (force - Z @ motion)
        Zr = Kr - w * w * Mr + 1j * w * Cr
        try:
            X = np.linalg.solve(Zr, b) if len(b) else np.zeros(0, complex)
        except np.linalg.LinAlgError:
            X = np.full(len(b), np.nan, complex)
        # the response resolves the cancellation in K − ω²M + jωC only while
        # ‖X‖·(‖K‖ + ω²‖M‖ + ω‖C‖)/‖b‖ (a lower bound of its condition) is below 1/UNBOUNDED
        parts = (np.linalg.norm(Kr, np.inf) + w * w * np.linalg.norm(Mr, np.inf)
                 + w * np.linalg.norm(Cr, np.inf)) if len(b) else 0.0
        size = float(np.linalg.norm(b, np.inf)) if len(b) else 0.0
        with np.errstate(all="ignore"):
            amplification = (float(np.linalg.norm(X, np.inf)) * parts / size
                             if size > 0 else 0.0)
        if not np.all(np.isfinite(X)) or not amplification * UNBOUNDED < 1:
            raise UsageError(f"the response is unbounded at {frequency_hz:.9g} Hz (an "
                             "undamped resonance, or a rigid-body mode at 0 Hz): leave that "
                             "frequency out of the range")
        Q = self.T @ X + motion
        if self._pinv is None:
            self._pinv = (np.linalg.pinv(self.G.T) if self.G.size
                          else np.zeros((0, n)))
        return Q, self._pinv @ (Z @ Q - force)

    @staticmethod
    def value(y: Output, frequency_hz: float, Q: np.ndarray, lam: np.ndarray,
              inputs: dict[str, complex] | None = None) -> complex:
        """The complex amplitude of output ``y`` for the state (Q, Λ) of :meth:`harmonic`
        and the complex amplitudes of the inputs that enter it directly."""
        w = 2 * np.pi * frequency_hz
        direct = sum(y.direct.get(name, 0.0) * u for name, u in (inputs or {}).items())
        return complex(y.angle @ Q + 1j * w * (y.speed @ Q) + y.force @ lam + direct)

    # ---- state space ----------------------------------------------------------------------

    def state_space(self, inputs: list[str], outputs: list[str]):
        """(A, B, C, D, state names) of the inputs and outputs named (see the module
        docstring for the states and the units)."""
        ins = [self.input(n) for n in inputs]
        outs = [self.output(n) for n in outputs]
        n_full, n = self.T.shape
        Mr, Cr, Kr = self.reduced
        motions = [k for k, u in enumerate(ins) if u.kind != "torque"]
        m, p = len(ins), len(motions)
        E = np.zeros((n_full, m))       # force per input
        Gu = np.zeros((n_full, m))      # full-coordinate speed per input (motion inputs)
        Gm = np.zeros((n_full, p))      # full-coordinate angle per motion state
        S = np.zeros((p, m))
        for k, u in enumerate(ins):
            if u.kind == "torque":
                E[:, k] = u.vector
            else:
                Gu[:, k] = u.vector
        for j, k in enumerate(motions):
            Gm[:, j] = ins[k].vector
            S[j, k] = 1.0
        Minv = np.linalg.inv(Mr) if n else np.zeros((0, 0))
        P = Minv @ self.T.T @ self.M @ Gu
        Kg = self.T.T @ self.K @ Gm
        Cg = self.T.T @ self.C @ Gu
        size = 2 * n + p
        A = np.zeros((size, size))
        B = np.zeros((size, m))
        A[:n, n:2 * n] = np.eye(n)
        A[n:2 * n, :n] = -Minv @ Kr
        A[n:2 * n, n:2 * n] = -Minv @ Cr
        A[n:2 * n, 2 * n:] = -Minv @ Kg
        B[:n] = -P
        B[n:2 * n] = Minv @ (Cr @ P - Cg + self.T.T @ E)
        B[2 * n:] = S
        Zn = np.zeros((n_full, n))
        Qx = np.hstack([self.T, Zn, Gm])
        Wx, Wu = np.hstack([Zn, self.T, np.zeros((n_full, p))]), Gu - self.T @ P
        Ax = self.T @ A[n:2 * n]                      # q̈ = T v̇ + (Gu − T P) u̇
        Au, Adu = self.T @ B[n:2 * n], Gu - self.T @ P
        pinv = np.linalg.pinv(self.G.T) if self.G.size else np.zeros((0, n_full))
        lam_x = pinv @ (self.M @ Ax + self.C @ Wx + self.K @ Qx)
        lam_u = pinv @ (self.M @ Au + self.C @ Wu - E)
        lam_du = pinv @ (self.M @ Adu)
        Cm = np.zeros((len(outs), size))
        Dm = np.zeros((len(outs), m))
        for i, y in enumerate(outs):
            Cm[i] = y.angle @ Qx + y.speed @ Wx + y.force @ lam_x
            Dm[i] = y.speed @ Wu + y.force @ lam_u + np.array(
                [y.direct.get(u.name, 0.0) for u in ins])
            rate = y.force @ lam_du
            scale = max(float(np.max(np.abs(Cm[i]), initial=0.0)),
                        float(np.max(np.abs(Dm[i]), initial=0.0)), 1e-300)
            for k in np.flatnonzero(np.abs(rate) > PROPER_TOLERANCE * scale):
                raise UsageError(
                    f"output '{y.name}' depends on the rate of change of input "
                    f"'{ins[k].name}' (the torque that accelerates the inertia it drives): "
                    "it has no proper state-space form; its frequency response "
                    "(ptmc frf) has it")
        names = ([f"{q}.phi" for q in self.coordinates]
                 + [f"{q}.w" if not np.any(P) else f"{q}.v" for q in self.coordinates]
                 + [f"{ins[k].name}.phi" for k in motions])
        return A, B, Cm, Dm, names


@dataclass(frozen=True)
class FrequencyResponse:
    """H(jω) of one input and one output over ``frequency_hz`` [Hz]."""

    model: str
    state: str
    input: str
    output: str
    frequency_hz: np.ndarray
    response: np.ndarray   # complex, ``unit``
    unit: str
    input_unit: str
    output_unit: str

    @property
    def magnitude(self) -> np.ndarray:
        return np.abs(self.response)

    @property
    def phase_deg(self) -> np.ndarray:
        """arg H [deg] in (−180, 180]: positive when the output leads the input."""
        phase = np.degrees(np.angle(self.response))
        return np.where(phase <= -180.0, phase + 360.0, phase) + 0.0

    def peaks(self, count: int = 10) -> list[tuple[float, float]]:
        """(frequency [Hz], magnitude) of the local maxima of |H| inside the range, largest
        first."""
        a = self.magnitude
        inner = np.flatnonzero((a[1:-1] > a[:-2]) & (a[1:-1] >= a[2:])) + 1
        ranked = sorted(inner, key=lambda k: -a[k])[:count]
        return [(float(self.frequency_hz[k]), float(a[k])) for k in ranked]

    def as_dict(self) -> dict:
        return {"model": self.model, "state": self.state, "input": self.input,
                "output": self.output, "unit": self.unit,
                "frequency_hz": [float(x) for x in self.frequency_hz],
                "magnitude": [float(x) for x in self.magnitude],
                "phase_deg": [float(x) for x in self.phase_deg],
                "peaks": [{"frequency_hz": f, "magnitude": m} for f, m in self.peaks()]}


def frequency_response(system: LinearSystem, input_: str, output: str,
                       frequency_hz) -> FrequencyResponse:
    """:meth:`LinearSystem.response` as a :class:`FrequencyResponse`."""
    u, y = system.input(input_), system.output(output)
    f = np.asarray(frequency_hz, dtype=float).ravel()
    H = system.response(input_, output, f)
    return FrequencyResponse(system.model, system.state, input_, output, f, H,
                             ratio_unit(y.unit, u.unit), u.unit, y.unit)
