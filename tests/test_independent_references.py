"""ptmc's hybrid runtime against references computed independently in this file.

Each reference is a hand-written event-driven integration with scipy's solve_ivp (DOP853,
rtol 1e-11, atol 1e-12, terminal zero-crossing ``events=``) of equations derived by hand for
each mode, with the stick-slip rules of docs/language.md (*Friction*, *One-way clutch*)
implemented here from their text. Nothing of ptmc is used but its public API: the models are
written as a user would write them, ``ptmc.load(path).simulate(...)`` runs them, and only
``Results.time``, ``Results[...]``, ``Results.events`` and ``Results.energies`` are read.

Conventions (docs/language.md): ω_rel = ω_B − ω_A; a sliding friction element puts ∓capacity
on B (+ on A), opposing ω_rel; its modes are free / forward (ω_rel > 0) / backward
(ω_rel < 0) / stuck; a one-way clutch is free (overrunning, ω_rel > 0) or stuck.
"""

from __future__ import annotations

import math
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

import ptmc

REPO = Path(__file__).resolve().parent.parent
RTOL, ATOL = 1e-11, 1e-12               # the references
TIGHT = {"rtol": 1e-10, "atol": 1e-12}  # ptmc
DT_OUT = 0.01
EVENT_TIME_TOL = 1e-7                   # s
SPEED_TOL = 1e-6                        # relative to each speed's range over the run

BACKENDS = [
    "python",
    pytest.param("c", marks=pytest.mark.skipif(shutil.which("cc") is None,
                                               reason="no C compiler (cc)")),
]


# --- a small event-driven integrator for the references --------------------------------------

@dataclass
class Event:
    """A zero crossing g(t, y) = 0 in ``direction`` (+1 rising, −1 falling) that ends a
    continuous phase; ``key`` tells the mode rules which crossing it was."""
    key: tuple
    g: Callable[[float, np.ndarray], float]
    direction: int
    rearm_at_once: bool = True   # False: not watched in the phase right after it fired


@dataclass
class Reference:
    """The piecewise-continuous solution: dense-output segments and the mode-change log."""
    segments: list = field(default_factory=list)    # (t0, t1, OdeSolution, modes)
    log: list = field(default_factory=list)         # (t, element, from, to)
    final: np.ndarray | None = None
    modes: dict | None = None

    def __call__(self, t: float) -> np.ndarray:
        """The state at time t (the later segment at a segment boundary)."""
        for t0, t1, sol, _ in reversed(self.segments):
            if t0 - 1e-13 <= t <= t1 + 1e-13:
                return sol(min(max(t, t0), t1))
        raise ValueError(f"t = {t} outside the reference run")

    def modes_at(self, t: float) -> dict:
        for t0, t1, _, modes in reversed(self.segments):
            if t0 - 1e-13 <= t <= t1 + 1e-13:
                return modes
        raise ValueError(f"t = {t} outside the reference run")


def integrate_hybrid(y0, modes, t_end, rhs, events, rules, breakpoints=()) -> Reference:
    """Integrate ``rhs(t, y, modes)`` from 0 to t_end. In each phase the terminal events are
    ``events(modes)``; at a crossing (or at a breakpoint, where a source has an edge)
    ``rules(t, y, modes, fired_keys)`` returns the settled modes and the mapped state."""
    ref = Reference()
    t, y, modes = 0.0, np.array(y0, dtype=float), dict(modes)
    stops = sorted({b for b in breakpoints if 0.0 < b < t_end} | {t_end})
    recent: list[float] = []
    fired: set = set()
    while t < t_end:
        t_stop = next(b for b in stops if b > t)
        evs = [ev for ev in events(modes) if ev.rearm_at_once or ev.key not in fired]
        fns = []
        for ev in evs:
            def fn(tt, yy, g=ev.g):
                return g(tt, yy)
            fn.terminal = True
            fn.direction = ev.direction
            fns.append(fn)
        sol = solve_ivp(lambda tt, yy, m=modes: rhs(tt, yy, m), (t, t_stop), y, method="DOP853",
                        rtol=RTOL, atol=ATOL, events=fns or None, dense_output=True)
        assert sol.status >= 0, sol.message
        ref.segments.append((t, float(sol.t[-1]), sol.sol, dict(modes)))
        t, y = float(sol.t[-1]), sol.y[:, -1].copy()
        if sol.status == 1:
            fired = {evs[i].key for i, te in enumerate(sol.t_events) if len(te)}
        elif t in breakpoints:
            fired = set()
        else:
            break                                   # t_end
        before = dict(modes)
        modes, y = rules(t, y, dict(modes), fired)
        for name in before:
            if modes[name] != before[name]:
                ref.log.append((t, name, before[name], modes[name]))
        recent = [s for s in recent if t - s < 1e-9] + [t]
        assert len(recent) < 20, f"reference chatters at t = {t}"
    ref.final, ref.modes = y, modes
    return ref


