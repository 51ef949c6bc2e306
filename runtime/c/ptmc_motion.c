/* ==== ptmc runtime, part 3 (runtime/c/ptmc_motion.c): equations of motion ====
 *
 * The right-hand side in the current configuration (accelerations, constraint forces,
 * powers), the projection onto the constraints, output rows and the initial state
 * (runtime/system.py, runtime/simulate.py).
 */

/* ---- equations of motion ------------------------------------------------------------ */

/* q'' and f at (t, q, w) into s->qdd and s->f; returns whether s->motion was evaluated
 * (only when some row is active). */
static int ptmc_accelerations(ptmc_model_system *s, double t, const double *q, const double *w)
{
    const ptmc_config *c = s->c;
    int i, j, m = c->m;
    model_forces(t, q, w, s->p, s->mode, s->f);
    if (c->diagonal) {
        for (i = 0; i < PTMC_N; ++i)
            s->qdd[i] = s->f[i] * s->inv_mass[i];
        return 0;
    }
    if (m == 0) {   /* T = I: q'' = M^-1 f */
        memcpy(s->qdd, s->f, sizeof s->f);
        ptmc_cholesky_solve(c, s->qdd);
        return 0;
    }
    model_constraint_motion(t, s->p, s->motion);
    for (i = 0; i < PTMC_N; ++i) {   /* g = f - M U r'' */
        double acc = 0.0;
        for (j = 0; j < m; ++j)
            acc += c->MU[i * m + j] * s->motion[2 * PTMC_NR + c->active[j]];
        s->g[i] = s->f[i] - acc;
    }
    ptmc_t_transpose_times(c, s->g, s->x);
    ptmc_cholesky_solve(c, s->x);
    ptmc_t_times(c, s->x, s->qdd);
    for (i = 0; i < c->n_eliminated; ++i) {   /* + U r'' (U is zero on survivors) */
        int e = c->eliminated[i];
        double acc = 0.0;
        for (j = 0; j < m; ++j)
            acc += c->U[e * m + j] * s->motion[2 * PTMC_NR + c->active[j]];
        s->qdd[e] += acc;
    }
    return 1;
}

/* lambda_k = pinv(G')_k (M q'' - f) for active row k, after ptmc_accelerations. */
static void ptmc_residual(ptmc_model_system *s)
{
    int i;
    ptmc_m_times(s, s->qdd, s->res);
    for (i = 0; i < PTMC_N; ++i)
        s->res[i] -= s->f[i];
}

static double ptmc_constraint_force(const ptmc_model_system *s, int k)
{
    int i;
    double acc = 0.0;
    for (i = 0; i < PTMC_N; ++i)
        acc += s->c->lam[k * PTMC_N + i] * s->res[i];
    return acc;
}

/* Every row's constraint force into s->lam_all (0 for inactive rows) at (t, q, w). */
static void ptmc_constraint_forces(ptmc_model_system *s, double t, const double *q,
                                   const double *w)
{
    int k;
    ptmc_accelerations(s, t, q, w);
    for (k = 0; k < PTMC_NR; ++k)
        s->lam_all[k] = 0.0;
    if (s->c->m > 0) {
        ptmc_residual(s);
        for (k = 0; k < s->c->m; ++k)
            s->lam_all[s->c->active[k]] = ptmc_constraint_force(s, k);
    }
}

void ptmc_model_rhs(ptmc_model_system *s, double t, const double *y, double *dydt)
{
    const ptmc_config *c = s->c;
    const double *q = y, *w = y + PTMC_N;
    double prescribed_power = 0.0;
    int i, k, moving = ptmc_accelerations(s, t, q, w);
    /* the energy states' rates: input, dissipated, then per hybrid element */
    model_powers(t, q, w, s->p, s->mode, dydt + 2 * PTMC_N);
    if (moving && c->n_prescribed > 0) {   /* the power of the prescribed motions */
        ptmc_residual(s);
        for (k = 0; k < c->m; ++k)
            if (c->prescribed[k])
                prescribed_power += ptmc_constraint_force(s, k)
                                    * s->motion[PTMC_NR + c->active[k]];
        dydt[2 * PTMC_N] = dydt[2 * PTMC_N] + prescribed_power;
    }
    for (i = 0; i < PTMC_N; ++i) {
        dydt[i] = w[i];
        dydt[PTMC_N + i] = s->qdd[i];
    }
}

/* v <- T (T'MT)^-1 T'M (v - U target) + U target: the momentum-consistent projection. */
static void ptmc_project_values(ptmc_model_system *s, double *v, const double *target)
{
    const ptmc_config *c = s->c;
    int i, j, m = c->m;
    for (i = 0; i < PTMC_N; ++i) {
        double acc = 0.0;
        for (j = 0; j < m; ++j)
            acc += c->U[i * m + j] * target[j];
        s->base[i] = v[i] - acc;
    }
    ptmc_m_times(s, s->base, s->g);
    ptmc_t_transpose_times(c, s->g, s->x);
    ptmc_cholesky_solve(c, s->x);
    ptmc_t_times(c, s->x, v);
    for (i = 0; i < PTMC_N; ++i) {
        double acc = 0.0;
        for (j = 0; j < m; ++j)
            acc += c->U[i * m + j] * target[j];
        v[i] += acc;
    }
}

