"""A mesh whose stiffness varies over the mesh cycle, its unloaded transmission error and
the outputs ``NAME.te`` / ``NAME.te_angle``: against the plain mesh, closed forms and
hand-written references, in both backends."""

from __future__ import annotations

import re
import shutil

import numpy as np
import pytest

import ptmc
from ptmc.core.errors import ModelError
from ptmc.runtime.cbackend import compiler_command

from support import REPO, run_ptmc

BACKENDS = ["python", pytest.param("c", marks=pytest.mark.skipif(
    shutil.which(compiler_command()[0]) is None, reason="no C compiler (set CC)"))]

RA, RB, J2 = 0.05, 0.1, 0.02  # base radii [m], inertia of gear b [kg*m^2]
Z = 20                        # teeth of gear a
W = 3 * np.pi                 # speed of gear a [rad/s]: mesh frequency Z*W/2pi = 30 Hz
LOAD = 100.0                  # torque against gear b [N*m]: mesh force LOAD/RB = 1000 N


def pair(k: str, extra: str = "", c: str = "280 N*s/m", load: float = LOAD,
         w: float = W, j2: float = J2, phi2: float = 0.0) -> str:
    """Gear a turned at the constant speed w, gear b (inertia j2) loaded by -load, meshing."""
    return f"""\
model pair
table flat = [0 deg, 1e6 N/m; 360 deg, 1e6 N/m] periodic
table square = [0 deg, 1e6 N/m; 179.9 deg, 1e6 N/m; 180.1 deg, 2e6 N/m; \\
                359.9 deg, 2e6 N/m; 360 deg, 1.5e6 N/m] periodic
inertia g1
inertia g2 J = {j2} kg*m^2
speed drive at g1 = {w} rad/s
mesh m g1 -- g2 ra = {RA} m, rb = {RB} m, k = {k}, c = {c}{extra}
torque brake at g2 = -{load} N*m
initial g2 phi = {phi2} rad, w = {w * RA / RB} rad/s
table offset = [0 deg, 3 um; 360 deg, 3 um] periodic
"""


def load(write_model, text: str) -> ptmc.Model:
    return ptmc.load(str(write_model(text)))


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_constant_table_is_the_plain_mesh(write_model, backend):
    plain = load(write_model, pair("1e6 N/m"))
    table = load(write_model, pair("flat", ", teeth_a = 20"))
    for a, b in zip(plain.numeric_matrices(), table.numeric_matrices(), strict=True):
        assert np.array_equal(a, b)
    runs = [m.simulate(0.3, backend=backend, dt_out=1e-3) for m in (plain, table)]
    for column in ("g2.phi", "g2.w", "m.tau", "m.te", "m.te_angle"):
        np.testing.assert_allclose(runs[1][column], runs[0][column], rtol=0,
                                   atol=1e-10 * max(1.0, np.abs(runs[0][column]).max()))


def test_matrices_and_modes_take_the_cycle_mean(write_model):
    # the square table by hand: 1e6 over [0, 179.9], 2e6 over [180.1, 359.9], linear between
    mean = (179.9 * 1e6 + 0.2 * 1.5e6 + 179.8 * 2e6 + 0.1 * 1.75e6) / 360
    model = load(write_model, pair("square", ", teeth_a = 20"))
    (k,) = model.numeric_matrices()[2].ravel()
    assert k == pytest.approx(mean * RB**2, rel=1e-13)
    (mode,) = model.modes()
    assert mode.frequency_hz == pytest.approx(np.sqrt(mean * RB**2 / J2) / (2 * np.pi),
                                              rel=1e-12)
    sine = load(write_model, "param k0 = 1e6 N/m\n"
                + pair("k0 * (1 + 0.3 * sin(phase) + 0.1 * cos(3 * phase))",
                       ", teeth_a = 20"))
    assert sine.numeric_matrices()[2][0, 0] == pytest.approx(1e6 * RB**2, rel=1e-12)


def test_modes_at_an_operating_point_take_the_stiffness_at_its_phase(write_model):
    """`modes --t T`: the mesh at the phase a simulation reaches at T. Gear a is prescribed,
    so only k(φ)·rb² acts on gear b (the slope term acts on θ_a, which is eliminated)."""
    text = pair("square", ", teeth_a = 20").replace(
        "initial g2 phi", "initial g1 phi = 0.1 rad\ninitial g2 phi")
    model = load(write_model, text)

    def k(theta_a: float) -> float:  # the square table at the mesh phase, by hand
        deg = np.degrees(np.mod(Z * theta_a, 2 * np.pi))
        return np.interp(deg, [0, 179.9, 180.1, 359.9, 360], [1e6, 1e6, 2e6, 2e6, 1.5e6])

    for t in (0.0, 0.02):
        (mode,) = model.modes(t=t)
        theta_a = 0.1 + W * t
        assert mode.frequency_hz == pytest.approx(np.sqrt(k(theta_a) * RB**2 / J2)
                                                  / (2 * np.pi), rel=1e-9), t
    assert k(0.1) != k(0.1 + 0.02 * W)  # the two points are in different halves


