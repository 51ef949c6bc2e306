"""Paths and helpers shared by the tests (imported as ``support``; tests/ is on sys.path)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
STDLIB = REPO / "stdlib_models"
GOLDEN = REPO / "tests" / "golden"
DATA = REPO / "tests" / "data"  # reference results copied into the repository


def run_ptmc(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run the installed ``ptmc`` command (its console script) and capture its output."""
    script = Path(sys.executable).parent / "ptmc"
    command = [str(script)] if script.exists() else [sys.executable, "-m", "ptmc"]
    return subprocess.run([*command, *map(str, args)], capture_output=True, text=True,
                          cwd=cwd or REPO / "tests", timeout=120)
