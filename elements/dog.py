"""``dog NAME a -- b``: a dog clutch, engaged and disengaged by gear states and schedules.

Engaged, it is the rigid constraint θ_a = θ_b. Engaging while ω_rel = ω_b − ω_a ≠ 0 is an
impulsive lock that conserves angular momentum (the speeds jump to the momentum-weighted
common motion) and dissipates the kinetic energy difference, which is reported. With
``sync = 1`` an engage command (``at T: engage NAME``, or a gear state that locks it) arms
the dog, which waits for synchronisation: it locks when ω_rel crosses 0. Its ``.tau`` is
the torque it passes to b (zero while disengaged).

Modes: disengaged, engaged (locks), and armed — twice, for ω_rel > 0 and ω_rel < 0 when
the command came, so that each has the one event function that crosses at ω_rel = 0.
"""

from __future__ import annotations

import sympy as sp

from ..core.ir import Element
from ..core.symbols import STILL, constraint_force
from ..core.units import DIMENSIONLESS
from . import friction
from .base import AttributeSpec, Contribution, ElementKind, lock_row, register
from .hybrid import DISENGAGE, ENGAGE, Discrete, Mode, rule

DISENGAGED, ENGAGED, ARMED_UP, ARMED_DOWN = range(4)


def engageable(w_rel: sp.Expr, sync: sp.Expr) -> Discrete:
    """The modes and rules of a dog clutch or coupling engaged by commands; ``sync`` (1 or
    0) says whether an engage waits for ω_rel = 0."""
    waits = sp.Eq(sync, 1)
    modes = (Mode("disengaged"), Mode("engaged", locks=True),
             Mode("armed", events=(w_rel,)), Mode("armed", events=(-w_rel,)))
    rules = (
        rule(ARMED_UP, ENGAGED, w_rel <= STILL),
        rule(ARMED_DOWN, ENGAGED, -w_rel <= STILL),
        rule((DISENGAGED, ARMED_UP, ARMED_DOWN), ARMED_UP, waits & (w_rel > STILL),
             command=ENGAGE),
        rule((DISENGAGED, ARMED_UP, ARMED_DOWN), ARMED_DOWN, waits & (w_rel < -STILL),
             command=ENGAGE),
        rule((DISENGAGED, ARMED_UP, ARMED_DOWN), ENGAGED, command=ENGAGE, impulsive=True),
        rule(None, DISENGAGED, command=DISENGAGE),
    )
    return Discrete(modes, rules, unlocked=DISENGAGED, locked=ENGAGED)


@register
class Dog(ElementKind):
    keyword = "dog"
    summary = "dog clutch: engaged by states and schedules, impulsive or synchronised"
    lockable = True
    attributes = (AttributeSpec("sync", DIMENSIONLESS, "flag", "1: wait for w_rel = 0 before "
                                "locking", default=sp.Integer(0)),)

    def check(self, values):
        return [("sync", "'sync' is 0 or 1")] if values.get("sync") not in (0.0, 1.0) else []

    def contribute(self, element: Element) -> Contribution:
        ports = element.ports
        return Contribution(ports, constraints=(lock_row(element),),
                            discrete=engageable(friction.relative_speed(ports),
                                                element.attr("sync")),
                            torque=-constraint_force(element.name))
