"""C backend: generated C99 against the Python backend; warnings, sanitizers, ABI, errors.

Every model is compiled once (module-level cache, in a private cache folder). Agreement is
checked per column relative to the column's largest |value|. Adaptive runs agree only
while both backends take the same steps: for stiff models (kHz modes) step-size control
at the stability limit is chaotic, so rounding-level differences give different, equally
valid step sequences; those models are compared with fixed-step RK4, where both backends
do the same arithmetic.

Models with events (clutches, brakes, one-way and dog clutches, couplings and schedules,
backlash) must give the same event log (elements, transitions, times to 1e-9 s) and rows.
The backends locate an event to 1e-12 s, where rounding decides on which side of the
crossing the bracket ends, so the integration restarts up to 1e-12 s apart; that is
harmless where step control is well conditioned (tight tolerances), but a backlash law
has kinks inside its contact mode (where the damper would pull: no event), which adaptive
steps cross with rounding-sensitive errors, so backlash models are compared with RK4 too.
"""

from __future__ import annotations

import functools
import math
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import ptmc
from ptmc.compiler.emit_c import emit_c
from ptmc.core.errors import (
    CompilerError,
    ConstraintError,
    IntegrationError,
    SimulationError,
    UsageError,
    ZenoError,
)
from ptmc.runtime.cbackend import compiler_command
from ptmc.runtime.cengine import engine_files
from ptmc.runtime.integrate import Options
from ptmc.runtime.results import Results, read_csv
from ptmc.runtime.simulate import PythonSystem, is_hybrid
from ptmc.runtime.simulate import simulate as simulate_python
from ptmc.simulation import build_c_library

from support import STDLIB, run_ptmc

HAVE_CC = shutil.which(compiler_command()[0]) is not None
needs_cc = pytest.mark.skipif(not HAVE_CC, reason="no C compiler (set CC)")
STRICT = ("-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2")
TIGHT = {"rtol": 1e-10, "atol": 1e-12}
# The stdlib models without events and those with events (compared by their event logs).
_STDLIB = {path: is_hybrid(ptmc.load(str(path)).compiled.module)
           for path in sorted(STDLIB.glob("*.ptm"))}
STDLIB_MODELS = [p for p, events in _STDLIB.items() if not events]
EVENT_MODELS = [p for p, events in _STDLIB.items() if events]

# Sources, tables, prescribed speed and angle, a gear onto a massless node, a lockable
# brake, a torque between nodes, derived parameters, probes with min/max/abs/atan2, and a
# description that tries to close comments and strings. Smooth between stops: the tables
# are of t, with their points at the ramps' edges (kinks elsewhere would make adaptive step
# control sensitive to rounding, see test_state_dependent_tables_agree_with_python).
FEATURES = r'''
model features "Features: */ end /* \" ??/ \\ %s"
param J1 = 0.1 kg*m^2          "first inertia"
param k1 = 1000 N*m/rad
param k2 = 2*k1                "follows k1"
param c1 = 0.5 N*m*s/rad
table profile = [0 s, 0 N*m; 0.1 s, 8 N*m; 0.3 s, 3 N*m; 1 s, 3 N*m]
map gain = [_, 0, 1; 0 s, 1, 2; 1 s, 2, 4]
inertia a J = J1, c = 0.02 N*m*s/rad
inertia b J = 0.2 kg*m^2
inertia hub                    "massless, removed by the gear"
inertia c J = 0.3 kg*m^2
inertia d J = 0.05 kg*m^2
inertia e J = 0.02 kg*m^2
shaft s1 a -- b k = k1, c = c1
gear g b -- hub ratio = 3
shaft s2 hub -- c k = k2, c = c1
spring s3 c -- d k = 500 N*m/rad
spring s4 d -- e k = 300 N*m/rad
coupling brake c -- ground
torque drive at a = profile(t) * gain(t, 0.5) + 2 N*m * sin(2*pi*7 Hz * t)
torque inner b -- c = 1 N*m * ramp(0.1 s, 0.3 s)
speed sp at d = 5 rad/s * ramp(0.05 s, 0.25 s) + 1 rad/s * sine(3 Hz)
angle an at e = 0.2 rad * sin(2*pi*4 Hz * t)
initial a w = 2 rad/s
state free: open brake
state braked: lock brake
probe te = max(a.phi, b.phi) - min(c.phi, abs(d.phi)) + atan2(a.w, 1 rad/s)
probe s1_twice = 2 * s1.tau
'''

# A state-dependent table (kinks where a.w crosses its points) and a map of the state.
KINKS = '''
model kinks "State-dependent tables"
table drag = [0 rad/s, 0 N*m; 10 rad/s, -1 N*m; 50 rad/s, -3 N*m]
map eng = [_, 0, 1; 0 rpm, 0 N*m, 50 N*m; 3000 rpm, 10 N*m, 90 N*m]
inertia a J = 0.1 kg*m^2
inertia b J = 0.2 kg*m^2
shaft s a -- b k = 2000 N*m/rad, c = 1 N*m*s/rad
torque drive at a = eng(a.w, ramp(0 s, 0.3 s)) + drag(a.w) + drag(b.w - a.w)
'''


# A planetary set (Willis row) between clutch and brake: one to three active rows, and a
# state that locks the whole set.
PLANETARY = """
model planet "Planetary shift"
inertia engine J = 0.2 kg*m^2
inertia sun J = 0.01 kg*m^2
inertia carrier J = 0.05 kg*m^2
inertia ring
inertia wheel J = 1.5 kg*m^2
shaft input engine -- sun k = 3000 N*m/rad, c = 2 N*m*s/rad
planetary P sun -- carrier -- ring zs = 30, zr = 70, Jc = 0.02 kg*m^2, Jr = 0.03 kg*m^2
shaft output carrier -- wheel k = 8000 N*m/rad, c = 5 N*m*s/rad
coupling brake ring -- ground
coupling clutch sun -- carrier
torque drive at engine = 50 N*m * ramp(0 s, 0.1 s) + 5 N*m * sin(2*pi*9 Hz * t)
damper road wheel -- ground c = 4 N*m*s/rad
state first: lock brake
state direct: lock clutch
state free: open brake, clutch
state locked: lock brake, clutch
initial engine w = 10 rad/s
"""


# Hybrid elements, one model each (compared with the Python backend, see HYBRID_RUNS).
CLUTCH = """
model clutch "Two inertias joined by a clutch of constant capacity: slip, then lock"
inertia a J = 2 kg*m^2
inertia b J = 3 kg*m^2
clutch C a -- b  capacity = 5 N*m
initial a w = 10 rad/s
"""

BRAKE = """
model brake "A brake engaged by a ramp under a varying torque: slips, holds, slips, holds"
inertia a J = 0.2 kg*m^2
inertia b J = 0.3 kg*m^2
shaft s a -- b  k = 500 N*m/rad, c = 1 N*m*s/rad
brake B b -- ground  capacity = 30 N*m * ramp(0.1 s, 0.2 s), peak = 1.2
torque drive at a = 20 N*m * sin(2*pi*2 Hz * t) + 10 N*m
initial a w = 5 rad/s
initial b w = 5 rad/s
"""

ONE_WAY = """
model one_way "A freewheel driven back and forth: locks and overruns"
inertia a J = 0.2 kg*m^2
inertia b J = 0.5 kg*m^2
one_way F a -- b
damper load b -- ground  c = 0.5 N*m*s/rad
torque drive at a = 8 N*m * sin(2*pi*1.5 Hz * t)
"""

