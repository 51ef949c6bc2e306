"""``one_way NAME a -- b``: a freewheel, optionally with a parallel friction clutch.

ω_rel = ω_b − ω_a. The freewheel overruns (is free) while ω_rel > 0 and locks when ω_rel
would go negative, so a can drive b but not b run slower than a. Locked, it is the rigid
constraint θ_a = θ_b; it unlocks only forward, when the torque needed to hold it would
drive ω_rel positive beyond the peak capacity of the parallel friction (zero when there is
none or its capacity is not positive). While overrunning, a parallel friction with
positive capacity drags with it (−capacity on b). Attributes as for a clutch, all optional.

Rules (τ the torque it passes while stuck, h the holding torque, H = peak·max(capacity, 0)):
free with ω_rel still (within the runtime's tolerance of 0) → stuck if h + H ≥ 0; stuck
with τ + H < 0 → free (exactly where its event function τ + H crosses 0).
"""

from __future__ import annotations

import sympy as sp

from ..core.symbols import STILL, constraint_force, hold_of, mode_of
from . import friction
from .base import register
from .hybrid import Discrete, Mode, rule

FREE, STUCK = 0, 1  # overrunning, locked


@register
class OneWay(friction.FrictionKind):
    keyword = "one_way"
    summary = "freewheel: locks when w_b - w_a would go negative, optional parallel friction"
    capacity_required = False

    def unlocked_torque(self, name, cap, w_rel):
        overrunning = sp.Eq(mode_of(name), FREE)  # the parallel friction drags
        return (sp.Piecewise((-cap, overrunning), (0, True)),
                sp.Piecewise((cap * w_rel, overrunning), (0, True)))

    def discrete(self, name, w_rel, cap, peak):
        tau = -constraint_force(name)
        holding = peak * sp.Max(cap, 0)
        modes = (Mode("free", events=(w_rel,)),
                 Mode("stuck", locks=True, events=(tau + holding,)))
        rules = (rule(FREE, STUCK, w_rel <= STILL, hold=hold_of(name) + holding >= 0),
                 rule(STUCK, FREE, tau + holding < 0))
        return Discrete(modes, rules, unlocked=FREE, locked=FREE, hold_mode=STUCK)
