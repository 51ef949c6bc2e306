"""``mesh NAME a -- b ra = …, rb = …, k = …, c = …, helix = …``: an elastic gear mesh.

The line-of-action deflection is δ = ra·θ_a − rb·θ_b (base radii [m]); the mesh force is
F = k_eff·δ + c_eff·δ̇ [N] with k_eff = k·cos²β and c_eff = c·cos²β for a helical pair of
base helix angle β (seed 002). F acts −ra·F on a and +rb·F on b, so

    K_e = k_eff·[[ra², −ra·rb], [−ra·rb, rb²]],  C_e likewise with c_eff.

At rest (δ = 0) the kinematic ratio is ω_a/ω_b = rb/ra. Instead of the base radii, the
tooth counts ``za``, ``zb`` and the ``module`` m [m] may be given, with the pressure angle
``pressure`` α (default 20°): r = m·z·cos(α)/2. Optional gear inertias Ja, Jb.
Its ``.tau`` is the torque on gear b, rb·F [N·m]. With ``lash = b`` (total backlash on the
line of action [m]) F follows the backlash law of :mod:`.lash` in simulation (``lash_law =
deadzone``: seed 002's dead zone, eq. 30); free-vibration analysis takes the mesh in contact.
With ``eta_ab`` (and ``eta_ba``, default ``eta_ab``) the force on b is scaled by g = η_ab
while power flows into b (F·ω_b ≥ 0) and by 1/η_ba otherwise, so b receives η times what
the mesh passes, and the difference rb·F·ω_b·(1 − g) ≥ 0 is dissipated. An elastic mesh
does not stick at standstill (use a lossy ``gear`` for that); free vibration is lossless.
"""

from __future__ import annotations

import sympy as sp

from ..core.ir import Element
from ..core.units import ANGLE, DIMENSIONLESS, INERTIA, LENGTH, LINEAR_DAMPING, LINEAR_STIFFNESS
from .base import (
    NONNEGATIVE,
    POSITIVE,
    AttributeSpec,
    Contribution,
    ElementKind,
    LocalMatrix,
    angle,
    lumped,
    register,
    speed,
    square,
)
from .lash import LASH_LAW, lash_law, lash_law_problems
from .lossy_gear import LOSS_ATTRIBUTES, efficiency_problems

ZERO = sp.Integer(0)
PRESSURE_ANGLE = 20 * sp.pi / 180  # the standard pressure angle of involute gears [rad]
TEETH = ("za", "zb", "module")


def line_of_action(value: sp.Expr, ra: sp.Expr, rb: sp.Expr) -> LocalMatrix:
    """value·[ra, −rb]ᵀ[ra, −rb]: a line-of-action coupling projected on (θ_a, θ_b)."""
    return ((value * ra**2, -value * ra * rb), (-value * ra * rb, value * rb**2))


