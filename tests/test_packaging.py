"""Packaging: the design card's folders install as ptmc subpackages, with their data."""

from __future__ import annotations

import importlib
import importlib.util
import re
import sys
from pathlib import Path

import ptmc
from ptmc.dsl.includes import stdlib_names

from support import DATA, REPO, STDLIB


def test_subpackages_are_under_ptmc_only(monkeypatch):
    # `python -m pytest` run in the checkout puts the checkout itself first on sys.path,
    # where the source folders are importable as such: what is installed is the question
    monkeypatch.setattr(sys, "path", [p for p in sys.path
                                      if Path(p or ".").resolve() != REPO.resolve()])
    for name in ("dsl", "compiler", "runtime", "stdlib_models"):
        assert importlib.import_module(f"ptmc.{name}").__name__ == f"ptmc.{name}"
        assert importlib.util.find_spec(name) is None, f"a bare top-level '{name}' is importable"


def test_stdlib_models_are_package_data():
    assert stdlib_names() == sorted(p.name for p in STDLIB.glob("*.ptm"))


def test_public_api():
    assert callable(ptmc.load)
    assert issubclass(ptmc.ModelError, Exception) and issubclass(ptmc.UsageError, Exception)


def _tracked_text_files():
    import subprocess
    listed = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True)
    if listed.returncode != 0:  # not a git checkout (an sdist): every file under the repo
        return [p for p in REPO.rglob("*") if p.is_file() and ".venv" not in p.parts]
    return [REPO / name for name in listed.stdout.splitlines()]


def test_repository_refers_to_nothing_outside_itself():
    """A user's clone has nothing beside it: no code, test or doc may point there."""
    outside = re.compile(r"\.\./shared|DESIGN(\.md| §)")
    offenders = []
    for path in _tracked_text_files():
        if path.suffix not in (".py", ".md", ".c", ".h", ".ptm", ".lark", ".toml", ".txt", ""):
            continue
        try:
            text = path.read_text(encoding="utf-8")
        except (UnicodeDecodeError, OSError):
            continue
        if outside.search(text):
            offenders.append(str(path.relative_to(REPO)))
    assert offenders == []


def test_reference_data_and_license_are_in_the_repository():
    for name in ("First.csv", "Backlash.csv", "README.md"):
        assert (DATA / name).is_file()
    assert "Dymola" in (DATA / "README.md").read_text()
    assert (REPO / "LICENSE").read_text().startswith("MIT License")