@pytest.fixture(scope="module")
def square_runs(tmp_path_factory):
    """The square-wave and the constant mesh, 3 s at 30 Hz mesh frequency, both backends.
    Gear b (10 kg*m^2) sits on the mesh at 5 Hz, far below the mesh frequency (and its
    parametric resonances at 10 / n Hz), so it barely follows: the deflection stays near its
    mean F/k̄ and the mesh force fluctuates as k(φ) does."""
    path = tmp_path_factory.mktemp("square") / "model.ptm"
    runs = {}
    for name in ("square", "flat"):
        path.write_text(pair(name, ", teeth_a = 20", c="19000 N*s/m", j2=10.0))
        model = ptmc.load(str(path))
        for backend in ("python", "c"):
            if backend == "c" and shutil.which(compiler_command()[0]) is None:
                continue
            runs[name, backend] = model.simulate(3.0, backend=backend, dt_out=1e-3,
                                                 rtol=1e-9, atol=1e-12)
    return runs


def spectrum(run, column: str) -> tuple[np.ndarray, np.ndarray]:
    """Amplitude spectrum of ``column`` over the last 2 s (60 mesh cycles)."""
    t = np.asarray(run["time"])
    keep = t > 1.0 + 1e-9
    x = np.asarray(run[column])[keep]
    amplitude = 2 * np.abs(np.fft.rfft(x - x.mean())) / len(x)
    return np.fft.rfftfreq(len(x), 1e-3), amplitude


def test_a_square_wave_stiffness_fluctuates_at_the_mesh_frequency(square_runs):
    mesh_hz = Z * W / (2 * np.pi)
    for (name, backend), run in square_runs.items():
        if name != "square":
            continue
        for column in ("m.tau", "m.te", "g2.w"):
            f, a = spectrum(run, column)
            assert f[np.argmax(a)] == pytest.approx(mesh_hz), (backend, column)
        # the force: a square wave of 50 % duty, odd harmonics (1/3 of the fundamental at
        # 90 Hz), the even ones nearly absent
        f, a = spectrum(run, "m.tau")
        second, third = (a[np.argmin(abs(f - n * mesh_hz))] for n in (2, 3))
        assert second < 0.02 * a.max() and third == pytest.approx(a.max() / 3, rel=0.1)
    f, a = spectrum(square_runs["square", "python"], "m.tau")
    _, flat = spectrum(square_runs["flat", "python"], "m.tau")
    assert flat.max() < 1e-3 * a.max()  # a constant stiffness does not fluctuate
    # F ≈ k(φ)·F̄/k̄: a square wave of ±0.5e6/1.5e6 of the mean force; its fundamental is
    # 4/π of that (gear b's small motion and the damping change it by a few per cent)
    assert a.max() == pytest.approx(4 / np.pi * LOAD / 3, rel=0.1)


def test_backends_agree_on_the_square_wave(write_model):
    """Fixed steps, so that both backends take the same ones (adaptive steps through the
    stiffness's steep edges differ between them by rounding, within the tolerance)."""
    if shutil.which(compiler_command()[0]) is None:
        pytest.skip("no C compiler")
    model = load(write_model, pair("square", ", teeth_a = 20", c="19000 N*s/m", j2=10.0))
    py, c = (model.simulate(0.2, backend=b, dt_out=1e-3, method="rk4", dt=2e-5)
             for b in ("python", "c"))
    for column in ("g2.phi", "g2.w", "m.tau", "m.te", "m.te_angle"):
        ref = np.asarray(py[column])
        np.testing.assert_allclose(np.asarray(c[column]), ref, rtol=0,
                                   atol=1e-10 * max(1.0, np.abs(ref).max()))


