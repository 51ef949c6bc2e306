"""The torque converter (issue 9, item 4), in both backends: the stall torque and the laws at
prescribed speeds (drive, overrun, a stopped or reversed pump) against their closed forms
from the tables, the steady state of an engine map against a converter solved
independently (scipy.optimize), the coupled mode at the coupling point, the energy
balance, and located errors."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import scipy.optimize

import ptmc
from ptmc.core.errors import ModelError
from ptmc.runtime.cbackend import compiler_command

from support import run_ptmc

TIGHT = {"rtol": 1e-10, "atol": 1e-12}
BACKENDS = ["python", pytest.param("c", marks=pytest.mark.skipif(
    shutil.which(compiler_command()[0]) is None, reason="no C compiler (set CC)"))]

RPM = np.pi / 30
SR = [0.0, 0.6, 0.9, 1.0]
K_RPM = [160.0, 180.0, 260.0, 400.0]  # rpm/√(N·m)
TR_SR, TR = [0.0, 0.6, 0.85, 1.0], [2.2, 1.4, 1.0, 1.0]
TABLES = """\
table K_sr = [0, 160 rpm / sqrt(1 N*m); 0.6, 180 rpm / sqrt(1 N*m);
              0.9, 260 rpm / sqrt(1 N*m); 1, 400 rpm / sqrt(1 N*m)]
table TR_sr = [0, 2.2; 0.6, 1.4; 0.85, 1; 1, 1]
"""


def K(x):
    """The capacity factor [rad/s/√(N·m)], held beyond the table's ends."""
    return np.interp(x, SR, K_RPM) * RPM


def torque_ratio(x):
    return np.interp(x, TR_SR, TR)


PRESCRIBED = """\
model converter_bench
{tables}inertia pump J = 0.2 kg*m^2
inertia turbine J = 0.1 kg*m^2
converter tc pump -- turbine  K = K_sr, TR = TR_sr
speed np at pump = {wp} rad/s
speed nt at turbine = {wt} rad/s
"""


def law(wp: float, wt: float) -> tuple[float, float]:
    """(torque on the pump, torque on the turbine) of the documented laws, written out."""
    if wp**2 >= wt**2:
        tp = wp * abs(wp) / K(wt / wp if wp else 0.0) ** 2
        return -tp, torque_ratio(wt / wp if wp else 0.0) * tp
    to = wt * abs(wt) / K(wp / wt) ** 2
    return to, -to


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("wp, wt", [
    (2000 * RPM, 0.0),              # stall
    (2000 * RPM, 0.3 * 2000 * RPM),  # drive, between table points
    (2000 * RPM, 0.75 * 2000 * RPM),
    (2000 * RPM, -100.0),           # turbine turning back: stall values held
    (1000 * RPM, 1.5 * 1000 * RPM),  # overrun: SR = 1.5, the coupling at SR' = 2/3
    (0.0, 100.0),                   # stopped pump: overrun at SR' = 0
    (-2000 * RPM, -0.6 * 2000 * RPM),  # reversed: the odd law
    (-500 * RPM, -800 * RPM),
], ids=["stall", "sr0.3", "sr0.75", "turbine-back", "overrun", "pump-stopped", "reverse",
        "reverse-overrun"])
def test_laws_at_prescribed_speeds(write_model, backend, wp, wt):
    text = PRESCRIBED.format(tables=TABLES, wp=repr(wp), wt=repr(wt))
    r = ptmc.load(str(write_model(text))).simulate(0.01, backend=backend, dt_out=0.005)
    on_pump, on_turbine = law(wp, wt)
    scale = max(abs(on_pump), abs(on_turbine), 1.0)
    # the prescribed speeds hold the nodes against the converter's torques
    np.testing.assert_allclose(r["tc.tau"], on_turbine, rtol=1e-12, atol=1e-12 * scale)
    np.testing.assert_allclose(r["np.tau"], -on_pump, rtol=1e-12, atol=1e-12 * scale)
    np.testing.assert_allclose(r["nt.tau"], -on_turbine, rtol=1e-12, atol=1e-12 * scale)


def test_stall_torque_from_the_tables(write_model):
    """SR = 0: (ω_p/K(0))² on the pump, TR(0) times that on the turbine."""
    w = 2000 * RPM
    text = PRESCRIBED.format(tables=TABLES, wp=repr(w), wt="0")
    r = ptmc.load(str(write_model(text))).simulate(0.01, backend="python", dt_out=0.01)
    stall = (2000 / 160.0) ** 2  # (ω/K) in rpm over rpm/√(N·m): 156.25 N·m
    assert r["np.tau"][-1] == pytest.approx(stall, rel=1e-13)
    assert r["tc.tau"][-1] == pytest.approx(2.2 * stall, rel=1e-13)