def settle(step, modes, limit=50):
    """Apply ``step(modes) -> modes`` until nothing changes (the rules' fixed point)."""
    for _ in range(limit):
        new = step(dict(modes))
        if new == modes:
            return modes
        modes = new
    raise AssertionError("reference mode rules do not settle")


# --- friction chains: nodes 0..n-1, friction element k between node k (A) and k+1 (B) --------

@dataclass
class FrictionChain:
    """n inertias in a line joined by n−1 stick-slip friction elements (Otter, Elmqvist and
    Mattsson 1999, as docs/language.md *Friction* states the rules).

    State y = [φ_0 … φ_{n−1}, ω_0 … ω_{n−1}]. ``external(t, φ, ω)`` are the torques on the
    nodes from sources, springs and dampers; ``capacity(k, t, |ω_rel|)`` is element k's
    capacity. Stuck elements join their nodes into rigid clusters; a cluster [i..j] moves
    with a = Σ f / Σ J, and the torque a stuck element k needs on its B end is the one that
    gives the nodes k+1..j that acceleration: τ_k = Σ_{m=k+1..j} (J_m a − f_m)."""
    J: np.ndarray
    external: Callable
    capacity: Callable
    peak: float
    names: tuple
    smooth: tuple = ()      # per element: capacity continuous in t (else edges at breakpoints)

    @property
    def n(self):
        return len(self.J)

    def split(self, y):
        return y[:self.n], y[self.n:]

    def node_torques(self, t, y, modes):
        phi, w = self.split(y)
        f = np.array(self.external(t, phi, w), dtype=float)
        for k, name in enumerate(self.names):
            mode = modes[name]
            if mode in ("forward", "backward"):
                cap = self.capacity(k, t, abs(w[k + 1] - w[k]))
                tau_b = -cap if mode == "forward" else cap
                f[k + 1] += tau_b
                f[k] -= tau_b
        return f

    def clusters(self, modes):
        groups, start = [], 0
        for k, name in enumerate(self.names):
            if modes[name] != "stuck":
                groups.append((start, k))
                start = k + 1
        groups.append((start, self.n - 1))
        return groups

    def solve(self, t, y, modes):
        """Accelerations of all nodes and the torques stuck elements need (on their B end)."""
        f = self.node_torques(t, y, modes)
        acc, needed = np.zeros(self.n), {}
        for i, j in self.clusters(modes):
            a = f[i:j + 1].sum() / self.J[i:j + 1].sum()
            acc[i:j + 1] = a
            for k in range(i, j):
                needed[self.names[k]] = float(np.sum(self.J[k + 1:j + 1] * a - f[k + 1:j + 1]))
        return acc, needed

    def rhs(self, t, y, modes):
        _, w = self.split(y)
        acc, _ = self.solve(t, y, modes)
        return np.concatenate([w, acc])

    def w_rel(self, k, y):
        _, w = self.split(y)
        return w[k + 1] - w[k]

    def events(self, modes):
        evs = []
        for k, name in enumerate(self.names):
            mode = modes[name]
            def cap0(t, y, k=k):
                return self.capacity(k, t, 0.0)
            smooth = self.smooth[k] if self.smooth else True
            if mode == "free":
                if smooth:
                    evs.append(Event(("engage", name), cap0, +1))
                continue
            if smooth:
                evs.append(Event(("release", name), cap0, -1))
            if mode in ("forward", "backward"):
                evs.append(Event(("cross", name), lambda t, y, k=k: self.w_rel(k, y),
                                 -1 if mode == "forward" else +1))
            else:
                def margin(t, y, name=name, k=k, sign=1.0):
                    return (self.solve(t, y, modes)[1][name]
                            - sign * self.peak * self.capacity(k, t, 0.0))
                evs.append(Event(("slip", name, "backward"), margin, +1))
                evs.append(Event(("slip", name, "forward"),
                                 lambda t, y, m=margin: m(t, y, sign=-1.0), -1))
        return evs

    def project(self, y, modes):
        """Lock: the speeds of each rigid cluster become its momentum-weighted mean."""
        y = y.copy()
        _, w = self.split(y)
        for i, j in self.clusters(modes):
            w[i:j + 1] = np.dot(self.J[i:j + 1], w[i:j + 1]) / self.J[i:j + 1].sum()
        y[self.n:] = w
        return y

    def rules(self, t, y, modes, fired):
        released = {key[1] for key in fired if key[0] == "release"}
        crossed = {key[1] for key in fired if key[0] == "cross"}
        # a located torque-margin crossing has reached peak·capacity: it slips there
        slipping = {key[1]: key[2] for key in fired if key[0] == "slip"}
        unlocked: set = set()
        state = {"y": y}

        def step(modes):
            for k, name in enumerate(self.names):
                y = state["y"]
                mode = modes[name]
                cap = 0.0 if name in released else self.capacity(k, t, 0.0)
                w_rel = 0.0 if name in crossed else self.w_rel(k, y)
                if cap <= 0.0:
                    new = "free"
                elif mode == "free":
                    new = "forward" if w_rel > 0 else "backward" if w_rel < 0 else "stuck"
                elif mode in ("forward", "backward"):
                    new = "stuck" if name in crossed and name not in unlocked else mode
                elif name in slipping:
                    new = slipping.pop(name)
                    unlocked.add(name)
                else:
                    tau = self.solve(t, y, modes)[1][name]
                    new = ("backward" if tau > self.peak * cap else
                           "forward" if tau < -self.peak * cap else "stuck")
                    if new != "stuck":
                        unlocked.add(name)
                if new != mode:
                    modes[name] = new
                    state["y"] = self.project(y, modes)
                    return modes            # one change at a time, then re-evaluate all
            return modes

        modes = settle(step, modes)
        return modes, state["y"]

    def initial_modes(self, y0):
        modes = {name: "free" for name in self.names}
        return self.rules(0.0, np.asarray(y0, float), modes, set())


