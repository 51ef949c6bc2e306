"""The exponential method: exact steps of linear time-invariant models, in both backends.

Against closed forms (the matrix exponential of the chain with its sine drive as two more
states), against dop853 at tight tolerances (a geared model with a load step at a
breakpoint, a Maxwell element's state, the energies), the step halving that represents a
fast input, batches, and the refusals: models with events, schedules, prescribed motions or
nonlinear forces are usage errors that say why, before any step.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import scipy.linalg

import ptmc
from ptmc.core.errors import IntegrationError, UsageError
from ptmc.runtime.cbackend import compiler_command

from support import run_ptmc

BACKENDS = ["python", pytest.param("c", marks=pytest.mark.skipif(
    shutil.which(compiler_command()[0]) is None, reason="no C compiler (set CC)"))]

J, K, C, AMP, FREQ = 0.01, 1e4, 1.0, 10.0, 5.0


def chain(n: int, freq: float = FREQ) -> str:
    lines = [f"model chain{n}", f"param k = {K} N*m/rad"]
    lines += [f"inertia n{i} J = {J} kg*m^2" for i in range(n)]
    lines += [f"shaft s{i} n{i} -- n{i + 1} k = k, c = {C} N*m*s/rad" for i in range(n - 1)]
    lines.append(f"spring s_ground n{n - 1} -- ground k = k")
    lines.append(f"torque drive at n0 = {AMP} N*m * sin(2*pi*{freq} Hz * t)")
    return "\n".join(lines) + "\n"


def exact_chain(n: int, grid: np.ndarray, k: float = K, freq: float = FREQ) -> np.ndarray:
    """[q, ω] of the chain on an equally spaced grid: x' = A x + b sin Ωt with the sine and
    cosine as two more states, advanced by the exponential of the augmented matrix."""
    stiff = np.zeros((n, n))
    damp = np.zeros((n, n))
    for i in range(n - 1):
        for mat, v in ((stiff, k), (damp, C)):
            mat[i, i] += v
            mat[i + 1, i + 1] += v
            mat[i, i + 1] -= v
            mat[i + 1, i] -= v
    stiff[n - 1, n - 1] += k
    omega = 2 * np.pi * freq
    aug = np.zeros((2 * n + 2, 2 * n + 2))
    aug[:n, n:2 * n] = np.eye(n)
    aug[n:2 * n, :n] = -stiff / J
    aug[n:2 * n, n:2 * n] = -damp / J
    aug[n, 2 * n] = AMP / J
    aug[2 * n, 2 * n + 1] = omega
    aug[2 * n + 1, 2 * n] = -omega
    step = scipy.linalg.expm(aug * (grid[1] - grid[0]))
    x = np.zeros(2 * n + 2)
    x[2 * n + 1] = 1.0
    out = np.empty((len(grid), 2 * n))
    for r in range(len(grid)):
        out[r] = x[:2 * n]
        x = step @ x
    return out


@pytest.fixture(params=BACKENDS)
def backend(request):
    return request.param


def test_chain_is_exact_to_rounding(write_model, backend):
    """A stiff chain (fastest mode 2,000 rad/s) in steps of 1 ms, 1,000 of them: the speeds
    match the exact solution to 1e-11 of their largest value at rtol 1e-6 already, where
    dopri5 is off by ~1e-5 (its error is the integrator's; this method's, the drive's
    polynomial of degree 4 per step)."""
    n = 6
    model = ptmc.load(str(write_model(chain(n))))
    r = model.simulate(1.0, backend=backend, dt_out=1e-3, method="exponential", rtol=1e-6)
    exact = exact_chain(n, r.time)
    speeds = np.stack([r[f"n{i}.w"] for i in range(n)], axis=1)
    angles = np.stack([r[f"n{i}.phi"] for i in range(n)], axis=1)
    scale = np.max(np.abs(exact[:, n:]))
    assert np.max(np.abs(speeds - exact[:, n:])) <= 1e-11 * scale
    assert np.max(np.abs(angles - exact[:, :n])) <= 1e-11 * np.max(np.abs(exact[:, :n]))
    assert r.metadata["method"] == "exponential"
    assert r.metadata["steps"] == 1000 and r.metadata["rejected"] == 0
    np.testing.assert_allclose(r["s0.tau"], K * (r["n0.phi"] - r["n1.phi"])
                               + C * (r["n0.w"] - r["n1.w"]), rtol=0, atol=1e-9 * scale)
    loose = model.simulate(1.0, backend=backend, dt_out=1e-3, rtol=1e-6)
    dopri = np.stack([loose[f"n{i}.w"] for i in range(n)], axis=1)
    assert np.max(np.abs(dopri - exact[:, n:])) > 1e-8 * scale  # the comparison can fail


def test_backends_agree(write_model):
    if shutil.which(compiler_command()[0]) is None:
        pytest.skip("no C compiler")
    model = ptmc.load(str(write_model(chain(4))))
    runs = [model.simulate(0.5, backend=b, dt_out=1e-3, method="exponential")
            for b in ("python", "c")]
    for column in runs[0].columns:
        scale = max(1.0, float(np.max(np.abs(runs[0][column]))))
        assert np.max(np.abs(runs[0][column] - runs[1][column])) <= 1e-12 * scale, column
    for name, values in runs[0].energies.items():
        assert np.max(np.abs(values - runs[1].energies[name])) <= 1e-12, name


GEARED = """\
model geared
inertia d0 J = 0.5 kg*m^2
inertia d1 J = 0.1 kg*m^2
inertia d2 J = 0.5 kg*m^2
inertia d3 J = 0.1 kg*m^2
inertia d4 J = 1 kg*m^2
shaft s1 d0 -- d1 k = 5000 N*m/rad, c = 10 N*m*s/rad
shaft s2 d1 -- d2 k = 500 N*m/rad, c = 0.8 N*m*s/rad
shaft s3 d3 -- d4 k = 1000 N*m/rad, c = 5 N*m*s/rad
damper c4 d4 -- ground c = 5 N*m*s/rad
gear g d2 -- d3 ratio = -8
torque drive at d0 = 10 N*m
torque load at d4 = -30 N*m * step(1.2345 s)
initial d0 w = 3 rad/s
"""


def test_geared_model_with_a_load_step_matches_dop853(write_model, backend):
    """A gear (a rigid row, eliminated), a load step at 1.2345 s (a breakpoint inside an
    output interval: the steps end there), initial speeds: speeds, gear and shaft torques
    and the energies as dop853 at rtol 1e-12 gives them."""
    model = ptmc.load(str(write_model(GEARED)))
    r = model.simulate(3.0, backend=backend, dt_out=0.01, method="exponential", rtol=1e-10)
    ref = model.simulate(3.0, backend=backend, dt_out=0.01, method="dop853", rtol=1e-12,
                         atol=1e-15)
    for column in ("d0.w", "d2.w", "d3.w", "d4.w", "s1.tau", "s3.tau", "g.tau", "d3.phi"):
        scale = float(np.max(np.abs(ref[column])))
        assert np.max(np.abs(r[column] - ref[column])) <= 1e-8 * scale, column
    for name in ("input", "dissipated", "kinetic", "potential"):
        scale = float(np.max(np.abs(ref.energies[name])))
        assert np.max(np.abs(r.energies[name] - ref.energies[name])) <= 1e-8 * scale, name
    assert r.energies["input"][-1] > 1.0 and r.energies["dissipated"][-1] > 1.0
    assert r.metadata["steps"] == 301  # 300 intervals, one split at the step


def test_fast_input_halves_the_steps(write_model, backend):
    """Rows every 0.1 s of a 5 Hz drive: one step per row cannot represent the sine, so
    steps are halved until its polynomials match it to rtol; the result is then as exact
    as with rows every 1 ms."""
    n = 3
    model = ptmc.load(str(write_model(chain(n))))
    r = model.simulate(1.0, backend=backend, dt_out=0.1, method="exponential", rtol=1e-10)
    assert r.metadata["rejected"] > 0 and r.metadata["steps"] > 10
    fine = exact_chain(n, np.linspace(0.0, 1.0, 1001))[::100]
    scale = np.max(np.abs(fine[:, n:]))
    speeds = np.stack([r[f"n{i}.w"] for i in range(n)], axis=1)
    assert np.max(np.abs(speeds - fine[:, n:])) <= 1e-9 * scale
    coarse = model.simulate(1.0, backend=backend, dt_out=0.1, method="exponential",
                            rtol=1e-3)
    assert coarse.metadata["steps"] < r.metadata["steps"]


MAXWELL = """\
model relaxing
inertia a J = 0.5 kg*m^2
inertia b J = 0.2 kg*m^2
shaft s a -- b k = 300 N*m/rad, c = 0.5 N*m*s/rad
maxwell m b -- ground k = 200 N*m/rad, c = 4 N*m*s/rad, z0 = 0.01 rad
torque drive at a = 2 N*m * sin(2*pi*3 Hz * t)
initial a w = 10 rad/s
"""


def test_element_state_is_integrated_exactly(write_model, backend):
    model = ptmc.load(str(write_model(MAXWELL)))
    r = model.simulate(2.0, backend=backend, dt_out=1e-3, method="exponential", rtol=1e-10)
    ref = model.simulate(2.0, backend=backend, dt_out=1e-3, method="dop853", rtol=1e-12,
                         atol=1e-15)
    for column in ("a.w", "b.w", "m.z", "m.tau"):
        scale = float(np.max(np.abs(ref[column])))
        assert np.max(np.abs(r[column] - ref[column])) <= 1e-8 * scale, column
    scale = float(ref.energies["dissipated"][-1])
    assert abs(r.energies["dissipated"][-1] - scale) <= 1e-8 * scale


def test_batch_members_match_single_runs(write_model, backend):
    model = ptmc.load(str(write_model(chain(3))))
    stiffness = np.array([5e3, 1e4, 2e4])
    batch = model.simulate(0.2, backend=backend, dt_out=1e-3, method="exponential",
                           params={"k": stiffness})
    for b, k in enumerate(stiffness):
        single = model.simulate(0.2, backend=backend, dt_out=1e-3, method="exponential",
                                params={"k": k})
        np.testing.assert_allclose(batch["n2.w"][b], single["n2.w"], rtol=0,
                                   atol=1e-13 * np.max(np.abs(single["n2.w"])))
        exact = exact_chain(3, single.time, k=k)
        assert np.max(np.abs(single["n2.w"] - exact[:, 5])) <= 1e-10 * np.max(
            np.abs(exact[:, 5]))


@pytest.mark.parametrize("text, reason", [
    ("model m\ninertia a J = 1 kg*m^2\ninertia b J = 1 kg*m^2\n"
     "clutch c a -- b capacity = 10 N*m\ntorque d at a = 20 N*m\n",
     "'c' switches modes by itself"),
    ("model m\ninertia a J = 1 kg*m^2\ninertia b J = 1 kg*m^2\n"
     "coupling cp a -- b\ntorque d at a = 1 N*m\n"
     "state held: lock cp\n",
     "'cp' switches modes by itself"),
    ("model m\ninertia a J = 1 kg*m^2\nspring s a -- ground k = 10 N*m/rad\n"
     "torque d at a = -(0.1 N*m*s^2/rad^2 * a.w^2)\ninitial a w = 1 rad/s\n",
     "the forces on 'a' are not linear in the motion"),
    ("model m\ninertia a J = 1 kg*m^2\n"
     "torque d at a = 1 N*m * sin(a.phi)\n",
     "the forces on 'a' are not linear in the motion"),
    # its derivative is 1 (SymPy's), but it is a sawtooth: only sums, products and powers
    ("model m\ninertia a J = 1 kg*m^2\nspring s a -- ground k = 10 N*m/rad\n"
     "torque d at a = 1 N*m/rad * mod(a.phi, 2*pi)\n",
     "the forces on 'a' are not linear in the motion"),
    ("model m\ninertia a J = 1 kg*m^2\nspring s a -- ground k = 10 N*m/rad\n"
     "torque d at a = 1 N*m/rad * sin(2*pi*1 Hz * t) * a.phi\n",
     "constant coefficients"),
    ("model m\ninertia a J = 1 kg*m^2\ninertia b J = 1 kg*m^2\n"
     "shaft s a -- b k = 10 N*m/rad\nspeed drive at a = 2 rad/s\n",
     "prescribes a motion"),
])
def test_models_that_are_not_lti_are_refused(write_model, text, reason):
    model = ptmc.load(str(write_model(text)))
    with pytest.raises(UsageError, match="linear time-invariant") as err:
        model.simulate(0.1, backend="python", method="exponential")
    assert reason in str(err.value)


def test_cli_runs_and_refuses(write_model, tmp_path):
    path = write_model(chain(3))
    out = tmp_path / "r.csv"
    done = run_ptmc("simulate", path, "--t-end", "0.1", "--dt-out", "1e-3", "--method",
                    "exponential", "-o", out)
    assert done.returncode == 0, done.stderr
    assert out.read_text().splitlines()[0].startswith("time")
    refused = run_ptmc("simulate", "stdlib:modelica_coupled_clutches", "--t-end", "0.1",
                       "--method", "exponential")
    assert refused.returncode == 2
    assert "linear time-invariant" in refused.stderr and "Traceback" not in refused.stderr


def test_a_diverging_solution_is_an_error(write_model, backend):
    """No stability limit, but a solution that passes 1e20 rad/s is reported as such."""
    text = "model m\ninertia a J = 1 kg*m^2\ntorque d at a = 1e25 N*m\n"
    model = ptmc.load(str(write_model(text)))
    with pytest.raises(IntegrationError, match="diverges: a.w"):
        model.simulate(1.0, backend=backend, method="exponential")


ROAD_LOAD = """\
model road_load
inertia engine J = 0.2 kg*m^2
inertia wheel J = 1.5 kg*m^2
shaft s engine -- wheel k = 800 N*m/rad, c = 2 N*m*s/rad
torque drive at engine = 20 N*m * (1 + 0.3 * sin(2*pi*4 Hz * t))
torque road at wheel = -(0.8 N*m*s/rad * wheel.w + 0.05 N*m/rad * wheel.phi)
"""


def test_speed_dependent_source_is_linear_with_a_quadratic_power(write_model, backend):
    """A road load linear in the wheel's speed and angle is part of A; its power,
    −(0.8 ω² + 0.05 φ ω), is the quadratic part of the sources' power, integrated by the
    Gauss rule at the nodes: the input work as dop853 integrates it."""
    model = ptmc.load(str(write_model(ROAD_LOAD)))
    r = model.simulate(4.0, backend=backend, dt_out=1e-2, method="exponential", rtol=1e-10)
    ref = model.simulate(4.0, backend=backend, dt_out=1e-2, method="dop853", rtol=1e-12,
                         atol=1e-15)
    for column in ("engine.w", "wheel.w", "road.tau", "s.tau"):
        scale = float(np.max(np.abs(ref[column])))
        assert np.max(np.abs(r[column] - ref[column])) <= 1e-8 * scale, column
    for name in ("input", "dissipated"):
        scale = float(np.max(np.abs(ref.energies[name])))
        assert np.max(np.abs(r.energies[name] - ref.energies[name])) <= 1e-8 * scale, name
    road = np.trapezoid(r["road.tau"] * r["wheel.w"], r.time)
    assert road < -1.0  # the load takes real work: the quadratic term matters


def test_free_vibration_without_inputs(write_model, backend):
    """No source at all (an initial speed): x(t) = e^{At} x(0) by the steps alone; an
    undamped oscillator keeps its energy, and neither work nor dissipation appears."""
    text = ("model swing\ninertia a J = 0.5 kg*m^2\nspring s a -- ground k = 200 N*m/rad\n"
            "initial a w = 3 rad/s\n")
    model = ptmc.load(str(write_model(text)))
    r = model.simulate(2.0, backend=backend, dt_out=1e-2, method="exponential")
    omega = np.sqrt(200 / 0.5)
    np.testing.assert_allclose(r["a.phi"], 3 / omega * np.sin(omega * r.time), rtol=0,
                               atol=1e-12)
    np.testing.assert_allclose(r["a.w"], 3 * np.cos(omega * r.time), rtol=0, atol=1e-11)
    stored = r.energies["kinetic"] + r.energies["potential"]
    assert np.max(np.abs(stored - 0.5 * 0.5 * 9)) <= 1e-11
    assert np.all(r.energies["input"] == 0) and np.max(np.abs(r.energies["dissipated"])) < 1e-11


def test_long_chain_band_in_c_equals_the_dense_steps(write_model):
    """Over a 1 ms step a 60-inertia chain's motion reaches a few neighbours: the C loop
    takes each column of the step matrix over its band (the rest below 1e-18 of its
    largest entry) and gives what numpy's dense products give, and the exact solution."""
    if shutil.which(compiler_command()[0]) is None:
        pytest.skip("no C compiler")
    from ptmc.runtime import exponential

    n = 60
    model = ptmc.load(str(write_model(chain(n))))
    runs = {b: model.simulate(0.3, backend=b, dt_out=1e-3, method="exponential")
            for b in ("c", "python")}
    matrices = list(exponential._cache.values())[-1]
    F, lo, hi = matrices.banded
    assert np.sum(hi - lo) < 0.6 * F.size  # a band, not the whole matrix
    exact = exact_chain(n, runs["c"].time)
    scale = np.max(np.abs(exact[:, n:]))
    for b, r in runs.items():
        speeds = np.stack([r[f"n{i}.w"] for i in range(n)], axis=1)
        assert np.max(np.abs(speeds - exact[:, n:])) <= 1e-11 * scale, b
    for column in ("n0.w", "n30.w", "n59.w", "s30.tau"):
        top = np.max(np.abs(runs["python"][column]))
        assert np.max(np.abs(runs["c"][column] - runs["python"][column])) <= 1e-12 * top


def test_a_stop_request_ends_the_c_loop_with_the_rows_reached(write_model):
    """The C loop polls the run's monitor like the other methods: a stop asked for (Ctrl-C,
    stop_all) ends it with Interrupted and the rows written so far."""
    if shutil.which(compiler_command()[0]) is None:
        pytest.skip("no C compiler")
    from ptmc.runtime.integrate import Options
    from ptmc.runtime.monitor import monitoring

    model = ptmc.load(str(write_model(chain(3))))
    module, library = model.compiled.module, model.compiled.c_library
    p = np.array([module.DEFAULTS], dtype=float)
    with monitoring(1.0) as monitor:
        monitor.request_stop()
        with pytest.raises(ptmc.Interrupted, match="interrupted at t = 0 s") as info:
            library.simulate(module, p, 1.0, dt_out=1e-3,
                             options=Options(method="exponential"))
    assert list(info.value.results.time) == [0.0]
    full = library.simulate(module, p, 1.0, dt_out=1e-3, options=Options(method="exponential"))
    assert len(full.time) == 1001
