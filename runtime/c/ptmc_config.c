/* ==== ptmc runtime, part 2 (runtime/c/ptmc_config.c): configurations ====
 *
 * The active rows of a set of modes, their elimination q = T q_r + U r (the priority of
 * runtime/constraints.py), the reduced mass T'MT and its factor, the least-squares
 * inverse for the constraint forces, and the cache of configurations (part 1).
 */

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
static int ptmc_tie_up(const ptmc_config *c, const int *fixing, int n_fixing, char *message,
                       size_t size)
{
    int parent[PTMC_DIM(PTMC_N)], first[PTMC_DIM(PTMC_NR)], count[PTMC_DIM(PTMC_NR)];
    int grounded[PTMC_DIM(PTMC_N)], r, j, k, i, group = -1;
    for (j = 0; j < PTMC_N; ++j) {
        parent[j] = j;
        grounded[j] = 0;
    }
    for (r = 0; r < PTMC_DIM(PTMC_NR); ++r)
        first[r] = count[r] = 0;
    for (r = 0; r < c->m; ++r) {
        first[r] = -1;
        for (j = 0; j < PTMC_N; ++j)
            if (c->G[r * PTMC_N + j] != 0.0) {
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
        return PTMC_OK;
    ptmc_fail(message, size, PTMC_ERROR_TIE_UP, "a tie-up: the rigid constraints of ");
    for (r = 0, i = 0; r < c->m && message != NULL; ++r) {
        const char *name = model_row_elements[c->active[r]];
        int seen = 0, q;
        if (first[r] < 0 || ptmc_root(parent, first[r]) != group)
            continue;
        for (q = 0; q < r && !seen; ++q)   /* each element once, in row order */
            seen = first[q] >= 0 && ptmc_root(parent, first[q]) == group
                   && strcmp(model_row_elements[c->active[q]], name) == 0;
        if (seen)
            continue;
        if (i++ > 0)
            ptmc_append(message, size, ", ");
        ptmc_append(message, size, name);
    }
    ptmc_append(message, size, " conflict and hold ");
    for (j = 0, i = 0; j < PTMC_N && message != NULL; ++j)
        if (ptmc_root(parent, j) == group && (parent[j] != j || j == group)) {
            if (i++ > 0)
                ptmc_append(message, size, ", ");
            ptmc_append(message, size, model_coordinates[j]);
        }
    ptmc_append(message, size, " still");
    return PTMC_ERROR_TIE_UP;
}

/*
 * Gauss-Jordan elimination of the active rows in row order (runtime/constraints.py): each
 * row eliminates, among the coordinates it still involves, the one that comes first in the
 * model's elimination priority; a row that reduces to zero is redundant. Builds T and U.
 */
static int ptmc_eliminate(const ptmc_model_system *s, ptmc_config *c, char *message,
                          size_t size)
{
    int m = c->m, n = PTMC_N, i, j, k, r, nnz, live;
    int rank[PTMC_DIM(PTMC_N)], pivot_row[PTMC_DIM(PTMC_N)], row_pivot[PTMC_DIM(PTMC_NR)];
    int n_pivots = 0, pivots[PTMC_DIM(PTMC_NR)] = {0};
    int n_fixing = 0, fixing[PTMC_DIM(PTMC_NR)];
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
        double magnitude[PTMC_DIM(PTMC_N)], head, factor;   /* sum of |terms| of each coefficient */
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
        if (fabs(head) <= PTMC_PIVOT_TOLERANCE * magnitude[col]) {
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
    status = ptmc_tie_up(c, fixing, n_fixing, message, size);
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
        double diagonal[PTMC_DIM(PTMC_N)];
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

/* A Cholesky pivot of T'MT at or below this times its own diagonal entry (a pivot of the
 * diagonally scaled D^-1/2 T'MT D^-1/2 at or below it) means a singular or indefinite mass
 * matrix; scale-invariant, so inertias of very different sizes are no error
 * (runtime/system.py, MASS_PIVOT_TOLERANCE and mass_pivots: the same rule). */
#define PTMC_MASS_PIVOT_TOLERANCE 1e-12

/* T'MT and its Cholesky factor over its profile (rows start at their first nonzero). */
static int ptmc_reduced_mass(const ptmc_model_system *s, ptmc_config *c, char *message,
                             size_t size)
{
    int nr = c->nr, i, j, a, b, k, ka, kb;
    double *R;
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
                /* R[a][a] is still T'MT's diagonal entry here (NaN fails the test) */
                if (!(acc > PTMC_MASS_PIVOT_TOLERANCE * R[a * nr + a]))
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
    ptmc_active_rows(mode, key);   /* (nothing changes when the configuration fails) */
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
    for (k = 0; k < PTMC_NH; ++k)
        s->mode[k] = mode[k];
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
    s->failure.time = NAN;
    s->failure.component = s->failure.element = s->failure.schedule = -1;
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
