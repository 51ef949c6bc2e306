/* ==== ptmc engine, part 6 (runtime/c/ptmc_simulate.c): simulation and results ==== */

/* 0, dt_out, 2 dt_out, ... and t_end (dt_out 0: t_end / 500). */
static int ptmc_output_grid(double t_end, double dt_out, double **grid, long *n_grid,
                            char *message, size_t size)
{
    double dt = dt_out == 0.0 ? t_end / 500 : dt_out, count;
    long k, n;
    if (!(dt > 0))
        return ptmc_fail(message, size, PTMC_ERROR_ARGUMENT, "dt_out must be positive");
    count = floor(t_end / dt * (1 + PTMC_TIME_TOLERANCE));
    if (!(count < 1e9))
        return ptmc_fail(message, size, PTMC_ERROR_ARGUMENT, "dt_out is too small for t_end "
                         "(%.6g output rows)", count + 1);
    n = (long)count + 1;
    *grid = malloc(sizeof(double) * (size_t)(n + 1));
    if (*grid == NULL)
        return ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
    for (k = 0; k < n; ++k)
        (*grid)[k] = (double)k * dt;
    if (t_end - (*grid)[n - 1] > PTMC_GRID_END_TOLERANCE * dt)
        (*grid)[n++] = t_end;
    *n_grid = n;
    return PTMC_OK;
}

