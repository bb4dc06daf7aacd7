/* The model-facing side of the FMI 2.0 framework.
 *
 * A model is a plain-data struct (no pointers: an FMU state is a byte copy of it, restorable in
 * another process), one table of its variables and a few callbacks holding its equations. The
 * framework (fmu_fmi2.c) implements every FMI 2.0 function for Co-Simulation and Model Exchange on
 * top of them, and the host program fmu_describe.c writes modelDescription.xml, the GUID header and
 * documentation/index.html from the same table, so there is one source of truth per FMU.
 *
 * A model file defines exactly one
 *
 *     const fmu_model fmu_model_definition = { ... };
 *
 * and is added to the build with one line in fmus/CMakeLists.txt:
 *
 *     add_fmu(NAME Controller SOURCES controller/controller.c [LIBRARIES kinematics_static])
 *
 * Value references are the positions in the variable table: declare an enum of them and fill the
 * table with designated initializers ([VR_X] = {...}), so that a forgotten entry fails the build
 * (fmu_describe checks every entry) instead of shifting the others.
 *
 * The framework guarantees to the callbacks: every Real the importer set is finite; parameters
 * are inside their ranges and validate() has accepted them before initialize(), event_update(),
 * evaluate() or advance() run; the callbacks never run inside an FMI call the state machine refuses.
 * Callbacks must not allocate memory, use global mutable state or touch files; they report a
 * failure by returning nonzero with a message in why[] (logged by the framework).
 *
 * What the framework guarantees to the importer, whatever the callbacks compute:
 *   - never a non-finite Real with fmi2OK: a getter (fmi2GetReal, fmi2GetDerivatives,
 *     fmi2GetContinuousStates, fmi2GetRealOutputDerivatives, fmi2GetDirectionalDerivative) that
 *     would hand one out returns fmi2Discard, logging the variable, its value and the time;
 *     fmi2ExitInitializationMode refuses (fmi2Error) when a Real other than a parameter is not
 *     finite at the start; fmi2DoStep checks every such Real at the step's end (evaluate() runs
 *     there) and otherwise restores the step's start and returns fmi2Discard naming the variable;
 *   - non-finite arguments are refused where they are set (fmi2SetReal, fmi2SetRealInputDerivatives,
 *     fmi2SetContinuousStates, fmi2SetTime, fmi2SetupExperiment, fmi2DoStep, the seeds of
 *     fmi2GetDirectionalDerivative);
 *   - bounded work: fmi2DoStep refuses (fmi2Discard, back at the step's start) a step holding more
 *     than 10000 time events; advance() must bound its own work (an integrator's step budget, so
 *     that one call ends well within 1 s) and fail with why[] when the budget is spent;
 *   - time: two instants within max(1e-9 s, 8 DBL_EPSILON |t|) are one (a few ulps at large t),
 *     so a time event t_0 + k*period computed from an integer count and a communication point
 *     t_0 + n*h meaning the same instant meet at any start time. A model's next time event must lie
 *     more than that after the current one (else fmi2Error): the period must span more than 16 ulps
 *     of the times it runs at.
 */
#ifndef FMU_MODEL_H
#define FMU_MODEL_H

#include <math.h>
#include <stddef.h>

typedef enum { FMU_REAL, FMU_INTEGER, FMU_BOOLEAN } fmu_type; /* double, int, int (0/1) */

typedef enum {
    FMU_PARAMETER,
    FMU_CALCULATED_PARAMETER,
    FMU_INPUT,
    FMU_OUTPUT,
    FMU_LOCAL
} fmu_causality;

typedef enum { FMU_CONSTANT, FMU_FIXED, FMU_TUNABLE, FMU_DISCRETE, FMU_CONTINUOUS } fmu_variability;

/* FMU_INITIAL_NONE: no initial attribute (inputs). exact/approx variables have a start value. */
typedef enum { FMU_INITIAL_NONE, FMU_EXACT, FMU_APPROX, FMU_CALCULATED } fmu_initial;

/* Allowed values of a variable; an open end excludes its bound (min/max in the XML stay inclusive,
 * the framework refuses the bound itself). Infinite bounds are left out of the XML. */
typedef struct {
    double min, max;
    int min_open, max_open;
} fmu_range;

#define FMU_AT_LEAST(lo) (&(const fmu_range){(lo), INFINITY, 0, 0})
#define FMU_ABOVE(lo) (&(const fmu_range){(lo), INFINITY, 1, 0})
#define FMU_BETWEEN(lo, hi) (&(const fmu_range){(lo), (hi), 0, 0})
#define FMU_FROM_UP_TO_EXCLUDED(lo, hi) (&(const fmu_range){(lo), (hi), 0, 1})

/* Which known variables (by value reference, any order) an unknown depends on. */
typedef struct {
    const unsigned *value_references;
    size_t count;
} fmu_dependencies;

#define FMU_DEPENDS_ON(...)                                                                         \
    (&(const fmu_dependencies){(const unsigned[]){__VA_ARGS__},                                     \
                               sizeof((const unsigned[]){__VA_ARGS__}) / sizeof(unsigned)})
