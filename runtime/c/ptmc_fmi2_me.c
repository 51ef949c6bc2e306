/*
 * ptmc's FMI 2.0 model-exchange functions (C99), over the engine's ptmc_exchange
 * (ptmc_engine.h); the instance and the functions both interfaces share are in
 * ptmc_fmi2.c.
 *
 * Continuous states: the engine's state y, a fixed number whatever the modes: the angles
 * and speeds of every coordinate, the element states, then the work of the sources, the
 * dissipated energy and the energy each hybrid element dissipated (value references of
 * their results columns; their derivatives follow the outputs). A coordinate that a locked
 * clutch ties to another follows it through the right-hand side, and every event update
 * projects the state back onto the constraints. Event indicators: the hybrid elements'
 * event slots (ptmc_exchange). Time events: the edges of step, ramp and pulse and the
 * schedule times, as nextEventTime.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "ptmc_fmi2.h"

static fmi2Status ptmc_me_phase(ptmc_fmu *c, const char *function, int event, int continuous)
{
    if (c->type != fmi2ModelExchange)
        return ptmc_fmu_error(c, "%s: not a model-exchange instance", function);
    if (c->exchange == NULL
        && (c->phase == PTMC_INSTANTIATED || c->phase == PTMC_INITIALIZATION)) {
        fmi2Status status = ptmc_fmu_start(c);   /* the state at t = 0 */
        if (status != fmi2OK)
            return status;
        return event || continuous ? ptmc_fmu_error(c, "%s: not initialized", function)
                                   : fmi2OK;
    }
    if (c->exchange == NULL || c->phase == PTMC_FAILED || c->phase == PTMC_TERMINATED)
        return ptmc_fmu_error(c, "%s: not initialized, terminated, or failed before",
                              function);
    if ((event && c->phase == PTMC_EVENT) || (continuous && c->phase == PTMC_CONTINUOUS)
        || (!event && !continuous))
        return fmi2OK;
    return ptmc_fmu_error(c, "%s: not allowed in %s mode", function,
                          c->phase == PTMC_EVENT ? "event"
                          : c->phase == PTMC_CONTINUOUS ? "continuous-time" : "initialization");
}

static fmi2Status ptmc_me_size(ptmc_fmu *c, const char *function, size_t n, size_t expected)
{
    if (n == expected)
        return fmi2OK;
    return ptmc_fmu_error(c, "%s: %lu values given, the FMU has %lu", function,
                          (unsigned long)n, (unsigned long)expected);
}

/* The phase check, then the length of a vector argument. */
static fmi2Status ptmc_me_vector(ptmc_fmu *c, const char *function, int event, int continuous,
                                 size_t n, size_t expected)
{
    fmi2Status status = ptmc_me_phase(c, function, event, continuous);
    return status != fmi2OK ? status : ptmc_me_size(c, function, n, expected);
}

static fmi2Status ptmc_me_failed(ptmc_fmu *c)
{
    c->phase = PTMC_FAILED;
    return ptmc_fmu_error(c, "simulation failed: %s", c->message);
}

fmi2Status fmi2EnterEventMode(fmi2Component component)
{
    ptmc_fmu *c = component;
    fmi2Status status = ptmc_me_phase(c, "fmi2EnterEventMode", 1, 1);
    if (status == fmi2OK)
        c->phase = PTMC_EVENT;
    return status;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component component, fmi2EventInfo *info)
{
    ptmc_fmu *c = component;
    fmi2Status status = ptmc_me_phase(c, "fmi2NewDiscreteStates", 1, 0);
    int changed = 0;
    double next;
    if (status != fmi2OK)
        return status;
    if (ptmc_exchange_event(c->exchange, &changed, c->message, sizeof c->message) != PTMC_OK)
        return ptmc_me_failed(c);
    next = ptmc_exchange_next_event(c->exchange);
    info->newDiscreteStatesNeeded = fmi2False;   /* the rules ran until nothing changed */
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = changed ? fmi2True : fmi2False;
    info->nextEventTimeDefined = next < HUGE_VAL ? fmi2True : fmi2False;
    info->nextEventTime = next < HUGE_VAL ? next : 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component component)
{
    ptmc_fmu *c = component;
    fmi2Status status = ptmc_me_phase(c, "fmi2EnterContinuousTimeMode", 1, 0);
    if (status == fmi2OK)
        c->phase = PTMC_CONTINUOUS;
    return status;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component component,
                                       fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation)
{
    ptmc_fmu *c = component;
    fmi2Status status = ptmc_me_phase(c, "fmi2CompletedIntegratorStep", 0, 1);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (status != fmi2OK)
        return status;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    /* a state that diverged or is not finite ends the run, as in ptmc simulate */
    if (ptmc_exchange_check(c->exchange, c->message, sizeof c->message) != PTMC_OK)
        return ptmc_me_failed(c);
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component component, fmi2Real time)
{
    ptmc_fmu *c = component;
    fmi2Status status = ptmc_me_phase(c, "fmi2SetTime", 0, 0);
    if (status == fmi2OK)
        ptmc_exchange_set_time(c->exchange, time);
    return status;
}

fmi2Status fmi2SetContinuousStates(fmi2Component component, const fmi2Real x[], size_t nx)
{
    ptmc_fmu *c = component;
    fmi2Status status = ptmc_me_vector(c, "fmi2SetContinuousStates", 1, 1, nx,
                                       (size_t)ptmc_exchange_size(c->exchange));
    if (status != fmi2OK)
        return status;
    memcpy(ptmc_exchange_state(c->exchange), x, sizeof(double) * nx);
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component component, fmi2Real x[], size_t nx)
{
    ptmc_fmu *c = component;
    fmi2Status status = ptmc_me_vector(c, "fmi2GetContinuousStates", 0, 0, nx,
                                       (size_t)ptmc_exchange_size(c->exchange));
    if (status != fmi2OK)
        return status;
    memcpy(x, ptmc_exchange_state(c->exchange), sizeof(double) * nx);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component component, fmi2Real derivatives[], size_t nx)
{
    ptmc_fmu *c = component;
    fmi2Status status = ptmc_me_vector(c, "fmi2GetDerivatives", 0, 0, nx,
                                       (size_t)ptmc_exchange_size(c->exchange));
    if (status != fmi2OK)
        return status;
    if (ptmc_exchange_derivatives(c->exchange, derivatives, c->message, sizeof c->message)
        != PTMC_OK)
        return ptmc_fmu_error(c, "%s", c->message);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component component, fmi2Real indicators[], size_t ni)
{
    ptmc_fmu *c = component;
    fmi2Status status = ptmc_me_vector(c, "fmi2GetEventIndicators", 0, 0, ni,
                                       (size_t)ptmc_exchange_indicator_count(c->exchange));
    if (status != fmi2OK)
        return status;
    if (ptmc_exchange_indicators(c->exchange, indicators, c->message, sizeof c->message)
        != PTMC_OK)
        return ptmc_fmu_error(c, "%s", c->message);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component component, fmi2Real nominals[],
                                             size_t nx)
{
    ptmc_fmu *c = component;
    size_t i;
    fmi2Status status = ptmc_me_size(c, "fmi2GetNominalsOfContinuousStates", nx,
                                     (size_t)(2 * c->d->n + c->d->nz + 2 + c->d->nh));
    if (status != fmi2OK)
        return status;
    for (i = 0; i < nx; ++i)
        nominals[i] = 1e-3;
    return fmi2OK;
}
