/* The co-simulation master's step loop (cosim.master), in C: every FMI call of the run's macro steps
 * (the records, the sampled FMUs' exchanges and steps, the coupled FMUs' exchanges and doSteps), a
 * stretch of steps per call instead of making the calls from Python. It calls the FMUs through the
 * function pointers the master resolved from their binaries and keeps no state between calls: the
 * master owns every buffer.
 *
 * At each macro step k: when k is a multiple of record_every, every record's outputs into row
 * k / record_every of the table; when k is a multiple of sample_multiple, every sampled FMU's inputs
 * (all read before any of them steps), then each sampled FMU's step over the sample period; then
 * the coupled FMUs' step, by Gauss-Seidel or Jacobi.
 *
 * Every value given to a coupled FMU is first written to the run's history (one row per macro step),
 * from which the master derives the coupling jumps and the interface's energy after the run.
 *
 * Interpolation (FMI 2.0's higher-order coupling, first order): a ramped link gives its target,
 * besides the values at the step's start t, their rates over the step (fmi2SetRealInputDerivatives),
 * so the target's input is a line. A lagging link's rates are its source's output derivatives at t
 * (fmi2GetRealOutputDerivatives): extrapolation. A link whose source has stepped already (Gauss-
 * Seidel) gives the line from the values at t to those at t + h, rate (u(t + h) - u(t)) / h: the
 * input is continuous and piecewise linear. History row k of a ramped link holds its values at t
 * (for one whose source steps first: read at step k - 1, at step 0 from the start), slopes row k
 * the rates given.
 *
 * Every value read from an FMU (outputs, output derivatives) is checked to be finite before it goes
 * anywhere: an FMU that hands out NaN or Inf with fmi2OK stops the run at the step it did so, the
 * failure naming the call, the link and the value's index in it.
 */
#ifndef COUPLING_H
#define COUPLING_H

#include <stddef.h>

#include "fmi2FunctionTypes.h"

#define COUPLING_API __attribute__((visibility("default")))

/* One source FMU's outputs into one target FMU's inputs. */
typedef struct {
    fmi2Component source;
    fmi2GetRealTYPE *get;
    const fmi2ValueReference *source_refs;
    fmi2Component target;
    fmi2SetRealTYPE *set;
    const fmi2ValueReference *target_refs;
    size_t count;
    size_t column; /* its first column in a history row */
    int lagging;   /* its values are older than the target's step: extrapolated when the run asks */
    fmi2GetRealOutputDerivativesTYPE *get_derivatives; /* the source's, for a lagging ramped link */
    fmi2SetRealInputDerivativesTYPE *set_derivatives;  /* the target's, for a ramped link */
    int ramped;    /* interpolated when the run asks: its source is a coupled FMU */
} coupling_link;

/* A coupled FMU with its input links, links[first_link .. first_link + link_count - 1]. */
typedef struct {
    fmi2Component component;
    fmi2DoStepTYPE *do_step;
    size_t first_link, link_count;
} coupling_stage;

/* A record: an FMU's outputs into the table's row, from its column on. */
typedef struct {
    fmi2Component component;
    fmi2GetRealTYPE *get;
    const fmi2ValueReference *refs;
    size_t count;
    size_t column;
} coupling_record;

typedef enum {
    COUPLING_GET_REAL = 0,
    COUPLING_SET_REAL = 1,
    COUPLING_DO_STEP = 2,
    COUPLING_GET_DERIVATIVES = 3,
    COUPLING_SET_DERIVATIVES = 4
} coupling_function;

/* What the functions below return for a value that is not finite. */
#define COUPLING_NOT_FINITE (-1)

/* Where a failed call was made. */
typedef enum { COUPLING_COUPLED = 0, COUPLING_SAMPLED = 1, COUPLING_RECORD = 2 } coupling_part;

/* The call that returned fmi2Discard or worse, or gave a value that is not finite. */
typedef struct {
    long step; /* macro step index k; for a value that is not finite, the step at whose start it holds */
    int status;   /* the call's status, or COUPLING_NOT_FINITE */
    int function; /* coupling_function */
    int stage;    /* the stage being stepped (of the part's stages) */
    int link;     /* for the get and set functions, the link's index into the part's links (a record's
                   * into records[]) */
    int index;    /* COUPLING_NOT_FINITE: the value's index among the link's, else -1 */
    double value; /* COUPLING_NOT_FINITE: the value */
    int part;     /* coupling_part */
} coupling_failure;

typedef struct {
    const coupling_stage *stages; /* in Gauss-Seidel order */
    size_t stage_count;
    const coupling_link *links;
    int jacobi;      /* 0: Gauss-Seidel, each stage reads its inputs just before it steps */
    int extrapolate; /* lagging links get weights[0] x(k-1) + weights[1] x(k) from step 1 on */
    double weights[2];
    double start_time, macro_step; /* step k runs from start_time + k macro_step */
    double *history;               /* (steps + 1) rows of width values */
    size_t width;
    double *scratch; /* width values: the extrapolated row, the values read at t + h of a ramped link */
    int interpolate; /* ramped links get their rates (the header); excludes extrapolate */
    double *slopes;  /* like history: the rates given at step k */
    const fmi2Integer *orders; /* width ones: first derivatives */
    const coupling_stage *sampled; /* stepped over sample_multiple macro steps at their sample instants */
    size_t sampled_count;
    const coupling_link *sampled_links; /* their inputs, held in sampled_values from each link's column */
    double *sampled_values;
    long sample_multiple;
    const coupling_record *records;
    size_t record_count;
    long record_every;
    double *table;      /* a row of table_width values per record instant */
    size_t table_width;
    coupling_failure failure;
} coupling_run;

/* Macro steps first .. last - 1 of the whole run: records, sampled FMUs and coupled FMUs (above).
 * Returns 0, the failed call's status or COUPLING_NOT_FINITE (details in run->failure). */
COUPLING_API int coupling_run_steps(coupling_run *run, long first, long last);

/* The run's end at step k: the record of k when it is a record instant, then coupling_read. */
COUPLING_API int coupling_finish(coupling_run *run, long k);

/* The sources' outputs at step k into row k of the history, given to no one (the run's last row).
 * Returns 0, the failed call's status or COUPLING_NOT_FINITE. */
COUPLING_API int coupling_read(coupling_run *run, long k);

#endif
