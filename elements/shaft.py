"""``shaft NAME a -- b k = …, c = …, J = …``: spring and damper in parallel.

Its torque on b is τ = k·(θ_a − θ_b) + c·(ω_a − ω_b) [N·m] (and −τ acts on a). An optional
shaft inertia J [kg·m²] is lumped half on each end (the half on a ground end is dropped),
or with ``mass = consistent`` distributed as the consistent mass matrix of a uniform shaft,
J/6·[[2, 1], [1, 2]] (linear shape functions, as OpenTorsion's shaft element).
With ``lash = b`` the shaft has a total backlash b and follows the backlash law of
:mod:`.lash` in simulation (``lash_law = deadzone``: seed 002's dead zone, eq. 30);
free-vibration analysis takes it in contact (k, c).

From geometry (a solid or hollow circular shaft): shear modulus ``G``, outer diameter ``D``,
inner diameter ``Di`` (0: solid) and length ``L`` give k = G·π·(D⁴ − Di⁴)/(32·L) instead of
``k``; with the density ``rho``, J = ρ·π·(D⁴ − Di⁴)·L/32 instead of ``J``.
"""

from __future__ import annotations

import sympy as sp

from ..core.ir import Element
from ..core.units import (
    ANGLE,
    DIMENSIONLESS,
    FORCE,
    INERTIA,
    LENGTH,
    MASS,
    TORSIONAL_DAMPING,
    TORSIONAL_STIFFNESS,
)
from .base import (
    NONNEGATIVE,
    POSITIVE,
    AttributeSpec,
    Contribution,
    ElementKind,
    angle,
    lumped,
    register,
    speed,
    square,
    two_port,
)
from .lash import LASH_LAW, lash_law, lash_law_problems

ZERO = sp.Integer(0)
MASS_MODELS = ("lumped", "consistent")  # the words of ``mass = …``
LUMPED, CONSISTENT = (sp.Integer(k) for k in range(len(MASS_MODELS)))
STIFFNESS_GEOMETRY = ("G", "D", "L")
INERTIA_GEOMETRY = ("rho", "D", "L")


def polar_moment(values: dict[str, sp.Expr]) -> sp.Expr:
    """π·(D⁴ − Di⁴)/32 [m⁴]: the polar second moment of area of the section."""
    return sp.pi * (values["D"] ** 4 - values.get("Di", ZERO) ** 4) / 32


def consistent(j: sp.Expr) -> tuple[tuple[sp.Expr, ...], ...]:
    """The consistent mass matrix J/6·[[2, 1], [1, 2]] of a uniform shaft of inertia J."""
    return ((j / 3, j / 6), (j / 6, j / 3))


@register
class Shaft(ElementKind):
    keyword = "shaft"
    summary = "shaft: torsional spring with parallel viscous damping and optional inertia"
    attributes = (
        AttributeSpec("k", TORSIONAL_STIFFNESS, "torsional stiffness", "stiffness [N*m/rad]; "
                      "or its geometry G, D, L", optional=True, bound=NONNEGATIVE),
        AttributeSpec("c", TORSIONAL_DAMPING, "torsional damping", "damping [N*m*s/rad]",
                      default=ZERO, bound=NONNEGATIVE),
        AttributeSpec("J", INERTIA, "inertia", "shaft inertia, half lumped on each end "
                      "[kg*m^2]", optional=True, bound=NONNEGATIVE),
        AttributeSpec("lash", ANGLE, "angle", "total backlash [rad] (0: none)", default=ZERO,
                      bound=NONNEGATIVE, noun="backlash"),
        AttributeSpec("G", FORCE / LENGTH**2, "shear modulus", "shear modulus [Pa]",
                      optional=True, bound=POSITIVE),
        AttributeSpec("D", LENGTH, "length", "outer diameter [m]", optional=True,
                      bound=POSITIVE, noun="outer diameter"),
        AttributeSpec("Di", LENGTH, "length", "inner diameter [m] (0: solid)", optional=True,
                      bound=NONNEGATIVE, noun="inner diameter"),
        AttributeSpec("L", LENGTH, "length", "length [m]", optional=True, bound=POSITIVE),
        AttributeSpec("rho", MASS / LENGTH**3, "density", "density [kg/m^3]", optional=True,
                      bound=POSITIVE),
        AttributeSpec("mass", DIMENSIONLESS, "mass model", "lumped (J/2 on each end) or "
                      "consistent (J/6*[[2, 1], [1, 2]])", default=LUMPED, choices=MASS_MODELS),
        LASH_LAW,
    )

    def required(self, given: set[str]) -> tuple[str, ...]:
        needed = list(STIFFNESS_GEOMETRY if "G" in given else ("k",))
        if "rho" in given:
            needed += [n for n in INERTIA_GEOMETRY if n not in needed]
        return tuple(needed)

    def check_given(self, given: set[str]) -> list[tuple[str | None, str]]:
        problems: list[tuple[str | None, str]] = []
        if "k" in given and "G" in given:
            problems.append(("G", "give the stiffness 'k' or the shear modulus 'G' (with "
                                  "'D' and 'L'), not both"))
        if "J" in given and "rho" in given:
            problems.append(("rho", "give the inertia 'J' or the density 'rho' (with 'D' "
                                    "and 'L'), not both"))
        unused = [n for n in ("D", "Di", "L") if n in given and not {"G", "rho"} & given]
        if unused:
            problems.append((unused[0], f"the geometry ({', '.join(unused)}) serves 'G' "
                                        "(stiffness) or 'rho' (inertia), and neither is given"))
        return problems + lash_law_problems(given)

    def derive(self, values: dict[str, sp.Expr], given: set[str]) -> dict[str, sp.Expr]:
        derived: dict[str, sp.Expr] = {}
        if "G" in given:
            derived["k"] = values["G"] * polar_moment(values) / values["L"]
        if "rho" in given:
            derived["J"] = values["rho"] * polar_moment(values) * values["L"]
        elif "J" not in given:
            derived["J"] = ZERO
        return derived

    def check(self, values: dict[str, float]) -> list[tuple[str, str]]:
        if "Di" in values and "D" in values and not values["Di"] < values["D"]:
            return [("Di", "the inner diameter 'Di' must be smaller than the outer diameter "
                           "'D'")]
        return []

    def contribute(self, element: Element) -> Contribution:
        half = element.attr("J") / 2
        a, b = element.ports
        k, c = element.attr("k"), element.attr("c")
        twist, rate = angle(a) - angle(b), speed(a) - speed(b)
        mass = None
        if element.attr("J") != 0:
            mass = (consistent(element.attr("J")) if element.attrs.get("mass") == CONSISTENT
                    else lumped(half, half))
        if element.attr("lash") != 0:
            law = lash_law(element.attr("lash_law"), element.name, k, c, twist, rate,
                           element.attr("lash"))
            return Contribution(
                element.ports,
                mass=mass,
                # free vibration: linearised in contact
                damping=two_port(c) if c != 0 else None, stiffness=two_port(k), linear=False,
                forces=tuple((p, f) for p, f in ((a, -law.force), (b, law.force))
                             if p is not None),
                torque=law.force, potential=law.potential, dissipation=law.dissipation,
                discrete=law.discrete)
        return Contribution(
            element.ports,
            torque=k * twist + c * rate,
            potential=k * square(twist) / 2,
            dissipation=c * square(rate),
            mass=mass,
            damping=two_port(element.attr("c")) if element.attr("c") != 0 else None,
            stiffness=two_port(element.attr("k")),
        )