ENGINE = """\
model converter_steady
{tables}table engine_map = [0 rpm, 150 N*m; 1500 rpm, 200 N*m; 3000 rpm, 180 N*m; 6000 rpm, 0 N*m]
inertia engine J = 0.2 kg*m^2
inertia turbine J = 0.1 kg*m^2
converter tc engine -- turbine  K = K_sr, TR = TR_sr
torque Te at engine = engine_map(engine.w)
torque load at turbine = -0.004 N*m*s^2/rad^2 * turbine.w * abs(turbine.w)
initial engine w = 800 rpm
"""


def independent_steady_state() -> tuple[float, float]:
    """T_e(ω_p) = (ω_p/K(SR))² and TR(SR)·(ω_p/K(SR))² = 0.004·ω_t², by scipy.optimize."""
    def residual(x):
        wp, wt = x
        pump = (wp / K(wt / wp)) ** 2
        engine = np.interp(wp, np.array([0.0, 1500, 3000, 6000]) * RPM, [150, 200, 180, 0])
        return [engine - pump, torque_ratio(wt / wp) * pump - 0.004 * wt**2]
    solution = scipy.optimize.root(residual, [300.0, 200.0], method="hybr", tol=1e-14)
    assert np.max(np.abs(residual(solution.x))) <= 1e-10, solution.message
    return tuple(solution.x)


@pytest.mark.parametrize("backend", BACKENDS)
def test_steady_state_of_an_engine_map_against_an_independent_solve(write_model, backend):
    wp, wt = independent_steady_state()
    assert 0.6 < wt / wp < 0.9  # a converting point, between table entries
    model = ptmc.load(str(write_model(ENGINE.format(tables=TABLES))))
    r = model.simulate(20.0, backend=backend, dt_out=0.1, **TIGHT)
    assert r["engine.w"][-1] == pytest.approx(wp, rel=1e-8)
    assert r["turbine.w"][-1] == pytest.approx(wt, rel=1e-8)
    assert r["tc.tau"][-1] == pytest.approx(0.004 * wt**2, rel=1e-7)
    assert not r.events  # it converts throughout: never coupled
    e = r.energies
    balance = e["input"] - (e["kinetic"] - e["kinetic"][0]) - e["dissipated"]
    assert np.max(np.abs(balance)) <= 1e-8 * np.max(np.abs(e["input"]))
    # the converter's loss is the booked one, T_p·ω_p − τ_t·ω_t
    assert e["dissipated.tc"][-1] == pytest.approx(e["dissipated"][-1], rel=1e-12)


LIGHT = """\
model converter_light
{tables}inertia engine J = 0.2 kg*m^2
inertia turbine J = 0.1 kg*m^2
converter tc engine -- turbine  K = K_sr, TR = TR_sr
torque Te at engine = 30 N*m * (1 - step(3 s)) - 40 N*m * step(3 s)
damper drag turbine -- ground c = 0.01 N*m*s/rad
initial engine w = 1000 rpm
"""


@pytest.fixture(params=BACKENDS)
def light(request, write_model):
    model = ptmc.load(str(write_model(LIGHT.format(tables=TABLES))))
    return model.simulate(5.0, backend=request.param, dt_out=1e-3, **TIGHT)


def test_a_light_load_couples_and_coasting_overruns(light):
    """Running light the turbine catches the pump: at ω_t = ω_p the two laws jump, and the
    converter couples (no chattering) while the torque it must pass lies within
    [−(ω/K(1))², TR(1)·(ω/K(1))²]; braking the engine from 3 s, the turbine drives it."""
    r = light
    changes = [e[1:] for e in r.events]
    assert changes == [("tc", "drive", "coupled"), ("tc", "coupled", "overrun")]
    couple, slip = (e[0] for e in r.events)
    assert 0.5 < couple < 1 and 3 < slip < 5
    coupled = (r.time > couple) & (r.time < slip)
    np.testing.assert_allclose(r["turbine.w"][coupled], r["engine.w"][coupled], rtol=1e-12)
    capacity = (r["engine.w"] / K(1.0)) ** 2
    assert np.all(np.abs(r["tc.tau"][coupled]) <= capacity[coupled] * (1 + 1e-9))
    # while coupled the turbine's share of the engine torque passes: (J_t·T + J_p·c·ω)/J
    ahead = coupled & (r.time < 3)
    expected = (0.1 * 30 + 0.2 * 0.01 * r["engine.w"]) / 0.3
    np.testing.assert_allclose(r["tc.tau"][ahead], expected[ahead], rtol=1e-9)
    # it slips where the coupled torque (−0.1·40 + 0.2·0.01·ω)/0.3 reaches −(ω/K(1))²
    a, b = 1 / K(1.0) ** 2, 0.002 / 0.3
    w_slip = (-b + np.sqrt(b**2 + 4 * a * 4 / 0.3)) / (2 * a)
    assert np.interp(slip, r.time, r["engine.w"]) == pytest.approx(w_slip, rel=1e-6)
    overrun = r.time > slip + 1e-3
    assert np.all(r["turbine.w"][overrun] > r["engine.w"][overrun])


