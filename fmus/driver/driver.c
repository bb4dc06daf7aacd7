/* The C driver: the floor against which the master's own cost is measured (bench/master.py). It runs
 * a co-simulation the master has set up (cosim.driver writes what it set: the FMUs, their start
 * values, the connections, the coupled FMUs' links, the records) with the same FMI calls as the
 * master makes per macro step, and no Python: the coupled FMUs through the master's own step loop
 * (coupling.h, the same shared library), the sampled FMUs and the records as cosim.master.run does
 * them. An FMU without inputs (the plan's player) is replaced by its outputs, recorded at the
 * sample instants, which the driver gives where the master gives that FMU's outputs.
 *
 *     excavator_driver <input file> <records file>
 *
 * The records file gets every record row (the records' values, in the input's order) as doubles;
 * stdout one line, "loop_s <seconds>": the wall time of the run's loop, the span cosim.master.run
 * reports as wall_time (everything from the first macro step to the last record).
 */
#define _POSIX_C_SOURCE 200809L

#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "coupling.h"

#define NAME_LENGTH 4096
#define RECORDED (-1) /* the source of a value that comes from the recording */

typedef struct {
    char name[NAME_LENGTH];
    void *library;
    fmi2Component component;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup_experiment;
    fmi2EnterInitializationModeTYPE *enter_initialization;
    fmi2ExitInitializationModeTYPE *exit_initialization;
    fmi2TerminateTYPE *terminate;
    fmi2GetRealTYPE *get_real;
    fmi2SetRealTYPE *set_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2DoStepTYPE *do_step;
    fmi2GetRealOutputDerivativesTYPE *get_derivatives;
    fmi2SetRealInputDerivativesTYPE *set_derivatives;
} fmu;

/* A sampled FMU's input link: from an FMU (source >= 0) or from the recording's columns. */
typedef struct {
    int source, target;
    size_t count;
    fmi2ValueReference *source_refs; /* the recording's columns when source is RECORDED */
    fmi2ValueReference *target_refs;
    double *values;
} sampled_link;

/* One connection, for the propagation at initialization (cosim.master.CoSimulation._propagate). */
typedef struct {
    int source, target;
    fmi2ValueReference source_ref, target_ref;
    int given;
    double value;
} connection;

typedef struct {
    int instance;
    size_t count;
    fmi2ValueReference *refs;
} record;

typedef struct {
    long steps, sample_multiple, record_every;
    double macro_step, start_time;
    size_t fmu_count, recorded_rows, recorded_columns, connection_count, sampled_count, sampled_link_count;
    size_t record_count, record_width;
    fmu *fmus;
    double *recorded; /* recorded_rows x recorded_columns: the outputs at sample instant r */
    connection *connections;
    int *sampled;
    sampled_link *sampled_links;
    record *records;
    coupling_run run;
    coupling_stage *stages;
    coupling_link *links;
    fmi2CallbackFunctions callbacks;
} driver;

static void die(const char *format, ...)
{
    va_list arguments;
    va_start(arguments, format);
    fputs("excavator_driver: ", stderr);
    vfprintf(stderr, format, arguments);
    fputc('\n', stderr);
    va_end(arguments);
    exit(1);
}

static void *allocated(size_t count, size_t size)
{
    void *memory = calloc(count ? count : 1, size);
    if (!memory) {
        die("out of memory");
    }
    return memory;
}

static void logger(fmi2ComponentEnvironment environment, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)environment;
    fprintf(stderr, "[%s %d %s] %s\n", instance, (int)status, category, message);
}

/* -- the input file ---------------------------------------------------------------------------- */

static void expect(FILE *input, const char *keyword)
{
    char word[64];
    if (fscanf(input, "%63s", word) != 1 || strcmp(word, keyword) != 0) {
        die("the input file: expected '%s'", keyword);
    }
}

static long read_long(FILE *input)
{
    long value;
    if (fscanf(input, "%ld", &value) != 1) {
        die("the input file: expected an integer");
    }
    return value;
}

static size_t read_count(FILE *input)
{
    long value = read_long(input);
    if (value < 0) {
        die("the input file: a negative count");
    }
    return (size_t)value;
}