# --- helpers for the comparisons ---------------------------------------------------------------

def write(tmp_path: Path, name: str, text: str) -> str:
    path = tmp_path / f"{name}.ptm"
    path.write_text(text)
    return str(path)


def grid_rows(r, t_end, dt=DT_OUT):
    """Indices of the uniform output grid among ptmc's rows (which add event rows)."""
    grid = np.round(np.arange(round(t_end / dt) + 1) * dt, 12)
    rows = []
    for g in grid:
        i = np.flatnonzero(np.abs(r.time - g) <= 1e-9)
        assert len(i), f"grid time {g} missing from the results"
        rows.append(i[-1])
    return grid, np.array(rows)


def compare_events(got, want, tol=EVENT_TIME_TOL):
    """Same (element, from, to) sequence, times within tol; returns the largest difference."""
    assert [e[1:] for e in got] == [e[1:] for e in want], (
        "mode sequences differ:\n ptmc: " + repr([(float(t), *e) for t, *e in got])
        + "\n reference: " + repr(want))
    diffs = [abs(float(a[0]) - b[0]) for a, b in zip(got, want, strict=True)]
    worst = max(diffs, default=0.0)
    assert worst <= tol, f"event times differ by up to {worst:.3e} s"
    return worst


def compare_speeds(r, ref, nodes, t_end, n_nodes):
    """Speeds on the grid within SPEED_TOL of each speed's range; returns the worst ratio."""
    grid, rows = grid_rows(r, t_end)
    want = np.array([ref(g) for g in grid])
    worst = 0.0
    for k, node in enumerate(nodes):
        w_ref = want[:, n_nodes + k]
        span = max(np.ptp(w_ref), 1e-300)
        err = np.max(np.abs(r[f"{node}.w"][rows] - w_ref)) / span
        assert err <= SPEED_TOL, f"{node}.w differs by {err:.3e} of its range"
        worst = max(worst, err)
    return worst


