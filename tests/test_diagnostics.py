"""Diagnostics: every error path of ptmc, with its message and its exact location.

Each case compiles a small model with :func:`ptmc.load` and checks the first diagnostic of
the :class:`ptmc.ModelError`: a distinctive part of its message and its ``line:col``
(1-based). Then rendering (``FILE:LINE:COL: error: …``, the source line, a caret), usage
errors (:class:`ptmc.UsageError`, exit status 2) and a few runs of the ``ptmc`` command.
"""

from __future__ import annotations

import json
import math
import re

import pytest

import ptmc
from ptmc.elements import element_kinds

from support import STDLIB, run_ptmc

# Three lines that most cases build on: a parameter and two nodes with inertia.
NODES = """\
param J1 = 1 kg*m^2
inertia a J = J1
inertia b J = J1
"""


def with_nodes(*lines: str) -> str:
    """NODES followed by ``lines``: the first of them is line 4."""
    return NODES + "\n".join(lines) + "\n"


def model_error(write_model, text: str, name: str = "model.ptm") -> ptmc.ModelError:
    path = write_model(text, name=name)
    with pytest.raises(ptmc.ModelError) as info:
        ptmc.load(str(path))
    return info.value


def assert_first(err: ptmc.ModelError, line: int, col: int, fragment: str) -> None:
    first = err.diagnostics[0]
    assert first.span is not None, err.render()
    assert (first.span.line, first.span.col) == (line, col), err.render()
    assert fragment in first.message, err.render()


# --- one case per error path ---------------------------------------------------------------

