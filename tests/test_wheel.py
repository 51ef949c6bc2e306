"""Translational nodes (``mass``) and the rolling ``wheel`` (x = r·θ, rigid): a constant-torque
launch against its closed form in both backends, the vehicle's m·r² in the reduced matrices
and modes, results NAME.x/NAME.v, the wheel's force and torque, energy balance, CLI, and the
located errors of a mass joined to a rotational element."""

from __future__ import annotations

import csv
import io
import shutil
import subprocess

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

G = 9.80665
J, M, R, T, FR, GRADE = 1.2, 1500.0, 0.3, 600.0, 0.012, np.radians(2.0)

LAUNCH = """\
model launch
inertia axle J = 1.2 kg*m^2
mass car m = 1500 kg              "the vehicle"
wheel w axle -- car r = 300 mm
torque drive at axle = 600 N*m
road_load rl at car m = 1500 kg, f_r = 0.012, grade = 2 deg
probe kmh = car.v / (1 km/h)
initial axle w = 10 rad/s         "v0 = 3 m/s: above the rolling resistance's v_eps"
"""

ACCEL = (T / R - FR * M * G - M * G * np.sin(GRADE)) / (M + J / R**2)
V0 = 3.0


@pytest.fixture(params=BACKENDS)
def launch(request, write_model):
    model = ptmc.load(str(write_model(LAUNCH)))
    return model.simulate(10.0, backend=request.param, dt_out=0.05, **TIGHT)


def test_constant_torque_launch_follows_its_closed_form(launch):
    """(m + J/r²)·a = T/r − f_r·m·g − m·g·sin α: v = v0 + a·t, x = v0·t + a·t²/2, ω = v/r."""
    t = launch.time
    assert np.max(np.abs(launch["car.v"] - V0 - ACCEL * t)) <= 1e-9 * ACCEL * t[-1]
    assert np.max(np.abs(launch["car.x"] - V0 * t - ACCEL * t**2 / 2)) <= \
        1e-9 * ACCEL * t[-1] ** 2
    np.testing.assert_allclose(launch["axle.w"], launch["car.v"] / R, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(launch["kmh"], launch["car.v"] * 3.6, rtol=1e-12)
    assert launch.units["car.x"] == "m" and launch.units["car.v"] == "m/s"
    assert launch.angle("car") is launch["car.x"] and launch.speed("car") is launch["car.v"]


def test_wheel_force_and_torque(launch):
    """The wheel pushes the car with F = m·a + road load and takes r·F from the axle."""
    resistance = FR * M * G + M * G * np.sin(GRADE)
    force = launch["w.force"][1:]
    np.testing.assert_allclose(force, M * ACCEL + resistance, rtol=1e-9)
    np.testing.assert_allclose(launch["w.tau"][1:], R * force, rtol=1e-12)
    assert launch.units["w.force"] == "N" and launch.units["rl.tau"] == "N"
    np.testing.assert_allclose(launch["rl.tau"][1:], -resistance, rtol=1e-12)


def test_energy_balance(launch):
    e = launch.energies
    balance = e["kinetic"] - e["kinetic"][0] + e["potential"] + e["dissipated"] - e["input"]
    assert np.max(np.abs(balance)) <= 1e-8 * e["input"][-1]
    ke = 0.5 * (M + J / R**2) * launch["car.v"] ** 2
    np.testing.assert_allclose(e["kinetic"], ke, rtol=1e-9, atol=1e-6)
    assert balance.shape == ke.shape and e["input"][0] == 0


def test_matrices_and_modes_hold_the_vehicle_as_m_r2(write_model):
    """A half shaft k between a hub J_h and the axle: the car is eliminated (x = r·θ) and
    the axle carries J + m·r², so f = √(k (1/J_h + 1/(J + m r²)))/2π."""
    text = LAUNCH.replace("torque drive at axle", "torque drive at hub") + (
        "inertia hub J = 0.05 kg*m^2\n"
        "shaft half hub -- axle k = 8000 N*m/rad\n")
    model = ptmc.load(str(write_model(text)))
    m = model.matrices()
    assert set(m.eliminated) == {"car"} and m.coordinates == ("axle", "hub")
    assert float(m.M[0, 0]) == pytest.approx(J + M * R**2, rel=1e-14)
    f = [m.frequency_hz for m in model.modes() if m.frequency_hz and m.frequency_hz > 1e-6]
    expected = np.sqrt(8000 * (1 / 0.05 + 1 / (J + M * R**2))) / (2 * np.pi)
    assert f[0] == pytest.approx(expected, rel=1e-9)


def test_keep_the_mass_gives_its_translational_coordinate(write_model):
    model = ptmc.load(str(write_model(LAUNCH + "keep car\n")))
    m = model.matrices()
    assert m.coordinates == ("car",)
    assert float(m.M[0, 0]) == pytest.approx(M + J / R**2, rel=1e-14)


def test_cli_writes_x_and_v(write_model):
    path = write_model(LAUNCH)
    for backend in ["python"] + (["c"] if HAS_CC else []):
        result = run_ptmc("simulate", str(path), "--t-end", "2", "--dt-out", "1",
                          "--backend", backend)
        assert result.returncode == 0, result.stderr
        rows = list(csv.DictReader(io.StringIO(result.stdout)))
        assert float(rows[-1]["car.v"]) == pytest.approx(V0 + ACCEL * 2, rel=1e-7)
        assert "car.phi" not in rows[-1]
    result = run_ptmc("matrices", str(path))
    assert result.returncode == 0 and "eliminated: car = 3*axle/10" in result.stdout


@pytest.mark.parametrize("line, message", [
    ("wheel w2 car -- axle r = 0.3 m", "wheel 'w2' needs an inertia (a rotational node) "
                                       "here; 'car' is a mass"),
    ("spring s axle -- car k = 1 N*m/rad", "spring 's' needs an inertia (a rotational node) "
                                           "here; 'car' is a mass"),
    ("torque t2 at car = 1 N*m", "torque source 't2' needs an inertia (a rotational node)"),
    ("force f at axle = 1 N", "force source 'f' needs a mass here; 'axle' is an inertia"),
    ("probe p = car.w", "a mass has 'x' (position) and 'v' (speed), not 'w'"),
    ("initial car phi = 1 rad", "initial 'car' has no attribute 'phi' (attributes: x, v)"),
    ("force f at car = 1 N*m", "force source 'f' must be a force (N)"),
    ("mass m2 m = -1 kg", "mass 'm2': the mass 'm' must not be negative"),
])
def test_misuse_is_located(line, message, write_model):
    path = write_model(LAUNCH + line + "\n")
    with pytest.raises(ModelError) as err:
        ptmc.load(str(path))
    assert message in str(err.value)
    assert "model.ptm:9:" in str(err.value)


def test_standalone_c_program_labels_masses(write_model, tmp_path):
    if not HAS_CC:
        pytest.skip("no C compiler")
    out = tmp_path / "emit"
    result = run_ptmc("emit", str(write_model(LAUNCH)), "--target", "c", "-o", str(out))
    assert result.returncode == 0, result.stderr
    sources = sorted(str(p) for p in out.glob("*.c"))
    subprocess.run([compiler_command()[0], "-std=c99", "-O1", "-o", str(out / "prog"),
                    *sources, "-lm"], check=True, capture_output=True, timeout=300)
    run = subprocess.run([str(out / "prog"), "--t-end", "0.1", "--dt-out", "0.1"],
                         capture_output=True, text=True, timeout=60, check=True)
    assert run.stdout.splitlines()[0].startswith("time,axle.phi,axle.w,car.x,car.v,")
