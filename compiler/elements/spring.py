"""``spring NAME a -- b k = …``: a massless torsional spring, τ = k·(θ_b − θ_a) [N·m]."""

from __future__ import annotations

from ...dsl.units import TORSIONAL_STIFFNESS
from ..ir import Element
from .base import AttributeSpec, Contribution, ElementKind, register, two_port


@register
class Spring(ElementKind):
    keyword = "spring"
    summary = "torsional spring between two nodes, or a node and ground"
    attributes = (
        AttributeSpec("k", TORSIONAL_STIFFNESS, "torsional stiffness", "stiffness [N*m/rad]"),
    )

    def contribute(self, element: Element) -> Contribution:
        return Contribution(element.ports, stiffness=two_port(element.attr("k")))