# (id, model text, line, col, part of the message)
CASES = [
    # syntax
    ("unexpected-character", with_nodes("spring s a -- b k = 1 N*m/rad $"), 4, 31,
     "unexpected character '$'"),
    ("unexpected-character-in-expression", "param x = 1 @\n", 1, 13,
     "unexpected character '@'"),
    ("unterminated-string", 'param x = 1 "hello\n', 1, 13,
     "unterminated string: a string must close with '\"' on the same line"),
    ("single-dash-between-ends", with_nodes("spring s a - b k = 1 N*m/rad"), 4, 12,
     "expected '--' between the two ends of the element, got '-' "
     "(the two ends of an element are joined with '--')"),
    ("single-dash-without-spaces", with_nodes("spring s a-b k = 1 N*m/rad"), 4, 11,
     "the two ends of an element are joined with '--'"),
    ("no-dashes-between-ends", with_nodes("spring s a b k = 1 N*m/rad"), 4, 12,
     "expected '--' between the two ends of the element, got name 'b'"),
    ("element-ends-after-first-node", with_nodes("spring s a"), 4, 11,
     "expected '--' between the two ends of the element, got the end of the line"),
    ("missing-equals-after-attribute", with_nodes("spring s a -- b k 1 N*m/rad"), 4, 19,
     "unexpected number '1'; expected '='"),
    ("missing-equals-before-a-name", with_nodes("spring s a -- b k k2"), 4, 19,
     "expected '='"),
    ("missing-equals-in-param", "param x 1\n", 1, 9, "expected '='"),
    ("missing-value-at-end-of-line", with_nodes("spring s a -- b k ="), 4, 20,
     "expected a value, but the line ended"),
    ("missing-value-in-param", "param x =\nparam y = 1\n", 1, 10,
     "expected a value, but the line ended"),
    ("missing-value-at-end-of-file", "param x =", 1, 10, "expected a value, but the line ended"),
    ("missing-value-before-comment", "param x = # to do\n", 1, 18,
     "expected a value, but the line ended"),
    ("missing-comma-between-attributes",
     with_nodes("shaft s a -- b k = 1 N*m/rad c = 1 N*m*s/rad"), 4, 30, "unexpected name 'c'"),
    ("unclosed-parenthesis", "param x = (1 + 2\n", 1, 17, "expected ')'"),
    ("misspelled-keyword-param", "parm x = 1\n", 1, 8,
     "'parm' is not a keyword; did you mean 'param'?"),
    ("misspelled-keyword-state", with_nodes("coupling c a -- b", "stat s1: lock c"), 5, 8,
     "'stat' is not a keyword; did you mean 'state'?"),
    ("misspelled-keyword-keep", with_nodes("keap a, b"), 4, 7,
     "'keap' is not a keyword; did you mean 'keep'?"),
    ("misspelled-keyword-include", 'includ "other.ptm"\n', 1, 8,
     "'includ' is not a keyword; did you mean 'include'?"),
    ("misspelled-keyword-model", 'modle m "doc"\n', 1, 9,
     "'modle' is not a keyword; did you mean 'model'?"),
    ("brace-instead-of-parenthesis", "param x = {1}\n", 1, 11,
     "unexpected '{': group expressions with '(' and ')'"),
    ("state-without-colon", with_nodes("coupling c a -- b", "state s1 lock c"), 5, 10,
     "unexpected keyword 'lock'; expected ':'"),
    ("state-clause-without-action", with_nodes("coupling c a -- b", "state s1: c"), 5, 11,
     "expected 'lock' or 'open'"),
    ("error-on-continued-line", "param x = 1 + \\\n  2 $\n", 2, 5, "unexpected character '$'"),
    ("crlf-line-endings", "param x = 1\r\nparam y = 1 $\r\n", 2, 13, "unexpected character '$'"),
    # units
    ("unit-Nm-for-N*m", with_nodes("spring s a -- b k = 1 Nm/rad"), 4, 23,
     "unknown unit 'Nm'; write 'N*m'"),
    ("unknown-unit", "param x = 1 furlong\n", 1, 13, "unknown unit 'furlong'"),
    ("unknown-unit-did-you-mean", "param x = 1 kgg\n", 1, 13,
     "unknown unit 'kgg'; did you mean 'kg'?"),
    ("unknown-unit-inside-a-product", "param x = 1 N*mm*sx\n", 1, 18, "unknown unit 'sx'"),
    ("parameter-glued-to-a-unit", "param k = 2\nparam x = 2 N*m*k\n", 2, 17,
     "unknown unit 'k'; 'k' is a parameter: put a space before '*' or '/' to multiply by it"),
    ("unknown-unit-on-continued-line", "param x = 1 + \\\n  2 furlong\n", 2, 5,
     "unknown unit 'furlong'"),
    # names
    ("unknown-element-kind-did-you-mean", with_nodes("sprung s a -- b k = 1 N*m/rad"), 4, 1,
     "unknown element kind 'sprung'; did you mean 'spring'?"),
    ("unknown-element-kind-lists-kinds", with_nodes("zzz s a -- b k = 1 N*m/rad"), 4, 1,
     "unknown element kind 'zzz' (kinds: " + ", ".join(
         sorted(k for k, kind in element_kinds().items() if not kind.is_source)) + ")"),
    ("unknown-node", with_nodes("spring s a -- c k = 1 N*m/rad"), 4, 15,
     "unknown node 'c' in spring 's'"),
    ("unknown-node-did-you-mean",
     with_nodes("inertia engine J = J1", "spring s engin -- a k = 1 N*m/rad"), 5, 10,
     "unknown node 'engin' in spring 's'; did you mean 'engine'?"),
    ("port-names-a-parameter", with_nodes("spring s a -- J1 k = 1 N*m/rad"), 4, 15,
     "'J1' is a parameter, not a node"),
    ("port-names-an-element",
     with_nodes("spring s a -- b k = 1 N*m/rad", "spring s2 a -- s k = 1 N*m/rad"), 5, 16,
     "'s' is an element, not a node"),
    ("unknown-parameter-in-expression", "param x = y + 1\n", 1, 11, "unknown name 'y'"),
    ("unknown-parameter-did-you-mean", "param alpha = 1\nparam x = alpah + 1\n", 2, 11,
     "unknown name 'alpah'; did you mean 'alpha'?"),
    ("unknown-parameter-in-attribute",
     with_nodes("param k2 = 1 N*m/rad", "spring s a -- b k = kk2"), 5, 21,
     "unknown name 'kk2'; did you mean 'k2'?"),
    ("parameter-used-before-declaration", "param x = y\nparam y = 1\n", 1, 11,
     "parameter 'y' is used before it is declared (at "),
    ("function-used-as-a-value", "param x = sin\n", 1, 11, "'sin' is a function: write sin(…)"),
    ("node-quantity-in-a-parameter", "param x = a.speed\n", 1, 11,
     "'a.speed' is a quantity of the simulation; a parameter or attribute may use only"),
    # dimensions
    ("stiffness-given-as-inertia", with_nodes("spring s a -- b k = 0.1 kg*m^2"), 4, 21,
     "'k' of spring 's' must be a torsional stiffness (N*m/rad), but '0.1 kg*m^2' is a "
     "quantity in kg*m^2"),
    ("stiffness-without-unit", with_nodes("spring s a -- b k = 1500"), 4, 21,
     "but '1500' is a dimensionless number; add a unit, e.g. '1500 N*m/rad'"),
    ("stiffness-from-a-parameter-of-wrong-dimension",
     with_nodes("param kk = 1 kg*m^2", "spring s a -- b k = kk"), 5, 21,
     "'k' of spring 's' must be a torsional stiffness (N*m/rad), but 'kk' is a quantity "
     "in kg*m^2"),
    ("inertia-given-as-force", "inertia a J = 1 N\n", 1, 15,
     "'J' of inertia 'a' must be"),
    ("mesh-stiffness-given-torsional",
     with_nodes("mesh g a -- b ra = 1 m, rb = 1 m, k = 1 N*m/rad"), 4, 39,
     "'k' of mesh 'g' must be a mesh stiffness (N/m), but '1 N*m/rad' is a quantity in N*m/rad"),
    ("gear-ratio-with-a-unit", with_nodes("gear g a -- b ratio = 2 m"), 4, 23,
     "'ratio' of gear 'g' must be a dimensionless ratio"),
    ("adding-incompatible-quantities", "param x = 1 m + 1 s\n", 1, 11,
     "cannot add a quantity in m and a quantity in s"),
    ("adding-a-number-and-a-mass", "param x = 2 + 1 kg\n", 1, 11,
     "cannot add a dimensionless number and a quantity in kg"),
    ("subtract-incompatible", "param x = 1 m - 1 kg\n", 1, 11,
     "cannot subtract a quantity in m and a quantity in kg"),
    ("sin-of-a-length", "param x = sin(1 m)\n", 1, 15,
     "the argument of sin() must be dimensionless, not a quantity in m"),
    ("exp-of-a-time", "param L = 1 m\nparam x = exp(2*L)\n", 2, 15,
     "the argument of exp() must be dimensionless, not a quantity in m"),
    ("min-of-different-dimensions", "param x = min(1 m, 1 s)\n", 1, 20,
     "the arguments of min() must have the same dimension: a quantity in m and a quantity in s"),
    ("dimensional-exponent", "param x = 2 ^ (1 m)\n", 1, 16,
     "an exponent must be dimensionless, not a quantity in m"),
    ("division-by-zero", "param x = 1/0\n", 1, 13, "division by zero"),
    ("non-finite-value", "param x = 1e400\n", 1, 11, "the number '1e400' is too large"),
    # attributes
    ("unknown-attribute", with_nodes("spring s a -- b k = 1 N*m/rad, q = 1"), 4, 32,
     "spring 's' has no attribute 'q' (attributes: k)"),
    ("unknown-attribute-did-you-mean", with_nodes("shaft s a -- b k = 1 N*m/rad, cc = 1"),
     4, 31, "shaft 's' has no attribute 'cc'; did you mean 'c'?"),
    ("unknown-node-attribute", "inertia a J = 1 kg*m^2, x = 1\n", 1, 25,
     "inertia 'a' has no attribute 'x' (attributes: J, c)"),
    ("missing-required-attribute", with_nodes("spring s a -- b"), 4, 8,
     "spring 's' needs 'k' (stiffness [N*m/rad])"),
    ("missing-required-gear-ratio", with_nodes("gear g a -- b"), 4, 6,
     "gear 'g' needs 'ratio'"),
    ("missing-required-mesh-attributes", with_nodes("mesh g a -- b ra = 1 m"), 4, 6,
     "mesh 'g' needs 'rb'"),
    ("attribute-given-twice", with_nodes("spring s a -- b k = 1 N*m/rad, k = 2 N*m/rad"), 4, 32,
     "attribute 'k' is given twice"),
    # functions
    ("too-many-arguments", "param x = sin(1, 2)\n", 1, 11, "sin() takes 1 argument, got 2"),
    ("no-arguments", "param x = cos()\n", 1, 11, "cos() takes 1 argument, got 0"),
    ("too-few-arguments-min", "param x = min(1)\n", 1, 11,
     "min() takes at least 2 arguments, got 1"),
    ("too-few-arguments-atan2", "param x = atan2(1)\n", 1, 11, "atan2() takes 2 arguments, got 1"),
    ("unknown-function", "param x = foo(1)\n", 1, 11, "unknown function 'foo'"),
    ("unknown-function-did-you-mean", "param x = sinn(1)\n", 1, 11,
     "unknown function 'sinn'; did you mean 'sin'?"),
    # states
    ("state-names-unknown-coupling", with_nodes("coupling c a -- b", "state s1: lock cc"), 5, 16,
     "state 's1' names unknown coupling 'cc'; did you mean 'c'?"),
    ("state-opens-unknown-coupling",
     with_nodes("coupling clutch a -- b", "state s1: lock clutch; open brake"), 5, 29,
     "state 's1' names unknown coupling 'brake'"),
    ("state-names-a-spring", with_nodes("spring sp a -- b k = 1 N*m/rad", "state s1: lock sp"),
     5, 16, "'sp' is a spring, which cannot be locked or opened; only couplings can"),
    ("state-names-a-parameter", with_nodes("state s1: lock J1"), 4, 16,
     "'J1' is a parameter, which cannot be locked or opened"),
    ("state-names-a-coupling-twice", with_nodes("coupling c a -- b", "state s1: lock c; open c"),
     5, 24, "'c' appears twice in state 's1'"),
    # topology
    ("both-ends-the-same-node", with_nodes("spring s a -- a k = 1 N*m/rad"), 4, 15,
     "both ends of spring 's' are 'a'"),
    ("gear-to-ground", with_nodes("gear g a -- ground ratio = 2"), 4, 13,
     "a gear cannot connect to ground"),
    ("gear-from-ground", with_nodes("gear g ground -- a ratio = 2"), 4, 8,
     "a gear cannot connect to ground"),
    ("mesh-to-ground", with_nodes("mesh m a -- ground ra = 1 m, rb = 1 m, k = 1 N/m"), 4, 13,
     "a mesh cannot connect to ground"),
    ("keep-names-a-parameter", with_nodes("keep a, J1"), 4, 9,
     "'keep' lists nodes; 'J1' is a parameter"),
    ("keep-names-nothing-declared", with_nodes("keep zz"), 4, 6,
     "'keep' lists nodes; 'zz' is not declared"),
    ("massless-node-not-removed",
     "param J1 = 1 kg*m^2\ninertia a J = J1\ninertia b\nspring s a -- b k = 1 N*m/rad\n", 3, 1,
     "in state 'default' the mass matrix is singular: massless node 'b' is not removed by "
     "any rigid constraint"),
    ("massless-node-only-removed-in-some-states",
     "param J1 = 1 kg*m^2\ninertia a J = J1\ninertia b\ncoupling c a -- b\n"
     "state locked: lock c\nstate free: open c\n", 3, 1,
     "in state 'free' the mass matrix is singular: massless node 'b'"),
    ("two-massless-nodes",
     "param J1 = 1 kg*m^2\ninertia a J = J1\ninertia b\ninertia c\n"
     "spring s a -- b k = 1 N*m/rad\nspring s2 b -- c k = 1 N*m/rad\n", 3, 1,
     "massless nodes 'b', 'c' are not removed"),
    ("gear-loop-with-conflicting-ratios",
     with_nodes("inertia c J = J1", "gear g1 a -- b ratio = 2", "gear g2 b -- c ratio = 3",
                "gear g3 a -- c ratio = 5"), 7, 1,
     "inconsistent rigid constraints: with 'g3' the constraints g1, g2, g3 force a, b, c to "
     "stand still (conflicting ratios around a loop)"),
    ("duplicate-model-line", "model a\nmodel b\n", 2, 1, "a file has at most one 'model' line"),
    # schedules
    ("schedule-before-the-start", with_nodes("dog d a -- b", "at -J1/(1 kg*m^2) * 2 s: engage d"),
     5, 4, "a schedule time must not be negative (it is -2 s; simulations start at 0)"),
    ("schedule-engages-a-clutch",
     with_nodes("clutch c a -- b capacity = 1 N*m", "at 1 s: engage c"), 5, 16,
     "'engage' takes a dog clutch, a coupling or a synchro; 'c' is a clutch"),
]


