"""The ``c`` backend: the generated C99 compiled by the system compiler, called via ctypes.

:meth:`CLibrary.build` emits the model's ``.c``/``.h`` (:func:`~ptmc.compiler.emit_c.emit_c`),
compiles them with ``$CC`` (default ``cc``) into a shared library in the cache of
:mod:`ptmc.runtime.cache`, keyed by a hash of the C text, the compiler command and flags and
the compiler's ``--version`` (compiled under a temporary name and renamed into place, so
concurrent builds are safe; the SHA-256 of the library is recorded beside it and checked
before every load, so a truncated or damaged entry is rebuilt, never loaded), and loads it.
:meth:`CLibrary.simulate` runs one C simulation per parameter set (the C runtime mirrors
the Python one for a single set, events and all) and returns the same
:class:`~ptmc.runtime.results.Results` as the ``python`` backend, laid out by the same code
(``runtime/simulate.py``), with the same errors and event log.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import hashlib
import os
import platform
import shlex
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np

from ..core.errors import (
    CompilerError,
    ConstraintError,
    IntegrationError,
    Interrupted,
    SimulationError,
    ZenoError,
    option,
)
from ..core.naming import content_hash, symbol_prefix
from .cache import cache_dir, fallback_dir
from .cengine import HEADER, engine_files
from .columns import energy_keys
from .exponential import fused_bands
from .files import atomic_path, write_atomic
from .integrate import Options, Trajectory
from .monitor import CMonitor, call_interruptible, current
from .results import Results
from .simulate import (
    _assemble,
    check_output,
    check_rows,
    is_hybrid,
    output_grid,
    simulate_exponential,
)
from .system import mode_name

# -ffp-contract=off: no fused multiply-adds, so the C arithmetic rounds as numpy's does
# (-O3 does not reassociate floating-point sums either, so the results are the same bytes).
CFLAGS = ("-O3", "-std=c99", "-ffp-contract=off", "-fPIC")
# Built for the CPU it runs on, where the compiler can: the cache keys then include the CPU
# (cpu_identity), so a cache folder shared by several machines never hands a library built
# for one CPU to another. PTMC_CFLAGS="-march=x86-64" (or PTMC_NATIVE=0) builds portably.
NATIVE_FLAGS = ("-march=native",)
LIBRARY_FLAGS = ("-shared", "-DPTMC_NO_MAIN")  # a model's library (with the engine object)
OBJECT_FLAGS = ("-c",)                        # the engine, compiled once
LIBS = ("-lm",)
OBJECT_SUFFIX = ".o"
COMPILE_TIMEOUT = 600  # s
LIBRARY_SUFFIX = ".so"
DIGEST_SUFFIX = ".sha256"  # beside each cached library: the SHA-256 of its bytes

# Status codes of runtime/c/ptmc_engine.h.
(OK, ARGUMENT, MEMORY, DEGENERATE, SINGULAR_MASS, INCONSISTENT, STEP_UNDERFLOW, TOO_MANY, ZENO,
 DIVERGED, NOT_FINITE, EQUATIONS, TIE_UP, INTERRUPTED) = range(14)
_REASONS = {DIVERGED: "diverged", NOT_FINITE: "not finite", EQUATIONS: "equations not finite",
            STEP_UNDERFLOW: "step underflow", TOO_MANY: "too many steps"}
METHODS = {"dopri5": 0, "rk4": 1, "dop853": 2}
MESSAGE_SIZE = 512


class _Event(ctypes.Structure):
    _fields_ = [("time", ctypes.c_double), ("element", ctypes.c_int), ("from_", ctypes.c_int),
                ("to", ctypes.c_int)]


class _Result(ctypes.Structure):
    _fields_ = [("status", ctypes.c_int), ("message", ctypes.c_char * MESSAGE_SIZE),
                ("rows", ctypes.c_long), ("columns", ctypes.c_int),
                ("data", ctypes.POINTER(ctypes.c_double)), ("steps", ctypes.c_long),
                ("rejected", ctypes.c_long), ("evaluations", ctypes.c_long),
                ("kinds", ctypes.POINTER(ctypes.c_int)), ("n_events", ctypes.c_long),
                ("events", ctypes.POINTER(_Event)), ("grid_rows", ctypes.c_long),
                ("grid_data", ctypes.POINTER(ctypes.c_double)),
                ("fail_time", ctypes.c_double), ("fail_component", ctypes.c_int),
                ("fail_element", ctypes.c_int), ("fail_schedule", ctypes.c_int)]


_Names = ctypes.POINTER(ctypes.c_char_p)


class _Info(ctypes.Structure):
    _fields_ = [("model", ctypes.c_char_p), ("description", ctypes.c_char_p),
                ("generator", ctypes.c_char_p), ("n_coordinates", ctypes.c_int),
                ("n_parameters", ctypes.c_int), ("n_outputs", ctypes.c_int),
                ("n_rows", ctypes.c_int), ("n_states", ctypes.c_int),
                ("n_columns", ctypes.c_int), ("coordinates", _Names), ("parameters", _Names),
                ("parameter_units", _Names), ("defaults", ctypes.POINTER(ctypes.c_double)),
                ("outputs", _Names), ("output_units", _Names), ("states", _Names),
                ("n_hybrids", ctypes.c_int), ("hybrids", _Names), ("events", ctypes.c_int),
                ("n_element_states", ctypes.c_int), ("element_states", _Names),
                ("element_state_units", _Names)]


def compiler_flags(native: bool = True) -> tuple[str, ...]:
    """CFLAGS, then NATIVE_FLAGS (``-march=native``, when ``native``, the compiler accepts
    it and ``$PTMC_NATIVE`` is not 0), then ``$PTMC_CFLAGS`` (split like a shell would; a
    later ``-march`` wins): the flags are part of the cache keys of the engine and of every
    model library, and with native flags so is the CPU (:func:`cpu_identity`). An FMU,
    which runs elsewhere, is built with ``native=False``."""
    extra = tuple(shlex.split(os.environ.get("PTMC_CFLAGS", "")))
    if native and os.environ.get("PTMC_NATIVE", "1").strip() != "0" and \
            native_supported(tuple(compiler_command())):
        return CFLAGS + NATIVE_FLAGS + extra
    return CFLAGS + extra


@functools.lru_cache(maxsize=8)
def native_supported(command: tuple[str, ...]) -> bool:
    """Whether the compiler accepts NATIVE_FLAGS (a compiler that cannot be run: no)."""
    try:
        proc = subprocess.run([*command, *NATIVE_FLAGS, "-x", "c", "-E", "-o", os.devnull,
                               os.devnull], capture_output=True, timeout=60)
    except (OSError, subprocess.SubprocessError):
        return False
    return proc.returncode == 0


@functools.lru_cache(maxsize=1)
def cpu_identity() -> str:
    """What a library built with ``-march=native`` depends on: the machine type, the CPU
    model and its feature flags (``/proc/cpuinfo`` on Linux; ``platform.processor()``
    elsewhere), as one short hash that is part of every cache key."""
    described = [platform.machine(), platform.processor()]
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            for line in fh:
                key = line.split(":", 1)[0].strip().lower()
                if key in ("model name", "flags", "features", "cpu part", "cpu implementer",
                           "isa", "cpu model", "vendor_id", "cpu family", "model"):
                    described.append(line.strip())
                elif not line.strip() and len(described) > 2:
                    break  # the first processor describes them all
    except OSError:
        pass
    return hashlib.sha256("\n".join(described).encode()).hexdigest()[:16]


def _machine_key(flags: tuple[str, ...]) -> str:
    """The part of a cache key that names the CPU: the identity where some flag builds
    for the machine (``-march=native``, ``-mcpu=native``, ``-mtune=native``), else ''."""
    return cpu_identity() if any(f.endswith("=native") for f in flags) else ""


def compiler_command() -> list[str]:
    """The C compiler command: ``$CC`` (split like a shell would) or ``cc``."""
    return shlex.split(os.environ.get("CC", "").strip() or "cc")


def _missing_compiler(command: list[str], why: str) -> CompilerError:
    source = "$CC" if os.environ.get("CC", "").strip() else "the default compiler 'cc'"
    return CompilerError(
        f"the C backend needs a C compiler, but {source} ('{' '.join(command)}') {why}. "
        "Install one (e.g. gcc or clang), set CC to a working C compiler, or use the "
        f"Python backend ({option('python backend')})")


@functools.lru_cache(maxsize=8)
def compiler_version(command: tuple[str, ...]) -> str:
    """The compiler's ``--version`` text (part of the cache key)."""
    try:
        proc = subprocess.run([*command, "--version"], capture_output=True, text=True,
                              timeout=60)
    except (OSError, subprocess.SubprocessError) as err:
        why = getattr(err, "strerror", None) or str(err)
        raise _missing_compiler(list(command), f"cannot be run ({why})") from None
    if proc.returncode != 0:
        raise _missing_compiler(list(command), f"fails on --version ({proc.stderr.strip()})")
    return proc.stdout


