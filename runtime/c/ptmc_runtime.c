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
#define PTMC_PIVOT_TOLERANCE 1e-12  /* relative to the sum of |terms| of a coefficient */
#define PTMC_DEFAULT_MAX_STEPS 10000000L
#define PTMC_CACHE_SIZE 16          /* reduced configurations kept per system */
/* |angle| [rad] or |speed| [rad/s] beyond which a solution has diverged (no powertrain gets
 * there; runtime/integrate.py, DIVERGENCE_BOUND) */
#define PTMC_DIVERGENCE_BOUND 1e20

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

/* The name of state component i in messages: NODE.phi, NODE.w, energy.input,
 * energy.dissipated, energy.dissipated.ELEMENT (runtime/system.py, state_labels). */
static void ptmc_component_label(int i, char *label, size_t size)
{
    if (i < PTMC_N)
        snprintf(label, size, "%s.phi", model_coordinates[i]);
    else if (i < 2 * PTMC_N)
        snprintf(label, size, "%s.w", model_coordinates[i - PTMC_N]);
    else if (i == 2 * PTMC_N)
        snprintf(label, size, "energy.input");
    else if (i == 2 * PTMC_N + 1)
        snprintf(label, size, "energy.dissipated");
    else
        snprintf(label, size, "energy.dissipated.%s", model_hybrid_names[i - 2 * PTMC_N - 2]);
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
    unsigned char key[PTMC_DIM(PTMC_NR)];  /* per constraint row: whether it is active */
    unsigned long used;                /* the system's clock at its last use */
    int m;                             /* active rows */
    int active[PTMC_DIM(PTMC_NR)];     /* their row indices */
    int has_angle[PTMC_DIM(PTMC_NR)];  /* per active row: r is a known angle */
    int prescribed[PTMC_DIM(PTMC_NR)]; /* per active row: a prescribed motion */
    int n_prescribed;
    int nr;                            /* reduced coordinates */
    int survivors[PTMC_DIM(PTMC_N)]; /* their coordinate indices, in order */
    int n_eliminated;
    int eliminated[PTMC_DIM(PTMC_N)]; /* eliminated coordinates */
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

/* Where and when a run failed (the result's fail_* fields; -1 or NAN where unknown). */
typedef struct {
    double time;       /* [s] */
    int component;     /* state component (ptmc_component_label) */
    int element;       /* hybrid element */
    int schedule;      /* scheduled action */
} ptmc_failure;

struct ptmc_model_system {
    double p[PTMC_DIM(PTMC_NP)];
    ptmc_failure failure;              /* set where a run fails */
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
    double inv_mass[PTMC_DIM(PTMC_N)]; /* 1 / diag(M) when M is diagonal */
    /* workspace of one evaluation */
    double f[PTMC_DIM(PTMC_N)], g[PTMC_DIM(PTMC_N)], qdd[PTMC_DIM(PTMC_N)];
    double res[PTMC_DIM(PTMC_N)], base[PTMC_DIM(PTMC_N)], x[PTMC_DIM(PTMC_N)];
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
