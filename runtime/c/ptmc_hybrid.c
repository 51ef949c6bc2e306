/* ==== ptmc engine, part 4 (runtime/c/ptmc_hybrid.c): one loop over modes and rules ====
 *
 * runtime/hybrid.py for one parameter set, step for step. Every hybrid element's modes,
 * event functions and ordered rules come from the model (its tables and its event_values,
 * rule_when and rule_hold functions); nothing here knows an element kind. At a located
 * event, a stop or a schedule time the rules are applied element by element until nothing
 * changes; a change into a locking mode projects the state momentum-consistently and books
 * the kinetic energy an impulsive rule loses to its element. More than
 * PTMC_MAX_ITERATIONS rounds at one instant, or more than PTMC_ZENO_EVENTS changes of one
 * element within PTMC_ZENO_WINDOW, is a chattering (Zeno) error naming it.
 */

/* The discrete state of one run besides the modes (which the system holds). */
typedef struct {
    double *schedule;                  /* times of the scheduled actions [s] */
    /* the recent mode changes of each element, a ring buffer of times (Zeno guard) */
    double *recent;                    /* nh x (PTMC_ZENO_EVENTS + 1) */
    int *recent_first, *recent_count;
    long *seen;                        /* order of each element's first change */
    long n_seen;
    ptmc_event *log;                   /* the event log */
    long n_log, log_capacity;
    double *slipped, *switched;        /* per element: at this instant */
    /* scratch */
    double *when, *holding, *modes, *saved, *old, *y, *g;
    int *rule;                         /* per element: the rule that moved it (-1: none) */
} ptmc_hybrid;

static void ptmc_hybrid_free(ptmc_hybrid *h)
{
    if (h == NULL)
        return;
    free(h->schedule);
    free(h->recent);
    free(h->recent_first);
    free(h->recent_count);
    free(h->seen);
    free(h->log);
    free(h->slipped);
    free(h->switched);
    free(h->when);
    free(h->holding);
    free(h->modes);
    free(h->saved);
    free(h->old);
    free(h->y);
    free(h->g);
    free(h->rule);
    free(h);
}

static ptmc_hybrid *ptmc_hybrid_new(const ptmc_system *s)
{
    const ptmc_model *d = s->d;
    size_t nh = (size_t)d->nh;
    int k;
    ptmc_hybrid *h = calloc(1, sizeof *h);
    if (h == NULL)
        return NULL;
    h->schedule = ptmc_doubles((size_t)d->nsch);
    h->recent = ptmc_doubles(nh * (PTMC_ZENO_EVENTS + 1));
    h->recent_first = ptmc_ints(nh);
    h->recent_count = ptmc_ints(nh);
    h->seen = calloc(nh > 0 ? nh : 1, sizeof(long));
    h->slipped = ptmc_doubles(nh);
    h->switched = ptmc_doubles(nh);
    h->when = ptmc_doubles((size_t)d->n_rules);
    h->holding = ptmc_doubles(nh);
    h->modes = ptmc_doubles(nh);
    h->saved = ptmc_doubles(nh);
    h->old = ptmc_doubles(nh);
    h->y = ptmc_doubles((size_t)s->ny);
    h->g = ptmc_doubles((size_t)d->n_rules);
    h->rule = ptmc_ints(nh);
    if (h->schedule == NULL || h->recent == NULL || h->recent_first == NULL
        || h->recent_count == NULL || h->seen == NULL || h->slipped == NULL
        || h->switched == NULL || h->when == NULL || h->holding == NULL || h->modes == NULL
        || h->saved == NULL || h->old == NULL || h->y == NULL || h->g == NULL
        || h->rule == NULL) {
        ptmc_hybrid_free(h);
        return NULL;
    }
    d->schedule_times(s->p, h->schedule);
    for (k = 0; k < d->nh; ++k)
        h->seen[k] = -1;
    return h;
}

const char *ptmc_mode_name(const ptmc_model *d, int element, int mode)
{
    if (element < 0 || element >= d->nh || mode < 0
        || mode >= d->mode_start[element + 1] - d->mode_start[element])
        return "unknown";
    return d->mode_names[d->mode_start[element] + mode];
}

/* Speeds within this of 0 count as 0: PTMC_SPEED_TOLERANCE of the largest speed (at least
 * 1 rad/s). */
