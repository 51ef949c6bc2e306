/* ==== ptmc engine, part 5 (runtime/c/ptmc_integrate.c): the integrators ====
 *
 * runtime/integrate.py for one parameter set: Dormand-Prince 5(4) with Hairer's error
 * norm, step-size control, starting step and dense output, and fixed-step RK4 that lands
 * on the output times; both stop exactly at the stops, where the state is projected (or,
 * with events, where the scheduled actions and the rules apply). With events, the event
 * functions are checked after every accepted step; the earliest crossing is located by
 * the Illinois method on the step's continuous extension (cubic Hermite for RK4), the
 * step is cut there, the rules give the new state and two rows (before, after) are kept.
 */

/* The Runge-Kutta pairs (ptmc_dopri5_*, ptmc_dop853_*: nodes c, rows of a flattened with
 * row i at i(i-1)/2, error weights e (and e3), dense-output weights d), generated from
 * ptmc's core/tableaus.py, the data the Python integrator uses too. */
/* @TABLEAUS@ */
#define PTMC_DOP853_STAGES 13   /* k[0..12]: k[12] = f(t + h, y_new) */
#define PTMC_DOP853_EXTENDED 16 /* 3 more stages for the continuous extension */
#define PTMC_MAX_K 16
#define PTMC_MAX_DENSE 8

typedef struct {
    int method;
    double rtol, atol, dt;
    long max_steps;
    ptmc_monitor *monitor;   /* polled once per step (NULL: none) */
    int row_parts;           /* what the rows hold (PTMC_ROW_*) */
} ptmc_settings;


/* The integrator's vectors, allocated once per run (no allocation inside the step loop). */
typedef struct {
    int ny, ng, nc;                                  /* state, event functions, row */
    double *y, *f, *y_new, *stage, *scale;
    double *k[PTMC_MAX_K];
    double *dense[PTMC_MAX_DENSE];  /* dopri5: 5 coefficients; dop853: y0 and F0..F6 */
    double dense_t0, dense_h;       /* dop853: the step whose dense output was made */
    int dense_ready;                /* dop853: dense[] holds the last accepted step's */
    double *row_state;
    double *g_prev, *g_new, *g_trial;                /* event functions */
    double *row_before, *row_after;                  /* an event's rows */
    double *err;         /* the last attempt's error estimate (dop853: its 5th-order one) */
    int limiting;        /* the component with the largest error in the last attempt, set by
                          * ptmc_find_limiting only where a message names it */
    int nonfinite_step;  /* the last attempt's stages were not finite */
    int rk4;             /* fixed steps: no error estimate (limiting stays 0) */
} ptmc_work;

static void ptmc_work_free(ptmc_work *w)
{
    int j;
    if (w == NULL)
        return;
    free(w->y);
    free(w->f);
    free(w->y_new);
    free(w->stage);
    free(w->scale);
    free(w->err);
    for (j = 0; j < PTMC_MAX_K; ++j)
        free(w->k[j]);
    for (j = 0; j < PTMC_MAX_DENSE; ++j)
        free(w->dense[j]);
    free(w->row_state);
    free(w->g_prev);
    free(w->g_new);
    free(w->g_trial);
    free(w->row_before);
    free(w->row_after);
    free(w);
}

/* The integrator's vectors for a system, allocated once per run. */
static ptmc_work *ptmc_work_new(const ptmc_system *s)
{
    ptmc_work *w = calloc(1, sizeof *w);
    size_t ny = (size_t)s->ny, ng = (size_t)s->d->n_events, nc = (size_t)s->nc;
    int j, ok;
    if (w == NULL)
        return NULL;
    w->ny = s->ny;
    w->ng = s->d->n_events;
    w->nc = s->nc;
    w->y = ptmc_doubles(ny);
    w->f = ptmc_doubles(ny);
    w->y_new = ptmc_doubles(ny);
    w->stage = ptmc_doubles(ny);
    w->scale = ptmc_doubles(ny);
    w->err = ptmc_doubles(ny);
    w->row_state = ptmc_doubles(ny);
    w->g_prev = ptmc_doubles(ng);
    w->g_new = ptmc_doubles(ng);
    w->g_trial = ptmc_doubles(ng);
    w->row_before = ptmc_doubles(nc);
    w->row_after = ptmc_doubles(nc);
    ok = w->y && w->f && w->y_new && w->stage && w->scale && w->err && w->row_state && w->g_prev
         && w->g_new && w->g_trial && w->row_before && w->row_after;
    for (j = 0; j < PTMC_MAX_K; ++j)
        ok = (w->k[j] = ptmc_doubles(ny)) != NULL && ok;
    for (j = 0; j < PTMC_MAX_DENSE; ++j)
        ok = (w->dense[j] = ptmc_doubles(ny)) != NULL && ok;
    if (!ok) {
        ptmc_work_free(w);
        return NULL;
    }
    return w;
}

