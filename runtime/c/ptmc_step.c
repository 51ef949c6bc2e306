/* ==== ptmc engine, part 8 (runtime/c/ptmc_step.c): a simulation advanced piece by piece ====
 *
 * The stepper of ptmc_engine.h (co-simulation: an FMU's doStep). It starts as
 * ptmc_simulate does (initial state, modes settled, actions due at 0) and each advance runs
 * ptmc_integrate() from the current time to the next one over a two-row grid, with the
 * breakpoints and schedule times inside as stops; one that falls on the end of the piece is
 * applied there (projection, or the scheduled actions and the rules), so that the next
 * piece starts after it. The event rows and the event log of a piece are dropped.
 */

struct ptmc_stepper {
    ptmc_system *s;
    ptmc_work *w;
    ptmc_hybrid *hy;
    ptmc_settings o;
    double t;            /* the current time [s] */
    double *row;         /* the result row at t */
    double *times;       /* breakpoints and schedule times (nb + nsch) */
    double *stops;       /* stops of one piece (nb + nsch + 1) */
    double *data;        /* the two grid rows of one piece */
    double *saved;       /* the state before a piece (kept on failure) */
};

void ptmc_stepper_free(ptmc_stepper *st)
{
    if (st == NULL)
        return;
    ptmc_hybrid_free(st->hy);
    ptmc_work_free(st->w);
    ptmc_system_free(st->s);
    free(st->row);
    free(st->times);
    free(st->stops);
    free(st->data);
    free(st->saved);
    free(st);
}

ptmc_stepper *ptmc_stepper_new(const ptmc_model *m, const double *p, int state, int method,
                               double rtol, double atol, double dt, int *status,
                               char *message, size_t size)
{
    ptmc_stepper *st = calloc(1, sizeof *st);
    ptmc_output out;
    double grid[1] = {0.0};
    int code = PTMC_OK;
    size_t nt = (size_t)(m->nb + m->nsch);
    memset(&out, 0, sizeof out);
    if (st == NULL) {
        code = ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
        goto done;
    }
    if (method != PTMC_DOPRI5 && method != PTMC_RK4 && method != PTMC_DOP853) {
        code = ptmc_fail(message, size, PTMC_ERROR_ARGUMENT, "unknown method %d", method);
        goto done;
    }
    if (method == PTMC_RK4 && !(dt > 0)) {
        code = ptmc_fail(message, size, PTMC_ERROR_ARGUMENT, "rk4 needs a positive step dt");
        goto done;
    }
    st->o.method = method;
    st->o.rtol = rtol;
    st->o.atol = atol;
    st->o.dt = dt;
    st->o.max_steps = PTMC_MAX_STEPS;
    st->o.monitor = NULL;
    st->s = ptmc_system_create(m, p, state, 0, &code, message, size);
    if (st->s == NULL)
        goto done;
    st->w = ptmc_work_new(st->s);
    st->hy = m->info->events ? ptmc_hybrid_new(st->s) : NULL;
    st->row = ptmc_doubles((size_t)st->s->nc);
    st->data = ptmc_doubles(2 * (size_t)st->s->nc);
    st->saved = ptmc_doubles((size_t)st->s->ny);
    st->times = ptmc_doubles(nt);
    st->stops = ptmc_doubles(nt + 1);
    if (st->w == NULL || (m->info->events && st->hy == NULL) || st->row == NULL
        || st->data == NULL || st->saved == NULL || st->times == NULL || st->stops == NULL) {
        code = ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
        goto done;
    }
    if ((code = ptmc_start(st->s, st->hy, st->w->y, message, size)) != PTMC_OK)
        goto done;
    if (st->hy != NULL) {
        out.nc = st->s->nc;
        out.grid = grid;
        code = ptmc_start_actions(st->s, st->hy, st->w, &out, message, size);
        free(out.event_rows);
        st->hy->n_log = 0;
        if (code != PTMC_OK)
            goto done;
    }
    st->t = 0.0;
    ptmc_outputs(st->s, 0.0, st->w->y, st->row);
done:
    if (status != NULL)
        *status = code;
    if (code != PTMC_OK) {
        ptmc_stepper_free(st);
        return NULL;
    }
    return st;
}

/* Whether t is one of the breakpoints or schedule times (to rounding). */
static int ptmc_is_stop_time(const ptmc_stepper *st, double t)
{
    double tol = PTMC_TIME_TOLERANCE * (fabs(t) > 1.0 ? fabs(t) : 1.0);
    int k;
    for (k = 0; k < st->s->d->nb + st->s->d->nsch; ++k)
        if (fabs(st->times[k] - t) <= tol)
            return 1;
    return 0;
}

int ptmc_stepper_advance(ptmc_stepper *st, double t_next, char *message, size_t size)
{
    const ptmc_model *d = st->s->d;
    ptmc_output out;
    double grid[2], span = t_next - st->t;
    int k, n = 0, status;
    if (!(span > 0))
        return span == 0 ? PTMC_OK : ptmc_fail(message, size, PTMC_ERROR_ARGUMENT,
                                               "cannot step back from t = %.9g s to %.9g s",
                                               st->t, t_next);
    d->breakpoints(st->s->p, st->times);
    d->schedule_times(st->s->p, st->times + d->nb);
    for (k = 0; k < d->nb + d->nsch; ++k)
        if (st->times[k] > st->t + PTMC_TIME_TOLERANCE * span
            && st->times[k] < t_next - PTMC_TIME_TOLERANCE * span)
            st->stops[n++] = st->times[k];
    qsort(st->stops, (size_t)n, sizeof(double), ptmc_compare);
    for (k = 0, status = 0; k < n; ++k)   /* unique */
        if (status == 0 || st->stops[k] != st->stops[status - 1])
            st->stops[status++] = st->stops[k];
    n = status;
    st->stops[n++] = t_next;
    memset(&out, 0, sizeof out);
    grid[0] = st->t;
    grid[1] = t_next;
    out.grid = grid;
    out.n_grid = 2;
    out.nc = st->s->nc;
    out.data = st->data;
    memcpy(st->saved, st->w->y, sizeof(double) * (size_t)st->s->ny);
    status = ptmc_integrate(st->s, st->hy, st->w, &out, st->stops, n, &st->o, message, size);
    if (status == PTMC_OK && ptmc_is_stop_time(st, t_next)) {
        if (st->hy == NULL)
            ptmc_project(st->s, t_next, st->w->y);
        else
            status = ptmc_stop_event(st->s, st->hy, st->w, &out, t_next, message, size);
    }
    free(out.event_rows);
    if (st->hy != NULL)
        st->hy->n_log = 0;
    if (status != PTMC_OK) {
        memcpy(st->w->y, st->saved, sizeof(double) * (size_t)st->s->ny);
        return status;
    }
    st->t = t_next;
    ptmc_outputs(st->s, t_next, st->w->y, st->row);
    return PTMC_OK;
}

double ptmc_stepper_time(const ptmc_stepper *st)
{
    return st->t;
}

const double *ptmc_stepper_row(const ptmc_stepper *st)
{
    return st->row;
}

void ptmc_stepper_set_parameter(ptmc_stepper *st, int k, double value)
{
    if (k >= 0 && k < st->s->d->np)
        st->s->p[k] = value;
}

void ptmc_stepper_derivatives(ptmc_stepper *st, double *dydt)
{
    ptmc_rhs(st->s, st->t, st->w->y, dydt);
}
