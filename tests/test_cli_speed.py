"""What makes the command line fast, checked by what it imports (the times themselves are
measured by bench/cli_timings.py, never asserted): ``--help`` imports none of the heavy
libraries, and a command on an unchanged model (the cache of compiled models) imports
neither SymPy nor lark; ``check`` not even numpy."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from support import REPO, STDLIB

HEAVY = ("sympy", "scipy", "numpy", "lark", "matplotlib")

# Runs the CLI in-process and prints which heavy libraries it imported, as JSON.
PROBE = """
import contextlib, io, json, sys
from ptmc.cli import main
out = io.StringIO()
with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
    try:
        status = main(sys.argv[1:])
    except SystemExit as exit:
        status = exit.code
print(json.dumps({"status": status, "stdout": out.getvalue(),
                  "imported": sorted(m for m in HEAVY if m in sys.modules)}))
""".replace("HEAVY", repr(HEAVY))


def probe(*args: str, cache) -> dict:
    env = {**os.environ, "PTMC_CACHE_DIR": str(cache)}
    result = subprocess.run([sys.executable, "-c", PROBE, *map(str, args)], capture_output=True,
                            text=True, env=env, cwd=REPO / "tests", timeout=300)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.splitlines()[-1])


@pytest.mark.parametrize("args", [["--help"], ["check", "--help"], ["simulate", "--help"],
                                  ["--version"]])
def test_help_imports_no_heavy_library(args, tmp_path):
    found = probe(*args, cache=tmp_path)
    assert found["status"] == 0 and found["imported"] == []


def test_import_ptmc_is_light(tmp_path):
    code = f"import sys, ptmc; print([m for m in {HEAVY!r} if m in sys.modules])"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=120)
    assert result.stdout.strip() == "[]"


def test_check_of_an_unchanged_model_imports_nothing_heavy(tmp_path):
    model = STDLIB / "seed001_ptu.ptm"
    first = probe("check", model, cache=tmp_path)
    assert first["status"] == 0 and "sympy" in first["imported"]  # compiled: the pipeline ran
    again = probe("check", model, cache=tmp_path)
    assert again["status"] == 0 and again["stdout"] == first["stdout"]
    assert again["imported"] == []


def test_simulate_of_an_unchanged_model_imports_no_sympy(tmp_path):
    args = ("simulate", STDLIB / "modelica_first.ptm", "--t-end", "0.1", "--backend",
            "python")
    first = probe(*args, cache=tmp_path)
    again = probe(*args, cache=tmp_path)
    assert first["status"] == again["status"] == 0
    assert again["stdout"] == first["stdout"]  # the same CSV, to the last digit
    assert "sympy" not in again["imported"] and "lark" not in again["imported"]


def test_modes_of_an_unchanged_model_import_no_sympy_the_third_time(tmp_path):
    """The first run compiles; the second reads the compilation back to evaluate the
    matrices (and keeps them); the third needs only the numbers."""
    runs = [probe("modes", STDLIB / "seed001_ptu.ptm", "--json", cache=tmp_path)
            for _ in range(3)]
    assert len({r["stdout"] for r in runs}) == 1
    assert "sympy" not in runs[2]["imported"]
    assert json.loads(runs[2]["stdout"])["modes"][1]["frequency_hz"] > 0
