"""``variator NAME a -- b ratio = R, k = …, c = …``: a variator with an elastic traction film.

    variator cvu disc_in -- disc_out  ratio = r_of_t(t), k = 2e4 N*m/rad, c = 5 N*m*s/rad

A continuously variable unit (seed 003's half-toroidal variator, seed 000's CVT) whose speed
ratio R = ω_b/ω_a (output over input; dimensionless, positive: each node keeps its own
positive direction) is a constant, an expression of time ``t`` or a table of time
(``ratio = r_of_t(t)``). The traction film between the two sides is a spring k [N·m/rad]
and a damper c [N·m·s/rad] referred to the b side; its twist φ [rad] is the element's state
(results column ``NAME.phi``, initial value ``phi0``, default 0):

    φ̇ = R·ω_a − ω_b,      τ = k·φ + c·φ̇  on b [N·m],   −R·τ on a.

The film stores ½k·φ² [J] and dissipates c·φ̇² [W]; the torques on the two nodes deliver
−τ·φ̇ to the nodes, so the power balance holds exactly even while R varies (the variator does
no work of its own). Frozen at a time T (``--at T``), with φ = R·θ_a − θ_b + const, its
matrices over (θ_a, θ_b) are seed 003's eq. 1,

    K_e = k·[[R², −R], [−R, 1]],   C_e = c·[[R², −R], [−R, 1]],

which ``matrices`` and ``modes`` use (a constant R needs no ``--at``). Optional disc inertias
Ja, Jb [kg·m²] add to the nodes. Its ``.tau`` is τ, the torque on b.
"""

from __future__ import annotations

import sympy as sp

from ..core.ir import Element
from ..core.symbols import state_of
from ..core.units import ANGLE, DIMENSIONLESS, INERTIA, TORSIONAL_DAMPING, TORSIONAL_STIFFNESS
from .base import (
    NONNEGATIVE,
    POSITIVE,
    AttributeSpec,
    Contribution,
    ElementKind,
    ElementState,
    LocalMatrix,
    lumped,
    register,
    speed,
)

ZERO = sp.Integer(0)


def referred(value: sp.Expr, ratio: sp.Expr) -> LocalMatrix:
    """value·[R, −1]ᵀ[R, −1]: a film of stiffness (or damping) ``value`` on b, over (θ_a, θ_b)."""
    return ((value * ratio**2, -value * ratio), (-value * ratio, value))


@register
class Variator(ElementKind):
    keyword = "variator"
    allow_ground = False
    summary = "variator (CVT): speed ratio R(t) = ω_b/ω_a with an elastic traction film"
    attributes = (
        AttributeSpec("ratio", DIMENSIONLESS, "dimensionless ratio", "speed ratio ω_b/ω_a "
                      "(a constant, an expression of t or a table of time)", time=True,
                      bound=POSITIVE, noun="speed ratio"),
        AttributeSpec("k", TORSIONAL_STIFFNESS, "torsional stiffness", "film stiffness "
                      "referred to b [N*m/rad]", bound=POSITIVE, noun="film stiffness"),
        AttributeSpec("c", TORSIONAL_DAMPING, "torsional damping", "film damping referred "
                      "to b [N*m*s/rad]", default=ZERO, bound=NONNEGATIVE, noun="film damping"),
        AttributeSpec("phi0", ANGLE, "angle", "initial film twist [rad]", default=ZERO),
        AttributeSpec("Ja", INERTIA, "inertia", "inertia of the disc on a [kg*m^2]",
                      default=ZERO, bound=NONNEGATIVE),
        AttributeSpec("Jb", INERTIA, "inertia", "inertia of the disc on b [kg*m^2]",
                      default=ZERO, bound=NONNEGATIVE),
    )

    def contribute(self, element: Element) -> Contribution:
        a, b = element.ports
        ratio, k, c = element.attr("ratio"), element.attr("k"), element.attr("c")
        phi = state_of(element.name, "phi")
        rate = ratio * speed(a) - speed(b)
        tau = k * phi + c * rate
        forces = tuple((p, f) for p, f in ((a, -ratio * tau), (b, tau)) if p is not None)
        ja, jb = element.attr("Ja"), element.attr("Jb")
        return Contribution(
            element.ports, forces=forces, torque=tau, linear=False,
            mass=lumped(ja, jb) if (ja, jb) != (0, 0) else None,
            stiffness=referred(k, ratio), damping=referred(c, ratio) if c != 0 else None,
            potential=k * phi**2 / 2, dissipation=c * rate**2,
            states=(ElementState("phi", rate, element.attr("phi0"), "rad"),))