/* The output of one run: rows on the grid, event rows, step statistics. */
typedef struct {
    const double *grid;
    long n_grid, next;   /* next: the first grid row not yet written */
    int nc;              /* values per row */
    double *data;        /* n_grid x nc */
    double *event_rows;  /* at every event a row before and a row after it, nc each */
    long n_event_rows, event_capacity;
    long steps, rejected, evaluations;
} ptmc_output;

/* numpy.minimum and numpy.maximum: a NaN in either argument gives NaN. */
static double ptmc_minimum(double a, double b)
{
    return (a != a || b != b) ? a + b : (a < b ? a : b);
}

static double ptmc_maximum(double a, double b)
{
    return (a != a || b != b) ? a + b : (a > b ? a : b);
}

/* Sum as numpy's pairwise summation does, so that error norms agree to the last bit. */
static double ptmc_pairwise_sum(const double *a, long n)
{
    long i, j;
    if (n < 8) {
        double sum = 0.0;
        for (i = 0; i < n; ++i)
            sum += a[i];
        return sum;
    }
    if (n <= 128) {
        double r[8], sum;
        for (j = 0; j < 8; ++j)
            r[j] = a[j];
        for (i = 8; i < n - (n % 8); i += 8)
            for (j = 0; j < 8; ++j)
                r[j] += a[i + j];
        sum = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; ++i)
            sum += a[i];
        return sum;
    } else {
        long half = n / 2;
        half -= half % 8;
        return ptmc_pairwise_sum(a, half) + ptmc_pairwise_sum(a + half, n - half);
    }
}

/* sqrt(mean((x / scale)^2)): Hairer's error norm. */
static double ptmc_norm(int ny, const double *x, const double *scale, double *squares)
{
    int i;
    for (i = 0; i < ny; ++i) {
        double v = x[i] / scale[i];
        squares[i] = v * v;
    }
    return sqrt(ptmc_pairwise_sum(squares, ny) / ny);
}

/* acc = sum_j coef[j] k[j] over the nonzero coefficients, in order (j outermost, so the
 * inner loops run over contiguous state components and vectorise). */
static void ptmc_weighted_sum(int ny, const double *coef, int count, double *const *k,
                              double *restrict acc)
{
    int i, j, first = 1;
    for (j = 0; j < count; ++j) {
        const double c = coef[j];
        if (c == 0.0)
            continue;
        if (first) {
            for (i = 0; i < ny; ++i)
                acc[i] = c * k[j][i];
            first = 0;
        } else {
            for (i = 0; i < ny; ++i)
                acc[i] += c * k[j][i];
        }
    }
    if (first)
        for (i = 0; i < ny; ++i)
            acc[i] = 0.0;
}

/* out = y + h * sum_j coef[j] k[j]; out must not alias y or k. */
static void ptmc_combine(int ny, const double *y, double h, const double *coef, int count,
                         double *const *k, double *out)
{
    int i;
    ptmc_weighted_sum(ny, coef, count, k, out);
    for (i = 0; i < ny; ++i)
        out[i] = y[i] + h * out[i];
}

/* Hairer's starting step size (Solving ODE I, II.4). */
static double ptmc_initial_step(ptmc_system *s, ptmc_work *w, double t, double span,
                                const ptmc_settings *o)
{
    double d0, d1, d2, h0, h1, top, *f1 = w->k[1], *squares = w->k[2];
    int i;
    for (i = 0; i < w->ny; ++i)
        w->scale[i] = o->atol + o->rtol * fabs(w->y[i]);
    d0 = ptmc_norm(w->ny, w->y, w->scale, squares);
    d1 = ptmc_norm(w->ny, w->f, w->scale, squares);
    h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / (d1 > 0 ? d1 : 1.0);
    h0 = ptmc_minimum(h0, span);
    for (i = 0; i < w->ny; ++i)
        w->stage[i] = w->y[i] + h0 * w->f[i];
    ptmc_rhs(s, t + h0, w->stage, f1);
    for (i = 0; i < w->ny; ++i)
        w->stage[i] = f1[i] - w->f[i];
    d2 = ptmc_norm(w->ny, w->stage, w->scale, squares) / h0;
    top = ptmc_maximum(d1, d2);
    h1 = top <= 1e-15 ? ptmc_maximum(1e-6, h0 * 1e-3)
                      : pow(0.01 / (top > 0 ? top : 1.0), o->method == PTMC_DOP853 ? 0.125 : 0.2);
    return ptmc_minimum(ptmc_minimum(100 * h0, h1), span);
}

/* The component that limited the last attempt (the first non-finite one, if any): the
 * largest |err_i / scale_i|, found only for a message. */
