"""The backlash law of shafts and meshes with ``lash = b`` (total backlash).

With deflection δ (shaft: θ_a − θ_b [rad]; mesh: ra·θ_a − rb·θ_b [m]) and its rate δ̇, the
element is in contact beyond ±b/2 and exerts nothing inside (the gap). In contact the
spring part is τc = k·(δ ∓ b/2), the damper part τd = d·δ̇, and the total never pulls and
is continuous at contact (the rule of Modelica's ElastoBacklash):

    δ >  b/2:  τ = 0 if τc + τd ≤ 0, else τc + min(τc, τd)
    δ < −b/2:  τ = 0 if τc + τd ≥ 0, else τc + max(τc, τd)

With ``lash_law = deadzone`` the element follows the dead-zone law of seed 002, eq. 30,
instead: F = k·f(δ) + d·ḟ(δ) with f(δ) = δ − b/2 beyond b/2, 0 inside, δ + b/2 below −b/2,
and ḟ = δ̇ outside the gap, 0 inside: full damping in contact, so the force may pull
(``elastobacklash``, the rule above, is the default).

Which side is in contact is the element's mode (gap, contact+, contact−), switched by the
runtime at the events δ = ±b/2, so the integrator never steps across a contact. The
returned law is the torque (or line force) on the b side.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from ..core.constants import LASH_TOLERANCE
from ..core.symbols import mode_of
from ..core.units import DIMENSIONLESS
from .base import AttributeSpec
from .hybrid import Discrete, Mode, rule

GAP, CONTACT_POS, CONTACT_NEG = range(3)  # its modes
LAWS = ("elastobacklash", "deadzone")  # the values of ``lash_law``
LASH_LAW = AttributeSpec("lash_law", DIMENSIONLESS, "backlash law", "with lash: "
                         "elastobacklash (never pulls; default) or deadzone (seed 002 eq. 30)",
                         default=sp.Integer(0), choices=LAWS)


@dataclass(frozen=True)
class BacklashLaw:
    force: sp.Expr        # on the b side, positive when a pushes b
    potential: sp.Expr    # stored energy [J]
    dissipation: sp.Expr  # dissipated power [W]
    discrete: Discrete


def backlash(name: str, k: sp.Expr, d: sp.Expr, delta: sp.Expr, rate: sp.Expr,
             lash: sp.Expr) -> BacklashLaw:
    half = lash / 2
    mode = mode_of(name)
    pos, neg = sp.Eq(mode, CONTACT_POS), sp.Eq(mode, CONTACT_NEG)
    spring_pos, spring_neg = k * (delta - half), k * (delta + half)
    damper = d * rate
    push = sp.Piecewise((0, spring_pos + damper <= 0),
                        (spring_pos + sp.Min(spring_pos, damper), True))
    pull = sp.Piecewise((0, spring_neg + damper >= 0),
                        (spring_neg + sp.Max(spring_neg, damper), True))
    force = sp.Piecewise((push, pos), (pull, neg), (0, True))
    potential = sp.Piecewise((k * (delta - half) ** 2 / 2, pos),
                             (k * (delta + half) ** 2 / 2, neg), (0, True))
    # what the law takes from the motion beyond what the spring stores
    dissipation = sp.Piecewise(((push - spring_pos) * rate, pos),
                               ((pull - spring_neg) * rate, neg), (0, True))
    return BacklashLaw(force, potential, dissipation, contact(delta, rate, half))


def deadzone(name: str, k: sp.Expr, d: sp.Expr, delta: sp.Expr, rate: sp.Expr,
             lash: sp.Expr) -> BacklashLaw:
    """The dead-zone law of seed 002, eq. 30: k·f(δ) + d·ḟ(δ), zero in the gap."""
    half = lash / 2
    mode = mode_of(name)
    pos, neg = sp.Eq(mode, CONTACT_POS), sp.Eq(mode, CONTACT_NEG)
    force = sp.Piecewise((k * (delta - half) + d * rate, pos),
                         (k * (delta + half) + d * rate, neg), (0, True))
    potential = sp.Piecewise((k * (delta - half) ** 2 / 2, pos),
                             (k * (delta + half) ** 2 / 2, neg), (0, True))
    dissipation = sp.Piecewise((d * rate**2, pos | neg), (0, True))
    return BacklashLaw(force, potential, dissipation, contact(delta, rate, half))


def lash_law(choice: sp.Expr, name: str, k: sp.Expr, d: sp.Expr, delta: sp.Expr,
             rate: sp.Expr, lash: sp.Expr) -> BacklashLaw:
    """The law ``lash_law`` chooses (an index into :data:`LAWS`)."""
    law = deadzone if LAWS[int(choice)] == "deadzone" else backlash
    return law(name, k, d, delta, rate, lash)


def lash_law_problems(given: set[str]) -> list[tuple[str | None, str]]:
    if "lash_law" in given and "lash" not in given:
        return [("lash_law", "a backlash law 'lash_law' needs the backlash 'lash'")]
    return []


def contact(delta: sp.Expr, rate: sp.Expr, half: sp.Expr) -> Discrete:
    """Gap inside ±b/2, contact beyond; on a boundary (within LASH_TOLERANCE) the sign of
    the deflection rate decides whether it enters contact or stays in the gap."""
    tol = LASH_TOLERANCE * sp.Max(1, sp.Abs(half))
    at_pos, at_neg = sp.Abs(delta - half) <= tol, sp.Abs(delta + half) <= tol
    modes = (Mode("gap", events=(half - delta, delta + half)),
             Mode("contact", events=(delta - half,)),
             Mode("contact", events=(-half - delta,)))
    rules = (rule(None, CONTACT_POS, at_pos & (rate > 0)),
             rule(None, GAP, at_pos),
             rule(None, CONTACT_NEG, at_neg & (rate < 0)),
             rule(None, GAP, at_neg),
             rule(None, CONTACT_POS, delta > half),
             rule(None, CONTACT_NEG, delta < -half),
             rule(None, GAP))
    return Discrete(modes, rules, unlocked=GAP, locked=GAP)
