"""``damper NAME a -- b c = …``: a viscous torsional damper.

Its torque on b is τ = c·(ω_a − ω_b) [N·m] (and −τ acts on a).
"""

from __future__ import annotations

from ..core.ir import Element
from ..core.units import TORSIONAL_DAMPING
from .base import (
    NONNEGATIVE,
    AttributeSpec,
    Contribution,
    ElementKind,
    register,
    speed,
    square,
    two_port,
)


@register
class Damper(ElementKind):
    keyword = "damper"
    summary = "viscous torsional damper between two nodes, or a node and ground"
    attributes = (
        AttributeSpec("c", TORSIONAL_DAMPING, "torsional damping", "damping [N*m*s/rad]",
                      bound=NONNEGATIVE),
    )

    def contribute(self, element: Element) -> Contribution:
        a, b = element.ports
        c, rate = element.attr("c"), speed(a) - speed(b)
        return Contribution(element.ports, damping=two_port(c), torque=c * rate,
                            dissipation=c * square(rate))
