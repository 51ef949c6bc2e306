/* ==== ptmc engine, part 3 (runtime/c/ptmc_motion.c): equations of motion ====
 *
 * The right-hand side in the current configuration (accelerations, element-state rates,
 * constraint forces, powers), the projection onto the constraints, output rows and the
 * initial state (runtime/system.py, runtime/simulate.py).
 */

/* The current configuration at time t; a failure to reduce it there (possible only when a
 * row's coefficients vary in time) is kept in s->status for the integrator to report. */
static const ptmc_config *ptmc_current(ptmc_system *s, double t)
{
    if (s->status == PTMC_OK)
        s->status = ptmc_at(s, t, s->message, sizeof s->message);
    return s->c;
}

/* M q'' - f, after ptmc_accelerations (or, inside it, the ideal part). */
static void ptmc_residual(ptmc_system *s)
{
    int i;
    ptmc_m_times(s, s->qdd, s->res);
    for (i = 0; i < s->n; ++i)
        s->res[i] -= s->f[i];
}

/* lambda_k = pinv(G')_k (M q'' - f) for active row k, after ptmc_residual. */
static double ptmc_constraint_force(const ptmc_system *s, int k)
{
    int i;
    double acc = 0.0;
    for (i = 0; i < s->n; ++i)
        acc += s->c->lam[k * s->n + i] * s->res[i];
    return acc;
}

/*
 * The lossy rows' correction (runtime/system.py, the module docstring): with D their
 * reaction defects, u_j = T (T'MT)^-1 T' D_j and mu = pinv(G')_L (M u - D'), solve
 * (I - mu) lambda_L = lambda0_L; then q'' += u lambda_L, f += D' lambda_L, and the loss
 * powers -lambda_j D_j w go to s->loss (after D, u and I - mu and lambda_L).
 */
static void ptmc_losses(ptmc_system *s, const ptmc_config *c, double t, const double *q,
                        const double *w, const double *z)
{
    const ptmc_model *d = s->d;
    int i, j, k, n = s->n, L = c->n_lossy, nr = d->nr;
    double *D = s->loss, *u = D + (size_t)nr * n, *A = u + (size_t)nr * n;
    double *lam = A + (size_t)nr * nr, *power = lam + nr;
    d->reaction_defect(t, q, w, z, s->p, s->mode, D);
    ptmc_residual(s);
    for (j = 0; j < L; ++j)
        lam[j] = ptmc_constraint_force(s, c->lossy[j]);
    for (j = 0; j < L; ++j) {
        const double *v = D + (size_t)c->active[c->lossy[j]] * n;
        ptmc_t_transpose_times(s, c, v, s->x);
        ptmc_cholesky_solve(c, s->x);
        ptmc_t_times(s, c, s->x, u + (size_t)j * n);
        ptmc_m_times(s, u + (size_t)j * n, s->res);   /* M u_j - D_j, then mu_ij */
        for (k = 0; k < n; ++k)
            s->res[k] -= v[k];
        for (i = 0; i < L; ++i) {
            double acc = 0.0;
            for (k = 0; k < n; ++k)
                acc += c->lam[c->lossy[i] * n + k] * s->res[k];
            A[i * L + j] = (i == j) - acc;
        }
    }
    for (j = 0; j < L; ++j) {   /* Gaussian elimination with partial pivoting, L is small */
        int pivot = j;
        for (i = j + 1; i < L; ++i)
            if (fabs(A[i * L + j]) > fabs(A[pivot * L + j]))
                pivot = i;
        if (pivot != j) {
            double swap = lam[j];
            lam[j] = lam[pivot];
            lam[pivot] = swap;
            for (k = 0; k < L; ++k) {
                swap = A[j * L + k];
                A[j * L + k] = A[pivot * L + k];
                A[pivot * L + k] = swap;
            }
        }
        for (i = j + 1; i < L; ++i) {
            double factor = A[i * L + j] / A[j * L + j];
            for (k = j; k < L; ++k)
                A[i * L + k] -= factor * A[j * L + k];
            lam[i] -= factor * lam[j];
        }
    }
    for (j = L - 1; j >= 0; --j) {
        for (k = j + 1; k < L; ++k)
            lam[j] -= A[j * L + k] * lam[k];
        lam[j] /= A[j * L + j];
    }
    for (j = 0; j < L; ++j) {
        const double *v = D + (size_t)c->active[c->lossy[j]] * n;
        double rate = 0.0;
        for (k = 0; k < n; ++k) {
            s->qdd[k] += u[(size_t)j * n + k] * lam[j];
            s->f[k] += v[k] * lam[j];
            rate += v[k] * w[k];
        }
        power[j] = -lam[j] * rate;
    }
}