DOG = """
model dog "A dog clutch engaged and disengaged by schedules: impulsive locks"
inertia a J = 0.5 kg*m^2
inertia b J = 1.5 kg*m^2
dog D a -- b
shaft s b -- ground  k = 100 N*m/rad, c = 0.5 N*m*s/rad
torque drive at a = 2 N*m
initial a w = 20 rad/s
at 0.2 s: engage D
at 0.6 s: disengage D
at 0.8 s: engage D
"""

SYNC_DOG = """
model sync_dog "A synchronising dog clutch: armed at 0.1 s, it locks at equal speeds"
inertia a J = 0.5 kg*m^2
inertia b J = 1.5 kg*m^2
dog D a -- b  sync = 1
shaft s b -- ground  k = 100 N*m/rad, c = 0.5 N*m*s/rad
torque drive at a = -20 N*m
initial a w = 20 rad/s
at 0.1 s: engage D
"""

LASH = """
model lash "A shaft with backlash between a driven inertia and a damped one"
inertia a J = 0.01 kg*m^2
inertia b J = 0.05 kg*m^2
shaft s a -- b  k = 2000 N*m/rad, c = 0.5 N*m*s/rad, lash = 2 deg
damper load b -- ground  c = 0.2 N*m*s/rad
torque drive at a = 2 N*m * sin(2*pi*3 Hz * t)
"""

# Neither stuck (the drive exceeds the static 0.1 * 10 N*m) nor sliding (the sliding
# capacity, 10 N*m, exceeds the drive): it chatters.
CHATTER = """
model chatter "A brake whose friction rises steeply from a low static value"
table mu_w = [0 rad/s, 0.1; 1e-9 rad/s, 1]
inertia a J = 0.1 kg*m^2
brake br a -- ground  mu = mu_w, cgeo = 0.1 m, fn = 100 N
torque drive at a = 5 N*m
"""

# Every hybrid element and schedule kind in one model (warnings, sanitizers, modes).
ZOO = """
model zoo "Every hybrid element: clutch, lash, one-way, brake, dogs, coupling, schedules"
inertia e J = 0.2 kg*m^2
inertia f J = 0.1 kg*m^2
inertia g J = 0.3 kg*m^2
inertia h J = 0.15 kg*m^2
inertia i J = 0.05 kg*m^2
inertia k J = 0.1 kg*m^2
torque drive at e = 20 N*m * sin(2*pi*2 Hz * t) + 5 N*m
clutch c1 e -- f  capacity = 15 N*m * ramp(0.05 s, 0.15 s), peak = 1.2
shaft s1 f -- g  k = 800 N*m/rad, c = 0.5 N*m*s/rad, lash = 1 deg
one_way ow g -- h  capacity = 1 N*m
brake b1 h -- ground  capacity = 3 N*m * ramp(0.6 s, 0.7 s)
dog d h -- i
dog ds i -- k  sync = 1
coupling cp k -- ground
spring sk k -- ground  k = 50 N*m/rad
state run: open d, ds, cp
state held: lock d, cp; open ds
at 0.3 s: engage d
at 0.4 s: engage ds
at 0.8 s: disengage d
at 0.9 s: state held
initial e w = 3 rad/s
"""

# Degenerate models whose every size may be 0 (nodes, rows, parameters, outputs, hybrids,
# breakpoints): the generated C must still build strictly (C has no zero-size arrays).
DEGENERATE_MODELS = {
    "no_nodes": "model no_nodes\nparam a = 1\n",
    "empty": "model empty\n",
    "one_node": "model one_node\ninertia a J = 1 kg*m^2\n",
    "no_parameters": "model no_parameters\ninertia a J = 1 kg*m^2\n"
                     "inertia b J = 2 kg*m^2\nspring s a -- b k = 100 N*m/rad\n"
                     "initial a w = 1 rad/s\n",
    "massless_gear": "model massless_gear\ninertia a J = 1 kg*m^2\ninertia b\n"
                     "gear g a -- b ratio = 2\n",
}
HYBRID_MODELS = {"clutch": CLUTCH, "brake": BRAKE, "one_way": ONE_WAY, "dog": DOG,
                 "sync_dog": SYNC_DOG, "lash": LASH, "chatter": CHATTER, "zoo": ZOO}


@pytest.fixture(scope="module", autouse=True)
def private_cache(tmp_path_factory):
    """Compiled libraries and modules go to a fresh cache folder, so the build path runs."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("PTMC_CACHE_DIR", str(tmp_path_factory.mktemp("ptmc-cache")))
        yield


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("models")
    (folder / "features.ptm").write_text(FEATURES.lstrip())
    (folder / "kinks.ptm").write_text(KINKS.lstrip())
    (folder / "planet.ptm").write_text(PLANETARY.lstrip())
    for name, text in {**HYBRID_MODELS, **DEGENERATE_MODELS}.items():
        (folder / f"{name}.ptm").write_text(text.lstrip())
    for path in STDLIB_MODELS:  # each stdlib model driven by a torque at its first node
        first = ptmc.load(str(path)).equations.coordinates[0]
        (folder / f"driven_{path.stem}.ptm").write_text(
            f'model driven_{path.stem} "{path.stem}, driven"\n'
            f'include "stdlib:{path.name}"\n'
            f"torque ptmc_test_drive at {first} = 5 N*m * sin(2*pi*11 Hz * t) "
            f"+ 2 N*m * ramp(0.02 s, 0.06 s)\n")
    return folder


@functools.cache
def load(path: str) -> ptmc.Model:
    """One Model per file for the whole module: each compiles its C once."""
    return ptmc.load(path)


def assert_agree(a: Results, b: Results, tol: float, time_tol: float = 0.0) -> float:
    """Same layout; every column and energy within tol of its largest |value| (energies
    relative to the largest energy), times within time_tol [s] (event rows). Returns the
    worst relative difference."""
    assert (a.model, a.nodes, a.elements, a.probes, a.batch) == (
        b.model, b.nodes, b.elements, b.probes, b.batch)
    assert list(a.columns) == list(b.columns) and a.units == b.units
    assert list(a.energies) == list(b.energies)
    assert a.parameters.keys() == b.parameters.keys()
    for name, value in a.parameters.items():
        np.testing.assert_array_equal(value, b.parameters[name])
    assert a.metadata.keys() == b.metadata.keys()
    assert a.time.shape == b.time.shape
    assert np.max(np.abs(a.time - b.time)) <= time_tol
    worst = 0.0
    energy_scale = max(np.max(np.abs(v)) for v in a.energies.values())
    pairs = [(name, a[name], b[name], np.max(np.abs(a[name]))) for name in a.columns]
    pairs += [(f"energy.{k}", v, b.energies[k], energy_scale) for k, v in a.energies.items()]
    for name, x, y, scale in pairs:
        assert x.shape == y.shape, name
        difference = float(np.max(np.abs(x - y))) / (scale or 1.0)
        assert difference <= tol, f"{name}: {difference:.3g} > {tol:g}"
        worst = max(worst, difference)
    return worst


def both(model: ptmc.Model, t_end: float, **options) -> tuple[Results, Results]:
    return (model.simulate(t_end, backend="python", **options),
            model.simulate(t_end, backend="c", **options))


@functools.cache
def simulated(path: str, backend: str, t_end: float, **options) -> Results:
    """A run shared by the tests that need the same one (do not modify the result)."""
    return load(path).simulate(t_end, backend=backend, **options)


def highest_frequency(model: ptmc.Model) -> float:
    """The highest natural frequency over the model's states [Hz]."""
    return max((m.natural_frequency_hz for s in model.states for m in model.modes(s)),
               default=1.0)


