/* Every FMI 2.0 function, for Co-Simulation and Model Exchange, on top of one model of
 * fmu_model.h (the model's table and callbacks; fmu_model_definition). Written once, compiled into
 * every FMU of the project.
 *
 * The instance follows the FMI 2.0 state machine (spec sections 3.2.3 and 4.2.4): every function
 * checks the phase it is called in and refuses with a logged reason; a function that returns
 * fmi2Error leaves the instance in the error phase, from which fmi2Reset, fmi2SetFMUstate and
 * fmi2FreeInstance (and getters, for inspection) lead out, as the spec prescribes.
 *
 * Memory: everything an instance needs is allocated in fmi2Instantiate (and FMU states in
 * fmi2GetFMUstate / fmi2DeSerializeFMUstate) through the importer's allocateMemory; nothing is
 * allocated while stepping. No global mutable state: any number of instances per process.
 *
 * Resources: a model with a table (fmu_model.table_file) gets it read from fmuResourceLocation in
 * fmi2Instantiate, checked, kept with the instance as constant data (not in FMU states) and looked
 * up whenever the calculated values are brought up to date; the others read no file.
 *
 * Time: the importer's time points may drift from the FMU's by floating round-off (a master that
 * accumulates t += h); within time_tolerance(t) (a few ulps of t, at least 1e-9 s) they are taken
 * as equal, and the FMU adopts the importer's value, so fmi2DoStep always ends exactly on
 * currentCommunicationPoint + h.
 *
 * Robustness (fmu_model.h lists the guarantees): no Real that is not finite leaves a call with
 * fmi2OK, non-finite arguments are refused where they are set, and fmi2DoStep's work is bounded.
 *
 * Time events in Co-Simulation: fmi2DoStep(t, h) takes the events with t <= t_e < t + h (each
 * comparison within TIME_TOLERANCE). An event due at the step's start is taken first, from the
 * inputs set for this step; events strictly inside at their instants (the states integrated up to
 * each); an event at t + h is left for the next step, which takes it at its start. So an event
 * on a communication point sees the inputs the importer set at that point, whatever the step
 * size, as in Model Exchange, where it is taken in Event Mode at its instant; the values read
 * after the step are those just before any event at t + h (its left limit).
 */
#if defined(__MINGW32__) && !defined(__USE_MINGW_ANSI_STDIO)
#define __USE_MINGW_ANSI_STDIO 1 /* C99's printf (%zu) on Windows too, not msvcrt's */
#endif
#include <errno.h>
#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_categories.h"
#include "fmu_guid.h"
#include "fmu_instance_info.h"
#include "fmu_model.h"

#if defined(__MINGW32__)
#define FMU_PRINTF(format_index, first_arg) __attribute__((format(gnu_printf, format_index, first_arg)))
#elif defined(__GNUC__)
#define FMU_PRINTF(format_index, first_arg) __attribute__((format(printf, format_index, first_arg)))
#else
#define FMU_PRINTF(format_index, first_arg)
#endif

#define MESSAGE_SIZE 512

/* Two time points within this of each other are the same instant: a few units in the last place of
 * t (8 DBL_EPSILON |t| is 8 to 16 of them), so that a sample instant t_0 + k Ts and a communication
 * point t_0 + n h that mean the same instant compare equal at any start time (each is one product
 * and one sum away from the exact value: at most about 1 ulp apart), while instants one sample
 * apart never do as long as Ts spans more than 16 ulps of t (the controller's smallest sample
 * time, 1e-4 s, does up to |t| = 5e10 s). Floor: 1e-9 s, for importers that accumulate t += h
 * near t = 0 (10^6 steps up to 10 s drift by at most 10^6 ulp(10 s)/2 = 9e-10 s). */
#define TIME_TOLERANCE_FLOOR 1e-9
static double time_tolerance(double t)
{
    return fmax(TIME_TOLERANCE_FLOOR, 8.0 * DBL_EPSILON * fabs(t));
}

/* Work bound of one fmi2DoStep: it refuses (fmi2Discard) a step with more time events than this
 * instead of running for minutes (the Controller's 1e6 s step at Ts = 5 ms has 2e8 samples). At
 * 0.34 us per Controller sample (up to 1.2 us under load) this is 3.4 ms of work
 * (bench/bounded_calls.py); with debug logging on, each event is also a logged message (5 us
 * through FMPy's logger proxy here: 0.05 s; the fuzz test once saw 1e5 logged events exceed 1 s of
 * CPU). It is 1 s of simulated time at the Controller's smallest sample time, 50 s at its default. */
#define MAX_TIME_EVENTS_PER_STEP 10000L

/* Phases of the FMI 2.0 state machine, as bits so that a function's allowed phases are a mask. */
enum {
    PHASE_INSTANTIATED = 1 << 0,
    PHASE_INITIALIZATION = 1 << 1,
    PHASE_STEP_COMPLETE = 1 << 2,   /* CS */
    PHASE_STEP_FAILED = 1 << 3,     /* CS, after fmi2DoStep returned fmi2Discard */
    PHASE_EVENT = 1 << 4,           /* ME */
    PHASE_CONTINUOUS_TIME = 1 << 5, /* ME */
    PHASE_TERMINATED = 1 << 6,
    PHASE_ERROR = 1 << 7
};
#define PHASES_ALL                                                                                  \
    (PHASE_INSTANTIATED | PHASE_INITIALIZATION | PHASE_STEP_COMPLETE | PHASE_STEP_FAILED |          \
     PHASE_EVENT | PHASE_CONTINUOUS_TIME | PHASE_TERMINATED | PHASE_ERROR)
#define PHASES_GET (PHASES_ALL & ~PHASE_INSTANTIATED)
#define PHASES_SET_REAL                                                                             \
    (PHASE_INSTANTIATED | PHASE_INITIALIZATION | PHASE_STEP_COMPLETE | PHASE_EVENT | PHASE_CONTINUOUS_TIME)
#define PHASES_SET_OTHER (PHASES_SET_REAL & ~PHASE_CONTINUOUS_TIME)
#define PHASES_RUNNING (PHASE_STEP_COMPLETE | PHASE_EVENT | PHASE_CONTINUOUS_TIME)

/* Log categories (fmu_categories.h); bit k of categories_on enables category k. */
#define CATEGORY_ENUMERATOR(enumerator, name, description) enumerator,
#define CATEGORY_NAME(enumerator, name, description) name,
enum { FMU_LOG_CATEGORIES(CATEGORY_ENUMERATOR) CATEGORY_COUNT };
static const char *const category_names[] = {FMU_LOG_CATEGORIES(CATEGORY_NAME)};
#define ALL_CATEGORIES ((1u << CATEGORY_COUNT) - 1u)

/* The instance's part of an FMU state besides the model's struct: plain data. */
typedef struct {
    int phase;
    int stop_time_defined;
    int values_stale; /* inputs, parameters, states or time changed since the last evaluate() */
    double time;
    double start_time;
    double stop_time;
    double tolerance;
    double next_time_event;
} fmu_frame;

typedef struct {
    fmi2CallbackFunctions callbacks;
    fmi2Type type;
    char *name;
    int logging_on;
    unsigned categories_on;
    const fmu_model *model;
    size_t state_count;
    unsigned *state_vr;      /* state_count entries, in state vector order */
    unsigned *derivative_vr; /* state_count entries */
    double *states_before;   /* state_count: to tell whether an event changed the states */
    unsigned char *trial;    /* data_size: a copy to try changes on, or to restore after a failure */
    unsigned char *step_start; /* data_size: the struct at the start of the fmi2DoStep in progress */
    fmu_frame frame_at_step_start;
    unsigned *checked_vr;    /* checked_count: the Real variables but the parameters (non_finite_variable) */
    size_t *checked_offset;  /* checked_count: where each of them lives in data */
    size_t checked_count;
    /* variable_count each: 1 + the position of a value reference's entry in the model's
     * input_derivatives / output_derivatives (its first, as a search would find), 0 for none */
    unsigned *input_derivative_at, *output_derivative_at;
    unsigned char *data;     /* data_size: the model's struct */
    /* The model's table (fmu_model.table_file), constant after fmi2Instantiate: table_rows rows of
     * table_columns values, time first, then the Real outputs in value-reference order. */
    double *table;
    size_t table_rows, table_columns;
    /* The model's partial derivatives (fmu_model.partials; all NULL without): the matrix, where
     * each variable sits in it by value reference and by struct slot (fmu_jacobian), and whether
     * it holds the current values' partials. Not part of FMU states: a restored state refills it. */
    double *jacobian;
    size_t jacobian_rows, jacobian_columns;
    size_t *row_of_vr, *column_of_vr;
    size_t *row_at, *column_at;
    int jacobian_current;
    fmu_frame frame;
} fmu_instance;

/* ------------------------------------------------------------------------------------------------
 * Logging
 */

/* To the importer's logger, unfiltered (also before an instance exists). */
static void log_text(const fmi2CallbackFunctions *callbacks, const char *instance_name, fmi2Status status,
                     const char *category, const char *text)
{
    /* The logger's message argument is a printf format: double every % to print the text as is. */
    char escaped[2 * MESSAGE_SIZE];
    size_t in, out = 0;
    if (callbacks == NULL || callbacks->logger == NULL) {
        return;
    }
    for (in = 0; text[in] != '\0' && out + 2 < sizeof escaped; ++in) {
        if (text[in] == '%') {
            escaped[out++] = '%';
        }
        escaped[out++] = text[in];
    }
    escaped[out] = '\0';
    callbacks->logger(callbacks->componentEnvironment, instance_name, status, category, escaped);
}

/* A message of the instance, if the importer wants this category (and debug messages at all). */
static void emit(const fmu_instance *fi, fmi2Status status, int category, const char *format, va_list args)
{
    char text[MESSAGE_SIZE];
    if (!(fi->categories_on & (1u << category)) || (status == fmi2OK && !fi->logging_on)) {
        return;
    }
    vsnprintf(text, sizeof text, format, args);
    log_text(&fi->callbacks, fi->name, status, category_names[category], text);
}

static void say(const fmu_instance *fi, fmi2Status status, const char *format, ...) FMU_PRINTF(3, 4);
static void say(const fmu_instance *fi, fmi2Status status, const char *format, ...)
{
    va_list args;
    const int category = status == fmi2OK        ? CATEGORY_EVENTS
                         : status == fmi2Warning ? CATEGORY_WARNING
                         : status == fmi2Discard ? CATEGORY_DISCARD
                                                 : CATEGORY_ERROR;
    va_start(args, format);
    emit(fi, status, category, format, args);
    va_end(args);
}

/* Log why, enter the error phase and return fmi2Error. */
static fmi2Status fail(fmu_instance *fi, const char *format, ...) FMU_PRINTF(2, 3);
static fmi2Status fail(fmu_instance *fi, const char *format, ...)
{
    va_list args;
    va_start(args, format);
    emit(fi, fmi2Error, CATEGORY_ERROR, format, args);
    va_end(args);
    fi->frame.phase = PHASE_ERROR;
    return fmi2Error;
}

