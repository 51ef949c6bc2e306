"""``ravigneaux NAME small_sun -- large_sun -- carrier -- ring zss = …, zsl = …, zr = …``.

    ravigneaux rav s1 -- s2 -- pc -- ring  zss = 30, zsl = 36, zr = 72

A rigid Ravigneaux compound planetary set (seed 000's automatic transmission): one carrier
holds long pinions, which mesh the large sun and the ring, and short pinions, which mesh
the small sun and the long pinions. Two Willis constraints tie the four members, with the
tooth counts z_ss (small sun), z_sl (large sun) and z_r (ring):

    z_sl·θ_sl + z_r·θ_r = (z_sl + z_r)·θ_c      (long pinions: large sun and ring)
    z_r·θ_r − z_ss·θ_ss = (z_r − z_ss)·θ_c      (short pinions: small sun to ring, a
                                                 double-pinion set)

each eliminated like every rigid constraint (written divided by z_sl and z_ss). Every
coordinate is positive in the set's common sense of rotation. The first row is the simple
planetary (large sun, carrier, ring) with ρ = z_r/z_sl; the second is the simple planetary
with the small sun as its sun, the ring as its carrier and the carrier as its ring, with
ρ = (z_r − z_ss)/z_ss. Optional member inertias Jss, Jsl, Jc, Jr [kg·m²] (pinion spin is
not modelled). Its ``.tau`` is the constraint torque on the ring, (z_r/z_sl)·λ₀ +
(z_r/z_ss)·λ₁, with λ₀ and λ₁ the forces of the two rows as written (the torque on the
large sun is λ₀, that on the small sun −λ₁).
"""

from __future__ import annotations

import sympy as sp

from ..core.ir import Element
from ..core.symbols import constraint_force
from ..core.units import DIMENSIONLESS, INERTIA
from .base import (
    NONNEGATIVE,
    POSITIVE,
    AttributeSpec,
    ConstraintRow,
    Contribution,
    ElementKind,
    register,
)

ZERO = sp.Integer(0)
MEMBERS = ("Jss", "Jsl", "Jc", "Jr")


def _teeth(name: str, doc: str) -> AttributeSpec:
    return AttributeSpec(name, DIMENSIONLESS, "tooth count", doc, bound=POSITIVE)


def _inertia(name: str, doc: str) -> AttributeSpec:
    return AttributeSpec(name, INERTIA, "inertia", doc, default=ZERO, bound=NONNEGATIVE)


@register
class Ravigneaux(ElementKind):
    keyword = "ravigneaux"
    summary = "rigid Ravigneaux compound planetary set: small and large sun, carrier, ring"
    allow_ground = False
    port_names = ("small_sun", "large_sun", "carrier", "ring")
    attributes = (
        _teeth("zss", "small sun tooth count (meshes the short pinions)"),
        _teeth("zsl", "large sun tooth count (meshes the long pinions)"),
        _teeth("zr", "ring tooth count (meshes the long pinions)"),
        _inertia("Jss", "small sun inertia [kg*m^2]"),
        _inertia("Jsl", "large sun inertia [kg*m^2]"),
        _inertia("Jc", "carrier inertia [kg*m^2]"),
        _inertia("Jr", "ring inertia [kg*m^2]"),
    )

    def check(self, values: dict[str, float]) -> list[tuple[str, str]]:
        zr = values.get("zr")
        for sun in ("zss", "zsl"):
            if zr is not None and values.get(sun) is not None and not zr > values[sun]:
                return [("zr", f"the ring must have more teeth than each sun ('{sun}')")]
        return []

    def contribute(self, element: Element) -> Contribution:
        small, large, carrier, ring = element.ports
        zss, zsl, zr = (element.attr(z) for z in ("zss", "zsl", "zr"))
        long_row = ConstraintRow(element.name, ((large, sp.Integer(1)), (ring, zr / zsl),
                                                (carrier, -(zsl + zr) / zsl)),
                                 grounded=False, lockable=False)
        short_row = ConstraintRow(element.name, ((small, sp.Integer(-1)), (ring, zr / zss),
                                                 (carrier, -(zr - zss) / zss)),
                                  grounded=False, lockable=False)
        inertias = tuple(element.attr(j) for j in MEMBERS)
        mass = None
        if any(j != 0 for j in inertias):
            mass = tuple(tuple(inertias[i] if i == j else ZERO for j in range(4))
                         for i in range(4))
        torque = zr / zsl * constraint_force(element.name, 0) \
            + zr / zss * constraint_force(element.name, 1)
        return Contribution(element.ports, mass=mass, constraints=(long_row, short_row),
                            torque=torque)