# --- agreement with the Python backend ------------------------------------------------


@needs_cc
@pytest.mark.parametrize("path", STDLIB_MODELS, ids=lambda p: p.stem)
def test_stdlib_models_agree_with_python(path):
    model = load(str(path))
    for state in model.states:
        a, b = (simulated(str(path), backend, 0.5, dt_out=1e-3, state=state, **TIGHT)
                for backend in ("python", "c"))
        assert_agree(a, b, 1e-10)
        assert b.backend == "c" and b.metadata["steps"] == a.metadata["steps"]


@needs_cc
@pytest.mark.parametrize("stem", [p.stem for p in STDLIB_MODELS])
def test_driven_stdlib_models_agree_with_python(model_dir, stem):
    """Each stdlib model with a torque source, in every state: adaptive where its modes
    are slow enough for the run to be accuracy-limited, fixed-step RK4 always."""
    model = load(str(model_dir / f"driven_{stem}.ptm"))
    top = highest_frequency(model)
    dt = min(1e-3, 0.25 / (2 * math.pi * top))
    t_end = min(0.5, 1000 * dt)
    for state in model.states:
        if top < 500:
            a, b = both(model, 0.5, dt_out=1e-3, state=state, **TIGHT)
            assert_agree(a, b, 1e-10)
            assert a.metadata["steps"] == b.metadata["steps"]
        a, b = both(model, t_end, dt_out=t_end / 200, state=state, method="rk4", dt=dt)
        assert_agree(a, b, 1e-10)
        assert a.metadata == b.metadata


@needs_cc
@pytest.mark.parametrize("state", ["free", "braked"])
def test_features_agree_with_python(model_dir, state):
    model = load(str(model_dir / "features.ptm"))
    a, b = both(model, 0.4, dt_out=1e-3, state=state, **TIGHT)
    assert_agree(a, b, 1e-10)
    assert a.metadata == {**b.metadata}
    a, b = both(model, 0.3, dt_out=0.01, state=state, method="rk4", dt=5e-4)
    assert_agree(a, b, 1e-10)


@needs_cc
def test_planetary_states_agree_with_python(model_dir):
    model = load(str(model_dir / "planet.ptm"))
    for state in model.states:
        a, b = both(model, 0.15, dt_out=1e-3, state=state, **TIGHT)
        assert_agree(a, b, 1e-10)


@needs_cc
def test_state_dependent_tables_agree_with_python(model_dir):
    """Kinks in the state make step-size control sensitive to rounding: the backends take
    slightly different steps, so agreement is at the level of the integration error."""
    model = load(str(model_dir / "kinks.ptm"))
    a, b = both(model, 0.3, dt_out=1e-3, **TIGHT)
    assert_agree(a, b, 1e-6)
    a, b = both(model, 0.3, dt_out=0.01, method="rk4", dt=5e-4)
    assert_agree(a, b, 1e-10)


def _all_models(model_dir: Path) -> list[Path]:
    return [*STDLIB_MODELS, *EVENT_MODELS, *(model_dir / f"{name}.ptm" for name in (
        "features", "kinks", "planet", "zoo", "chatter"))]


def _random_modes(module, rng) -> np.ndarray:
    """A valid mode index for every hybrid element of a module (its modes are the slice
    MODE_START[i]:MODE_START[i + 1] of the mode table)."""
    counts = np.diff(module.MODE_START)
    return np.array([float(rng.integers(n)) for n in counts])


@needs_cc
def test_right_hand_sides_agree_at_random_states(model_dir):
    """The C rhs against the Python one at random (t, y), in each state's modes and in
    random modes of the hybrid elements: equal to rounding."""
    rng = np.random.default_rng(7)
    for path in _all_models(model_dir):
        model = load(str(path))
        module, library = model.compiled.module, model.compiled.c_library
        p = np.array([module.DEFAULTS], dtype=float)
        for index, state in enumerate(model.states):
            system = PythonSystem(module, p, state)
            ys = rng.normal(scale=3.0, size=(40, system.size))
            ts = rng.uniform(0, 0.5, size=40)
            modes = [None] * 20 + [_random_modes(module, rng) for _ in range(20)]
            want, got = [], []
            for t, y, m in zip(ts, ys, modes, strict=True):
                try:
                    if m is not None:
                        system.set_modes(m)
                    want.append(system.rhs(np.array([0]), np.array([t]), y[None])[0])
                except ConstraintError:  # these random modes tie the drive up (two gears
                    with pytest.raises(SimulationError, match="tie-up"):  # engaged): so must C
                        library.rhs(p[0], index, t, y, modes=m)
                    continue
                got.append(library.rhs(p[0], index, t, y, modes=m))
            assert len(want) >= 20, (path.stem, state)
            want, got = np.array(want), np.array(got)
            scale = np.maximum(np.max(np.abs(want), axis=0), 1e-300)
            assert np.max(np.abs(got - want) / scale) <= 1e-12, (path.stem, state)


@needs_cc
def test_one_system_switches_between_many_configurations(model_dir):
    """One C system through 40 mode sets of the zoo's six lockable elements, twice: more
    configurations than its cache holds (evicted ones are rebuilt), each rhs equal to the
    Python one."""
    model = load(str(model_dir / "zoo.ptm"))
    module, library = model.compiled.module, model.compiled.c_library
    p = np.array([module.DEFAULTS], dtype=float)
    rng = np.random.default_rng(3)
    sets = [_random_modes(module, rng) for _ in range(40)]
    assert len({tuple(m) for m in sets}) > 16
    python = PythonSystem(module, p, model.states[0])
    y = rng.normal(size=python.size)
    with library.system(p[0], 0) as system:
        for m in sets + sets:
            python.set_modes(m)
            system.set_modes(m)
            want = python.rhs(np.array([0]), np.array([0.3]), y[None])[0]
            scale = np.maximum(np.abs(want), 1e-300)
            assert np.max(np.abs(system.rhs(0.3, y) - want) / scale) <= 1e-12
        with pytest.raises(SimulationError, match="is not one of its"):
            system.set_modes(np.full(module.N_HYBRID, 7.0))


@needs_cc
def test_batch_equals_looped_single_runs():
    model = load(str(STDLIB / "modelica_first.ptm"))
    k = np.array([4e3, 1e4, 2.5e4])
    batch = model.simulate(0.3, backend="c", params={"k_spring": k}, **TIGHT)
    assert batch.batch and batch["inertia3.w"].shape == (3, len(batch.time))
    for i, value in enumerate(k):
        single = model.simulate(0.3, backend="c", params={"k_spring": value}, **TIGHT)
        for name in single.columns:
            np.testing.assert_array_equal(batch[name][i], single[name])
        for name in single.energies:
            np.testing.assert_array_equal(batch.energies[name][i], single.energies[name])
        for key in ("steps", "rejected", "evaluations"):
            assert batch.metadata[key][i] == single.metadata[key]
    python = model.simulate(0.3, backend="python", params={"k_spring": k}, **TIGHT)
    for i in range(3):
        assert_agree(python.member(i), batch.member(i), 1e-10)
    assert batch.metadata["steps"].dtype == python.metadata["steps"].dtype