static const char *phase_name(int phase)
{
    switch (phase) {
    case PHASE_INSTANTIATED:
        return "the instantiated state (before fmi2EnterInitializationMode)";
    case PHASE_INITIALIZATION:
        return "Initialization Mode";
    case PHASE_STEP_COMPLETE:
        return "the step-complete state";
    case PHASE_STEP_FAILED:
        return "the step-failed state (after a discarded fmi2DoStep)";
    case PHASE_EVENT:
        return "Event Mode";
    case PHASE_CONTINUOUS_TIME:
        return "Continuous-Time Mode";
    case PHASE_TERMINATED:
        return "the terminated state";
    default:
        return "the error state (after fmi2Error; fmi2Reset or fmi2SetFMUstate leads out)";
    }
}

/* The instance behind c if the call is allowed in its phase, else NULL (logged). */
static fmu_instance *enter(fmi2Component c, const char *function, int allowed_phases)
{
    fmu_instance *fi = (fmu_instance *)c;
    if (fi == NULL) {
        return NULL;
    }
    if (!(fi->frame.phase & allowed_phases)) {
        fail(fi, "%s: not allowed in %s", function, phase_name(fi->frame.phase));
        return NULL;
    }
    return fi;
}

/* Like enter(), for the functions of one interface only. */
static fmu_instance *enter_as(fmi2Component c, fmi2Type type, const char *function, int allowed_phases)
{
    fmu_instance *fi = (fmu_instance *)c;
    if (fi != NULL && fi->type != type) {
        fail(fi, "%s: the instance was instantiated for %s", function,
             fi->type == fmi2CoSimulation ? "Co-Simulation" : "Model Exchange");
        return NULL;
    }
    return enter(c, function, allowed_phases);
}

/* ------------------------------------------------------------------------------------------------
 * Variables
 */

static const fmu_variable *variable(const fmu_instance *fi, fmi2ValueReference vr)
{
    return vr < fi->model->variable_count ? &fi->model->variables[vr] : NULL;
}

static double *real_in(unsigned char *data, const fmu_variable *v)
{
    return (double *)(void *)(data + v->offset);
}

static int *int_in(unsigned char *data, const fmu_variable *v)
{
    return (int *)(void *)(data + v->offset);
}

static double value_in(const unsigned char *data, const fmu_variable *v)
{
    return v->type == FMU_REAL ? *real_in((unsigned char *)data, v) : (double)*int_in((unsigned char *)data, v);
}

static int has_start(const fmu_variable *v)
{
    return v->causality == FMU_INPUT || v->initial == FMU_EXACT || v->initial == FMU_APPROX;
}

/* Computed by the model (so possibly stale until the model has run), as opposed to set by the importer. */
static int is_calculated(const fmu_variable *v)
{
    return v->causality != FMU_PARAMETER && v->causality != FMU_INPUT;
}

static const char *type_name(fmu_type type)
{
    return type == FMU_REAL ? "Real" : type == FMU_INTEGER ? "Integer" : "Boolean";
}

/* NULL if the variable may be set now, else why not. */
static const char *why_not_settable(const fmu_instance *fi, const fmu_variable *v)
{
    if (v->variability == FMU_CONSTANT) {
        return "it is a constant";
    }
    if (v->causality == FMU_INPUT) {
        if (fi->frame.phase == PHASE_CONTINUOUS_TIME && v->variability != FMU_CONTINUOUS) {
            return "a discrete input changes only in Event Mode";
        }
        return NULL;
    }
    switch (fi->frame.phase) {
    case PHASE_INSTANTIATED:
        return v->initial == FMU_EXACT || v->initial == FMU_APPROX ? NULL : "the FMU calculates it";
    case PHASE_INITIALIZATION:
        return v->initial == FMU_EXACT ? NULL : "the FMU calculates it";
    case PHASE_STEP_COMPLETE:
    case PHASE_EVENT:
        if (v->causality == FMU_PARAMETER && v->variability == FMU_TUNABLE) {
            return NULL;
        }
        return v->causality == FMU_PARAMETER ? "it is a fixed parameter: set it before fmi2ExitInitializationMode"
                                             : "only inputs and tunable parameters change after initialization";
    default:
        return "only continuous inputs change in Continuous-Time Mode";
    }
}

/* 0 if value lies in the variable's range, else nonzero with why[]. */
static int outside_range(const fmu_variable *v, double value, char *why, size_t why_size)
{
    const fmu_range *r = v->range;
    int below, above;
    if (r == NULL) {
        return 0;
    }
    below = r->min_open ? !(value > r->min) : !(value >= r->min);
    above = r->max_open ? !(value < r->max) : !(value <= r->max);
    if (!below && !above) {
        return 0;
    }
    snprintf(why, why_size, "%s = %.17g%s%s is outside its allowed range %c%.17g, %.17g%c", v->name, value,
             v->unit ? " " : "", v->unit ? v->unit : "", r->min_open ? '(' : '[', r->min, r->max,
             r->max_open ? ')' : ']');
    return 1;
}

/* 0 if every parameter and input of data is in its range and the model accepts them. */
static int invalid_parameters(const fmu_instance *fi, const unsigned char *data, char *why, size_t why_size)
{
    size_t i;
    for (i = 0; i < fi->model->variable_count; ++i) {
        const fmu_variable *v = &fi->model->variables[i];
        if ((v->causality == FMU_PARAMETER || v->causality == FMU_INPUT) &&
            outside_range(v, value_in(data, v), why, why_size)) {
            return 1;
        }
    }
    return fi->model->validate != NULL && fi->model->validate(data, why, why_size) != 0;
}

static int is_tabulated(const fmu_model *m, const fmu_variable *v)
{
    return m->table_file != NULL && v->type == FMU_REAL && v->causality == FMU_OUTPUT;
}

/* The tabulated outputs at the current time (fmu_model.h: a row exactly within the time
 * tolerance, else linear between rows, held outside). Stateless: a binary search each time. */
static void fill_tabulated(fmu_instance *fi)
{
    const fmu_model *m = fi->model;
    const size_t columns = fi->table_columns;
    const double t = fi->frame.time, tolerance = time_tolerance(t);
    const double *row = fi->table, *next = NULL;
    double weight = 0.0;
    size_t low = 0, high = fi->table_rows, i, column = 1;
    if (fi->table == NULL) {
        return;
    }
    while (low < high) { /* low: the number of rows with time <= t + tolerance */
        const size_t middle = low + (high - low) / 2;
        if (fi->table[middle * columns] <= t + tolerance) {
            low = middle + 1;
        } else {
            high = middle;
        }
    }
    if (low > 0) {
        row = fi->table + (low - 1) * columns;
        if (t - row[0] > tolerance && low < fi->table_rows) {
            next = row + columns;
            weight = (t - row[0]) / (next[0] - row[0]);
        }
    }
    for (i = 0; i < m->variable_count; ++i) {
        const fmu_variable *v = &m->variables[i];
        if (is_tabulated(m, v)) {
            *real_in(fi->data, v) = next != NULL ? row[column] + weight * (next[column] - row[column]) : row[column];
            ++column;
        }
    }
}

/* Bring the calculated variables up to date: during initialization by (re)running initialize(),
 * afterwards by evaluate(). Returns fmi2OK or fmi2Error (invalid parameters, logged). */
static fmi2Status update_calculated(fmu_instance *fi, const char *function)
{
    char why[MESSAGE_SIZE];
    if (!fi->frame.values_stale || fi->frame.phase == PHASE_ERROR) {
        return fmi2OK;
    }
    if (fi->frame.phase == PHASE_INITIALIZATION) {
        if (invalid_parameters(fi, fi->data, why, sizeof why)) {
            return fail(fi, "%s: %s", function, why);
        }
        fi->frame.next_time_event =
            fi->model->initialize ? fi->model->initialize(fi->data, fi->frame.start_time) : FMU_NO_TIME_EVENT;
    }
    fill_tabulated(fi);
    if (fi->model->evaluate != NULL) {
        fi->model->evaluate(fi->data, fi->frame.time);
    }
    fi->frame.values_stale = 0;
    fi->jacobian_current = 0;
    return fmi2OK;
}

/* Never a non-finite Real with fmi2OK: a getter that would hand one out logs the variable, its
 * value and the time, and returns fmi2Discard (the values are written all the same, for
 * inspection; the instance's state is untouched). */
static fmi2Status refuse_non_finite(const fmu_instance *fi, const char *function, const char *name, double value)
{
    say(fi, fmi2Discard, "%s: %s = %g at t = %.17g s is not finite: the model's equations fail at these values",
        function, name, value, fi->frame.time);
    return fmi2Discard;
}

/* The first Real variable but the parameters that is not finite, or NULL: what
 * fmi2ExitInitializationMode and fmi2DoStep check before they return fmi2OK. The calculated ones
 * (outputs, locals, states, derivatives) come from the model; an input can only become infinite on
 * its line u + du (t - t_c) (fmi2SetRealInputDerivatives) over a long enough time. */
static int is_checked(const fmu_variable *v)
{
    return v->type == FMU_REAL && v->causality != FMU_PARAMETER;
}

static const fmu_variable *non_finite_variable(const fmu_instance *fi)
{
    size_t i;
    for (i = 0; i < fi->checked_count; ++i) {
        if (!isfinite(*(const double *)(const void *)(fi->data + fi->checked_offset[i]))) {
            return &fi->model->variables[fi->checked_vr[i]];
        }
    }
    return NULL;
}

/* Shared by the typed getters: values as double (reals) or int (ints). */
static fmi2Status get_values(fmi2Component c, const char *function, fmu_type type, const fmi2ValueReference vr[],
                             size_t nvr, fmi2Real reals[], fmi2Integer ints[])
{
    fmu_instance *fi = enter(c, function, PHASES_GET);
    size_t i;
    int calculated = 0;
    if (fi == NULL) {
        return fmi2Error;
    }
    if (nvr > 0 && (vr == NULL || (reals == NULL && ints == NULL))) {
        return fail(fi, "%s: vr[] or value[] is NULL", function);
    }
    for (i = 0; i < nvr; ++i) {
        const fmu_variable *v = variable(fi, vr[i]);
        if (v == NULL || v->type != type) {
            return fail(fi, "%s: value reference %u is not a %s variable of %s", function, vr[i], type_name(type),
                        fi->model->identifier);
        }
        calculated |= is_calculated(v);
    }
    if (calculated && update_calculated(fi, function) != fmi2OK) {
        return fmi2Error;
    }
    for (i = 0; i < nvr; ++i) {
        const fmu_variable *v = variable(fi, vr[i]);
        if (type == FMU_REAL) {
            reals[i] = *real_in(fi->data, v);
        } else {
            ints[i] = *int_in(fi->data, v);
        }
    }
    for (i = 0; type == FMU_REAL && i < nvr; ++i) {
        if (!isfinite(reals[i])) {
            return refuse_non_finite(fi, function, variable(fi, vr[i])->name, reals[i]);
        }
    }
    return fmi2OK;
}

static void store(unsigned char *data, const fmu_variable *v, const fmi2Real reals[], const fmi2Integer ints[],
                  size_t i)
{
    if (v->type == FMU_REAL) {
        *real_in(data, v) = reals[i];
    } else if (v->type == FMU_BOOLEAN) {
        *int_in(data, v) = ints[i] != fmi2False;
    } else {
        *int_in(data, v) = ints[i];
    }
}

