"""What friction elements share: capacity, the sliding torque by mode, slip power.

Capacity [N·m] is either a torque expression (``capacity = …``) or μ·cgeo·F_n with
``mu`` a constant or a 1-D table of |ω_rel| [rad/s], ``cgeo`` [m] and the normal force
``fn`` [N]; ``capacity`` and ``fn`` may depend on time. ``peak`` ≥ 1 scales the capacity
that holds a stuck element. Relative speed ω_rel = ω_b − ω_a; sliding opposes it: the
torque on b is −capacity while forward (ω_rel > 0) and +capacity while backward. A
clutch's modes are free, forward, backward and stuck (indices :data:`FREE` …
:data:`STUCK`); stuck is the element's lockable constraint row θ_a = θ_b, whose force λ is
then its torque.
:class:`FrictionKind` is the element kind that clutch, brake and one-way clutch share.
"""

from __future__ import annotations

from abc import abstractmethod
from typing import ClassVar

import sympy as sp

from ..core.ir import Element
from ..core.symbols import constraint_force, mode_of
from ..core.units import DIMENSIONLESS, FORCE, LENGTH, TORQUE
from .base import (
    NONNEGATIVE,
    AttributeSpec,
    Contribution,
    ElementKind,
    lock_row,
    speed,
    torque_pair,
)
from .hybrid import Discrete

FREE, FORWARD, BACKWARD, STUCK = range(4)  # a clutch's (and brake's) modes


def relative_speed(ports) -> sp.Expr:
    a, b = ports
    return speed(b) - speed(a)


def _abs_relative_speed(ports) -> sp.Expr:
    return sp.Abs(relative_speed(ports))


CAPACITY_ATTRIBUTES = (
    AttributeSpec("capacity", TORQUE, "torque", "friction capacity [N*m]", optional=True,
                  time=True, bound=NONNEGATIVE, noun="friction capacity"),
    AttributeSpec("mu", DIMENSIONLESS, "friction coefficient", "friction coefficient, or a "
                  "1-D table of |w_rel| [rad/s]", optional=True,
                  table_argument=_abs_relative_speed, bound=NONNEGATIVE),
    AttributeSpec("cgeo", LENGTH, "length", "geometry constant: capacity = mu*cgeo*fn [m]",
                  optional=True, bound=NONNEGATIVE, noun="geometry constant"),
    AttributeSpec("fn", FORCE, "force", "normal force [N]", optional=True, time=True,
                  bound=NONNEGATIVE, noun="normal force"),
    AttributeSpec("peak", DIMENSIONLESS, "factor", "static friction factor (>= 1)",
                  default=sp.Integer(1)),
)


def capacity_problems(given: set[str], required: bool = True) -> list[tuple[str | None, str]]:
    """Either ``capacity``, or ``mu``, ``cgeo`` and ``fn`` (all three)."""
    law = {"mu", "cgeo", "fn"}
    if "capacity" in given and given & law:
        return [("capacity", "give either 'capacity' or 'mu', 'cgeo' and 'fn', not both")]
    if given & law and not law <= given:
        missing = ", ".join(f"'{a}'" for a in sorted(law - given))
        return [(None, f"a friction law mu*cgeo*fn also needs {missing}")]
    if required and "capacity" not in given and not given & law:
        return [(None, "needs its friction capacity: 'capacity = …' or 'mu', 'cgeo' and "
                       "'fn'")]
    return []


def peak_problems(values: dict[str, float]) -> list[tuple[str, str]]:
    return [("peak", "the static factor 'peak' must be at least 1")] \
        if values.get("peak", 1.0) < 1.0 else []


def capacity(attrs) -> sp.Expr:
    """The capacity expression (0 when none is given)."""
    if "capacity" in attrs:
        return attrs["capacity"]
    if "mu" in attrs:
        return attrs["mu"] * attrs["cgeo"] * attrs["fn"]
    return sp.Integer(0)


def sliding_torque(name: str, cap: sp.Expr) -> sp.Expr:
    """Torque on b while sliding: −capacity forward, +capacity backward, 0 otherwise."""
    mode = mode_of(name)
    return sp.Piecewise((-cap, sp.Eq(mode, FORWARD)), (cap, sp.Eq(mode, BACKWARD)), (0, True))


def slip_power(name: str, cap: sp.Expr, w_rel: sp.Expr) -> sp.Expr:
    """capacity·|ω_rel| while sliding [W]."""
    mode = mode_of(name)
    return sp.Piecewise((cap * w_rel, sp.Eq(mode, FORWARD)), (-cap * w_rel, sp.Eq(mode, BACKWARD)),
                        (0, True))


class FrictionKind(ElementKind):
    """A lockable friction element between a and b (clutch, brake, one-way clutch): the
    capacity attributes, the lock row θ_a = θ_b (locked: its torque is the constraint
    torque), and, from each kind, its modes and rules (:meth:`discrete`) and, while not
    locked, the torque on b with its dissipated power (:meth:`unlocked_torque`)."""

    lockable = True
    attributes = CAPACITY_ATTRIBUTES
    capacity_required: ClassVar[bool] = True

    def check_given(self, given):
        return capacity_problems(given, required=self.capacity_required)

    def check(self, values):
        return peak_problems(values)

    @abstractmethod
    def unlocked_torque(self, name: str, cap: sp.Expr,
                        w_rel: sp.Expr) -> tuple[sp.Expr, sp.Expr]:
        """(torque on b [N·m], dissipated power [W]) in the modes that do not lock."""

    @abstractmethod
    def discrete(self, name: str, w_rel: sp.Expr, cap: sp.Expr, peak: sp.Expr) -> Discrete:
        """The element's modes and rules (see :mod:`ptmc.elements.hybrid`)."""

    def contribute(self, element: Element) -> Contribution:
        ports = element.ports
        cap = capacity(element.attrs)
        w_rel = relative_speed(ports)
        torque, dissipation = self.unlocked_torque(element.name, cap, w_rel)
        return Contribution(ports, constraints=(lock_row(element),),
                            forces=torque_pair(ports, torque),
                            discrete=self.discrete(element.name, w_rel, cap,
                                                   element.attr("peak")),
                            torque=torque - constraint_force(element.name),
                            dissipation=dissipation)
