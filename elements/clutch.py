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
"""

from __future__ import annotations

from . import friction
from .base import register


@register
class Clutch(friction.FrictionKind):
    keyword = "clutch"
    summary = "friction clutch with stick-slip: capacity or mu*cgeo*fn, static factor peak"
    logic = "friction"

    def unlocked_torque(self, name, cap, w_rel):
        return friction.sliding_torque(name, cap), friction.slip_power(name, cap, w_rel)


@register
class Brake(Clutch):
    keyword = "brake"
    summary = "friction brake to ground with stick-slip (a clutch whose b end is ground)"
    requires_ground = True
