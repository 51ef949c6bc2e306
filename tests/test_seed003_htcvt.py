"""Seed 003's HT-CVT powertrain (stdlib seed003_htcvt): 80 % throttle from rest to about
150 km/h in 19 s, the CVU ratio map (2 -> 0.6 over 5.5 s, kinked at 1.2 s) and the clutch
1 -> clutch 2 change at 5.5 s, in RK4 (as the seed) and DOPRI5.

The seed's claims checked (section 5): overall ratio 1 at 19 s with engine and CVT output
torque almost equal; the speed reached; the CVT output torque falling while the engine
torque rises (0-1.2 s) and stays steady (1.2-5.5 s); transients of roller and output
toroid at the clutch change; the roughness at 1.2 s from the piecewise map. References
written here: the kinematics of the contacts (the jump of the roller's and the output
toroid's accelerations that a kink of the ratio map makes), the planetary's ratios.

The full 19 s runs use the C backend (the numpy backend needs about a millisecond per
right-hand side here); the backends are compared over the first 0.1 s.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

import ptmc
from ptmc.runtime.cbackend import compiler_command
from ptmc.runtime.results import read_csv

from support import STDLIB, run_ptmc

HAS_CC = shutil.which(compiler_command()[0]) is not None
needs_cc = pytest.mark.skipif(not HAS_CC, reason="no C compiler")
R0, R_ROLL, R_A, R3_LOW = 0.06, 0.04, 0.6, 1 + 60 / 40
RK4 = {"method": "rk4", "dt": 4e-4}


@pytest.fixture(scope="module")
def model():
    return ptmc.load("stdlib:seed003_htcvt")


@pytest.fixture(scope="module")
def runs(model):
    return {"rk4": model.simulate(19.0, backend="c", dt_out=0.005, **RK4),
            "dopri5": model.simulate(19.0, backend="c", dt_out=0.005, rtol=1e-7,
                                     atol=1e-9)}


def at(r, name, t):
    return float(np.interp(t, r.time, r[name]))


@needs_cc
def test_overall_ratio_one_and_torques_equal_at_19_s(runs):
    for r in runs.values():
        assert at(r, "overall", 19.0) == pytest.approx(1.0, abs=2e-3)
        t_e, t_cvt = at(r, "engine_torque.tau", 19.0), at(r, "T_cvt", 19.0)
        assert abs(t_cvt - t_e) < 0.03 * t_e  # "it reflects the lock-up condition"
        # before the change the overall ratio is the CVU's times the planetary's 2.5
        assert at(r, "overall", 5.45) == pytest.approx(R3_LOW * at(r, "ratio_map", 5.45), rel=3e-3)


@needs_cc
def test_speed_reached_and_methods_agree(runs):
    v = {k: at(r, "speed_kmh", 19.0) for k, r in runs.items()}
    assert 140.0 < v["rk4"] < 155.0  # the seed's 0-150 km/h
    assert v["rk4"] == pytest.approx(v["dopri5"], abs=0.05)


@needs_cc
def test_torque_trends_of_figure_6(runs):
    r = runs["rk4"]
    t = r.time
    early = (t > 0.3) & (t < 1.2)
    assert np.all(np.diff(r["engine_torque.tau"][early]) > 0)  # engine torque rises
    assert at(r, "T_cvt", 1.19) < 0.8 * np.max(r["T_cvt"][t < 1.2])  # CVT output falls
    steady = (t > 1.5) & (t < 5.4)
    t_e = r["engine_torque.tau"][steady]
    assert np.max(t_e) - np.min(t_e) < 0.06 * np.mean(t_e)  # engine torque steady
    assert at(r, "T_cvt", 5.4) < 0.6 * at(r, "T_cvt", 1.5)  # CVT output torque declines


@needs_cc
def test_clutch_change_transients_in_roller_and_output_toroid(runs):
    for r in runs.values():
        assert [e[1:] for e in r.events] == [("C2", "free", "backward"),
                                            ("C1", "stuck", "backward"),
                                            ("C1", "backward", "free"),
                                            ("C2", "backward", "stuck")]
        assert r.events[0][0] == pytest.approx(5.5, abs=1e-9)
        assert r.events[-1][0] < 5.8
        t = r.time
        # output toroid over carrier speed: 2.5 on clutch 1, 1 on clutch 2
        assert at(r, "toroid_out.w", 5.45) / at(r, "carrier.w", 5.45) == \
            pytest.approx(R3_LOW, rel=2e-3)
        assert at(r, "toroid_out.w", 6.5) / at(r, "carrier.w", 6.5) == pytest.approx(1, rel=2e-3)
        # the films' slip (speed beside the kinematic one) rings at the change
        ratio = r["ratio_map"]
        r1 = 2 * R0 / (R_ROLL * (1 + ratio))
        slip_roller = r["roller.w"] - r1 * r["toroid_in.w"]
        slip_out = r["toroid_out.w"] - r["roller.w"] / (r1 * ratio)
        before, change = (t > 4.5) & (t < 5.49), (t > 5.5) & (t < 6.2)
        for slip in (slip_roller, slip_out):
            assert np.ptp(slip[change]) > 20 * np.ptp(slip[before])
        # both speeds rise from 1.2 to 5.5 s (the seed's instability remark)
        for name in ("roller.w", "toroid_out.w"):
            assert at(r, name, 5.45) > 1.5 * at(r, name, 1.25)


def _acceleration_jump(r, name, t0=1.2, h=0.02):
    k0 = (r.time >= t0 - h) & (r.time <= t0)
    k1 = (r.time >= t0) & (r.time <= t0 + h)
    return (np.polyfit(r.time[k1], r[name][k1], 1)[0]
            - np.polyfit(r.time[k0], r[name][k0], 1)[0])


def ratio_map(t: float, n_b: float = 2.0) -> float:
    """The header's CVU ratio map, pieces A and B (0-5.5 s)."""
    if t < 1.2:
        return 2 - R_A * (t / 1.2) ** 1.5
    return 0.6 + (2 - R_A - 0.6) * ((5.5 - t) / 4.3) ** n_b


