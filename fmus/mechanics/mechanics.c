/* Mechanics FMU: the excavator's attachment as a multibody system in the paper's joint coordinates,
 * driven by the cylinder forces and the swing torque, with seal friction, end stops and the soil.
 *
 * States: q (theta1, theta2, theta3, a3, theta4), qd, the payload's mass, and four energy
 * accounts (work of the hydraulic forces, friction loss, soil loss, work of the end stops), so
 * that every run carries its own energy balance. Equations of motion: attachment.c (model:
 * README.md); friction, end stops and soil: contact.c. Integration: an explicit embedded
 * Runge-Kutta pair with step control, Bogacki-Shampine 3(2) by default (solver.method = 1:
 * Dormand-Prince 5(4)); why, with the measurements: README.md, "Integrator".
 */
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "attachment.h"
#include "contact.h"
#include "fmu_model.h"
#include "machine_defaults.h"
#include "ode_erk.h"
#include "shared_ranges.h"

#define PI 3.14159265358979323846
#define BAR 1e5
#define DEG (PI / 180.0)

enum {
    X_Q = 0,       /* 5 joint coordinates */
    X_QD = 5,      /* 5 joint rates */
    X_PAYLOAD = 10,
    X_INPUT_WORK,  /* J: work of the hydraulic cylinder forces and the swing torque */
    X_FRICTION,    /* J: lost in the cylinders' seals */
    X_SOIL,        /* J: lost in cutting the soil */
    X_STOPS,       /* J: work of the end stops on the machine (never positive over an impact) */
    N_STATES
};

/* What the equations hold at one state whatever the inputs: the attachment's terms and the mass
 * matrix's factor, the cylinders' motion and end stops, the soil at the tip, the payload's rate.
 * The inputs (hydraulic forces, swing torque, chamber pressures) act through the seal friction
 * and the generalised forces alone (equations()), so one configuration serves every input. */
typedef struct {
    mech_terms terms;
    double factor[EXC_NQ][EXC_NQ];           /* Cholesky factor of terms.mass_matrix */
    double cylinder_velocity[EXC_NACT];      /* [EXC_SWING] unused */
    double stribeck[EXC_NACT];               /* the seal friction's factor at that velocity */
    double stop[EXC_NACT], stop_power;       /* end stop forces; [EXC_SWING] unused */
    double tip[4];
    soil_cut soil;
    double soil_power;
    double soil_swing_torque;                /* the soil force's part across the plane, about the swing axis */
    double soil_generalised[EXC_NQ];         /* its radial and vertical parts through the tip Jacobian */
    double payload_rate;
} configuration;

/* The last configuration and the state it holds for (q, qd, payload), so that the evaluations at
 * one state with new inputs (a step's start after the last step's end) and the outputs after a
 * step (at its last stage's state) reuse it. Part of the FMU state: plain data. */
typedef struct {
    int valid;
    double state[X_PAYLOAD + 1];
    configuration at;
} configuration_cache;

typedef struct {
    /* parameters */
    mech_params body;
    friction_params friction;
    end_stop_params stop[EXC_NACT]; /* stiffness: calculated at initialization */
    int count[EXC_NACT];            /* cylinders in parallel ([EXC_SWING] unused) */
    double cylinder_mass[EXC_NACT]; /* kg, of one cylinder: body.cylinder_mass holds count times it */
    double bore[EXC_NACT];          /* m: piston diameters ([EXC_SWING] unused) */
    double relief_pressure;         /* Pa: the main relief, absolute */
    double end_stop_penetration;    /* m: how far an end stop yields to the largest force */
    soil_params soil;
    double payload_capacity, dump_angle, dump_time;
    double initial[EXC_NACT]; /* swing angle, cylinder lengths */
    double initial_payload;
    double tank_pressure;
    double tolerance, max_step;
    int method;              /* erk_method */
    /* calculated parameters: swing torque ([EXC_SWING]) and cylinder forces that hold the initial pose */
    double holding[EXC_NACT];
    /* inputs */
    double force[EXC_NACT]; /* hydraulic force of each cylinder function ([EXC_SWING] unused) */
    double swing_torque;
    double pressure_cap[EXC_NACT], pressure_rod[EXC_NACT];
    /* the inputs' rates over a step (higher-order coupling; 0: held): they ramp from the step's start */
    double force_rate[EXC_NACT], swing_torque_rate, pressure_cap_rate[EXC_NACT], pressure_rod_rate[EXC_NACT];
    /* states and their derivatives */
    double x[N_STATES], dx[N_STATES];
    /* outputs */
    double actuator[EXC_NACT], actuator_rate[EXC_NACT];
    double actuator_acceleration[EXC_NACT]; /* the rates' time derivatives */
    double tip[4];
    double soil_force[3], soil_depth;
    double kinetic, potential;
    double accepted_steps, rejected_steps, evaluations; /* the integrator's, since initialization */
    erk_work work;
    configuration_cache cache;
} mechanics;

/* ---- the equations ----------------------------------------------------------------------------- */

/* The Cholesky factor l of the symmetric positive definite 5 x 5 mass matrix, M = l l^T. */
static int factor_spd(double m[EXC_NQ][EXC_NQ], double l[EXC_NQ][EXC_NQ])
{
    int i, j, k;
    memset(l, 0, sizeof(double[EXC_NQ][EXC_NQ]));
    for (j = 0; j < EXC_NQ; j++) {
        double d = m[j][j];
        for (k = 0; k < j; k++) {
            d -= l[j][k] * l[j][k];
        }
        if (!(d > 0.0)) {
            return 1;
        }
        l[j][j] = sqrt(d);
        for (i = j + 1; i < EXC_NQ; i++) {
            double s = m[i][j];
            for (k = 0; k < j; k++) {
                s -= l[i][k] * l[j][k];
            }
            l[i][j] = s / l[j][j];
        }
    }
    return 0;
}

/* Solve l l^T a = b by forward and back substitution. */
static void solve_factored(double l[EXC_NQ][EXC_NQ], const double b[EXC_NQ], double out[EXC_NQ])
{
    double y[EXC_NQ];
    int i, k;
    for (i = 0; i < EXC_NQ; i++) {
        double s = b[i];
        for (k = 0; k < i; k++) {
            s -= l[i][k] * y[k];
        }
        y[i] = s / l[i][i];
    }
    for (i = EXC_NQ - 1; i >= 0; i--) {
        double s = y[i];
        for (k = i + 1; k < EXC_NQ; k++) {
            s -= l[k][i] * out[k];
        }
        out[i] = s / l[i][i];
    }
}

/* Solve M a = b for the symmetric positive definite 5 x 5 mass matrix (Cholesky). */
static int solve_spd(double m[EXC_NQ][EXC_NQ], const double b[EXC_NQ], double out[EXC_NQ])
{
    double l[EXC_NQ][EXC_NQ];
    if (factor_spd(m, l)) {
        return 1;
    }
    solve_factored(l, b, out);
    return 0;
}

static const int cylinder_joint[EXC_NACT] = {EXC_Q_THETA1, EXC_Q_THETA2, EXC_Q_THETA3, EXC_Q_A3, EXC_Q_THETA4};

static int configure(const mechanics *m, const double *x, configuration *out)
{
    const exc_geometry *g = &m->body.geometry;
    const double *q = x + X_Q, *qd = x + X_QD;
    double lo[EXC_NACT], hi[EXC_NACT], tip_velocity[3], blade_up[3], force_rz[2];
    double payload = fmax(x[X_PAYLOAD], 0.0), c1 = cos(q[EXC_Q_THETA1]), s1 = sin(q[EXC_Q_THETA1]);
    double fill, radial_rate = 0.0, height_rate = 0.0;
    mech_terms *terms = &out->terms;
    int c, j;

    if (mech_equations(&m->body, payload, q, qd, terms) != EXC_OK) {
        return 1; /* the bucket linkage cannot be assembled at this theta4 */
    }
    if (factor_spd(terms->mass_matrix, out->factor)) {
        return 1;
    }
    exc_actuator_limits(g, lo, hi);
    out->stop_power = 0.0;
    for (c = EXC_BOOM; c < EXC_NACT; c++) {
        double dlength = terms->actuator_derivative[c];
        double v = dlength * qd[cylinder_joint[c]];
        double driven_mass;
        j = cylinder_joint[c];
        driven_mass = terms->mass_matrix[j][j] / (dlength * dlength);
        out->stop[c] = end_stop_force(&m->stop[c], terms->actuator[c], v, lo[c], hi[c], driven_mass);
        out->cylinder_velocity[c] = v;
        out->stribeck[c] = seal_stribeck(&m->friction, v);
        out->stop_power += out->stop[c] * v;
    }

    /* the soil acts on the tooth tip; the blade runs from the tip up to the bucket pin G. The tip
     * moves in the plane with (dr, dz) = J qd and, with the swing, at r theta1_dot across it. */
    for (j = EXC_Q_THETA2; j < EXC_NQ; j++) {
        radial_rate += terms->tip_jacobian[0][j] * qd[j];
        height_rate += terms->tip_jacobian[1][j] * qd[j];
    }
    out->tip[0] = c1 * terms->tip[0];
    out->tip[1] = s1 * terms->tip[0];
    out->tip[2] = terms->tip[1];
    out->tip[3] = terms->tip_pitch;
    tip_velocity[0] = c1 * radial_rate - s1 * terms->tip[0] * qd[EXC_Q_THETA1];
    tip_velocity[1] = s1 * radial_rate + c1 * terms->tip[0] * qd[EXC_Q_THETA1];
    tip_velocity[2] = height_rate;
    blade_up[0] = -terms->tip_pitch_cos * c1;
    blade_up[1] = -terms->tip_pitch_cos * s1;
    blade_up[2] = -terms->tip_pitch_sin;
    soil_cutting(&m->soil, out->tip, tip_velocity, blade_up, &out->soil);
    out->soil_power = out->soil.force[0] * tip_velocity[0] + out->soil.force[1] * tip_velocity[1]
                      + out->soil.force[2] * tip_velocity[2];
    /* generalised soil forces: the radial and vertical parts through the planar Jacobian, the part
     * across the plane as a torque about the swing axis */
    force_rz[0] = c1 * out->soil.force[0] + s1 * out->soil.force[1];
    force_rz[1] = out->soil.force[2];
    out->soil_swing_torque = terms->tip[0] * (c1 * out->soil.force[1] - s1 * out->soil.force[0]);
    for (j = 0; j < EXC_NQ; j++) {
        out->soil_generalised[j] = j == EXC_Q_THETA1 ? 0.0
                                   : terms->tip_jacobian[0][j] * force_rz[0] + terms->tip_jacobian[1][j] * force_rz[1];
    }
    /* payload: the swept soil volume fills the bucket up to its capacity; opened past the dump
     * angle, the bucket empties with a time constant */
    fill = fmin(fmax((m->payload_capacity - payload) / (0.01 * m->payload_capacity), 0.0), 1.0);
    out->payload_rate = m->soil.density * m->soil.width * out->soil.depth
                        * sqrt(tip_velocity[0] * tip_velocity[0] + tip_velocity[1] * tip_velocity[1]
                               + tip_velocity[2] * tip_velocity[2]) * fill;
    /* the bucket empties fully from 2 deg past the dump angle on, a continuous onset */
    out->payload_rate -= payload / m->dump_time * fmin(fmax((q[EXC_Q_THETA4] - m->dump_angle) / (2.0 * DEG), 0.0), 1.0);
    return 0;
}