/* Shared by the typed setters. A change of a tunable parameter while running is tried on a copy
 * and kept only if the parameters stay valid. */
static fmi2Status set_values(fmi2Component c, const char *function, fmu_type type, const fmi2ValueReference vr[],
                             size_t nvr, const fmi2Real reals[], const fmi2Integer ints[])
{
    fmu_instance *fi = enter(c, function, type == FMU_REAL ? PHASES_SET_REAL : PHASES_SET_OTHER);
    char why[MESSAGE_SIZE];
    size_t i;
    int parameters = 0;
    if (fi == NULL) {
        return fmi2Error;
    }
    if (nvr > 0 && (vr == NULL || (reals == NULL && ints == NULL))) {
        return fail(fi, "%s: vr[] or value[] is NULL", function);
    }
    for (i = 0; i < nvr; ++i) {
        const fmu_variable *v = variable(fi, vr[i]);
        const char *reason;
        if (v == NULL || v->type != type) {
            return fail(fi, "%s: value reference %u is not a %s variable of %s", function, vr[i], type_name(type),
                        fi->model->identifier);
        }
        reason = why_not_settable(fi, v);
        if (reason != NULL) {
            return fail(fi, "%s: %s cannot be set in %s: %s", function, v->name, phase_name(fi->frame.phase), reason);
        }
        if (type == FMU_REAL && !isfinite(reals[i])) {
            return fail(fi, "%s: %s = %g refused: only finite values are accepted", function, v->name, reals[i]);
        }
        if (v->causality == FMU_INPUT && outside_range(v, type == FMU_REAL ? reals[i] : ints[i], why, sizeof why)) {
            return fail(fi, "%s: %s", function, why);
        }
        parameters |= v->causality == FMU_PARAMETER;
    }
    if (parameters && (fi->frame.phase & PHASES_RUNNING)) {
        memcpy(fi->trial, fi->data, fi->model->data_size);
        for (i = 0; i < nvr; ++i) {
            store(fi->trial, variable(fi, vr[i]), reals, ints, i);
        }
        if (invalid_parameters(fi, fi->trial, why, sizeof why)) {
            return fail(fi, "%s: %s", function, why);
        }
    }
    for (i = 0; i < nvr; ++i) {
        store(fi->data, variable(fi, vr[i]), reals, ints, i);
    }
    fi->frame.values_stale = 1;
    return fmi2OK;
}

/* Zeroed struct, every start value, the model's reset, and the frame of a fresh instance. */
static void reset_to_start(fmu_instance *fi)
{
    const fmu_model *m = fi->model;
    size_t i;
    memset(fi->data, 0, m->data_size);
    for (i = 0; i < m->variable_count; ++i) {
        const fmu_variable *v = &m->variables[i];
        if (has_start(v)) {
            const fmi2Real real_start = v->start;
            const fmi2Integer int_start = (fmi2Integer)v->start;
            store(fi->data, v, &real_start, &int_start, 0);
        }
    }
    if (m->reset != NULL) {
        m->reset(fi->data);
    }
    memset(&fi->frame, 0, sizeof fi->frame);
    fi->jacobian_current = 0;
    fi->frame.phase = PHASE_INSTANTIATED;
    fi->frame.time = m->default_experiment.start_time;
    fi->frame.start_time = m->default_experiment.start_time;
    fi->frame.tolerance = m->default_experiment.tolerance;
    fi->frame.next_time_event = FMU_NO_TIME_EVENT;
    fi->frame.values_stale = 1;
}

/* ------------------------------------------------------------------------------------------------
 * Creation and destruction
 */

static void release(fmu_instance *fi)
{
    fmi2CallbackFreeMemory free_memory = fi->callbacks.freeMemory;
    void *parts[17];
    size_t i;
    parts[0] = fi->name;
    parts[1] = fi->state_vr;
    parts[2] = fi->derivative_vr;
    parts[3] = fi->states_before;
    parts[4] = fi->trial;
    parts[5] = fi->data;
    parts[6] = fi->table;
    parts[7] = fi->jacobian;
    parts[8] = fi->row_of_vr;
    parts[9] = fi->column_of_vr;
    parts[10] = fi->row_at;
    parts[11] = fi->column_at;
    parts[12] = fi->step_start;
    parts[13] = fi->checked_vr;
    parts[14] = fi->checked_offset;
    parts[15] = fi->input_derivative_at;
    parts[16] = fi->output_derivative_at;
    for (i = 0; i < sizeof parts / sizeof parts[0]; ++i) {
        if (parts[i] != NULL) {
            free_memory(parts[i]);
        }
    }
    free_memory(fi);
}

/* ------------------------------------------------------------------------------------------------
 * The model's table resource (fmu_model.table_file), read once in fmi2Instantiate. The file I/O is
 * compiled only into FMUs whose model has a table (fmu_describe defines FMU_HAS_TABLE in
 * fmu_guid.h), so that the others import no file functions at all.
 */

#if defined(FMU_HAS_TABLE)

/* Logs why (with the instance's name) and returns 1: every refusal of load_table. */
static int table_refused(const fmu_instance *fi, const char *format, ...) FMU_PRINTF(2, 3);
static int table_refused(const fmu_instance *fi, const char *format, ...)
{
    char text[MESSAGE_SIZE];
    va_list args;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    log_text(&fi->callbacks, fi->name, fmi2Error, "logStatusError", text);
    return 1;
}

static int hex_digit(char c)
{
    return c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 : c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1;
}

/* The local path of <location>/<file> for a file: URI (file:///abs, file:/abs, file://localhost/abs;
 * percent-encoded octets decoded; on Windows file:///C:/abs is C:/abs). 0 on success, else nonzero
 * with why[]. */
static int resource_path(const char *location, const char *file, char *path, size_t size, char *why,
                         size_t why_size)
{
    const char *p;
    size_t n = 0;
    if (location == NULL || location[0] == '\0') {
        snprintf(why, why_size, "no fmuResourceLocation given");
        return 1;
    }
    if (strncmp(location, "file:", 5) != 0) {
        snprintf(why, why_size, "fmuResourceLocation %s is not a file: URI", location);
        return 1;
    }
    p = location + 5;
    if (strncmp(p, "///", 3) == 0) {
        p += 2;
    } else if (strncmp(p, "//localhost/", 12) == 0) {
        p += 11;
    } else if (p[0] != '/' || p[1] == '/') {
        snprintf(why, why_size, "fmuResourceLocation %s names no local absolute path", location);
        return 1;
    }
#ifdef _WIN32
    if (((p[1] >= 'A' && p[1] <= 'Z') || (p[1] >= 'a' && p[1] <= 'z')) && p[2] == ':') {
        ++p; /* a drive letter: the path starts there (RFC 8089, appendix E.2) */
    }
#endif
    for (; *p != '\0' && n + 1 < size; ++p) {
        if (*p == '%') {
            const int high = hex_digit(p[1]), low = high < 0 ? -1 : hex_digit(p[2]);
            if (low < 0 || (high == 0 && low == 0)) {
                snprintf(why, why_size, "fmuResourceLocation %s: bad percent-encoding", location);
                return 1;
            }
            path[n++] = (char)(high * 16 + low);
            p += 2;
        } else {
            path[n++] = *p;
        }
    }
    if (n > 0 && path[n - 1] != '/' && n + 1 < size) {
        path[n++] = '/';
    }
    if (*p != '\0' || n + strlen(file) + 1 > size) {
        snprintf(why, why_size, "fmuResourceLocation %s: the path is too long", location);
        return 1;
    }
    strcpy(path + n, file);
    return 0;
}

/* The whole file as a NUL-terminated text from allocateMemory (the caller frees it), or NULL (logged). */
static char *read_text(const fmu_instance *fi, const char *path)
{
    FILE *f = fopen(path, "rb");
    long size;
    char *text;
    if (f == NULL) {
        table_refused(fi, "fmi2Instantiate: cannot open the table %s: %s", path, strerror(errno));
        return NULL;
    }
    if (fseek(f, 0, SEEK_END) != 0 || (size = ftell(f)) < 0 || fseek(f, 0, SEEK_SET) != 0) {
        fclose(f);
        table_refused(fi, "fmi2Instantiate: cannot read the table %s", path);
        return NULL;
    }
    text = (char *)fi->callbacks.allocateMemory((size_t)size + 1, 1);
    if (text == NULL || fread(text, 1, (size_t)size, f) != (size_t)size) {
        fclose(f);
        if (text != NULL) {
            fi->callbacks.freeMemory(text);
        }
        table_refused(fi, "fmi2Instantiate: cannot read the table %s (%ld bytes)", path, size);
        return NULL;
    }
    fclose(f);
    text[size] = '\0';
    return text;
}

/* The next line from *cursor (without its \r\n), advancing it; 0 when the text is used up. */
static int next_line(const char **cursor, const char **line, size_t *length)
{
    const char *p = *cursor;
    size_t n = 0;
    if (*p == '\0') {
        return 0;
    }
    while (p[n] != '\0' && p[n] != '\n') {
        ++n;
    }
    *line = p;
    *cursor = p[n] == '\n' ? p + n + 1 : p + n;
    *length = n > 0 && p[n - 1] == '\r' ? n - 1 : n;
    return 1;
}

/* Column c's name: "time", then the tabulated outputs in value-reference order. */
static const char *column_name(const fmu_model *m, size_t c)
{
    size_t i, k = 0;
    if (c == 0) {
        return "time";
    }
    for (i = 0; i < m->variable_count; ++i) {
        if (is_tabulated(m, &m->variables[i]) && ++k == c) {
            return m->variables[i].name;
        }
    }
    return NULL;
}

/* Line 1: "time," and the tabulated outputs' names, in order, nothing else. */
static int check_header(const fmu_instance *fi, const char *file, const char *line, size_t length)
{
    size_t c, start = 0;
    for (c = 0; c < fi->table_columns || start <= length; ++c) {
        const char *expected = c < fi->table_columns ? column_name(fi->model, c) : NULL;
        size_t end = start;
        if (start > length) {
            return table_refused(fi, "fmi2Instantiate: %s line 1, column %zu: expected %s, found the end of the line",
                                 file, c + 1, expected);
        }
        while (end < length && line[end] != ',') {
            ++end;
        }
        if (expected == NULL) {
            return table_refused(fi, "fmi2Instantiate: %s line 1, column %zu: expected the end of the line, found %.*s",
                                 file, c + 1, (int)(end - start), line + start);
        }
        if (end - start != strlen(expected) || strncmp(line + start, expected, end - start) != 0) {
            return table_refused(fi, "fmi2Instantiate: %s line 1, column %zu: expected %s, found %.*s", file, c + 1,
                                 expected, (int)(end - start), line + start);
        }
        start = end + 1;
    }
    return 0;
}

