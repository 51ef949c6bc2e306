"""The fast path of runs with events: scalar twins of the generated functions, the
single-member evaluator and integrator loop give the batch path's results bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

import ptmc
from ptmc.core.errors import SimulationError
from ptmc.runtime import integrate as batch_loop
from ptmc.runtime import integrate_one
from ptmc.runtime.single import Member

from support import STDLIB

# Modelica's Friction example (Rotational.Examples.Friction): a sine-driven inertia, a
# clutch, a spring-damper and a brake that engages at 0.5 s, both with stick-slip.
FRICTION = """
model friction "clutch and brake with stick-slip"
inertia i3 J = 1 kg*m^2
inertia i2 J = 0.05 kg*m^2
inertia i1 J = 1 kg*m^2
torque motor at i3 = 200 N*m * sin(100 rad/s * t) * (1 - step(0.5 s))
clutch clutch i3 -- i2  mu = 0.5, cgeo = 1 m, fn = 160 N
shaft  spring i2 -- i1  k = 160 N*m/rad, c = 1 N*m*s/rad
brake  brake  i1 -- ground  mu = 0.5, cgeo = 1 m, fn = 1600 N * step(0.5 s)
initial i3 w = 100 rad/s
initial i2 w = 90 rad/s
initial i1 w = 90 rad/s
"""

SIGNATURES = {  # argument letters of every generated function (see codegen.functions)
    "mass": "p", "mass_entries": "p", "forces": "tqwzpm", "state_rates": "tqwzpm",
    "constraint_matrix": "tp", "constraint_rate": "tp", "constraint_motion": "tp",
    "powers": "tqwzpm", "potential": "qzpm", "outputs": "tqwzLpm", "initial": "p",
    "initial_states": "p", "breakpoints": "p", "event_values": "tqwzpmL",
    "rule_when": "tqwzpmLsSX", "rule_hold": "tqwzpmLh", "schedule_times": "p",
    "bounded_values": "p",
}


@pytest.mark.parametrize("name", ["modelica_coupled_clutches", "modelica_backlash",
                                  "at_shift_planetary", "seed000_manual_3dof"])
def test_scalar_twins_equal_the_numpy_functions(name):
    """NAME_one on floats gives NAME's values for one member, at random states, modes and
    flags (stuck clutches and speeds at exactly 0 included)."""
    mod = ptmc.load(str(STDLIB / f"{name}.ptm")).compiled.module
    rng = np.random.default_rng(7)
    for trial in range(60):
        modes = [rng.integers(0, mod.MODE_START[k + 1] - mod.MODE_START[k])
                 for k in range(mod.N_HYBRID)]
        values = {"t": rng.uniform(0, 3), "q": rng.normal(size=mod.N) * 3,
                  "w": rng.normal(size=mod.N) * 50 * (trial % 3 != 0),
                  "z": rng.normal(size=mod.N_STATES),
                  "p": np.array(mod.DEFAULTS) * (1 + 0.1 * rng.normal(size=mod.N_PARAMS)),
                  "m": np.array(modes, dtype=float), "L": rng.normal(size=mod.N_ROWS) * 100,
                  "s": abs(rng.normal()), "S": rng.integers(0, 2, mod.N_HYBRID) * 1.0,
                  "X": rng.integers(0, 2, mod.N_HYBRID) * 1.0,
                  "h": rng.normal(size=mod.N_HYBRID) * 100}
        for function, letters in SIGNATURES.items():
            batch = [np.array([values[c]]) for c in letters]
            floats = [float(values[c]) if c in "ts" else [float(v) for v in values[c]]
                      for c in letters]
            expected = np.asarray(getattr(mod, function)(*batch))[0].ravel()
            got = np.array(getattr(mod, f"{function}_one")(*floats), dtype=float)
            assert got.shape == expected.shape, function
            np.testing.assert_array_equal(got, expected, err_msg=f"{name}.{function}")


def _batch_path(monkeypatch, calls: list):
    """Run hybrid members as before the fast path: the batch loop over the numpy
    functions (the vectorised right-hand side, event functions and rule conditions)."""
    def loop(rhs_one, y0, grid, stops, options, events, watch, state):
        calls.append(events)
        system = events.system
        return batch_loop._integrate(system.rhs, y0, grid, stops, options, None, events,
                                     watch, state)
    monkeypatch.setattr(integrate_one, "integrate_one", loop)
    monkeypatch.setattr(Member, "arguments", lambda self, t, y: None)


def _run(model, t_end, **options):
    return model.simulate(t_end, backend="python", dt_out=0.01, **options)


@pytest.mark.parametrize("source, t_end, options", [
    ("modelica_coupled_clutches", 1.5, {}),
    ("modelica_coupled_clutches", 1.5, {"method": "rk4", "dt": 1e-3}),
    ("modelica_backlash", 1.0, {"rtol": 1e-8, "atol": 1e-11}),
    ("friction", 3.0, {}),
])
def test_fast_path_gives_the_batch_paths_bits(monkeypatch, write_model, source, t_end,
                                              options):
    path = (write_model(FRICTION) if source == "friction" else STDLIB / f"{source}.ptm")
    model = ptmc.load(str(path))
    fast = _run(model, t_end, **options)
    calls = []
    with monkeypatch.context() as patch:
        _batch_path(patch, calls)
        slow = _run(model, t_end, **options)
    assert len(calls) == 1
    assert fast.events == slow.events and len(fast.events) >= 7
    assert fast.metadata == slow.metadata
    np.testing.assert_array_equal(fast.time, slow.time)
    for name, column in slow.columns.items():
        np.testing.assert_array_equal(fast.columns[name], column, err_msg=name)
    for name, energy in slow.energies.items():
        np.testing.assert_array_equal(fast.energies[name], energy, err_msg=name)


def test_friction_events(write_model):
    """The Friction example's stick-slip sequence: the clutch sticks and slips while the
    motor drives, the brake engages at 0.5 s, slides backward and holds i1 still."""
    r = _run(ptmc.load(str(write_model(FRICTION))), 3.0)
    words = [(e[1], e[2], e[3]) for e in r.events]
    assert words[:4] == [("clutch", "backward", "stuck"), ("clutch", "stuck", "backward"),
                         ("clutch", "backward", "stuck"), ("brake", "free", "backward")]
    assert ("brake", "backward", "stuck") in words
    assert r.events[3][0] == 0.5
    stuck = r.time > 0.7
    np.testing.assert_allclose(r.columns["i1.w"][stuck], 0.0, atol=1e-9)


def test_equations_that_fail_on_floats_fail_as_before(write_model):
    """sqrt of a negative number raises on floats and is NaN in numpy: the evaluation
    goes through numpy and the run stops with the batch path's message."""
    path = write_model("""
model bad "a drive torque that becomes sqrt of a negative number after 0.3 s"
inertia a J = 1 kg*m^2
inertia b J = 1 kg*m^2
torque drive at a = 10 N*m * sqrt(0.3 - t / 1 s)
clutch c a -- b  capacity = 1 N*m
""")
    with pytest.raises(SimulationError, match="not finite") as caught:
        _run(ptmc.load(str(path)), 1.0)
    assert 0.29 < caught.value.time <= 0.31
    kept = caught.value.results  # the rows reached, every one computed
    assert 0.28 <= kept.time[-1] <= 0.31 and len(kept.time) >= 29
    assert np.all(np.isfinite(kept.columns["a.w"]))
