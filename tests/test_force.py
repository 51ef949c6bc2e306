"""The ``force`` source, the translational twin of ``torque``: F on a mass (reacting on
ground) or between two masses, an expression of time and of MASS.x, MASS.v; its .tau is F
[N]; both backends."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

import ptmc
from ptmc.runtime.cbackend import compiler_command

BACKENDS = ["python", pytest.param("c", marks=pytest.mark.skipif(
    shutil.which(compiler_command()[0]) is None, reason="no C compiler (set CC)"))]

MODEL = """\
mass a m = 2 kg
mass b m = 3 kg
force push at a = 12 N
force pull a -- b = 6 N*s/m * (a.v - b.v) + 1 N/m * (a.x - b.x)
initial b v = 1 m/s
"""


@pytest.mark.parametrize("backend", BACKENDS)
def test_force_sources_move_masses(backend, write_model):
    run = ptmc.load(str(write_model(MODEL))).simulate(2.0, backend=backend, dt_out=0.1,
                                                      rtol=1e-11, atol=1e-12)
    t = run.time
    # the centre of mass sees only the external 12 N: p(t) = 3 kg*m/s + 12 N * t
    np.testing.assert_allclose(2 * run["a.v"] + 3 * run["b.v"], 3 + 12 * t, rtol=1e-10)
    np.testing.assert_allclose(run["push.tau"], 12.0, rtol=0, atol=0)
    pull = 6 * (run["a.v"] - run["b.v"]) + (run["a.x"] - run["b.x"])
    np.testing.assert_allclose(run["pull.tau"], pull, rtol=1e-12, atol=1e-12)
    assert run.units["push.tau"] == "N" and run.units["a.x"] == "m"
    e = run.energies  # the work of both forces is the kinetic energy gained
    np.testing.assert_allclose(e["kinetic"] - e["kinetic"][0], e["input"], rtol=1e-9,
                               atol=1e-9)