/* q'' and f at (t, q, w, z) into s->qdd and s->f; returns whether s->motion was evaluated
 * (only when some row is active). f includes the lossy rows' defect forces. */
static int ptmc_accelerations(ptmc_system *s, double t, const double *q, const double *w,
                              const double *z)
{
    const ptmc_model *d = s->d;
    const ptmc_config *c = ptmc_current(s, t);
    int i, j, m = c->m, n = s->n;
    d->forces(t, q, w, z, s->p, s->mode, s->f);
    if (c->diagonal) {
        for (i = 0; i < n; ++i)
            s->qdd[i] = s->f[i] * s->inv_mass[i];
        return 0;
    }
    if (m == 0) {   /* T = I: q'' = M^-1 f */
        memcpy(s->qdd, s->f, sizeof(double) * (size_t)n);
        ptmc_cholesky_solve(c, s->qdd);
        return 0;
    }
    d->constraint_motion(t, s->p, s->motion);
    for (j = 0; j < m; ++j)   /* r''_e = r'' (- G' w for rows that vary in time) */
        s->target[j] = s->motion[2 * d->nr + c->active[j]];
    if (c->varies) {
        d->constraint_rate(t, s->p, s->rate_all);
        for (j = 0; j < m; ++j) {
            double acc = 0.0;
            for (i = 0; i < n; ++i)
                acc += s->rate_all[c->active[j] * n + i] * w[i];
            s->target[j] -= acc;
        }
    }
    for (i = 0; i < n; ++i) {   /* g = f - M U r''_e */
        double acc = 0.0;
        for (j = 0; j < m; ++j)
            acc += c->MU[i * m + j] * s->target[j];
        s->g[i] = s->f[i] - acc;
    }
    ptmc_t_transpose_times(s, c, s->g, s->x);
    ptmc_cholesky_solve(c, s->x);
    ptmc_t_times(s, c, s->x, s->qdd);
    for (i = 0; i < c->n_eliminated; ++i) {   /* + U r''_e (U is zero on survivors) */
        int e = c->eliminated[i];
        double acc = 0.0;
        for (j = 0; j < m; ++j)
            acc += c->U[e * m + j] * s->target[j];
        s->qdd[e] += acc;
    }
    if (c->n_lossy > 0)
        ptmc_losses(s, c, t, q, w, z);
    return 1;
}

/* Every row's constraint force into s->lam_all (0 for inactive rows) at (t, q, w, z). */
static void ptmc_constraint_forces(ptmc_system *s, double t, const double *q, const double *w,
                                   const double *z)
{
    int k;
    ptmc_accelerations(s, t, q, w, z);
    for (k = 0; k < s->d->nr; ++k)
        s->lam_all[k] = 0.0;
    if (s->c->m > 0) {
        ptmc_residual(s);
        for (k = 0; k < s->c->m; ++k)
            s->lam_all[s->c->active[k]] = ptmc_constraint_force(s, k);
    }
}

