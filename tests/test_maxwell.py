"""An element with a continuous state, in both backends: the ``maxwell`` element (spring k
and damper c in series, its spring twist z the state) against the closed-form solution of
the linear system it makes with one inertia, its energy balance, and the refusal of free
vibration, which its state makes impossible over the node angles."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import scipy.linalg

import ptmc
from ptmc.core.errors import ModelError
from ptmc.runtime.cbackend import compiler_command

from support import run_ptmc

TIGHT = {"rtol": 1e-11, "atol": 1e-13}
BACKENDS = ["python", pytest.param("c", marks=pytest.mark.skipif(
    shutil.which(compiler_command()[0]) is None, reason="no C compiler (set CC)"))]

MAXWELL = """\
model maxwell_chain
param k = 200 N*m/rad
param c = 4 N*m*s/rad
inertia a J = 0.5 kg*m^2
maxwell m a -- ground k = k, c = c, z0 = 0.01 rad
initial a w = 10 rad/s
"""

J, K, C, Z0, W0 = 0.5, 200.0, 4.0, 0.01, 10.0


@pytest.fixture(params=BACKENDS)
def maxwell(request, write_model):
    model = ptmc.load(str(write_model(MAXWELL)))
    return model.simulate(1.0, backend=request.param, dt_out=1e-3, **TIGHT)


def test_maxwell_state_follows_its_closed_form(maxwell):
    """x = (θ, ω, z): θ̇ = ω, Jω̇ = −kz, ż = ω − (k/c)z, so x(t) = exp(A t) x(0)."""
    A = np.array([[0, 1, 0], [0, 0, -K / J], [0, 1, -K / C]])
    exact = np.array([scipy.linalg.expm(A * t) @ [0, W0, Z0] for t in maxwell.time])
    assert np.max(np.abs(maxwell["a.w"] - exact[:, 1])) <= 1e-9 * W0
    assert np.max(np.abs(maxwell["m.z"] - exact[:, 2])) <= 1e-9 * W0
    assert np.max(np.abs(maxwell["a.phi"] - exact[:, 0])) <= 1e-9
    np.testing.assert_allclose(maxwell["m.tau"], K * maxwell["m.z"], rtol=0, atol=1e-12)
    assert maxwell.units["m.z"] == "rad"


def test_maxwell_energy_balance(maxwell):
    """Kinetic + ½kz² falls by exactly what the damper dissipates, ∫(kz)²/c dt."""
    e = maxwell.energies
    assert e["potential"][0] == pytest.approx(K * Z0**2 / 2, rel=1e-14)
    stored = e["kinetic"] + e["potential"]
    assert np.max(np.abs(stored[0] - stored - e["dissipated"])) <= 1e-9 * stored[0]
    assert e["dissipated"][-1] > 0.5 * stored[0]  # it really damps


def test_backends_agree_on_the_state(write_model):
    model = ptmc.load(str(write_model(MAXWELL)))
    if shutil.which(compiler_command()[0]) is None:
        pytest.skip("no C compiler")
    py, c = (model.simulate(1.0, backend=b, dt_out=1e-2, **TIGHT) for b in ("python", "c"))
    np.testing.assert_allclose(py["m.z"], c["m.z"], rtol=0, atol=1e-11)


def test_free_vibration_refuses_a_state_it_cannot_represent(write_model):
    model = ptmc.load(str(write_model(MAXWELL)))
    with pytest.raises(ModelError, match="no free-vibration analysis with maxwell 'm'"):
        model.modes()
    result = run_ptmc("modes", str(write_model(MAXWELL)))
    assert result.returncode == 1
    assert "model.ptm:5:1: error: no free-vibration analysis" in result.stderr
    assert "Traceback" not in result.stderr
