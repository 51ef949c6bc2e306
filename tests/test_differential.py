"""The differential (issue 9, item 2): its symbolic mass matrix against seed 002's eq. 21,
the equal torque split, a locked wheel doubling the other's speed (closed forms, both
backends) and located errors."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import sympy as sp

import ptmc
from ptmc.core.errors import ModelError
from ptmc.runtime.cbackend import compiler_command

TIGHT = {"rtol": 1e-11, "atol": 1e-13}
BACKENDS = ["python", pytest.param("c", marks=pytest.mark.skipif(
    shutil.which(compiler_command()[0]) is None, reason="no C compiler (set CC)"))]

# seed 002, eqs. 19–21 (copied here): 2θ_FD2 = θ_D3 + θ_D4, θ_D1 = (i_d/2)(θ_D4 − θ_D3),
# θ_D2 = (i_d/2)(θ_D3 − θ_D4); with θ_FD2 and θ_D4 as generalized coordinates the kinetic
# energy is ½[θ̇_FD2, θ̇_D4] J_df [θ̇_FD2, θ̇_D4]ᵀ with (eq. 21)
#   J_df = [[J_FD2 + 4J_D3 + i_d²J_D1 + i_d²J_D2,  −2J_D3 − i_d²J_D1 − i_d²J_D2],
#           [−2J_D3 − i_d²J_D1 − i_d²J_D2,          J_D4 + J_D3 + i_d²J_D1 + i_d²J_D2]]
J_FD2, J_D1, J_D2, J_D3, J_D4, i_d = sp.symbols("J_FD2 J_D1 J_D2 J_D3 J_D4 i_d")
SEED_002_EQ_21 = sp.Matrix([
    [J_FD2 + 4 * J_D3 + i_d**2 * J_D1 + i_d**2 * J_D2, -2 * J_D3 - i_d**2 * J_D1 - i_d**2 * J_D2],
    [-2 * J_D3 - i_d**2 * J_D1 - i_d**2 * J_D2, J_D4 + J_D3 + i_d**2 * J_D1 + i_d**2 * J_D2]])

PARAMS = """\
model final_drive
param J_FD2 = 0.3 kg*m^2
param J_D1 = 0.002 kg*m^2
param J_D2 = 0.002 kg*m^2
param J_D3 = 0.01 kg*m^2
param J_D4 = 0.012 kg*m^2
param i_d = 1.6
"""


@pytest.mark.parametrize("body", [
    # the inertias on the element
    "inertia fd2\ninertia d4\ninertia d3\n"
    "differential diff fd2 -- d4 -- d3  Jc = J_FD2, Jl = J_D4, Jr = J_D3, Jp = J_D1 + J_D2, "
    "ip = i_d\n",
    # … or on the nodes, the spider inertia on the element
    "inertia fd2 J = J_FD2\ninertia d4 J = J_D4\ninertia d3 J = J_D3\n"
    "differential diff fd2 -- d4 -- d3  Jp = J_D1 + J_D2, ip = i_d\n",
], ids=["element-inertias", "node-inertias"])
def test_mass_matrix_is_seed_002_eq_21(write_model, body):
    """The left gear is seed 002's D4 (θ_D1 = i_d(θ_D4 − θ_FD2)), the right one D3; the
    right gear, declared last, is eliminated: θ_D3 = 2θ_FD2 − θ_D4 (seed 002, eq. 20)."""
    m = ptmc.load(str(write_model(PARAMS + body + "free fd2\n"))).matrices()
    assert m.coordinates == ("fd2", "d4")
    assert sp.simplify(m.M - SEED_002_EQ_21) == sp.zeros(2, 2)
    assert sp.simplify(m.eliminated["d3"] - (2 * sp.Symbol("fd2") - sp.Symbol("d4"))) == 0


SPLIT = """\
model split
inertia case J = 0.3 kg*m^2
inertia left J = {jl} kg*m^2
inertia right J = {jr} kg*m^2
differential diff case -- left -- right
torque T at case = 40 N*m * step(0.1 s)
damper dl left -- ground c = {cl} N*m*s/rad
damper dr right -- ground c = {cr} N*m*s/rad
"""


@pytest.mark.parametrize("backend", BACKENDS)
def test_equal_wheel_loads_split_the_torque_equally(write_model, backend):
    """Equal loads: the case and both wheels turn together, (Jc + Jl + Jr)ω̇ = T − 2cω, so
    ω = T/(2c)·(1 − exp(−2c·s/J)) from s = t − 0.1 s on, and each half axle takes
    Jl·ω̇ + c·ω → T/2."""
    text = SPLIT.format(jl=0.05, jr=0.05, cl=2.0, cr=2.0)
    r = ptmc.load(str(write_model(text))).simulate(3.0, backend=backend, dt_out=1e-3, **TIGHT)
    s = np.clip(r.time - 0.1, 0, None)
    J, c, T = 0.4, 2.0, 40.0
    w = T / (2 * c) * (1 - np.exp(-2 * c * s / J))
    for node in ("case", "left", "right"):
        assert np.max(np.abs(r[f"{node}.w"] - w)) <= 1e-9 * T / (2 * c), node
    wdot = np.where(r.time >= 0.1, T / J * np.exp(-2 * c * s / J), 0.0)
    late = r.time > 0.1
    np.testing.assert_allclose(r["diff.tau"][late], (0.05 * wdot + c * w)[late], rtol=0,
                               atol=1e-8 * T)
    assert r["diff.tau"][-1] == pytest.approx(T / 2, rel=1e-3)


@pytest.mark.parametrize("backend", BACKENDS)
def test_unequal_loads_still_get_equal_torques(write_model, backend):
    """The open differential passes the same torque to both half axles whatever their
    speeds: Jl·ω̇_l + c_l·ω_l = Jr·ω̇_r + c_r·ω_r = τ, and ω_l + ω_r = 2ω_case."""
    text = SPLIT.format(jl=0.05, jr=0.08, cl=1.0, cr=3.0)
    r = ptmc.load(str(write_model(text))).simulate(2.0, backend=backend, dt_out=1e-3, **TIGHT)
    np.testing.assert_allclose(r["left.w"] + r["right.w"], 2 * r["case.w"], rtol=0,
                               atol=1e-9 * np.max(r["case.w"]))
    # steady state: c_l ω_l = c_r ω_r = T/2, so the wheels turn at 20 and 6.67 rad/s
    assert r["left.w"][-1] == pytest.approx(20.0, rel=1e-3)
    assert r["right.w"][-1] == pytest.approx(20.0 / 3, rel=1e-3)
    assert r["diff.tau"][-1] == pytest.approx(20.0, rel=1e-3)
    # at every instant, from the accelerations of the simulation's own speeds
    t = r.time
    inside = (t > 0.15) & (t < 1.95)
    for node, j, c in (("left", 0.05, 1.0), ("right", 0.08, 3.0)):
        demand = j * np.gradient(r[f"{node}.w"], t) + c * r[f"{node}.w"]
        np.testing.assert_allclose(demand[inside], r["diff.tau"][inside], rtol=1e-4,
                                   atol=1e-4)


LOCKED = """\
model locked_wheel
inertia case J = 0.3 kg*m^2
inertia left J = 0.05 kg*m^2
differential diff case -- left -- ground  Jp = 0.004 kg*m^2, ip = 1.6
torque T at case = 12 N*m
"""


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_locked_wheel_doubles_the_others_speed(write_model, backend):
    """Right wheel held (ground): ω_left = 2ω_case and the spider spins at
    i_p(ω_left − ω_case) = i_p ω_case, so (Jc + 4Jl + i_p²Jp)·ω̇_case = T."""
    r = ptmc.load(str(write_model(LOCKED))).simulate(1.0, backend=backend, dt_out=1e-3,
                                                     **TIGHT)
    np.testing.assert_allclose(r["left.w"], 2 * r["case.w"], rtol=1e-12, atol=1e-12)
    J = 0.3 + 4 * 0.05 + 1.6**2 * 0.004
    np.testing.assert_allclose(r["case.w"], 12 / J * r.time, rtol=1e-10, atol=1e-12)
    # the case passes −λ = (T − Jc·ω̇_case)/2 to the left gear, which (with the spider
    # inertia, lumped symmetrically on the two gears) needs (Jl + Jp·i_p²/4)·ω̇_left
    alpha = 12 / J
    assert r["diff.tau"][-1] == pytest.approx((12 - 0.3 * alpha) / 2, rel=1e-9)
    assert r["diff.tau"][-1] == pytest.approx((0.05 + 0.004 * 1.6**2 / 4) * 2 * alpha,
                                              rel=1e-9)
    e = r.energies
    kinetic = 0.5 * J * r["case.w"] ** 2
    np.testing.assert_allclose(e["kinetic"], kinetic, rtol=1e-10)
    np.testing.assert_allclose(e["input"], kinetic, rtol=1e-9)


@pytest.mark.parametrize("attrs, where, message", [
    ("Jp = 1 kg*m^2, ip = 0", "ip = 0", "the spider ratio 'ip' must be positive"),
    ("ip = 2", "ip = 2", "the spider ratio 'ip' needs the spider inertia 'Jp'"),
    ("Jp = -1 kg*m^2", "Jp", "must not be negative"),
    ("Jl = 2 m", "2 m", "'Jl' of differential 'd' must be an inertia"),
])
def test_bad_values_are_located_errors(write_model, attrs, where, message):
    text = ("model bad\ninertia c J = 1 kg*m^2\ninertia l J = 1 kg*m^2\n"
            f"inertia r J = 1 kg*m^2\ndifferential d c -- l -- r {attrs}\nfree c\n")
    with pytest.raises(ModelError, match=message) as err:
        ptmc.load(str(write_model(text)))
    span = err.value.first.span
    assert (span.line, span.col) == (5, text.splitlines()[4].index(where) + 1)