static double read_double(FILE *input)
{
    char text[64];
    char *end;
    if (fscanf(input, "%63s", text) != 1) {
        die("the input file: expected a number");
    }
    double value = strtod(text, &end); /* strtod reads Python's repr exactly, inf and nan too */
    if (*end) {
        die("the input file: %s is not a number", text);
    }
    return value;
}

static int read_instance(FILE *input, const driver *d, int recorded_allowed)
{
    long index = read_long(input);
    if ((index == RECORDED && recorded_allowed) || (index >= 0 && (size_t)index < d->fmu_count)) {
        return (int)index;
    }
    die("the input file: no instance %ld", index);
    return 0;
}

static void *symbol(fmu *f, const char *name)
{
    void *address = dlsym(f->library, name);
    if (!address) {
        die("%s: no %s in its binary", f->name, name);
    }
    return address;
}

/* The FMI functions by name; memcpy since ISO C has no cast from an object pointer to a function's. */
#define BIND(f, field, name)                                   \
    do {                                                       \
        void *address_ = symbol(f, name);                      \
        memcpy(&(f)->field, &address_, sizeof(address_));      \
    } while (0)

static void load(fmu *f, const char *binary, const char *guid, const char *resources,
                 const fmi2CallbackFunctions *callbacks)
{
    f->library = dlopen(binary, RTLD_NOW | RTLD_LOCAL);
    if (!f->library) {
        die("%s: %s", f->name, dlerror());
    }
    fmi2InstantiateTYPE *instantiate;
    void *address = symbol(f, "fmi2Instantiate");
    memcpy(&instantiate, &address, sizeof(address));
    BIND(f, free_instance, "fmi2FreeInstance");
    BIND(f, setup_experiment, "fmi2SetupExperiment");
    BIND(f, enter_initialization, "fmi2EnterInitializationMode");
    BIND(f, exit_initialization, "fmi2ExitInitializationMode");
    BIND(f, terminate, "fmi2Terminate");
    BIND(f, get_real, "fmi2GetReal");
    BIND(f, set_real, "fmi2SetReal");
    BIND(f, set_integer, "fmi2SetInteger");
    BIND(f, do_step, "fmi2DoStep");
    BIND(f, get_derivatives, "fmi2GetRealOutputDerivatives");
    BIND(f, set_derivatives, "fmi2SetRealInputDerivatives");
    /* as cosim.fmi2.Slave: not visible, logging off */
    f->component = instantiate(f->name, fmi2CoSimulation, guid, resources, callbacks, fmi2False, fmi2False);
    if (!f->component) {
        die("%s: fmi2Instantiate failed", f->name);
    }
}

static fmi2ValueReference *read_refs(FILE *input, size_t count)
{
    fmi2ValueReference *refs = allocated(count, sizeof(*refs));
    for (size_t j = 0; j < count; ++j) {
        refs[j] = (fmi2ValueReference)read_count(input);
    }
    return refs;
}

static void check(const driver *d, int instance, const char *function, fmi2Status status, double t)
{
    if (status > fmi2Warning) {
        die("%s: %s returned %d at t = %.17g s", d->fmus[instance].name, function, (int)status, t);
    }
}

static void check_finite(const driver *d, int instance, const double *values, size_t count, double t)
{
    for (size_t j = 0; j < count; ++j) {
        if (!isfinite(values[j])) {
            die("%s: fmi2GetReal gave %g, which is not finite, at t = %.17g s", d->fmus[instance].name, values[j], t);
        }
    }
}

/* Set-up as the master does it: every FMU instantiated, its start values set after
 * fmi2SetupExperiment; then all enter Initialization Mode. */