#define FMU_DEPENDS_ON_NOTHING (&(const fmu_dependencies){NULL, 0})

/* A derivative variable names its state: .derivative_of = FMU_DERIVATIVE_OF(VR_PRESSURE_A). */
#define FMU_DERIVATIVE_OF(state_vr) (&(const unsigned){(state_vr)})

#define FMU_NO_TIME_EVENT INFINITY

typedef struct {
    const char *name;        /* structured: "boom.command" */
    const char *description; /* required */
    const char *unit;        /* one of fmu_describe's unit table; NULL: none */
    fmu_type type;
    fmu_causality causality;
    fmu_variability variability;
    fmu_initial initial;
    double start;            /* used for exact/approx variables and inputs */
    const fmu_range *range;  /* NULL: any finite value */
    double nominal;          /* continuous states: magnitude for the importer's error control; 0: 1 */
    size_t offset;           /* offsetof(model struct, member): double for Real, int otherwise */
    /* Continuous states: the derivative variable names its state (NULL: not a derivative). The
     * state vector is the states in the table order of their derivatives. */
    const unsigned *derivative_of;
    /* Outputs and derivatives: the inputs and states they depend on while running (NULL: all).
     * Initial unknowns (outputs, states and derivatives with initial calculated/approx): the
     * knowns at initialization they depend on (inputs and exact variables such as parameters).
     * The XML gets exactly these lists; fmu_describe refuses a dependency on a non-known. */
    const fmu_dependencies *depends_on;
    const fmu_dependencies *initially_depends_on;
} fmu_variable;

typedef struct {
    double start_time, stop_time, tolerance, step_size;
} fmu_experiment;

/* The model's partial derivatives (fmu_model.partials), a dense matrix the framework owns:
 *     rows:    the derivatives, then the Real outputs that are not states, each in value-reference order;
 *     columns: the continuous states (state vector order), then the continuous Real inputs.
 * The model addresses an entry by where the two variables live in its struct (offsetof), so that
 * it writes d(dxdt[i])/d(x[k]) in its own terms. Before partials() runs, every entry is NAN: an
 * entry the model leaves NAN is one it does not provide there, and fmi2GetDirectionalDerivative
 * refuses a seed that needs it (naming both variables) instead of returning a wrong number.
 * A filled matrix rather than a forward-mode callback (J v per call): the models' Jacobians are
 * small (tens of rows and columns), the stiff ones are assembled analytically for their own
 * integrators anyway, and an importer that builds a Jacobian asks column by column, so one fill
 * serves all of its calls at one point. */
#define FMU_NOT_IN_JACOBIAN ((size_t)-1)
typedef struct {
    double *entries;         /* row-major */
    size_t columns;
    const size_t *row_at;    /* by offset / sizeof(double): the row of the variable there, or FMU_NOT_IN_JACOBIAN */
    const size_t *column_at; /* likewise its column */
    size_t slots;            /* entries of row_at and column_at */
} fmu_jacobian;

/* d(variable at offset `of`)/d(variable at offset `by`) = value; nothing if either is not in the matrix. */
static inline void fmu_set_partial(fmu_jacobian *j, size_t of, size_t by, double value)
{
    const size_t row = of / sizeof(double) < j->slots ? j->row_at[of / sizeof(double)] : FMU_NOT_IN_JACOBIAN;
    const size_t column = by / sizeof(double) < j->slots ? j->column_at[by / sizeof(double)] : FMU_NOT_IN_JACOBIAN;
    if (row != FMU_NOT_IN_JACOBIAN && column != FMU_NOT_IN_JACOBIAN) {
        j->entries[row * j->columns + column] = value;
    }
}

/* The row of the variable at offset `of` is zero wherever the model writes no other value: its
 * structural zeros, declared once instead of entry by entry. */
static inline void fmu_zero_partials_of(fmu_jacobian *j, size_t of)
{
    const size_t row = of / sizeof(double) < j->slots ? j->row_at[of / sizeof(double)] : FMU_NOT_IN_JACOBIAN;
    size_t k;
    if (row != FMU_NOT_IN_JACOBIAN) {
        for (k = 0; k < j->columns; ++k) {
            j->entries[row * j->columns + k] = 0.0;
        }
    }
}

/* Higher-order coupling in Co-Simulation (FMI 2.0 section 4.2.1), first order only: a Real
 * variable and the struct member that holds its first time derivative.
 *
 * Input derivatives (fmi2SetRealInputDerivatives, canInterpolateInputs="true"): the standard sets
 * inputs and their derivatives "with respect to the beginning of a communication time step" and
 * says no more about how long a derivative holds. What the framework implements: the input is the
 * line u(t) = u + du (t - t_c) from the communication point t_c where it was set, for as many
 * fmi2DoStep calls as follow, so the input stays continuous; the framework keeps the member u on
 * that line (u += du dt whenever the states have advanced by dt, also at a time event inside a
 * step), so that advance(t_from, ...) sees u(t) = u + du (t - t_from) and event_update() sees
 * u at its instant. fmi2SetReal of the input sets du = 0: a value set without a derivative is
 * held, as by an FMU that cannot interpolate, and an importer that interpolates sets the value
 * first and then its derivative, as the standard's calling sequence has it. The member is model
 * data (FMU states carry it); it must be no variable's storage. The model's equations read it.
 *
 * Output derivatives (fmi2GetRealOutputDerivatives, maxOutputDerivativeOrder="1"): the member is
 * computed by evaluate() with the output, at the FMU's current time (after fmi2DoStep: the step's
 * end); it may be another variable's storage (a state's output derivative is that state's der()).
 *
 * Only the declared variables take or give a derivative; the framework refuses the others and
 * every order but 1, naming the variable, and refuses a derivative that is not finite. */