void ptmc_rhs(ptmc_system *s, double t, const double *y, double *dydt)
{
    const ptmc_model *d = s->d;
    const ptmc_config *c;
    const double *q = y, *w = y + s->n, *z = y + 2 * s->n;
    double prescribed_power = 0.0;
    int i, k, n = s->n, e = 2 * s->n + d->nz, moving = ptmc_accelerations(s, t, q, w, z);
    c = s->c;
    if (d->nz > 0)
        d->state_rates(t, q, w, z, s->p, s->mode, dydt + 2 * n);
    /* the energy states' rates: input, dissipated, then per hybrid element */
    d->powers(t, q, w, z, s->p, s->mode, dydt + e);
    if (moving && c->n_lossy > 0) {   /* the lossy rows' power, dissipated in their element */
        const double *power = s->loss + (size_t)d->nr * (2 * (size_t)n + (size_t)d->nr) + d->nr;
        for (k = 0; k < c->n_lossy; ++k) {
            dydt[e + 1] += power[k];
            dydt[e + 2 + d->row_lossy[c->active[c->lossy[k]]]] += power[k];
        }
    }
    if (moving && c->n_prescribed > 0) {   /* the power of the prescribed motions */
        ptmc_residual(s);
        for (k = 0; k < c->m; ++k)
            if (c->prescribed[k])
                prescribed_power += ptmc_constraint_force(s, k)
                                    * s->motion[d->nr + c->active[k]];
        dydt[e] = dydt[e] + prescribed_power;
    }
    for (i = 0; i < n; ++i) {
        dydt[i] = w[i];
        dydt[n + i] = s->qdd[i];
    }
}

/* v <- T (T'MT)^-1 T'M (v - U target) + U target: the momentum-consistent projection. */
static void ptmc_project_values(ptmc_system *s, double *v, const double *target)
{
    const ptmc_config *c = s->c;
    int i, j, m = c->m, n = s->n;
    for (i = 0; i < n; ++i) {
        double acc = 0.0;
        for (j = 0; j < m; ++j)
            acc += c->U[i * m + j] * target[j];
        s->base[i] = v[i] - acc;
    }
    ptmc_m_times(s, s->base, s->g);
    ptmc_t_transpose_times(s, c, s->g, s->x);
    ptmc_cholesky_solve(c, s->x);
    ptmc_t_times(s, c, s->x, v);
    for (i = 0; i < n; ++i) {
        double acc = 0.0;
        for (j = 0; j < m; ++j)
            acc += c->U[i * m + j] * target[j];
        v[i] += acc;
    }
}

void ptmc_project(ptmc_system *s, double t, double *y)
{
    const ptmc_model *d = s->d;
    const ptmc_config *c = ptmc_current(s, t);
    int k, i, n = s->n;
    if (c->m == 0)
        return;
    d->constraint_motion(t, s->p, s->motion);
    for (k = 0; k < c->m; ++k) {
        /* rows without a known angle keep their current value G q */
        double acc = 0.0;
        for (i = 0; i < n; ++i)
            acc += c->G[k * n + i] * y[i];
        s->target[k] = c->has_angle[k] ? s->motion[c->active[k]] : acc;
        s->rate[k] = s->motion[d->nr + c->active[k]];
    }
    ptmc_project_values(s, y, s->target);
    ptmc_project_values(s, y + n, s->rate);
}

