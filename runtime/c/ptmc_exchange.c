/* ==== ptmc engine, part 9 (runtime/c/ptmc_exchange.c): a run driven by another solver ====
 *
 * Model exchange (an FMU's ModelExchange interface): the importer integrates the state y of
 * ptmc_engine.h (full coordinates q, w, the element states and the energy accumulators: a
 * fixed size whatever the modes) with its own solver; the engine gives dy/dt, the event
 * indicators and the event update. The right-hand side satisfies the active constraints
 * at the acceleration level, so a coordinate that a locked clutch ties to another follows
 * it; every event update projects y back onto the constraints (momentum-consistently).
 *
 * Event indicators: the event functions of ptmc_engine's event slots in the current modes
 * (unused slots 1), each plus a margin fixed when continuous time (re)starts: where a slot
 * starts at or below 0 (a clutch that just slipped has omega_rel = 0) the margin makes it
 * start at PTMC_EXCHANGE_MARGIN times max(1, |g|) above 0, so that its crossing below 0 is
 * still a sign change for the importer's root finder (the engine's integrator counts such a
 * slot from 0 in the same way: ptmc_restart_values).
 *
 * Time events: the breakpoints (edges of step, ramp, pulse) and the schedule times. In
 * continuous time the equations are evaluated at min(t, the left neighbour of the next
 * breakpoint), so that a source that jumps there changes only at its event (as the
 * engine's stages see the equations before a stop); the event update at a time event
 * applies the actions scheduled then, and at every event the rules until nothing changes.
 */

#define PTMC_EXCHANGE_MARGIN 1e-12

struct ptmc_exchange {
    ptmc_system *s;
    ptmc_hybrid *hy;      /* NULL when the modes never change */
    double t;             /* the current time [s] */
    double done;          /* time events up to this time are handled [s] */
    double *y, *saved, *row, *times, *g, *margin;
    int ng;               /* event indicators (0 without events) */
    int row_valid;        /* row holds the outputs at (t, y) */
};

void ptmc_exchange_free(ptmc_exchange *x)
{
    if (x == NULL)
        return;
    ptmc_hybrid_free(x->hy);
    ptmc_system_free(x->s);
    free(x->y);
    free(x->saved);
    free(x->row);
    free(x->times);
    free(x->g);
    free(x->margin);
    free(x);
}

/* The first time of breakpoints (and of the schedule times too when all) after `after`
 * (beyond the time tolerance); HUGE_VAL if none. */
static double ptmc_exchange_next(ptmc_exchange *x, double after, int all)
{
    const ptmc_model *d = x->s->d;
    double tol = PTMC_TIME_TOLERANCE * (fabs(after) > 1.0 ? fabs(after) : 1.0), best = HUGE_VAL;
    int k, count = all ? d->nb + d->nsch : d->nb;
    for (k = 0; k < count; ++k)
        if (x->times[k] > after + tol && x->times[k] < best)
            best = x->times[k];
    return best;
}

/* The time the equations are evaluated at in continuous time (see above). */
static double ptmc_exchange_time(ptmc_exchange *x)
{
    double next = ptmc_exchange_next(x, x->done, 0);
    double limit = next < HUGE_VAL ? nextafter(next, -HUGE_VAL) : HUGE_VAL;
    return x->t < limit ? x->t : limit;
}

/* The margins of the event indicators where continuous time restarts at (t, y). */
static void ptmc_exchange_margins(ptmc_exchange *x)
{
    int j;
    if (x->ng == 0)
        return;
    ptmc_event_values(x->s, x->hy, ptmc_exchange_time(x), x->y, x->g);
    for (j = 0; j < x->ng; ++j) {
        double g = x->g[j], a = fabs(g) > 1.0 ? fabs(g) : 1.0;
        x->margin[j] = g > 0 ? 0.0 : PTMC_EXCHANGE_MARGIN * a - g;
    }
}

ptmc_exchange *ptmc_exchange_new(const ptmc_model *m, const double *p, int state,
                                 int *status, char *message, size_t size)
{
    ptmc_exchange *x = calloc(1, sizeof *x);
    int code = PTMC_OK, k, changed = 0;
    if (x == NULL) {
        code = ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
        goto done;
    }
    x->s = ptmc_system_create(m, p, state, 0, &code, message, size);
    if (x->s == NULL)
        goto done;
    x->hy = m->info->events ? ptmc_hybrid_new(x->s) : NULL;
    x->ng = m->info->events ? m->n_events : 0;
    x->y = ptmc_doubles((size_t)x->s->ny);
    x->saved = ptmc_doubles((size_t)x->s->ny);
    x->row = ptmc_doubles((size_t)x->s->nc);
    x->times = ptmc_doubles((size_t)(m->nb + m->nsch));
    x->g = ptmc_doubles((size_t)m->n_events);
    x->margin = ptmc_doubles((size_t)m->n_events);
    if ((m->info->events && x->hy == NULL) || x->y == NULL || x->saved == NULL
        || x->row == NULL || x->times == NULL || x->g == NULL || x->margin == NULL) {
        code = ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
        goto done;
    }
    m->breakpoints(x->s->p, x->times);
    m->schedule_times(x->s->p, x->times + m->nb);
    if ((code = ptmc_start(x->s, x->hy, x->y, message, size)) != PTMC_OK)
        goto done;
    for (k = 0; x->hy != NULL && k < m->nsch; ++k)   /* the actions due at 0 */
        if (fabs(x->hy->schedule[k]) <= PTMC_TIME_TOLERANCE) {
            if ((code = ptmc_at_stop(x->s, x->hy, 0.0, x->y, &changed, message, size)))
                goto done;
            break;
        }
    if (x->hy != NULL)
        x->hy->n_log = 0;
    x->t = x->done = 0.0;
    ptmc_exchange_margins(x);
done:
    if (status != NULL)
        *status = code;
    if (code != PTMC_OK) {
        ptmc_exchange_free(x);
        return NULL;
    }
    return x;
}

