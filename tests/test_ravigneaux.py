"""The Ravigneaux set (issue 9, item 3): the ratios of seed 000's automatic transmission with
z_r = 72, z_sl = 36, z_ss = 30 (exact, from the eliminated coordinates), its equality with
the same set built from two ``planetary`` elements (matrices and simulations, both
backends), the torque on the ring and located errors."""

from __future__ import annotations

import shutil
from fractions import Fraction

import numpy as np
import pytest
import sympy as sp

import ptmc
from ptmc.core.errors import ModelError
from ptmc.runtime.cbackend import compiler_command

TIGHT = {"rtol": 1e-11, "atol": 1e-13}
BACKENDS = ["python", pytest.param("c", marks=pytest.mark.skipif(
    shutil.which(compiler_command()[0]) is None, reason="no C compiler (set CC)"))]

GEARBOX = """\
model ravigneaux_box
inertia small_sun J = 0.01 kg*m^2
inertia large_sun J = 0.015 kg*m^2
inertia carrier J = 0.03 kg*m^2
inertia ring J = 0.05 kg*m^2
{set}
coupling hold_carrier carrier -- ground
coupling hold_large large_sun -- ground
coupling direct small_sun -- carrier
state first: lock hold_carrier
state second: lock hold_large
state third: lock direct
torque T at {input} = 10 N*m
"""
RAVIGNEAUX = "ravigneaux rav small_sun -- large_sun -- carrier -- ring zss = 30, zsl = 36, zr = 72"
# row 1: the simple set large sun / carrier / ring, ρ = 72/36; row 2: the double-pinion
# set as a simple one with the small sun as its sun, the ring as its carrier and the
# carrier as its ring, ρ = (72 − 30)/30
PLANETARIES = ("planetary P1 large_sun -- carrier -- ring zs = 36, zr = 72\n"
               "planetary P2 small_sun -- ring -- carrier zs = 30, zr = 42")


def ratio(model, state, into, out) -> sp.Expr:
    """ω_in/ω_out of a one-coordinate state, from what the coordinates equal."""
    r = model.reduced(state)
    (survivor,) = r.coordinates
    return sp.nsimplify(r.T[into][survivor] / r.T[out][survivor])


@pytest.mark.parametrize("state, into, expected", [
    ("first", "small_sun", Fraction(12, 5)),    # carrier held: 2.4
    ("second", "small_sun", Fraction(22, 15)),  # large sun held: 1.4667
    ("third", "small_sun", Fraction(1)),        # two members coupled: direct drive
    ("second", "carrier", Fraction(2, 3)),      # carrier in, large sun held: overdrive
])
def test_ratios_of_the_seed_000_gearbox(write_model, state, into, expected):
    model = ptmc.load(str(write_model(GEARBOX.format(set=RAVIGNEAUX, input=into))))
    assert ratio(model, state, into, "ring") == sp.Rational(expected.numerator,
                                                            expected.denominator)


@pytest.mark.parametrize("state", ["first", "second", "third"])
def test_equal_to_two_planetary_elements(write_model, state):
    a, b = (ptmc.load(str(write_model(GEARBOX.format(set=s, input="small_sun"), f"{n}.ptm")))
            for n, s in (("rav", RAVIGNEAUX), ("two", PLANETARIES)))
    ma, mb = a.matrices(state), b.matrices(state)
    assert ma.coordinates == mb.coordinates
    assert sp.simplify(ma.M - mb.M) == sp.zeros(*ma.M.shape)
    # every member's speed as the same multiple of the coordinate that survives
    ta, tb = a.reduced(state).T, b.reduced(state).T
    for q in ("small_sun", "large_sun", "carrier", "ring"):
        assert {s: sp.nsimplify(c) for s, c in ta[q].items()} == \
            {s: sp.nsimplify(c) for s, c in tb[q].items()}, q


@pytest.mark.parametrize("backend", BACKENDS)
def test_simulation_equals_two_planetaries_and_the_ring_torque(write_model, backend):
    """Carrier held, 10 N·m on the small sun: ω_r = ω_ss/2.4 and ω_sl = −2ω_r (row 1), so
    J_eff = J_ss + J_sl·(2/2.4)² + J_r/2.4² on the small sun and the set puts
    J_r·α_ss/2.4 on the ring."""
    runs = [ptmc.load(str(write_model(GEARBOX.format(set=s, input="small_sun"),
                                      f"{n}.ptm"))).simulate(1.0, backend=backend,
                                                            state="first", dt_out=1e-2,
                                                            **TIGHT)
            for n, s in (("rav", RAVIGNEAUX), ("two", PLANETARIES))]
    r, two = runs
    for node in ("small_sun", "large_sun", "carrier", "ring"):
        np.testing.assert_allclose(r[f"{node}.w"], two[f"{node}.w"], rtol=1e-12, atol=1e-12)
    j_eff = 0.01 + 0.015 * (2 / 2.4) ** 2 + 0.05 / 2.4**2
    alpha = 10 / j_eff
    np.testing.assert_allclose(r["small_sun.w"], alpha * r.time, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(r["ring.w"], alpha / 2.4 * r.time, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(r["large_sun.w"], -2 * alpha / 2.4 * r.time, rtol=1e-10,
                               atol=1e-12)
    np.testing.assert_allclose(r["rav.tau"], 0.05 * alpha / 2.4, rtol=1e-10)


@pytest.mark.parametrize("attrs, where, message", [
    ("zss = 30, zsl = 36, zr = 36", "zr", "the ring must have more teeth than each sun"),
    ("zss = 0, zsl = 36, zr = 72", "zss", "tooth count 'zss' must be positive"),
    ("zsl = 36, zr = 72", "rav a", "needs 'zss'"),
])
def test_bad_values_are_located_errors(write_model, attrs, where, message):
    text = ("model bad\ninertia a J = 1 kg*m^2\ninertia b J = 1 kg*m^2\ninertia c J = 1 kg*m^2"
            f"\ninertia d J = 1 kg*m^2\nravigneaux rav a -- b -- c -- d {attrs}\nfree a\n")
    with pytest.raises(ModelError, match=message) as err:
        ptmc.load(str(write_model(text)))
    span = err.value.first.span
    assert (span.line, span.col) == (6, text.splitlines()[5].index(where) + 1)


def test_a_ravigneaux_set_does_not_join_ground(write_model):
    text = ("model bad\ninertia a J = 1 kg*m^2\ninertia b J = 1 kg*m^2\ninertia c J = 1 kg*m^2"
            "\nravigneaux rav a -- b -- c -- ground zss = 30, zsl = 36, zr = 72\n")
    with pytest.raises(ModelError, match="cannot connect to ground"):
        ptmc.load(str(write_model(text)))