static double ptmc_still(const ptmc_system *s, const double *y)
{
    double top = 0.0;
    int i;
    for (i = 0; i < s->n; ++i) {
        double a = fabs(y[s->n + i]);
        if (a > top)
            top = a;
    }
    return PTMC_SPEED_TOLERANCE * (top > 1.0 ? top : 1.0);
}

/* The event functions of every element in its current mode at (t, y). */
static void ptmc_event_values(ptmc_system *s, ptmc_hybrid *h, double t, const double *y,
                              double *g)
{
    const double *q = y, *w = y + s->n, *z = y + 2 * s->n;
    (void)h;
    ptmc_constraint_forces(s, t, q, w, z);
    s->d->event_values(t, q, w, z, s->p, s->mode, s->lam_all, g);
}

/* ---- the event log and the Zeno guard -------------------------------------------------- */

static int ptmc_log_event(ptmc_hybrid *h, double t, int k, int from, int to, char *message,
                          size_t size)
{
    if (h->n_log == h->log_capacity) {
        long capacity = h->log_capacity > 0 ? 2 * h->log_capacity : 16;
        ptmc_event *grown = realloc(h->log, sizeof *grown * (size_t)capacity);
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
static int ptmc_count(ptmc_system *s, ptmc_hybrid *h, int k, double t, char *message,
                      size_t size)
{
    const int capacity = PTMC_ZENO_EVENTS + 1;
    double *recent = h->recent + (size_t)k * capacity;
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
                         s->d->info->hybrids[k], h->recent_count[k], PTMC_ZENO_WINDOW, t);
    }
    return PTMC_OK;
}

/* The element with the most recent changes (the first counted among equals; 0 if none). */
static int ptmc_busiest(const ptmc_system *s, const ptmc_hybrid *h)
{
    int k, best = -1;
    for (k = 0; k < s->d->nh; ++k)
        if (h->seen[k] >= 0 && (best < 0 || h->recent_count[k] > h->recent_count[best]
                                || (h->recent_count[k] == h->recent_count[best]
                                    && h->seen[k] < h->seen[best])))
            best = k;
    return best < 0 ? 0 : best;
}

/* ---- transitions ----------------------------------------------------------------------- */

/* Switch to modes (rule[k]: the rule that moved element k, -1 for none); the state is
 * re-imposed momentum-consistently, and the kinetic energy an impulsive rule loses is
 * booked to its element (the first such one). Logs and counts the changes when log. */
static int ptmc_apply(ptmc_system *s, ptmc_hybrid *h, double t, double *y,
                      const double *modes, const int *rule, int log, char *message,
                      size_t size)
{
    const ptmc_model *d = s->d;
    double before, loss;
    int k, impulsive = -1, status, e = 2 * s->n + d->nz;
    for (k = 0; k < d->nh; ++k) {
        h->old[k] = s->mode[k];
        if (impulsive < 0 && rule[k] >= 0 && d->rule_impulsive[rule[k]]
            && modes[k] != s->mode[k])
            impulsive = k;
    }
    before = ptmc_kinetic(s, y + s->n);
    if ((status = ptmc_switch(s, modes, t, message, size)) != PTMC_OK)
        return status;
    ptmc_project(s, t, y);
    if (impulsive >= 0) {
        loss = before - ptmc_kinetic(s, y + s->n);
        loss = 0.0 > loss ? 0.0 : loss;
        y[e + 1] += loss;
        y[e + 2 + impulsive] += loss;
    }
    for (k = 0; log && k < d->nh; ++k) {
        int from = (int)h->old[k], to = (int)s->mode[k];
        if (h->old[k] == s->mode[k])
            continue;
        if (strcmp(ptmc_mode_name(d, k, from), ptmc_mode_name(d, k, to)) != 0
            && (status = ptmc_log_event(h, t, k, from, to, message, size)) != PTMC_OK)
            return status;
        if ((status = ptmc_count(s, h, k, t, message, size)) != PTMC_OK)
            return status;
    }
    return PTMC_OK;
}

/* h->holding[k]: the torque element k would pass to b in its hold mode, from the trial
 * configuration with it there. */