def test_the_table_is_the_headers_map():
    text = (STDLIB / "seed003_htcvt.ptm").read_text()
    rows = text[text.index("table R_map = ["):].split("]")[0].split("[")[1]
    for row in rows.split(";"):
        t, value = row.split(",")
        t = float(t.strip().removesuffix(" s"))
        if t < 5.5:
            assert float(value) == pytest.approx(ratio_map(t), abs=1e-6), t


def smooth_variant(tmp_path):
    """The model with piece B's exponent 4.03125: it meets piece A with the same slope."""
    text = (STDLIB / "seed003_htcvt.ptm").read_text()
    head, rest = text.split("table R_map = [", 1)
    rows, tail = rest.split("]", 1)
    new = []
    for row in rows.split(";"):
        t_text, value = row.split(",")
        t = float(t_text.strip().removesuffix(" s"))
        new.append(f"{t_text}, {ratio_map(t, 4.03125):.6f}" if t < 5.5 else row)
    path = tmp_path / "smooth.ptm"
    path.write_text(head + "table R_map = [" + ";".join(new) + "]" + tail)
    return ptmc.load(str(path))


@needs_cc
def test_roughness_at_1_2_s_comes_from_the_kinked_map(model, tmp_path):
    kinked = model.simulate(1.4, backend="c", dt_out=1e-3, **RK4)
    smooth = smooth_variant(tmp_path).simulate(1.4, backend="c", dt_out=1e-3, **RK4)
    n_b, r12 = 2, 2 - R_A
    d_rate = 1.5 * R_A / 1.2 - n_b * (r12 - 0.6) / 4.3  # the map's slope jump [1/s]
    assert _acceleration_jump(kinked, "cvu_ratio") == pytest.approx(d_rate, rel=0.05)
    assert abs(_acceleration_jump(smooth, "cvu_ratio")) < 0.05 * d_rate
    # with the engine's acceleration continuous, w_out = w_e/R and w_roller = R1(R) w_e jump
    w_e = at(kinked, "engine.w", 1.2)
    expected = {"toroid_out.w": -w_e * d_rate / r12**2,
                "roller.w": -w_e * 2 * R0 / R_ROLL * d_rate / (1 + r12) ** 2}
    for name, jump in expected.items():
        assert _acceleration_jump(kinked, name) == pytest.approx(jump, rel=0.12)
        assert abs(_acceleration_jump(smooth, name)) < 0.3 * abs(jump)


@needs_cc
def test_backends_agree(model):
    py = model.simulate(0.1, backend="python", dt_out=0.01, **RK4)
    c = model.simulate(0.1, backend="c", dt_out=0.01, **RK4)
    for name in ("engine.w", "roller.w", "toroid_out.w", "T_cvt", "speed_kmh"):
        scale = np.max(np.abs(c[name]))
        np.testing.assert_allclose(py[name], c[name], rtol=0, atol=1e-9 * scale)


@needs_cc
def test_runs_from_the_cli_in_both_backends(tmp_path):
    columns = {}
    for backend in ("python", "c"):
        out = tmp_path / f"{backend}.csv"
        result = run_ptmc("simulate", "stdlib:seed003_htcvt", "--t-end", "0.05", "--method", "rk4",
                          "--dt", "4e-4", "--dt-out", "0.01", "--backend", backend, "-q",
                          "-o", out)
        assert result.returncode == 0, result.stderr
        columns[backend] = read_csv(out)
    for name in ("engine.w", "toroid_out.w"):
        scale = np.max(np.abs(columns["c"][name]))
        np.testing.assert_allclose(columns["python"][name], columns["c"][name], rtol=0,
                                   atol=1e-9 * scale)


def test_docs_show_the_seed_models_with_their_plots():
    text = (STDLIB.parent / "docs" / "seeds.md").read_text()
    for name in ("seed000_at_shift", "seed000_cvt", "seed003_htcvt"):
        assert f"({name}.png)" in text and f"`{name}`" in text
        assert (STDLIB.parent / "docs" / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
