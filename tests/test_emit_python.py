"""The generated Python module: standalone (numpy only), deterministic, batch-shaped."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import ptmc

from support import STDLIB, run_ptmc

FIRST = str(STDLIB / "modelica_first.ptm")


def test_same_model_same_bytes():
    a = ptmc.load(FIRST).emit("python")
    b = ptmc.load(FIRST).emit("python")
    assert a == b and list(a) == ["modelica_first.py"]
    other = ptmc.load(str(STDLIB / "seed000_manual_3dof.ptm")).emit("python")
    assert other != a


def test_module_imports_with_numpy_only(tmp_path):
    (tmp_path / "gen.py").write_text(ptmc.load(FIRST).emit("python")["modelica_first.py"])
    script = textwrap.dedent("""
        import sys, importlib.abc
        class Block(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path, target=None):
                if name.split(".")[0] in ("sympy", "scipy", "lark", "ptmc", "mpmath"):
                    raise ImportError("blocked: " + name)
        sys.meta_path.insert(0, Block())
        import gen, numpy
        p = numpy.array([gen.DEFAULTS] * 4)
        q = numpy.zeros((4, gen.N)); w = numpy.ones((4, gen.N))
        z = numpy.zeros((4, gen.N_STATES))
        f = gen.forces(numpy.full(4, 0.05), q, w, z, p, numpy.zeros((4, gen.N_HYBRID)))
        assert f.shape == (4, gen.N), f.shape
        assert gen.mass(p).shape == (4, gen.N, gen.N)
        print("ok", gen.COORDINATES)
    """)
    result = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("ok ('inertia1', 'inertia2', 'inertia3')")


def test_docstring_lists_state_parameter_and_output_order():
    text = ptmc.load(FIRST).emit("python")["modelica_first.py"]
    doc = text.split('"""')[1]
    assert "0  inertia1" in doc and "J1 [kg*m^2] = 0.1" in doc and "spring.tau [N*m]" in doc


def test_model_text_cannot_inject_code(write_model):
    evil = ('model evil "\\"\\"\\" ; import os; os.system(\'echo pwned\') #"\n'
            "inertia a J = 1 kg*m^2\n")
    path = write_model(evil)
    code = ptmc.load(str(path)).emit("python")["evil.py"]
    namespace: dict = {}
    exec(compile(code, "evil.py", "exec"), namespace)  # the generated module, not model text
    assert "os.system" in namespace["DESCRIPTION"]  # kept as data, never run
    assert namespace["N"] == 1


def test_forces_match_the_symbolic_matrices():
    model = ptmc.load(str(STDLIB / "seed000_manual_3dof.ptm"))
    gen = ptmc.simulation.Compiled(model.equations).module
    p = np.array([gen.DEFAULTS])
    rng = np.random.default_rng(1)
    q, w = rng.normal(size=(1, gen.N)), rng.normal(size=(1, gen.N))
    full = model.compilation.assembly
    values = model.system.values()
    from ptmc.core.ir import evaluate
    K = np.zeros((gen.N, gen.N))
    C = np.zeros((gen.N, gen.N))
    for (i, j), e in full.K.items():
        K[i, j] = evaluate(e, values)
    for (i, j), e in full.C.items():
        C[i, j] = evaluate(e, values)
    modes = np.zeros((1, gen.N_HYBRID))
    z = np.zeros((1, gen.N_STATES))
    np.testing.assert_allclose(gen.forces(0.0, q, w, z, p, modes)[0], -(K @ q[0] + C @ w[0]),
                               rtol=1e-13)


def test_cli_emit_and_simulate(tmp_path):
    result = run_ptmc("emit", FIRST, "--target", "python", "-o", tmp_path / "out")
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "out" / "modelica_first.py").exists()
    result = run_ptmc("simulate", FIRST, "--t-end", "0.02", "--dt-out", "0.01",
                      "--backend", "python")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].startswith("time,inertia1.phi,inertia1.w,") and len(lines) == 4
    result = run_ptmc("simulate", FIRST, "--t-end", "0.02", "--backend", "python", "-o",
                      tmp_path / "r.npz")
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "r.npz").exists()
    bad = run_ptmc("simulate", FIRST, "--t-end", "0.02", "--backend", "python", "-o", "r.txt")
    assert bad.returncode == 2 and "ends in .csv or .npz" in bad.stderr


def test_cli_plot_writes_a_png(tmp_path):
    # matplotlib is the optional `plot` extra; CI installs only `test`.
    pytest.importorskip("matplotlib")
    result = run_ptmc("simulate", FIRST, "--t-end", "0.02", "--backend", "python", "-o",
                      tmp_path / "r.npz", "--plot", tmp_path / "r.png")
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "r.png").stat().st_size > 1000


def test_plot_without_matplotlib_is_one_line(monkeypatch, tmp_path, capsys):
    from ptmc import cli
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    status = cli.main(["simulate", FIRST, "--t-end", "0.01", "--backend", "python", "-o",
                       str(tmp_path / "r.csv"), "--plot", str(tmp_path / "r.png")])
    err = capsys.readouterr().err
    assert status == 2 and err.strip().count("\n") == 0 and "pip install 'ptmc[plot]'" in err
    assert (tmp_path / "r.csv").exists()


RHS_SCRIPT = """
import sys, importlib.abc, json
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split(".")[0] in ("sympy", "lark", "ptmc", "mpmath"):
            raise ImportError("blocked: " + name)
sys.meta_path.insert(0, Block())
import numpy
from scipy.integrate import solve_ivp
import gen
p = list(gen.DEFAULTS)
solution = solve_ivp(gen.rhs, (0.0, 1.0), gen.initial_state(p), args=(p,), rtol=1e-11,
                     atol=1e-13, t_eval=[0.25, 0.5, 1.0])
print(json.dumps(solution.y[gen.N:2 * gen.N].T.tolist()))
"""


@pytest.mark.parametrize("name, tweak", [
    ("modelica_first", ""),
    # a rigid gear and a massless node, driven from a given initial speed
    ("seed000_manual_3dof", "initial engine w = 80 rad/s\n"),
])
def test_rhs_in_solve_ivp_convention_matches_the_simulation(tmp_path, name, tweak):
    """The emitted module's rhs(t, y, p) and initial_state(p), with numpy and scipy only,
    give the same speeds as ptmc's own run (the constraint rows at acceleration level)."""
    source = (STDLIB / f"{name}.ptm").read_text() + tweak
    path = tmp_path / f"{name}.ptm"
    path.write_text(source)
    model = ptmc.load(str(path))
    (tmp_path / "gen.py").write_text(model.emit("python")[f"{name}.py"])
    result = subprocess.run([sys.executable, "-c", RHS_SCRIPT], cwd=tmp_path,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    got = np.array(json.loads(result.stdout))
    r = model.simulate(1.0, backend="python", dt_out=0.25, rtol=1e-11, atol=1e-13)
    want = np.array([[r[f"{q}.w"][k] for q in model.equations.coordinates]
                     for k in (1, 2, 4)])
    scale = np.max(np.abs(want))
    assert scale > 0
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-7 * scale)


def test_rhs_only_for_models_without_events():
    text = ptmc.load(str(STDLIB / "modelica_coupled_clutches.ptm")).emit("python")
    assert "def rhs(" not in next(iter(text.values()))
