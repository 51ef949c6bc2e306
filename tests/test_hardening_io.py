"""Files, the compile cache, the C build and output sizes under hostile conditions.

Result and emitted files are written atomically (a failed or killed write leaves the old
file) and checked before a run; a run whose results would not fit is refused before it
starts; the cache verifies what it finds and survives an unusable folder; long model
names give short file names. Every test uses its own cache folder.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import ptmc
from ptmc.cli import main
from ptmc.core.errors import CompilerError, UsageError
from ptmc.core.naming import file_stem, symbol_prefix
from ptmc.runtime.cbackend import compiler_command, file_digest
from ptmc.simulation import build_c_library

from support import STDLIB, run_ptmc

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


def ptmc_limited(*args: str, cwd: Path, file_size: int) -> subprocess.CompletedProcess:
    """``ptmc ARGS`` with files limited to ``file_size`` bytes (RLIMIT_FSIZE)."""
    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (file_size, file_size))

    script = Path(sys.executable).parent / "ptmc"
    return subprocess.run([str(script), *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=120, preexec_fn=limit)


def cli(capsys, *args) -> subprocess.CompletedProcess:
    """``ptmc ARGS`` in this process (faster than :func:`run_ptmc`): its exit status and
    what it printed."""
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return subprocess.CompletedProcess(args, code, out, err)


def leftovers(folder: Path) -> list[str]:
    """Temporary files left in ``folder``."""
    return sorted(p.name for p in folder.iterdir() if ".tmp" in p.name)


def writing(folder: Path) -> bool:
    """Whether a temporary file in ``folder`` has content (a write is under way)."""
    for name in leftovers(folder):
        with contextlib.suppress(FileNotFoundError):
            if (folder / name).stat().st_size:
                return True
    return False


def one_line_error(result: subprocess.CompletedProcess, code: int, text: str) -> None:
    assert result.returncode == code, result.stderr
    assert result.stderr.strip().splitlines() == [text], result.stderr
    assert "Traceback" not in result.stderr and "internal error" not in result.stderr


# --- 1. atomic writes ------------------------------------------------------------------


def test_a_write_that_fails_keeps_the_previous_results(tmp_path):
    """Beyond the file-size limit: an error naming the file, the old file intact."""
    (tmp_path / "out.csv").write_text(OLD)
    (tmp_path / "out.npz").write_text(OLD)
    for name in ("out.csv", "out.npz"):
        result = ptmc_limited("simulate", FIRST, "--t-end", "1", "--backend", "python",
                              "-o", name, cwd=tmp_path, file_size=60_000)
        one_line_error(result, 1, f"ptmc: error: could not write {name}: File too large")
        assert (tmp_path / name).read_text() == OLD
    assert leftovers(tmp_path) == []


def test_a_killed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    """SIGTERM inside the write: the temporary file is removed, the process dies of the
    signal, the destination keeps its old content."""
    target = tmp_path / "out.csv"
    target.write_text(OLD)
    code = ("import os, signal, sys\n"
            "from ptmc.runtime.files import atomic_open\n"
            "with atomic_open(sys.argv[1]) as fh:\n"
            "    fh.write('new, partial\\n' * 1000)\n"
            "    os.kill(os.getpid(), signal.SIGTERM)\n"
            "    fh.write('never')\n")
    proc = subprocess.run([sys.executable, "-c", code, str(target)], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == -signal.SIGTERM, proc.stderr
    assert "Traceback" not in proc.stderr
    assert target.read_text() == OLD
    assert leftovers(tmp_path) == []


def test_sigterm_while_the_cli_writes_a_large_csv(tmp_path):
    """Killed while writing -o: the old file or the complete new one, never a partial."""
    target = tmp_path / "out.csv"
    target.write_text(OLD)
    script = Path(sys.executable).parent / "ptmc"
    proc = subprocess.Popen([str(script), "simulate", str(FIRST), "--t-end", "1", "--dt-out",
                             "2e-5", "--backend", "python", "-o", "out.csv"], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while (proc.poll() is None and not writing(tmp_path) and time.monotonic() < deadline
           and target.stat().st_size == len(OLD)):
        time.sleep(0.002)
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=60)
    assert "Traceback" not in stderr
    text = target.read_text()
    if text != OLD:  # it had (just) finished: the whole table
        assert proc.returncode in (0, -signal.SIGTERM) and len(text.splitlines()) == 50_002
    else:
        assert proc.returncode == -signal.SIGTERM
    assert leftovers(tmp_path) == []


def test_emit_over_an_existing_folder_keeps_the_old_files_when_a_write_fails(tmp_path,
                                                                             capsys):
    folder = tmp_path / "out"
    folder.mkdir()
    (folder / "modelica_first.c").write_text(OLD)
    result = ptmc_limited("emit", FIRST, "--target", "c", "-o", "out", cwd=tmp_path,
                          file_size=10_000)
    one_line_error(result, 1, "ptmc: error: could not write out/modelica_first.c: "
                              "File too large")
    assert (folder / "modelica_first.c").read_text() == OLD
    assert leftovers(folder) == []
    result = cli(capsys, "emit", FIRST, "--target", "c", "-o", folder)
    assert result.returncode == 0, result.stderr
    assert (folder / "modelica_first.c").read_text() == ptmc.load(str(FIRST)).emit("c")[
        "modelica_first.c"]


def test_emit_into_a_file_is_one_line(tmp_path, capsys):
    (tmp_path / "taken").write_text(OLD)
    result = cli(capsys, "emit", FIRST, "--target", "python", "-o", tmp_path / "taken")
    one_line_error(result, 1, f"ptmc: error: could not write {tmp_path / 'taken'}: "
                              f"{tmp_path / 'taken'} is a file, not a folder")


def test_results_files_are_written_whole_in_blocks(tmp_path, monkeypatch):
    """to_csv(path) streams blocks to a temporary file; the file is the text of
    to_csv(); a new file gets the usual permissions, a replaced one keeps its own."""
    from ptmc.runtime import results as results_module
    monkeypatch.setattr(results_module, "CSV_BLOCK_ROWS", 7)
    r = ptmc.load(str(FIRST)).simulate(0.05, backend="python", dt_out=0.001)
    path = tmp_path / "r.csv"
    assert r.to_csv(path, energies=True) is None
    assert path.read_text() == r.to_csv(energies=True)
    mask = os.umask(0)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask
    path.chmod(0o640)
    r.events_csv(path)
    assert path.read_text() == "time,element,from,to\n"
    assert path.stat().st_mode & 0o777 == 0o640
    assert leftovers(tmp_path) == []


# --- 2. outputs are checked before the run -------------------------------------------------


# Inconsistent initial conditions: the run would fail, so an output error reported
# instead shows that the outputs were checked first.
FAILING = """model failing
inertia a J = 1 kg*m^2
inertia b J = 1 kg*m^2
gear g a -- b ratio = 2
initial a w = 10 rad/s
initial b w = 1 rad/s
free a
"""


@pytest.mark.parametrize("option", ["-o", "--events", "--plot"])
def test_a_missing_folder_is_reported_before_simulating(write_model, tmp_path, option,
                                                        capsys):
    model = write_model(FAILING)
    suffix = ".png" if option == "--plot" else ".csv"
    path = tmp_path / "missing" / f"out{suffix}"
    result = cli(capsys, "simulate", model, "--t-end", "1", option, path, "--backend",
                 "python")
    one_line_error(result, 1, f"ptmc: error: could not write {path}: the folder "
                              f"{path.parent} does not exist")
    plain = cli(capsys, "simulate", model, "--t-end", "1", "--backend", "python")
    assert plain.returncode == 1 and "simulation failed" in plain.stderr


def test_unwritable_places_are_one_line_errors(write_model, tmp_path, capsys):
    model = write_model(FAILING)
    (tmp_path / "folder.csv").mkdir()
    for path, why in (("/proc/ptmc-test.csv", "No such file or directory"),
                      (tmp_path / "folder.csv", "Is a directory")):
        result = cli(capsys, "simulate", model, "--t-end", "1", "-o", path)
        one_line_error(result, 1, f"ptmc: error: could not write {path}: {why}")
    result = cli(capsys, "simulate", model, "--t-end", "1", "-o", "out.txt")
    one_line_error(result, 2, "ptmc: error: -o out.txt: the results file ends in .csv or .npz "
                   f"(or is '-' for standard output, or {os.devnull})")
    result = cli(capsys, "simulate", model, "--t-end", "1", "-o", tmp_path / "a.csv",
                 "--events", tmp_path / "a.csv")
    one_line_error(result, 2, f"ptmc: error: -o and --events name the same file "
                              f"{tmp_path / 'a.csv'}")


@needs_permissions
def test_read_only_files_and_folders_are_reported_before_simulating(write_model, tmp_path,
                                                                    capsys):
    model = write_model(FAILING)
    locked = tmp_path / "locked.csv"
    locked.write_text(OLD)
    locked.chmod(0o444)
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        for path in (locked, folder / "out.csv"):
            result = cli(capsys, "simulate", model, "--t-end", "1", "--events", path)
            one_line_error(result, 1, f"ptmc: error: could not write {path}: "
                                      "Permission denied")
        assert locked.read_text() == OLD
    finally:
        folder.chmod(0o755)


# --- 3. output size ----------------------------------------------------------------------


def test_an_output_too_large_is_a_usage_error_before_the_run(capsys):
    start = time.monotonic()
    result = cli(capsys, "simulate", FIRST, "--t-end", "1e6", "--dt-out", "1e-6")
    one_line_error(result, 2, "ptmc: error: the output would have 1e+12 rows × 17 columns "
                              "(124 TiB, more than the limit of 2 GiB); use a larger output "
                              "interval --dt-out or a shorter --t-end")
    result = cli(capsys, "simulate", FIRST, "--t-end", "1e300", "--dt-out", "1e-300")
    assert result.returncode == 2 and "more than 1e+300 rows" in result.stderr
    result = cli(capsys, "simulate", FIRST, "--t-end", "inf")
    one_line_error(result, 2, "ptmc: error: --t-end must be a positive, finite time [s], "
                              "not inf")
    assert time.monotonic() - start < 30  # no C build, no allocation


@pytest.mark.parametrize("backend", ["python", "c"])
def test_the_api_refuses_an_output_too_large(backend):
    if backend == "c" and not HAVE_CC:
        pytest.skip("no C compiler")
    model = ptmc.load(str(FIRST))
    with pytest.raises(UsageError, match=r"1e\+08 rows × 17 columns × 3 runs \(38 GiB,"):
        model.simulate(100.0, backend=backend, dt_out=1e-6, params={"J1": [0.1, 0.2, 0.3]})
    assert model.simulate(0.01, backend=backend).time[-1] == 0.01


@pytest.mark.parametrize("backend", ["python", "c"])
def test_a_model_without_nodes_has_nothing_to_simulate(write_model, backend, capsys):
    path = write_model("model only_params\nparam a = 1\n")
    result = cli(capsys, "simulate", path, "--t-end", "1", "--backend", backend)
    # (after the model's warnings: an empty model, an unused parameter)
    assert result.returncode == 2
    assert result.stderr.splitlines()[-1] == "ptmc: error: the model has no nodes to simulate"
    assert cli(capsys, "check", path).returncode == 0
    with pytest.raises(UsageError, match="no nodes"):
        ptmc.load(str(path)).simulate(1.0, backend=backend)


# --- 4. the compile cache ----------------------------------------------------------------


@needs_cc
def test_a_truncated_cached_library_is_rebuilt(private_cache):
    """A damaged entry (truncated, or garbage with a matching digest) is built again; the
    library's SHA-256 sits beside it. (Libraries are damaged only where no process has
    loaded them: dlopen would hand out the loaded copy.)"""
    args = ("simulate", FIRST, "--t-end", "0.05", "--dt-out", "0.01")
    first = run_ptmc(*args)
    assert first.returncode == 0, first.stderr
    (library,) = private_cache.glob("*.so")
    digest = Path(f"{library}.sha256").read_text().strip()
    assert digest == hashlib.sha256(library.read_bytes()).hexdigest()
    library.write_bytes(library.read_bytes()[:4096])
    again = run_ptmc(*args)
    assert again.returncode == 0 and again.stdout == first.stdout, again.stderr
    assert file_digest(library) == digest
    library.write_bytes(b"\x7fELF garbage")
    Path(f"{library}.sha256").write_text(hashlib.sha256(b"\x7fELF garbage").hexdigest())
    rebuilt = build_c_library(ptmc.load(str(FIRST)).equations)
    assert rebuilt.path == library and file_digest(library) == digest


@needs_cc
def test_a_library_without_its_digest_is_rebuilt(private_cache):
    model = ptmc.load(str(FIRST))
    library = build_c_library(model.equations).path
    Path(f"{library}.sha256").unlink()
    stamp = library.stat().st_mtime_ns
    assert build_c_library(model.equations).path == library
    assert Path(f"{library}.sha256").exists() and library.stat().st_mtime_ns != stamp


def test_a_compiler_that_writes_nothing_is_a_compiler_error(monkeypatch, private_cache,
                                                            capsys):
    monkeypatch.setenv("CC", "true")
    model = ptmc.load(str(FIRST))
    with pytest.raises(CompilerError, match="reported success but wrote no library"):
        build_c_library(model.equations)
    assert list(private_cache.glob("*.so*")) == []
    result = cli(capsys, "simulate", FIRST, "--t-end", "0.01")
    assert result.returncode == 2 and "reported success but wrote no library" in result.stderr
    if HAVE_CC:  # the real compiler afterwards is not affected
        monkeypatch.delenv("CC")
        assert cli(capsys, "simulate", FIRST, "--t-end", "0.01").returncode == 0


def test_a_compiler_that_writes_junk_is_a_compiler_error(monkeypatch, tmp_path,
                                                         private_cache):
    fake = tmp_path / "fake-cc"
    fake.write_text('#!/bin/sh\nwhile [ $# -gt 0 ]; do\n  [ "$1" = -o ] && echo junk > "$2"\n'
                    "  shift\ndone\nexit 0\n")
    fake.chmod(0o755)
    monkeypatch.setenv("CC", str(fake))
    with pytest.raises(CompilerError, match="not a loadable library"):
        build_c_library(ptmc.load(str(FIRST)).equations)
    assert list(private_cache.glob("*.so*")) == []


@pytest.mark.parametrize("where,backend", [("proc", "c"), ("under a file", "python")])
def test_an_unusable_cache_folder_falls_back_to_a_temporary_one(monkeypatch, tmp_path, capsys,
                                                                where, backend):
    if backend == "c" and not HAVE_CC:
        pytest.skip("no C compiler")
    (tmp_path / "a-file").write_text("")
    folder = {"proc": Path("/proc/ptmc-test-cache"),
              "under a file": tmp_path / "a-file" / "cache"}[where]
    monkeypatch.setenv("PTMC_CACHE_DIR", str(folder))
    model = tmp_path / "fallback.ptm"  # a model of its own: nothing of it loaded yet
    model.write_text(f'model fallback_{backend}\ninclude "stdlib:modelica_first.ptm"\n')
    result = cli(capsys, "simulate", model, "--t-end", "0.01", "--backend", backend)
    assert result.returncode == 0, result.stderr
    (note,) = result.stderr.splitlines()
    assert note.startswith(f"ptmc: note: cannot use the cache folder {folder} (")
    assert "using" in note and "for this run" in note
    again = cli(capsys, "simulate", model, "--t-end", "0.01", "--backend", backend,
                "-p", "J1=0.2")  # another module, the same fallback folder
    assert again.returncode == 0 and again.stderr == ""  # one note per process


@pytest.mark.parametrize("backend", ["python", "c"])
def test_a_cache_folder_that_fills_up_falls_back(monkeypatch, private_cache, capsys, backend,
                                                 write_model):
    """Writing into the cache fails (disk full) after the folder looked usable."""
    if backend == "c" and not HAVE_CC:
        pytest.skip("no C compiler")
    from ptmc.runtime import cache, cbackend
    write, build = cache.write_atomic, cbackend.compile_library

    def refuse(path: Path) -> None:
        if Path(path).parent == private_cache:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    def write_atomic(path, data):
        refuse(path)
        write(path, data)

    def compile_library(files, command, target, *more, **options):
        refuse(target)
        build(files, command, target, *more, **options)

    monkeypatch.setattr(cache, "write_atomic", write_atomic)
    monkeypatch.setattr(cbackend, "compile_library", compile_library)
    model = write_model(f'model full_{backend}\ninclude "stdlib:modelica_first.ptm"\n')
    result = cli(capsys, "simulate", model, "--t-end", "0.01", "--backend", backend)
    assert result.returncode == 0, result.stderr
    (note,) = result.stderr.splitlines()
    assert note.startswith(f"ptmc: note: cannot use the cache folder {private_cache} (No "
                           "space left on device); using ")


@needs_permissions
def test_a_read_only_cache_folder_falls_back(monkeypatch, tmp_path):
    folder = tmp_path / "ro-cache"
    folder.mkdir()
    folder.chmod(0o555)
    monkeypatch.setenv("PTMC_CACHE_DIR", str(folder))
    try:
        result = run_ptmc("simulate", FIRST, "--t-end", "0.01", "--backend", "python")
        assert result.returncode == 0 and "Permission denied" in result.stderr
    finally:
        folder.chmod(0o755)


def test_a_damaged_bytecode_file_in_the_cache_does_not_matter(monkeypatch, private_cache):
    """Generated modules are compiled from the verified text, not from __pycache__."""
    monkeypatch.delenv("PYTHONDONTWRITEBYTECODE", raising=False)
    args = ("simulate", FIRST, "--t-end", "0.01", "--backend", "python")
    first = run_ptmc(*args)
    assert first.returncode == 0, first.stderr
    for pyc in (private_cache / "__pycache__").glob("*.pyc"):  # none, when compiled here
        pyc.write_bytes(pyc.read_bytes()[:40])  # its header still matches the source
    again = run_ptmc(*args)
    assert again.returncode == 0 and again.stdout == first.stdout, again.stderr
    (module,) = private_cache.glob("*.py")
    module.write_text(module.read_text()[:100])  # a truncated module is written again
    third = run_ptmc(*args)
    assert third.returncode == 0 and third.stdout == first.stdout, third.stderr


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
    assert names == sorted([f"{stem}.c", f"{stem}.h", f"{stem}.py", "ptmc_engine.c",
                            "ptmc_engine.h"])
    header = (tmp_path / "emitted" / f"{stem}.h").read_text()
    assert f"int ptmc_{stem}_simulate(" in header and f"ptmc_{LONG}" not in header
    if HAVE_CC:
        proc = subprocess.run([*compiler_command(), "-std=c99", "-pedantic", "-Wall", "-Wextra",
                               "-Werror", "-O1", "-o", "prog", f"{stem}.c", "ptmc_engine.c",
                               "-lm"],
                              cwd=tmp_path / "emitted", capture_output=True, text=True)
        assert proc.returncode == 0 and not proc.stderr, proc.stderr


def test_long_names_keep_distinct_deterministic_stems():
    a, b = "a" * 80, "a" * 79 + "b"
    assert file_stem(a) != file_stem(b) and file_stem(a) == file_stem("a" * 80)
    assert file_stem("modelica_first") == "modelica_first"  # short names unchanged
    assert file_stem("x" * 64) == "x" * 64
    assert symbol_prefix(a) == f"ptmc_{file_stem(a)}_"
