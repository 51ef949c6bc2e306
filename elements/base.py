"""What an element kind is: its attributes and what it contributes to the equations.

An element kind is one class in one module of this package, registered with
:func:`register`. Elaboration checks a declaration against :attr:`ElementKind.attributes`
and :attr:`ElementKind.allow_ground`; assembly calls :meth:`ElementKind.contribute`.

Local matrices are over the element's ports in order; entries for a ``ground`` port are
dropped when scattered, which turns a two-node element into its grounded form.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import sympy as sp

from ..core.ir import Element
from ..core.symbols import angle_of, speed_of
from ..core.units import INERTIA, LINEAR_DAMPING, MASS, TORSIONAL_DAMPING, Dim
from .hybrid import Discrete

LocalMatrix = tuple[tuple[sp.Expr, ...], ...]

NONNEGATIVE = "non-negative"  # AttributeSpec.bound: >= 0 (inertias, stiffnesses, dampings)
POSITIVE = "positive"         # > 0 (radii, tooth counts)


@dataclass(frozen=True)
class AttributeSpec:
    """One attribute of an element kind: its dimension, in words and as an SI unit.

    ``default`` None makes it required unless ``optional`` (then it may be absent, and the
    kind's ``check`` decides which combinations are complete). ``time``: the value may
    depend on time (``t``, the time helpers, tables of time), e.g. a clutch's normal force.
    ``table_argument``: the value may be a bare table name, meaning that table evaluated at
    ``table_argument(ports)`` (a clutch's μ at |ω_rel|). ``many``: the value is a list
    ``[v1, v2, …] unit`` of constants, a SymPy ``Tuple`` (an engine's firing angles).
    ``bound``: :data:`NONNEGATIVE` or :data:`POSITIVE`, checked by elaboration wherever the
    value is known (constants and expressions of parameters, at the parameter values; a
    table's entries) and by the runtime where it varies in time; ``noun`` names the
    attribute in those messages ("the base radius 'ra'"; default: its quantity).
    ``phase``: the value may vary over one mesh cycle: an expression of ``phase``, the
    mesh phase φ [rad] (:data:`~ptmc.core.symbols.MESH_PHASE`, which the element replaces by
    its own), with tables called at it; elaboration adds its cycle mean as the attribute
    ``NAME_mean`` (:func:`ptmc.core.phase.cycle_mean`).
    ``choices``: the value is one of these words, not an expression (``mass = consistent``);
    it is stored as the word's index (an Integer), and ``default`` is the index of the
    default word.
    """

    name: str
    dim: Dim
    quantity: str
    doc: str
    default: sp.Expr | None = None
    optional: bool = False
    time: bool = False
    table_argument: Callable[[tuple[str | None, ...]], sp.Expr] | None = None
    bound: str | None = None
    noun: str | None = None
    choices: tuple[str, ...] = ()
    many: bool = False
    phase: bool = False

    @property
    def required(self) -> bool:
        return self.default is None and not self.optional

    def out_of_bounds(self, value: float) -> str | None:
        """What is wrong with ``value`` (SI), e.g. ``must not be negative``; None if fine."""
        if self.bound == POSITIVE and not value > 0:
            return "must be positive"
        if self.bound == NONNEGATIVE and value < 0:
            return "must not be negative"
        return None

    @property
    def described(self) -> str:
        """``the torsional stiffness 'k'``."""
        return f"the {self.noun or self.quantity} '{self.name}'"


@dataclass(frozen=True)
class ConstraintRow:
    """A linear holonomic constraint Σ coeff·θ = r(t) on full coordinates.

    ``lockable`` rows hold only in states that lock their element (couplings); the others
    always hold (rigid gears, prescribed motions). ``grounded`` is true when one port of the
    element is ground. A prescribed motion has ``prescribed`` set and gives ṙ (``speed``),
    r̈ (``accel``) and, for a prescribed angle, r itself (``angle``; None for a prescribed
    speed, whose angle is integrated). Free-vibration analysis treats r as 0 (a fixed end).

    ``defect``: a row whose reaction is not its own transpose (a lossy gear) adds, per unit
    of its λ, the generalized forces Σ d_i·λ on the ports named there (``d`` may depend on
    speeds and the element's mode), so the row's total reaction is (G + d)ᵀλ; the runtimes
    solve for λ with it and book its power −λ·d·ω as the element's dissipation.
    Free-vibration analysis takes the row without it.
    """

    element: str
    terms: tuple[tuple[str, sp.Expr], ...]
    grounded: bool
    lockable: bool
    prescribed: bool = False
    speed: sp.Expr = sp.Integer(0)
    accel: sp.Expr = sp.Integer(0)
    angle: sp.Expr | None = None
    defect: tuple[tuple[str, sp.Expr], ...] = ()


@dataclass(frozen=True)
class ElementState:
    """A continuous state z of an element, integrated with the motion: its name (results
    column ``ELEMENT.NAME``; the symbol ``state_of(element, name)``), its rate ż as an
    expression of t, angles, speeds, element states, parameters and the mode, its initial
    value (an expression of parameters) and its SI unit."""

    name: str
    rate: sp.Expr
    initial: sp.Expr = sp.Integer(0)
    unit: str = "1"


@dataclass(frozen=True)
class Contribution:
    """What one element adds to the equations and outputs.

    Local M, C, K over its ports (the linear part); explicit generalized ``forces`` on nodes
    (sources, nonlinear laws) with their ``power_in`` [W]; constraint rows; its
    ``discrete`` behaviour (modes, events, rules: :mod:`ptmc.elements.hybrid`) and
    continuous ``states``; the
    element's stored ``potential`` energy and ``dissipation`` power, written per element
    (½k·δ², c·δ̇²) so they keep their precision when the whole drive turns far; and
    ``torque``, the element's ``.tau`` output: the torque it applies to its b end [N·m], in
    the symbols of :mod:`ptmc.core.symbols` (node angles and speeds, its constraint
    forces λ).
    """

    ports: tuple[str | None, ...]
    mass: LocalMatrix | None = None
    damping: LocalMatrix | None = None
    stiffness: LocalMatrix | None = None
    constraints: tuple[ConstraintRow, ...] = ()
    forces: tuple[tuple[str, sp.Expr], ...] = ()
    power_in: sp.Expr = sp.Integer(0)
    torque: sp.Expr = sp.Integer(0)
    potential: sp.Expr = sp.Integer(0)    # energy stored in the element [J]
    dissipation: sp.Expr = sp.Integer(0)  # power it dissipates [W]
    discrete: Discrete | None = None
    states: tuple[ElementState, ...] = ()
    linear: bool = True  # False: M, C, K serve free vibration only; simulation uses forces
    # with linear False: at an operating point (``modes --t``, ``frf``, ``linearize``) the
    # Jacobian of the forces replaces the local K and C (a mesh whose stiffness varies over
    # the mesh cycle: its stiffness at the point's phase instead of the cycle mean)
    operating_forces: bool = False
    # why M, C, K over the node angles cannot represent the element (free vibration and the
    # printed matrices then refuse the model); None when they can
    no_free_vibration: str | None = None
    # named conditions on the node angles (the stages of a piecewise spring, whose stiffness
    # matrix then depends on the angles): free vibration takes the stiffness at the
    # operating angles and reports which of these holds there
    regimes: tuple[tuple[str, sp.Basic], ...] = ()
    # further outputs: (NAME, expression, SI unit), results column ``ELEMENT.NAME`` (an
    # engine's torque per cylinder), after every element's ``.tau`` and before the probes
    outputs: tuple[tuple[str, sp.Expr, str], ...] = ()


class ElementKind(ABC):
    """Base of every element kind. Subclasses set the class variables and ``contribute``."""

    keyword: ClassVar[str]
    summary: ClassVar[str]
    attributes: ClassVar[tuple[AttributeSpec, ...]] = ()
    lockable: ClassVar[bool] = False
    allow_ground: ClassVar[bool] = True
    is_source: ClassVar[bool] = False  # declared with a source statement: KIND NAME at N = v
    port_names: ClassVar[tuple[str, ...]] = ("a", "b")  # what the ports are, in order
    requires_ground: ClassVar[bool] = False  # the b port must be ground (a brake)
    # declared ``KIND NAME at NODE attrs`` (not with ``--``): it acts on NODE against
    # ground, and its ports are (None, NODE) as a source's
    at_node: ClassVar[bool] = False
    # which ports join a mass (a translational node): a wheel's (False, True); () for a
    # kind whose ports are all rotational nodes
    translational_ports: ClassVar[tuple[bool, ...]] = ()
    torque_unit: ClassVar[str] = "N*m"  # the SI unit of its ``.tau`` (a force source's: N)

    @abstractmethod
    def contribute(self, element: Element) -> Contribution:
        """Local matrices and constraints of ``element`` (already checked by elaboration)."""

    def check(self, values: dict[str, float]) -> list[tuple[str, str]]:
        """Problems with the attribute values, as (attribute, message) pairs.

        Called by elaboration with the given attributes that are constants, as SI floats at
        the parameter values (time-dependent ones are absent), so an impossible value is a
        located error rather than a singular system later. None by default.
        """
        return []

    def required(self, given: set[str]) -> tuple[str, ...]:
        """The attributes a declaration must give, knowing those it gives (an attribute
        may stand for others: a gear's tooth counts for its ratio). By default those
        without a default that are not optional."""
        return tuple(a.name for a in self.attributes if a.required)

    def check_given(self, given: set[str]) -> list[tuple[str | None, str]]:
        """Problems with which optional attributes were given (None: the declaration)."""
        return []

    def check_values(self, values: dict[str, sp.Expr], given: set[str]
                     ) -> list[tuple[str | None, str]]:
        """Problems with the attribute expressions themselves (which form a value takes:
        a mesh stiffness that varies with angle needs the tooth count), as (attribute,
        message) pairs. None by default."""
        return []

    def derive(self, values: dict[str, sp.Expr], given: set[str]) -> dict[str, sp.Expr]:
        """Attributes computed from others (a shaft's k from its geometry, a gear's ratio
        from its tooth counts), added to ``values`` by elaboration once :meth:`check_given`
        found the given ones complete, and checked like given ones. None by default."""
        return {}

    @classmethod
    def attribute(cls, name: str) -> AttributeSpec | None:
        return next((a for a in cls.attributes if a.name == name), None)


# The attributes of a mass (``mass NAME m = …, c = …``), a translational node.
MASS_ATTRIBUTES = (
    AttributeSpec("m", MASS, "mass", "mass [kg]", default=sp.Integer(0), bound=NONNEGATIVE),
    AttributeSpec("c", LINEAR_DAMPING, "linear damping", "viscous loss to ground [N*s/m]",
                  default=sp.Integer(0), bound=NONNEGATIVE),
)

# The attributes of a node (``inertia NAME J = …, c = …``).
NODE_ATTRIBUTES = (
    AttributeSpec("J", INERTIA, "inertia", "moment of inertia [kg*m^2]", default=sp.Integer(0),
                  bound=NONNEGATIVE),
    AttributeSpec("c", TORSIONAL_DAMPING, "torsional damping",
                  "viscous loss to ground [N*m*s/rad]", default=sp.Integer(0),
                  bound=NONNEGATIVE),
)

_REGISTRY: dict[str, ElementKind] = {}


def register(cls: type[ElementKind]) -> type[ElementKind]:
    """Class decorator: make ``cls`` available under its ``keyword``."""
    if cls.keyword in _REGISTRY:
        raise RuntimeError(f"element kind '{cls.keyword}' registered twice")
    _REGISTRY[cls.keyword] = cls()
    return cls


def element_kind(keyword: str) -> ElementKind:
    """The registered kind for ``keyword``; KeyError if there is none."""
    return _REGISTRY[keyword]


def element_kinds() -> dict[str, ElementKind]:
    return dict(_REGISTRY)


def two_port(value: sp.Expr) -> LocalMatrix:
    """The direct-element matrix value·[[1, −1], [−1, 1]] on (θ_a, θ_b)."""
    return ((value, -value), (-value, value))


def lumped(a: sp.Expr, b: sp.Expr) -> LocalMatrix:
    """diag(a, b): inertias lumped on the two ports."""
    zero = sp.Integer(0)
    return ((a, zero), (zero, b))


def angle(port: str | None) -> sp.Expr:
    """θ of a port [rad]; 0 for ground."""
    return angle_of(port) if port is not None else sp.Integer(0)


def speed(port: str | None) -> sp.Expr:
    """ω of a port [rad/s]; 0 for ground."""
    return speed_of(port) if port is not None else sp.Integer(0)


def square(x: sp.Expr) -> sp.Expr:
    """x² for an energy or a power: a sum (θ_a − θ_b) is squared without SymPy's attempt to
    evaluate the power of a sum, which cost a millisecond per element of a long chain."""
    return sp.Pow(x, 2, evaluate=False) if isinstance(x, sp.Add) else x**2


def lock_row(element: Element) -> ConstraintRow:
    """The lockable row θ_a − θ_b = 0 (θ_a = 0 to ground) of a clutch, dog or coupling."""
    terms = port_terms(element.ports, (sp.Integer(1), sp.Integer(-1)))
    return ConstraintRow(element.name, terms, grounded=None in element.ports, lockable=True)


def torque_pair(ports: tuple[str | None, ...], torque_on_b: sp.Expr
                ) -> tuple[tuple[str, sp.Expr], ...]:
    """Generalized forces of a torque acting +τ on b and −τ on a (ground ends dropped)."""
    a, b = ports
    return tuple((p, f) for p, f in ((a, -torque_on_b), (b, torque_on_b)) if p is not None)


def port_terms(ports: tuple[str | None, ...], coeffs: tuple[sp.Expr, ...]
               ) -> tuple[tuple[str, sp.Expr], ...]:
    """Constraint terms for the non-ground ports."""
    return tuple((p, c) for p, c in zip(ports, coeffs, strict=True) if p is not None)