def test_energy_balance_and_no_loss_while_coupled(light):
    r, e = light, light.energies
    balance = e["input"] - (e["kinetic"] - e["kinetic"][0]) - e["dissipated"]
    assert np.max(np.abs(balance)) <= 1e-8 * np.max(np.abs(e["input"]))
    loss = e["dissipated.tc"]
    assert np.all(np.diff(loss) >= -1e-9)
    couple, slip = (ev[0] for ev in r.events)
    coupled = (r.time > couple) & (r.time < slip)
    assert np.ptp(loss[coupled]) <= 1e-9 * loss[-1]


@pytest.mark.skipif(shutil.which(compiler_command()[0]) is None, reason="no C compiler")
def test_backends_agree(write_model):
    model = ptmc.load(str(write_model(LIGHT.format(tables=TABLES))))
    # (the coupling point is approached slowly: the event time is as good as the speeds)
    py, c = (model.simulate(5.0, backend=b, dt_out=1e-2, rtol=1e-12, atol=1e-14)
             for b in ("python", "c"))
    assert [e[1:] for e in py.events] == [e[1:] for e in c.events]
    np.testing.assert_allclose([e[0] for e in py.events], [e[0] for e in c.events], rtol=0,
                               atol=1e-9)
    np.testing.assert_allclose(py["tc.tau"], c["tc.tau"], rtol=0, atol=1e-7)


def test_constant_capacity_and_ratio(write_model):
    """Constants instead of tables: a fluid coupling (TR = 1 by default)."""
    text = ("model coupling\ninertia pump J = 1 kg*m^2\ninertia turbine J = 1 kg*m^2\n"
            "converter fc pump -- turbine  K = 200 rpm / sqrt(1 N*m)\n"
            "speed np at pump = 3000 rpm\nspeed nt at turbine = 1500 rpm\n")
    r = ptmc.load(str(write_model(text))).simulate(0.01, backend="python", dt_out=0.01)
    assert r["fc.tau"][-1] == pytest.approx((3000 / 200) ** 2, rel=1e-13)


def test_free_vibration_refuses_a_converter(write_model):
    path = write_model(LIGHT.format(tables=TABLES))
    with pytest.raises(ModelError, match="no free-vibration analysis with converter 'tc'"):
        ptmc.load(str(path)).modes()
    result = run_ptmc("modes", str(path))
    assert result.returncode == 1 and "Traceback" not in result.stderr


@pytest.mark.parametrize("extra, attrs, where, message", [
    ("table bad = [0, -160 rpm / sqrt(1 N*m); 1, 400 rpm / sqrt(1 N*m)]\n", "K = bad",
     "bad", "capacity factor 'K' must be positive, but table 'bad' holds"),
    ("table bad = [0, 160 N*m; 1, 400 N*m]\n", "K = bad", "bad", "takes a 1-D table of"),
    ("", "K = 160 rpm / sqrt(1 N*m), TR = 0", "TR = 0", "torque ratio 'TR' must be positive"),
    ("", "K = 160 rpm", "160 rpm", "'K' of converter 'tc' must be a capacity factor"),
    ("", "TR = 2", "tc", "needs 'K'"),
])
def test_bad_values_are_located_errors(write_model, extra, attrs, where, message):
    text = (f"model bad\n{extra}inertia p J = 1 kg*m^2\ninertia q J = 1 kg*m^2\n"
            f"converter tc p -- q {attrs}\nfree p\n")
    with pytest.raises(ModelError, match=message) as err:
        ptmc.load(str(write_model(text)))
    span = err.value.first.span
    line = 4 + bool(extra)
    source = text.splitlines()[line - 1]
    column = source.index(f" {where}") + 2 if where == "tc" else source.index(where) + 1
    assert (span.line, span.col) == (line, column)
