/* ==== ptmc runtime, part 1 (runtime/c/ptmc_runtime.c): the configured system ====
 *
 * The C twin of runtime/constraints.py and runtime/system.py for one parameter set:
 * every step mirrors the Python code, so that both backends agree to rounding. In a
 * configuration (a set of active constraint rows) G q = r(t),
 *
 *     q = T q_r + U r,   (T'MT) q_r'' = T'(f - M U r''),   q'' = T q_r'' + U r'',
 *
 * with T stored sparsely (rows of survivors are unit rows) and T'MT factorised once by a
 * profile (envelope) Cholesky, so one right-hand side costs O(nnz(M) + nnz(T) + profile).
 * The constraint forces solve G' lambda = M q'' - f in the least-squares sense
 * (lambda = pinv(G') (M q'' - f), pinv from a one-sided Jacobi SVD).
 *
 * The active rows follow from the modes of the hybrid elements (rigid and prescribed rows
 * always, lockable rows while their element is stuck or engaged). The system keeps a
 * small cache of reduced configurations, built the first time a set of active rows is met
 * and evicted least recently used, so that switching back and forth allocates nothing.
 *
 * The generated code before this defines PTMC_N, PTMC_NP, PTMC_NR, PTMC_NH, PTMC_NO,
 * PTMC_NB, PTMC_NS, PTMC_NSCH, PTMC_GENERATOR, the static metadata model_* and the
 * functions model_*().
 */

#define PTMC_NY (2 * PTMC_N + 2 + PTMC_NH)       /* state: q, w, W_in, E_diss, E per hybrid */
#define PTMC_NC (1 + 2 * PTMC_N + PTMC_NO + 4 + PTMC_NH)   /* columns of a result row */
#define PTMC_DIM(x) ((x) > 0 ? (x) : 1)         /* array length for a count that may be 0 */
#define PTMC_ROW_RIGID 0
#define PTMC_ROW_LOCKABLE 1
#define PTMC_ROW_PRESCRIBED 2
#define PTMC_PIVOT_TOLERANCE 1e-12  /* relative to the row's largest coefficient */
#define PTMC_DEFAULT_MAX_STEPS 10000000L
#define PTMC_CACHE_SIZE 16          /* reduced configurations kept per system */

/* Mode codes (runtime/modes.py) and the mode logics of hybrid elements. */
#define PTMC_FREE 0       /* friction: capacity <= 0; one-way: overrunning; dog: off; lash: gap */
#define PTMC_FORWARD 1    /* friction sliding with w_rel > 0; lash: contact on the + side */
#define PTMC_BACKWARD 2   /* friction sliding with w_rel < 0; lash: contact on the - side */
#define PTMC_STUCK 3      /* friction or one-way locked; dog engaged */
#define PTMC_ARMED 4      /* dog commanded to engage, waiting for w_rel = 0 */
#define PTMC_LOGIC_FRICTION 0
#define PTMC_LOGIC_ONE_WAY 1
#define PTMC_LOGIC_DOG 2
#define PTMC_LOGIC_LASH 3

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

/* The numeric reduction of one set of active rows (runtime/system.py, Configuration). */
typedef struct {
    unsigned char key[PTMC_DIM(PTMC_NR)];  /* per constraint row: whether it is active */
    unsigned long used;                /* the system's clock at its last use */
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
    int diagonal;                      /* no active row and M diagonal: q'' = f / diag(M) */
    double *L;                         /* nr x nr: Cholesky factor of T'MT (lower) */
    int *first;                        /* nr: first column of each row's profile */
    double *MU;                        /* n x m: M U */
    double *lam;                       /* m x n: pinv(G') */
} ptmc_config;

