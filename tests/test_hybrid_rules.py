"""The discrete behaviour an element kind declares is checked when a model uses it: an
incomplete or inconsistent rule set is a located compile-time error, never a silent default
in a runtime."""

from __future__ import annotations

import pytest
import sympy as sp

import ptmc
from ptmc.core.errors import ModelError
from ptmc.elements import base
from ptmc.elements.base import Contribution, ElementKind, lock_row, speed
from ptmc.elements.hybrid import Discrete, Mode, rule


def kind_with(discrete_of, lockable: bool = False):
    class Probe(ElementKind):
        keyword = "rules_probe"
        summary = "a kind made up by this test"

        def contribute(self, element):
            a, b = element.ports
            rows = (lock_row(element),) if lockable else ()
            return Contribution(element.ports, constraints=rows,
                                discrete=discrete_of(speed(a) - speed(b)))
    Probe.lockable = lockable
    return Probe()


@pytest.fixture
def registered():
    def register(kind):
        base._REGISTRY[kind.keyword] = kind
    yield register
    base._REGISTRY.pop("rules_probe", None)


MODEL = """\
model probe
inertia a J = 1 kg*m^2
inertia b J = 1 kg*m^2
rules_probe e a -- b
"""

CASES = [
    ("an event that changes nothing",
     lambda x: Discrete((Mode("one", events=(x,)),), ()),
     False, "mode 'one' of 'rules_probe' has event functions but no rule leaves it"),
    ("a mode never entered",
     lambda x: Discrete((Mode("one"), Mode("two")), ()),
     False, "mode 'two' of 'rules_probe' is never entered"),
    ("a rule to a mode that does not exist",
     lambda x: Discrete((Mode("one", events=(x,)),), (rule(0, 3, x > 0),)),
     False, "rule 1 of 'rules_probe' names a mode that does not exist"),
    ("a holding torque without a hold mode",
     lambda x: Discrete((Mode("one", events=(x,)),), (rule(0, 0, sp.true, hold=sp.true),)),
     False, "needs the holding torque, but no hold mode is given"),
    ("a locking mode without a lockable row",
     lambda x: Discrete((Mode("one", locks=True),), ()),
     False, "has a locking mode but no lockable constraint row"),
    ("an unknown command",
     lambda x: Discrete((Mode("one"),), (rule(0, 0, command="shift"),)),
     False, "answers an unknown command 'shift'"),
]


@pytest.mark.parametrize("what, discrete, lockable, message", CASES, ids=[c[0] for c in CASES])
def test_an_unsound_rule_set_is_a_located_error(registered, write_model, what, discrete,
                                                lockable, message):
    registered(kind_with(discrete, lockable))
    with pytest.raises(ModelError, match="element kind 'rules_probe' cannot be simulated") \
            as err:
        ptmc.load(str(write_model(MODEL)))
    assert message in str(err.value)
    assert err.value.first.span.line == 4 and err.value.first.span.col == 1


def test_a_sound_rule_set_compiles(registered, write_model):
    registered(kind_with(lambda x: Discrete(
        (Mode("open", events=(-x,)), Mode("locked", locks=True, events=(sp.Integer(1),))),
        (rule(0, 1, x >= 0), rule(1, 1, sp.false)), hold_mode=1), lockable=True))
    model = ptmc.load(str(write_model(MODEL)))
    assert model.equations.hybrids[0].discrete.modes[1].name == "locked"


def test_a_rule_condition_holding_a_piecewise_prints_as_the_same_indicator():
    """The code generator folds a condition that compares a Piecewise (a mode-dependent
    level) into its cases before making its 1/0 indicator (SymPy would otherwise spend
    ~1 s per build solving it as intervals): the indicator is the condition's truth."""
    import itertools

    from ptmc.compiler.codegen import _indicator
    x, y, a, b = sp.symbols("x y a b")
    condition = ((x >= -sp.Piecewise((a - 1, y > 0), (b / 2, True)))
                 & (x <= sp.Piecewise((a, (y >= 1) | (y < -1)), (b, True))))
    indicator = _indicator(condition)
    assert not any(isinstance(c, sp.Piecewise) for _, c in indicator.args)  # (folded)
    for values in itertools.product((-2.0, -0.5, 0.0, 0.5, 1.0, 3.0), repeat=2):
        for av, bv in ((2.0, 4.0), (-1.0, 0.5)):
            point = {x: values[0], y: values[1], a: av, b: bv}
            assert indicator.subs(point) == (1 if bool(condition.subs(point)) else 0), point
    assert _indicator(sp.true) == 1 and _indicator(sp.false) == 0
