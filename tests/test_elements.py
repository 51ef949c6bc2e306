"""Assembly of each element kind: local matrices scattered into full coordinates."""

from __future__ import annotations

from pathlib import Path

import pytest
import sympy as sp

import ptmc
from ptmc.elements import element_kinds

HEADER = """
param J = 2 kg*m^2
param k = 100 N*m/rad
param c = 3 N*m*s/rad
param ka = 5e7 N/m
param ca = 40 N*s/m
param r1 = 30 mm
param r2 = 60 mm
inertia a J = J
inertia b J = 3*J
"""

J, k, c, ka, ca, r1, r2 = sp.symbols("J k c ka ca r1 r2")


def full(write_model, body):
    model = ptmc.load(str(write_model(HEADER + body)))
    return model, model.matrices()


def test_registry_has_every_v1_kind():
    assert set(element_kinds()) >= {"spring", "damper", "shaft", "gear", "mesh", "coupling",
                                    "torque", "speed", "angle"}
    for kind in element_kinds().values():
        assert kind.summary and kind.keyword


def test_spring_between_two_nodes(write_model):
    _, m = full(write_model, "spring s a -- b k = k\n")
    assert m.K == sp.Matrix([[k, -k], [-k, k]])
    assert m.C == sp.zeros(2, 2)
    assert m.M == sp.diag(J, 3 * J)


def test_spring_to_ground_is_the_grounded_element(write_model):
    _, m = full(write_model, "spring s a -- ground k = k\nspring s2 ground -- b k = 2*k\n")
    assert m.K == sp.diag(k, 2 * k)


def test_damper(write_model):
    _, m = full(write_model, "damper d a -- b c = c\n")
    assert m.C == sp.Matrix([[c, -c], [-c, c]]) and m.K == sp.zeros(2, 2)


def test_shaft_with_lumped_inertia(write_model):
    _, m = full(write_model, "shaft s a -- b k = k, c = c, J = 0.5 kg*m^2\n")
    assert m.K == sp.Matrix([[k, -k], [-k, k]])
    assert m.C == sp.Matrix([[c, -c], [-c, c]])
    half = sp.Rational(1, 4)
    assert m.M == sp.diag(J + half, 3 * J + half)


def test_node_damping_to_ground(write_model):
    model = ptmc.load(str(write_model("inertia a J = 1 kg*m^2, c = 0.5 N*m*s/rad\n")))
    assert model.matrices().C == sp.Matrix([[sp.Rational(1, 2)]])


def test_mesh_line_of_action(write_model):
    _, m = full(write_model, "mesh g a -- b ra = r1, rb = r2, k = ka, c = ca\n")
    assert m.K == sp.Matrix([[ka * r1**2, -ka * r1 * r2], [-ka * r1 * r2, ka * r2**2]])
    assert m.C == sp.Matrix([[ca * r1**2, -ca * r1 * r2], [-ca * r1 * r2, ca * r2**2]])


def test_helical_mesh_projects_stiffness_and_damping(write_model):
    _, m = full(write_model, "mesh g a -- b ra = r1, rb = r2, k = ka, c = ca, helix = 30 deg\n")
    assert sp.simplify(m.K[0, 0] - sp.Rational(3, 4) * ka * r1**2) == 0
    assert sp.simplify(m.C[0, 1] + sp.Rational(3, 4) * ca * r1 * r2) == 0


def test_mesh_gear_inertias(write_model):
    _, m = full(write_model, "mesh g a -- b ra = r1, rb = r2, k = ka, Ja = 1 kg*m^2, "
                             "Jb = 2 kg*m^2\n")
    assert m.M == sp.diag(J + 1, 3 * J + 2)


def test_rigid_gear_reflects_inertia_and_stiffness(write_model):
    _, m = full(write_model, "inertia d J = J\ngear g a -- b ratio = 4\nspring s b -- d k = k\n")
    # b is eliminated (declared after a): θ_b = θ_a/4
    assert m.coordinates == ("a", "d")
    assert sp.simplify(m.eliminated["b"] - sp.Symbol("a") / 4) == 0
    assert m.M == sp.diag(J + 3 * J / 16, J)
    assert m.K == sp.Matrix([[k / 16, -k / 4], [-k / 4, k]])


def test_gear_inertias_are_added_before_reduction(write_model):
    _, m = full(write_model, "gear g a -- b ratio = 2, Ja = 1 kg*m^2, Jb = 4 kg*m^2\n")
    assert m.M == sp.Matrix([[J + 1 + (3 * J + 4) / 4]])


