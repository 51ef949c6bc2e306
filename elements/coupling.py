"""``coupling NAME a -- b``: an ideal lockable coupling, the kinematic core of clutches.

Locked (in a state that says ``lock NAME``) it is the rigid constraint θ_a = θ_b, or θ_a = 0
when b is ground (a brake). Open it transmits nothing. Which states lock it is declared with
``state``; it is open in every state that does not lock it. In a simulation it behaves as a
dog clutch: locked as the gear state says, and engaged or disengaged by schedules
(impulsively). Its ``.tau`` is the torque it passes to b, −λ (λ being the constraint torque
on a; zero while open).
"""

from __future__ import annotations

import sympy as sp

from ..core.ir import Element
from ..core.symbols import constraint_force
from .base import Contribution, ElementKind, lock_row, register
from .dog import engageable
from .friction import relative_speed


@register
class Coupling(ElementKind):
    keyword = "coupling"
    summary = "ideal lockable coupling: rigid θ_a = θ_b in states that lock it, open otherwise"
    lockable = True

    def contribute(self, element: Element) -> Contribution:
        return Contribution(element.ports, constraints=(lock_row(element),),
                            discrete=engageable(relative_speed(element.ports), sp.Integer(0)),
                            torque=-constraint_force(element.name))
