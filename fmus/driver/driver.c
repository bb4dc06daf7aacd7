/* The C driver: the floor against which the master's own cost is measured (bench/master.py). It runs
 * a co-simulation the master has set up (cosim.driver writes what it set: the FMUs, their start
 * values, the connections, the sampled and the coupled FMUs' links, the records) with the master's
 * FMI calls and no Python: the run through the master's own step loop (coupling.h, the same shared
 * library), in one call. The FMU without inputs that plays the plan is replaced by a player of its
 * outputs, recorded by the master at the sample instants: its fmi2GetReal gives the recorded row
 * (value reference j: column j), its fmi2DoStep moves to the next row.
 *
 *     excavator_driver <input file> <records file>
 *
 * The records file gets the table of records (a row per record instant, the records side by side)
 * as doubles; stdout one line, "loop_s <seconds> <CPU seconds>": the wall time of the run's loop,
 * the span cosim.master.run reports as wall_time (from the first macro step to the last record),
 * and the process's CPU time in it (which a loaded machine's other jobs change less).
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

/* The recorded plan: recorded rows x columns values, row r the outputs at the r-th sample instant. */
typedef struct {
    const double *values;
    size_t rows, columns, row;
} player;

/* One connection, for the propagation at initialization (cosim.master.CoSimulation._propagate). */
typedef struct {
    fmu *source, *target;
    fmi2ValueReference source_ref, target_ref;
    int given;
    double value;
} connection;

