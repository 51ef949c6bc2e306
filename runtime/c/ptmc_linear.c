/* ==== ptmc engine, part 10 (runtime/c/ptmc_linear.c): the exponential method's steps ====
 *
 * The step loop of the method "exponential" for linear time-invariant models
 * (runtime/exponential.py builds the plan and the matrices, and reads the rows back):
 *
 *   [x; s] = F[c] [x; u_k]          (x: exact for the inputs' polynomial on the step;
 *                                     s: the states the sources' power involves, at the
 *                                     nodes, ns per node)
 *   W += power_k . s + Σ_l weights_kl s_l' Π s_l + constant_k
 *                                   (the work of the sources, Gauss rule)
 *
 * for steps k = 0 … steps-1 of length class c = kind[k], from x = x0 and W = 0. F[c] is
 * [[Φ, Γ], [P, Q]] ((nx + np) × (nx + nu)) stored by columns (Fortran order), one per
 * length class, with the state in the order `order` (position i holds component order[i]
 * of y) and column j used over rows lo[c][j] … hi[c][j] - 1; Π (ns × ns, by columns;
 * np = nodes × ns) is NULL when the power has no quadratic part; power NULL: the work of
 * the sources is not wanted (the rows P, Q of F are skipped, W stays 0). Row 0 of rows is
 * the start; after step k, when record[k] >= 0, the state
 * gives row record[k] (at grid[record[k]]; ptmc_outputs, nc values per row, of which
 * it computes the parts row_parts, PTMC_ROW_*), the
 * dissipated energy from the balance. With a monitor (NULL: none) the loop writes the time
 * of each row into it, polls it as ptmc_integrate does and ends early, PTMC_INTERRUPTED,
 * when it is asked to stop. A row with an angle or speed past PTMC_DIVERGENCE_BOUND, or
 * not finite, ends the loop with PTMC_ERROR_DIVERGED (the caller says which and where);
 * *reached: the rows written (in order from row 0). */

/* a·b + c: one fused multiply-add where the target has it (the -march=native default;
 * elsewhere fma() would be a slow library call), else a product and a sum. Either way the
 * step's rounding is that of a matrix product (the numpy loop's may differ in the last bits:
 * its BLAS sums in its own order). */
#ifdef __FMA__
#define PTMC_MULADD(a, b, c) fma((a), (b), (c))
#else
#define PTMC_MULADD(a, b, c) ((a) * (b) + (c))
#endif

/* out += A x for A stored by columns (rows × cols, column j at a + j·rows), column j
 * only over its rows lo[j] … hi[j] - 1, four columns at a time over the union of their
 * rows (entries outside a column's own rows are the small ones left out, or 0: taking
 * them costs nothing in accuracy): the inner loop runs over contiguous memory, which the
 * compiler vectorises without reordering any sum (a dot product per row would need
 * -ffast-math for that), loads and stores out once per four columns, and a banded A costs
 * its band. */
static void ptmc_matvec_band(const double *restrict a, const double *restrict x, int rows,
                             int used, int cols, const int *lo, const int *hi,
                             double *restrict out)
{
    int i, j;   /* (only rows below `used` are computed) */
    for (j = 0; j + 3 < cols; j += 4) {
        const double *c0 = a + (size_t)j * (size_t)rows, *c1 = c0 + rows, *c2 = c1 + rows,
                     *c3 = c2 + rows;
        const double x0 = x[j], x1 = x[j + 1], x2 = x[j + 2], x3 = x[j + 3];
        int first = rows, last = 0, k;
        for (k = j; k < j + 4; ++k) {
            if (lo[k] < hi[k] && lo[k] < first)
                first = lo[k];
            if (hi[k] > last)
                last = hi[k];
        }
        if (last > used)
            last = used;
        for (i = first; i < last; ++i)
            out[i] = PTMC_MULADD(c3[i], x3, PTMC_MULADD(c2[i], x2, PTMC_MULADD(
                c1[i], x1, PTMC_MULADD(c0[i], x0, out[i]))));
    }
    for (; j < cols; ++j) {
        const double *column = a + (size_t)j * (size_t)rows;
        const double xj = x[j];
        const int last = hi[j] < used ? hi[j] : used;
        for (i = lo[j]; i < last; ++i)
            out[i] = PTMC_MULADD(column[i], xj, out[i]);
    }
}

/* Σ_l w_l s_lᵀ Π s_l over the nodes (s: nodes × ns; Π by columns): the power's quadratic
 * part by the Gauss rule. */
static double ptmc_linear_quadratic(const double *quadratic, const double *s, int nodes, int ns,
                                    const double *w)
{
    double total = 0.0;
    int l, i, j;
    for (l = 0; l < nodes; ++l) {
        const double *v = s + (size_t)l * (size_t)ns;
        double form = 0.0;
        for (j = 0; j < ns; ++j)
            for (i = 0; i < ns; ++i)
                form += v[i] * quadratic[(size_t)j * (size_t)ns + (size_t)i] * v[j];
        total += w[l] * form;
    }
    return total;
}

