"""Hardening of the modal analysis and of the mass-matrix checks (against closed forms).

Unstable states are flagged (never a 0 Hz mode), rigid-body modes come from the null space
of K relative to each coordinate's own stiffness, huge and tiny values neither overflow
nor end in an internal error, and an ill-conditioned but positive definite mass matrix is
valid (symbolic check, Python and C runtimes alike).
"""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest

import ptmc
from ptmc.core.constants import MASS_PIVOT_TOLERANCE
from ptmc.core.errors import ModalError
from ptmc.core.numerics import mass_pivots
from ptmc.runtime.cbackend import compiler_command
from ptmc.runtime.modal import modal_analysis

from support import run_ptmc

needs_cc = pytest.mark.skipif(shutil.which(compiler_command()[0]) is None,
                              reason="no C compiler (set CC)")
TWO_PI = 2 * math.pi

# No model can give an unstable state today (negative stiffnesses and dampings, constants or
# from parameter expressions, are located errors when the model is read), but linearised
# sources will, and modal_analysis must never report such a mode at 0 Hz. The model-level
# tests below therefore inject the unstable matrices where the analysis reads them.
SHAFT = """\
param k1 = 500 N*m/rad
param k2 = 2000 N*m/rad
inertia engine J = 1 kg*m^2
inertia wheel J = 2 kg*m^2
shaft s engine -- wheel k = k2 - k1
free engine
"""


def _free(ptm: str, write_model, name: str = "model.ptm") -> str:
    return str(write_model(ptm, name))


@pytest.fixture
def flipped(monkeypatch):
    """flipped(k=-1, c=+1): the reduced K (and C) the analysis sees, times these signs."""
    from ptmc.compiler.reduction import ReducedSystem
    numeric = ReducedSystem.numeric

    def install(k: float = -1.0, c: float = 1.0):
        def signed(self, values):
            M, C, K = numeric(self, values)
            return M, c * C, k * K
        monkeypatch.setattr(ReducedSystem, "numeric", signed)
    return install


def _cli(*args) -> tuple[int, str, str]:
    import contextlib
    import io

    from ptmc.cli import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main([str(a) for a in args])
    return status, out.getvalue(), err.getvalue()


# ---- 1. unstable states ----------------------------------------------------------------

def test_negative_stiffness_between_two_inertias_is_unstable_not_rigid():
    k = -1500.0
    modes = modal_analysis(np.diag([1.0, 2.0]), np.zeros((2, 2)),
                           k * np.array([[1.0, -1.0], [-1.0, 1.0]]), ["engine", "wheel"])
    unstable, rigid = modes
    sigma = math.sqrt(1500 * (1 / 1 + 1 / 2))  # ω² = k (1/J1 + 1/J2) with k = −1500
    assert unstable.unstable and unstable.instability == "negative stiffness"
    assert unstable.growth_rate_per_s == pytest.approx(sigma, rel=1e-12)
    assert unstable.frequency_hz is None and unstable.natural_frequency_hz is None
    assert not unstable.rigid
    assert unstable.shape == pytest.approx({"engine": 1.0, "wheel": -0.5}, rel=1e-12)
    assert rigid.rigid and rigid.frequency_hz == 0.0 and not rigid.unstable
    assert not any(m.unstable and m.frequency_hz == 0.0 for m in modes)


def test_negative_stiffness_to_ground():
    (mode,) = modal_analysis(np.array([[3.0]]), np.zeros((1, 1)), np.array([[-300.0]]),
                             ["wheel"])
    assert mode.unstable and mode.frequency_hz is None
    assert mode.growth_rate_per_s == pytest.approx(math.sqrt(300 / 3), rel=1e-14)


def test_unstable_state_in_text_exits_1_with_a_marker_and_a_message(write_model, flipped):
    flipped(k=-1.0)
    status, out, err = _cli("modes", _free(SHAFT, write_model))
    assert status == 1, err
    lines = out.splitlines()
    assert lines[2].split()[:4] == ["1", "-", "-", "-"]
    assert lines[2].endswith("unstable: σ = 47.4342 1/s (negative stiffness)")
    assert lines[3].split()[:2] == ["2", "0"] and "unstable" not in lines[3]
    assert err == ("ptmc: error: state 'default' is unstable: mode 1 grows at "
                   "σ = 47.4342 1/s (negative stiffness), largest in engine, wheel\n")