typedef struct {
    long steps;
    size_t fmu_count, connection_count;
    fmu *fmus;
    player plan;
    connection *connections;
    coupling_run run;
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

/* -- the recorded plan's player: the FMI calls the run makes of the plan's FMU ----------------------- */

static fmi2Status player_get(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    const player *p = component;
    if (p->row >= p->rows) {
        return fmi2Error;
    }
    for (size_t j = 0; j < nvr; ++j) {
        if (vr[j] >= p->columns) {
            return fmi2Error;
        }
        value[j] = p->values[p->row * p->columns + vr[j]];
    }
    return fmi2OK;
}

static fmi2Status player_step(fmi2Component component, fmi2Real t, fmi2Real h, fmi2Boolean no_state_before)
{
    player *p = component;
    (void)t;
    (void)h;
    (void)no_state_before;
    p->row += 1;
    return fmi2OK;
}

static fmi2Status player_setup(fmi2Component component, fmi2Boolean tolerance_defined, fmi2Real tolerance,
                               fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop)
{
    (void)component;
    (void)tolerance_defined;
    (void)tolerance;
    (void)start;
    (void)stop_defined;
    (void)stop;
    return fmi2OK;
}

static fmi2Status player_mode(fmi2Component component)
{
    (void)component;
    return fmi2OK;
}

static void player_free(fmi2Component component)
{
    (void)component;
}

static void play(fmu *f, player *p)
{
    f->component = p;
    f->get_real = player_get;
    f->do_step = player_step;
    f->setup_experiment = player_setup;
    f->enter_initialization = player_mode;
    f->exit_initialization = player_mode;
    f->terminate = player_mode;
    f->free_instance = player_free;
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
    double value = strtod(text, &end); /* strtod reads Python's repr exactly */
    if (*end) {
        die("the input file: %s is not a number", text);
    }
    return value;
}

static fmu *read_fmu(FILE *input, const driver *d)
{
    size_t index = read_count(input);
    if (index >= d->fmu_count) {
        die("the input file: no instance %zu", index);
    }
    return &d->fmus[index];
}

static fmi2ValueReference *read_refs(FILE *input, size_t count)
{
    fmi2ValueReference *refs = allocated(count, sizeof(*refs));
    for (size_t j = 0; j < count; ++j) {
        refs[j] = (fmi2ValueReference)read_count(input);
    }
    return refs;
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
    void *address = symbol(f, "fmi2Instantiate");
    memcpy(&instantiate, &address, sizeof(address));
    /* as cosim.fmi2.Slave: not visible, logging off */
    f->component = instantiate(f->name, fmi2CoSimulation, guid, resources, callbacks, fmi2False, fmi2False);
    if (!f->component) {
        die("%s: fmi2Instantiate failed", f->name);
    }
}

static void check(const fmu *f, const char *function, fmi2Status status, double t)
{
    if (status > fmi2Warning) {
        die("%s: %s returned %d at t = %.17g s", f->name, function, (int)status, t);
    }
}

/* The FMUs instantiated and their start values set after fmi2SetupExperiment, as the master sets
 * them (cosim.master.CoSimulation._initialize); then all enter Initialization Mode. */
static void read_set_up(FILE *input, driver *d)
{
    expect(input, "excavator_driver");
    if (read_long(input) != 2) {
        die("the input file: not version 2");
    }
    coupling_run *run = &d->run;
    expect(input, "run");
    d->steps = read_long(input);
    run->macro_step = read_double(input);
    run->start_time = read_double(input);
    run->sample_multiple = read_long(input);
    run->record_every = read_long(input);
    if (d->steps < 1 || run->sample_multiple < 1 || run->record_every < 1) {
        die("the input file: steps, the sample multiple and the record interval must be positive");
    }
    expect(input, "scheme");
    run->jacobi = (int)read_long(input);
    run->extrapolate = (int)read_long(input);
    run->interpolate = (int)read_long(input);
    run->weights[0] = read_double(input);
    run->weights[1] = read_double(input);

    expect(input, "recorded");
    d->plan.rows = read_count(input);
    d->plan.columns = read_count(input);
    double *values = allocated(d->plan.rows * d->plan.columns, sizeof(double));
    for (size_t j = 0; j < d->plan.rows * d->plan.columns; ++j) {
        values[j] = read_double(input);
    }
    d->plan.values = values;

    expect(input, "instances");
    d->fmu_count = read_count(input);
    d->fmus = allocated(d->fmu_count, sizeof(*d->fmus));
    for (size_t i = 0; i < d->fmu_count; ++i) {
        fmu *f = &d->fmus[i];
        char binary[NAME_LENGTH], guid[NAME_LENGTH], resources[NAME_LENGTH];
        if (fscanf(input, "%4095s %4095s %4095s %4095s", f->name, binary, guid, resources) != 4) {
            die("the input file: expected an instance's name, binary, GUID and resources");
        }
        if (strcmp(binary, "recorded") == 0) {
            play(f, &d->plan);
        } else {
            load(f, binary, guid, resources, &d->callbacks);
        }
        check(f, "fmi2SetupExperiment", f->setup_experiment(f->component, fmi2False, 0.0, run->start_time,
                                                            fmi2False, 0.0), run->start_time);
    }

    expect(input, "starts");
    size_t starts = read_count(input);
    for (size_t s = 0; s < starts; ++s) {
        fmu *f = read_fmu(input, d);
        char type[8];
        if (fscanf(input, "%7s", type) != 1 || !f->library) {
            die("the input file: expected a start value's type, for an FMU");
        }
        fmi2ValueReference ref = (fmi2ValueReference)read_count(input);
        if (strcmp(type, "Real") == 0) {
            fmi2Real value = read_double(input);
            check(f, "fmi2SetReal", f->set_real(f->component, &ref, 1, &value), run->start_time);
        } else if (strcmp(type, "Integer") == 0) {
            fmi2Integer value = (fmi2Integer)read_long(input);
            check(f, "fmi2SetInteger", f->set_integer(f->component, &ref, 1, &value), run->start_time);
        } else {
            die("the input file: a start value of type %s", type);
        }
    }
    for (size_t i = 0; i < d->fmu_count; ++i) {
        check(&d->fmus[i], "fmi2EnterInitializationMode", d->fmus[i].enter_initialization(d->fmus[i].component),
              run->start_time);
    }

    expect(input, "connections");
    d->connection_count = read_count(input);
    d->connections = allocated(d->connection_count, sizeof(*d->connections));
    for (size_t c = 0; c < d->connection_count; ++c) {
        connection *n = &d->connections[c];
        n->source = read_fmu(input, d);
        n->source_ref = (fmi2ValueReference)read_count(input);
        n->target = read_fmu(input, d);
        n->target_ref = (fmi2ValueReference)read_count(input);
        if (!n->target->library) {
            die("the input file: a connection into the recorded plan");
        }
    }
}

/* Every connection again and again until no value changes (cosim.master.CoSimulation._propagate),
 * then every FMU leaves Initialization Mode. */
static void initialize(driver *d)
{
    double t0 = d->run.start_time;
    int settled = 0;
    for (size_t pass = 0; pass < d->fmu_count + 2 && !settled; ++pass) {
        settled = 1;
        for (size_t c = 0; c < d->connection_count; ++c) {
            connection *n = &d->connections[c];
            double value;
            check(n->source, "fmi2GetReal", n->source->get_real(n->source->component, &n->source_ref, 1, &value), t0);
            if (!isfinite(value)) {
                die("%s: fmi2GetReal gave %g at initialization", n->source->name, value);
            }
            if (!n->given || n->value != value) {
                check(n->target, "fmi2SetReal", n->target->set_real(n->target->component, &n->target_ref, 1, &value),
                      t0);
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
        check(&d->fmus[i], "fmi2ExitInitializationMode", d->fmus[i].exit_initialization(d->fmus[i].component), t0);
    }
}

/* count stages, each "<instance> <link count>" and its links "<source> <target> <values> [<column>
 * <lagging> <ramped>] <source refs> <target refs>" (the bracketed part for the coupled stages; a
 * sampled link's values go to the next free column). Returns the width of the links' columns. */
static size_t read_stages(FILE *input, driver *d, int coupled, coupling_stage **stages, size_t *stage_count,
                          coupling_link **links)
{
    *stage_count = read_count(input);
    *stages = allocated(*stage_count, sizeof(**stages));
    size_t link_count = 0, width = 0;
    *links = NULL;
    for (size_t s = 0; s < *stage_count; ++s) {
        fmu *f = read_fmu(input, d);
        size_t count = read_count(input);
        (*stages)[s] = (coupling_stage){f->component, f->do_step, link_count, count};
        coupling_link *grown = realloc(*links, (link_count + count + 1) * sizeof(**links));
        if (!grown) {
            die("out of memory");
        }
        *links = grown;
        for (size_t l = link_count; l < link_count + count; ++l) {
            fmu *source = read_fmu(input, d), *target = read_fmu(input, d);
            size_t values = read_count(input);
            size_t column = coupled ? read_count(input) : width;
            int lagging = coupled ? (int)read_long(input) : 0, ramped = coupled ? (int)read_long(input) : 0;
            fmi2ValueReference *source_refs = read_refs(input, values), *target_refs = read_refs(input, values);
            if (!target->library) {
                die("the input file: a link into the recorded plan");
            }
            (*links)[l] = (coupling_link){source->component, source->get_real, source_refs, target->component,
                                          target->set_real, target_refs, values, column, lagging,
                                          source->get_derivatives, target->set_derivatives, ramped};
            width = column + values > width ? column + values : width;
        }
        link_count += count;
    }
    return width;
}

/* The links and records, into the run with every buffer the master allocates before its loop. */
static void read_links(FILE *input, driver *d)
{
    coupling_run *run = &d->run;
    coupling_stage *stages;
    coupling_link *links;
    expect(input, "sampled");
    size_t sampled_width = read_stages(input, d, 0, &stages, &run->sampled_count, &links);
    run->sampled = stages;
    run->sampled_links = links;
    run->sampled_values = allocated(sampled_width, sizeof(double));
    expect(input, "stages");
    size_t width = read_stages(input, d, 1, &stages, &run->stage_count, &links);
    run->stages = stages;
    run->links = links;

    expect(input, "records");
    run->record_count = read_count(input);
    coupling_record *records = allocated(run->record_count, sizeof(*records));
    run->table_width = 0;
    for (size_t r = 0; r < run->record_count; ++r) {
        fmu *f = read_fmu(input, d);
        size_t count = read_count(input);
        records[r] = (coupling_record){f->component, f->get_real, read_refs(input, count), count, run->table_width};
        run->table_width += count;
    }
    run->records = records;

    size_t rows = (size_t)d->steps + 1;
    fmi2Integer *orders = allocated(width, sizeof(*orders));
    for (size_t j = 0; j < width; ++j) {
        orders[j] = 1;
    }
    run->orders = orders;
    run->history = allocated(rows * width, sizeof(double));
    run->width = width;
    run->scratch = allocated(width, sizeof(double));
    run->slopes = run->interpolate ? allocated(rows * width, sizeof(double)) : NULL;
    run->table = allocated((size_t)(d->steps / run->record_every) + 1, run->table_width * sizeof(double));
}

/* -- the run (cosim.master.CoSimulation.run) ----------------------------------------------------- */

static double seconds(const struct timespec *from, const struct timespec *to)
{
    return (double)(to->tv_sec - from->tv_sec) + 1e-9 * (double)(to->tv_nsec - from->tv_nsec);
}

/* The run; its wall time, and its CPU time into cpu. */
static double run(driver *d, double *cpu)
{
    struct timespec started, ended, cpu_started, cpu_ended;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &cpu_started);
    clock_gettime(CLOCK_MONOTONIC, &started);
    int status = coupling_run_steps(&d->run, 0, d->steps);
    if (!status) {
        status = coupling_finish(&d->run, d->steps);
    }
    clock_gettime(CLOCK_MONOTONIC, &ended);
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &cpu_ended);
    *cpu = seconds(&cpu_started, &cpu_ended);
    if (status) {
        const coupling_failure *failure = &d->run.failure;
        die("the step loop: function %d of stage %d, link %d (part %d) gave status %d at step %ld",
            failure->function, failure->stage, failure->link, failure->part, failure->status, failure->step);
    }
    return seconds(&started, &ended);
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

    double cpu;
    double loop = run(&d, &cpu);
    size_t values = ((size_t)(d.steps / d.run.record_every) + 1) * d.run.table_width;
    FILE *output = fopen(argv[2], "wb");
    if (!output || fwrite(d.run.table, sizeof(double), values, output) != values || fclose(output) != 0) {
        die("cannot write %s", argv[2]);
    }
    printf("loop_s %.9f %.9f\n", loop, cpu);
    for (size_t i = 0; i < d.fmu_count; ++i) {
        d.fmus[i].terminate(d.fmus[i].component);
        d.fmus[i].free_instance(d.fmus[i].component);
        if (d.fmus[i].library) {
            dlclose(d.fmus[i].library);
        }
    }
    return 0;
}
