"""Frequency response (``ptmc frf``, ``Model.frf``): a 2-DOF closed form for torque inputs
and for base excitation by a prescribed angle or speed, agreement with a simulated steady
state to ≤ 1e-6 in amplitude, the state-space realisation, the CLI's outputs and errors."""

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

from support import run_ptmc

TWO_PI = 2 * math.pi
HAVE_CC = shutil.which(compiler_command()[0]) is not None
HAVE_MPL = importlib.util.find_spec("matplotlib") is not None
BACKEND = "c" if HAVE_CC else "python"

J1, J2, K1, K2, C1, C2, JB = 0.5, 0.2, 2000.0, 800.0, 30.0, 15.0, 0.1

# ground/base -- s1 -- a -- s2 -- b; a torque at a, or the base shaken (angle or speed)
TWO_DOF = f"""\
inertia a J = {J1} kg*m^2
inertia b J = {J2} kg*m^2
shaft s1 ground -- a k = {K1} N*m/rad, c = {C1} N*m*s/rad
shaft s2 a -- b k = {K2} N*m/rad, c = {C2} N*m*s/rad
torque drive at a = 10 N*m * sine(9 Hz)
"""

BASE = f"""\
inertia base J = {JB} kg*m^2
inertia a J = {J1} kg*m^2
inertia b J = {J2} kg*m^2
shaft s1 base -- a k = {K1} N*m/rad, c = {C1} N*m*s/rad
shaft s2 a -- b k = {K2} N*m/rad, c = {C2} N*m*s/rad
"""


def _closed_form(f: np.ndarray, rhs) -> np.ndarray:
    """(θa, θb) of Z(jω) X = rhs(ω) for the 2-DOF chain."""
    out = []
    for w in TWO_PI * np.asarray(f):
        s1, s2 = K1 + 1j * w * C1, K2 + 1j * w * C2
        Z = np.array([[s1 + s2 - w * w * J1, -s2], [-s2, s2 - w * w * J2]])
        out.append(np.linalg.solve(Z, rhs(w)))
    return np.array(out)


F = np.array([1.0, 5.0, 7.3, 9.0, 13.4, 40.0, 200.0])


def test_torque_input_matches_the_two_dof_closed_form(write_model):
    model = ptmc.load(str(write_model(TWO_DOF)))
    X = _closed_form(F, lambda w: np.array([1.0, 0.0]))
    w = TWO_PI * F
    expected = {
        "a.phi": X[:, 0], "b.phi": X[:, 1], "a.w": 1j * w * X[:, 0], "b.w": 1j * w * X[:, 1],
        "s1.tau": -(K1 + 1j * w * C1) * X[:, 0],          # torque on its b end, a
        "s2.tau": (K2 + 1j * w * C2) * (X[:, 0] - X[:, 1]),
        "drive.tau": np.ones_like(w),
    }
    for output, h in expected.items():
        result = model.frf("drive", output, F)
        np.testing.assert_allclose(result.response, h, rtol=1e-12, atol=0)
        np.testing.assert_allclose(result.magnitude, np.abs(h), rtol=1e-12)
        np.testing.assert_allclose(result.phase_deg, np.degrees(np.angle(h)), atol=1e-9)
    assert model.frf("drive", "b.w", F).unit == "(rad/s)/(N*m)"
    assert model.frf("drive", "b.phi", F).unit == "rad/(N*m)"


@pytest.mark.parametrize("kind", ["angle", "speed"])
def test_base_excitation_matches_the_closed_form(write_model, kind):
    source = f"{kind} shake at base = 0.01 {'rad' if kind == 'angle' else 'rad/s'} * sine(9 Hz)"
    model = ptmc.load(str(write_model(BASE + source + "\n")))
    w = TWO_PI * F
    theta = np.ones_like(w) if kind == "angle" else 1 / (1j * w)   # base angle per input
    X = _closed_form(F, lambda wk: np.array([K1 + 1j * wk * C1, 0.0])) * theta[:, None]
    for output, h in {"a.phi": X[:, 0], "b.phi": X[:, 1], "b.w": 1j * w * X[:, 1],
                      "base.w": 1j * w * theta,
                      # the reaction torque on the base: it accelerates JB and drives s1
                      "shake.tau": -w * w * JB * theta + (K1 + 1j * w * C1) * (theta - X[:, 0]),
                      "s1.tau": (K1 + 1j * w * C1) * (theta - X[:, 0])}.items():
        np.testing.assert_allclose(model.frf("shake", output, F).response, h, rtol=1e-11)
    assert model.frf("shake", "b.phi", F).unit == ("rad/rad" if kind == "angle"
                                                   else "rad/(rad/s)")