def compile_library(files: dict[str, str], command: list[str], target: Path,
                    objects: tuple[Path, ...] = (), flags: tuple[str, ...] = LIBRARY_FLAGS,
                    libs: tuple[str, ...] = LIBS) -> None:
    """Compile the generated ``.c`` (with the headers in ``files``), linked with
    ``objects`` (the engine), into ``target`` (a shared library; an object file with
    ``flags=OBJECT_FLAGS``), through a temporary file renamed into place, then record its
    SHA-256 beside it (:func:`digest_path`). A compiler that exits 0 without writing its
    output is a :class:`CompilerError`."""
    source = next(name for name in files if name.endswith(".c"))
    target.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(target) as tmp:
        with tempfile.TemporaryDirectory(prefix="ptmc-c-") as folder:
            for name, text in files.items():
                Path(folder, name).write_text(text, encoding="utf-8")
            argv = [*command, *compiler_flags(), *flags, "-o", str(tmp), source,
                    *map(str, objects), *libs]
            try:
                proc = subprocess.run(argv, cwd=folder, capture_output=True, text=True,
                                      timeout=COMPILE_TIMEOUT)
            except (OSError, subprocess.SubprocessError) as err:
                raise _missing_compiler(command, f"cannot be run ({err})") from None
        if proc.returncode != 0:
            tail = "\n".join((proc.stderr or proc.stdout).strip().splitlines()[-20:])
            raise CompilerError(
                f"the C compiler failed on the generated code ({' '.join(argv)}):\n{tail}\n"
                f"Check CC, or use the Python backend ({option('python backend')})")
        if not tmp.is_file() or tmp.stat().st_size == 0:
            raise _no_library(argv, "wrote no library (its output file is empty)")
        digest = file_digest(tmp)
    write_atomic(digest_path(target), digest + "\n")


