"""``dog NAME a -- b``: a dog clutch, engaged and disengaged by gear states and schedules.

Engaged, it is the rigid constraint θ_a = θ_b. Engaging while ω_rel = ω_b − ω_a ≠ 0 is an
impulsive lock that conserves angular momentum (the speeds jump to the momentum-weighted
common motion) and dissipates the kinetic energy difference, which is reported. With
``sync = 1`` an engage command waits for synchronisation: the dog locks when ω_rel crosses
0. Its ``.tau`` is the torque it passes to b (zero while disengaged).
"""

from __future__ import annotations

import sympy as sp

from ..core.ir import Element
from ..core.symbols import constraint_force
from ..core.units import DIMENSIONLESS
from . import friction
from .base import AttributeSpec, Contribution, ElementKind, Hybrid, lock_row, register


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
        row = lock_row(element)
        hybrid = Hybrid("dog", friction.relative_speed(ports), sync=element.attr("sync"))
        return Contribution(ports, constraints=(row,), hybrid=hybrid,
                            torque=-constraint_force(element.name))