@pytest.mark.parametrize(("text", "line", "col", "fragment"),
                         [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_error(write_model, text, line, col, fragment):
    assert_first(model_error(write_model, text), line, col, fragment)


def test_case_ids_are_unique():
    ids = [c[0] for c in CASES]
    assert len(ids) == len(set(ids))


@pytest.mark.parametrize(("text", "line", "col", "message"), [
    ("inertia ground J = 1 kg*m^2\n", 1, 9, "'ground' is reserved and cannot name a node"),
    ("param t = 1\n", 1, 7, "'t' is reserved and cannot name a parameter"),
    ("param pi = 3\n", 1, 7, "'pi' is reserved and cannot name a parameter"),
    ("param sin = 1\n", 1, 7, "'sin' is reserved and cannot name a parameter"),
    ("param lambda = 1\n", 1, 7, "'lambda' is reserved and cannot name a parameter"),
    ("param lock = 1\n", 1, 7, "'lock' is reserved and cannot name a parameter"),
    ("param model = 1\n", 1, 7, "'model' is reserved and cannot name a parameter"),
    ("param step = 1\n", 1, 7, "'step' is reserved and cannot name a parameter"),
    ("inertia class J = 1 kg*m^2\n", 1, 9, "'class' is reserved and cannot name a node"),
    ("inertia a J = 1 kg*m^2\ncoupling open a -- ground\n", 2, 10,
     "'open' is reserved and cannot name an element"),
    ("inertia a J = 1 kg*m^2\ncoupling c a -- ground\nstate keep: lock c\n", 3, 7,
     "'keep' is reserved and cannot name a state"),
], ids=["ground", "t", "pi", "sin", "lambda", "lock", "model", "step", "class", "open", "keep"])
def test_reserved_name(write_model, text, line, col, message):
    err = model_error(write_model, text)
    first = err.diagnostics[0]
    assert (first.span.line, first.span.col) == (line, col), err.render()
    assert first.message == message


def test_used_before_declaration_names_where(write_model):
    err = model_error(write_model, "param x = y\nparam y = 1\n")
    path = err.diagnostics[0].span.source.name
    assert err.diagnostics[0].message == \
        f"parameter 'y' is used before it is declared (at {path}:2:7)"


def test_duplicate_name_points_at_first_declaration(write_model):
    err = model_error(write_model, with_nodes("inertia a J = J1"))
    assert_first(err, 4, 9, "duplicate name 'a': already declared as a node")
    (note_span, note), = err.diagnostics[0].notes
    assert (note_span.line, note_span.col, note) == (2, 9, "first declared here")
    assert f"{note_span.source.name}:2:9: note: first declared here" in err.render()


def test_duplicate_name_of_another_kind(write_model):
    err = model_error(write_model, with_nodes("spring J1 a -- b k = 1 N*m/rad"))
    assert_first(err, 4, 8, "duplicate name 'J1': already declared as a parameter")
    (note_span, _), = err.diagnostics[0].notes
    assert (note_span.line, note_span.col) == (1, 7)


def test_duplicate_state_name(write_model):
    err = model_error(write_model, with_nodes("coupling c a -- b", "state s1: lock c",
                                              "state s1: open c"))
    assert_first(err, 6, 7, "duplicate name 's1': already declared as a state")


def test_attribute_given_twice_points_at_first(write_model):
    err = model_error(write_model, with_nodes("spring s a -- b k = 1 N*m/rad, k = 2 N*m/rad"))
    (note_span, note), = err.diagnostics[0].notes
    assert (note_span.line, note_span.col, note) == (4, 17, "first given here")


def test_missing_required_attributes_are_all_reported(write_model):
    err = model_error(write_model, with_nodes("mesh g a -- b ra = 1 m"))
    assert [d.message.split(" (")[0] for d in err.diagnostics] == \
        ["mesh 'g' needs 'rb'", "mesh 'g' needs 'k'"]


# --- models that must be accepted ---------------------------------------------------------


def test_consistent_gear_loop_is_accepted(write_model):
    path = write_model(with_nodes("inertia c J = J1", "gear g1 a -- b ratio = 2",
                                  "gear g2 b -- c ratio = 3", "gear g3 a -- c ratio = 6"))
    model = ptmc.load(str(path))
    reduced = model.reduced()
    assert reduced.coordinates == ("a",)
    assert set(reduced.eliminated) == {"b", "c"}


def test_brake_holding_a_gear_pair_is_accepted(write_model):
    """A loop that reaches ground may hold nodes still: not a jam."""
    path = write_model(with_nodes("inertia c J = J1", "coupling brake a -- ground",
                                  "gear g a -- b ratio = 2", "spring s b -- c k = 1 N*m/rad",
                                  "state braked: lock brake", "state free: open brake"))
    model = ptmc.load(str(path))
    assert model.reduced("braked").coordinates == ("c",)
    assert model.reduced("free").coordinates == ("a", "c")


def test_massless_node_removed_by_a_gear_is_accepted(write_model):
    path = write_model(with_nodes("inertia out", "gear g b -- out ratio = 2",
                                  "spring s out -- a k = 1 N*m/rad"))
    assert ptmc.load(str(path)).reduced().coordinates == ("a", "b")


def test_empty_model_is_accepted(write_model):
    model = ptmc.load(str(write_model("# nothing here\n")))
    assert model.states == ("default",)


# --- includes -------------------------------------------------------------------------------


def test_include_of_a_missing_file(write_model):
    err = model_error(write_model, 'param x = 1\ninclude "nosuch.ptm"\n')
    assert_first(err, 2, 9, "cannot include 'nosuch.ptm': No such file or directory")
    span = err.diagnostics[0].span
    assert span.text == '"nosuch.ptm"'  # the whole string is underlined


def test_include_of_a_missing_stdlib_model(write_model):
    err = model_error(write_model, 'include "stdlib:nosuch.ptm"\n')
    assert_first(err, 1, 9, "cannot include 'stdlib:nosuch.ptm': no such model in the "
                 "bundled library (available: ")


def test_include_of_a_directory(write_model):
    write_model("", name="sub/x.ptm")
    err = model_error(write_model, 'include "sub"\n')
    assert_first(err, 1, 9, "cannot include 'sub': is a directory")


def test_include_cycle(write_model):
    write_model('param y = 1\ninclude "a.ptm"\n', name="b.ptm")
    err = model_error(write_model, 'param x = 1\ninclude "b.ptm"\n', name="a.ptm")
    assert_first(err, 2, 9, "include cycle: a.ptm → b.ptm → a.ptm")
    assert err.diagnostics[0].span.source.name.endswith("b.ptm")


def test_file_including_itself(write_model):
    err = model_error(write_model, 'include "a.ptm"\n', name="a.ptm")
    assert_first(err, 1, 9, "include cycle: a.ptm → a.ptm")


def test_file_included_twice_is_read_once(write_model):
    write_model("param y = 1 kg*m^2\n", name="b.ptm")
    path = write_model('include "b.ptm"\ninclude "b.ptm"\ninertia a J = y\n', name="a.ptm")
    assert ptmc.load(str(path)).parameters == {"y": (1.0, "kg*m^2")}


def test_include_relative_to_the_including_file(write_model):
    write_model('include "inner/c.ptm"\n', name="lib/b.ptm")
    write_model("param y = 1 kg*m^2\n", name="lib/inner/c.ptm")
    path = write_model('include "lib/b.ptm"\ninertia a J = y\n', name="a.ptm")
    assert set(ptmc.load(str(path)).parameters) == {"y"}


def test_error_in_an_included_file_is_located_there(write_model):
    write_model("param y = 1 furlong\n", name="b.ptm")
    err = model_error(write_model, 'include "b.ptm"\n', name="a.ptm")
    assert_first(err, 1, 13, "unknown unit 'furlong'")
    assert err.diagnostics[0].span.source.name.endswith("b.ptm")
    assert err.render().splitlines()[0].startswith(err.diagnostics[0].span.source.name + ":1:13:")


def test_duplicate_across_an_include_notes_the_other_file(write_model):
    write_model("param y = 1\n", name="b.ptm")
    err = model_error(write_model, 'include "b.ptm"\nparam y = 2\n', name="a.ptm")
    assert_first(err, 2, 7, "duplicate name 'y'")
    (note_span, _), = err.diagnostics[0].notes
    assert note_span.source.name.endswith("b.ptm") and (note_span.line, note_span.col) == (1, 7)


@pytest.mark.parametrize("reference", ["stdlib:modelica_first.ptm", "stdlib:modelica_first"])
def test_stdlib_include(write_model, reference):
    path = write_model(f'include "{reference}"\n'
                       "inertia extra J = J1\n"
                       "spring s2 inertia3 -- extra k = k_spring\n")
    model = ptmc.load(str(path))
    assert model.name == "model"  # the included file's 'model' line is ignored
    assert [n.name for n in model.system.nodes] == ["inertia1", "inertia2", "inertia3", "extra"]
    assert model.reduced().coordinates == ("inertia1", "inertia3", "extra")


def test_stdlib_model_loads_by_name():
    assert ptmc.load("stdlib:seed000_manual_3dof.ptm").name == "seed000_manual_3dof"


# --- several errors in one run --------------------------------------------------------------


SEVERAL = """\
param x = y
param z = 1 furlong
inertia a J = 1 N
spring s a -- q k = 1
sprung s2 a -- a
"""


def test_independent_errors_are_reported_together(write_model):
    err = model_error(write_model, SEVERAL)
    expected = [
        (1, 11, "unknown name 'y'"),
        (2, 13, "unknown unit 'furlong'"),
        (3, 15, "'J' of inertia 'a' must be"),
        (4, 15, "unknown node 'q' in spring 's'"),
        (4, 21, "'k' of spring 's' must be a torsional stiffness"),
        (5, 1, "unknown element kind 'sprung'"),
    ]
    assert [(d.span.line, d.span.col) for d in err.diagnostics] == \
        [(line, col) for line, col, _ in expected]
    for d, (_, _, start) in zip(err.diagnostics, expected, strict=True):
        assert d.message.startswith(start), d.message
    rendered = err.render()
    assert rendered.count(": error: ") == 6
    assert str(err) == rendered


def test_independent_errors_through_the_cli(write_model):
    path = write_model(SEVERAL)
    result = run_ptmc("check", path)
    assert result.returncode == 1
    assert "Traceback" not in result.stderr
    heads = [ln for ln in result.stderr.splitlines() if ": error: " in ln]
    assert [tuple(map(int, re.match(rf"{re.escape(str(path))}:(\d+):(\d+): error: ", h).groups()))
            for h in heads] == [(1, 11), (2, 13), (3, 15), (4, 15), (4, 21), (5, 1)]


# --- rendering ------------------------------------------------------------------------------


def test_render_header_source_line_and_caret(write_model):
    path = write_model(with_nodes("spring s a -- b k = 0.1 kg*m^2"))
    with pytest.raises(ptmc.ModelError) as info:
        ptmc.load(str(path))
    lines = info.value.render().splitlines()
    assert lines[0] == (f"{path}:4:21: error: 'k' of spring 's' must be a torsional stiffness "
                        "(N*m/rad), but '0.1 kg*m^2' is a quantity in kg*m^2")
    assert lines[1] == "    spring s a -- b k = 0.1 kg*m^2"
    assert lines[2] == "    " + " " * 20 + "^" + "~" * (len("0.1 kg*m^2") - 1)
    assert lines[2].index("^") == lines[1].index("0.1")
    assert len(lines) == 3


def test_render_single_character_caret(write_model):
    err = model_error(write_model, "param x = 1 $\n")
    _, source, caret = err.render().splitlines()
    assert source == "    param x = 1 $"
    assert caret == "    " + " " * 12 + "^"


def test_render_starts_with_file_line_col(write_model):
    err = model_error(write_model, with_nodes("sprung s a -- b"))
    path = err.diagnostics[0].span.source.name
    assert re.match(rf"^{re.escape(path)}:4:1: error: unknown element kind 'sprung'",
                    err.render())


def test_render_keeps_tabs_under_the_source(write_model):
    err = model_error(write_model, "param x =\t1\tfoo\n")
    _, source, caret = err.render().splitlines()
    assert source == "    param x =\t1\tfoo"
    assert caret == "    " + "         \t \t" + "^~~"


def test_render_of_a_note(write_model):
    err = model_error(write_model, with_nodes("inertia a J = J1"))
    path = err.diagnostics[0].span.source.name
    lines = err.render().splitlines()
    assert lines[0].startswith(f"{path}:4:9: error: duplicate name 'a'")
    assert lines[3] == f"{path}:2:9: note: first declared here"
    assert lines[4] == "    inertia a J = J1"
    assert lines[5] == "            ^"


def test_render_of_an_error_at_the_end_of_the_file(write_model):
    err = model_error(write_model, "param x = (1")
    lines = err.render().splitlines()
    assert lines[0].split(": error: ")[0].endswith(":1:13")
    assert lines[2] == "    " + " " * 12 + "^"


def test_cli_prints_the_rendered_error(write_model):
    path = write_model(with_nodes("spring s a -- b k = 0.1 kg*m^2"))
    result = run_ptmc("check", path)
    assert result.returncode == 1
    assert result.stdout == ""
    assert "Traceback" not in result.stderr
    lines = result.stderr.splitlines()
    assert re.match(rf"^{re.escape(str(path))}:4:21: error: 'k' of spring 's'", lines[0])
    assert lines[1] == "    spring s a -- b k = 0.1 kg*m^2"
    assert lines[2] == "    " + " " * 20 + "^~~~~~~~~~"


# --- usage errors and parameter overrides ---------------------------------------------------

SEED000 = str(STDLIB / "seed000_manual_3dof.ptm")


def test_override_of_an_unknown_parameter():
    with pytest.raises(ptmc.UsageError, match=r"the model has no parameter 'nosuch' "
                       r"\(parameters: J1, J2, J3, k2,"):
        ptmc.load(SEED000, params={"nosuch": 1})


def test_override_of_an_unknown_parameter_did_you_mean():
    with pytest.raises(ptmc.UsageError, match="no parameter 'k22'; did you mean 'k2'"):
        ptmc.load(SEED000, params={"k22": 1})


def test_override_naming_a_node_is_a_usage_error():
    with pytest.raises(ptmc.UsageError, match="no parameter 'engine'"):
        ptmc.load(SEED000, params={"engine": 1})


def test_override_with_a_unit_of_the_wrong_dimension():
    with pytest.raises(ptmc.UsageError, match=re.escape(
            "params['k2'] = '1 kg': 'k2' is a quantity in N*m/rad, but the value is a "
            "quantity in kg")):
        ptmc.load(SEED000, params={"k2": "1 kg"})


def test_override_of_a_dimensionless_parameter_with_a_unit():
    with pytest.raises(ptmc.UsageError, match="'n' is a dimensionless number"):
        ptmc.load(SEED000, params={"n": "2 N*m"})


@pytest.mark.parametrize(("value", "message"), [
    ("abc", "unknown name 'abc'"),
    ("1 furlong", "unknown unit 'furlong'"),
    ("1 $", "unexpected character '$'"),
    ("1/0", "division by zero"),
])
def test_override_that_is_not_a_value(value, message):
    with pytest.raises(ptmc.UsageError, match=re.escape(f"params['k2'] = {value!r}: {message}")):
        ptmc.load(SEED000, params={"k2": value})


def test_missing_model_file_is_a_usage_error(tmp_path):
    with pytest.raises(ptmc.UsageError, match="cannot read model '.*nosuch.ptm': "
                       "No such file or directory"):
        ptmc.load(str(tmp_path / "nosuch.ptm"))


def test_missing_stdlib_model_is_a_usage_error():
    with pytest.raises(ptmc.UsageError, match="no such model in the bundled library"):
        ptmc.load("stdlib:nosuch")


def test_unknown_state_is_a_usage_error():
    model = ptmc.load(SEED000)
    with pytest.raises(ptmc.UsageError, match=r"has no state 'nosuch' \(states: default\)"):
        model.matrices("nosuch")
    with pytest.raises(ptmc.UsageError):
        model.modes("nosuch")


@pytest.mark.parametrize("value", ["1500 N*m/deg", "1500N*m/deg", "1500 N*m/deg "])
def test_override_with_a_unit_is_converted_to_si(value):
    model = ptmc.load(SEED000, params={"k2": value.strip()})
    assert model.parameters["k2"] == (pytest.approx(1500 * 180 / math.pi), "N*m/rad")
    assert model.system.parameter("k2").overridden


def test_override_without_a_unit_is_taken_in_si():
    assert ptmc.load(SEED000, params={"k2": 1500}).parameters["k2"][0] == 1500.0
    assert ptmc.load(SEED000, params={"k2": "1500"}).parameters["k2"][0] == 1500.0


def test_parameters_defined_from_an_overridden_one_follow(write_model):
    path = write_model("param k = 1 N*m/rad\nparam k2 = 2*k\n")
    model = ptmc.load(str(path), params={"k": "90 N*m/deg"})
    assert model.parameters["k2"][0] == pytest.approx(2 * 90 * 180 / math.pi)


def test_cli_override_of_an_unknown_parameter():
    result = run_ptmc("check", SEED000, "-p", "nosuch=1")
    assert result.returncode == 2
    assert result.stderr.startswith("ptmc: error: -p nosuch=…: the model has no parameter "
                                    "'nosuch'")
    assert "Traceback" not in result.stderr


def test_cli_override_with_a_unit_of_the_wrong_dimension():
    result = run_ptmc("check", SEED000, "-p", "k2=1 kg")
    assert result.returncode == 2
    assert "'k2' is a quantity in N*m/rad, but the value is a quantity in kg" in result.stderr
    assert "Traceback" not in result.stderr


def test_cli_unknown_state():
    result = run_ptmc("matrices", SEED000, "--state", "nosuch")
    assert result.returncode == 2
    assert result.stderr.startswith("ptmc: error: model 'seed000_manual_3dof' has no state "
                                    "'nosuch'")
    assert "Traceback" not in result.stderr


def test_cli_missing_file(tmp_path):
    result = run_ptmc("check", tmp_path / "nosuch.ptm")
    assert result.returncode == 2
    assert "ptmc: error: cannot read model" in result.stderr
    assert "Traceback" not in result.stderr


def test_cli_malformed_override():
    result = run_ptmc("check", SEED000, "-p", "k2")
    assert result.returncode == 2
    assert "ptmc: error: -p expects NAME=VALUE, got 'k2'" in result.stderr


def test_cli_override_with_a_unit_is_converted_to_si():
    result = run_ptmc("matrices", SEED000, "--format", "json", "-p", "k2=1500 N*m/deg")
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    assert doc["parameters"]["k2"] == {"value": pytest.approx(1500 * 180 / math.pi),
                                       "unit": "N*m/rad"}


# --- hints and edge cases found while testing -------------------------------------------


@pytest.mark.parametrize(("line", "col"), [
    ("shaft s a -- b k = 1 N*m/rad c = 1 N*m*s/rad", 30),
    ("shaft s a -- b k = J1 c = 1 N*m*s/rad", 23),
], ids=["after-a-unit", "after-a-name"])
def test_missing_comma_hint(write_model, line, col):
    err = model_error(write_model, with_nodes(line))
    assert_first(err, 4, col, "separate attributes with ','")
    assert "after a unit" not in err.diagnostics[0].message


def test_missing_equals_before_a_name_hint(write_model):
    err = model_error(write_model, with_nodes("spring s a -- b k k2"))
    assert_first(err, 4, 19, "expected '=' after 'k', got name 'k2'")


@pytest.mark.parametrize(("line", "col", "fragment"), [
    ("spring s a --", 14, "node"),
    ("spring s a -- b k = 1 N*m/rad,", 31, "attribute"),
    ("coupling c a -- b\nstate s1: lock", 15, "coupling"),
], ids=["node-after-dashes", "attribute-after-comma", "coupling-after-lock"])
def test_missing_name_at_end_of_line(write_model, line, col, fragment):
    err = model_error(write_model, with_nodes(line))
    first = err.diagnostics[0]
    assert (first.span.col, fragment in first.message) == (col, True), err.render()
    assert "expected a value" not in first.message


@pytest.mark.parametrize(("text", "col"), [
    ("inertai a J = 1 kg*m^2\n", 13),
    ("inertai a\n", 10),
], ids=["with-attributes", "bare"])
def test_misspelled_inertia_keyword(write_model, text, col):
    err = model_error(write_model, text)
    first = err.diagnostics[0]
    assert first.span.line == 1
    assert "'inertai' is not a keyword; did you mean 'inertia'?" in first.message


def test_unexpected_end_of_line_wording(write_model):
    err = model_error(write_model, "param x = (1\n")
    assert_first(err, 1, 13, "expected ')'")
    assert "unexpected the end" not in err.diagnostics[0].message


def test_attribute_message_uses_the_right_article(write_model):
    err = model_error(write_model, "inertia a J = 1 N\n")
    assert_first(err, 1, 15, "'J' of inertia 'a' must be an inertia (kg*m^2)")


@pytest.mark.parametrize("text", ["= 1\n", "param x = 1\n42\n"], ids=["equals", "number"])
def test_unexpected_token_at_statement_start(write_model, text):
    err = model_error(write_model, text)
    first = err.diagnostics[0]
    assert (first.span.line, first.span.col) == (text.count("\n"), 1)
    assert "at the start of a statement" in first.message


@pytest.mark.parametrize(("text", "col", "fragment"), [
    ("param x == 1\n", 10, "write a single '='"),
    ("param x = 1; param y = 2\n", 12, "statements end at the end of the line"),
], ids=["double-equals", "semicolon"])
def test_hints_for_double_equals_and_semicolon(write_model, text, col, fragment):
    assert_first(model_error(write_model, text), 1, col, fragment)


def test_gear_ratio_zero(write_model):
    err = model_error(write_model, with_nodes("gear g a -- b ratio = 0"))
    first = err.diagnostics[0]
    assert first.span.line == 4
    assert "loop" not in first.message
    assert "zero" in first.message or "0" in first.message


@pytest.mark.parametrize("value", ["1 furlong", "1e400"], ids=["unknown-unit", "not-finite"])
def test_no_cascade_from_a_bad_parameter(write_model, value):
    err = model_error(write_model, f"param x = {value}\nparam y = x\n")
    assert [d.span.line for d in err.diagnostics] == [1]


def test_non_finite_override_is_a_usage_error():
    with pytest.raises(ptmc.UsageError, match="k2"):
        ptmc.load(SEED000, params={"k2": "1e400"})


def test_negative_inertia(write_model):
    err = model_error(write_model, "inertia a J = -1 kg*m^2\n")
    first = err.diagnostics[0]
    assert first.span is not None and first.span.line == 1
    assert "'a'" in first.message
    assert "node  is" not in first.message


def test_did_you_mean_prefers_a_transposition(write_model):
    err = model_error(write_model, "param J = 1 kg*m^2\ninertia inertia1 J = J\n"
                      "inertia inertia2 J = J\ninertia inertia3 J = J\n"
                      "spring s inertia1 -- inerti2a k = 1 N*m/rad\n")
    assert_first(err, 5, 22, "did you mean 'inertia2'?")


@pytest.mark.parametrize(("line", "col", "fragment"), [
    ("mesh m a -- b ra = -30 mm, rb = 60 mm, k = 1e8 N/m", 15,
     "mesh 'm': the base radius 'ra' must be positive"),
    ("spring s a -- b k = 1 N*m / rad", 29, "it is a unit: write units right after the number"),
    ("param z = 0\ngear g a -- b ratio = 1/z", 15, "'ratio' of gear 'g' is not a finite number"),
], ids=["negative-mesh-radius", "spaced-unit", "infinite-ratio"])
def test_value_checks(write_model, line, col, fragment):
    err = model_error(write_model, with_nodes(line))
    first = err.diagnostics[0]
    assert first.span.col == col and fragment in first.message, err.render()