def _no_library(argv: list[str], why: str) -> CompilerError:
    return CompilerError(
        f"the C compiler reported success but {why} ({' '.join(argv)}). Check CC, or use "
        f"the Python backend ({option('python backend')})")


def digest_path(library: Path) -> Path:
    """The file that records the SHA-256 of a cached library: ``<library>.sha256``."""
    return library.with_name(library.name + DIGEST_SUFFIX)


def file_digest(path: Path) -> str:
    """The SHA-256 of a file's bytes, in hex."""
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def verified(library: Path) -> bool:
    """Whether ``library`` is a complete cache entry: its bytes have the SHA-256 recorded
    when it was built (a library without a record, truncated or changed is not)."""
    try:
        recorded = digest_path(library).read_text(encoding="ascii").strip()
        return recorded == file_digest(library)
    except (OSError, UnicodeDecodeError):
        return False


def _discard(library: Path) -> None:
    """Remove a cache entry (the library and its digest) that cannot be used."""
    for path in (library, digest_path(library)):
        with contextlib.suppress(OSError):
            path.unlink()


def engine_object(command: list[str], version: str) -> Path:
    """The engine compiled (once per engine text, compiler, version and flags) into an
    object file in the cache, verified like every cache entry."""
    files = engine_files()
    key = content_hash(*(files[name] for name in sorted(files)), "\0".join(command),
                       " ".join(compiler_flags() + OBJECT_FLAGS), version,
                       _machine_key(compiler_flags()))
    target = cache_dir() / f"ptmc_engine_{key}{OBJECT_SUFFIX}"
    if verified(target):
        return target
    _discard(target)
    try:
        compile_library(files, command, target, flags=OBJECT_FLAGS, libs=())
    except OSError as err:  # the cache folder takes no more files (full, quota)
        target = fallback_dir(target.parent, err) / target.name
        compile_library(files, command, target, flags=OBJECT_FLAGS, libs=())
    return target


