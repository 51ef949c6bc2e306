"""``wheel NAME shaft -- mass r = …``: ideal rolling, the rigid constraint x = r·θ.

The wheel joins a rotational node (its shaft, angle θ [rad]) and a mass (the vehicle,
position x [m]): rolling without slip, v = r·ω, written r·θ_shaft − x_mass = 0 and eliminated
like a gear (never a stiff spring), so in reduced coordinates the vehicle's mass m appears
on the shaft as m·r² when the mass is the coordinate eliminated (declare the mass after the
shaft, or ``keep`` the shaft). With λ the row's constraint force, the mass is pushed by
F = −λ [N] and the shaft feels −r·F [N·m]. ``NAME.tau`` is r·F [N·m], the torque the
shaft drives the vehicle with (the traction torque); ``NAME.force`` is F [N]. The
constraint does no work: r·F·ω = F·v.
"""

from __future__ import annotations

import sympy as sp

from ..core.ir import Element
from ..core.symbols import constraint_force
from ..core.units import LENGTH
from .base import POSITIVE, AttributeSpec, ConstraintRow, Contribution, ElementKind, register


@register
class Wheel(ElementKind):
    keyword = "wheel"
    summary = "ideal rolling wheel: rigid constraint x_mass = r·θ_shaft"
    allow_ground = False
    port_names = ("shaft", "mass")
    translational_ports = (False, True)
    attributes = (AttributeSpec("r", LENGTH, "length", "rolling radius [m]", bound=POSITIVE,
                                noun="rolling radius"),)

    def contribute(self, element: Element) -> Contribution:
        shaft, mass = element.ports
        r = element.attr("r")
        row = ConstraintRow(element.name, ((shaft, r), (mass, sp.Integer(-1))),
                            grounded=False, lockable=False)
        force = -constraint_force(element.name)
        return Contribution(element.ports, constraints=(row,), torque=r * force,
                            outputs=(("force", force, "N"),))
