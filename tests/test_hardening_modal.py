"""Hardening of the mass-matrix checks (against closed forms): an ill-conditioned but
positive definite mass matrix is valid (symbolic check, Python and C runtimes alike).
"""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

import ptmc
from ptmc.runtime.cbackend import compiler_command
from ptmc.runtime.system import MASS_PIVOT_TOLERANCE, mass_pivots

from support import run_ptmc

needs_cc = pytest.mark.skipif(shutil.which(compiler_command()[0]) is None,
                              reason="no C compiler (set CC)")
TWO_PI = 2 * math.pi


def _free(ptm: str, write_model, name: str = "model.ptm") -> str:
    return str(write_model(ptm, name))


# ---- ill-conditioned is not indefinite -------------------------------------------------

HEAVY_LIGHT = """\
inertia b J = 9999999999 kg*m^2
inertia c J = 1 g*m^2
shaft s b -- c k = 1000 N*m/rad
"""


def test_inertias_thirteen_decades_apart_are_valid_and_their_modes_right(write_model):
    Jb, Jc, k = 9999999999.0, 1e-3, 1000.0
    path = _free(HEAVY_LIGHT, write_model)
    assert run_ptmc("check", path).returncode == 0
    rigid, elastic = ptmc.load(path).modes()
    assert rigid.rigid and rigid.shape == pytest.approx({"b": 1.0, "c": 1.0}, rel=1e-12)
    assert elastic.frequency_hz == pytest.approx(
        math.sqrt(k * (Jb + Jc) / (Jb * Jc)) / TWO_PI, rel=1e-13)
    assert elastic.shape == pytest.approx({"b": -Jc / Jb, "c": 1.0}, rel=1e-9, abs=0)


@pytest.mark.parametrize("backend", ["python", pytest.param("c", marks=needs_cc)])
def test_simulating_inertias_thirteen_decades_apart(write_model, backend):
    """A torque τ on the light node c: ω_c = τt/J + τ J_b/(J J_c Ω) sin Ωt, J = J_b + J_c,
    Ω² = k J/(J_b J_c)."""
    Jb, Jc, k, tau = 9999999999.0, 1e-3, 1000.0, 1.0
    model = ptmc.load(_free(HEAVY_LIGHT + "torque drive at c = 1 N*m\n", write_model))
    results = model.simulate(0.01, backend=backend, dt_out=0.005, rtol=1e-10, atol=1e-12)
    J = Jb + Jc
    W = math.sqrt(k * J / (Jb * Jc))
    t = results["time"]
    want = tau * t / J + tau * Jb / (J * Jc * W) * np.sin(W * t)
    np.testing.assert_allclose(results["c.w"], want, rtol=1e-6, atol=1e-9)
    # momentum: J_b ω_b + J_c ω_c = τ t (a linear invariant, kept by Runge-Kutta)
    np.testing.assert_allclose(Jb * results["b.w"] + Jc * results["c.w"], tau * t,
                               rtol=1e-9, atol=1e-15)


def test_mass_pivots_are_scale_invariant():
    heavy_light = np.diag([1e10, 1e-3])
    assert mass_pivots(heavy_light[None])[0] == -1
    assert mass_pivots((heavy_light * 1e-290)[None])[0] == -1
    # the old rule (eigenvalues against 1e-12 of the largest) rejected exactly this
    assert np.linalg.eigvalsh(heavy_light).min() <= 1e-12 * 1e10
    batch = np.array([heavy_light, [[1.0, 1.0], [1.0, 1.0]], [[1.0, 0.0], [0.0, 0.0]],
                      [[2.0, 0.0], [0.0, -1.0]], [[np.nan, 0.0], [0.0, 1.0]]])
    assert mass_pivots(batch).tolist() == [-1, 1, 1, 1, 0]
    # a pivot just above the tolerance of its own diagonal entry passes, one below fails
    for factor, bad in ((4.0, -1), (0.25, 1)):
        x = math.sqrt(1 - factor * MASS_PIVOT_TOLERANCE)
        M = np.array([[1e8, x * 1e3], [x * 1e3, 1e-2]])
        assert mass_pivots(M[None])[0] == bad


def test_a_genuinely_ill_conditioned_mass_matrix_names_its_nodes(write_model):
    """A carrier 1e14 times heavier than sun and ring, in the coordinates sun and ring:
    their relative motion carries less than 1e-12 of their inertia there."""
    text = ("inertia sun J = 1e-5 kg*m^2\ninertia carrier J = 1e9 kg*m^2\n"
            "inertia ring J = 1e-5 kg*m^2\nplanetary p sun -- carrier -- ring zs = 30, zr = 90\n"
            "shaft s sun -- ground k = 1000 N*m/rad\n")
    result = run_ptmc("check", _free(text + "keep sun, ring\n", write_model, "kept.ptm"))
    assert result.returncode == 1
    first = result.stderr.splitlines()[0]
    assert first.endswith(":1:1: error: in state 'default' the mass matrix is singular or too "
                          "ill-conditioned for double precision: a motion of 'sun', 'ring' "
                          "carries less than 1e-12 of their inertia in the coordinates sun, "
                          "ring (other coordinates, chosen with 'keep', may resolve it)")
    # with the carrier as a coordinate the same model is fine
    assert run_ptmc("check", _free(text, write_model)).returncode == 0
