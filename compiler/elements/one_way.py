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

from ..functions import constraint_force, mode_of
from ..ir import Element
from . import friction
from .base import Contribution, ElementKind, Hybrid, lock_row, register, torque_pair

FREE = 0  # overrunning (runtime.modes.FREE)


@register
class OneWay(ElementKind):
    keyword = "one_way"
    summary = "freewheel: locks when w_b - w_a would go negative, optional parallel friction"
    lockable = True
    attributes = friction.CAPACITY_ATTRIBUTES

    def check_given(self, given):
        return friction.capacity_problems(given, required=False)

    def check(self, values):
        return friction.peak_problems(values)

    def contribute(self, element: Element) -> Contribution:
        ports = element.ports
        cap = friction.capacity(element.attrs)
        w_rel = friction.relative_speed(ports)
        overrunning = sp.Eq(mode_of(element.name), FREE)
        drag = sp.Piecewise((-cap, overrunning), (0, True))
        row = lock_row(element)
        forces = torque_pair(ports, drag)
        dissipation = sp.Piecewise((cap * w_rel, overrunning), (0, True))
        hybrid = Hybrid("one_way", w_rel, capacity=cap, peak=element.attr("peak"),
                        dissipation=dissipation)
        return Contribution(ports, constraints=(row,), forces=forces, hybrid=hybrid,
                            torque=drag - constraint_force(element.name),
                            dissipation=dissipation)