struct ptmc_model_system {
    double p[PTMC_DIM(PTMC_NP)];
    int state;                         /* the gear state it started in (messages) */
    int member;                        /* the parameter set that messages name */
    double mode[PTMC_DIM(PTMC_NH)];    /* modes of the hybrid elements (codes) */
    ptmc_config *c;                    /* the configuration of the current modes */
    ptmc_config *cache[PTMC_CACHE_SIZE];
    int n_cached;
    unsigned long clock;               /* counts configuration switches (LRU) */
    double *G_all;                     /* NR x n: every constraint row */
    int m_start[PTMC_N + 1];           /* M by rows, sparse */
    int *m_col;
    double *m_val;
    double inv_mass[PTMC_N];           /* 1 / diag(M) when M is diagonal */
    /* workspace of one evaluation */
    double f[PTMC_N], g[PTMC_N], qdd[PTMC_N], res[PTMC_N], base[PTMC_N], x[PTMC_N];
    double lam_all[PTMC_DIM(PTMC_NR)];
    double motion[3 * PTMC_DIM(PTMC_NR)];
    double hybrid[6 * PTMC_DIM(PTMC_NH)];
};

static void ptmc_config_free(ptmc_config *c)
{
    if (c == NULL)
        return;
    free(c->t_col);
    free(c->t_val);
    free(c->U);
    free(c->G);
    free(c->L);
    free(c->first);
    free(c->MU);
    free(c->lam);
    free(c);
}

