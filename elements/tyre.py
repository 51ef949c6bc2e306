"""``tyre NAME wheel -- mass r = …, fz = …, sigma0 = …, sigma1 = …, sigma2 = …, mu_c = …,
mu_s = …, v_s = …, exponent = …``: the LuGre tyre of seed 002 (eq. 22), longitudinal.

Between a wheel (rotational node, ω [rad/s]) and the vehicle's mass (v [m/s]) the slip
velocity is v_r = r·ω − v [m/s]. The bristle deflection z [m] is an element state (results
column ``NAME.z``):

    g(v_r) = μ_c + (μ_s − μ_c)·exp(−|v_r/v_s|^exponent)
    ż = v_r − σ0·|v_r|·z/g(v_r)
    F_x = (σ0·z + σ1·ż + σ2·v_r)·F_z      [N]

with σ0 [1/m], σ1, σ2 [s/m] normalised by the normal load F_z [N] (``fz``, a constant or
an expression of parameters). F_x pushes the mass forward; the wheel feels −r·F_x.
``NAME.tau`` is r·F_x [N·m] (the torque the tyre takes from the wheel), ``NAME.force`` is
F_x. At constant slip the steady state is ż = 0: F_x = (g(v_r)·sign(v_r) + σ2·v_r)·F_z.
Energy: the bristles store ½·σ0·F_z·z² [J]; the tyre dissipates F_x·v_r − σ0·F_z·z·ż [W].
For free vibration the tyre is its small-slip linearisation about z = 0, v_r = 0, where
z = r·θ − x: a spring σ0·F_z [N/m] and a damper (σ1 + σ2)·F_z [N·s/m] on r·θ − x.
"""

from __future__ import annotations

import sympy as sp

from ..core.ir import Element
from ..core.symbols import state_of
from ..core.units import DIMENSIONLESS, FORCE, LENGTH, TIME
from .base import (
    NONNEGATIVE,
    POSITIVE,
    AttributeSpec,
    Contribution,
    ElementKind,
    ElementState,
    register,
    speed,
)

SPEED = LENGTH / TIME


@register
class Tyre(ElementKind):
    keyword = "tyre"
    summary = "LuGre tyre: slip-velocity friction with a bristle state between wheel and mass"
    allow_ground = False
    port_names = ("wheel", "mass")
    translational_ports = (False, True)
    attributes = (
        AttributeSpec("r", LENGTH, "length", "rolling radius [m]", bound=POSITIVE,
                      noun="rolling radius"),
        AttributeSpec("fz", FORCE, "force", "normal load [N]", bound=NONNEGATIVE,
                      noun="normal load"),
        AttributeSpec("sigma0", DIMENSIONLESS / LENGTH, "bristle stiffness",
                      "normalised bristle stiffness [1/m]", bound=POSITIVE),
        AttributeSpec("sigma1", TIME / LENGTH, "bristle damping", "normalised bristle "
                      "damping [s/m]", default=sp.Integer(0), bound=NONNEGATIVE),
        AttributeSpec("sigma2", TIME / LENGTH, "viscous friction", "normalised viscous "
                      "friction [s/m]", default=sp.Integer(0), bound=NONNEGATIVE),
        AttributeSpec("mu_c", DIMENSIONLESS, "Coulomb friction", "normalised Coulomb "
                      "friction", bound=POSITIVE),
        AttributeSpec("mu_s", DIMENSIONLESS, "static friction", "normalised static friction",
                      bound=POSITIVE),
        AttributeSpec("v_s", SPEED, "speed", "Stribeck speed [m/s]", bound=POSITIVE,
                      noun="Stribeck speed"),
        AttributeSpec("exponent", DIMENSIONLESS, "Stribeck exponent", "Stribeck exponent",
                      default=sp.Integer(1), bound=POSITIVE),
        AttributeSpec("z0", LENGTH, "length", "initial bristle deflection [m]",
                      default=sp.Integer(0)),
    )

    def contribute(self, element: Element) -> Contribution:
        wheel, mass = element.ports
        a = element.attr
        r, fz, s0, s1, s2 = a("r"), a("fz"), a("sigma0"), a("sigma1"), a("sigma2")
        slip = r * speed(wheel) - speed(mass)
        g = a("mu_c") + (a("mu_s") - a("mu_c")) * sp.exp(-sp.Abs(slip / a("v_s")) ** a(
            "exponent"))
        z = state_of(element.name, "z")
        rate = slip - s0 * sp.Abs(slip) * z / g
        force = (s0 * z + s1 * rate + s2 * slip) * fz
        k, c = s0 * fz, (s1 + s2) * fz
        return Contribution(
            element.ports,
            stiffness=((k * r**2, -k * r), (-k * r, k)),
            damping=((c * r**2, -c * r), (-c * r, c)),
            forces=((wheel, -r * force), (mass, force)), torque=r * force,
            potential=s0 * fz * z**2 / 2, dissipation=force * slip - s0 * fz * z * rate,
            states=(ElementState("z", rate, a("z0"), "m"),), linear=False,
            outputs=(("force", force, "N"),))
