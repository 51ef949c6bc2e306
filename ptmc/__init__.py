"""ptmc — the powertrain torsional model compiler.

    >>> import ptmc
    >>> model = ptmc.load("stdlib:seed000_manual_3dof.ptm")
    >>> model.matrices().K      # reduced stiffness matrix, symbolic
    >>> model.modes()           # natural frequencies, damping ratios, mode shapes
"""

from .api import Model, StateMatrices, load
from .dsl.diagnostics import ModelError, UsageError
from .runtime.modal import Mode

__version__ = "0.1.0"
__all__ = ["Model", "ModelError", "Mode", "StateMatrices", "UsageError", "load", "__version__"]
