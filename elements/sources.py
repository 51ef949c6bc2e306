"""Sources: torque at or between nodes, prescribed speed or angle at a node.

    torque NAME at NODE = τ       τ [N·m] acts on NODE, reacting on ground
    torque NAME a -- b = τ        +τ on b, −τ on a
    force  NAME at MASS = F       F [N] acts on MASS (a translational node), reacting on
                                  ground; ``force NAME a -- b = F`` between two masses
    speed  NAME at NODE = ω(t)    the node turns at ω(t) [rad/s] (its angle is integrated)
    angle  NAME at NODE = θ(t)    the node's angle is θ(t) [rad]

A torque may depend on time, node angles and speeds. A prescribed speed or angle depends on
time and parameters only; it is a kinematic constraint (never a stiff servo spring), its
``.tau`` is the reaction torque it applies to the node, and for free vibration it is a
fixed end.
"""

from __future__ import annotations

import sympy as sp

from ..core.ir import Element
from ..core.symbols import TIME, constraint_force
from ..core.units import ANGLE, ANGULAR_SPEED, FORCE, TORQUE
from .base import (
    AttributeSpec,
    ConstraintRow,
    Contribution,
    ElementKind,
    register,
    speed,
    torque_pair,
)


@register
class TorqueSource(ElementKind):
    keyword = "torque"
    summary = "torque source at a node (reacting on ground) or between two nodes"
    is_source = True
    attributes = (AttributeSpec("value", TORQUE, "torque", "torque [N*m]"),)

    def contribute(self, element: Element) -> Contribution:
        tau = element.attr("value")
        a, b = element.ports
        return Contribution(element.ports, forces=torque_pair(element.ports, tau), torque=tau,
                            power_in=tau * (speed(b) - speed(a)))


@register
class ForceSource(ElementKind):
    """The translational twin of ``torque``: F [N] on a mass (positive in the mass's own
    direction), an expression of time, positions ``MASS.x``, speeds ``MASS.v``, node
    angles and speeds, tables and parameters (a road load). Its ``.tau`` is F [N]."""

    keyword = "force"
    summary = "force source at a mass (reacting on ground) or between two masses"
    is_source = True
    translational_ports = (True, True)
    torque_unit = "N"
    attributes = (AttributeSpec("value", FORCE, "force", "force [N]"),)

    def contribute(self, element: Element) -> Contribution:
        force = element.attr("value")
        a, b = element.ports
        return Contribution(element.ports, forces=torque_pair(element.ports, force),
                            torque=force, power_in=force * (speed(b) - speed(a)))


class _Prescribed(ElementKind):
    is_source = True

    def motion(self, value: sp.Expr) -> tuple[sp.Expr | None, sp.Expr, sp.Expr]:
        raise NotImplementedError

    def contribute(self, element: Element) -> Contribution:
        node = element.ports[1]
        angle, rate, accel = self.motion(element.attr("value"))
        row = ConstraintRow(element.name, ((node, sp.Integer(1)),), grounded=True,
                            lockable=False, prescribed=True, speed=rate, accel=accel,
                            angle=angle)
        return Contribution(element.ports, constraints=(row,),
                            torque=constraint_force(element.name))


@register
class SpeedSource(_Prescribed):
    keyword = "speed"
    summary = "prescribed speed at a node: a kinematic constraint with known ω(t)"
    attributes = (AttributeSpec("value", ANGULAR_SPEED, "speed", "speed [rad/s]"),)

    def motion(self, value):
        return None, value, sp.diff(value, TIME)


@register
class AngleSource(_Prescribed):
    keyword = "angle"
    summary = "prescribed angle at a node: a kinematic constraint with known θ(t)"
    attributes = (AttributeSpec("value", ANGLE, "angle", "angle [rad]"),)

    def motion(self, value):
        rate = sp.diff(value, TIME)
        return value, rate, sp.diff(rate, TIME)
