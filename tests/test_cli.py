"""The ptmc command through a subprocess: output formats, exit statuses, no tracebacks."""

from __future__ import annotations

import json

import pytest
import sympy as sp

from support import STDLIB, run_ptmc

PTU = STDLIB / "seed001_ptu.ptm"


def test_check_prints_one_summary_line():
    result = run_ptmc("check", PTU)
    assert result.returncode == 0
    assert result.stdout.strip() == ("seed001_ptu: ok — 5 nodes, 6 elements, 16 parameters; "
                                     "states: connected (3 DOF), disconnected (4 DOF)")
    assert result.stderr == ""


def test_check_accepts_stdlib_references():
    assert run_ptmc("check", "stdlib:modelica_first").returncode == 0


@pytest.mark.parametrize("command", ["check", "matrices", "modes"])
def test_every_command_has_help(command):
    result = run_ptmc(command, "--help")
    assert result.returncode == 0
    assert "-p NAME=VALUE" in result.stdout and "FILE" in result.stdout


def test_top_level_help_and_version():
    assert "matrices" in run_ptmc("--help").stdout
    assert run_ptmc("--version").stdout.startswith("ptmc ")


def test_matrices_text_shows_state_coordinates_and_eliminated():
    result = run_ptmc("matrices", STDLIB / "seed000_manual_3dof.ptm")
    assert result.returncode == 0
    lines = result.stdout.splitlines()
    assert lines[0] == "model seed000_manual_3dof, state default"
    assert lines[1] == "coordinates: engine, gearbox, wheel"
    assert "eliminated: output = gearbox*n" in lines
    assert any("k2 + k3*n**2" in line for line in lines)


def test_matrices_state_selection_and_numeric_text():
    result = run_ptmc("matrices", PTU, "--state", "disconnected", "--numeric")
    assert result.returncode == 0
    assert "coordinates: input, ring, pinion, flange" in result.stdout
    assert "0.000554" in result.stdout


def test_matrices_latex():
    result = run_ptmc("matrices", STDLIB / "modelica_first.ptm", "--format", "latex")
    assert result.returncode == 0
    assert r"\mathbf{K} = \left[\begin{matrix}" in result.stdout


def test_matrices_json_with_parameter_override():
    result = run_ptmc("matrices", PTU, "--format", "json", "-p", "k_tube=2000 N*m/deg")
    doc = json.loads(result.stdout)
    assert doc["state"] == "connected"
    assert doc["parameters"]["k_tube"]["value"] == pytest.approx(2000 * 180 / 3.141592653589793)
    names = {n: sp.Symbol(n) for n in doc["parameters"]}
    k = sp.sympify(doc["K"][0][0], locals=names)
    assert sp.simplify(k - (names["k_mesh"] * names["r_ring"] ** 2 + names["k_tube"])) == 0


def test_modes_json_schema():
    result = run_ptmc("modes", PTU, "--state", "disconnected", "--json")
    doc = json.loads(result.stdout)
    assert doc["model"] == "seed001_ptu" and doc["state"] == "disconnected"
    assert [m["index"] for m in doc["modes"]] == [1, 2, 3, 4]
    for m in doc["modes"]:
        assert set(m) >= {"index", "frequency_hz", "damped_frequency_hz", "damping_ratio",
                          "shape"}
        assert list(m["shape"]) == ["input", "ring", "pinion", "flange"]
        assert max(abs(v) for v in m["shape"].values()) == 1.0
    assert doc["modes"][0]["frequency_hz"] == 0.0
    assert doc["modes"][0]["damped_frequency_hz"] is None
    f = [m["frequency_hz"] for m in doc["modes"]]
    assert f == sorted(f)


def test_modes_text_table():
    result = run_ptmc("modes", STDLIB / "modelica_first.ptm")
    assert result.returncode == 0
    assert "12.1557" in result.stdout and "shape (inertia1, inertia3)" in result.stdout


@pytest.mark.parametrize(("args", "fragment"), [
    (["check", "no_such_file.ptm"], "cannot read model 'no_such_file.ptm'"),
    (["check", "stdlib:nope"], "no such model in the bundled library"),
    (["check", str(PTU), "-p", "nope=1"], "no parameter 'nope'"),
    (["check", str(PTU), "-p", "k_tube"], "-p expects NAME=VALUE"),
    (["check", str(PTU), "-p", "k_tube=3 kg"], "k_tube"),
    (["matrices", str(PTU), "--state", "third"], "no state 'third'"),
    (["matrices", str(PTU), "--format", "yaml"], "invalid choice"),
    (["frobnicate", str(PTU)], "invalid choice"),
])
def test_usage_errors_exit_2(args, fragment):
    result = run_ptmc(*args)
    assert result.returncode == 2, result.stderr
    assert fragment in result.stderr
    assert "Traceback" not in result.stderr


def test_model_error_exits_1_with_located_message(write_model):
    path = write_model("inertia a J = 1 kg*m^2\nshaft s a -- b k = 1 N*m/rad\n")
    result = run_ptmc("check", path)
    assert result.returncode == 1
    first = result.stderr.splitlines()[0]
    assert first == f"{path}:2:14: error: unknown node 'b' in shaft 's'"
    assert "Traceback" not in result.stderr


def test_every_option_shows_its_default_in_help():
    """`ptmc COMMAND --help` states every option's default (or that it is required)."""
    import argparse

    from ptmc.cli import _parser

    parser = _parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, command in sub.choices.items():
        text = run_ptmc(name, "--help").stdout
        assert "default" in text
        for action in command._actions:
            if not action.option_strings or action.dest == "help":
                continue
            shown = command.formatter_class("ptmc")._get_help_string(action)
            assert "default" in shown or "(required)" in shown, (name, action.option_strings)
