/* A misbehaving FMU for the master's tests (tests/corrupt_fmu.py): a shared library that forwards
 * every FMI 2.0 call to a real FMU binary beside it (dlopen) and, from a given time on, replaces one
 * Real variable in what fmi2GetReal hands out by a value that is not finite, with the real call's
 * status (fmi2OK): what a faulty FMU does and the project's own FMUs refuse to do.
 *
 * Built at test time with the corruption as macros:
 *   WRAPPED_BINARY     the real binary's file name, in this library's directory
 *   CORRUPT_REFERENCE  the value reference to corrupt
 *   CORRUPT_FROM       the time from which it is corrupted, s (the time of the instance: the end of
 *                      its last fmi2DoStep, its fmi2SetTime, or its start time)
 *   CORRUPT_VALUE      the value handed out instead (NAN, INFINITY, -INFINITY)
 */
#define _GNU_SOURCE /* dladdr */
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

/* the instance's time as the master's grid gives it: the end of a step of length h is t + h in
 * floating point, which may lie an ulp below the grid point t0 + k h */
#define TIME_TOLERANCE 1e-9

/* an object of this library, for dladdr to find the library's file */
static const char here = 0;

typedef struct {
    void *library;
    fmi2Component real;
    double time;
} shim;

static void *resolve(const shim *s, const char *name)
{
    return dlsym(s->library, name);
}

/* fn: a function pointer variable of the call's TYPE, set from the real binary */
#define RESOLVE(fn, name) (*(void **)(&(fn)) = resolve(s, name))

#define FORWARD(name, params, ...)                                                                              \
    FMI2_Export fmi2Status name params                                                                          \
    {                                                                                                           \
        shim *s = (shim *)c;                                                                                    \
        name##TYPE *real;                                                                                       \
        RESOLVE(real, #name);                                                                                   \
        return real(s->real, __VA_ARGS__);                                                                      \
    }

#define FORWARD0(name)                                                                                          \
    FMI2_Export fmi2Status name(fmi2Component c)                                                                \
    {                                                                                                           \
        shim *s = (shim *)c;                                                                                    \
        name##TYPE *real;                                                                                       \
        RESOLVE(real, #name);                                                                                   \
        return real(s->real);                                                                                   \
    }

FMI2_Export const char *fmi2GetTypesPlatform(void)
{
    return fmi2TypesPlatform;
}

FMI2_Export const char *fmi2GetVersion(void)
{
    return fmi2Version;
}

FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                          fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Dl_info self;
    if (!dladdr(&here, &self) || !self.dli_fname) {
        return NULL;
    }
    char path[4096];
    const char *slash = strrchr(self.dli_fname, '/');
    int directory = slash ? (int)(slash - self.dli_fname) : 1;
    if (snprintf(path, sizeof path, "%.*s/%s", directory, slash ? self.dli_fname : ".", WRAPPED_BINARY) >=
        (int)sizeof path) {
        return NULL;
    }
    shim *s = calloc(1, sizeof *s);
    if (!s) {
        return NULL;
    }
    s->library = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    fmi2InstantiateTYPE *instantiate = NULL;
    if (s->library) {
        RESOLVE(instantiate, "fmi2Instantiate");
    }
    if (instantiate) {
        s->real = instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, functions, visible, loggingOn);
    }
    if (!s->real) {
        if (s->library) {
            dlclose(s->library);
        }
        free(s);
        return NULL;
    }
    return s;
}

FMI2_Export void fmi2FreeInstance(fmi2Component c)
{
    shim *s = (shim *)c;
    if (!s) {
        return;
    }
    fmi2FreeInstanceTYPE *real;
    RESOLVE(real, "fmi2FreeInstance");
    real(s->real);
    dlclose(s->library);
    free(s);
}

FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                           fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    shim *s = (shim *)c;
    fmi2SetupExperimentTYPE *real;
    RESOLVE(real, "fmi2SetupExperiment");
    s->time = startTime;
    return real(s->real, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime);
}

