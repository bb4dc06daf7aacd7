/* Every FMI 3.0 function, for Co-Simulation and Model Exchange, on top of the FMI 2.0 framework
 * (fmu_fmi2.c), with which it is compiled into a model's FMI 3.0 binary: there the fmi2* functions
 * are not exported (FMI2_Export is empty), and each fmi3 function calls the fmi2 function(s) of the
 * same meaning. So both variants of a model run the same code on the same numbers, and the state
 * machine, the checks and the logged reasons of fmu_fmi2.c hold for both. The description is
 * fmi3/modelDescription.xml (fmu_describe.c), from the same variable table.
 *
 * What FMI 3.0 passes differently, this file translates: the resource folder as a path (FMI 2.0:
 * a file: URI), the log callback without a format (FMI 2.0's logger is variadic), fmi3Boolean as
 * bool (fmi2Boolean: int), Float64/Int32 for Real/Integer, the experiment's set-up in
 * fmi3EnterInitializationMode, and fmi3DoStep's event and early-return flags (never raised: the
 * models have no event mode in Co-Simulation and never return early). The independent variable
 * time (value reference: the table's variable count) reads the instance's time.
 *
 * What FMI 3.0 has and these models do not (clocks, the other integer and float widths, binaries,
 * strings, configuration mode, scheduled execution, adjoint derivatives, event mode in
 * Co-Simulation, per-element dependencies) is refused with a logged reason.
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi3Functions.h"
#include "fmu_instance_info.h"
#include "fmu_model.h"

#define MESSAGE_SIZE 1024
#define RESOURCE_URI_SIZE 8192
#define CHUNK 64 /* values converted per fmi2 call (fmi3Boolean <-> fmi2Boolean, orders) */

typedef struct {
    fmi2Component component;
    fmi2CallbackFunctions callbacks; /* kept here: FMI 2.0 lets the framework keep the pointer */
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log_message;
    int model_exchange;
} fmi3_instance;

static fmi3ValueReference time_reference(void) { return (fmi3ValueReference)fmu_model_definition.variable_count; }

/* FMI 2.0's logger (a printf format and its arguments) to FMI 3.0's logMessage (the text). */
static void forward_message(fmi2ComponentEnvironment environment, fmi2String instance_name, fmi2Status status,
                            fmi2String category, fmi2String message, ...)
{
    const fmi3_instance *in = (const fmi3_instance *)environment;
    char text[MESSAGE_SIZE];
    va_list arguments;
    (void)instance_name;
    if (in == NULL || in->log_message == NULL) {
        return;
    }
    va_start(arguments, message);
    vsnprintf(text, sizeof text, message, arguments);
    va_end(arguments);
    in->log_message(in->environment, (fmi3Status)status, category, text);
}

static fmi3Status refuse(fmi3Instance instance, const char *function, const char *why)
{
    const fmi3_instance *in = (const fmi3_instance *)instance;
    char text[MESSAGE_SIZE];
    if (in != NULL && in->log_message != NULL) {
        snprintf(text, sizeof text, "%s: %s", function, why);
        in->log_message(in->environment, fmi3Error, "logStatusError", text);
    }
    return fmi3Error;
}

static fmi2Component component(fmi3Instance instance)
{
    return instance != NULL ? ((fmi3_instance *)instance)->component : NULL;
}

/* The resource folder's path as the file: URI FMI 2.0 takes (RFC 8089; on Windows C:\dir is
 * file:///C:/dir), every octet outside the unreserved set and '/' ':' percent-encoded. 0 when it
 * does not fit. */