static void ptmc_find_limiting(ptmc_work *w)
{
    double top = -1.0;
    int i;
    w->limiting = 0;
    for (i = 0; i < w->ny; ++i) {
        double ratio = fabs(w->err[i] / w->scale[i]);
        if (!(ratio <= HUGE_VAL))
            ratio = HUGE_VAL;
        if (ratio > top) {
            top = ratio;
            w->limiting = i;
        }
    }
}

/* One Dormand-Prince step from (t, y, f = k[0]): y_new, k[6] = f(y_new) and the dense
 * output coefficients; returns the error norm. Stage times are clamped to t_limit, the
 * left neighbour of a stop that the step ends at (+inf otherwise), so that a source that
 * jumps at the stop does not leak into this step. */
static double ptmc_dopri_step(ptmc_system *s, ptmc_work *w, double t, double h,
                              double t_limit, const ptmc_settings *o)
{
    int i, stage;
    double *err = w->err;
    memcpy(w->k[0], w->f, sizeof(double) * (size_t)w->ny);
    for (stage = 1; stage < 7; ++stage) {
        ptmc_combine(w->ny, w->y, h, ptmc_dopri5_a + stage * (stage - 1) / 2, stage, w->k,
                     w->stage);
        ptmc_rhs(s, ptmc_minimum(t + ptmc_dopri5_c[stage] * h, t_limit), w->stage,
                       w->k[stage]);
    }
    ptmc_combine(w->ny, w->y, h, ptmc_dopri5_a + 15, 6, w->k, w->y_new);
    ptmc_weighted_sum(w->ny, ptmc_dopri5_e, 7, w->k, err);
    for (i = 0; i < w->ny; ++i) {
        err[i] = h * err[i];
        w->scale[i] = o->atol + o->rtol * ptmc_maximum(fabs(w->y[i]), fabs(w->y_new[i]));
    }
    ptmc_weighted_sum(w->ny, ptmc_dopri5_d, 7, w->k, w->dense[4]);
    for (i = 0; i < w->ny; ++i) {
        double ydiff = w->y_new[i] - w->y[i], bspl = h * w->k[0][i] - ydiff;
        w->dense[0][i] = w->y[i];
        w->dense[1][i] = ydiff;
        w->dense[2][i] = bspl;
        w->dense[3][i] = ydiff - h * w->k[6][i] - bspl;
        w->dense[4][i] = h * w->dense[4][i];
    }
    return ptmc_norm(w->ny, err, w->scale, w->row_state);
}

/* One Dormand-Prince 8(5,3) step from (t, y, f = k[0]): y_new and k[12] = f(y_new);
 * returns Hairer's error norm of DOP853, |h| E5 / sqrt(n (E5 + 0.01 E3)) with E5, E3 the
 * sums of squares of the two scaled error estimates. The continuous extension is made
 * later, only for a step that needs it (ptmc_dop853_dense). */
static double ptmc_dop853_step(ptmc_system *s, ptmc_work *w, double t, double h,
                               double t_limit, const ptmc_settings *o)
{
    int i, stage, last = PTMC_DOP853_STAGES - 1;
    double *err5 = w->stage, *err3 = w->dense[7], e5, e3;
    memcpy(w->k[0], w->f, sizeof(double) * (size_t)w->ny);
    for (stage = 1; stage <= last; ++stage) {
        ptmc_combine(w->ny, w->y, h, ptmc_dop853_a + stage * (stage - 1) / 2, stage, w->k,
                     stage == last ? w->y_new : w->stage);
        ptmc_rhs(s, ptmc_minimum(t + ptmc_dop853_c[stage] * h, t_limit),
                 stage == last ? w->y_new : w->stage, w->k[stage]);
    }
    w->dense_ready = 0;
    ptmc_weighted_sum(w->ny, ptmc_dop853_e, PTMC_DOP853_STAGES, w->k, w->err);
    ptmc_weighted_sum(w->ny, ptmc_dop853_e3, PTMC_DOP853_STAGES, w->k, err3);
    for (i = 0; i < w->ny; ++i) {
        w->scale[i] = o->atol + o->rtol * ptmc_maximum(fabs(w->y[i]), fabs(w->y_new[i]));
        err5[i] = w->err[i] / w->scale[i];
        err3[i] /= w->scale[i];
        err5[i] = err5[i] * err5[i];
        err3[i] = err3[i] * err3[i];
    }
    e5 = ptmc_pairwise_sum(err5, w->ny);
    e3 = ptmc_pairwise_sum(err3, w->ny);
    if (e5 == 0.0 && e3 == 0.0)
        return 0.0;
    return fabs(h) * e5 / sqrt((e5 + 0.01 * e3) * w->ny);
}

/* The continuous extension of the DOP853 step [t0, t0 + h] just accepted (w->y at t0,
 * w->y_new, k[0..12]): 3 more stages, then y0 and F0..F6 in w->dense. */
