"""``damper NAME a -- b c = …``: a viscous torsional damper, τ = c·(ω_b − ω_a) [N·m]."""

from __future__ import annotations

from ...dsl.units import TORSIONAL_DAMPING
from ..ir import Element
from .base import AttributeSpec, Contribution, ElementKind, register, two_port


@register
class Damper(ElementKind):
    keyword = "damper"
    summary = "viscous torsional damper between two nodes, or a node and ground"
    attributes = (
        AttributeSpec("c", TORSIONAL_DAMPING, "torsional damping", "damping [N*m*s/rad]"),
    )

    def contribute(self, element: Element) -> Contribution:
        return Contribution(element.ports, damping=two_port(element.attr("c")))