static void read_set_up(FILE *input, driver *d)
{
    expect(input, "excavator_driver");
    if (read_long(input) != 1) {
        die("the input file: not version 1");
    }
    expect(input, "run");
    d->steps = read_long(input);
    d->macro_step = read_double(input);
    d->start_time = read_double(input);
    d->sample_multiple = read_long(input);
    d->record_every = read_long(input);
    if (d->steps < 1 || d->sample_multiple < 1 || d->record_every < 1) {
        die("the input file: steps, the sample multiple and the record interval must be positive");
    }
    expect(input, "scheme");
    d->run.jacobi = (int)read_long(input);
    d->run.extrapolate = (int)read_long(input);
    d->run.interpolate = (int)read_long(input);
    d->run.weights[0] = read_double(input);
    d->run.weights[1] = read_double(input);

    expect(input, "instances");
    d->fmu_count = read_count(input);
    d->fmus = allocated(d->fmu_count, sizeof(*d->fmus));
    for (size_t i = 0; i < d->fmu_count; ++i) {
        char binary[NAME_LENGTH], guid[NAME_LENGTH], resources[NAME_LENGTH];
        if (fscanf(input, "%4095s %4095s %4095s %4095s", d->fmus[i].name, binary, guid, resources) != 4) {
            die("the input file: expected an instance's name, binary, GUID and resources");
        }
        load(&d->fmus[i], binary, guid, resources, &d->callbacks);
        check(d, (int)i, "fmi2SetupExperiment",
              d->fmus[i].setup_experiment(d->fmus[i].component, fmi2False, 0.0, d->start_time, fmi2False, 0.0),
              d->start_time);
    }

    expect(input, "starts");
    size_t starts = read_count(input);
    for (size_t s = 0; s < starts; ++s) {
        int instance = read_instance(input, d, 0);
        char type[8];
        if (fscanf(input, "%7s", type) != 1) {
            die("the input file: expected a start value's type");
        }
        fmi2ValueReference ref = (fmi2ValueReference)read_count(input);
        fmu *f = &d->fmus[instance];
        if (strcmp(type, "Real") == 0) {
            fmi2Real value = read_double(input);
            check(d, instance, "fmi2SetReal", f->set_real(f->component, &ref, 1, &value), d->start_time);
        } else if (strcmp(type, "Integer") == 0) {
            fmi2Integer value = (fmi2Integer)read_long(input);
            check(d, instance, "fmi2SetInteger", f->set_integer(f->component, &ref, 1, &value), d->start_time);
        } else {
            die("the input file: a start value of type %s", type);
        }
    }
    for (size_t i = 0; i < d->fmu_count; ++i) {
        check(d, (int)i, "fmi2EnterInitializationMode", d->fmus[i].enter_initialization(d->fmus[i].component),
              d->start_time);
    }

    expect(input, "recorded");
    d->recorded_rows = read_count(input);
    d->recorded_columns = read_count(input);
    d->recorded = allocated(d->recorded_rows * d->recorded_columns, sizeof(double));
    for (size_t j = 0; j < d->recorded_rows * d->recorded_columns; ++j) {
        d->recorded[j] = read_double(input);
    }
    if ((long)d->recorded_rows < (d->steps + d->sample_multiple - 1) / d->sample_multiple) {
        die("the input file: fewer recorded rows than sample instants");
    }

    expect(input, "connections");
    d->connection_count = read_count(input);
    d->connections = allocated(d->connection_count, sizeof(*d->connections));
    for (size_t c = 0; c < d->connection_count; ++c) {
        connection *n = &d->connections[c];
        n->source = read_instance(input, d, 1);
        n->source_ref = (fmi2ValueReference)read_count(input);
        n->target = read_instance(input, d, 0);
        n->target_ref = (fmi2ValueReference)read_count(input);
        if (n->source == RECORDED && n->source_ref >= d->recorded_columns) {
            die("the input file: no recorded column %u", (unsigned)n->source_ref);
        }
    }
}

/* Every connection again and again until no value changes (cosim.master.CoSimulation._propagate),
 * then every FMU leaves Initialization Mode. */
static void initialize(driver *d)
{
    double t0 = d->start_time;
    int settled = 0;
    for (size_t pass = 0; pass < d->fmu_count + 2 && !settled; ++pass) {
        settled = 1;
        for (size_t c = 0; c < d->connection_count; ++c) {
            connection *n = &d->connections[c];
            double value;
            if (n->source == RECORDED) {
                value = d->recorded[n->source_ref];
            } else {
                fmu *source = &d->fmus[n->source];
                check(d, n->source, "fmi2GetReal", source->get_real(source->component, &n->source_ref, 1, &value), t0);
                check_finite(d, n->source, &value, 1, t0);
            }
            if (!n->given || n->value != value) {
                fmu *target = &d->fmus[n->target];
                check(d, n->target, "fmi2SetReal", target->set_real(target->component, &n->target_ref, 1, &value), t0);
                n->given = 1;
                n->value = value;
                settled = 0;
            }
        }
    }
    if (!settled) {
        die("the initialization does not settle");
    }
    for (size_t i = 0; i < d->fmu_count; ++i) {
        check(d, (int)i, "fmi2ExitInitializationMode", d->fmus[i].exit_initialization(d->fmus[i].component), t0);
    }
}