# --- events -------------------------------------------------------------------------------

# How each stdlib model with events is compared: t_end [s] and the run's options.
EVENT_RUNS = {
    "modelica_coupled_clutches": (1.5, {"dt_out": 0.01, **TIGHT}),
    # the 1-2 upshift moved from 1 s to 0.2 s
    "at_shift_planetary": (0.6, {"dt_out": 0.005, "params": {"t_shift": 0.2}, **TIGHT}),
    # backlash: kinks inside the contact mode (module docstring)
    "modelica_backlash": (1.0, {"dt_out": 0.01, "method": "rk4", "dt": 1e-3}),
    # kHz mesh modes and mesh backlash: RK4 below the stability limit
    "seed001_ptu": (0.02, {"dt_out": 5e-4, "method": "rk4", "dt": 5e-5}),
    # the same PTU with its mesh stiffness varying over the mesh cycle: contact at 17 ms
    "seed001_ptu_te": (0.03, {"dt_out": 5e-4, "method": "rk4", "dt": 5e-5}),
    # the 1-2 shift at 1.05 s, the clutch closing again from 1.5 s
    "manual_gearbox_synchro": (2.0, {"dt_out": 0.01, **TIGHT}),
    # the launch clutch slipping from 0.3 s and locking at about 1.18 s
    "vehicle_launch": (1.5, {"dt_out": 0.01, **TIGHT}),
    # the 2-3 upshift moved from 0.5 s to 0.1 s
    "seed000_at_shift": (0.5, {"dt_out": 0.005, "params": {"t_shift": 0.1}, **TIGHT}),
    # the clutch change moved from 5.5 s to 0.1 s; RK4 as the seed (film modes near 500 Hz)
    # the regime change moved from 2 s to 0.05 s (the HVC still waits for synchronism)
    "seed000_cvt": (0.15, {"dt_out": 0.005, "params": {"t_rc": 0.05}, "method": "rk4",
                           "dt": 4e-4}),
    "seed003_htcvt": (0.35, {"dt_out": 0.005, "params": {"t_change": 0.1}, "method": "rk4",
                             "dt": 4e-4}),
}


def event_run(model: ptmc.Model, stem: str) -> tuple[float, dict]:
    """EVENT_RUNS[stem], or for a model added since: RK4 at a quarter of the fastest
    mode's period over 300 steps."""
    if stem in EVENT_RUNS:
        return EVENT_RUNS[stem]
    dt = min(1e-3, 0.25 / (2 * math.pi * highest_frequency(model)))
    return 300 * dt, {"dt_out": 15 * dt, "method": "rk4", "dt": dt}


def assert_same_events(a: Results, b: Results, tol: float = 1e-9) -> float:
    """The same log (elements, transitions) at times within tol [s]; returns the largest
    time difference."""
    assert [e[1:] for e in a.events] == [e[1:] for e in b.events]
    return max((abs(x[0] - y[0]) for x, y in zip(a.events, b.events, strict=True)),
               default=0.0)


def assert_hybrid_agree(a: Results, b: Results) -> float:
    """Events to 1e-9 s, every column within 1e-8 of its largest |value|."""
    worst = assert_same_events(a, b)
    assert worst <= 1e-9, f"event times differ by {worst:.3g} s"
    return assert_agree(a, b, 1e-8, time_tol=1e-9)


@needs_cc
@pytest.mark.parametrize("path", EVENT_MODELS, ids=lambda p: p.stem)
def test_stdlib_models_with_events_agree_with_python(path):
    model = load(str(path))
    t_end, options = event_run(model, path.stem)
    a, b = both(model, t_end, **options)
    assert a.events, "the comparison should see events"
    assert_hybrid_agree(a, b)
    if options.get("method") == "rk4":
        assert a.metadata == b.metadata


@needs_cc
def test_the_ptu_thesis_run_in_c():
    """seed001_ptu over the thesis' 15 s: connected, dog opened at 5 s (the PTU coasts down
    with its mesh held on the drive flank), re-engaged at 10 s; the mesh never passes
    through its backlash, and the connected steady state is the statics of the chain."""
    model = load(str(STDLIB / "seed001_ptu.ptm"))
    r = model.simulate(15.0, backend="c", dt_out=0.01)
    assert [e for e in r.events if e[1] == "connect"] == [
        (5.0, "connect", "engaged", "disengaged"), (10.0, "connect", "disengaged", "engaged")]
    p = {name: float(v) for name, v in r.parameters.items()}
    half = p["lash"] / 2
    assert np.all(r["te"] >= -half - 1e-12) and np.max(r["te"]) <= half + 2e-5
    w_drive, c = p["w_drive"], p["c_inertia"]
    for t in (4.9, 14.9):  # connected, steady
        k = np.flatnonzero(np.abs(r.time - t) <= 1e-9)[0]
        assert r["input.w"][k] == pytest.approx(w_drive, rel=1e-9)
        ratio = p["r_ring"] / p["r_pinion"]
        assert r["pinion.w"][k] == pytest.approx(ratio * w_drive, rel=1e-4)
        # the mesh carries the load and the pinion-side viscous losses; the tube that
        # torque reflected to the ring plus the ring's own loss
        mesh = p["load"] + c * (r["pinion.w"][k] + r["flange.w"][k])
        assert r["hypoid.tau"][k] == pytest.approx(mesh, rel=1e-4)
        assert r["tube.tau"][k] == pytest.approx(mesh * ratio + c * r["ring.w"][k], rel=1e-4)
        force = mesh / p["r_pinion"]
        assert r["te"][k] == pytest.approx(half + force / p["k_mesh"], rel=1e-4)
    coasting = (r.time > 9.0) & (r.time < 10.0)
    assert np.max(np.abs(r["ring.w"][coasting])) < 1e-6 * w_drive
    assert r["flange_load.tau"][coasting].max() == 0.0  # the load acts only while engaged


# Each hybrid element's model (HYBRID_MODELS) and how it is compared.
HYBRID_RUNS = {
    "clutch": (3.0, {"dt_out": 0.1, **TIGHT}),
    "brake": (0.75, {"dt_out": 0.01, **TIGHT}),
    "one_way": (1.0, {"dt_out": 0.01, **TIGHT}),
    "dog": (1.0, {"dt_out": 0.01, **TIGHT}),
    "sync_dog": (1.0, {"dt_out": 0.01, **TIGHT}),
    "lash": (0.4, {"dt_out": 0.01, "method": "rk4", "dt": 5e-4}),
}


@functools.cache
def hybrid_pair(folder: Path, name: str) -> tuple[Results, Results]:
    t_end, options = HYBRID_RUNS[name]
    return both(load(str(folder / f"{name}.ptm")), t_end, **options)