def integral(ref, f, when=lambda modes: True):
    """∫ f(t, y) dt over the reference's phases whose modes satisfy ``when``."""
    total = 0.0
    for t0, t1, sol, modes in ref.segments:
        if when(modes) and t1 > t0:
            total += quad(lambda t, sol=sol: f(t, sol(t)), t0, t1, epsabs=1e-13,
                          epsrel=1e-12, limit=400)[0]
    return total


def sliding_dissipation(ref, name, power):
    """∫ power(t, y) dt over the phases in which friction element ``name`` slides."""
    return integral(ref, power, lambda modes: modes[name] in ("forward", "backward"))


def compare_torque(r, ref, column, tau_ref, t_end, tol=SPEED_TOL):
    """ptmc's torque column against tau_ref(t, y, modes) on the grid, away from events."""
    grid, rows = grid_rows(r, t_end)
    times = [e[0] for e in ref.log]
    keep = [k for k, g in enumerate(grid) if min((abs(g - s) for s in times), default=1) > 1e-6]
    want = np.array([tau_ref(grid[k], ref(grid[k]), ref.modes_at(grid[k])) for k in keep])
    got = r[column][rows[keep]]
    span = max(np.ptp(want), np.max(np.abs(want)), 1e-300)
    err = np.max(np.abs(got - want)) / span
    assert err <= tol, f"{column} differs by {err:.3e} of its range"
    return err


# --- 1. Modelica's CoupledClutches (the stdlib model) ----------------------------------------

CC_T_END = 1.5


def coupled_clutches_reference():
    """J1..J4 = 1 kg·m² joined by clutch1..3 (μ 0.5, cgeo 1 m, fn_max 20 N, peak 1.1);
    10 sin(2π·5t) N·m on J1; fn1 = 20 sin(2π·0.2t + π/2), fn2 = 20 step(0.4), fn3 = 20
    step(0.9); J1 starts at 10 rad/s."""
    mu, cgeo, fn_max = 0.5, 1.0, 20.0
    factors = (lambda t: math.sin(2 * math.pi * 0.2 * t + math.pi / 2),
               lambda t: 1.0 if t >= 0.4 else 0.0,
               lambda t: 1.0 if t >= 0.9 else 0.0)

    def external(t, phi, w):
        return [10.0 * math.sin(2 * math.pi * 5 * t), 0.0, 0.0, 0.0]

    def capacity(k, t, w_abs):
        return mu * cgeo * fn_max * factors[k](t)

    chain = FrictionChain(J=np.ones(4), external=external, capacity=capacity, peak=1.1,
                          names=("clutch1", "clutch2", "clutch3"), smooth=(True, False, False))
    y0 = np.array([0, 0, 0, 0, 10.0, 0, 0, 0])
    modes, y0 = chain.initial_modes(y0)
    ref = integrate_hybrid(y0, modes, CC_T_END, chain.rhs, chain.events, chain.rules,
                           breakpoints=(0.4, 0.9))
    dissipated = {name: sliding_dissipation(
        ref, name, lambda t, y, k=k: capacity(k, t, 0.0) * abs(chain.w_rel(k, y)))
        for k, name in enumerate(chain.names)}
    return ref, dissipated


@pytest.fixture(scope="module")
def cc_reference():
    return coupled_clutches_reference()


@pytest.mark.parametrize("backend", BACKENDS)
def test_coupled_clutches_against_an_independent_reference(cc_reference, backend):
    ref, dissipated = cc_reference
    model = ptmc.load(str(REPO / "stdlib_models" / "modelica_coupled_clutches.ptm"))
    r = model.simulate(CC_T_END, backend=backend, dt_out=DT_OUT, **TIGHT)
    dt_ev = compare_events(r.events, ref.log)
    err = compare_speeds(r, ref, ("J1", "J2", "J3", "J4"), CC_T_END, 4)
    for name, want in dissipated.items():       # ∫ capacity·|ω_rel| dt while sliding
        assert r.energies[f"dissipated.{name}"][-1] == pytest.approx(want, rel=1e-7), name
    print(f"coupled clutches [{backend}]: events {len(ref.log)}, max |Δt| {dt_ev:.2e} s, "
          f"max speed error {err:.2e} of range")


