/* ==== ptmc runtime, part 4 (runtime/c/ptmc_hybrid.c): modes, events, transitions ====
 *
 * runtime/hybrid.py for one parameter set, rule for rule (the rules are documented
 * there). Two event functions per hybrid element are positive while its
 * mode is valid. At a located event, a stop or a schedule time the rules are applied one
 * element at a time until nothing changes; a switch that locks an element projects the
 * state momentum-consistently and books the kinetic energy lost to that element. More
 * than PTMC_MAX_ITERATIONS changes at one instant, or more than PTMC_ZENO_EVENTS changes
 * of one element within PTMC_ZENO_WINDOW, is a chattering (Zeno) error naming it.
 */

#define PTMC_MAX_ITERATIONS 50
#define PTMC_ZENO_EVENTS 100
#define PTMC_ZENO_WINDOW 1e-6      /* [s] */
#define PTMC_X 0                   /* columns of model_hybrid_values() */
#define PTMC_X_RATE 1
#define PTMC_CAP 2
#define PTMC_PEAK 3
#define PTMC_HALF 4
#define PTMC_NG (2 * PTMC_DIM(PTMC_NH))   /* event functions: two per element */
#define PTMC_SCHEDULE_STATE 0
#define PTMC_SCHEDULE_ENGAGE 1
#define PTMC_SCHEDULE_DISENGAGE 2

/* The discrete state of one run besides the modes (which the system holds). */
typedef struct {
    double schedule[PTMC_DIM(PTMC_NSCH)];    /* times of the scheduled actions [s] */
    double arm_sign[PTMC_DIM(PTMC_NH)];      /* sign of w_rel when a dog was armed */
    /* the recent mode changes of each element, a ring buffer of times (Zeno guard) */
    double recent[PTMC_DIM(PTMC_NH)][PTMC_ZENO_EVENTS + 1];
    int recent_first[PTMC_DIM(PTMC_NH)], recent_count[PTMC_DIM(PTMC_NH)];
    long seen[PTMC_DIM(PTMC_NH)];            /* order of each element's first change */
    long n_seen;
    ptmc_model_event *log;                   /* the event log */
    long n_log, log_capacity;
    /* scratch */
    double values[6 * PTMC_DIM(PTMC_NH)], tau[PTMC_DIM(PTMC_NH)];
    double trial_values[6 * PTMC_DIM(PTMC_NH)], trial_tau[PTMC_DIM(PTMC_NH)];
    double modes[PTMC_DIM(PTMC_NH)], saved[PTMC_DIM(PTMC_NH)], old[PTMC_DIM(PTMC_NH)];
    double y[PTMC_NY];
} ptmc_hybrid;

static void ptmc_hybrid_init(ptmc_hybrid *h, const double *p)
{
    int k;
    model_schedule_times(p, h->schedule);
    for (k = 0; k < PTMC_NH; ++k) {
        h->arm_sign[k] = 1.0;
        h->seen[k] = -1;
    }
}

/* The name of a mode in event logs (runtime/modes.py, mode_name). */
static const char *ptmc_mode_name(int logic, int mode)
{
    static const char *const friction[5] = {"free", "forward", "backward", "stuck", "armed"};
    if (logic == PTMC_LOGIC_LASH)
        return mode == PTMC_FREE ? "gap" : "contact";
    if (logic == PTMC_LOGIC_DOG)
        return mode == PTMC_STUCK ? "engaged" : (mode == PTMC_ARMED ? "armed" : "disengaged");
    if (logic == PTMC_LOGIC_ONE_WAY)
        return mode == PTMC_STUCK ? "stuck" : "free";
    return mode >= 0 && mode < 5 ? friction[mode] : "unknown";
}

/* max(x, 0.0) as Python's max: x unless 0 is larger (NaN stays NaN). */
static double ptmc_positive_part(double x)
{
    return 0.0 > x ? 0.0 : x;
}

/* Speeds within this of 0 count as 0: 1e-10 of the largest speed (at least 1 rad/s). */
static double ptmc_speed_tolerance(const double *y)
{
    double top = 0.0;
    int i, nan = 0;
    for (i = 0; i < PTMC_N; ++i) {
        double a = fabs(y[PTMC_N + i]);
        if (a != a)
            nan = 1;
        else if (a > top)
            top = a;
    }
    return 1e-10 * (nan || !(top > 1.0) ? 1.0 : top);
}

