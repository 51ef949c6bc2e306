"""FMU export, model exchange (FMI 2.0), checked with the real fmpy and its CVode solver:
validation, the state vector and event indicators, agreement with ``ptmc simulate`` (the
clutches' stick-slip events found by CVode's root finding on the FMU's event indicators),
and that it fails when the importer ignores them.

Figures (fmpy 0.3.32, CVode BDF, 500 output intervals, against ``ptmc simulate`` at
rtol = 1e-10): the largest difference of any column over its range is, for
modelica_first (1 s) 1.1e-3 / 1.9e-4 / 3.1e-5 / 3.5e-6 at rtol = 1e-6 / 1e-7 / 1e-8 /
1e-9, for modelica_coupled_clutches (1.5 s) 8.1e-5 / 9.3e-6 / 1.1e-6 / 2.1e-7. The tests
run at 1e-8 and assert 1e-4 of the range. Without the event indicators the clutches never
stick and the speeds differ by 0.2 to 1.4 of their range.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

import ptmc
from ptmc.cli import main

fmpy = pytest.importorskip("fmpy")
from fmpy.validation import validate_fmu  # noqa: E402

RTOL = 1e-8
T_END = {"modelica_first": 1.0, "modelica_coupled_clutches": 1.5}


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fmu_me")
    out = {}
    for name in T_END:
        path = folder / f"{name}.fmu"
        assert main(["emit", f"stdlib:{name}", "--target", "fmu", "-o", str(path)]) == 0
        out[name] = path
    return out


@pytest.fixture(scope="module")
def references():
    return {name: ptmc.load(f"stdlib:{name}").simulate(t, dt_out=t / 500, rtol=1e-10,
                                                       atol=1e-13)
            for name, t in T_END.items()}


def _column(results, name):
    if name.startswith("energy."):
        return results.energies[name.removeprefix("energy.")]
    return results[name]


def _me(path, t_end, **kw):
    return fmpy.simulate_fmu(str(path), fmi_type="ModelExchange", solver="CVode",
                             stop_time=t_end, output_interval=t_end / 500,
                             relative_tolerance=RTOL, **kw)


def _on_grid(times, t_end, tol):
    """Per output time k*t_end/500: the last row at that time (after an event there)."""
    return np.array([np.nonzero(np.abs(times - x) <= tol)[0][-1]
                     for x in np.linspace(0, t_end, 501)])


def _worst(got, ref, t_end, columns):
    a, b = _on_grid(got["time"], t_end, 1e-9), _on_grid(ref.time, t_end, 1e-12)
    out = {}
    for column in columns:
        expected = _column(ref, column)[b]
        out[column] = np.max(np.abs(got[column][a] - expected)) / (np.ptp(expected) or 1.0)
    return out


@pytest.mark.parametrize("name", list(T_END))
def test_model_exchange_validates_and_agrees_with_simulate(fmus, references, name):
    path, t_end, ref = fmus[name], T_END[name], references[name]
    assert validate_fmu(str(path)) == []
    got = _me(path, t_end)
    assert got["time"][-1] == pytest.approx(t_end)
    names = got.dtype.names[1:]
    assert set(ref.columns) - {"time"} <= set(names)
    worst = _worst(got, ref, t_end, names)
    assert max(worst.values()) <= 1e-4, worst


def test_clutch_events_found_where_simulate_finds_them(fmus, references):
    """The event times of the ME run (rows recorded twice) are ptmc simulate's: the
    stick-slip events located by CVode on the event indicators, and the time events of the
    normal forces' steps at 0.4 s and 0.9 s."""
    got = _me(fmus["modelica_coupled_clutches"], 1.5)
    t = got["time"]
    events = t[1:][np.diff(t) == 0]
    expected = sorted({e[0] for e in references["modelica_coupled_clutches"].events})
    assert len(expected) == 9
    assert events == pytest.approx(expected, abs=1e-6)


def test_ignoring_the_event_indicators_is_wrong(fmus, references):
    """The same run with an importer that sees no event indicators: the clutches never
    stick and the answer is far off (this is what the agreement above rules out)."""
    path = fmus["modelica_coupled_clutches"]
    md = fmpy.read_model_description(str(path))
    md.numberOfEventIndicators = 0
    got = _me(path, 1.5, model_description=md)
    worst = _worst(got, references["modelica_coupled_clutches"], 1.5,
                   ["J1.w", "J2.w", "J3.w", "J4.w"])
    assert min(worst.values()) > 0.1, worst