/* The configuration at x: the cache's when it holds for x, else computed into the cache. NULL
 * where the equations do not hold at x (the cache is then empty). */
static const configuration *configured(const mechanics *m, configuration_cache *cache, const double *x)
{
    if (cache->valid && memcmp(cache->state, x, sizeof cache->state) == 0) {
        return &cache->at;
    }
    cache->valid = configure(m, x, &cache->at) == 0;
    memcpy(cache->state, x, sizeof cache->state);
    return cache->valid ? &cache->at : NULL;
}

/* Everything at one instant: the state rates, and (when m is the model itself) its outputs. */
typedef struct {
    double rate[N_STATES];
    double actuator[EXC_NACT], actuator_rate[EXC_NACT];
    double tip[4];
    soil_cut soil;
    double kinetic, potential;
} instant;

/* The state rates and outputs at the configuration of state x under the inputs; elapsed: the time
 * since the inputs were set, along which they ramp with their rates. */
static void respond(const mechanics *m, const configuration *at, const double *x, double elapsed, instant *out)
{
    const mech_terms *terms = &at->terms;
    const double *qd = x + X_QD;
    double tau[EXC_NQ];
    const double swing_torque = m->swing_torque + m->swing_torque_rate * elapsed;
    double input_power, friction_power = 0.0;
    int c, j;

    tau[EXC_Q_THETA1] = swing_torque;
    out->actuator[EXC_SWING] = x[X_Q + EXC_Q_THETA1];
    out->actuator_rate[EXC_SWING] = qd[EXC_Q_THETA1];
    input_power = swing_torque * qd[EXC_Q_THETA1];
    /* cylinder forces do virtual work on their joint: tau_j = (d length / d q_j) F */
    for (c = EXC_BOOM; c < EXC_NACT; c++) {
        double v = at->cylinder_velocity[c];
        double force = m->force[c] + m->force_rate[c] * elapsed;
        double pressures = m->pressure_cap[c] + m->pressure_rod[c] - 2.0 * m->tank_pressure
                           + (m->pressure_cap_rate[c] + m->pressure_rod_rate[c]) * elapsed;
        double friction = seal_friction(&m->friction, v, at->stribeck[c], pressures, (double)m->count[c]);
        j = cylinder_joint[c];
        out->actuator[c] = terms->actuator[c];
        out->actuator_rate[c] = v;
        tau[j] = terms->actuator_derivative[c] * (force + friction + at->stop[c]);
        input_power += force * v;
        friction_power += friction * v;
    }
    for (j = 0; j < 4; j++) {
        out->tip[j] = at->tip[j];
    }
    out->soil = at->soil;
    tau[EXC_Q_THETA1] += at->soil_swing_torque;
    for (j = 0; j < EXC_NQ; j++) {
        if (j != EXC_Q_THETA1) {
            tau[j] += at->soil_generalised[j];
        }
        tau[j] -= terms->coriolis[j] + terms->gravity[j];
        out->rate[X_Q + j] = qd[j];
    }
    solve_factored((double (*)[EXC_NQ])at->factor, tau, out->rate + X_QD);
    out->rate[X_PAYLOAD] = at->payload_rate;
    out->rate[X_INPUT_WORK] = input_power;
    out->rate[X_FRICTION] = -friction_power;
    out->rate[X_SOIL] = -at->soil_power;
    out->rate[X_STOPS] = at->stop_power;
    out->kinetic = terms->kinetic;
    out->potential = terms->potential;
}

/* The equations at state x, from scratch (for the difference quotients of partials()). */
static int equations(const mechanics *m, const double *x, double elapsed, instant *out)
{
    configuration at;
    if (configure(m, x, &at)) {
        return 1;
    }
    respond(m, &at, x, elapsed, out);
    return 0;
}

/* The integrator's view: the model, its configuration cache and the start of the interval its
 * inputs ramp from. */
typedef struct {
    const mechanics *model;
    configuration_cache *cache;
    double t_from;
} integration;

static int rates(void *context, double t, const double *x, double *dxdt)
{
    const integration *in = context;
    const configuration *at = configured(in->model, in->cache, x);
    instant now;
    int i;
    if (at == NULL) {
        return 1;
    }
    respond(in->model, at, x, t - in->t_from, &now);
    for (i = 0; i < N_STATES; i++) {
        dxdt[i] = now.rate[i];
    }
    return 0;
}

/* The actuators' accelerations, for the derivatives of the velocity outputs: with each cylinder on
 * one joint, v = l'(q) qd, so dv/dt = l'(q) qdd + l''(q) qd^2, both slopes in closed form
 * (mech_terms; l'' within 6e-11 of a fourth-order difference quotient of l', 3000 poses). */
static void actuator_accelerations(const mech_terms *terms, const double *qd, const double *qdd,
                                   double acceleration[EXC_NACT])
{
    int c;
    for (c = 0; c < EXC_NACT; c++) {
        const int j = cylinder_joint[c];
        acceleration[c] = terms->actuator_derivative[c] * qdd[j] + terms->actuator_curvature[c] * qd[j] * qd[j];
    }
}

/* ---- the FMU callbacks ------------------------------------------------------------------------- */

static void evaluate(void *data, double time)
{
    mechanics *m = data;
    instant now;
    int i;
    const configuration *at = configured(m, &m->cache, m->x);
    (void)time;
    if (at == NULL) {
        for (i = 0; i < N_STATES; i++) {
            m->dx[i] = NAN; /* an importer's solver must step back */
        }
        for (i = 0; i < EXC_NACT; i++) {
            m->actuator_acceleration[i] = NAN;
        }
        return;
    }
    respond(m, at, m->x, 0.0, &now);
    for (i = 0; i < N_STATES; i++) {
        m->dx[i] = now.rate[i];
    }
    for (i = 0; i < EXC_NACT; i++) {
        m->actuator[i] = now.actuator[i];
        m->actuator_rate[i] = now.actuator_rate[i];
    }
    for (i = 0; i < 4; i++) {
        m->tip[i] = now.tip[i];
    }
    for (i = 0; i < 3; i++) {
        m->soil_force[i] = now.soil.force[i];
    }
    m->soil_depth = now.soil.depth;
    m->kinetic = now.kinetic;
    m->potential = now.potential;
    actuator_accelerations(&at->terms, m->x + X_QD, m->dx + X_QD, m->actuator_acceleration);
}

/* ---- partial derivatives ---------------------------------------------------------------------- */

/* The Jacobian's rows (fmu_model.h): the state rates, then the outputs that are not states, as
 * one vector of an instant's values with where each lives in the struct. */
enum {
    ROW_RATE = 0,
    ROW_ACTUATOR = N_STATES,
    ROW_ACTUATOR_RATE = ROW_ACTUATOR + EXC_NACT,
    ROW_TIP = ROW_ACTUATOR_RATE + EXC_NACT,
    ROW_SOIL_FORCE = ROW_TIP + 4,
    ROW_SOIL_DEPTH = ROW_SOIL_FORCE + 3,
    ROW_KINETIC,
    ROW_POTENTIAL,
    ROWS
};

static void row_values(const instant *in, double v[ROWS])
{
    int i;
    for (i = 0; i < N_STATES; i++) {
        v[ROW_RATE + i] = in->rate[i];
    }
    for (i = 0; i < EXC_NACT; i++) {
        v[ROW_ACTUATOR + i] = in->actuator[i];
        v[ROW_ACTUATOR_RATE + i] = in->actuator_rate[i];
    }
    for (i = 0; i < 4; i++) {
        v[ROW_TIP + i] = in->tip[i];
    }
    for (i = 0; i < 3; i++) {
        v[ROW_SOIL_FORCE + i] = in->soil.force[i];
    }
    v[ROW_SOIL_DEPTH] = in->soil.depth;
    v[ROW_KINETIC] = in->kinetic;
    v[ROW_POTENTIAL] = in->potential;
}

static size_t row_offset(int r)
{
    const size_t real = sizeof(double);
    if (r < ROW_ACTUATOR) {
        return offsetof(mechanics, dx) + (size_t)(r - ROW_RATE) * real;
    }
    if (r < ROW_ACTUATOR_RATE) {
        return offsetof(mechanics, actuator) + (size_t)(r - ROW_ACTUATOR) * real;
    }
    if (r < ROW_TIP) {
        return offsetof(mechanics, actuator_rate) + (size_t)(r - ROW_ACTUATOR_RATE) * real;
    }
    if (r < ROW_SOIL_FORCE) {
        return offsetof(mechanics, tip) + (size_t)(r - ROW_TIP) * real;
    }
    if (r < ROW_SOIL_DEPTH) {
        return offsetof(mechanics, soil_force) + (size_t)(r - ROW_SOIL_FORCE) * real;
    }
    return r == ROW_SOIL_DEPTH ? offsetof(mechanics, soil_depth)
           : r == ROW_KINETIC  ? offsetof(mechanics, kinetic)
                               : offsetof(mechanics, potential);
}

