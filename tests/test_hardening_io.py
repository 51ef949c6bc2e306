"""Files, the compile cache, the C build and output sizes under hostile conditions.

Long model names give short file names. Every test uses its own cache folder.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

from ptmc.cli import main
from ptmc.compiler.emit_c import file_stem, symbol_prefix
from ptmc.runtime.cbackend import compiler_command

from support import STDLIB

FIRST = STDLIB / "modelica_first.ptm"
HAVE_CC = shutil.which(compiler_command()[0]) is not None
needs_cc = pytest.mark.skipif(not HAVE_CC, reason="no C compiler (set CC)")
as_root = os.geteuid() == 0  # permissions do not stop root
needs_permissions = pytest.mark.skipif(as_root, reason="root ignores file permissions")
OLD = "old results\n"


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch) -> Path:
    """A fresh cache folder for each test (subprocesses inherit it)."""
    folder = tmp_path / "cache"
    monkeypatch.setenv("PTMC_CACHE_DIR", str(folder))
    return folder


def cli(capsys, *args) -> subprocess.CompletedProcess:
    """``ptmc ARGS`` in this process (faster than :func:`run_ptmc`): its exit status and
    what it printed."""
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return subprocess.CompletedProcess(args, code, out, err)


# --- 5. long model names -----------------------------------------------------------------


LONG = "m" + "x" * 299
LONG_MODEL = f"""model {LONG} "a 300-character name"
inertia a J = 1 kg*m^2
spring s a -- ground k = 100 N*m/rad
initial a phi = 1 rad
"""


def test_a_300_character_model_name_works_everywhere(write_model, tmp_path, private_cache,
                                                     capsys):
    path = write_model(LONG_MODEL)
    check = cli(capsys, "check", path)
    assert check.returncode == 0 and check.stdout.startswith(f"{LONG}: ok"), check.stderr
    out = {}
    for backend in ("python", "c") if HAVE_CC else ("python",):
        result = cli(capsys, "simulate", path, "--t-end", "0.1", "--dt-out", "0.05",
                     "--backend", backend)
        assert result.returncode == 0, result.stderr
        out[backend] = result.stdout.splitlines()
    assert out["python"][0] == "time,a.phi,a.w,s.tau"
    assert all(len(p.name) < 120 for p in private_cache.iterdir())
    for target in ("python", "c"):
        result = cli(capsys, "emit", path, "--target", target, "-o", tmp_path / "emitted")
        assert result.returncode == 0, result.stderr
    names = sorted(p.name for p in (tmp_path / "emitted").iterdir())
    stem = file_stem(LONG)
    assert stem.startswith(LONG[:64] + "_") and len(stem) == 64 + 1 + 8
    assert names == [f"{stem}.c", f"{stem}.h", f"{stem}.py"]
    header = (tmp_path / "emitted" / f"{stem}.h").read_text()
    assert f"int ptmc_{stem}_simulate(" in header and f"ptmc_{LONG}" not in header
    if HAVE_CC:
        proc = subprocess.run([*compiler_command(), "-std=c99", "-pedantic", "-Wall", "-Wextra",
                               "-Werror", "-O1", "-o", "prog", f"{stem}.c", "-lm"],
                              cwd=tmp_path / "emitted", capture_output=True, text=True)
        assert proc.returncode == 0 and not proc.stderr, proc.stderr


def test_long_names_keep_distinct_deterministic_stems():
    a, b = "a" * 80, "a" * 79 + "b"
    assert file_stem(a) != file_stem(b) and file_stem(a) == file_stem("a" * 80)
    assert file_stem("modelica_first") == "modelica_first"  # short names unchanged
    assert file_stem("x" * 64) == "x" * 64
    assert symbol_prefix(a) == f"ptmc_{file_stem(a)}_"
