"""``differential NAME case -- left -- right``: a rigid bevel-gear differential.

    differential diff final -- half_left -- half_right  Jp = 2e-3 kg*m^2, ip = 1.6

The case (the final gear, housing and spider pins) turns at the mean of the two half-axle
gears (seed 002, eq. 19):

    2·θ_case = θ_left + θ_right,

a rigid constraint, eliminated like every other. Each coordinate is positive in the common
sense of rotation of the axle. The spider (planet) gears spin on their pins at
θ_p = i_p·(θ_left − θ_case) (= i_p·(θ_left − θ_right)/2 under the constraint; i_p, ``ip``,
is the speed ratio of the spider gear to the half-axle gear); their spin inertia Jp
[kg·m²], the sum over the spider gears, adds ½·Jp·θ̇_p² to the kinetic energy, i.e. the
mass matrix Jp·i_p²/4·[[1, −1], [−1, 1]] over (θ_left, θ_right). Optional member inertias
Jc, Jl, Jr [kg·m²] add to the three nodes. With the case and the left gear as coordinates
the mass matrix is seed 002's eq. 21. A port may be ``ground`` (a locked wheel, or a held
case: the axle gears then turn opposite). With λ the force of the row
(2, −1, −1)·(θ_case, θ_left, θ_right), the constraint torques are 2λ on the case and −λ on
each half-axle gear: equal shares, whatever the wheels do. Its ``.tau`` is −λ, the torque
the case passes to each half axle (positive in drive); with Jp the spider inertia's
reaction acts beside it.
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
    port_terms,
    register,
)

ZERO = sp.Integer(0)


@register
class Differential(ElementKind):
    keyword = "differential"
    summary = "rigid bevel-gear differential: 2·θ_case = θ_left + θ_right, spider inertia"
    port_names = ("case", "left", "right")
    attributes = (
        AttributeSpec("Jp", INERTIA, "inertia", "spin inertia of the spider gears, summed "
                      "[kg*m^2]", default=ZERO, bound=NONNEGATIVE),
        AttributeSpec("ip", DIMENSIONLESS, "dimensionless ratio", "speed ratio of a spider "
                      "gear to a half-axle gear", default=sp.Integer(1), bound=POSITIVE,
                      noun="spider ratio"),
        AttributeSpec("Jc", INERTIA, "inertia", "case inertia [kg*m^2]", default=ZERO,
                      bound=NONNEGATIVE),
        AttributeSpec("Jl", INERTIA, "inertia", "left half-axle gear inertia [kg*m^2]",
                      default=ZERO, bound=NONNEGATIVE),
        AttributeSpec("Jr", INERTIA, "inertia", "right half-axle gear inertia [kg*m^2]",
                      default=ZERO, bound=NONNEGATIVE),
    )

    def check_given(self, given: set[str]) -> list[tuple[str | None, str]]:
        if "ip" in given and "Jp" not in given:
            return [("ip", "the spider ratio 'ip' needs the spider inertia 'Jp'")]
        return []

    def contribute(self, element: Element) -> Contribution:
        case, left, right = element.ports
        two = sp.Integer(2)
        terms = port_terms(element.ports, (two, sp.Integer(-1), sp.Integer(-1)))
        row = ConstraintRow(element.name, terms, grounded=None in element.ports,
                            lockable=False)
        spin = element.attr("Jp") * element.attr("ip") ** 2 / 4
        jc, jl, jr = (element.attr(j) for j in ("Jc", "Jl", "Jr"))
        mass = None
        if any(j != 0 for j in (spin, jc, jl, jr)):
            mass = ((jc, ZERO, ZERO), (ZERO, jl + spin, -spin), (ZERO, -spin, jr + spin))
        return Contribution(element.ports, mass=mass, constraints=(row,),
                            torque=-constraint_force(element.name))
