"""``coupling NAME a -- b``: an ideal lockable coupling, the kinematic core of clutches.

Locked (in a state that says ``lock NAME``) it is the rigid constraint θ_a = θ_b, or θ_a = 0
when b is ground (a brake). Open it transmits nothing. Which states lock it is declared with
``state``; it is open in every state that does not lock it. Its ``.tau`` is the torque it
passes to b, −λ (λ being the constraint torque on a; zero while open).
"""

from __future__ import annotations

from ..core.ir import Element
from ..core.symbols import constraint_force
from .base import Contribution, ElementKind, Hybrid, lock_row, register, speed


@register
class Coupling(ElementKind):
    keyword = "coupling"
    summary = "ideal lockable coupling: rigid θ_a = θ_b in states that lock it, open otherwise"
    lockable = True

    def contribute(self, element: Element) -> Contribution:
        row = lock_row(element)
        # in a simulation it behaves as a dog clutch: locked as the gear state says, and
        # engaged or disengaged by schedules (impulsively)
        hybrid = Hybrid("dog", speed(element.ports[1]) - speed(element.ports[0]))
        return Contribution(element.ports, constraints=(row,), hybrid=hybrid,
                            torque=-constraint_force(element.name))
