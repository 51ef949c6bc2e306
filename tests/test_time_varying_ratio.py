"""A time-varying rigid constraint, in both backends: a gear whose ratio is a table of time,
against the exact speed that conservation of energy gives, its energy balance with a
source, and its frozen matrices and modes (``--at``)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

import ptmc
from ptmc.core.errors import UsageError
from ptmc.runtime.cbackend import compiler_command

from support import run_ptmc

TIGHT = {"rtol": 1e-11, "atol": 1e-13}
BACKENDS = ["python", pytest.param("c", marks=pytest.mark.skipif(
    shutil.which(compiler_command()[0]) is None, reason="no C compiler (set CC)"))]

VARIATOR = """\
model ratio_of_time
table n_of_t = [0 s, 2; 1 s, 1]
inertia a J = 0.2 kg*m^2
inertia b J = 1 kg*m^2
free a
gear g a -- b ratio = n_of_t(t)
initial a w = 20 rad/s
"""


def ratio(t):
    return np.interp(t, [0.0, 1.0], [2.0, 1.0])


@pytest.fixture(params=BACKENDS)
def varying(request, write_model):
    model = ptmc.load(str(write_model(VARIATOR)))
    return model.simulate(1.5, backend=request.param, dt_out=1e-3, **TIGHT)


def test_speed_ratio_follows_the_table_exactly(varying):
    """Exactly up to the integration tolerance: the row holds at the velocity level through
    the accelerations, so the speeds drift from it no more than the integrator's error."""
    np.testing.assert_allclose(varying["a.w"] / varying["b.w"], ratio(varying.time),
                               rtol=10 * TIGHT["rtol"])


def test_time_varying_ratio_is_workless(varying):
    """The velocity-level row ω_a = n(t)·ω_b exerts Gᵀλ with power λ·Gω = 0: the kinetic
    energy stays ½(J_a n² + J_b)ω_b² = E0, so ω_b = √(2E0/(J_a n(t)² + J_b)) exactly."""
    e0 = 0.5 * 0.2 * 20.0**2 + 0.5 * 1.0 * 10.0**2
    exact = np.sqrt(2 * e0 / (0.2 * ratio(varying.time) ** 2 + 1.0))
    assert np.max(np.abs(varying["b.w"] - exact)) <= 1e-9 * exact[0]
    kinetic = varying.energies["kinetic"]
    assert np.max(np.abs(kinetic - e0)) <= 1e-9 * e0
    # the gear passes −n·λ to b: the power on b, τ_b·ω_b, is what changes b's energy
    power_b = varying["g.tau"] * varying["b.w"]
    dEb = np.gradient(0.5 * varying["b.w"] ** 2, varying.time)
    inside = (varying.time > 0.01) & (varying.time < 0.99)
    np.testing.assert_allclose(power_b[inside], dEb[inside], rtol=1e-4, atol=1e-6)


def test_energy_balance_with_a_source_through_a_varying_ratio(write_model):
    text = VARIATOR.replace("free a",
                            "damper d b -- ground c = 0.3 N*m*s/rad\ntorque T at a = 5 N*m")
    r = ptmc.load(str(write_model(text))).simulate(1.5, backend="python", **TIGHT)
    e = r.energies
    balance = e["kinetic"] - e["kinetic"][0] + e["dissipated"] - e["input"]
    assert np.max(np.abs(balance)) <= 1e-8 * e["input"][-1]
    np.testing.assert_allclose(r["a.w"] / r["b.w"], ratio(r.time), rtol=10 * TIGHT["rtol"])


def test_frozen_matrices_and_modes(write_model):
    springy = VARIATOR.replace("free a", "spring s b -- ground k = 500 N*m/rad")
    path = str(write_model(springy))
    model = ptmc.load(path)
    with pytest.raises(UsageError, match="varies in time .*gear 'g'.*--at T"):
        model.matrices()
    for t, n in ((0.0, 2.0), (0.25, 1.75), (3.0, 1.0)):
        m = model.matrices(at=t)
        M = np.array(m.M.evalf(), dtype=float)
        np.testing.assert_allclose(M, [[1.0 + 0.2 * n**2]] if m.coordinates == ("b",)
                                   else [[0.2 + 1.0 / n**2]], rtol=1e-14)
        fixed = ptmc.load(str(write_model(springy.replace("n_of_t(t)", repr(n)), "fixed.ptm")))
        assert model.modes(at=t)[0].frequency_hz == pytest.approx(
            fixed.modes()[0].frequency_hz, rel=1e-13)
    result = run_ptmc("modes", path)
    assert result.returncode != 0 and "--at T" in result.stderr
    assert "Traceback" not in result.stderr
    result = run_ptmc("modes", path, "--at", "0.5")
    assert result.returncode == 0, result.stderr
    f = np.sqrt(500 / (1.0 + 0.2 * 1.5**2)) / (2 * np.pi)
    assert f"{f:.6g}" in result.stdout
