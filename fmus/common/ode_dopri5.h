/* Dormand-Prince 5(4) with step-size control (Hairer, Norsett, Wanner, Solving ODEs I, II.5):
 * an explicit integrator for models whose fastest modes the step control can follow. Work memory
 * lives in a plain-data struct the caller owns (a model keeps it inside its FMU state). */
#ifndef ODE_DOPRI5_H
#define ODE_DOPRI5_H

#include <stddef.h>

#define DOPRI5_MAX_STATES 16

/* dx/dt at (t, x); returns 0, or nonzero when x is outside the model's domain. */
typedef int (*dopri5_rhs)(void *context, double t, const double *x, double *dxdt);

typedef struct {
    double stage[7][DOPRI5_MAX_STATES];
    double trial[DOPRI5_MAX_STATES];
    double step;        /* proposed after the last full step: the next call's first guess (0: none) */
    long accepted, rejected, evaluations;
} dopri5_work;

typedef struct {
    double relative_tolerance;
    const double *absolute_tolerance; /* one per state */
    double max_step;                  /* s */
    long max_steps;                   /* per call */
} dopri5_settings;

/* Integrate x from t0 to exactly t1 (t1 > t0). Returns 0; or nonzero with why[] when the model
 * refused a state, the step size underflowed or max_steps were not enough (x is then undefined). */
int dopri5_integrate(dopri5_rhs rhs, void *context, size_t n, double *x, double t0, double t1,
                     const dopri5_settings *settings, dopri5_work *work, char *why, size_t why_size);

#endif