class CLibrary:
    """A compiled model: its shared library and the ABI functions of its ``.h``."""

    def __init__(self, path: Path, model: str):
        self.path = path
        self.prefix = symbol_prefix(model)
        self.lib = ctypes.CDLL(str(path))
        double_p, int_p = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int)
        self._free_result = self._function("free_result", None, [ctypes.POINTER(_Result)])
        self._definition = self._function("definition", ctypes.c_void_p, [])
        # the engine's own entry point (linked into the library): a run that polls a monitor
        # (or none) and computes the row parts asked for
        self._monitored = self.lib.ptmc_simulate_monitored
        self._monitored.restype = ctypes.c_int
        self._monitored.argtypes = [
            ctypes.c_void_p, double_p, ctypes.c_double, ctypes.c_double, ctypes.c_int,
            ctypes.c_double, ctypes.c_double, ctypes.c_double, ctypes.c_int, ctypes.c_long,
            ctypes.c_int, ctypes.POINTER(CMonitor), ctypes.POINTER(ctypes.POINTER(_Result))]
        self._linear = self.lib.ptmc_linear_run
        self._linear.restype = ctypes.c_int
        self._linear.argtypes = ([ctypes.c_void_p] + [ctypes.c_int] * 3 + [ctypes.c_long]
                                 + [ctypes.c_void_p] * 13 + [ctypes.c_int]
                                 + [ctypes.c_void_p] * 3)
        self._check = self._function("check", ctypes.c_int, [
            double_p, ctypes.c_int, ctypes.c_int, ctypes.c_char_p, ctypes.c_size_t])
        self._info = self._function("info", ctypes.POINTER(_Info), [])
        self._derive = self._function("derive", None, [double_p, int_p])
        self._system_new = self._function("system_new", ctypes.c_void_p, [
            double_p, ctypes.c_int, int_p, ctypes.c_char_p, ctypes.c_size_t])
        self._system_free = self._function("system_free", None, [ctypes.c_void_p])
        self._rhs = self._function("rhs", None, [ctypes.c_void_p, ctypes.c_double, double_p,
                                                 double_p])
        self._set_modes = self._function("set_modes", ctypes.c_int, [
            ctypes.c_void_p, double_p, ctypes.c_char_p, ctypes.c_size_t])
        self.info = self._info().contents

    def _function(self, name: str, restype, argtypes):
        fn = getattr(self.lib, self.prefix + name)
        fn.restype, fn.argtypes = restype, argtypes
        return fn

    @classmethod
    def build(cls, files: dict[str, str], model: str, generator: str) -> CLibrary:
        """Compile (unless a verified library is cached) and load a model's generated C
        ``files`` ({name: text}; ``generator``: the version of the generator that wrote
        them, part of the cache key). A cached library that does not match its recorded
        SHA-256, or does not load, is built again; a freshly built one that does not load
        is a :class:`CompilerError`."""
        command = compiler_command()
        version = compiler_version(tuple(command))
        engine = engine_object(command, version)
        key = content_hash(*(files[name] for name in sorted(files)), "\0".join(command),
                           " ".join(compiler_flags() + LIBRARY_FLAGS + LIBS), version,
                           generator, engine.stem, _machine_key(compiler_flags()))
        stem = Path(next(name for name in files if name.endswith(".c"))).stem
        target = cache_dir() / f"{stem}_{key}{LIBRARY_SUFFIX}"
        if verified(target):
            try:
                return cls(target, model)
            except (OSError, AttributeError):  # complete but unusable: build it again
                _discard(target)
        files = {**files, HEADER: engine_files()[HEADER]}
        try:
            compile_library(files, command, target, (engine,))
        except OSError as err:  # the cache folder takes no more files (full, quota)
            target = fallback_dir(target.parent, err) / target.name
            compile_library(files, command, target, (engine,))
        try:
            return cls(target, model)
        except (OSError, AttributeError) as err:
            _discard(target)
            raise _no_library([*command, *compiler_flags()],
                              f"its output is not a loadable library with the model's "
                              f"functions: {err}") from None

    # --- running --------------------------------------------------------------------

    def simulate(self, module: ModuleType, p: np.ndarray, t_end: float, *,
                 dt_out: float | None, options: Options, state: str | None = None,
                 batch: bool = False) -> Results:
        """Simulate every row of ``p`` (SI parameters, derived ones already computed) from
        t = 0 to ``t_end`` [s]; the same checks, errors and Results as the Python backend.
        Hybrid models run member by member, each raising its errors in turn, as in
        Python; a single run has the event rows and ``events``, a batch only the grid
        rows and the event logs in ``metadata["events"]``."""
        if not t_end > 0:
            raise SimulationError("t_end must be positive")
        p = np.atleast_2d(np.asarray(p, dtype=float))
        self._check_layout(module, p)
        names = [name for name, _ in module.STATES]
        state = state or names[0]
        if state not in names:
            raise SimulationError(f"no state '{state}' (states: {', '.join(names)})")
        index = names.index(state)
        hybrid = is_hybrid(module)
        check_output(module, t_end, dt_out, len(p))
        if not hybrid and options.method != "exponential":  # (which checks them in Python)
            self._check_members(p, index)
        grid = output_grid(t_end, dt_out)
        if options.method == "rk4" and not options.dt:
            raise SimulationError(f"the rk4 method needs a step: {option('dt')}")
        if options.method == "exponential":
            return simulate_exponential(module, p, t_end, grid, options, state, batch, "c",
                                        self.exponential_rows(index))
        if options.method not in METHODS:
            raise ValueError(f"unknown method '{options.method}' (dopri5, dop853 or rk4)")
        if options.method == "rk4" and not options.dt > 0:
            raise ValueError("rk4 needs a positive step dt")
        monitor = current()
        runs = []
        try:
            for b, row in enumerate(p):
                if monitor is not None:
                    monitor.start_member(b)
                runs.append(self._run(row, t_end, dt_out or 0.0, options, index, monitor))
        except SimulationError as err:
            if not batch and hasattr(err, "run"):  # keep the rows computed before it
                stats = Trajectory(grid, None, *(np.array([getattr(err.run, key)])
                                                 for key in ("steps", "rejected",
                                                             "evaluations")))
                err.results = _assemble(module, p, grid, [_rows(module, err.run.data)], stats,
                                        "c", False, options)
                if hybrid:
                    err.results.events = _event_log(module, err.run.events)
            raise
        if any(not np.array_equal(run.grid[:, 0], grid) for run in runs):
            raise RuntimeError("the C runtime's output grid differs from the Python one")
        stats = Trajectory(grid, None, *(np.array([getattr(run, key) for run in runs])
                                         for key in ("steps", "rejected", "evaluations")))
        rows = [_rows(module, run.grid if batch else run.data) for run in runs]
        result = _assemble(module, p, grid, rows, stats, "c", batch, options)
        if hybrid:
            logs = [_event_log(module, run.events) for run in runs]
            if batch:
                result.metadata["events"] = logs
            else:
                result.events = logs[0]
        return result

    def exponential_rows(self, index: int):
        """The exponential method's step loop and rows in C (``ptmc_linear_run``) for
        :func:`~ptmc.runtime.simulate.simulate_exponential`, in gear state ``index``."""
        def member_rows(system, b, lin, plan, matrices, x0, grid, columns):
            fused, lo, hi, order = fused_bands(matrices)
            quadratic = np.ascontiguousarray(lin.quadratic.T) if np.any(lin.quadratic) else None
            data = np.empty((len(grid), self.info.n_columns))
            work = columns.work  # the sources' work, for energy.input or .dissipated
            arrays = (plan.kind, plan.record, fused, lo, hi, order, quadratic, plan.forcing,
                      plan.power if work else None, plan.weights, plan.constant,
                      np.ascontiguousarray(grid), np.ascontiguousarray(x0, dtype=float))
            pointers = [None if a is None else a.ctypes.data for a in arrays]
            monitor, reached = current(), ctypes.c_long(0)
            watch = ctypes.byref(monitor.c) if monitor is not None else None
            with CSystem(self, system.p[b], index) as c:
                status = call_interruptible(lambda: self._linear(
                    c.handle, plan.forcing.shape[1], plan.power.shape[1],
                    len(lin.power_states), len(plan.kind), *pointers, columns.parts, watch,
                    ctypes.byref(reached), data.ctypes.data), monitor)
            if status == INTERRUPTED:
                at = float(grid[reached.value - 1])
                err = Interrupted(f"interrupted at t = {at:.9g} s of {grid[-1]:g} s", time=at)
                err.rows = _rows(system.module, data[:reached.value])
                raise err
            if status == DIVERGED:  # the rows up to the first one past the bound (raises)
                check_rows(system.module, grid, data[:reached.value, 1:],
                           b if len(system.p) > 1 else None)
            if status == MEMORY:
                raise MemoryError("the C runtime could not allocate the exponential steps")
            if status != OK:
                raise RuntimeError(f"ptmc_linear_run returned status {status}")
            return _rows(system.module, data)
        return member_rows

    def _run(self, row: np.ndarray, t_end: float, dt_out: float, options: Options,
             state: int, monitor=None) -> _Run:
        """One C run; with a monitor (:mod:`ptmc.runtime.monitor`) in a worker thread that
        Ctrl-C can stop (PTMC_INTERRUPTED: the rows so far, as for a failure)."""
        row = np.ascontiguousarray(row, dtype=float)
        result = ctypes.POINTER(_Result)()
        args = (_pointer(row), t_end, dt_out, METHODS[options.method], options.rtol,
                options.atol, float(options.dt or 0.0), state, int(options.max_steps),
                options.columns.parts)
        if monitor is None:
            status = self._monitored(self._definition(), *args, None, ctypes.byref(result))
        else:
            status = call_interruptible(
                lambda: self._monitored(self._definition(), *args, ctypes.byref(monitor.c),
                                        ctypes.byref(result)), monitor)
        if not result:
            raise MemoryError("the C runtime could not allocate its result")
        owner = _Owner(self._free_result, result)  # the rows are views of the C arrays
        r = result.contents
        data = _view(r.data, r.rows, self.info.n_columns, owner)
        grid = _view(r.grid_data, r.grid_rows, self.info.n_columns, owner)
        events = [(r.events[k].time, r.events[k].element, r.events[k].from_,
                   r.events[k].to) for k in range(r.n_events)]
        run = _Run(data, grid, events, r.steps, r.rejected, r.evaluations)
        if status != OK:
            err = _error(status, r.message.decode("utf-8", "replace"), r, self.info)
            err.run = run  # the rows computed before the failure
            raise err
        return run

    def _check_members(self, p: np.ndarray, state: int) -> None:
        """Set-up errors of every member before any integration, reported in the Python
        backend's order: degenerate constraints, then singular masses, then initial
        angles, then initial speeds (first member of the first kind found)."""
        buffer = ctypes.create_string_buffer(1 << 12)  # (messages are shorter)
        failures = []
        for b, row in enumerate(p):
            row = np.ascontiguousarray(row, dtype=float)
            status = self._check(_pointer(row), state, b, buffer, len(buffer))
            if status != OK:
                message = buffer.value.decode("utf-8", "replace")
                rank = {DEGENERATE: 0, SINGULAR_MASS: 1}.get(status, 4)
                if status == INCONSISTENT:
                    rank = 3 if message.startswith("the initial speed") else 2
                failures.append((rank, b, status, message))
        if failures:
            _, _, status, message = min(failures)
            raise _error(status, message)

    def _check_layout(self, module: ModuleType, p: np.ndarray) -> None:
        info = self.info
        if (info.n_coordinates, info.n_parameters, info.n_outputs, info.n_states,
                info.n_hybrids, bool(info.events), info.n_element_states) != (
                module.N, len(module.PARAMETERS), len(module.OUTPUTS), len(module.STATES),
                module.N_HYBRID, is_hybrid(module), module.N_STATES):
            raise RuntimeError(f"the C library {self.path} does not match the model's module")
        if p.shape[1] != info.n_parameters:
            raise ValueError(f"expected {info.n_parameters} parameters per row, got "
                             f"{p.shape[1]}")

    # --- direct access (tests, own integrators) ----------------------------------------

    def derive(self, p: np.ndarray, fixed: np.ndarray | None = None) -> np.ndarray:
        """The C ``derive``: parameters defined from others, unless fixed, for one row."""
        p = np.array(p, dtype=float)
        flags = None
        if fixed is not None:
            flags = np.ascontiguousarray(fixed, dtype=np.intc)
            flags = flags.ctypes.data_as(ctypes.POINTER(ctypes.c_int))
        self._derive(_pointer(p), flags)
        return p

    def rhs(self, p: np.ndarray, state: int, t: float, y: np.ndarray,
            modes: np.ndarray | None = None) -> np.ndarray:
        """dy/dt of the C runtime for one parameter row at (t, y), y = [q, ω, W_in, E_diss,
        E_k…], in the state's modes or in ``modes`` (one code per hybrid element)."""
        with self.system(p, state) as system:
            if modes is not None:
                system.set_modes(modes)
            return system.rhs(t, y)

    def system(self, p: np.ndarray, state: int) -> CSystem:
        """A configured C system for one parameter row in a gear state (a context manager
        that frees it)."""
        return CSystem(self, p, state)