@pytest.mark.parametrize("backend", BACKENDS)
def test_te_of_a_loaded_steady_rotation_is_the_static_deflection(write_model, backend):
    # constant k, an unloaded error te0 = 3 um: te = te0 + F/k once the start has died out
    model = load(write_model, pair("1e6 N/m", ", te0 = offset, teeth_a = 20", c="2000 N*s/m"))
    run = model.simulate(0.5, backend=backend, dt_out=1e-3, rtol=1e-10, atol=1e-13)
    te = 3e-6 + (LOAD / RB) / 1e6
    assert run["m.te"][-1] == pytest.approx(te, rel=1e-9)
    assert run["m.te_angle"][-1] == pytest.approx(te / RA, rel=1e-9)
    assert run["m.tau"][-1] == pytest.approx(LOAD, rel=1e-9)
    # slowly turning (mesh frequency 1 Hz, far below the 112 Hz resonance) with a stiffness
    # that varies over the cycle: te follows F/k(φ) quasi-statically, φ = mod(Z·θ_a, 2π)
    w = 2 * np.pi / Z
    # (light damping: c·δ̇ and the inertia of gear b change te by under 1e-4 of itself)
    model = load(write_model, pair("1e6 N/m * (1 + 0.2 * sin(phase))", ", teeth_a = 20",
                                   c="50 N*s/m", w=w, phi2=-LOAD / RB / 1e6 / RB))
    run = model.simulate(1.5, backend=backend, dt_out=1e-2, rtol=1e-10, atol=1e-13)
    later = np.asarray(run["time"]) > 0.5
    phase = np.mod(Z * np.asarray(run["g1.phi"]), 2 * np.pi)[later]
    np.testing.assert_allclose(np.asarray(run["m.te"])[later],
                               (LOAD / RB) / (1e6 * (1 + 0.2 * np.sin(phase))), rtol=3e-4)


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_unloaded_error_is_followed_quasi_statically(write_model, backend):
    # unloaded: te = e(φ), up to the lag c/k of the damping and the inertia of gear b
    # (under 1e-9 m at a mesh frequency of 1 Hz, 1/112 of the resonance)
    text = pair("1e6 N/m", ", teeth_a = 20, te0 = 1 um * (1 - cos(phase))", c="50 N*s/m",
                load=0.0, w=2 * np.pi / Z)
    run = load(write_model, text).simulate(1.5, backend=backend, dt_out=1e-2, rtol=1e-10,
                                           atol=1e-14)
    phase = np.mod(Z * np.asarray(run["g1.phi"]), 2 * np.pi)
    np.testing.assert_allclose(run["m.te"], 1e-6 * (1 - np.cos(phase)), rtol=0, atol=1e-9)
    np.testing.assert_allclose(run["m.tau"], 0, atol=1e-9 * 1e6 * RB)


@pytest.mark.parametrize(("extra", "where", "message"), [
    (", k = square", "model.ptm:8:42: error: mesh 'm': 'k' varies over the mesh cycle: give "
     "the tooth count 'teeth_a'", None),
    (", k = 1e6 N/m * (1 + sin(phase))", "model.ptm:8:42: error: mesh 'm': 'k' varies over "
     "the mesh cycle", None),
    (", k = 1e6 N/m, te0 = square_t, teeth_a = 20", "model.ptm:8:61: error: 'te0' of mesh "
     "'m' takes a table of the mesh phase (x an angle", None),
    (", k = 1e6 N/m, teeth_a = 20, c = phase * 1 N*s/m", "model.ptm:8:73: error: unknown "
     "name 'phase'", None),
])
def test_bad_input_is_located(write_model, extra, where, message):
    text = f"""\
model bad
table square = [0 deg, 1e6 N/m; 180 deg, 2e6 N/m; 360 deg, 1e6 N/m] periodic
table square_t = [0 s, 1 um; 1 s, 2 um]
inertia g1 J = 1 kg*m^2
inertia g2 J = 1 kg*m^2
torque d at g1 = 1 N*m
# the mesh
mesh m g1 -- g2 ra = 50 mm, rb = 100 mm{extra}
"""
    path = write_model(text)
    with pytest.raises(ModelError):
        ptmc.load(str(path))
    result = run_ptmc("check", str(path))
    assert result.returncode == 1
    assert where in result.stderr, result.stderr
    assert "Traceback" not in result.stderr


def test_teeth_a_and_za_are_one_attribute(write_model):
    path = write_model("inertia a J = 1 kg*m^2\ninertia b J = 1 kg*m^2\n"
                       "mesh m a -- b za = 20, zb = 40, module = 2 mm, k = 1e8 N/m, "
                       "teeth_a = 20\n")
    result = run_ptmc("check", str(path))
    assert result.returncode == 1
    assert "model.ptm:3:61: error: mesh 'm': 'teeth_a' is the tooth count 'za'" in result.stderr


def test_the_reference_example_passes_check(tmp_path):
    text = (REPO / "docs" / "language.md").read_text()
    (block,) = [b for b in re.findall(r"```ptm\n(.*?)```", text, re.S) if "k_cycle" in b]
    path = tmp_path / "example.ptm"
    path.write_text(block)
    result = run_ptmc("check", path, "--warnings-as-errors")
    assert result.returncode == 0, result.stderr
    (k,) = ptmc.load(str(path)).numeric_matrices()[2].ravel()
    # the table's mean by hand: 3.2e8 over 150°, 4.4e8 over 190°, two 10° ramps between
    mean = (150 * 3.2e8 + 190 * 4.4e8 + 20 * 3.8e8) / 360
    assert k == pytest.approx(mean * 0.04**2, rel=1e-13)
