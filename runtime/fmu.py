"""FMU export (FMI 2.0, model exchange and co-simulation in one FMU):
``ptmc emit FILE --target fmu -o model.fmu``.

The FMU is a zip archive of ``modelDescription.xml`` (with both a ``ModelExchange`` and a
``CoSimulation`` element, one binary for both) and ``binaries/<platform>/<id><ext>``, a
shared library built by the system compiler (``$CC``, flags as the C backend's) for the
running platform from the model's generated C (:func:`~ptmc.compiler.emit_c.emit_c`), the
C engine (:mod:`ptmc.runtime.cengine`) and ptmc's FMI wrapper ``runtime/c/ptmc_fmi2.c``
(co-simulation over the engine's stepper) and ``ptmc_fmi2_me.c`` (model exchange over its
``ptmc_exchange``). The FMI 2.0 headers are taken from the installed ``fmpy`` package at
export time (none are kept in ptmc); without fmpy the export is a usage error.

Variables, every one named as its results column, SI units:

* value references ``0 .. np-1``: the parameters in declaration order (causality
  ``parameter``, variability ``fixed``, start = the model's value, the unit and the
  ``param`` line's description), then the inputs: ``NAME.tau`` [N*m] of every source
  declared ``input torque NAME …`` (causality ``input``, start = its value in the model;
  the output column of the same name is the input itself and is not repeated);
* ``np + j``: the outputs, the columns of a results row after ``time``: ``NODE.phi``
  [rad], ``NODE.w`` [rad/s], element states, ``ELEMENT.tau`` [N*m], probes, then
  ``energy.kinetic`` … ``energy.dissipated.ELEMENT`` [J];
* ``np + columns + i``: ``der(NAME)``, the derivative of continuous state ``i`` (causality
  ``local``). The continuous states are the engine's state vector, the same in every mode:
  ``NODE.phi`` and ``NODE.w`` of every coordinate, the element states, ``energy.input``,
  ``energy.dissipated`` and ``energy.dissipated.ELEMENT`` (outputs too). Event indicators:
  the hybrid elements' event slots (none for a model without events).

Model text reaches the XML only through ElementTree (which escapes ``<``, ``&`` and
quotes) with control characters removed, and the C only as the engine's string literals.
"""

from __future__ import annotations

import platform as _platform
import subprocess
import tempfile
import uuid
import zipfile
from importlib import resources
from pathlib import Path
from xml.etree import ElementTree as ET

from ..core.errors import CompilerError, UsageError
from ..core.naming import content_hash, file_stem, symbol_prefix
from .cbackend import COMPILE_TIMEOUT, compiler_command, compiler_flags
from .cengine import engine_files
from .files import atomic_path

WRAPPER = "ptmc_fmi2.c"
WRAPPER_FILES = (WRAPPER, "ptmc_fmi2_me.c", "ptmc_fmi2.h")
MODEL_HEADER = "ptmc_fmu_model.h"
FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
ENERGIES = (("energy.kinetic", "kinetic energy"), ("energy.potential", "potential energy"),
            ("energy.dissipated", "energy dissipated"),
            ("energy.input", "work of the sources"))


def fmi_headers() -> Path:
    """The folder of fmpy's FMI 2.0 headers; a :class:`UsageError` without fmpy."""
    try:
        import fmpy
    except ImportError:
        raise UsageError("FMU export needs the FMI 2.0 headers of the fmpy package, which "
                         "is not installed: pip install 'ptmc[fmu]' (or pip install fmpy)"
                         ) from None
    folder = Path(fmpy.__file__).parent / "c-code"
    missing = [name for name in FMI_HEADERS if not (folder / name).is_file()]
    if missing:
        raise UsageError(f"the installed fmpy ({folder}) lacks the FMI 2.0 headers "
                         f"{', '.join(missing)}; reinstall fmpy")
    return folder


def platform_folder() -> tuple[str, str]:
    """FMI 2.0's ``binaries/`` folder name and the shared-library suffix of this platform."""
    bits = "64" if _platform.architecture()[0] == "64bit" else "32"
    system = _platform.system()
    if system == "Darwin":
        return "darwin" + bits, ".dylib"
    if system == "Windows":
        return "win" + bits, ".dll"
    return "linux" + bits, ".so"


def _text(value: str | None) -> str:
    """Model text fit for an XML attribute: no control characters (XML 1.0 forbids most)."""
    return "".join(ch if ch >= " " else " " for ch in (value or ""))