static int resource_uri(const char *path, char *uri, size_t size)
{
    static const char hex[] = "0123456789ABCDEF";
    size_t n = (size_t)snprintf(uri, size, "file://%s", path[0] == '/' ? "" : "/");
    for (; *path != '\0'; ++path) {
        const unsigned char c = (unsigned char)(*path == '\\' ? '/' : *path);
        const int plain = (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') ||
                          strchr("-._~/:", c) != NULL;
        if (n + 4 > size) {
            return 0;
        }
        if (plain) {
            uri[n++] = (char)c;
        } else {
            uri[n++] = '%';
            uri[n++] = hex[c >> 4];
            uri[n++] = hex[c & 15];
        }
    }
    uri[n] = '\0';
    return 1;
}

static fmi3Instance instantiate(fmi2Type type, fmi3String instance_name, fmi3String token, fmi3String resource_path,
                                fmi3Boolean visible, fmi3Boolean logging_on, fmi3InstanceEnvironment environment,
                                fmi3LogMessageCallback log_message)
{
    char uri[RESOURCE_URI_SIZE] = "";
    fmi3_instance *in = (fmi3_instance *)calloc(1, sizeof *in);
    if (in == NULL) {
        return NULL;
    }
    in->environment = environment;
    in->log_message = log_message;
    in->model_exchange = type == fmi2ModelExchange;
    in->callbacks.logger = forward_message;
    in->callbacks.allocateMemory = calloc;
    in->callbacks.freeMemory = free;
    in->callbacks.componentEnvironment = in;
    if (resource_path != NULL && !resource_uri(resource_path, uri, sizeof uri)) {
        refuse(in, "fmi3Instantiate", "the resource path is too long");
        free(in);
        return NULL;
    }
    in->component = fmi2Instantiate(instance_name, type, token, resource_path != NULL ? uri : NULL, &in->callbacks,
                                    visible ? fmi2True : fmi2False, logging_on ? fmi2True : fmi2False);
    if (in->component == NULL) {
        free(in);
        return NULL;
    }
    return in;
}

/* ---- inquire, create, destroy ------------------------------------------------------------------ */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    return (fmi3Status)fmi2SetDebugLogging(component(instance), loggingOn ? fmi2True : fmi2False, nCategories,
                                           categories);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    return instantiate(fmi2ModelExchange, instanceName, instantiationToken, resourcePath, visible, loggingOn,
                       instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)earlyReturnAllowed; /* never returns early */
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate; /* providesIntermediateUpdate is false */
    if (eventModeUsed || nRequiredIntermediateVariables > 0) {
        if (logMessage != NULL) {
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       eventModeUsed ? "fmi3InstantiateCoSimulation: no event mode in Co-Simulation (hasEventMode=false)"
                                     : "fmi3InstantiateCoSimulation: no intermediate variables are provided");
        }
        return NULL;
    }
    return instantiate(fmi2CoSimulation, instanceName, instantiationToken, resourcePath, visible, loggingOn,
                       instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible, (void)loggingOn;
    (void)clockUpdate, (void)lockPreemption, (void)unlockPreemption;
    if (logMessage != NULL) {
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: the FMU has no Scheduled Execution interface");
    }
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    if (instance != NULL) {
        fmi2FreeInstance(component(instance));
        free(instance);
    }
}

/* ---- enter and exit initialization mode, terminate and reset ----------------------------------- */

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    const fmi2Status status = fmi2SetupExperiment(component(instance), toleranceDefined ? fmi2True : fmi2False,
                                                  tolerance, startTime, stopTimeDefined ? fmi2True : fmi2False,
                                                  stopTime);
    if (status > fmi2Warning) {
        return (fmi3Status)status;
    }
    return (fmi3Status)fmi2EnterInitializationMode(component(instance));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    return (fmi3Status)fmi2ExitInitializationMode(component(instance));
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    if (instance != NULL && !((fmi3_instance *)instance)->model_exchange) {
        return refuse(instance, "fmi3EnterEventMode", "no event mode in Co-Simulation (hasEventMode=false)");
    }
    return (fmi3Status)fmi2EnterEventMode(component(instance));
}

fmi3Status fmi3Terminate(fmi3Instance instance) { return (fmi3Status)fmi2Terminate(component(instance)); }

fmi3Status fmi3Reset(fmi3Instance instance) { return (fmi3Status)fmi2Reset(component(instance)); }

