/* The monolithic reference's right-hand side (cosim.monolithic): the coupled components' Model
 * Exchange FMUs as one ODE, every output connection among them exact at every evaluation, for
 * CVODE (scikits.odes) to integrate. One call per evaluation from Python instead of a dozen FMI
 * calls through ctypes. Keeps no state between calls: the caller owns every buffer.
 *
 * Time: each integration segment [segment_start, segment_start + segment_length] (between two
 * controller samples, records or time events) runs in its own time tau in [0, 1], t = segment_start
 * + tau * segment_length, so that the solver's tstop is exactly 1 (scikits.odes 2.7 keeps tstop in
 * single precision) and the rates are d y / d tau = segment_length * d y / d t.
 *
 * The outputs an FMU gives the others must depend on its states alone (no direct feedthrough):
 * cosim.monolithic checks that from the model descriptions, so that one pass over the links makes
 * every input consistent with the states.
 *
 * Every value read from an FMU (outputs, derivatives, directional derivatives) is checked to be
 * finite: one that is not is reported as MONOLITHIC_NOT_FINITE, a failure of the FMU (one that
 * cannot evaluate a state says fmi2Discard, for the solver to retry with a smaller step).
 */
#ifndef MONOLITHIC_H
#define MONOLITHIC_H

#include <stddef.h>

#include "fmi2FunctionTypes.h"

#define MONOLITHIC_API __attribute__((visibility("default")))

/* A Model Exchange FMU with its slice of the state vector and its input links. */
typedef struct {
    fmi2Component component;
    fmi2SetTimeTYPE *set_time;
    fmi2SetContinuousStatesTYPE *set_states;
    fmi2GetDerivativesTYPE *get_derivatives;
    fmi2CompletedIntegratorStepTYPE *completed_step;
    fmi2GetDirectionalDerivativeTYPE *directional; /* NULL: the FMU does not provide them */
    const fmi2ValueReference *state_refs, *derivative_refs; /* state_count each, in state-vector order */
    size_t first_state, state_count;
    size_t first_link, link_count; /* links[first_link .. first_link + link_count - 1] */
} monolithic_stage;

/* One FMU's outputs into another's inputs, through values[offset .. offset + count - 1]. */
typedef struct {
    fmi2Component source;
    fmi2GetRealTYPE *get;
    const fmi2ValueReference *source_refs;
    fmi2Component target;
    fmi2SetRealTYPE *set;
    const fmi2ValueReference *target_refs;
    size_t count, offset;
} monolithic_link;

typedef enum {
    MONOLITHIC_SET_TIME = 0,
    MONOLITHIC_SET_STATES = 1,
    MONOLITHIC_GET_REAL = 2,
    MONOLITHIC_SET_REAL = 3,
    MONOLITHIC_GET_DERIVATIVES = 4,
    MONOLITHIC_COMPLETED_STEP = 5,
    MONOLITHIC_DIRECTIONAL_DERIVATIVE = 6
} monolithic_function;

/* What the functions below return for a value that is not finite. */
#define MONOLITHIC_NOT_FINITE (-1)

/* The last call that returned worse than fmi2Warning or gave a value that is not finite. */
typedef struct {
    double time;
    int status;   /* the call's status, or MONOLITHIC_NOT_FINITE */
    int function; /* monolithic_function */
    int stage;
    int link;     /* for MONOLITHIC_GET_REAL and MONOLITHIC_SET_REAL */
    int index;    /* MONOLITHIC_NOT_FINITE: the value's index among the call's, else -1 */
    double value; /* MONOLITHIC_NOT_FINITE: the value */
} monolithic_failure;

typedef struct {
    const monolithic_stage *stages;
    size_t stage_count;
    const monolithic_link *links;
    double *values;    /* every link's values */
    size_t state_count; /* the whole state vector */
    double segment_start, segment_length; /* s */
    long evaluations;  /* right-hand sides evaluated, the Jacobian's included */
    monolithic_failure failure;
} monolithic_system;

/* Every FMU at time tau with its states from y and its inputs from the others' outputs there.
 * Returns 0, the failed call's status or MONOLITHIC_NOT_FINITE (details in system->failure); so do
 * the functions below. */
MONOLITHIC_API int monolithic_set_point(monolithic_system *system, double tau, const double *y);

/* d y / d tau at (tau, y). Returns 0, or the failed call's status: fmi2Discard (a state the FMU
 * refuses, e.g. not finite) is for the solver to retry with a smaller step. */
MONOLITHIC_API int monolithic_rates(monolithic_system *system, double tau, const double *y, double *rates);

/* The dense Jacobian d rates / d y at (tau, y), row-major, by forward differences of the whole
 * system: column j from y + delta_j e_j, delta_j = sqrt(eps) * max(|y_j|, scale_j). rates: the
 * rates at (tau, y); work: 2 state_count values. Returns 0 or the failed call's status. */
MONOLITHIC_API int monolithic_jacobian(monolithic_system *system, double tau, const double *y, const double *rates,
                                       const double *scale, double *jacobian, double *work);

/* The same Jacobian from the FMUs' directional derivatives (every stage's directional != NULL),
 * exact where the FMUs' partials are: each stage's block d(x_s')/d(x_s) from its derivatives by
 * its states, and each link's coupling block d(x_s')/d(u) d(y)/d(x_r) of the target s's
 * derivatives by its inputs u times the source r's outputs y by its states. work: at least
 * max over links of (target state_count + 1) * count values. Returns 0 or the failed call's status. */
MONOLITHIC_API int monolithic_jacobian_exact(monolithic_system *system, double tau, const double *y, double *jacobian,
                                             double *work);

/* After an accepted solver step to (tau, y): every FMU set there and told
 * (fmi2CompletedIntegratorStep); *enter_event / *terminate: whether any of them asks for it. */
MONOLITHIC_API int monolithic_completed_step(monolithic_system *system, double tau, const double *y, int *enter_event,
                                             int *terminate);

/* For CVODE's preconditioned Krylov solver, through which no matrix passes between Python and the
 * solver (scikits.odes copies a dense Jacobian into CVODE element by element, through Python
 * indexing: more than the Jacobian costs here). The Newton matrix M = I - gamma J (J row-major,
 * n x n) LU-factorized with partial pivoting into lu (L below the diagonal, unit diagonal; U on and
 * above) and pivots (the row swapped with row k at step k). Returns 0, or 1 for a zero pivot (the
 * solver retries with a smaller step). */
MONOLITHIC_API int monolithic_newton_factor(size_t n, const double *jacobian, double gamma, double *lu, int *pivots);

/* z = M^-1 r from monolithic_newton_factor's lu and pivots (z may be r). */
MONOLITHIC_API void monolithic_newton_solve(size_t n, const double *lu, const int *pivots, const double *r, double *z);

/* jv = J v, J row-major n x n. */
MONOLITHIC_API void monolithic_jacobian_times(size_t n, const double *jacobian, const double *v, double *jv);

#endif