/* One data line into row[]: every cell a finite number that strtod reads whole. */
static int parse_row(const fmu_instance *fi, const char *file, size_t line_number, const char *line, size_t length,
                     double row[])
{
    size_t c, start = 0;
    for (c = 0; c < fi->table_columns; ++c) {
        size_t end = start;
        char *stop = NULL;
        if (start > length) {
            return table_refused(fi, "fmi2Instantiate: %s line %zu has %zu cells, the header %zu", file, line_number, c,
                                 fi->table_columns);
        }
        while (end < length && line[end] != ',') {
            ++end;
        }
        /* strtod skips leading white space, newlines included: an empty cell must not read the next line */
        row[c] = end > start && line[start] != ' ' && line[start] != '\t' ? strtod(line + start, &stop) : NAN;
        if (end == start || stop != line + end || !isfinite(row[c])) {
            return table_refused(fi, "fmi2Instantiate: %s line %zu, column %zu (%s): \"%.*s\" is not a finite number",
                                 file, line_number, c + 1, column_name(fi->model, c), (int)(end - start),
                                 line + start);
        }
        start = end + 1;
    }
    if (start <= length) {
        return table_refused(fi, "fmi2Instantiate: %s line %zu has more cells than the header's %zu", file, line_number,
                             fi->table_columns);
    }
    return 0;
}

static int parse_table(fmu_instance *fi, const char *file, const char *text)
{
    const char *cursor = text, *line;
    size_t length, rows = 0, r;
    if (!next_line(&cursor, &line, &length)) {
        return table_refused(fi, "fmi2Instantiate: %s is empty (expected the header time,...)", file);
    }
    if (check_header(fi, file, line, length) != 0) {
        return 1;
    }
    while (next_line(&cursor, &line, &length)) {
        ++rows;
    }
    if (rows == 0) {
        return table_refused(fi, "fmi2Instantiate: %s has a header but no rows", file);
    }
    fi->table = (double *)fi->callbacks.allocateMemory(rows * fi->table_columns, sizeof(double));
    if (fi->table == NULL) {
        return table_refused(fi, "fmi2Instantiate: out of memory for the %zu rows of %s", rows, file);
    }
    fi->table_rows = rows;
    cursor = text;
    next_line(&cursor, &line, &length);
    for (r = 0; r < rows; ++r) {
        double *row = fi->table + r * fi->table_columns;
        next_line(&cursor, &line, &length);
        if (parse_row(fi, file, r + 2, line, length, row) != 0) {
            return 1;
        }
        if (r > 0 && !(row[0] > fi->table[(r - 1) * fi->table_columns])) {
            return table_refused(fi, "fmi2Instantiate: %s line %zu: time %.17g s is not after %.17g s of line %zu",
                                 file, r + 2, row[0], fi->table[(r - 1) * fi->table_columns], r + 1);
        }
    }
    return 0;
}

/* fmi2Instantiate's part for a model with a table: resources/<table_file> into fi->table. */
static int load_table(fmu_instance *fi, const char *location)
{
    const fmu_model *m = fi->model;
    char path[4096], why[MESSAGE_SIZE];
    char *text;
    size_t i;
    int failed;
    fi->table_columns = 1;
    for (i = 0; i < m->variable_count; ++i) {
        fi->table_columns += is_tabulated(m, &m->variables[i]);
    }
    if (resource_path(location, m->table_file, path, sizeof path, why, sizeof why) != 0) {
        return table_refused(fi, "fmi2Instantiate: cannot locate the table %s: %s", m->table_file, why);
    }
    text = read_text(fi, path);
    if (text == NULL) {
        return 1;
    }
    failed = parse_table(fi, m->table_file, text);
    fi->callbacks.freeMemory(text);
    return failed;
}

#else

static int load_table(fmu_instance *fi, const char *location)
{
    (void)location;
    log_text(&fi->callbacks, fi->name, fmi2Error, "logStatusError",
             "fmi2Instantiate: the model has a table, but this binary was built without FMU_HAS_TABLE");
    return 1;
}

#endif

/* The rows of the model's Jacobian (fmu_model.h, fmu_jacobian): derivatives and the Real outputs
 * that are not states. */
static int is_jacobian_row(const fmu_instance *fi, size_t vr)
{
    const fmu_variable *v = &fi->model->variables[vr];
    return v->type == FMU_REAL && (v->derivative_of != NULL || v->causality == FMU_OUTPUT) &&
           fi->column_of_vr[vr] >= fi->state_count;
}

/* fmi2Instantiate's part for a model with partials: the matrix and its index maps, so that
 * fmi2GetDirectionalDerivative allocates nothing. 0 on success, 1 out of memory. */
static int allocate_jacobian(fmu_instance *fi)
{
    const fmu_model *m = fi->model;
    const fmi2CallbackAllocateMemory allocate = fi->callbacks.allocateMemory;
    const size_t slots = m->data_size / sizeof(double) + 1;
    size_t i, columns = fi->state_count;
    fi->row_of_vr = (size_t *)allocate(m->variable_count + 1, sizeof(size_t));
    fi->column_of_vr = (size_t *)allocate(m->variable_count + 1, sizeof(size_t));
    fi->row_at = (size_t *)allocate(slots, sizeof(size_t));
    fi->column_at = (size_t *)allocate(slots, sizeof(size_t));
    if (fi->row_of_vr == NULL || fi->column_of_vr == NULL || fi->row_at == NULL || fi->column_at == NULL) {
        return 1;
    }
    for (i = 0; i < m->variable_count; ++i) {
        fi->row_of_vr[i] = fi->column_of_vr[i] = FMU_NOT_IN_JACOBIAN;
    }
    for (i = 0; i < slots; ++i) {
        fi->row_at[i] = fi->column_at[i] = FMU_NOT_IN_JACOBIAN;
    }
    for (i = 0; i < fi->state_count; ++i) {
        fi->column_of_vr[fi->state_vr[i]] = i;
    }
    for (i = 0; i < m->variable_count; ++i) {
        const fmu_variable *v = &m->variables[i];
        if (v->type == FMU_REAL && v->causality == FMU_INPUT && v->variability == FMU_CONTINUOUS) {
            fi->column_of_vr[i] = columns++;
        }
    }
    fi->jacobian_columns = columns;
    for (i = 0; i < m->variable_count; ++i) {
        if (is_jacobian_row(fi, i)) {
            fi->row_of_vr[i] = fi->jacobian_rows++;
        }
    }
    for (i = 0; i < m->variable_count; ++i) {
        const fmu_variable *v = &m->variables[i];
        if (v->type == FMU_REAL) {
            fi->row_at[v->offset / sizeof(double)] = fi->row_of_vr[i];
            fi->column_at[v->offset / sizeof(double)] = fi->column_of_vr[i];
        }
    }
    fi->jacobian = (double *)allocate(fi->jacobian_rows * fi->jacobian_columns + 1, sizeof(double));
    return fi->jacobian == NULL;
}

static size_t count_states(const fmu_model *m)
{
    size_t i, n = 0;
    for (i = 0; i < m->variable_count; ++i) {
        n += m->variables[i].derivative_of != NULL;
    }
    return n;
}

static void index_derivatives(const fmu_time_derivative *table, size_t count, size_t variable_count, unsigned *at)
{
    size_t i;
    memset(at, 0, (variable_count + 1) * sizeof *at);
    for (i = count; i-- > 0;) { /* backwards: the first entry of a value reference wins */
        if (table[i].value_reference < variable_count) {
            at[table[i].value_reference] = (unsigned)i + 1;
        }
    }
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    const fmu_model *m = &fmu_model_definition;
    const char *name = instanceName != NULL ? instanceName : "";
    fmu_instance *fi;
    size_t i, n = 0, states = count_states(m);
    (void)visible; /* no window to show */
    if (functions == NULL || functions->allocateMemory == NULL || functions->freeMemory == NULL) {
        log_text(functions, name, fmi2Error, "logStatusError",
                 "fmi2Instantiate: allocateMemory and freeMemory callbacks are required");
        return NULL;
    }
    if (instanceName == NULL || instanceName[0] == '\0') {
        log_text(functions, name, fmi2Error, "logStatusError", "fmi2Instantiate: the instance name is missing");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation && fmuType != fmi2ModelExchange) {
        log_text(functions, name, fmi2Error, "logStatusError", "fmi2Instantiate: unknown fmuType");
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, FMU_GUID) != 0) {
        char text[MESSAGE_SIZE];
        snprintf(text, sizeof text,
                 "fmi2Instantiate: GUID %s does not match this binary's %s (modelDescription.xml and binary "
                 "from different builds?)",
                 fmuGUID != NULL ? fmuGUID : "(null)", FMU_GUID);
        log_text(functions, name, fmi2Error, "logStatusError", text);
        return NULL;
    }
    fi = (fmu_instance *)functions->allocateMemory(1, sizeof *fi);
    if (fi == NULL) {
        log_text(functions, name, fmi2Error, "logStatusError", "fmi2Instantiate: out of memory");
        return NULL;
    }
    memset(fi, 0, sizeof *fi);
    fi->callbacks = *functions;
    fi->type = fmuType;
    fi->logging_on = loggingOn != fmi2False;
    fi->categories_on = ALL_CATEGORIES;
    fi->model = m;
    fi->state_count = states;
    fi->name = (char *)functions->allocateMemory(strlen(instanceName) + 1, 1);
    fi->data = (unsigned char *)functions->allocateMemory(1, m->data_size);
    fi->trial = (unsigned char *)functions->allocateMemory(1, m->data_size);
    fi->step_start = (unsigned char *)functions->allocateMemory(1, m->data_size);
    /* At least one element each, so that a stateless model needs no special case. */
    fi->state_vr = (unsigned *)functions->allocateMemory(states + 1, sizeof(unsigned));
    fi->derivative_vr = (unsigned *)functions->allocateMemory(states + 1, sizeof(unsigned));
    fi->states_before = (double *)functions->allocateMemory(states + 1, sizeof(double));
    fi->checked_vr = (unsigned *)functions->allocateMemory(m->variable_count + 1, sizeof(unsigned));
    fi->checked_offset = (size_t *)functions->allocateMemory(m->variable_count + 1, sizeof(size_t));
    fi->input_derivative_at = (unsigned *)functions->allocateMemory(m->variable_count + 1, sizeof(unsigned));
    fi->output_derivative_at = (unsigned *)functions->allocateMemory(m->variable_count + 1, sizeof(unsigned));
    if (fi->name == NULL || fi->data == NULL || fi->trial == NULL || fi->step_start == NULL || fi->state_vr == NULL ||
        fi->derivative_vr == NULL || fi->states_before == NULL || fi->checked_vr == NULL ||
        fi->checked_offset == NULL || fi->input_derivative_at == NULL || fi->output_derivative_at == NULL) {
        log_text(functions, name, fmi2Error, "logStatusError", "fmi2Instantiate: out of memory");
        release(fi);
        return NULL;
    }
    strcpy(fi->name, instanceName);
    for (i = 0; i < m->variable_count; ++i) {
        if (is_checked(&m->variables[i])) {
            fi->checked_offset[fi->checked_count] = m->variables[i].offset;
            fi->checked_vr[fi->checked_count++] = (unsigned)i;
        }
        if (m->variables[i].derivative_of != NULL) {
            fi->derivative_vr[n] = (unsigned)i;
            fi->state_vr[n] = *m->variables[i].derivative_of;
            ++n;
        }
    }
    index_derivatives(m->input_derivatives, m->input_derivative_count, m->variable_count, fi->input_derivative_at);
    index_derivatives(m->output_derivatives, m->output_derivative_count, m->variable_count, fi->output_derivative_at);
    if (m->partials != NULL && allocate_jacobian(fi) != 0) {
        log_text(functions, name, fmi2Error, "logStatusError", "fmi2Instantiate: out of memory");
        release(fi);
        return NULL;
    }
    if (m->table_file != NULL && load_table(fi, fmuResourceLocation) != 0) {
        release(fi);
        return NULL;
    }
    reset_to_start(fi);
    return fi;
}