def test_unstable_state_in_json(write_model, flipped):
    flipped(k=-1.0)
    status, out, err = _cli("modes", _free(SHAFT, write_model), "--json")
    assert status == 1
    assert "state 'default' is unstable: mode 1" in err
    doc = json.loads(out)
    assert doc["stable"] is False
    first, second = doc["modes"]
    assert first["unstable"] is True and first["instability"] == "negative stiffness"
    assert first["growth_rate_per_s"] == pytest.approx(math.sqrt(2250), rel=1e-12)
    assert first["frequency_hz"] is None and first["damping_ratio"] is None
    assert second["unstable"] is False and second["growth_rate_per_s"] is None
    assert second["frequency_hz"] == 0.0


def test_stable_json_says_so(write_model):
    result = run_ptmc("modes", _free(SHAFT, write_model), "--json")
    assert result.returncode == 0 and result.stderr == ""
    doc = json.loads(result.stdout)
    assert doc["stable"] is True
    assert [m["unstable"] for m in doc["modes"]] == [False, False]
    assert doc["modes"][1]["frequency_hz"] == pytest.approx(
        math.sqrt(1500 * 1.5) / TWO_PI, rel=1e-12)


def test_negative_damping_is_unstable_with_its_growth_rate(write_model, flipped):
    """c < 0 on a shaft: the elastic mode's λ = ω(−ζ ± i√(1−ζ²)), ζ = c/(2ω)·(…)."""
    J1, J2, k, c = 1.0, 2.0, 1000.0, -2.0
    text = (f"inertia a J = {J1} kg*m^2\ninertia b J = {J2} kg*m^2\n"
            f"shaft s a -- b k = {k} N*m/rad, c = {-c} N*m*s/rad\nfree a\n")
    path = _free(text, write_model)
    flipped(k=1.0, c=-1.0)
    rigid, elastic = ptmc.load(path).modes()
    inv = 1 / J1 + 1 / J2
    w = math.sqrt(k * inv)
    zeta = c * inv / (2 * w)
    assert rigid.rigid
    assert elastic.unstable and elastic.instability == "negative damping"
    assert elastic.frequency_hz == pytest.approx(w / TWO_PI, rel=1e-13)
    assert elastic.damping_ratio == pytest.approx(zeta, rel=1e-12)
    assert elastic.growth_rate_per_s == pytest.approx(-c * inv / 2, rel=1e-12)
    assert elastic.damped_frequency_hz == pytest.approx(w * math.sqrt(1 - zeta**2) / TWO_PI,
                                                        rel=1e-12)
    status, _, err = _cli("modes", path)
    assert status == 1
    assert "mode 2 grows at σ = 1.5 1/s (negative damping)" in err


def test_negative_damping_on_a_rigid_body_mode_is_not_0_hz():
    J, c = 4.0, -2.0
    (mode,) = modal_analysis(np.array([[J]]), np.array([[c]]), np.array([[0.0]]), ["x"])
    assert mode.unstable and mode.frequency_hz is None and not mode.rigid
    assert mode.growth_rate_per_s == pytest.approx(-c / J, rel=1e-15)


def test_negative_stiffness_with_damping_grows_at_the_positive_root():
    J, c, k = 2.0, 3.0, -50.0
    (mode,) = modal_analysis(np.array([[J]]), np.array([[c]]), np.array([[k]]), ["x"])
    root = (-c + math.sqrt(c * c - 4 * J * k)) / (2 * J)
    assert mode.unstable and mode.growth_rate_per_s == pytest.approx(root, rel=1e-14)