FMI2_Export fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    shim *s = (shim *)c;
    fmi2GetRealTYPE *real;
    RESOLVE(real, "fmi2GetReal");
    fmi2Status status = real(s->real, vr, nvr, value);
    if (s->time >= CORRUPT_FROM - TIME_TOLERANCE) {
        for (size_t i = 0; i < nvr; ++i) {
            if (vr[i] == CORRUPT_REFERENCE) {
                value[i] = CORRUPT_VALUE;
            }
        }
    }
    return status;
}

FMI2_Export fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                                  fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    shim *s = (shim *)c;
    fmi2DoStepTYPE *real;
    RESOLVE(real, "fmi2DoStep");
    fmi2Status status = real(s->real, currentCommunicationPoint, communicationStepSize,
                             noSetFMUStatePriorToCurrentPoint);
    if (status <= fmi2Warning) {
        s->time = currentCommunicationPoint + communicationStepSize;
    }
    return status;
}

FMI2_Export fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    shim *s = (shim *)c;
    fmi2SetTimeTYPE *real;
    RESOLVE(real, "fmi2SetTime");
    s->time = time;
    return real(s->real, time);
}

FORWARD(fmi2SetDebugLogging, (fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                              const fmi2String categories[]), loggingOn, nCategories, categories)
FORWARD0(fmi2EnterInitializationMode)
FORWARD0(fmi2ExitInitializationMode)
FORWARD0(fmi2Terminate)
FORWARD0(fmi2Reset)
FORWARD(fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]),
        vr, nvr, value)
FORWARD(fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]),
        vr, nvr, value)
FORWARD(fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]),
        vr, nvr, value)
FORWARD(fmi2SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]),
        vr, nvr, value)
FORWARD(fmi2SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]),
        vr, nvr, value)
FORWARD(fmi2SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]),
        vr, nvr, value)
FORWARD(fmi2SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]),
        vr, nvr, value)
FORWARD(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *FMUstate), FMUstate)
FORWARD(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate FMUstate), FMUstate)
FORWARD(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate *FMUstate), FMUstate)
FORWARD(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate FMUstate, size_t *size), FMUstate, size)
FORWARD(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size),
        FMUstate, serializedState, size)
FORWARD(fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                  fmi2FMUstate *FMUstate), serializedState, size, FMUstate)
FORWARD(fmi2GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                       const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                       const fmi2Real dvKnown[], fmi2Real dvUnknown[]),
        vUnknown_ref, nUnknown, vKnown_ref, nKnown, dvKnown, dvUnknown)
FORWARD0(fmi2EnterEventMode)
FORWARD(fmi2NewDiscreteStates, (fmi2Component c, fmi2EventInfo *fmi2eventInfo), fmi2eventInfo)
FORWARD0(fmi2EnterContinuousTimeMode)
FORWARD(fmi2CompletedIntegratorStep, (fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                      fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation),
        noSetFMUStatePriorToCurrentPoint, enterEventMode, terminateSimulation)
FORWARD(fmi2SetContinuousStates, (fmi2Component c, const fmi2Real x[], size_t nx), x, nx)
FORWARD(fmi2GetDerivatives, (fmi2Component c, fmi2Real derivatives[], size_t nx), derivatives, nx)
FORWARD(fmi2GetEventIndicators, (fmi2Component c, fmi2Real eventIndicators[], size_t ni), eventIndicators, ni)
FORWARD(fmi2GetContinuousStates, (fmi2Component c, fmi2Real x[], size_t nx), x, nx)
FORWARD(fmi2GetNominalsOfContinuousStates, (fmi2Component c, fmi2Real x_nominal[], size_t nx), x_nominal, nx)
FORWARD(fmi2SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Integer order[], const fmi2Real value[]), vr, nvr, order, value)
FORWARD(fmi2GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], fmi2Real value[]), vr, nvr, order, value)
FORWARD0(fmi2CancelStep)
FORWARD(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind kind, fmi2Status *value), kind, value)
FORWARD(fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind kind, fmi2Real *value), kind, value)
FORWARD(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind kind, fmi2Integer *value), kind, value)
FORWARD(fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind kind, fmi2Boolean *value), kind, value)
FORWARD(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind kind, fmi2String *value), kind, value)
