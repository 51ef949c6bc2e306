"""``road_load`` (rolling resistance, aerodynamic drag, grade) and ``force`` sources on a
``mass``: a coast-down under drag alone against v(t) = v0/(1 + k·v0·t/m), with a wheel's
inertia in the effective mass, energy balances to 1e-8, and seed 003's setting — a 1500 kg
vehicle driven from rest through a gearbox by an engine torque map — in both backends."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

import ptmc
from ptmc.core.errors import ModelError
from ptmc.runtime.cbackend import compiler_command

from support import run_ptmc

HAS_CC = shutil.which(compiler_command()[0]) is not None
BACKENDS = ["python", pytest.param("c", marks=pytest.mark.skipif(
    not HAS_CC, reason="no C compiler (set CC)"))]
TIGHT = {"rtol": 1e-11, "atol": 1e-12}

M, CD, AREA, RHO = 1500.0, 0.3, 2.2, 1.2
K = RHO * CD * AREA / 2  # ½ρ c_d A [kg/m]
V0 = 100 / 3.6

COAST = """\
model coast
mass car m = 1500 kg, c = 0 N*s/m
road_load air at car m = 1500 kg, cd = 0.3, area = 2.2 m^2
initial car x = 12 m, v = 100 km/h
"""


@pytest.fixture(params=BACKENDS)
def backend(request):
    return request.param


def test_coast_down_under_drag_alone(backend, write_model):
    """m v̇ = −k v²: v = v0/(1 + k v0 t/m), x = x0 + (m/k) ln(1 + k v0 t/m)."""
    model = ptmc.load(str(write_model(COAST)))
    run = model.simulate(120.0, backend=backend, dt_out=0.5, **TIGHT)
    t = run.time
    np.testing.assert_allclose(run["car.v"], V0 / (1 + K * V0 * t / M), rtol=1e-9)
    np.testing.assert_allclose(run["car.x"], 12 + M / K * np.log1p(K * V0 * t / M),
                               rtol=1e-9)
    np.testing.assert_allclose(run["air.tau"], -K * run["car.v"] ** 2, rtol=1e-12)
    e = run.energies
    assert e["kinetic"][0] == pytest.approx(M * V0**2 / 2, rel=1e-14)
    balance = e["kinetic"] + e["dissipated"] - e["kinetic"][0]
    assert np.max(np.abs(balance)) <= 1e-8 * e["kinetic"][0]


def test_coast_down_through_a_wheel_uses_the_effective_mass(backend, write_model):
    """The wheel's inertia adds J/r²: m_eff = m + J/r² in the same law."""
    text = """\
inertia axle J = 4 kg*m^2
mass car m = 1500 kg
wheel w axle -- car r = 0.31 m
road_load air at car m = 1500 kg, cd = 0.3, area = 2.2 m^2
initial axle w = 100 km/h / 0.31 m * 1 rad
"""
    model = ptmc.load(str(write_model(text)))
    run = model.simulate(60.0, backend=backend, dt_out=1.0, **TIGHT)
    m_eff = M + 4 / 0.31**2
    np.testing.assert_allclose(run["car.v"], V0 / (1 + K * V0 * run.time / m_eff), rtol=1e-9)


def test_force_source_and_all_road_load_terms_balance_energy(backend, write_model):
    text = """\
mass car m = 1200 kg, c = 3 N*s/m
force push at car = 2500 N * ramp(0 s, 2 s) - 0.5 N*s/m * car.v
road_load rl at car m = 1200 kg, f_r = 0.015, cd = 0.32, area = 2.1 m^2, grade = 3 deg
probe p = car.x
"""
    model = ptmc.load(str(write_model(text)))
    run = model.simulate(30.0, backend=backend, dt_out=0.1, **TIGHT)
    e = run.energies
    balance = e["kinetic"] + e["potential"] + e["dissipated"] - e["input"]
    assert np.max(np.abs(balance)) <= 1e-8 * np.max(np.abs(e["input"]))
    g = 9.80665
    np.testing.assert_allclose(e["potential"], 1200 * g * np.sin(np.radians(3)) * run["car.x"],
                               rtol=1e-12, atol=1e-9)
    assert run.units["push.tau"] == "N" and run["car.v"][-1] > 5.0


SEED003 = """\
model seed003_launch "1500 kg vehicle from rest: engine map, gearbox, final drive, road load"
param ratio = 2.8 * 4.1                "first gear times final drive"
map engine = [_,          0,        1;
              0 rpm,      0 N*m,    120 N*m;
              2000 rpm,   0 N*m,    170 N*m;
              4000 rpm,   -10 N*m,  190 N*m;
              6000 rpm,   -20 N*m,  150 N*m]
table throttle = [0 s, 0.8; 1 s, 0.8]
inertia crank  J = 0.2 kg*m^2
inertia gearin J = 0.02 kg*m^2
inertia axle   J = 2.4 kg*m^2
inertia hub    J = 1.6 kg*m^2
mass    car    m = 1500 kg
shaft   clutch crank -- gearin k = 900 N*m/rad, c = 4 N*m*s/rad
gear    box    gearin -- axle ratio = ratio
shaft   half   axle -- hub k = 12000 N*m/rad, c = 20 N*m*s/rad
wheel   tyres  hub -- car r = 0.31 m
torque  drive  at crank = engine(crank.w, throttle(t))
road_load rl at car m = 1500 kg, f_r = 0.012, cd = 0.3, area = 2.2 m^2
"""


def test_seed003_vehicle_launch_energy_balance_and_backends(write_model):
    """No exact figure in the seed: a self-consistent energy balance to 1e-8, a speed
    profile that rises monotonically (once the driveline wind-up settles), and the two
    backends agreeing."""
    model = ptmc.load(str(write_model(SEED003)))
    runs = {b: model.simulate(8.0, backend=b, dt_out=0.05, rtol=1e-10, atol=1e-11)
            for b in ["python"] + (["c"] if HAS_CC else [])}
    for run in runs.values():
        e = run.energies
        balance = e["kinetic"] + e["potential"] + e["dissipated"] - e["input"]
        assert np.max(np.abs(balance)) <= 1e-8 * e["input"][-1]
        v = run["car.v"] * 3.6
        assert 30 < v[-1] < 150  # km/h after 8 s in one gear
        assert np.all(np.diff(v[run.time > 1.0]) > 0)
    if "c" in runs:
        np.testing.assert_allclose(runs["python"]["car.v"], runs["c"]["car.v"], rtol=1e-7,
                                   atol=1e-9)


def test_cli_energies_and_errors(write_model):
    path = write_model(COAST)
    result = run_ptmc("simulate", str(path), "--t-end", "1", "--energies",
                      "--backend", "c" if HAS_CC else "python")
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines()[0].startswith("time,car.x,car.v,air.tau")
    bad = write_model(COAST.replace("area = 2.2 m^2", "area = 2.2 m"), "bad.ptm")
    with pytest.raises(ModelError, match=r"'area' of road_load 'air' must be an area"):
        ptmc.load(str(bad))
    result = run_ptmc("check", str(bad))
    assert result.returncode == 1 and "bad.ptm:3:" in result.stderr
    at = write_model(COAST.replace("road_load air at car", "road_load air car -- ground"),
                     "at.ptm")
    with pytest.raises(ModelError, match="a road_load is declared 'road_load NAME at NODE"):
        ptmc.load(str(at))
