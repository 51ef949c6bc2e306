"""``shaft NAME a -- b k = …, c = …, J = …``: spring and damper in parallel.

Its torque on b is τ = k·(θ_a − θ_b) + c·(ω_a − ω_b) [N·m] (and −τ acts on a). An optional
shaft inertia J [kg·m²] is lumped half on each end (the half on a ground end is dropped).
With ``lash = b`` the shaft has a total backlash b and follows the backlash law of
:mod:`.lash` in simulation (``lash_law = deadzone``: seed 002's dead zone, eq. 30);
free-vibration analysis takes it in contact (k, c).
"""

from __future__ import annotations

import sympy as sp

from ..core.ir import Element
from ..core.units import ANGLE, INERTIA, TORSIONAL_DAMPING, TORSIONAL_STIFFNESS
from .base import (
    NONNEGATIVE,
    AttributeSpec,
    Contribution,
    ElementKind,
    angle,
    lumped,
    register,
    speed,
    two_port,
)
from .lash import LASH_LAW, lash_law, lash_law_problems

ZERO = sp.Integer(0)


@register
class Shaft(ElementKind):
    keyword = "shaft"
    summary = "shaft: torsional spring with parallel viscous damping and optional inertia"
    attributes = (
        AttributeSpec("k", TORSIONAL_STIFFNESS, "torsional stiffness", "stiffness [N*m/rad]",
                      bound=NONNEGATIVE),
        AttributeSpec("c", TORSIONAL_DAMPING, "torsional damping", "damping [N*m*s/rad]",
                      default=ZERO, bound=NONNEGATIVE),
        AttributeSpec("J", INERTIA, "inertia", "shaft inertia, half lumped on each end "
                      "[kg*m^2]", default=ZERO, bound=NONNEGATIVE),
        AttributeSpec("lash", ANGLE, "angle", "total backlash [rad] (0: none)", default=ZERO,
                      bound=NONNEGATIVE, noun="backlash"),
        LASH_LAW,
    )

    def check_given(self, given):
        return lash_law_problems(given)

    def contribute(self, element: Element) -> Contribution:
        half = element.attr("J") / 2
        a, b = element.ports
        k, c = element.attr("k"), element.attr("c")
        twist, rate = angle(a) - angle(b), speed(a) - speed(b)
        if element.attr("lash") != 0:
            law = lash_law(element.attr("lash_law"), element.name, k, c, twist, rate,
                           element.attr("lash"))
            return Contribution(
                element.ports,
                mass=lumped(half, half) if element.attr("J") != 0 else None,
                # free vibration: linearised in contact
                damping=two_port(c) if c != 0 else None, stiffness=two_port(k), linear=False,
                forces=tuple((p, f) for p, f in ((a, -law.force), (b, law.force))
                             if p is not None),
                torque=law.force, potential=law.potential, dissipation=law.dissipation,
                discrete=law.discrete)
        return Contribution(
            element.ports,
            torque=k * twist + c * rate,
            potential=k * twist**2 / 2,
            dissipation=c * rate**2,
            mass=lumped(half, half) if element.attr("J") != 0 else None,
            damping=two_port(element.attr("c")) if element.attr("c") != 0 else None,
            stiffness=two_port(element.attr("k")),
        )