/* (hybrid values (NH x 6), torque tau on b of every locked element) at (t, y). */
static void ptmc_quantities(ptmc_model_system *s, double t, const double *y, double *values,
                            double *tau)
{
    int k;
    model_hybrid_values(t, y, y + PTMC_N, s->p, s->mode, values);
    for (k = 0; k < PTMC_NH; ++k)
        tau[k] = 0.0;
    if (s->c->m == 0)
        return;
    ptmc_constraint_forces(s, t, y, y + PTMC_N);
    for (k = 0; k < PTMC_NH; ++k)
        if (model_hybrid_rows[k] >= 0)
            tau[k] = -s->lam_all[model_hybrid_rows[k]];
}

/* The two event functions of every element at (t, y), positive while its mode is valid. */
static void ptmc_event_values(ptmc_model_system *s, ptmc_hybrid *h, double t, const double *y,
                              double *g)
{
    int k;
    ptmc_quantities(s, t, y, h->values, h->tau);
    for (k = 0; k < PTMC_NH; ++k) {
        const double *v = h->values + 6 * k;
        double x = v[PTMC_X], cap = v[PTMC_CAP], peak = v[PTMC_PEAK], half = v[PTMC_HALF];
        double g0 = 1.0, g1 = 1.0;
        int mode = (int)s->mode[k];
        switch (model_hybrid_logic[k]) {
        case PTMC_LOGIC_FRICTION:
            if (mode == PTMC_FREE) {
                g0 = -cap;
            } else {
                g0 = mode == PTMC_FORWARD ? x : (mode == PTMC_BACKWARD ? -x
                                                 : peak * cap - fabs(h->tau[k]));
                g1 = cap;
            }
            break;
        case PTMC_LOGIC_ONE_WAY:
            g0 = mode == PTMC_FREE ? x : h->tau[k] + peak * ptmc_positive_part(cap);
            break;
        case PTMC_LOGIC_DOG:
            g0 = mode == PTMC_ARMED ? h->arm_sign[k] * x : 1.0;
            break;
        default:   /* lash */
            if (mode == PTMC_FREE) {
                g0 = half - x;
                g1 = x + half;
            } else {
                g0 = mode == PTMC_FORWARD ? x - half : -half - x;
            }
        }
        g[2 * k] = g0;
        g[2 * k + 1] = g1;
    }
}

/* ---- the event log and the Zeno guard -------------------------------------------------- */

static int ptmc_log_event(ptmc_hybrid *h, double t, int k, int from, int to, char *message,
                          size_t size)
{
    if (h->n_log == h->log_capacity) {
        long capacity = h->log_capacity > 0 ? 2 * h->log_capacity : 16;
        ptmc_model_event *grown = realloc(h->log, sizeof *grown * (size_t)capacity);
        if (grown == NULL)
            return ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
        h->log = grown;
        h->log_capacity = capacity;
    }
    h->log[h->n_log].time = t;
    h->log[h->n_log].element = k;
    h->log[h->n_log].from = from;
    h->log[h->n_log].to = to;
    h->n_log += 1;
    return PTMC_OK;
}

/* Record a mode change of element k at t; too many within the window is a Zeno error. */
static int ptmc_count(ptmc_model_system *s, ptmc_hybrid *h, int k, double t, char *message,
                      size_t size)
{
    const int capacity = PTMC_ZENO_EVENTS + 1;
    double *recent = h->recent[k];
    if (h->seen[k] < 0)
        h->seen[k] = h->n_seen++;
    recent[(h->recent_first[k] + h->recent_count[k]) % capacity] = t;
    h->recent_count[k] += 1;
    while (h->recent_count[k] > 0 && recent[h->recent_first[k]] < t - PTMC_ZENO_WINDOW) {
        h->recent_first[k] = (h->recent_first[k] + 1) % capacity;
        h->recent_count[k] -= 1;
    }
    if (h->recent_count[k] > PTMC_ZENO_EVENTS) {
        s->failure.time = t;
        s->failure.element = k;
        return ptmc_fail(message, size, PTMC_ERROR_ZENO, "element '%s' chatters: %d mode "
                         "changes within %g s up to t = %.9g s (Zeno behaviour)",
                         model_hybrid_names[k], h->recent_count[k], PTMC_ZENO_WINDOW, t);
    }
    return PTMC_OK;
}

/* The element with the most recent changes (the first counted among equals; 0 if none). */
static int ptmc_busiest(const ptmc_hybrid *h)
{
    int k, best = -1;
    for (k = 0; k < PTMC_NH; ++k)
        if (h->seen[k] >= 0 && (best < 0 || h->recent_count[k] > h->recent_count[best]
                                || (h->recent_count[k] == h->recent_count[best]
                                    && h->seen[k] < h->seen[best])))
            best = k;
    return best < 0 ? 0 : best;
}

