"""``gear NAME a -- b ratio = n``: an ideal rigid gear pair, the constraint θ_a = n·θ_b.

n = ω_a/ω_b (input over output when written ``input -- output``); a negative n states an
explicit reversal. Both coordinates are positive in their own drive direction, so a plain
external pair has n > 0. The constraint is eliminated from the equations, never replaced
by a stiff spring. Optional gear inertias Ja, Jb [kg·m²] add to the two nodes. Its ``.tau``
is the constraint torque on b, −n·λ, with λ the constraint torque on a.
"""

from __future__ import annotations

import sympy as sp

from ..core.ir import Element
from ..core.symbols import constraint_force
from ..core.units import DIMENSIONLESS, INERTIA
from .base import (
    NONNEGATIVE,
    AttributeSpec,
    ConstraintRow,
    Contribution,
    ElementKind,
    lumped,
    register,
)

ZERO = sp.Integer(0)


@register
class Gear(ElementKind):
    keyword = "gear"
    summary = "rigid gear pair: constraint θ_a = ratio·θ_b"
    allow_ground = False
    attributes = (
        AttributeSpec("ratio", DIMENSIONLESS, "dimensionless ratio", "speed ratio ω_a/ω_b "
                      "(may vary in time: an expression of t or a table of time)", time=True),
        AttributeSpec("Ja", INERTIA, "inertia", "inertia of the gear on a [kg*m^2]",
                      default=ZERO, bound=NONNEGATIVE),
        AttributeSpec("Jb", INERTIA, "inertia", "inertia of the gear on b [kg*m^2]",
                      default=ZERO, bound=NONNEGATIVE),
    )

    def check(self, values: dict[str, float]) -> list[tuple[str, str]]:
        if values.get("ratio") == 0:
            return [("ratio", "a gear ratio must not be zero (it would hold the first node "
                              "still)")]
        return []

    def contribute(self, element: Element) -> Contribution:
        a, b = element.ports
        ja, jb = element.attr("Ja"), element.attr("Jb")
        row = ConstraintRow(element.name, ((a, sp.Integer(1)), (b, -element.attr("ratio"))),
                            grounded=False, lockable=False)
        return Contribution(element.ports, mass=lumped(ja, jb) if (ja, jb) != (0, 0) else None,
                            constraints=(row,),
                            torque=-element.attr("ratio") * constraint_force(element.name))
