"""``converter NAME pump -- turbine K = TABLE, TR = TABLE``: a hydrodynamic torque converter.

    table K_sr = [0, 160 rpm / sqrt(1 N*m); 0.6, 180 rpm / sqrt(1 N*m);
                  0.9, 260 rpm / sqrt(1 N*m); 1, 400 rpm / sqrt(1 N*m)]
    table TR_sr = [0, 2.2; 0.6, 1.4; 0.85, 1; 1, 1]
    converter tc engine -- turbine  K = K_sr, TR = TR_sr

With the pump (impeller) speed ω_p and the turbine speed ω_t, each positive in its drive
direction, the speed ratio SR = ω_t/ω_p, the capacity factor K(SR) [rad/s/√(N·m); published
data in rpm/√(N·m), written ``160 rpm / sqrt(1 N*m)``] and the torque ratio TR(SR)
(dimensionless) are 1-D tables of SR (bare table names; or constants), held at their end
values beyond their ends (so SR < 0 takes the first entry, the stall values):

- **drive** (the pump is the faster member, ω_p² ≥ ω_t²): pump torque T_p = (ω_p/K(SR))²
  [N·m], signed with ω_p (T_p = ω_p·|ω_p|/K²): −T_p acts on the pump, +TR(SR)·T_p on the
  turbine. At SR = 0 this is the stall torque, (ω_p/K(0))² on the pump and TR(0) times
  that on the turbine.
- **overrun** (the turbine is the faster member, ω_t² > ω_p², SR > 1 in forward rotation):
  the stator freewheels and the unit is a fluid coupling driven by the turbine, with the
  same capacity curve at the reciprocal ratio SR' = ω_p/ω_t and torque ratio 1:
  T_o = ω_t·|ω_t|/K(SR')², −T_o on the turbine, +T_o on the pump.
- **ω_p ≤ 0**: the same laws, which are odd in the speeds (τ(−ω_p, −ω_t) = −τ(ω_p, ω_t));
  a stopped pump (ω_p = 0) is the overrun law at SR' = 0, the turbine driving a stalled
  coupling. Both laws vanish at ω_p = ω_t = 0.
- **coupled** (ω_t = ω_p = ω): where the two laws meet they jump (the drive law gives the
  turbine +TR(1)·(ω/K(1))², overrun −(ω/K(1))², both pushing the speeds together), so the
  converter holds ω_t = ω_p (the element's lockable row, at the velocity level) and passes
  the torque that takes, while that torque on the turbine lies within
  [−(ω/K(1))², TR(1)·(ω/K(1))²]; beyond, it slips into drive or overrun. This is the
  stick-slip treatment of a clutch (Otter, Elmqvist & Mattsson 1999) applied to the
  coupling point, so a converter running light does not chatter there.

Modes: ``drive`` (ω_t < ω_p), ``overrun`` (ω_t > ω_p) and ``coupled`` (locks); the laws
above follow the speeds, the modes only the sign of ω_t − ω_p (in reverse rotation the
names swap their meaning). The hydraulic loss T_p·ω_p − τ_t·ω_t is
``energy.dissipated.NAME`` (non-negative while TR·SR ≤ 1, the converter's efficiency; the
coupled converter loses nothing). A lock-up clutch is an ordinary ``clutch`` in parallel.
Its ``.tau`` is the torque on the turbine. Free-vibration analysis refuses a model with a
converter: its torque is not linear in the speeds.
"""

from __future__ import annotations

from fractions import Fraction

import sympy as sp

from ..core.ir import Element
from ..core.symbols import STILL, Interp1, constraint_force, hold_of, mode_of, slipped_of
from ..core.units import ANGULAR_SPEED, DIMENSIONLESS, TORQUE
from .base import (
    POSITIVE,
    AttributeSpec,
    Contribution,
    ElementKind,
    lock_row,
    register,
    speed,
)
from .hybrid import Discrete, Mode, rule

DRIVE, OVERRUN, COUPLED = range(3)
CAPACITY_FACTOR = ANGULAR_SPEED / TORQUE ** Fraction(1, 2)


def _guarded(value: sp.Expr) -> sp.Expr:
    """``value``, or 1 where it is 0 (a denominator whose ratio is then not used)."""
    return sp.Piecewise((value, sp.Ne(value, 0)), (1, True))


def speed_ratio(ports) -> sp.Expr:
    """SR = ω_t/ω_p (taken as 0 where ω_p = 0)."""
    pump, turbine = ports
    return speed(turbine) / _guarded(speed(pump))


def at_ratio(expr: sp.Expr, ratio: sp.Expr) -> sp.Expr:
    """A table attribute (a table at SR) looked up at another speed ratio."""
    return expr.replace(lambda e: isinstance(e, Interp1),
                        lambda e: Interp1(e.args[0], ratio))


