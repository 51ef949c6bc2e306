"""Seed 000's automatic transmission (stdlib seed000_at_shift): a Ravigneaux set in four
forward gear states and park, and the 2->3 band-to-clutch upshift in both backends.

References written here independently of the model: the Willis equations of the
Ravigneaux set solved by hand for each state's ratio, the park mode of the wheels on the
drive shafts, the torque-phase statics of the gear set, and the friction work ∫|τ·ω_rel| dt.
"""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

import ptmc
from ptmc.runtime.cbackend import compiler_command
from ptmc.runtime.results import read_csv

from support import run_ptmc

HAS_CC = shutil.which(compiler_command()[0]) is not None
needs_cc = pytest.mark.skipif(not HAS_CC, reason="no C compiler")
ZSS, ZSL, ZR, FINAL = 30, 36, 72, 3.9
I1 = ZR / ZSS                                      # carrier held
I2 = ZR * (ZSL + ZSS) / (ZSS * (ZSL + ZR))         # large sun held
I3 = 1.0                                           # small sun and carrier coupled
I4 = ZR / (ZSL + ZR)                               # carrier in, large sun held
T_SHIFT, T_RAMP, CAP_B2, CAP_C3 = 0.5, 0.3, 500.0, 400.0


@pytest.fixture(scope="module")
def model():
    return ptmc.load("stdlib:seed000_at_shift")


@pytest.fixture(scope="module")
def runs(model):
    backends = ["python"] + (["c"] if HAS_CC else [])
    return {b: model.simulate(1.5, backend=b, dt_out=5e-4, rtol=1e-8, atol=1e-10)
            for b in backends}


@pytest.mark.parametrize("state, ratio", [("first", I1), ("second", I2), ("third", I3),
                                          ("fourth", I4)])
def test_ratio_of_each_gear_state(model, state, ratio):
    rigid = model.modes(state=state)[0]
    assert rigid.frequency_hz == 0.0
    shape = rigid.shape
    assert shape["engine"] == pytest.approx(shape["turbine"], rel=1e-12)
    assert shape["turbine"] / shape["wheels"] == pytest.approx(ratio * FINAL, rel=1e-12)


def test_park_holds_the_ring_and_the_vehicle_rocks_on_the_drive_shafts(model):
    modes = model.modes(state="park")
    rigid = [m for m in modes if m.frequency_hz == 0.0]
    assert len(rigid) == 2 and all(m.shape["wheels"] == 0.0 for m in rigid)
    elastic = [m.frequency_hz for m in modes if m.frequency_hz > 0.0]
    j_vehicle = 2.4 + 1500 * 0.31**2
    assert min(elastic) == pytest.approx(math.sqrt(12000 / j_vehicle) / (2 * math.pi),
                                         rel=1e-9)


def test_check_shows_one_dof_fewer_once_the_clutch_locks():
    result = run_ptmc("check", "stdlib:seed000_at_shift")
    assert result.returncode == 0, result.stderr
    out = result.stdout
    assert "second (3 DOF)" in out and "shift (4 DOF)" in out and "third (3 DOF)" in out
    assert "park (4 DOF)" in out


def test_handover_event_sequence(runs):
    for r in runs.values():
        assert [e[1:] for e in r.events] == [("C3", "free", "backward"),
                                            ("B2", "stuck", "backward"),
                                            ("C3", "backward", "stuck"),
                                            ("B2", "backward", "free")]
        t = [e[0] for e in r.events]
        assert t[0] == pytest.approx(T_SHIFT, abs=1e-9)
        assert T_SHIFT < t[1] < t[2] < T_SHIFT + T_RAMP  # torque phase, inertia phase
        assert t[3] == pytest.approx(T_SHIFT + T_RAMP, abs=1e-9)  # the band's capacity is 0
        # the band lets go at its stick limit, 1.2 times its falling capacity
        k = int(np.searchsorted(r.time, t[1]))
        limit = 1.2 * CAP_B2 * (1 - (t[1] - T_SHIFT) / T_RAMP)
        assert abs(r["B2.tau"][k]) == pytest.approx(limit, rel=1e-6)
        after = r.time > t[2] + 1e-6
        np.testing.assert_allclose(r["ratio"][after], I3, rtol=1e-9)
        assert np.all(np.abs(r["ratio"][r.time < T_SHIFT] - I2) < 1e-9)


def test_output_torque_dip_of_the_torque_phase(runs):
    r = runs["python"]
    t_release = r.events[1][0]
    before = float(np.interp(T_SHIFT, r.time, r["T_out"]))
    phase = (r.time > T_SHIFT) & (r.time < t_release)
    # the ring torque follows the gear set's statics with the large sun held:
    # T_ring = (T_in - T_C3)·i2 + T_C3·i4 (T_in the torque into the turbine)
    ring = r["final_drive.tau"][phase] / FINAL
    statics = (r["lockup.tau"][phase] - r["C3.tau"][phase]) * I2 + r["C3.tau"][phase] * I4
    # (within the torque that accelerates the set members and the turbine)
    assert np.max(np.abs(ring - statics)) < 0.05 * before / FINAL
    assert np.min(statics) < 0.1 * before / FINAL  # the set passes almost nothing on
    assert np.min(r["T_out"][phase]) < 0.2 * before  # the dip
    # after the shift the output torque swings about the third-gear level (shuffle)
    late = r.time > 1.0
    assert np.mean(r["T_out"][late]) == pytest.approx(before * I3 / I2, rel=0.2)


def test_energy_booked_in_band_and_clutch(runs):
    for r in runs.values():
        e = r.energies
        slip = {"B2": -r["large_sun.w"], "C3": r["carrier.w"] - r["turbine.w"]}
        for name, w_rel in slip.items():
            work = np.trapezoid(np.abs(r[f"{name}.tau"] * w_rel), r.time)
            assert e[f"dissipated.{name}"][-1] == pytest.approx(work, rel=2e-3)
        assert e["dissipated.C3"][-1] > 5 * e["dissipated.B2"][-1]
        stored = e["kinetic"] + e["potential"]
        balance = stored - stored[0] + e["dissipated"] - e["input"]
        assert np.max(np.abs(balance)) <= 1e-6 * e["kinetic"][0]


@pytest.mark.skipif(not HAS_CC, reason="no C compiler")
def test_backends_agree(runs):
    py, c = runs["python"], runs["c"]
    for a, b in zip(py.events, c.events, strict=True):
        assert abs(a[0] - b[0]) <= 1e-7
    np.testing.assert_allclose(py["T_out"], c["T_out"], rtol=0, atol=1e-5 * 2000)


@needs_cc
def test_runs_from_the_cli_in_both_backends(tmp_path):
    columns = {}
    for backend in ("python", "c"):
        out = tmp_path / f"{backend}.csv"
        result = run_ptmc("simulate", "stdlib:seed000_at_shift", "--t-end", "0.6",
                          "--method", "rk4", "--dt", "4e-4", "--dt-out", "0.01",
                          "--backend", backend, "-q", "-o", out)
        assert result.returncode == 0, result.stderr
        columns[backend] = read_csv(out)
    for name in ("engine.w", "T_out"):
        scale = np.max(np.abs(columns["c"][name]))
        np.testing.assert_allclose(columns["python"][name], columns["c"][name], rtol=0,
                                   atol=1e-9 * scale)