/* The energy columns of a row (as ptmc_outputs writes them): kinetic, potential,
 * dissipated, input. The dissipated energy follows from the balance with the input (when
 * the row holds the kinetic and the potential energy: the caller asks for both when it
 * wants the dissipated one). */
static void ptmc_linear_balance(const ptmc_system *s, double *row, double start_energy)
{
    double *energy = row + 1 + 2 * s->n + s->d->nz + s->d->no;
    const int both = PTMC_ROW_KINETIC | PTMC_ROW_POTENTIAL;
    if ((s->row_parts & both) == both)
        energy[2] = energy[3] + start_energy - energy[0] - energy[1];
}

int ptmc_linear_run(ptmc_system *s, int nu, int np, int ns, long steps, const int *kind,
                    const int *record, const double *fused, const int *lo, const int *hi,
                    const int *order, const double *quadratic,
                    const double *forcing, const double *power, const double *weights,
                    const double *constant, const double *grid, const double *x0,
                    int row_parts, ptmc_monitor *monitor, long *reached, double *rows)
{
    const int nx = 2 * s->n + s->d->nz, e = nx, nc = s->nc;
    const int used = nx + (power != NULL ? np : 0);   /* rows of F a step computes */
    const size_t size = ((size_t)nx + (size_t)np) * ((size_t)nx + (size_t)nu);
    double *y = ptmc_doubles((size_t)s->ny), *xu = ptmc_doubles((size_t)nx + (size_t)nu);
    double *next = ptmc_doubles((size_t)nx + (size_t)np), start_energy, *energy;
    ptmc_poll_state poll;
    long k;
    int i, diverged = 0;
    s->row_parts = row_parts;
    poll.count = 0;
    poll.stride = 1;
    poll.last_poll = poll.last_check = clock();
    *reached = 1;
    if (y == NULL || xu == NULL || next == NULL) {
        free(y);
        free(xu);
        free(next);
        return PTMC_ERROR_MEMORY;
    }
    for (i = 0; i < s->ny; ++i)
        y[i] = i < nx ? x0[i] : 0.0;
    for (i = 0; i < nx; ++i)
        xu[i] = x0[order[i]];
    ptmc_outputs(s, grid[0], y, rows);
    energy = rows + 1 + e + s->d->no;
    start_energy = (row_parts & PTMC_ROW_KINETIC ? energy[0] : 0.0)
                   + (row_parts & PTMC_ROW_POTENTIAL ? energy[1] : 0.0);
    ptmc_linear_balance(s, rows, start_energy);
    for (k = 0; k < steps; ++k) {
        const double *s_nodes = next + nx;
        const size_t band = (size_t)kind[k] * ((size_t)nx + (size_t)nu);
        if (monitor != NULL) {
            if (monitor->poll != NULL)
                ptmc_poll(monitor, &poll);
            if (monitor->stop)
                break;
        }
        memcpy(xu + nx, forcing + (size_t)k * (size_t)nu, sizeof(double) * (size_t)nu);
        for (i = 0; i < used; ++i)
            next[i] = 0.0;
        ptmc_matvec_band(fused + (size_t)kind[k] * size, xu, nx + np, used, nx + nu, lo + band,
                         hi + band, next);
        if (power != NULL && np > 0) {
            const double *coefficients = power + (size_t)k * (size_t)np;
            for (i = 0; i < np; ++i)
                y[e] += coefficients[i] * s_nodes[i];
            if (quadratic != NULL)
                y[e] += ptmc_linear_quadratic(quadratic, s_nodes, np / ns, ns,
                                              weights + (size_t)k * (size_t)(np / ns));
        }
        if (power != NULL)
            y[e] += constant[k];
        memcpy(xu, next, sizeof(double) * (size_t)nx);
        if (record[k] >= 0) {
            double *row = rows + (size_t)record[k] * (size_t)nc;
            for (i = 0; i < nx; ++i) {
                y[order[i]] = xu[i];
                if (order[i] < 2 * s->n && !(fabs(xu[i]) <= PTMC_DIVERGENCE_BOUND))
                    diverged = 1;   /* (also for a NaN) */
            }
            ptmc_outputs(s, grid[record[k]], y, row);
            ptmc_linear_balance(s, row, start_energy);
            *reached = record[k] + 1;
            if (monitor != NULL)
                monitor->time = grid[record[k]];
            if (diverged)
                break;
        }
    }
    free(y);
    free(xu);
    free(next);
    return diverged ? PTMC_ERROR_DIVERGED : k < steps ? PTMC_INTERRUPTED : PTMC_OK;
}