int ptmc_exchange_size(const ptmc_exchange *x)
{
    return x->s->ny;
}

int ptmc_exchange_indicator_count(const ptmc_exchange *x)
{
    return x->ng;
}

double *ptmc_exchange_state(ptmc_exchange *x)
{
    x->row_valid = 0;   /* the caller may write it */
    return x->y;
}

void ptmc_exchange_set_time(ptmc_exchange *x, double t)
{
    x->t = t;
    x->row_valid = 0;
}

double ptmc_exchange_time_now(const ptmc_exchange *x)
{
    return x->t;
}

void ptmc_exchange_set_parameter(ptmc_exchange *x, int k, double value)
{
    if (k >= 0 && k < x->s->d->np)
        x->s->p[k] = value;
    x->row_valid = 0;
}

int ptmc_exchange_derivatives(ptmc_exchange *x, double *dydt, char *message, size_t size)
{
    double t = ptmc_exchange_time(x);
    ptmc_rhs(x->s, t, x->y, dydt);
    if (x->s->status != PTMC_OK)
        return ptmc_fail(message, size, x->s->status, "%s", x->s->message);
    return ptmc_check_rates(x->s, t, dydt, message, size);
}

int ptmc_exchange_indicators(ptmc_exchange *x, double *z, char *message, size_t size)
{
    int j;
    if (x->ng == 0)
        return PTMC_OK;
    ptmc_event_values(x->s, x->hy, ptmc_exchange_time(x), x->y, x->g);
    if (x->s->status != PTMC_OK)
        return ptmc_fail(message, size, x->s->status, "%s", x->s->message);
    for (j = 0; j < x->ng; ++j)
        z[j] = x->g[j] + x->margin[j];
    return PTMC_OK;
}

const double *ptmc_exchange_row(ptmc_exchange *x)
{
    if (!x->row_valid) {
        ptmc_outputs(x->s, ptmc_exchange_time(x), x->y, x->row);
        x->row_valid = 1;
    }
    return x->row;
}

int ptmc_exchange_check(ptmc_exchange *x, char *message, size_t size)
{
    return ptmc_check_state(x->s, x->t, x->y, message, size);
}

double ptmc_exchange_next_event(ptmc_exchange *x)
{
    return ptmc_exchange_next(x, x->done, 1);
}

int ptmc_exchange_event(ptmc_exchange *x, int *changed, char *message, size_t size)
{
    double t = x->t, tol = PTMC_TIME_TOLERANCE * (fabs(t) > 1.0 ? fabs(t) : 1.0);
    int timed = ptmc_exchange_next(x, x->done, 1) <= t + tol, status = PTMC_OK, k, any = 0;
    memcpy(x->saved, x->y, sizeof(double) * (size_t)x->s->ny);
    if ((status = ptmc_check_state(x->s, t, x->y, message, size)) != PTMC_OK)
        return status;
    if (x->hy == NULL) {
        ptmc_project(x->s, t, x->y);
    } else if (timed) {   /* the actions scheduled at t, the rules, the projection */
        status = ptmc_at_stop(x->s, x->hy, t, x->y, &any, message, size);
    } else {              /* a state event or a step of the importer: the rules */
        status = ptmc_settle(x->s, x->hy, t, x->y, 1, message, size);
        if (status == PTMC_OK)
            ptmc_project(x->s, t, x->y);
    }
    if (x->hy != NULL)
        x->hy->n_log = 0;
    if (status == PTMC_OK && x->s->status != PTMC_OK)
        status = ptmc_fail(message, size, x->s->status, "%s", x->s->message);
    if (status != PTMC_OK) {
        memcpy(x->y, x->saved, sizeof(double) * (size_t)x->s->ny);
        return status;
    }
    if (timed)
        x->done = t;
    x->row_valid = 0;
    *changed = 0;
    for (k = 0; k < x->s->ny; ++k)
        if (x->y[k] != x->saved[k])
            *changed = 1;
    ptmc_exchange_margins(x);
    return PTMC_OK;
}
