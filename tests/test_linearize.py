"""Linearisation (``ptmc linearize``, ``Model.linearize``): a linear model gives exactly the
symbolic M, C, K; the Jacobians of speed- and angle-dependent torques (expressions, tables,
maps) against their analytic derivatives at simulated and equilibrium operating points; the
eigenvalues of A are the modes; JSON/npz output and errors; ``modes --t``."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import ptmc

from support import STDLIB, run_ptmc

THREE_DOF = STDLIB / "seed000_manual_3dof.ptm"  # a gear, a massless node, no sources

C2 = 0.02  # road-load coefficient [N*m*s^2/rad^2]

ROAD = f"""\
inertia a J = 0.3 kg*m^2
inertia b J = 0.6 kg*m^2
shaft s a -- b k = 5000 N*m/rad, c = 2 N*m*s/rad
torque drive at a = 40 N*m
torque road at b = -{C2} N*m*s^2/rad^2 * b.w^2
"""

PENDULUM = """\
inertia a J = 0.3 kg*m^2
spring s ground -- a k = 100 N*m/rad
torque load at a = 30 N*m - 20 N*m * sin(a.phi)
"""


def test_a_linear_model_gives_exactly_the_symbolic_matrices():
    model = ptmc.load(str(THREE_DOF))
    lin = model.linearize()
    numeric = model.matrices().numeric()
    for name in ("M", "C", "K"):
        np.testing.assert_array_equal(getattr(lin, name), numeric[name])
    assert not lin.dC.any() and not lin.dK.any()
    assert lin.coordinates == model.reduced().coordinates


def test_the_eigenvalues_of_a_are_the_modes():
    model = ptmc.load(str(THREE_DOF))   # non-proportional damping
    A = model.linearize().A
    eig = np.linalg.eigvals(A)
    expected = []
    for m in model.modes():
        wn, zeta = 2 * math.pi * m.natural_frequency_hz, m.damping_ratio
        wd = 2 * math.pi * m.damped_frequency_hz
        expected += [-zeta * wn + 1j * wd, -zeta * wn - 1j * wd]
    key = lambda z: (round(z.imag, 6), z.real)  # noqa: E731
    np.testing.assert_allclose(sorted(eig, key=key), sorted(expected, key=key), rtol=1e-9)


def test_speed_dependent_torque_at_a_simulated_point(write_model):
    model = ptmc.load(str(write_model(ROAD)))
    lin = model.linearize(t=0.5)
    w = lin.operating_point["w"]["b"]
    assert w > 10   # the drive has been accelerating it
    i = lin.coordinates.index("b")
    # road = −c2 w² → C += −∂road/∂w = 2 c2 w (exactly, from the symbolic derivative)
    assert lin.dC[i, i] == pytest.approx(2 * C2 * w, rel=1e-14)
    assert np.count_nonzero(lin.dC) == 1 and not lin.dK.any()
    results = model.simulate(0.5, rtol=1e-9, atol=1e-12)
    assert w == pytest.approx(float(results.speed("b")[-1]), rel=1e-12)
    # the source's own torque output carries its Jacobian: road.tau = −2 c2 w · δw_b
    k = lin.outputs.index("road.tau")
    assert lin.C_out[k, lin.states.index("b.w")] == pytest.approx(-2 * C2 * w, rel=1e-14)
    # and the modes at that point are those of the damped matrices
    modes = model.modes(t=0.5)
    assert any(m.damping_ratio and m.damping_ratio > 0 for m in modes)


def test_angle_dependent_torque_at_the_static_equilibrium(write_model):
    model = ptmc.load(str(write_model(PENDULUM)))
    lin = model.linearize(equilibrium=True)
    phi = lin.operating_point["phi"]["a"]
    assert 100 * phi + 20 * math.sin(phi) == pytest.approx(30, rel=1e-12)  # K φ = f(φ)
    assert lin.dK[0, 0] == pytest.approx(20 * math.cos(phi), rel=1e-12)
    assert lin.K[0, 0] == pytest.approx(100 + 20 * math.cos(phi), rel=1e-12)
    f = model.modes(equilibrium=True)[0].frequency_hz
    assert f == pytest.approx(math.sqrt((100 + 20 * math.cos(phi)) / 0.3) / (2 * math.pi),
                              rel=1e-12)


def test_tables_and_maps(write_model):
    text = """\
