"""Constraint elimination: which coordinate survives, redundancy, keep, loops."""

from __future__ import annotations

import pytest
import sympy as sp

import ptmc

NODES = "inertia a J = 1 kg*m^2\ninertia b J = 2 kg*m^2\ninertia c J = 3 kg*m^2\n"


def load(write_model, text):
    return ptmc.load(str(write_model(text)))


def test_later_declared_node_is_eliminated(write_model):
    m = load(write_model, NODES + "gear g a -- b ratio = 2\n").matrices()
    assert m.coordinates == ("a", "c")


def test_massless_node_is_eliminated_first(write_model):
    text = "inertia a\ninertia b J = 2 kg*m^2\ngear g b -- a ratio = 3\n"
    m = load(write_model, text).matrices()
    assert m.coordinates == ("b",)
    assert sp.simplify(m.eliminated["a"] - sp.Symbol("b") / 3) == 0


def test_keep_chooses_the_surviving_coordinate(write_model):
    m = load(write_model, NODES + "gear g a -- b ratio = 2\nkeep b\n").matrices()
    assert m.coordinates == ("b", "c")
    assert m.eliminated["a"] == 2 * sp.Symbol("b")
    assert m.M[0, 0] == 4 * 1 + 2


def test_chain_of_gears_reduces_to_one_coordinate(write_model):
    text = NODES + "gear g1 a -- b ratio = 2\ngear g2 b -- c ratio = 5\n"
    m = load(write_model, text).matrices()
    assert m.coordinates == ("a",)
    assert m.eliminated == {"b": sp.Symbol("a") / 2, "c": sp.Symbol("a") / 10}
    assert m.M[0, 0] == 1 + sp.Rational(2, 4) + sp.Rational(3, 100)


def test_consistent_gear_loop_is_redundant(write_model):
    text = NODES + ("gear g1 a -- b ratio = 2\ngear g2 b -- c ratio = 5\n"
                    "gear g3 a -- c ratio = 10\n")
    assert load(write_model, text).matrices().coordinates == ("a",)


def test_conflicting_gear_loop_is_an_error(write_model):
    text = NODES + ("gear g1 a -- b ratio = 2\ngear g2 b -- c ratio = 5\n"
                    "gear g3 a -- c ratio = 9\n")
    with pytest.raises(ptmc.ModelError) as err:
        load(write_model, text)
    d = err.value.first
    assert "inconsistent rigid constraints" in d.message and "'g3'" in d.message
    assert (d.span.line, d.span.col) == (6, 1)


def test_brake_fixes_a_node_legitimately(write_model):
    text = NODES + "gear g1 a -- b ratio = 2\ncoupling B b -- ground\nstate held: lock B\n"
    m = load(write_model, text).matrices("held")
    assert m.coordinates == ("c",)
    assert m.eliminated == {"a": 0, "b": 0}


def test_symbolic_ratio_reduces_symbolically(write_model):
    text = "param n = 3\n" + NODES + "gear g a -- b ratio = n\nspring s b -- c k = 10 N*m/rad\n"
    m = load(write_model, text).matrices()
    n = sp.Symbol("n")
    assert sp.simplify(m.K[0, 0] - 10 / n**2) == 0
    assert sp.simplify(m.M[0, 0] - (1 + 2 / n**2)) == 0


def test_massless_node_without_constraint_is_a_located_error(write_model):
    text = "inertia a J = 1 kg*m^2\ninertia hub\nspring s a -- hub k = 1 N*m/rad\n"
    with pytest.raises(ptmc.ModelError) as err:
        load(write_model, text)
    d = err.value.first
    assert "'hub'" in d.message and "singular" in d.message
    assert (d.span.line, d.span.col) == (2, 1)


def test_zero_inertia_from_a_parameter_override(write_model):
    text = "param Jb = 1 kg*m^2\ninertia a J = 1 kg*m^2\ninertia b J = Jb\n"
    path = write_model(text)
    assert ptmc.load(str(path)).matrices().coordinates == ("a", "b")
    with pytest.raises(ptmc.ModelError, match="massless node 'b'"):
        ptmc.load(str(path), {"Jb": 0})