#define AT_X(i) (offsetof(mechanics, x) + (size_t)(i) * sizeof(double))
#define AT_DX(i) (offsetof(mechanics, dx) + (size_t)(i) * sizeof(double))

/* The partials (README.md, "Directional derivatives"). Exact: everything with respect to the
 * inputs (the accelerations are linear in the forces and the torque, tau_j = (dL_c/dq_j) F_c,
 * so d(qdd)/dF_c = M^-1 e_j dL_c/dq_j, and the chamber pressures act through the seal friction's
 * Coulomb level), d(q')/d(qd) = I, nothing depends on the energy accounts, and the outputs that
 * are kinematics: d(L_c)/dq_j, d(L_c')/d(qd_j), the tip position through its Jacobian, the
 * kinetic energy's M qd and the potential energy's g(q). The rest (the accelerations, payload
 * and power rates, cylinder velocities, tip pitch, soil and energies with respect to q, qd and
 * the payload) are central difference quotients of the equations inside the FMU: deriving
 * M(q), C(q, qd) and the soil's failure-plane search by hand is not worth it (measured accuracy:
 * README.md). */
static void partials(const void *data, double time, fmu_jacobian *jacobian)
{
    /* steps of the difference quotients: eps^(1/3) of the states' typical sizes (advance()'s) */
    static const double scale[X_PAYLOAD + 1] = {1.0, 1.0, 1.0, 1.0, 1.0, 0.1, 0.1, 0.1, 0.1, 0.1, 1000.0};
    const double step = 1e-8;
    const mechanics *m = data;
    const double *q = m->x + X_Q, *qd = m->x + X_QD;
    double x[N_STATES], plus[ROWS], minus[ROWS], centre[ROWS];
    instant now, moved;
    mech_terms terms;
    int r, k, c, i;
    (void)time;
    if (equations(m, m->x, 0.0, &now) ||
        mech_equations(&m->body, fmax(m->x[X_PAYLOAD], 0.0), q, qd, &terms) != EXC_OK) {
        return; /* no assembly here: every partial stays unprovided */
    }
    row_values(&now, centre);
    for (r = 0; r < ROWS; r++) {
        fmu_zero_partials_of(jacobian, row_offset(r)); /* then every column is written below */
    }

    /* the motion states and the payload: difference quotients */
    for (k = X_Q; k <= X_PAYLOAD; k++) {
        const double h = step * fmax(fabs(m->x[k]), scale[k]);
        /* the payload enters as max(payload, 0): at an empty bucket the right-hand slope */
        const int forward = k == X_PAYLOAD && m->x[k] < 2.0 * h;
        int failed;
        memcpy(x, m->x, sizeof x);
        x[k] = m->x[k] + h;
        failed = equations(m, x, 0.0, &moved);
        row_values(&moved, plus);
        x[k] = m->x[k] + (forward ? 2.0 * h : -h);
        failed |= equations(m, x, 0.0, &moved);
        row_values(&moved, minus);
        for (r = 0; r < ROWS; r++) {
            const double slope = forward ? (-3.0 * centre[r] + 4.0 * plus[r] - minus[r]) / (2.0 * h)
                                         : (plus[r] - minus[r]) / (2.0 * h);
            fmu_set_partial(jacobian, row_offset(r), AT_X(k), failed ? NAN : slope);
        }
    }

    /* exact: the kinematic rows */
    for (k = X_Q; k <= X_PAYLOAD; k++) {
        for (i = 0; i < EXC_NQ; i++) {
            fmu_set_partial(jacobian, AT_DX(X_Q + i), AT_X(k), k == X_QD + i ? 1.0 : 0.0);
        }
        for (c = 0; c < EXC_NACT; c++) {
            const int j = cylinder_joint[c];
            const double dlength = c == EXC_SWING ? 1.0 : terms.actuator_derivative[c];
            fmu_set_partial(jacobian, row_offset(ROW_ACTUATOR + c), AT_X(k), k == X_Q + j ? dlength : 0.0);
            if (k >= X_QD && k < X_PAYLOAD) {
                fmu_set_partial(jacobian, row_offset(ROW_ACTUATOR_RATE + c), AT_X(k), k == X_QD + j ? dlength : 0.0);
            }
        }
    }
    {
        const double c1 = cos(q[EXC_Q_THETA1]), s1 = sin(q[EXC_Q_THETA1]);
        for (i = 0; i < EXC_NQ; i++) {
            const double dr = i == EXC_Q_THETA1 ? 0.0 : terms.tip_jacobian[0][i];
            const double dz = i == EXC_Q_THETA1 ? 0.0 : terms.tip_jacobian[1][i];
            fmu_set_partial(jacobian, row_offset(ROW_TIP + 0), AT_X(X_Q + i),
                            i == EXC_Q_THETA1 ? -s1 * terms.tip[0] : c1 * dr);
            fmu_set_partial(jacobian, row_offset(ROW_TIP + 1), AT_X(X_Q + i),
                            i == EXC_Q_THETA1 ? c1 * terms.tip[0] : s1 * dr);
            fmu_set_partial(jacobian, row_offset(ROW_TIP + 2), AT_X(X_Q + i), dz);
            fmu_set_partial(jacobian, row_offset(ROW_POTENTIAL), AT_X(X_Q + i), terms.gravity[i]);
        }
        for (i = 0; i < EXC_NQ; i++) { /* T = qd' M qd / 2 */
            double momentum = 0.0;
            for (k = 0; k < EXC_NQ; k++) {
                momentum += terms.mass_matrix[i][k] * qd[k];
            }
            fmu_set_partial(jacobian, row_offset(ROW_KINETIC), AT_X(X_QD + i), momentum);
        }
    }

    /* exact: the inputs. Each cylinder's force acts on its joint's acceleration through M^-1,
     * and its chamber pressures through the seal friction it adds to that force. */
    {
        double unit[EXC_NQ], response[EXC_NQ];
        for (c = 0; c < EXC_NACT; c++) {
            const int j = cylinder_joint[c];
            const double dlength = c == EXC_SWING ? 1.0 : terms.actuator_derivative[c];
            const size_t force = c == EXC_SWING ? offsetof(mechanics, swing_torque)
                                                : offsetof(mechanics, force) + (size_t)c * sizeof(double);
            const double v = dlength * qd[j]; /* the actuator's rate */
            double friction_slope = 0.0;
            for (i = 0; i < EXC_NQ; i++) {
                unit[i] = i == j ? 1.0 : 0.0;
            }
            solve_spd(terms.mass_matrix, unit, response); /* M is positive definite: equations() solved with it */
            if (c != EXC_SWING) {
                const double pressures = m->pressure_cap[c] + m->pressure_rod[c] - 2.0 * m->tank_pressure;
                friction_slope = seal_friction_pressure_slope(&m->friction, v, pressures, (double)m->count[c]);
            }
            for (i = 0; i < EXC_NQ; i++) {
                fmu_set_partial(jacobian, AT_DX(X_QD + i), force, response[i] * dlength);
                if (c != EXC_SWING) {
                    const double by_pressure = response[i] * dlength * friction_slope;
                    fmu_set_partial(jacobian, AT_DX(X_QD + i), offsetof(mechanics, pressure_cap) + (size_t)c * sizeof(double), by_pressure);
                    fmu_set_partial(jacobian, AT_DX(X_QD + i), offsetof(mechanics, pressure_rod) + (size_t)c * sizeof(double), by_pressure);
                }
            }
            fmu_set_partial(jacobian, AT_DX(X_INPUT_WORK), force, v);
            if (c != EXC_SWING) {
                fmu_set_partial(jacobian, AT_DX(X_FRICTION), offsetof(mechanics, pressure_cap) + (size_t)c * sizeof(double), -friction_slope * v);
                fmu_set_partial(jacobian, AT_DX(X_FRICTION), offsetof(mechanics, pressure_rod) + (size_t)c * sizeof(double), -friction_slope * v);
            }
        }
    }
}

/* What the geometry has besides its parameters: the joint limits and the four-bar's assembly
 * branch, which are the machine's and not the model's to vary. */
static void reset(void *data)
{
    mechanics *m = data;
    exc_geometry machine;
    int j;
    exc_geometry_default(&machine, NULL);
    for (j = 0; j < EXC_NQ; j++) {
        m->body.geometry.joint_min[j] = machine.joint_min[j];
        m->body.geometry.joint_max[j] = machine.joint_max[j];
    }
    m->body.geometry.fourbar_side_J = machine.fourbar_side_J;
    m->body.geometry.fourbar_side_L = machine.fourbar_side_L;
    m->cache.valid = 0;
}

static int validate(const void *data, char *why, size_t why_size)
{
    const mechanics *m = data;
    mech_params body = m->body;
    exc_violation violation;
    double q[EXC_NQ];
    if (exc_geometry_derive(&body.geometry, &violation) != EXC_OK) {
        /* which parameters make the part that failed: each range is declared alone (README.md, "Ranges") */
        const char *part = violation.quantity == EXC_QTY_THETA2
                               ? "geometry.cylinders.boom.Lmin and .stroke, geometry.dh.a1, .d1, geometry.points.A_in_upper, "
                                 ".B_in_boom: the boom stroke maps past the boom's structure stops"
                           : violation.quantity == EXC_QTY_THETA3
                               ? "geometry.cylinders.arm.Lmin and .stroke, geometry.dh.a2, geometry.points.D_in_boom, "
                                 ".E_in_outer_arm: the arm stroke maps past the arm's structure stops"
                               : "geometry.cylinders.bucket.Lmin and .stroke, geometry.points.H_in_inner_arm, "
                                 ".K_in_inner_arm, .L_in_bucket, .rocker_KJ, .link_JL: the bucket four-bar or a hinge "
                                 "triangle does not work over the stroke";
        snprintf(why, why_size, "the geometry parameters do not make a working machine (%s): %s = %g is outside [%g, %g]",
                 part, exc_quantity_name(violation.quantity), violation.value, violation.lo, violation.hi);
        return 1;
    }
    if (exc_check_actuators(&body.geometry, m->initial, &violation) != EXC_OK) {
        /* the lengths' codes follow the cylinders in act order */
        static const char *const initial_name[EXC_NACT] = {"initial.swing_angle", "initial.boom.length",
                                                           "initial.arm.length", "initial.tele.length",
                                                           "initial.bucket.length"};
        const int c = violation.quantity >= EXC_QTY_LEN_BOOM ? EXC_BOOM + violation.quantity - EXC_QTY_LEN_BOOM
                                                              : EXC_SWING;
        snprintf(why, why_size, "%s = %g %s is outside [%g, %g] %s, the stroke as set", initial_name[c],
                 violation.value, exc_quantity_unit(violation.quantity), violation.lo, violation.hi,
                 exc_quantity_unit(violation.quantity));
        return 1;
    }
    if (exc_actuators_to_joints(&body.geometry, m->initial, q, &violation) != EXC_OK) {
        snprintf(why, why_size, "initial pose: %s = %g %s is outside [%g, %g] %s", exc_quantity_name(violation.quantity),
                 violation.value, exc_quantity_unit(violation.quantity), violation.lo, violation.hi,
                 exc_quantity_unit(violation.quantity));
        return 1;
    }
    if (m->initial_payload > m->payload_capacity) {
        snprintf(why, why_size, "initial.payload = %g kg is outside [0, %g] kg, up to payload.capacity",
                 m->initial_payload, m->payload_capacity);
        return 1;
    }
    return 0;
}

