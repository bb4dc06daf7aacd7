/* The Hydraulics FMU: the equations of hydraulics.c behind the framework's model interface
 * (fmus/common/fmu_model.h): the variable table, parameter checks, and the implicit integrator
 * (trbdf2.c) with the linear algebra that exploits the Jacobian's structure.
 *
 * Integrator (choice measured by bench/hydraulics.py; numbers in README.md): TR-BDF2, L-stable,
 * with an analytic Jacobian. Its Newton matrix I - d h J is block triangular: the spools are
 * linear and independent of the pressures (a 2x2 block per section, solved in closed form), the
 * energies are quadratures (identity), and the 12 stiff states (port pressures, pump pressure and
 * flow) form one block, factored by LU with partial pivoting that skips the block's zeros. The
 * coupling of the pressures to the spools is left out of the Newton matrix (simplified Newton: it
 * only costs an iteration, never accuracy), and one factorisation serves up to MAX_MATRIX_AGE
 * steps, across macro steps (kept in the model struct). */
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "fmu_model.h"
#include "hydraulics.h"
#include "machine_defaults.h"
#include "shared_ranges.h"
#include "trbdf2.h"

#define BAR 1e5
#define LITRE_PER_MINUTE (1e-3 / 60.0)
#define TWO_PI (2.0 * 3.14159265358979323846)

/* Short names for machine-file values (their sources: scenarios/machine.toml [hydraulics]). */
#define PORT_RELIEF_BAR EXC_MACHINE_HYDRAULICS_PORT_RELIEF_BAR
#define RELIEF_OVERRIDE_BAR EXC_MACHINE_HYDRAULICS_RELIEF_OVERRIDE_BAR
#define ANTI_CAVITATION_AREA EXC_MACHINE_HYDRAULICS_ANTI_CAVITATION_AREA
#define CYLINDER_LEAKAGE EXC_MACHINE_HYDRAULICS_CYLINDER_LEAKAGE
#define PUMP_LEAKAGE EXC_MACHINE_HYDRAULICS_PUMP_LEAKAGE
#define MOTOR_LEAKAGE EXC_MACHINE_HYDRAULICS_SWING_MOTOR_LEAKAGE

/* Typical magnitudes of the states: the importer's error control (nominal) and the integrator's
 * absolute tolerance (relative tolerance times these). */
#define NOMINAL_PRESSURE 1e6
#define NOMINAL_FLOW 1e-3
#define NOMINAL_SPOOL 1.0
#define NOMINAL_SPOOL_RATE 10.0
#define NOMINAL_ENERGY 1e5

/* Steps one Newton matrix may serve (trbdf2.h). On the dig-cycle replay of bench/hydraulics.py
 * (35 s, 1 ms macro steps) a Newton matrix up to 10 steps old takes as few Newton iterations as a
 * fresh one, and the error against a tight run stays that of a fresh matrix every step at rtol
 * 1e-3, 1e-4 and 1e-5 (4.1e-4, 4.0e-4, 3.0e-4); 20 steps let it grow to 1.1e-3 at rtol 1e-3.
 * Numbers in README.md, "Integrator"; to measure another age, build the C host step_bench.c with
 * -DMAX_MATRIX_AGE=N. */
#ifndef MAX_MATRIX_AGE
#define MAX_MATRIX_AGE 10
#endif

/* The Newton matrix I - gamma_h J of the stiff block, LU-factored, kept with the model so that it
 * can serve several steps (trbdf2.h, max_matrix_age). */
typedef struct {
    double gamma_h;
    double lu[STIFF_STATE_COUNT][STIFF_STATE_COUNT];
    int pivot[STIFF_STATE_COUNT];
    /* Where the factors are not zero: row i of L at columns lower[i][0..lower_count[i]), of U
     * right of the diagonal at upper[i][0..upper_count[i]). */
    unsigned char lower[STIFF_STATE_COUNT][STIFF_STATE_COUNT], upper[STIFF_STATE_COUNT][STIFF_STATE_COUNT];
    int lower_count[STIFF_STATE_COUNT], upper_count[STIFF_STATE_COUNT];
} newton_matrix;

typedef struct {
    hydraulic_parameters parameters;
    /* the load the chamber pressures carry at the start, + pushes out / turns positive (N, N m) */
    double initial_force[CYLINDER_COUNT], initial_torque;
    double chamber_start[CHAMBER_COUNT]; /* the importer's start values of the port pressures */
    int chamber_start_kept;              /* chamber_start holds them */
    hydraulic_inputs inputs;
    double x[STATE_COUNT];    /* states */
    double dxdt[STATE_COUNT]; /* their rates */
    hydraulic_outputs outputs;
    double force_rate[CYLINDER_COUNT], torque_rate; /* their time derivatives (N/s, N m/s) */
    /* Derivatives an importer may give the lengths and the swing angle, accepted so that it can ramp
     * every input it takes from the mechanics alike: the chamber volumes follow the stroke that the
     * velocity input (the length's rate) moves, and the circuit does not depend on the angle. */
    double length_rate[CYLINDER_COUNT], swing_angle_rate;
    trbdf2_work work;
    newton_matrix matrix; /* valid where work.matrix_gamma_h says so */
} hydraulics;

/* ------------------------------------------------------------------------------------------------
 * The integrator's view of the model
 */

typedef struct {
    const hydraulics *model;
    newton_matrix *matrix; /* the model's */
    double t_from;         /* inputs held since */
} integration;

static void rates(void *context, double t, const double *x, double *dxdt)
{
    const integration *in = context;
    hydraulic_rates(&in->model->parameters, &in->model->inputs, t - in->t_from, x, dxdt, NULL, NULL);
}

/* The stiff block is sparse: a chamber's row holds its own pressure, its section's other port
 * (leakage, cross-port relief), the pump pressure and the LS signal's lead chamber (meter-in of the
 * fed port), the pump's rows the pump pressure, flow and the lead. Of the 144 entries of the LU
 * factors 29 are not zero on the dig cycle (bench/hydraulics.py prints the mean), so the elimination
 * and the substitutions skip the zeros: the same operations on the same numbers as a dense LU with
 * partial pivoting (the results agree bit for bit), a fifth of the multiplications and divisions. */