def test_negative_ratio_is_an_explicit_reversal(write_model):
    _, m = full(write_model, "gear g a -- b ratio = -2\n")
    assert sp.simplify(m.eliminated["b"] + sp.Symbol("a") / 2) == 0


def test_coupling_locks_only_in_states_that_lock_it(write_model):
    body = ("coupling C a -- b\ncoupling B b -- ground\n"
            "state open_all: open C, B\nstate joined: lock C\nstate braked: lock C, B\n")
    model, _ = full(write_model, body)
    assert model.matrices("open_all").coordinates == ("a", "b")
    joined = model.matrices("joined")
    assert joined.coordinates == ("a",) and joined.M == sp.Matrix([[4 * J]])
    braked = model.matrices("braked")
    assert braked.coordinates == () and braked.M.shape == (0, 0)


def test_every_kind_assembles_in_a_model(write_model):
    """Every registered kind is exercised: here, or by its own test module
    (tests/test_KIND.py), which a kind added later brings with it."""
    uses = {
        "spring": "spring e a -- b k = k",
        "damper": "damper e a -- b c = c",
        "shaft": "shaft e a -- b k = k",
        "gear": "gear e a -- b ratio = 2",
        "mesh": "mesh e a -- b ra = r1, rb = r2, k = ka",
        "coupling": "coupling e a -- b",
        "torque": "torque e a -- b = 2 N*m",
        "speed": "speed e at a = 3 rad/s",
        "angle": "angle e at a = 0.1 rad",
        "planetary": "inertia z J = 1 kg*m^2\nplanetary e a -- b -- z zs = 20, zr = 60",
        "clutch": "clutch e a -- b capacity = 5 N*m",
        "brake": "brake e a -- ground mu = 0.3, cgeo = 0.1 m, fn = 100 N",
        "one_way": "one_way e a -- b",
        "dog": "dog e a -- b",
    }
    own = {k for k in element_kinds() if (Path(__file__).parent / f"test_{k}.py").exists()}
    assert set(uses) | own == set(element_kinds()), "a registered kind has no test"
    for kind, line in uses.items():
        model = ptmc.load(str(write_model(HEADER + line + "\n", name=f"{kind}.ptm")))
        assert model.matrices().M.shape[0] in (1, 2)


def test_sources_contribute_forces_and_prescribed_rows(write_model):
    model, m = full(write_model, "torque T a -- b = 2 N*m\nspeed S at a = 3 rad/s\n")
    assert m.coordinates == ("b",)  # the prescribed node is eliminated (fixed for vibration)
    asm = model.compilation.assembly
    assert asm.forces == {0: -2, 1: 2}
    (row,) = asm.constraints
    assert row.prescribed and row.speed == 3 and row.accel == 0 and row.angle is None


PLANETARY = """
inertia sun J = 0.01 kg*m^2
inertia carrier J = 0.05 kg*m^2
inertia ring J = 0.03 kg*m^2
planetary P sun -- carrier -- ring zs = 30, zr = 70, Jc = 0.02 kg*m^2
coupling brake ring -- ground
coupling clutch sun -- carrier
state first: lock brake
state direct: lock clutch
state free: open brake, clutch
"""


def test_planetary_willis_constraint_per_state(write_model):
    model = ptmc.load(str(write_model(PLANETARY)))
    sun, carrier = sp.symbols("sun carrier")
    first = model.matrices("first")
    assert first.coordinates == ("sun",)
    assert first.eliminated == {"carrier": 3 * sun / 10, "ring": 0}  # 1 + ρ = 10/3
    assert first.M == sp.Matrix([[sp.Rational(1, 100) + sp.Rational(7, 100) * sp.Rational(9, 100)]])
    direct = model.matrices("direct")
    assert direct.eliminated == {"carrier": sun, "ring": sun}  # locked: turns as a block
    assert direct.M == sp.Matrix([[sp.Rational(11, 100)]])
    free = model.matrices("free")
    assert free.coordinates == ("sun", "carrier")
    assert sp.simplify(free.eliminated["ring"] - (10 * carrier - 3 * sun) / 7) == 0


def test_planetary_needs_three_ports(write_model):
    text = "inertia a J = 1 kg*m^2\ninertia b J = 1 kg*m^2\nplanetary P a -- b zs = 30, zr = 70\n"
    with pytest.raises(ptmc.ModelError, match="joins 3 nodes: 'sun -- carrier -- ring', not 2"):
        ptmc.load(str(write_model(text)))
