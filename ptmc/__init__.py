"""ptmc — the powertrain torsional model compiler.

    >>> import ptmc
    >>> model = ptmc.load("stdlib:seed000_manual_3dof.ptm")
    >>> model.matrices().K      # reduced stiffness matrix, symbolic
    >>> model.modes()           # natural frequencies, damping ratios, mode shapes

The names below are imported on first use, so that ``import ptmc`` (and the command line's
``--help``) does not pay for SymPy, SciPy and NumPy until something needs them.
"""

from pathlib import Path as _Path

# In a source checkout the subpackages live beside this folder (dsl/, compiler/, runtime/,
# stdlib_models/; pyproject.toml maps them into ptmc when installing). When ptmc is imported
# straight from the checkout, look for them there too, as the installed layout would have it.
_here = _Path(__file__).resolve().parent
if not (_here / "dsl").is_dir() and (_here.parent / "dsl" / "grammar.lark").is_file():
    __path__.append(str(_here.parent))  # noqa: F821 (the package's own __path__)

from .core.errors import (  # noqa: E402  (light: no third-party imports)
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

__version__ = "0.1.0"
__all__ = ["CampbellDiagram", "CompilerError", "ConstraintError", "Excitation",
           "FrequencyResponse", "IntegrationError", "Interrupted", "Linearization",
           "ModalError", "Model",
           "ModelError", "Mode", "OrderResponse", "OutputError", "PtmcError", "Results",
           "SimulationError", "StateMatrices", "UsageError", "ZenoError", "excitation_table",
           "load", "__version__"]

# name → module (relative to this package) that defines it, imported on first access
_LAZY = {"Model": ".api", "StateMatrices": ".api", "load": ".api", "CampbellDiagram": ".api",
         "Mode": ".runtime.modal", "Results": ".runtime.results",
         "Linearization": ".linear", "FrequencyResponse": ".runtime.frequency",
         "Excitation": ".runtime.orders", "OrderResponse": ".runtime.orders",
         "excitation_table": ".runtime.orders"}


def __getattr__(name: str):
    """Import the lazily exported names (PEP 562) the first time they are asked for."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'ptmc' has no attribute '{name}'")
    from importlib import import_module
    value = getattr(import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})
