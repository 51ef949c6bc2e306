"""The docs a newcomer follows: docs/tutorial.md, run as written (its ``ptm`` blocks make
one model file, each ``console`` block's commands print what it shows, its Python block
runs), and the first example of the language reference, which passes ``check`` as
printed."""

from __future__ import annotations

import re
import shlex

import pytest

from support import REPO, run_ptmc

TUTORIAL = REPO / "docs" / "tutorial.md"
REFERENCE = REPO / "docs" / "language.md"
NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def _blocks(path):
    return re.findall(r"```(\w+)\n(.*?)```", path.read_text(), re.S)


def _same(expected: str, actual: str) -> bool:
    """Equal line by line, numbers within a relative 1e-6 (last digits of a float may
    differ between machines), everything else exactly."""
    left, right = expected.splitlines(), actual.splitlines()
    if len(left) != len(right):
        return False
    for a, b in zip(left, right, strict=True):
        if NUMBER.sub("#", a) != NUMBER.sub("#", b):
            return False
        for x, y in zip(NUMBER.findall(a), NUMBER.findall(b), strict=True):
            if x != y and abs(float(x) - float(y)) > 1e-6 * max(abs(float(x)), abs(float(y))):
                return False
    return True


def _commands(body: str) -> list[tuple[str, str]]:
    """(command, the output shown under it) for every ``$ `` line of a console block."""
    found: list[tuple[str, list[str]]] = []
    for line in body.splitlines():
        if line.startswith("$ "):
            found.append((line[2:], []))
        else:
            found[-1][1].append(line)
    return [(cmd, "\n".join(out)) for cmd, out in found]


def test_the_tutorial_runs_as_written(tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")  # its transient writes a plot
    blocks = _blocks(TUTORIAL)
    assert [k for k, _ in blocks].count("ptm") >= 5
    model = tmp_path / "manual3.ptm"
    text, ran = "", 0
    for kind, body in blocks:
        if kind == "ptm":
            text += body
            model.write_text(text)
        elif kind == "console":
            for command, shown in _commands(body):
                argv = shlex.split(command)
                if argv[0] == "cat":
                    printed = (tmp_path / argv[1]).read_text()
                else:
                    assert argv[0] == "ptmc", command
                    result = run_ptmc(*argv[1:], cwd=tmp_path)
                    assert result.returncode == 0, f"{command}\n{result.stderr}"
                    printed = result.stdout + result.stderr
                assert _same(shown, printed.rstrip("\n")), f"{command}\n{printed}"
                ran += 1
        elif kind == "python":
            monkeypatch.chdir(tmp_path)
            exec(compile(body, str(TUTORIAL), "exec"), {})  # the docs' own code
            ran += 1
    assert ran >= 10
    assert (tmp_path / "shift.png").stat().st_size > 10_000
    assert (tmp_path / "shift_api.png").stat().st_size > 10_000


def test_the_tutorial_image_is_in_the_repository():
    assert "tutorial_shift.png" in TUTORIAL.read_text()
    assert (REPO / "docs" / "tutorial_shift.png").read_bytes()[:4] == b"\x89PNG"


def test_first_example_of_the_reference_passes_check(tmp_path):
    kind, body = _blocks(REFERENCE)[0]
    assert kind == "ptm"
    path = tmp_path / "first.ptm"
    path.write_text(body)
    result = run_ptmc("check", path, "--warnings-as-errors")
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("seed000_manual_3dof: ok")
