/*
 * ptmc engine: the model-independent C runtime of ptmc (C99, libc and libm only).
 *
 * A model's generated .c file describes the model in one `ptmc_model` value (its sizes,
 * names, tables and the functions printed from its equations); the engine simulates any
 * such model. It is compiled once per ptmc version and compiler flags, and linked with
 * each model's small .c file.
 *
 * Conventions: SI units (rad, rad/s, N*m, J, s). The state of one simulation is
 * y = [q (n angles), w (n speeds), z (n_states element states), W_in (work of the
 * sources), E_diss (dissipated energy), E_k (energy dissipated by each hybrid element k)].
 * A result row holds: time, q, w, z, the outputs (every element's torque, then the
 * probes), the energies kinetic, potential, dissipated, input and the energy dissipated by
 * each hybrid element.
 *
 * Hybrid elements (clutches, dogs, backlash, ...) carry their modes, event functions and
 * ordered rules as data (the model's tables and its event_values, rule_when and rule_hold
 * functions); the engine runs one generic loop over them: it locates where an event
 * function crosses 0, applies the rules until nothing changes, keeps two rows (before and
 * after) at every event time besides the output grid, and logs the changes.
 *
 * Everything is re-entrant: there is no mutable global state. A system object (and a
 * result) belongs to its caller; use one system per thread.
 */
#ifndef PTMC_ENGINE_H
#define PTMC_ENGINE_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Numerical constants (generated from ptmc's core/constants.py). */
/* @CONSTANTS@ */

/* Status codes. */
#define PTMC_OK 0
#define PTMC_ERROR_ARGUMENT 1         /* a bad argument (t_end, dt_out, method, state) */
#define PTMC_ERROR_MEMORY 2           /* out of memory */
#define PTMC_ERROR_DEGENERATE 3       /* the constraints are degenerate */
#define PTMC_ERROR_SINGULAR_MASS 4    /* a massless node is not removed by a constraint */
#define PTMC_ERROR_INCONSISTENT 5     /* initial conditions contradict the constraints */
#define PTMC_ERROR_STEP_UNDERFLOW 6   /* the step size became too small */
#define PTMC_ERROR_TOO_MANY_STEPS 7   /* more steps than max_steps */
#define PTMC_ERROR_ZENO 8             /* a hybrid element chatters (Zeno behaviour) */
#define PTMC_ERROR_DIVERGED 9         /* an angle or speed passed the divergence bound */
#define PTMC_ERROR_NOT_FINITE 10      /* the state became NaN or infinite */
#define PTMC_ERROR_EQUATIONS 11       /* the equations gave a non-finite rate */
#define PTMC_ERROR_TIE_UP 12          /* conflicting rigid constraints hold nodes still */
#define PTMC_INTERRUPTED 13           /* the caller asked the run to stop (a monitor) */

/* Integration methods. */
#define PTMC_DOPRI5 0                 /* adaptive Dormand-Prince 5(4), dense output */
#define PTMC_RK4 1                    /* classical Runge-Kutta with fixed step dt */
#define PTMC_DOP853 2                 /* adaptive Dormand-Prince 8(5,3), dense output */

#define PTMC_MESSAGE_SIZE 512

/* Kinds of constraint rows and commands of rules. */
#define PTMC_ROW_RIGID 0
#define PTMC_ROW_LOCKABLE 1
#define PTMC_ROW_PRESCRIBED 2
#define PTMC_RULE_AUTOMATIC 0
#define PTMC_RULE_ENGAGE 1
#define PTMC_RULE_DISENGAGE 2
#define PTMC_SCHEDULE_STATE 0
#define PTMC_SCHEDULE_ENGAGE 1
#define PTMC_SCHEDULE_DISENGAGE 2

/* The functions a model provides (printed from its equations; see the model's .c). */
typedef void (*ptmc_of_p)(const double *p, double *out);
typedef void (*ptmc_of_t_p)(double t, const double *p, double *out);
typedef void (*ptmc_of_state)(double t, const double *q, const double *w, const double *z,
                              const double *p, const double *mode, double *out);

/* Names of a model's static description (what ptmc_<model>_info() returns). */
typedef struct ptmc_info {
    const char *model;                   /* model name */
    const char *description;             /* "" when the model has none */
    const char *generator;               /* ptmc generator version */
    int n_coordinates;                   /* n: nodes, in coordinate order */
    int n_parameters;
    int n_outputs;
    int n_rows;                          /* constraint rows */
    int n_states;                        /* gear states; the first is the default */
    int n_columns;                       /* columns of a result row */
    const char *const *coordinates;      /* n_coordinates node names */
    const char *const *parameters;       /* n_parameters names */
    const char *const *parameter_units;  /* their SI units */
    const double *defaults;              /* their default SI values */
    const char *const *outputs;          /* n_outputs names: ELEMENT.tau, then probes */
    const char *const *output_units;
    const char *const *states;           /* n_states names */
    int n_hybrids;                       /* hybrid elements (one mode each) */
    const char *const *hybrids;          /* their names */
    int events;                          /* whether a run has events (else modes are fixed) */
    int n_element_states;                /* continuous element states */
    const char *const *element_states;   /* their results columns, ELEMENT.NAME */
    const char *const *element_state_units;
    const int *translational;            /* per coordinate: 1 for a mass (x [m], v [m/s]) */
} ptmc_info;

