/* ==== ptmc engine, part 2 (runtime/c/ptmc_system.c): the configured system ====
 *
 * The C twin of runtime/constraints.py and runtime/system.py for one parameter set: every
 * step mirrors the Python code, so that both backends agree to rounding. In a
 * configuration (a set of active constraint rows) G q = r(t),
 *
 *     q = T q_r + U r,   (T'MT) q_r'' = T'(f - M U r''_e),   q'' = T q_r'' + U r''_e,
 *
 * with r''_e = r'' - G' w for rows whose coefficients vary in time, T stored sparsely (rows
 * of survivors are unit rows) and T'MT factorised by a profile (envelope) Cholesky, so one
 * right-hand side costs O(nnz(M) + nnz(T) + profile). The constraint forces solve
 * G' lambda = M q'' - f in the least-squares sense (lambda = pinv(G') (M q'' - f), pinv
 * from a one-sided Jacobi SVD).
 *
 * The active rows follow from the modes of the hybrid elements (rigid and prescribed rows
 * always, lockable rows while their element is in a mode that locks them). The system keeps
 * a small cache of reduced configurations, built the first time a set of active rows is
 * met and evicted least recently used; one with a row whose coefficients vary in time is
 * reduced again at every evaluation.
 */

#define PTMC_CACHE_SIZE 16          /* reduced configurations kept per system */

/* ---- messages --------------------------------------------------------------------- */

static int ptmc_fail(char *message, size_t size, int status, const char *format, ...)
{
    va_list args;
    if (message != NULL && size > 0) {
        va_start(args, format);
        vsnprintf(message, size, format, args);
        va_end(args);
    }
    return status;
}

/* "nan", "inf" or "-inf", as Python prints them. */
static const char *ptmc_nonfinite_name(double x)
{
    return x != x ? "nan" : (x > 0 ? "inf" : "-inf");
}

/* Put prefix before the message (bounded; the message stays terminated). */
static void ptmc_prepend(char *message, size_t size, const char *prefix)
{
    size_t head, tail;
    if (message == NULL || size == 0)
        return;
    head = strlen(prefix);
    head = head < size ? head : size - 1;
    tail = strlen(message);
    tail = head + tail < size ? tail : size - 1 - head;
    memmove(message + head, message, tail);
    memcpy(message, prefix, head);
    message[head + tail] = '\0';
}

/* Append text to message (bounded; the message stays terminated). */
static void ptmc_append(char *message, size_t size, const char *text)
{
    size_t used = strlen(message);
    if (used + 1 < size)
        snprintf(message + used, size - used, "%s", text);
}

/* ---- the configured system -------------------------------------------------------- */

/* The numeric reduction of one set of active rows (runtime/system.py, Configuration). */
typedef struct {
    unsigned char *key;                /* per constraint row: whether it is active */
    unsigned long used;                /* the system's clock at its last use */
    int m;                             /* active rows */
    int *active;                       /* their row indices */
    int *has_angle;                    /* per active row: r is a known angle */
    int *prescribed;                   /* per active row: a prescribed motion */
    int n_prescribed;
    int varies;                        /* a row's coefficients vary in time */
    double built_at;                   /* the time it was reduced at (when varies) */
    int nr;                            /* reduced coordinates */
    int *survivors;                    /* their coordinate indices, in order */
    int n_eliminated;
    int *eliminated;                   /* eliminated coordinates */
    int *t_start;                      /* T (n x nr) by rows, sparse */
    int *t_col;
    double *t_val;
    double *U;                         /* n x m */
    double *G;                         /* m x n, the active rows */
    int diagonal;                      /* no active row and M diagonal: q'' = f / diag(M) */
    double *L;                         /* nr x nr: Cholesky factor of T'MT (lower) */
    int *first;                        /* nr: first column of each row's profile */
    double *MU;                        /* n x m: M U */
    double *lam;                       /* m x n: pinv(G') */
    int n_lossy;                       /* active rows with a reaction defect (lossy gears) */
    int *lossy;                        /* their positions among the active rows */
} ptmc_config;

/* Where and when a run failed (the result's fail_* fields; -1 or NAN where unknown). */
typedef struct {
    double time;       /* [s] */
    int component;     /* state component (ptmc_component_label) */
    int element;       /* hybrid element */
    int schedule;      /* scheduled action */
} ptmc_failure;