@needs_cc
@pytest.mark.parametrize("name", list(HYBRID_RUNS))
def test_hybrid_elements_agree_with_python(model_dir, name):
    a, b = hybrid_pair(model_dir, name)
    assert_hybrid_agree(a, b)
    transitions = {(e[1], e[2], e[3]) for e in b.events}
    want = {"clutch": {("C", "backward", "stuck")},
            "brake": {("B", "free", "backward"), ("B", "backward", "stuck"),
                      ("B", "stuck", "backward")},
            "one_way": {("F", "stuck", "free"), ("F", "free", "stuck")},
            "dog": {("D", "disengaged", "engaged"), ("D", "engaged", "disengaged")},
            "sync_dog": {("D", "disengaged", "armed"), ("D", "armed", "engaged")},
            "lash": {("s", "gap", "contact"), ("s", "contact", "gap")}}[name]
    assert transitions == want
    # the energy balance holds in C: input = kinetic + potential + dissipated (from 0),
    # and the hybrid elements' shares are part of the dissipated energy
    e = b.energies
    balance = e["input"] - (e["kinetic"] - e["kinetic"][0]) - e["potential"] - e["dissipated"]
    scale = max(np.max(np.abs(v)) for v in e.values())
    accuracy = 1e-4 if HYBRID_RUNS[name][1].get("method") == "rk4" else 1e-7
    assert np.max(np.abs(balance)) <= accuracy * scale
    parts = sum(v for k, v in e.items() if k.startswith("dissipated."))
    assert np.all(e["dissipated"] - parts >= -1e-9 * scale)
    if name == "clutch":  # nothing else dissipates
        assert np.max(np.abs(e["dissipated"] - parts)) <= 1e-9 * scale


@needs_cc
def test_clutch_locks_at_the_closed_form_time(model_dir):
    _, b = hybrid_pair(model_dir, "clutch")
    (event,) = b.events
    t_lock = 10.0 / (5.0 * (1 / 2 + 1 / 3))
    assert event[0] == pytest.approx(t_lock, rel=1e-9)
    assert b.energies["dissipated.C"][-1] == pytest.approx(0.5 * 1.2 * 10.0**2, rel=1e-9)


@needs_cc
def test_dog_engagement_is_impulsive_and_momentum_conserving(model_dir):
    a, b = hybrid_pair(model_dir, "dog")
    for r in (a, b):
        assert [e[0] for e in r.events] == [0.2, 0.6, 0.8]
        loss = 0.0
        for t in (0.2, 0.8):  # the rows before and after each engagement
            before, after = np.flatnonzero(r.time == t)[:2]
            momentum = [0.5 * r["a.w"][k] + 1.5 * r["b.w"][k] for k in (before, after)]
            assert momentum[1] == pytest.approx(momentum[0], rel=1e-12, abs=1e-12)
            assert r["a.w"][after] == r["b.w"][after]
            kinetic = r.energies["kinetic"]
            step = r.energies["dissipated.D"][after] - r.energies["dissipated.D"][before]
            assert step == pytest.approx(kinetic[before] - kinetic[after], rel=1e-12)
            loss += step
        assert r.energies["dissipated.D"][-1] == pytest.approx(loss, rel=1e-12)
    assert b.energies["dissipated.D"][-1] == pytest.approx(a.energies["dissipated.D"][-1],
                                                           rel=1e-12)


@needs_cc
def test_synchronising_dog_locks_without_loss(model_dir):
    _, b = hybrid_pair(model_dir, "sync_dog")
    armed, event = b.events
    assert armed[0] == 0.1 and armed[2:] == ("disengaged", "armed")
    assert event[0] == pytest.approx(0.5, rel=1e-9)  # a: 20 rad/s − 40 rad/s² · t
    assert abs(b.energies["dissipated.D"][-1]) <= 1e-9


@needs_cc
def test_a_chattering_brake_is_a_zeno_error_in_both_backends(model_dir):
    model = load(str(model_dir / "chatter.ptm"))
    messages = []
    for backend in ("python", "c"):
        with pytest.raises(ZenoError) as info:
            model.simulate(0.1, backend=backend)
        assert isinstance(info.value, SimulationError) and info.value.element == "br"
        messages.append(str(info.value))
    pattern = (r"element 'br' chatters: 101 mode changes within 1e-06 s up to t = "
               r"([0-9.e+-]+) s \(Zeno behaviour\)")
    times = [float(re.fullmatch(pattern, m).group(1)) for m in messages]
    # the chattering itself is chaotic: where it gives up agrees to a few digits
    assert times[1] == pytest.approx(times[0], rel=1e-3)


@needs_cc
def test_batch_of_a_hybrid_model_keeps_grid_rows_and_event_logs():
    model = load(str(STDLIB / "modelica_coupled_clutches.ptm"))
    mu = np.array([0.5, 0.4])
    a, b = (model.simulate(1.5, backend=backend, dt_out=0.01, params={"mu": mu}, **TIGHT)
            for backend in ("python", "c"))
    assert_agree(a, b, 1e-8)
    grid = np.round(np.arange(151) * 0.01, 12)
    np.testing.assert_allclose(b.time, grid, rtol=0, atol=1e-12)
    for k in range(2):
        logs = a.metadata["events"][k], b.metadata["events"][k]
        assert [e[1:] for e in logs[0]] == [e[1:] for e in logs[1]]
        assert max(abs(x[0] - y[0]) for x, y in zip(*logs, strict=True)) <= 1e-9
    single = model.simulate(1.5, backend="c", dt_out=0.01, params={"mu": 0.4}, **TIGHT)
    assert single.events == b.metadata["events"][1]
    on_grid = [np.flatnonzero(np.abs(single.time - t) <= 1e-12)[-1] for t in b.time]
    np.testing.assert_array_equal(b["J3.w"][1], single["J3.w"][on_grid])


@needs_cc
def test_hybrid_errors_match_the_python_backend(write_model):
    """Set-up errors of a model with events are raised member by member, as in Python
    (each member configured alone: parameter set 0)."""
    text = ("param Ja = 1 kg*m^2\ninertia a J = Ja\ninertia m J = 1 kg*m^2\n"
            "clutch C a -- m capacity = 1 N*m\nspring s m -- ground k = 1 N*m/rad\n")
    model = ptmc.load(str(write_model(text, "clutch.ptm")))
    message = _both_raise(model, SimulationError, params={"Ja": 0.0})
    assert "parameter set 0 is singular (coordinates a, m)" in message
    assert _both_raise(model, SimulationError, params={"Ja": np.array([1.0, 0.0])}) == message


# --- the generated C itself --------------------------------------------------------------


def _emit(model: ptmc.Model, folder: Path) -> Path:
    for name, text in model.emit("c").items():
        (folder / name).write_text(text)
    return folder / f"{model.name}.c"


