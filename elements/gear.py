"""``gear NAME a -- b ratio = n``: an ideal rigid gear pair, the constraint θ_a = n·θ_b.

n = ω_a/ω_b (input over output when written ``input -- output``); a negative n states an
explicit reversal. Instead of ``ratio``, the tooth counts ``za``, ``zb`` (n = zb/za) or the
pitch radii ``ra``, ``rb`` [m] (n = rb/ra) of the gears on a and b may be given.
Both coordinates are positive in their own drive direction, so a plain
external pair has n > 0. The constraint is eliminated from the equations, never replaced
by a stiff spring. Optional gear inertias Ja, Jb [kg·m²] add to the two nodes. Its ``.tau``
is the torque on b, −n·λ, with λ the constraint torque on a.

**Losses** (as Modelica's LossyGear, Pelchen, Schweiger & Otter 2002): with ``eta_ab`` (the
efficiency while power flows from a to b; a constant or a table of |ω_a|), ``eta_ba`` (b to
a; default ``eta_ab``) and ``bearing`` (a friction torque [N·m] on a, opposing ω_a) the gear
is a hybrid element (:mod:`.lossy_gear`): the kinematics stay θ_a = n·θ_b, the torque on b
becomes −n·g·λ with g = η_ab while a drives and 1/η_ba while b drives, and at standstill it
sticks, as a friction element does, while the torques on it lie in the band the losses can
hold.
"""

from __future__ import annotations

import sympy as sp

from ..core.ir import Element
from ..core.symbols import constraint_force
from ..core.units import DIMENSIONLESS, INERTIA, LENGTH
from .base import (
    NONNEGATIVE,
    POSITIVE,
    AttributeSpec,
    ConstraintRow,
    Contribution,
    ElementKind,
    lumped,
    register,
)
from .lossy_gear import LOSS_ATTRIBUTES, efficiency_bounds, efficiency_problems, lossy_gear

ZERO = sp.Integer(0)
RATIO_WAYS = (("ratio",), ("za", "zb"), ("ra", "rb"))  # the ways of giving the ratio


@register
class Gear(ElementKind):
    keyword = "gear"
    summary = "rigid gear pair: constraint θ_a = ratio·θ_b"
    allow_ground = False
    attributes = (
        AttributeSpec("ratio", DIMENSIONLESS, "dimensionless ratio", "speed ratio ω_a/ω_b (may "
                      "vary in time: an expression of t or a table of time); or the tooth "
                      "counts za, zb, or the pitch radii ra, rb", optional=True, time=True),
        AttributeSpec("za", DIMENSIONLESS, "tooth count", "tooth count of the gear on a",
                      optional=True, bound=POSITIVE),
        AttributeSpec("zb", DIMENSIONLESS, "tooth count", "tooth count of the gear on b",
                      optional=True, bound=POSITIVE),
        AttributeSpec("ra", LENGTH, "length", "pitch radius of the gear on a [m]",
                      optional=True, bound=POSITIVE, noun="pitch radius"),
        AttributeSpec("rb", LENGTH, "length", "pitch radius of the gear on b [m]",
                      optional=True, bound=POSITIVE, noun="pitch radius"),
        AttributeSpec("Ja", INERTIA, "inertia", "inertia of the gear on a [kg*m^2]",
                      default=ZERO, bound=NONNEGATIVE),
        AttributeSpec("Jb", INERTIA, "inertia", "inertia of the gear on b [kg*m^2]",
                      default=ZERO, bound=NONNEGATIVE),
        *LOSS_ATTRIBUTES,
    )

    def required(self, given: set[str]) -> tuple[str, ...]:
        return next((way for way in RATIO_WAYS[1:] if set(way) & given), RATIO_WAYS[0])

    def check_given(self, given: set[str]) -> list[tuple[str | None, str]]:
        ways = [way for way in RATIO_WAYS if set(way) & given]
        if len(ways) > 1:
            second = next(n for n in ways[1] if n in given)
            return [(second, "give one of 'ratio', the tooth counts 'za', 'zb' or the pitch "
                             "radii 'ra', 'rb'")]
        return efficiency_problems(given)

    def derive(self, values: dict[str, sp.Expr], given: set[str]) -> dict[str, sp.Expr]:
        if "za" in given:
            return {"ratio": values["zb"] / values["za"]}
        if "ra" in given:
            return {"ratio": values["rb"] / values["ra"]}
        return {}

    def check(self, values: dict[str, float]) -> list[tuple[str, str]]:
        if "ratio" in values and values["ratio"] == 0:
            return [("ratio", "a gear ratio must not be zero (it would hold the first node "
                              "still)")]
        return efficiency_bounds(values)

    def contribute(self, element: Element) -> Contribution:
        a, b = element.ports
        ja, jb = element.attr("Ja"), element.attr("Jb")
        if "eta_ab" in element.attrs or element.attr("bearing") != 0:
            return lossy_gear(element, lumped(ja, jb) if (ja, jb) != (0, 0) else None)
        row = ConstraintRow(element.name, ((a, sp.Integer(1)), (b, -element.attr("ratio"))),
                            grounded=False, lockable=False)
        return Contribution(element.ports, mass=lumped(ja, jb) if (ja, jb) != (0, 0) else None,
                            constraints=(row,),
                            torque=-element.attr("ratio") * constraint_force(element.name))
