"""``one_way NAME a -- b``: a freewheel, optionally with a parallel friction clutch.

ω_rel = ω_b − ω_a. The freewheel overruns (is free) while ω_rel > 0 and locks when ω_rel
would go negative, so a can drive b but not b run slower than a. Locked, it is the rigid
constraint θ_a = θ_b; it unlocks only forward, when the torque needed to hold it would
drive ω_rel positive beyond the peak capacity of the parallel friction (zero when there is
none or its capacity is not positive). While overrunning, a parallel friction with
positive capacity drags with it (−capacity on b). Attributes as for a clutch, all optional.
"""

from __future__ import annotations

import sympy as sp

from ..core.symbols import mode_of
from . import friction
from .base import register

FREE = 0  # overrunning (runtime.modes.FREE)


@register
class OneWay(friction.FrictionKind):
    keyword = "one_way"
    summary = "freewheel: locks when w_b - w_a would go negative, optional parallel friction"
    logic = "one_way"
    capacity_required = False

    def unlocked_torque(self, name, cap, w_rel):
        overrunning = sp.Eq(mode_of(name), FREE)  # the parallel friction drags
        return (sp.Piecewise((-cap, overrunning), (0, True)),
                sp.Piecewise((cap * w_rel, overrunning), (0, True)))