/* ---- transitions ----------------------------------------------------------------------- */

/* Switch to modes; locking elements conserve momentum (the projection) and the kinetic
 * energy lost is booked to the first of them. Logs and counts the changes when log. */
static int ptmc_apply(ptmc_model_system *s, ptmc_hybrid *h, double t, double *y,
                      const double *modes, int log, char *message, size_t size)
{
    double before, loss;
    int k, locking = -1, status;
    for (k = 0; k < PTMC_NH; ++k) {
        h->old[k] = s->mode[k];
        if (locking < 0 && modes[k] != s->mode[k] && model_hybrid_logic[k] != PTMC_LOGIC_LASH
            && (int)modes[k] == PTMC_STUCK)
            locking = k;
    }
    before = ptmc_kinetic(s, y + PTMC_N);
    if ((status = ptmc_set_modes(s, modes, message, size)) != PTMC_OK)
        return status;
    ptmc_model_project(s, t, y);
    if (locking >= 0) {
        loss = ptmc_positive_part(before - ptmc_kinetic(s, y + PTMC_N));
        y[2 * PTMC_N + 1] += loss;
        y[2 * PTMC_N + 2 + locking] += loss;
    }
    for (k = 0; log && k < PTMC_NH; ++k) {
        int from = (int)h->old[k], to = (int)s->mode[k], logic = model_hybrid_logic[k];
        if (h->old[k] == s->mode[k])
            continue;
        if (strcmp(ptmc_mode_name(logic, from), ptmc_mode_name(logic, to)) != 0
            && (status = ptmc_log_event(h, t, k, from, to, message, size)) != PTMC_OK)
            return status;
        if ((status = ptmc_count(s, h, k, t, message, size)) != PTMC_OK)
            return status;
    }
    return PTMC_OK;
}

/* The torque tau element k would pass to b if it were locked now. */
static int ptmc_holding_torque(ptmc_model_system *s, ptmc_hybrid *h, int k, double t,
                               const double *y, double *tau, char *message, size_t size)
{
    int status, restored;
    memcpy(h->saved, s->mode, sizeof h->saved);
    memcpy(h->modes, s->mode, sizeof h->modes);
    h->modes[k] = PTMC_STUCK;
    status = ptmc_set_modes(s, h->modes, message, size);
    if (status == PTMC_OK) {
        memcpy(h->y, y, sizeof h->y);
        ptmc_model_project(s, t, h->y);
        ptmc_quantities(s, t, h->y, h->trial_values, h->trial_tau);
        *tau = h->trial_tau[k];
    }
    restored = ptmc_set_modes(s, h->saved, status == PTMC_OK ? message : NULL, size);
    return status != PTMC_OK ? status : restored;
}

/* The mode a lash takes: contact beyond +-b/2, gap between; on a boundary the sign of
 * the deflection rate decides. */
static int ptmc_lash_rule(double x, double x_rate, double half)
{
    double tol = 1e-12 * (fabs(half) > 1.0 ? fabs(half) : 1.0);
    if (fabs(x - half) <= tol)
        return x_rate > 0 ? PTMC_FORWARD : PTMC_FREE;
    if (fabs(x + half) <= tol)
        return x_rate < 0 ? PTMC_BACKWARD : PTMC_FREE;
    return x > half ? PTMC_FORWARD : (x < -half ? PTMC_BACKWARD : PTMC_FREE);
}

/* The rule of a one-way clutch: locks at w_rel = 0 unless the holding torque is negative
 * beyond the parallel friction; locked, releases when it is. */
static int ptmc_one_way_rule(ptmc_model_system *s, ptmc_hybrid *h, int k, double t,
                             const double *y, int *result, char *message, size_t size)
{
    const double *v = h->values + 6 * k;
    double hold = v[PTMC_PEAK] * ptmc_positive_part(v[PTMC_CAP]), needed = 0.0;
    int mode = (int)s->mode[k], status;
    if (mode == PTMC_FREE && v[PTMC_X] <= ptmc_speed_tolerance(y)) {
        if ((status = ptmc_holding_torque(s, h, k, t, y, &needed, message, size)) != PTMC_OK)
            return status;
        *result = needed + hold >= 0 ? PTMC_STUCK : PTMC_FREE;
    } else if (mode == PTMC_STUCK && h->tau[k] + hold < 0) {
        *result = PTMC_FREE;
    }
    return PTMC_OK;
}

