/* FmuFrameworkTest: the smallest model that uses every part of fmu_model.h the Controller does not
 * (continuous states, derivatives, advance() and its failure, a time event that changes a state,
 * a cross-parameter check), so that tests/test_fmu_framework.py can check the framework's Model
 * Exchange and Co-Simulation paths against closed-form results. Built into build/test_fmus/, not
 * shipped with the machine's FMUs.
 *
 *     dx/dt = (u - x)/T              first-order lag of the input u (held constant over a step)
 *     x -> x + jump  at t_0 + k*period, k = 1, 2, ...
 *     y = x
 *
 * Partial derivatives (fmi2GetDirectionalDerivative): d(dx/dt)/dx = -1/T, d(dx/dt)/du = 1/T,
 * dy/dx = 1, dy/du = 0.
 *
 * advance() uses the exact solution x(t1) = u + (x(t0) - u)*exp(-(t1 - t0)/T), and fails (the
 * framework then returns fmi2Discard) when x would exceed x_limit.
 */
#include <math.h>
#include <stddef.h>
#include <stdio.h>

#include "fmu_model.h"

typedef struct {
    double u, x, dx, y;
    double time_constant, period, jump, x_limit, x_start;
    double first_event_time;
    long events;
} lag;

enum { VR_U, VR_X, VR_DX, VR_Y, VR_T, VR_PERIOD, VR_JUMP, VR_X_LIMIT, VR_X_START, VARIABLE_COUNT };

static double initialize(void *data, double start_time)
{
    lag *m = (lag *)data;
    m->x = m->x_start;
    m->y = m->x;
    m->first_event_time = start_time;
    m->events = 0;
    return start_time + m->period;
}

static void evaluate(void *data, double time)
{
    lag *m = (lag *)data;
    (void)time;
    m->dx = (m->u - m->x) / m->time_constant;
    m->y = m->x;
}

static double event_update(void *data, double time, int time_event_due)
{
    lag *m = (lag *)data;
    (void)time;
    if (time_event_due) {
        m->events += 1;
        m->x += m->jump;
    }
    return m->first_event_time + (double)(m->events + 1) * m->period;
}

static int advance(void *data, double t_from, double t_to, double tolerance, char *why, size_t why_size)
{
    lag *m = (lag *)data;
    const double x = m->u + (m->x - m->u) * exp(-(t_to - t_from) / m->time_constant);
    (void)tolerance;
    if (x > m->x_limit) {
        snprintf(why, why_size, "x = %g would pass x_limit = %g", x, m->x_limit);
        return 1;
    }
    m->x = x;
    return 0;
}

static void partials(const void *data, double time, fmu_jacobian *jacobian)
{
    const lag *m = (const lag *)data;
    (void)time;
    fmu_set_partial(jacobian, offsetof(lag, dx), offsetof(lag, x), -1.0 / m->time_constant);
    fmu_set_partial(jacobian, offsetof(lag, dx), offsetof(lag, u), 1.0 / m->time_constant);
    fmu_zero_partials_of(jacobian, offsetof(lag, y));
    fmu_set_partial(jacobian, offsetof(lag, y), offsetof(lag, x), 1.0);
}

static int validate(const void *data, char *why, size_t why_size)
{
    const lag *m = (const lag *)data;
    if (!(m->x_start < m->x_limit)) {
        snprintf(why, why_size, "x_start = %g must lie below x_limit = %g", m->x_start, m->x_limit);
        return 1;
    }
    return 0;
}

#define PARAMETER(name_, variability_, unit_, start_, range_, member, description_)                  \
    {name_, description_, unit_, FMU_REAL, FMU_PARAMETER, variability_, FMU_EXACT, start_, range_, 0.0, \
     offsetof(lag, member), NULL, NULL, NULL}

static const fmu_variable variables[VARIABLE_COUNT] = {
    [VR_U] = {"u", "input of the lag", "1", FMU_REAL, FMU_INPUT, FMU_CONTINUOUS, FMU_INITIAL_NONE, 0.0, NULL,
              0.0, offsetof(lag, u), NULL, NULL, NULL},
    [VR_X] = {"x", "state of the lag", "1", FMU_REAL, FMU_LOCAL, FMU_CONTINUOUS, FMU_CALCULATED, 0.0, NULL, 2.0,
              offsetof(lag, x), NULL, NULL, FMU_DEPENDS_ON(VR_X_START)},
    [VR_DX] = {"der(x)", "(u - x)/T", "1/s", FMU_REAL, FMU_LOCAL, FMU_CONTINUOUS, FMU_CALCULATED, 0.0, NULL, 0.0,
               offsetof(lag, dx), FMU_DERIVATIVE_OF(VR_X), FMU_DEPENDS_ON(VR_U, VR_X),
               FMU_DEPENDS_ON(VR_U, VR_T, VR_X_START)},
    [VR_Y] = {"y", "output: the state", "1", FMU_REAL, FMU_OUTPUT, FMU_CONTINUOUS, FMU_CALCULATED, 0.0, NULL,
              0.0, offsetof(lag, y), NULL, FMU_DEPENDS_ON(VR_X), FMU_DEPENDS_ON(VR_X_START)},
    [VR_T] = PARAMETER("T", FMU_FIXED, "s", 0.5, FMU_ABOVE(0.0), time_constant, "time constant"),
    [VR_PERIOD] = PARAMETER("period", FMU_FIXED, "s", 0.25, FMU_ABOVE(0.0), period, "time between jumps"),
    [VR_JUMP] = PARAMETER("jump", FMU_TUNABLE, "1", 0.1, NULL, jump, "added to x at each time event"),
    [VR_X_LIMIT] = PARAMETER("x_limit", FMU_TUNABLE, "1", 10.0, NULL, x_limit, "advance() fails above it"),
    [VR_X_START] = PARAMETER("x_start", FMU_FIXED, "1", 0.0, NULL, x_start, "x at the start time"),
};

const fmu_model fmu_model_definition = {
    .identifier = "FmuFrameworkTest",
    .description = "first-order lag with periodic jumps: a test model of the FMU framework",
    .version = "1.0",
    .variables = variables,
    .variable_count = VARIABLE_COUNT,
    .data_size = sizeof(lag),
    .data_version = 1,
    .default_experiment = {0.0, 2.0, 1e-6, 1e-3},
    .validate = validate,
    .initialize = initialize,
    .evaluate = evaluate,
    .event_update = event_update,
    .advance = advance,
    .partials = partials,
};
