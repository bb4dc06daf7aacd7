/* Runs one script of FMI 2.0 Co-Simulation calls on one FMU binary and prints what it reads, so
 * that one model's binaries for two platforms can be compared call by call
 * (tests/test_win64.py): built for linux64 (dlopen) and cross-built for win64 (LoadLibrary, run
 * under wine) from this one file.
 *
 *     fmu_sequence_host <binary> <script>
 *
 * The script has one call per line:
 *     instantiate <modelIdentifier> <guid> <resource-uri>
 *     set <vr> <value>        fmi2SetReal of one value
 *     init <start> <stop>     fmi2SetupExperiment, fmi2EnterInitializationMode, fmi2ExitInitializationMode
 *     step <t> <h>            fmi2DoStep
 *     get <vr> ...            fmi2GetReal, the values printed on one line (%.17g)
 *     save                    fmi2GetFMUstate into the one slot (freeing the one there)
 *     serialize               the slot's state through fmi2SerializeFMUstate and
 *                             fmi2DeSerializeFMUstate into a new state, which replaces it
 *     restore                 fmi2SetFMUstate of the slot's state
 * A call's status other than fmi2OK is printed ("status <call> <code>"); fmi2Discard ends the run
 * there (exit code 0: a refusal is a result to compare too), fmi2Error and worse with exit code 2.
 * The FMU's log goes to stderr. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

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

static int load(library_handle library, fmi2_api *api)
{
    struct {
        const char *name;
        void **slot;
    } functions[] = {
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
    size_t i;
    for (i = 0; i < sizeof functions / sizeof functions[0]; ++i) {
        void *symbol = library_symbol(library, functions[i].name);
        if (symbol == NULL) {
            fprintf(stderr, "the binary has no %s\n", functions[i].name);
            return 1;
        }
        memcpy(functions[i].slot, &symbol, sizeof symbol); /* object to function pointer, as dlsym's users do */
    }
    return 0;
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

static int run(const fmi2_api *api, FILE *script)
{
    static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    char line[LINE_SIZE];
    fmi2Component fmu = NULL;
    fmi2FMUstate saved = NULL;
    int go_on = 1;
    while (go_on == 1 && fgets(line, sizeof line, script) != NULL) {
        const char *call = strtok(line, " \t\r\n");
        if (call == NULL) {
            continue;
        }
        if (strcmp(call, "instantiate") == 0) {
            const char *identifier = argument(call), *guid = identifier ? argument(call) : NULL;
            const char *resources = guid ? argument(call) : NULL;
            if (resources == NULL) {
                return 2;
            }
            fmu = api->instantiate(identifier, fmi2CoSimulation, guid, resources, &callbacks, fmi2False, fmi2False);
            if (fmu == NULL) {
                printf("status fmi2Instantiate NULL\n");
                return 2;
            }
        } else if (fmu == NULL) {
            fprintf(stderr, "%s before instantiate\n", call);
            return 2;
        } else if (strcmp(call, "set") == 0) {
            const char *vr = argument(call), *value = vr ? argument(call) : NULL;
            fmi2ValueReference reference;
            fmi2Real real;
            if (value == NULL) {
                return 2;
            }
            reference = (fmi2ValueReference)strtoul(vr, NULL, 10);
            real = strtod(value, NULL);
            go_on = checked("fmi2SetReal", api->set_real(fmu, &reference, 1, &real));
        } else if (strcmp(call, "init") == 0 || strcmp(call, "step") == 0) {
            const char *first = argument(call), *second = first ? argument(call) : NULL;
            fmi2Real a, b;
            if (second == NULL) {
                return 2;
            }
            a = strtod(first, NULL);
            b = strtod(second, NULL);
            if (call[0] == 'i') {
                go_on = checked("fmi2SetupExperiment", api->setup_experiment(fmu, fmi2False, 0.0, a, fmi2True, b));
                go_on = go_on == 1 ? checked("fmi2EnterInitializationMode", api->enter_initialization(fmu)) : go_on;
                go_on = go_on == 1 ? checked("fmi2ExitInitializationMode", api->exit_initialization(fmu)) : go_on;
            } else {
                go_on = checked("fmi2DoStep", api->do_step(fmu, a, b, fmi2True));
            }
        } else if (strcmp(call, "get") == 0) {
            fmi2ValueReference vrs[MAX_VALUES];
            fmi2Real values[MAX_VALUES];
            size_t n = 0, i;
            const char *token;
            while (n < MAX_VALUES && (token = strtok(NULL, " \t\r\n")) != NULL) {
                vrs[n++] = (fmi2ValueReference)strtoul(token, NULL, 10);
            }
            go_on = checked("fmi2GetReal", api->get_real(fmu, vrs, n, values));
            for (i = 0; go_on == 1 && i < n; ++i) {
                printf(i + 1 < n ? "%.17g " : "%.17g\n", values[i]);
            }
        } else if (strcmp(call, "save") == 0) {
            if (saved != NULL) {
                go_on = checked("fmi2FreeFMUstate", api->free_state(fmu, &saved));
            }
            go_on = go_on == 1 ? checked("fmi2GetFMUstate", api->get_state(fmu, &saved)) : go_on;
        } else if (strcmp(call, "serialize") == 0) {
            size_t size = 0;
            fmi2Byte *bytes = NULL;
            fmi2FMUstate copy = NULL;
            go_on = checked("fmi2SerializedFMUstateSize", api->serialized_size(fmu, saved, &size));
            if (go_on == 1 && (bytes = (fmi2Byte *)malloc(size)) == NULL) {
                return 2;
            }
            go_on = go_on == 1 ? checked("fmi2SerializeFMUstate", api->serialize(fmu, saved, bytes, size)) : go_on;
            go_on = go_on == 1 ? checked("fmi2DeSerializeFMUstate", api->deserialize(fmu, bytes, size, &copy)) : go_on;
            go_on = go_on == 1 ? checked("fmi2FreeFMUstate", api->free_state(fmu, &saved)) : go_on;
            free(bytes);
            saved = copy;
        } else if (strcmp(call, "restore") == 0) {
            go_on = checked("fmi2SetFMUstate", api->set_state(fmu, saved));
        } else {
            fprintf(stderr, "unknown call %s\n", call);
            return 2;
        }
    }
    if (fmu != NULL) {
        if (saved != NULL) {
            api->free_state(fmu, &saved);
        }
        api->free_instance(fmu);
    }
    return go_on < 0 ? 2 : 0;
}

int main(int argc, char **argv)
{
    library_handle library;
    fmi2_api api;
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
    if (load(library, &api) != 0) {
        return 2;
    }
    script = fopen(argv[2], "r");
    if (script == NULL) {
        fprintf(stderr, "cannot open %s\n", argv[2]);
        return 2;
    }
    result = run(&api, script);
    fclose(script);
    fflush(stdout);
    return result;
}