void fmi2FreeInstance(fmi2Component c)
{
    /* Allowed in every phase: refusing would only leak the instance. */
    if (c != NULL) {
        release((fmu_instance *)c);
    }
}

const char *fmi2GetTypesPlatform(void)
{
    return fmi2TypesPlatform;
}

const char *fmi2GetVersion(void)
{
    return fmi2Version;
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    fmu_instance *fi = enter(c, "fmi2SetDebugLogging", PHASES_ALL);
    unsigned chosen = 0;
    size_t i, k;
    if (fi == NULL) {
        return fmi2Error;
    }
    if (nCategories > 0 && categories == NULL) {
        return fail(fi, "fmi2SetDebugLogging: categories[] is NULL");
    }
    for (i = 0; i < nCategories; ++i) {
        for (k = 0; k < CATEGORY_COUNT; ++k) {
            if (categories[i] != NULL && strcmp(categories[i], category_names[k]) == 0) {
                break;
            }
        }
        if (k == CATEGORY_COUNT) {
            return fail(fi, "fmi2SetDebugLogging: unknown log category %s (see LogCategories)",
                        categories[i] != NULL ? categories[i] : "(null)");
        }
        chosen |= k == CATEGORY_ALL ? ALL_CATEGORIES : 1u << k;
    }
    fi->logging_on = loggingOn != fmi2False;
    fi->categories_on = nCategories == 0 ? ALL_CATEGORIES : chosen;
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------------------
 * Initialization, termination, reset
 */

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    fmu_instance *fi = enter(c, "fmi2SetupExperiment", PHASE_INSTANTIATED);
    if (fi == NULL) {
        return fmi2Error;
    }
    if (!isfinite(startTime)) {
        return fail(fi, "fmi2SetupExperiment: startTime = %g must be finite", startTime);
    }
    if (stopTimeDefined && !(stopTime >= startTime)) {
        return fail(fi, "fmi2SetupExperiment: stopTime = %g s lies before startTime = %g s", stopTime, startTime);
    }
    if (toleranceDefined && !(tolerance > 0.0 && tolerance < 1.0)) {
        return fail(fi, "fmi2SetupExperiment: tolerance = %g must lie in (0, 1)", tolerance);
    }
    fi->frame.start_time = startTime;
    fi->frame.time = startTime;
    fi->frame.stop_time_defined = stopTimeDefined != fmi2False;
    fi->frame.stop_time = stopTimeDefined ? stopTime : 0.0;
    if (toleranceDefined) {
        fi->frame.tolerance = tolerance;
    }
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    fmu_instance *fi = enter(c, "fmi2EnterInitializationMode", PHASE_INSTANTIATED);
    if (fi == NULL) {
        return fmi2Error;
    }
    fi->frame.phase = PHASE_INITIALIZATION;
    fi->frame.values_stale = 1;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    fmu_instance *fi = enter(c, "fmi2ExitInitializationMode", PHASE_INITIALIZATION);
    const fmu_variable *invalid;
    double start;
    if (fi == NULL) {
        return fmi2Error;
    }
    start = fi->frame.start_time;
    /* Run initialize() once more, whatever a getter ran before: the last set wins. */
    fi->frame.values_stale = 1;
    if (update_calculated(fi, "fmi2ExitInitializationMode") != fmi2OK) {
        return fmi2Error;
    }
    invalid = non_finite_variable(fi);
    if (invalid != NULL) {
        return fail(fi, "fmi2ExitInitializationMode: %s = %g at the start time %.17g s is not finite: the model's "
                        "equations fail at these parameters and inputs",
                    invalid->name, *real_in(fi->data, invalid), start);
    }
    if (fi->frame.next_time_event < start - time_tolerance(start)) {
        return fail(fi, "fmi2ExitInitializationMode: the model's first time event %.17g s lies before the start "
                        "time %.17g s",
                    fi->frame.next_time_event, start);
    }
    fi->frame.phase = fi->type == fmi2CoSimulation ? PHASE_STEP_COMPLETE : PHASE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    fmu_instance *fi = enter(c, "fmi2Terminate", PHASE_STEP_COMPLETE | PHASE_STEP_FAILED | PHASE_EVENT |
                                                     PHASE_CONTINUOUS_TIME);
    if (fi == NULL) {
        return fmi2Error;
    }
    fi->frame.phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    fmu_instance *fi = enter(c, "fmi2Reset", PHASES_ALL);
    if (fi == NULL) {
        return fmi2Error;
    }
    reset_to_start(fi);
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------------------
 * Getting and setting variables
 */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    return get_values(c, "fmi2GetReal", FMU_REAL, vr, nvr, value, NULL);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    return get_values(c, "fmi2GetInteger", FMU_INTEGER, vr, nvr, NULL, value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    return get_values(c, "fmi2GetBoolean", FMU_BOOLEAN, vr, nvr, NULL, value);
}

static void hold_set_inputs(fmu_instance *fi, const fmi2ValueReference vr[], size_t nvr);

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    const fmi2Status status = set_values(c, "fmi2SetReal", FMU_REAL, vr, nvr, value, NULL);
    if (status == fmi2OK) {
        hold_set_inputs((fmu_instance *)c, vr, nvr);
    }
    return status;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    return set_values(c, "fmi2SetInteger", FMU_INTEGER, vr, nvr, NULL, value);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    return set_values(c, "fmi2SetBoolean", FMU_BOOLEAN, vr, nvr, NULL, value);
}