/* The stick-slip rule of a clutch or brake. */
static int ptmc_friction_rule(ptmc_model_system *s, ptmc_hybrid *h, int k, double t,
                              const double *y, const int *slipped, const int *switched,
                              int *result, char *message, size_t size)
{
    const double *v = h->values + 6 * k;
    double x = v[PTMC_X], cap = v[PTMC_CAP], peak = v[PTMC_PEAK], tau = h->tau[k];
    double still = ptmc_speed_tolerance(y), needed = 0.0;
    int mode = (int)s->mode[k], at_rest, status;
    if (cap <= 0) {
        *result = PTMC_FREE;
        return PTMC_OK;
    }
    if (mode == PTMC_STUCK) {
        if (fabs(tau) > peak * cap)   /* it slips the way tau cannot hold */
            *result = tau > 0 ? PTMC_BACKWARD : PTMC_FORWARD;
        return PTMC_OK;
    }
    if (mode == PTMC_FREE && fabs(x) > still) {
        *result = x > 0 ? PTMC_FORWARD : PTMC_BACKWARD;
        return PTMC_OK;
    }
    at_rest = mode == PTMC_FREE || (mode == PTMC_FORWARD && x <= still)
              || (mode == PTMC_BACKWARD && x >= -still);
    if (at_rest && !slipped[k]) {   /* try to stick; else slide on the other way */
        if ((status = ptmc_holding_torque(s, h, k, t, y, &needed, message, size)) != PTMC_OK)
            return status;
        if (fabs(needed) <= peak * cap)
            *result = PTMC_STUCK;
        else if (mode == PTMC_FREE)
            *result = needed > 0 ? PTMC_BACKWARD : PTMC_FORWARD;
        else if (!switched[k])   /* w_rel reached 0 sliding: on the other way */
            *result = mode == PTMC_FORWARD ? PTMC_BACKWARD : PTMC_FORWARD;
    }
    return PTMC_OK;
}

/* The mode element k should take now (-1: no opinion), from h->values and h->tau;
 * slipped[k]: it slipped at this instant, switched[k]: it changed at this instant. */
static int ptmc_rule(ptmc_model_system *s, ptmc_hybrid *h, int k, double t, const double *y,
                     const int *slipped, const int *switched, int *result, char *message,
                     size_t size)
{
    const double *v = h->values + 6 * k;
    *result = -1;
    switch (model_hybrid_logic[k]) {
    case PTMC_LOGIC_LASH:
        *result = ptmc_lash_rule(v[PTMC_X], v[PTMC_X_RATE], v[PTMC_HALF]);
        return PTMC_OK;
    case PTMC_LOGIC_DOG:
        if ((int)s->mode[k] == PTMC_ARMED
            && h->arm_sign[k] * v[PTMC_X] <= ptmc_speed_tolerance(y))
            *result = PTMC_STUCK;
        return PTMC_OK;
    case PTMC_LOGIC_ONE_WAY:
        return ptmc_one_way_rule(s, h, k, t, y, result, message, size);
    default:
        return ptmc_friction_rule(s, h, k, t, y, slipped, switched, result, message, size);
    }
}

/* Apply the rules one element at a time until none changes (y is updated in place). */
static int ptmc_settle(ptmc_model_system *s, ptmc_hybrid *h, double t, double *y, int log,
                       char *message, size_t size)
{
    int slipped[PTMC_DIM(PTMC_NH)], switched[PTMC_DIM(PTMC_NH)], round, k, status;
    for (k = 0; k < PTMC_NH; ++k)
        slipped[k] = switched[k] = 0;
    for (round = 0; round < PTMC_MAX_ITERATIONS; ++round) {
        int changed = 0;
        ptmc_quantities(s, t, y, h->values, h->tau);
        for (k = 0; k < PTMC_NH && !changed; ++k) {
            int result;
            if ((status = ptmc_rule(s, h, k, t, y, slipped, switched, &result, message,
                                    size)))
                return status;
            if (result < 0 || result == (int)s->mode[k])
                continue;
            if ((int)s->mode[k] == PTMC_STUCK && result != PTMC_STUCK)
                slipped[k] = 1;
            switched[k] = 1;
            memcpy(h->modes, s->mode, sizeof h->modes);
            h->modes[k] = result;
            if ((status = ptmc_apply(s, h, t, y, h->modes, log, message, size)) != PTMC_OK) {
                if (status == PTMC_ERROR_TIE_UP) {   /* located at the element */
                    char prefix[PTMC_MESSAGE_SIZE];
                    snprintf(prefix, sizeof prefix, "at t = %.9g s '%s' turning %s makes ", t,
                             model_hybrid_names[k],
                             ptmc_mode_name(model_hybrid_logic[k], result));
                    ptmc_prepend(message, size, prefix);
                    s->failure.time = t;
                    s->failure.element = k;
                }
                return status;
            }
            changed = 1;
        }
        if (!changed)
            return PTMC_OK;
    }
    s->failure.time = t;
    s->failure.element = ptmc_busiest(h);
    return ptmc_fail(message, size, PTMC_ERROR_ZENO, "element '%s' keeps switching modes at "
                     "t = %.9g s (more than %d changes at one instant)",
                     model_hybrid_names[ptmc_busiest(h)], t, PTMC_MAX_ITERATIONS);
}

