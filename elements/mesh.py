"""``mesh NAME a -- b ra = …, rb = …, k = …, c = …, helix = …``: an elastic gear mesh.

The line-of-action deflection is δ = ra·θ_a − rb·θ_b (base radii [m]); the mesh force is
F = k_eff·δ + c_eff·δ̇ [N] with k_eff = k·cos²β and c_eff = c·cos²β for a helical pair of
base helix angle β (seed 002). F acts −ra·F on a and +rb·F on b, so

    K_e = k_eff·[[ra², −ra·rb], [−ra·rb, rb²]],  C_e likewise with c_eff.

At rest (δ = 0) the kinematic ratio is ω_a/ω_b = rb/ra. Instead of the base radii, the
tooth counts ``za``, ``zb`` and the ``module`` m [m] may be given, with the pressure angle
``pressure`` α (default 20°): r = m·z·cos(α)/2. Optional gear inertias Ja, Jb.
Its ``.tau`` is the torque on gear b, rb·F [N·m]. With ``lash = b`` (total backlash on the
line of action [m]) F follows the backlash law of :mod:`.lash` in simulation (``lash_law =
deadzone``: seed 002's dead zone, eq. 30); free-vibration analysis takes the mesh in contact.
With ``eta_ab`` (and ``eta_ba``, default ``eta_ab``) the force on b is scaled by g = η_ab
while power flows into b (F·ω_b ≥ 0) and by 1/η_ba otherwise, so b receives η times what
the mesh passes, and the difference rb·F·ω_b·(1 − g) ≥ 0 is dissipated. An elastic mesh
does not stick at standstill (use a lossy ``gear`` for that); free vibration is lossless.

**Stiffness over the mesh cycle; transmission error.** ``k`` may vary with the angle of
gear a over one mesh cycle: a table name (the table at the mesh phase φ) or an expression
of ``phase`` (φ [rad]; tables may be called at it), with the mesh phase

    φ = mod(teeth_a·θ_a, 2π)  ∈ [0, 2π),     one mesh cycle = 2π/teeth_a of gear a,

``teeth_a`` the tooth count of gear a (default: ``za`` when the tooth counts are given).
``te0`` (e(φ) [m], default 0) is the unloaded transmission error (profile error and
modification on the line of action), given the same ways; the mesh force is then

    F = k_eff(φ)·(δ − e(φ)) + c_eff·δ̇      (k_eff = k·cos²β, c_eff = c·cos²β).

Such a mesh is not linear: simulation uses F, and ``matrices`` / ``modes`` take the
cycle-mean stiffness k̄ = (1/2π)∫k dφ (:func:`ptmc.core.phase.cycle_mean`: exact for
tables, numerical for expressions); the analyses at an operating point (``modes --t T``,
``frf``, ``linearize``) take the Jacobian of F there (``operating_forces``): k at the
point's phase, with its slope. ``--at T`` picks no phase.
The outputs ``NAME.te`` = δ [m] (the loaded
transmission error on the line of action: e plus the elastic deflection) and
``NAME.te_angle`` = θ_a − (r_b/r_a)·θ_b = δ/r_a [rad] (seed 001 eq. 2.1, TE = θ_G −
(z_P/z_G)·θ_P, with gear a as its gear G and b as its pinion P) are columns of every mesh.
The stored energy is ½k_eff(φ)(δ − e)²; a stiffness or error that varies with the angle
exchanges energy with the rotation (parametric excitation), which the energy columns do not
count.
"""

from __future__ import annotations

import sympy as sp

from ..core.ir import Element
from ..core.symbols import MESH_PHASE, Modulo
from ..core.units import ANGLE, DIMENSIONLESS, INERTIA, LENGTH, LINEAR_DAMPING, LINEAR_STIFFNESS
from .base import (
    NONNEGATIVE,
    POSITIVE,
    AttributeSpec,
    Contribution,
    ElementKind,
    LocalMatrix,
    angle,
    lumped,
    register,
    speed,
    square,
)
from .lash import LASH_LAW, lash_law, lash_law_problems
from .lossy_gear import LOSS_ATTRIBUTES, efficiency_bounds, efficiency_problems