static int factor(void *context, double t, const double *x, double gamma_h, double *dxdt)
{
    integration *in = context;
    newton_matrix *matrix = in->matrix;
    double rates_at_x[STATE_COUNT];
    stiff_jacobian jacobian;
    int i, j, k, n;
    hydraulic_rates(&in->model->parameters, &in->model->inputs, t - in->t_from, x,
                    dxdt != NULL ? dxdt : rates_at_x, NULL, &jacobian);
    matrix->gamma_h = gamma_h;
    {
        int finite = 1;
        for (i = 0; i < STIFF_STATE_COUNT; i++) {
            for (j = 0; j < STIFF_STATE_COUNT; j++) {
                matrix->lu[i][j] = -gamma_h * jacobian[i][j];
                finite &= isfinite(matrix->lu[i][j]) != 0;
            }
            matrix->lu[i][i] += 1.0; /* the same rounding as 1 - gamma_h J_ii */
        }
        if (!finite) {
            return 1; /* a dense LU would spread it as NaN: singular all the same */
        }
    }
    /* Doolittle LU with partial pivoting, in place; a row whose entry in the pivot column is zero
     * is left as it is, and a pivot row updates the others only where it is not zero. */
    for (k = 0; k < STIFF_STATE_COUNT; k++) {
        int best = k;
        double largest = fabs(matrix->lu[k][k]);
        for (i = k + 1; i < STIFF_STATE_COUNT; i++) {
            if (fabs(matrix->lu[i][k]) > largest) {
                best = i;
                largest = fabs(matrix->lu[i][k]);
            }
        }
        matrix->pivot[k] = best;
        if (!(largest > 0.0)) {
            return 1;
        }
        if (best != k) {
            for (j = 0; j < STIFF_STATE_COUNT; j++) {
                const double swap = matrix->lu[k][j];
                matrix->lu[k][j] = matrix->lu[best][j];
                matrix->lu[best][j] = swap;
            }
        }
        n = 0;
        for (j = k + 1; j < STIFF_STATE_COUNT; j++) {
            if (matrix->lu[k][j] != 0.0) {
                matrix->upper[k][n++] = (unsigned char)j;
            }
        }
        matrix->upper_count[k] = n;
        for (i = k + 1; i < STIFF_STATE_COUNT; i++) {
            if (matrix->lu[i][k] != 0.0) {
                const double multiplier = matrix->lu[i][k] /= matrix->lu[k][k];
                for (j = 0; j < n; j++) {
                    matrix->lu[i][matrix->upper[k][j]] -= multiplier * matrix->lu[k][matrix->upper[k][j]];
                }
            }
        }
    }
    for (i = 0; i < STIFF_STATE_COUNT; i++) {
        n = 0;
        for (j = 0; j < i; j++) {
            if (matrix->lu[i][j] != 0.0) {
                matrix->lower[i][n++] = (unsigned char)j;
            }
        }
        matrix->lower_count[i] = n;
    }
    return 0;
}

static void solve(void *context, double *x)
{
    const integration *in = context;
    const newton_matrix *matrix = in->matrix;
    const hydraulic_parameters *p = &in->model->parameters;
    const double omega = p->spool_frequency, gh = matrix->gamma_h;
    int i, j, s;
    /* Stiff block: forward and back substitution over the factors' nonzeros. */
    for (i = 0; i < STIFF_STATE_COUNT; i++) {
        const int row = matrix->pivot[i];
        if (row != i) {
            const double swap = x[i];
            x[i] = x[row];
            x[row] = swap;
        }
    }
    for (i = 1; i < STIFF_STATE_COUNT; i++) {
        for (j = 0; j < matrix->lower_count[i]; j++) {
            x[i] -= matrix->lu[i][matrix->lower[i][j]] * x[matrix->lower[i][j]];
        }
    }
    for (i = STIFF_STATE_COUNT - 1; i >= 0; i--) {
        for (j = 0; j < matrix->upper_count[i]; j++) {
            x[i] -= matrix->lu[i][matrix->upper[i][j]] * x[matrix->upper[i][j]];
        }
        x[i] /= matrix->lu[i][i];
    }
    /* Spools: [1, -gh; gh w^2, 1 + 2 zeta w gh] per section, by Cramer's rule. */
    for (s = 0; s < SECTION_COUNT; s++) {
        const double a = x[X_SPOOL + s], b = x[X_SPOOL_RATE + s];
        const double damped = 1.0 + 2.0 * p->spool_damping * omega * gh;
        const double determinant = damped + gh * gh * omega * omega;
        x[X_SPOOL + s] = (damped * a + gh * b) / determinant;
        x[X_SPOOL_RATE + s] = (b - gh * omega * omega * a) / determinant;
    }
    /* Energies: quadratures, identity. */
}

static const trbdf2_system hydraulic_system = {rates, factor, solve};

/* ------------------------------------------------------------------------------------------------
 * Callbacks
 */

static void evaluate(void *data, double time)
{
    hydraulics *m = data;
    (void)time;
    hydraulic_rates(&m->parameters, &m->inputs, 0.0, m->x, m->dxdt, &m->outputs, NULL);
    hydraulic_output_rates(&m->parameters, m->dxdt, m->force_rate, &m->torque_rate);
}

/* Where each known of hydraulic_partials (hydraulics.h, K_*) lives in the struct. */
static size_t known_offset(int k)
{
    const size_t real = sizeof(double);
    if (k < STATE_COUNT) {
        return offsetof(hydraulics, x) + (size_t)k * real;
    }
    if (k < K_LENGTH) {
        return offsetof(hydraulics, inputs.command) + (size_t)(k - K_COMMAND) * real;
    }
    if (k < K_VELOCITY) {
        return offsetof(hydraulics, inputs.length) + (size_t)(k - K_LENGTH) * real;
    }
    if (k < K_SWING_ANGLE) {
        return offsetof(hydraulics, inputs.velocity) + (size_t)(k - K_VELOCITY) * real;
    }
    return k == K_SWING_ANGLE ? offsetof(hydraulics, inputs.swing_angle) : offsetof(hydraulics, inputs.swing_speed);
}

static void put_row(fmu_jacobian *jacobian, size_t of, const double row[KNOWN_COUNT])
{
    int k;
    for (k = 0; k < KNOWN_COUNT; k++) {
        fmu_set_partial(jacobian, of, known_offset(k), row[k]);
    }
}

/* Every partial derivative, exact (hydraulics.c): the same equations as evaluate(). */
static void partials(const void *data, double time, fmu_jacobian *jacobian)
{
    const hydraulics *m = data;
    hydraulic_partials d;
    double dxdt[STATE_COUNT];
    hydraulic_outputs outputs;
    int i;
    (void)time;
    hydraulic_rates_and_partials(&m->parameters, &m->inputs, 0.0, m->x, dxdt, &outputs, &d);
    for (i = 0; i < STATE_COUNT; i++) {
        put_row(jacobian, offsetof(hydraulics, dxdt) + (size_t)i * sizeof(double), d.rate[i]);
    }
    for (i = 0; i < CYLINDER_COUNT; i++) {
        put_row(jacobian, offsetof(hydraulics, outputs.force) + (size_t)i * sizeof(double), d.force[i]);
    }
    for (i = 0; i < SECTION_COUNT; i++) {
        put_row(jacobian, offsetof(hydraulics, outputs.section_flow) + (size_t)i * sizeof(double), d.section_flow[i]);
    }
    put_row(jacobian, offsetof(hydraulics, outputs.torque), d.torque);
    put_row(jacobian, offsetof(hydraulics, outputs.ls_pressure), d.ls_pressure);
    put_row(jacobian, offsetof(hydraulics, outputs.pump_power), d.pump_power);
    put_row(jacobian, offsetof(hydraulics, outputs.throttling_power), d.throttling_power);
}