# --- 2. a brake with a speed-dependent μ and a ramped normal force ---------------------------

BRAKE_MODEL = """\
model brake_mu_table "A brake with a slip-speed-dependent mu and a ramped normal force"
param J0 = 0.5 kg*m^2
param T0 = 20 N*m
inertia J1 J = J0
table mu_w = [0 rad/s, 0.4; 10 rad/s, 0.3; 40 rad/s, 0.2]
brake  B1 J1 -- ground  mu = mu_w, cgeo = 0.1 m, fn = 3000 N * ramp(0.05 s, 0.55 s), \\
                        peak = 1.2
torque drive at J1 = T0
initial J1 w = 50 rad/s
"""
BRAKE_T_END = 1.2


def brake_reference():
    """J ω̇ = T0 − μ(|ω|)·cgeo·fn(t) while sliding (ω > 0: ω_rel = 0 − ω < 0, backward, the
    brake puts +capacity on ground and −capacity on J1); J ω̇ = T0 while free (t < 0.05 s);
    ω ≡ 0 while stuck, holding τ = T0 on ground, which stays stuck while T0 ≤ peak·μ(0)·cgeo·fn."""
    J, T0, cgeo, peak = 0.5, 20.0, 0.1, 1.2
    mu_x, mu_y = [0.0, 10.0, 40.0], [0.4, 0.3, 0.2]

    def fn(t):
        return 3000.0 * min(max((t - 0.05) / 0.5, 0.0), 1.0)

    def cap(t, w_abs):
        return float(np.interp(w_abs, mu_x, mu_y)) * cgeo * fn(t)

    def rhs(t, y, modes):
        w = y[1]
        mode = modes["B1"]
        if mode == "stuck":
            return [0.0, 0.0]
        tau_ground = {"free": 0.0, "backward": cap(t, abs(w)), "forward": -cap(t, abs(w))}[mode]
        return [w, (T0 - tau_ground) / J]

    def events(modes):
        mode = modes["B1"]
        # restart at the table's breakpoints, where μ(|ω|) has a kink
        evs = [Event(("kink", x), lambda t, y, x=x: abs(y[1]) - x, 0, rearm_at_once=False)
               for x in mu_x[1:]]
        if mode == "backward":
            evs.append(Event(("cross",), lambda t, y: -y[1], +1))
        elif mode == "forward":
            evs.append(Event(("cross",), lambda t, y: -y[1], -1))
        elif mode == "stuck":
            evs.append(Event(("slip", "backward"), lambda t, y: T0 - peak * cap(t, 0.0), +1))
            evs.append(Event(("slip", "forward"), lambda t, y: T0 + peak * cap(t, 0.0), -1))
        return evs

    def rules(t, y, modes, fired):
        mode = modes["B1"]
        y = np.array(y)
        if mode == "free" and t >= 0.05:              # fn rises above 0 from here on
            mode = "backward" if y[1] > 0 else "forward" if y[1] < 0 else "stuck"
        elif ("cross",) in fired:
            mode = "stuck" if T0 <= peak * cap(t, 0.0) else \
                ("forward" if mode == "backward" else "backward")
        for key in fired:
            if key[0] == "slip":
                mode = key[1]
        if mode == "stuck":
            y[1] = 0.0
        return {"B1": mode}, y

    ref = integrate_hybrid([0.0, 50.0], {"B1": "free"}, BRAKE_T_END, rhs, events, rules,
                           breakpoints=(0.05, 0.55))
    def power(t, y):
        return cap(t, abs(y[1])) * abs(y[1])

    return ref, sliding_dissipation(ref, "B1", power)


@pytest.fixture(scope="module")
def brake_ref():
    return brake_reference()