def _compile(args: list[str], cwd: Path) -> subprocess.Popen:
    return subprocess.Popen([*compiler_command(), *args], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


@pytest.fixture(scope="module")
def builds(model_dir, tmp_path_factory) -> dict[str, tuple[Path, str]]:
    """Every model (every stdlib model among them) and the degenerate ones compiled with
    -std=c99 -pedantic -Wall -Wextra -Werror, as a program (name → (program, compiler
    output)) and as a shared library (lib<name>), two at a time."""
    folder = tmp_path_factory.mktemp("build")
    jobs = []
    for path in [*_all_models(model_dir), *(model_dir / f"{n}.ptm" for n in DEGENERATE_MODELS)]:
        stem = _emit(load(str(path)), folder).stem
        jobs.append((stem, [*STRICT, "-o", stem, f"{stem}.c", "ptmc_engine.o", "-lm"]))
        jobs.append((f"lib{stem}", [*STRICT, "-shared", "-fPIC", "-DPTMC_NO_MAIN", "-o",
                                    f"lib{stem}.so", f"{stem}.c", "ptmc_engine.o", "-lm"]))
    # The engine once, as strictly (position-independent, for the libraries too).
    engine = _compile([*STRICT, "-fPIC", "-c", "-o", "ptmc_engine.o", "ptmc_engine.c"], folder)
    output, _ = engine.communicate(timeout=300)
    out = {"ptmc_engine": (folder / "ptmc_engine.o",
                           output if engine.returncode == 0 else output or "failed")}
    for start in range(0, len(jobs), 2):
        running = [(name, _compile(args, folder)) for name, args in jobs[start:start + 2]]
        for name, proc in running:
            output, _ = proc.communicate(timeout=300)
            out[name] = (folder / name, output if proc.returncode == 0 else output or "failed")
    return out


@needs_cc
def test_generated_c_compiles_without_warnings(builds):
    """Every model, as a program and as a shared library."""
    assert {p.stem for p in STDLIB.glob("*.ptm")} | set(DEGENERATE_MODELS) <= set(builds)
    for name, (_, output) in builds.items():
        assert not output, f"{name}:\n{output}"


@needs_cc
def test_degenerate_programs_run(builds):
    """A model with nothing to integrate still builds; its program prints its grid."""
    run = _run(_program(builds, "one_node"), "--t-end", "1", "--dt-out", "0.5")
    assert run.returncode == 0, run.stderr
    assert run.stdout.splitlines() == ["time,a.phi,a.w", "0.0,0.0,0.0", "0.5,0.0,0.0",
                                       "1.0,0.0,0.0"]
    run = _run(_program(builds, "no_nodes"), "--t-end", "1", "--dt-out", "0.5")
    assert run.returncode == 0, run.stderr
    assert run.stdout.splitlines() == ["time", "0.0", "0.5", "1.0"]


def _program(builds, name: str) -> Path:
    program, output = builds[name]
    assert not output, output
    return program


def _run(program: Path, *args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([str(program), *args], capture_output=True, text=True, timeout=120,
                          env=env)


def _csv_columns(text: str, folder: Path) -> dict[str, np.ndarray]:
    path = folder / "out.csv"
    path.write_text(text)
    return read_csv(path)


@needs_cc
def test_standalone_program_writes_the_csv_of_to_csv(model_dir, builds, tmp_path):
    program = _program(builds, "modelica_first")
    run = _run(program, "--t-end", "0.5", "--dt-out", "0.001", "--rtol", "1e-10",
               "--atol", "1e-12", "--state", "default")
    assert run.returncode == 0 and not run.stderr, run.stderr
    want = simulated(str(STDLIB / "modelica_first.ptm"), "python", 0.5, dt_out=1e-3,
                     state="default", **TIGHT).to_csv()
    assert run.stdout.splitlines()[0] == want.splitlines()[0]
    _assert_same_table(_csv_columns(run.stdout, tmp_path), _csv_columns(want, tmp_path))

    # derived parameters follow an override; states, rk4 and energies by option
    features = load(str(model_dir / "features.ptm"))
    program = _program(builds, "features")
    run = _run(program, "--t-end", "0.3", "--dt-out", "0.01", "--state", "braked",
               "--method", "rk4", "--dt", "2e-4", "-p", "k1=1500", "--energies")
    assert run.returncode == 0, run.stderr
    want = features.simulate(0.3, backend="python", dt_out=0.01, state="braked",
                             method="rk4", dt=2e-4, params={"k1": 1500.0}).to_csv(
                                 energies=True)
    assert run.stdout.splitlines()[0] == want.splitlines()[0]
    _assert_same_table(_csv_columns(run.stdout, tmp_path), _csv_columns(want, tmp_path))


@needs_cc
def test_standalone_program_writes_event_rows_and_the_event_log(builds, tmp_path):
    """Coupled clutches: the CSV with its event rows and per-element energies, and the
    --events file, as Results.to_csv(energies=True) and Results.events_csv()."""
    program = _program(builds, "modelica_coupled_clutches")
    events = tmp_path / "events.csv"
    run = _run(program, "--t-end", "1.5", "--dt-out", "0.01", "--rtol", "1e-10", "--atol",
               "1e-12", "--energies", "--events", str(events))
    assert run.returncode == 0 and not run.stderr, run.stderr
    want = simulated(str(STDLIB / "modelica_coupled_clutches.ptm"), "python", 1.5,
                     dt_out=0.01, **TIGHT)
    text = want.to_csv(energies=True)
    assert run.stdout.splitlines()[0] == text.splitlines()[0]
    assert "energy.dissipated.clutch3" in text.splitlines()[0]
    _assert_same_table(_csv_columns(run.stdout, tmp_path), _csv_columns(text, tmp_path),
                       tol=1e-8, time_tol=1e-9)
    got_lines = events.read_text().splitlines()
    want_lines = want.events_csv().splitlines()
    assert got_lines[0] == want_lines[0] == "time,element,from,to"
    assert len(got_lines) == len(want_lines) == 1 + len(want.events)
    for got, line in zip(got_lines[1:], want_lines[1:], strict=True):
        (t_got, *rest_got), (t_want, *rest_want) = got.split(","), line.split(",")
        assert rest_got == rest_want and abs(float(t_got) - float(t_want)) <= 1e-9
    run = _run(program, "--t-end", "0.1", "--events", str(tmp_path / "no" / "such.csv"))
    assert run.returncode == 1 and "cannot write the event log" in run.stderr


def _assert_same_table(got: dict[str, np.ndarray], want: dict[str, np.ndarray],
                       tol: float = 1e-10, time_tol: float = 0.0) -> None:
    assert list(got) == list(want)
    energies = [k for k in want if k.startswith("energy.")]
    energy_scale = max((np.max(np.abs(want[k])) for k in energies), default=1.0)
    assert got["time"].shape == want["time"].shape
    assert np.max(np.abs(got["time"] - want["time"])) <= max(time_tol, 1e-10 * want["time"][-1])
    for name, values in want.items():
        scale = energy_scale if name in energies else np.max(np.abs(values)) or 1.0
        assert np.max(np.abs(got[name] - values)) <= tol * scale, name


@needs_cc
def test_standalone_program_usage_errors(builds):
    program = _program(builds, "seed000_manual_3dof")
    assert _run(program, "--help").returncode == 0
    for args, words in ((["--dt-out", "0.1"], "--t-end"),
                        (["--t-end", "1", "-p", "nope=1"], "no parameter 'nope'"),
                        (["--t-end", "1", "-p", "k2=abc"], "finite SI number"),
                        (["--t-end", "1", "--state", "fourth"], "no state 'fourth'"),
                        (["--t-end", "1", "--method", "rk4"], "--dt"),
                        (["--t-end", "x"], "expects a number")):
        run = _run(program, *args)
        assert run.returncode == 2 and words in run.stderr and not run.stdout, args
    run = _run(program, "--t-end", "1", "-p", "J2=0")
    assert run.returncode == 1 and "singular" in run.stderr


USER_PROGRAM = r"""
#include <stdio.h>
#include "modelica_first.h"
#include "seed000_manual_3dof.h"

/* Two generated models in one program, through their public ABI only. */
int main(void)
{
    const ptmc_modelica_first_model_info *info = ptmc_modelica_first_info();
    double p[PTMC_MODELICA_FIRST_N_PARAMETERS], y[PTMC_MODELICA_FIRST_STATE_SIZE];
    double dy[PTMC_MODELICA_FIRST_STATE_SIZE], row[PTMC_MODELICA_FIRST_N_COLUMNS];
    double q[PTMC_SEED000_MANUAL_3DOF_N_PARAMETERS];
    char message[PTMC_MESSAGE_SIZE];
    ptmc_modelica_first_result *r = NULL;
    ptmc_seed000_manual_3dof_result *s = NULL;
    ptmc_modelica_first_system *system;
    int k, status;
    for (k = 0; k < info->n_parameters; ++k)
        p[k] = info->defaults[k];
    ptmc_modelica_first_derive(p, NULL);
    status = ptmc_modelica_first_simulate(p, 0.2, 0.1, PTMC_DOPRI5, 1e-8, 1e-10, 0.0, 0, 0, &r);
    if (status != PTMC_OK || r->rows != 3 || r->columns != info->n_columns)
        return 1;
    /* row 2 (t = 0.2), the column of inertia1.w: after time and the n angles */
    printf("%s %ld %.17g\n", info->model, r->steps,
           r->data[2 * r->columns + 1 + info->n_coordinates]);
    ptmc_modelica_first_free_result(r);
    system = ptmc_modelica_first_system_new(p, 0, &status, message, sizeof message);
    if (system == NULL || ptmc_modelica_first_initial_state(system, y, message,
                                                            sizeof message) != PTMC_OK)
        return 2;
    ptmc_modelica_first_rhs(system, 0.01, y, dy);
    ptmc_modelica_first_outputs(system, 0.01, y, row);
    ptmc_modelica_first_project(system, 0.01, y);
    printf("rhs %.17g\n", dy[info->n_coordinates]);
    ptmc_modelica_first_system_free(system);
    for (k = 0; k < ptmc_seed000_manual_3dof_info()->n_parameters; ++k)
        q[k] = ptmc_seed000_manual_3dof_info()->defaults[k];
    q[1] = 0.0; /* J2 = 0: the gearbox becomes massless */
    status = ptmc_seed000_manual_3dof_simulate(q, 0.1, 0.0, PTMC_RK4, 0, 0, 1e-3, 0, 0, &s);
    printf("%d %s\n", status, s->message);
    ptmc_seed000_manual_3dof_free_result(s);
    return status == PTMC_ERROR_SINGULAR_MASS ? 0 : 3;
}
"""


@needs_cc
def test_two_models_link_into_one_program(tmp_path):
    """The ABI from C: prefixed public names, static internals, so models link together."""
    first = load(str(STDLIB / "modelica_first.ptm"))
    _emit(first, tmp_path)
    _emit(load(str(STDLIB / "seed000_manual_3dof.ptm")), tmp_path)
    (tmp_path / "user.c").write_text(USER_PROGRAM)
    proc = _compile([*STRICT, "-DPTMC_NO_MAIN", "-o", "user", "user.c", "modelica_first.c",
                     "seed000_manual_3dof.c", "ptmc_engine.c", "-lm"], tmp_path)
    output, _ = proc.communicate(timeout=300)
    assert proc.returncode == 0 and not output, output
    run = _run(tmp_path / "user")
    assert run.returncode == 0, run.stdout + run.stderr
    lines = run.stdout.splitlines()
    want = first.simulate(0.2, backend="python", dt_out=0.1, rtol=1e-8, atol=1e-10)
    name, steps, value = lines[0].split()
    assert name == "modelica_first" and int(steps) == want.metadata["steps"]
    assert float(value) == pytest.approx(want["inertia1.w"][2], rel=1e-10, abs=1e-12)
    assert lines[2].startswith("4 in state 'default' the mass matrix of parameter set 0")


@needs_cc
def test_sanitizers_find_nothing(model_dir, tmp_path):
    """ASan and UBSan on the standalone program: runs in both states, an error path."""
    flags = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all",
             "-fno-omit-frame-pointer", "-g")
    features = load(str(model_dir / "features.ptm"))
    source = _emit(features, tmp_path)
    proc = _compile([*STRICT, "-O1", *flags, "-o", "asan", source.name, "ptmc_engine.c",
                     "-lm"], tmp_path)
    output, _ = proc.communicate(timeout=300)
    if proc.returncode != 0:
        pytest.skip(f"this compiler cannot build with -fsanitize=address,undefined: {output}")
    env = {**os.environ, "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0",
           "UBSAN_OPTIONS": "print_stacktrace=1"}
    program = tmp_path / "asan"
    probe = _run(program, "--help", env=env)
    if probe.returncode != 0 and "LeakSanitizer" in probe.stderr:
        env["ASAN_OPTIONS"] = "detect_leaks=0"  # e.g. under ptrace, where LSan cannot run
    for args in (["--t-end", "0.5", "--rtol", "1e-9"], ["--t-end", "0.5", "--state", "braked"],
                 ["--t-end", "0.2", "--method", "rk4", "--dt", "1e-3", "--energies"]):
        run = _run(program, *args, env=env)
        assert run.returncode == 0 and not run.stderr, run.stderr[-3000:]
    run = _run(program, "--t-end", "0.5", "-p", "J1=0", env=env)  # singular: error path
    assert run.returncode == 1 and "Sanitizer" not in run.stderr, run.stderr[-3000:]


@needs_cc
def test_sanitizers_find_nothing_with_events(model_dir, tmp_path):
    """ASan and UBSan on the zoo of hybrid elements (events, schedules, many
    configurations, the event log) with both methods, and on the Zeno error path."""
    flags = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all",
             "-fno-omit-frame-pointer", "-g")
    programs = {}
    for name in ("zoo", "chatter"):
        source = _emit(load(str(model_dir / f"{name}.ptm")), tmp_path)
        proc = _compile([*STRICT, "-O1", *flags, "-o", f"asan_{name}", source.name,
                         "ptmc_engine.c", "-lm"], tmp_path)
        output, _ = proc.communicate(timeout=300)
        if proc.returncode != 0:
            pytest.skip(f"this compiler cannot build with -fsanitize=address,undefined: {output}")
        programs[name] = tmp_path / f"asan_{name}"
    env = {**os.environ, "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0",
           "UBSAN_OPTIONS": "print_stacktrace=1"}
    probe = _run(programs["zoo"], "--help", env=env)
    if probe.returncode != 0 and "LeakSanitizer" in probe.stderr:
        env["ASAN_OPTIONS"] = "detect_leaks=0"  # e.g. under ptrace, where LSan cannot run
    events = tmp_path / "events.csv"
    for args in (["--t-end", "1.2", "--energies", "--events", str(events)],
                 ["--t-end", "1.2", "--method", "rk4", "--dt", "1e-3", "--state", "held"]):
        run = _run(programs["zoo"], *args, env=env)
        assert run.returncode == 0 and not run.stderr, run.stderr[-3000:]
    assert len(events.read_text().splitlines()) > 20
    run = _run(programs["chatter"], "--t-end", "0.1", env=env)
    assert run.returncode == 1 and "chatters" in run.stderr, run.stderr[-3000:]
    assert "Sanitizer" not in run.stderr and "runtime error" not in run.stderr


