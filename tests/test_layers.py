"""The layers: every import of every module (function-level ones too) stays inside what its
layer may use, so that dsl → core ← compiler holds with no cycle:

    core      nothing else of ptmc
    elements  core
    dsl       core, elements
    compiler  core, elements
    runtime   core (it runs generated code; ptmc's facade hands it the code)
    ptmc      everything (the API, the CLI and the driver put the stages together)
"""

from __future__ import annotations

import ast

import pytest

from support import REPO

ALLOWED = {
    "core": {"core"},
    "elements": {"core", "elements"},
    "dsl": {"core", "elements", "dsl"},
    "compiler": {"core", "elements", "compiler"},
    "runtime": {"core", "runtime"},
}


def _imports(path):
    """(line, layer imported) for every ptmc import in the module at ``path`` (a module of
    a layer's top folder: ``.x`` is its own layer, ``..x`` is ptmc's layer ``x``)."""
    layer = path.relative_to(REPO).parts[0]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if node.level == 1:
                yield node.lineno, layer
            elif node.level == 2:
                yield node.lineno, module.split(".")[0]
            elif module.startswith("ptmc."):
                yield node.lineno, module.split(".")[1]
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("ptmc."):
                    yield node.lineno, alias.name.split(".")[1]


MODULES = sorted(p for layer in ALLOWED for p in (REPO / layer).rglob("*.py"))


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(REPO)))
def test_every_import_stays_in_its_layer(path):
    layer = path.relative_to(REPO).parts[0]
    wrong = [(line, target) for line, target in _imports(path) if target not in ALLOWED[layer]]
    assert wrong == [], f"{path.relative_to(REPO)} may import only {sorted(ALLOWED[layer])}"


def test_the_check_sees_a_forbidden_import():
    """The rule really bites: a dsl module importing the compiler is reported."""
    fake = REPO / "dsl" / "_layer_probe.py"
    fake.write_text("from ..compiler.reduction import reduce_state\n")
    try:
        assert list(_imports(fake)) == [(1, "compiler")]
    finally:
        fake.unlink()


def test_the_driver_returns_every_stage():
    """parse → elaborate → assemble → reduce → equations → emit → load, each inspectable."""
    from ptmc.driver import run_chain

    chain = run_chain("stdlib:modelica_first", backend="python")
    c = chain.compilation
    assert c.program.statements and c.system.name == "modelica_first"
    assert c.assembly.coordinates == tuple(n.name for n in c.system.nodes)
    assert set(c.reduced) == set(c.system.state_names)
    assert chain.equations.coordinates == c.assembly.coordinates
    assert set(chain.emitted) == {"modelica_first.py", "modelica_first.c", "modelica_first.h",
                                  "ptmc_engine.c", "ptmc_engine.h"}
    assert chain.loaded.COORDINATES == chain.equations.coordinates
    assert run_chain("stdlib:modelica_first", backend=None).loaded is None