inertia a J = 1 kg*m^2
damper d a -- ground c = 1 N*m*s/rad
table drag = [0 rad/s, 0 N*m; 100 rad/s, -20 N*m; 200 rad/s, -60 N*m]
map engine = [_, 0, 1; 0 rad/s, 10 N*m, 50 N*m; 200 rad/s, 30 N*m, 110 N*m]
torque loss at a = drag(a.w)
torque motor at a = engine(a.w, 0.25)
initial a w = 150 rad/s
"""
    lin = ptmc.load(str(write_model(text))).linearize()
    # drag slope −0.4 N*m*s/rad at 150 rad/s; engine ∂/∂w at throttle 0.25:
    # (0.75·(30 − 10) + 0.25·(110 − 50))/200 = 0.15
    assert lin.dC[0, 0] == pytest.approx(0.4 - 0.15, rel=1e-8)


def test_cli_text_json_and_npz(write_model, tmp_path):
    path = write_model(ROAD)
    text = run_ptmc("linearize", path, "--t", "0.5")
    assert text.returncode == 0, text.stderr
    assert "linearised at the simulated state at t = 0.5 s" in text.stdout
    assert "Jacobians" in text.stdout and "A:" in text.stdout and "D:" in text.stdout
    result = run_ptmc("linearize", path, "--json", "--input", "drive", "--output", "b.w",
                      "--output", "s.tau")
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    assert [i["name"] for i in doc["inputs"]] == ["drive"]
    assert [(o["name"], o["unit"]) for o in doc["outputs"]] == [("b.w", "rad/s"),
                                                                ("s.tau", "N*m")]
    assert np.array(doc["A"]).shape == (4, 4) and np.array(doc["D"]).shape == (2, 1)
    npz = tmp_path / "lin.npz"
    assert run_ptmc("linearize", path, "-o", npz).returncode == 0
    data = np.load(npz)
    assert data["M"].shape == (2, 2) and list(data["coordinates"]) == ["a", "b"]
    assert run_ptmc("modes", path, "--t", "0.5").returncode == 0


def test_improper_outputs_are_left_out_or_refused(write_model):
    text = """\
inertia base J = 0.1 kg*m^2
inertia a J = 0.5 kg*m^2
shaft s base -- a k = 2000 N*m/rad, c = 30 N*m*s/rad
speed shake at base = 1 rad/s * sine(9 Hz)
"""
    path = write_model(text)
    lin = ptmc.load(str(path)).linearize()
    assert lin.omitted == ("shake.tau",)  # J_base·θ̈: the rate of the speed input
    assert "base.w" in lin.outputs and lin.states == ("a.phi", "a.w", "shake.phi")
    result = run_ptmc("linearize", path, "--output", "shake.tau")
    assert result.returncode == 2 and "no proper state-space form" in result.stderr


@pytest.mark.parametrize("args, words", [
    (["--t", "1", "--equilibrium"], "not allowed with"),
    (["--t", "-1"], "--t must be a time"),
    (["--input", "nothing"], "no input 'nothing'"),
    (["--equilibrium"], "no static equilibrium"),
    (["-o", "x.txt"], "ends in .json or .npz"),
])
def test_cli_errors(write_model, args, words):
    result = run_ptmc("linearize", write_model(ROAD), *args)
    assert result.returncode == 2, result.stderr
    assert words in result.stderr and "Traceback" not in result.stderr


def test_probes_with_abs_and_max_have_their_real_derivatives(write_model):
    text = """\
inertia a J = 1 kg*m^2
inertia b J = 2 kg*m^2
shaft s a -- b k = 100 N*m/rad
probe ratio = b.w / max(abs(a.w), 1e-3 rad/s)
probe twist_torque = 2 * s.tau
initial a w = -4 rad/s
initial b w = 3 rad/s
free a
"""
    lin = ptmc.load(str(write_model(text))).linearize(outputs=["ratio", "twist_torque"])
    row = dict(zip(lin.states, lin.C_out[0], strict=True))
    assert row["a.w"] == pytest.approx(-3 * -1 / 16, rel=1e-14)   # −b.w·sign(a.w)/a.w²
    assert row["b.w"] == pytest.approx(1 / 4, rel=1e-14)
    torque = dict(zip(lin.states, lin.C_out[1], strict=True))
    assert (torque["a.phi"], torque["b.phi"]) == (200.0, -200.0)


def test_a_sliding_clutch_with_falling_friction_gives_negative_damping(write_model):
    """An open clutch slides at the point (ω_rel = −30 rad/s): its torque +μ(|ω_rel|)·cgeo·fn
    on b changes with the slip by the table's slope, −0.002·0.1·100 N*m*s/rad."""
    text = """\
inertia a J = 1 kg*m^2
inertia b J = 1 kg*m^2
damper d1 a -- ground c = 1 N*m*s/rad
damper d2 b -- ground c = 1 N*m*s/rad
table mu = [0 rad/s, 0.2; 50 rad/s, 0.1]
clutch c1 a -- b mu = mu, cgeo = 0.1 m, fn = 100 N
probe ct = 2 * c1.tau
initial a w = 30 rad/s
"""
    lin = ptmc.load(str(write_model(text))).linearize()
    slope = -0.002 * 0.1 * 100
    np.testing.assert_allclose(lin.dC, [[slope, -slope], [-slope, slope]], rtol=1e-12)
    for name, factor in (("c1.tau", 1), ("ct", 2)):
        row = dict(zip(lin.states, lin.C_out[lin.outputs.index(name)], strict=True))
        assert row["a.w"] == pytest.approx(factor * slope, rel=1e-12)
        assert row["b.w"] == pytest.approx(-factor * slope, rel=1e-12)