/* The port pressures start at their start values, raised on the side that carries the initial
 * load so that the pressure force (hydraulics.c) becomes the start values' own plus that load:
 * F = count ((pA - tank) A_cap - (pB - tank) A_rod) gains F0 with pA += F0 / (count A_cap) for
 * F0 > 0 and pB += -F0 / (count A_rod) for F0 < 0; the motor's T = ratio D (pA - pB) likewise. */
static void start_pressures(hydraulics *m)
{
    const hydraulic_parameters *p = &m->parameters;
    const double displacement = frame_displacement(p);
    double *pressure = m->x + X_CHAMBER;
    int c, i;
    /* initialize() may run more than once, and approx variables are set only before
     * initialization: the first run keeps the importer's start values to raise from. */
    if (!m->chamber_start_kept) {
        for (i = 0; i < CHAMBER_COUNT; i++) {
            m->chamber_start[i] = pressure[i];
        }
        m->chamber_start_kept = 1;
    }
    /* a chamber at rest is at least at tank pressure: its make-up check valve fills it (so the
     * compiled start values of 1 bar also start right when tank.pressure is set higher) */
    for (i = 0; i < CHAMBER_COUNT; i++) {
        pressure[i] = fmax(m->chamber_start[i], p->tank_pressure);
    }
    for (c = 0; c < CYLINDER_COUNT; c++) {
        const cylinder_parameters *cyl = &p->cylinder[c];
        const double n = cyl->count, load = m->initial_force[c];
        double cap_area, rod_side_area;
        cylinder_areas(cyl, &cap_area, &rod_side_area);
        if (load > 0.0) {
            pressure[CHAMBER(CYLINDER_SECTION(c), SIDE_A)] += load / (n * cap_area);
        } else if (load < 0.0) {
            pressure[CHAMBER(CYLINDER_SECTION(c), SIDE_B)] += -load / (n * rod_side_area);
        }
    }
    if (m->initial_torque > 0.0) {
        pressure[CHAMBER(SECTION_SWING, SIDE_A)] += m->initial_torque / displacement;
    } else if (m->initial_torque < 0.0) {
        pressure[CHAMBER(SECTION_SWING, SIDE_B)] += -m->initial_torque / displacement;
    }
}

static double initialize(void *data, double start_time)
{
    hydraulics *m = data;
    start_pressures(m);
    memset(&m->work, 0, sizeof m->work);
    evaluate(m, start_time);
    return FMU_NO_TIME_EVENT;
}

static int advance(void *data, double t_from, double t_to, double tolerance, char *why, size_t why_size)
{
    hydraulics *m = data;
    double absolute[STATE_COUNT];
    integration in;
    trbdf2_settings settings;
    int i;
    for (i = 0; i < STATE_COUNT; i++) {
        absolute[i] = tolerance * (i < X_PUMP_FLOW        ? NOMINAL_PRESSURE
                                   : i == X_PUMP_FLOW     ? NOMINAL_FLOW
                                   : i < X_SPOOL_RATE     ? NOMINAL_SPOOL
                                   : i < X_PUMP_ENERGY    ? NOMINAL_SPOOL_RATE
                                                          : 0.0); /* energies: quadratures */
    }
    in.model = m;
    in.matrix = &m->matrix;
    in.t_from = t_from;
    settings.relative_tolerance = tolerance;
    settings.absolute_tolerance = absolute;
    settings.max_step = INFINITY;
    /* Work bound of one call: 4-10 us per attempted step where the step control crawls
     * (bench/bounded_calls.py: tolerance 1e-15, valves open; up to 40 us on this machine under
     * the load of parallel jobs), so a refusal comes within 0.05-0.2 s;
     * the dig cycle takes 1.01 steps per 1 ms macro step (README), and at rest the steps grow
     * without bound (max_step is infinite): a 1e6 s step with the valves open takes 14 ms. */
    settings.max_steps = 5000;
    settings.max_matrix_age = MAX_MATRIX_AGE;
    return trbdf2_integrate(&hydraulic_system, &in, STATE_COUNT, m->x, t_from, t_to, &settings, &m->work, why,
                            why_size);
}

static int refuse(char *why, size_t why_size, const char *format, ...)
{
    va_list arguments;
    va_start(arguments, format);
    vsnprintf(why, why_size, format, arguments);
    va_end(arguments);
    return 1;
}

static const char *const section_names[SECTION_COUNT] = {"swing", "boom", "arm", "tele", "bucket"};

/* What the variables' ranges cannot say (each variable's own range is checked by the framework). */
static int validate(const void *data, char *why, size_t why_size)
{
    const hydraulics *m = data;
    const hydraulic_parameters *p = &m->parameters;
    int c;
    for (c = 0; c < CYLINDER_COUNT; c++) {
        const cylinder_parameters *cyl = &p->cylinder[c];
        const char *name = section_names[CYLINDER_SECTION(c)];
        if (!(cyl->rod < cyl->bore)) {
            return refuse(why, why_size, "%s.rod = %g m is outside its allowed range [%g, %g) m: it must be smaller "
                          "than %s.bore = %g m", name, cyl->rod, ROD_RANGE->min, cyl->bore, name, cyl->bore);
        }
    }
    if (!(p->relief_pressure > p->tank_pressure + p->ls_margin)) {
        return refuse(why, why_size,
                      "pump.relief_pressure = %g Pa must exceed tank.pressure + pump.ls_margin = %g Pa",
                      p->relief_pressure, p->tank_pressure + p->ls_margin);
    }
    if (!(p->port_relief_pressure > p->tank_pressure)) {
        return refuse(why, why_size, "valves.port_relief_pressure = %g Pa must exceed tank.pressure = %g Pa",
                      p->port_relief_pressure, p->tank_pressure);
    }
    return 0;
}

/* ------------------------------------------------------------------------------------------------
 * Variables. Value reference = position: the circuit-wide variables, then those of each valve
 * section (contract order swing, boom, arm, tele, bucket), then those of each cylinder.
 */
