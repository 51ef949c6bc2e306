/*
 * Public interface of the model (from ptmc's template runtime/c/ptmc_model.h).
 *
 * Conventions: SI units (rad, rad/s, N*m, J, s). The state of one simulation is
 * y = [q (n angles), w (n speeds), W_in (work of the sources), E_diss (dissipated
 * energy), E_k (energy dissipated by each hybrid element k)], n = the number of nodes
 * (full coordinates). Parameters are a vector of n_parameters SI values in the model's
 * order (ptmc_model_info()->parameters); those defined from others are recomputed by
 * ptmc_model_derive().
 *
 * A result row holds, in this order: time, q (n), w (n), the outputs (every element's
 * torque, then the probes), then the energies kinetic, potential, dissipated, input and
 * the energy dissipated by each hybrid element (clutch, brake, one-way or dog clutch,
 * coupling, lash), in the order of ptmc_model_info()->hybrids.
 *
 * Hybrid elements have modes (codes: 0 free, 1 forward, 2 backward, 3 stuck or engaged,
 * 4 armed; a lash: 0 gap, 1 and 2 contact on the positive and negative side). A run
 * locates the events where they change, keeps two rows at every event time (before and
 * after it) besides the output grid, and logs the changes (ptmc_model_event).
 *
 * Everything is re-entrant: there is no mutable global state. A system object (and a
 * result) belongs to its caller; use one system per thread.
 */
#ifndef PTMC_MODEL_H
#define PTMC_MODEL_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/* @MODEL_MACROS@ */

#ifndef PTMC_STATUS_CODES
#define PTMC_STATUS_CODES
/* Status codes, shared by every ptmc model. */
#define PTMC_OK 0
#define PTMC_ERROR_ARGUMENT 1         /* a bad argument (t_end, dt_out, method, state) */
#define PTMC_ERROR_MEMORY 2           /* out of memory */
#define PTMC_ERROR_DEGENERATE 3       /* the constraints are degenerate */
#define PTMC_ERROR_SINGULAR_MASS 4    /* a massless node is not removed by a constraint */
#define PTMC_ERROR_INCONSISTENT 5     /* initial conditions contradict the constraints */
#define PTMC_ERROR_STEP_UNDERFLOW 6   /* the step size became too small */
#define PTMC_ERROR_TOO_MANY_STEPS 7   /* more steps than max_steps */
#define PTMC_ERROR_ZENO 8             /* a hybrid element chatters (Zeno behaviour) */
#define PTMC_ERROR_DIVERGED 9         /* an angle or speed passed 1e20: the solution diverges */
#define PTMC_ERROR_NOT_FINITE 10      /* the state became NaN or infinite */
#define PTMC_ERROR_EQUATIONS 11       /* the equations gave a non-finite rate */
#define PTMC_ERROR_TIE_UP 12          /* conflicting rigid constraints hold nodes still */

/* Integration methods. */
#define PTMC_DOPRI5 0                 /* adaptive Dormand-Prince 5(4), dense output */
#define PTMC_RK4 1                    /* classical Runge-Kutta with fixed step dt */

#define PTMC_MESSAGE_SIZE 512
#endif

/* A mode change of a hybrid element (the event log). */
typedef struct ptmc_model_event {
    double time;                       /* [s] */
    int element;                       /* index into ptmc_model_info()->hybrids */
    int from, to;                      /* mode codes; ptmc_model_mode_name() names them */
} ptmc_model_event;