/* The models of this framework have no String variables. */
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    fmu_instance *fi = enter(c, "fmi2GetString", PHASES_GET);
    (void)value;
    if (fi == NULL) {
        return fmi2Error;
    }
    if (nvr > 0) {
        return fail(fi, "fmi2GetString: value reference %u is not a String variable (%s has none)",
                    vr != NULL ? vr[0] : 0u, fi->model->identifier);
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    fmu_instance *fi = enter(c, "fmi2SetString", PHASES_SET_OTHER);
    (void)value;
    if (fi == NULL) {
        return fmi2Error;
    }
    if (nvr > 0) {
        return fail(fi, "fmi2SetString: value reference %u is not a String variable (%s has none)",
                    vr != NULL ? vr[0] : 0u, fi->model->identifier);
    }
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------------------
 * FMU states: one allocation holding a header, the frame and the model's struct. The same bytes are
 * the serialized form, so a state serialized in one process restores in another (same build, same
 * platform: the GUID, sizes and versions in the header are checked).
 */

#define STATE_MAGIC 0x53465845u /* "EXFS" in little-endian memory: EXcavator Fmu State */
#define STATE_FORMAT_VERSION 1u
#define GUID_CAPACITY 40

typedef struct {
    uint32_t magic;
    uint32_t format_version;
    uint64_t size; /* of the whole state: header, frame and model data */
    uint32_t data_version;
    uint32_t fmu_type;
    char guid[GUID_CAPACITY];
} fmu_state_header;

static size_t state_size(const fmu_instance *fi)
{
    return sizeof(fmu_state_header) + sizeof(fmu_frame) + fi->model->data_size;
}

/* 0 if bytes[0 .. size) is a state of this FMU for this instance's interface, else nonzero with why[]. */
static int foreign_state(const fmu_instance *fi, const unsigned char *bytes, size_t size, char *why, size_t why_size)
{
    fmu_state_header h;
    if (bytes == NULL) {
        snprintf(why, why_size, "the FMU state is NULL");
        return 1;
    }
    if (size < sizeof h) {
        snprintf(why, why_size, "%zu bytes are too few for an FMU state (header alone: %zu)", size, sizeof h);
        return 1;
    }
    memcpy(&h, bytes, sizeof h);
    if (h.magic != STATE_MAGIC) {
        snprintf(why, why_size, "not an FMU state of this framework (magic 0x%08lx, expected 0x%08lx)",
                 (unsigned long)h.magic, (unsigned long)STATE_MAGIC);
        return 1;
    }
    if (h.format_version != STATE_FORMAT_VERSION) {
        snprintf(why, why_size, "FMU state format version %lu, this FMU reads version %lu",
                 (unsigned long)h.format_version, (unsigned long)STATE_FORMAT_VERSION);
        return 1;
    }
    if (h.size != (uint64_t)size || size != state_size(fi)) {
        snprintf(why, why_size, "FMU state size %zu bytes (header says %llu), this FMU's states have %zu", size,
                 (unsigned long long)h.size, state_size(fi));
        return 1;
    }
    if (strncmp(h.guid, FMU_GUID, sizeof h.guid) != 0 || h.data_version != fi->model->data_version) {
        snprintf(why, why_size, "the FMU state comes from another FMU or build (GUID %.*s, data version %lu)",
                 GUID_CAPACITY - 1, h.guid, (unsigned long)h.data_version);
        return 1;
    }
    if (h.fmu_type != (uint32_t)fi->type) {
        snprintf(why, why_size, "the FMU state was taken from a %s instance",
                 h.fmu_type == (uint32_t)fmi2CoSimulation ? "Co-Simulation" : "Model Exchange");
        return 1;
    }
    return 0;
}

static void write_state(const fmu_instance *fi, unsigned char *bytes)
{
    fmu_state_header h;
    memset(&h, 0, sizeof h);
    h.magic = STATE_MAGIC;
    h.format_version = STATE_FORMAT_VERSION;
    h.size = (uint64_t)state_size(fi);
    h.data_version = fi->model->data_version;
    h.fmu_type = (uint32_t)fi->type;
    strncpy(h.guid, FMU_GUID, sizeof h.guid - 1);
    memcpy(bytes, &h, sizeof h);
    memcpy(bytes + sizeof h, &fi->frame, sizeof fi->frame);
    memcpy(bytes + sizeof h + sizeof fi->frame, fi->data, fi->model->data_size);
}

/* A state of this instance's size to write into: the importer's own if it passes one back (the
 * spec allows reusing it), else a new one. */
static unsigned char *state_storage(fmu_instance *fi, fmi2FMUstate *FMUstate)
{
    char why[MESSAGE_SIZE];
    if (*FMUstate != NULL && !foreign_state(fi, (const unsigned char *)*FMUstate, state_size(fi), why, sizeof why)) {
        return (unsigned char *)*FMUstate;
    }
    return (unsigned char *)fi->callbacks.allocateMemory(1, state_size(fi));
}

#define PHASES_STATE PHASES_ALL

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    fmu_instance *fi = enter(c, "fmi2GetFMUstate", PHASES_STATE);
    unsigned char *bytes;
    if (fi == NULL) {
        return fmi2Error;
    }
    if (FMUstate == NULL) {
        return fail(fi, "fmi2GetFMUstate: FMUstate is NULL");
    }
    bytes = state_storage(fi, FMUstate);
    if (bytes == NULL) {
        return fail(fi, "fmi2GetFMUstate: out of memory for %zu bytes", state_size(fi));
    }
    write_state(fi, bytes);
    *FMUstate = bytes;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    fmu_instance *fi = enter(c, "fmi2SetFMUstate", PHASES_STATE);
    const unsigned char *bytes = (const unsigned char *)FMUstate;
    char why[MESSAGE_SIZE];
    if (fi == NULL) {
        return fmi2Error;
    }
    if (foreign_state(fi, bytes, state_size(fi), why, sizeof why)) {
        return fail(fi, "fmi2SetFMUstate: %s", why);
    }
    memcpy(&fi->frame, bytes + sizeof(fmu_state_header), sizeof fi->frame);
    memcpy(fi->data, bytes + sizeof(fmu_state_header) + sizeof fi->frame, fi->model->data_size);
    fi->jacobian_current = 0;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    fmu_instance *fi = enter(c, "fmi2FreeFMUstate", PHASES_STATE);
    char why[MESSAGE_SIZE];
    if (fi == NULL) {
        return fmi2Error;
    }
    if (FMUstate == NULL || *FMUstate == NULL) {
        return fmi2OK;
    }
    if (foreign_state(fi, (const unsigned char *)*FMUstate, state_size(fi), why, sizeof why)) {
        return fail(fi, "fmi2FreeFMUstate: %s", why);
    }
    fi->callbacks.freeMemory(*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    fmu_instance *fi = enter(c, "fmi2SerializedFMUstateSize", PHASES_STATE);
    char why[MESSAGE_SIZE];
    if (fi == NULL) {
        return fmi2Error;
    }
    if (size == NULL || foreign_state(fi, (const unsigned char *)FMUstate, state_size(fi), why, sizeof why)) {
        return fail(fi, "fmi2SerializedFMUstateSize: %s", size == NULL ? "size is NULL" : why);
    }
    *size = state_size(fi);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    fmu_instance *fi = enter(c, "fmi2SerializeFMUstate", PHASES_STATE);
    char why[MESSAGE_SIZE];
    if (fi == NULL) {
        return fmi2Error;
    }
    if (foreign_state(fi, (const unsigned char *)FMUstate, state_size(fi), why, sizeof why)) {
        return fail(fi, "fmi2SerializeFMUstate: %s", why);
    }
    if (serializedState == NULL || size < state_size(fi)) {
        return fail(fi, "fmi2SerializeFMUstate: the buffer holds %zu bytes, the state needs %zu", size,
                    state_size(fi));
    }
    memcpy(serializedState, FMUstate, state_size(fi));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    fmu_instance *fi = enter(c, "fmi2DeSerializeFMUstate", PHASES_STATE);
    char why[MESSAGE_SIZE];
    unsigned char *bytes;
    if (fi == NULL) {
        return fmi2Error;
    }
    if (FMUstate == NULL) {
        return fail(fi, "fmi2DeSerializeFMUstate: FMUstate is NULL");
    }
    if (foreign_state(fi, (const unsigned char *)serializedState, size, why, sizeof why)) {
        return fail(fi, "fmi2DeSerializeFMUstate: refused: %s", why);
    }
    bytes = state_storage(fi, FMUstate);
    if (bytes == NULL) {
        return fail(fi, "fmi2DeSerializeFMUstate: out of memory for %zu bytes", size);
    }
    memcpy(bytes, serializedState, size);
    *FMUstate = bytes;
    return fmi2OK;
}

/* Directional derivatives (FMI 2.0, section 2.1.9): dvUnknown = J dvKnown, J the partial
 * derivatives of the unknowns with respect to the knowns in the current mode:
 *   Model Exchange, after initialization: unknowns the derivatives and Real outputs, knowns the
 *     states and the continuous Real inputs;
 *   Co-Simulation, after initialization: the same unknowns, knowns the continuous Real inputs
 *     (the FMU integrates its states itself, the importer cannot change them);
 *   Initialization Mode: unknowns the derivatives and the Real outputs that are not states (the
 *     initial unknowns this FMU differentiates), knowns the continuous Real inputs and the
 *     states with initial exact (settable now), each only if no other state is calculated from
 *     it at initialization: then the equations' partials hold as they do while running.
 * A state that is an output has the partials of the identity. The model's matrix
 * (fmu_model.partials) is filled once per point and reused until anything changes. */

/* NULL if the variable may be a known in the current mode, else why not. */
static const char *why_not_known(const fmu_instance *fi, fmi2ValueReference vr)
{
    const fmu_variable *v = variable(fi, vr);
    const int initializing = fi->frame.phase == PHASE_INITIALIZATION;
    size_t i;
    if (v == NULL || fi->column_of_vr[vr] == FMU_NOT_IN_JACOBIAN) {
        return "it is neither a continuous state nor a continuous Real input";
    }
    if (v->causality == FMU_INPUT) {
        if (!initializing) {
            return NULL;
        }
    } else if (initializing) {
        if (v->initial != FMU_EXACT) {
            return "in Initialization Mode a state is a known only with initial=\"exact\"";
        }
    } else if (fi->type == fmi2CoSimulation) {
        return "in Co-Simulation the states are the FMU's own (the knowns are the continuous Real inputs)";
    } else {
        return NULL;
    }
    for (i = 0; i < fi->state_count; ++i) { /* initializing: no calculated state may follow from it */
        const fmu_variable *state = &fi->model->variables[fi->state_vr[i]];
        const fmu_dependencies *d = state->initially_depends_on;
        size_t k;
        if (state->initial == FMU_EXACT) {
            continue;
        }
        if (d == NULL) {
            return "a state calculated at initialization may depend on it";
        }
        for (k = 0; k < d->count; ++k) {
            if (d->value_references[k] == vr) {
                return "a state calculated at initialization depends on it";
            }
        }
    }
    return NULL;
}

/* NULL if the variable may be an unknown in the current mode, else why not. */
static const char *why_not_unknown(const fmu_instance *fi, fmi2ValueReference vr)
{
    const fmu_variable *v = variable(fi, vr);
    if (v != NULL && fi->row_of_vr[vr] != FMU_NOT_IN_JACOBIAN) {
        return NULL;
    }
    if (v == NULL || v->type != FMU_REAL || v->causality != FMU_OUTPUT) {
        return "it is neither a derivative nor a Real output";
    }
    if (fi->frame.phase == PHASE_INITIALIZATION) {
        return "it is a state: in Initialization Mode it is a known (initial=\"exact\") or follows from parameters";
    }
    return NULL; /* a state that is an output */
}

/* d(unknown)/d(known) from the model's matrix; a state output's is the identity's. */
static double partial(const fmu_instance *fi, fmi2ValueReference unknown, fmi2ValueReference known)
{
    const size_t row = fi->row_of_vr[unknown], column = fi->column_of_vr[known];
    if (row == FMU_NOT_IN_JACOBIAN) {
        return column == fi->column_of_vr[unknown] ? 1.0 : 0.0;
    }
    return fi->jacobian[row * fi->jacobian_columns + column];
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    static const char function[] = "fmi2GetDirectionalDerivative";
    fmu_instance *fi = enter(c, function, PHASES_GET);
    size_t i, k;
    if (fi == NULL) {
        return fmi2Error;
    }
    if (fi->model->partials == NULL) {
        return fail(fi, "%s: not provided (providesDirectionalDerivative=\"false\")", function);
    }
    if ((nUnknown > 0 && (vUnknown_ref == NULL || dvUnknown == NULL)) ||
        (nKnown > 0 && (vKnown_ref == NULL || dvKnown == NULL))) {
        return fail(fi, "%s: vUnknown_ref[], vKnown_ref[], dvKnown[] or dvUnknown[] is NULL", function);
    }
    for (k = 0; k < nKnown; ++k) {
        const char *why = why_not_known(fi, vKnown_ref[k]);
        if (why != NULL) {
            const fmu_variable *v = variable(fi, vKnown_ref[k]);
            return fail(fi, "%s: %s (value reference %u) is not a known of %s in %s: %s", function,
                        v != NULL ? v->name : "(none)", vKnown_ref[k], fi->model->identifier,
                        phase_name(fi->frame.phase), why);
        }
        if (!isfinite(dvKnown[k])) {
            return fail(fi, "%s: dvKnown = %g for %s refused: only finite values are accepted", function, dvKnown[k],
                        variable(fi, vKnown_ref[k])->name);
        }
    }
    for (i = 0; i < nUnknown; ++i) {
        const char *why = why_not_unknown(fi, vUnknown_ref[i]);
        if (why != NULL) {
            const fmu_variable *v = variable(fi, vUnknown_ref[i]);
            return fail(fi, "%s: %s (value reference %u) is not an unknown of %s in %s: %s", function,
                        v != NULL ? v->name : "(none)", vUnknown_ref[i], fi->model->identifier,
                        phase_name(fi->frame.phase), why);
        }
    }
    if (update_calculated(fi, function) != fmi2OK) {
        return fmi2Error;
    }
    if (!fi->jacobian_current) {
        fmu_jacobian j;
        const size_t entries = fi->jacobian_rows * fi->jacobian_columns;
        for (k = 0; k < entries; ++k) {
            fi->jacobian[k] = NAN;
        }
        j.entries = fi->jacobian;
        j.columns = fi->jacobian_columns;
        j.row_at = fi->row_at;
        j.column_at = fi->column_at;
        j.slots = fi->model->data_size / sizeof(double) + 1;
        fi->model->partials(fi->data, fi->frame.time, &j);
        fi->jacobian_current = 1;
    }
    for (i = 0; i < nUnknown; ++i) {
        double sum = 0.0;
        for (k = 0; k < nKnown; ++k) {
            double entry;
            if (dvKnown[k] == 0.0) {
                continue; /* whatever the partial, it adds nothing */
            }
            entry = partial(fi, vUnknown_ref[i], vKnown_ref[k]);
            if (isnan(entry)) {
                return fail(fi, "%s: %s provides no partial derivative of %s with respect to %s at t = %.17g s",
                            function, fi->model->identifier, variable(fi, vUnknown_ref[i])->name,
                            variable(fi, vKnown_ref[k])->name, fi->frame.time);
            }
            sum += entry * dvKnown[k];
        }
        dvUnknown[i] = sum;
    }
    for (i = 0; i < nUnknown; ++i) {
        if (!isfinite(dvUnknown[i])) {
            char name[MESSAGE_SIZE];
            snprintf(name, sizeof name, "the directional derivative of %s", variable(fi, vUnknown_ref[i])->name);
            return refuse_non_finite(fi, function, name, dvUnknown[i]);
        }
    }
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------------------
 * Events, shared by both interfaces
 */

static void copy_states(const fmu_instance *fi, double x[])
{
    size_t i;
    for (i = 0; i < fi->state_count; ++i) {
        x[i] = *real_in(fi->data, &fi->model->variables[fi->state_vr[i]]);
    }
}

static int time_event_due(const fmu_instance *fi)
{
    const double next = fi->frame.next_time_event;
    return isfinite(next) && fi->frame.time >= next - time_tolerance(next);
}

/* The model's discrete update at the current time; updates next_time_event. */
static fmi2Status update_discrete(fmu_instance *fi, const char *function)
{
    const double now = fi->frame.time;
    const int due = time_event_due(fi);
    double next = due ? FMU_NO_TIME_EVENT : fi->frame.next_time_event;
    if (fi->model->event_update != NULL) {
        next = fi->model->event_update(fi->data, now, due);
    }
    if (due && !(next > now + time_tolerance(now))) {
        return fail(fi, "%s: the model scheduled its next time event at %.17g s, not after the current one at "
                        "%.17g s by more than the time resolution %g s there",
                    function, next, now, time_tolerance(now));
    }
    if (due) {
        say(fi, fmi2OK, "%s: time event at %.17g s, the next at %.17g s", function, now, next);
    }
    fi->frame.next_time_event = next;
    fi->frame.values_stale = 1;
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------------------
 * Co-Simulation
 */

static void ramp_inputs(fmu_instance *fi, double dt);

/* Integrate the continuous states up to t (no time event inside); on failure restore them. The
 * ramped inputs move on with the states. at_step_start: data is still the copy in step_start (no
 * event taken yet in this step), which then restores it instead of a second copy. */
static fmi2Status advance_to(fmu_instance *fi, double t, int at_step_start)
{
    char why[MESSAGE_SIZE];
    if (!(t > fi->frame.time)) {
        return fmi2OK;
    }
    if (fi->state_count > 0) {
        const unsigned char *before = at_step_start ? fi->step_start : fi->trial;
        if (!at_step_start) {
            memcpy(fi->trial, fi->data, fi->model->data_size);
        }
        if (fi->model->advance(fi->data, fi->frame.time, t, fi->frame.tolerance, why, sizeof why) != 0) {
            memcpy(fi->data, before, fi->model->data_size);
            fi->frame.phase = PHASE_STEP_FAILED;
            say(fi, fmi2Discard, "fmi2DoStep: step from %.17g s to %.17g s discarded: %s", fi->frame.time, t, why);
            return fmi2Discard;
        }
    }
    ramp_inputs(fi, t - fi->frame.time);
    fi->frame.time = t;
    fi->frame.values_stale = 1;
    return fmi2OK;
}

/* Back to the step's start (the FMU stands there: fmi2LastSuccessfulTime), in the step-failed
 * state, with the reason logged: fmi2Discard. */
static fmi2Status discard_step(fmu_instance *fi, double t, double end, const char *format, ...) FMU_PRINTF(4, 5);
static fmi2Status discard_step(fmu_instance *fi, double t, double end, const char *format, ...)
{
    char why[MESSAGE_SIZE];
    va_list args;
    va_start(args, format);
    vsnprintf(why, sizeof why, format, args);
    va_end(args);
    memcpy(fi->data, fi->step_start, fi->model->data_size);
    fi->frame = fi->frame_at_step_start;
    fi->frame.phase = PHASE_STEP_FAILED;
    fi->jacobian_current = 0;
    say(fi, fmi2Discard, "fmi2DoStep: step from %.17g s to %.17g s discarded: %s; the FMU stands at %.17g s", t, end,
        why, t);
    return fmi2Discard;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    fmu_instance *fi = enter_as(c, fmi2CoSimulation, "fmi2DoStep", PHASE_STEP_COMPLETE);
    const double t = currentCommunicationPoint, h = communicationStepSize;
    const fmu_variable *invalid;
    double end;
    long events = 0;
    int at_step_start = 1; /* data as copied into step_start: nothing taken or advanced yet */
    fmi2Status status;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (fi == NULL) {
        return fmi2Error;
    }
    if (!isfinite(t) || !isfinite(h) || !(h > 0.0)) {
        return fail(fi, "fmi2DoStep: communicationStepSize = %g s at t = %g s refused: it must be finite and > 0",
                    h, t);
    }
    if (fabs(t - fi->frame.time) > time_tolerance(fi->frame.time)) {
        return fail(fi, "fmi2DoStep: currentCommunicationPoint %.17g s differs from the FMU's time %.17g s by more "
                        "than the tolerance %g s",
                    t, fi->frame.time, time_tolerance(fi->frame.time));
    }
    end = t + h;
    if (!isfinite(end)) {
        return fail(fi, "fmi2DoStep: the step of %g s from t = %g s ends at %g s: not a finite time", h, t, end);
    }
    if (fi->frame.stop_time_defined && end > fi->frame.stop_time + time_tolerance(fi->frame.stop_time)) {
        return fail(fi, "fmi2DoStep: the step ends at %.17g s, after the stop time %.17g s", end,
                    fi->frame.stop_time);
    }
    fi->frame.time = t;
    memcpy(fi->step_start, fi->data, fi->model->data_size);
    fi->frame_at_step_start = fi->frame;
    /* Events with t <= t_e < t + h: one due at the start is taken there, before anything advances,
     * from the inputs the importer has just set; one at t + h is left for the next step, which
     * takes it at its start (see the header). */
    while (time_event_due(fi) || fi->frame.next_time_event < end - time_tolerance(end)) {
        const double event = time_event_due(fi) ? fi->frame.time : fi->frame.next_time_event;
        if (++events > MAX_TIME_EVENTS_PER_STEP) {
            return discard_step(fi, t, end, "it holds more than %ld time events (the next at %.17g s): take shorter "
                                            "steps",
                                MAX_TIME_EVENTS_PER_STEP, event);
        }
        status = advance_to(fi, event, at_step_start);
        if (status != fmi2OK) {
            return status;
        }
        fi->frame.time = event;
        if (update_discrete(fi, "fmi2DoStep") != fmi2OK) {
            return fmi2Error;
        }
        at_step_start = 0;
    }
    status = advance_to(fi, end, at_step_start);
    if (status != fmi2OK) {
        return status;
    }
    fi->frame.time = end;
    fi->frame.values_stale = 1;
    if (update_calculated(fi, "fmi2DoStep") != fmi2OK) {
        return fmi2Error;
    }
    invalid = non_finite_variable(fi);
    if (invalid != NULL) {
        return discard_step(fi, t, end, "%s = %g at its end is not finite", invalid->name,
                            *real_in(fi->data, invalid));
    }
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    fmu_instance *fi = enter_as(c, fmi2CoSimulation, "fmi2CancelStep", PHASES_ALL);
    if (fi == NULL) {
        return fmi2Error;
    }
    return fail(fi, "fmi2CancelStep: no step is in progress (fmi2DoStep runs synchronously)");
}

/* ------------------------------------------------------------------------------------------------
 * Higher-order coupling (Co-Simulation, first order): fmu_model.h, fmu_time_derivative, says what
 * a derivative means and how long an input's holds.
 */

/* The model's entry for vr in a derivative table (at: the instance's index of it), or NULL; vr is a
 * variable's value reference. */
static const fmu_time_derivative *time_derivative(const fmu_time_derivative *table, const unsigned *at,
                                                  fmi2ValueReference vr)
{
    return at[vr] > 0 ? &table[at[vr] - 1] : NULL;
}

static double *derivative_in(unsigned char *data, const fmu_time_derivative *d)
{
    return (double *)(void *)(data + d->offset);
}

/* fmi2SetReal has set these inputs: their derivatives are 0 until set again. */
static void hold_set_inputs(fmu_instance *fi, const fmi2ValueReference vr[], size_t nvr)
{
    const fmu_model *m = fi->model;
    size_t i;
    for (i = 0; i < nvr && m->input_derivative_count > 0; ++i) {
        const fmu_time_derivative *d = time_derivative(m->input_derivatives, fi->input_derivative_at, vr[i]);
        if (d != NULL) {
            *derivative_in(fi->data, d) = 0.0;
        }
    }
}

/* The states have advanced by dt: every ramped input moves on along its line. */
static void ramp_inputs(fmu_instance *fi, double dt)
{
    const fmu_model *m = fi->model;
    size_t i;
    for (i = 0; i < m->input_derivative_count; ++i) {
        const fmu_time_derivative *d = &m->input_derivatives[i];
        *real_in(fi->data, &m->variables[d->value_reference]) += *derivative_in(fi->data, d) * dt;
    }
}

/* 0 if every (vr, order) names a declared derivative of order 1, else fmi2Error (logged). */
static fmi2Status check_derivatives(fmu_instance *fi, const char *function, const fmu_time_derivative *table,
                                    size_t count, const unsigned *at, const char *what, const fmi2ValueReference vr[],
                                    size_t nvr, const fmi2Integer order[], const void *values)
{
    size_t i;
    if (count == 0) {
        return fail(fi, "%s: not supported (%s)", function,
                    strcmp(function, "fmi2SetRealInputDerivatives") == 0 ? "canInterpolateInputs=\"false\""
                                                                          : "maxOutputDerivativeOrder=\"0\"");
    }
    if (nvr > 0 && (vr == NULL || order == NULL || values == NULL)) {
        return fail(fi, "%s: vr[], order[] or value[] is NULL", function);
    }
    for (i = 0; i < nvr; ++i) {
        const fmu_variable *v = variable(fi, vr[i]);
        if (v == NULL) {
            return fail(fi, "%s: value reference %u is no variable of %s", function, vr[i], fi->model->identifier);
        }
        if (time_derivative(table, at, vr[i]) == NULL) {
            return fail(fi, "%s: %s has no time derivative %s (not declared by %s)", function, v->name, what,
                        fi->model->identifier);
        }
        if (order[i] != 1) {
            return fail(fi, "%s: %s: derivative order %d refused, only 1 is provided", function, v->name,
                        (int)order[i]);
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    fmu_instance *fi = enter_as(c, fmi2CoSimulation, "fmi2SetRealInputDerivatives",
                                PHASE_INSTANTIATED | PHASE_INITIALIZATION | PHASE_STEP_COMPLETE);
    const fmu_model *m;
    size_t i;
    if (fi == NULL) {
        return fmi2Error;
    }
    m = fi->model;
    if (check_derivatives(fi, "fmi2SetRealInputDerivatives", m->input_derivatives, m->input_derivative_count,
                          fi->input_derivative_at, "to interpolate with", vr, nvr, order, value) != fmi2OK) {
        return fmi2Error;
    }
    for (i = 0; i < nvr; ++i) {
        if (!isfinite(value[i])) {
            return fail(fi, "fmi2SetRealInputDerivatives: der(%s) = %g refused: only finite values are accepted",
                        variable(fi, vr[i])->name, value[i]);
        }
    }
    for (i = 0; i < nvr; ++i) {
        *derivative_in(fi->data, time_derivative(m->input_derivatives, fi->input_derivative_at, vr[i])) = value[i];
    }
    fi->frame.values_stale = 1;
    return fmi2OK;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    fmu_instance *fi = enter_as(c, fmi2CoSimulation, "fmi2GetRealOutputDerivatives",
                                PHASES_GET & (PHASE_INITIALIZATION | PHASE_STEP_COMPLETE | PHASE_STEP_FAILED |
                                              PHASE_TERMINATED | PHASE_ERROR));
    const fmu_model *m;
    size_t i;
    if (fi == NULL) {
        return fmi2Error;
    }
    m = fi->model;
    if (check_derivatives(fi, "fmi2GetRealOutputDerivatives", m->output_derivatives, m->output_derivative_count,
                          fi->output_derivative_at, "to give", vr, nvr, order, value) != fmi2OK) {
        return fmi2Error;
    }
    if (nvr > 0 && update_calculated(fi, "fmi2GetRealOutputDerivatives") != fmi2OK) {
        return fmi2Error;
    }
    for (i = 0; i < nvr; ++i) {
        value[i] = *derivative_in(fi->data, time_derivative(m->output_derivatives, fi->output_derivative_at, vr[i]));
    }
    for (i = 0; i < nvr; ++i) {
        if (!isfinite(value[i])) {
            char name[MESSAGE_SIZE];
            snprintf(name, sizeof name, "der(%s)", variable(fi, vr[i])->name);
            return refuse_non_finite(fi, "fmi2GetRealOutputDerivatives", name, value[i]);
        }
    }
    return fmi2OK;
}

#define PHASES_STATUS (PHASE_STEP_COMPLETE | PHASE_STEP_FAILED | PHASE_TERMINATED)

/* fmi2Discard for a status this FMU does not have (allowed for the status getters). */
static fmi2Status no_such_status(fmu_instance *fi, const char *function, int kind)
{
    say(fi, fmi2Discard, "%s: status kind %d is not provided (fmi2DoStep never returns fmi2Pending)", function,
        kind);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    fmu_instance *fi = enter_as(c, fmi2CoSimulation, "fmi2GetStatus", PHASES_STATUS);
    (void)value;
    return fi == NULL ? fmi2Error : no_such_status(fi, "fmi2GetStatus", (int)s);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    fmu_instance *fi = enter_as(c, fmi2CoSimulation, "fmi2GetRealStatus", PHASES_STATUS);
    if (fi == NULL) {
        return fmi2Error;
    }
    if (s != fmi2LastSuccessfulTime || value == NULL) {
        return no_such_status(fi, "fmi2GetRealStatus", (int)s);
    }
    *value = fi->frame.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    fmu_instance *fi = enter_as(c, fmi2CoSimulation, "fmi2GetIntegerStatus", PHASES_STATUS);
    (void)value;
    return fi == NULL ? fmi2Error : no_such_status(fi, "fmi2GetIntegerStatus", (int)s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    fmu_instance *fi = enter_as(c, fmi2CoSimulation, "fmi2GetBooleanStatus", PHASES_STATUS);
    if (fi == NULL) {
        return fmi2Error;
    }
    if (s != fmi2Terminated || value == NULL) {
        return no_such_status(fi, "fmi2GetBooleanStatus", (int)s);
    }
    *value = fmi2False; /* the FMU never asks to end the simulation */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    fmu_instance *fi = enter_as(c, fmi2CoSimulation, "fmi2GetStringStatus", PHASES_STATUS);
    (void)value;
    return fi == NULL ? fmi2Error : no_such_status(fi, "fmi2GetStringStatus", (int)s);
}

/* ------------------------------------------------------------------------------------------------
 * Model Exchange
 */

fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    fmu_instance *fi =
        enter_as(c, fmi2ModelExchange, "fmi2EnterEventMode", PHASE_EVENT | PHASE_CONTINUOUS_TIME);
    if (fi == NULL) {
        return fmi2Error;
    }
    fi->frame.phase = PHASE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *fmi2eventInfo)
{
    fmu_instance *fi = enter_as(c, fmi2ModelExchange, "fmi2NewDiscreteStates", PHASE_EVENT);
    int changed = 0;
    size_t i;
    if (fi == NULL) {
        return fmi2Error;
    }
    if (fmi2eventInfo == NULL) {
        return fail(fi, "fmi2NewDiscreteStates: fmi2eventInfo is NULL");
    }
    copy_states(fi, fi->states_before);
    if (update_discrete(fi, "fmi2NewDiscreteStates") != fmi2OK) {
        return fmi2Error;
    }
    for (i = 0; i < fi->state_count; ++i) {
        changed |= fi->states_before[i] != *real_in(fi->data, &fi->model->variables[fi->state_vr[i]]);
    }
    /* The model's discrete equations settle in one update: no further iteration needed. */
    fmi2eventInfo->newDiscreteStatesNeeded = fmi2False;
    fmi2eventInfo->terminateSimulation = fmi2False;
    fmi2eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    fmi2eventInfo->valuesOfContinuousStatesChanged = changed ? fmi2True : fmi2False;
    fmi2eventInfo->nextEventTimeDefined = isfinite(fi->frame.next_time_event) ? fmi2True : fmi2False;
    fmi2eventInfo->nextEventTime = isfinite(fi->frame.next_time_event) ? fi->frame.next_time_event : 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    fmu_instance *fi = enter_as(c, fmi2ModelExchange, "fmi2EnterContinuousTimeMode", PHASE_EVENT);
    if (fi == NULL) {
        return fmi2Error;
    }
    fi->frame.phase = PHASE_CONTINUOUS_TIME;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    fmu_instance *fi =
        enter_as(c, fmi2ModelExchange, "fmi2CompletedIntegratorStep", PHASE_CONTINUOUS_TIME);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (fi == NULL) {
        return fmi2Error;
    }
    if (enterEventMode == NULL || terminateSimulation == NULL) {
        return fail(fi, "fmi2CompletedIntegratorStep: enterEventMode or terminateSimulation is NULL");
    }
    /* No step events: time events are announced through nextEventTime. */
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    fmu_instance *fi = enter_as(c, fmi2ModelExchange, "fmi2SetTime", PHASE_EVENT | PHASE_CONTINUOUS_TIME);
    if (fi == NULL) {
        return fmi2Error;
    }
    if (!isfinite(time)) {
        return fail(fi, "fmi2SetTime: time = %g refused: it must be finite", time);
    }
    fi->frame.time = time;
    fi->frame.values_stale = 1;
    return fmi2OK;
}

static int wrong_state_count(fmu_instance *fi, const char *function, size_t n)
{
    if (n == fi->state_count) {
        return 0;
    }
    fail(fi, "%s: %zu states passed, %s has %zu", function, n, fi->model->identifier, fi->state_count);
    return 1;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    fmu_instance *fi = enter_as(c, fmi2ModelExchange, "fmi2SetContinuousStates", PHASE_CONTINUOUS_TIME);
    size_t i;
    if (fi == NULL || wrong_state_count(fi, "fmi2SetContinuousStates", nx)) {
        return fmi2Error;
    }
    if (nx > 0 && x == NULL) {
        return fail(fi, "fmi2SetContinuousStates: x[] is NULL");
    }
    for (i = 0; i < nx; ++i) {
        if (!isfinite(x[i])) {
            say(fi, fmi2Discard, "fmi2SetContinuousStates: %s = %g refused (not finite): try a smaller step",
                fi->model->variables[fi->state_vr[i]].name, x[i]);
            return fmi2Discard;
        }
    }
    for (i = 0; i < nx; ++i) {
        *real_in(fi->data, &fi->model->variables[fi->state_vr[i]]) = x[i];
    }
    fi->frame.values_stale = 1;
    return fmi2OK;
}

#define PHASES_ME_GET (PHASE_INITIALIZATION | PHASE_EVENT | PHASE_CONTINUOUS_TIME | PHASE_TERMINATED | PHASE_ERROR)

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    fmu_instance *fi = enter_as(c, fmi2ModelExchange, "fmi2GetDerivatives", PHASES_ME_GET & ~PHASE_INITIALIZATION);
    size_t i;
    if (fi == NULL || wrong_state_count(fi, "fmi2GetDerivatives", nx)) {
        return fmi2Error;
    }
    if (nx > 0 && derivatives == NULL) {
        return fail(fi, "fmi2GetDerivatives: derivatives[] is NULL");
    }
    if (update_calculated(fi, "fmi2GetDerivatives") != fmi2OK) {
        return fmi2Error;
    }
    for (i = 0; i < nx; ++i) {
        const fmu_variable *v = &fi->model->variables[fi->derivative_vr[i]];
        derivatives[i] = *real_in(fi->data, v);
        if (!isfinite(derivatives[i])) {
            return refuse_non_finite(fi, "fmi2GetDerivatives", v->name, derivatives[i]);
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    fmu_instance *fi = enter_as(c, fmi2ModelExchange, "fmi2GetEventIndicators", PHASES_ME_GET);
    (void)eventIndicators;
    if (fi == NULL) {
        return fmi2Error;
    }
    if (ni != 0) {
        return fail(fi, "fmi2GetEventIndicators: %zu event indicators asked for, %s has none", ni,
                    fi->model->identifier);
    }
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    fmu_instance *fi = enter_as(c, fmi2ModelExchange, "fmi2GetContinuousStates", PHASES_ME_GET);
    size_t i;
    if (fi == NULL || wrong_state_count(fi, "fmi2GetContinuousStates", nx)) {
        return fmi2Error;
    }
    if (nx > 0 && x == NULL) {
        return fail(fi, "fmi2GetContinuousStates: x[] is NULL");
    }
    if (fi->frame.phase == PHASE_INITIALIZATION && update_calculated(fi, "fmi2GetContinuousStates") != fmi2OK) {
        return fmi2Error;
    }
    copy_states(fi, x);
    for (i = 0; i < nx; ++i) {
        if (!isfinite(x[i])) {
            return refuse_non_finite(fi, "fmi2GetContinuousStates", fi->model->variables[fi->state_vr[i]].name, x[i]);
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    fmu_instance *fi = enter_as(c, fmi2ModelExchange, "fmi2GetNominalsOfContinuousStates",
                                (PHASES_ME_GET & ~PHASE_INITIALIZATION) | PHASE_INSTANTIATED);
    size_t i;
    if (fi == NULL || wrong_state_count(fi, "fmi2GetNominalsOfContinuousStates", nx)) {
        return fmi2Error;
    }
    if (nx > 0 && x_nominal == NULL) {
        return fail(fi, "fmi2GetNominalsOfContinuousStates: x_nominal[] is NULL");
    }
    for (i = 0; i < nx; ++i) {
        const double nominal = fi->model->variables[fi->state_vr[i]].nominal;
        x_nominal[i] = nominal > 0.0 ? nominal : 1.0; /* finite: fmu_describe refuses others */
    }
    return fmi2OK;
}

/* For the FMI 3.0 layer (fmu_instance_info.h). */
fmi2Status fmu_instance_time(fmi2Component c, double *time)
{
    const fmu_instance *fi = (const fmu_instance *)c;
    if (fi == NULL || time == NULL) {
        return fmi2Error;
    }
    *time = fi->frame.time;
    return fmi2OK;
}

fmi2Status fmu_instance_state_count(fmi2Component c, size_t *count)
{
    const fmu_instance *fi = (const fmu_instance *)c;
    if (fi == NULL || count == NULL) {
        return fmi2Error;
    }
    *count = fi->state_count;
    return fmi2OK;
}