/* The actuator forces that hold the initial pose at rest against gravity, by virtual work:
 * tau_j = (d length_c / d q_j) F_c = g_j(q0) with qd = 0 and the initial payload. */
static void holding_forces(mechanics *m)
{
    static const double at_rest[EXC_NQ] = {0.0};
    mech_terms terms;
    int c;
    if (mech_equations(&m->body, fmax(m->x[X_PAYLOAD], 0.0), m->x + X_Q, at_rest, &terms) != EXC_OK) {
        for (c = 0; c < EXC_NACT; c++) {
            m->holding[c] = NAN; /* no assembly: evaluate() gives NaN rates as well */
        }
        return;
    }
    for (c = 0; c < EXC_NACT; c++) {
        m->holding[c] = terms.gravity[cylinder_joint[c]] / terms.actuator_derivative[c];
    }
}

static double initialize(void *data, double start_time)
{
    mechanics *m = data;
    int i;
    (void)start_time;
    exc_geometry_derive(&m->body.geometry, NULL); /* validate() has accepted it */
    m->soil.gravity = m->body.gravity;
    for (i = EXC_BOOM; i < EXC_NACT; i++) {
        m->body.cylinder_mass[i] = m->count[i] * m->cylinder_mass[i];
        /* an end stop yields the design penetration to the largest force: relief pressure on all cap sides */
        m->stop[i].stiffness = m->count[i] * m->relief_pressure * (PI / 4.0 * m->bore[i] * m->bore[i])
                               / m->end_stop_penetration;
    }
    exc_actuators_to_joints(&m->body.geometry, m->initial, m->x + X_Q, NULL);
    for (i = X_QD; i < N_STATES; i++) {
        m->x[i] = 0.0;
    }
    m->x[X_PAYLOAD] = m->initial_payload;
    holding_forces(m);
    memset(&m->work, 0, sizeof m->work);
    m->cache.valid = 0; /* the parameters may have changed */
    evaluate(m, start_time);
    return FMU_NO_TIME_EVENT;
}

static int advance(void *data, double t_from, double t_to, double tolerance, char *why, size_t why_size)
{
    /* typical sizes per state: angles and lengths, their rates, kg, J */
    static const double scale[N_STATES] = {1.0, 1.0, 1.0, 1.0, 1.0, 0.1, 0.1, 0.1, 0.1, 0.1,
                                           1000.0, 1e5, 1e5, 1e5, 1e5};
    mechanics *m = data;
    double absolute[N_STATES], relative = fmin(tolerance, m->tolerance);
    erk_settings settings;
    integration in;
    int i;
    for (i = 0; i < N_STATES; i++) {
        absolute[i] = scale[i] * relative;
    }
    settings.method = (erk_method)m->method;
    settings.relative_tolerance = relative;
    settings.absolute_tolerance = absolute;
    settings.max_step = m->max_step;
    /* Work bound of one call: 12-16 us per attempted step where the step control crawls
     * (bench/bounded_calls.py: tolerance 1e-12, absurd masses; up to 60 us on this machine under
     * the load of parallel jobs), so a refusal comes within 0.05-0.2 s;
     * the profiles take 1.01-1.06 steps per ms (README), so communication steps up to about 3 s
     * at the default solver.max_step pass. */
    settings.max_steps = 3000;
    in.model = m;
    in.cache = &m->cache;
    in.t_from = t_from;
    if (erk_integrate(rates, &in, N_STATES, m->x, t_from, t_to, &settings, &m->work, why, why_size)) {
        return 1;
    }
    m->accepted_steps = (double)m->work.accepted;
    m->rejected_steps = (double)m->work.rejected;
    m->evaluations = (double)m->work.evaluations;
    return 0; /* the outputs at t_to: the framework's evaluate() after the step, on the inputs ramped to t_to */
}

/* ---- the variables ----------------------------------------------------------------------------- */

/* The geometry parameters come first, in the order of the shared list (kinematics.h). */
#define COUNT_SCALAR(member, key, value, lo, hi, description) 0,
#define COUNT_POINT(member, key, macro, x_lo, x_hi, z_lo, z_hi, description) 0, 0,
enum { N_GEOMETRY = sizeof((char[]){EXC_GEOMETRY_SHAPE(COUNT_SCALAR, COUNT_POINT)}) };

enum {
    /* states: joint coordinates and payload are outputs too */
    VR_THETA1 = N_GEOMETRY, VR_THETA2, VR_THETA3, VR_A3, VR_THETA4,
    VR_RATE_THETA1, VR_RATE_THETA2, VR_RATE_THETA3, VR_RATE_A3, VR_RATE_THETA4,
    VR_PAYLOAD, VR_INPUT_WORK, VR_FRICTION_LOSS, VR_SOIL_LOSS, VR_STOP_WORK,
    VR_DER_FIRST, /* their derivatives, in the same order */
    VR_DER_LAST = VR_DER_FIRST + N_STATES - 1,
    /* inputs */
    VR_FORCE_BOOM, VR_FORCE_ARM, VR_FORCE_TELE, VR_FORCE_BUCKET, VR_SWING_TORQUE,
    VR_PA_BOOM, VR_PA_ARM, VR_PA_TELE, VR_PA_BUCKET,
    VR_PB_BOOM, VR_PB_ARM, VR_PB_TELE, VR_PB_BUCKET,
    /* outputs */
    VR_SWING_ANGLE, VR_LENGTH_BOOM, VR_LENGTH_ARM, VR_LENGTH_TELE, VR_LENGTH_BUCKET,
    VR_SWING_SPEED, VR_VELOCITY_BOOM, VR_VELOCITY_ARM, VR_VELOCITY_TELE, VR_VELOCITY_BUCKET,
    VR_TIP_X, VR_TIP_Y, VR_TIP_Z, VR_TIP_PITCH,
    VR_SOIL_FORCE_X, VR_SOIL_FORCE_Y, VR_SOIL_FORCE_Z, VR_SOIL_DEPTH,
    VR_KINETIC, VR_POTENTIAL,
    /* parameters */
    VR_GRAVITY, VR_UPPER_INERTIA,
    VR_BOOM_MASS, VR_BOOM_COM_X, VR_BOOM_COM_Z, VR_BOOM_INERTIA,
    VR_OUTER_MASS, VR_OUTER_COM_X, VR_OUTER_COM_Z, VR_OUTER_INERTIA,
    VR_INNER_MASS, VR_INNER_COM_X, VR_INNER_COM_Z, VR_INNER_INERTIA,
    VR_BUCKET_MASS, VR_BUCKET_COM_X, VR_BUCKET_COM_Z, VR_BUCKET_INERTIA,
    VR_ROCKER_MASS, VR_LINK_MASS,
    VR_CYL_MASS_BOOM, VR_CYL_MASS_ARM, VR_CYL_MASS_TELE, VR_CYL_MASS_BUCKET,
    VR_PAYLOAD_COM_X, VR_PAYLOAD_COM_Z, VR_PAYLOAD_CAPACITY, VR_DUMP_ANGLE, VR_DUMP_TIME,
    VR_FRICTION_PRELOAD, VR_FRICTION_PRESSURE, VR_FRICTION_BREAKAWAY, VR_FRICTION_STRIBECK, VR_FRICTION_VISCOUS,
    VR_FRICTION_SMOOTHING, VR_FRICTION_MAX_DAMPING,
    VR_STOP_K_BOOM, VR_STOP_K_ARM, VR_STOP_K_TELE, VR_STOP_K_BUCKET,
    VR_STOP_C_BOOM, VR_STOP_C_ARM, VR_STOP_C_TELE, VR_STOP_C_BUCKET,
    VR_SOIL_DENSITY, VR_SOIL_COHESION, VR_SOIL_FRICTION, VR_SOIL_METAL_FRICTION, VR_SOIL_ADHESION,
    VR_SOIL_SURCHARGE, VR_SOIL_WIDTH, VR_SOIL_SMOOTHING, VR_SOIL_MAX_DAMPING,
    VR_PROFILE_X0, VR_PROFILE_Z0 = VR_PROFILE_X0 + SOIL_PROFILE_POINTS,
    VR_INITIAL_SWING = VR_PROFILE_Z0 + SOIL_PROFILE_POINTS, VR_INITIAL_BOOM, VR_INITIAL_ARM, VR_INITIAL_TELE,
    VR_INITIAL_BUCKET,
    VR_INITIAL_PAYLOAD, VR_TANK_PRESSURE, VR_TOLERANCE, VR_MAX_STEP, VR_METHOD,
    VR_ACCEPTED_STEPS, VR_REJECTED_STEPS, VR_EVALUATIONS,
    /* shared with the hydraulics (one system parameter each), then what initialization calculates */
    VR_COUNT_BOOM, VR_COUNT_ARM, VR_COUNT_TELE, VR_COUNT_BUCKET,
    VR_BORE_BOOM, VR_BORE_ARM, VR_BORE_TELE, VR_BORE_BUCKET,
    VR_RELIEF_PRESSURE, VR_STOP_PENETRATION,
    VR_HOLDING_BOOM, VR_HOLDING_ARM, VR_HOLDING_TELE, VR_HOLDING_BUCKET, VR_HOLDING_SWING,
    VR_COUNT
};