enum {
    VR_TANK_PRESSURE,
    VR_DENSITY,
    VR_BULK_MODULUS,
    VR_PUMP_MAX_FLOW,
    VR_RELIEF_PRESSURE,
    VR_LS_MARGIN,
    VR_PUMP_TIME_CONSTANT,
    VR_PUMP_LINE_VOLUME,
    VR_PUMP_LEAKAGE,
    VR_DISCHARGE_COEFFICIENT,
    VR_LAMINAR_TRANSITION,
    VR_METER_OUT_AREA_RATIO,
    VR_SPOOL_FREQUENCY,
    VR_SPOOL_DAMPING,
    VR_SPOOL_OVERLAP,
    VR_PORT_RELIEF_PRESSURE,
    VR_RELIEF_OVERRIDE,
    VR_ANTI_CAVITATION_AREA,
    VR_MOTOR_DISPLACEMENT,
    VR_GEAR_RATIO,
    VR_CROSS_RELIEF_PRESSURE,
    VR_MOTOR_LINE_VOLUME,
    VR_MOTOR_LEAKAGE,
    VR_SWING_ANGLE,
    VR_SWING_SPEED,
    VR_SWING_TORQUE,
    VR_PUMP_PRESSURE,
    VR_DER_PUMP_PRESSURE,
    VR_PUMP_FLOW,
    VR_DER_PUMP_FLOW,
    VR_PUMP_POWER,
    VR_PUMP_ENERGY,
    VR_DER_PUMP_ENERGY,
    VR_LS_PRESSURE,
    VR_THROTTLING_POWER,
    VR_THROTTLING_ENERGY,
    VR_DER_THROTTLING_ENERGY,
    CIRCUIT_VARIABLE_COUNT
};
enum {
    SECTION_COMMAND,
    SECTION_METERING_AREA,
    SECTION_SPOOL,
    SECTION_DER_SPOOL,
    SECTION_SPOOL_RATE,
    SECTION_DER_SPOOL_RATE,
    SECTION_FLOW,
    SECTION_PA,
    SECTION_DER_PA,
    SECTION_PB,
    SECTION_DER_PB,
    SECTION_VARIABLE_COUNT
};
enum {
    CYLINDER_LENGTH,
    CYLINDER_VELOCITY,
    CYLINDER_COUNT_IN_PARALLEL,
    CYLINDER_BORE,
    CYLINDER_ROD,
    CYLINDER_MIN_LENGTH,
    CYLINDER_STROKE,
    CYLINDER_DEAD_VOLUME,
    CYLINDER_LEAKAGE_COEFFICIENT,
    CYLINDER_FORCE,
    CYLINDER_VARIABLE_COUNT
};
#define VR_SECTION(s, variable) (CIRCUIT_VARIABLE_COUNT + (s)*SECTION_VARIABLE_COUNT + (variable))
#define VR_CYLINDER(c, variable)                                                                    \
    (CIRCUIT_VARIABLE_COUNT + SECTION_COUNT * SECTION_VARIABLE_COUNT + (c)*CYLINDER_VARIABLE_COUNT + (variable))
/* The initial loads come last, so that the others keep their references. */
#define VR_INITIAL_TORQUE VR_CYLINDER(CYLINDER_COUNT, 0)
#define VR_INITIAL_FORCE(c) (VR_INITIAL_TORQUE + 1 + (c))
/* Parameters added later come after them, for the same reason. */
#define VR_AIR_FRACTION VR_INITIAL_FORCE(CYLINDER_COUNT)
#define VARIABLE_COUNT (VR_AIR_FRACTION + 1)

/* The states the outputs are computed from (they depend on no input: no direct feedthrough). */
#define PORT_PRESSURES(s) VR_SECTION(s, SECTION_PA), VR_SECTION(s, SECTION_PB)
#define ALL_PORT_PRESSURES                                                                          \
    PORT_PRESSURES(SECTION_SWING), PORT_PRESSURES(SECTION_BOOM), PORT_PRESSURES(SECTION_ARM),       \
        PORT_PRESSURES(SECTION_TELE), PORT_PRESSURES(SECTION_BUCKET)
#define ALL_SPOOLS                                                                                  \
    VR_SECTION(SECTION_SWING, SECTION_SPOOL), VR_SECTION(SECTION_BOOM, SECTION_SPOOL),             \
        VR_SECTION(SECTION_ARM, SECTION_SPOOL), VR_SECTION(SECTION_TELE, SECTION_SPOOL),           \
        VR_SECTION(SECTION_BUCKET, SECTION_SPOOL)

#define P_OFFSET(member) offsetof(hydraulics, parameters.member)
#define PARAMETER(name_, description_, unit_, start_, range_, member)                              \
    {.name = name_, .description = description_, .unit = unit_, .type = FMU_REAL,                  \
     .causality = FMU_PARAMETER, .variability = FMU_FIXED, .initial = FMU_EXACT, .start = (start_), \
     .range = range_, .offset = P_OFFSET(member)}
#define INPUT(name_, description_, unit_, start_, range_, member)                                  \
    {.name = name_, .description = description_, .unit = unit_, .type = FMU_REAL,                  \
     .causality = FMU_INPUT, .variability = FMU_CONTINUOUS, .start = (start_), .range = range_,    \
     .offset = offsetof(hydraulics, inputs.member)}
/* A state (an output or a local, with its start value) and its derivative right after it.
 * A state output depends on nothing but itself (SELF). */
#define STATE(name_, description_, unit_, causality_, start_, nominal_, index, vr, depends, derivative_unit) \
    STATE_FROM(FMU_EXACT, NULL, name_, description_, unit_, causality_, start_, nominal_, index, vr, depends, \
               derivative_unit)
/* initial_: FMU_APPROX for a state initialization computes from its start value and `initially`. */
#define STATE_FROM(initial_, initially, name_, description_, unit_, causality_, start_, nominal_, index, vr, \
                   depends, derivative_unit)                                                       \
    [vr] = {.name = name_, .description = description_, .unit = unit_, .type = FMU_REAL,           \
            .causality = causality_, .variability = FMU_CONTINUOUS, .initial = initial_,           \
            .start = (start_), .nominal = (nominal_), .offset = offsetof(hydraulics, x[index]),    \
            .depends_on = depends, .initially_depends_on = initially},                             \
    [(vr) + 1] = {.name = "der(" name_ ")", .description = "rate of " name_, .unit = derivative_unit, \
                  .type = FMU_REAL, .causality = FMU_LOCAL, .variability = FMU_CONTINUOUS,         \
                  .initial = FMU_CALCULATED, .offset = offsetof(hydraulics, dxdt[index]),          \
                  .derivative_of = FMU_DERIVATIVE_OF(vr)}
#define SELF(vr) FMU_DEPENDS_ON(vr)
#define OUTPUT(name_, description_, unit_, member, depends)                                        \
    {.name = name_, .description = description_, .unit = unit_, .type = FMU_REAL,                  \
     .causality = FMU_OUTPUT, .variability = FMU_CONTINUOUS, .initial = FMU_CALCULATED,            \
     .offset = offsetof(hydraulics, outputs.member), .depends_on = depends}

#define TANK_PRESSURE (EXC_MACHINE_HYDRAULICS_TANK_PRESSURE_BAR * BAR)

/* Declared ranges: what the circuit of a mini to mid-size excavator (about 1.5 to 40 t; the machine
 * file's is 21 t) can have, with room for studies; the equations hold over all of them
 * (tests/test_parameter_ranges.py). Those of the quantities other FMUs share: shared_ranges.h. */
