"""Campbell diagrams (``ptmc campbell``, ``Model.campbell``): critical speeds against
f_n·60/order, per state; steady-state order response (``ptmc order-response``,
``Model.order_response``) against the closed-form single-DOF response, the superposition of
orders against a simulated steady state, peaks, outputs and errors."""

from __future__ import annotations

import csv
import importlib.util
import json
import math
import shutil

import numpy as np
import pytest

import ptmc
from ptmc.runtime.cbackend import compiler_command

from support import STDLIB, run_ptmc

TWO_PI = 2 * math.pi
HAVE_MPL = importlib.util.find_spec("matplotlib") is not None
BACKEND = "c" if shutil.which(compiler_command()[0]) else "python"
THREE_DOF = STDLIB / "seed000_manual_3dof.ptm"

J, K, C = 0.1, 4000.0, 4.0        # ζ = 0.1, f_n = 31.83 Hz
SDOF = f"""\
inertia a J = {J} kg*m^2
shaft s ground -- a k = {K} N*m/rad, c = {C} N*m*s/rad
"""

# two states: the coupling locked (one 2-DOF chain) or open (b alone on its spring)
STATES = """\
inertia a J = 0.2 kg*m^2
inertia b J = 0.5 kg*m^2
inertia c J = 0.1 kg*m^2
spring s1 ground -- a k = 3000 N*m/rad
spring s2 b -- c k = 900 N*m/rad
spring s3 ground -- b k = 2000 N*m/rad
coupling clutch a -- b
state closed: lock clutch
state released: open clutch
"""


def _closed_form_sdof(omega):
    return 1 / (K - omega**2 * J + 1j * omega * C)   # θ per N·m


def test_critical_speeds_are_60_f_over_the_order():
    model = ptmc.load(str(THREE_DOF))
    orders, lo, hi = [0.5, 1, 2, 6], 300.0, 6000.0
    diagram = model.campbell(orders, [lo, hi], "engine")
    expected = sorted((60 * m.frequency_hz / k, m.index, k) for m in model.modes()
                      for k in orders if m.frequency_hz and lo <= 60 * m.frequency_hz / k <= hi)
    assert len(diagram.crossings) == len(expected) == 8
    for c, (n, index, k) in zip(diagram.crossings, expected, strict=True):
        assert c.speed_rpm == pytest.approx(n, rel=1e-14)
        assert (c.mode, c.order) == (index, k)
        assert c.frequency_hz * 60 / c.order == pytest.approx(c.speed_rpm, rel=1e-14)


def test_every_state_has_its_own_lines(write_model):
    model = ptmc.load(str(write_model(STATES)))
    diagram = model.campbell([1, 2], [100, 5000], "a")
    assert list(diagram.frequencies) == ["closed", "released"]
    for state in ("closed", "released"):
        got = [f for _, f in diagram.frequencies[state]]
        want = [m.frequency_hz for m in model.modes(state) if m.frequency_hz]
        assert got == want
        for c in (c for c in diagram.crossings if c.state == state):
            assert c.speed_rpm == pytest.approx(60 * got[c.mode - 1] / c.order, rel=1e-14)
    only = model.campbell([1], [100, 5000], "a", ["released"])
    assert list(only.frequencies) == ["released"]


def test_campbell_cli(tmp_path):
    table, png = tmp_path / "crossings.csv", tmp_path / "campbell.png"
    result = run_ptmc("campbell", THREE_DOF, "--orders", "0.5,1,2", "--speed", "600:6000",
                      "rpm", "--of", "engine", "-o", table,
                      *(["--plot", png] if HAVE_MPL else []))
    assert result.returncode == 0, result.stderr
    assert "critical speeds" in result.stdout and "1629.34" in result.stdout
    rows = list(csv.DictReader(table.open()))
    assert len(rows) == 6 and rows[0]["state"] == "default"
    assert float(rows[0]["speed_rpm"]) == pytest.approx(814.672, rel=1e-5)
    if HAVE_MPL:
        assert png.read_bytes()[:4] == b"\x89PNG"
    doc = json.loads(run_ptmc("campbell", THREE_DOF, "--orders", "1", "--speed",
                              "10:100", "rad/s", "--of", "engine", "--json").stdout)
    assert doc["speed_rpm"] == pytest.approx([10 * 60 / TWO_PI, 100 * 60 / TWO_PI])
    assert {"states", "crossings", "orders", "reference"} <= set(doc)


