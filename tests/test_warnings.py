"""Warnings: located remarks on valid models, printed by every command, collected in the API
(``Model.warnings``, ``Results.warnings``), fatal with ``--warnings-as-errors``."""

from __future__ import annotations

import shutil

import pytest

import ptmc
from ptmc.runtime.cbackend import compiler_command

from support import run_ptmc

BACKENDS = ["python", pytest.param("c", marks=pytest.mark.skipif(
    shutil.which(compiler_command()[0]) is None, reason="no C compiler"))]

REMARKS = """\
model w "warnings"
param used = 1 kg*m^2
param helper = 2 kg*m^2
param derived = helper * 2
param unused = 3 N*m
inertia a J = used
inertia b J = derived
inertia lonely J = 1 kg*m^2
inertia f1 J = 1 kg*m^2
inertia f2 J = 1 kg*m^2
inertia g1 J = 1 kg*m^2
inertia g2 J = 1 kg*m^2
shaft s a -- b k = 1 N*m/rad
shaft s2 f1 -- f2 k = 1 N*m/rad
shaft s3 g1 -- g2 k = 1 N*m/rad
free g2
torque d at a = 1 N*m * ramp(1 s, 0.5 s)
"""


def test_every_warning_is_located(write_model):
    model = ptmc.load(str(write_model(REMARKS)))
    found = [(w.span.line, w.span.col, w.severity, w.message) for w in model.warnings]
    assert found == [
        (5, 7, "warning", "parameter 'unused' is never used"),
        (8, 1, "warning", "node 'lonely' is connected to nothing (no element or source "
                          "names it)"),
        (9, 1, "warning", "nodes 'f1', 'f2' are connected neither to ground nor to any "
                          "source: they move only as their initial conditions say; if this "
                          "is a free body on purpose, say so with 'free f1'"),
        (17, 25, "warning", "ramp(1 s, 0.5 s) ends before it starts: it acts as a step at "
                            "1 s"),
    ]


def test_ground_sources_and_losses_anchor_a_subsystem(write_model):
    text = ("inertia a J = 1 kg*m^2\ninertia b J = 1 kg*m^2\ninertia c J = 1 kg*m^2, "
            "c = 0.1 N*m*s/rad\ninertia d J = 1 kg*m^2\ninertia e J = 1 kg*m^2\n"
            "inertia f J = 1 kg*m^2\n"
            "spring s1 a -- ground k = 1 N*m/rad\n"   # to ground
            "spring s2 b -- c k = 1 N*m/rad\n"        # c's own loss to ground
            "shaft s3 d -- e k = 1 N*m/rad\nspeed v at e = 1 rad/s\n"  # a source
            "torque tq at f = 1 N*m\n")
    assert ptmc.load(str(write_model(text))).warnings == ()


def test_an_empty_model_is_a_warning(write_model):
    (warning,) = ptmc.load(str(write_model('model nothing "no nodes"\n'))).warnings
    assert (warning.span.line, warning.message) == (1, "the model is empty: it declares no "
                                                       "nodes")


def test_free_lists_nodes(write_model):
    with pytest.raises(ptmc.ModelError, match="'free' lists nodes; 'k' is a parameter"):
        ptmc.load(str(write_model("param k = 1 N*m/rad\ninertia a J = 1 kg*m^2\n"
                                  "spring s a -- ground k = k\nfree k\n")))


def test_two_prescribed_motions_on_one_node_are_an_error(write_model):
    """The second one was silently ignored."""
    path = write_model("inertia a J = 1 kg*m^2\nspeed v at a = 1 rad/s\n"
                       "angle g at a = 1 rad * sine(1 Hz)\n")
    with pytest.raises(ptmc.ModelError) as info:
        ptmc.load(str(path))
    first = info.value.diagnostics[0]
    assert (first.span.line, first.span.col) == (3, 1)
    assert first.message == ("node 'a' already has a prescribed speed, 'v': a node takes at "
                             "most one prescribed motion")
    assert first.notes[0][0].line == 2


@pytest.mark.parametrize("command", [["check"], ["matrices"], ["modes"],
                                     ["simulate", "--t-end", "0.1", "--backend", "python"],
                                     ["emit", "--target", "python", "-o", "OUT"]])
def test_every_command_prints_warnings_and_can_fail_on_them(write_model, tmp_path, command):
    path = write_model("param unused = 1\ninertia a J = 1 kg*m^2\n"
                       "spring s a -- ground k = 1 N*m/rad\n")
    command = [str(tmp_path / "out") if c == "OUT" else c for c in command]
    result = run_ptmc(command[0], path, *command[1:])
    assert result.returncode == 0, result.stderr
    assert result.stderr.startswith(f"{path}:1:7: warning: parameter 'unused' is never used\n"
                                    "    param unused = 1\n          ^~~~~~\n")
    strict = run_ptmc(command[0], path, *command[1:], "--warnings-as-errors")
    assert strict.returncode == 1
    assert strict.stderr.splitlines()[-1] == ("ptmc: error: 1 warning, treated as errors "
                                              "(--warnings-as-errors)")
    assert strict.stdout == ""  # nothing done


PENDING = """\
inertia a J = 1 kg*m^2
inertia b J = 1 kg*m^2
dog D a -- b  sync = 1
initial a w = 1 rad/s
at 0.1 s: engage D
free a
"""


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_command_that_never_completes_is_reported(write_model, backend):
    """A synchronising dog that never reaches equal speeds stayed armed with nothing said."""
    path = write_model(PENDING)
    r = ptmc.load(str(path)).simulate(1.0, backend=backend)
    assert r.events == [(0.1, "D", "disengaged", "armed")]
    (warning,) = r.warnings
    assert (warning.span.line, warning.span.col) == (5, 1)
    assert warning.message == ("the command to engage 'D' at t = 0.1 s never completed: it was "
                               "still waiting for equal speeds when the run ended (w_rel = -1 "
                               "rad/s at t = 1 s)")
    result = run_ptmc("simulate", path, "--t-end", "1", "--backend", backend, "-o",
                      path.parent / "r.csv", "--warnings-as-errors")
    assert result.returncode == 1 and "5:1: warning: the command to engage 'D'" in result.stderr