#define DENSITY_RANGE FMU_BETWEEN(800.0, 1100.0)          /* mineral and ester oils to water glycol */
#define BULK_MODULUS_RANGE FMU_BETWEEN(1e8, 2e9)          /* long soft hoses to rigid pipes (oil alone 1.5-1.8 GPa) */
#define AIR_FRACTION_RANGE FMU_BETWEEN(1e-6, 0.2)         /* well bled to heavily aerated */
#define PUMP_MAX_FLOW_RANGE FMU_BETWEEN(2e-4, 2e-2)       /* 12-1200 L/min: a mini's pump to a 40 t machine's two */
#define CROSS_RELIEF_RANGE FMU_BETWEEN(50.0 * BAR, 400.0 * BAR)     /* a pressure difference */
#define LS_MARGIN_RANGE FMU_BETWEEN(5.0 * BAR, 50.0 * BAR)           /* LS pumps: 14-30 bar */
#define PUMP_TIME_CONSTANT_RANGE FMU_BETWEEN(0.005, 0.5)  /* s */
#define LINE_VOLUME_RANGE FMU_BETWEEN(1e-4, 2e-2)         /* 0.1-20 L of hose and pipe */
#define PUMP_LEAKAGE_RANGE FMU_BETWEEN(0.0, 1e-10)        /* up to 15 % of 1000 L/min at 400 bar */
#define MOTOR_LEAKAGE_RANGE FMU_BETWEEN(0.0, 5e-11)       /* up to 15 % of 400 L/min at 200 bar */
#define CYLINDER_LEAKAGE_RANGE FMU_BETWEEN(0.0, 1e-12)    /* a worn seal: 1.2 L/min at 200 bar */
#define DISCHARGE_COEFFICIENT_RANGE FMU_BETWEEN(0.5, 0.9) /* sharp edges 0.6, spool notches 0.6-0.8 */
/* a regularisation of the orifice law: well below the smallest LS margin, so that a metering edge
 * at the margin passes its rated flow to within 1 % (dp / (dp^2 + dp_t^2)^(1/4) = sqrt(dp) (1 + 0.04)^(-1/4)) */
#define LAMINAR_TRANSITION_RANGE FMU_BETWEEN(0.01 * BAR, 1.0 * BAR)
#define METER_OUT_AREA_RATIO_RANGE FMU_BETWEEN(0.5, 4.0)
#define SPOOL_FREQUENCY_RANGE FMU_BETWEEN(TWO_PI * 2.0, TWO_PI * 100.0) /* 2-100 Hz: pilot-operated to servo */
#define SPOOL_DAMPING_RANGE FMU_BETWEEN(0.2, 2.0)
#define RELIEF_OVERRIDE_RANGE FMU_BETWEEN(1.0 * BAR, 50.0 * BAR) /* pilot-operated to direct-acting */
#define ANTI_CAVITATION_AREA_RANGE FMU_BETWEEN(0.0, 2e-3) /* none fitted to a 50 mm check valve */
#define MOTOR_DISPLACEMENT_RANGE FMU_BETWEEN(1e-6, 5e-5)  /* 6-310 cm3/rev */
#define GEAR_RATIO_RANGE FMU_BETWEEN(10.0, 250.0)
#define METERING_AREA_RANGE FMU_BETWEEN(1e-6, 3e-4)       /* rated 10 L/min at 30 bar to 400 L/min at 10 bar */
#define DEAD_VOLUME_RANGE FMU_BETWEEN(2e-5, 5e-3)         /* m3: 20 cm3 to 5 L of end space and hose */
/* the holding loads a machine of this kind carries, a 40 t machine's boom at full reach included
 * (2 cylinders of 170 mm bore at 350 bar: 1.6 MN; swing: 150 kN m at its cross relief) */
#define HOLDING_FORCE_RANGE FMU_BETWEEN(-3e6, 3e6)
#define HOLDING_TORQUE_RANGE FMU_BETWEEN(-3e5, 3e5)

/* One valve section's entries. NAME: the machine.toml [hydraulics.sections] key in capitals. */
#define SECTION_STATE(s, label, suffix, description, unit, causality, start, nominal, index, variable, \
                      depends, derivative_unit)                                                    \
    STATE(label suffix, description, unit, causality, start, nominal, index, VR_SECTION(s, variable), \
          depends, derivative_unit)
#define PORT_STATE(s, label, suffix, description, index, variable, initially)                      \
    STATE_FROM(FMU_APPROX, initially, label suffix, description, "Pa", FMU_OUTPUT, TANK_PRESSURE,   \
               NOMINAL_PRESSURE, index, VR_SECTION(s, variable), SELF(VR_SECTION(s, variable)), "Pa/s")
/* INITIALLY: what the port pressures start from besides their start values (the initial load). */
#define SECTION_VARIABLES(s, label, NAME, pA_description, pB_description, INITIALLY)               \
    [VR_SECTION(s, SECTION_COMMAND)] =                                                             \
        INPUT(label ".command", "valve command (controller); + opens P->A, B->T", "1", 0.0,       \
              FMU_BETWEEN(-1.0, 1.0), command[s]),                                                 \
    [VR_SECTION(s, SECTION_METERING_AREA)] =                                                       \
        PARAMETER(label ".metering_area",                                                          \
                  "meter-in edge area at full stroke; rated flow = Cd A sqrt(2 ls_margin / rho) "  \
                  "(machine: hydraulics.sections." label ")",                                      \
                  "m2", EXC_MACHINE_HYDRAULICS_SECTIONS_##NAME##_METERING_AREA, METERING_AREA_RANGE, \
                  metering_area[s]),                                                               \
    SECTION_STATE(s, label, ".spool", "spool position, 1 = full stroke towards P->A", "1", FMU_OUTPUT, \
                  0.0, NOMINAL_SPOOL, X_SPOOL + (s), SECTION_SPOOL, SELF(VR_SECTION(s, SECTION_SPOOL)), \
                  "1/s"),                                                                          \
    SECTION_STATE(s, label, ".spool_rate", "spool velocity", "1/s", FMU_LOCAL, 0.0, NOMINAL_SPOOL_RATE, \
                  X_SPOOL_RATE + (s), SECTION_SPOOL_RATE, NULL, "1/s2"),                           \
    [VR_SECTION(s, SECTION_FLOW)] =                                                                \
        OUTPUT(label ".flow", "flow from the pump through the section's meter-in edge", "m3/s",   \
               section_flow[s], FMU_DEPENDS_ON(VR_PUMP_PRESSURE, ALL_PORT_PRESSURES, ALL_SPOOLS)), \
    PORT_STATE(s, label, ".pA", pA_description, X_CHAMBER + CHAMBER(s, SIDE_A), SECTION_PA, INITIALLY), \
    PORT_STATE(s, label, ".pB", pB_description, X_CHAMBER + CHAMBER(s, SIDE_B), SECTION_PB, INITIALLY)

/* One cylinder's entries. NAME: the machine.toml [cylinders] key in capitals. */
#define C_PARAMETER(c, variable, name_, description_, unit_, start_, range_, member)               \
    [VR_CYLINDER(c, variable)] = PARAMETER(name_, description_, unit_, start_, range_, cylinder[c].member)
