"""The numerical constants of the runtimes, named once.

Both backends use these values: the Python runtime imports them, and the C runtime gets
them as ``#define PTMC_NAME value`` lines generated from :data:`C_CONSTANTS` (so the two
can never drift apart). Relative tolerances say what they are relative to.
"""

from __future__ import annotations

# --- integration -------------------------------------------------------------------------
RTOL = 1e-6                  # default relative tolerance (dopri5)
ATOL = 1e-9                  # default absolute tolerance (dopri5)
MIN_RTOL = 1e-14             # below this a relative tolerance cannot be met in double precision
MAX_STEPS = 10_000_000       # accepted plus rejected steps of one run
STEP_SAFETY = 0.9            # step-size control: h ← h·min(MAX, max(MIN, SAFETY·err^−1/5))
STEP_FACTOR_MIN = 0.2
STEP_FACTOR_MAX = 10.0
SLIVER = 1e-8                # a step that would leave less than this fraction of itself before
                             # a stop goes all the way to it
STEP_UNDERFLOW = 1e-14       # a step below this times max(1 s, |t_end|) has underflowed
DIVERGENCE_BOUND = 1e20      # |angle| [rad] or |speed| [rad/s] beyond which a solution diverged:
                             # 10^19 times any engine speed, which no powertrain reaches

# --- time ---------------------------------------------------------------------------------
TIME_TOLERANCE = 1e-12       # times within this times max(1 s, |t|) are the same instant
                             # (grid rows, stops, schedules, events)
GRID_END_TOLERANCE = 1e-9    # t_end within this times dt_out of the last grid time needs no row
LOCATE_TOLERANCE = 1e-12     # [s]: events are located to this in time
LOCATE_ROUNDING = 4e-16      # … or to this times |t|, where that is larger
LOCATE_ITERATIONS = 200      # bound on the Illinois iterations of one event

# --- hybrid elements ------------------------------------------------------------------------
MAX_ITERATIONS = 50          # rounds of mode changes at one instant (more: a Zeno error)
ZENO_EVENTS = 100            # mode changes of one element within ZENO_WINDOW (more: Zeno)
ZENO_WINDOW = 1e-6           # [s]
SPEED_TOLERANCE = 1e-10      # speeds within this times max(1 rad/s, largest |ω|) count as 0
LASH_TOLERANCE = 1e-12       # a deflection within this times max(1, b/2) of ±b/2 is at contact

# --- linear algebra -------------------------------------------------------------------------
PIVOT_TOLERANCE = 1e-12      # a reduced constraint coefficient below this times the sum of the
                             # magnitudes that formed it is zero
MASS_PIVOT_TOLERANCE = 1e-12  # a Cholesky pivot of the reduced mass matrix at or below this
                              # times its coordinate's own diagonal entry: singular
PINV_CUTOFF = 1e-15          # singular values below this times the largest are dropped (pinv)
CONSISTENCY_TOLERANCE = 1e-9  # a given initial value may differ from what the constraints make
                              # it by this times max(1, |value|)

# The parts of a result row that a run computes besides the time, the states and the
# integrated energies (flags; runtime/columns.py chooses them from the columns asked for):
ROW_OUTPUTS = 1    # the elements' outputs and the probes
ROW_KINETIC = 2    # the kinetic energy
ROW_POTENTIAL = 4  # the potential energy
ROW_CONSTRAINT_FORCES = 8  # λ from the accelerations, for outputs that hold one (a gear's)
ROW_ALL = ROW_OUTPUTS | ROW_KINETIC | ROW_POTENTIAL | ROW_CONSTRAINT_FORCES

# The constants the C runtime uses, as #define PTMC_<NAME>.
C_CONSTANTS = ("RTOL", "ATOL", "MAX_STEPS", "STEP_SAFETY", "STEP_FACTOR_MIN",
               "STEP_FACTOR_MAX", "SLIVER", "STEP_UNDERFLOW", "DIVERGENCE_BOUND",
               "TIME_TOLERANCE", "GRID_END_TOLERANCE",
               "LOCATE_TOLERANCE", "LOCATE_ROUNDING", "LOCATE_ITERATIONS", "MAX_ITERATIONS",
               "ZENO_EVENTS", "ZENO_WINDOW", "SPEED_TOLERANCE", "LASH_TOLERANCE",
               "PIVOT_TOLERANCE", "MASS_PIVOT_TOLERANCE", "PINV_CUTOFF",
               "CONSISTENCY_TOLERANCE", "ROW_OUTPUTS", "ROW_KINETIC", "ROW_POTENTIAL",
               "ROW_CONSTRAINT_FORCES", "ROW_ALL")


def c_defines() -> str:
    """The ``#define PTMC_NAME value`` lines of :data:`C_CONSTANTS` (exact values)."""
    lines = []
    for name in C_CONSTANTS:
        value = globals()[name]
        text = f"{value}L" if isinstance(value, int) and value > 2**31 else repr(value)
        lines.append(f"#define PTMC_{name} {text}")
    return "\n".join(lines) + "\n"
