"""ptmc — the powertrain torsional model compiler.

    >>> import ptmc
    >>> model = ptmc.load("stdlib:seed000_manual_3dof.ptm")
    >>> model.matrices().K      # reduced stiffness matrix, symbolic
    >>> model.modes()           # natural frequencies, damping ratios, mode shapes
"""

from pathlib import Path as _Path

# In a source checkout the subpackages live beside this folder (dsl/, compiler/, runtime/,
# stdlib_models/; pyproject.toml maps them into ptmc when installing). When ptmc is imported
# straight from the checkout, look for them there too, as the installed layout would have it.
_here = _Path(__file__).resolve().parent
if not (_here / "dsl").is_dir() and (_here.parent / "dsl" / "grammar.lark").is_file():
    __path__.append(str(_here.parent))  # noqa: F821 (the package's own __path__)

from .api import Model, StateMatrices, load  # noqa: E402
from .core.errors import (  # noqa: E402
    CompilerError,
    ConstraintError,
    IntegrationError,
    Interrupted,
    ModalError,
    ModelError,
    OutputError,
    PtmcError,
    SimulationError,
    UsageError,
    ZenoError,
)
from .runtime.modal import Mode  # noqa: E402
from .runtime.results import Results  # noqa: E402

__version__ = "0.1.0"
__all__ = ["CompilerError", "ConstraintError", "IntegrationError", "Interrupted", "ModalError",
           "Model",
           "ModelError", "Mode", "OutputError", "PtmcError", "Results", "SimulationError",
           "StateMatrices", "UsageError", "ZenoError", "load", "__version__"]
