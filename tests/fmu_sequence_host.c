/* Runs one script of FMI 2.0 Co-Simulation calls on one FMU binary and prints what it reads, so
 * that one model's binaries for two platforms can be compared call by call
 * (tests/test_win64.py): built for linux64 (dlopen) and cross-built for win64 (LoadLibrary, run
 * under wine) from this one file.
 *
 *     fmu_sequence_host <binary> <script>
 *
 * The script has one call per line, for an FMI 2.0 binary or, after instantiate3, an FMI 3.0 one:
 *     instantiate <modelIdentifier> <guid> <resource-uri>
 *     instantiate3 <modelIdentifier> <instantiationToken> <resource-path>
 *     set <vr> <value>        fmi2SetReal (fmi3SetFloat64) of one value
 *     init <start> <stop>     fmi2SetupExperiment, fmi2EnterInitializationMode, fmi2ExitInitializationMode
 *                             (fmi3EnterInitializationMode, fmi3ExitInitializationMode)
 *     step <t> <h>            fmi2DoStep (fmi3DoStep)
 *     get <vr> ...            fmi2GetReal (fmi3GetFloat64), the values printed on one line (%.17g)
 *     save                    fmi2GetFMUstate into the one slot (freeing the one there)
 *     serialize               the slot's state through fmi2SerializeFMUstate and
 *                             fmi2DeSerializeFMUstate into a new state, which replaces it
 *     restore                 fmi2SetFMUstate of the slot's state (and the fmi3 ones likewise)
 * A call's status other than fmi2OK is printed ("status <call> <code>"); fmi2Discard ends the run
 * there (exit code 0: a refusal is a result to compare too), fmi2Error and worse with exit code 2.
 * The FMU's log goes to stderr. */
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi3FunctionTypes.h"