def test_unstable_with_non_proportional_damping_matches_the_state_matrix():
    """Negative stiffness and damping to ground (not proportional): the growth rate is the
    largest real eigenvalue of [[0, I], [−M⁻¹K, −M⁻¹C]]."""
    M = np.diag([1.0, 2.0, 0.5])
    K = np.array([[300.0, -300.0, 0.0], [-300.0, 100.0, 200.0], [0.0, 200.0, -200.0]])
    C = np.diag([0.4, 0.0, 0.0]) + 0.1 * np.array([[0, 0, 0], [0, 1, -1], [0, -1, 1.0]])
    A = np.block([[np.zeros((3, 3)), np.eye(3)],
                  [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    lam = np.linalg.eigvals(A)
    modes = modal_analysis(M, C, K, ["a", "b", "c"])
    grows = [m.growth_rate_per_s for m in modes if m.unstable]
    assert len(grows) == int(np.sum(lam.real > 1e-9))
    assert max(grows) == pytest.approx(float(np.max(lam.real)), rel=1e-10)


def test_rounding_level_damping_is_not_an_instability(write_model):
    """A huge stiffness with unit damping: ζ ~ 1e-150, stable, not a negative rounding."""
    text = ("inertia a J = 1 kg*m^2\ninertia b J = 2 kg*m^2\n"
            "shaft s a -- b k = 1e300 N*m/rad, c = 1 N*m*s/rad\n")
    modes = ptmc.load(_free(text, write_model)).modes()
    assert not any(m.unstable for m in modes)
    assert modes[1].damping_ratio > 0


# ---- 2. rigid-body modes from the structure of K -----------------------------------------

def test_grounded_inertias_spanning_six_decades_keep_their_frequencies(write_model):
    ks = (0.3909, 0.505, 4e10)
    text = "".join(f"inertia n{i} J = 1 kg*m^2\nshaft s{i} n{i} -- ground k = {k} N*m/rad\n"
                   for i, k in enumerate(ks))
    f = [m.frequency_hz for m in ptmc.load(_free(text, write_model)).modes()]
    assert f == pytest.approx([math.sqrt(k) / TWO_PI for k in ks], rel=1e-13)
    assert f[0] == pytest.approx(0.0995, rel=1e-3) and f[2] == pytest.approx(31831, rel=1e-4)


def test_free_free_chain_has_exactly_one_rigid_mode(write_model):
    text = "".join(f"inertia n{i} J = {1 + i} kg*m^2\n" for i in range(5)) + "".join(
        f"shaft s{i} n{i} -- n{i + 1} k = {10.0 ** (2 * i)} N*m/rad\n" for i in range(4))
    modes = ptmc.load(_free(text, write_model)).modes()
    assert [m.rigid for m in modes] == [True, False, False, False, False]
    assert modes[0].shape == pytest.approx({f"n{i}": 1.0 for i in range(5)}, rel=1e-12)
    assert all(m.frequency_hz > 0 for m in modes[1:])


def test_very_soft_and_very_stiff_springs_in_one_chain(write_model):
    """Unit inertias a -(k1)- b -(k2)- c: ω² = 0 and the roots of ω⁴ − 2(k1+k2)ω² + 3k1k2."""
    k1, k2 = 1e-3, 1e9
    text = ("inertia a J = 1 kg*m^2\ninertia b J = 1 kg*m^2\ninertia c J = 1 kg*m^2\n"
            f"shaft soft a -- b k = {k1} N*m/rad\nshaft stiff b -- c k = {k2} N*m/rad\n")
    rigid, soft, stiff = ptmc.load(_free(text, write_model)).modes()
    root = math.sqrt((k1 + k2) ** 2 - 3 * k1 * k2)
    assert rigid.rigid and rigid.shape == pytest.approx({"a": 1, "b": 1, "c": 1}, rel=1e-9)
    assert not soft.rigid
    # the soft root stably; the input's own rounding (k1 + k2 in one entry) limits it
    assert soft.frequency_hz == pytest.approx(
        math.sqrt(3 * k1 * k2 / (k1 + k2 + root)) / TWO_PI, rel=1e-4)
    assert stiff.frequency_hz == pytest.approx(math.sqrt(k1 + k2 + root) / TWO_PI, rel=1e-12)


def test_decoupled_subsystems_at_different_scales_each_keep_a_rigid_mode():
    M = np.eye(4)
    soft, stiff = 1e-4, 1e10
    K = np.zeros((4, 4))
    for (i, j), k in (((0, 2), soft), ((1, 3), stiff)):  # interleaved coordinates
        K[np.ix_([i, j], [i, j])] += k * np.array([[1, -1], [-1, 1.0]])
    modes = modal_analysis(M, np.zeros((4, 4)), K, ["a", "b", "c", "d"])
    assert [m.rigid for m in modes] == [True, True, False, False]
    assert [m.frequency_hz for m in modes[2:]] == pytest.approx(
        [math.sqrt(2 * soft) / TWO_PI, math.sqrt(2 * stiff) / TWO_PI], rel=1e-12)


# ---- 3. huge and tiny values ------------------------------------------------------------

def test_huge_damping_is_computed_not_an_overflow(write_model):
    J1, J2, k, c = 1.0, 2.0, 1000.0, 1e300
    text = (f"inertia a J = {J1} kg*m^2\ninertia b J = {J2} kg*m^2\n"
            f"shaft s a -- b k = {k} N*m/rad, c = {c} N*m*s/rad\n")
    path = _free(text, write_model)
    rigid, elastic = ptmc.load(path).modes()
    inv = 1 / J1 + 1 / J2
    assert rigid.rigid
    assert elastic.frequency_hz == pytest.approx(math.sqrt(k * inv) / TWO_PI, rel=1e-14)
    assert elastic.natural_frequency_hz == pytest.approx(elastic.frequency_hz, rel=1e-14)
    assert elastic.damping_ratio == pytest.approx(c * math.sqrt(inv) / (2 * math.sqrt(k)),
                                                  rel=1e-13)
    assert elastic.damped_frequency_hz is None and not elastic.unstable
    result = run_ptmc("modes", path)
    assert result.returncode == 0 and "1.936e+298" in result.stdout


def test_huge_stiffness(write_model):
    text = ("inertia a J = 1 kg*m^2\ninertia b J = 2 kg*m^2\n"
            "shaft s a -- b k = 1e300 N*m/rad, c = 1 N*m*s/rad\n")
    path = _free(text, write_model)
    elastic = ptmc.load(path).modes()[1]
    w = math.sqrt(1e300 * 1.5)
    assert elastic.frequency_hz == pytest.approx(w / TWO_PI, rel=1e-14)
    assert elastic.damping_ratio == pytest.approx(1.5 / (2 * w), rel=1e-12, abs=0)
    assert run_ptmc("modes", path, "--json").returncode == 0


@pytest.mark.parametrize(("mass", "stiffness"), [(1e-300, 1e300), (1e300, 1e-300),
                                                 (1e-200, 1e-150), (1e250, 1e300)])
def test_tiny_and_huge_inertias_and_stiffnesses(mass, stiffness):
    """ω² = 2k(1/J1 + 1/J2) beyond the range of a double (M⁻¹K overflows), C = βK:
    ζ = βω/2."""
    J = np.diag([1.0, 3.0]) * mass
    K = np.array([[2.0, -2.0], [-2.0, 2.0]]) * stiffness
    w = math.sqrt(2 * (1 + 1 / 3)) * math.sqrt(stiffness) / math.sqrt(mass)
    beta = 0.01 / w
    rigid, elastic = modal_analysis(J, beta * K, K, ["a", "b"])
    assert rigid.rigid
    assert elastic.frequency_hz == pytest.approx(w / TWO_PI, rel=1e-14, abs=0)
    assert elastic.damping_ratio == pytest.approx(0.005, rel=1e-12)
    assert elastic.shape == pytest.approx({"a": 1.0, "b": -1 / 3}, rel=1e-12)


def test_results_beyond_double_precision_are_a_clear_error(write_model):
    with pytest.raises(ModalError, match="exceeds the range of double precision"):
        modal_analysis(np.array([[5e-324]]), np.zeros((1, 1)), np.array([[1e308]]), ["x"])
    with pytest.raises(ModalError, match="exceeds the range of double precision"):
        modal_analysis(np.array([[1e-300]]), np.array([[1e308]]), np.array([[1e3]]), ["x"])
    with pytest.raises(ModalError, match="not finite"):
        modal_analysis(np.eye(1), np.zeros((1, 1)), np.array([[np.inf]]), ["x"])
    # damping to ground 1e300 times the stiffness scale, not proportional: an error, exit 1
    text = ("inertia a J = 1 kg*m^2\ninertia b J = 2 kg*m^2\nshaft s a -- b k = 1000 N*m/rad\n"
            "damper d a -- ground c = 1e300 N*m*s/rad\n")
    result = run_ptmc("modes", _free(text, write_model))
    assert result.returncode == 1, result.stderr
    assert "error: cannot compute the modes of state 'default': the damped modes cannot be " \
           "resolved in double precision (coordinates a, b)" in result.stderr
    assert result.stderr.startswith(str(write_model(text)) + ":1:1: error:")
    assert "Traceback" not in result.stderr and "internal error" not in result.stderr


# ---- 4. ill-conditioned is not indefinite -------------------------------------------------

HEAVY_LIGHT = """\
inertia b J = 9999999999 kg*m^2
inertia c J = 1 g*m^2
shaft s b -- c k = 1000 N*m/rad
"""


def test_inertias_thirteen_decades_apart_are_valid_and_their_modes_right(write_model):
    Jb, Jc, k = 9999999999.0, 1e-3, 1000.0
    path = _free(HEAVY_LIGHT, write_model)
    assert run_ptmc("check", path).returncode == 0
    rigid, elastic = ptmc.load(path).modes()
    assert rigid.rigid and rigid.shape == pytest.approx({"b": 1.0, "c": 1.0}, rel=1e-12)
    assert elastic.frequency_hz == pytest.approx(
        math.sqrt(k * (Jb + Jc) / (Jb * Jc)) / TWO_PI, rel=1e-13)
    assert elastic.shape == pytest.approx({"b": -Jc / Jb, "c": 1.0}, rel=1e-9, abs=0)


def test_grounded_inertias_thirteen_decades_apart(write_model):
    text = ("inertia b J = 9999999999 kg*m^2\ninertia c J = 1 g*m^2\n"
            "shaft sb b -- ground k = 1000 N*m/rad\nshaft sc c -- ground k = 1000 N*m/rad\n")
    f = [m.frequency_hz for m in ptmc.load(_free(text, write_model)).modes()]
    assert f == pytest.approx([math.sqrt(1000 / 9999999999) / TWO_PI,
                               math.sqrt(1000 / 1e-3) / TWO_PI], rel=1e-13, abs=0)


@pytest.mark.parametrize("backend", ["python", pytest.param("c", marks=needs_cc)])
def test_simulating_inertias_thirteen_decades_apart(write_model, backend):
    """A torque τ on the light node c: ω_c = τt/J + τ J_b/(J J_c Ω) sin Ωt, J = J_b + J_c,
    Ω² = k J/(J_b J_c)."""
    Jb, Jc, k, tau = 9999999999.0, 1e-3, 1000.0, 1.0
    model = ptmc.load(_free(HEAVY_LIGHT + "torque drive at c = 1 N*m\n", write_model))
    results = model.simulate(0.01, backend=backend, dt_out=0.005, rtol=1e-10, atol=1e-12)
    J = Jb + Jc
    W = math.sqrt(k * J / (Jb * Jc))
    t = results["time"]
    want = tau * t / J + tau * Jb / (J * Jc * W) * np.sin(W * t)
    np.testing.assert_allclose(results["c.w"], want, rtol=1e-6, atol=1e-9)
    # momentum: J_b ω_b + J_c ω_c = τ t (a linear invariant, kept by Runge-Kutta)
    np.testing.assert_allclose(Jb * results["b.w"] + Jc * results["c.w"], tau * t,
                               rtol=1e-9, atol=1e-15)


def test_mass_pivots_are_scale_invariant():
    heavy_light = np.diag([1e10, 1e-3])
    assert mass_pivots(heavy_light[None])[0] == -1
    assert mass_pivots((heavy_light * 1e-290)[None])[0] == -1
    # the old rule (eigenvalues against 1e-12 of the largest) rejected exactly this
    assert np.linalg.eigvalsh(heavy_light).min() <= 1e-12 * 1e10
    batch = np.array([heavy_light, [[1.0, 1.0], [1.0, 1.0]], [[1.0, 0.0], [0.0, 0.0]],
                      [[2.0, 0.0], [0.0, -1.0]], [[np.nan, 0.0], [0.0, 1.0]]])
    assert mass_pivots(batch).tolist() == [-1, 1, 1, 1, 0]
    # a pivot just above the tolerance of its own diagonal entry passes, one below fails
    for factor, bad in ((4.0, -1), (0.25, 1)):
        x = math.sqrt(1 - factor * MASS_PIVOT_TOLERANCE)
        M = np.array([[1e8, x * 1e3], [x * 1e3, 1e-2]])
        assert mass_pivots(M[None])[0] == bad


def test_a_genuinely_ill_conditioned_mass_matrix_names_its_nodes(write_model):
    """A carrier 1e14 times heavier than sun and ring, in the coordinates sun and ring:
    their relative motion carries less than 1e-12 of their inertia there."""
    text = ("inertia sun J = 1e-5 kg*m^2\ninertia carrier J = 1e9 kg*m^2\n"
            "inertia ring J = 1e-5 kg*m^2\nplanetary p sun -- carrier -- ring zs = 30, zr = 90\n"
            "shaft s sun -- ground k = 1000 N*m/rad\n")
    result = run_ptmc("check", _free(text + "keep sun, ring\n", write_model, "kept.ptm"))
    assert result.returncode == 1
    first = result.stderr.splitlines()[0]
    assert first.endswith(":1:1: error: in state 'default' the mass matrix is singular or too "
                          "ill-conditioned for double precision: a motion of 'sun', 'ring' "
                          "carries less than 1e-12 of their inertia in the coordinates sun, "
                          "ring (other coordinates, chosen with 'keep', may resolve it)")
    # with the carrier as a coordinate the same model is fine
    assert run_ptmc("check", _free(text, write_model)).returncode == 0