ZERO = sp.Integer(0)
PRESSURE_ANGLE = 20 * sp.pi / 180  # the standard pressure angle of involute gears [rad]
TEETH = ("za", "zb", "module")
PHASED = ("k", "te0")  # the attributes that may vary over the mesh cycle


def _mesh_phase(ports: tuple[str | None, ...]) -> sp.Expr:
    """What a table given as ``k`` or ``te0`` is looked up at: the mesh phase."""
    return MESH_PHASE


def line_of_action(value: sp.Expr, ra: sp.Expr, rb: sp.Expr) -> LocalMatrix:
    """value·[ra, −rb]ᵀ[ra, −rb]: a line-of-action coupling projected on (θ_a, θ_b)."""
    return ((value * ra**2, -value * ra * rb), (-value * ra * rb, value * rb**2))


@register
class Mesh(ElementKind):
    keyword = "mesh"
    summary = "elastic gear mesh on the line of action (base radii, stiffness, damping)"
    allow_ground = False
    attributes = (
        AttributeSpec("ra", LENGTH, "length", "base radius of the gear on a [m]; or the "
                      "tooth counts za, zb and the module", optional=True, bound=POSITIVE,
                      noun="base radius"),
        AttributeSpec("rb", LENGTH, "length", "base radius of the gear on b [m]; or the "
                      "tooth counts za, zb and the module", optional=True, bound=POSITIVE,
                      noun="base radius"),
        AttributeSpec("za", DIMENSIONLESS, "tooth count", "tooth count of the gear on a",
                      optional=True, bound=POSITIVE),
        AttributeSpec("zb", DIMENSIONLESS, "tooth count", "tooth count of the gear on b",
                      optional=True, bound=POSITIVE),
        AttributeSpec("module", LENGTH, "length", "module [m] (pitch diameter per tooth)",
                      optional=True, bound=POSITIVE, noun="module"),
        AttributeSpec("pressure", ANGLE, "angle", "pressure angle [rad] (20 deg)",
                      default=PRESSURE_ANGLE, noun="pressure angle"),
        AttributeSpec("k", LINEAR_STIFFNESS, "mesh stiffness", "mesh stiffness [N/m]; or a "
                      "table or expression of the mesh 'phase' [rad] over one mesh cycle",
                      bound=NONNEGATIVE, table_argument=_mesh_phase, phase=True),
        AttributeSpec("teeth_a", DIMENSIONLESS, "tooth count", "tooth count of gear a: the "
                      "mesh phase is teeth_a*theta_a (default: za)", optional=True,
                      bound=POSITIVE),
        AttributeSpec("te0", LENGTH, "length", "unloaded transmission error [m]: a constant, "
                      "a table or an expression of the mesh 'phase'", default=ZERO,
                      table_argument=_mesh_phase, phase=True,
                      noun="unloaded transmission error"),
        AttributeSpec("c", LINEAR_DAMPING, "mesh damping", "mesh damping [N*s/m]",
                      default=ZERO, bound=NONNEGATIVE),
        AttributeSpec("helix", ANGLE, "angle", "base helix angle β [rad]", default=ZERO),
        AttributeSpec("Ja", INERTIA, "inertia", "inertia of the gear on a [kg*m^2]",
                      default=ZERO, bound=NONNEGATIVE),
        AttributeSpec("Jb", INERTIA, "inertia", "inertia of the gear on b [kg*m^2]",
                      default=ZERO, bound=NONNEGATIVE),
        AttributeSpec("lash", LENGTH, "length", "total backlash on the line of action [m] "
                      "(0: none)", default=ZERO, bound=NONNEGATIVE, noun="backlash"),
        LASH_LAW,
        *LOSS_ATTRIBUTES[:2],
    )

    def required(self, given: set[str]) -> tuple[str, ...]:
        return (*TEETH, "k") if set(TEETH) & given else ("ra", "rb", "k")

    def check_given(self, given: set[str]) -> list[tuple[str | None, str]]:
        teeth = sorted(set(TEETH) & given)
        if {"ra", "rb"} & given and teeth:
            return [(teeth[0], "give the base radii 'ra', 'rb' or the tooth counts 'za', 'zb' "
                               "with the 'module', not both")]
        if "pressure" in given and not teeth:
            return [("pressure", "the pressure angle serves the tooth counts 'za', 'zb' and "
                                 "the 'module'")]
        if "teeth_a" in given and "za" in given:
            return [("teeth_a", "'teeth_a' is the tooth count 'za' of gear a: give one")]
        return lash_law_problems(given) + efficiency_problems(given)

    def check_values(self, values: dict[str, sp.Expr], given: set[str]
                     ) -> list[tuple[str | None, str]]:
        phased = [a for a in PHASED if a in given and values[a].has(MESH_PHASE)]
        if phased and not {"teeth_a", "za"} & given:
            return [(phased[0], f"'{phased[0]}' varies over the mesh cycle: give the tooth "
                                "count 'teeth_a' of gear a (the mesh phase is "
                                "teeth_a*theta_a)")]
        return []

    def derive(self, values: dict[str, sp.Expr], given: set[str]) -> dict[str, sp.Expr]:
        if "za" not in given:
            return {}
        base = values["module"] * sp.cos(values["pressure"]) / 2
        return {"ra": base * values["za"], "rb": base * values["zb"], "teeth_a": values["za"]}

    def check(self, values: dict[str, float]) -> list[tuple[str, str]]:
        return efficiency_bounds(values)

    def contribute(self, element: Element) -> Contribution:
        ra, rb = element.attr("ra"), element.attr("rb")
        projection = sp.cos(element.attr("helix")) ** 2
        ja, jb = element.attr("Ja"), element.attr("Jb")
        c = element.attr("c")
        a, b = element.ports
        deflection = ra * angle(a) - rb * angle(b)
        rate = ra * speed(a) - rb * speed(b)
        k, error = element.attr("k"), element.attr("te0")
        modal_k = element.attrs.get("k_mean", k)  # the cycle mean where k varies
        if "teeth_a" in element.attrs:
            phase = {MESH_PHASE: Modulo(element.attr("teeth_a") * angle(a), 2 * sp.pi)}
            k, error = k.xreplace(phase), error.xreplace(phase)
        elastic = deflection - error
        shared = dict(
            mass=lumped(ja, jb) if (ja, jb) != (0, 0) else None,
            damping=line_of_action(c * projection, ra, rb) if c != 0 else None,
            stiffness=line_of_action(modal_k * projection, ra, rb),
            outputs=(("te", deflection, "m"), ("te_angle", deflection / ra, "rad")))
        law = None
        if element.attr("lash") != 0:
            law = lash_law(element.attr("lash_law"), element.name, projection * k,
                           projection * c, elastic, rate, element.attr("lash"))
            force, potential, dissipation = law.force, law.potential, law.dissipation
        else:
            force = projection * (k * elastic + c * rate)
            potential = projection * k * square(elastic) / 2
            dissipation = projection * c * square(rate)
        scale = sp.Integer(1)
        if "eta_ab" in element.attrs:  # a lossy mesh: b gets g times the force
            eta_ab = element.attrs["eta_ab"]
            eta_ba = element.attrs.get("eta_ba", eta_ab)
            scale = sp.Piecewise((eta_ab, force * speed(b) >= 0), (1 / eta_ba, True))
            dissipation = dissipation + rb * force * speed(b) * (1 - scale)
        varies = modal_k != k or error != 0  # over the mesh cycle, or preloaded by te0
        linear = law is None and scale == 1 and not varies
        return Contribution(
            element.ports, linear=linear, operating_forces=varies and law is None,
            forces=() if linear else ((a, -ra * force), (b, rb * scale * force)),
            torque=rb * scale * force, potential=potential, dissipation=dissipation,
            discrete=law.discrete if law is not None else None, **shared)