void ptmc_outputs(ptmc_system *s, double t, const double *y, double *row)
{
    const ptmc_model *d = s->d;
    const double *q = y, *w = y + s->n, *z = y + 2 * s->n;
    double potential[1];
    int i, k, n = s->n, e = 2 * s->n + d->nz, at = 1 + 2 * s->n + d->nz + d->no;
    row[0] = t;
    for (i = 0; i < e; ++i)
        row[1 + i] = y[i];
    if (s->row_parts & PTMC_ROW_OUTPUTS) {
        if ((s->row_parts & PTMC_ROW_CONSTRAINT_FORCES) && ptmc_current(s, t)->m > 0) {
            ptmc_constraint_forces(s, t, q, w, z);
        } else {   /* no active row, or no output asked for that holds λ: no accelerations */
            for (k = 0; k < d->nr; ++k)
                s->lam_all[k] = 0.0;
        }
        d->outputs(t, q, w, z, s->lam_all, s->p, s->mode, row + 1 + e);
    }
    if (s->row_parts & PTMC_ROW_POTENTIAL) {
        d->potential(q, z, s->p, s->mode, potential);
        row[at + 1] = potential[0];
    }
    if (s->row_parts & PTMC_ROW_KINETIC)
        row[at] = ptmc_kinetic(s, w);
    row[at + 2] = y[e + 1];
    row[at + 3] = y[e];
    for (k = 0; k < d->nh; ++k)   /* the energy each hybrid element dissipated */
        row[at + 4 + k] = y[e + 2 + k];
    (void)n;
}

/* ---- initial state ---------------------------------------------------------------- */

static int ptmc_check_given(const ptmc_system *s, const double *values, const double *full,
                            const int *given, const char *what, char *message, size_t size)
{
    int i;
    for (i = 0; i < s->n; ++i) {
        double scale = fabs(full[i]) > 1.0 ? fabs(full[i]) : 1.0;
        if (given[i] && fabs(full[i] - values[i]) > PTMC_CONSISTENCY_TOLERANCE * scale)
            return ptmc_fail(message, size, PTMC_ERROR_INCONSISTENT, "the initial %s of '%s' "
                             "(%.6g) contradicts the constraints, which make it %.6g", what,
                             s->d->info->coordinates[i], values[i], full[i]);
    }
    return PTMC_OK;
}

/* values of the full coordinates from those of the survivors and the row targets */
static void ptmc_complete(ptmc_system *s, const double *values, const double *target,
                          double *full)
{
    const ptmc_config *c = s->c;
    int i, j, k;
    for (k = 0; k < c->nr; ++k)
        s->x[k] = values[c->survivors[k]];
    ptmc_t_times(s, c, s->x, full);
    for (i = 0; i < s->n; ++i) {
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
 * at its node's own initial angle, and rows that hold only at the velocity level leave
 * the angles as given. Element states start at their initial values.
 */
int ptmc_initial_state(ptmc_system *s, double *y, char *message, size_t size)
{
    const ptmc_model *d = s->d;
    const ptmc_config *c = ptmc_current(s, 0.0);
    double *given = ptmc_doubles(2 * (size_t)s->n);
    int k, i, status, n = s->n;
    if (s->status != PTMC_OK) {
        free(given);
        return ptmc_fail(message, size, s->status, "%s", s->message);
    }
    if (given == NULL)
        return ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
    d->initial(s->p, given);
    d->constraint_motion(0.0, s->p, s->motion);
    for (k = 0; k < c->m; ++k) {
        double acc = 0.0;
        int keep = c->prescribed[k] || d->row_varies[c->active[k]];
        for (i = 0; i < n; ++i)
            acc += c->G[k * n + i] * given[i];
        s->target[k] = c->has_angle[k] ? s->motion[c->active[k]] : (keep ? acc : 0.0);
        s->rate[k] = s->motion[d->nr + c->active[k]];
    }
    ptmc_complete(s, given, s->target, y);
    status = ptmc_check_given(s, given, y, d->given_phi, "angle", message, size);
    if (status == PTMC_OK) {
        ptmc_complete(s, given + n, s->rate, y + n);
        status = ptmc_check_given(s, given + n, y + n, d->given_w, "speed", message, size);
    }
    free(given);
    if (status != PTMC_OK)
        return status;
    if (d->nz > 0)
        d->initial_states(s->p, y + 2 * n);
    for (k = 2 * n + d->nz; k < s->ny; ++k)   /* energy accumulators start at 0 */
        y[k] = 0.0;
    return PTMC_OK;
}
