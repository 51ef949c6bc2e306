/* ==== ptmc engine, part 1 (runtime/c/ptmc_tables.c): table look-ups ==== */

/* An edge of a periodic pulse, t0 + k*period + width [s], in this order of operations:
 * the stop times (breakpoints) and ptmc_pulse compare the very same doubles. */
double ptmc_pulse_edge(double t0, double period, double width, double k)
{
    double start = t0 + k * period;
    return start + width;
}

/* pulse(t0, width, period) at t: 1 from each rising edge ptmc_pulse_edge(.., 0, k) until
 * its falling edge ptmc_pulse_edge(.., width, k), k = 0, 1, ...; 0 before t0. */
double ptmc_pulse(double t, double t0, double width, double period)
{
    double k;
    if (!(t >= t0))
        return 0.0;
    k = floor((t - t0) / period);
    if (t < ptmc_pulse_edge(t0, period, 0.0, k))
        k -= 1.0;
    else if (t >= ptmc_pulse_edge(t0, period, 0.0, k + 1.0))
        k += 1.0;
    return t < ptmc_pulse_edge(t0, period, width, k) ? 1.0 : 0.0;
}

/* The segment of increasing xs[0..n) that contains x: the largest j <= n - 2 with
 * xs[j] <= x, or 0 when x < xs[1] (also for NaN). Needs n >= 2. */
static int ptmc_segment(const double *xs, int n, double x)
{
    int lo = 0, hi = n - 1; /* invariant: xs[lo] <= x < xs[hi], as far as known */
    while (hi - lo > 1) {
        int mid = lo + (hi - lo) / 2;
        if (xs[mid] <= x)
            lo = mid;
        else
            hi = mid;
    }
    return lo;
}

/* y(x) of the table (xs, ys): linear, constant beyond the ends (as numpy.interp). */
double ptmc_interp1(const double *xs, const double *ys, int n, double x)
{
    int j;
    double slope, y;
    if (n == 1 || x < xs[0])
        return ys[0];
    if (x >= xs[n - 1])
        return ys[n - 1];
    if (x != x)
        return x;
    j = ptmc_segment(xs, n, x);
    if (xs[j] == x)
        return ys[j];
    slope = (ys[j + 1] - ys[j]) / (xs[j + 1] - xs[j]);
    y = slope * (x - xs[j]) + ys[j];
    if (y != y) { /* an infinite slope: try from the other end, as numpy does */
        y = slope * (x - xs[j + 1]) + ys[j + 1];
        if (y != y && ys[j] == ys[j + 1])
            y = ys[j];
    }
    return y;
}

/* dy/dx of the table: the slope of the segment containing x, 0 beyond the ends. */
double ptmc_interp1_slope(const double *xs, const double *ys, int n, double x)
{
    int j;
    if (n < 2 || !(x >= xs[0]) || x >= xs[n - 1])
        return 0.0;
    j = ptmc_segment(xs, n, x);
    return (ys[j + 1] - ys[j]) / (xs[j + 1] - xs[j]);
}

/* One axis of a map: the clamped coordinate, its cell [i, i1] and the weight d of i1. */
static void ptmc_axis(const double *xs, int n, double x, int *i, int *i1, double *d)
{
    x = x < xs[0] ? xs[0] : (x > xs[n - 1] ? xs[n - 1] : x);
    *i = n >= 2 ? ptmc_segment(xs, n, x) : 0;
    *i1 = *i + 1 < n ? *i + 1 : n - 1;
    *d = xs[*i1] > xs[*i] ? (x - xs[*i]) / (xs[*i1] - xs[*i]) : 0.0;
}

/* z(x, y) of the map (xs[nx], ys[ny], zs[nx][ny] row-major): bilinear, clamped. */
double ptmc_interp2(const double *xs, int nx, const double *ys, int ny,
                           const double *zs, double x, double y)
{
    int i, i1, j, j1;
    double dx, dy;
    ptmc_axis(xs, nx, x, &i, &i1, &dx);
    ptmc_axis(ys, ny, y, &j, &j1, &dy);
    return ((1 - dx) * (1 - dy) * zs[i * ny + j] + dx * (1 - dy) * zs[i1 * ny + j]
            + (1 - dx) * dy * zs[i * ny + j1] + dx * dy * zs[i1 * ny + j1]);
}

/* The floored remainder of x by y, as numpy.mod computes it: C's fmod (the sign of x),
 * then shifted by y where its sign differs from y's; an exact 0 takes the sign of y. */
double ptmc_mod(double x, double y)
{
    double r;
    if (y == 0.0)
        return NAN;
    r = fmod(x, y);
    if (r != 0.0) {
        if ((y < 0.0) != (r < 0.0))
            r += y;
    } else {
        r = copysign(0.0, y);
    }
    return r;
}
