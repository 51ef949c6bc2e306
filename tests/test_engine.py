"""The crank-slider ``engine`` (seed 002 eqs. 1–5, kinematics first order in λ = r/l): the
reciprocating inertia torque against its closed form (zero mean, second-order amplitude
2·m_rec·r²·ω² for four cylinders), the mean gas torque against the indicated work of the
p–V loop, the firing frequency in a spectrum, energy balance, both backends, CLI and the
located errors of its declaration."""

from __future__ import annotations

import csv
import io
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

R, L, BORE, M_REC = 0.04, 0.14, 0.08, 0.5
LAM = R / L
RPM = 800.0
OMEGA = RPM * np.pi / 30
CYCLE = 4 * np.pi / OMEGA  # one four-stroke cycle [s]

# a pressure curve over one cycle [deg, bar]: a peak just after firing TDC, periodic
ANGLES = np.arange(0.0, 721.0, 5.0)
DISTANCE = np.minimum(np.abs(ANGLES - 10.0), 720.0 - np.abs(ANGLES - 10.0))
BAR = 0.2 + 45.0 * np.exp(-(DISTANCE / 35.0) ** 2)
BAR[-1] = BAR[0]
PRESSURE_TABLE = "table pg = [" + "; ".join(f"{a:g} deg, {p:.12g} bar"
                                            for a, p in zip(ANGLES, BAR, strict=True)) + "]"


def model_text(pressure: str = "pg", m_rec: float = M_REC, extra: str = "") -> str:
    return f"""\
model engine_test
{PRESSURE_TABLE}
inertia crank J = 0.15 kg*m^2
engine e at crank cylinders = 4, firing = [0, 180, 540, 360] deg, r = {R * 1000:g} mm, \\
    l = {L * 1000:g} mm, bore = {BORE * 1000:g} mm, m_rec = {m_rec:g} kg, pressure = {pressure}
{extra}
"""


def prescribed(pressure: str = "pg", m_rec: float = M_REC) -> str:
    return model_text(pressure, m_rec, f"speed drive at crank = {RPM:g} rpm")


def inertia_torque(theta: np.ndarray) -> np.ndarray:
    """Σ_j −m r² ω² (cos α + λ cos 2α)(sin α + λ/2 sin 2α) for the four cylinders:
    orders 1 and 3 cancel, leaving −2 m r² ω² sin 2θ − λ² m r² ω² sin 4θ."""
    mrw = M_REC * R**2 * OMEGA**2
    return -2 * mrw * np.sin(2 * theta) - LAM**2 * mrw * np.sin(4 * theta)


@pytest.fixture(params=BACKENDS)
def backend(request):
    return request.param


def test_zero_gas_pressure_gives_the_closed_form_inertia_torque(backend, write_model):
    model = ptmc.load(str(write_model(prescribed("0 Pa"))))
    run = model.simulate(CYCLE, backend=backend, dt_out=CYCLE / 2000, **TIGHT)
    exact = inertia_torque(run["crank.phi"])
    amplitude = 2 * M_REC * R**2 * OMEGA**2
    assert np.max(np.abs(run["e.tau"] - exact)) <= 1e-9 * amplitude
    # over a whole cycle (periodic: the trapezoid rule is exact to rounding) the mean is 0
    mean = np.trapezoid(run["e.tau"], run.time) / CYCLE
    assert abs(mean) <= 1e-9 * amplitude
    # each cylinder's torque is the single-cylinder formula at its own angle
    for j, phase in enumerate((0, 180, 540, 360), 1):
        alpha = run["crank.phi"] - np.radians(phase)
        single = (-M_REC * R * OMEGA**2 * (np.cos(alpha) + LAM * np.cos(2 * alpha))
                  * R * (np.sin(alpha) + LAM / 2 * np.sin(2 * alpha)))
        np.testing.assert_allclose(run[f"e.tau{j}"], single, rtol=0, atol=1e-9 * amplitude)
        assert run.units[f"e.tau{j}"] == "N*m"


def test_second_order_amplitude_in_the_spectrum(write_model):
    model = ptmc.load(str(write_model(prescribed("0 Pa"))))
    run = model.simulate(20 * CYCLE, backend="python", dt_out=CYCLE / 400, **TIGHT)
    spectrum = run.spectrum("e.tau", window="rect")
    second = 2 * RPM / 60  # Hz
    peak = max(spectrum.peaks, key=lambda p: p.amplitude)
    assert peak.x == pytest.approx(second, rel=1e-9)
    assert peak.amplitude == pytest.approx(2 * M_REC * R**2 * OMEGA**2, rel=1e-6)
    fourth = min(spectrum.peaks, key=lambda p: abs(p.x - 2 * second))
    assert fourth.amplitude == pytest.approx(LAM**2 * M_REC * R**2 * OMEGA**2, rel=1e-6)