def _steady_amplitude(time, y, f, t0):
    """Least-squares sine, cosine and mean over t ≥ t0: the complex amplitude Y of
    y = Im(Y e^{jωt}) + mean."""
    pick = time >= t0
    w = TWO_PI * f
    basis = np.column_stack([np.sin(w * time[pick]), np.cos(w * time[pick]),
                             np.ones(np.count_nonzero(pick))])
    (s, c, _), *_ = np.linalg.lstsq(basis, y[pick], rcond=None)
    return s + 1j * c


@pytest.mark.parametrize("case", ["torque", "angle", "speed"])
def test_simulated_steady_state_agrees_to_1e_6(write_model, case):
    """A sine input from rest; the transients (ζ ≥ 0.2) have decayed by 1e-9 after 3 s."""
    f = 9.0
    if case == "torque":
        text, source, amplitude = TWO_DOF, "drive", 10.0
    else:
        amplitude, unit = 0.01, "rad" if case == "angle" else "rad/s"
        text = BASE + f"{case} shake at base = {amplitude} {unit} * sine({f} Hz)\n"
        source = "shake"
    model = ptmc.load(str(write_model(text)))
    results = model.simulate(4.0, dt_out=1e-3, rtol=1e-11, atol=1e-13, backend=BACKEND)
    for output in ("b.phi", "a.w", "s2.tau", f"{source}.tau"):
        got = _steady_amplitude(results.time, results[output], f, 3.0)
        H = model.frf(source, output, [f]).response[0]
        assert abs(got) == pytest.approx(amplitude * abs(H), rel=1e-6), output
        assert abs(got - amplitude * H) <= 1e-6 * abs(amplitude * H), output  # and phase


GEARED = """\
inertia d
inertia a J = 0.3 kg*m^2
inertia b J = 0.2 kg*m^2
inertia c J = 0.1 kg*m^2
gear g d -- a ratio = 2, Ja = 0.05 kg*m^2
shaft s1 a -- b k = 3000 N*m/rad, c = 25 N*m*s/rad
shaft s2 b -- c k = 1000 N*m/rad, c = 10 N*m*s/rad
speed drive at d = 0.5 rad/s * sine(11 Hz)
"""


def test_base_excitation_through_a_gear_agrees_with_a_simulation(write_model):
    """The prescribed speed reaches the chain through a gear (its massless node and the
    gear's node both eliminated); the gear's and the source's reaction torques come from
    the constraint forces."""
    model = ptmc.load(str(write_model(GEARED)))
    assert model.reduced().coordinates == ("b", "c")
    results = model.simulate(4.0, dt_out=2e-4, rtol=1e-11, atol=1e-13, backend=BACKEND)
    for output in ("a.w", "c.phi", "s1.tau", "g.tau", "drive.tau", "d.w"):
        got = _steady_amplitude(results.time, results[output], 11.0, 3.0)
        expected = 0.5 * model.frf("drive", output, [11.0]).response[0]
        assert abs(got - expected) <= 1e-6 * abs(expected), output
    assert model.frf("drive", "a.w", [11.0]).response[0] == pytest.approx(0.5, rel=1e-14)


