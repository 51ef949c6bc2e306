"""The dead-zone backlash law (issue 9, item 8), ``lash_law = deadzone`` on a shaft and a
mesh, in both backends: the force on a prescribed motion against seed 002's eq. 30, a
free rattling pair's energy balance, the default law unchanged, and located errors."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

import ptmc
from ptmc.core.errors import ModelError
from ptmc.runtime.cbackend import compiler_command

TIGHT = {"rtol": 1e-11, "atol": 1e-13}
BACKENDS = ["python", pytest.param("c", marks=pytest.mark.skipif(
    shutil.which(compiler_command()[0]) is None, reason="no C compiler (set CC)"))]


def seed_002_eq_30(x, xdot, k, c, b):
    """F_m = k_m·f(X) + c_m·ḟ(X), with (seed 002, eq. 30, copied here)
    f(X) = X − b/2 for X > b/2, 0 for −b/2 < X < b/2, X + b/2 for X < −b/2, and
    ḟ(X) = Ẋ for X > b/2, 0 for −b/2 < X < b/2, Ẋ for X < −b/2."""
    f = np.where(x > b / 2, x - b / 2, np.where(x < -b / 2, x + b / 2, 0.0))
    fdot = np.where(np.abs(x) > b / 2, xdot, 0.0)
    return k * f + c * fdot


A, W = 0.02, 2 * math.pi * 3  # prescribed amplitude [rad] and angular frequency [rad/s]
SHAFT = """\
model rattle_shaft
inertia a J = 0.01 kg*m^2
shaft s a -- ground  k = 500 N*m/rad, c = 4 N*m*s/rad, lash = 0.01 rad{law}
angle drive at a = 0.02 rad * sine(3 Hz)
"""


@pytest.mark.parametrize("backend", BACKENDS)
def test_shaft_force_on_a_prescribed_motion_is_seed_002_eq_30(write_model, backend):
    """θ_a = A·sin(ωt): X = θ_a, Ẋ = Aω·cos(ωt); in contact the damping pulls as well
    (the torque takes both signs on each side)."""
    text = SHAFT.format(law=", lash_law = deadzone")
    r = ptmc.load(str(write_model(text))).simulate(1.0, backend=backend, dt_out=1e-3, **TIGHT)
    x, xdot = A * np.sin(W * r.time), A * W * np.cos(W * r.time)
    # rows at the contact events carry the mode after the change: compare the others
    rows = ~np.isin(r.time, [e[0] for e in r.events])
    expected = seed_002_eq_30(x, xdot, 500.0, 4.0, 0.01)
    np.testing.assert_allclose(r["s.tau"][rows], expected[rows], rtol=0, atol=1e-9)
    assert len(r.events) == 12  # in and out of contact on each side, three periods
    pos = rows & (x > 0.005)
    assert np.any(r["s.tau"][pos] < 0)  # it pulls: full damping in contact


@pytest.mark.parametrize("backend", BACKENDS)
def test_mesh_force_on_a_prescribed_motion_is_seed_002_eq_30(write_model, backend):
    """X = ra·θ_a − rb·θ_b on the line of action (b held), the torque on b is rb·F_m, with
    k_m = k·cos²β (β = 0 here)."""
    text = ("model rattle_mesh\ninertia a J = 0.01 kg*m^2\ninertia g J = 0.02 kg*m^2\n"
            "mesh m a -- g  ra = 30 mm, rb = 45 mm, k = 2e6 N/m, c = 300 N*s/m, lash = 0.2 mm, "
            "lash_law = deadzone\n"
            "angle drive at a = 0.02 rad * sine(3 Hz)\nangle hold at g = 0 rad\n")
    r = ptmc.load(str(write_model(text))).simulate(1.0, backend=backend, dt_out=1e-3, **TIGHT)
    x, xdot = 0.03 * A * np.sin(W * r.time), 0.03 * A * W * np.cos(W * r.time)
    rows = ~np.isin(r.time, [e[0] for e in r.events])
    expected = 0.045 * seed_002_eq_30(x, xdot, 2e6, 300.0, 2e-4)
    np.testing.assert_allclose(r["m.tau"][rows], expected[rows], rtol=0, atol=1e-7)
    assert len(r.events) == 12


def test_the_default_law_never_pulls(write_model):
    """Without lash_law (or with lash_law = elastobacklash) the law is Modelica's
    ElastoBacklash, as before: never pulling."""
    runs = [ptmc.load(str(write_model(SHAFT.format(law=law), f"m{i}.ptm"))).simulate(
        1.0, backend="python", dt_out=1e-3, **TIGHT)
        for i, law in enumerate(("", ", lash_law = elastobacklash"))]
    a, b = runs
    np.testing.assert_array_equal(a["s.tau"], b["s.tau"])
    x = A * np.sin(W * a.time)
    rows = ~np.isin(a.time, [e[0] for e in a.events])
    assert np.all(a["s.tau"][rows & (x > 0)] >= -1e-12)
    assert np.all(a["s.tau"][rows & (x < 0)] <= 1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_free_rattle_energy_balance(write_model, backend):
    """Two free gears rattling through the gap: the kinetic energy lost is the contact
    damping's c·Ẋ² (the spring gives back what it stores)."""
    text = """\
model rattle_free
inertia a J = 0.01 kg*m^2
inertia b J = 0.02 kg*m^2
shaft s a -- b  k = 800 N*m/rad, c = 0.5 N*m*s/rad, lash = 0.02 rad, lash_law = deadzone
free a
initial a w = 2 rad/s
"""
    r = ptmc.load(str(write_model(text))).simulate(1.0, backend=backend, dt_out=1e-3, **TIGHT)
    assert len(r.events) >= 8
    e = r.energies
    np.testing.assert_allclose(e["kinetic"] + e["potential"] + e["dissipated"],
                               e["kinetic"][0], rtol=1e-9)
    assert e["dissipated"][-1] > 0.01 * e["kinetic"][0]
    # momentum: nothing reaches ground
    np.testing.assert_allclose(0.01 * r["a.w"] + 0.02 * r["b.w"], 0.02, rtol=1e-10)


@pytest.mark.parametrize("attrs, where, message", [
    ("k = 1 N*m/rad, lash = 0.01 rad, lash_law = dead", "dead",
     "'lash_law' of shaft 's' is 'elastobacklash' or 'deadzone', not 'dead'"),
    ("k = 1 N*m/rad, lash = 0.01 rad, lash_law = 1", "1",
     "is 'elastobacklash' or 'deadzone', not '1'"),
    ("k = 1 N*m/rad, lash_law = deadzone", "lash_law", "needs the backlash 'lash'"),
])
def test_bad_values_are_located_errors(write_model, attrs, where, message):
    text = f"model bad\ninertia a J = 1 kg*m^2\nshaft s a -- ground {attrs}\n"
    with pytest.raises(ModelError, match=message) as err:
        ptmc.load(str(write_model(text)))
    span = err.value.first.span
    assert (span.line, span.col) == (3, text.splitlines()[2].rindex(where) + 1)