def test_mean_gas_torque_is_the_indicated_work_over_4pi(backend, write_model):
    model = ptmc.load(str(write_model(prescribed(m_rec=0.0))))
    run = model.simulate(CYCLE, backend=backend, dt_out=CYCLE / 28800, **TIGHT)
    mean = np.trapezoid(run["e.tau"], run.time) / CYCLE
    # the p–V loop of one cylinder: W = ∮ p dV, V = A·s(α), s the piston travel
    alpha = np.linspace(0.0, 4 * np.pi, 1_440_001)
    p = np.interp(np.degrees(alpha), ANGLES, BAR * 1e5)
    volume = np.pi * BORE**2 / 4 * R * (1 + LAM / 4 - np.cos(alpha) - LAM / 4 * np.cos(2 * alpha))
    work = np.sum((p[1:] + p[:-1]) / 2 * np.diff(volume))
    assert work > 100.0  # J per cycle: a working engine
    assert mean == pytest.approx(4 * work / (4 * np.pi), rel=1e-6)


def test_firing_frequency_at_800_rpm(write_model):
    """Four cylinders, four strokes: two firings per revolution, 26.67 Hz at 800 rpm."""
    model = ptmc.load(str(write_model(prescribed())))
    run = model.simulate(1.5, backend="python", dt_out=1e-4)
    peak = max(run.spectrum("e.tau").peaks, key=lambda p: p.amplitude)
    assert peak.x == pytest.approx(26.67, abs=0.01)


def test_running_engine_energy_balance_and_backends(write_model):
    text = model_text(extra="damper load crank -- ground c = 0.3 N*m*s/rad\n"
                            "initial crank w = 800 rpm")
    text = text.replace("pressure = pg", "pressure = pg, friction = 4 N*m, c = 0.01 N*m*s/rad")
    model = ptmc.load(str(write_model(text)))
    runs = {b: model.simulate(0.5, backend=b, dt_out=1e-3, **TIGHT)
            for b in (["python", "c"] if HAS_CC else ["python"])}
    for run in runs.values():
        e = run.energies
        balance = e["kinetic"] - e["kinetic"][0] + e["dissipated"] - e["input"]
        assert np.max(np.abs(balance)) <= 1e-8 * np.max(np.abs(e["input"]))
        assert run["crank.w"][-1] > 0  # it keeps running on its own
        np.testing.assert_allclose(
            run["e.tau"], sum(run[f"e.tau{j}"] for j in range(1, 5)) - 4
            - 0.01 * run["crank.w"], rtol=0, atol=1e-9)
    if "c" in runs:  # the table's kinks (every 5°) limit the accuracy to ~1e-6 rad
        py, c = runs["python"], runs["c"]
        np.testing.assert_allclose(py["crank.phi"], c["crank.phi"], rtol=0, atol=1e-5)
        np.testing.assert_allclose(py["e.tau"], c["e.tau"], rtol=0,
                                   atol=1e-5 * np.max(np.abs(py["e.tau"])))


def test_cli_and_modes(write_model):
    path = write_model(prescribed())
    result = run_ptmc("simulate", str(path), "--t-end", "0.05", "--dt-out", "0.01",
                      "--backend", "c" if HAS_CC else "python")
    assert result.returncode == 0, result.stderr
    header = next(csv.reader(io.StringIO(result.stdout)))
    assert {"e.tau", "e.tau1", "e.tau4"} <= set(header)
    free = write_model(model_text(extra="shaft s crank -- ground k = 1e4 N*m/rad"), "free.ptm")
    modes = run_ptmc("modes", str(free))
    assert modes.returncode == 0, modes.stderr


@pytest.mark.parametrize("change, message", [
    ("firing = [0, 180, 540, 360] deg", "engine 'e': 'firing' lists 3 angles for 4 cylinders"),
    ("cylinders = 4", "engine 'e': the number of cylinders must be a whole number"),
    ("l = 140 mm", "engine 'e': the connecting rod must be longer than the crank radius"),
    ("m_rec = 0.5 kg", "'m_rec' of engine 'e' takes one value, not a list"),
    ("firing = [0, 180, 540, 360] deg", "'firing' of engine 'e' must be an angle"),
])
def test_declaration_errors_are_located(change, message, write_model):
    replacement = {"engine 'e': 'firing' lists 3": "firing = [0, 180, 540] deg",
                   "engine 'e': the number": "cylinders = 3.5",
                   "engine 'e': the connecting": "l = 30 mm",
                   "'m_rec' of": "m_rec = [0.5, 0.5] kg",
                   "'firing' of": "firing = [0, 180, 540, 360] s"}
    new = next(v for k, v in replacement.items() if message.startswith(k))
    text = prescribed().replace(change, new)
    with pytest.raises(ModelError) as err:
        ptmc.load(str(write_model(text)))
    assert message in str(err.value)
    assert "model.ptm:4:" in str(err.value) or "model.ptm:5:" in str(err.value)


def test_engine_takes_the_at_form(write_model):
    text = prescribed().replace("engine e at crank", "engine e crank -- ground")
    result = run_ptmc("check", str(write_model(text)))
    assert result.returncode == 1
    assert "model.ptm:4:1: error: an engine is declared 'engine NAME at NODE …'" \
        in result.stderr
    text = prescribed().replace("engine e at crank", "engine e at ground")
    with pytest.raises(ModelError, match="acts at a node, not at ground"):
        ptmc.load(str(write_model(text)))