class CSystem:
    """One ``ptmc_<model>_system``: the C equations at one parameter set, in the modes last
    set (it caches the reduced configurations it meets)."""

    def __init__(self, library: CLibrary, p: np.ndarray, state: int):
        self.library = library
        p = np.ascontiguousarray(p, dtype=float)
        status = ctypes.c_int()
        message = ctypes.create_string_buffer(1 << 12)
        self.handle = library._system_new(_pointer(p), state, ctypes.byref(status), message,
                                          len(message))
        if not self.handle:
            raise _error(status.value, message.value.decode("utf-8", "replace"))

    def set_modes(self, modes: np.ndarray) -> None:
        codes = np.ascontiguousarray(modes, dtype=float)
        message = ctypes.create_string_buffer(1 << 12)
        status = self.library._set_modes(self.handle, _pointer(codes), message, len(message))
        if status != OK:
            raise _error(status, message.value.decode("utf-8", "replace"))

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        y = np.ascontiguousarray(y, dtype=float)
        out = np.empty_like(y)
        self.library._rhs(self.handle, float(t), _pointer(y), _pointer(out))
        return out

    def close(self) -> None:
        if self.handle:
            self.library._system_free(self.handle)
            self.handle = None

    def __enter__(self) -> CSystem:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass
class _Run:
    """One C simulation: its rows (time, q, ω, outputs, energies: the grid and two rows
    per event), the grid rows alone, the event log (time, element index, mode codes) and
    the step statistics."""

    data: np.ndarray
    grid: np.ndarray
    events: list[tuple[float, int, int, int]]
    steps: int
    rejected: int
    evaluations: int


