/* ==== ptmc runtime, part 3 (runtime/c/ptmc_simulate.c): simulation and metadata ==== */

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

/* The breakpoints strictly inside (0, t_end), sorted and unique, then t_end. */
static int ptmc_stop_times(const double *p, double t_end, double *stops)
{
    double breakpoints[PTMC_DIM(PTMC_NB)];
    int k, n = 0, unique;
    model_breakpoints(p, breakpoints);
    for (k = 0; k < PTMC_NB; ++k)
        if (breakpoints[k] > 0 && breakpoints[k] < t_end * (1 - 1e-12))
            stops[n++] = breakpoints[k];
    qsort(stops, (size_t)n, sizeof(double), ptmc_compare);
    for (k = 0, unique = 0; k < n; ++k)
        if (unique == 0 || stops[k] != stops[unique - 1])
            stops[unique++] = stops[k];
    n = unique;
    stops[n++] = t_end;
    return n;
}

/* ---- simulation ------------------------------------------------------------------- */

static int ptmc_run(const double *p, double t_end, double dt_out, const ptmc_settings *o,
                    int state, ptmc_model_result *r)
{
    ptmc_model_system *s = NULL;
    ptmc_work *w = NULL;
    ptmc_output out;
    double *grid = NULL, stops[PTMC_NB + 1];
    int status, n_stops;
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
    if (w == NULL) {
        status = ptmc_fail(r->message, size, PTMC_ERROR_MEMORY, "out of memory");
        goto done;
    }
    if ((status = ptmc_model_initial_state(s, w->y, r->message, size)) != PTMC_OK)
        goto done;
    if ((status = ptmc_output_grid(t_end, dt_out, &grid, &out.n_grid, r->message, size)))
        goto done;
    n_stops = ptmc_stop_times(s->p, t_end, stops);
    r->data = malloc(sizeof(double) * (size_t)out.n_grid * PTMC_NC);
    if (r->data == NULL) {
        status = ptmc_fail(r->message, size, PTMC_ERROR_MEMORY, "out of memory");
        goto done;
    }
    for (k = 0; k < out.n_grid * PTMC_NC; ++k)
        r->data[k] = NAN;   /* rows that an error leaves unreached */
    r->rows = out.n_grid;
    r->columns = PTMC_NC;
    out.grid = grid;
    out.data = r->data;
    status = ptmc_integrate(s, w, &out, stops, n_stops, o, r->message, size);
    r->steps = out.steps;
    r->rejected = out.rejected;
    r->evaluations = out.evaluations;
done:
    free(grid);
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
    if (result != NULL)
        free(result->data);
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
    model_outputs_names, model_output_units, model_states,
};

const ptmc_model_model_info *ptmc_model_info(void)
{
    return &ptmc_info;
}

void ptmc_model_derive(double *p, const int *fixed)
{
    model_derive(p, fixed);
}
