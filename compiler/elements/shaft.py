"""``shaft NAME a -- b k = …, c = …, J = …``: spring and damper in parallel.

Its torque on b is τ = k·(θ_a − θ_b) + c·(ω_a − ω_b) [N·m] (and −τ acts on a). An optional
shaft inertia J [kg·m²] is lumped half on each end (the half on a ground end is dropped).
"""

from __future__ import annotations

import sympy as sp

from ...dsl.units import INERTIA, TORSIONAL_DAMPING, TORSIONAL_STIFFNESS
from ..ir import Element
from .base import (
    AttributeSpec,
    Contribution,
    ElementKind,
    angle,
    lumped,
    register,
    speed,
    two_port,
)

ZERO = sp.Integer(0)


@register
class Shaft(ElementKind):
    keyword = "shaft"
    summary = "shaft: torsional spring with parallel viscous damping and optional inertia"
    attributes = (
        AttributeSpec("k", TORSIONAL_STIFFNESS, "torsional stiffness", "stiffness [N*m/rad]"),
        AttributeSpec("c", TORSIONAL_DAMPING, "torsional damping", "damping [N*m*s/rad]",
                      default=ZERO),
        AttributeSpec("J", INERTIA, "inertia", "shaft inertia, half lumped on each end "
                      "[kg*m^2]", default=ZERO),
    )

    def contribute(self, element: Element) -> Contribution:
        half = element.attr("J") / 2
        a, b = element.ports
        k, c = element.attr("k"), element.attr("c")
        twist, rate = angle(a) - angle(b), speed(a) - speed(b)
        return Contribution(
            element.ports,
            torque=k * twist + c * rate,
            potential=k * twist**2 / 2,
            dissipation=c * rate**2,
            mass=lumped(half, half) if element.attr("J") != 0 else None,
            damping=two_port(element.attr("c")) if element.attr("c") != 0 else None,
            stiffness=two_port(element.attr("k")),
        )
