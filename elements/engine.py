"""``engine NAME at CRANK cylinders = 4, firing = [0, 180, 540, 360] deg, r = …, l = …,
bore = …, m_rec = …, pressure = TABLE, friction = …, c = …``: a crank-slider piston engine.

The kinematics are the approximate ones of seed 002 (eqs. 1–2), first order in the
crank-to-rod ratio λ = r/l. Cylinder j is at crank angle α_j = θ − φ_j [rad] after its
firing top dead centre, φ_j its firing angle (``firing``, one per cylinder; θ the crank
node's angle, ω its speed). Its piston moves by s = r·(1 + λ/4 − cos α − (λ/4)·cos 2α), so

    s' = ds/dα = r·(sin α + (λ/2)·sin 2α),       s̈ = r·ω²·(cos α + λ·cos 2α)  (ω̇ neglected),
    gas force      F_g = P(mod(α, 4π))·π·bore²/4 [N]       (P gauge pressure, ``pressure``),
    inertia force  F_I = −m_rec·s̈ [N],
    torque         T_j = (F_g + F_I)·s'  [N·m]           (seed 002 eq. 2),

and the engine applies τ = Σ_j T_j − friction·sign(ω) − c·ω to the crank (seed 002
eq. 5 with a constant and a viscous friction torque in place of eq. 3). ``pressure`` is a
1-D table of crank angle over one four-stroke cycle, x from 0 to 720° after firing TDC
(read at mod(α_j, 720°)), or a constant (0 Pa: a motored engine without compression).

Outputs: ``NAME.tau`` is τ [N·m] (the torque on the crank), ``NAME.tauJ`` (J = 1 … cylinders)
is T_j. Energy: the gas and inertia torques are the engine's input power Σ T_j·ω; the
friction dissipates friction·|ω| + c·ω². The inertia force uses s̈ without the ω̇ term, i.e.
the reciprocating mass's angle-dependent inertia is not in the mass matrix (add its mean,
m_rec·r²/2 per cylinder, to the crank's J if it matters). Free vibration sees only the
viscous friction c (to ground); the gas and inertia torques are sources.
"""

from __future__ import annotations

import sympy as sp

from ..core.ir import Element
from ..core.symbols import Modulo, angle_of, speed_of
from ..core.units import (
    ANGLE,
    DIMENSIONLESS,
    FORCE,
    LENGTH,
    MASS,
    TORQUE,
    TORSIONAL_DAMPING,
)
from .base import NONNEGATIVE, POSITIVE, AttributeSpec, Contribution, ElementKind, register

CYCLE = 4 * sp.pi  # a four-stroke cycle [rad]
PRESSURE = FORCE / LENGTH**2


@register
class Engine(ElementKind):
    keyword = "engine"
    summary = "crank-slider piston engine: gas and reciprocating inertia torque per cylinder"
    at_node = True
    port_names = ("ground", "crank")
    attributes = (
        AttributeSpec("cylinders", DIMENSIONLESS, "number of cylinders", "number of cylinders",
                      bound=POSITIVE),
        AttributeSpec("firing", ANGLE, "angle", "firing angle of each cylinder [rad]",
                      many=True),
        AttributeSpec("r", LENGTH, "length", "crank radius [m]", bound=POSITIVE,
                      noun="crank radius"),
        AttributeSpec("l", LENGTH, "length", "connecting-rod length [m]", bound=POSITIVE,
                      noun="connecting-rod length"),
        AttributeSpec("bore", LENGTH, "length", "cylinder bore [m]", bound=POSITIVE,
                      noun="bore"),
        AttributeSpec("m_rec", MASS, "mass", "reciprocating mass per cylinder [kg]",
                      bound=NONNEGATIVE, noun="reciprocating mass"),
        AttributeSpec("pressure", PRESSURE, "pressure", "gauge cylinder pressure [Pa]: a "
                      "table of crank angle over 0…720° or a constant",
                      table_argument=lambda ports: Modulo(angle_of(ports[1]), CYCLE)),
        AttributeSpec("friction", TORQUE, "torque", "constant friction torque [N*m]",
                      default=sp.Integer(0), bound=NONNEGATIVE, noun="friction torque"),
        AttributeSpec("c", TORSIONAL_DAMPING, "torsional damping", "viscous friction "
                      "[N*m*s/rad]", default=sp.Integer(0), bound=NONNEGATIVE),
    )

    def check(self, values: dict[str, float]) -> list[tuple[str, str]]:
        n, firing = values.get("cylinders"), values.get("firing")
        problems = []
        if n is not None and n != int(n):
            problems.append(("cylinders", f"the number of cylinders must be a whole number, "
                                          f"not {n:g}"))
        elif n is not None and firing is not None and len(firing) != int(n):
            problems.append(("firing", f"'firing' lists {len(firing)} angles for {int(n)} "
                                       "cylinders: give one per cylinder"))
        if "r" in values and "l" in values and not values["r"] < values["l"]:
            problems.append(("l", "the connecting rod must be longer than the crank radius "
                                  "(λ = r/l < 1)"))
        return problems

    def contribute(self, element: Element) -> Contribution:
        crank = element.ports[1]
        theta, omega = angle_of(crank), speed_of(crank)
        r, rod, bore = element.attr("r"), element.attr("l"), element.attr("bore")
        m_rec, pressure = element.attr("m_rec"), element.attr("pressure")
        lam = r / rod
        area = sp.pi * bore**2 / 4
        cylinders = []
        for phase in element.attr("firing"):
            alpha = theta - phase
            # the pressure at this cylinder's angle (a table: its argument mod(θ, 4π))
            p = pressure.xreplace({theta: alpha}) if pressure.has(theta) else pressure
            lever = r * (sp.sin(alpha) + lam / 2 * sp.sin(2 * alpha))
            inertia = -m_rec * r * omega**2 * (sp.cos(alpha) + lam * sp.cos(2 * alpha))
            cylinders.append((p * area + inertia) * lever)
        cylinder_torque = sp.Add(*cylinders)
        friction, c = element.attr("friction"), element.attr("c")
        coulomb = friction * sp.sign(omega)
        tau = cylinder_torque - coulomb - c * omega
        zero = sp.Integer(0)
        return Contribution(
            element.ports, damping=((zero, zero), (zero, c)),
            forces=((crank, cylinder_torque - coulomb),), torque=tau,
            power_in=cylinder_torque * omega, dissipation=coulomb * omega + c * omega**2,
            outputs=tuple((f"tau{j}", t, "N*m") for j, t in enumerate(cylinders, 1)))

