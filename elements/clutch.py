"""``clutch NAME a -- b …`` and ``brake NAME a -- ground …``: friction with stick-slip.

    clutch C1 a -- b  mu = 0.5, cgeo = 1 m, fn = 20 N * f(t), peak = 1.1
    brake  B1 ring -- ground  capacity = 300 N*m * ramp(1 s, 1.2 s)

Modes free / forward / backward / stuck follow the event-driven stick-slip model (Otter,
Elmqvist & Mattsson 1999, as in Modelica's friction elements): while sliding the torque
opposes ω_rel = ω_b − ω_a with the capacity; the element sticks when ω_rel crosses 0 and the
torque needed to stay stuck is within peak·capacity, and slips again when that torque
exceeds peak·capacity; it is free while the capacity is not positive. Stuck, it is the rigid
constraint θ_a = θ_b (a brake: θ_a = 0) and its ``.tau`` is the constraint torque it passes
to b. In a gear state that locks it, free-vibration analysis treats it as stuck.

The rules, in order (τ the torque it passes while stuck, h the holding torque, "still" a
speed within the runtime's tolerance of 0):

1. any mode, capacity ≤ 0: free;
2. stuck, |τ| > peak·capacity: slips backward if τ > 0, else forward (the way τ cannot
   hold; exactly where its event function peak·capacity − |τ| crosses 0);
3. free, |ω_rel| not still: slides in the direction of ω_rel;
4. at rest (free, or sliding with ω_rel reached 0) and not slipped at this instant:
   stuck if |h| ≤ peak·capacity; else a free element slides the way h cannot hold, and a
   sliding one that has not changed at this instant slides on the other way.
"""

from __future__ import annotations

import sympy as sp

from ..core.symbols import STILL, constraint_force, hold_of, mode_of, slipped_of, switched_of
from . import friction
from .base import register
from .friction import BACKWARD, FORWARD, FREE, STUCK
from .hybrid import Discrete, Mode, rule


def stick_slip(name: str, w_rel: sp.Expr, cap: sp.Expr, peak: sp.Expr) -> Discrete:
    """The modes and rules of a friction clutch or brake (see the module docstring)."""
    x, mode, hold = w_rel, mode_of(name), hold_of(name)
    tau = -constraint_force(name)
    fresh = sp.Eq(slipped_of(name), 0)  # not slipped at this instant
    unchanged = sp.Eq(switched_of(name), 0)
    limit = peak * cap
    at_rest = fresh & (sp.Eq(mode, FREE) | (sp.Eq(mode, FORWARD) & (x <= STILL))
                       | (sp.Eq(mode, BACKWARD) & (x >= -STILL)))
    modes = (Mode("free", events=(-cap, sp.Integer(1))),
             Mode("forward", events=(x, cap)),
             Mode("backward", events=(-x, cap)),
             Mode("stuck", locks=True, events=(limit - sp.Abs(tau), cap)))
    rules = (
        rule(None, FREE, cap <= 0),
        rule(STUCK, BACKWARD, (sp.Abs(tau) > limit) & (tau > 0)),
        rule(STUCK, FORWARD, sp.Abs(tau) > limit),
        rule(FREE, FORWARD, (sp.Abs(x) > STILL) & (x > 0)),
        rule(FREE, BACKWARD, sp.Abs(x) > STILL),
        rule((FREE, FORWARD, BACKWARD), STUCK, at_rest, hold=sp.Abs(hold) <= limit),
        rule(FREE, BACKWARD, fresh, hold=hold > 0),
        rule(FREE, FORWARD, fresh, hold=sp.true),
        rule(FORWARD, BACKWARD, fresh & unchanged & (x <= STILL)),
        rule(BACKWARD, FORWARD, fresh & unchanged & (x >= -STILL)),
    )
    return Discrete(modes, rules, unlocked=FREE, locked=FREE, hold_mode=STUCK)


@register
class Clutch(friction.FrictionKind):
    keyword = "clutch"
    summary = "friction clutch with stick-slip: capacity or mu*cgeo*fn, static factor peak"

    def unlocked_torque(self, name, cap, w_rel):
        return friction.sliding_torque(name, cap), friction.slip_power(name, cap, w_rel)

    def discrete(self, name, w_rel, cap, peak):
        return stick_slip(name, w_rel, cap, peak)


@register
class Brake(Clutch):
    keyword = "brake"
    summary = "friction brake to ground with stick-slip (a clutch whose b end is ground)"
    requires_ground = True