/* A model, as its generated .c describes it. */
typedef struct ptmc_model {
    const ptmc_info *info;
    int n, np, nr, nh, nz, no, nb, ns, nsch, nm;   /* sizes (see ptmc_info) */
    int n_events, n_rules;                           /* event slots, rules */
    int mass_diagonal;                               /* M is diagonal by structure */
    /* rows locked by gear state s: state_locks[state_start[s] .. state_start[s + 1]) */
    const int *state_start, *state_locks;
    const int *row_kinds, *row_has_angle, *row_varies;   /* per constraint row */
    const char *const *row_elements;
    const int *mass_rows, *mass_columns;   /* positions of the entries of M, by rows */
    const int *elimination_priority;       /* coordinates, eliminated first to last */
    const int *given_phi, *given_w;        /* which initial angles and speeds are given */
    /* hybrid elements: lockable row (-1: none); modes mode_start[k] .. mode_start[k + 1]
     * of mode_names/mode_locks; hold mode (-1: none); initial modes in a state that does
     * not lock it and in one that does; event slots event_start[k] .. [k + 1]; whether it
     * changes mode by itself */
    const int *hybrid_rows, *mode_start, *mode_locks, *hold_mode, *unlocked, *locked;
    const char *const *mode_names;
    const int *event_start, *automatic;
    /* rules, in order, those of one element contiguous: element, command, the modes it
     * applies from (bit mask), target mode, needs the holding torque, impulsive */
    const int *rule_element, *rule_command, *rule_source, *rule_target, *rule_needs_hold;
    const int *rule_impulsive;
    const int *schedule_actions, *schedule_targets;   /* PTMC_SCHEDULE_*, state or hybrid */
    const int *row_lossy;   /* per row: hybrid element of its reaction defect, -1: none */
    /* the model's functions */
    ptmc_of_p mass_entries;              /* nm entries of M */
    ptmc_of_state forces;                /* n generalized forces */
    ptmc_of_state state_rates;           /* nz rates of the element states */
    ptmc_of_t_p constraint_matrix;       /* nr x n: G */
    ptmc_of_t_p constraint_rate;         /* nr x n: dG/dt */
    ptmc_of_t_p constraint_motion;       /* 3 x nr: r, r', r'' */
    ptmc_of_state powers;                /* 2 + nh energy rates */
    void (*potential)(const double *q, const double *z, const double *p, const double *mode,
                      double *out);
    void (*outputs)(double t, const double *q, const double *w, const double *z,
                    const double *lam, const double *p, const double *mode, double *out);
    ptmc_of_p initial;                   /* 2 x n: given angles, speeds */
    ptmc_of_p initial_states;            /* nz */
    ptmc_of_p breakpoints;               /* nb times */
    void (*event_values)(double t, const double *q, const double *w, const double *z,
                         const double *p, const double *mode, const double *lam,
                         double *out);
    void (*rule_when)(double t, const double *q, const double *w, const double *z,
                      const double *p, const double *mode, const double *lam, double still,
                      const double *slipped, const double *switched, double *out);
    void (*rule_hold)(double t, const double *q, const double *w, const double *z,
                      const double *p, const double *mode, const double *lam,
                      const double *hold, double *out);
    ptmc_of_p schedule_times;            /* nsch times */
    ptmc_of_state reaction_defect;       /* nr x n: D, reaction (G + D)' lambda */
    void (*derive)(double *p, const int *fixed);
} ptmc_model;

/* A mode change of a hybrid element (the event log). */
typedef struct ptmc_event {
    double time;                       /* [s] */
    int element;                       /* index into info->hybrids */
    int from, to;                      /* mode indices; ptmc_mode_name() names them */
} ptmc_event;

