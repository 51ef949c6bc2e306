"""Seed 000's half-toroidal CVT (stdlib seed000_cvt): both regimes as gear states, modes at
frozen contact ratios, the film matrices in the seed's clockwise roller coordinate, the sign
rule (the roller turns opposite to the toroids) and the low -> high regime change.

References written here: the contact kinematics R1 = 2 r0/(r_roll (1 + R)),
R2 = r_roll (1 + R)/(2 r0 R) at the table's R(T), the film element k [[R1², R1], [R1, 1]]
(all signs positive, seed 000 table 3), the planetary's 1 + 60/40 and the final drive.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

import ptmc
from ptmc.runtime.cbackend import compiler_command
from ptmc.runtime.results import read_csv

from support import run_ptmc

HAS_CC = shutil.which(compiler_command()[0]) is not None
needs_cc = pytest.mark.skipif(not HAS_CC, reason="no C compiler")
R0, R_ROLL, K_FILM, K_INPUT, FINAL, R3_LOW = 0.06, 0.04, 8000.0, 6000.0, 4.1, 2.5
TABLE = ([0, 2.0, 2.15, 2.4, 4.0], [2.0, 0.6, 1.8, 1.5, 1.3])
RK4 = {"method": "rk4", "dt": 4e-4}


def contact_ratios(t: float) -> tuple[float, float, float]:
    ratio = float(np.interp(t, *TABLE))
    r1 = 2 * R0 / (R_ROLL * (1 + ratio))
    return ratio, r1, 1 / (r1 * ratio)


@pytest.fixture(scope="module")
def model():
    return ptmc.load("stdlib:seed000_cvt")


@pytest.fixture(scope="module")
def run(model):
    if not HAS_CC:
        pytest.skip("no C compiler")
    return model.simulate(3.0, backend="c", dt_out=0.005, **RK4)


def test_both_regimes_are_states():
    result = run_ptmc("check", "stdlib:seed000_cvt")
    assert result.returncode == 0, result.stderr
    assert "states: low (7 DOF), high (7 DOF)" in result.stdout


@pytest.mark.parametrize("state, t", [("low", 1.0), ("high", 3.0)])
def test_frozen_film_matrices_have_the_seeds_positive_signs(model, state, t):
    m = model.matrices(state, at=t)
    k = m.numeric()["K"]
    i = {name: n for n, name in enumerate(m.coordinates)}
    _, r1, r2 = contact_ratios(t)
    tin, rol, tout = i["toroid_in"], i["roller"], i["toroid_out"]
    assert k[tin, rol] == pytest.approx(K_FILM * r1, rel=1e-12)  # +k R1, not -k R1
    assert k[rol, tout] == pytest.approx(K_FILM * r2, rel=1e-12)
    assert k[tin, tin] == pytest.approx(K_INPUT + K_FILM * r1**2, rel=1e-12)
    assert k[rol, rol] == pytest.approx(K_FILM * (1 + r2**2), rel=1e-12)


@pytest.mark.parametrize("state, t, r3", [("low", 0.5, R3_LOW), ("low", 1.5, R3_LOW),
                                          ("high", 3.0, 1.0)])
def test_modes_at_frozen_ratios_and_the_sign_rule(model, state, t, r3):
    modes = model.modes(state, at=t)
    rigid = modes[0]
    assert rigid.frequency_hz == 0.0
    s = rigid.shape
    ratio, r1, r2 = contact_ratios(t)
    assert s["roller"] / s["toroid_in"] == pytest.approx(-r1, rel=1e-9)  # opposite
    assert s["toroid_out"] / s["roller"] == pytest.approx(-r2, rel=1e-9)
    assert s["toroid_in"] / s["toroid_out"] == pytest.approx(ratio, rel=1e-9)
    assert s["toroid_out"] / s["wl"] == pytest.approx(r3 * FINAL, rel=1e-9)


def test_modes_follow_the_frozen_ratio(model):
    def top(t):
        return max(m.frequency_hz for m in model.modes("low", at=t))
    assert top(0.5) != pytest.approx(top(1.5), rel=1e-3)
    assert run_ptmc("modes", "stdlib:seed000_cvt", "--state", "high", "--at", "3").returncode == 0
    refused = run_ptmc("modes", "stdlib:seed000_cvt")
    assert refused.returncode != 0 and "--at" in refused.stderr
    assert "Traceback" not in refused.stderr


@needs_cc
def test_roller_turns_opposite_to_the_toroids(run):
    moving = run.time > 0.02
    assert np.all(run["roller.w"][moving] < 0)
    assert np.all(run["toroid_in.w"][moving] > 0) and np.all(run["toroid_out.w"][moving] > 0)


@needs_cc
def test_regime_change_by_the_schedule(run):
    assert [e[1:] for e in run.events] == [("LVC", "engaged", "disengaged"),
                                          ("HVC", "disengaged", "armed"),
                                          ("HVC", "armed", "engaged")]
    assert run.events[0][0] == run.events[1][0] == pytest.approx(2.0, abs=1e-9)
    t_sync = run.events[2][0]
    assert 2.0 < t_sync < 2.15
    assert run.energies["dissipated.HVC"][-1] == 0.0  # engaged in synchronism
    def ratio_at(t):
        return float(np.interp(t, run.time, run["toroid_out.w"])
                     / np.interp(t, run.time, run["carrier.w"]))
    assert ratio_at(1.9) == pytest.approx(R3_LOW, rel=1e-9)
    assert ratio_at(2.5) == pytest.approx(1.0, rel=1e-9)
    # the engine's speed over the propeller's is the contact ratio times the regime's
    for t, r3 in ((1.0, R3_LOW), (2.9, 1.0)):
        overall = float(np.interp(t, run.time, run["overall"]))
        assert overall == pytest.approx(float(np.interp(t, *TABLE)) * r3, rel=2e-3)


@needs_cc
def test_backends_agree(model):
    py = model.simulate(0.1, backend="python", dt_out=0.01, **RK4)
    c = model.simulate(0.1, backend="c", dt_out=0.01, **RK4)
    for name in ("engine.w", "roller.w", "toroid_out.w", "propeller.tau"):
        scale = np.max(np.abs(c[name]))
        np.testing.assert_allclose(py[name], c[name], rtol=0, atol=1e-9 * scale)


@needs_cc
def test_runs_from_the_cli_in_both_backends(tmp_path):
    columns = {}
    for backend in ("python", "c"):
        out = tmp_path / f"{backend}.csv"
        result = run_ptmc("simulate", "stdlib:seed000_cvt", "--t-end", "0.05", "--method", "rk4",
                          "--dt", "4e-4", "--dt-out", "0.01", "--backend", backend, "-q",
                          "-o", out)
        assert result.returncode == 0, result.stderr
        columns[backend] = read_csv(out)
    for name in ("engine.w", "roller.w"):
        scale = np.max(np.abs(columns["c"][name]))
        np.testing.assert_allclose(columns["python"][name], columns["c"][name], rtol=0,
                                   atol=1e-9 * scale)
