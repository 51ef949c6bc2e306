"""Hardening: no silent wrong physics from the generated code, the integrators or the values.

Each test here failed on the code before the hardening work: a parameter named like a code
generator temporary, huge integers in the numpy module, negative physical constants,
divergent or non-finite simulations, an RK4 step that was silently capped, integration
failures that said neither when nor where.
"""

from __future__ import annotations

import re
import shutil

import numpy as np
import pytest

import ptmc
from ptmc.runtime.cbackend import compiler_command

from support import run_ptmc

HAVE_CC = shutil.which(compiler_command()[0]) is not None
BACKENDS = ["python", pytest.param("c", marks=pytest.mark.skipif(not HAVE_CC,
                                                                 reason="no C compiler"))]

# Names that the generators use for their own locals, arguments, helpers and metadata, and
# C keywords and macros: none of them may change what a model means.
RESERVED_LIKE = ["_x0", "_x1", "x0", "x1", "p", "q", "w", "out", "batch", "numpy", "mode",
                 "lam", "k", "fixed", "derive", "ptmc_model_", "cse", "int", "double",
                 "NAN", "HUGE_VAL", "_interp1", "MODEL", "N", "main", "result", "status"]

TEMPLATE = """\
model names
param {P0} = 2 kg*m^2
param {P1} = 3 N*m
param {P2} = 1 kg*m^2
param {P3} = 100 N*m/rad
param {P4} = 0.5 N*m*s/rad
param {P5} = 1 Hz
inertia {N0} J = {P0}
inertia {N1} J = {P2} * {P6} * {P7}
param {P6} = 1
param {P7} = 2
shaft {E0} {N0} -- {N1} k = {P3}, c = {P4}
torque {E1} at {N0} = {P1} * sin(2*pi*{P5} * t) + {P1} * cos(2*pi*{P5} * t)^2
probe {E2} = {N0}.w * {P6} - {N1}.phi * 1 rad/s
"""
SLOTS = ["P0", "P1", "P2", "P3", "P4", "P5", "P6", "P7", "N0", "N1", "E0", "E1", "E2"]


def _names_model(write_model, names: list[str], file: str):
    text = TEMPLATE.format(**dict(zip(SLOTS, names, strict=True)))
    # the later parameters are declared after their use: move them up
    lines = text.splitlines()
    order = lines[:7] + lines[9:11] + lines[7:9] + lines[11:]
    return ptmc.load(str(write_model("\n".join(order) + "\n", file)))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("shift", range(0, len(RESERVED_LIKE), 5))
def test_generated_names_never_collide_with_model_names(write_model, backend, shift):
    """A parameter called ``_x0`` once made the numpy module read a CSE temporary where the
    parameter was meant (and the C build fail): every generator-like name gives the same
    results as innocuous names."""
    names = [RESERVED_LIKE[(shift + i) % len(RESERVED_LIKE)] for i in range(len(SLOTS))]
    plain = [f"name{i}" for i in range(len(SLOTS))]
    odd = _names_model(write_model, names, "odd.ptm").simulate(1.0, backend=backend)
    ref = _names_model(write_model, plain, "plain.ptm").simulate(1.0, backend=backend)
    columns = [c for c in ref.columns]
    renamed = [c for c in odd.columns]
    assert len(columns) == len(renamed)
    for a, b in zip(renamed, columns, strict=True):
        np.testing.assert_allclose(odd[a], ref[b], rtol=1e-12, atol=1e-12, err_msg=a)
    # and the physics is real: the shaft passes torque (the motion is not identically 0)
    assert np.max(np.abs(ref[columns[1]])) > 0.1


@pytest.mark.parametrize("backend", BACKENDS)
def test_integers_beyond_int64_in_generated_code(write_model, backend):
    """1e19 N*m is an exact integer in SymPy; the numpy module overflowed on it."""
    model = ptmc.load(str(write_model("inertia a J = 1 kg*m^2\n"
                                      "torque d at a = 1e19 N*m * step(0.01 s)\n")))
    r = model.simulate(0.1, backend=backend, dt_out=0.05)
    assert r["a.w"][-1] == pytest.approx(1e19 * 0.09, rel=1e-12)
