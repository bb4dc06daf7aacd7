/* Explicit embedded Runge-Kutta integration with step-size control (Hairer, Norsett, Wanner,
 * Solving ODEs I, II.4-5): Dormand-Prince 5(4) and Bogacki-Shampine 3(2), both FSAL. For models whose
 * fastest modes the step control can follow. Work memory lives in a plain-data struct the caller
 * owns (a model keeps it inside its FMU state). */
#ifndef ODE_ERK_H
#define ODE_ERK_H

#include <stddef.h>

#define ERK_MAX_STATES 16
#define ERK_MAX_STAGES 7

typedef enum { ERK_BOGACKI_SHAMPINE_32 = 0, ERK_DORMAND_PRINCE_54 = 1 } erk_method;

/* dx/dt at (t, x); returns 0, or nonzero when x is outside the model's domain. */
typedef int (*erk_rhs)(void *context, double t, const double *x, double *dxdt);

typedef struct {
    double stage[ERK_MAX_STAGES][ERK_MAX_STATES];
    double trial[ERK_MAX_STATES];
    double step; /* proposed after the last full step: the next call's first guess (0: none) */
    long accepted, rejected, evaluations;
} erk_work;

typedef struct {
    erk_method method;
    double relative_tolerance;
    const double *absolute_tolerance; /* one per state */
    double max_step;                  /* s */
    long max_steps;                   /* per call */
} erk_settings;

/* Integrate x from t0 to exactly t1 (t1 > t0). Returns 0; or nonzero with why[] when the model
 * refused a state, the step size underflowed or max_steps were not enough (x is then undefined). */
int erk_integrate(erk_rhs rhs, void *context, size_t n, double *x, double t0, double t1, const erk_settings *settings,
                  erk_work *work, char *why, size_t why_size);

#endif