static int ptmc_holding(ptmc_system *s, ptmc_hybrid *h, int k, double t, const double *y,
                        char *message, size_t size)
{
    const ptmc_model *d = s->d;
    int status, restored;
    memcpy(h->saved, s->mode, sizeof(double) * (size_t)d->nh);
    memcpy(h->modes, s->mode, sizeof(double) * (size_t)d->nh);
    h->modes[k] = d->hold_mode[k];
    status = ptmc_switch(s, h->modes, t, message, size);
    if (status == PTMC_OK) {
        memcpy(h->y, y, sizeof(double) * (size_t)s->ny);
        ptmc_project(s, t, h->y);
        ptmc_constraint_forces(s, t, h->y, h->y + s->n, h->y + 2 * s->n);
        h->holding[k] = -s->lam_all[d->hybrid_rows[k]];
    }
    restored = ptmc_switch(s, h->saved, t, status == PTMC_OK ? message : NULL, size);
    return status != PTMC_OK ? status : restored;
}

/* *index and *target of element k's first rule for `command` that applies now, or -1. */
static int ptmc_next_rule(ptmc_system *s, ptmc_hybrid *h, int k, double t, const double *y,
                          int command, int *index, int *target, char *message, size_t size)
{
    const ptmc_model *d = s->d;
    const double *q = y, *w = y + s->n, *z = y + 2 * s->n;
    int r, mode = (int)s->mode[k], evaluated = 0, held = 0, status;
    *index = *target = -1;
    for (r = 0; r < d->n_rules; ++r) {
        if (d->rule_element[r] != k || d->rule_command[r] != command
            || !(d->rule_source[r] >> mode & 1))
            continue;
        if (!evaluated) {
            ptmc_constraint_forces(s, t, q, w, z);
            d->rule_when(t, q, w, z, s->p, s->mode, s->lam_all, ptmc_still(s, y), h->slipped,
                         h->switched, h->when);
            evaluated = 1;
        }
        if (!h->when[r])
            continue;
        if (d->rule_needs_hold[r]) {
            if (!held) {
                memset(h->holding, 0, sizeof(double) * (size_t)d->nh);
                if ((status = ptmc_holding(s, h, k, t, y, message, size)) != PTMC_OK)
                    return status;
                ptmc_constraint_forces(s, t, q, w, z);
                d->rule_hold(t, q, w, z, s->p, s->mode, s->lam_all, h->holding, h->g);
                held = 1;
            }
            if (!h->g[r])
                continue;
        }
        *index = r;
        *target = d->rule_target[r];
        return PTMC_OK;
    }
    return PTMC_OK;
}

/* Apply the automatic rules until no element changes (y is updated in place). */
static int ptmc_settle(ptmc_system *s, ptmc_hybrid *h, double t, double *y, int log,
                       char *message, size_t size)
{
    const ptmc_model *d = s->d;
    int round, k, j, status;
    for (k = 0; k < d->nh; ++k)
        h->slipped[k] = h->switched[k] = 0.0;
    for (round = 0; round < PTMC_MAX_ITERATIONS; ++round) {
        int changed = 0;
        for (k = 0; k < d->nh && !changed; ++k) {
            int index, target;
            if ((status = ptmc_next_rule(s, h, k, t, y, PTMC_RULE_AUTOMATIC, &index, &target,
                                         message, size)) != PTMC_OK)
                return status;
            if (index < 0 || target == (int)s->mode[k])
                continue;
            if (ptmc_locks(d, k, s->mode[k]) && !ptmc_locks(d, k, target))
                h->slipped[k] = 1.0;
            h->switched[k] = 1.0;
            memcpy(h->modes, s->mode, sizeof(double) * (size_t)d->nh);
            h->modes[k] = target;
            for (j = 0; j < d->nh; ++j)
                h->rule[j] = j == k ? index : -1;
            status = ptmc_apply(s, h, t, y, h->modes, h->rule, log, message, size);
            if (status == PTMC_ERROR_TIE_UP) {   /* located at the element */
                char prefix[PTMC_MESSAGE_SIZE];
                snprintf(prefix, sizeof prefix, "at t = %.9g s '%s' turning %s makes ", t,
                         d->info->hybrids[k], ptmc_mode_name(d, k, target));
                ptmc_prepend(message, size, prefix);
                s->failure.time = t;
                s->failure.element = k;
            }
            if (status != PTMC_OK)
                return status;
            changed = 1;
        }
        if (!changed)
            return PTMC_OK;
    }
    s->failure.time = t;
    s->failure.element = ptmc_busiest(s, h);
    return ptmc_fail(message, size, PTMC_ERROR_ZENO, "element '%s' keeps switching modes at "
                     "t = %.9g s (more than %d changes at one instant)",
                     d->info->hybrids[ptmc_busiest(s, h)], t, PTMC_MAX_ITERATIONS);
}

