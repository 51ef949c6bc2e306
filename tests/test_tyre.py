"""The LuGre ``tyre`` (seed 002 eq. 22): its steady-state force at constant slip against
the closed form (g(v_r)·sign(v_r) + σ2·v_r)·F_z, the small-slip stiffness σ0·F_z in the
matrices, a launch from rest that transfers the drive force without chattering (no
warnings, few rejected steps), its energy balance, both backends and its located errors."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

import ptmc
from ptmc.core.errors import ModelError
from ptmc.runtime.cbackend import compiler_command

HAS_CC = shutil.which(compiler_command()[0]) is not None
BACKENDS = ["python", pytest.param("c", marks=pytest.mark.skipif(
    not HAS_CC, reason="no C compiler (set CC)"))]
TIGHT = {"rtol": 1e-10, "atol": 1e-12}

R, FZ, S0, S1, S2, MU_C, MU_S, V_S, EXP = 0.3, 3700.0, 181.0, 0.7, 0.0018, 0.8, 1.0, 3.5, 0.6
TYRE = ("tyre tyr wheel -- car r = 0.3 m, fz = 3700 N, sigma0 = 181 / 1 m, sigma1 = 0.7 s/m, "
        "sigma2 = 0.0018 s/m, mu_c = 0.8, mu_s = 1.0, v_s = 3.5 m/s, exponent = 0.6")


def g(v_r: float) -> float:
    return MU_C + (MU_S - MU_C) * np.exp(-abs(v_r / V_S) ** EXP)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("slip", [0.5, -2.0])
def test_steady_state_force_at_constant_slip(backend, slip, write_model):
    """The wheel turns at a prescribed speed, the (huge) mass keeps its speed: v_r is
    constant and z settles at g·sign(v_r)/σ0."""
    v = 20.0
    text = f"""\
inertia wheel J = 1 kg*m^2
mass car m = 1e12 kg
{TYRE}
speed spin at wheel = {(v + slip) / R!r} rad/s
initial car v = {v} m/s
"""
    run = ptmc.load(str(write_model(text))).simulate(2.0, backend=backend, dt_out=0.5, **TIGHT)
    expected = (g(slip) * np.sign(slip) + S2 * slip) * FZ
    assert run["tyr.force"][-1] == pytest.approx(expected, rel=1e-9)
    assert run["tyr.z"][-1] == pytest.approx(g(slip) * np.sign(slip) / S0, rel=1e-9)
    assert run["tyr.tau"][-1] == pytest.approx(R * expected, rel=1e-9)
    assert run.units["tyr.z"] == "m" and run.units["tyr.force"] == "N"


LAUNCH = f"""\
model tyre_launch
inertia wheel J = 1.2 kg*m^2
mass car m = 1500 kg
{TYRE}
torque drive at wheel = 900 N*m * ramp(0 s, 0.2 s)
"""


def test_small_slip_stiffness_is_sigma0_fz(write_model):
    model = ptmc.load(str(write_model(LAUNCH)))
    m = model.matrices()
    assert m.coordinates == ("wheel", "car")
    K = np.array(m.K, dtype=float)
    np.testing.assert_allclose(K, S0 * FZ * np.array([[R**2, -R], [-R, 1]]), rtol=1e-14)
    C = np.array(m.C, dtype=float)
    np.testing.assert_allclose(C, (S1 + S2) * FZ * np.array([[R**2, -R], [-R, 1]]),
                               rtol=1e-14)
    f = [x.natural_frequency_hz for x in model.modes() if x.natural_frequency_hz]
    # ½·σ0·F_z·(r θ − x)²: ω² = σ0·F_z·(r²/J + 1/m) (damping ∝ stiffness: proportional)
    expected = np.sqrt(S0 * FZ * (R**2 / 1.2 + 1 / 1500)) / (2 * np.pi)
    assert f[0] == pytest.approx(expected, rel=1e-9)


def test_launch_from_rest_without_chattering(write_model):
    model = ptmc.load(str(write_model(LAUNCH)))
    runs = {b: model.simulate(3.0, backend=b, dt_out=0.01, **TIGHT)
            for b in ["python"] + (["c"] if HAS_CC else [])}
    for run in runs.values():
        assert run.warnings == [] and run.events == []
        assert run.metadata["rejected"] < run.metadata["steps"]  # no step-size collapse
        e = run.energies
        balance = e["kinetic"] + e["potential"] + e["dissipated"] - e["input"]
        assert np.max(np.abs(balance)) <= 1e-8 * e["input"][-1]
        # after the ramp the tyre passes the drive force on, F = (T/r)·m/(m + J/r²), below
        # μ_s·F_z: the bristles hold it in pre-sliding (z < g(0)/σ0, slip ≈ 0, rolling)
        late = run.time > 1.0
        force = 900 / R * 1500 / (1500 + 1.2 / R**2)
        np.testing.assert_allclose(run["tyr.force"][late], force, rtol=1e-6)
        slip = R * run["wheel.w"][late] - run["car.v"][late]
        assert np.max(np.abs(slip)) < 1e-6
        assert np.all(run["tyr.z"][late] < MU_S / S0)
        assert run["car.v"][-1] > 5.0
    if "c" in runs:
        np.testing.assert_allclose(runs["python"]["car.v"], runs["c"]["car.v"], rtol=1e-8,
                                   atol=1e-10)


def test_tyre_joins_a_wheel_and_a_mass(write_model):
    text = LAUNCH.replace("tyre tyr wheel -- car", "tyre tyr car -- wheel")
    with pytest.raises(ModelError, match=r"model.ptm:4:10: error: tyre 'tyr' needs an "
                                         r"inertia \(a rotational node\) here; 'car' is a mass"):
        ptmc.load(str(write_model(text)))
    with pytest.raises(ModelError, match="tyre 'tyr' needs 'mu_c'"):
        ptmc.load(str(write_model(LAUNCH.replace("mu_c = 0.8, ", ""))))