static void read_links(FILE *input, driver *d)
{
    expect(input, "sampled");
    d->sampled_count = read_count(input);
    d->sampled = allocated(d->sampled_count, sizeof(*d->sampled));
    for (size_t s = 0; s < d->sampled_count; ++s) {
        d->sampled[s] = read_instance(input, d, 0);
    }
    expect(input, "sampled_links");
    d->sampled_link_count = read_count(input);
    d->sampled_links = allocated(d->sampled_link_count, sizeof(*d->sampled_links));
    for (size_t l = 0; l < d->sampled_link_count; ++l) {
        sampled_link *link = &d->sampled_links[l];
        link->source = read_instance(input, d, 1);
        link->target = read_instance(input, d, 0);
        link->count = read_count(input);
        link->source_refs = read_refs(input, link->count);
        link->target_refs = read_refs(input, link->count);
        link->values = allocated(link->count, sizeof(double));
        for (size_t j = 0; j < link->count && link->source == RECORDED; ++j) {
            if (link->source_refs[j] >= d->recorded_columns) {
                die("the input file: no recorded column %u", (unsigned)link->source_refs[j]);
            }
        }
    }

    expect(input, "stages");
    d->run.stage_count = read_count(input);
    d->stages = allocated(d->run.stage_count, sizeof(*d->stages));
    size_t capacity = 0, width = 0;
    coupling_link *links = NULL;
    for (size_t s = 0; s < d->run.stage_count; ++s) {
        int instance = read_instance(input, d, 0);
        size_t count = read_count(input);
        d->stages[s] = (coupling_stage){d->fmus[instance].component, d->fmus[instance].do_step, capacity, count};
        coupling_link *grown = realloc(links, (capacity + count + 1) * sizeof(*links));
        if (!grown) {
            die("out of memory");
        }
        links = grown;
        for (size_t l = capacity; l < capacity + count; ++l) {
            fmu *source = &d->fmus[read_instance(input, d, 0)], *target = &d->fmus[read_instance(input, d, 0)];
            size_t values = read_count(input), column = read_count(input);
            int lagging = (int)read_long(input), ramped = (int)read_long(input);
            fmi2ValueReference *source_refs = read_refs(input, values), *target_refs = read_refs(input, values);
            links[l] = (coupling_link){source->component, source->get_real, source_refs, target->component,
                                       target->set_real, target_refs, values, column, lagging,
                                       source->get_derivatives, target->set_derivatives, ramped};
            width = column + values > width ? column + values : width;
        }
        capacity += count;
    }
    d->links = links;

    expect(input, "records");
    d->record_count = read_count(input);
    d->records = allocated(d->record_count, sizeof(*d->records));
    d->record_width = 0;
    for (size_t r = 0; r < d->record_count; ++r) {
        d->records[r].instance = read_instance(input, d, 0);
        d->records[r].count = read_count(input);
        d->records[r].refs = read_refs(input, d->records[r].count);
        d->record_width += d->records[r].count;
    }

    /* the buffers the master allocates before its loop */
    size_t rows = (size_t)d->steps + 1;
    fmi2Integer *orders = allocated(width, sizeof(*orders));
    for (size_t j = 0; j < width; ++j) {
        orders[j] = 1;
    }
    d->run.stages = d->stages;
    d->run.links = d->links;
    d->run.start_time = d->start_time;
    d->run.macro_step = d->macro_step;
    d->run.history = allocated(rows * width, sizeof(double));
    d->run.width = width;
    d->run.scratch = allocated(width, sizeof(double));
    d->run.slopes = d->run.interpolate ? allocated(rows * width, sizeof(double)) : NULL;
    d->run.orders = orders;
}

/* -- the run (cosim.master.CoSimulation.run) ----------------------------------------------------- */

