"""``maxwell NAME a -- b k = …, c = …``: a spring and a viscous damper in series.

The element's continuous state is the spring's twist z [rad] (results column ``NAME.z``);
the damper takes the rest of the relative angle θ_a − θ_b. The same torque passes through
both, so c·(ω_a − ω_b − ż) = k·z, i.e.

    ż = (ω_a − ω_b) − (k/c)·z,     τ = k·z  on b (−τ on a) [N·m].

The spring stores ½k·z² [J]; the damper dissipates (k·z)²/c [W]. With z(0) = ``z0``
(default 0). It has no constant stiffness over the node angles (its force depends on its
own state), so free-vibration analysis refuses a model that holds one.
"""

from __future__ import annotations

import sympy as sp

from ..core.ir import Element
from ..core.symbols import state_of
from ..core.units import ANGLE, TORSIONAL_DAMPING, TORSIONAL_STIFFNESS
from .base import (
    POSITIVE,
    AttributeSpec,
    Contribution,
    ElementKind,
    ElementState,
    register,
    speed,
    torque_pair,
)


@register
class Maxwell(ElementKind):
    keyword = "maxwell"
    summary = "spring and viscous damper in series (a Maxwell element), with its twist as state"
    attributes = (
        AttributeSpec("k", TORSIONAL_STIFFNESS, "torsional stiffness", "spring stiffness "
                      "[N*m/rad]", bound=POSITIVE),
        AttributeSpec("c", TORSIONAL_DAMPING, "torsional damping", "damper coefficient "
                      "[N*m*s/rad]", bound=POSITIVE),
        AttributeSpec("z0", ANGLE, "angle", "initial spring twist [rad]", default=sp.Integer(0)),
    )

    def contribute(self, element: Element) -> Contribution:
        a, b = element.ports
        k, c = element.attr("k"), element.attr("c")
        z = state_of(element.name, "z")
        tau = k * z
        rate = speed(a) - speed(b) - tau / c
        return Contribution(
            element.ports, forces=torque_pair(element.ports, tau), torque=tau,
            potential=k * z**2 / 2, dissipation=tau**2 / c,
            states=(ElementState("z", rate, element.attr("z0"), "rad"),), linear=False,
            no_free_vibration="its torque depends on its own state (the spring twist z), "
                              "not on the node angles alone")