/* ---- getting and setting variable values -------------------------------------------------------- */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Float64 values[], size_t nValues)
{
    size_t i;
    if (nValues != nValueReferences) {
        return refuse(instance, "fmi3GetFloat64", "every variable is a scalar: nValues must be nValueReferences");
    }
    for (i = 0; i < nValueReferences; ++i) {
        if (valueReferences[i] == time_reference()) {
            break;
        }
    }
    if (i == nValueReferences) { /* no time among them: one call */
        return (fmi3Status)fmi2GetReal(component(instance), valueReferences, nValueReferences, values);
    }
    for (i = 0; i < nValueReferences; ++i) {
        fmi2Status status;
        if (valueReferences[i] == time_reference()) {
            status = fmu_instance_time(component(instance), &values[i]);
        } else {
            status = fmi2GetReal(component(instance), &valueReferences[i], 1, &values[i]);
        }
        if (status > fmi2Warning) {
            return (fmi3Status)status;
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Float64 values[], size_t nValues)
{
    size_t i;
    if (nValues != nValueReferences) {
        return refuse(instance, "fmi3SetFloat64", "every variable is a scalar: nValues must be nValueReferences");
    }
    for (i = 0; i < nValueReferences; ++i) {
        if (valueReferences[i] == time_reference()) {
            return refuse(instance, "fmi3SetFloat64", "time is the independent variable: it is not set");
        }
    }
    return (fmi3Status)fmi2SetReal(component(instance), valueReferences, nValueReferences, values);
}

/* Int32 and Boolean: FMI 3.0's C types (int32_t, bool) against FMI 2.0's (int, int), converted
 * through a buffer on the stack, CHUNK values per fmi2 call. */
#define CONVERTED_GET(function, fmi3_type, fmi2_type, fmi2_function, to_fmi3)                        \
    fmi3Status function(fmi3Instance instance, const fmi3ValueReference valueReferences[],          \
                        size_t nValueReferences, fmi3_type values[], size_t nValues)                \
    {                                                                                               \
        fmi2_type buffer[CHUNK];                                                                    \
        size_t done, i;                                                                             \
        if (nValues != nValueReferences) {                                                          \
            return refuse(instance, #function, "every variable is a scalar: nValues must be nValueReferences"); \
        }                                                                                           \
        for (done = 0; done < nValueReferences; done += CHUNK) {                                    \
            const size_t n = nValueReferences - done < CHUNK ? nValueReferences - done : CHUNK;     \
            const fmi2Status status = fmi2_function(component(instance), valueReferences + done, n, buffer); \
            if (status > fmi2Warning) {                                                             \
                return (fmi3Status)status;                                                          \
            }                                                                                       \
            for (i = 0; i < n; ++i) {                                                               \
                values[done + i] = to_fmi3(buffer[i]);                                              \
            }                                                                                       \
        }                                                                                           \
        return fmi3OK;                                                                              \
    }
#define CONVERTED_SET(function, fmi3_type, fmi2_type, fmi2_function, to_fmi2)                        \
    fmi3Status function(fmi3Instance instance, const fmi3ValueReference valueReferences[],          \
                        size_t nValueReferences, const fmi3_type values[], size_t nValues)          \
    {                                                                                               \
        fmi2_type buffer[CHUNK];                                                                    \
        size_t done, i;                                                                             \
        if (nValues != nValueReferences) {                                                          \
            return refuse(instance, #function, "every variable is a scalar: nValues must be nValueReferences"); \
        }                                                                                           \
        for (done = 0; done < nValueReferences; done += CHUNK) {                                    \
            const size_t n = nValueReferences - done < CHUNK ? nValueReferences - done : CHUNK;     \
            fmi2Status status;                                                                      \
            for (i = 0; i < n; ++i) {                                                               \
                buffer[i] = to_fmi2(values[done + i]);                                              \
            }                                                                                       \
            status = fmi2_function(component(instance), valueReferences + done, n, buffer);         \
            if (status > fmi2Warning) {                                                             \
                return (fmi3Status)status;                                                          \
            }                                                                                       \
        }                                                                                           \
        return fmi3OK;                                                                              \
    }
#define INT32_FROM_FMI2(x) ((fmi3Int32)(x))
#define INT_FROM_FMI3(x) ((fmi2Integer)(x))
#define BOOL_FROM_FMI2(x) ((x) != fmi2False)
#define BOOLEAN_FROM_FMI3(x) ((x) ? fmi2True : fmi2False)
CONVERTED_GET(fmi3GetInt32, fmi3Int32, fmi2Integer, fmi2GetInteger, INT32_FROM_FMI2)
CONVERTED_SET(fmi3SetInt32, fmi3Int32, fmi2Integer, fmi2SetInteger, INT_FROM_FMI3)
CONVERTED_GET(fmi3GetBoolean, fmi3Boolean, fmi2Boolean, fmi2GetBoolean, BOOL_FROM_FMI2)
CONVERTED_SET(fmi3SetBoolean, fmi3Boolean, fmi2Boolean, fmi2SetBoolean, BOOLEAN_FROM_FMI3)
#undef CONVERTED_GET
#undef CONVERTED_SET

/* The types no variable of these models has: nothing to get or set (an empty call is fine). */
#define NO_VARIABLE_OF_TYPE(function, value_type)                                                   \
    fmi3Status function(fmi3Instance instance, const fmi3ValueReference valueReferences[],          \
                        size_t nValueReferences, value_type values[], size_t nValues)               \
    {                                                                                               \
        (void)valueReferences, (void)values, (void)nValues;                                         \
        return nValueReferences == 0 ? fmi3OK : refuse(instance, #function, "the FMU has no variable of this type"); \
    }
NO_VARIABLE_OF_TYPE(fmi3GetFloat32, fmi3Float32)
NO_VARIABLE_OF_TYPE(fmi3GetInt8, fmi3Int8)
NO_VARIABLE_OF_TYPE(fmi3GetUInt8, fmi3UInt8)
NO_VARIABLE_OF_TYPE(fmi3GetInt16, fmi3Int16)
NO_VARIABLE_OF_TYPE(fmi3GetUInt16, fmi3UInt16)
NO_VARIABLE_OF_TYPE(fmi3GetUInt32, fmi3UInt32)
NO_VARIABLE_OF_TYPE(fmi3GetInt64, fmi3Int64)
NO_VARIABLE_OF_TYPE(fmi3GetUInt64, fmi3UInt64)
NO_VARIABLE_OF_TYPE(fmi3GetString, fmi3String)
NO_VARIABLE_OF_TYPE(fmi3SetFloat32, const fmi3Float32)
NO_VARIABLE_OF_TYPE(fmi3SetInt8, const fmi3Int8)
NO_VARIABLE_OF_TYPE(fmi3SetUInt8, const fmi3UInt8)
NO_VARIABLE_OF_TYPE(fmi3SetInt16, const fmi3Int16)
NO_VARIABLE_OF_TYPE(fmi3SetUInt16, const fmi3UInt16)
NO_VARIABLE_OF_TYPE(fmi3SetUInt32, const fmi3UInt32)
NO_VARIABLE_OF_TYPE(fmi3SetInt64, const fmi3Int64)
NO_VARIABLE_OF_TYPE(fmi3SetUInt64, const fmi3UInt64)
NO_VARIABLE_OF_TYPE(fmi3SetString, const fmi3String)
#undef NO_VARIABLE_OF_TYPE

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    (void)valueReferences, (void)valueSizes, (void)values, (void)nValues;
    return nValueReferences == 0 ? fmi3OK : refuse(instance, "fmi3GetBinary", "the FMU has no Binary variable");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{
    (void)valueReferences, (void)valueSizes, (void)values, (void)nValues;
    return nValueReferences == 0 ? fmi3OK : refuse(instance, "fmi3SetBinary", "the FMU has no Binary variable");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[])
{
    (void)valueReferences, (void)values;
    return nValueReferences == 0 ? fmi3OK : refuse(instance, "fmi3GetClock", "the FMU has no clock");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[])
{
    (void)valueReferences, (void)values;
    return nValueReferences == 0 ? fmi3OK : refuse(instance, "fmi3SetClock", "the FMU has no clock");
}

/* ---- variable dependencies (providesPerElementDependencies is false) --------------------------- */

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    (void)valueReference, (void)nDependencies;
    return refuse(instance, "fmi3GetNumberOfVariableDependencies",
                  "no per-element dependencies: modelDescription.xml lists them");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
{
    (void)dependent, (void)elementIndicesOfDependent, (void)independents, (void)elementIndicesOfIndependents;
    (void)dependencyKinds, (void)nDependencies;
    return refuse(instance, "fmi3GetVariableDependencies",
                  "no per-element dependencies: modelDescription.xml lists them");
}

/* ---- FMU states ----------------------------------------------------------------------------------- */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    return (fmi3Status)fmi2GetFMUstate(component(instance), (fmi2FMUstate *)FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    return (fmi3Status)fmi2SetFMUstate(component(instance), (fmi2FMUstate)FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    return (fmi3Status)fmi2FreeFMUstate(component(instance), (fmi2FMUstate *)FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size)
{
    return (fmi3Status)fmi2SerializedFMUstateSize(component(instance), (fmi2FMUstate)FMUState, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size)
{
    return (fmi3Status)fmi2SerializeFMUstate(component(instance), (fmi2FMUstate)FMUState, (fmi2Byte *)serializedState,
                                             size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState)
{
    return (fmi3Status)fmi2DeSerializeFMUstate(component(instance), (const fmi2Byte *)serializedState, size,
                                               (fmi2FMUstate *)FMUState);
}

/* ---- partial derivatives ---------------------------------------------------------------------- */

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    if (nSeed != nKnowns || nSensitivity != nUnknowns) {
        return refuse(instance, "fmi3GetDirectionalDerivative",
                      "every variable is a scalar: nSeed must be nKnowns and nSensitivity nUnknowns");
    }
    return (fmi3Status)fmi2GetDirectionalDerivative(component(instance), unknowns, nUnknowns, knowns, nKnowns, seed,
                                                    sensitivity);
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed, (void)nSeed, (void)sensitivity;
    (void)nSensitivity;
    return refuse(instance, "fmi3GetAdjointDerivative", "no adjoint derivatives (providesAdjointDerivatives=false)");
}

/* ---- configuration mode, clocks, discrete states ------------------------------------------------ */

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    return refuse(instance, "fmi3EnterConfigurationMode", "the FMU has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    return refuse(instance, "fmi3ExitConfigurationMode", "the FMU has no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences, (void)nValueReferences, (void)intervals, (void)qualifiers;
    return refuse(instance, "fmi3GetIntervalDecimal", "the FMU has no clock");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences, (void)nValueReferences, (void)counters, (void)resolutions, (void)qualifiers;
    return refuse(instance, "fmi3GetIntervalFraction", "the FMU has no clock");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[])
{
    (void)valueReferences, (void)nValueReferences, (void)shifts;
    return refuse(instance, "fmi3GetShiftDecimal", "the FMU has no clock");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{
    (void)valueReferences, (void)nValueReferences, (void)counters, (void)resolutions;
    return refuse(instance, "fmi3GetShiftFraction", "the FMU has no clock");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[])
{
    (void)valueReferences, (void)nValueReferences, (void)intervals;
    return refuse(instance, "fmi3SetIntervalDecimal", "the FMU has no clock");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[])
{
    (void)valueReferences, (void)nValueReferences, (void)counters, (void)resolutions;
    return refuse(instance, "fmi3SetIntervalFraction", "the FMU has no clock");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[])
{
    (void)valueReferences, (void)nValueReferences, (void)shifts;
    return refuse(instance, "fmi3SetShiftDecimal", "the FMU has no clock");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)valueReferences, (void)nValueReferences, (void)counters, (void)resolutions;
    return refuse(instance, "fmi3SetShiftFraction", "the FMU has no clock");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    return refuse(instance, "fmi3EvaluateDiscreteStates", "providesEvaluateDiscreteStates is false");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    fmi2EventInfo info;
    const fmi2Status status = fmi2NewDiscreteStates(component(instance), &info);
    if (status <= fmi2Warning) {
        *discreteStatesNeedUpdate = info.newDiscreteStatesNeeded != fmi2False;
        *terminateSimulation = info.terminateSimulation != fmi2False;
        *nominalsOfContinuousStatesChanged = info.nominalsOfContinuousStatesChanged != fmi2False;
        *valuesOfContinuousStatesChanged = info.valuesOfContinuousStatesChanged != fmi2False;
        *nextEventTimeDefined = info.nextEventTimeDefined != fmi2False;
        *nextEventTime = info.nextEventTime;
    }
    return (fmi3Status)status;
}

/* ---- Model Exchange ------------------------------------------------------------------------------ */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    return (fmi3Status)fmi2EnterContinuousTimeMode(component(instance));
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    fmi2Boolean enter = fmi2False, terminate = fmi2False;
    const fmi2Status status = fmi2CompletedIntegratorStep(
        component(instance), noSetFMUStatePriorToCurrentPoint ? fmi2True : fmi2False, &enter, &terminate);
    if (status <= fmi2Warning) {
        *enterEventMode = enter != fmi2False;
        *terminateSimulation = terminate != fmi2False;
    }
    return (fmi3Status)status;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    return (fmi3Status)fmi2SetTime(component(instance), time);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    return (fmi3Status)fmi2SetContinuousStates(component(instance), continuousStates, nContinuousStates);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates)
{
    return (fmi3Status)fmi2GetDerivatives(component(instance), derivatives, nContinuousStates);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators)
{
    return (fmi3Status)fmi2GetEventIndicators(component(instance), eventIndicators, nEventIndicators);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates)
{
    return (fmi3Status)fmi2GetContinuousStates(component(instance), continuousStates, nContinuousStates);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates)
{
    return (fmi3Status)fmi2GetNominalsOfContinuousStates(component(instance), nominals, nContinuousStates);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    if (instance == NULL || nEventIndicators == NULL) {
        return fmi3Error;
    }
    *nEventIndicators = 0; /* time events only (nextEventTime) */
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    if (instance == NULL || nContinuousStates == NULL) {
        return fmi3Error;
    }
    return (fmi3Status)fmu_instance_state_count(component(instance), nContinuousStates);
}

/* ---- Co-Simulation --------------------------------------------------------------------------------- */

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    return refuse(instance, "fmi3EnterStepMode", "no event mode in Co-Simulation (hasEventMode=false)");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues)
{
    fmi2Integer buffer[CHUNK];
    size_t done, i;
    if (nValues != nValueReferences) {
        return refuse(instance, "fmi3GetOutputDerivatives", "every variable is a scalar: nValues must be nValueReferences");
    }
    for (done = 0; done < nValueReferences; done += CHUNK) {
        const size_t n = nValueReferences - done < CHUNK ? nValueReferences - done : CHUNK;
        fmi2Status status;
        for (i = 0; i < n; ++i) {
            buffer[i] = (fmi2Integer)orders[done + i];
        }
        status = fmi2GetRealOutputDerivatives(component(instance), valueReferences + done, n, buffer, values + done);
        if (status > fmi2Warning) {
            return (fmi3Status)status;
        }
    }
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    fmi2Status status;
    if (eventHandlingNeeded == NULL || terminateSimulation == NULL || earlyReturn == NULL ||
        lastSuccessfulTime == NULL) {
        return refuse(instance, "fmi3DoStep", "an output argument is NULL");
    }
    status = fmi2DoStep(component(instance), currentCommunicationPoint, communicationStepSize,
                        noSetFMUStatePriorToCurrentPoint ? fmi2True : fmi2False);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    /* where the instance is now: t + h, or the step's start after a refused step (fmi2Discard) */
    if (fmu_instance_time(component(instance), lastSuccessfulTime) > fmi2Warning) {
        *lastSuccessfulTime = currentCommunicationPoint;
    }
    return (fmi3Status)status;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    (void)clockReference, (void)activationTime;
    return refuse(instance, "fmi3ActivateModelPartition", "the FMU has no Scheduled Execution interface");
}
