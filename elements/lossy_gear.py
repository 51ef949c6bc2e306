"""A gear pair with losses: efficiencies by direction of power flow, bearing friction, sticking.

The behaviour of ``gear NAME a -- b ratio = n, eta_ab = …`` (:mod:`.gear`), as Modelica's
``LossyGear`` (Pelchen, Schweiger & Otter 2002). The kinematics are the ideal gear's,
θ_a = n·θ_b (row 0, constraint torque λ on a, positive in a's direction). The reaction on b
is −n·g·λ instead of −n·λ: the row's reaction defect n·(1 − g) on b (see
:class:`~ptmc.elements.base.ConstraintRow`), so the power delivered to b is g times the
power a delivers, −λ·ω_a. ``bearing`` τ_f is a friction torque on a, −τ_f·sign(ω_a) while
rolling. Modes (ω_a the speed of a):

=================  ================  ==========  =====================================
mode               valid while       g           meaning
=================  ================  ==========  =====================================
forward driving    ω_a ≥ 0, λ ≤ 0    η_ab        a drives b, turning forward
forward driven     ω_a ≥ 0, λ ≥ 0    1/η_ba      b drives a, turning forward
backward driving   ω_a ≤ 0, λ ≥ 0    η_ab        a drives b, turning backward
backward driven    ω_a ≤ 0, λ ≤ 0    1/η_ba      b drives a, turning backward
stuck              the band below    —           a is held still (row 1, θ_a fixed)
=================  ================  ==========  =====================================

The direction of power flow is the sign of λ·ω_a; λ's sign does not depend on g (it is
g-independent for a positive definite mass matrix), so an event on λ switches between the
driving and driven modes of one direction consistently. Stuck, with λ₀ the gear row's and
μ the lock's constraint torque, the rest of the system applies A = −(λ₀ + μ) on a and, on
b referred to a, B = λ₀ (its power over ω_a). Starting to turn forward needs
P_f = B + h_f(A − τ_f) > 0 with h_f(x) = η_ab·x for x > 0 (a drives) and x/η_ba otherwise
(b drives); backward, P_b = B + h_b(A + τ_f) < 0 with h_b(x) = η_ab·x for x < 0 and x/η_ba
otherwise. Since P_f ≤ P_b it sticks while P_f ≤ 0 ≤ P_b (with η < 1 it holds a load
even without bearing friction: a self-locking gear has η_ba → 0). A rolling mode becomes
stuck when |ω_a| falls to the speed tolerance (not at an instant it left being stuck).
Free-vibration analysis takes the ideal gear (the direction of power flow is undefined at
an unloaded equilibrium). The loss −λ·(defect)·ω_b and the bearing friction's τ_f·|ω_a| are
the element's booked dissipation.
"""

from __future__ import annotations

import sympy as sp

from ..core.ir import Element
from ..core.symbols import STILL, constraint_force, mode_of, slipped_of
from ..core.units import DIMENSIONLESS, TORQUE
from .base import NONNEGATIVE, POSITIVE, AttributeSpec, ConstraintRow, Contribution, speed
from .hybrid import Discrete, Mode, rule

FORWARD_DRIVING, FORWARD_DRIVEN, BACKWARD_DRIVING, BACKWARD_DRIVEN, STUCK = range(5)
FORWARD = (FORWARD_DRIVING, FORWARD_DRIVEN)
BACKWARD = (BACKWARD_DRIVING, BACKWARD_DRIVEN)


def _speed_of_a(ports) -> sp.Expr:
    return sp.Abs(speed(ports[0]))


LOSS_ATTRIBUTES = (
    AttributeSpec("eta_ab", DIMENSIONLESS, "efficiency", "efficiency while power flows from a "
                  "to b, in (0, 1], or a 1-D table of |w_a| [rad/s] (makes the gear lossy)",
                  optional=True, table_argument=_speed_of_a, bound=POSITIVE),
    AttributeSpec("eta_ba", DIMENSIONLESS, "efficiency", "efficiency while power flows from b "
                  "to a (default: eta_ab)", optional=True, table_argument=_speed_of_a,
                  bound=POSITIVE),
    AttributeSpec("bearing", TORQUE, "torque", "bearing friction torque on a, opposing w_a "
                  "[N*m] (makes the gear lossy)", default=sp.Integer(0), bound=NONNEGATIVE,
                  noun="bearing friction torque"),
)