/* The result of ptmc_model_simulate(); release it with ptmc_model_free_result(). */
typedef struct ptmc_model_result {
    int status;                        /* PTMC_OK or an error code */
    char message[PTMC_MESSAGE_SIZE];   /* why, when status != PTMC_OK */
    long rows;                         /* the grid rows and two rows per event */
    int columns;                       /* 1 + 2n + n_outputs + 4 + n_hybrids */
    double *data;                      /* rows x columns, row-major (see above) */
    long steps;                        /* accepted steps */
    long rejected;                     /* rejected steps (dopri5) */
    long evaluations;                  /* right-hand side evaluations */
    int *kinds;                        /* per row: 0 before an event, 1 after, 2 grid */
    long n_events;                     /* the event log: mode changes in order */
    ptmc_model_event *events;
    long grid_rows;                    /* the rows on the output grid alone (at an event */
    double *grid_data;                 /* time: after it), grid_rows x columns; the same
                                        * array as data when there are no events */
    /* when status != PTMC_OK: data holds the rows computed before the failure, and where
     * and when it failed (-1 or NAN where it does not apply) */
    double fail_time;                  /* [s] */
    int fail_component;                /* state component: q (n), w (n), energies */
    int fail_element;                  /* index into ptmc_model_info()->hybrids */
    int fail_schedule;                 /* index of the scheduled action that caused it */
} ptmc_model_result;

/* Static description of the model: names, units, defaults. */
typedef struct ptmc_model_model_info {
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
    const int *hybrid_logic;             /* 0 friction, 1 one-way, 2 dog, 3 lash */
    int events;                          /* whether a run has events (else modes are fixed) */
} ptmc_model_model_info;

/* One configured system: the model at one parameter set in one gear state. */
typedef struct ptmc_model_system ptmc_model_system;

/* The model's names, units and defaults. */
const ptmc_model_model_info *ptmc_model_info(void);

/* The name of mode code `mode` of hybrid element `element` in event logs: free, forward,
 * backward, stuck, engaged, disengaged, contact or gap. */
const char *ptmc_model_mode_name(int element, int mode);

/* Recompute, in declaration order, the parameters defined from others, except those with
 * fixed[k] != 0 (fixed may be NULL: none fixed). */
void ptmc_model_derive(double *p, const int *fixed);

/*
 * Simulate from t = 0 to t_end [s] with parameters p in gear state `state` (an index into
 * ptmc_model_info()->states). Output every dt_out [s] (0: t_end/500) and at t_end, and
 * at every event a row before and a row after it (replacing a grid row at that time).
 * method: PTMC_DOPRI5 (tolerances rtol, atol) or PTMC_RK4 (fixed step dt [s]).
 * max_steps <= 0 means 10000000. *result receives a new result (NULL only when even that
 * cannot be allocated); the return value is its status.
 */
int ptmc_model_simulate(const double *p, double t_end, double dt_out, int method,
                        double rtol, double atol, double dt, int state, long max_steps,
                        ptmc_model_result **result);

/* Release a result of ptmc_model_simulate() (NULL is allowed). */
void ptmc_model_free_result(ptmc_model_result *result);

/*
 * Check that parameters p can be simulated in `state` (constraints, mass matrix, initial
 * conditions) without integrating. `member` is the parameter-set index that messages name
 * (for callers that run a batch; 0 otherwise). Returns a status; the message is written to
 * message[0..size).
 */
int ptmc_model_check(const double *p, int state, int member, char *message, size_t size);

/* A configured system for own integrators; NULL on error (*status and message say why). */
ptmc_model_system *ptmc_model_system_new(const double *p, int state, int *status,
                                         char *message, size_t size);
void ptmc_model_system_free(ptmc_model_system *system);

/* The consistent initial state y (state_size values) at t = 0 in the state's modes (before
 * the hybrid elements settle); returns a status. */
int ptmc_model_initial_state(ptmc_model_system *system, double *y, char *message,
                             size_t size);

/* Set the modes of the hybrid elements (n_hybrids codes; a system starts in its gear
 * state's modes); returns a status. */
int ptmc_model_set_modes(ptmc_model_system *system, const double *modes, char *message,
                         size_t size);

/* dy/dt (state_size values) at time t [s] and state y in the current modes. */
void ptmc_model_rhs(ptmc_model_system *system, double t, const double *y, double *dydt);

/* One result row (n_columns values: time, q, w, outputs, energies) at t and y. */
void ptmc_model_outputs(ptmc_model_system *system, double t, const double *y, double *row);

/* Re-impose the constraints on y at time t (momentum-consistent projection). */
void ptmc_model_project(ptmc_model_system *system, double t, double *y);

#ifdef __cplusplus
}
#endif

#endif /* PTMC_MODEL_H */
