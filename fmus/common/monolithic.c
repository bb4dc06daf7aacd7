/* The monolithic reference's right-hand side: monolithic.h. */
#include "monolithic.h"

#include <float.h>
#include <math.h>
#include <string.h>

static int fail(monolithic_system *system, double t, int status, monolithic_function function, size_t stage,
                size_t link)
{
    system->failure.time = t;
    system->failure.status = status;
    system->failure.function = (int)function;
    system->failure.stage = (int)stage;
    system->failure.link = (int)link;
    system->failure.index = -1;
    return status;
}

/* 0 when the count values a call gave are finite, else MONOLITHIC_NOT_FINITE with the first that is not. */
static int check_finite(monolithic_system *system, double t, const double *values, size_t count,
                        monolithic_function function, size_t stage, size_t link)
{
    for (size_t j = 0; j < count; ++j) {
        if (!isfinite(values[j])) {
            fail(system, t, MONOLITHIC_NOT_FINITE, function, stage, link);
            system->failure.index = (int)j;
            system->failure.value = values[j];
            return MONOLITHIC_NOT_FINITE;
        }
    }
    return 0;
}

int monolithic_set_point(monolithic_system *system, double tau, const double *y)
{
    const double t = system->segment_start + tau * system->segment_length;
    for (size_t s = 0; s < system->stage_count; ++s) {
        const monolithic_stage *stage = &system->stages[s];
        int status = (int)stage->set_time(stage->component, t);
        if (status > fmi2Warning) {
            return fail(system, t, status, MONOLITHIC_SET_TIME, s, 0);
        }
        status = (int)stage->set_states(stage->component, y + stage->first_state, stage->state_count);
        if (status > fmi2Warning) {
            return fail(system, t, status, MONOLITHIC_SET_STATES, s, 0);
        }
    }
    /* the links' sources give outputs of their states alone: any order is consistent */
    for (size_t s = 0; s < system->stage_count; ++s) {
        const monolithic_stage *stage = &system->stages[s];
        for (size_t i = stage->first_link; i < stage->first_link + stage->link_count; ++i) {
            const monolithic_link *link = &system->links[i];
            double *values = system->values + link->offset;
            int status = (int)link->get(link->source, link->source_refs, link->count, values);
            if (status > fmi2Warning) {
                return fail(system, t, status, MONOLITHIC_GET_REAL, s, i);
            }
            status = check_finite(system, t, values, link->count, MONOLITHIC_GET_REAL, s, i);
            if (status) {
                return status;
            }
            status = (int)link->set(link->target, link->target_refs, link->count, values);
            if (status > fmi2Warning) {
                return fail(system, t, status, MONOLITHIC_SET_REAL, s, i);
            }
        }
    }
    return 0;
}

int monolithic_rates(monolithic_system *system, double tau, const double *y, double *rates)
{
    int status = monolithic_set_point(system, tau, y);
    ++system->evaluations;
    if (status) {
        return status;
    }
    for (size_t s = 0; s < system->stage_count; ++s) {
        const monolithic_stage *stage = &system->stages[s];
        double *slice = rates + stage->first_state;
        const double t = system->segment_start + tau * system->segment_length;
        status = (int)stage->get_derivatives(stage->component, slice, stage->state_count);
        if (status > fmi2Warning) {
            return fail(system, t, status, MONOLITHIC_GET_DERIVATIVES, s, 0);
        }
        status = check_finite(system, t, slice, stage->state_count, MONOLITHIC_GET_DERIVATIVES, s, 0);
        if (status) {
            return status;
        }
        for (size_t i = 0; i < stage->state_count; ++i) {
            slice[i] *= system->segment_length;
        }
    }
    return 0;
}

int monolithic_jacobian(monolithic_system *system, double tau, const double *y, const double *rates,
                        const double *scale, double *jacobian, double *work)
{
    const size_t n = system->state_count;
    const double root_eps = sqrt(DBL_EPSILON);
    double *perturbed = work, *column = work + n;
    for (size_t j = 0; j < n; ++j) {
        perturbed[j] = y[j];
    }
    for (size_t j = 0; j < n; ++j) {
        const double delta = root_eps * fmax(fabs(y[j]), scale[j]);
        perturbed[j] = y[j] + delta;
        int status = monolithic_rates(system, tau, perturbed, column);
        perturbed[j] = y[j];
        if (status) {
            return status;
        }
        /* the step actually taken, so that round-off in y + delta does not bias the quotient */
        const double taken = (y[j] + delta) - y[j];
        for (size_t i = 0; i < n; ++i) {
            jacobian[i * n + j] = (column[i] - rates[i]) / taken;
        }
    }
    return 0;
}

/* One column of a stage's partials: d(unknowns)/d(known) into column[]. */
static int partial(monolithic_system *system, size_t s, double t, const fmi2ValueReference *unknowns, size_t count,
                   fmi2ValueReference known, double *column)
{
    const monolithic_stage *stage = &system->stages[s];
    const double seed = 1.0;
    int status = (int)stage->directional(stage->component, unknowns, count, &known, 1, &seed, column);
    if (status > fmi2Warning) {
        return fail(system, t, status, MONOLITHIC_DIRECTIONAL_DERIVATIVE, s, 0);
    }
    return check_finite(system, t, column, count, MONOLITHIC_DIRECTIONAL_DERIVATIVE, s, 0);
}

