/* ==== ptmc engine, part 7 (runtime/c/ptmc_main.c): the standalone program ====
 *
 * ptmc_main() is a model's main(): CSV on stdout, that of ptmc's Results.to_csv(): header
 * "time", then NODE.phi,NODE.w per node, the element states, then the outputs (optionally
 * the energies, with the energy each hybrid element dissipated), SI units, numbers that
 * read back to the same doubles; two rows at every event time. --events FILE writes the
 * event log as Results.events_csv() does: time,element,from,to.
 */



static void ptmc_usage(const ptmc_model *d, FILE *to, const char *program)
{
    const ptmc_info *info = d->info;
    int k;
    fprintf(to, "usage: %s --t-end T [--dt-out H] [--method dopri5|dop853|rk4] [--rtol R] "
            "[--atol A]\n          [--dt H] [--state NAME] [-p NAME=VALUE]... [--energies] "
            "[--events FILE]\n"
            "Simulate model %s from t = 0 to T [s] and write CSV to stdout (SI units).\n"
            "  --dt-out H   output interval [s] (default: T/500)\n"
            "  --method M   dopri5 (adaptive 5(4), default), dop853 (adaptive 8(5,3),\n"
            "               for tight tolerances) or rk4 (fixed step --dt)\n"
            "  --rtol R     relative tolerance (default 1e-6)\n"
            "  --atol A     absolute tolerance (default 1e-9)\n"
            "  --state S    gear state at t = 0 (default: %s)\n"
            "  -p NAME=V    parameter value in SI units (repeatable)\n"
            "  --energies   add the energy columns\n"
            "  --events F   write the event log to file F (CSV time,element,from,to)\n",
            program, info->model, info->states[0]);
    fprintf(to, "states:");
    for (k = 0; k < d->ns; ++k)
        fprintf(to, " %s", info->states[k]);
    fprintf(to, "\nparameters:");
    for (k = 0; k < d->np; ++k)
        fprintf(to, " %s [%s]", info->parameters[k], info->parameter_units[k]);
    fprintf(to, "\n");
}

/* A number in full: the shortest of %.15g, %.16g, %.17g that reads back exactly. */
static void ptmc_print_number(FILE *to, double x)
{
    char text[40];
    int digits;
    x = x + 0.0;   /* no "-0.0", as Results.to_csv() */
    if (x != x) {
        fputs("nan", to);
        return;
    }
    for (digits = 15; digits < 17; ++digits) {
        snprintf(text, sizeof text, "%.*g", digits, x);
        if (strtod(text, NULL) == x)
            break;
    }
    snprintf(text, sizeof text, "%.*g", digits, x);
    if (strpbrk(text, ".eni") == NULL)
        strcat(text, ".0");   /* 2.0, as Python writes it */
    fputs(text, to);
}

static int ptmc_number_argument(const char *text, double *value)
{
    char *end;
    *value = strtod(text, &end);
    return end != text && *end == '\0' && isfinite(*value);
}

static void ptmc_write_csv(const ptmc_model *d, const ptmc_result *r, int energies)
{
    static const char *const energy_names[4] = {"kinetic", "potential", "dissipated", "input"};
    const ptmc_info *info = d->info;
    long row;
    int i, k, n = d->n;
    fputs("time", stdout);
    for (i = 0; i < n; ++i)
        printf(info->translational[i] ? ",%s.x,%s.v" : ",%s.phi,%s.w", info->coordinates[i],
               info->coordinates[i]);
    for (k = 0; k < d->nz; ++k)
        printf(",%s", info->element_states[k]);
    for (k = 0; k < d->no; ++k)
        printf(",%s", info->outputs[k]);
    for (k = 0; energies && k < 4; ++k)
        printf(",energy.%s", energy_names[k]);
    for (k = 0; energies && k < d->nh; ++k)
        printf(",energy.dissipated.%s", info->hybrids[k]);
    fputs("\n", stdout);
    for (row = 0; row < r->rows; ++row) {
        const double *v = r->data + row * r->columns;
        ptmc_print_number(stdout, v[0]);
        for (i = 0; i < n; ++i) {
            putchar(',');
            ptmc_print_number(stdout, v[1 + i]);
            putchar(',');
            ptmc_print_number(stdout, v[1 + n + i]);
        }
        for (k = 0; k < d->nz + d->no + (energies ? 4 + d->nh : 0); ++k) {
            putchar(',');
            ptmc_print_number(stdout, v[1 + 2 * n + k]);
        }
        putchar('\n');
    }
}

/* The event log as CSV (Results.events_csv()); returns 0 when the file cannot be written. */
static int ptmc_write_events(const ptmc_model *d, const ptmc_result *r, const char *path)
{
    FILE *to = fopen(path, "w");
    long k;
    int ok;
    if (to == NULL)
        return 0;
    fputs("time,element,from,to\n", to);
    for (k = 0; k < r->n_events; ++k) {
        const ptmc_event *e = r->events + k;
        ptmc_print_number(to, e->time);
        fprintf(to, ",%s,%s,%s\n", d->info->hybrids[e->element],
                ptmc_mode_name(d, e->element, e->from), ptmc_mode_name(d, e->element, e->to));
    }
    ok = !ferror(to);
    return fclose(to) == 0 && ok;
}