static void take_records(const driver *d, double *row, double t)
{
    for (size_t r = 0; r < d->record_count; ++r) {
        const record *rec = &d->records[r];
        const fmu *f = &d->fmus[rec->instance];
        check(d, rec->instance, "fmi2GetReal", f->get_real(f->component, rec->refs, rec->count, row), t);
        check_finite(d, rec->instance, row, rec->count, t);
        row += rec->count;
    }
}

static void sample(const driver *d, long k, double t)
{
    const double *recorded = d->recorded + (size_t)(k / d->sample_multiple) * d->recorded_columns;
    for (size_t l = 0; l < d->sampled_link_count; ++l) {
        const sampled_link *link = &d->sampled_links[l];
        if (link->source == RECORDED) {
            for (size_t j = 0; j < link->count; ++j) {
                link->values[j] = recorded[link->source_refs[j]];
            }
        } else {
            const fmu *source = &d->fmus[link->source];
            check(d, link->source, "fmi2GetReal",
                  source->get_real(source->component, link->source_refs, link->count, link->values), t);
            check_finite(d, link->source, link->values, link->count, t);
        }
        const fmu *target = &d->fmus[link->target];
        check(d, link->target, "fmi2SetReal",
              target->set_real(target->component, link->target_refs, link->count, link->values), t);
    }
    for (size_t s = 0; s < d->sampled_count; ++s) {
        const fmu *f = &d->fmus[d->sampled[s]];
        check(d, d->sampled[s], "fmi2DoStep",
              f->do_step(f->component, t, (double)d->sample_multiple * d->macro_step, fmi2True), t);
    }
}

static void coupled(driver *d, int status)
{
    if (status) {
        const coupling_failure *failure = &d->run.failure;
        die("the step loop: function %d of stage %d (link %d) gave status %d at step %ld", failure->function,
            failure->stage, failure->link, failure->status, failure->step);
    }
}

static long smallest(long a, long b)
{
    return a < b ? a : b;
}

static double run(driver *d, double *table)
{
    long steps = d->steps, multiple = d->sample_multiple, every = d->record_every;
    struct timespec started, ended;
    clock_gettime(CLOCK_MONOTONIC, &started);
    long k = 0;
    for (;;) {
        double t = d->start_time + (double)k * d->macro_step;
        if (k % every == 0) {
            take_records(d, table + (size_t)(k / every) * d->record_width, t);
        }
        if (k == steps) {
            coupled(d, coupling_read(&d->run, k));
            break;
        }
        if (k % multiple == 0) {
            sample(d, k, t);
        }
        long following = smallest(steps, smallest((k / multiple + 1) * multiple, (k / every + 1) * every));
        coupled(d, coupling_steps(&d->run, k, following));
        k = following;
    }
    clock_gettime(CLOCK_MONOTONIC, &ended);
    return (double)(ended.tv_sec - started.tv_sec) + 1e-9 * (double)(ended.tv_nsec - started.tv_nsec);
}

int main(int argc, char **argv)
{
    if (argc != 3) {
        fprintf(stderr, "usage: %s <input file> <records file>\n", argv[0]);
        return 2;
    }
    driver d;
    memset(&d, 0, sizeof(d));
    d.callbacks = (fmi2CallbackFunctions){logger, calloc, free, NULL, NULL};
    FILE *input = fopen(argv[1], "r");
    if (!input) {
        die("cannot open %s", argv[1]);
    }
    read_set_up(input, &d);
    initialize(&d);
    read_links(input, &d);
    fclose(input);

    size_t rows = (size_t)(d.steps / d.record_every) + 1;
    double *table = allocated(rows * d.record_width, sizeof(double));
    double loop = run(&d, table);

    FILE *output = fopen(argv[2], "wb");
    if (!output || fwrite(table, sizeof(double), rows * d.record_width, output) != rows * d.record_width
        || fclose(output) != 0) {
        die("cannot write %s", argv[2]);
    }
    printf("loop_s %.9f\n", loop);
    for (size_t i = 0; i < d.fmu_count; ++i) {
        d.fmus[i].terminate(d.fmus[i].component);
        d.fmus[i].free_instance(d.fmus[i].component);
        dlclose(d.fmus[i].library);
    }
    return 0;
}
