/* Embedded explicit Runge-Kutta pairs, FSAL, with the standard step-size controller
 * (Hairer et al., II.4): Dormand-Prince 5(4) (ibid. II.5) and Bogacki-Shampine 3(2)
 * (Appl. Math. Lett. 2 (1989) 321). In both, the last stage row is the propagated solution's
 * weights, so the last stage is f at the new point: the next step's first. */
#include "ode_erk.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

typedef struct {
    int stages;
    double error_exponent; /* 1 / (order of the embedded solution + 1) */
    double c[ERK_MAX_STAGES];
    double a[ERK_MAX_STAGES][ERK_MAX_STAGES];
    double error_weight[ERK_MAX_STAGES]; /* propagated minus embedded weights */
} tableau;

static const tableau methods[] = {
    [ERK_BOGACKI_SHAMPINE_32] = {
        4, 1.0 / 3.0,
        {0.0, 1.0 / 2.0, 3.0 / 4.0, 1.0},
        {{0.0}, {1.0 / 2.0}, {0.0, 3.0 / 4.0}, {2.0 / 9.0, 1.0 / 3.0, 4.0 / 9.0}},
        {-5.0 / 72.0, 1.0 / 12.0, 1.0 / 9.0, -1.0 / 8.0},
    },
    [ERK_DORMAND_PRINCE_54] = {
        7, 1.0 / 5.0,
        {0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0},
        {
            {0.0},
            {1.0 / 5.0},
            {3.0 / 40.0, 9.0 / 40.0},
            {44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0},
            {19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0},
            {9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0},
            {35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0},
        },
        {71.0 / 57600.0, 0.0, -71.0 / 16695.0, 71.0 / 1920.0, -17253.0 / 339200.0, 22.0 / 525.0, -1.0 / 40.0},
    },
};

int erk_integrate(erk_rhs rhs, void *context, size_t n, double *x, double t0, double t1, const erk_settings *settings,
                  erk_work *work, char *why, size_t why_size)
{
    const tableau *m = &methods[settings->method == ERK_DORMAND_PRINCE_54 ? ERK_DORMAND_PRINCE_54
                                                                           : ERK_BOGACKI_SHAMPINE_32];
    const int last_stage = m->stages - 1;
    double t = t0, h;
    long steps = 0;
    size_t i;
    int s, j;
    if (n > ERK_MAX_STATES || !(t1 > t0)) {
        snprintf(why, why_size, "integrator called with %zu states from t = %.17g to %.17g", n, t0, t1);
        return 1;
    }
    if ((t1 - t0) / settings->max_step > (double)settings->max_steps) { /* refused before any work */
        snprintf(why, why_size, "%.9g s from t = %.9g s need more than %ld integrator steps of at most %g s",
                 t1 - t0, t0, settings->max_steps, settings->max_step);
        return 1;
    }
    if (rhs(context, t, x, work->stage[0])) {
        snprintf(why, why_size, "the model refused its state at t = %.9g s", t);
        return 1;
    }
    work->evaluations++;
    h = work->step > 0.0 ? work->step : fmin(settings->max_step, 1e-4);
    while (t < t1) {
        double error = 0.0, factor;
        int last = 0;
        if (t + 1.01 * h >= t1) { /* land exactly on t1, no sliver of a step left */
            h = t1 - t;
            last = 1;
        }
        if (++steps > settings->max_steps) {
            snprintf(why, why_size, "more than %ld integrator steps between t = %.9g and %.9g s", settings->max_steps,
                     t0, t1);
            return 1;
        }
        for (s = 1; s < m->stages; s++) {
            for (i = 0; i < n; i++) {
                double sum = 0.0;
                for (j = 0; j < s; j++) {
                    sum += m->a[s][j] * work->stage[j][i];
                }
                work->trial[i] = x[i] + h * sum;
            }
            if (rhs(context, t + m->c[s] * h, work->trial, work->stage[s])) {
                break;
            }
            work->evaluations++;
        }
        if (s == m->stages) { /* trial holds the propagated solution (the last row of a) */
            for (i = 0; i < n; i++) {
                double local = 0.0, scale;
                for (j = 0; j < m->stages; j++) {
                    local += m->error_weight[j] * work->stage[j][i];
                }
                scale = settings->absolute_tolerance[i] + settings->relative_tolerance * fmax(fabs(x[i]), fabs(work->trial[i]));
                error += (h * local / scale) * (h * local / scale);
            }
            error = sqrt(error / (double)n);
        } else {
            error = INFINITY; /* a stage left the model's domain: retry smaller */
        }
        if (error <= 1.0) {
            t = last ? t1 : t + h;
            memcpy(x, work->trial, n * sizeof *x);
            memcpy(work->stage[0], work->stage[last_stage], n * sizeof *x); /* first same as last */
            work->accepted++;
            factor = error > 0.0 ? fmin(5.0, fmax(0.2, 0.9 * pow(error, -m->error_exponent))) : 5.0;
        } else {
            work->rejected++;
            factor = isfinite(error) ? fmax(0.2, 0.9 * pow(error, -m->error_exponent)) : 0.25;
        }
        h = fmin(h * factor, settings->max_step);
        if (error <= 1.0 && !last) {
            work->step = h; /* a truncated last step says nothing about the next call's step */
        }
        if (h < 1e-14 * fmax(1.0, fabs(t))) {
            snprintf(why, why_size, "integrator step size underflow at t = %.9g s", t);
            return 1;
        }
    }
    return 0;
}