def test_states_and_event_indicators(fmus):
    md = fmpy.read_model_description(str(fmus["modelica_coupled_clutches"]))
    assert md.modelExchange is not None and md.coSimulation is not None
    states = [d.variable.derivative.name for d in md.derivatives]
    nodes = ["J1", "J2", "J3", "J4"]
    assert states == ([f"{n}.phi" for n in nodes] + [f"{n}.w" for n in nodes]
                      + ["energy.input", "energy.dissipated", "energy.dissipated.clutch1",
                         "energy.dissipated.clutch2", "energy.dissipated.clutch3"])
    assert md.numberOfContinuousStates == 13
    assert md.numberOfEventIndicators == 6  # two slots per clutch
    by_name = {v.name: v for v in md.modelVariables}
    der = by_name["der(J1.w)"]
    assert (der.causality, der.variability, der.unit) == ("local", "continuous", "rad/s2")
    assert by_name["der(energy.input)"].unit == "W"
    first = fmpy.read_model_description(str(fmus["modelica_first"]))
    assert first.numberOfEventIndicators == 0 and first.numberOfContinuousStates == 8


def test_initial_state_indicators_and_time_event(fmus, tmp_path):
    """The FMI calls by hand at t = 0: the state vector, the derivatives, the event
    indicators and the next time event, against their closed forms. At t = 0 clutch1 (fn =
    20 N, capacity 10 N*m) slides backward with w_rel = 0 - 10 rad/s: its indicators are
    (-w_rel, capacity) = (10, 10); clutch2 and clutch3 (fn = 0 until their steps) are free,
    (-capacity, 1) = (0, 1), the 0 started a margin 1e-12 above 0."""
    from fmpy import extract
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Model
    path = fmus["modelica_coupled_clutches"]
    md = fmpy.read_model_description(str(path))
    unzipped = extract(str(path), unzipdir=str(tmp_path / "x"))
    fmu = FMU2Model(guid=md.guid, unzipDirectory=unzipped,
                    modelIdentifier=md.modelExchange.modelIdentifier, instanceName="me")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    info = fmu.newDiscreteStates()
    assert info[0] is False and info[4] is True and info[5] == pytest.approx(0.4)
    fmu.enterContinuousTimeMode()
    x, dx, z = (ctypes.c_double * 13)(), (ctypes.c_double * 13)(), (ctypes.c_double * 6)()
    fmu.getContinuousStates(x, 13)
    assert list(x) == [0.0] * 4 + [10.0, 0.0, 0.0, 0.0] + [0.0] * 5
    fmu.getDerivatives(dx, 13)
    # J1 and J2 feel the sliding torque 10 N*m (on J1 backward, on J2 forward);
    # the drive is 10 sin(0) = 0; the clutch dissipates 10 N*m * 10 rad/s
    assert list(dx)[:8] == pytest.approx([10, 0, 0, 0, -10, 10, 0, 0])
    assert dx[9] == pytest.approx(100.0) and dx[10] == pytest.approx(100.0)
    fmu.getEventIndicators(z, 6)
    assert list(z) == pytest.approx([10, 10, 1e-12, 1, 1e-12, 1], rel=1e-9, abs=1e-20)
    assert z[2] > 0 and z[4] > 0
    with pytest.raises(FMICallException, match="error"):  # the wrong count
        fmu.getEventIndicators(z, 5)
    fmu.terminate()
    fmu.freeInstance()


INPUT_MODEL = """model inp "a rotor driven by an FMU input"
param J = 0.5 kg*m^2 "rotor"
param c = 0.2 N*m*s/rad "bearing loss"
inertia rotor J = J
damper d rotor -- ground c = c
input torque drive at rotor = 2 N*m "drive torque"
"""


def test_input_torque_in_model_exchange(write_model, tmp_path):
    """An input that jumps at 0.5 s (fmpy's input event), against the closed form."""
    path = write_model(INPUT_MODEL)
    fmu = tmp_path / "inp.fmu"
    assert main(["emit", str(path), "--target", "fmu", "-o", str(fmu)]) == 0
    u = np.array([(0.0, 1.0), (0.5, 1.0), (0.5, -3.0), (1.0, -3.0)],
                 dtype=[("time", float), ("drive.tau", float)])
    got = fmpy.simulate_fmu(str(fmu), fmi_type="ModelExchange", stop_time=1.0,
                            output_interval=0.25, input=u, relative_tolerance=1e-9)
    at = {round(t, 9): w for t, w in zip(got["time"], got["rotor.w"], strict=True)}
    # J w' = u - c w from rest: w = (u/c)(1 - exp(-c t/J)) while u = 1
    w_half = 5 * (1 - np.exp(-0.2 * 0.5 / 0.5))
    assert at[0.5] == pytest.approx(w_half, rel=1e-6)
    w_end = -15 + (w_half + 15) * np.exp(-0.2 * 0.5 / 0.5)
    assert at[1.0] == pytest.approx(w_end, rel=1e-6)


