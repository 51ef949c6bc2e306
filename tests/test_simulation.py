"""Transient simulation (Python backend): references, closed forms, energy, batches."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

import ptmc
from ptmc.runtime.results import read_csv

from support import DATA, STDLIB

FIRST = str(STDLIB / "modelica_first.ptm")


def first_exact(times: np.ndarray) -> dict[str, np.ndarray]:
    """The First drive train solved exactly, written from its description alone.

    Coordinates (φ2, φ3): inertia1 = 10·φ2 turns with inertia2, so the torque acts as 10·τ
    on φ2 and J1 appears as 100·J1. Forcing 10 sin(2π5t) is carried by two oscillator
    states, and y(t) = expm(A t) y(0) exactly.
    """
    J1, J2, J3, ratio, k, d, amp, w = 0.1, 2.0, 2.0, 10.0, 1e4, 10.0, 10.0, 2 * math.pi * 5
    M = np.diag([J2 + ratio**2 * J1, J3])
    K = np.array([[k, -k], [-k, k]])
    C = np.diag([d, 0.0])
    B = np.array([ratio * amp, 0.0])
    Minv = np.linalg.inv(M)
    A = np.zeros((6, 6))
    A[0:2, 2:4] = np.eye(2)
    A[2:4, 0:2] = -Minv @ K
    A[2:4, 2:4] = -Minv @ C
    A[2:4, 4] = Minv @ B           # × sin(ωt)
    A[4, 5], A[5, 4] = w, -w       # (sin, cos)' = (ω cos, −ω sin)
    y0 = np.array([0, 0, 0, 0, 0.0, 1.0])
    ys = np.array([scipy.linalg.expm(A * t) @ y0 for t in times])
    return {"inertia2.phi": ys[:, 0], "inertia3.phi": ys[:, 1], "inertia2.w": ys[:, 2],
            "inertia3.w": ys[:, 3], "inertia1.w": ratio * ys[:, 2]}


@pytest.fixture(scope="module", params=["python", "c"])
def first_tight(request):
    return ptmc.load(FIRST).simulate(1.0, backend=request.param, dt_out=0.0005, rtol=1e-11,
                                     atol=1e-13)


def test_first_against_the_dymola_reference(first_tight):
    ref = read_csv(DATA / "First.csv")
    pairs = {"damper.phi_rel": "damper_phi_rel", "damper.w_rel": "damper_w_rel",
             "inertia3.phi": "inertia3.phi", "inertia3.w": "inertia3.w"}
    for theirs, ours in pairs.items():
        got = np.interp(ref["time"], first_tight.time, first_tight[ours])
        scale = np.max(np.abs(ref[theirs]))
        assert np.max(np.abs(got - ref[theirs])) <= 1e-3 * scale, theirs


def test_first_against_the_exact_solution(first_tight):
    times = first_tight.time[::20]
    exact = first_exact(times)
    for name, want in exact.items():
        got = first_tight[name][::20]
        assert np.max(np.abs(got - want)) <= 1e-7 * np.max(np.abs(want)), name


def test_first_probes_and_constraint_torques(first_tight):
    r = first_tight
    np.testing.assert_allclose(r["damper_w_rel"], -r["inertia2.w"], rtol=0, atol=0)
    np.testing.assert_allclose(r["inertia1.phi"], 10 * r["inertia2.phi"], rtol=1e-12,
                               atol=1e-15)
    # the gear passes to inertia2 what the source gives inertia1 minus inertia1's share
    alpha1 = np.gradient(r["inertia1.w"], r.time)
    torque_on_gear_input = r["source.tau"] - 0.1 * alpha1
    inner = slice(5, -5)
    np.testing.assert_allclose(r["idealGear.tau"][inner], 10 * torque_on_gear_input[inner],
                               atol=2e-3 * np.max(np.abs(r["idealGear.tau"])))
    np.testing.assert_allclose(r["damper.tau"], 10 * r["inertia2.w"], rtol=1e-12)


def test_energy_balance_of_a_damped_chain(write_model):
    text = """
    param k = 2e4 N*m/rad
    inertia a J = 0.02 kg*m^2, c = 0.05 N*m*s/rad
    inertia b J = 0.05 kg*m^2
    inertia c J = 0.5 kg*m^2
    shaft s1 a -- b k = k, c = 1.5 N*m*s/rad
    shaft s2 b -- c k = k/2, c = 0.8 N*m*s/rad
    damper d c -- ground c = 2 N*m*s/rad
    torque drive at a = 20 N*m * sin(2*pi*13 Hz * t) + 5 N*m * step(0.1 s)
    """.replace("\n    ", "\n")
    r = ptmc.load(str(write_model(text))).simulate(1.0, backend="python", rtol=1e-11,
                                                   atol=1e-13)
    e = r.energies
    stored = e["kinetic"] + e["potential"]
    assert e["dissipated"][-1] > 0.1 * e["input"][-1] > 0
    balance = e["input"] - stored - e["dissipated"]
    assert np.max(np.abs(balance)) <= 1e-7 * np.max(np.abs(e["input"]))


def test_undamped_two_inertia_free_vibration(write_model):
    J1, J2, k, dw = 0.3, 0.7, 2500.0, 4.0
    text = (f"inertia a J = {J1} kg*m^2\ninertia b J = {J2} kg*m^2\n"
            f"spring s a -- b k = {k} N*m/rad\ninitial a w = {dw} rad/s\n")
    r = ptmc.load(str(write_model(text))).simulate(0.2, backend="python", dt_out=1e-3,
                                                   rtol=1e-11, atol=1e-13)
    w = math.sqrt(k * (J1 + J2) / (J1 * J2))
    rel = r.angle("b") - r.angle("a")
    want = -dw / w * np.sin(w * r.time)
    assert np.max(np.abs(rel - want)) <= 1e-8 * dw / w
    # momentum is conserved: J1 ω1 + J2 ω2 = J1 Δω
    np.testing.assert_allclose(J1 * r.speed("a") + J2 * r.speed("b"), J1 * dw, rtol=1e-10)


def test_prescribed_speed_and_its_reaction_torque(write_model):
    text = """
    inertia hub J = 2 kg*m^2
    inertia load J = 0.5 kg*m^2
    spring s hub -- load k = 800 N*m/rad
    speed drive at hub = 300 rpm * ramp(0.2 s, 0.7 s)
    initial hub phi = 0.1 rad
    """.replace("\n    ", "\n")
    r = ptmc.load(str(write_model(text))).simulate(1.0, backend="python", dt_out=1e-3,
                                                   rtol=1e-10, atol=1e-12)
    w_end = 300 * math.pi / 30
    target = w_end * np.clip((r.time - 0.2) / 0.5, 0, 1)
    np.testing.assert_allclose(r.speed("hub"), target, atol=1e-9 * w_end)
    # the angle integrates the speed from the node's initial angle
    angle = 0.1 + w_end * np.where(r.time < 0.2, 0, np.where(
        r.time < 0.7, (r.time - 0.2) ** 2 / (2 * 0.5), 0.25 + (r.time - 0.7)))
    np.testing.assert_allclose(r.angle("hub"), angle, atol=1e-8)
    # reaction = J·α of the hub + the spring torque it passes on
    alpha = np.where((r.time > 0.2) & (r.time < 0.7), w_end / 0.5, 0.0)
    want = 2.0 * alpha + r.torque("s")
    inside = (np.abs(r.time - 0.2) > 2e-3) & (np.abs(r.time - 0.7) > 2e-3)
    np.testing.assert_allclose(r.torque("drive")[inside], want[inside], atol=1e-6 * w_end)
    # energy: the source's work = the change of kinetic + potential energy (no damping)
    e = r.energies
    stored = e["kinetic"] + e["potential"]
    assert stored[0] == pytest.approx(0.5 * 800 * 0.1**2)  # the spring starts wound 0.1 rad
    np.testing.assert_allclose(e["input"], stored - stored[0], atol=1e-7 * e["input"][-1])


def test_torque_table_and_map(write_model):
    text = """
    inertia a J = 2 kg*m^2
    table profile = [0 s, 0 N*m; 1 s, 10 N*m; 2 s, 10 N*m]
    map gain = [_, 0, 1; 0 rad/s, 1, 3; 100 rad/s, 1, 3]
    torque drive at a = profile(t) * gain(a.w, 0.5)
    """.replace("\n    ", "\n")
    r = ptmc.load(str(write_model(text))).simulate(2.0, backend="python", dt_out=0.01,
                                                   rtol=1e-10, atol=1e-12)
    # τ = 2·profile(t) (the gain map is 2 at throttle 0.5), J = 2 → α = profile(t)
    t = r.time
    want = np.where(t < 1, 10 * t**2 / 2, 5 + 10 * (t - 1))
    np.testing.assert_allclose(r.speed("a"), want, atol=1e-8)


def test_batch_equals_looped_single_runs():
    model = ptmc.load(str(STDLIB / "modelica_first.ptm"))
    k = np.array([4e3, 1e4, 2.5e4])
    batch = model.simulate(0.3, backend="python", params={"k_spring": k}, rtol=1e-9)
    assert batch.batch and batch["inertia3.w"].shape[0] == 3
    for i, value in enumerate(k):
        single = model.simulate(0.3, backend="python", params={"k_spring": value}, rtol=1e-9)
        for name in single.columns:
            np.testing.assert_array_equal(batch[name][i], single[name])
        assert batch.metadata["steps"][i] == single.metadata["steps"]


def test_derived_parameters_follow_a_batch(write_model):
    text = ("param k = 100 N*m/rad\nparam k2 = 2*k\ninertia a J = 1 kg*m^2\n"
            "spring s a -- ground k = k2\ninitial a phi = 1 rad\n")
    model = ptmc.load(str(write_model(text)))
    r = model.simulate(0.1, backend="python", params={"k": np.array([100.0, 400.0])},
                       dt_out=0.05, rtol=1e-11, atol=1e-13)
    for i, k in enumerate((100.0, 400.0)):
        np.testing.assert_allclose(r["a.phi"][i], np.cos(np.sqrt(2 * k) * r.time), atol=1e-9)
    np.testing.assert_allclose(r.parameters["k2"], [200.0, 800.0])


def test_rk4_agrees_with_dopri5():
    model = ptmc.load(FIRST)
    a = model.simulate(0.5, backend="python", dt_out=0.005, method="rk4", dt=1e-4)
    b = model.simulate(0.5, backend="python", dt_out=0.005, rtol=1e-10, atol=1e-12)
    assert a.metadata["steps"] == 5000
    for name in ("inertia3.w", "spring.tau"):
        assert np.max(np.abs(a[name] - b[name])) <= 1e-6 * np.max(np.abs(b[name]))


def test_inconsistent_initial_speed_is_an_error(write_model):
    text = ("inertia a J = 1 kg*m^2\ninertia b J = 1 kg*m^2\ngear g a -- b ratio = 2\n"
            "initial a w = 10 rad/s\ninitial b w = 1 rad/s\n")
    with pytest.raises(ptmc.SimulationError, match="initial speed of 'b'.*make it 5"):
        ptmc.load(str(write_model(text))).simulate(0.1, backend="python")


def test_results_exports(tmp_path):
    r = ptmc.load(FIRST).simulate(0.05, backend="python", dt_out=0.01)
    assert r.to_csv(tmp_path / "r.csv") is None  # written, block by block
    text = (tmp_path / "r.csv").read_text()
    assert text == r.to_csv()
    header = text.splitlines()[0].split(",")
    assert header[:7] == ["time", "inertia1.phi", "inertia1.w", "inertia2.phi", "inertia2.w",
                          "inertia3.phi", "inertia3.w"]
    assert header[7:] == ["idealGear.tau", "spring.tau", "damper.tau", "source.tau",
                          "damper_phi_rel", "damper_w_rel"]
    back = read_csv(tmp_path / "r.csv")
    np.testing.assert_array_equal(back["inertia3.w"], r["inertia3.w"])
    r.to_npz(tmp_path / "r.npz")
    with np.load(tmp_path / "r.npz") as data:
        np.testing.assert_array_equal(data["spring.tau"], r["spring.tau"])
        assert float(data["param.J1"]) == 0.1
    with_energy = r.to_csv(energies=True).splitlines()[0]
    assert with_energy.endswith("energy.kinetic,energy.potential,energy.dissipated,energy.input")