@needs_cc
def test_emit_is_deterministic_and_prefixed():
    first = load(str(STDLIB / "modelica_first.ptm"))
    a, b = first.emit("c"), ptmc.load(str(STDLIB / "modelica_first.ptm")).emit("c")
    assert a == b and sorted(a) == ["modelica_first.c", "modelica_first.h", "ptmc_engine.c",
                                    "ptmc_engine.h"]
    other = load(str(STDLIB / "seed000_manual_3dof.ptm")).emit("c")
    assert "int ptmc_modelica_first_simulate(" in a["modelica_first.h"]
    assert "int ptmc_seed000_manual_3dof_simulate(" in other["seed000_manual_3dof.h"]
    for text in (*a.values(), *other.values()):
        assert "ptmc_model_" not in text and "@CONSTANTS@" not in text
    assert "ptmc_modelica_first_" not in other["seed000_manual_3dof.c"]
    # the engine is model-independent: the same bytes beside every model
    assert a["ptmc_engine.c"] == other["ptmc_engine.c"] and "modelica" not in a["ptmc_engine.c"]
    assert a["modelica_first.c"].splitlines()[6].strip() == (
        "*     cc -O2 -std=c99 -o modelica_first modelica_first.c ptmc_engine.c -lm")
    assert {**emit_c(first.equations), **engine_files()} == a


