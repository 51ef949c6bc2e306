/* ==== ptmc runtime, part 6 (runtime/c/ptmc_simulate.c): simulation and metadata ==== */

/* 0, dt_out, 2 dt_out, ... and t_end (dt_out 0: t_end / 500). */
static int ptmc_output_grid(double t_end, double dt_out, double **grid, long *n_grid,
                            char *message, size_t size)
{
    double dt = dt_out == 0.0 ? t_end / 500 : dt_out, count;
    long k, n;
    if (!(dt > 0))
        return ptmc_fail(message, size, PTMC_ERROR_ARGUMENT, "dt_out must be positive");
    count = floor(t_end / dt * (1 + 1e-12));
    if (!(count < 1e9))
        return ptmc_fail(message, size, PTMC_ERROR_ARGUMENT, "dt_out is too small for t_end "
                         "(%.6g output rows)", count + 1);
    n = (long)count + 1;
    *grid = malloc(sizeof(double) * (size_t)(n + 1));
    if (*grid == NULL)
        return ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
    for (k = 0; k < n; ++k)
        (*grid)[k] = (double)k * dt;
    if (t_end - (*grid)[n - 1] > 1e-9 * dt)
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
static int ptmc_stop_times(const double *p, double t_end, double *stops)
{
    double times[PTMC_DIM(PTMC_NB + PTMC_NSCH)];
    int k, n = 0, unique;
    model_breakpoints(p, times);
    model_schedule_times(p, times + PTMC_NB);
    for (k = 0; k < PTMC_NB + PTMC_NSCH; ++k)
        if (times[k] > 0 && times[k] < t_end * (1 - 1e-12))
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
        double te = out->event_rows[e * PTMC_NC];
        double tol = 1e-12 * (fabs(te) > 1.0 ? fabs(te) : 1.0), lo = te - 2 * tol;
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
static int ptmc_merge_rows(const ptmc_output *out, ptmc_model_result *r)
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
    r->data = malloc(sizeof(double) * (size_t)total * PTMC_NC);
    if (keys == NULL || replaced == NULL || r->data == NULL || r->kinds == NULL) {
        status = ptmc_fail(r->message, sizeof r->message, PTMC_ERROR_MEMORY, "out of memory");
        goto done;
    }
    ptmc_mark_event_times(out, replaced);
    for (k = 0; k < out->n_grid; ++k)
        if (!replaced[k]) {
            keys[n].time = out->data[k * PTMC_NC];
            keys[n].kind = PTMC_ROW_GRID;
            keys[n++].index = k;
        }
    for (k = 0; k < out->n_event_rows; ++k) {
        keys[n].time = out->event_rows[k * PTMC_NC];
        keys[n].kind = k % 2 == 0 ? PTMC_ROW_BEFORE : PTMC_ROW_AFTER;
        keys[n++].index = out->n_grid + k;
    }
    qsort(keys, (size_t)n, sizeof *keys, ptmc_compare_rows);
    for (k = 0; k < n; ++k) {
        long i = keys[k].index;
        const double *row = i < out->n_grid ? out->data + i * PTMC_NC
                                             : out->event_rows + (i - out->n_grid) * PTMC_NC;
        memcpy(r->data + k * PTMC_NC, row, sizeof(double) * PTMC_NC);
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
static int ptmc_start(ptmc_model_system *s, ptmc_hybrid *hy, double *y, char *message,
                      size_t size)
{
    int status = ptmc_model_initial_state(s, y, message, size);
    if (status != PTMC_OK || hy == NULL)
        return status;
    if ((status = ptmc_settle(s, hy, 0.0, y, 0, message, size)) != PTMC_OK)
        return status;
    ptmc_model_project(s, 0.0, y);
    return PTMC_OK;
}

/* Scheduled actions due at 0 act on the start, with event rows and log entries (as
 * runtime/simulate.py). */
static int ptmc_start_actions(ptmc_model_system *s, ptmc_hybrid *hy, ptmc_work *w,
                              ptmc_output *out, char *message, size_t size)
{
    int k;
    for (k = 0; k < PTMC_NSCH; ++k)
        if (fabs(hy->schedule[k]) <= 1e-12)
            return ptmc_stop_event(s, hy, w, out, 0.0, message, size);
    return PTMC_OK;
}

static int ptmc_run(const double *p, double t_end, double dt_out, const ptmc_settings *o,
                    int state, ptmc_model_result *r)
{
    ptmc_model_system *s = NULL;
    ptmc_work *w = NULL;
    ptmc_hybrid *hy = NULL;
    ptmc_output out;
    double *grid = NULL, stops[PTMC_NB + PTMC_NSCH + 1];
    int status, n_stops, merged;
    long k;
    size_t size = sizeof r->message;

    memset(&out, 0, sizeof out);
    if (!(t_end > 0))
        return ptmc_fail(r->message, size, PTMC_ERROR_ARGUMENT, "t_end must be positive");
    if (o->method != PTMC_DOPRI5 && o->method != PTMC_RK4)
        return ptmc_fail(r->message, size, PTMC_ERROR_ARGUMENT,
                         "unknown method %d (dopri5 or rk4)", o->method);
    if (o->method == PTMC_RK4 && !(o->dt > 0))
        return ptmc_fail(r->message, size, PTMC_ERROR_ARGUMENT, "rk4 needs a positive step dt");
    s = ptmc_system_create(p, state, 0, &status, r->message, size);
    if (s == NULL)
        return status;
    w = calloc(1, sizeof *w);
    hy = PTMC_EVENTS ? calloc(1, sizeof *hy) : NULL;
    if (w == NULL || (PTMC_EVENTS && hy == NULL)) {
        status = ptmc_fail(r->message, size, PTMC_ERROR_MEMORY, "out of memory");
        goto done;
    }
    if (hy != NULL)
        ptmc_hybrid_init(hy, s->p);
    if ((status = ptmc_start(s, hy, w->y, r->message, size)) != PTMC_OK)
        goto done;
    if ((status = ptmc_output_grid(t_end, dt_out, &grid, &out.n_grid, r->message, size)))
        goto done;
    n_stops = ptmc_stop_times(s->p, t_end, stops);
    out.data = malloc(sizeof(double) * (size_t)out.n_grid * PTMC_NC);
    if (out.data == NULL) {
        status = ptmc_fail(r->message, size, PTMC_ERROR_MEMORY, "out of memory");
        goto done;
    }
    for (k = 0; k < out.n_grid * PTMC_NC; ++k)
        out.data[k] = NAN;   /* rows that an error leaves unreached */
    out.grid = grid;
    status = hy != NULL ? ptmc_start_actions(s, hy, w, &out, r->message, size) : PTMC_OK;
    if (status == PTMC_OK)
        status = ptmc_integrate(s, hy, w, &out, stops, n_stops, o, r->message, size);
    r->steps = out.steps;
    r->rejected = out.rejected;
    r->evaluations = out.evaluations;
    r->columns = PTMC_NC;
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
    free(out.data);
    free(out.event_rows);
    if (hy != NULL)
        free(hy->log);
    free(hy);
    free(w);
    ptmc_model_system_free(s);
    return status;
}

int ptmc_model_simulate(const double *p, double t_end, double dt_out, int method,
                        double rtol, double atol, double dt, int state, long max_steps,
                        ptmc_model_result **result)
{
    ptmc_model_result *r = calloc(1, sizeof *r);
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
    o.max_steps = max_steps > 0 ? max_steps : PTMC_DEFAULT_MAX_STEPS;
    r->status = ptmc_run(p, t_end, dt_out, &o, state, r);
    return r->status;
}

void ptmc_model_free_result(ptmc_model_result *result)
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

int ptmc_model_check(const double *p, int state, int member, char *message, size_t size)
{
    double y[PTMC_NY];
    int status;
    ptmc_model_system *s = ptmc_system_create(p, state, member, &status, message, size);
    if (s == NULL)
        return status;
    status = ptmc_model_initial_state(s, y, message, size);
    ptmc_model_system_free(s);
    return status;
}

/* ---- metadata ---------------------------------------------------------------------- */

static const ptmc_model_model_info ptmc_info = {
    model_name, model_description, PTMC_GENERATOR, PTMC_N, PTMC_NP, PTMC_NO, PTMC_NR, PTMC_NS,
    PTMC_NC, model_coordinates, model_parameters, model_parameter_units, model_defaults,
    model_outputs_names, model_output_units, model_states, PTMC_NH, model_hybrid_names,
    model_hybrid_logic, PTMC_EVENTS,
};

const char *ptmc_model_mode_name(int element, int mode)
{
    if (element < 0 || element >= PTMC_NH)
        return "unknown";
    return ptmc_mode_name(model_hybrid_logic[element], mode);
}

const ptmc_model_model_info *ptmc_model_info(void)
{
    return &ptmc_info;
}

void ptmc_model_derive(double *p, const int *fixed)
{
    model_derive(p, fixed);
}