def test_state_space_reproduces_the_frf(write_model):
    import scipy.signal
    for text, source in ((TWO_DOF, "drive"),
                         (BASE + "speed shake at base = 1 rad/s * sine(9 Hz)\n", "shake")):
        model = ptmc.load(str(write_model(text)))
        outputs = ["b.phi", "a.w", "s1.tau", "s2.tau"]
        ss = model.linearize(inputs=[source], outputs=outputs).state_space()
        assert isinstance(ss, scipy.signal.StateSpace)
        for k, output in enumerate(outputs):
            num, den = scipy.signal.ss2tf(ss.A, ss.B, ss.C[k:k + 1], ss.D[k:k + 1])
            _, h = scipy.signal.freqs(num[0], den, worN=TWO_PI * F)
            np.testing.assert_allclose(h, model.frf(source, output, F).response, rtol=1e-7)


def test_cli_json_csv_and_plot(write_model, tmp_path):
    path = write_model(TWO_DOF)
    result = run_ptmc("frf", path, "--input", "drive", "--output", "b.w", "--f", "1:50:0.5",
                      "Hz", "--json")
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    assert {"frequency_hz", "magnitude", "unit", "phase_deg"} <= set(doc)
    assert doc["unit"] == "(rad/s)/(N*m)"
    assert doc["frequency_hz"][0] == 1.0 and doc["frequency_hz"][-1] == 50.0
    assert len(doc["frequency_hz"]) == 99
    model = ptmc.load(str(path))
    np.testing.assert_allclose(doc["magnitude"],
                               model.frf("drive", "b.w", doc["frequency_hz"]).magnitude,
                               rtol=1e-12)
    first = model.modes()[0]   # heavily damped: one resonance peak, near mode 1
    assert [abs(p["frequency_hz"] - first.damped_frequency_hz) <= 1.0
            for p in doc["peaks"]] == [True]
    table, png = tmp_path / "h.csv", tmp_path / "bode.png"
    result = run_ptmc("frf", path, "--input", "drive", "--output", "s2.tau", "--f",
                      "5,10,20", "rpm", "-o", table, *(["--plot", png] if HAVE_MPL else []))
    assert result.returncode == 0, result.stderr
    rows = list(csv.reader(table.open()))
    assert rows[0] == ["frequency_hz", "magnitude", "phase_deg"]
    assert [float(r[0]) for r in rows[1:]] == pytest.approx([5 / 60, 10 / 60, 20 / 60])
    if HAVE_MPL:
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = run_ptmc("frf", path, "--input", "drive", "--output", "b.phi", "--f", "1:20:1")
    assert "|H| [rad/(N*m)]" in text.stdout and "phase [deg]" in text.stdout


@pytest.mark.parametrize("args, words", [
    (["--input", "nothing", "--output", "b.w", "--f", "1:10:1"], "no input 'nothing'"),
    (["--input", "drive", "--output", "b.x", "--f", "1:10:1"], "no output 'b.x'"),
    (["--input", "drive", "--output", "b.w", "--f", "0:10:1"], "must be positive"),
    (["--input", "drive", "--output", "b.w", "--f", "10:1:1"], "STOP must not be below"),
    (["--input", "drive", "--output", "b.w", "--f", "1:10:0"], "STEP must be positive"),
    (["--input", "drive", "--output", "b.w", "--f", "1:10:1", "kHz"], "unknown unit"),
    (["--input", "drive", "--output", "b.w", "--f", "a:b"], "expected START:STOP"),
    (["--input", "s2", "--output", "b.w", "--f", "1:10:1"], "no input 's2'"),
])
def test_cli_errors_are_usage_errors(write_model, args, words):
    result = run_ptmc("frf", write_model(TWO_DOF), *args)
    assert result.returncode == 2, result.stderr
    assert words in result.stderr and "Traceback" not in result.stderr


def test_undamped_resonance_on_the_grid_is_an_error(write_model):
    path = write_model("inertia a J = 1 kg*m^2\nspring s ground -- a k = 3947.8417604357433 "
                       "N*m/rad\ntorque drive at a = 0 N*m\n")   # 10 Hz exactly
    result = run_ptmc("frf", path, "--input", "drive", "--output", "a.phi", "--f", "10")
    assert result.returncode == 2 and "unbounded at 10 Hz" in result.stderr