def laws(K: sp.Expr, TR: sp.Expr, w_p: sp.Expr, w_t: sp.Expr, mode: sp.Expr
         ) -> tuple[sp.Expr, sp.Expr, sp.Expr, sp.Expr]:
    """(torque on the pump, torque on the turbine, the coupling capacity (ω_p/K(1))²
    [N·m], TR(1)) of the laws of the module docstring, outside the coupled mode.

    The pump drives where ω_p² ≥ ω_t², i.e. (ω_t − ω_p)·(ω_p + ω_t) ≤ 0; the sign of
    ω_t − ω_p is taken from the mode (drive: negative), so that each mode keeps its law up
    to the event where ω_t − ω_p crosses 0 (the integrator never steps across the jump)."""
    reverse = w_p / _guarded(w_t)          # SR' = ω_p/ω_t
    drive_pump = w_p * sp.Abs(w_p) / K**2  # T_p, K at SR
    overrun = w_t * sp.Abs(w_t) / at_ratio(K, reverse) ** 2
    total = w_p + w_t
    pump_drives = (sp.Eq(mode, DRIVE) & (total >= 0)) | (sp.Ne(mode, DRIVE) & (total <= 0))
    on_pump = sp.Piecewise((-drive_pump, pump_drives), (overrun, True))
    on_turbine = sp.Piecewise((TR * drive_pump, pump_drives), (-overrun, True))
    one = sp.Integer(1)
    return on_pump, on_turbine, w_p**2 / at_ratio(K, one) ** 2, at_ratio(TR, one)


def coupling(name: str, w_rel: sp.Expr, drive_level: sp.Expr, coast_level: sp.Expr
             ) -> Discrete:
    """The modes drive, overrun and coupled, and their rules (see the module docstring)."""
    tau = -constraint_force(name)  # the torque on the turbine while coupled
    hold = hold_of(name)
    fresh = sp.Eq(slipped_of(name), 0)
    at_rest = fresh & (sp.Abs(w_rel) <= STILL)
    holds = (hold <= drive_level) & (hold >= -coast_level)
    modes = (Mode("drive", events=(-w_rel,)), Mode("overrun", events=(w_rel,)),
             Mode("coupled", locks=True, events=(drive_level - tau, tau + coast_level)))
    rules = (
        rule(COUPLED, DRIVE, tau > drive_level),      # the turbine needs more: it falls back
        rule(COUPLED, OVERRUN, tau < -coast_level),   # … it runs ahead
        rule(DRIVE, OVERRUN, w_rel > STILL),
        rule(OVERRUN, DRIVE, w_rel < -STILL),
        rule((DRIVE, OVERRUN), COUPLED, at_rest, hold=holds),
        rule((DRIVE, OVERRUN), DRIVE, at_rest, hold=hold > drive_level),
        rule((DRIVE, OVERRUN), OVERRUN, at_rest, hold=sp.true),
    )
    return Discrete(modes, rules, unlocked=DRIVE, locked=COUPLED, hold_mode=COUPLED)


@register
class Converter(ElementKind):
    keyword = "converter"
    summary = "hydrodynamic torque converter: capacity factor K(SR) and torque ratio TR(SR)"
    allow_ground = False
    lockable = True
    port_names = ("pump", "turbine")
    attributes = (
        AttributeSpec("K", CAPACITY_FACTOR, "capacity factor", "capacity factor ω_p/√T_p, a "
                      "1-D table of SR = ω_t/ω_p or a constant [rad/s/sqrt(N*m)]",
                      table_argument=speed_ratio, bound=POSITIVE, noun="capacity factor"),
        AttributeSpec("TR", DIMENSIONLESS, "torque ratio", "torque ratio turbine/pump, a 1-D "
                      "table of SR or a constant", default=sp.Integer(1),
                      table_argument=speed_ratio, bound=POSITIVE, noun="torque ratio"),
    )

    def contribute(self, element: Element) -> Contribution:
        pump, turbine = element.ports
        w_p, w_t = speed(pump), speed(turbine)
        name = element.name
        on_pump, on_turbine, capacity, tr_one = laws(element.attr("K"), element.attr("TR"),
                                                     w_p, w_t, mode_of(name))
        coupled = sp.Eq(mode_of(name), COUPLED)
        f_pump = sp.Piecewise((0, coupled), (on_pump, True))
        f_turbine = sp.Piecewise((0, coupled), (on_turbine, True))
        return Contribution(
            element.ports, constraints=(lock_row(element),),
            forces=((pump, f_pump), (turbine, f_turbine)),
            torque=f_turbine - constraint_force(name),
            dissipation=-(f_pump * w_p + f_turbine * w_t),
            discrete=coupling(name, w_t - w_p, tr_one * capacity, capacity), linear=False,
            no_free_vibration="its torque is a nonlinear function of the speeds (the "
                              "capacity law), with no stiffness over the node angles")
