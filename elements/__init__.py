"""The element registry: one module per element kind.

Importing this package registers every kind: each module of this package is imported
(in name order), and a module defines a kind with a subclass of
:class:`~ptmc.elements.base.ElementKind` decorated with ``@register``. Adding a kind is
one module here and its test; nothing else lists the kinds.
"""

import importlib
import pkgutil

from .base import (
    MASS_ATTRIBUTES,
    NODE_ATTRIBUTES,
    AttributeSpec,
    ConstraintRow,
    Contribution,
    ElementKind,
    element_kind,
    element_kinds,
)

# (modules of shared machinery, such as hybrid and lash, register nothing)
for _module in sorted(m.name for m in pkgutil.iter_modules(__path__)):
    importlib.import_module(f"{__name__}.{_module}")

__all__ = [
    "MASS_ATTRIBUTES",
    "NODE_ATTRIBUTES",
    "AttributeSpec",
    "ConstraintRow",
    "Contribution",
    "ElementKind",
    "element_kind",
    "element_kinds",
]
