/*
 * ptmc's FMI 2.0 wrapper (C99): the fmi2* functions of co-simulation over the engine's
 * stepper and of model exchange over its ptmc_exchange (ptmc_engine.h; the model-exchange
 * functions are in ptmc_fmi2_me.c). Compiled into an FMU's binary with the model's .c, the
 * engine and ptmc_fmu_model.h, which ptmc writes for each model:
 *
 *   PTMC_FMU_GUID         the GUID of the FMU's modelDescription.xml (a string)
 *   PTMC_FMU_DEFINITION   an expression giving the model's const ptmc_model *
 *   PTMC_FMU_INPUTS       number of inputs; ptmc_fmu_inputs[] their parameter indices
 *
 * Value references: 0 .. np-1 the parameters p[k] (the inputs among them), np + j the
 * column j + 1 of a result row (angles, speeds, element states, element torques and
 * probes, energies), np + columns + i the derivative of state component i (ptmc_engine.h's
 * y). SI units throughout. The FMI headers come from the installed fmpy package at export
 * time; none are kept in ptmc.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ptmc_fmi2.h"

static void ptmc_fmu_log(ptmc_fmu *c, fmi2Status status, const char *category,
                         const char *format, ...)
{
    char text[PTMC_MESSAGE_SIZE + 128];
    va_list args;
    if (c == NULL || c->callbacks.logger == NULL)
        return;
    if (status == fmi2OK && !c->logging)
        return;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    /* the logger treats '#' as the start of a value reference: none here */
    for (char *at = text; *at; ++at)
        if (*at == '#')
            *at = ' ';
    c->callbacks.logger(c->callbacks.componentEnvironment, c->name, status, category, "%s",
                        text);
}

fmi2Status ptmc_fmu_error(ptmc_fmu *c, const char *format, ...)
{
    char text[PTMC_MESSAGE_SIZE + 64];
    va_list args;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    ptmc_fmu_log(c, fmi2Error, "logStatusError", "%s", text);
    return fmi2Error;
}

static int ptmc_fmu_columns(const ptmc_fmu *c)
{
    const ptmc_model *d = c->d;
    return 2 * d->n + d->nz + d->no + 4 + d->nh;   /* a row without its time */
}

static int ptmc_fmu_states(const ptmc_fmu *c)
{
    const ptmc_model *d = c->d;
    return 2 * d->n + d->nz + 2 + d->nh;   /* y of ptmc_engine.h */
}

static void ptmc_fmu_defaults(ptmc_fmu *c)
{
    int k;
    for (k = 0; k < c->d->np; ++k) {
        c->p[k] = c->d->info->defaults[k];
        c->fixed[k] = 0;
    }
}

/* The stepper (co-simulation) or the exchange (model exchange) from the current parameters
 * (derived ones recomputed unless set). */
fmi2Status ptmc_fmu_start(ptmc_fmu *c)
{
    int status, k, method = PTMC_DOPRI5;
    double rtol = c->tolerance > 0 ? c->tolerance : 1e-6;
    double atol = rtol * 1e-3;
    double *p;
    if (c->stepper != NULL || c->exchange != NULL)
        return fmi2OK;
    p = malloc(sizeof(double) * (size_t)(c->d->np > 0 ? c->d->np : 1));
    if (p == NULL)
        return ptmc_fmu_error(c, "out of memory");
    for (k = 0; k < c->d->np; ++k)
        p[k] = c->p[k];
    c->d->derive(p, c->fixed);
    for (k = 0; k < c->d->np; ++k)
        c->p[k] = p[k];   /* the derived parameters as the run uses them */
    if (c->type == fmi2CoSimulation)
        c->stepper = ptmc_stepper_new(c->d, p, 0, method, rtol, atol, 0.0, &status,
                                      c->message, sizeof c->message);
    else
        c->exchange = ptmc_exchange_new(c->d, p, 0, &status, c->message, sizeof c->message);
    free(p);
    if (c->stepper == NULL && c->exchange == NULL) {
        c->phase = PTMC_FAILED;
        return ptmc_fmu_error(c, "%s", c->message);
    }
    return fmi2OK;
}

/* Drop the stepper or exchange (a parameter changed, a reset). */
static void ptmc_fmu_stop(ptmc_fmu *c)
{
    ptmc_stepper_free(c->stepper);
    ptmc_exchange_free(c->exchange);
    c->stepper = NULL;
    c->exchange = NULL;
}

