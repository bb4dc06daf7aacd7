/* TR-BDF2 with step-size control (see trbdf2.h).
 *
 * As an ESDIRK method (Hosea and Shampine 1996, section 2):
 *     c = (0, gamma, 1),  A = [0 0 0; d d 0; w w d],  b = (w, w, d),
 *     gamma = 2 - sqrt(2),  d = gamma / 2,  w = sqrt(2) / 4,
 * i.e. z = x + d h (f(x) + f(z)) (trapezoidal rule to t + gamma h), then
 * x1 = x + w h (f(x) + f(z)) + d h f(x1) (BDF2 through x, z, x1). Embedded order-3 weights
 * bhat = ((1 - w) / 3, (3 w + 1) / 3, d / 3); the error estimate h sum (b - bhat) f is passed
 * through (I - d h J)^-1 (Shampine's filter for stiff problems), which leaves it O(h^3) for
 * non-stiff components and bounded for the stiff ones.
 *
 * Stage equations by simplified Newton with the matrix I - d h J(t, x) of the step's start (the
 * model's factor/solve), or of an earlier step's start (settings.max_matrix_age): a matrix of the
 * same d h serves on while both stages converge within MATRIX_KEPT_ITERATIONS iterations; when a
 * stage does not converge with an old matrix, the step is tried again with a fresh one before its
 * size is cut. The stage derivatives are recovered from the converged stages,
 * f(z) = (z - psi) / (d h), which does not amplify the Newton error for stiff components. */
#include "trbdf2.h"

#include <math.h>
#include <stdio.h>

#define SQRT2 1.41421356237309504880
#define GAMMA (2.0 - SQRT2)
#define D (1.0 - 0.5 * SQRT2)
#define W (0.25 * SQRT2)
#define ERROR_F0 (W - (1.0 - W) / 3.0)
#define ERROR_FZ (W - (3.0 * W + 1.0) / 3.0)
#define ERROR_F1 (D - D / 3.0)

/* Newton: converged when the weighted increment is this small against the error test's 1;
 * given up after so many iterations or when an increment does not shrink. */
#define NEWTON_TOLERANCE 0.03
#define NEWTON_MAX_ITERATIONS 7
/* An old Newton matrix serves the next step only if neither stage needed more iterations than
 * this with it, and only for the same d h (within round-off: the last step of a call is cut to the
 * call's end). */
#define MATRIX_KEPT_ITERATIONS 2
#define SAME_GAMMA_H 1e-9

/* Step-size controller (order-3 estimate of an order-2 step): h_new = h * clamp(0.9 err^(-1/3)). */
#define SAFETY 0.9
#define MIN_FACTOR 0.2
#define MAX_FACTOR 5.0
#define NEWTON_FAILURE_FACTOR 0.25

static double weighted_rms(size_t n, const double *v, const double *weight, size_t controlled)
{
    double sum = 0.0;
    size_t i;
    for (i = 0; i < n; i++) {
        const double e = v[i] * weight[i];
        sum += e * e;
    }
    return controlled > 0 ? sqrt(sum / (double)controlled) : 0.0;
}

/* Solve z = psi + dh f(t, z) for z, from the guess in z. Returns 0 when converged, with the
 * iterations it took in *iterations. */
static int newton(const trbdf2_system *system, void *context, size_t n, double t, double dh, const double *psi,
                  double *z, double *f, const double *weight, size_t controlled, trbdf2_work *work,
                  int *iterations)
{
    double delta[TRBDF2_MAX_STATES], previous = 0.0;
    size_t i;
    int iteration;
    for (iteration = 0; iteration < NEWTON_MAX_ITERATIONS; iteration++) {
        double norm;
        *iterations = iteration + 1;
        system->rates(context, t, z, f);
        work->evaluations++;
        for (i = 0; i < n; i++) {
            delta[i] = psi[i] + dh * f[i] - z[i];
        }
        system->solve(context, delta);
        for (i = 0; i < n; i++) {
            z[i] += delta[i];
        }
        norm = weighted_rms(n, delta, weight, controlled);
        if (!isfinite(norm)) {
            return 1;
        }
        if (norm <= NEWTON_TOLERANCE) {
            return 0;
        }
        if (iteration > 0 && norm >= previous) {
            return 1; /* not contracting: a smaller step will do better */
        }
        previous = norm;
    }
    return 1;
}

