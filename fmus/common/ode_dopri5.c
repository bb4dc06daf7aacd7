/* Dormand-Prince 5(4), FSAL, with the standard step-size controller (Hairer et al., II.4). */
#include "ode_dopri5.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

static const double c[7] = {0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0};
static const double a[7][6] = {
    {0},
    {1.0 / 5.0},
    {3.0 / 40.0, 9.0 / 40.0},
    {44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0},
    {19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0},
    {9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0},
    {35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0},
};
/* fifth-order weights minus the embedded fourth-order ones: the local error estimate */
static const double error_weight[7] = {71.0 / 57600.0,      0.0, -71.0 / 16695.0, 71.0 / 1920.0,
                                       -17253.0 / 339200.0, 22.0 / 525.0, -1.0 / 40.0};

int dopri5_integrate(dopri5_rhs rhs, void *context, size_t n, double *x, double t0, double t1,
                     const dopri5_settings *settings, dopri5_work *work, char *why, size_t why_size)
{
    double t = t0, h;
    long steps = 0;
    size_t i;
    int s, j;
    if (n > DOPRI5_MAX_STATES || !(t1 > t0)) {
        snprintf(why, why_size, "integrator called with %zu states from t = %.17g to %.17g", n, t0, t1);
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
        if (t + h >= t1 || t + 1.01 * h >= t1) { /* land exactly on t1, no sliver of a step left */
            h = t1 - t;
            last = 1;
        }
        if (++steps > settings->max_steps) {
            snprintf(why, why_size, "more than %ld integrator steps between t = %.9g and %.9g s", settings->max_steps,
                     t0, t1);
            return 1;
        }
        for (s = 1; s < 7; s++) {
            for (i = 0; i < n; i++) {
                double sum = 0.0;
                for (j = 0; j < s; j++) {
                    sum += a[s][j] * work->stage[j][i];
                }
                work->trial[i] = x[i] + h * sum;
            }
            if (rhs(context, t + c[s] * h, work->trial, work->stage[s])) {
                break;
            }
            work->evaluations++;
        }
        if (s == 7) { /* trial holds the fifth-order solution (row 7 of a is its weights) */
            for (i = 0; i < n; i++) {
                double local = 0.0, scale;
                for (j = 0; j < 7; j++) {
                    local += error_weight[j] * work->stage[j][i];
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
            memcpy(work->stage[0], work->stage[6], n * sizeof *x); /* first same as last */
            work->accepted++;
            factor = error > 0.0 ? fmin(5.0, fmax(0.2, 0.9 * pow(error, -0.2))) : 5.0;
        } else {
            work->rejected++;
            factor = isfinite(error) ? fmax(0.2, 0.9 * pow(error, -0.2)) : 0.25;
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