/* ---- the FMI 2.0 functions ----------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean on, size_t n,
                               const fmi2String categories[])
{
    (void)n;
    (void)categories;
    ((ptmc_fmu *)component)->logging = on != fmi2False;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *callbacks,
                              fmi2Boolean visible, fmi2Boolean logging)
{
    ptmc_fmu *c;
    size_t np;
    (void)resources;
    (void)visible;
    if (callbacks == NULL || name == NULL)
        return NULL;
    c = calloc(1, sizeof *c);
    if (c == NULL)
        return NULL;
    c->callbacks = *callbacks;
    c->logging = logging != fmi2False;
    c->d = PTMC_FMU_DEFINITION;
    np = (size_t)(c->d->np > 0 ? c->d->np : 1);
    c->name = malloc(strlen(name) + 1);
    c->p = malloc(sizeof(double) * np);
    c->fixed = malloc(sizeof(int) * np);
    c->rates = malloc(sizeof(double) * (size_t)(2 * c->d->n + c->d->nz + 2 + c->d->nh));
    c->type = type;
    if (c->name == NULL || c->p == NULL || c->fixed == NULL || c->rates == NULL) {
        free(c->name);
        free(c->p);
        free(c->fixed);
        free(c->rates);
        free(c);
        return NULL;
    }
    strcpy(c->name, name);
    if (type != fmi2CoSimulation && type != fmi2ModelExchange) {
        ptmc_fmu_error(c, "unknown FMU type %d", (int)type);
        fmi2FreeInstance(c);
        return NULL;
    }
    if (guid == NULL || strcmp(guid, PTMC_FMU_GUID) != 0) {
        ptmc_fmu_error(c, "the GUID does not match the modelDescription.xml of this FMU");
        fmi2FreeInstance(c);
        return NULL;
    }
    ptmc_fmu_defaults(c);
    c->phase = PTMC_INSTANTIATED;
    return c;
}

void fmi2FreeInstance(fmi2Component component)
{
    ptmc_fmu *c = component;
    if (c == NULL)
        return;
    ptmc_fmu_stop(c);
    free(c->name);
    free(c->p);
    free(c->fixed);
    free(c->rates);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean tolerance_defined,
                               fmi2Real tolerance, fmi2Real start, fmi2Boolean stop_defined,
                               fmi2Real stop)
{
    ptmc_fmu *c = component;
    (void)stop_defined;
    (void)stop;
    if (c->phase != PTMC_INSTANTIATED)
        return ptmc_fmu_error(c, "fmi2SetupExperiment: only after fmi2Instantiate");
    if (start != 0.0)
        return ptmc_fmu_error(c, "the model starts at t = 0 s (start time %g s)", start);
    c->start = start;
    c->tolerance = tolerance_defined && tolerance > 0 ? tolerance : 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component component)
{
    ptmc_fmu *c = component;
    if (c->phase != PTMC_INSTANTIATED)
        return ptmc_fmu_error(c, "fmi2EnterInitializationMode: only after fmi2Instantiate");
    c->phase = PTMC_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component component)
{
    ptmc_fmu *c = component;
    fmi2Status status;
    if (c->phase != PTMC_INITIALIZATION)
        return ptmc_fmu_error(c, "fmi2ExitInitializationMode: not in initialization mode");
    if ((status = ptmc_fmu_start(c)) != fmi2OK)
        return status;
    /* model exchange continues in event mode (the initial event update) */
    c->phase = c->type == fmi2CoSimulation ? PTMC_STEPPING : PTMC_EVENT;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component component)
{
    ((ptmc_fmu *)component)->phase = PTMC_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component component)
{
    ptmc_fmu *c = component;
    ptmc_fmu_stop(c);
    ptmc_fmu_defaults(c);
    c->tolerance = 0.0;
    c->phase = PTMC_INSTANTIATED;
    return fmi2OK;
}

static int ptmc_fmu_is_input(int k)
{
    int j;
    for (j = 0; j < PTMC_FMU_INPUTS; ++j)
        if (ptmc_fmu_inputs[j] == k)
            return 1;
    return 0;
}