@pytest.mark.parametrize("backend", BACKENDS)
def test_brake_with_mu_table_slides_then_holds(tmp_path, brake_ref, backend):
    ref, dissipated = brake_ref
    r = ptmc.load(write(tmp_path, "brake", BRAKE_MODEL)).simulate(
        BRAKE_T_END, backend=backend, dt_out=DT_OUT, **TIGHT)
    assert [e[1:] for e in ref.log] == [("B1", "free", "backward"), ("B1", "backward", "stuck")]
    dt_ev = compare_events(r.events, ref.log)
    err = compare_speeds(r, ref, ("J1",), BRAKE_T_END, 1)
    # final state: held at rest, at the angle reached when it stuck, holding the drive
    assert ref.modes == {"B1": "stuck"}
    assert r["J1.w"][-1] == pytest.approx(0.0, abs=1e-9)
    assert r["J1.phi"][-1] == pytest.approx(ref.final[0], rel=1e-8)
    assert r["B1.tau"][-1] == pytest.approx(20.0, rel=1e-9)
    assert r.energies["dissipated"][-1] == pytest.approx(dissipated, rel=1e-7)
    print(f"brake [{backend}]: stick at {ref.log[-1][0]:.12f} s, max |Δt| {dt_ev:.2e} s, "
          f"max speed error {err:.2e} of range")


# --- 3. a one-way clutch with parallel friction, driven by a sinusoidal torque ---------------

ONE_WAY_MODEL = """\
model one_way_drag "A one-way clutch with a parallel friction drag, sinusoidal drive"
inertia Jd J = 0.1 kg*m^2   "driven side (A)"
inertia JL J = 0.5 kg*m^2   "load (B)"
one_way OW Jd -- JL  capacity = 1 N*m, peak = 1.2
damper  load_loss JL -- ground  c = 0.5 N*m*s/rad
torque  drive at Jd = 5 N*m + 10 N*m * sin(2*pi*2 Hz * t)
initial Jd w = 10 rad/s
initial JL w = 12 rad/s
"""
ONE_WAY_T_END = 2.0


def one_way_reference():
    """Overrunning (ω_rel = ω_L − ω_d > 0): Jd ω̇d = T + cap, JL ω̇L = −cap − c ωL (the parallel
    friction drags B with −cap). Stuck: (Jd + JL) a = T − c ω, holding τ = JL a + c ω on B;
    it releases when τ < −peak·cap (the hold would drive ω_rel positive) and locks when
    ω_rel falls through 0."""
    Jd, JL, c, cap, peak = 0.1, 0.5, 0.5, 1.0, 1.2

    def drive(t):
        return 5.0 + 10.0 * math.sin(2 * math.pi * 2 * t)

    def held(t, y):
        w = y[2]
        a = (drive(t) - c * w) / (Jd + JL)
        return a, JL * a + c * w

    def rhs(t, y, modes):
        if modes["OW"] == "stuck":
            a, _ = held(t, y)
            return [y[2], y[3], a, a]
        return [y[2], y[3], (drive(t) + cap) / Jd, (-cap - c * y[3]) / JL]

    def events(modes):
        if modes["OW"] == "free":
            return [Event(("lock",), lambda t, y: y[3] - y[2], -1)]
        return [Event(("release",), lambda t, y: held(t, y)[1] + peak * cap, -1)]

    def rules(t, y, modes, fired):
        y = np.array(y)
        if ("lock",) in fired:
            w = (Jd * y[2] + JL * y[3]) / (Jd + JL)
            y[2] = y[3] = w
            return {"OW": "stuck"}, y
        return {"OW": "free"}, y

    ref = integrate_hybrid([0.0, 0.0, 10.0, 12.0], {"OW": "free"}, ONE_WAY_T_END, rhs,
                           events, rules)

    def tau(t, y, modes):
        return held(t, y)[1] if modes["OW"] == "stuck" else -cap

    drag = integral(ref, lambda t, y: cap * (y[3] - y[2]), lambda m: m["OW"] == "free")
    damper = integral(ref, lambda t, y: c * y[3] ** 2)
    return ref, tau, drag, damper


@pytest.fixture(scope="module")
def one_way_ref():
    return one_way_reference()