/* The result of ptmc_simulate(); release it with ptmc_free_result(). */
typedef struct ptmc_result {
    int status;                        /* PTMC_OK or an error code */
    char message[PTMC_MESSAGE_SIZE];   /* why, when status != PTMC_OK */
    long rows;                         /* the grid rows and two rows per event */
    int columns;                       /* 1 + 2n + nz + n_outputs + 4 + n_hybrids */
    double *data;                      /* rows x columns, row-major (see above) */
    long steps;                        /* accepted steps */
    long rejected;                     /* rejected steps (dopri5) */
    long evaluations;                  /* right-hand side evaluations */
    int *kinds;                        /* per row: 0 before an event, 1 after, 2 grid */
    long n_events;                     /* the event log: mode changes in order */
    ptmc_event *events;
    long grid_rows;                    /* the rows on the output grid alone (at an event */
    double *grid_data;                 /* time: after it); the same array as data when there
                                        * are no events */
    /* when status != PTMC_OK: data holds the rows computed before the failure, and where
     * and when it failed (-1 or NAN where it does not apply) */
    double fail_time;                  /* [s] */
    int fail_component;                /* state component: q, w, z, energies */
    int fail_element;                  /* index into info->hybrids */
    int fail_schedule;                 /* index of the scheduled action that caused it */
} ptmc_result;

/* One configured system: a model at one parameter set in one gear state. */
typedef struct ptmc_system ptmc_system;

/*
 * Simulate model m from t = 0 to t_end [s] with parameters p in gear state `state`. Output
 * every dt_out [s] (0: t_end/500) and at t_end, and at every event a row before and a row
 * after it (replacing a grid row at that time). method: PTMC_DOPRI5 or PTMC_DOP853
 * (tolerances rtol, atol) or PTMC_RK4 (steps of exactly dt [s], shortened only to end at a stop or an
 * event). max_steps <= 0 means PTMC_MAX_STEPS. *result receives a new result (NULL only
 * when even that cannot be allocated); the return value is its status.
 */
int ptmc_simulate(const ptmc_model *m, const double *p, double t_end, double dt_out,
                  int method, double rtol, double atol, double dt, int state, long max_steps,
                  ptmc_result **result);
void ptmc_free_result(ptmc_result *result);

/* A run's link to its caller, polled once per integration step: another thread or a
 * signal handler sets `stop` to end the run (status PTMC_INTERRUPTED, the rows computed so
 * far kept as for a failure); the engine writes the time reached [s] into `time` (for a
 * progress display) and, when `poll` is not NULL, calls it from the running thread about
 * every PTMC_POLL_INTERVAL s of CPU time (a caller that runs the engine in its own thread
 * handles its signals there). It belongs to one run: several concurrent runs use several. */
typedef struct ptmc_monitor {
    volatile int stop;
    volatile double time;
    void (*poll)(void);
} ptmc_monitor;
#define PTMC_POLL_INTERVAL 0.02   /* s of CPU time between two calls of a monitor's poll */

/* The parts of a result row that ptmc_outputs computes besides the time, the states and
 * the integrated energies (always there), PTMC_ROW_* (generated above): the elements'
 * outputs and probes, the constraint forces for those that hold one (without, λ is taken
 * as 0: the outputs that hold it are wrong and must not be read), the kinetic and the
 * potential energy. A part left out is not written: its columns hold whatever the memory
 * held (the caller asked not to read them). */

/* ptmc_simulate() that polls `monitor` (NULL: never interrupted) and computes the row
 * parts `row_parts` (PTMC_ROW_*) of every row. */
int ptmc_simulate_monitored(const ptmc_model *m, const double *p, double t_end,
                            double dt_out, int method, double rtol, double atol, double dt,
                            int state, long max_steps, int row_parts, ptmc_monitor *monitor,
                            ptmc_result **result);

/*
 * A stepper: one simulation advanced piece by piece (co-simulation, an FMU's doStep), from
 * t = 0 with the modes settled and the actions due at 0 applied. Each ptmc_stepper_advance()
 * integrates from the current time to t_next [s] (events, schedules and input edges inside
 * handled as in ptmc_simulate, a stop that falls on t_next applied there); the integrator
 * restarts at every call. Parameter k may be changed between calls only if it enters the
 * forces alone (an FMU input: a torque). The row (see ptmc_result) is that at the current
 * time. On an error the stepper keeps its last good state; *message says why.
 */
typedef struct ptmc_stepper ptmc_stepper;
ptmc_stepper *ptmc_stepper_new(const ptmc_model *m, const double *p, int state, int method,
                               double rtol, double atol, double dt, int *status,
                               char *message, size_t size);
int ptmc_stepper_advance(ptmc_stepper *stepper, double t_next, char *message, size_t size);
double ptmc_stepper_time(const ptmc_stepper *stepper);
const double *ptmc_stepper_row(const ptmc_stepper *stepper);
void ptmc_stepper_set_parameter(ptmc_stepper *stepper, int k, double value);
/* dy/dt at the current time and state (an FMU's state derivatives). */
void ptmc_stepper_derivatives(ptmc_stepper *stepper, double *dydt);
void ptmc_stepper_free(ptmc_stepper *stepper);

/*
 * The exponential method's step loop (runtime/c/ptmc_linear.c): exact steps of a linear
 * time-invariant model from the matrices and the plan the Python runtime builds.
 */