fmi2Status fmi2GetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    ptmc_fmu *c = component;
    size_t i;
    int np = c->d->np, columns = ptmc_fmu_columns(c), ny = ptmc_fmu_states(c), rated = 0;
    for (i = 0; i < nvr; ++i) {
        fmi2ValueReference j;
        if (vr[i] < (fmi2ValueReference)np) {
            value[i] = c->p[vr[i]];
            continue;
        }
        j = vr[i] - (fmi2ValueReference)np;
        if (j >= (fmi2ValueReference)(columns + ny))
            return ptmc_fmu_error(c, "fmi2GetReal: no variable with value reference %u",
                                  (unsigned)vr[i]);
        if (c->stepper == NULL && c->exchange == NULL) {   /* initialization: t = 0 */
            fmi2Status status = ptmc_fmu_start(c);
            if (status != fmi2OK)
                return status;
        }
        if (j < (fmi2ValueReference)columns) {
            value[i] = c->stepper != NULL ? ptmc_stepper_row(c->stepper)[j + 1]
                                          : ptmc_exchange_row(c->exchange)[j + 1];
            continue;
        }
        if (!rated) {   /* the derivatives, once per call */
            if (c->stepper != NULL)
                ptmc_stepper_derivatives(c->stepper, c->rates);
            else if (ptmc_exchange_derivatives(c->exchange, c->rates, c->message,
                                               sizeof c->message) != PTMC_OK)
                return ptmc_fmu_error(c, "%s", c->message);
            rated = 1;
        }
        value[i] = c->rates[j - columns];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    ptmc_fmu *c = component;
    size_t i;
    for (i = 0; i < nvr; ++i) {
        int k = (int)vr[i];
        if (vr[i] >= (fmi2ValueReference)c->d->np)
            return ptmc_fmu_error(c, "fmi2SetReal: value reference %u is an output",
                                  (unsigned)vr[i]);
        if (ptmc_fmu_is_input(k)) {
            c->p[k] = value[i];
            c->fixed[k] = 1;
            if (c->stepper != NULL)
                ptmc_stepper_set_parameter(c->stepper, k, value[i]);
            if (c->exchange != NULL)
                ptmc_exchange_set_parameter(c->exchange, k, value[i]);
            continue;
        }
        if (c->phase != PTMC_INSTANTIATED && c->phase != PTMC_INITIALIZATION)
            return ptmc_fmu_error(c, "fmi2SetReal: parameter '%s' is fixed after "
                                  "initialization", c->d->info->parameters[k]);
        c->p[k] = value[i];
        c->fixed[k] = 1;
        ptmc_fmu_stop(c);   /* a state computed with the old value */
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component component, fmi2Real t, fmi2Real h, fmi2Boolean discard)
{
    ptmc_fmu *c = component;
    double now;
    int status;
    (void)discard;
    if (c->phase != PTMC_STEPPING || c->stepper == NULL)
        return ptmc_fmu_error(c, "fmi2DoStep: not a co-simulation instance, not initialized, "
                              "or a step failed before");
    now = ptmc_stepper_time(c->stepper);
    if (fabs(t - now) > 1e-9 * (fabs(now) > 1.0 ? fabs(now) : 1.0))
        return ptmc_fmu_error(c, "fmi2DoStep: the communication point %.17g s is not the "
                              "time reached, %.17g s", t, now);
    if (!(h > 0))
        return h == 0 ? fmi2OK : ptmc_fmu_error(c, "fmi2DoStep: negative step %g s", h);
    status = ptmc_stepper_advance(c->stepper, now + h, c->message, sizeof c->message);
    if (status != PTMC_OK) {
        c->phase = PTMC_FAILED;
        return ptmc_fmu_error(c, "simulation failed: %s", c->message);
    }
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component component)
{
    return ptmc_fmu_error(component, "fmi2CancelStep: steps are never asynchronous");
}

/* ---- what this FMU does not have ---------------------------------------------------- */

static fmi2Status ptmc_fmu_none(fmi2Component component, size_t nvr, const char *what)
{
    return nvr == 0 ? fmi2OK : ptmc_fmu_error(component, "the FMU has no %s variables", what);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    (void)vr;
    (void)value;
    return ptmc_fmu_none(c, nvr, "Integer");
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    (void)vr;
    (void)value;
    return ptmc_fmu_none(c, nvr, "Boolean");
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    (void)vr;
    (void)value;
    return ptmc_fmu_none(c, nvr, "String");
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    (void)vr;
    (void)value;
    return ptmc_fmu_none(c, nvr, "Integer");
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    (void)vr;
    (void)value;
    return ptmc_fmu_none(c, nvr, "Boolean");
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    (void)vr;
    (void)value;
    return ptmc_fmu_none(c, nvr, "String");
}

static fmi2Status ptmc_fmu_unsupported(fmi2Component c, const char *what)
{
    return ptmc_fmu_error(c, "%s is not supported by this FMU", what);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    (void)state;
    return ptmc_fmu_unsupported(c, "fmi2GetFMUstate");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    (void)state;
    return ptmc_fmu_unsupported(c, "fmi2SetFMUstate");
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    (void)state;
    return ptmc_fmu_unsupported(c, "fmi2FreeFMUstate");
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    (void)state;
    (void)size;
    return ptmc_fmu_unsupported(c, "fmi2SerializedFMUstateSize");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte data[],
                                 size_t size)
{
    (void)state;
    (void)data;
    (void)size;
    return ptmc_fmu_unsupported(c, "fmi2SerializeFMUstate");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte data[], size_t size,
                                   fmi2FMUstate *state)
{
    (void)state;
    (void)data;
    (void)size;
    return ptmc_fmu_unsupported(c, "fmi2DeSerializeFMUstate");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[],
                                        size_t nu, const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real dv[], fmi2Real dz[])
{
    (void)u;
    (void)nu;
    (void)z;
    (void)nz;
    (void)dv;
    (void)dz;
    return ptmc_fmu_unsupported(c, "fmi2GetDirectionalDerivative");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return ptmc_fmu_unsupported(c, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return ptmc_fmu_unsupported(c, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s;
    (void)value;
    return ptmc_fmu_unsupported(c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    ptmc_fmu *fmu = c;
    if (s == fmi2LastSuccessfulTime && fmu->stepper != NULL) {   /* co-simulation */
        *value = ptmc_stepper_time(fmu->stepper);
        return fmi2OK;
    }
    return ptmc_fmu_unsupported(c, "fmi2GetRealStatus");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s;
    (void)value;
    return ptmc_fmu_unsupported(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    (void)s;
    (void)value;
    return ptmc_fmu_unsupported(c, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s;
    (void)value;
    return ptmc_fmu_unsupported(c, "fmi2GetStringStatus");
}
