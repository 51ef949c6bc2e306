/* The state of one instance of ptmc's FMI 2.0 wrapper (ptmc_fmi2.c, ptmc_fmi2_me.c). */
#ifndef PTMC_FMI2_H
#define PTMC_FMI2_H

#include "ptmc_fmu_model.h"
#include "fmi2Functions.h"

/* STEPPING: co-simulation after initialization; EVENT and CONTINUOUS: model exchange's
 * event mode and continuous-time mode */
typedef enum { PTMC_INSTANTIATED, PTMC_INITIALIZATION, PTMC_STEPPING, PTMC_EVENT,
               PTMC_CONTINUOUS, PTMC_TERMINATED, PTMC_FAILED } ptmc_phase;

typedef struct {
    const ptmc_model *d;
    char *name;
    fmi2CallbackFunctions callbacks;
    int logging;
    ptmc_phase phase;
    double *p;
    int *fixed;          /* parameters set by the importer: not derived from others */
    double tolerance;    /* relative tolerance of the integrator (0: the default) */
    double start;        /* start time [s] */
    fmi2Type type;       /* fmi2CoSimulation or fmi2ModelExchange */
    ptmc_stepper *stepper;     /* co-simulation */
    ptmc_exchange *exchange;   /* model exchange */
    double *rates;       /* dy/dt (the derivative variables) */
    char message[PTMC_MESSAGE_SIZE];
} ptmc_fmu;

fmi2Status ptmc_fmu_error(ptmc_fmu *c, const char *format, ...);
fmi2Status ptmc_fmu_start(ptmc_fmu *c);

#endif /* PTMC_FMI2_H */