def efficiency_problems(given: set[str]) -> list[tuple[str | None, str]]:
    if "eta_ba" in given and "eta_ab" not in given:
        return [("eta_ba", "give 'eta_ab' (power flowing from a to b) with 'eta_ba'")]
    return []


def efficiency_bounds(values: dict[str, float]) -> list[tuple[str, str]]:
    """Efficiencies above 1 (positivity is the attributes' own bound)."""
    return [(name, f"the efficiency '{name}' must lie in (0, 1]")
            for name in ("eta_ab", "eta_ba") if name in values and values[name] > 1]


def _in(mode: sp.Symbol, modes: tuple[int, ...]) -> sp.Basic:
    return sp.Or(*(sp.Eq(mode, m) for m in modes))


def lossy_gear(element: Element, mass) -> Contribution:
    """The contribution of a gear with losses (see the module docstring)."""
    name, (a, b) = element.name, element.ports
    n = element.attr("ratio")
    eta_ab = element.attrs.get("eta_ab", sp.Integer(1))
    eta_ba = element.attrs.get("eta_ba", eta_ab)
    friction = element.attr("bearing")
    mode, lam, lock = mode_of(name), constraint_force(name, 0), constraint_force(name, 1)
    w = speed(a)
    driving, driven = (FORWARD_DRIVING, BACKWARD_DRIVING), (FORWARD_DRIVEN, BACKWARD_DRIVEN)
    g = sp.Piecewise((eta_ab, _in(mode, driving)), (1 / eta_ba, _in(mode, driven)), (1, True))
    gear_row = ConstraintRow(name, ((a, sp.Integer(1)), (b, -n)), grounded=False,
                             lockable=False, defect=((b, n * (1 - g)),))
    lock_row = ConstraintRow(name, ((a, sp.Integer(1)),), grounded=True, lockable=True)
    bearing = sp.Piecewise((-friction, _in(mode, FORWARD)), (friction, _in(mode, BACKWARD)),
                           (0, True))
    # stuck: the torques the rest of the system applies (A on a, B on b referred to a)
    A, B = -(lam + lock), lam
    pushing_forward = A - friction
    pushing_backward = A + friction
    p_forward = B + sp.Piecewise((eta_ab * pushing_forward, pushing_forward > 0),
                                 (pushing_forward / eta_ba, True))
    p_backward = B + sp.Piecewise((eta_ab * pushing_backward, pushing_backward < 0),
                                  (pushing_backward / eta_ba, True))
    modes = (Mode("forward driving", events=(w, -lam)),
             Mode("forward driven", events=(w, lam)),
             Mode("backward driving", events=(-w, lam)),
             Mode("backward driven", events=(-w, -lam)),
             Mode("stuck", locks=True, events=(-p_forward, p_backward)))
    fresh = sp.Eq(slipped_of(name), 0)  # not at the instant it stopped being stuck
    rules = (
        rule(FORWARD, BACKWARD_DRIVING, w < -STILL),
        rule(FORWARD, STUCK, sp.And(w <= STILL, fresh)),
        rule(FORWARD_DRIVING, FORWARD_DRIVEN, lam > 0),
        rule(FORWARD_DRIVEN, FORWARD_DRIVING, lam < 0),
        rule(BACKWARD, FORWARD_DRIVING, w > STILL),
        rule(BACKWARD, STUCK, sp.And(w >= -STILL, fresh)),
        rule(BACKWARD_DRIVING, BACKWARD_DRIVEN, lam < 0),
        rule(BACKWARD_DRIVEN, BACKWARD_DRIVING, lam > 0),
        rule(STUCK, FORWARD_DRIVING, sp.And(p_forward > 0, pushing_forward > 0)),
        rule(STUCK, FORWARD_DRIVEN, p_forward > 0),
        rule(STUCK, BACKWARD_DRIVING, sp.And(p_backward < 0, pushing_backward < 0)),
        rule(STUCK, BACKWARD_DRIVEN, p_backward < 0),
    )
    dissipation = sp.Piecewise((friction * w, _in(mode, FORWARD)),
                               (-friction * w, _in(mode, BACKWARD)), (0, True))
    return Contribution(
        element.ports, mass=mass, constraints=(gear_row, lock_row),
        forces=((a, bearing),) if friction != 0 else (),
        torque=-n * g * lam, dissipation=dissipation if friction != 0 else sp.Integer(0),
        discrete=Discrete(modes, rules, unlocked=FORWARD_DRIVING, locked=STUCK))