static void ptmc_dop853_dense(ptmc_system *s, ptmc_work *w, double t0, double h,
                              double t_limit)
{
    int i, j, stage, n = PTMC_DOP853_EXTENDED;
    for (stage = PTMC_DOP853_STAGES; stage < n; ++stage) {
        ptmc_combine(w->ny, w->y, h, ptmc_dop853_a + stage * (stage - 1) / 2, stage, w->k,
                     w->stage);
        ptmc_rhs(s, ptmc_minimum(t0 + ptmc_dop853_c[stage] * h, t_limit), w->stage,
                 w->k[stage]);
    }
    for (j = 0; j < 4; ++j)
        ptmc_weighted_sum(w->ny, ptmc_dop853_d + j * n, n, w->k, w->dense[4 + j]);
    for (i = 0; i < w->ny; ++i) {
        double dy = w->y_new[i] - w->y[i];
        w->dense[0][i] = w->y[i];
        w->dense[1][i] = dy;
        w->dense[2][i] = h * w->k[0][i] - dy;
        w->dense[3][i] = 2 * dy - h * (w->k[PTMC_DOP853_STAGES - 1][i] + w->k[0][i]);
        for (j = 4; j < 8; ++j)
            w->dense[j][i] = h * w->dense[j][i];
    }
    w->dense_t0 = t0;
    w->dense_h = h;
    w->dense_ready = 1;
}