typedef struct {
    unsigned value_reference; /* a continuous Real input (input_derivatives) or output (output_derivatives) */
    size_t offset;            /* offsetof(model struct, member): double */
} fmu_time_derivative;

typedef struct {
    const char *identifier;   /* modelIdentifier, the binary's and the .fmu's name */
    const char *description;  /* one sentence for the XML and the documentation */
    const char *version;
    const fmu_variable *variables;
    size_t variable_count;
    size_t data_size;         /* sizeof the model struct */
    unsigned data_version;    /* change it when the struct's layout changes: old FMU states are refused */
    fmu_experiment default_experiment;
    /* NULL: no table. Else a file name: every Real output of the model is tabulated from
     * resources/<table_file> of the FMU, a CSV file with the header "time," and the Real outputs'
     * names in value-reference order, then one row per time point (strtod numbers, time strictly
     * increasing, at least one row). fmi2Instantiate reads it through fmuResourceLocation and
     * refuses a missing or malformed file; the framework sets these outputs whenever it brings the
     * calculated values up to date: within the time tolerance of a row's time that row exactly,
     * between rows linear interpolation v_i + (t - t_i)/(t_(i+1) - t_i)*(v_(i+1) - v_i), before the
     * first row the first, after the last the last. The table is constant, kept with the instance
     * (not in the struct). For tabulated outputs, .start is the value the build's default table
     * holds: fmu_describe writes resources/<table_file> with two rows, at the default experiment's
     * start and stop time, of these values. */
    const char *table_file;

    /* Higher-order coupling (see fmu_time_derivative); NULL, 0: none. */
    const fmu_time_derivative *input_derivatives;
    size_t input_derivative_count;
    const fmu_time_derivative *output_derivatives;
    size_t output_derivative_count;

    /* All callbacks may be NULL when the model has nothing to do there. */

    /* The framework has zeroed the struct and written every start value: set what else must hold
     * before initialization (instantiate and fmi2Reset). */
    void (*reset)(void *data);
    /* Checks beyond each variable's own range (e.g. min < max of two parameters). Returns 0 if the
     * parameters are valid, else nonzero with why[] naming the parameter and its allowed range. */
    int (*validate)(const void *data, char *why, size_t why_size);
    /* Calculated variables and internal states at start_time from parameters and inputs. May run
     * more than once (whenever the importer reads a calculated value during initialization), so it
     * sets rather than updates. Returns the first time event (FMU_NO_TIME_EVENT: none). */
    double (*initialize)(void *data, double start_time);
    /* Continuous-time equations: outputs, locals and state derivatives from the states, inputs and
     * parameters at this time. Called lazily before a calculated value is read. */
    void (*evaluate)(void *data, double time);
    /* Discrete-time equations at an event instant. time_event_due: the time event this model
     * announced last is due now (within the framework's time tolerance); otherwise another event
     * (ME: the importer's) occurs and the model updates only what it must. Returns the next time
     * event, which must lie after this one (FMU_NO_TIME_EVENT: none). Co-Simulation:
     * fmi2DoStep(t, h) runs it for the events with t <= t_e < t + h, one due at t first, from the
     * inputs set for the step; an event at t + h waits for the next step's start, so that an
     * event on a communication point sees the inputs set there whatever the step size. */
    double (*event_update)(void *data, double time, int time_event_due);
    /* Co-Simulation with continuous states: integrate the states from t_from to t_to; the framework
     * splits fmi2DoStep at its time events (t <= t_e < t + h), so none lies inside. tolerance: the importer's relative
     * tolerance (fmi2SetupExperiment) or the default experiment's. Returns 0 on success; on
     * failure nonzero and why[]: the framework restores the struct to t_from and returns
     * fmi2Discard. Required when the table has states. */
    int (*advance)(void *data, double t_from, double t_to, double tolerance, char *why, size_t why_size);
    /* Partial derivatives of the derivatives and Real outputs with respect to the states and the
     * continuous Real inputs (fmu_jacobian above), at the values evaluate() has just computed for
     * this time. With it the FMU declares providesDirectionalDerivative="true" and the framework
     * answers fmi2GetDirectionalDerivative as J * dvKnown from this matrix, kept until anything it
     * depends on changes; without it (NULL) the call is refused. */
    void (*partials)(const void *data, double time, fmu_jacobian *jacobian);
} fmu_model;

extern const fmu_model fmu_model_definition;

#endif
