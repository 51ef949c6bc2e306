"""Packaging: the design card's folders install as ptmc subpackages, with their data."""

from __future__ import annotations

import importlib
import importlib.util

import ptmc
from ptmc.dsl.includes import stdlib_names

from support import STDLIB


def test_subpackages_are_under_ptmc_only():
    for name in ("dsl", "compiler", "runtime", "stdlib_models"):
        assert importlib.import_module(f"ptmc.{name}").__name__ == f"ptmc.{name}"
        assert importlib.util.find_spec(name) is None, f"a bare top-level '{name}' is importable"


def test_stdlib_models_are_package_data():
    assert stdlib_names() == sorted(p.name for p in STDLIB.glob("*.ptm"))


def test_public_api():
    assert callable(ptmc.load)
    assert issubclass(ptmc.ModelError, Exception) and issubclass(ptmc.UsageError, Exception)
