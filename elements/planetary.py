"""``planetary NAME sun -- carrier -- ring zs = …, zr = …``: a rigid simple planetary set.

The Willis constraint (1 + ρ)·θ_carrier = θ_sun + ρ·θ_ring with ρ = zr/zs (ring over sun
tooth count) ties the three members; it is eliminated like every rigid constraint. Each
coordinate is positive in the set's common sense of rotation. Optional member inertias
Js, Jc, Jr [kg·m²] add to the three nodes (planet spin inertia is not modelled). Its
``.tau`` is the constraint torque on the carrier, −(1 + ρ)·λ, with λ that on the sun.
"""

from __future__ import annotations

import sympy as sp

from ..core.ir import Element
from ..core.symbols import constraint_force
from ..core.units import DIMENSIONLESS, INERTIA
from .base import (
    NONNEGATIVE,
    POSITIVE,
    AttributeSpec,
    ConstraintRow,
    Contribution,
    ElementKind,
    register,
)

ZERO = sp.Integer(0)


@register
class Planetary(ElementKind):
    keyword = "planetary"
    summary = "rigid simple planetary set: Willis constraint on sun, carrier and ring"
    allow_ground = False
    port_names = ("sun", "carrier", "ring")
    attributes = (
        AttributeSpec("zs", DIMENSIONLESS, "tooth count", "sun tooth count", bound=POSITIVE),
        AttributeSpec("zr", DIMENSIONLESS, "tooth count", "ring tooth count", bound=POSITIVE),
        AttributeSpec("Js", INERTIA, "inertia", "sun inertia [kg*m^2]", default=ZERO,
                      bound=NONNEGATIVE),
        AttributeSpec("Jc", INERTIA, "inertia", "carrier inertia [kg*m^2]", default=ZERO,
                      bound=NONNEGATIVE),
        AttributeSpec("Jr", INERTIA, "inertia", "ring inertia [kg*m^2]", default=ZERO,
                      bound=NONNEGATIVE),
    )

    def check(self, values: dict[str, float]) -> list[tuple[str, str]]:
        if values["zr"] <= values["zs"]:
            return [("zr", "the ring must have more teeth than the sun")]
        return []

    def contribute(self, element: Element) -> Contribution:
        rho = element.attr("zr") / element.attr("zs")
        sun, carrier, ring = element.ports
        row = ConstraintRow(element.name, ((sun, sp.Integer(1)), (ring, rho),
                                           (carrier, -(1 + rho))),
                            grounded=False, lockable=False)
        inertias = tuple(element.attr(j) for j in ("Js", "Jc", "Jr"))
        mass = None
        if any(j != 0 for j in inertias):
            mass = tuple(tuple(inertias[i] if i == j else ZERO for j in range(3))
                         for i in range(3))
        return Contribution(element.ports, mass=mass, constraints=(row,),
                            torque=-(1 + rho) * constraint_force(element.name))
