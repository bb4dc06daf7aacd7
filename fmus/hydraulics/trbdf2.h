/* TR-BDF2 (Bank et al. 1985; as analysed and implemented by Hosea and Shampine, Appl. Numer. Math.
 * 20 (1996) 21-37, MATLAB's ode23tb): a one-step, L-stable, stiffly accurate implicit method of
 * order 2 with an embedded order-3 error estimate. A trapezoidal stage to t + gamma h, then a BDF2
 * stage to t + h, gamma = 2 - sqrt(2), so that both stages share one Newton matrix I - d h J
 * (d = gamma / 2): at most one factorisation per step, fewer where a matrix serves several steps
 * (max_matrix_age).
 *
 * The model owns the linear algebra (factor/solve), so it can exploit its Jacobian's structure.
 * Work memory is plain data the caller keeps (a model keeps it inside its FMU state). No
 * allocation. */
#ifndef EXC_TRBDF2_H
#define EXC_TRBDF2_H

#include <stddef.h>

#define TRBDF2_MAX_STATES 32

typedef struct {
    /* dx/dt at (t, x). */
    void (*rates)(void *context, double t, const double *x, double *dxdt);
    /* Build and factor the Newton matrix I - gamma_h J(t, x) (J exact or approximate); returns
     * nonzero when it is singular. When dxdt is not NULL, dx/dt at (t, x) goes there as well
     * (singular or not): the Jacobian's evaluation gives it, and a call's first step needs it. */
    int (*factor)(void *context, double t, const double *x, double gamma_h, double *dxdt);
    /* x <- (I - gamma_h J)^-1 x with the last factorisation (which the model keeps across calls
     * when max_matrix_age > 1: the work's matrix_gamma_h says it holds one). */
    void (*solve)(void *context, double *x);
} trbdf2_system;

typedef struct {
    double relative_tolerance;
    /* Per state: absolute tolerance; 0 leaves the state out of error and Newton control (pure
     * quadratures such as an energy, which nothing depends on). */
    const double *absolute_tolerance;
    double max_step; /* s */
    long max_steps;  /* per call */
    /* Steps one Newton matrix may serve, across calls too (1: a fresh one every step); it is
     * renewed earlier when Newton converges slowly or fails with it, or d h changes. */
    long max_matrix_age;
} trbdf2_settings;

typedef struct {
    double step;     /* proposed after the last step: the next call's first guess (0: none) */
    long accepted, rejected, newton_failures, evaluations, factorizations;
    long matrix_refreshes; /* steps tried again with a fresh Newton matrix after an old one failed */
    double matrix_gamma_h; /* d h of the model's current factorisation (0: none that may be kept) */
    long matrix_age;       /* steps it has served */
} trbdf2_work;

/* Integrate x from t0 to exactly t1 (t1 > t0). Returns 0; or nonzero with why[] when the step
 * size underflowed, the Newton matrix was singular or max_steps were not enough (x is then
 * undefined: the caller restores it). */
int trbdf2_integrate(const trbdf2_system *system, void *context, size_t n, double *x, double t0, double t1,
                     const trbdf2_settings *settings, trbdf2_work *work, char *why, size_t why_size);

#endif