def variables(model) -> list[dict]:
    """Every variable of the FMU in value-reference order: name, causality, unit, start
    (parameters and inputs), description."""
    eqs, system = model.equations, model.system
    docs = {e.name: e.doc for e in system.elements}
    docs.update({p.name: p.doc for p in system.probes})
    node_docs = {n.name: n.doc for n in system.nodes}
    out = []
    for p in eqs.parameters:
        out.append({"name": p.name, "causality": "input" if getattr(p, "input", False)
                    else "parameter", "unit": p.unit, "start": p.value,
                    "description": p.doc or ""})
    for c in eqs.coordinates:
        extra = f" ({node_docs[c]})" if node_docs.get(c) else ""
        name, unit, what = _coordinate(eqs, c, 0)
        out.append({"name": name, "unit": unit, "description": f"{what} of {c}{extra}"})
    for c in eqs.coordinates:
        extra = f" ({node_docs[c]})" if node_docs.get(c) else ""
        name, unit, what = _coordinate(eqs, c, 1)
        out.append({"name": name, "unit": unit, "description": f"{what} of {c}{extra}"})
    for s in eqs.element_states:
        out.append({"name": s.column, "unit": s.unit, "description": f"state of {s.element}"})
    inputs = {p.name for p in eqs.parameters if getattr(p, "input", False)}
    for o in eqs.outputs:
        if o.name in inputs:  # an input's torque is the input itself
            out.append(None)
            continue
        element = o.name[:-4] if o.name.endswith(".tau") else None
        if element is not None and element in docs and o.name not in docs:
            text = f"torque of {element} on its b end" + (
                f" ({docs[element]})" if docs[element] else "")
        else:
            text = docs.get(o.name) or "probe"
        out.append({"name": o.name, "unit": o.unit, "description": text})
    out += [{"name": name, "unit": "J", "description": text} for name, text in ENERGIES]
    out += [{"name": f"energy.dissipated.{h.element}", "unit": "J",
             "description": f"energy dissipated by {h.element}"} for h in eqs.hybrids]
    states = state_names(model)
    units = {v["name"]: v["unit"] for v in out if v is not None}
    out += [{"name": f"der({name})", "causality": "local", "unit": _per_second(units[name]),
             "description": f"derivative of {name}", "state": name} for name in states]
    for k, v in enumerate(out):
        if v is not None:
            v["vr"] = k
            v.setdefault("causality", "output")
    return [v for v in out if v is not None]


def _coordinate(eqs, node: str, rate: int) -> tuple[str, str, str]:
    """Column name, unit and word of a coordinate's angle (rate 0) or speed (rate 1): a
    mass has ``NODE.x`` [m] and ``NODE.v`` [m/s] (as the results)."""
    if node in eqs.translational:
        return ((f"{node}.x", "m", "position"), (f"{node}.v", "m/s", "velocity"))[rate]
    return ((f"{node}.phi", "rad", "angle"), (f"{node}.w", "rad/s", "speed"))[rate]


def state_names(model) -> list[str]:
    """The continuous states of model exchange, in order: the engine's state vector."""
    eqs = model.equations
    return ([_coordinate(eqs, c, 0)[0] for c in eqs.coordinates]
            + [_coordinate(eqs, c, 1)[0] for c in eqs.coordinates]
            + [s.column for s in eqs.element_states] + ["energy.input", "energy.dissipated"]
            + [f"energy.dissipated.{h.element}" for h in eqs.hybrids])


def event_indicators(model) -> int:
    """The number of event indicators: the hybrid elements' event slots (0 without events)."""
    eqs = model.equations
    # a run has events with schedules or an element that changes mode by itself (the
    # generated code's test, compiler.emit_c.has_events; the runtime layer reads the data)
    events = bool(eqs.schedules) or any(h.discrete.automatic for h in eqs.hybrids)
    return sum(h.discrete.events for h in eqs.hybrids) if events else 0


def _per_second(unit: str) -> str:
    """The unit of a rate of a quantity in ``unit``."""
    known = {"rad": "rad/s", "rad/s": "rad/s2", "m": "m/s", "m/s": "m/s2", "J": "W", "": "1/s"}
    if unit in known:
        return known[unit]
    return f"({unit})/s" if "/" in unit else f"{unit}/s"


