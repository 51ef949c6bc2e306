"""The dop853 method (Dormand–Prince 8(5,3)) in both backends, and the C build for the CPU.

The pair's order is measured on a closed form (the harmonic oscillator: fixed steps h and
h/2, the error ratio of an 8th-order method is 2^8 = 256); the same tableau data drives
both backends, which take the same steps. Against dopri5 at tight tolerances on a bundled
model, with events located on its own continuous extension (coupled clutches: the same
event log). The C engine's cache keys name the CPU when it is built with -march=native.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

import ptmc
from ptmc.core.errors import UsageError
from ptmc.core.tableaus import DOP853, DOPRI5, c_tableaus
from ptmc.runtime import cbackend
from ptmc.runtime.integrate import Options, _dense_at, _dop853_dense, _dop853_step

from support import run_ptmc

needs_cc = pytest.mark.skipif(shutil.which(cbackend.compiler_command()[0]) is None,
                              reason="no C compiler (set CC)")
TIGHT = {"rtol": 1e-11, "atol": 1e-14}


def _oscillator(idx, t, y):
    """y'' = -y as a first-order system: y = [cos t, -sin t] from [1, 0]."""
    return np.stack([y[:, 1], -y[:, 0]], axis=1)


def _fixed_steps(steps: int, t_end: float = 10.0) -> tuple[float, float]:
    """(error at t_end, error of the continuous extension at the last step's middle)."""
    h = t_end / steps
    y = np.array([[1.0, 0.0]])
    options = Options(method="dop853", rtol=1.0, atol=1.0)
    t = 0.0
    for _ in range(steps):
        f = _oscillator(None, None, y)
        y_new, _, _, lazy, _ = _dop853_step(_oscillator, np.array([0]), np.array([t]), y, f,
                                            np.array([h]), options, np.array([np.inf]))
        dense = _dop853_dense(_oscillator, lazy, np.array([True]))
        middle = _dense_at(dense, np.array([0.5]))[0]
        t, y = t + h, y_new
    exact = np.array([np.cos(t), -np.sin(t)])
    exact_middle = np.array([np.cos(t - h / 2), -np.sin(t - h / 2)])
    return float(np.max(np.abs(y[0] - exact))), float(np.max(np.abs(middle - exact_middle)))


def test_dop853_is_eighth_order_and_its_extension_follows():
    """Halving the step divides the error by 2^8 (within 20 %); the continuous extension
    at mid-step is as accurate as the steps (its own error is of higher order)."""
    coarse, coarse_mid = _fixed_steps(16)
    fine, fine_mid = _fixed_steps(32)
    assert 1e-12 < fine < coarse < 1e-6
    assert 256 * 0.8 < coarse / fine < 256 * 1.2
    assert coarse_mid / fine_mid > 2 ** 7 * 0.8
    assert fine_mid < 10 * fine


def test_tableaus_are_consistent_and_generated_for_c():
    """Row sums of a equal c (both pairs), the weights sum to 1, the error weights of a
    consistent pair sum to 0, and the C text carries every coefficient exactly."""
    for pair in (DOPRI5, DOP853):
        c, a, e, e3, _ = pair.arrays()
        for i in range(1, len(c)):
            assert abs(a[i].sum() - c[i]) < 1e-14, (pair.name, i)
        assert abs(a[pair.stages - 1].sum() - 1) < 1e-14
        assert abs(e.sum()) < 1e-14 and (not len(e3) or abs(e3.sum()) < 1e-14)
    text = c_tableaus()
    assert "static const double ptmc_dop853_a[120]" in text
    assert repr(DOP853.a[15][14]) in text and repr(DOPRI5.d[0][6]) in text


@pytest.fixture(scope="module")
def first():
    return ptmc.load("stdlib:modelica_first")


@pytest.mark.parametrize("backend", ["python", pytest.param("c", marks=needs_cc)])
def test_dop853_agrees_with_dopri5_at_tight_tolerance(first, backend):
    """modelica_first, 1 s: the two methods agree to 1e-8 of each column's range, and
    dop853 takes far fewer steps."""
    a = first.simulate(1.0, backend=backend, dt_out=0.01, method="dopri5", **TIGHT)
    b = first.simulate(1.0, backend=backend, dt_out=0.01, method="dop853", **TIGHT)
    assert b.metadata["method"] == "dop853"
    for name in ("inertia1.w", "inertia3.phi", "spring.tau"):
        scale = np.max(np.abs(a[name]))
        assert np.max(np.abs(a[name] - b[name])) < 1e-8 * scale, name
    assert b.metadata["steps"] * 3 < a.metadata["steps"]


@needs_cc
def test_both_backends_take_the_same_dop853_steps(first):
    a = first.simulate(1.0, backend="python", dt_out=0.01, method="dop853", rtol=1e-9,
                       atol=1e-12)
    b = first.simulate(1.0, backend="c", dt_out=0.01, method="dop853", rtol=1e-9, atol=1e-12)
    assert (a.metadata["steps"], a.metadata["evaluations"]) == \
        (b.metadata["steps"], b.metadata["evaluations"])
    scale = np.max(np.abs(a["inertia1.w"]))
    assert np.max(np.abs(a["inertia1.w"] - b["inertia1.w"])) < 1e-12 * scale


@pytest.mark.parametrize("backend", ["python", pytest.param("c", marks=needs_cc)])
def test_dop853_locates_the_same_events(backend):
    """The coupled clutches (9 stick-slip events in 1.5 s): dop853 gives dopri5's event log,
    event times within 1e-8 s, rows that agree to 1e-6 of their range."""
    model = ptmc.load("stdlib:modelica_coupled_clutches")
    a = model.simulate(1.5, backend=backend, dt_out=0.01, method="dopri5", rtol=1e-10,
                       atol=1e-13)
    b = model.simulate(1.5, backend=backend, dt_out=0.01, method="dop853", rtol=1e-10,
                       atol=1e-13)
    assert len(a.events) == 9
    assert [e[1:] for e in a.events] == [e[1:] for e in b.events]
    assert max(abs(x[0] - y[0]) for x, y in zip(a.events, b.events, strict=True)) < 1e-8
    grid = np.isin(a["time"], b["time"])
    scale = np.max(np.abs(a["J3.w"]))
    common = np.intersect1d(a["time"], b["time"])
    ia, ib = np.searchsorted(a["time"], common), np.searchsorted(b["time"], common)
    assert grid.sum() > 100
    assert np.max(np.abs(a["J3.w"][ia] - b["J3.w"][ib])) < 1e-6 * scale


def test_unknown_method_is_a_clear_error(first):
    with pytest.raises(UsageError, match="unknown method 'rk45' "
                       "\\(dopri5, dop853, rk4 or exponential\\)"):
        first.simulate(1.0, method="rk45")
    with pytest.raises(UsageError, match="fixed step of the rk4 method; dop853 chooses"):
        first.simulate(1.0, method="dop853", dt=1e-3)


def _engine_target(monkeypatch, tmp_path, cpu: str, native: str) -> str:
    """The engine object's cache path for a CPU identity (the compiler is not run)."""
    monkeypatch.setenv("PTMC_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("PTMC_NATIVE", native)
    monkeypatch.setattr(cbackend, "cpu_identity", lambda: cpu)
    monkeypatch.setattr(cbackend, "native_supported", lambda command: True)
    def fake_compile(files, command, target, objects=(), flags=(), libs=()):
        target.write_bytes(b"object")
        cbackend.digest_path(target).write_text(cbackend.file_digest(target))

    monkeypatch.setattr(cbackend, "compile_library", fake_compile)
    return cbackend.engine_object(["cc"], "cc 1.0").name


def test_native_builds_are_keyed_by_the_cpu(monkeypatch, tmp_path):
    """With -march=native (the default) another CPU gets another engine object (and so
    other model libraries, whose keys include the engine's); a portable build
    (PTMC_NATIVE=0) is the same for every CPU and has no -march=native."""
    a = _engine_target(monkeypatch, tmp_path, "cpu-a", "1")
    b = _engine_target(monkeypatch, tmp_path, "cpu-b", "1")
    assert a != b
    assert "-march=native" in cbackend.compiler_flags()
    p = _engine_target(monkeypatch, tmp_path, "cpu-a", "0")
    q = _engine_target(monkeypatch, tmp_path, "cpu-b", "0")
    assert p == q and p not in (a, b)
    assert "-march=native" not in cbackend.compiler_flags()
    assert "-march=native" not in cbackend.compiler_flags(native=False)


def test_cpu_identity_names_this_machine():
    cbackend.cpu_identity.cache_clear()
    identity = cbackend.cpu_identity()
    assert len(identity) == 16 and identity == cbackend.cpu_identity()


def test_cli_takes_dop853_and_refuses_an_unknown_method(tmp_path):
    """--method dop853 runs (its CSV equals the API's run) and an unknown method is a usage
    error (exit 2) that lists the choices, without a traceback."""
    out = tmp_path / "run.csv"
    done = run_ptmc("simulate", "stdlib:modelica_first", "--t-end", "0.2", "--dt-out", "0.05",
                    "--method", "dop853", "--rtol", "1e-9", "--atol", "1e-12", "-o", out)
    assert done.returncode == 0, done.stderr
    header, *rows = out.read_text().splitlines()
    assert len(rows) == 5 and "inertia1.w" in header.split(",")
    wrong = run_ptmc("simulate", "stdlib:modelica_first", "--t-end", "0.2", "--method",
                     "rk45")
    assert wrong.returncode == 2 and "Traceback" not in wrong.stderr
    assert "dop853" in wrong.stderr and "rk45" in wrong.stderr