int ptmc_linear_run(ptmc_system *system, int nu, int np, int ns, long steps,
                    const int *kind, const int *record, const double *fused,
                    const int *lo, const int *hi, const int *order, const double *quadratic,
                    const double *forcing, const double *power, const double *weights,
                    const double *constant, const double *grid, const double *x0,
                    int row_parts, ptmc_monitor *monitor, long *reached, double *rows);

/*
 * Model exchange: a run whose state y (see ptmc_result: q, w, z, the energy accumulators;
 * ptmc_exchange_size() values, the same in every mode) another solver integrates. It
 * starts at t = 0 as ptmc_simulate does. The caller sets the time and writes the state
 * (ptmc_exchange_state()), reads dy/dt and the event indicators (ptmc_exchange_indicator_
 * count() values, a crossing below 0 is an event), and at an event (an indicator's
 * crossing, or the time ptmc_exchange_next_event() gives, HUGE_VAL for none) calls
 * ptmc_exchange_event(), which applies the scheduled actions due then and the rules and
 * projects the state onto the constraints (*changed: whether y changed). Parameter k may
 * change between calls only if it enters the forces alone (an FMU input). Functions that
 * return a status say why in *message.
 */
typedef struct ptmc_exchange ptmc_exchange;
ptmc_exchange *ptmc_exchange_new(const ptmc_model *m, const double *p, int state,
                                 int *status, char *message, size_t size);
int ptmc_exchange_size(const ptmc_exchange *exchange);
int ptmc_exchange_indicator_count(const ptmc_exchange *exchange);
double *ptmc_exchange_state(ptmc_exchange *exchange);
void ptmc_exchange_set_time(ptmc_exchange *exchange, double t);
double ptmc_exchange_time_now(const ptmc_exchange *exchange);
void ptmc_exchange_set_parameter(ptmc_exchange *exchange, int k, double value);
int ptmc_exchange_derivatives(ptmc_exchange *exchange, double *dydt, char *message,
                              size_t size);
int ptmc_exchange_indicators(ptmc_exchange *exchange, double *z, char *message, size_t size);
const double *ptmc_exchange_row(ptmc_exchange *exchange);
int ptmc_exchange_check(ptmc_exchange *exchange, char *message, size_t size);
double ptmc_exchange_next_event(ptmc_exchange *exchange);
int ptmc_exchange_event(ptmc_exchange *exchange, int *changed, char *message, size_t size);
void ptmc_exchange_free(ptmc_exchange *exchange);

/* Whether parameters p can be simulated in `state` (constraints, mass matrix, initial
 * conditions), without integrating; `member` is the parameter set that messages name. */
int ptmc_check(const ptmc_model *m, const double *p, int state, int member, char *message,
               size_t size);

/* A configured system for own integrators; NULL on error (*status and message say why). */
ptmc_system *ptmc_system_new(const ptmc_model *m, const double *p, int state, int *status,
                             char *message, size_t size);
void ptmc_system_free(ptmc_system *system);
int ptmc_initial_state(ptmc_system *system, double *y, char *message, size_t size);
int ptmc_set_modes(ptmc_system *system, const double *modes, char *message, size_t size);
/* dy/dt at (t, y) in the current modes; a failure (possible only where a constraint's
 * coefficients vary in time) is kept in the system and reported by the next call that
 * returns a status. */
void ptmc_rhs(ptmc_system *system, double t, const double *y, double *dydt);
void ptmc_outputs(ptmc_system *system, double t, const double *y, double *row);
void ptmc_project(ptmc_system *system, double t, double *y);

/* The name of mode `mode` of hybrid element `element` in event logs. */
const char *ptmc_mode_name(const ptmc_model *m, int element, int mode);

/* The standalone program: CSV on stdout (--help lists the options). */
int ptmc_main(const ptmc_model *m, int argc, char **argv);

/* What the model functions call: a periodic pulse and its edges (the same doubles for the
 * stop times and the value); table look-ups, linear (constant beyond the ends), its slope,
 * and bilinear in a map (clamped). */
double ptmc_pulse_edge(double t0, double period, double width, double k);
double ptmc_pulse(double t, double t0, double width, double period);
double ptmc_interp1(const double *xs, const double *ys, int n, double x);
double ptmc_interp1_slope(const double *xs, const double *ys, int n, double x);
double ptmc_interp2(const double *xs, int nx, const double *ys, int ny, const double *zs,
                    double x, double y);

/* The floored remainder x - y*floor(x/y), computed as numpy.mod (fmod, then shifted by y
 * where the signs differ): mod(x, y) and periodic tables. NaN for y = 0. */
double ptmc_mod(double x, double y);

#ifdef __cplusplus
}
#endif

#endif /* PTMC_ENGINE_H */