@register
class Mesh(ElementKind):
    keyword = "mesh"
    summary = "elastic gear mesh on the line of action (base radii, stiffness, damping)"
    allow_ground = False
    attributes = (
        AttributeSpec("ra", LENGTH, "length", "base radius of the gear on a [m]; or the "
                      "tooth counts za, zb and the module", optional=True, bound=POSITIVE,
                      noun="base radius"),
        AttributeSpec("rb", LENGTH, "length", "base radius of the gear on b [m]; or the "
                      "tooth counts za, zb and the module", optional=True, bound=POSITIVE,
                      noun="base radius"),
        AttributeSpec("za", DIMENSIONLESS, "tooth count", "tooth count of the gear on a",
                      optional=True, bound=POSITIVE),
        AttributeSpec("zb", DIMENSIONLESS, "tooth count", "tooth count of the gear on b",
                      optional=True, bound=POSITIVE),
        AttributeSpec("module", LENGTH, "length", "module [m] (pitch diameter per tooth)",
                      optional=True, bound=POSITIVE, noun="module"),
        AttributeSpec("pressure", ANGLE, "angle", "pressure angle [rad] (20 deg)",
                      default=PRESSURE_ANGLE, noun="pressure angle"),
        AttributeSpec("k", LINEAR_STIFFNESS, "mesh stiffness", "mesh stiffness [N/m]",
                      bound=NONNEGATIVE),
        AttributeSpec("c", LINEAR_DAMPING, "mesh damping", "mesh damping [N*s/m]",
                      default=ZERO, bound=NONNEGATIVE),
        AttributeSpec("helix", ANGLE, "angle", "base helix angle β [rad]", default=ZERO),
        AttributeSpec("Ja", INERTIA, "inertia", "inertia of the gear on a [kg*m^2]",
                      default=ZERO, bound=NONNEGATIVE),
        AttributeSpec("Jb", INERTIA, "inertia", "inertia of the gear on b [kg*m^2]",
                      default=ZERO, bound=NONNEGATIVE),
        AttributeSpec("lash", LENGTH, "length", "total backlash on the line of action [m] "
                      "(0: none)", default=ZERO, bound=NONNEGATIVE, noun="backlash"),
        LASH_LAW,
        *LOSS_ATTRIBUTES[:2],
    )

    def required(self, given: set[str]) -> tuple[str, ...]:
        return (*TEETH, "k") if set(TEETH) & given else ("ra", "rb", "k")

    def check_given(self, given: set[str]) -> list[tuple[str | None, str]]:
        teeth = sorted(set(TEETH) & given)
        if {"ra", "rb"} & given and teeth:
            return [(teeth[0], "give the base radii 'ra', 'rb' or the tooth counts 'za', 'zb' "
                               "with the 'module', not both")]
        if "pressure" in given and not teeth:
            return [("pressure", "the pressure angle serves the tooth counts 'za', 'zb' and "
                                 "the 'module'")]
        return lash_law_problems(given) + efficiency_problems(given)

    def derive(self, values: dict[str, sp.Expr], given: set[str]) -> dict[str, sp.Expr]:
        if "za" not in given:
            return {}
        base = values["module"] * sp.cos(values["pressure"]) / 2
        return {"ra": base * values["za"], "rb": base * values["zb"]}

    def check(self, values: dict[str, float]) -> list[tuple[str, str]]:
        return [(name, f"the efficiency '{name}' must lie in (0, 1]")
                for name in ("eta_ab", "eta_ba") if name in values and values[name] > 1]

    def contribute(self, element: Element) -> Contribution:
        ra, rb = element.attr("ra"), element.attr("rb")
        projection = sp.cos(element.attr("helix")) ** 2
        ja, jb = element.attr("Ja"), element.attr("Jb")
        c = element.attr("c")
        a, b = element.ports
        deflection = ra * angle(a) - rb * angle(b)
        rate = ra * speed(a) - rb * speed(b)
        mass = lumped(ja, jb) if (ja, jb) != (0, 0) else None
        damping = line_of_action(c * projection, ra, rb) if c != 0 else None
        stiffness = line_of_action(element.attr("k") * projection, ra, rb)
        law = None
        if element.attr("lash") != 0:
            law = lash_law(element.attr("lash_law"), element.name,
                           projection * element.attr("k"), projection * c, deflection, rate,
                           element.attr("lash"))
            force, potential, dissipation = law.force, law.potential, law.dissipation
        else:
            force = projection * (element.attr("k") * deflection + c * rate)
            potential = projection * element.attr("k") * square(deflection) / 2
            dissipation = projection * c * square(rate)
        scale = sp.Integer(1)
        if "eta_ab" in element.attrs:  # a lossy mesh: b gets g times the force
            eta_ab = element.attrs["eta_ab"]
            eta_ba = element.attrs.get("eta_ba", eta_ab)
            scale = sp.Piecewise((eta_ab, force * speed(b) >= 0), (1 / eta_ba, True))
            dissipation = dissipation + rb * force * speed(b) * (1 - scale)
        linear = law is None and scale == 1
        return Contribution(
            element.ports, mass=mass, damping=damping, stiffness=stiffness, linear=linear,
            forces=() if linear else ((a, -ra * force), (b, rb * scale * force)),
            torque=rb * scale * force, potential=potential, dissipation=dissipation,
            discrete=law.discrete if law is not None else None)