struct ptmc_system {
    const ptmc_model *d;               /* the model */
    int n, ny, nc;                     /* coordinates, state size, result columns */
    int row_parts;                     /* what ptmc_outputs computes (PTMC_ROW_*) */
    double *p;
    int state;                         /* the gear state it started in (messages) */
    int member;                        /* the parameter set that messages name */
    double *mode;                      /* modes of the hybrid elements */
    ptmc_config *c;                    /* the configuration of the current modes */
    ptmc_config *cache[PTMC_CACHE_SIZE];
    int n_cached;
    unsigned long clock;               /* counts configuration switches (LRU) */
    double *G_all;                     /* nr x n: every constraint row (at built_at) */
    double *rate_all;                  /* nr x n: dG/dt */
    int *m_start;                      /* M by rows, sparse (n + 1) */
    int *m_col;
    double *m_val;
    double *inv_mass;                  /* 1 / diag(M) when M is diagonal */
    ptmc_failure failure;              /* set where a run fails */
    int status;                        /* a failure inside ptmc_rhs, reported later */
    char message[PTMC_MESSAGE_SIZE];
    /* workspace of one evaluation */
    double *f, *g, *qdd, *res, *base, *x, *lam_all, *motion, *target, *rate;
    /* workspace of the lossy rows (NULL when the model has none): D (nr x n), then per
     * lossy active row u (n), the matrix I - mu (nr x nr), lambda_L and the loss powers */
    double *loss;
    unsigned char *key;                /* the row key of modes being switched to */
};

static void ptmc_config_clear(ptmc_config *c)
{
    free(c->t_col);
    free(c->t_val);
    free(c->U);
    free(c->G);
    free(c->L);
    free(c->first);
    free(c->MU);
    free(c->lam);
    c->t_col = c->first = NULL;
    c->t_val = c->U = c->G = c->L = c->MU = c->lam = NULL;
}

static void ptmc_config_free(ptmc_config *c)
{
    if (c == NULL)
        return;
    ptmc_config_clear(c);
    free(c->key);
    free(c->active);
    free(c->has_angle);
    free(c->prescribed);
    free(c->lossy);
    free(c->survivors);
    free(c->eliminated);
    free(c->t_start);
    free(c);
}

void ptmc_system_free(ptmc_system *s)
{
    int k;
    if (s == NULL)
        return;
    for (k = 0; k < s->n_cached; ++k)
        ptmc_config_free(s->cache[k]);
    free(s->p);
    free(s->mode);
    free(s->G_all);
    free(s->rate_all);
    free(s->m_start);
    free(s->m_col);
    free(s->m_val);
    free(s->inv_mass);
    free(s->f);
    free(s->g);
    free(s->qdd);
    free(s->res);
    free(s->base);
    free(s->x);
    free(s->lam_all);
    free(s->motion);
    free(s->target);
    free(s->rate);
    free(s->key);
    free(s->loss);
    free(s);
}

/* calloc of count doubles (at least one, so that 0 is not an allocation failure). */
static double *ptmc_doubles(size_t count)
{
    return calloc(count > 0 ? count : 1, sizeof(double));
}

static int *ptmc_ints(size_t count)
{
    return calloc(count > 0 ? count : 1, sizeof(int));
}

/* The name of state component i in messages: NODE.phi, NODE.w, ELEMENT.STATE,
 * energy.input, energy.dissipated, energy.dissipated.ELEMENT (runtime/simulate.py,
 * state_labels). */
static void ptmc_component_label(const ptmc_model *d, int i, char *label, size_t size)
{
    const ptmc_info *info = d->info;
    if (i < d->n)
        snprintf(label, size, info->translational[i] ? "%s.x" : "%s.phi",
                 info->coordinates[i]);
    else if (i < 2 * d->n)
        snprintf(label, size, info->translational[i - d->n] ? "%s.v" : "%s.w",
                 info->coordinates[i - d->n]);
    else if (i < 2 * d->n + d->nz)
        snprintf(label, size, "%s", info->element_states[i - 2 * d->n]);
    else if (i == 2 * d->n + d->nz)
        snprintf(label, size, "energy.input");
    else if (i == 2 * d->n + d->nz + 1)
        snprintf(label, size, "energy.dissipated");
    else
        snprintf(label, size, "energy.dissipated.%s",
                 info->hybrids[i - 2 * d->n - d->nz - 2]);
}

/* ---- small linear algebra ---------------------------------------------------------- */

/* y = T x (x: nr values, y: n values). */
static void ptmc_t_times(const ptmc_system *s, const ptmc_config *c, const double *x,
                         double *y)
{
    int i, k;
    for (i = 0; i < s->n; ++i) {
        double acc = 0.0;
        for (k = c->t_start[i]; k < c->t_start[i + 1]; ++k)
            acc += c->t_val[k] * x[c->t_col[k]];
        y[i] = acc;
    }
}

/* y = T' x (x: n values, y: nr values). */
static void ptmc_t_transpose_times(const ptmc_system *s, const ptmc_config *c,
                                   const double *x, double *y)
{
    int i, k;
    for (k = 0; k < c->nr; ++k)
        y[k] = 0.0;
    for (i = 0; i < s->n; ++i)
        for (k = c->t_start[i]; k < c->t_start[i + 1]; ++k)
            y[c->t_col[k]] += c->t_val[k] * x[i];
}