/* Whether gear state `state` locks constraint row `row`. */
static int ptmc_state_locks(int state, int row)
{
    int j;
    for (j = model_state_start[state]; j < model_state_start[state + 1]; ++j)
        if (model_state_locks[j] == row)
            return 1;
    return 0;
}

/* The scheduled action `index` at t: a gear state engages and disengages the dogs; an
 * engage of a synchronising dog arms it (or locks it at once when already synchronous). */
static int ptmc_schedule(ptmc_model_system *s, ptmc_hybrid *h, int index, double t, double *y,
                         char *message, size_t size)
{
    int action = model_schedule_actions[index], target = model_schedule_targets[index], k;
    int evaluated = 0, status;
    double *modes = h->modes;
    memcpy(modes, s->mode, sizeof h->modes);
    if (action == PTMC_SCHEDULE_STATE) {   /* engages the dogs it locks (a synchronising
                                             * one waits) */
        for (k = 0; k < PTMC_NH; ++k) {
            if (model_hybrid_logic[k] != PTMC_LOGIC_DOG)
                continue;
            if (!ptmc_state_locks(target, model_hybrid_rows[k]))
                modes[k] = PTMC_FREE;
            else if ((int)s->mode[k] == PTMC_FREE)
                modes[k] = model_hybrid_sync[k] ? PTMC_ARMED : PTMC_STUCK;
        }
    } else if (action == PTMC_SCHEDULE_ENGAGE) {
        modes[target] = model_hybrid_sync[target] ? PTMC_ARMED : PTMC_STUCK;
    } else {
        modes[target] = PTMC_FREE;
    }
    for (k = 0; k < PTMC_NH; ++k) {
        double x;
        if (modes[k] == s->mode[k] || model_hybrid_logic[k] != PTMC_LOGIC_DOG
            || (int)modes[k] != PTMC_ARMED)
            continue;
        if (!evaluated)
            ptmc_quantities(s, t, y, h->values, h->tau);
        evaluated = 1;
        x = h->values[6 * k + PTMC_X];
        if (fabs(x) <= ptmc_speed_tolerance(y))
            modes[k] = PTMC_STUCK;   /* already synchronous */
        else
            h->arm_sign[k] = x > 0 ? 1.0 : -1.0;
    }
    status = ptmc_apply(s, h, t, y, modes, 1, message, size);
    if (status == PTMC_ERROR_TIE_UP) {   /* located at the schedule line */
        char prefix[PTMC_MESSAGE_SIZE];
        snprintf(prefix, sizeof prefix, "at t = %.9g s the scheduled '%s %s' makes ", t,
                 action == PTMC_SCHEDULE_STATE ? "state" : (action == PTMC_SCHEDULE_ENGAGE
                                                            ? "engage" : "disengage"),
                 action == PTMC_SCHEDULE_STATE ? model_states[target]
                                               : model_hybrid_names[target]);
        ptmc_prepend(message, size, prefix);
        s->failure.time = t;
        s->failure.schedule = index;
    }
    return status;
}

/* At a stop before the end: the actions scheduled at t, the rules, re-projection.
 * *changed says whether the log grew (an event to record with rows before and after). */
static int ptmc_at_stop(ptmc_model_system *s, ptmc_hybrid *h, double t, double *y,
                        int *changed, char *message, size_t size)
{
    long count = h->n_log;
    double tol = 1e-12 * (fabs(t) > 1.0 ? fabs(t) : 1.0);
    int k, status;
    for (k = 0; k < PTMC_NSCH; ++k)
        if (fabs(h->schedule[k] - t) <= tol
            && (status = ptmc_schedule(s, h, k, t, y, message, size)) != PTMC_OK)
            return status;
    if ((status = ptmc_settle(s, h, t, y, 1, message, size)) != PTMC_OK)
        return status;
    ptmc_model_project(s, t, y);
    *changed = h->n_log > count;
    return PTMC_OK;
}