#define REAL(name, unit, causality, variability, initial, start, range, member, description)                    \
    {name, description, unit, FMU_REAL, causality, variability, initial, start, range, 0.0,                      \
     offsetof(mechanics, member), NULL, NULL, NULL}
#define PARAMETER(name, unit, start, range, member, description) \
    REAL(name, unit, FMU_PARAMETER, FMU_FIXED, FMU_EXACT, start, range, member, description)
#define INPUT(name, unit, start, member, description) \
    REAL(name, unit, FMU_INPUT, FMU_CONTINUOUS, FMU_INITIAL_NONE, start, NULL, member, description)
#define GEOMETRY(member, key, value, lo, hi, description) \
    PARAMETER("geometry." key, "m", value, FMU_BETWEEN(lo, hi), body.geometry.member, description),
#define GEOMETRY_POINT(member, key, macro, x_lo, x_hi, z_lo, z_hi, description)                                    \
    PARAMETER("geometry." key "[0]", "m", macro##_0, FMU_BETWEEN(x_lo, x_hi), body.geometry.member.x, description ", x"), \
    PARAMETER("geometry." key "[1]", "m", macro##_1, FMU_BETWEEN(z_lo, z_hi), body.geometry.member.z, description ", z"),

/* What the initial state follows from, and what every output follows from while running. */
#define INITIAL_POSE VR_INITIAL_SWING, VR_INITIAL_BOOM, VR_INITIAL_ARM, VR_INITIAL_TELE, VR_INITIAL_BUCKET
#define POSE_STATES VR_THETA1, VR_THETA2, VR_THETA3, VR_A3, VR_THETA4
#define MOTION_STATES POSE_STATES, VR_RATE_THETA1, VR_RATE_THETA2, VR_RATE_THETA3, VR_RATE_A3, VR_RATE_THETA4
#define INPUTS VR_FORCE_BOOM, VR_FORCE_ARM, VR_FORCE_TELE, VR_FORCE_BUCKET, VR_SWING_TORQUE, VR_PA_BOOM, VR_PA_ARM, \
               VR_PA_TELE, VR_PA_BUCKET, VR_PB_BOOM, VR_PB_ARM, VR_PB_TELE, VR_PB_BUCKET

#define STATE(name, unit, causality, index, nominal, description)                                               \
    {name, description, unit, FMU_REAL, causality, FMU_CONTINUOUS, FMU_CALCULATED, 0.0, NULL, nominal,         \
     offsetof(mechanics, x) + (index) * sizeof(double), NULL,                                                   \
     (causality) == FMU_OUTPUT ? FMU_DEPENDS_ON(VR_THETA1 + (index)) : NULL, FMU_DEPENDS_ON(INITIAL_POSE)}
#define DERIVATIVE(name, unit, index, description)                                                              \
    {name, description, unit, FMU_REAL, FMU_LOCAL, FMU_CONTINUOUS, FMU_CALCULATED, 0.0, NULL, 0.0,            \
     offsetof(mechanics, dx) + (index) * sizeof(double), FMU_DERIVATIVE_OF(VR_THETA1 + (index)),              \
     FMU_DEPENDS_ON(MOTION_STATES, VR_PAYLOAD, INPUTS), FMU_DEPENDS_ON(INITIAL_POSE, INPUTS)}
#define OUTPUT(name, unit, member, description)                                                                 \
    {name, description, unit, FMU_REAL, FMU_OUTPUT, FMU_CONTINUOUS, FMU_CALCULATED, 0.0, NULL, 0.0,           \
     offsetof(mechanics, member), NULL, FMU_DEPENDS_ON(MOTION_STATES, VR_PAYLOAD), FMU_DEPENDS_ON(INITIAL_POSE)}

#define COUNTER(name, member, description) \
    REAL(name, "1", FMU_LOCAL, FMU_CONTINUOUS, FMU_CALCULATED, 0.0, NULL, member, description)

#define CALCULATED(name, unit, member, description) \
    REAL(name, unit, FMU_CALCULATED_PARAMETER, FMU_FIXED, FMU_CALCULATED, 0.0, NULL, member, description)
#define COUNT_PARAMETER(name, c, description)                                                                  \
    {name, description, NULL, FMU_INTEGER, FMU_PARAMETER, FMU_FIXED, FMU_EXACT, EXC_MACHINE_CYLINDERS_##c##_COUNT, \
     COUNT_RANGE, 0.0, offsetof(mechanics, count[EXC_##c]), NULL, NULL, NULL}
#define STOP_STIFFNESS_DESCRIPTION                                                                           \
    "end stop stiffness at both stroke ends, count * pump.relief_pressure * (pi/4) bore^2 / end_stop.penetration"
#define HOLDING_DESCRIPTION "force of all cylinders that holds the initial pose at rest (initial payload), + pushes out"

/* Ranges: fmus/mechanics/README.md, "Ranges". An initial length: the design stroke (validate()
 * checks it against the stroke as set). */
#define STROKE(c) FMU_BETWEEN(EXC_MACHINE_CYLINDERS_##c##_LMIN, EXC_MACHINE_CYLINDERS_##c##_LMIN + EXC_MACHINE_CYLINDERS_##c##_STROKE)

static const fmu_variable variables[VR_COUNT] = {
    EXC_GEOMETRY_SHAPE(GEOMETRY, GEOMETRY_POINT)
    [VR_THETA1] = STATE("joint.theta1", "rad", FMU_OUTPUT, 0, 1.0, "swing angle theta1 (state)"),
    [VR_THETA2] = STATE("joint.theta2", "rad", FMU_OUTPUT, 1, 1.0, "boom angle theta2 (state)"),
    [VR_THETA3] = STATE("joint.theta3", "rad", FMU_OUTPUT, 2, 1.0, "arm angle theta3 (state)"),
    [VR_A3] = STATE("joint.a3", "m", FMU_OUTPUT, 3, 1.0, "equivalent arm length a3 (state)"),
    [VR_THETA4] = STATE("joint.theta4", "rad", FMU_OUTPUT, 4, 1.0, "bucket angle theta4 (state)"),
    [VR_RATE_THETA1] = STATE("joint_rate.theta1", "rad/s", FMU_LOCAL, 5, 1.0, "swing speed (state)"),
    [VR_RATE_THETA2] = STATE("joint_rate.theta2", "rad/s", FMU_LOCAL, 6, 1.0, "boom angular speed (state)"),
    [VR_RATE_THETA3] = STATE("joint_rate.theta3", "rad/s", FMU_LOCAL, 7, 1.0, "arm angular speed (state)"),
    [VR_RATE_A3] = STATE("joint_rate.a3", "m/s", FMU_LOCAL, 8, 1.0, "telescopic speed (state)"),
    [VR_RATE_THETA4] = STATE("joint_rate.theta4", "rad/s", FMU_LOCAL, 9, 1.0, "bucket angular speed (state)"),
    [VR_PAYLOAD] = STATE("payload.mass", "kg", FMU_OUTPUT, 10, 1000.0, "soil in the bucket (state)"),
    [VR_INPUT_WORK] = STATE("energy.input_work", "J", FMU_OUTPUT, 11, 1e5, "work done by the cylinder forces and the swing torque"),
    [VR_FRICTION_LOSS] = STATE("energy.friction_loss", "J", FMU_OUTPUT, 12, 1e4, "energy lost in the cylinder seals"),
    [VR_SOIL_LOSS] = STATE("energy.soil_loss", "J", FMU_OUTPUT, 13, 1e4, "energy spent cutting the soil"),
    [VR_STOP_WORK] = STATE("energy.end_stop_work", "J", FMU_OUTPUT, 14, 1e4, "work of the end stops on the machine (<= 0 over an impact)"),
    [VR_DER_FIRST + 0] = DERIVATIVE("der(joint.theta1)", "rad/s", 0, "swing speed"),
    [VR_DER_FIRST + 1] = DERIVATIVE("der(joint.theta2)", "rad/s", 1, "boom angular speed"),
    [VR_DER_FIRST + 2] = DERIVATIVE("der(joint.theta3)", "rad/s", 2, "arm angular speed"),
    [VR_DER_FIRST + 3] = DERIVATIVE("der(joint.a3)", "m/s", 3, "telescopic speed"),
    [VR_DER_FIRST + 4] = DERIVATIVE("der(joint.theta4)", "rad/s", 4, "bucket angular speed"),
    [VR_DER_FIRST + 5] = DERIVATIVE("der(joint_rate.theta1)", "rad/s2", 5, "swing acceleration"),
    [VR_DER_FIRST + 6] = DERIVATIVE("der(joint_rate.theta2)", "rad/s2", 6, "boom angular acceleration"),
    [VR_DER_FIRST + 7] = DERIVATIVE("der(joint_rate.theta3)", "rad/s2", 7, "arm angular acceleration"),
    [VR_DER_FIRST + 8] = DERIVATIVE("der(joint_rate.a3)", "m/s2", 8, "telescopic acceleration"),
    [VR_DER_FIRST + 9] = DERIVATIVE("der(joint_rate.theta4)", "rad/s2", 9, "bucket angular acceleration"),
    [VR_DER_FIRST + 10] = DERIVATIVE("der(payload.mass)", "kg/s", 10, "filling (+) or dumping (-) rate"),
    [VR_DER_FIRST + 11] = DERIVATIVE("der(energy.input_work)", "W", 11, "power of the cylinder forces and swing torque"),
    [VR_DER_FIRST + 12] = DERIVATIVE("der(energy.friction_loss)", "W", 12, "seal friction power loss"),
    [VR_DER_FIRST + 13] = DERIVATIVE("der(energy.soil_loss)", "W", 13, "soil cutting power"),
    [VR_DER_FIRST + 14] = DERIVATIVE("der(energy.end_stop_work)", "W", 14, "power of the end stops"),

    [VR_FORCE_BOOM] = INPUT("boom.force", "N", 0.0, force[EXC_BOOM], "hydraulic force of the boom cylinders, + extends"),
    [VR_FORCE_ARM] = INPUT("arm.force", "N", 0.0, force[EXC_ARM], "hydraulic force of the arm cylinder, + extends"),
    [VR_FORCE_TELE] = INPUT("tele.force", "N", 0.0, force[EXC_TELE], "hydraulic force of the telescopic cylinder, + extends"),
    [VR_FORCE_BUCKET] = INPUT("bucket.force", "N", 0.0, force[EXC_BUCKET], "hydraulic force of the bucket cylinder, + extends"),
    [VR_SWING_TORQUE] = INPUT("swing.torque", "N.m", 0.0, swing_torque, "torque on the upper frame after the gear"),
    [VR_PA_BOOM] = INPUT("boom.pA", "Pa", EXC_MACHINE_HYDRAULICS_TANK_PRESSURE_BAR * BAR, pressure_cap[EXC_BOOM], "boom cap-side pressure (seal friction)"),
    [VR_PA_ARM] = INPUT("arm.pA", "Pa", EXC_MACHINE_HYDRAULICS_TANK_PRESSURE_BAR * BAR, pressure_cap[EXC_ARM], "arm cap-side pressure (seal friction)"),
    [VR_PA_TELE] = INPUT("tele.pA", "Pa", EXC_MACHINE_HYDRAULICS_TANK_PRESSURE_BAR * BAR, pressure_cap[EXC_TELE], "telescopic cap-side pressure (seal friction)"),
    [VR_PA_BUCKET] = INPUT("bucket.pA", "Pa", EXC_MACHINE_HYDRAULICS_TANK_PRESSURE_BAR * BAR, pressure_cap[EXC_BUCKET], "bucket cap-side pressure (seal friction)"),
    [VR_PB_BOOM] = INPUT("boom.pB", "Pa", EXC_MACHINE_HYDRAULICS_TANK_PRESSURE_BAR * BAR, pressure_rod[EXC_BOOM], "boom rod-side pressure (seal friction)"),
    [VR_PB_ARM] = INPUT("arm.pB", "Pa", EXC_MACHINE_HYDRAULICS_TANK_PRESSURE_BAR * BAR, pressure_rod[EXC_ARM], "arm rod-side pressure (seal friction)"),
    [VR_PB_TELE] = INPUT("tele.pB", "Pa", EXC_MACHINE_HYDRAULICS_TANK_PRESSURE_BAR * BAR, pressure_rod[EXC_TELE], "telescopic rod-side pressure (seal friction)"),
    [VR_PB_BUCKET] = INPUT("bucket.pB", "Pa", EXC_MACHINE_HYDRAULICS_TANK_PRESSURE_BAR * BAR, pressure_rod[EXC_BUCKET], "bucket rod-side pressure (seal friction)"),

    [VR_SWING_ANGLE] = OUTPUT("swing.angle", "rad", actuator[EXC_SWING], "upper-frame angle"),
    [VR_LENGTH_BOOM] = OUTPUT("boom.length", "m", actuator[EXC_BOOM], "boom cylinder length, pin to pin"),
    [VR_LENGTH_ARM] = OUTPUT("arm.length", "m", actuator[EXC_ARM], "arm cylinder length, pin to pin"),
    [VR_LENGTH_TELE] = OUTPUT("tele.length", "m", actuator[EXC_TELE], "telescopic cylinder length"),
    [VR_LENGTH_BUCKET] = OUTPUT("bucket.length", "m", actuator[EXC_BUCKET], "bucket cylinder length, pin to pin"),
    [VR_SWING_SPEED] = OUTPUT("swing.speed", "rad/s", actuator_rate[EXC_SWING], "upper-frame angular speed"),
    [VR_VELOCITY_BOOM] = OUTPUT("boom.velocity", "m/s", actuator_rate[EXC_BOOM], "boom cylinder rate, + extends"),
    [VR_VELOCITY_ARM] = OUTPUT("arm.velocity", "m/s", actuator_rate[EXC_ARM], "arm cylinder rate, + extends"),
    [VR_VELOCITY_TELE] = OUTPUT("tele.velocity", "m/s", actuator_rate[EXC_TELE], "telescopic cylinder rate, + extends"),
    [VR_VELOCITY_BUCKET] = OUTPUT("bucket.velocity", "m/s", actuator_rate[EXC_BUCKET], "bucket cylinder rate, + extends"),
    [VR_TIP_X] = OUTPUT("tip.x", "m", tip[0], "bucket tooth tip, world x"),
    [VR_TIP_Y] = OUTPUT("tip.y", "m", tip[1], "bucket tooth tip, world y"),
    [VR_TIP_Z] = OUTPUT("tip.z", "m", tip[2], "bucket tooth tip, world z (0: ground under the tracks)"),
    [VR_TIP_PITCH] = OUTPUT("tip.pitch", "rad", tip[3], "bucket pitch theta2 + theta3 + theta4"),
    [VR_SOIL_FORCE_X] = OUTPUT("soil.force_x", "N", soil_force[0], "soil force on the tip, world x"),
    [VR_SOIL_FORCE_Y] = OUTPUT("soil.force_y", "N", soil_force[1], "soil force on the tip, world y"),
    [VR_SOIL_FORCE_Z] = OUTPUT("soil.force_z", "N", soil_force[2], "soil force on the tip, world z"),
    [VR_SOIL_DEPTH] = OUTPUT("soil.depth", "m", soil_depth, "tip depth below the ground surface (0 above)"),
    [VR_KINETIC] = OUTPUT("energy.kinetic", "J", kinetic, "kinetic energy of the attachment and upper frame"),
    [VR_POTENTIAL] = OUTPUT("energy.potential", "J", potential, "potential energy, zero at ground level"),

    [VR_GRAVITY] = PARAMETER("environment.gravity", "m/s2", EXC_MACHINE_ENVIRONMENT_GRAVITY, FMU_BETWEEN(9.7, 9.9), body.gravity, "gravitational acceleration"),
    [VR_UPPER_INERTIA] = PARAMETER("upper.inertia", "kg.m2", EXC_MACHINE_BODIES_UPPER_INERTIA_SWING_AXIS, FMU_BETWEEN(5e3, 1e5), body.upper_inertia, "upper frame, about the swing axis"),
    [VR_BOOM_MASS] = PARAMETER("boom.mass", "kg", EXC_MACHINE_BODIES_BOOM_MASS, FMU_BETWEEN(300.0, 4000.0), body.boom.mass, "boom mass"),
    [VR_BOOM_COM_X] = PARAMETER("boom.com[0]", "m", EXC_MACHINE_BODIES_BOOM_COM_0, FMU_BETWEEN(1.5, 3.5), body.boom.com.x, "boom centre of mass, boom frame x"),
    [VR_BOOM_COM_Z] = PARAMETER("boom.com[1]", "m", EXC_MACHINE_BODIES_BOOM_COM_1, FMU_BETWEEN(-0.2, 0.8), body.boom.com.z, "boom centre of mass, boom frame z"),
    [VR_BOOM_INERTIA] = PARAMETER("boom.inertia", "kg.m2", EXC_MACHINE_BODIES_BOOM_INERTIA, FMU_BETWEEN(500.0, 15e3), body.boom.inertia, "boom inertia about its centre of mass"),
    [VR_OUTER_MASS] = PARAMETER("outer_arm.mass", "kg", EXC_MACHINE_BODIES_OUTER_ARM_MASS, FMU_BETWEEN(100.0, 1500.0), body.outer_arm.mass, "outer arm mass"),
    [VR_OUTER_COM_X] = PARAMETER("outer_arm.com[0]", "m", EXC_MACHINE_BODIES_OUTER_ARM_COM_0, FMU_BETWEEN(-0.5, 1.5), body.outer_arm.com.x, "outer arm centre of mass, x"),
    [VR_OUTER_COM_Z] = PARAMETER("outer_arm.com[1]", "m", EXC_MACHINE_BODIES_OUTER_ARM_COM_1, FMU_BETWEEN(-0.3, 0.3), body.outer_arm.com.z, "outer arm centre of mass, z"),
    [VR_OUTER_INERTIA] = PARAMETER("outer_arm.inertia", "kg.m2", EXC_MACHINE_BODIES_OUTER_ARM_INERTIA, FMU_BETWEEN(50.0, 1000.0), body.outer_arm.inertia, "outer arm inertia about its centre of mass"),
    [VR_INNER_MASS] = PARAMETER("inner_arm.mass", "kg", EXC_MACHINE_BODIES_INNER_ARM_MASS, FMU_BETWEEN(80.0, 1000.0), body.inner_arm.mass, "sliding inner arm mass"),
    [VR_INNER_COM_X] = PARAMETER("inner_arm.com[0]", "m", EXC_MACHINE_BODIES_INNER_ARM_COM_0, FMU_BETWEEN(-2.0, -0.2), body.inner_arm.com.x, "inner arm centre of mass, x"),
    [VR_INNER_COM_Z] = PARAMETER("inner_arm.com[1]", "m", EXC_MACHINE_BODIES_INNER_ARM_COM_1, FMU_BETWEEN(-0.2, 0.2), body.inner_arm.com.z, "inner arm centre of mass, z"),
    [VR_INNER_INERTIA] = PARAMETER("inner_arm.inertia", "kg.m2", EXC_MACHINE_BODIES_INNER_ARM_INERTIA, FMU_BETWEEN(40.0, 700.0), body.inner_arm.inertia, "inner arm inertia about its centre of mass"),
    [VR_BUCKET_MASS] = PARAMETER("bucket.mass", "kg", EXC_MACHINE_BODIES_BUCKET_MASS, FMU_BETWEEN(100.0, 2000.0), body.bucket.mass, "bucket mass (empty)"),
    [VR_BUCKET_COM_X] = PARAMETER("bucket.com[0]", "m", EXC_MACHINE_BODIES_BUCKET_COM_0, FMU_BETWEEN(0.2, 1.0), body.bucket.com.x, "bucket centre of mass, x"),
    [VR_BUCKET_COM_Z] = PARAMETER("bucket.com[1]", "m", EXC_MACHINE_BODIES_BUCKET_COM_1, FMU_BETWEEN(-0.1, 0.6), body.bucket.com.z, "bucket centre of mass, z"),
    [VR_BUCKET_INERTIA] = PARAMETER("bucket.inertia", "kg.m2", EXC_MACHINE_BODIES_BUCKET_INERTIA, FMU_BETWEEN(20.0, 500.0), body.bucket.inertia, "bucket inertia about its centre of mass"),
    [VR_ROCKER_MASS] = PARAMETER("rocker.mass", "kg", EXC_MACHINE_BODIES_ROCKER_MASS, FMU_BETWEEN(5.0, 150.0), body.rocker_mass, "rocker mass (slender rod K-J)"),
    [VR_LINK_MASS] = PARAMETER("link.mass", "kg", EXC_MACHINE_BODIES_LINK_MASS, FMU_BETWEEN(5.0, 150.0), body.link_mass, "connecting link mass (slender rod J-L)"),
    [VR_CYL_MASS_BOOM] = PARAMETER("boom.cylinder_mass", "kg", EXC_MACHINE_CYLINDERS_BOOM_MASS, FMU_BETWEEN(30.0, 500.0), cylinder_mass[EXC_BOOM], "mass of each boom cylinder (boom.count of them), half at each pin"),
    [VR_CYL_MASS_ARM] = PARAMETER("arm.cylinder_mass", "kg", EXC_MACHINE_CYLINDERS_ARM_MASS, FMU_BETWEEN(30.0, 600.0), cylinder_mass[EXC_ARM], "mass of each arm cylinder (arm.count of them), half at each pin"),
    [VR_CYL_MASS_TELE] = PARAMETER("tele.cylinder_mass", "kg", EXC_MACHINE_CYLINDERS_TELE_MASS, FMU_BETWEEN(20.0, 400.0), cylinder_mass[EXC_TELE], "mass of each telescopic cylinder (tele.count of them), half on each arm"),
    [VR_CYL_MASS_BUCKET] = PARAMETER("bucket.cylinder_mass", "kg", EXC_MACHINE_CYLINDERS_BUCKET_MASS, FMU_BETWEEN(20.0, 400.0), cylinder_mass[EXC_BUCKET], "mass of each bucket cylinder (bucket.count of them), half at each pin"),
    [VR_PAYLOAD_COM_X] = PARAMETER("payload.com[0]", "m", EXC_MACHINE_BODIES_PAYLOAD_COM_IN_BUCKET_0, FMU_BETWEEN(0.3, 1.2), body.payload_com.x, "payload centre of mass, bucket frame x"),
    [VR_PAYLOAD_COM_Z] = PARAMETER("payload.com[1]", "m", EXC_MACHINE_BODIES_PAYLOAD_COM_IN_BUCKET_1, FMU_BETWEEN(0.0, 0.6), body.payload_com.z, "payload centre of mass, bucket frame z"),
    [VR_PAYLOAD_CAPACITY] = PARAMETER("payload.capacity", "kg", EXC_MACHINE_BODIES_PAYLOAD_MAX_MASS, FMU_BETWEEN(50.0, 3600.0), payload_capacity, "largest payload (heaped bucket)"),
    [VR_DUMP_ANGLE] = PARAMETER("payload.dump_angle", "rad", EXC_MACHINE_MECHANICS_DUMP_ANGLE_DEG * DEG, FMU_BETWEEN(-PI, PI), dump_angle, "the bucket empties with theta4 above this"),
    [VR_DUMP_TIME] = PARAMETER("payload.dump_time", "s", EXC_MACHINE_MECHANICS_DUMP_TIME, FMU_BETWEEN(0.05, 10.0), dump_time, "time constant of emptying"),
    [VR_FRICTION_PRELOAD] = PARAMETER("friction.coulomb_preload", "N", EXC_MACHINE_HYDRAULICS_FRICTION_COULOMB_PRELOAD, FMU_BETWEEN(0.0, 5000.0), friction.coulomb_preload, "seal Coulomb force at zero pressure, per cylinder"),
    [VR_FRICTION_PRESSURE] = PARAMETER("friction.coulomb_pressure_coeff", "N/Pa", EXC_MACHINE_HYDRAULICS_FRICTION_COULOMB_PRESSURE_COEFF, FMU_BETWEEN(0.0, 5e-4), friction.coulomb_pressure_coeff, "seal Coulomb force per Pa of the two chamber pressures"),
    [VR_FRICTION_BREAKAWAY] = PARAMETER("friction.breakaway_ratio", "1", EXC_MACHINE_HYDRAULICS_FRICTION_BREAKAWAY_RATIO, FMU_BETWEEN(1.0, 3.0), friction.breakaway_ratio, "breakaway over Coulomb force"),
    [VR_FRICTION_STRIBECK] = PARAMETER("friction.stribeck_velocity", "m/s", EXC_MACHINE_HYDRAULICS_FRICTION_STRIBECK_VELOCITY, FMU_BETWEEN(1e-3, 0.1), friction.stribeck_velocity, "speed over which breakaway falls to Coulomb"),
    [VR_FRICTION_VISCOUS] = PARAMETER("friction.viscous", "N.s/m", EXC_MACHINE_HYDRAULICS_FRICTION_VISCOUS, FMU_BETWEEN(0.0, 5e4), friction.viscous, "viscous friction per cylinder"),
    [VR_FRICTION_SMOOTHING] = PARAMETER("friction.smoothing_velocity", "m/s", EXC_MACHINE_HYDRAULICS_FRICTION_SMOOTHING_VELOCITY, FMU_BETWEEN(1e-4, 1e-2), friction.smoothing_velocity, "below this speed friction goes linearly through zero"),
    [VR_FRICTION_MAX_DAMPING] = PARAMETER("friction.max_damping", "N.s/m", EXC_MACHINE_MECHANICS_FRICTION_MAX_DAMPING, FMU_BETWEEN(1e5, 1e7), friction.max_damping, "near zero speed a seal acts at most this stiffly (per cylinder)"),
    [VR_STOP_K_BOOM] = CALCULATED("boom.end_stop_stiffness", "N/m", stop[EXC_BOOM].stiffness, STOP_STIFFNESS_DESCRIPTION),
    [VR_STOP_K_ARM] = CALCULATED("arm.end_stop_stiffness", "N/m", stop[EXC_ARM].stiffness, STOP_STIFFNESS_DESCRIPTION),
    [VR_STOP_K_TELE] = CALCULATED("tele.end_stop_stiffness", "N/m", stop[EXC_TELE].stiffness, STOP_STIFFNESS_DESCRIPTION),
    [VR_STOP_K_BUCKET] = CALCULATED("bucket.end_stop_stiffness", "N/m", stop[EXC_BUCKET].stiffness, STOP_STIFFNESS_DESCRIPTION),
    [VR_STOP_C_BOOM] = PARAMETER("boom.end_stop_damping_ratio", "1", EXC_MACHINE_MECHANICS_END_STOP_DAMPING_RATIO, FMU_BETWEEN(0.0, 2.0), stop[EXC_BOOM].damping_ratio, "end stop damping, fraction of critical for the driven mass"),
    [VR_STOP_C_ARM] = PARAMETER("arm.end_stop_damping_ratio", "1", EXC_MACHINE_MECHANICS_END_STOP_DAMPING_RATIO, FMU_BETWEEN(0.0, 2.0), stop[EXC_ARM].damping_ratio, "end stop damping, fraction of critical for the driven mass"),
    [VR_STOP_C_TELE] = PARAMETER("tele.end_stop_damping_ratio", "1", EXC_MACHINE_MECHANICS_END_STOP_DAMPING_RATIO, FMU_BETWEEN(0.0, 2.0), stop[EXC_TELE].damping_ratio, "end stop damping, fraction of critical for the driven mass"),
    [VR_STOP_C_BUCKET] = PARAMETER("bucket.end_stop_damping_ratio", "1", EXC_MACHINE_MECHANICS_END_STOP_DAMPING_RATIO, FMU_BETWEEN(0.0, 2.0), stop[EXC_BUCKET].damping_ratio, "end stop damping, fraction of critical for the driven mass"),
    [VR_SOIL_DENSITY] = PARAMETER("soil.density", "kg/m3", EXC_MACHINE_SOIL_DENSITY, FMU_BETWEEN(1000.0, 2400.0), soil.density, "soil bulk density"),
    [VR_SOIL_COHESION] = PARAMETER("soil.cohesion", "Pa", EXC_MACHINE_SOIL_COHESION, FMU_BETWEEN(0.0, 1.5e5), soil.cohesion, "soil cohesion"),
    [VR_SOIL_FRICTION] = PARAMETER("soil.friction_angle", "rad", EXC_MACHINE_SOIL_FRICTION_ANGLE_DEG * DEG, FMU_BETWEEN(0.0, 0.8), soil.friction_angle, "internal friction angle"),
    [VR_SOIL_METAL_FRICTION] = PARAMETER("soil.metal_friction_angle", "rad", EXC_MACHINE_SOIL_SOIL_METAL_FRICTION_DEG * DEG, FMU_BETWEEN(0.0, 0.7), soil.metal_friction, "soil-tool friction angle"),
    [VR_SOIL_ADHESION] = PARAMETER("soil.adhesion", "Pa", EXC_MACHINE_SOIL_ADHESION, FMU_BETWEEN(0.0, 1e5), soil.adhesion, "soil-tool adhesion"),
    [VR_SOIL_SURCHARGE] = PARAMETER("soil.surcharge", "Pa", EXC_MACHINE_SOIL_SURCHARGE, FMU_BETWEEN(0.0, 5e4), soil.surcharge, "surcharge pressure on the surface"),
    [VR_SOIL_WIDTH] = PARAMETER("soil.cutting_width", "m", EXC_MACHINE_BODIES_BUCKET_WIDTH, FMU_BETWEEN(0.2, 2.0), soil.width, "cutting width (the bucket's)"),
    [VR_SOIL_MAX_DAMPING] = PARAMETER("soil.max_damping", "N.s/m", EXC_MACHINE_MECHANICS_SOIL_MAX_DAMPING, FMU_BETWEEN(2e4, 2e6), soil.max_damping, "the soil acts at most this stiffly below the smoothing speed"),
    [VR_SOIL_SMOOTHING] = PARAMETER("soil.smoothing_velocity", "m/s", EXC_MACHINE_MECHANICS_SOIL_SMOOTHING_VELOCITY, FMU_BETWEEN(1e-3, 0.1), soil.smoothing_velocity, "the soil force fades in over this tip speed"),
#define PROFILE(i)                                                                                               \
    [VR_PROFILE_X0 + i] = PARAMETER("soil.profile_x[" #i "]", "m", 0.0, FMU_BETWEEN(-20.0, 20.0), soil.profile_x[i],               \
                                    "ground profile point, world x (a point not right of the one before ends the profile)"), \
    [VR_PROFILE_Z0 + i] = PARAMETER("soil.profile_z[" #i "]", "m", EXC_MACHINE_SOIL_GROUND_HEIGHT, FMU_BETWEEN(-10.0, 10.0), soil.profile_z[i], \
                                    "ground profile point, height")
    PROFILE(0), PROFILE(1), PROFILE(2), PROFILE(3), PROFILE(4), PROFILE(5), PROFILE(6), PROFILE(7),
    [VR_INITIAL_SWING] = PARAMETER("initial.swing_angle", "rad", 0.0, FMU_BETWEEN(-PI, PI), initial[EXC_SWING], "initial upper-frame angle"),
    [VR_INITIAL_BOOM] = PARAMETER("initial.boom.length", "m", EXC_MACHINE_CYLINDERS_BOOM_LMIN + 0.5 * EXC_MACHINE_CYLINDERS_BOOM_STROKE, STROKE(BOOM), initial[EXC_BOOM], "initial boom cylinder length"),
    [VR_INITIAL_ARM] = PARAMETER("initial.arm.length", "m", EXC_MACHINE_CYLINDERS_ARM_LMIN + 0.5 * EXC_MACHINE_CYLINDERS_ARM_STROKE, STROKE(ARM), initial[EXC_ARM], "initial arm cylinder length"),
    [VR_INITIAL_TELE] = PARAMETER("initial.tele.length", "m", EXC_MACHINE_CYLINDERS_TELE_LMIN, STROKE(TELE), initial[EXC_TELE], "initial telescopic cylinder length"),
    [VR_INITIAL_BUCKET] = PARAMETER("initial.bucket.length", "m", EXC_MACHINE_CYLINDERS_BUCKET_LMIN + 0.5 * EXC_MACHINE_CYLINDERS_BUCKET_STROKE, STROKE(BUCKET), initial[EXC_BUCKET], "initial bucket cylinder length"),
    [VR_INITIAL_PAYLOAD] = PARAMETER("initial.payload", "kg", 0.0, FMU_BETWEEN(0.0, 3600.0), initial_payload, "soil in the bucket at the start"),
    [VR_TANK_PRESSURE] = PARAMETER("hydraulics.tank_pressure", "Pa", EXC_MACHINE_HYDRAULICS_TANK_PRESSURE_BAR * BAR, TANK_PRESSURE_RANGE, tank_pressure, "pressure at which a chamber adds no seal friction"),
    [VR_TOLERANCE] = PARAMETER("solver.relative_tolerance", "1", EXC_MACHINE_MECHANICS_SOLVER_RELATIVE_TOLERANCE, FMU_BETWEEN(1e-14, 1e-2), tolerance, "largest relative tolerance of the integrator"),
    [VR_MAX_STEP] = PARAMETER("solver.max_step", "s", EXC_MACHINE_MECHANICS_SOLVER_MAX_STEP, FMU_BETWEEN(1e-5, 1e-2), max_step, "largest integrator step"),
    [VR_METHOD] = {"solver.method", "integrator: 0 Bogacki-Shampine 3(2), 1 Dormand-Prince 5(4) (both explicit, "
                   "with step control)", NULL, FMU_INTEGER, FMU_PARAMETER, FMU_FIXED, FMU_EXACT,
                   EXC_MACHINE_MECHANICS_SOLVER_METHOD, FMU_BETWEEN(0.0, 1.0), 0.0, offsetof(mechanics, method), NULL,
                   NULL, NULL},
    [VR_ACCEPTED_STEPS] = COUNTER("solver.accepted_steps", accepted_steps, "integrator steps taken (Co-Simulation)"),
    [VR_REJECTED_STEPS] = COUNTER("solver.rejected_steps", rejected_steps, "integrator steps rejected by the error control"),
    [VR_EVALUATIONS] = COUNTER("solver.evaluations", evaluations, "evaluations of the equations of motion"),
    [VR_COUNT_BOOM] = COUNT_PARAMETER("boom.count", BOOM, "boom cylinders in parallel (seal friction, end stop)"),
    [VR_COUNT_ARM] = COUNT_PARAMETER("arm.count", ARM, "arm cylinders in parallel (seal friction, end stop)"),
    [VR_COUNT_TELE] = COUNT_PARAMETER("tele.count", TELE, "telescopic cylinders in parallel (seal friction, end stop)"),
    [VR_COUNT_BUCKET] = COUNT_PARAMETER("bucket.count", BUCKET, "bucket cylinders in parallel (seal friction, end stop)"),
    [VR_BORE_BOOM] = PARAMETER("boom.bore", "m", EXC_MACHINE_CYLINDERS_BOOM_BORE, BORE_RANGE, bore[EXC_BOOM], "boom piston diameter (end stop)"),
    [VR_BORE_ARM] = PARAMETER("arm.bore", "m", EXC_MACHINE_CYLINDERS_ARM_BORE, BORE_RANGE, bore[EXC_ARM], "arm piston diameter (end stop)"),
    [VR_BORE_TELE] = PARAMETER("tele.bore", "m", EXC_MACHINE_CYLINDERS_TELE_BORE, BORE_RANGE, bore[EXC_TELE], "telescopic piston diameter (end stop)"),
    [VR_BORE_BUCKET] = PARAMETER("bucket.bore", "m", EXC_MACHINE_CYLINDERS_BUCKET_BORE, BORE_RANGE, bore[EXC_BUCKET], "bucket piston diameter (end stop)"),
    [VR_RELIEF_PRESSURE] = PARAMETER("pump.relief_pressure", "Pa", EXC_MACHINE_HYDRAULICS_RELIEF_PRESSURE_BAR * BAR, RELIEF_PRESSURE_RANGE, relief_pressure, "main relief setting, absolute: on all cap sides the largest cylinder force (end stop)"),
    [VR_STOP_PENETRATION] = PARAMETER("end_stop.penetration", "m", EXC_MACHINE_MECHANICS_END_STOP_PENETRATION, FMU_BETWEEN(1e-3, 5e-3), end_stop_penetration, "how far an end stop yields to the largest cylinder force"),
    [VR_HOLDING_BOOM] = CALCULATED("boom.holding_force", "N", holding[EXC_BOOM], HOLDING_DESCRIPTION),
    [VR_HOLDING_ARM] = CALCULATED("arm.holding_force", "N", holding[EXC_ARM], HOLDING_DESCRIPTION),
    [VR_HOLDING_TELE] = CALCULATED("tele.holding_force", "N", holding[EXC_TELE], HOLDING_DESCRIPTION),
    [VR_HOLDING_BUCKET] = CALCULATED("bucket.holding_force", "N", holding[EXC_BUCKET], HOLDING_DESCRIPTION),
    [VR_HOLDING_SWING] = CALCULATED("swing.holding_torque", "N.m", holding[EXC_SWING], "swing torque that holds the initial pose at rest (0 on level ground)"),
};

/* Higher-order coupling (fmu_model.h, fmu_time_derivative): the hydraulic inputs ramp (equations()),
 * and the outputs the hydraulics take give their exact rates from the state's: the angle's and the
 * lengths' are the speed and velocity outputs, theirs the accelerations (actuator_accelerations). */
#define RATE(vr, member) {vr, offsetof(mechanics, member)}
static const fmu_time_derivative input_derivatives[] = {
    RATE(VR_FORCE_BOOM, force_rate[EXC_BOOM]), RATE(VR_FORCE_ARM, force_rate[EXC_ARM]),
    RATE(VR_FORCE_TELE, force_rate[EXC_TELE]), RATE(VR_FORCE_BUCKET, force_rate[EXC_BUCKET]),
    RATE(VR_SWING_TORQUE, swing_torque_rate),
    RATE(VR_PA_BOOM, pressure_cap_rate[EXC_BOOM]), RATE(VR_PA_ARM, pressure_cap_rate[EXC_ARM]),
    RATE(VR_PA_TELE, pressure_cap_rate[EXC_TELE]), RATE(VR_PA_BUCKET, pressure_cap_rate[EXC_BUCKET]),
    RATE(VR_PB_BOOM, pressure_rod_rate[EXC_BOOM]), RATE(VR_PB_ARM, pressure_rod_rate[EXC_ARM]),
    RATE(VR_PB_TELE, pressure_rod_rate[EXC_TELE]), RATE(VR_PB_BUCKET, pressure_rod_rate[EXC_BUCKET]),
};
static const fmu_time_derivative output_derivatives[] = {
    RATE(VR_SWING_ANGLE, actuator_rate[EXC_SWING]), RATE(VR_LENGTH_BOOM, actuator_rate[EXC_BOOM]),
    RATE(VR_LENGTH_ARM, actuator_rate[EXC_ARM]), RATE(VR_LENGTH_TELE, actuator_rate[EXC_TELE]),
    RATE(VR_LENGTH_BUCKET, actuator_rate[EXC_BUCKET]),
    RATE(VR_SWING_SPEED, actuator_acceleration[EXC_SWING]),
    RATE(VR_VELOCITY_BOOM, actuator_acceleration[EXC_BOOM]),
    RATE(VR_VELOCITY_ARM, actuator_acceleration[EXC_ARM]),
    RATE(VR_VELOCITY_TELE, actuator_acceleration[EXC_TELE]),
    RATE(VR_VELOCITY_BUCKET, actuator_acceleration[EXC_BUCKET]),
};
#undef RATE

const fmu_model fmu_model_definition = {
    .identifier = "Mechanics",
    .description = "Multibody attachment of a telescopic excavator: swing, boom, arm, telescopic arm, bucket "
                   "four-bar, seal friction, end stops and soil cutting (FEE/McKyes); directional derivatives "
                   "exact by the inputs, by central difference quotients inside the FMU for the states' effect "
                   "on the accelerations (documentation: fmus/mechanics/README.md)",
    .version = "0.1.0",
    .variables = variables,
    .variable_count = VR_COUNT,
    .data_size = sizeof(mechanics),
    .data_version = 5,
    .default_experiment = {0.0, 10.0, 1e-6, 1e-3},
    .reset = reset,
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