def _rows(module: ModuleType, data: np.ndarray) -> dict:
    """One run's rows as ``runtime/simulate.py`` (``_member_rows``) makes them."""
    n, nz, n_out = module.N, module.N_STATES, len(module.OUTPUTS)
    states = 1 + 2 * n + nz
    energy = states + n_out
    energies = {name: data[:, energy + k] for k, name in enumerate(energy_keys(module))}
    return {"time": data[:, 0], "y": data[:, 1:states], "outputs": data[:, states:energy],
            "energies": energies}


def _event_log(module: ModuleType, events) -> list[tuple[float, str, str, str]]:
    """(time, element, from, to) with the mode names of the model's tables."""
    return [(float(t), module.HYBRIDS[k], mode_name(module, k, old), mode_name(module, k, new))
            for t, k, old, new in events]


class _Owner:
    """A C result that numpy arrays view: freed (``ptmc_free_result``) when the last view,
    and so the last Results column made from it, is gone. The rows are not copied: a run
    with 6,000 rows of 24 columns spent more time copying them than integrating."""

    def __init__(self, free, result):
        self._free, self._result = free, result

    def __del__(self) -> None:
        if self._result:
            self._free(self._result)
            self._result = None


def _view(pointer, rows: int, columns: int, owner: _Owner) -> np.ndarray:
    """A rows x columns C array as a numpy array (no copy) that keeps ``owner`` (and so
    the array) alive (empty where there is none)."""
    if not pointer or rows <= 0:
        return np.zeros((0, columns))
    address = ctypes.cast(pointer, ctypes.c_void_p).value
    buffer = (ctypes.c_double * (rows * columns)).from_address(address)
    buffer._owner = owner  # the buffer (the array's base) keeps the C result alive
    array = np.frombuffer(buffer, dtype=float).reshape(rows, columns)
    return array