/* Whether gear state `state` locks constraint row `row`. */
static int ptmc_state_locks(const ptmc_model *d, int state, int row)
{
    int j;
    for (j = d->state_start[state]; j < d->state_start[state + 1]; ++j)
        if (d->state_locks[j] == row)
            return 1;
    return 0;
}

/* Whether element k answers commands (engage, disengage). */
static int ptmc_commanded(const ptmc_model *d, int k)
{
    int r;
    for (r = 0; r < d->n_rules; ++r)
        if (d->rule_element[r] == k && d->rule_command[r] != PTMC_RULE_AUTOMATIC)
            return 1;
    return 0;
}

/* The scheduled action `index` at t: the command rules of the element it names, or, for a
 * gear state, engage or disengage of every element with commands as the state locks it. */
static int ptmc_schedule(ptmc_system *s, ptmc_hybrid *h, int index, double t, double *y,
                         char *message, size_t size)
{
    const ptmc_model *d = s->d;
    int action = d->schedule_actions[index], target = d->schedule_targets[index], k, status;
    double *modes = h->old;   /* (free until ptmc_apply copies the modes into it) */
    double *planned = ptmc_doubles((size_t)d->nh);
    if (planned == NULL)
        return ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
    memcpy(planned, s->mode, sizeof(double) * (size_t)d->nh);
    for (k = 0; k < d->nh; ++k)
        h->rule[k] = -1;
    for (k = 0; k < d->nh; ++k) {
        int command, rule, next;
        if (action == PTMC_SCHEDULE_STATE) {
            if (!ptmc_commanded(d, k))
                continue;
            command = ptmc_state_locks(d, target, d->hybrid_rows[k]) ? PTMC_RULE_ENGAGE
                                                                      : PTMC_RULE_DISENGAGE;
        } else if (k == target) {
            command = action == PTMC_SCHEDULE_ENGAGE ? PTMC_RULE_ENGAGE : PTMC_RULE_DISENGAGE;
        } else {
            continue;
        }
        if ((status = ptmc_next_rule(s, h, k, t, y, command, &rule, &next, message, size))
            != PTMC_OK) {
            free(planned);
            return status;
        }
        if (rule >= 0) {
            h->rule[k] = rule;
            planned[k] = next;
        }
    }
    (void)modes;
    status = ptmc_apply(s, h, t, y, planned, h->rule, 1, message, size);
    free(planned);
    if (status == PTMC_ERROR_TIE_UP) {   /* located at the schedule line */
        char prefix[PTMC_MESSAGE_SIZE];
        snprintf(prefix, sizeof prefix, "at t = %.9g s the scheduled '%s %s' makes ", t,
                 action == PTMC_SCHEDULE_STATE ? "state" : (action == PTMC_SCHEDULE_ENGAGE
                                                            ? "engage" : "disengage"),
                 action == PTMC_SCHEDULE_STATE ? d->info->states[target]
                                               : d->info->hybrids[target]);
        ptmc_prepend(message, size, prefix);
        s->failure.time = t;
        s->failure.schedule = index;
    }
    return status;
}

/* At a stop before the end: the actions scheduled at t, the rules, re-projection.
 * *changed says whether the log grew (an event to record with rows before and after). */
static int ptmc_at_stop(ptmc_system *s, ptmc_hybrid *h, double t, double *y, int *changed,
                        char *message, size_t size)
{
    long count = h->n_log;
    double tol = PTMC_TIME_TOLERANCE * (fabs(t) > 1.0 ? fabs(t) : 1.0);
    int k, status;
    for (k = 0; k < s->d->nsch; ++k)
        if (fabs(h->schedule[k] - t) <= tol
            && (status = ptmc_schedule(s, h, k, t, y, message, size)) != PTMC_OK)
            return status;
    if ((status = ptmc_settle(s, h, t, y, 1, message, size)) != PTMC_OK)
        return status;
    ptmc_project(s, t, y);
    *changed = h->n_log > count;
    return PTMC_OK;
}