@needs_cc
def test_hostile_description_stays_a_string(model_dir):
    model = load(str(model_dir / "features.ptm"))
    library = model.compiled.c_library
    assert library.info.description.decode() == model.description
    assert library.info.model.decode() == "features"
    text = model.emit("c")["features.c"]
    comment = text[:text.index("*/")]  # the banner ends at its own first "*/"
    assert "Generated by ptmc" in comment and "#include" not in comment
    assert text.index("*/") == text.index(" */\n\n#include") + 1


# --- errors ------------------------------------------------------------------------------


def _both_raise(model: ptmc.Model, error: type, **options) -> str:
    """Both backends raise ``error`` with the same message; returns it."""
    messages = []
    for backend in ("python", "c"):
        with pytest.raises(error) as info:
            model.simulate(0.1, backend=backend, **options)
        messages.append(str(info.value))
    assert messages[0] == messages[1]
    return messages[0]


@needs_cc
def test_errors_match_the_python_backend(write_model):
    text = ("inertia a J = 1 kg*m^2\ninertia b J = 1 kg*m^2\ngear g a -- b ratio = 2\n"
            "initial a w = 10 rad/s\ninitial b w = 1 rad/s\n")
    inconsistent = ptmc.load(str(write_model(text, "inconsistent.ptm")))
    assert "initial speed of 'b'" in _both_raise(inconsistent, SimulationError)

    seed000 = load(str(STDLIB / "seed000_manual_3dof.ptm"))
    message = _both_raise(seed000, SimulationError, params={"J2": 0.0})
    assert "(coordinates engine, gearbox, wheel): a massless node" in message

    first = load(str(STDLIB / "modelica_first.ptm"))
    compiled, p = first.compiled, np.array([first.compiled.module.DEFAULTS], dtype=float)
    # (the API refuses such tolerances up front; the runtimes must still fail clearly)
    for run in (simulate_python, compiled.c_library.simulate):
        # where it underflows depends on rounding noise
        with pytest.raises(IntegrationError, match=r"^the step size fell to \S+ s at t = \d"):
            run(compiled.module, p, 0.1, dt_out=None, options=Options(rtol=1e-40, atol=1e-40))
    with pytest.raises(UsageError, match="dt_out must be a positive, finite interval"):
        first.simulate(0.1, backend="c", dt_out=-1.0)


@needs_cc
def test_batch_errors_name_the_parameter_set_like_python():
    first = load(str(STDLIB / "modelica_first.ptm"))
    messages = []
    for backend in ("python", "c"):
        with pytest.raises(SimulationError) as info:
            first.simulate(0.1, backend=backend, params={"J1": np.array([0.1, 0.0, 0.1]),
                                                         "J2": np.array([2.0, 0.0, 2.0])})
        messages.append(str(info.value))
    assert messages[0] == messages[1] and "parameter set 1" in messages[0]


@needs_cc
def test_too_many_steps_is_an_integration_error():
    first = load(str(STDLIB / "modelica_first.ptm"))
    compiled, options = first.compiled, Options(max_steps=20)
    p = np.array([compiled.module.DEFAULTS], dtype=float)
    messages = []
    for run in (simulate_python, compiled.c_library.simulate):
        with pytest.raises(IntegrationError) as info:
            run(compiled.module, p, 1.0, dt_out=None, options=options)
        messages.append(str(info.value))
        # when, where, and the rows computed until then
        assert info.value.time == pytest.approx(0.066, abs=1e-3)
        assert info.value.component == "inertia3.w" and info.value.reason == "too many steps"
        assert len(info.value.results.time) == 34
    assert messages[0] == messages[1]
    assert re.fullmatch(r"more than 20 steps: stopped at t = 0\.066\d* s of 1 s with steps "
                        r"of 0\.0054 s \(limited by inertia3\.w\)", messages[0])


def test_missing_compiler_is_a_clear_usage_error(monkeypatch, tmp_path):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    model = ptmc.load(str(STDLIB / "modelica_first.ptm"))
    with pytest.raises(CompilerError) as info:
        build_c_library(model.equations)
    assert isinstance(info.value, UsageError)
    message = str(info.value)
    assert "C compiler" in message and "CC" in message and "python" in message
    result = run_ptmc("simulate", STDLIB / "modelica_first.ptm", "--t-end", "0.01")
    assert result.returncode == 2 and "needs a C compiler" in result.stderr
    assert "Traceback" not in result.stderr


@needs_cc
def test_failed_compile_is_a_clear_usage_error(monkeypatch, tmp_path):
    monkeypatch.setenv("CC", f"{compiler_command()[0]} -include {tmp_path / 'missing.h'}")
    model = ptmc.load(str(STDLIB / "seed000_manual_3dof.ptm"))
    with pytest.raises(CompilerError, match="the C compiler failed") as info:
        build_c_library(model.equations)
    assert "missing.h" in str(info.value) and "python" in str(info.value)


@needs_cc
def test_extra_compiler_flags_build_their_own_library(monkeypatch):
    """$PTMC_CFLAGS is appended to the flags and is part of the cache key; -O3 does not
    change the arithmetic (no contraction, no reassociation)."""
    model = ptmc.load(str(STDLIB / "modelica_coupled_clutches.ptm"))
    default = build_c_library(model.equations)
    monkeypatch.setenv("PTMC_CFLAGS", "-O3 -funroll-loops")
    tuned = build_c_library(model.equations)
    assert tuned.path != default.path
    p = np.array([model.compiled.module.DEFAULTS], dtype=float)
    a, b = (lib.simulate(model.compiled.module, p, 1.5, dt_out=0.01, options=Options(**TIGHT))
            for lib in (default, tuned))
    assert a.events == b.events
    np.testing.assert_array_equal(a["J3.w"], b["J3.w"])
    monkeypatch.setenv("PTMC_CFLAGS", "-no-such-flag")
    with pytest.raises(CompilerError, match="no-such-flag"):
        build_c_library(model.equations)


@needs_cc
def test_cli_uses_the_c_backend_by_default(tmp_path):
    result = run_ptmc("simulate", STDLIB / "modelica_first.ptm", "--t-end", "0.05",
                      "--dt-out", "0.01", "-o", tmp_path / "c.csv")
    assert result.returncode == 0, result.stderr
    got = read_csv(tmp_path / "c.csv")
    want = load(str(STDLIB / "modelica_first.ptm")).simulate(0.05, backend="python",
                                                             dt_out=0.01)
    _assert_same_table(got, {"time": want.time, **want.columns})
