"""The element registry: one module per element kind.

Importing this package registers every kind below. Adding a kind is one module here (a
subclass of :class:`~ptmc.elements.base.ElementKind` decorated with ``@register``),
its import in this file, and a test.
"""

from . import (  # noqa: F401  (registration)
    clutch,
    coupling,
    damper,
    dog,
    gear,
    mesh,
    one_way,
    planetary,
    shaft,
    sources,
    spring,
)
from .base import (
    NODE_ATTRIBUTES,
    AttributeSpec,
    ConstraintRow,
    Contribution,
    ElementKind,
    element_kind,
    element_kinds,
)

__all__ = [
    "NODE_ATTRIBUTES",
    "AttributeSpec",
    "ConstraintRow",
    "Contribution",
    "ElementKind",
    "element_kind",
    "element_kinds",
]