/* One classical RK4 step: y_new and k[6] = f(t + h, y_new). */
static void ptmc_rk4_step(ptmc_system *s, ptmc_work *w, double t, double h,
                          double t_limit)
{
    int i;
    double *k1 = w->f, *k2 = w->k[1], *k3 = w->k[2], *k4 = w->k[3];
    for (i = 0; i < w->ny; ++i)
        w->stage[i] = w->y[i] + h / 2 * k1[i];
    ptmc_rhs(s, ptmc_minimum(t + h / 2, t_limit), w->stage, k2);
    for (i = 0; i < w->ny; ++i)
        w->stage[i] = w->y[i] + h / 2 * k2[i];
    ptmc_rhs(s, ptmc_minimum(t + h / 2, t_limit), w->stage, k3);
    for (i = 0; i < w->ny; ++i)
        w->stage[i] = w->y[i] + h * k3[i];
    ptmc_rhs(s, ptmc_minimum(t + h, t_limit), w->stage, k4);
    for (i = 0; i < w->ny; ++i)
        w->y_new[i] = w->y[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    ptmc_rhs(s, ptmc_minimum(t + h, t_limit), w->y_new, w->k[6]);
}

/* ---- output rows ------------------------------------------------------------------- */

/* Rows for grid times equal to t (to rounding), from the state y at t. */
static void ptmc_fill_at(ptmc_system *s, ptmc_output *out, double t, const double *y)
{
    double tol = PTMC_TIME_TOLERANCE * (fabs(t) > 1.0 ? fabs(t) : 1.0);
    while (out->next < out->n_grid && fabs(out->grid[out->next] - t) <= tol) {
        ptmc_outputs(s, out->grid[out->next], y, out->data + out->next * out->nc);
        out->next += 1;
    }
}

/* y(t) on the step [t0, t0 + h] just taken: its continuous extension (dopri5; dop853 after
 * ptmc_dop853_dense) or the cubic Hermite polynomial through its ends (rk4; w->y, w->f at
 * t0 and w->y_new, w->k[6]). */
static void ptmc_interpolate(const ptmc_work *w, int method, double t0, double h, double t,
                             double *out)
{
    double th = (t - t0) / h, h00, h10, h01, h11;
    int i;
    if (method == PTMC_DOP853) {   /* y0 + x(F0 + (1-x)(F1 + x(F2 + (1-x)(F3 + ...)))) */
        double *const *F = w->dense + 1;
        for (i = 0; i < w->ny; ++i)
            out[i] = w->dense[0][i] + th * (F[0][i] + (1 - th) * (F[1][i] + th * (
                F[2][i] + (1 - th) * (F[3][i] + th * (F[4][i] + (1 - th) * (
                F[5][i] + th * F[6][i]))))));
        return;
    }
    if (method == PTMC_DOPRI5) {
        for (i = 0; i < w->ny; ++i)
            out[i] = w->dense[0][i] + th * (w->dense[1][i] + (1 - th) * (
                w->dense[2][i] + th * (w->dense[3][i] + (1 - th) * w->dense[4][i])));
        return;
    }
    h00 = (1 + 2 * th) * ((1 - th) * (1 - th));
    h10 = th * ((1 - th) * (1 - th));
    h01 = (th * th) * (3 - 2 * th);
    h11 = (th * th) * (th - 1);
    for (i = 0; i < w->ny; ++i)
        out[i] = h00 * w->y[i] + h10 * h * w->f[i] + h01 * w->y_new[i] + h11 * h * w->k[6][i];
}

/* Whether a grid row lies strictly before t1 (to rounding) and is not yet written: the
 * step ending at t1 must interpolate. */
static int ptmc_row_inside(const ptmc_output *out, double t1)
{
    double tol = PTMC_TIME_TOLERANCE * (fabs(t1) > 1.0 ? fabs(t1) : 1.0);
    return out->next < out->n_grid && out->grid[out->next] < t1 - tol;
}

/* Rows for grid times strictly before t1 within the step [t0, t0 + h], interpolated. */
static void ptmc_fill_between(ptmc_system *s, ptmc_work *w, ptmc_output *out, int method,
                              double t0, double h, double t1)
{
    double tol = PTMC_TIME_TOLERANCE * (fabs(t1) > 1.0 ? fabs(t1) : 1.0);
    while (out->next < out->n_grid && out->grid[out->next] < t1 - tol) {
        ptmc_interpolate(w, method, t0, h, out->grid[out->next], w->row_state);
        ptmc_outputs(s, out->grid[out->next], w->row_state,
                           out->data + out->next * out->nc);
        out->next += 1;
    }
}

/* Keep w->row_before and w->row_after as an event's two rows. */
static int ptmc_keep_event_rows(ptmc_work *w, ptmc_output *out, char *message, size_t size)
{
    if (out->n_event_rows + 2 > out->event_capacity) {
        long capacity = out->event_capacity > 0 ? 2 * out->event_capacity : 32;
        double *grown = realloc(out->event_rows, sizeof(double) * (size_t)capacity * out->nc);
        if (grown == NULL)
            return ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
        out->event_rows = grown;
        out->event_capacity = capacity;
    }
    memcpy(out->event_rows + out->n_event_rows * out->nc, w->row_before,
           sizeof(double) * (size_t)out->nc);
    memcpy(out->event_rows + (out->n_event_rows + 1) * out->nc, w->row_after,
           sizeof(double) * (size_t)out->nc);
    out->n_event_rows += 2;
    return PTMC_OK;
}

/* ---- events ------------------------------------------------------------------------ */

/* The event functions where integration (re)starts, negative ones taken as 0: a rule
 * decides on a boundary by a rate (a lash at delta = b/2 separating), so its mode's event
 * function may start a rounding amount below 0; counted from 0, a return across the
 * boundary within the next step is still a crossing (as integrate._restart_values). */
static void ptmc_restart_values(ptmc_system *s, ptmc_hybrid *hy, double t, ptmc_work *w)
{
    int j;
    ptmc_event_values(s, hy, t, w->y, w->g_prev);
    for (j = 0; j < w->ng; ++j)
        if (w->g_prev[j] < 0)
            w->g_prev[j] = 0.0;
}

/* Whether an event function went from >= 0 to < 0, or from > 0 to <= 0. */
static int ptmc_crossed(double g0, double g1)
{
    return (g0 >= 0 && g1 < 0) || (g0 > 0 && g1 <= 0);
}

/* Event function j at time t of the step [t0, t0 + h], on its interpolant. */
static double ptmc_event_at(ptmc_system *s, ptmc_hybrid *hy, ptmc_work *w, int method,
                            double t0, double h, double t, int j)
{
    ptmc_interpolate(w, method, t0, h, t, w->row_state);
    ptmc_event_values(s, hy, t, w->row_state, w->g_trial);
    return w->g_trial[j];
}

/* The time at which event function j crosses within [ta, tb], g_j(ta) = ga on the valid
 * side, by the Illinois method; returns the crossed side's end, where g_j < 0 if it is
 * anywhere (a value of exactly 0 is still valid: the rules switch below it). */
static double ptmc_locate(ptmc_system *s, ptmc_hybrid *hy, ptmc_work *w, int method,
                          double t0, double h, int j, double ta, double tb, double ga)
{
    double gb = ptmc_event_at(s, hy, w, method, t0, h, tb, j);
    int side = 0, iteration;
    for (iteration = 0; iteration < PTMC_LOCATE_ITERATIONS; ++iteration) {
        double tol = PTMC_LOCATE_ROUNDING * fabs(tb), tm, gm;
        if (tb - ta <= (tol > PTMC_LOCATE_TOLERANCE ? tol : PTMC_LOCATE_TOLERANCE))
            break;
        tm = gb != ga ? tb - gb * (tb - ta) / (gb - ga) : 0.5 * (ta + tb);
        if (!(ta < tm && tm < tb))
            tm = 0.5 * (ta + tb);
        gm = ptmc_event_at(s, hy, w, method, t0, h, tm, j);
        if (gm < 0) {   /* (ga >= 0 throughout) */
            tb = tm;
            gb = gm;
            if (side == -1)
                ga /= 2;
            side = -1;
        } else {
            ta = tm;
            ga = gm;
            if (side == 1)
                gb /= 2;
            side = 1;
        }
    }
    return tb;
}

/* An accepted step [*t, *t + h] (event functions checked up to t_end) in which some event
 * function crossed: cut it at the earliest crossing, apply the rules there, keep the rows
 * before and after and restart from the new state. */
static int ptmc_step_event(ptmc_system *s, ptmc_hybrid *hy, ptmc_work *w,
                           ptmc_output *out, int method, double *t, double h, double t_end,
                           char *message, size_t size)
{
    double t0 = *t, t_event = t_end;
    int j, found = 0, status;
    for (j = 0; j < w->ng; ++j)
        if (ptmc_crossed(w->g_prev[j], w->g_new[j])) {
            double tj = ptmc_locate(s, hy, w, method, t0, h, j, t0, t_end, w->g_prev[j]);
            if (!found || tj < t_event)
                t_event = tj;
            found = 1;
        }
    ptmc_interpolate(w, method, t0, h, t_event, w->stage);
    ptmc_fill_between(s, w, out, method, t0, h, t_event);
    ptmc_outputs(s, t_event, w->stage, w->row_before);
    memcpy(w->y, w->stage, sizeof(double) * (size_t)w->ny);
    if ((status = ptmc_settle(s, hy, t_event, w->y, 1, message, size)) != PTMC_OK)
        return status;
    ptmc_outputs(s, t_event, w->y, w->row_after);
    if ((status = ptmc_keep_event_rows(w, out, message, size)) != PTMC_OK)
        return status;
    *t = t_event;
    ptmc_rhs(s, t_event, w->y, w->f);
    out->evaluations += 1;
    out->steps += 1;
    ptmc_fill_at(s, out, t_event, w->y);
    ptmc_restart_values(s, hy, t_event, w);
    return PTMC_OK;
}

/* At a stop before the end with events: the scheduled actions and the rules; the rows
 * before and after when something happened. */
static int ptmc_stop_event(ptmc_system *s, ptmc_hybrid *hy, ptmc_work *w,
                           ptmc_output *out, double t, char *message, size_t size)
{
    int changed = 0, status;
    ptmc_outputs(s, t, w->y, w->row_before);
    if ((status = ptmc_at_stop(s, hy, t, w->y, &changed, message, size)) != PTMC_OK)
        return status;
    if (changed) {
        ptmc_outputs(s, t, w->y, w->row_after);
        if ((status = ptmc_keep_event_rows(w, out, message, size)) != PTMC_OK)
            return status;
    }
    ptmc_restart_values(s, hy, t, w);
    return PTMC_OK;
}

/* Whether some event function crossed during the step just accepted. */
static int ptmc_any_crossed(const ptmc_work *w)
{
    int j;
    for (j = 0; j < w->ng; ++j)
        if (ptmc_crossed(w->g_prev[j], w->g_new[j]))
            return 1;
    return 0;
}

/* ---- checks ------------------------------------------------------------------------ */

/* A state that is not finite or has passed its bound (angles and speeds beyond
 * PTMC_DIVERGENCE_BOUND): the error that says when and where (runtime/integrate.py,
 * _Checks.state). */
static int ptmc_check_state(ptmc_system *s, double t, const double *y, char *message,
                            size_t size)
{
    char label[160];
    int i;
    for (i = 0; i < s->ny; ++i) {
        double bound = i < 2 * s->n ? PTMC_DIVERGENCE_BOUND : HUGE_VAL;
        if (y[i] - y[i] == 0.0 && fabs(y[i]) <= bound)
            continue;
        s->failure.time = t;
        s->failure.component = i;
        ptmc_component_label(s->d, i, label, sizeof label);
        if (y[i] - y[i] == 0.0)   /* finite */
            return ptmc_fail(message, size, PTMC_ERROR_DIVERGED, "the solution diverges: %s "
                             "reached %.3g at t = %.9g s (beyond %g, which no powertrain "
                             "reaches)", label, y[i], t, PTMC_DIVERGENCE_BOUND);
        return ptmc_fail(message, size, PTMC_ERROR_NOT_FINITE, "the state became non-finite "
                         "at t = %.9g s (%s is %s)", t, label, ptmc_nonfinite_name(y[i]));
    }
    return PTMC_OK;
}

/* Rates (dy/dt) that are not finite: the equations give NaN or inf there. */
static int ptmc_check_rates(ptmc_system *s, double t, const double *f, char *message,
                            size_t size)
{
    char label[160];
    int i;
    for (i = 0; i < s->ny; ++i) {
        if (f[i] - f[i] == 0.0)
            continue;
        s->failure.time = t;
        s->failure.component = i;
        ptmc_component_label(s->d, i, label, sizeof label);
        return ptmc_fail(message, size, PTMC_ERROR_EQUATIONS, "the equations are not finite "
                         "at t = %.9g s: the rate of %s is %s", t, label,
                         ptmc_nonfinite_name(f[i]));
    }
    return PTMC_OK;
}

/* The step size fell below rounding: why, in words (runtime/integrate.py, underflow). */
static int ptmc_underflow(ptmc_system *s, ptmc_work *w, double t, double h,
                          char *message, size_t size)
{
    char label[160];
    if (!w->rk4)
        ptmc_find_limiting(w);
    s->failure.time = t;
    s->failure.component = w->limiting;
    ptmc_component_label(s->d, w->limiting, label, sizeof label);
    if (w->nonfinite_step)
        return ptmc_fail(message, size, PTMC_ERROR_EQUATIONS, "the equations are not finite "
                         "near t = %.9g s (every step tried gave non-finite values, down to "
                         "%.3g s)", t, h);
    return ptmc_fail(message, size, PTMC_ERROR_STEP_UNDERFLOW, "the step size fell to %.3g s "
                     "at t = %.9g s: the error of %s cannot be controlled there", h, t, label);
}

/* ---- the integration loop ------------------------------------------------------------- */

/* When a monitor's poll is called: the CPU clock is read every `stride` steps, the stride
 * doubling while steps are quick (up to 4096) and halving when they are slow, so that the
 * clock costs nothing per step and a poll comes about every PTMC_POLL_INTERVAL s. */
typedef struct ptmc_poll_state {
    long count, stride;
    clock_t last_poll, last_check;
} ptmc_poll_state;

static void ptmc_poll(ptmc_monitor *monitor, ptmc_poll_state *p)
{
    clock_t now;
    double since;
    if (++p->count < p->stride)
        return;
    p->count = 0;
    now = clock();
    since = (double)(now - p->last_check) / CLOCKS_PER_SEC;
    p->last_check = now;
    if (since < 0.1 * PTMC_POLL_INTERVAL && p->stride < 4096)
        p->stride *= 2;
    else if (since > PTMC_POLL_INTERVAL && p->stride > 1)
        p->stride /= 2;
    if ((double)(now - p->last_poll) / CLOCKS_PER_SEC >= PTMC_POLL_INTERVAL) {
        p->last_poll = now;
        monitor->poll();
    }
}

/*
 * Integrate from t = grid[0] to the last stop, stopping exactly at every stop (times where
 * the equations change). At a stop before the end the state is projected back onto the
 * constraints, or, with events (hy != NULL), the scheduled actions and the rules apply.
 * w->y holds the initial state on entry.
 */
static int ptmc_integrate(ptmc_system *s, ptmc_hybrid *hy, ptmc_work *w,
                          ptmc_output *out, const double *stops, int n_stops,
                          const ptmc_settings *o, char *message, size_t size)
{
    double t = out->grid[0], h, t_end = stops[n_stops - 1];
    double scale_t = fabs(t_end) > 1.0 ? fabs(t_end) : 1.0;
    int stop_k = 0, done = 0, just_rejected = 0, rk4 = o->method == PTMC_RK4, status;
    int last = o->method == PTMC_DOP853 ? PTMC_DOP853_STAGES - 1 : 6;   /* k[last]: f(y_new) */
    ptmc_poll_state poll;

    poll.count = 0;
    poll.stride = 1;
    poll.last_poll = poll.last_check = clock();

    w->rk4 = rk4;
    w->limiting = 0;
    if ((status = ptmc_check_state(s, t, w->y, message, size)) != PTMC_OK)
        return status;
    ptmc_rhs(s, t, w->y, w->f);
    out->evaluations += 1;
    if (s->status != PTMC_OK)
        return ptmc_fail(message, size, s->status, "%s", s->message);
    if ((status = ptmc_check_rates(s, t, w->f, message, size)) != PTMC_OK)
        return status;
    ptmc_fill_at(s, out, t, w->y);
    if (rk4) {
        h = o->dt;
    } else {
        h = ptmc_initial_step(s, w, t, stops[0] - t, o);
        out->evaluations += 1;
    }
    if (hy != NULL)
        ptmc_restart_values(s, hy, t, w);
    while (!done) {
        double t_stop = stops[stop_k], t_target = t_stop, t_limit = HUGE_VAL, h_i, t_new;
        int hits, accept = 1;
        if (o->monitor != NULL) {
            o->monitor->time = t;
            if (o->monitor->poll != NULL)
                ptmc_poll(o->monitor, &poll);
            if (o->monitor->stop) {
                s->failure.time = t;
                return ptmc_fail(message, size, PTMC_INTERRUPTED, "interrupted at t = %.9g "
                                 "s of %g s", t, t_end);
            }
        }
        if (out->steps + out->rejected > o->max_steps) {
            char label[160];
            if (!rk4)
                ptmc_find_limiting(w);
            s->failure.time = t;
            s->failure.component = w->limiting;
            ptmc_component_label(s->d, w->limiting, label, sizeof label);
            return ptmc_fail(message, size, PTMC_ERROR_TOO_MANY_STEPS, "more than %ld steps: "
                             "stopped at t = %.9g s of %g s with steps of %.3g s (limited by "
                             "%s)", o->max_steps, t, t_end, h, label);
        }
        /* rk4: steps of exactly dt, dopri5: its controlled steps; both shortened only to
         * end at the next stop */
        h_i = ptmc_minimum(h, t_target - t);
        /* a step that would leave a sliver before the target goes all the way to it */
        hits = (t_target - t) - h_i <= PTMC_SLIVER * h_i;
        if (hits)
            h_i = t_target - t;
        if (!(h_i > PTMC_STEP_UNDERFLOW * scale_t))
            return ptmc_underflow(s, w, t, h_i, message, size);
        if (hits && t_target == t_stop)
            t_limit = nextafter(t_stop, -HUGE_VAL);   /* see the equations before the stop */
        if (rk4) {
            ptmc_rk4_step(s, w, t, h_i, t_limit);
            out->evaluations += 4;
        } else {
            int dop853 = o->method == PTMC_DOP853;
            double err = dop853 ? ptmc_dop853_step(s, w, t, h_i, t_limit, o)
                                : ptmc_dopri_step(s, w, t, h_i, t_limit, o), fac;
            int finite = err - err == 0.0;
            out->evaluations += dop853 ? PTMC_DOP853_STAGES - 1 : 6;
            w->nonfinite_step = !finite;
            /* a step whose stages are not finite is rejected and shortened the most */
            accept = finite && err <= 1.0;
            fac = PTMC_STEP_SAFETY * pow(err > 0 ? err : 1e-10, dop853 ? -0.125 : -0.2);
            fac = ptmc_minimum(ptmc_maximum(fac, PTMC_STEP_FACTOR_MIN), PTMC_STEP_FACTOR_MAX);
            if (!finite)
                fac = PTMC_STEP_FACTOR_MIN;
            if (accept && just_rejected)
                fac = ptmc_minimum(fac, 1.0);   /* no growth right after a rejection */
            h = h_i * fac;
            just_rejected = !accept;
        }
        if (s->status != PTMC_OK)   /* a reduction that failed inside the right-hand side */
            return ptmc_fail(message, size, s->status, "%s", s->message);
        if (!accept) {
            out->rejected += 1;
            continue;
        }
        t_new = hits ? t_target : t + h_i;
        if ((status = ptmc_check_state(s, t_new, w->y_new, message, size)) != PTMC_OK
            || (status = ptmc_check_rates(s, t_new, w->k[last], message, size)) != PTMC_OK)
            return status;
        if (hy != NULL) {   /* like the stages, a step ending at a stop sees the equations
                             * just before it */
            double t_checked = t_limit < t_new ? t_limit : t_new;
            ptmc_event_values(s, hy, t_checked, w->y_new, w->g_new);
            if (ptmc_any_crossed(w)) {
                if (o->method == PTMC_DOP853) {
                    ptmc_dop853_dense(s, w, t, h_i, t_limit);
                    out->evaluations += PTMC_DOP853_EXTENDED - PTMC_DOP853_STAGES;
                }
                status = ptmc_step_event(s, hy, w, out, o->method, &t, h_i, t_checked,
                                         message, size);
                if (status != PTMC_OK)
                    return status;
                continue;
            }
            memcpy(w->g_prev, w->g_new, sizeof(double) * (size_t)w->ng);
        }
        if (o->method == PTMC_DOP853 && ptmc_row_inside(out, t_new)) {
            ptmc_dop853_dense(s, w, t, h_i, t_limit);
            out->evaluations += PTMC_DOP853_EXTENDED - PTMC_DOP853_STAGES;
        }
        ptmc_fill_between(s, w, out, o->method, t, h_i, t_new);
        t = t_new;
        memcpy(w->y, w->y_new, sizeof(double) * (size_t)w->ny);
        memcpy(w->f, w->k[last], sizeof(double) * (size_t)w->ny);
        out->steps += 1;
        if (hits && t_target == t_stop) {
            if (stop_k == n_stops - 1) {
                done = 1;
            } else {
                if (hy == NULL)
                    ptmc_project(s, t, w->y);
                else if ((status = ptmc_stop_event(s, hy, w, out, t, message, size)))
                    return status;
                ptmc_rhs(s, t, w->y, w->f);
                out->evaluations += 1;
                if ((status = ptmc_check_rates(s, t, w->f, message, size)) != PTMC_OK)
                    return status;
                stop_k += 1;
            }
        }
        ptmc_fill_at(s, out, t, w->y);
    }
    return PTMC_OK;
}