/* y = M x with the sparse M. */
static void ptmc_m_times(const ptmc_system *s, const double *x, double *y)
{
    int i, k;
    for (i = 0; i < s->n; ++i) {
        double acc = 0.0;
        for (k = s->m_start[i]; k < s->m_start[i + 1]; ++k)
            acc += s->m_val[k] * x[s->m_col[k]];
        y[i] = acc;
    }
}

/* Solve (L L') x = b in place (x holds b on entry), over the profile of L. */
static void ptmc_cholesky_solve(const ptmc_config *c, double *x)
{
    int a, k, nr = c->nr;
    const double *L = c->L;
    for (a = 0; a < nr; ++a) {
        double acc = x[a];
        for (k = c->first[a]; k < a; ++k)
            acc -= L[a * nr + k] * x[k];
        x[a] = acc / L[a * nr + a];
    }
    for (a = nr - 1; a >= 0; --a) {
        x[a] /= L[a * nr + a];
        for (k = c->first[a]; k < a; ++k)
            x[k] -= L[a * nr + k] * x[a];
    }
}

/* The kinetic energy 1/2 w'Mw [J]. */
static double ptmc_kinetic(const ptmc_system *s, const double *w)
{
    double kinetic = 0.0;
    int i, k;
    for (i = 0; i < s->n; ++i)
        for (k = s->m_start[i]; k < s->m_start[i + 1]; ++k)
            kinetic += w[i] * s->m_val[k] * w[s->m_col[k]];
    return 0.5 * kinetic;
}

/* ---- configuration ------------------------------------------------------------------ */

/* Whether hybrid element k's lockable row is active in mode `mode`. */
static int ptmc_locks(const ptmc_model *d, int k, double mode)
{
    return d->mode_locks[d->mode_start[k] + (int)mode];
}

/* The active rows of the modes (runtime/system.py, active_rows). */
static void ptmc_active_rows(const ptmc_model *d, const double *mode, unsigned char *key)
{
    int r, k;
    for (r = 0; r < d->nr; ++r)
        key[r] = d->row_kinds[r] != PTMC_ROW_LOCKABLE;
    for (k = 0; k < d->nh; ++k)
        if (d->hybrid_rows[k] >= 0 && ptmc_locks(d, k, mode[k]))
            key[d->hybrid_rows[k]] = 1;
}

/* The rows of c->key, with their properties. */
static int ptmc_select_rows(const ptmc_system *s, ptmc_config *c, char *message, size_t size)
{
    const ptmc_model *d = s->d;
    int r;
    c->m = c->n_prescribed = c->varies = 0;
    c->active = ptmc_ints((size_t)d->nr);
    c->has_angle = ptmc_ints((size_t)d->nr);
    c->prescribed = ptmc_ints((size_t)d->nr);
    c->lossy = ptmc_ints((size_t)d->nr);
    c->n_lossy = 0;
    if (c->active == NULL || c->has_angle == NULL || c->prescribed == NULL || c->lossy == NULL)
        return ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
    for (r = 0; r < d->nr; ++r)
        if (c->key[r]) {
            c->active[c->m] = r;
            c->has_angle[c->m] = d->row_has_angle[r];
            c->prescribed[c->m] = d->row_kinds[r] == PTMC_ROW_PRESCRIBED;
            c->n_prescribed += c->prescribed[c->m];
            c->varies |= d->row_varies[r];
            if (d->row_lossy[r] >= 0)
                c->lossy[c->n_lossy++] = c->m;
            c->m += 1;
        }
    return PTMC_OK;
}