#ifdef _WIN32
#include <windows.h>
typedef HMODULE library_handle;
static library_handle open_library(const char *path) { return LoadLibraryA(path); }
static void *library_symbol(library_handle library, const char *name)
{
    return (void *)(size_t)GetProcAddress(library, name);
}
#else
#include <dlfcn.h>
typedef void *library_handle;
static library_handle open_library(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *library_symbol(library_handle library, const char *name) { return dlsym(library, name); }
#endif

#define MAX_VALUES 256
#define LINE_SIZE 4096

typedef struct {
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup_experiment;
    fmi2EnterInitializationModeTYPE *enter_initialization;
    fmi2ExitInitializationModeTYPE *exit_initialization;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
    fmi2GetFMUstateTYPE *get_state;
    fmi2SetFMUstateTYPE *set_state;
    fmi2FreeFMUstateTYPE *free_state;
    fmi2SerializedFMUstateSizeTYPE *serialized_size;
    fmi2SerializeFMUstateTYPE *serialize;
    fmi2DeSerializeFMUstateTYPE *deserialize;
} fmi2_api;

typedef struct {
    fmi3InstantiateCoSimulationTYPE *instantiate;
    fmi3FreeInstanceTYPE *free_instance;
    fmi3EnterInitializationModeTYPE *enter_initialization;
    fmi3ExitInitializationModeTYPE *exit_initialization;
    fmi3SetFloat64TYPE *set_float64;
    fmi3GetFloat64TYPE *get_float64;
    fmi3DoStepTYPE *do_step;
    fmi3GetFMUStateTYPE *get_state;
    fmi3SetFMUStateTYPE *set_state;
    fmi3FreeFMUStateTYPE *free_state;
    fmi3SerializedFMUStateSizeTYPE *serialized_size;
    fmi3SerializeFMUStateTYPE *serialize;
    fmi3DeserializeFMUStateTYPE *deserialize;
} fmi3_api;

typedef struct {
    const char *name;
    void **slot;
} symbol;

static void logger(fmi2ComponentEnvironment environment, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    va_list arguments;
    (void)environment;
    fprintf(stderr, "[%s %d %s] ", instance, (int)status, category);
    va_start(arguments, message);
    vfprintf(stderr, message, arguments);
    va_end(arguments);
    fputc('\n', stderr);
}

static void log_message(fmi3InstanceEnvironment environment, fmi3Status status, fmi3String category,
                        fmi3String message)
{
    (void)environment;
    fprintf(stderr, "[%d %s] %s\n", (int)status, category, message);
}

static int load(library_handle library, const symbol *symbols, size_t count)
{
    size_t i;
    for (i = 0; i < count; ++i) {
        void *address = library_symbol(library, symbols[i].name);
        if (address == NULL) {
            fprintf(stderr, "the binary has no %s\n", symbols[i].name);
            return 1;
        }
        memcpy(symbols[i].slot, &address, sizeof address); /* object to function pointer, as dlsym's users do */
    }
    return 0;
}

static int load_fmi2(library_handle library, fmi2_api *api)
{
    const symbol symbols[] = {
        {"fmi2Instantiate", (void **)&api->instantiate},
        {"fmi2FreeInstance", (void **)&api->free_instance},
        {"fmi2SetupExperiment", (void **)&api->setup_experiment},
        {"fmi2EnterInitializationMode", (void **)&api->enter_initialization},
        {"fmi2ExitInitializationMode", (void **)&api->exit_initialization},
        {"fmi2SetReal", (void **)&api->set_real},
        {"fmi2GetReal", (void **)&api->get_real},
        {"fmi2DoStep", (void **)&api->do_step},
        {"fmi2GetFMUstate", (void **)&api->get_state},
        {"fmi2SetFMUstate", (void **)&api->set_state},
        {"fmi2FreeFMUstate", (void **)&api->free_state},
        {"fmi2SerializedFMUstateSize", (void **)&api->serialized_size},
        {"fmi2SerializeFMUstate", (void **)&api->serialize},
        {"fmi2DeSerializeFMUstate", (void **)&api->deserialize},
    };
    return load(library, symbols, sizeof symbols / sizeof symbols[0]);
}

static int load_fmi3(library_handle library, fmi3_api *api)
{
    const symbol symbols[] = {
        {"fmi3InstantiateCoSimulation", (void **)&api->instantiate},
        {"fmi3FreeInstance", (void **)&api->free_instance},
        {"fmi3EnterInitializationMode", (void **)&api->enter_initialization},
        {"fmi3ExitInitializationMode", (void **)&api->exit_initialization},
        {"fmi3SetFloat64", (void **)&api->set_float64},
        {"fmi3GetFloat64", (void **)&api->get_float64},
        {"fmi3DoStep", (void **)&api->do_step},
        {"fmi3GetFMUState", (void **)&api->get_state},
        {"fmi3SetFMUState", (void **)&api->set_state},
        {"fmi3FreeFMUState", (void **)&api->free_state},
        {"fmi3SerializedFMUStateSize", (void **)&api->serialized_size},
        {"fmi3SerializeFMUState", (void **)&api->serialize},
        {"fmi3DeserializeFMUState", (void **)&api->deserialize},
    };
    return load(library, symbols, sizeof symbols / sizeof symbols[0]);
}

/* The status printed when it is not fmi2OK; 1 to go on, 0 to end the run (Discard), -1 to fail. */
static int checked(const char *call, fmi2Status status)
{
    if (status != fmi2OK) {
        printf("status %s %d\n", call, (int)status);
    }
    return status == fmi2OK || status == fmi2Warning ? 1 : status == fmi2Discard ? 0 : -1;
}

/* The next argument of the script's line, or NULL (reported) when it has no more. */
static const char *argument(const char *call)
{
    const char *token = strtok(NULL, " \t\r\n");
    if (token == NULL) {
        fprintf(stderr, "%s: an argument is missing\n", call);
    }
    return token;
}

/* One instance of either version, and the calls of the script on it: each returns the call's
 * status through checked(), the name of the FMI function with it. */
typedef struct {
    int version; /* 2 or 3; 0 before instantiate */
    fmi2_api fmi2;
    fmi3_api fmi3;
    void *fmu;   /* fmi2Component or fmi3Instance */
    void *saved; /* the slot's FMU state */
} instance;

static int instantiate(instance *in, library_handle library, int version, const char *identifier,
                       const char *token, const char *resources)
{
    static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    if (version == 2 ? load_fmi2(library, &in->fmi2) : load_fmi3(library, &in->fmi3)) {
        return 2;
    }
    in->version = version;
    in->fmu = version == 2
                  ? (void *)in->fmi2.instantiate(identifier, fmi2CoSimulation, token, resources, &callbacks, fmi2False,
                                                 fmi2False)
                  : (void *)in->fmi3.instantiate(identifier, token, resources, false, false, false, false, NULL, 0,
                                                 NULL, log_message, NULL);
    if (in->fmu == NULL) {
        printf("status %s NULL\n", version == 2 ? "fmi2Instantiate" : "fmi3InstantiateCoSimulation");
        return 2;
    }
    return 0;
}

static int set(instance *in, fmi2ValueReference vr, double value)
{
    return in->version == 2 ? checked("fmi2SetReal", in->fmi2.set_real(in->fmu, &vr, 1, &value))
                            : checked("fmi3SetFloat64", (fmi2Status)in->fmi3.set_float64(in->fmu, &vr, 1, &value, 1));
}

static int initialize(instance *in, double start, double stop)
{
    int go_on;
    if (in->version == 3) {
        go_on = checked("fmi3EnterInitializationMode",
                        (fmi2Status)in->fmi3.enter_initialization(in->fmu, false, 0.0, start, true, stop));
        return go_on == 1 ? checked("fmi3ExitInitializationMode", (fmi2Status)in->fmi3.exit_initialization(in->fmu))
                          : go_on;
    }
    go_on = checked("fmi2SetupExperiment", in->fmi2.setup_experiment(in->fmu, fmi2False, 0.0, start, fmi2True, stop));
    go_on = go_on == 1 ? checked("fmi2EnterInitializationMode", in->fmi2.enter_initialization(in->fmu)) : go_on;
    return go_on == 1 ? checked("fmi2ExitInitializationMode", in->fmi2.exit_initialization(in->fmu)) : go_on;
}

static int step(instance *in, double t, double h)
{
    bool event = false, terminate = false, early = false;
    double reached = t;
    if (in->version == 2) {
        return checked("fmi2DoStep", in->fmi2.do_step(in->fmu, t, h, fmi2True));
    }
    return checked("fmi3DoStep",
                   (fmi2Status)in->fmi3.do_step(in->fmu, t, h, true, &event, &terminate, &early, &reached));
}

static int get(instance *in, const fmi2ValueReference *vrs, size_t n, double *values)
{
    return in->version == 2 ? checked("fmi2GetReal", in->fmi2.get_real(in->fmu, vrs, n, values))
                            : checked("fmi3GetFloat64", (fmi2Status)in->fmi3.get_float64(in->fmu, vrs, n, values, n));
}

static int free_saved(instance *in)
{
    if (in->saved == NULL) {
        return 1;
    }
    return in->version == 2 ? checked("fmi2FreeFMUstate", in->fmi2.free_state(in->fmu, (fmi2FMUstate *)&in->saved))
                            : checked("fmi3FreeFMUState",
                                      (fmi2Status)in->fmi3.free_state(in->fmu, (fmi3FMUState *)&in->saved));
}

static int save(instance *in)
{
    int go_on = free_saved(in);
    if (go_on != 1) {
        return go_on;
    }
    return in->version == 2 ? checked("fmi2GetFMUstate", in->fmi2.get_state(in->fmu, (fmi2FMUstate *)&in->saved))
                            : checked("fmi3GetFMUState",
                                      (fmi2Status)in->fmi3.get_state(in->fmu, (fmi3FMUState *)&in->saved));
}

static int serialize(instance *in)
{
    size_t size = 0;
    fmi2Byte *bytes = NULL;
    void *copy = NULL;
    const int fmi2 = in->version == 2;
    int go_on = fmi2 ? checked("fmi2SerializedFMUstateSize", in->fmi2.serialized_size(in->fmu, in->saved, &size))
                     : checked("fmi3SerializedFMUStateSize",
                               (fmi2Status)in->fmi3.serialized_size(in->fmu, in->saved, &size));
    if (go_on == 1 && (bytes = (fmi2Byte *)malloc(size)) == NULL) {
        return -1;
    }
    if (go_on == 1) {
        go_on = fmi2 ? checked("fmi2SerializeFMUstate", in->fmi2.serialize(in->fmu, in->saved, bytes, size))
                     : checked("fmi3SerializeFMUState",
                               (fmi2Status)in->fmi3.serialize(in->fmu, in->saved, (fmi3Byte *)bytes, size));
    }
    if (go_on == 1) {
        go_on = fmi2 ? checked("fmi2DeSerializeFMUstate",
                               in->fmi2.deserialize(in->fmu, bytes, size, (fmi2FMUstate *)&copy))
                     : checked("fmi3DeserializeFMUState",
                               (fmi2Status)in->fmi3.deserialize(in->fmu, (fmi3Byte *)bytes, size,
                                                                (fmi3FMUState *)&copy));
    }
    free(bytes);
    if (go_on == 1) {
        go_on = free_saved(in);
        in->saved = copy;
    }
    return go_on;
}

static int restore(instance *in)
{
    return in->version == 2 ? checked("fmi2SetFMUstate", in->fmi2.set_state(in->fmu, in->saved))
                            : checked("fmi3SetFMUState", (fmi2Status)in->fmi3.set_state(in->fmu, in->saved));
}

static void release(instance *in)
{
    if (in->fmu == NULL) {
        return;
    }
    free_saved(in);
    if (in->version == 2) {
        in->fmi2.free_instance(in->fmu);
    } else {
        in->fmi3.free_instance(in->fmu);
    }
}

static int run(library_handle library, FILE *script)
{
    char line[LINE_SIZE];
    instance in = {0, {0}, {0}, NULL, NULL};
    int go_on = 1;
    while (go_on == 1 && fgets(line, sizeof line, script) != NULL) {
        const char *call = strtok(line, " \t\r\n");
        if (call == NULL) {
            continue;
        }
        if (strcmp(call, "instantiate") == 0 || strcmp(call, "instantiate3") == 0) {
            const char *identifier = argument(call), *token = identifier ? argument(call) : NULL;
            const char *resources = token ? argument(call) : NULL;
            if (resources == NULL || instantiate(&in, library, call[11] == '3' ? 3 : 2, identifier, token, resources)) {
                release(&in);
                return 2;
            }
        } else if (in.fmu == NULL) {
            fprintf(stderr, "%s before instantiate\n", call);
            return 2;
        } else if (strcmp(call, "set") == 0) {
            const char *vr = argument(call), *value = vr ? argument(call) : NULL;
            if (value == NULL) {
                go_on = -1;
                break;
            }
            go_on = set(&in, (fmi2ValueReference)strtoul(vr, NULL, 10), strtod(value, NULL));
        } else if (strcmp(call, "init") == 0 || strcmp(call, "step") == 0) {
            const char *first = argument(call), *second = first ? argument(call) : NULL;
            if (second == NULL) {
                go_on = -1;
                break;
            }
            go_on = call[0] == 'i' ? initialize(&in, strtod(first, NULL), strtod(second, NULL))
                                   : step(&in, strtod(first, NULL), strtod(second, NULL));
        } else if (strcmp(call, "get") == 0) {
            fmi2ValueReference vrs[MAX_VALUES];
            double values[MAX_VALUES];
            size_t n = 0, i;
            const char *token;
            while (n < MAX_VALUES && (token = strtok(NULL, " \t\r\n")) != NULL) {
                vrs[n++] = (fmi2ValueReference)strtoul(token, NULL, 10);
            }
            go_on = get(&in, vrs, n, values);
            for (i = 0; go_on == 1 && i < n; ++i) {
                printf(i + 1 < n ? "%.17g " : "%.17g\n", values[i]);
            }
        } else if (strcmp(call, "save") == 0) {
            go_on = save(&in);
        } else if (strcmp(call, "serialize") == 0) {
            go_on = serialize(&in);
        } else if (strcmp(call, "restore") == 0) {
            go_on = restore(&in);
        } else {
            fprintf(stderr, "unknown call %s\n", call);
            go_on = -1;
        }
    }
    release(&in);
    return go_on < 0 ? 2 : 0;
}

int main(int argc, char **argv)
{
    library_handle library;
    FILE *script;
    int result;
    if (argc != 3) {
        fprintf(stderr, "usage: %s <binary> <script>\n", argv[0]);
        return 2;
    }
    library = open_library(argv[1]);
    if (library == NULL) {
        fprintf(stderr, "cannot load %s\n", argv[1]);
        return 2;
    }
    script = fopen(argv[2], "r");
    if (script == NULL) {
        fprintf(stderr, "cannot open %s\n", argv[2]);
        return 2;
    }
    result = run(library, script);
    fclose(script);
    fflush(stdout);
    return result;
}