@pytest.mark.parametrize("args, words", [
    (["--orders", "1", "--speed", "600:6000", "--of", "crank"], "no node 'crank'"),
    (["--orders", "0,1", "--speed", "600:6000", "--of", "engine"], "must be positive"),
    (["--orders", "x", "--speed", "600:6000", "--of", "engine"], "expected numbers"),
    (["--orders", "1", "--speed", "6000:600", "--of", "engine"], "STOP must not be below"),
    (["--orders", "1", "--speed", "600", "--of", "engine"], "START:STOP"),
    (["--orders", "1", "--speed", "600:6000", "--of", "engine", "--state", "x"],
     "no state 'x'"),
])
def test_campbell_errors(args, words):
    result = run_ptmc("campbell", THREE_DOF, *args)
    assert result.returncode == 2, result.stderr
    assert words in result.stderr and "Traceback" not in result.stderr


def test_order_response_of_a_single_dof_is_the_closed_form(write_model):
    model = ptmc.load(str(write_model(SDOF)))
    speeds = np.arange(200.0, 2400.0, 1.0)
    result = model.order_response([("a", 2, 30.0, 0.0)], speeds, "a")
    omega = TWO_PI * 2 * speeds / 60
    theta = 30.0 * _closed_form_sdof(omega)
    np.testing.assert_allclose(result.sum("a.w"), np.abs(1j * omega * theta), rtol=1e-12)
    np.testing.assert_allclose(result.sum("s.tau"), np.abs((K + 1j * omega * C) * theta),
                               rtol=1e-12)
    np.testing.assert_allclose(result.peak("a.w"), result.sum("a.w"), rtol=1e-4)  # one order
    # the speed amplitude peaks where 2·n/60 = f_n exactly (viscous damping)
    (n_peak, _), = result.peaks("a.w", 1)
    assert abs(n_peak - 60 * math.sqrt(K / J) / TWO_PI / 2) <= 0.5
    # the shaft's torque on a is s.tau; a source's own torque is its excitation
    assert set(result.amplitudes) == {"s.tau", "a.w"}


def test_two_orders_superpose_as_a_simulation_shows(write_model):
    """Orders 2 and 3 of a node turning at 600 rpm, in phase as given; the simulated steady
    state's amplitude is the 'peak' value, each order's the closed form."""
    n, amplitudes, phases = 600.0, (30.0, 12.0), (0.0, 40.0)
    text = SDOF + ("torque drive at a = 30 N*m * sine(20 Hz) + 12 N*m * sine(30 Hz, "
                   "40 deg)\n")
    model = ptmc.load(str(write_model(text)))
    result = model.order_response([("drive", 2, 30.0, 0.0), ("a", 3, 12.0, 40.0)], [n], "a")
    for k, (order, a, p) in enumerate(zip((2, 3), amplitudes, phases, strict=True)):
        omega = TWO_PI * order * n / 60
        expected = a * np.exp(1j * math.radians(p)) * 1j * omega * _closed_form_sdof(omega)
        assert result.amplitudes["a.w"][k, 0] == pytest.approx(expected, rel=1e-12)
    results = model.simulate(3.0, dt_out=1e-4, rtol=1e-11, atol=1e-13, backend=BACKEND)
    pick = results.time >= 2.0    # transients (ζ = 0.1 at 32 Hz) are down by 1e-17
    w = results.speed("a")[pick]
    assert np.max(np.abs(w)) == pytest.approx(result.peak("a.w")[0], rel=1e-4)
    assert result.peak("a.w")[0] < result.sum("a.w")[0]
    # the source's own torque output is its excitation (order 2 only: the node takes 3)
    assert result.sum("drive.tau")[0] == pytest.approx(30.0, rel=1e-14)