#define CYLINDER_VARIABLES(c, label, NAME)                                                           \
    [VR_CYLINDER(c, CYLINDER_LENGTH)] =                                                             \
        INPUT(label ".length", "pin-to-pin cylinder length (mechanics)", "m",                       \
              EXC_MACHINE_CYLINDERS_##NAME##_LMIN + 0.5 * EXC_MACHINE_CYLINDERS_##NAME##_STROKE, NULL, \
              length[c]),                                                                           \
    [VR_CYLINDER(c, CYLINDER_VELOCITY)] =                                                           \
        INPUT(label ".velocity", "rate of the cylinder length, + extending (mechanics)", "m/s", 0.0, NULL, \
              velocity[c]),                                                                         \
    [VR_CYLINDER(c, CYLINDER_COUNT_IN_PARALLEL)] =                                                  \
        {.name = label ".count", .description = "cylinders in parallel on the section", .unit = NULL, \
         .type = FMU_INTEGER, .causality = FMU_PARAMETER, .variability = FMU_FIXED,               \
         .initial = FMU_EXACT, .start = EXC_MACHINE_CYLINDERS_##NAME##_COUNT,                       \
         .range = COUNT_RANGE, .offset = P_OFFSET(cylinder[c].count)},                        \
    C_PARAMETER(c, CYLINDER_BORE, label ".bore", "piston diameter", "m",                            \
                EXC_MACHINE_CYLINDERS_##NAME##_BORE, BORE_RANGE, bore),                         \
    C_PARAMETER(c, CYLINDER_ROD, label ".rod", "rod diameter (less than the bore)", "m",            \
                EXC_MACHINE_CYLINDERS_##NAME##_ROD, ROD_RANGE, rod),                        \
    C_PARAMETER(c, CYLINDER_MIN_LENGTH, label ".min_length",                                        \
                "pin-to-pin length fully retracted: stroke position = length - min_length", "m",   \
                EXC_MACHINE_CYLINDERS_##NAME##_LMIN, MIN_LENGTH_RANGE, min_length),                   \
    C_PARAMETER(c, CYLINDER_STROKE, label ".stroke", "stroke", "m", EXC_MACHINE_CYLINDERS_##NAME##_STROKE, \
                STROKE_RANGE, stroke),                                                            \
    C_PARAMETER(c, CYLINDER_DEAD_VOLUME, label ".dead_volume",                                      \
                "oil volume of each chamber at its end of stroke, per cylinder (hoses included)", "m3", \
                EXC_MACHINE_CYLINDERS_##NAME##_DEAD_VOLUME_PER_SIDE, DEAD_VOLUME_RANGE, dead_volume),  \
    C_PARAMETER(c, CYLINDER_LEAKAGE_COEFFICIENT, label ".leakage",                                  \
                "internal leakage across the piston per cylinder, flow per pressure difference",   \
                "m3/(s.Pa)", CYLINDER_LEAKAGE, CYLINDER_LEAKAGE_RANGE, leakage),                         \
    [VR_CYLINDER(c, CYLINDER_FORCE)] = OUTPUT(                                                      \
        label ".force",                                                                              \
        "pressure force of all cylinders of the section, count * ((pA - tank) A_cap - (pB - tank) A_rod), " \
        "+ pushes out",                                                                             \
        "N", force[c], FMU_DEPENDS_ON(VR_SECTION(CYLINDER_SECTION(c), SECTION_PA),                 \
                                      VR_SECTION(CYLINDER_SECTION(c), SECTION_PB)))

#define CAP_SIDE "cap-side pressure (absolute)"
#define CYLINDER_LOAD(c)                                                                            \
    FMU_DEPENDS_ON(VR_CYLINDER(c, CYLINDER_COUNT_IN_PARALLEL), VR_CYLINDER(c, CYLINDER_BORE),                  \
                   VR_CYLINDER(c, CYLINDER_ROD), VR_INITIAL_FORCE(c))
#define INITIAL_LOAD(name_, description_, unit_, range_, member)                                   \
    {.name = name_, .description = description_, .unit = unit_, .type = FMU_REAL,                  \
     .causality = FMU_PARAMETER, .variability = FMU_FIXED, .initial = FMU_EXACT, .start = 0.0,     \
     .range = range_, .offset = offsetof(hydraulics, member)}
#define INITIAL_FORCE_DESCRIPTION                                                                   \
    "force the cylinders carry at the start, + pushes out: raises pA (> 0) by F / (count A_cap) or pB (< 0) " \
    "by -F / (count A_rod) above its start value"
#define ROD_SIDE "rod-side pressure (absolute)"

static const fmu_variable variables[VARIABLE_COUNT] = {
    [VR_TANK_PRESSURE] = PARAMETER("tank.pressure", "tank pressure, absolute (vented tank: also the ambient)",
                                   "Pa", TANK_PRESSURE, TANK_PRESSURE_RANGE, tank_pressure),
    [VR_DENSITY] = PARAMETER("oil.density", "oil density", "kg/m3", EXC_MACHINE_HYDRAULICS_OIL_DENSITY,
                             DENSITY_RANGE, density),
    [VR_BULK_MODULUS] = PARAMETER("oil.bulk_modulus", "effective bulk modulus, hoses included", "Pa",
                                  EXC_MACHINE_HYDRAULICS_BULK_MODULUS, BULK_MODULUS_RANGE, bulk_modulus),
    [VR_PUMP_MAX_FLOW] = PARAMETER("pump.max_flow", "maximum pump flow", "m3/s",
                                   EXC_MACHINE_HYDRAULICS_PUMP_MAX_FLOW_LMIN * LITRE_PER_MINUTE, PUMP_MAX_FLOW_RANGE,
                                   pump_max_flow),
    [VR_RELIEF_PRESSURE] = PARAMETER("pump.relief_pressure",
                                     "main relief setting, absolute; the pump regulator's pressure cut-off",
                                     "Pa", EXC_MACHINE_HYDRAULICS_RELIEF_PRESSURE_BAR * BAR, RELIEF_PRESSURE_RANGE,
                                     relief_pressure),
    [VR_LS_MARGIN] = PARAMETER("pump.ls_margin", "pump pressure above the highest load pressure (LS margin)",
                               "Pa", EXC_MACHINE_HYDRAULICS_LS_MARGIN_BAR * BAR, LS_MARGIN_RANGE, ls_margin),
    [VR_PUMP_TIME_CONSTANT] = PARAMETER("pump.displacement_time_constant",
                                        "time constant of the displacement controller (swashplate)", "s",
                                        EXC_MACHINE_HYDRAULICS_PUMP_DISPLACEMENT_TIME_CONSTANT, PUMP_TIME_CONSTANT_RANGE,
                                        pump_time_constant),
    [VR_PUMP_LINE_VOLUME] = PARAMETER("pump.line_volume", "oil volume between pump and valve sections", "m3",
                                      EXC_MACHINE_HYDRAULICS_PUMP_LINE_VOLUME, LINE_VOLUME_RANGE, pump_line_volume),
    [VR_PUMP_LEAKAGE] = PARAMETER("pump.leakage", "pump's internal leakage to its case per pump pressure above tank",
                                  "m3/(s.Pa)", PUMP_LEAKAGE, PUMP_LEAKAGE_RANGE, pump_leakage),
    [VR_DISCHARGE_COEFFICIENT] = PARAMETER("valves.discharge_coefficient", "discharge coefficient of every orifice",
                                           "1", EXC_MACHINE_HYDRAULICS_DISCHARGE_COEFFICIENT, DISCHARGE_COEFFICIENT_RANGE,
                                           discharge_coefficient),
    [VR_LAMINAR_TRANSITION] = PARAMETER("valves.laminar_transition",
                                        "pressure drop below which the orifice law turns laminar (linear); "
                                        "also the rounding of the relief valves' opening",
                                        "Pa", EXC_MACHINE_HYDRAULICS_LAMINAR_TRANSITION_BAR * BAR, LAMINAR_TRANSITION_RANGE,
                                        laminar_transition),
    [VR_METER_OUT_AREA_RATIO] = PARAMETER("valves.meter_out_area_ratio", "meter-out edge area / meter-in edge area",
                                          "1", EXC_MACHINE_HYDRAULICS_METER_OUT_AREA_RATIO, METER_OUT_AREA_RATIO_RANGE,
                                          meter_out_area_ratio),
    [VR_SPOOL_FREQUENCY] = PARAMETER("valves.spool_natural_frequency",
                                     "natural (angular) frequency of the spool's second-order response", "rad/s",
                                     TWO_PI * EXC_MACHINE_HYDRAULICS_SPOOL_NATURAL_FREQUENCY_HZ, SPOOL_FREQUENCY_RANGE,
                                     spool_frequency),
    [VR_SPOOL_DAMPING] = PARAMETER("valves.spool_damping", "damping ratio of the spool's second-order response",
                                   "1", EXC_MACHINE_HYDRAULICS_SPOOL_DAMPING, SPOOL_DAMPING_RANGE, spool_damping),
    [VR_SPOOL_OVERLAP] = PARAMETER("valves.spool_overlap",
                                   "fraction of the spool stroke that opens no metering edge (dead band)", "1",
                                   EXC_MACHINE_HYDRAULICS_SPOOL_OVERLAP, SPOOL_OVERLAP_RANGE,
                                   spool_overlap),
    [VR_PORT_RELIEF_PRESSURE] = PARAMETER("valves.port_relief_pressure",
                                          "setting of each cylinder port's relief to tank, absolute", "Pa",
                                          PORT_RELIEF_BAR * BAR, RELIEF_PRESSURE_RANGE, port_relief_pressure),
    [VR_RELIEF_OVERRIDE] = PARAMETER("valves.relief_override",
                                     "a relief valve passes the maximum pump flow this far above its setting",
                                     "Pa", RELIEF_OVERRIDE_BAR * BAR, RELIEF_OVERRIDE_RANGE, relief_override),
    [VR_ANTI_CAVITATION_AREA] = PARAMETER("valves.anti_cavitation_area",
                                          "flow area of each port's make-up check valve from the tank", "m2",
                                          ANTI_CAVITATION_AREA, ANTI_CAVITATION_AREA_RANGE, anti_cavitation_area),
    [VR_MOTOR_DISPLACEMENT] = PARAMETER("swing.motor_displacement",
                                        "swing motor displacement per radian of its shaft (machine: per revolution)",
                                        "m3/rad", EXC_MACHINE_HYDRAULICS_SWING_MOTOR_DISPLACEMENT / TWO_PI,
                                        MOTOR_DISPLACEMENT_RANGE, motor_displacement),
    [VR_GEAR_RATIO] = PARAMETER("swing.gear_ratio", "motor turns per turn of the upper frame", "1",
                                EXC_MACHINE_HYDRAULICS_SWING_MOTOR_GEAR_RATIO, GEAR_RATIO_RANGE, gear_ratio),
    [VR_CROSS_RELIEF_PRESSURE] = PARAMETER("swing.cross_relief_pressure",
                                           "setting of the motor's cross-port reliefs (pressure difference)", "Pa",
                                           EXC_MACHINE_HYDRAULICS_SWING_MOTOR_CROSS_RELIEF_BAR * BAR, CROSS_RELIEF_RANGE,
                                           cross_relief_pressure),
    [VR_MOTOR_LINE_VOLUME] = PARAMETER("swing.line_volume", "oil volume of each motor line", "m3",
                                       EXC_MACHINE_HYDRAULICS_SWING_MOTOR_LINE_VOLUME, LINE_VOLUME_RANGE,
                                       motor_line_volume),
    [VR_MOTOR_LEAKAGE] = PARAMETER("swing.motor_leakage", "motor leakage A <-> B per pressure difference",
                                   "m3/(s.Pa)", MOTOR_LEAKAGE, MOTOR_LEAKAGE_RANGE, motor_leakage),
    [VR_SWING_ANGLE] = INPUT("swing.angle", "upper-frame angle (mechanics); the circuit does not depend on it",
                             "rad", 0.0, NULL, swing_angle),
    [VR_SWING_SPEED] = INPUT("swing.speed", "upper-frame angular speed (mechanics); the motor turns gear_ratio "
                             "times faster",
                             "rad/s", 0.0, NULL, swing_speed),
    [VR_SWING_TORQUE] = OUTPUT("swing.torque", "torque of the swing motor on the upper frame, "
                               "gear_ratio * motor_displacement * (pA - pB)",
                               "N.m", torque, FMU_DEPENDS_ON(PORT_PRESSURES(SECTION_SWING))),
    STATE("pump.pressure", "pump pressure, absolute", "Pa", FMU_OUTPUT,
          TANK_PRESSURE + EXC_MACHINE_HYDRAULICS_LS_MARGIN_BAR * BAR, NOMINAL_PRESSURE, X_PUMP_PRESSURE,
          VR_PUMP_PRESSURE, SELF(VR_PUMP_PRESSURE), "Pa/s"),
    STATE("pump.flow", "pump flow (swashplate)", "m3/s", FMU_OUTPUT, 0.0, NOMINAL_FLOW, X_PUMP_FLOW, VR_PUMP_FLOW,
          SELF(VR_PUMP_FLOW), "m3/s2"),
    [VR_PUMP_POWER] = OUTPUT("pump.power", "hydraulic power drawn from the pump, (pump - tank pressure) * flow",
                             "W", pump_power, FMU_DEPENDS_ON(VR_PUMP_PRESSURE, VR_PUMP_FLOW)),
    STATE("pump.energy", "energy drawn from the pump since the start (integral of pump.power)", "J", FMU_OUTPUT,
          0.0, NOMINAL_ENERGY, X_PUMP_ENERGY, VR_PUMP_ENERGY, SELF(VR_PUMP_ENERGY), "W"),
    [VR_LS_PRESSURE] = OUTPUT("pump.ls_pressure", "load-sensing signal: the highest load pressure, absolute", "Pa",
                              ls_pressure, FMU_DEPENDS_ON(ALL_PORT_PRESSURES, ALL_SPOOLS)),
    [VR_THROTTLING_POWER] = OUTPUT("throttling.power",
                                   "heat of every restriction: metering edges and compensators, meter-out "
                                   "edges, relief, make-up and leakage flows (pressure drop * flow)",
                                   "W", throttling_power,
                                   FMU_DEPENDS_ON(VR_PUMP_PRESSURE, ALL_PORT_PRESSURES, ALL_SPOOLS)),
    STATE("throttling.energy", "energy lost in throttling since the start (integral of throttling.power)", "J",
          FMU_OUTPUT, 0.0, NOMINAL_ENERGY, X_THROTTLING_ENERGY, VR_THROTTLING_ENERGY, SELF(VR_THROTTLING_ENERGY),
          "W"),
    SECTION_VARIABLES(SECTION_SWING, "swing", SWING, "motor port A pressure (turns the frame positive), absolute",
                      "motor port B pressure, absolute",
                      FMU_DEPENDS_ON(VR_MOTOR_DISPLACEMENT, VR_GEAR_RATIO, VR_INITIAL_TORQUE)),
    SECTION_VARIABLES(SECTION_BOOM, "boom", BOOM, CAP_SIDE, ROD_SIDE, CYLINDER_LOAD(0)),
    SECTION_VARIABLES(SECTION_ARM, "arm", ARM, CAP_SIDE, ROD_SIDE, CYLINDER_LOAD(1)),
    SECTION_VARIABLES(SECTION_TELE, "tele", TELE, CAP_SIDE, ROD_SIDE, CYLINDER_LOAD(2)),
    SECTION_VARIABLES(SECTION_BUCKET, "bucket", BUCKET, CAP_SIDE, ROD_SIDE, CYLINDER_LOAD(3)),
    CYLINDER_VARIABLES(0, "boom", BOOM),
    CYLINDER_VARIABLES(1, "arm", ARM),
    CYLINDER_VARIABLES(2, "tele", TELE),
    CYLINDER_VARIABLES(3, "bucket", BUCKET),
    [VR_INITIAL_TORQUE] = INITIAL_LOAD("initial.swing.torque",
                                       "torque the motor ports carry at the start: raises pA (> 0) or pB (< 0) "
                                       "above its start value by |torque| / (gear_ratio * motor_displacement)",
                                       "N.m", HOLDING_TORQUE_RANGE, initial_torque),
    [VR_INITIAL_FORCE(0)] = INITIAL_LOAD("initial.boom.force", INITIAL_FORCE_DESCRIPTION, "N", HOLDING_FORCE_RANGE,
                                        initial_force[0]),
    [VR_INITIAL_FORCE(1)] = INITIAL_LOAD("initial.arm.force", INITIAL_FORCE_DESCRIPTION, "N", HOLDING_FORCE_RANGE,
                                        initial_force[1]),
    [VR_INITIAL_FORCE(2)] = INITIAL_LOAD("initial.tele.force", INITIAL_FORCE_DESCRIPTION, "N", HOLDING_FORCE_RANGE,
                                        initial_force[2]),
    [VR_INITIAL_FORCE(3)] = INITIAL_LOAD("initial.bucket.force", INITIAL_FORCE_DESCRIPTION, "N", HOLDING_FORCE_RANGE,
                                        initial_force[3]),
    [VR_AIR_FRACTION] = PARAMETER("oil.air_fraction",
                                  "free (entrained) air per volume of oil at tank pressure: the effective bulk "
                                  "modulus (1 + a/p) / (1/beta + a/p^2), a = air_fraction * tank.pressure",
                                  "1", EXC_MACHINE_HYDRAULICS_AIR_FRACTION, AIR_FRACTION_RANGE, air_fraction),
};

/* Higher-order coupling (fmu_model.h, fmu_time_derivative): the inputs from the mechanics ramp
 * (hydraulic_rates: the velocities move on with their rates, the lengths with the velocities), and
 * the outputs to the mechanics and the controller give their rates: the port pressures' are their
 * der(), the forces' and the torque's follow from them (hydraulic_output_rates). */
#define CYLINDER_INPUT_RATES(c)                                                                     \
    {VR_CYLINDER(c, CYLINDER_LENGTH), offsetof(hydraulics, length_rate[c])},                       \
        {VR_CYLINDER(c, CYLINDER_VELOCITY), offsetof(hydraulics, inputs.acceleration[c])}
static const fmu_time_derivative input_derivatives[] = {
    CYLINDER_INPUT_RATES(0), CYLINDER_INPUT_RATES(1), CYLINDER_INPUT_RATES(2), CYLINDER_INPUT_RATES(3),
    {VR_SWING_ANGLE, offsetof(hydraulics, swing_angle_rate)},
    {VR_SWING_SPEED, offsetof(hydraulics, inputs.swing_acceleration)},
};
#define PORT_RATES(s)                                                                               \
    {VR_SECTION(s, SECTION_PA), offsetof(hydraulics, dxdt[X_CHAMBER + CHAMBER(s, SIDE_A)])},       \
        {VR_SECTION(s, SECTION_PB), offsetof(hydraulics, dxdt[X_CHAMBER + CHAMBER(s, SIDE_B)])}
static const fmu_time_derivative output_derivatives[] = {
    PORT_RATES(SECTION_SWING), PORT_RATES(SECTION_BOOM), PORT_RATES(SECTION_ARM), PORT_RATES(SECTION_TELE),
    PORT_RATES(SECTION_BUCKET),
    {VR_CYLINDER(0, CYLINDER_FORCE), offsetof(hydraulics, force_rate[0])},
    {VR_CYLINDER(1, CYLINDER_FORCE), offsetof(hydraulics, force_rate[1])},
    {VR_CYLINDER(2, CYLINDER_FORCE), offsetof(hydraulics, force_rate[2])},
    {VR_CYLINDER(3, CYLINDER_FORCE), offsetof(hydraulics, force_rate[3])},
    {VR_SWING_TORQUE, offsetof(hydraulics, torque_rate)},
};

const fmu_model fmu_model_definition = {
    .identifier = "Hydraulics",
    .description = "Excavator hydraulics: LUDV valve sections, load-sensing pump, cylinders and swing motor",
    .version = "1.0",
    .variables = variables,
    .variable_count = VARIABLE_COUNT,
    .data_size = sizeof(hydraulics),
    .data_version = 4,
    .default_experiment = {.start_time = 0.0, .stop_time = 35.0, .tolerance = 1e-4,
                           .step_size = EXC_MACHINE_COSIM_MACRO_STEP},
    .validate = validate,
    .initialize = initialize,
    .evaluate = evaluate,
    .advance = advance,
    .partials = partials,
    .input_derivatives = input_derivatives,
    .input_derivative_count = sizeof input_derivatives / sizeof input_derivatives[0],
    .output_derivatives = output_derivatives,
    .output_derivative_count = sizeof output_derivatives / sizeof output_derivatives[0],
};
