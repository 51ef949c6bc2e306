"""``shaft NAME a -- b k = …, c = …, J = …``: spring and damper in parallel.

τ = k·(θ_b − θ_a) + c·(ω_b − ω_a) [N·m]. An optional shaft inertia J [kg·m²] is lumped
half on each end (the half on a ground end is dropped).
"""

from __future__ import annotations

import sympy as sp

from ...dsl.units import INERTIA, TORSIONAL_DAMPING, TORSIONAL_STIFFNESS
from ..ir import Element
from .base import AttributeSpec, Contribution, ElementKind, lumped, register, two_port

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
        return Contribution(
            element.ports,
            mass=lumped(half, half) if element.attr("J") != 0 else None,
            damping=two_port(element.attr("c")) if element.attr("c") != 0 else None,
            stiffness=two_port(element.attr("k")),
        )