static int ptmc_root(int *parent, int i)
{
    while (parent[i] != i) {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    return i;
}

/*
 * A tie-up among the active rows (runtime/constraints.py, tie_up): a row that, reduced by
 * the rows before it, held a coordinate alone (fixing) is right when its group of rows
 * (rows that share coordinates) reaches ground through a row with a single coordinate;
 * otherwise the group's rigid constraints conflict and hold its nodes still. The message
 * names the elements of the group's rows and the nodes (runtime/system.py,
 * tie_up_message).
 */
static int ptmc_tie_up(const ptmc_system *s, const ptmc_config *c, const int *fixing,
                       int n_fixing, char *message, size_t size)
{
    const ptmc_model *d = s->d;
    int n = s->n, *parent = ptmc_ints((size_t)n), *grounded = ptmc_ints((size_t)n);
    int *first = ptmc_ints((size_t)c->m), *count = ptmc_ints((size_t)c->m);
    int r, j, k, i, group = -1, status = PTMC_OK;
    if (parent == NULL || grounded == NULL || first == NULL || count == NULL) {
        status = ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
        goto done;
    }
    for (j = 0; j < n; ++j)
        parent[j] = j;
    for (r = 0; r < c->m; ++r) {
        first[r] = -1;
        for (j = 0; j < n; ++j)
            if (c->G[r * n + j] != 0.0) {
                if (first[r] < 0)
                    first[r] = j;
                else
                    parent[ptmc_root(parent, j)] = ptmc_root(parent, first[r]);
                count[r] += 1;
            }
    }
    for (r = 0; r < c->m; ++r)
        if (count[r] == 1)
            grounded[ptmc_root(parent, first[r])] = 1;
    for (k = 0; k < n_fixing && group < 0; ++k) {
        int g = first[fixing[k]] >= 0 ? ptmc_root(parent, first[fixing[k]]) : -1;
        if (g >= 0 && !grounded[g])
            group = g;
    }
    if (group < 0)
        goto done;
    status = ptmc_fail(message, size, PTMC_ERROR_TIE_UP, "a tie-up: the rigid constraints "
                       "of ");
    for (r = 0, i = 0; r < c->m && message != NULL; ++r) {
        const char *name = d->row_elements[c->active[r]];
        int seen = 0, q;
        if (first[r] < 0 || ptmc_root(parent, first[r]) != group)
            continue;
        for (q = 0; q < r && !seen; ++q)   /* each element once, in row order */
            seen = first[q] >= 0 && ptmc_root(parent, first[q]) == group
                   && strcmp(d->row_elements[c->active[q]], name) == 0;
        if (seen)
            continue;
        if (i++ > 0)
            ptmc_append(message, size, ", ");
        ptmc_append(message, size, name);
    }
    ptmc_append(message, size, " conflict and hold ");
    for (j = 0, i = 0; j < n && message != NULL; ++j)
        if (ptmc_root(parent, j) == group && (parent[j] != j || j == group)) {
            if (i++ > 0)
                ptmc_append(message, size, ", ");
            ptmc_append(message, size, d->info->coordinates[j]);
        }
    ptmc_append(message, size, " still");
done:
    free(parent);
    free(grounded);
    free(first);
    free(count);
    return status;
}

/*
 * Gauss-Jordan elimination of the active rows in row order (runtime/constraints.py): each
 * row eliminates, among the coordinates it still involves, the one that comes first in the
 * model's elimination priority; a coefficient counts as zero below PTMC_PIVOT_TOLERANCE of
 * the magnitudes that formed it; a row that reduces to zero is redundant. Builds T and U.
 */
static int ptmc_eliminate(const ptmc_system *s, ptmc_config *c, char *message, size_t size)
{
    const ptmc_model *d = s->d;
    int m = c->m, n = s->n, i, j, k, r, nnz, live;
    int *rank = ptmc_ints((size_t)n), *pivot_row = ptmc_ints((size_t)n);
    int *row_pivot = ptmc_ints((size_t)m), *pivots = ptmc_ints((size_t)m);
    int *fixing = ptmc_ints((size_t)m), n_pivots = 0, n_fixing = 0;
    double *A = ptmc_doubles((size_t)m * n), *B = ptmc_doubles((size_t)m * m);
    double *magnitude = ptmc_doubles((size_t)n);   /* sum of |terms| of each coefficient */
    int status = PTMC_OK;

    if (rank == NULL || pivot_row == NULL || row_pivot == NULL || pivots == NULL
        || fixing == NULL || A == NULL || B == NULL || magnitude == NULL) {
        status = ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
        goto done;
    }
    for (i = 0; i < n; ++i) {
        rank[d->elimination_priority[i]] = i;
        pivot_row[i] = -1;
    }
    memcpy(A, c->G, sizeof(double) * (size_t)m * n);
    for (i = 0; i < m; ++i)
        B[i * m + i] = 1.0;
    for (i = 0; i < m; ++i) {
        double head, factor;
        int col = -1;
        row_pivot[i] = -1;
        for (j = 0; j < n; ++j)
            magnitude[j] = fabs(A[i * n + j]);
        for (k = 0; k < n_pivots; ++k) {   /* reduce by the earlier pivots */
            r = pivots[k];
            factor = A[i * n + row_pivot[r]];
            for (j = 0; j < n; ++j) {
                A[i * n + j] -= factor * A[r * n + j];
                magnitude[j] += fabs(factor) * fabs(A[r * n + j]);
            }
            for (j = 0; j < m; ++j)
                B[i * m + j] -= factor * B[r * m + j];
        }
        for (j = 0, live = 0; j < n; ++j)
            if (fabs(A[i * n + j]) > PTMC_PIVOT_TOLERANCE * magnitude[j]) {
                live += 1;
                if (col < 0 || rank[j] < rank[col])
                    col = j;
            }
        if (col < 0)
            continue;   /* redundant row */
        if (live == 1)
            fixing[n_fixing++] = i;   /* it holds its pivot coordinate alone */
        head = A[i * n + col];
        for (j = 0; j < n; ++j)
            A[i * n + j] /= head;
        for (j = 0; j < m; ++j)
            B[i * m + j] /= head;
        for (k = 0; k < n_pivots; ++k) {   /* and clear the new pivot column above */
            r = pivots[k];
            factor = A[r * n + col];
            for (j = 0; j < n; ++j)
                A[r * n + j] -= factor * A[i * n + j];
            for (j = 0; j < m; ++j)
                B[r * m + j] -= factor * B[i * m + j];
        }
        row_pivot[i] = col;
        pivot_row[col] = i;
        pivots[n_pivots++] = i;
    }

    c->nr = 0;
    c->n_eliminated = 0;
    for (j = 0; j < n; ++j) {
        if (pivot_row[j] < 0)
            c->survivors[c->nr++] = j;
        else
            c->eliminated[c->n_eliminated++] = j;
    }
    /* T: a unit row per survivor; eliminated coordinate e = -A[r, survivors] q_r + B[r] r */
    nnz = c->nr;
    for (k = 0; k < c->n_eliminated; ++k)
        for (j = 0; j < c->nr; ++j)
            nnz += A[pivot_row[c->eliminated[k]] * n + c->survivors[j]] != 0.0;
    c->t_col = ptmc_ints((size_t)nnz);
    c->t_val = ptmc_doubles((size_t)nnz);
    c->U = ptmc_doubles((size_t)n * m);
    if (c->t_col == NULL || c->t_val == NULL || c->U == NULL) {
        status = ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
        goto done;
    }
    nnz = 0;
    for (i = 0, k = 0; i < n; ++i) {
        c->t_start[i] = nnz;
        if (pivot_row[i] < 0) {
            c->t_col[nnz] = k++;
            c->t_val[nnz++] = 1.0;
        } else {
            r = pivot_row[i];
            for (j = 0; j < c->nr; ++j) {
                double a = A[r * n + c->survivors[j]];
                if (a != 0.0) {
                    c->t_col[nnz] = j;
                    c->t_val[nnz++] = -a;
                }
            }
            for (j = 0; j < m; ++j)
                c->U[i * m + j] = B[r * m + j];
        }
    }
    c->t_start[n] = nnz;
    status = ptmc_tie_up(s, c, fixing, n_fixing, message, size);
done:
    free(rank);
    free(pivot_row);
    free(row_pivot);
    free(pivots);
    free(fixing);
    free(A);
    free(B);
    free(magnitude);
    return status;
}

/* M by rows, from its entries at the model's mass positions (which are sorted by rows). */
static int ptmc_mass(ptmc_system *s, char *message, size_t size)
{
    const ptmc_model *d = s->d;
    int i, k;
    s->m_start = ptmc_ints((size_t)s->n + 1);
    s->m_col = ptmc_ints((size_t)d->nm);
    s->m_val = ptmc_doubles((size_t)d->nm);
    s->inv_mass = ptmc_doubles((size_t)s->n);
    if (s->m_start == NULL || s->m_col == NULL || s->m_val == NULL || s->inv_mass == NULL)
        return ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
    d->mass_entries(s->p, s->m_val);
    for (i = 0, k = 0; i <= s->n; ++i) {   /* row i: entries m_start[i] .. m_start[i + 1] */
        while (k < d->nm && d->mass_rows[k] < i)
            ++k;
        s->m_start[i] = k;
    }
    for (k = 0; k < d->nm; ++k)
        s->m_col[k] = d->mass_columns[k];
    if (d->mass_diagonal) {
        for (k = 0; k < d->nm; ++k)
            s->inv_mass[d->mass_rows[k]] = s->m_val[k];
        for (i = 0; i < s->n; ++i)
            s->inv_mass[i] = 1.0 / s->inv_mass[i];
    }
    return PTMC_OK;
}

/* The message of a mass matrix that stays singular: it names the reduced coordinates. */
static int ptmc_singular(const ptmc_system *s, const ptmc_config *c, char *message,
                         size_t size)
{
    int k;
    ptmc_fail(message, size, PTMC_ERROR_SINGULAR_MASS, "in state '%s' the mass matrix of "
              "parameter set %d is singular (coordinates ", s->d->info->states[s->state],
              s->member);
    for (k = 0; k < c->nr && message != NULL && size > 0; ++k) {
        if (k > 0)
            ptmc_append(message, size, ", ");
        ptmc_append(message, size, s->d->info->coordinates[c->survivors[k]]);
    }
    if (message != NULL && size > 0)
        ptmc_append(message, size, "): a massless node is not removed by a constraint");
    return PTMC_ERROR_SINGULAR_MASS;
}

/*
 * T'MT and its Cholesky factor over its profile (rows start at their first nonzero). A
 * pivot at or below PTMC_MASS_PIVOT_TOLERANCE times its coordinate's own diagonal entry
 * means a singular or indefinite matrix (core/numerics.py, mass_pivots: the same test).
 */
static int ptmc_reduced_mass(const ptmc_system *s, ptmc_config *c, char *message,
                             size_t size)
{
    int nr = c->nr, i, j, a, b, k, ka, kb;
    double *R;
    c->L = ptmc_doubles((size_t)nr * nr);
    c->first = ptmc_ints((size_t)nr);
    if (c->L == NULL || c->first == NULL)
        return ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
    R = c->L;
    for (i = 0; i < s->n; ++i)   /* R = sum over M_ij of T[i,:]' T[j,:] M_ij */
        for (k = s->m_start[i]; k < s->m_start[i + 1]; ++k) {
            j = s->m_col[k];
            for (ka = c->t_start[i]; ka < c->t_start[i + 1]; ++ka)
                for (kb = c->t_start[j]; kb < c->t_start[j + 1]; ++kb)
                    R[c->t_col[ka] * nr + c->t_col[kb]] += c->t_val[ka] * s->m_val[k]
                                                           * c->t_val[kb];
        }
    for (a = 0; a < nr; ++a)
        for (c->first[a] = 0; c->first[a] < a && R[a * nr + c->first[a]] == 0.0;)
            c->first[a] += 1;
    for (a = 0; a < nr; ++a) {
        double own = R[a * nr + a];   /* the coordinate's own diagonal entry */
        for (b = c->first[a]; b <= a; ++b) {
            double acc = R[a * nr + b];
            int from = c->first[a] > c->first[b] ? c->first[a] : c->first[b];
            for (k = from; k < b; ++k)
                acc -= R[a * nr + k] * R[b * nr + k];
            if (b < a) {
                R[a * nr + b] = acc / R[b * nr + b];
            } else {
                if (!(acc > PTMC_MASS_PIVOT_TOLERANCE * own))
                    return ptmc_singular(s, c, message, size);
                R[a * nr + a] = sqrt(acc);
            }
        }
        for (b = a + 1; b < nr; ++b)
            R[a * nr + b] = 0.0;   /* keep L lower triangular */
    }
    return PTMC_OK;
}

/*
 * pinv(G') (m x n) by a one-sided Jacobi SVD of G' = W V' (columns of W orthogonal): the
 * rows w_k of the rotated G give pinv(G') = sum_k v_k w_k' / |w_k|^2 over singular values
 * above PTMC_PINV_CUTOFF of the largest (numpy.linalg.pinv's cutoff).
 */
static int ptmc_pseudo_inverse(const ptmc_system *s, ptmc_config *c, char *message,
                               size_t size)
{
    int m = c->m, n = s->n, i, j, k, sweep, rotated;
    double *W = ptmc_doubles((size_t)m * n), *V = ptmc_doubles((size_t)m * m);
    double sigma_max = 0.0;
    c->lam = ptmc_doubles((size_t)m * n);
    if (W == NULL || V == NULL || c->lam == NULL) {
        free(W);
        free(V);
        return ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
    }
    memcpy(W, c->G, sizeof(double) * (size_t)m * n);
    for (j = 0; j < m; ++j)
        V[j * m + j] = 1.0;
    for (sweep = 0, rotated = 1; rotated && sweep < 100; ++sweep) {
        rotated = 0;
        for (j = 0; j < m; ++j)
            for (k = j + 1; k < m; ++k) {
                double alpha = 0.0, beta = 0.0, gamma = 0.0, zeta, t, cs, sn;
                for (i = 0; i < n; ++i) {
                    alpha += W[j * n + i] * W[j * n + i];
                    beta += W[k * n + i] * W[k * n + i];
                    gamma += W[j * n + i] * W[k * n + i];
                }
                if (!(fabs(gamma) > PTMC_PINV_CUTOFF * sqrt(alpha * beta)))
                    continue;
                rotated = 1;
                zeta = (beta - alpha) / (2.0 * gamma);
                t = (zeta >= 0 ? 1.0 : -1.0) / (fabs(zeta) + sqrt(1.0 + zeta * zeta));
                cs = 1.0 / sqrt(1.0 + t * t);
                sn = cs * t;
                for (i = 0; i < n; ++i) {
                    double wj = W[j * n + i], wk = W[k * n + i];
                    W[j * n + i] = cs * wj - sn * wk;
                    W[k * n + i] = sn * wj + cs * wk;
                }
                for (i = 0; i < m; ++i) {
                    double vj = V[i * m + j], vk = V[i * m + k];
                    V[i * m + j] = cs * vj - sn * vk;
                    V[i * m + k] = sn * vj + cs * vk;
                }
            }
    }
    for (k = 0; k < m; ++k) {
        double norm = 0.0;
        for (i = 0; i < n; ++i)
            norm += W[k * n + i] * W[k * n + i];
        if (sqrt(norm) > sigma_max)
            sigma_max = sqrt(norm);
    }
    for (k = 0; k < m; ++k) {
        double norm = 0.0;
        for (i = 0; i < n; ++i)
            norm += W[k * n + i] * W[k * n + i];
        if (!(sqrt(norm) > PTMC_PINV_CUTOFF * sigma_max))
            continue;
        for (j = 0; j < m; ++j)
            for (i = 0; i < n; ++i)
                c->lam[j * n + i] += V[j * m + k] * W[k * n + i] / norm;
    }
    free(W);
    free(V);
    return PTMC_OK;
}

/* (Re)build everything of c that follows from its rows at time t (runtime/system.py,
 * configure): G, the elimination, T'MT and its factor, M U, pinv(G'). */
static int ptmc_reduce(ptmc_system *s, ptmc_config *c, double t, char *message,
                       size_t size)
{
    const ptmc_model *d = s->d;
    int status, i, j, k, n = s->n;
    ptmc_config_clear(c);
    c->built_at = t;
    c->G = ptmc_doubles((size_t)c->m * n);
    if (c->G == NULL)
        return ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
    if (c->varies)
        d->constraint_matrix(t, s->p, s->G_all);
    for (k = 0; k < c->m; ++k)
        for (i = 0; i < n; ++i)
            c->G[k * n + i] = s->G_all[c->active[k] * n + i];
    if ((status = ptmc_eliminate(s, c, message, size)) != PTMC_OK)
        return status;
    /* no active row and a diagonal M (by structure, as in Python): q'' = f * (1 / diag M) */
    c->diagonal = c->m == 0 && d->mass_diagonal;
    if ((status = ptmc_reduced_mass(s, c, message, size)) != PTMC_OK)
        return status;
    c->MU = ptmc_doubles((size_t)n * c->m);
    if (c->MU == NULL)
        return ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
    for (i = 0; i < n; ++i)   /* M U, by the rows of M */
        for (j = 0; j < c->m; ++j) {
            double acc = 0.0;
            for (k = s->m_start[i]; k < s->m_start[i + 1]; ++k)
                acc += s->m_val[k] * c->U[s->m_col[k] * c->m + j];
            c->MU[i * c->m + j] = acc;
        }
    return ptmc_pseudo_inverse(s, c, message, size);
}

/* The configuration at time t: reduced again there when its rows vary in time. */
static int ptmc_at(ptmc_system *s, double t, char *message, size_t size)
{
    ptmc_config *c = s->c;
    int status;
    if (!c->varies || c->built_at == t)
        return PTMC_OK;
    if ((status = ptmc_reduce(s, c, t, message, size)) != PTMC_OK)
        return status;
    return PTMC_OK;
}

/* A new configuration for key (reduced at time t), in a free cache slot or in place of
 * the least recently used one. */
static int ptmc_new_config(ptmc_system *s, const unsigned char *key, double t,
                           char *message, size_t size)
{
    const ptmc_model *d = s->d;
    int k, slot = s->n_cached, status;
    ptmc_config *c = calloc(1, sizeof *c);
    if (c == NULL)
        return ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
    c->key = malloc((size_t)(d->nr > 0 ? d->nr : 1));
    c->survivors = ptmc_ints((size_t)s->n);
    c->eliminated = ptmc_ints((size_t)s->n);
    c->t_start = ptmc_ints((size_t)s->n + 1);
    if (c->key == NULL || c->survivors == NULL || c->eliminated == NULL
        || c->t_start == NULL) {
        ptmc_config_free(c);
        return ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
    }
    memcpy(c->key, key, (size_t)(d->nr > 0 ? d->nr : 1));
    if ((status = ptmc_select_rows(s, c, message, size)) != PTMC_OK
        || (status = ptmc_reduce(s, c, t, message, size)) != PTMC_OK) {
        ptmc_config_free(c);
        return status;
    }
    if (slot == PTMC_CACHE_SIZE) {
        for (slot = 0, k = 1; k < s->n_cached; ++k)
            if (s->cache[k]->used < s->cache[slot]->used)
                slot = k;
        ptmc_config_free(s->cache[slot]);
    } else {
        s->n_cached += 1;
    }
    s->cache[slot] = c;
    s->c = c;
    return PTMC_OK;
}

/* Switch to the modes and the configuration they imply (runtime/system.py, set_modes);
 * when the configuration cannot be reduced (a tie-up) nothing changes. */
static int ptmc_switch(ptmc_system *s, const double *mode, double t, char *message,
                       size_t size)
{
    const ptmc_model *d = s->d;
    unsigned char *key = s->key;
    int k, r, status, same = s->c != NULL;
    ptmc_active_rows(d, mode, key);
    for (r = 0; same && r < d->nr; ++r)
        same = s->c->key[r] == key[r];
    s->clock += 1;
    if (!same) {
        ptmc_config *found = NULL;
        for (k = 0; k < s->n_cached && found == NULL; ++k)
            if (memcmp(s->cache[k]->key, key, (size_t)(d->nr > 0 ? d->nr : 1)) == 0)
                found = s->cache[k];
        if (found != NULL)
            s->c = found;
        else if ((status = ptmc_new_config(s, key, t, message, size)) != PTMC_OK)
            return status;
    }
    for (k = 0; k < d->nh; ++k)
        s->mode[k] = mode[k];
    s->c->used = s->clock;
    return PTMC_OK;
}

int ptmc_set_modes(ptmc_system *s, const double *modes, char *message, size_t size)
{
    const ptmc_model *d = s->d;
    int k;
    for (k = 0; k < d->nh; ++k) {
        int count = d->mode_start[k + 1] - d->mode_start[k];
        if (!(modes[k] >= 0 && modes[k] < count && modes[k] == (int)modes[k]))
            return ptmc_fail(message, size, PTMC_ERROR_ARGUMENT, "mode %g of hybrid element "
                             "%d is not one of its %d modes", modes[k], k, count);
    }
    return ptmc_switch(s, modes, 0.0, message, size);
}

/* The initial modes of a gear state (runtime/system.py, state_modes). */
static void ptmc_state_modes(const ptmc_model *d, int state, double *mode)
{
    int k, j;
    for (k = 0; k < d->nh; ++k) {
        int locked = 0;
        for (j = d->state_start[state]; j < d->state_start[state + 1]; ++j)
            locked |= d->hybrid_rows[k] >= 0 && d->state_locks[j] == d->hybrid_rows[k];
        mode[k] = locked ? d->locked[k] : d->unlocked[k];
    }
}

/* Set up the model at parameters p in a state: M, G and the state's configuration. */
static int ptmc_setup(ptmc_system *s, const ptmc_model *d, const double *p, int state,
                      int member, char *message, size_t size)
{
    double *mode;
    int status, k, n = d->n, rows = d->nr > 0 ? d->nr : 1;
    s->d = d;
    s->n = n;
    s->ny = 2 * n + d->nz + 2 + d->nh;
    s->nc = 1 + 2 * n + d->nz + d->no + 4 + d->nh;
    s->row_parts = PTMC_ROW_ALL;
    s->failure.time = NAN;
    s->failure.component = s->failure.element = s->failure.schedule = -1;
    if (state < 0 || state >= d->ns)
        return ptmc_fail(message, size, PTMC_ERROR_ARGUMENT, "no state %d (the model has %d)",
                         state, d->ns);
    s->state = state;
    s->member = member;
    s->p = ptmc_doubles((size_t)d->np);
    s->mode = ptmc_doubles((size_t)d->nh);
    s->G_all = ptmc_doubles((size_t)rows * n);
    s->rate_all = ptmc_doubles((size_t)rows * n);
    s->f = ptmc_doubles((size_t)n);
    s->g = ptmc_doubles((size_t)n);
    s->qdd = ptmc_doubles((size_t)n);
    s->res = ptmc_doubles((size_t)n);
    s->base = ptmc_doubles((size_t)n);
    s->x = ptmc_doubles((size_t)n);
    s->lam_all = ptmc_doubles((size_t)rows);
    s->motion = ptmc_doubles(3 * (size_t)rows);
    s->target = ptmc_doubles((size_t)rows);
    s->rate = ptmc_doubles((size_t)rows);
    s->key = malloc((size_t)rows);
    for (k = 0; k < d->nr && d->row_lossy[k] < 0; ++k)
        ;
    if (k < d->nr)   /* D, u per row, I - mu, lambda_L, powers */
        s->loss = ptmc_doubles((size_t)rows * (2 * (size_t)n + (size_t)rows + 2));
    mode = ptmc_doubles((size_t)d->nh);
    if (s->p == NULL || s->mode == NULL || s->G_all == NULL || s->rate_all == NULL
        || s->f == NULL || s->g == NULL || s->qdd == NULL || s->res == NULL
        || s->base == NULL || s->x == NULL || s->lam_all == NULL || s->motion == NULL
        || s->target == NULL || s->rate == NULL || s->key == NULL || mode == NULL
        || (k < d->nr && s->loss == NULL)) {
        free(mode);
        return ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
    }
    for (k = 0; k < d->np; ++k)
        s->p[k] = p[k];
    d->constraint_matrix(0.0, s->p, s->G_all);
    if ((status = ptmc_mass(s, message, size)) == PTMC_OK) {
        ptmc_state_modes(d, state, mode);
        status = ptmc_switch(s, mode, 0.0, message, size);
    }
    free(mode);
    return status;
}

static ptmc_system *ptmc_system_create(const ptmc_model *d, const double *p, int state,
                                       int member, int *status, char *message, size_t size)
{
    ptmc_system *s = calloc(1, sizeof *s);
    int code;
    if (s == NULL)
        code = ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
    else
        code = ptmc_setup(s, d, p, state, member, message, size);
    if (code != PTMC_OK) {
        ptmc_system_free(s);
        s = NULL;
    }
    if (status != NULL)
        *status = code;
    return s;
}

ptmc_system *ptmc_system_new(const ptmc_model *m, const double *p, int state, int *status,
                             char *message, size_t size)
{
    return ptmc_system_create(m, p, state, 0, status, message, size);
}