/* -p NAME=VALUE: set parameter NAME; returns 0 (with a message on stderr) when it cannot. */
static int ptmc_set_parameter(const ptmc_model *d, const char *program, const char *item,
                              double *p, int *fixed)
{
    const char *const *names = d->info->parameters;
    const char *equal = strchr(item, '=');
    double value;
    int k;
    size_t length = equal != NULL ? (size_t)(equal - item) : 0;
    if (equal == NULL || length == 0) {
        fprintf(stderr, "%s: error: -p expects NAME=VALUE, got '%s'\n", program, item);
        return 0;
    }
    for (k = 0; k < d->np; ++k)
        if (strlen(names[k]) == length && strncmp(names[k], item, length) == 0)
            break;
    if (k == d->np) {
        fprintf(stderr, "%s: error: the model has no parameter '%.*s'\n", program, (int)length,
                item);
        return 0;
    }
    if (!ptmc_number_argument(equal + 1, &value)) {
        fprintf(stderr, "%s: error: parameter '%s': expected a finite SI number, got '%s'\n",
                program, names[k], equal + 1);
        return 0;
    }
    p[k] = value;
    fixed[k] = 1;
    return 1;
}

/* The program with p, fixed already allocated (runtime defaults filled in here). */
static int ptmc_program(const ptmc_model *d, int argc, char **argv, double *p, int *fixed)
{
    double t_end = 0.0, dt_out = 0.0, rtol = PTMC_RTOL, atol = PTMC_ATOL, dt = 0.0;
    int method = PTMC_DOPRI5, state = 0, energies = 0, k, status;
    const char *program = argc > 0 ? argv[0] : "model", *events = NULL;
    ptmc_result *r = NULL;

    for (k = 0; k < d->np; ++k) {
        p[k] = d->info->defaults[k];
        fixed[k] = 0;
    }
    for (k = 1; k < argc; ++k) {
        const char *option = argv[k], *value = k + 1 < argc ? argv[k + 1] : NULL;
        double *number = NULL;
        if (strcmp(option, "--help") == 0 || strcmp(option, "-h") == 0) {
            ptmc_usage(d, stdout, program);
            return 0;
        }
        if (strcmp(option, "--energies") == 0) {
            energies = 1;
            continue;
        }
        if (value == NULL) {
            fprintf(stderr, "%s: error: %s needs a value (see --help)\n", program, option);
            return 2;
        }
        ++k;
        if (strcmp(option, "--t-end") == 0) number = &t_end;
        else if (strcmp(option, "--dt-out") == 0) number = &dt_out;
        else if (strcmp(option, "--rtol") == 0) number = &rtol;
        else if (strcmp(option, "--atol") == 0) number = &atol;
        else if (strcmp(option, "--dt") == 0) number = &dt;
        else if (strcmp(option, "--method") == 0) {
            if (strcmp(value, "dopri5") == 0) method = PTMC_DOPRI5;
            else if (strcmp(value, "rk4") == 0) method = PTMC_RK4;
            else if (strcmp(value, "dop853") == 0) method = PTMC_DOP853;
            else {
                fprintf(stderr, "%s: error: unknown method '%s' (dopri5, dop853 or rk4)\n", program,
                        value);
                return 2;
            }
        } else if (strcmp(option, "--state") == 0) {
            for (state = 0; state < d->ns && strcmp(d->info->states[state], value) != 0;)
                ++state;
            if (state == d->ns) {
                fprintf(stderr, "%s: error: no state '%s' (see --help)\n", program, value);
                return 2;
            }
        } else if (strcmp(option, "--events") == 0) {
            events = value;
        } else if (strcmp(option, "-p") == 0 || strcmp(option, "--param") == 0) {
            if (!ptmc_set_parameter(d, program, value, p, fixed))
                return 2;
        } else {
            fprintf(stderr, "%s: error: unknown option '%s' (see --help)\n", program, option);
            return 2;
        }
        if (number != NULL && !ptmc_number_argument(value, number)) {
            fprintf(stderr, "%s: error: %s expects a number, got '%s'\n", program, option, value);
            return 2;
        }
    }
    if (!(t_end > 0)) {
        fprintf(stderr, "%s: error: --t-end T (T > 0) is required (see --help)\n", program);
        return 2;
    }
    if (method == PTMC_RK4 && !(dt > 0)) {
        fprintf(stderr, "%s: error: the rk4 method needs a step: --dt\n", program);
        return 2;
    }
    d->derive(p, fixed);
    status = ptmc_simulate(d, p, t_end, dt_out, method, rtol, atol, dt, state, 0, &r);
    if (status != PTMC_OK) {
        fprintf(stderr, "%s: error: simulation failed: %s\n", program,
                r != NULL ? r->message : "out of memory");
        ptmc_free_result(r);
        return 1;
    }
    ptmc_write_csv(d, r, energies);
    if (events != NULL && !ptmc_write_events(d, r, events)) {
        fprintf(stderr, "%s: error: cannot write the event log to '%s'\n", program, events);
        ptmc_free_result(r);
        return 1;
    }
    ptmc_free_result(r);
    if (fflush(stdout) != 0 || ferror(stdout)) {
        fprintf(stderr, "%s: error: cannot write the results\n", program);
        return 1;
    }
    return 0;
}

int ptmc_main(const ptmc_model *d, int argc, char **argv)
{
    double *p = ptmc_doubles((size_t)d->np);
    int *fixed = ptmc_ints((size_t)d->np), code;
    if (p == NULL || fixed == NULL) {
        fprintf(stderr, "%s: error: out of memory\n", argc > 0 ? argv[0] : "model");
        code = 1;
    } else {
        code = ptmc_program(d, argc, argv, p, fixed);
    }
    free(p);
    free(fixed);
    return code;
}
