"""``synchro NAME a -- b mu = …, rc = …, cone = …, force = …``: a cone synchroniser with a dog.

    synchro S2 gear2 -- output  mu = 0.1, rc = 40 mm, cone = 7 deg, force = 600 N

The synchroniser of a manual gearbox between an idler gear a and its shaft b (ω_rel =
ω_b − ω_a). Engaged (``at T: engage NAME``, or a gear state that locks it, from the start
or scheduled with ``at T: state S``), it does not lock at once: the shift force F (``force``
[N], may depend on time) presses the cone clutch, whose friction torque

    T_c = μ·F·r_c / sin(α)    [N·m]   (μ ``mu``, mean cone radius r_c ``rc`` [m], cone
                                       half-angle α ``cone`` [rad], 0 < α < 90°)

opposes ω_rel (−T_c on b and +T_c on a while ω_rel > 0, the reverse while ω_rel < 0), and
the blocker ring keeps the dog teeth apart until ω_rel reaches 0; then the dog engages, the
rigid constraint θ_a = θ_b (its ``.tau`` the torque it passes to b). With the two sides
free, ω_rel falls at T_c/J_eff (J_eff = J_a·J_b/(J_a + J_b)): synchronising takes
J_eff·|Δω|/T_c and dissipates ½·J_eff·Δω² in the cone, booked as
``energy.dissipated.NAME``. Engaging with ω_rel already within the speed tolerance locks at
once; ``disengage`` opens it from any mode (the cone stops acting).

Modes: ``disengaged``, ``engaged`` (locks), ``armed`` (synchronising: the cone presses and
the blocker waits; twice, for ω_rel > 0 and ω_rel < 0 when the command came, each with the
one event function that crosses at ω_rel = 0) — the modes of a dog clutch with ``sync = 1``,
with the cone torque acting while armed; an engage still waiting when a run ends is
reported as a warning at its schedule line, as for a dog.
"""

from __future__ import annotations

import math

import sympy as sp

from ..core.ir import Element
from ..core.symbols import STILL, constraint_force, mode_of
from ..core.units import ANGLE, DIMENSIONLESS, FORCE, LENGTH
from . import friction
from .base import (
    NONNEGATIVE,
    POSITIVE,
    AttributeSpec,
    Contribution,
    ElementKind,
    lock_row,
    register,
    torque_pair,
)
from .hybrid import DISENGAGE, ENGAGE, Discrete, Mode, rule

DISENGAGED, ENGAGED, SYNC_UP, SYNC_DOWN = range(4)
WAITING = (DISENGAGED, SYNC_UP, SYNC_DOWN)


def synchronising(w_rel: sp.Expr) -> Discrete:
    """The modes and rules of a synchroniser (see the module docstring)."""
    modes = (Mode("disengaged"), Mode("engaged", locks=True),
             Mode("armed", events=(w_rel,)), Mode("armed", events=(-w_rel,)))
    rules = (
        rule(SYNC_UP, ENGAGED, w_rel <= STILL),     # in step: the blocker lets the dog in
        rule(SYNC_DOWN, ENGAGED, -w_rel <= STILL),
        rule(WAITING, SYNC_UP, w_rel > STILL, command=ENGAGE),
        rule(WAITING, SYNC_DOWN, w_rel < -STILL, command=ENGAGE),
        # already in step (within the speed tolerance): the dog goes straight in
        rule(WAITING, ENGAGED, command=ENGAGE, impulsive=True),
        rule(None, DISENGAGED, command=DISENGAGE),
    )
    return Discrete(modes, rules, unlocked=DISENGAGED, locked=ENGAGED)


@register
class Synchro(ElementKind):
    keyword = "synchro"
    summary = "cone synchroniser: cone friction until in step, then the dog engages"
    lockable = True
    attributes = (
        AttributeSpec("mu", DIMENSIONLESS, "friction coefficient", "cone friction "
                      "coefficient", bound=NONNEGATIVE),
        AttributeSpec("rc", LENGTH, "length", "mean cone radius [m]", bound=POSITIVE,
                      noun="cone radius"),
        AttributeSpec("cone", ANGLE, "angle", "cone half-angle [rad]", bound=POSITIVE,
                      noun="cone angle"),
        AttributeSpec("force", FORCE, "force", "shift (axial) force [N]", time=True,
                      bound=NONNEGATIVE, noun="shift force"),
    )

    def check(self, values: dict[str, float]) -> list[tuple[str, str]]:
        cone = values.get("cone")
        if cone is not None and not cone < math.pi / 2 * (1 - 1e-12):
            return [("cone", "the cone half-angle must be less than 90 deg")]
        return []

    def contribute(self, element: Element) -> Contribution:
        ports, name = element.ports, element.name
        cone_torque = element.attr("mu") * element.attr("force") * element.attr("rc") \
            / sp.sin(element.attr("cone"))
        w_rel = friction.relative_speed(ports)
        mode = mode_of(name)
        torque = sp.Piecewise((-cone_torque, sp.Eq(mode, SYNC_UP)),
                              (cone_torque, sp.Eq(mode, SYNC_DOWN)), (0, True))
        loss = sp.Piecewise((cone_torque * w_rel, sp.Eq(mode, SYNC_UP)),
                            (-cone_torque * w_rel, sp.Eq(mode, SYNC_DOWN)), (0, True))
        return Contribution(ports, constraints=(lock_row(element),),
                            forces=torque_pair(ports, torque),
                            discrete=synchronising(w_rel),
                            torque=torque - constraint_force(name), dissipation=loss)