void ptmc_model_system_free(ptmc_model_system *s)
{
    int k;
    if (s == NULL)
        return;
    for (k = 0; k < s->n_cached; ++k)
        ptmc_config_free(s->cache[k]);
    free(s->G_all);
    free(s->m_col);
    free(s->m_val);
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
static void ptmc_t_times(const ptmc_config *c, const double *x, double *y)
{
    int i, k;
    for (i = 0; i < PTMC_N; ++i) {
        double acc = 0.0;
        for (k = c->t_start[i]; k < c->t_start[i + 1]; ++k)
            acc += c->t_val[k] * x[c->t_col[k]];
        y[i] = acc;
    }
}

/* y = T' x (x: n values, y: nr values). */
static void ptmc_t_transpose_times(const ptmc_config *c, const double *x, double *y)
{
    int i, k;
    for (k = 0; k < c->nr; ++k)
        y[k] = 0.0;
    for (i = 0; i < PTMC_N; ++i)
        for (k = c->t_start[i]; k < c->t_start[i + 1]; ++k)
            y[c->t_col[k]] += c->t_val[k] * x[i];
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
static double ptmc_kinetic(const ptmc_model_system *s, const double *w)
{
    double kinetic = 0.0;
    int i, k;
    for (i = 0; i < PTMC_N; ++i)
        for (k = s->m_start[i]; k < s->m_start[i + 1]; ++k)
            kinetic += w[i] * s->m_val[k] * w[s->m_col[k]];
    return 0.5 * kinetic;
}

/* ---- configuration ------------------------------------------------------------------ */

/* The active rows of the modes (runtime/system.py, active_rows): rigid and prescribed
 * rows, and the lockable rows of stuck or engaged elements (never of a lash). */
static void ptmc_active_rows(const double *mode, unsigned char *key)
{
    int r, k;
    for (r = 0; r < PTMC_NR; ++r)
        key[r] = model_row_kinds[r] != PTMC_ROW_LOCKABLE;
    for (k = 0; k < PTMC_NH; ++k)
        if (model_hybrid_logic[k] != PTMC_LOGIC_LASH && (int)mode[k] == PTMC_STUCK
            && model_hybrid_rows[k] >= 0)
            key[model_hybrid_rows[k]] = 1;
}

/* The rows of a key, with their properties, and G restricted to them. */
static int ptmc_select_rows(const ptmc_model_system *s, ptmc_config *c, char *message,
                            size_t size)
{
    int r, i;
    c->m = 0;
    c->n_prescribed = 0;
    for (r = 0; r < PTMC_NR; ++r)
        if (c->key[r]) {
            c->active[c->m] = r;
            c->has_angle[c->m] = model_row_has_angle[r];
            c->prescribed[c->m] = model_row_kinds[r] == PTMC_ROW_PRESCRIBED;
            c->n_prescribed += c->prescribed[c->m];
            c->m += 1;
        }
    c->G = ptmc_doubles((size_t)c->m * PTMC_N);
    if (c->G == NULL)
        return ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
    for (r = 0; r < c->m; ++r)
        for (i = 0; i < PTMC_N; ++i)
            c->G[r * PTMC_N + i] = s->G_all[c->active[r] * PTMC_N + i];
    return PTMC_OK;
}

/*
 * Gauss-Jordan elimination of the active rows in row order (runtime/constraints.py): each
 * row eliminates, among the coordinates it still involves, the one that comes first in the
 * model's elimination priority; a row that reduces to zero is redundant. Builds T and U.
 */
static int ptmc_eliminate(const ptmc_model_system *s, ptmc_config *c, char *message,
                          size_t size)
{
    int m = c->m, n = PTMC_N, i, j, k, r, nnz;
    int rank[PTMC_N], pivot_row[PTMC_N], row_pivot[PTMC_DIM(PTMC_NR)];
    int n_pivots = 0, pivots[PTMC_DIM(PTMC_NR)] = {0};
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
    memcpy(A, c->G, sizeof(double) * (size_t)m * n);
    for (i = 0; i < m; ++i)
        B[i * m + i] = 1.0;
    for (i = 0; i < m; ++i) {
        double scale = 0.0, head, factor;
        int col = -1;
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
            if (fabs(c->G[i * n + j]) > scale)
                scale = fabs(c->G[i * n + j]);
        if (scale == 0.0)
            scale = 1.0;
        for (j = 0; j < n; ++j)
            if (fabs(A[i * n + j]) > PTMC_PIVOT_TOLERANCE * scale
                && (col < 0 || rank[j] < rank[col]))
                col = j;
        if (col < 0)
            continue;   /* redundant row */
        head = A[i * n + col];
        if (fabs(head) <= PTMC_PIVOT_TOLERANCE * scale) {
            status = ptmc_fail(message, size, PTMC_ERROR_DEGENERATE, "for parameter set %d the "
                               "constraints are degenerate (a pivot vanishes)", s->member);
            goto done;
        }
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
    if (PTMC_MASS_DIAGONAL) {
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
static int ptmc_singular(const ptmc_model_system *s, const ptmc_config *c, char *message,
                         size_t size)
{
    int k;
    ptmc_fail(message, size, PTMC_ERROR_SINGULAR_MASS, "in state '%s' the mass matrix of "
              "parameter set %d is singular (coordinates ", model_states[s->state], s->member);
    for (k = 0; k < c->nr && message != NULL && size > 0; ++k) {
        if (k > 0)
            ptmc_append(message, size, ", ");
        ptmc_append(message, size, model_coordinates[c->survivors[k]]);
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
static int ptmc_reduced_mass(const ptmc_model_system *s, ptmc_config *c, char *message,
                             size_t size)
{
    int nr = c->nr, i, j, a, b, k, ka, kb;
    double *R, biggest = 0.0;
    c->L = ptmc_doubles((size_t)nr * nr);
    c->first = ptmc_ints((size_t)nr);
    if (c->L == NULL || c->first == NULL)
        return ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
    R = c->L;
    for (i = 0; i < PTMC_N; ++i)   /* R = sum over M_ij of T[i,:]' T[j,:] M_ij */
        for (k = s->m_start[i]; k < s->m_start[i + 1]; ++k) {
            j = s->m_col[k];
            for (ka = c->t_start[i]; ka < c->t_start[i + 1]; ++ka)
                for (kb = c->t_start[j]; kb < c->t_start[j + 1]; ++kb)
                    R[c->t_col[ka] * nr + c->t_col[kb]] += c->t_val[ka] * s->m_val[k]
                                                           * c->t_val[kb];
        }
    for (a = 0; a < nr; ++a) {
        if (!(R[a * nr + a] <= biggest))
            biggest = R[a * nr + a];   /* (NaN propagates into the test below) */
        for (c->first[a] = 0; c->first[a] < a && R[a * nr + c->first[a]] == 0.0;)
            c->first[a] += 1;
    }
    for (a = 0; a < nr; ++a) {
        for (b = c->first[a]; b <= a; ++b) {
            double acc = R[a * nr + b];
            int from = c->first[a] > c->first[b] ? c->first[a] : c->first[b];
            for (k = from; k < b; ++k)
                acc -= R[a * nr + k] * R[b * nr + k];
            if (b < a) {
                R[a * nr + b] = acc / R[b * nr + b];
            } else {
                if (!(acc > 1e-12 * (biggest > 1e-300 ? biggest : 1e-300)))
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
 * above 1e-15 of the largest (numpy.linalg.pinv's cutoff).
 */
static int ptmc_pseudo_inverse(ptmc_config *c, char *message, size_t size)
{
    int m = c->m, n = PTMC_N, i, j, k, sweep, rotated;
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
                if (!(fabs(gamma) > 1e-15 * sqrt(alpha * beta)))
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
        if (!(sqrt(norm) > 1e-15 * sigma_max))
            continue;
        for (j = 0; j < m; ++j)
            for (i = 0; i < n; ++i)
                c->lam[j * n + i] += V[j * m + k] * W[k * n + i] / norm;
    }
    free(W);
    free(V);
    return PTMC_OK;
}

/* Reduce the rows of c->key (runtime/system.py, configure). */
static int ptmc_configure(const ptmc_model_system *s, ptmc_config *c, char *message,
                          size_t size)
{
    int status, i, j, k;
    if ((status = ptmc_select_rows(s, c, message, size)) != PTMC_OK)
        return status;
    if ((status = ptmc_eliminate(s, c, message, size)) != PTMC_OK)
        return status;
    /* no active row and a diagonal M (by structure, as in Python): q'' = f * (1 / diag M) */
    c->diagonal = c->m == 0 && PTMC_MASS_DIAGONAL;
    if ((status = ptmc_reduced_mass(s, c, message, size)) != PTMC_OK)
        return status;
    c->MU = ptmc_doubles((size_t)PTMC_N * c->m);
    if (c->MU == NULL)
        return ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
    for (i = 0; i < PTMC_N; ++i)   /* M U, by the rows of M */
        for (j = 0; j < c->m; ++j) {
            double acc = 0.0;
            for (k = s->m_start[i]; k < s->m_start[i + 1]; ++k)
                acc += s->m_val[k] * c->U[s->m_col[k] * c->m + j];
            c->MU[i * c->m + j] = acc;
        }
    return ptmc_pseudo_inverse(c, message, size);
}

/* The cached configuration of key, or NULL. */
static ptmc_config *ptmc_cached(ptmc_model_system *s, const unsigned char *key)
{
    int k;
    for (k = 0; k < s->n_cached; ++k)
        if (memcmp(s->cache[k]->key, key, sizeof s->cache[k]->key) == 0)
            return s->cache[k];
    return NULL;
}

/* A new configuration for key, in a free cache slot or in place of the least recently
 * used one. */
static int ptmc_new_config(ptmc_model_system *s, const unsigned char *key, char *message,
                           size_t size)
{
    int k, slot = s->n_cached, status;
    ptmc_config *c = calloc(1, sizeof *c);
    if (c == NULL)
        return ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
    memcpy(c->key, key, sizeof c->key);
    if ((status = ptmc_configure(s, c, message, size)) != PTMC_OK) {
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

/* Switch to the modes and the configuration they imply (runtime/system.py, set_modes). */
static int ptmc_set_modes(ptmc_model_system *s, const double *mode, char *message,
                          size_t size)
{
    unsigned char key[PTMC_DIM(PTMC_NR)];
    int k, status;
    for (k = 0; k < PTMC_NH; ++k)
        s->mode[k] = mode[k];
    ptmc_active_rows(s->mode, key);
    if (PTMC_NR == 0)
        key[0] = 0;
    s->clock += 1;
    if (s->c == NULL || memcmp(s->c->key, key, sizeof key) != 0) {
        ptmc_config *c = ptmc_cached(s, key);
        if (c != NULL)
            s->c = c;
        else if ((status = ptmc_new_config(s, key, message, size)) != PTMC_OK)
            return status;
    }
    s->c->used = s->clock;
    return PTMC_OK;
}

/* The initial modes of a gear state (runtime/system.py, state_modes): dogs and couplings
 * engaged as it locks them, every other hybrid element free. */
static void ptmc_state_modes(int state, double *mode)
{
    int k, j;
    for (k = 0; k < PTMC_NH; ++k) {
        mode[k] = PTMC_FREE;
        if (model_hybrid_logic[k] != PTMC_LOGIC_DOG)
            continue;
        for (j = model_state_start[state]; j < model_state_start[state + 1]; ++j)
            if (model_state_locks[j] == model_hybrid_rows[k])
                mode[k] = PTMC_STUCK;
    }
}

/* Set up the model at parameters p in a state: M, G and the state's configuration. */
static int ptmc_setup(ptmc_model_system *s, const double *p, int state, int member,
                      char *message, size_t size)
{
    double mode[PTMC_DIM(PTMC_NH)];
    int status, k;
    if (state < 0 || state >= PTMC_NS)
        return ptmc_fail(message, size, PTMC_ERROR_ARGUMENT, "no state %d (the model has %d)",
                         state, PTMC_NS);
    for (k = 0; k < PTMC_NP; ++k)
        s->p[k] = p[k];
    s->state = state;
    s->member = member;
    s->G_all = ptmc_doubles((size_t)PTMC_NR * PTMC_N);
    if (s->G_all == NULL)
        return ptmc_fail(message, size, PTMC_ERROR_MEMORY, "out of memory");
    model_constraint_matrix(s->p, s->G_all);
    if ((status = ptmc_mass(s, message, size)) != PTMC_OK)
        return status;
    ptmc_state_modes(state, mode);
    return ptmc_set_modes(s, mode, message, size);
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

int ptmc_model_set_modes(ptmc_model_system *system, const double *modes, char *message,
                         size_t size)
{
    int k;
    for (k = 0; k < PTMC_NH; ++k)
        if (!(modes[k] >= PTMC_FREE && modes[k] <= PTMC_ARMED && modes[k] == (int)modes[k]))
            return ptmc_fail(message, size, PTMC_ERROR_ARGUMENT, "mode %g of hybrid element "
                             "%d is not a mode code (0 to 4)", modes[k], k);
    return ptmc_set_modes(system, modes, message, size);
}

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
    double powers[2], prescribed_power = 0.0;
    int i, k, moving = ptmc_accelerations(s, t, q, w);
    model_powers(t, q, w, s->p, s->mode, powers);
    if (moving && c->n_prescribed > 0) {   /* the power of the prescribed motions */
        ptmc_residual(s);
        for (k = 0; k < c->m; ++k)
            if (c->prescribed[k])
                prescribed_power += ptmc_constraint_force(s, k)
                                    * s->motion[PTMC_NR + c->active[k]];
        powers[0] = powers[0] + prescribed_power;
    }
    for (i = 0; i < PTMC_N; ++i) {
        dydt[i] = w[i];
        dydt[PTMC_N + i] = s->qdd[i];
    }
    dydt[2 * PTMC_N] = powers[0];
    dydt[2 * PTMC_N + 1] = powers[1];
    if (PTMC_NH > 0)   /* the power each hybrid element dissipates */
        model_hybrid_power(t, q, w, s->p, s->mode, dydt + 2 * PTMC_N + 2);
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
    double given[2 * PTMC_N], r[PTMC_DIM(PTMC_NR)], rate[PTMC_DIM(PTMC_NR)];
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