def test_order_response_cli(write_model, tmp_path):
    path = write_model(SDOF)
    table = tmp_path / "harmonics.csv"
    table.write_text("at,order,amplitude,phase_deg\na,2,30,0\na,4,5,90\n")
    out, png = tmp_path / "resp.csv", tmp_path / "resp.png"
    result = run_ptmc("order-response", path, "--of", "a", "--speed", "300:3000:5",
                      "--harmonics", table, "-o", out, *(["--plot", png] if HAVE_MPL else []))
    assert result.returncode == 0, result.stderr
    assert "s.tau" in result.stdout and "a.w" in result.stdout
    rows = list(csv.DictReader(out.open()))
    assert list(rows[0]) == ["speed_rpm", "s.tau", "a.w"] and len(rows) == 541
    doc = json.loads(run_ptmc("order-response", path, "--of", "a", "--speed", "955",
                              "--excite", "a:2:30", "--json", "--output", "a.phi").stdout)
    omega = TWO_PI * 2 * 955 / 60
    assert doc["responses"]["a.phi"]["sum"][0] == pytest.approx(
        30 * abs(_closed_form_sdof(omega)), rel=1e-12)
    assert doc["responses"]["a.phi"]["unit"] == "rad"
    if HAVE_MPL:
        assert png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("args, words", [
    (["--of", "a", "--speed", "300:3000"], "give the excitation"),
    (["--of", "a", "--speed", "300:3000", "--excite", "a:2"], "expected AT:ORDER"),
    (["--of", "a", "--speed", "300:3000", "--excite", "a:x:3"], "are numbers"),
    (["--of", "a", "--speed", "300:3000", "--excite", "z:2:3"], "not a node or a torque"),
    (["--of", "a", "--speed", "300:3000", "--excite", "a:-1:3"], "must be positive"),
    (["--of", "q", "--speed", "300:3000", "--excite", "a:1:3"], "no node 'q'"),
    (["--of", "a", "--speed", "300:3000", "--excite", "a:1:3", "--output", "s.w"],
     "no output 's.w'"),
    (["--of", "a", "--speed", "300:3000", "--harmonics", "missing.csv"], "cannot read"),
])
def test_order_response_errors(write_model, args, words):
    result = run_ptmc("order-response", write_model(SDOF), *args)
    assert result.returncode == 2, result.stderr
    assert words in result.stderr and "Traceback" not in result.stderr


def test_a_harmonic_table_over_speed(write_model, tmp_path):
    """Amplitude and phase per order as tables of the reference speed: linear between the
    rows, held beyond them."""
    path = write_model(SDOF)
    table = tmp_path / "engine.csv"
    table.write_text("# engine harmonics\nspeed_rpm,at,order,amplitude,phase_deg\n"
                     "500,a,2,10,0\n2000,a,2,40,90\n1000,a,3,5,0\n")
    speeds = np.array([300.0, 500.0, 800.0, 1250.0, 2000.0, 2500.0])
    result = run_ptmc("order-response", path, "--of", "a", "--speed", "300,500,800,1250,"
                      "2000,2500", "--harmonics", table, "--json", "--output", "a.phi")
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    got2 = doc["responses"]["a.phi"]["orders"]["2"]
    got3 = doc["responses"]["a.phi"]["orders"]["3"]
    amplitude = np.interp(speeds, [500, 2000], [10, 40])
    np.testing.assert_allclose(got2, amplitude * np.abs(_closed_form_sdof(
        TWO_PI * 2 * speeds / 60)), rtol=1e-12)
    np.testing.assert_allclose(got3, 5 * np.abs(_closed_form_sdof(TWO_PI * 3 * speeds / 60)),
                               rtol=1e-12)
    model = ptmc.load(str(path))
    from ptmc.cli_orders import read_harmonics
    (two, three) = sorted(read_harmonics(str(table)), key=lambda e: e.order)
    assert two.speed_rpm == (500.0, 2000.0) and three.speed_rpm == (1000.0,)
    phase = model.order_response([two], [1250.0], "a", outputs=["a.phi"]).amplitudes["a.phi"][0, 0]
    closed = 25 * np.exp(1j * math.radians(45)) * _closed_form_sdof(TWO_PI * 2 * 1250 / 60)
    assert phase == pytest.approx(closed, rel=1e-12)


@pytest.mark.parametrize("text, words", [
    ("at,order\na,2\n", "the header must name"),
    ("at,order,amplitude,phase\na,2,3,0\n", "the header must name"),
    ("at,order,amplitude\na,2\n", ":2: 2 values, the header has 3"),
    ("at,order,amplitude\na,two,3\n", ":2: order, amplitude"),
    ("at,order,amplitude\na,2,nan\n", ":2: a value is missing"),
    ("at,order,amplitude,speed_rpm\na,2,3,100\na,2,4,100\n", "a speed is given twice"),
    ("at,order,amplitude\n", "no excitation rows"),
])
def test_harmonic_table_errors(write_model, tmp_path, text, words):
    table = tmp_path / "h.csv"
    table.write_text(text)
    result = run_ptmc("order-response", write_model(SDOF), "--of", "a", "--speed", "300:900",
                      "--harmonics", table)
    assert result.returncode == 2, result.stderr
    assert words in result.stderr and "Traceback" not in result.stderr
