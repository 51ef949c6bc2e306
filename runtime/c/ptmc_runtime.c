/* ==== ptmc runtime, part 1 (runtime/c/ptmc_runtime.c): the configured system ====
 *
 * The C twin of runtime/constraints.py and runtime/simulate.py for one parameter set:
 * every step mirrors the Python code, so that both backends agree to rounding. In a
 * configuration (gear state) with active constraint rows G q = r(t),
 *
 *     q = T q_r + U r,   (T'MT) q_r'' = T'(f - M U r''),   q'' = T q_r'' + U r'',
 *
 * with T stored sparsely (rows of survivors are unit rows) and T'MT factorised once by a
 * profile (envelope) Cholesky, so one right-hand side costs O(nnz(M) + nnz(T) + profile).
 * The constraint forces solve G' lambda = M q'' - f in the least-squares sense
 * (lambda = pinv(G') (M q'' - f), pinv from a one-sided Jacobi SVD).
 *
 * The generated code before this defines PTMC_N, PTMC_NP, PTMC_NR, PTMC_NO, PTMC_NB,
 * PTMC_NS, PTMC_GENERATOR, the static metadata model_* and the functions model_*().
 */

#define PTMC_NY (2 * PTMC_N + 2 + PTMC_NH)       /* state: q, w, W_in, E_diss, E per hybrid */
#define PTMC_NC (1 + 2 * PTMC_N + PTMC_NO + 4)   /* columns of a result row */
#define PTMC_DIM(x) ((x) > 0 ? (x) : 1)         /* array length for a count that may be 0 */
#define PTMC_ROW_RIGID 0
#define PTMC_ROW_LOCKABLE 1
#define PTMC_ROW_PRESCRIBED 2
#define PTMC_PIVOT_TOLERANCE 1e-12  /* relative to the row's largest coefficient */
#define PTMC_DEFAULT_MAX_STEPS 10000000L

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

/* Append text to message (bounded; the message stays terminated). */
static void ptmc_append(char *message, size_t size, const char *text)
{
    size_t used = strlen(message);
    if (used + 1 < size)
        snprintf(message + used, size - used, "%s", text);
}

/* ---- the configured system -------------------------------------------------------- */

struct ptmc_model_system {
    double p[PTMC_DIM(PTMC_NP)];
    int state;
    int m;                             /* active rows */
    int active[PTMC_DIM(PTMC_NR)];     /* their row indices */
    int has_angle[PTMC_DIM(PTMC_NR)];  /* per active row: r is a known angle */
    int prescribed[PTMC_DIM(PTMC_NR)]; /* per active row: a prescribed motion */
    int n_prescribed;
    int nr;                            /* reduced coordinates */
    int survivors[PTMC_N];             /* their coordinate indices, in order */
    int n_eliminated;
    int eliminated[PTMC_N];            /* eliminated coordinates */
    int t_start[PTMC_N + 1];           /* T (n x nr) by rows, sparse */
    int *t_col;
    double *t_val;
    double *U;                         /* n x m */
    double *G;                         /* m x n, the active rows */
    int m_start[PTMC_N + 1];           /* M by rows, sparse */
    int *m_col;
    double *m_val;
    int diagonal;                      /* no active row and M diagonal: q'' = f / diag(M) */
    double inv_mass[PTMC_N];
    double *L;                         /* nr x nr: Cholesky factor of T'MT (lower) */
    int *first;                        /* nr: first column of each row's profile */
    double *MU;                        /* n x m: M U */
    double *lam;                       /* m x n: pinv(G') */
    /* workspace of one evaluation */
    double f[PTMC_N], g[PTMC_N], qdd[PTMC_N], res[PTMC_N], base[PTMC_N];
    double lam_all[PTMC_DIM(PTMC_NR)];
    double mode[PTMC_DIM(PTMC_NH)];    /* modes of the hybrid elements (codes) */
    double motion[3 * PTMC_DIM(PTMC_NR)];
    double *x;                         /* nr */
};

