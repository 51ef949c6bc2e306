"""``spring NAME a -- b k = …``: a massless torsional spring.

Its torque on b is τ = k·(θ_a − θ_b) [N·m]: positive when a leads b, i.e. when the spring
passes drive torque from a to b (and −τ acts on a).
"""

from __future__ import annotations

from ..core.ir import Element
from ..core.units import TORSIONAL_STIFFNESS
from .base import (
    NONNEGATIVE,
    AttributeSpec,
    Contribution,
    ElementKind,
    angle,
    register,
    square,
    two_port,
)


@register
class Spring(ElementKind):
    keyword = "spring"
    summary = "torsional spring between two nodes, or a node and ground"
    attributes = (
        AttributeSpec("k", TORSIONAL_STIFFNESS, "torsional stiffness", "stiffness [N*m/rad]",
                      bound=NONNEGATIVE),
    )

    def contribute(self, element: Element) -> Contribution:
        a, b = element.ports
        k, twist = element.attr("k"), angle(a) - angle(b)
        return Contribution(element.ports, stiffness=two_port(k), torque=k * twist,
                            potential=k * square(twist) / 2)
