"""``road_load NAME at MASS m = …, f_r = …, cd = …, area = …, rho = …, grade = …``: the
driving resistance of a vehicle, a force on its mass (position x [m], speed v [m/s]).

    F = −(f_r·m·g·s(v) + ½·ρ·c_d·A·v·|v| + m·g·sin(grade))   [N]

rolling resistance f_r·m·g (opposing the motion; s(v) = clamp(v/v_eps, −1, 1), the sign of
v regularised linearly below ``v_eps``, default 0.01 m/s, so that a vehicle starting from
rest or stopping does not chatter between ±f_r·m·g; ``v_eps = 0`` is the bare sign(v),
which chatters at standstill), aerodynamic drag
½·ρ·c_d·A·v² (opposing the motion) and the grade force m·g·sin(grade) (uphill for a
positive grade, in the direction of positive x). Rolling and drag dissipate
f_r·m·g·|v| + ½·ρ·c_d·A·|v|³ [W]; the grade stores the potential energy m·g·sin(grade)·x
[J]. ``m`` is the vehicle's mass for the load (usually the mass node's own ``m``), ``g``
(9.80665 m/s²) and ``rho`` (1.2 kg/m³) have defaults, the rest default to 0. Its ``.tau`` is
F [N]. Free vibration sees none of it (the drag is quadratic, 0 at rest).
"""

from __future__ import annotations

import sympy as sp

from ..core.ir import Element
from ..core.symbols import angle_of, speed_of
from ..core.units import ANGLE, DIMENSIONLESS, LENGTH, MASS, TIME
from .base import NONNEGATIVE, AttributeSpec, Contribution, ElementKind, register

ACCELERATION = LENGTH / TIME**2


@register
class RoadLoad(ElementKind):
    keyword = "road_load"
    summary = "vehicle driving resistance on a mass: rolling, aerodynamic drag, grade"
    at_node = True
    port_names = ("ground", "mass")
    translational_ports = (False, True)
    torque_unit = "N"
    attributes = (
        AttributeSpec("m", MASS, "mass", "vehicle mass for the load [kg]", bound=NONNEGATIVE,
                      noun="vehicle mass"),
        AttributeSpec("f_r", DIMENSIONLESS, "rolling resistance coefficient", "rolling "
                      "resistance coefficient", default=sp.Integer(0), bound=NONNEGATIVE),
        AttributeSpec("cd", DIMENSIONLESS, "drag coefficient", "aerodynamic drag "
                      "coefficient", default=sp.Integer(0), bound=NONNEGATIVE),
        AttributeSpec("area", LENGTH**2, "area", "frontal area [m^2]", default=sp.Integer(0),
                      bound=NONNEGATIVE, noun="frontal area"),
        AttributeSpec("rho", MASS / LENGTH**3, "density", "air density [kg/m^3]",
                      default=sp.Rational(6, 5), bound=NONNEGATIVE, noun="air density"),
        AttributeSpec("grade", ANGLE, "angle", "road grade angle [rad], uphill positive",
                      default=sp.Integer(0)),
        AttributeSpec("v_eps", LENGTH / TIME, "speed", "speed below which the rolling "
                      "resistance is regularised linearly [m/s]", default=sp.Rational(1, 100),
                      bound=NONNEGATIVE, noun="regularisation speed"),
        AttributeSpec("g", ACCELERATION, "acceleration", "gravity [m/s^2]",
                      default=sp.Rational(980665, 100000), bound=NONNEGATIVE, noun="gravity"),
    )

    def contribute(self, element: Element) -> Contribution:
        mass = element.ports[1]
        v = speed_of(mass)
        a = element.attr
        weight = a("m") * a("g")
        drag = a("rho") * a("cd") * a("area") / 2
        v_eps = a("v_eps")
        direction = sp.sign(v) if v_eps == 0 else sp.Max(-1, sp.Min(1, v / v_eps))
        resisting = a("f_r") * weight * direction + drag * v * sp.Abs(v)
        grade = weight * sp.sin(a("grade"))
        force = -(resisting + grade)
        return Contribution(element.ports, forces=((mass, force),), torque=force,
                            potential=grade * angle_of(mass), dissipation=resisting * v)