void ptmc_model_system_free(ptmc_model_system *s)
{
    if (s == NULL)
        return;
    free(s->t_col);
    free(s->t_val);
    free(s->U);
    free(s->G);
    free(s->m_col);
    free(s->m_val);
    free(s->L);
    free(s->first);
    free(s->MU);
    free(s->lam);
    free(s->x);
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

/* ---- small linear algebra ---------------------------------------------------------- */

/* y = T x (x: nr values, y: n values). */
static void ptmc_t_times(const ptmc_model_system *s, const double *x, double *y)
{
    int i, k;
    for (i = 0; i < PTMC_N; ++i) {
        double acc = 0.0;
        for (k = s->t_start[i]; k < s->t_start[i + 1]; ++k)
            acc += s->t_val[k] * x[s->t_col[k]];
        y[i] = acc;
    }
}

/* y = T' x (x: n values, y: nr values). */
static void ptmc_t_transpose_times(const ptmc_model_system *s, const double *x, double *y)
{
    int i, k;
    for (k = 0; k < s->nr; ++k)
        y[k] = 0.0;
    for (i = 0; i < PTMC_N; ++i)
        for (k = s->t_start[i]; k < s->t_start[i + 1]; ++k)
            y[s->t_col[k]] += s->t_val[k] * x[i];
}

/* y = M x with the sparse M. */
static void ptmc_m_times(const ptmc_model_system *s, const double *x, double *y)
{
    int i, k;
    for (i = 0; i < PTMC_N; ++i) {
        double acc = 0.0;
        for (k = s->m_start[i]; k < s->m_start[i + 1]; ++k)
            acc += s->m_val[k] * x[s->m_col[k]];
        y[i] = acc;
    }
}

/* Solve (L L') x = b in place (x holds b on entry), over the profile of L. */
static void ptmc_cholesky_solve(const ptmc_model_system *s, double *x)
{
    int a, k, nr = s->nr;
    const double *L = s->L;
    for (a = 0; a < nr; ++a) {
        double acc = x[a];
        for (k = s->first[a]; k < a; ++k)
            acc -= L[a * nr + k] * x[k];
        x[a] = acc / L[a * nr + a];
    }
    for (a = nr - 1; a >= 0; --a) {
        x[a] /= L[a * nr + a];
        for (k = s->first[a]; k < a; ++k)
            x[k] -= L[a * nr + k] * x[a];
    }
}

/* ---- configuration ------------------------------------------------------------------ */

/* The rows active in the state: rigid and prescribed rows always, lockable rows when the
 * state locks them. */
static void ptmc_select_rows(ptmc_model_system *s)
{
    int r, k;
    s->m = 0;
    s->n_prescribed = 0;
    for (r = 0; r < PTMC_NR; ++r) {
        int on = model_row_kinds[r] != PTMC_ROW_LOCKABLE;
        for (k = model_state_start[s->state]; !on && k < model_state_start[s->state + 1]; ++k)
            on = model_state_locks[k] == r;
        if (on) {
            s->active[s->m] = r;
            s->has_angle[s->m] = model_row_has_angle[r];
            s->prescribed[s->m] = model_row_kinds[r] == PTMC_ROW_PRESCRIBED;
            s->n_prescribed += s->prescribed[s->m];
            s->m += 1;
        }
    }
}

/*
 * Gauss-Jordan elimination of the active rows in row order (runtime/constraints.py): each
 * row eliminates, among the coordinates it still involves, the one that comes first in the
 * model's elimination priority; a row that reduces to zero is redundant. Builds T and U.
 */
static int ptmc_eliminate(ptmc_model_system *s, int member, char *message, size_t size)
{
    int m = s->m, n = PTMC_N, i, j, k, r, nnz;
    int rank[PTMC_N], pivot_row[PTMC_N], row_pivot[PTMC_DIM(PTMC_NR)];
    int n_pivots = 0, pivots[PTMC_DIM(PTMC_NR)];
    double *A = ptmc_doubles((size_t)m * n), *B = ptmc_doubles((size_t)m * m);
    int status = PTMC_OK;

    if (A == NULL || B == NULL) {
        status = ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
        goto done;
    }
    for (i = 0; i < n; ++i) {
        rank[model_elimination_priority[i]] = i;
        pivot_row[i] = -1;
    }
    memcpy(A, s->G, sizeof(double) * (size_t)m * n);
    for (i = 0; i < m; ++i)
        B[i * m + i] = 1.0;
    for (i = 0; i < m; ++i) {
        double scale = 0.0, head, factor;
        int c = -1;
        row_pivot[i] = -1;
        for (k = 0; k < n_pivots; ++k) {   /* reduce by the earlier pivots */
            r = pivots[k];
            factor = A[i * n + row_pivot[r]];
            for (j = 0; j < n; ++j)
                A[i * n + j] -= factor * A[r * n + j];
            for (j = 0; j < m; ++j)
                B[i * m + j] -= factor * B[r * m + j];
        }
        for (j = 0; j < n; ++j)
            if (fabs(s->G[i * n + j]) > scale)
                scale = fabs(s->G[i * n + j]);
        if (scale == 0.0)
            scale = 1.0;
        for (j = 0; j < n; ++j)
            if (fabs(A[i * n + j]) > PTMC_PIVOT_TOLERANCE * scale && (c < 0 || rank[j] < rank[c]))
                c = j;
        if (c < 0)
            continue;   /* redundant row */
        head = A[i * n + c];
        if (fabs(head) <= PTMC_PIVOT_TOLERANCE * scale) {
            status = ptmc_fail(message, size, PTMC_ERROR_DEGENERATE, "for parameter set %d the "
                               "constraints are degenerate (a pivot vanishes)", member);
            goto done;
        }
        for (j = 0; j < n; ++j)
            A[i * n + j] /= head;
        for (j = 0; j < m; ++j)
            B[i * m + j] /= head;
        for (k = 0; k < n_pivots; ++k) {   /* and clear the new pivot column above */
            r = pivots[k];
            factor = A[r * n + c];
            for (j = 0; j < n; ++j)
                A[r * n + j] -= factor * A[i * n + j];
            for (j = 0; j < m; ++j)
                B[r * m + j] -= factor * B[i * m + j];
        }
        row_pivot[i] = c;
        pivot_row[c] = i;
        pivots[n_pivots++] = i;
    }

    s->nr = 0;
    s->n_eliminated = 0;
    for (j = 0; j < n; ++j) {
        if (pivot_row[j] < 0)
            s->survivors[s->nr++] = j;
        else
            s->eliminated[s->n_eliminated++] = j;
    }
    /* T: a unit row per survivor; eliminated coordinate c = -A[r, survivors] q_r + B[r] r */
    nnz = s->nr;
    for (k = 0; k < s->n_eliminated; ++k)
        for (j = 0; j < s->nr; ++j)
            nnz += A[pivot_row[s->eliminated[k]] * n + s->survivors[j]] != 0.0;
    s->t_col = ptmc_ints((size_t)nnz);
    s->t_val = ptmc_doubles((size_t)nnz);
    s->U = ptmc_doubles((size_t)n * m);
    if (s->t_col == NULL || s->t_val == NULL || s->U == NULL) {
        status = ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
        goto done;
    }
    nnz = 0;
    for (i = 0, k = 0; i < n; ++i) {
        s->t_start[i] = nnz;
        if (pivot_row[i] < 0) {
            s->t_col[nnz] = k++;
            s->t_val[nnz++] = 1.0;
        } else {
            r = pivot_row[i];
            for (j = 0; j < s->nr; ++j) {
                double a = A[r * n + s->survivors[j]];
                if (a != 0.0) {
                    s->t_col[nnz] = j;
                    s->t_val[nnz++] = -a;
                }
            }
            for (j = 0; j < m; ++j)
                s->U[i * m + j] = B[r * m + j];
        }
    }
    s->t_start[n] = nnz;
done:
    free(A);
    free(B);
    return status;
}

/* M by rows, from its entries at the model's mass positions (which are sorted by rows). */
static int ptmc_mass(ptmc_model_system *s, char *message, size_t size)
{
    int i, k;
    s->m_col = ptmc_ints(PTMC_NM);
    s->m_val = ptmc_doubles(PTMC_NM);
    if (s->m_col == NULL || s->m_val == NULL)
        return ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
    model_mass_entries(s->p, s->m_val);
    for (i = 0, k = 0; i <= PTMC_N; ++i) {   /* row i: entries m_start[i] .. m_start[i + 1] */
        while (k < PTMC_NM && model_mass_rows[k] < i)
            ++k;
        s->m_start[i] = k;
    }
    for (k = 0; k < PTMC_NM; ++k)
        s->m_col[k] = model_mass_columns[k];
    /* no active row and a diagonal M (by structure, as in Python): q'' = f * (1 / diag M) */
    s->diagonal = s->m == 0 && PTMC_MASS_DIAGONAL;
    if (s->diagonal) {
        double diagonal[PTMC_N];
        for (i = 0; i < PTMC_N; ++i)
            diagonal[i] = 0.0;
        for (k = 0; k < PTMC_NM; ++k)
            diagonal[model_mass_rows[k]] = s->m_val[k];
        for (i = 0; i < PTMC_N; ++i)
            s->inv_mass[i] = 1.0 / diagonal[i];
    }
    return PTMC_OK;
}

/* The message of a mass matrix that stays singular: it names the reduced coordinates. */
static int ptmc_singular(const ptmc_model_system *s, int member, char *message, size_t size)
{
    int k;
    ptmc_fail(message, size, PTMC_ERROR_SINGULAR_MASS, "in state '%s' the mass matrix of "
              "parameter set %d is singular (coordinates ", model_states[s->state], member);
    for (k = 0; k < s->nr && message != NULL && size > 0; ++k) {
        if (k > 0)
            ptmc_append(message, size, ", ");
        ptmc_append(message, size, model_coordinates[s->survivors[k]]);
    }
    if (message != NULL && size > 0)
        ptmc_append(message, size, "): a massless node is not removed by a constraint");
    return PTMC_ERROR_SINGULAR_MASS;
}

/*
 * T'MT and its Cholesky factor over its profile (rows start at their first nonzero). A
 * pivot at or below 1e-12 of the largest diagonal entry means a singular matrix (the
 * Python runtime tests the eigenvalues against the same bound; a pivot is never smaller
 * than the smallest eigenvalue).
 */
static int ptmc_reduced_mass(ptmc_model_system *s, int member, char *message, size_t size)
{
    int nr = s->nr, i, j, a, c, k, ka, kc;
    double *R, biggest = 0.0;
    s->L = ptmc_doubles((size_t)nr * nr);
    s->first = ptmc_ints((size_t)nr);
    s->x = ptmc_doubles((size_t)nr);
    if (s->L == NULL || s->first == NULL || s->x == NULL)
        return ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
    R = s->L;
    for (i = 0; i < PTMC_N; ++i)   /* R = sum over M_ij of T[i,:]' T[j,:] M_ij */
        for (k = s->m_start[i]; k < s->m_start[i + 1]; ++k) {
            j = s->m_col[k];
            for (ka = s->t_start[i]; ka < s->t_start[i + 1]; ++ka)
                for (kc = s->t_start[j]; kc < s->t_start[j + 1]; ++kc)
                    R[s->t_col[ka] * nr + s->t_col[kc]] += s->t_val[ka] * s->m_val[k]
                                                           * s->t_val[kc];
        }
    for (a = 0; a < nr; ++a) {
        if (!(R[a * nr + a] <= biggest))
            biggest = R[a * nr + a];   /* (NaN propagates into the test below) */
        for (s->first[a] = 0; s->first[a] < a && R[a * nr + s->first[a]] == 0.0;)
            s->first[a] += 1;
    }
    for (a = 0; a < nr; ++a) {
        for (c = s->first[a]; c <= a; ++c) {
            double acc = R[a * nr + c];
            int from = s->first[a] > s->first[c] ? s->first[a] : s->first[c];
            for (k = from; k < c; ++k)
                acc -= R[a * nr + k] * R[c * nr + k];
            if (c < a) {
                R[a * nr + c] = acc / R[c * nr + c];
            } else {
                if (!(acc > 1e-12 * (biggest > 1e-300 ? biggest : 1e-300)))
                    return ptmc_singular(s, member, message, size);
                R[a * nr + a] = sqrt(acc);
            }
        }
        for (c = a + 1; c < nr; ++c)
            R[a * nr + c] = 0.0;   /* keep L lower triangular */
    }
    return PTMC_OK;
}

/*
 * pinv(G') (m x n) by a one-sided Jacobi SVD of G' = W V' (columns of W orthogonal): the
 * rows w_k of the rotated G give pinv(G') = sum_k v_k w_k' / |w_k|^2 over singular values
 * above 1e-15 of the largest (numpy.linalg.pinv's cutoff).
 */
static int ptmc_pseudo_inverse(ptmc_model_system *s, char *message, size_t size)
{
    int m = s->m, n = PTMC_N, i, j, k, sweep, rotated;
    double *W = ptmc_doubles((size_t)m * n), *V = ptmc_doubles((size_t)m * m);
    double sigma_max = 0.0;
    s->lam = ptmc_doubles((size_t)m * n);
    if (W == NULL || V == NULL || s->lam == NULL) {
        free(W);
        free(V);
        return ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
    }
    memcpy(W, s->G, sizeof(double) * (size_t)m * n);
    for (j = 0; j < m; ++j)
        V[j * m + j] = 1.0;
    for (sweep = 0, rotated = 1; rotated && sweep < 100; ++sweep) {
        rotated = 0;
        for (j = 0; j < m; ++j)
            for (k = j + 1; k < m; ++k) {
                double alpha = 0.0, beta = 0.0, gamma = 0.0, zeta, t, c, sn;
                for (i = 0; i < n; ++i) {
                    alpha += W[j * n + i] * W[j * n + i];
                    beta += W[k * n + i] * W[k * n + i];
                    gamma += W[j * n + i] * W[k * n + i];
                }
                if (!(fabs(gamma) > 1e-15 * sqrt(alpha * beta)))
                    continue;
                rotated = 1;
                zeta = (beta - alpha) / (2.0 * gamma);
                t = (zeta >= 0 ? 1.0 : -1.0) / (fabs(zeta) + sqrt(1.0 + zeta * zeta));
                c = 1.0 / sqrt(1.0 + t * t);
                sn = c * t;
                for (i = 0; i < n; ++i) {
                    double wj = W[j * n + i], wk = W[k * n + i];
                    W[j * n + i] = c * wj - sn * wk;
                    W[k * n + i] = sn * wj + c * wk;
                }
                for (i = 0; i < m; ++i) {
                    double vj = V[i * m + j], vk = V[i * m + k];
                    V[i * m + j] = c * vj - sn * vk;
                    V[i * m + k] = sn * vj + c * vk;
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
        if (!(sqrt(norm) > 1e-15 * sigma_max))
            continue;
        for (j = 0; j < m; ++j)
            for (i = 0; i < n; ++i)
                s->lam[j * n + i] += V[j * m + k] * W[k * n + i] / norm;
    }
    free(W);
    free(V);
    return PTMC_OK;
}

/* Configure the model at parameters p in a state (runtime/simulate.py, configure). */
static int ptmc_setup(ptmc_model_system *s, const double *p, int state, int member,
                      char *message, size_t size)
{
    double *G_all;
    int status, i, k, j;
    if (state < 0 || state >= PTMC_NS)
        return ptmc_fail(message, size, PTMC_ERROR_ARGUMENT, "no state %d (the model has %d)",
                         state, PTMC_NS);
    for (k = 0; k < PTMC_NP; ++k)
        s->p[k] = p[k];
    s->state = state;
    ptmc_select_rows(s);
    s->G = ptmc_doubles((size_t)s->m * PTMC_N);
    G_all = ptmc_doubles((size_t)PTMC_NR * PTMC_N);
    if (s->G == NULL || G_all == NULL) {
        free(G_all);
        return ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
    }
    model_constraint_matrix(s->p, G_all);
    for (k = 0; k < s->m; ++k)
        for (i = 0; i < PTMC_N; ++i)
            s->G[k * PTMC_N + i] = G_all[s->active[k] * PTMC_N + i];
    free(G_all);
    if ((status = ptmc_eliminate(s, member, message, size)) != PTMC_OK)
        return status;
    if ((status = ptmc_mass(s, message, size)) != PTMC_OK)
        return status;
    if ((status = ptmc_reduced_mass(s, member, message, size)) != PTMC_OK)
        return status;
    s->MU = ptmc_doubles((size_t)PTMC_N * s->m);
    if (s->MU == NULL)
        return ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
    for (i = 0; i < PTMC_N; ++i)   /* M U, by the rows of M */
        for (j = 0; j < s->m; ++j) {
            double acc = 0.0;
            for (k = s->m_start[i]; k < s->m_start[i + 1]; ++k)
                acc += s->m_val[k] * s->U[s->m_col[k] * s->m + j];
            s->MU[i * s->m + j] = acc;
        }
    return ptmc_pseudo_inverse(s, message, size);
}

static ptmc_model_system *ptmc_system_create(const double *p, int state, int member,
                                              int *status, char *message, size_t size)
{
    ptmc_model_system *s = calloc(1, sizeof *s);
    int code;
    if (s == NULL)
        code = ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
    else
        code = ptmc_setup(s, p, state, member, message, size);
    if (code != PTMC_OK) {
        ptmc_model_system_free(s);
        s = NULL;
    }
    if (status != NULL)
        *status = code;
    return s;
}

ptmc_model_system *ptmc_model_system_new(const double *p, int state, int *status,
                                         char *message, size_t size)
{
    return ptmc_system_create(p, state, 0, status, message, size);
}

/* ---- equations of motion ------------------------------------------------------------ */

/* q'' and f at (t, q, w) into s->qdd and s->f; returns whether s->motion was evaluated
 * (only when some row is active). */
static int ptmc_accelerations(ptmc_model_system *s, double t, const double *q, const double *w)
{
    int i, j, m = s->m;
    model_forces(t, q, w, s->p, s->mode, s->f);
    if (s->diagonal) {
        for (i = 0; i < PTMC_N; ++i)
            s->qdd[i] = s->f[i] * s->inv_mass[i];
        return 0;
    }
    if (m == 0) {   /* T = I: q'' = M^-1 f */
        memcpy(s->qdd, s->f, sizeof s->f);
        ptmc_cholesky_solve(s, s->qdd);
        return 0;
    }
    model_constraint_motion(t, s->p, s->motion);
    for (i = 0; i < PTMC_N; ++i) {   /* g = f - M U r'' */
        double acc = 0.0;
        for (j = 0; j < m; ++j)
            acc += s->MU[i * m + j] * s->motion[2 * PTMC_NR + s->active[j]];
        s->g[i] = s->f[i] - acc;
    }
    ptmc_t_transpose_times(s, s->g, s->x);
    ptmc_cholesky_solve(s, s->x);
    ptmc_t_times(s, s->x, s->qdd);
    for (i = 0; i < s->n_eliminated; ++i) {   /* + U r'' (U is zero on survivors) */
        int c = s->eliminated[i];
        double acc = 0.0;
        for (j = 0; j < m; ++j)
            acc += s->U[c * m + j] * s->motion[2 * PTMC_NR + s->active[j]];
        s->qdd[c] += acc;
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
        acc += s->lam[k * PTMC_N + i] * s->res[i];
    return acc;
}

void ptmc_model_rhs(ptmc_model_system *s, double t, const double *y, double *dydt)
{
    const double *q = y, *w = y + PTMC_N;
    double powers[2], prescribed_power = 0.0;
    int i, k, moving = ptmc_accelerations(s, t, q, w);
    model_powers(t, q, w, s->p, s->mode, powers);
    if (moving && s->n_prescribed > 0) {   /* the power of the prescribed motions */
        ptmc_residual(s);
        for (k = 0; k < s->m; ++k)
            if (s->prescribed[k])
                prescribed_power += ptmc_constraint_force(s, k)
                                    * s->motion[PTMC_NR + s->active[k]];
        powers[0] = powers[0] + prescribed_power;
    }
    for (i = 0; i < PTMC_N; ++i) {
        dydt[i] = w[i];
        dydt[PTMC_N + i] = s->qdd[i];
    }
    dydt[2 * PTMC_N] = powers[0];
    dydt[2 * PTMC_N + 1] = powers[1];
    for (i = 0; i < PTMC_NH; ++i)   /* dogs and couplings dissipate only at impulses */
        dydt[2 * PTMC_N + 2 + i] = 0.0;
}

/* v <- T (T'MT)^-1 T'M (v - U target) + U target: the momentum-consistent projection. */
static void ptmc_project_values(ptmc_model_system *s, double *v, const double *target)
{
    int i, j, m = s->m;
    for (i = 0; i < PTMC_N; ++i) {
        double acc = 0.0;
        for (j = 0; j < m; ++j)
            acc += s->U[i * m + j] * target[j];
        s->base[i] = v[i] - acc;
    }
    ptmc_m_times(s, s->base, s->g);
    ptmc_t_transpose_times(s, s->g, s->x);
    ptmc_cholesky_solve(s, s->x);
    ptmc_t_times(s, s->x, v);
    for (i = 0; i < PTMC_N; ++i) {
        double acc = 0.0;
        for (j = 0; j < m; ++j)
            acc += s->U[i * m + j] * target[j];
        v[i] += acc;
    }
}

void ptmc_model_project(ptmc_model_system *s, double t, double *y)
{
    double r[PTMC_DIM(PTMC_NR)], rate[PTMC_DIM(PTMC_NR)];
    int k, i;
    if (s->m == 0)
        return;
    model_constraint_motion(t, s->p, s->motion);
    for (k = 0; k < s->m; ++k) {
        /* rows without a known angle keep their current value G q */
        double acc = 0.0;
        for (i = 0; i < PTMC_N; ++i)
            acc += s->G[k * PTMC_N + i] * y[i];
        r[k] = s->has_angle[k] ? s->motion[s->active[k]] : acc;
        rate[k] = s->motion[PTMC_NR + s->active[k]];
    }
    ptmc_project_values(s, y, r);
    ptmc_project_values(s, y + PTMC_N, rate);
}

void ptmc_model_outputs(ptmc_model_system *s, double t, const double *y, double *row)
{
    const double *q = y, *w = y + PTMC_N;
    double potential[1], kinetic = 0.0;
    int i, k;
    row[0] = t;
    for (i = 0; i < 2 * PTMC_N; ++i)
        row[1 + i] = y[i];
    ptmc_accelerations(s, t, q, w);
    for (k = 0; k < PTMC_NR; ++k)
        s->lam_all[k] = 0.0;
    if (s->m > 0) {
        ptmc_residual(s);
        for (k = 0; k < s->m; ++k)
            s->lam_all[s->active[k]] = ptmc_constraint_force(s, k);
    }
    model_outputs(t, q, w, s->lam_all, s->p, s->mode, row + 1 + 2 * PTMC_N);
    for (i = 0; i < PTMC_N; ++i)
        for (k = s->m_start[i]; k < s->m_start[i + 1]; ++k)
            kinetic += w[i] * s->m_val[k] * w[s->m_col[k]];
    model_potential(q, s->p, s->mode, potential);
    row[1 + 2 * PTMC_N + PTMC_NO] = 0.5 * kinetic;
    row[2 + 2 * PTMC_N + PTMC_NO] = potential[0];
    row[3 + 2 * PTMC_N + PTMC_NO] = y[2 * PTMC_N + 1];
    row[4 + 2 * PTMC_N + PTMC_NO] = y[2 * PTMC_N];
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
    int i, j, k;
    for (k = 0; k < s->nr; ++k)
        s->x[k] = values[s->survivors[k]];
    ptmc_t_times(s, s->x, full);
    for (i = 0; i < PTMC_N; ++i) {
        double acc = 0.0;
        for (j = 0; j < s->m; ++j)
            acc += s->U[i * s->m + j] * target[j];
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
    double given[2 * PTMC_N], r[PTMC_DIM(PTMC_NR)], rate[PTMC_DIM(PTMC_NR)];
    int k, i, status;
    model_initial(s->p, given);
    model_constraint_motion(0.0, s->p, s->motion);
    for (k = 0; k < s->m; ++k) {
        double acc = 0.0;
        for (i = 0; i < PTMC_N; ++i)
            acc += s->G[k * PTMC_N + i] * given[i];
        r[k] = s->has_angle[k] ? s->motion[s->active[k]] : (s->prescribed[k] ? acc : 0.0);
        rate[k] = s->motion[PTMC_NR + s->active[k]];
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