static int ptmc_compare(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* The breakpoints and schedule times strictly inside (0, t_end), sorted and unique, then
 * t_end. */
static int ptmc_stop_times(const ptmc_model *d, const double *p, double t_end, double *stops,
                           double *times)
{
    int k, n = 0, unique;
    d->breakpoints(p, times);
    d->schedule_times(p, times + d->nb);
    for (k = 0; k < d->nb + d->nsch; ++k)
        if (times[k] > 0 && times[k] < t_end * (1 - PTMC_TIME_TOLERANCE))
            stops[n++] = times[k];
    qsort(stops, (size_t)n, sizeof(double), ptmc_compare);
    for (k = 0, unique = 0; k < n; ++k)
        if (unique == 0 || stops[k] != stops[unique - 1])
            stops[unique++] = stops[k];
    n = unique;
    stops[n++] = t_end;
    return n;
}

/* ---- the rows of a result ----------------------------------------------------------- */

#define PTMC_ROW_BEFORE 0   /* kinds of rows: the row before an event, after it, grid */
#define PTMC_ROW_AFTER 1
#define PTMC_ROW_GRID 2

typedef struct {
    double time;
    int kind;
    long index;   /* grid rows first, then the event rows, in the order they were made */
} ptmc_row_key;

static int ptmc_compare_rows(const void *a, const void *b)
{
    const ptmc_row_key *x = a, *y = b;
    if (x->time != y->time)
        return x->time < y->time ? -1 : 1;
    if (x->kind != y->kind)
        return x->kind < y->kind ? -1 : 1;
    return (x->index > y->index) - (x->index < y->index);
}

/* Grid rows at an event time (to rounding) give way to the event's two rows. */
static void ptmc_mark_event_times(const ptmc_output *out, unsigned char *replaced)
{
    long e, k;
    for (e = 0; e < out->n_event_rows; e += 2) {
        double te = out->event_rows[e * out->nc];
        double tol = PTMC_TIME_TOLERANCE * (fabs(te) > 1.0 ? fabs(te) : 1.0), lo = te - 2 * tol;
        long first = 0, last = out->n_grid;
        while (first < last) {   /* the first grid time >= lo */
            long mid = first + (last - first) / 2;
            if (out->grid[mid] < lo)
                first = mid + 1;
            else
                last = mid;
        }
        for (k = first; k < out->n_grid && out->grid[k] <= te + 2 * tol; ++k)
            if (fabs(out->grid[k] - te) <= tol)
                replaced[k] = 1;
    }
}

/* The result's rows: the grid rows and the event rows in order of time, at one time the
 * row before an event first, then the row after it, then a grid row (runtime/simulate.py,
 * _hybrid_member). */
static int ptmc_merge_rows(const ptmc_output *out, ptmc_result *r)
{
    long total = out->n_grid + out->n_event_rows, n = 0, k;
    ptmc_row_key *keys;
    unsigned char *replaced;
    int status = PTMC_OK;
    r->kinds = malloc(sizeof(int) * (size_t)(total > 0 ? total : 1));
    if (out->n_event_rows == 0) {   /* the rows are the grid's (shared, not copied) */
        if (r->kinds == NULL)
            return ptmc_fail(r->message, sizeof r->message, PTMC_ERROR_MEMORY,
                             "out of memory");
        for (k = 0; k < out->n_grid; ++k)
            r->kinds[k] = PTMC_ROW_GRID;
        r->data = out->data;
        r->rows = out->n_grid;
        return PTMC_OK;
    }
    keys = malloc(sizeof *keys * (size_t)total);
    replaced = calloc((size_t)(out->n_grid > 0 ? out->n_grid : 1), 1);
    r->data = malloc(sizeof(double) * (size_t)total * out->nc);
    if (keys == NULL || replaced == NULL || r->data == NULL || r->kinds == NULL) {
        status = ptmc_fail(r->message, sizeof r->message, PTMC_ERROR_MEMORY, "out of memory");
        goto done;
    }
    ptmc_mark_event_times(out, replaced);
    for (k = 0; k < out->n_grid; ++k)
        if (!replaced[k]) {
            keys[n].time = out->data[k * out->nc];
            keys[n].kind = PTMC_ROW_GRID;
            keys[n++].index = k;
        }
    for (k = 0; k < out->n_event_rows; ++k) {
        keys[n].time = out->event_rows[k * out->nc];
        keys[n].kind = k % 2 == 0 ? PTMC_ROW_BEFORE : PTMC_ROW_AFTER;
        keys[n++].index = out->n_grid + k;
    }
    qsort(keys, (size_t)n, sizeof *keys, ptmc_compare_rows);
    for (k = 0; k < n; ++k) {
        long i = keys[k].index;
        const double *row = i < out->n_grid ? out->data + i * out->nc
                                             : out->event_rows + (i - out->n_grid) * out->nc;
        memcpy(r->data + k * out->nc, row, sizeof(double) * out->nc);
        r->kinds[k] = keys[k].kind;
    }
    r->rows = n;
done:
    free(keys);
    free(replaced);
    return status;
}

/* ---- simulation ------------------------------------------------------------------- */

/* The state at t = 0 in the configuration of the settled modes. */
static int ptmc_start(ptmc_system *s, ptmc_hybrid *hy, double *y, char *message,
                      size_t size)
{
    int status = ptmc_initial_state(s, y, message, size);
    if (status != PTMC_OK || hy == NULL)
        return status;
    if ((status = ptmc_settle(s, hy, 0.0, y, 0, message, size)) != PTMC_OK)
        return status;
    ptmc_project(s, 0.0, y);
    return PTMC_OK;
}

/* Scheduled actions due at 0 act on the start, with event rows and log entries (as
 * runtime/simulate.py). */
static int ptmc_start_actions(ptmc_system *s, ptmc_hybrid *hy, ptmc_work *w,
                              ptmc_output *out, char *message, size_t size)
{
    int k;
    for (k = 0; k < s->d->nsch; ++k)
        if (fabs(hy->schedule[k]) <= PTMC_TIME_TOLERANCE)
            return ptmc_stop_event(s, hy, w, out, 0.0, message, size);
    return PTMC_OK;
}

static int ptmc_run(const ptmc_model *d, const double *p, double t_end, double dt_out,
                    const ptmc_settings *o, int state, ptmc_result *r)
{
    ptmc_system *s = NULL;
    ptmc_work *w = NULL;
    ptmc_hybrid *hy = NULL;
    ptmc_output out;
    double *grid = NULL, *stops = NULL, *times = NULL;
    int status, n_stops, merged, events = d->info->events;
    size_t size = sizeof r->message;

    memset(&out, 0, sizeof out);
    if (!(t_end > 0))
        return ptmc_fail(r->message, size, PTMC_ERROR_ARGUMENT, "t_end must be positive");
    if (o->method != PTMC_DOPRI5 && o->method != PTMC_RK4 && o->method != PTMC_DOP853)
        return ptmc_fail(r->message, size, PTMC_ERROR_ARGUMENT,
                         "unknown method %d (dopri5, dop853 or rk4)", o->method);
    if (o->method == PTMC_RK4 && !(o->dt > 0))
        return ptmc_fail(r->message, size, PTMC_ERROR_ARGUMENT, "rk4 needs a positive step dt");
    s = ptmc_system_create(d, p, state, 0, &status, r->message, size);
    if (s == NULL)
        return status;
    s->row_parts = o->row_parts;
    out.nc = s->nc;
    w = ptmc_work_new(s);
    hy = events ? ptmc_hybrid_new(s) : NULL;
    stops = ptmc_doubles((size_t)(d->nb + d->nsch + 1));
    times = ptmc_doubles((size_t)(d->nb + d->nsch));
    if (w == NULL || (events && hy == NULL) || stops == NULL || times == NULL) {
        status = ptmc_fail(r->message, size, PTMC_ERROR_MEMORY, "out of memory");
        goto done;
    }
    if ((status = ptmc_start(s, hy, w->y, r->message, size)) != PTMC_OK)
        goto done;
    if ((status = ptmc_output_grid(t_end, dt_out, &grid, &out.n_grid, r->message, size)))
        goto done;
    n_stops = ptmc_stop_times(d, s->p, t_end, stops, times);
    out.data = malloc(sizeof(double) * (size_t)out.n_grid * (size_t)out.nc);
    if (out.data == NULL) {
        status = ptmc_fail(r->message, size, PTMC_ERROR_MEMORY, "out of memory");
        goto done;
    }
    /* (no fill: the rows are written in order, and a failed run keeps only those reached) */
    out.grid = grid;
    status = hy != NULL ? ptmc_start_actions(s, hy, w, &out, r->message, size) : PTMC_OK;
    if (status == PTMC_OK)
        status = ptmc_integrate(s, hy, w, &out, stops, n_stops, o, r->message, size);
    r->steps = out.steps;
    r->rejected = out.rejected;
    r->evaluations = out.evaluations;
    r->columns = out.nc;
    if (status != PTMC_OK)
        out.n_grid = out.next;   /* a failed run keeps the rows it reached */
    merged = ptmc_merge_rows(&out, r);
    if (status == PTMC_OK)
        status = merged;
    r->grid_rows = out.n_grid;   /* the grid rows and the event log move to the result */
    r->grid_data = out.data;
    out.data = NULL;
    if (hy != NULL) {
        r->events = hy->log;
        r->n_events = hy->n_log;
        hy->log = NULL;
    }
done:
    if (s != NULL) {
        r->fail_time = s->failure.time;
        r->fail_component = s->failure.component;
        r->fail_element = s->failure.element;
        r->fail_schedule = s->failure.schedule;
    }
    free(grid);
    free(stops);
    free(times);
    free(out.data);
    free(out.event_rows);
    ptmc_hybrid_free(hy);
    ptmc_work_free(w);
    ptmc_system_free(s);
    return status;
}

int ptmc_simulate(const ptmc_model *m, const double *p, double t_end, double dt_out,
                  int method, double rtol, double atol, double dt, int state, long max_steps,
                  ptmc_result **result)
{
    return ptmc_simulate_monitored(m, p, t_end, dt_out, method, rtol, atol, dt, state,
                                   max_steps, PTMC_ROW_ALL, NULL, result);
}

int ptmc_simulate_monitored(const ptmc_model *m, const double *p, double t_end,
                            double dt_out, int method, double rtol, double atol, double dt,
                            int state, long max_steps, int row_parts, ptmc_monitor *monitor,
                            ptmc_result **result)
{
    ptmc_result *r = calloc(1, sizeof *r);
    ptmc_settings o;
    *result = r;
    if (r == NULL)
        return PTMC_ERROR_MEMORY;
    r->fail_time = NAN;
    r->fail_component = r->fail_element = r->fail_schedule = -1;
    o.method = method;
    o.rtol = rtol;
    o.atol = atol;
    o.dt = dt;
    o.max_steps = max_steps > 0 ? max_steps : PTMC_MAX_STEPS;
    o.monitor = monitor;
    o.row_parts = row_parts;
    r->status = ptmc_run(m, p, t_end, dt_out, &o, state, r);
    return r->status;
}

void ptmc_free_result(ptmc_result *result)
{
    if (result != NULL) {
        if (result->grid_data != result->data)
            free(result->grid_data);
        free(result->data);
        free(result->kinds);
        free(result->events);
    }
    free(result);
}

int ptmc_check(const ptmc_model *m, const double *p, int state, int member, char *message,
               size_t size)
{
    double *y;
    int status;
    ptmc_system *s = ptmc_system_create(m, p, state, member, &status, message, size);
    if (s == NULL)
        return status;
    y = ptmc_doubles((size_t)s->ny);
    status = y == NULL ? ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory")
                       : ptmc_initial_state(s, y, message, size);
    free(y);
    ptmc_system_free(s);
    return status;
}