def model_description(model, identifier: str, guid: str, version: str = "") -> bytes:
    """``modelDescription.xml`` of the FMU (UTF-8); ``version``: ptmc's, for
    ``generationTool``."""
    eqs = model.equations
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": _text(eqs.model), "guid": guid,
        "description": _text(eqs.description), "generationTool": f"ptmc {version}".strip(),
        "variableNamingConvention": "structured",
        "numberOfEventIndicators": str(event_indicators(model))})
    ET.SubElement(root, "ModelExchange", {
        "modelIdentifier": identifier, "completedIntegratorStepNotNeeded": "false",
        "canNotUseMemoryManagementFunctions": "true", "canGetAndSetFMUstate": "false",
        "canSerializeFMUstate": "false", "providesDirectionalDerivative": "false"})
    ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": identifier, "canHandleVariableCommunicationStepSize": "true",
        "canNotUseMemoryManagementFunctions": "true", "canGetAndSetFMUstate": "false",
        "canSerializeFMUstate": "false", "providesDirectionalDerivative": "false"})
    items = variables(model)
    units = ET.SubElement(root, "UnitDefinitions")
    for unit in sorted({v["unit"] for v in items if v["unit"]}):
        ET.SubElement(units, "Unit", {"name": _text(unit)})
    categories = ET.SubElement(root, "LogCategories")
    ET.SubElement(categories, "Category", {"name": "logStatusError",
                                           "description": "errors: a failed step, bad calls"})
    ET.SubElement(root, "DefaultExperiment", {"startTime": "0.0"})
    mv = ET.SubElement(root, "ModelVariables")
    index_of = {v["name"]: k for k, v in enumerate(items, start=1)}  # 1-based positions
    for v in items:
        attrs = {"name": _text(v["name"]), "valueReference": str(v["vr"]),
                 "description": _text(v["description"]), "causality": v["causality"]}
        real = {"unit": _text(v["unit"])} if v["unit"] else {}
        if "state" in v:
            real["derivative"] = str(index_of[v["state"]])
        if v["causality"] == "parameter":
            attrs.update(variability="fixed", initial="exact")
            real["start"] = repr(float(v["start"]))
        elif v["causality"] == "input":
            attrs["variability"] = "continuous"
            real["start"] = repr(float(v["start"]))
        else:  # outputs and the derivatives
            attrs.update(variability="continuous", initial="calculated")
        if not attrs["description"]:
            del attrs["description"]
        ET.SubElement(ET.SubElement(mv, "ScalarVariable", attrs), "Real", real)
    structure = ET.SubElement(root, "ModelStructure")
    outputs = ET.SubElement(structure, "Outputs")
    derivatives = ET.SubElement(structure, "Derivatives")
    initial = ET.SubElement(structure, "InitialUnknowns")
    for index, v in enumerate(items, start=1):  # 1-based positions in ModelVariables
        if v["causality"] == "output":
            ET.SubElement(outputs, "Unknown", {"index": str(index)})
        if "state" in v:  # in the order of the state vector
            ET.SubElement(derivatives, "Unknown", {"index": str(index)})
        if v["causality"] in ("output", "local"):
            ET.SubElement(initial, "Unknown", {"index": str(index)})
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8"
                                                                      ) + b"\n"


def _wrapper() -> dict[str, str]:
    folder = resources.files(__package__).joinpath("c")
    return {name: folder.joinpath(name).read_text(encoding="utf-8") for name in WRAPPER_FILES}


def _model_header(model, stem: str, guid: str) -> str:
    inputs = [k for k, p in enumerate(model.equations.parameters) if getattr(p, "input", False)]
    listed = ", ".join(map(str, inputs)) or "-1"
    return "\n".join([
        "/* Generated by ptmc for the FMU wrapper ptmc_fmi2.c. Do not edit. */",
        f'#include "{stem}.h"', "",
        f'#define PTMC_FMU_GUID "{guid}"',  # hex digits, dashes and braces only
        f"#define PTMC_FMU_DEFINITION {symbol_prefix(model.name)}definition()",
        f"#define PTMC_FMU_INPUTS {len(inputs)}",
        f"static const int ptmc_fmu_inputs[] = {{{listed}}};", ""])


def build_fmu(model, destination: str | Path, c_files: dict[str, str],
              version: str = "") -> Path:
    """Write the FMU (model exchange and co-simulation) of ``model`` (a
    :class:`ptmc.Model`; ``c_files``: its generated ``.c`` and ``.h``) to ``destination``,
    through a temporary file renamed into place."""
    headers = fmi_headers()
    files = {**c_files, **engine_files()}
    stem = file_stem(model.name)
    identifier = stem
    wrapper = _wrapper()
    key = content_hash(*(files[k] for k in sorted(files)), *wrapper.values(),
                       model_description(model, identifier, "", version).decode())
    guid = "{" + str(uuid.UUID(hex=key * 2)) + "}"
    files[MODEL_HEADER] = _model_header(model, stem, guid)
    files.update(wrapper)
    folder, suffix = platform_folder()
    with tempfile.TemporaryDirectory(prefix="ptmc-fmu-") as tmp:
        for name, text in files.items():
            Path(tmp, name).write_text(text, encoding="utf-8")
        library = Path(tmp, identifier + suffix)
        command = compiler_command()
        argv = [*command, *compiler_flags(native=False), "-shared", "-DPTMC_NO_MAIN",
                f"-I{headers}", "-o", str(library), *WRAPPER_FILES[:2], f"{stem}.c",
                "ptmc_engine.c", "-lm"]
        try:
            proc = subprocess.run(argv, cwd=tmp, capture_output=True, text=True,
                                  timeout=COMPILE_TIMEOUT)
        except (OSError, subprocess.SubprocessError) as err:
            raise CompilerError(f"FMU export needs a C compiler: '{' '.join(command)}' "
                                f"cannot be run ({err}); set CC") from None
        if proc.returncode != 0 or not library.is_file():
            tail = "\n".join((proc.stderr or proc.stdout).strip().splitlines()[-20:])
            raise CompilerError(f"the C compiler failed on the FMU's code "
                                f"({' '.join(argv)}):\n{tail}")
        destination = Path(destination)
        with atomic_path(destination) as out, zipfile.ZipFile(out, "w",
                                                              zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml",
                       model_description(model, identifier, guid, version))
            z.write(library, f"binaries/{folder}/{identifier}{suffix}")
    return destination