def _pointer(a: np.ndarray):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def _error(status: int, message: str, result=None, info=None) -> Exception:
    """The exception the Python backend raises for the same failure, with where and when
    (from the result's fail_* fields) when there is a result."""
    if status == MEMORY:
        return MemoryError(message)
    where: dict = {}
    element = None
    if result is not None:
        if result.fail_time == result.fail_time:  # not NaN
            where["time"] = float(result.fail_time)
        if result.fail_schedule >= 0:
            where["schedule"] = int(result.fail_schedule)
        if result.fail_element >= 0:
            element = info.hybrids[result.fail_element].decode()
        if result.fail_component >= 0:
            where["component"] = _component_label(info, int(result.fail_component))
    if status in (DEGENERATE, TIE_UP):
        return ConstraintError(message, element, **where)
    if status == ZENO:
        return ZenoError(message, element, **where)
    if status == INTERRUPTED:
        return Interrupted(message, **where)
    if status in _REASONS:
        return IntegrationError(message, _REASONS[status], **where)
    return SimulationError(message, element, **where)


def _component_label(info, i: int) -> str:
    """runtime/system.py, state_labels, from the library's metadata."""
    n, nz = info.n_coordinates, info.n_element_states
    if i < 2 * n:
        return info.coordinates[i % n].decode() + (".phi" if i < n else ".w")
    if i < 2 * n + nz:
        return info.element_states[i - 2 * n].decode()
    if i < 2 * n + nz + 2:
        return ("energy.input", "energy.dissipated")[i - 2 * n - nz]
    return "energy.dissipated." + info.hybrids[i - 2 * n - nz - 2].decode()
