"""``clutch_damper NAME a -- b …``: the multi-stage clutch damper of a dry clutch disc.

    clutch_damper cd flywheel -- hub  k12 = 1.5 N*m/deg, k11 = 12 N*m/deg, k21 = 4 N*m/deg,
        k22 = 20 N*m/deg, phi_p1 = 2 deg, phi_p2 = -1 deg, phi_p3 = -4 deg,
        H1 = 15 N*m, H2 = 1 N*m, H3 = 10 N*m, H4 = 20 N*m
    (three-stage: also k10, phi_p0 and H0, with phi_p2 < 0 < phi_p0 < phi_p1)

Between the flywheel side a and the hub b, with the twist θr = θ_a − θ_b [rad] and its rate
θ̇r = ω_a − ω_b, the damper passes T_C = T_S(θr) + T_H to b (+T_C on b, −T_C on a; positive
when a drives b). The elastic torque T_S is piecewise linear and continuous (seed 002,
eqs. 7 and 9):

    k12·θr                                  φp2 ≤ θr ≤ φp1   (first stage, about θr = 0)
    k11(θr − φp1) + k12·φp1                 θr > φp1         (drive side, second stage)
    k21(θr − φp2) + k12·φp2                 φp3 ≤ θr < φp2   (coast side, second stage)
    k22(θr − φp3) + k21(φp3 − φp2) + k12·φp2  θr < φp3        (coast side, third stage)

and the three-stage damper puts k10 between φp0 and φp1 (k12 up to φp0, then
k10(θr − φp0) + k12·φp0, and beyond φp1 k11(θr − φp1) + k10(φp1 − φp0) + k12·φp0).

The hysteresis T_H is dry friction (seed 002, eqs. 8 and 10): while sliding it opposes θ̇r
with a level that depends on the stage and the direction, H2/2 in the first stage; while
θ̇r > 0, H1 − H2/2 beyond φp1 (three-stage: H0 − H2/2 between φp0 and φp1); while θ̇r < 0,
H3 − H2/2 between φp3 and φp2 and H4 − H2/2 below φp3 (elsewhere H2/2). It follows the
project's stick-slip rules: the damper sticks (θ̇r = 0, the lockable row θ_a = θ_b at the
velocity level) when θ̇r reaches 0 and the friction torque it needs (the holding torque of
that row; the spring acts beside it) lies within [−(coast level), +(drive level)] at θr,
and slides again the way that torque cannot hold; the integrator stops at every stage
boundary, where the stiffness and the level change. The friction loss is
``energy.dissipated.NAME``; T_S stores ∫T_S dθr. For free vibration the damper is a
spring of its stage stiffness at the operating twist (the initial angles); ``modes`` says
which stage that is.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from ..core.ir import Element
from ..core.symbols import STILL, constraint_force, hold_of, mode_of, slipped_of
from ..core.units import ANGLE, TORQUE, TORSIONAL_STIFFNESS
from .base import (
    NONNEGATIVE,
    AttributeSpec,
    Contribution,
    ElementKind,
    angle,
    lock_row,
    register,
    speed,
    torque_pair,
    two_port,
)
from .hybrid import Discrete, Mode, rule

STUCK = 0  # then sliding with θ̇r > 0 per region, then with θ̇r < 0 per region
THREE_STAGE = ("k10", "phi_p0", "H0")


def _stiffness(name: str, doc: str, optional: bool = False) -> AttributeSpec:
    return AttributeSpec(name, TORSIONAL_STIFFNESS, "torsional stiffness", doc,
                         optional=optional, bound=NONNEGATIVE, noun="stage stiffness")


def _angle(name: str, doc: str, optional: bool = False) -> AttributeSpec:
    return AttributeSpec(name, ANGLE, "angle", doc, optional=optional, noun="transition angle")


def _level(name: str, doc: str, optional: bool = False) -> AttributeSpec:
    return AttributeSpec(name, TORQUE, "torque", doc, optional=optional, bound=NONNEGATIVE,
                         noun="hysteresis torque")


@dataclass(frozen=True)
class Region:
    """A stage region of the twist: lower < θr < upper (None: unbounded), its stiffness,
    its anchor (the bound nearer θr = 0, where T_S continues from the stage inside), and
    the friction levels while θ̇r > 0 (``drive``) and θ̇r < 0 (``coast``) [N·m]."""

    name: str
    lower: sp.Expr | None
    upper: sp.Expr | None
    k: sp.Expr
    anchor: sp.Expr
    drive: sp.Expr
    coast: sp.Expr

    def holds(self, twist: sp.Expr) -> sp.Basic:
        """θr is in this region (each bound counts to the region nearer θr = 0)."""
        cond = sp.true
        if self.lower is not None:
            cond &= (twist > self.lower) if self.anchor == self.lower else (twist >= self.lower)
        if self.upper is not None:
            cond &= (twist < self.upper) if self.anchor == self.upper else (twist <= self.upper)
        return cond


def regions(attrs) -> tuple[Region, ...]:
    """The stage regions from the most negative twist to the most positive."""
    g = attrs.get
    h2 = g("H2") / 2
    zero = sp.Integer(0)
    if "k10" in attrs:
        inner_top = g("phi_p0")
        drive = (Region("drive stage 2", g("phi_p0"), g("phi_p1"), g("k10"), g("phi_p0"),
                        g("H0") - h2, h2),
                 Region("drive stage 3", g("phi_p1"), None, g("k11"), g("phi_p1"),
                        g("H1") - h2, h2))
    else:
        inner_top = g("phi_p1")
        drive = (Region("drive stage 2", g("phi_p1"), None, g("k11"), g("phi_p1"),
                        g("H1") - h2, h2),)
    coast = (Region("coast stage 3", None, g("phi_p3"), g("k22"), g("phi_p3"), h2,
                    g("H4") - h2),
             Region("coast stage 2", g("phi_p3"), g("phi_p2"), g("k21"), g("phi_p2"), h2,
                    g("H3") - h2))
    first = Region("stage 1", g("phi_p2"), inner_top, g("k12"), zero, h2, h2)
    return (*coast, first, *drive)


def elastic(regions: tuple[Region, ...], twist: sp.Expr) -> tuple[sp.Expr, sp.Expr]:
    """(T_S(θr) [N·m], its stored energy ∫₀^θr T_S [J]) as Piecewise expressions, each
    region continuing from the one inside it (seed 002, eqs. 7 and 9)."""
    inner = next(i for i, r in enumerate(regions) if r.anchor == 0)
    torque_at: dict[int, tuple[sp.Expr, sp.Expr]] = {}  # region → (T_S, V) at its anchor
    torque_at[inner] = (sp.Integer(0), sp.Integer(0))
    for step in (1, -1):
        k = inner
        while 0 <= k + step < len(regions):
            r, nxt = regions[k], regions[k + step]
            t0, v0 = torque_at[k]
            d = nxt.anchor - r.anchor
            torque_at[k + step] = (t0 + r.k * d, v0 + t0 * d + r.k * d**2 / 2)
            k += step
    torque, energy = [], []
    for k, r in enumerate(regions):
        t0, v0 = torque_at[k]
        d = twist - r.anchor
        torque.append((t0 + r.k * d, r.holds(twist)))
        energy.append((v0 + t0 * d + r.k * d**2 / 2, r.holds(twist)))
    return sp.Piecewise(*torque[:-1], (torque[-1][0], True)), \
        sp.Piecewise(*energy[:-1], (energy[-1][0], True))


def _piecewise(regions: tuple[Region, ...], twist: sp.Expr, value) -> sp.Expr:
    pieces = [(value(r), r.holds(twist)) for r in regions]
    return sp.Piecewise(*pieces[:-1], (pieces[-1][0], True))


def hysteresis(name: str, regions: tuple[Region, ...], twist: sp.Expr,
               rate: sp.Expr) -> Discrete:
    """Stuck, then sliding with θ̇r > 0 and θ̇r < 0 in each region; see the module
    docstring."""
    n = len(regions)
    drive = tuple(1 + k for k in range(n))
    coast = tuple(1 + n + k for k in range(n))
    sliding = drive + coast
    friction = -constraint_force(name)  # the friction torque on b while stuck
    needed = hold_of(name)               # … that sticking now would need (the row's −λ)
    drive_level = _piecewise(regions, twist, lambda r: r.drive)
    coast_level = _piecewise(regions, twist, lambda r: r.coast)
    fresh = sp.Eq(slipped_of(name), 0)
    at_rest = fresh & (sp.Abs(rate) <= STILL)

    def bounds(r: Region) -> tuple[sp.Expr, ...]:
        return tuple(e for e in ((twist - r.lower) if r.lower is not None else None,
                                 (r.upper - twist) if r.upper is not None else None)
                     if e is not None)

    modes = (Mode("stuck", locks=True, events=(drive_level - friction, friction + coast_level)),
             *(Mode(f"sliding+ ({r.name})", events=(rate, *bounds(r))) for r in regions),
             *(Mode(f"sliding- ({r.name})", events=(-rate, *bounds(r))) for r in regions))
    inside = [r.holds(twist) for r in regions]
    rules = (
        *(rule(STUCK, drive[k], inside[k] & (friction > r.drive)) for k, r in enumerate(regions)),
        *(rule(STUCK, coast[k], inside[k] & (friction < -r.coast))
          for k, r in enumerate(regions)),
        *(rule(drive, coast[k], inside[k] & (rate < -STILL)) for k in range(n)),
        *(rule(coast, drive[k], inside[k] & (rate > STILL)) for k in range(n)),
        *(rule(set(drive) - {drive[k]}, drive[k], inside[k]) for k in range(n)),
        *(rule(set(coast) - {coast[k]}, coast[k], inside[k]) for k in range(n)),
        rule(sliding, STUCK, at_rest, hold=(needed <= drive_level) & (needed >= -coast_level)),
        *(rule(sliding, drive[k], at_rest & inside[k], hold=needed > r.drive)
          for k, r in enumerate(regions)),
        *(rule(sliding, coast[k], at_rest & inside[k], hold=sp.true) for k in range(n)),
    )
    first = next(k for k, r in enumerate(regions) if r.anchor == 0)
    return Discrete(modes, rules, unlocked=drive[first], locked=STUCK, hold_mode=STUCK)


@register
class ClutchDamper(ElementKind):
    keyword = "clutch_damper"
    summary = ("multi-stage clutch damper (seed 002): piecewise-linear spring with stage- "
               "and direction-dependent dry-friction hysteresis")
    lockable = True
    attributes = (
        _stiffness("k12", "first-stage stiffness [N*m/rad]"),
        _stiffness("k11", "drive-side stiffness beyond phi_p1 [N*m/rad]"),
        _stiffness("k21", "coast-side second-stage stiffness [N*m/rad]"),
        _stiffness("k22", "coast-side third-stage stiffness [N*m/rad]"),
        _stiffness("k10", "three-stage: drive-side stiffness between phi_p0 and phi_p1 "
                          "[N*m/rad]", optional=True),
        _angle("phi_p1", "drive-side transition angle [rad]"),
        _angle("phi_p2", "coast-side transition angle to the second stage [rad]"),
        _angle("phi_p3", "coast-side transition angle to the third stage [rad]"),
        _angle("phi_p0", "three-stage: first drive-side transition angle [rad]",
               optional=True),
        _level("H1", "drive-side second-stage hysteresis torque [N*m]"),
        _level("H2", "first-stage hysteresis torque [N*m]"),
        _level("H3", "coast-side second-stage hysteresis torque [N*m]"),
        _level("H4", "coast-side third-stage hysteresis torque [N*m]"),
        _level("H0", "three-stage: drive-side hysteresis torque between phi_p0 and phi_p1 "
                     "[N*m]", optional=True),
    )

    def check_given(self, given: set[str]) -> list[tuple[str | None, str]]:
        extra = [a for a in THREE_STAGE if a in given]
        if extra and len(extra) < len(THREE_STAGE):
            missing = ", ".join(f"'{a}'" for a in THREE_STAGE if a not in given)
            return [(extra[0], f"a three-stage damper also needs {missing}")]
        return []

    def check(self, values: dict[str, float]) -> list[tuple[str, str]]:
        v = values.get
        order = ["phi_p3", "phi_p2", "phi_p0", "phi_p1"] if "phi_p0" in values \
            else ["phi_p3", "phi_p2", "phi_p1"]
        angles = [(a, v(a)) for a in order if v(a) is not None]
        for (_, x), (hi, y) in zip(angles, angles[1:], strict=False):
            if not x < y:
                return [(hi, f"the transition angles must increase: {' < '.join(order)}")]
        if v("phi_p2") is not None and v("phi_p2") > 0:
            return [("phi_p2", "the coast-side transition angle 'phi_p2' must not be "
                               "positive (the first stage holds θr = 0)")]
        top = "phi_p0" if "phi_p0" in values else "phi_p1"
        if v(top) is not None and v(top) < 0:
            return [(top, f"the drive-side transition angle '{top}' must not be negative")]
        h2 = v("H2")
        for level in ("H1", "H3", "H4", "H0"):
            if h2 is not None and v(level) is not None and v(level) < h2 / 2:
                return [(level, f"'{level}' must be at least H2/2 (its sliding level "
                                f"{level} − H2/2 would be negative)")]
        return []

    def contribute(self, element: Element) -> Contribution:
        a, b = element.ports
        name, attrs = element.name, element.attrs
        twist, rate = angle(a) - angle(b), speed(a) - speed(b)
        stages = regions(attrs)
        spring, stored = elastic(stages, twist)
        mode = mode_of(name)
        n = len(stages)
        level = sp.Piecewise(*((r.drive, sp.Eq(mode, 1 + k)) for k, r in enumerate(stages)),
                             *((-r.coast, sp.Eq(mode, 1 + n + k))
                               for k, r in enumerate(stages)), (0, True))
        stiffness = _piecewise(stages, twist, lambda r: r.k)
        return Contribution(
            element.ports, stiffness=two_port(stiffness), linear=False,
            constraints=(lock_row(element),),
            forces=torque_pair(element.ports, spring + level),
            discrete=hysteresis(name, stages, twist, rate),
            torque=spring + level - constraint_force(name),
            potential=stored, dissipation=level * rate,
            regimes=tuple((r.name, r.holds(twist)) for r in stages))
