"""Hybrid runtime (Python backend): backlash, stick-slip friction, one-way and dog clutches,
schedules, events and their log, energy accounting, the chattering guard."""

from __future__ import annotations

import csv
import math
import shutil

import numpy as np
import pytest

import ptmc
from ptmc.core.errors import ZenoError
from ptmc.runtime.cbackend import compiler_command

from support import DATA, STDLIB, run_ptmc

TIGHT = {"rtol": 1e-10, "atol": 1e-12}

needs_cc = pytest.mark.skipif(shutil.which(compiler_command()[0]) is None,
                              reason="no C compiler (set CC)")


def sim(write_model, text, t_end, **options):
    model = ptmc.load(str(write_model(text)))
    return model.simulate(t_end, backend="python", **{**TIGHT, **options})


def at(r, name, t):
    """The value of a signal at time t (the row after the event when t is an event time)."""
    i = np.flatnonzero(np.abs(r.time - t) <= 1e-12)[-1]
    return float(r[name][i])


# --- backlash: the Modelica reference -------------------------------------------------------

@pytest.fixture(scope="module")
def backlash():
    model = ptmc.load(str(STDLIB / "modelica_backlash.ptm"))
    return model.simulate(1.0, backend="python", dt_out=0.0005, **TIGHT)


def _reference_backlash():
    with open(DATA / "Backlash.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    data = np.array(rows[1:], dtype=float)
    return {name: data[:, k] for k, name in enumerate(rows[0])}


def test_backlash_against_the_dymola_reference(backlash):
    ref = _reference_backlash()
    grid = np.round(np.arange(2001) * 0.0005, 12)
    pairs = {"elastoBacklash.phi_rel": "with_backlash.phi",
             "elastoBacklash.w_rel": "with_backlash.w",
             "springDamper.phi_rel": "without_backlash.phi",
             "springDamper.w_rel": "without_backlash.w"}
    for theirs, ours in pairs.items():
        want = np.array([ref[theirs][np.flatnonzero(np.abs(ref["time"] - g) < 1e-12)[-1]]
                         for g in grid])
        got = np.array([at(backlash, ours, g) for g in grid])
        assert np.max(np.abs(got - want)) <= 1e-3 * np.max(np.abs(want)), theirs


def test_backlash_contact_events_at_the_reference_times(backlash):
    ref = _reference_backlash()
    t, phi = ref["time"], ref["elastoBacklash.phi_rel"]
    # the reference's rows at |phi_rel| = b/2 are its contact entries and exits
    on_boundary = np.flatnonzero((np.diff(t) == 0) & (np.abs(np.abs(phi[:-1]) - math.pi / 8)
                                                       < 1e-6))
    times = t[on_boundary]
    ref_times = times[np.concatenate([[True], np.diff(times) > 1e-6])]  # one per event
    ours = np.array([e[0] for e in backlash.events])
    assert {e[1] for e in backlash.events} == {"elastoBacklash"}
    assert {(e[2], e[3]) for e in backlash.events} == {("contact", "gap"), ("gap", "contact")}
    assert len(ours) == len(ref_times) == 21
    # the reference (DASSL, tolerance 1e-6) drifts to 1.5e-6 s by its last events
    assert np.max(np.abs(ours - ref_times)) < 3e-6
    assert np.max(np.abs(ours[:4] - ref_times[:4])) < 2e-7


def test_spring_damper_half_is_exact(backlash):
    J, c, d = 5.0, 20e3, 50.0
    wn, zeta = math.sqrt(c / J), d / (2 * math.sqrt(c * J))
    wd = wn * math.sqrt(1 - zeta**2)
    t = backlash.time
    phi = math.pi / 2 * np.exp(-zeta * wn * t) * (np.cos(wd * t)
                                                  + zeta * wn / wd * np.sin(wd * t))
    assert np.max(np.abs(backlash["without_backlash.phi"] - phi)) <= 1e-9


def test_backlash_energy_balance(backlash):
    e = backlash.energies
    stored = e["kinetic"] + e["potential"]
    balance = stored[0] - stored - e["dissipated"]  # no sources: the loss is the stored drop
    assert np.max(np.abs(balance)) <= 1e-7 * stored[0]
    assert e["dissipated.elastoBacklash"][-1] > 0


def test_event_rows_come_in_pairs(backlash):
    t0 = backlash.events[0][0]
    rows = np.flatnonzero(backlash.time == t0)
    assert len(rows) == 2
    assert backlash["elastoBacklash.tau"][rows[0]] == pytest.approx(0.0, abs=1e-6)


# --- friction -------------------------------------------------------------------------------

TWO = """
inertia a J = 2 kg*m^2
inertia b J = 3 kg*m^2
clutch C a -- b capacity = 5 N*m
initial a w = 10 rad/s
"""


def test_clutch_of_constant_capacity_locks_as_the_closed_form(write_model):
    r = sim(write_model, TWO, 4.0, dt_out=0.1)
    J1, J2, cap, dw = 2.0, 3.0, 5.0, 10.0
    t_lock = dw / (cap * (1 / J1 + 1 / J2))
    (event,) = r.events
    assert event[1:] == ("C", "backward", "stuck")
    assert event[0] == pytest.approx(t_lock, rel=1e-9)
    final = J1 * dw / (J1 + J2)
    assert r["a.w"][-1] == pytest.approx(final, rel=1e-9)
    assert r["b.w"][-1] == pytest.approx(final, rel=1e-9)
    j_eff = J1 * J2 / (J1 + J2)
    assert r.energies["dissipated.C"][-1] == pytest.approx(0.5 * j_eff * dw**2, rel=1e-9)
    # the stuck clutch transmits nothing once both turn together
    assert abs(r["C.tau"][-1]) < 1e-9


@pytest.mark.parametrize(("push", "slips"), [(3.0, False), (7.0, True)])
def test_brake_holds_below_its_capacity_and_slips_above(write_model, push, slips):
    text = (f"inertia a J = 1 kg*m^2\ntorque drive at a = {push} N*m\n"
            "brake B a -- ground capacity = 5 N*m, peak = 1.2\n")
    r = sim(write_model, text, 1.0, dt_out=0.1)
    if slips:  # 7 > 1.2·5: it slides at once; 7 − 5 accelerates the inertia
        assert r["a.w"][-1] == pytest.approx(2.0, rel=1e-9)
        assert r["B.tau"][-1] == pytest.approx(5.0, rel=1e-12)
    else:
        assert np.max(np.abs(r["a.w"])) < 1e-12
        assert r["B.tau"][-1] == pytest.approx(push, rel=1e-12)  # passes the torque to ground
    assert r.events == []  # the mode at t = 0 is settled, not logged


def test_brake_releases_when_the_torque_grows(write_model):
    text = ("inertia a J = 1 kg*m^2\ntorque drive at a = 10 N*m * t/(1 s)\n"
            "brake B a -- ground capacity = 4 N*m, peak = 1.5\n")
    r = sim(write_model, text, 1.0, dt_out=0.01)
    (event,) = r.events
    assert event[1:] == ("B", "stuck", "backward")  # ω_rel = 0 − ω_a goes negative
    assert event[0] == pytest.approx(0.6, rel=1e-9)  # 10 t = 1.5 · 4
    # after release: J ω' = 10 t − 4 → ω(1) = 5(1 − 0.36) − 4(0.4)
    assert r["a.w"][-1] == pytest.approx(5 * (1 - 0.36) - 4 * 0.4, rel=1e-9)


# --- one-way clutch -------------------------------------------------------------------------

def test_one_way_clutch_locks_and_overruns(write_model):
    text = """
    inertia a J = 1 kg*m^2
    inertia b J = 2 kg*m^2
    one_way F a -- b
    torque drive at a = 6 N*m - 9 N*m * step(1 s)
    """.replace("\n    ", "\n")
    r = sim(write_model, text, 2.0, dt_out=0.1)
    # driven together at 6/3 until t = 1, then a slows at 3 while b overruns at 2 rad/s
    assert r.events == [(1.0, "F", "stuck", "free")]
    assert at(r, "a.w", 0.5) == pytest.approx(1.0, rel=1e-9)
    assert at(r, "b.w", 2.0) == pytest.approx(2.0, rel=1e-9)
    assert at(r, "a.w", 2.0) == pytest.approx(2.0 - 3.0, rel=1e-9)
    assert at(r, "F.tau", 0.5) == pytest.approx(4.0, rel=1e-9)  # J_b · 2


def test_one_way_clutch_relocks_when_the_driver_catches_up(write_model):
    text = """
    inertia a J = 1 kg*m^2
    inertia b J = 1 kg*m^2
    one_way F a -- b
    initial b w = 3 rad/s
    torque drive at a = 2 N*m
    """.replace("\n    ", "\n")
    r = sim(write_model, text, 3.0, dt_out=0.1)
    (event,) = r.events
    assert event[1:] == ("F", "free", "stuck") and event[0] == pytest.approx(1.5, rel=1e-9)
    assert at(r, "b.w", 3.0) == pytest.approx(3.0 + 1.5 * 1.0, rel=1e-9)  # 2 N·m on 2 kg·m²


# --- dog clutch and schedules ---------------------------------------------------------------

DOG = """
inertia a J = 1 kg*m^2
inertia b J = 4 kg*m^2
dog D a -- b
initial a w = 10 rad/s
at 0.5 s: engage D
at 1.5 s: disengage D
"""


@pytest.mark.parametrize("backend", ["python", pytest.param("c", marks=needs_cc)])
def test_an_action_at_zero_acts_on_the_start(write_model, backend):
    """`at 0 s: engage D`: logged at 0, with the rows before and after the impulsive lock,
    so the energy balance holds from the first row."""
    model = ptmc.load(str(write_model(DOG.replace("at 0.5 s", "at 0 s"))))
    r = model.simulate(1.0, backend=backend, dt_out=0.1, **TIGHT)
    assert r.events == [(0.0, "D", "disengaged", "engaged")]
    before, after = np.flatnonzero(r.time == 0.0)
    assert (r["a.w"][before], r["b.w"][before]) == (10.0, 0.0)
    assert r["a.w"][after] == pytest.approx(2.0, rel=1e-14)  # (1 * 10 + 4 * 0) / 5
    assert r["b.w"][after] == pytest.approx(2.0, rel=1e-14)
    e = r.energies
    assert e["dissipated.D"][before] == 0.0
    assert e["dissipated.D"][-1] == pytest.approx(0.5 * 10.0**2 - 0.5 * 5 * 2.0**2, rel=1e-12)
    assert np.max(np.abs(e["kinetic"][0] - e["kinetic"] - e["dissipated"])) <= 1e-9


def test_dog_engagement_conserves_momentum(write_model):
    r = sim(write_model, DOG, 2.0, dt_out=0.1)
    assert r.events == [(0.5, "D", "disengaged", "engaged"),
                        (1.5, "D", "engaged", "disengaged")]
    momentum = 1 * r["a.w"] + 4 * r["b.w"]
    assert np.max(np.abs(momentum - 10.0)) <= 1e-12 * 10
    assert at(r, "a.w", 1.0) == pytest.approx(2.0, rel=1e-12)
    loss = 0.5 * 1 * 10**2 - 0.5 * 5 * 2**2
    assert r.energies["dissipated.D"][-1] == pytest.approx(loss, rel=1e-12)
    assert r.energies["dissipated"][-1] == pytest.approx(loss, rel=1e-12)
    rows = np.flatnonzero(r.time == 0.5)
    assert [float(r["a.w"][k]) for k in rows] == pytest.approx([10.0, 2.0])


def test_synchronising_dog_waits_for_equal_speeds(write_model):
    text = """
    inertia a J = 1 kg*m^2
    inertia b J = 1 kg*m^2
    dog D a -- b  sync = 1
    torque brake_b at b = 2 N*m
    initial a w = 1 rad/s
    at 0.1 s: engage D
    """.replace("\n    ", "\n")
    r = sim(write_model, text, 1.0, dt_out=0.05)
    armed, event = r.events  # armed when the command arrives, engaged at equal speeds
    assert armed == (0.1, "D", "disengaged", "armed")
    assert event[1:] == ("D", "armed", "engaged")
    assert event[0] == pytest.approx(0.5, rel=1e-9)  # b reaches a's 1 rad/s at 2 rad/s²
    assert r.energies["dissipated.D"][-1] == pytest.approx(0.0, abs=1e-9)
    assert at(r, "a.w", 1.0) == pytest.approx(1.0 + 0.5 * 1.0, rel=1e-9)


def test_state_schedule_switches_couplings(write_model):
    text = """
    inertia a J = 1 kg*m^2
    inertia b J = 1 kg*m^2
    coupling C a -- b
    torque drive at a = 1 N*m
    state apart: open C
    state joined: lock C
    at 1 s: state joined
    """.replace("\n    ", "\n")
    r = sim(write_model, text, 2.0, dt_out=0.5)
    assert r.events == [(1.0, "C", "disengaged", "engaged")]
    assert at(r, "a.w", 2.0) == pytest.approx(0.5 + 0.5, rel=1e-12)  # 1 then (1 + 0)/2 + 0.5
    assert at(r, "b.w", 2.0) == pytest.approx(at(r, "a.w", 2.0), rel=1e-12)


# --- coupled clutches -----------------------------------------------------------------------

def test_coupled_clutches_energy_and_locked_speeds():
    model = ptmc.load(str(STDLIB / "modelica_coupled_clutches.ptm"))
    r = model.simulate(1.5, backend="python", dt_out=0.01, **TIGHT)
    transitions = [(e[1], e[3]) for e in r.events]
    assert transitions[:3] == [("clutch2", "backward"), ("clutch2", "stuck"),
                               ("clutch1", "stuck")]
    assert ("clutch1", "free") == transitions[-1] and r.events[-1][0] == pytest.approx(1.25)
    e = r.energies
    balance = e["input"] - (e["kinetic"] - e["kinetic"][0]) - e["potential"] - e["dissipated"]
    assert np.max(np.abs(balance)) <= 1e-7 * e["dissipated"][-1]
    parts = sum(e[f"dissipated.clutch{k}"] for k in (1, 2, 3))
    np.testing.assert_allclose(parts, e["dissipated"], atol=1e-9)
    # while clutch2 is stuck J2 and J3 turn together
    i = np.flatnonzero((r.time > 0.72) & (r.time < 0.78))
    np.testing.assert_allclose(r["J2.w"][i], r["J3.w"][i], rtol=1e-12)


# --- chattering guard and the event log -----------------------------------------------------

def test_a_chattering_model_stops_with_the_zeno_error(write_model):
    text = ("inertia a J = 1 kg*m^2\ninitial a w = 10 rad/s\n"
            "brake hold a -- ground capacity = 5 N*m * (0.5 + sine(2e8 Hz))\n")
    with pytest.raises(ZenoError, match="element 'hold' chatters"):
        sim(write_model, text, 1.0, rtol=1e-6, atol=1e-9)
    assert issubclass(ZenoError, ptmc.SimulationError)


def test_the_cli_points_at_the_chattering_element(write_model):
    text = ("inertia a J = 1 kg*m^2\ninitial a w = 10 rad/s\n"
            "brake hold a -- ground capacity = 5 N*m * (0.5 + sine(2e8 Hz))\n")
    path = write_model(text)
    result = run_ptmc("simulate", path, "--t-end", "1", "--backend", "python")
    assert result.returncode == 1 and "Traceback" not in result.stderr
    head, source, caret = result.stderr.splitlines()[:3]
    assert head.startswith(f"{path}:3:1: error: simulation failed: element 'hold' chatters")
    assert source.strip().startswith("brake hold") and caret.strip().startswith("^~~")


def test_events_csv_through_the_cli(tmp_path, write_model):
    path = write_model(DOG)
    out = tmp_path / "events.csv"
    result = run_ptmc("simulate", path, "--t-end", "2", "--backend", "python", "-o",
                      tmp_path / "r.csv", "--events", out)
    assert result.returncode == 0, result.stderr
    assert out.read_text().splitlines() == ["time,element,from,to",
                                            "0.5,D,disengaged,engaged",
                                            "1.5,D,engaged,disengaged"]
    lines = (tmp_path / "r.csv").read_text().splitlines()
    assert sum(1 for line in lines if line.startswith("0.5,")) == 2  # before and after


# --- event detection from a boundary ----------------------------------------------------------

class _BoundaryStart:
    """One event function g = x that starts a rounding amount below 0 (a mode kept on its
    boundary by a rate rule), rises, and crosses 0 again inside the first step."""

    def __init__(self):
        self.modes = np.zeros(1)
        self.located = []

    def values(self, t, y):
        return np.array([1.0 if self.modes[0] else y[0], 1.0])

    def handle(self, t, y):
        self.located.append(t)
        self.modes[0] = 1.0
        return y

    def at_stop(self, t, y):
        return y, False


def test_a_return_across_the_boundary_within_the_first_step_is_an_event():
    from ptmc.runtime.integrate import Options, integrate

    def rhs(members, t, y):  # x(t) = -1e-17 + t - 2 t^2: > 0 on (1e-17, 0.5), < 0 after
        return (1.0 - 4.0 * t)[:, None] + 0.0 * y

    events = _BoundaryStart()
    integrate(rhs, np.array([[-1e-17]]), np.array([0.0, 1.0]), np.array([[1.0]]),
              Options(method="rk4", dt=1.0), events=events)
    (t_event,) = events.located  # a single RK4 step of 1 s: -, +, - at its ends and inside
    assert t_event == pytest.approx(0.5, abs=1e-12)


# --- the automatic-transmission upshift -------------------------------------------------------

def test_the_planetary_upshift_hands_over_from_brake_to_clutch():
    """at_shift_planetary: first gear (ring braked: sun/carrier = 1 + 70/30) until the
    handover at 1 s, the clutch slips until sun and carrier turn together (second gear,
    direct), the brake lets go when its capacity reaches 0 at 1.25 s; the energy balance
    holds and both shift elements dissipate."""
    model = ptmc.load(str(STDLIB / "at_shift_planetary.ptm"))
    r = model.simulate(2.0, backend="python", dt_out=0.01, **TIGHT)
    assert [e[1:] for e in r.events] == [("C2", "free", "backward"), ("B1", "stuck", "backward"),
                                         ("C2", "backward", "stuck"), ("B1", "backward", "free")]
    times = [e[0] for e in r.events]
    assert times[0] == pytest.approx(1.0, abs=1e-9) and times[3] == pytest.approx(1.25, abs=1e-9)
    assert 1.0 < times[1] < times[2] < 1.25
    first, second = r.time < 1.0, r.time > times[2] + 1e-9
    np.testing.assert_allclose(r["sun.w"][first][1:], 10 / 3 * r["carrier.w"][first][1:],
                               rtol=1e-9)
    np.testing.assert_allclose(r["sun.w"][second], r["carrier.w"][second], rtol=1e-9)
    assert np.all(r["ring.w"][first] == 0.0)
    e = r.energies
    balance = e["input"] - (e["kinetic"] - e["kinetic"][0]) - e["potential"] - e["dissipated"]
    assert np.max(np.abs(balance)) <= 1e-7 * np.max(e["input"])
    assert e["dissipated.B1"][-1] > 0 and e["dissipated.C2"][-1] > 0
    assert e["dissipated.B1"][0] == e["dissipated.C2"][0] == 0.0