def test_derivatives_in_both_interfaces(fmus):
    """der(NODE.phi) is NODE.w, in model exchange and in co-simulation."""
    path = fmus["modelica_first"]
    for kind in ("ModelExchange", "CoSimulation"):
        got = fmpy.simulate_fmu(str(path), fmi_type=kind, stop_time=0.2, output_interval=0.01,
                                output=["inertia3.w", "der(inertia3.phi)", "der(inertia3.w)",
                                        "spring.tau"])
        assert np.array_equal(got["der(inertia3.phi)"], got["inertia3.w"]), kind
        # J3 w3' = spring torque on inertia3 (its b end)
        assert got["der(inertia3.w)"] == pytest.approx(got["spring.tau"] / 2.0, rel=1e-9,
                                                       abs=1e-12), kind


def test_schedule_and_synchroniser_events(tmp_path):
    """manual_gearbox_synchro: the gear state scheduled at 1.05 s (a time event: S1 opens,
    S2 arms), the synchroniser's lock, the launch clutch's stick-slip and the ramps' edges,
    all where ptmc simulate has them, and the run within 1e-4 of each column's range."""
    path = tmp_path / "mgs.fmu"
    assert main(["emit", "stdlib:manual_gearbox_synchro", "--target", "fmu",
                 "-o", str(path)]) == 0
    ref = ptmc.load("stdlib:manual_gearbox_synchro").simulate(3.0, dt_out=3.0 / 500,
                                                               rtol=1e-10, atol=1e-13)
    got = _me(path, 3.0)
    t = got["time"]
    events = t[1:][np.diff(t) == 0]
    changes = sorted({e[0] for e in ref.events})
    assert 1.05 in changes and len(changes) == 6
    for time in [*changes, 0.9, 1.0, 1.5, 1.7]:  # mode changes, then the ramps' edges
        assert np.min(np.abs(events - time)) <= 1e-6, time
    worst = _worst(got, ref, 3.0, [c for c in got.dtype.names[1:]])
    assert max(worst.values()) <= 1e-4, worst


def test_a_mass_is_named_as_in_the_results(write_model, tmp_path):
    """A mass's state is NAME.x [m] and NAME.v [m/s] (the results' columns), its
    derivatives m/s and m/s2; F = m a from rest: v = F t / m."""
    path = write_model("mass a m = 2 kg\nforce push at a = 12 N\n")
    fmu = tmp_path / "mass.fmu"
    assert main(["emit", str(path), "--target", "fmu", "-o", str(fmu)]) == 0
    assert validate_fmu(str(fmu)) == []
    md = fmpy.read_model_description(str(fmu))
    by_name = {v.name: v for v in md.modelVariables}
    assert [by_name[n].unit for n in ("a.x", "a.v", "der(a.x)", "der(a.v)")] == [
        "m", "m/s", "m/s", "m/s2"]
    got = fmpy.simulate_fmu(str(fmu), fmi_type="ModelExchange", stop_time=1.0,
                            output_interval=0.5)
    assert got["a.v"][-1] == pytest.approx(6.0, rel=1e-9)
    assert got["a.x"][-1] == pytest.approx(3.0, rel=1e-6)


CHATTER = """model chatter "A brake whose friction rises steeply from a low static value"
table mu_w = [0 rad/s, 0.1; 1e-9 rad/s, 1]
inertia a J = 0.1 kg*m^2
brake br a -- ground  mu = mu_w, cgeo = 0.1 m, fn = 100 N
torque drive at a = 5 N*m
"""


def test_chattering_is_an_error_with_ptmc_message(write_model, tmp_path, capfd):
    """Neither stuck nor sliding can hold: the event update fails with the Zeno error of
    ptmc simulate, through the logger."""
    from fmpy.fmi1 import FMICallException
    fmu = tmp_path / "chatter.fmu"
    assert main(["emit", str(write_model(CHATTER)), "--target", "fmu", "-o", str(fmu)]) == 0
    with pytest.raises(FMICallException, match="fmi2NewDiscreteStates"):
        fmpy.simulate_fmu(str(fmu), fmi_type="ModelExchange", stop_time=1.0)
    assert "element 'br' chatters" in capfd.readouterr().out