int monolithic_jacobian_exact(monolithic_system *system, double tau, const double *y, double *jacobian, double *work)
{
    const size_t n = system->state_count;
    const double t = system->segment_start + tau * system->segment_length, scale = system->segment_length;
    int status = monolithic_set_point(system, tau, y);
    if (status) {
        return status;
    }
    for (size_t i = 0; i < n * n; ++i) {
        jacobian[i] = 0.0;
    }
    for (size_t s = 0; s < system->stage_count; ++s) {
        const monolithic_stage *target = &system->stages[s];
        const size_t rows = target->state_count, top = target->first_state;
        /* the stage's own block, one state's column at a time */
        for (size_t j = 0; j < rows; ++j) {
            double *column = work;
            status = partial(system, s, t, target->derivative_refs, rows, target->state_refs[j], column);
            if (status) {
                return status;
            }
            for (size_t i = 0; i < rows; ++i) {
                jacobian[(top + i) * n + top + j] = scale * column[i];
            }
        }
        /* each input link: (target's derivatives by its inputs) x (source's outputs by its states) */
        for (size_t l = target->first_link; l < target->first_link + target->link_count; ++l) {
            const monolithic_link *link = &system->links[l];
            size_t r = 0;
            while (r < system->stage_count && system->stages[r].component != link->source) {
                ++r;
            }
            if (r == system->stage_count) {
                continue; /* from a component outside the ODE (held between samples): no column */
            }
            const monolithic_stage *source = &system->stages[r];
            double *by_input = work, *output_column = work + rows * link->count; /* rows x count, count */
            for (size_t k = 0; k < link->count; ++k) {
                status = partial(system, s, t, target->derivative_refs, rows, link->target_refs[k], by_input + k * rows);
                if (status) {
                    return status;
                }
            }
            for (size_t j = 0; j < source->state_count; ++j) {
                status = partial(system, r, t, link->source_refs, link->count, source->state_refs[j], output_column);
                if (status) {
                    return status;
                }
                for (size_t i = 0; i < rows; ++i) {
                    double sum = 0.0;
                    for (size_t k = 0; k < link->count; ++k) {
                        sum += by_input[k * rows + i] * output_column[k];
                    }
                    jacobian[(top + i) * n + source->first_state + j] += scale * sum;
                }
            }
        }
    }
    return 0;
}

int monolithic_completed_step(monolithic_system *system, double tau, const double *y, int *enter_event,
                              int *terminate)
{
    int status = monolithic_set_point(system, tau, y);
    *enter_event = 0;
    *terminate = 0;
    if (status) {
        return status;
    }
    for (size_t s = 0; s < system->stage_count; ++s) {
        const monolithic_stage *stage = &system->stages[s];
        fmi2Boolean event = fmi2False, stop = fmi2False;
        status = (int)stage->completed_step(stage->component, fmi2True, &event, &stop);
        if (status > fmi2Warning) {
            return fail(system, system->segment_start + tau * system->segment_length, status,
                        MONOLITHIC_COMPLETED_STEP, s, 0);
        }
        *enter_event |= event == fmi2True;
        *terminate |= stop == fmi2True;
    }
    return 0;
}

int monolithic_newton_factor(size_t n, const double *jacobian, double gamma, double *lu, int *pivots)
{
    for (size_t i = 0; i < n * n; ++i) {
        lu[i] = -gamma * jacobian[i];
    }
    for (size_t i = 0; i < n; ++i) {
        lu[i * n + i] += 1.0;
    }
    /* Gaussian elimination with partial pivoting (Golub and Van Loan, algorithm 3.4.1), row-major;
     * a zero multiplier skips its row: the coupled Jacobian is about four fifths zeros */
    for (size_t k = 0; k < n; ++k) {
        size_t pivot = k;
        for (size_t i = k + 1; i < n; ++i) {
            if (fabs(lu[i * n + k]) > fabs(lu[pivot * n + k])) {
                pivot = i;
            }
        }
        pivots[k] = (int)pivot;
        if (lu[pivot * n + k] == 0.0) {
            return 1;
        }
        if (pivot != k) {
            for (size_t j = 0; j < n; ++j) {
                const double swap = lu[k * n + j];
                lu[k * n + j] = lu[pivot * n + j];
                lu[pivot * n + j] = swap;
            }
        }
        for (size_t i = k + 1; i < n; ++i) {
            const double multiplier = lu[i * n + k] / lu[k * n + k];
            if (multiplier == 0.0) {
                continue;
            }
            lu[i * n + k] = multiplier;
            for (size_t j = k + 1; j < n; ++j) {
                lu[i * n + j] -= multiplier * lu[k * n + j];
            }
        }
    }
    return 0;
}

void monolithic_newton_solve(size_t n, const double *lu, const int *pivots, const double *r, double *z)
{
    if (z != r) {
        memcpy(z, r, n * sizeof *z);
    }
    for (size_t k = 0; k < n; ++k) { /* P z, then L^-1 */
        const size_t pivot = (size_t)pivots[k];
        if (pivot != k) {
            const double swap = z[k];
            z[k] = z[pivot];
            z[pivot] = swap;
        }
    }
    for (size_t i = 1; i < n; ++i) {
        double sum = z[i];
        for (size_t j = 0; j < i; ++j) {
            sum -= lu[i * n + j] * z[j];
        }
        z[i] = sum;
    }
    for (size_t i = n; i-- > 0;) { /* U^-1 */
        double sum = z[i];
        for (size_t j = i + 1; j < n; ++j) {
            sum -= lu[i * n + j] * z[j];
        }
        z[i] = sum / lu[i * n + i];
    }
}

void monolithic_jacobian_times(size_t n, const double *jacobian, const double *v, double *jv)
{
    for (size_t i = 0; i < n; ++i) {
        double sum = 0.0;
        for (size_t j = 0; j < n; ++j) {
            sum += jacobian[i * n + j] * v[j];
        }
        jv[i] = sum;
    }
}