@pytest.mark.parametrize("backend", BACKENDS)
def test_one_way_clutch_lock_and_overrun_sequence(tmp_path, one_way_ref, backend):
    ref, tau, drag, damper = one_way_ref
    r = ptmc.load(write(tmp_path, "one_way", ONE_WAY_MODEL)).simulate(
        ONE_WAY_T_END, backend=backend, dt_out=DT_OUT, **TIGHT)
    assert len(ref.log) >= 6
    dt_ev = compare_events(r.events, ref.log)
    err = compare_speeds(r, ref, ("Jd", "JL"), ONE_WAY_T_END, 2)
    compare_torque(r, ref, "OW.tau", tau, ONE_WAY_T_END)
    assert r.energies["dissipated.OW"][-1] == pytest.approx(drag, rel=1e-7)
    assert r.energies["dissipated"][-1] == pytest.approx(drag + damper, rel=1e-7)
    print(f"one-way [{backend}]: events {len(ref.log)}, max |Δt| {dt_ev:.2e} s, "
          f"max speed error {err:.2e} of range")


# --- 4. a clutch between two spring-mounted inertias: repeated stick-slip --------------------

SPRINGS_MODEL = """\
model clutch_springs "A friction clutch between two inertias on springs to ground"
inertia J1 J = 0.5 kg*m^2
inertia J2 J = 1 kg*m^2
spring  k1 J1 -- ground  k = 100 N*m/rad
spring  k2 J2 -- ground  k = 400 N*m/rad
clutch  C  J1 -- J2  capacity = 8 N*m, peak = 1.3
torque  drive at J1 = 10 N*m * sin(2*pi*2 Hz * t)
initial J1 w = 5 rad/s
"""
SPRINGS_T_END = 2.0


def springs_reference():
    """J1 φ̈1 = −k1 φ1 + T(t) + τ_A, J2 φ̈2 = −k2 φ2 + τ_B with the clutch torque on B
    τ_B = ∓cap sliding; stuck, the pair moves as one body (keeping the angle offset it had
    when it stuck) and needs τ_B = J2 a + k2 φ2."""
    k1, k2 = 100.0, 400.0

    def external(t, phi, w):
        return [-k1 * phi[0] + 10.0 * math.sin(2 * math.pi * 2 * t), -k2 * phi[1]]

    chain = FrictionChain(J=np.array([0.5, 1.0]), external=external,
                          capacity=lambda k, t, w_abs: 8.0, peak=1.3, names=("C",),
                          smooth=(False,))
    modes, y0 = chain.initial_modes(np.array([0.0, 0.0, 5.0, 0.0]))
    ref = integrate_hybrid(y0, modes, SPRINGS_T_END, chain.rhs, chain.events, chain.rules)

    def tau(t, y, modes):
        if modes["C"] == "stuck":
            return chain.solve(t, y, modes)[1]["C"]
        return -8.0 if modes["C"] == "forward" else 8.0

    dissipated = sliding_dissipation(ref, "C", lambda t, y: 8.0 * abs(chain.w_rel(0, y)))
    return ref, tau, dissipated


@pytest.fixture(scope="module")
def springs_ref():
    return springs_reference()


@pytest.mark.parametrize("backend", BACKENDS)
def test_clutch_between_springs_stick_slip_cycles(tmp_path, springs_ref, backend):
    ref, tau, dissipated = springs_ref
    r = ptmc.load(write(tmp_path, "springs", SPRINGS_MODEL)).simulate(
        SPRINGS_T_END, backend=backend, dt_out=DT_OUT, **TIGHT)
    assert sum(1 for e in ref.log if e[3] == "stuck") >= 3
    dt_ev = compare_events(r.events, ref.log)
    err = compare_speeds(r, ref, ("J1", "J2"), SPRINGS_T_END, 2)
    # angles too: a stuck clutch keeps the angle offset it stuck at (here up to ~0.1 rad)
    grid, rows = grid_rows(r, SPRINGS_T_END)
    want = np.array([ref(g) for g in grid])
    for k, node in enumerate(("J1", "J2")):
        assert np.max(np.abs(r[f"{node}.phi"][rows] - want[:, k])) <= 1e-6 * np.ptp(want[:, k])
    compare_torque(r, ref, "C.tau", tau, SPRINGS_T_END)
    assert r.energies["dissipated.C"][-1] == pytest.approx(dissipated, rel=1e-7)
    print(f"clutch between springs [{backend}]: events {len(ref.log)}, max |Δt| {dt_ev:.2e} s,"
          f" max speed error {err:.2e} of range")
