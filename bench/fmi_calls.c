/* Benchmark host for bench/fmi_calls.py (not part of any FMU): the FMI calls a co-simulation master
 * makes on one Co-Simulation FMU every macro step, timed one by one in C (no Python between them):
 * fmi2SetReal of its inputs, fmi2SetRealInputDerivatives of the ramped ones, fmi2DoStep,
 * fmi2GetReal of its outputs and fmi2GetRealOutputDerivatives of the ramped ones, in the order
 * cosim's C step loop (fmus/common/coupling.c) makes them.
 *
 *     fmi_calls BINARY GUID RESOURCE_URI STEPS DT INPUTS OUTPUTS INPUT_RATES OUTPUT_RATES [FILE]
 *
 * INPUTS .. OUTPUT_RATES: comma-separated value references ("-" for none). The inputs are set to
 * their values after initialization, their rates to 0; with FILE (text, one row of input values
 * per step) they follow its rows instead. Prints per call the median and the mean over the steps
 * in nanoseconds, and the clock's own cost per reading. */
#define _POSIX_C_SOURCE 199309L
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2FunctionTypes.h"

#define MAX_REFS 256

enum { CALL_SET, CALL_SET_RATES, CALL_STEP, CALL_GET, CALL_GET_RATES, CALLS };
static const char *const call_names[CALLS] = {"fmi2SetReal", "fmi2SetRealInputDerivatives", "fmi2DoStep",
                                              "fmi2GetReal", "fmi2GetRealOutputDerivatives"};

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    (void)env, (void)category;
    if (status > fmi2OK) {
        va_list args;
        va_start(args, message);
        fprintf(stderr, "%s: ", name);
        vfprintf(stderr, message, args);
        fputc('\n', stderr);
        va_end(args);
    }
}

static size_t parse_refs(const char *text, fmi2ValueReference *refs)
{
    size_t n = 0;
    const char *cursor = text;
    if (strcmp(text, "-") == 0) {
        return 0;
    }
    while (*cursor != '\0' && n < MAX_REFS) {
        char *end;
        refs[n++] = (fmi2ValueReference)strtoul(cursor, &end, 10);
        cursor = *end == ',' ? end + 1 : end;
        if (end == cursor && *end != '\0') {
            break;
        }
    }
    return n;
}

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int by_value(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

#define LOAD(name)                                                                                  \
    name##TYPE *name = (name##TYPE *)dlsym(library, #name);                                         \
    if (name == NULL) {                                                                             \
        fprintf(stderr, "fmi_calls: %s is missing\n", #name);                                       \
        return 2;                                                                                   \
    }

int main(int argc, char **argv)
{
    fmi2ValueReference inputs[MAX_REFS], outputs[MAX_REFS], input_rates[MAX_REFS], output_rates[MAX_REFS];
    double input_values[MAX_REFS], output_values[MAX_REFS], zero_rates[MAX_REFS], rate_values[MAX_REFS];
    fmi2Integer orders[MAX_REFS];
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    size_t n_in, n_out, n_in_rates, n_out_rates, i;
    long steps, k;
    double dt, *seconds[CALLS], clock_cost;
    void *library;
    fmi2Component c;
    FILE *rows = NULL;
    int call;

    if (argc < 10) {
        fprintf(stderr, "usage: %s BINARY GUID RESOURCE_URI STEPS DT INPUTS OUTPUTS INPUT_RATES OUTPUT_RATES [FILE]\n",
                argv[0]);
        return 2;
    }
    library = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (library == NULL) {
        fprintf(stderr, "fmi_calls: %s\n", dlerror());
        return 2;
    }
    steps = atol(argv[4]);
    dt = atof(argv[5]);
    n_in = parse_refs(argv[6], inputs);
    n_out = parse_refs(argv[7], outputs);
    n_in_rates = parse_refs(argv[8], input_rates);
    n_out_rates = parse_refs(argv[9], output_rates);
    if (argc > 10 && (rows = fopen(argv[10], "r")) == NULL) {
        fprintf(stderr, "fmi_calls: cannot read %s\n", argv[10]);
        return 2;
    }
    {
        LOAD(fmi2Instantiate)
        LOAD(fmi2SetupExperiment)
        LOAD(fmi2EnterInitializationMode)
        LOAD(fmi2ExitInitializationMode)
        LOAD(fmi2SetReal)
        LOAD(fmi2GetReal)
        LOAD(fmi2SetRealInputDerivatives)
        LOAD(fmi2GetRealOutputDerivatives)
        LOAD(fmi2DoStep)
        LOAD(fmi2FreeInstance)
        c = fmi2Instantiate("bench", fmi2CoSimulation, argv[2], argv[3], &callbacks, fmi2False, fmi2False);
        if (c == NULL || fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) > fmi2Warning ||
            fmi2EnterInitializationMode(c) > fmi2Warning || fmi2ExitInitializationMode(c) > fmi2Warning ||
            fmi2GetReal(c, inputs, n_in, input_values) > fmi2Warning) {
            fprintf(stderr, "fmi_calls: the FMU does not initialize\n");
            return 1;
        }
        for (i = 0; i < MAX_REFS; i++) {
            orders[i] = 1;
            zero_rates[i] = 0.0;
        }
        for (call = 0; call < CALLS; call++) {
            seconds[call] = calloc((size_t)steps, sizeof(double));
        }
        for (k = 0; k < steps; k++) {
            double begin;
            int status = 0;
            for (i = 0; rows != NULL && i < n_in; i++) {
                if (fscanf(rows, "%lf", &input_values[i]) != 1) {
                    fprintf(stderr, "fmi_calls: input row %ld is short\n", k);
                    return 2;
                }
            }
            begin = now();
            status |= fmi2SetReal(c, inputs, n_in, input_values) > fmi2Warning;
            seconds[CALL_SET][k] = now() - begin;
            if (n_in_rates > 0) {
                begin = now();
                status |= fmi2SetRealInputDerivatives(c, input_rates, n_in_rates, orders, zero_rates) > fmi2Warning;
                seconds[CALL_SET_RATES][k] = now() - begin;
            }
            begin = now();
            status |= fmi2DoStep(c, (double)k * dt, dt, fmi2True) > fmi2Warning;
            seconds[CALL_STEP][k] = now() - begin;
            begin = now();
            status |= fmi2GetReal(c, outputs, n_out, output_values) > fmi2Warning;
            seconds[CALL_GET][k] = now() - begin;
            if (n_out_rates > 0) {
                begin = now();
                status |= fmi2GetRealOutputDerivatives(c, output_rates, n_out_rates, orders, rate_values) > fmi2Warning;
                seconds[CALL_GET_RATES][k] = now() - begin;
            }
            if (status) {
                fprintf(stderr, "fmi_calls: a call failed at step %ld\n", k);
                return 1;
            }
        }
        fmi2FreeInstance(c);
    }
    {
        double begin = now(), sink = 0.0;
        for (k = 0; k < 100000; k++) {
            sink += now();
        }
        clock_cost = (now() - begin) / 100000.0 + 0.0 * sink;
    }
    printf("clock %.1f\n", 1e9 * clock_cost);
    for (call = 0; call < CALLS; call++) {
        double sum = 0.0;
        for (k = 0; k < steps; k++) {
            sum += seconds[call][k];
        }
        qsort(seconds[call], (size_t)steps, sizeof(double), by_value);
        printf("%s %.1f %.1f\n", call_names[call], 1e9 * seconds[call][steps / 2], 1e9 * sum / (double)steps);
        free(seconds[call]);
    }
    if (rows != NULL) {
        fclose(rows);
    }
    return 0;
}