int trbdf2_integrate(const trbdf2_system *system, void *context, size_t n, double *x, double t0, double t1,
                     const trbdf2_settings *settings, trbdf2_work *work, char *why, size_t why_size)
{
    double f0[TRBDF2_MAX_STATES], fz[TRBDF2_MAX_STATES], f1[TRBDF2_MAX_STATES];
    double z[TRBDF2_MAX_STATES], x1[TRBDF2_MAX_STATES], psi[TRBDF2_MAX_STATES];
    double estimate[TRBDF2_MAX_STATES], weight[TRBDF2_MAX_STATES];
    const double rtol = settings->relative_tolerance;
    double t = t0, h;
    long steps = 0;
    size_t i, controlled = 0;
    int have_f0 = 0; /* f0 = f(t, x) is known: the first factorisation gives it */
    int iterations_z, iterations_x1;

    if (n > TRBDF2_MAX_STATES) {
        snprintf(why, why_size, "TR-BDF2: %zu states, at most %d supported", n, TRBDF2_MAX_STATES);
        return 1;
    }
    for (i = 0; i < n; i++) {
        controlled += settings->absolute_tolerance[i] > 0.0;
    }
    h = work->step > 0.0 ? work->step : t1 - t0;
    h = fmin(h, settings->max_step);

    while (t < t1) {
        const double remaining = t1 - t;
        const double smallest = 64.0 * 2.2e-16 * fmax(fabs(t), 1.0);
        const int last = h >= remaining;
        const double planned = h; /* before cutting the last step short: a fair guess for the next call */
        double error, factor;
        int kept;
        if (last) {
            h = remaining;
        }
        if (++steps > settings->max_steps) {
            snprintf(why, why_size, "TR-BDF2: %ld steps from t = %.17g s did not reach %.17g s (at %.17g s, step %g s)",
                     settings->max_steps, t0, t1, t, h);
            return 1;
        }
        if (h < smallest) {
            snprintf(why, why_size, "TR-BDF2: the step size fell to %g s at t = %.17g s", h, t);
            return 1;
        }
        for (i = 0; i < n; i++) {
            const double atol = settings->absolute_tolerance[i];
            weight[i] = atol > 0.0 ? 1.0 / (atol + rtol * fabs(x[i])) : 0.0;
        }
        /* The model's Newton matrix, kept from an earlier step while it serves (header), or new. */
        kept = work->matrix_gamma_h > 0.0 && fabs(D * h - work->matrix_gamma_h) <= SAME_GAMMA_H * D * h &&
               work->matrix_age < settings->max_matrix_age;
        if (!kept) {
            work->factorizations++;
            work->matrix_gamma_h = 0.0;
            if (system->factor(context, t, x, D * h, have_f0 ? NULL : f0)) {
                have_f0 = 1;
                work->newton_failures++;
                h *= NEWTON_FAILURE_FACTOR;
                continue;
            }
            work->matrix_gamma_h = D * h;
            work->matrix_age = 0;
        } else if (!have_f0) {
            system->rates(context, t, x, f0);
            work->evaluations++;
        }
        have_f0 = 1;

        /* Trapezoidal stage to t + gamma h; predictor: Euler. */
        for (i = 0; i < n; i++) {
            psi[i] = x[i] + D * h * f0[i];
            z[i] = x[i] + GAMMA * h * f0[i];
        }
        if (newton(system, context, n, t + GAMMA * h, D * h, psi, z, fz, weight, controlled, work, &iterations_z)) {
            work->matrix_gamma_h = 0.0;
            if (kept) {
                work->matrix_refreshes++; /* the same step again with a fresh matrix */
                continue;
            }
            work->newton_failures++;
            h *= NEWTON_FAILURE_FACTOR;
            continue;
        }
        for (i = 0; i < n; i++) {
            fz[i] = (z[i] - psi[i]) / (D * h);
        }

        /* BDF2 stage to t + h; predictor: the line through x and z. */
        for (i = 0; i < n; i++) {
            psi[i] = x[i] + W * h * (f0[i] + fz[i]);
            x1[i] = x[i] + (z[i] - x[i]) / GAMMA;
        }
        if (newton(system, context, n, t + h, D * h, psi, x1, f1, weight, controlled, work, &iterations_x1)) {
            work->matrix_gamma_h = 0.0;
            if (kept) {
                work->matrix_refreshes++;
                continue;
            }
            work->newton_failures++;
            h *= NEWTON_FAILURE_FACTOR;
            continue;
        }
        if (iterations_z > MATRIX_KEPT_ITERATIONS || iterations_x1 > MATRIX_KEPT_ITERATIONS) {
            work->matrix_gamma_h = 0.0; /* converging slowly: a fresh matrix for the next step */
        }
        for (i = 0; i < n; i++) {
            f1[i] = (x1[i] - psi[i]) / (D * h);
            estimate[i] = h * (ERROR_F0 * f0[i] + ERROR_FZ * fz[i] + ERROR_F1 * f1[i]);
        }
        system->solve(context, estimate);
        error = weighted_rms(n, estimate, weight, controlled);
        factor = error > 0.0 ? SAFETY * pow(error, -1.0 / 3.0) : MAX_FACTOR;
        factor = fmin(MAX_FACTOR, fmax(MIN_FACTOR, factor));
        if (!(error <= 1.0)) {
            work->rejected++;
            h *= isfinite(factor) ? factor : MIN_FACTOR;
            continue;
        }
        work->accepted++;
        work->matrix_age++;
        t = last ? t1 : t + h;
        for (i = 0; i < n; i++) {
            x[i] = x1[i];
            f0[i] = f1[i];
        }
        h = fmin(h * factor, settings->max_step);
        work->step = last ? fmin(fmax(h, planned), settings->max_step) : h;
    }
    return 0;
}