void ptmc_model_project(ptmc_model_system *s, double t, double *y)
{
    const ptmc_config *c = s->c;
    double r[PTMC_DIM(PTMC_NR)], rate[PTMC_DIM(PTMC_NR)];
    int k, i;
    if (c->m == 0)
        return;
    model_constraint_motion(t, s->p, s->motion);
    for (k = 0; k < c->m; ++k) {
        /* rows without a known angle keep their current value G q */
        double acc = 0.0;
        for (i = 0; i < PTMC_N; ++i)
            acc += c->G[k * PTMC_N + i] * y[i];
        r[k] = c->has_angle[k] ? s->motion[c->active[k]] : acc;
        rate[k] = s->motion[PTMC_NR + c->active[k]];
    }
    ptmc_project_values(s, y, r);
    ptmc_project_values(s, y + PTMC_N, rate);
}

void ptmc_model_outputs(ptmc_model_system *s, double t, const double *y, double *row)
{
    const double *q = y, *w = y + PTMC_N;
    double potential[1];
    int i, k;
    row[0] = t;
    for (i = 0; i < 2 * PTMC_N; ++i)
        row[1 + i] = y[i];
    ptmc_constraint_forces(s, t, q, w);
    model_outputs(t, q, w, s->lam_all, s->p, s->mode, row + 1 + 2 * PTMC_N);
    model_potential(q, s->p, s->mode, potential);
    row[1 + 2 * PTMC_N + PTMC_NO] = ptmc_kinetic(s, w);
    row[2 + 2 * PTMC_N + PTMC_NO] = potential[0];
    row[3 + 2 * PTMC_N + PTMC_NO] = y[2 * PTMC_N + 1];
    row[4 + 2 * PTMC_N + PTMC_NO] = y[2 * PTMC_N];
    for (k = 0; k < PTMC_NH; ++k)   /* the energy each hybrid element dissipated */
        row[5 + 2 * PTMC_N + PTMC_NO + k] = y[2 * PTMC_N + 2 + k];
}

/* ---- initial state ---------------------------------------------------------------- */

static int ptmc_check_given(const double *values, const double *full, const int *given,
                            const char *what, char *message, size_t size)
{
    int i;
    for (i = 0; i < PTMC_N; ++i) {
        double scale = fabs(full[i]) > 1.0 ? fabs(full[i]) : 1.0;
        if (given[i] && fabs(full[i] - values[i]) > 1e-9 * scale)
            return ptmc_fail(message, size, PTMC_ERROR_INCONSISTENT, "the initial %s of '%s' "
                             "(%.6g) contradicts the constraints, which make it %.6g", what,
                             model_coordinates[i], values[i], full[i]);
    }
    return PTMC_OK;
}

/* values of the full coordinates from those of the survivors and the row targets */
static void ptmc_complete(ptmc_model_system *s, const double *values, const double *target,
                          double *full)
{
    const ptmc_config *c = s->c;
    int i, j, k;
    for (k = 0; k < c->nr; ++k)
        s->x[k] = values[c->survivors[k]];
    ptmc_t_times(c, s->x, full);
    for (i = 0; i < PTMC_N; ++i) {
        double acc = 0.0;
        for (j = 0; j < c->m; ++j)
            acc += c->U[i * c->m + j] * target[j];
        full[i] = full[i] + acc;
    }
}

/*
 * y at t = 0: the reduced coordinates take their initial conditions (0 where none is
 * given); the eliminated ones follow from the constraints. A given value that
 * contradicts them is an error naming the node. The angle of a prescribed speed starts
 * at its node's own initial angle.
 */
int ptmc_model_initial_state(ptmc_model_system *s, double *y, char *message, size_t size)
{
    const ptmc_config *c = s->c;
    double given[2 * PTMC_DIM(PTMC_N)] = {0.0}, r[PTMC_DIM(PTMC_NR)], rate[PTMC_DIM(PTMC_NR)];
    int k, i, status;
    model_initial(s->p, given);
    model_constraint_motion(0.0, s->p, s->motion);
    for (k = 0; k < c->m; ++k) {
        double acc = 0.0;
        for (i = 0; i < PTMC_N; ++i)
            acc += c->G[k * PTMC_N + i] * given[i];
        r[k] = c->has_angle[k] ? s->motion[c->active[k]] : (c->prescribed[k] ? acc : 0.0);
        rate[k] = s->motion[PTMC_NR + c->active[k]];
    }
    ptmc_complete(s, given, r, y);
    if ((status = ptmc_check_given(given, y, model_given_phi, "angle", message, size)))
        return status;
    ptmc_complete(s, given + PTMC_N, rate, y + PTMC_N);
    if ((status = ptmc_check_given(given + PTMC_N, y + PTMC_N, model_given_w, "speed",
                                   message, size)))
        return status;
    for (k = 2 * PTMC_N; k < PTMC_NY; ++k)   /* energy accumulators start at 0 */
        y[k] = 0.0;
    return PTMC_OK;
}
