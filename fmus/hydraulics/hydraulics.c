/* Equations of the excavator hydraulics (data: hydraulics.h; the FMU around them:
 * hydraulics_fmu.c; model and assumptions: README.md in this folder).
 *
 * Circuit: one load-sensing (LS) variable pump feeds five LUDV valve sections in parallel (swing,
 * boom, arm, tele, bucket). Each section is a 4/3 proportional valve with post-compensation; it
 * drives a cylinder (boom: two in parallel) or the swing motor. Pressures are absolute; the tank
 * is vented, so tank pressure is also the ambient that acts on the rod side of the piston.
 *
 * LUDV form: the established ALGEBRAIC one (ideal post-compensators, Bosch Rexroth LUDV
 * principle). Every compensator sits after its metering edge and throttles that edge's outlet to
 * the highest load pressure p_LS, so every open section sees the same metering drop
 * dp_m = p_pump - p_LS and passes Q_i = Cd A_i(spool) sqrt(2 dp_m / rho): the flows follow the
 * openings whatever each section's own load. The pump is dynamic: its regulator holds the pump
 * pressure at p_LS + margin (capped at the main relief setting: pressure cut-off) by commanding
 * the flow the open edges pass there, corrected by the pressure error; the swashplate follows
 * with the displacement controller's time constant, and the pump line volume integrates what
 * goes in and out. So in steady state dp_m is the margin (each section gets its rated flow times
 * its opening), and when the demand exceeds the maximum flow the pump line pressure sags until
 * sum Q_i = Q_max: dp_m < margin, and every section's flow drops by the same ratio
 * sqrt(dp_m / margin) = Q_max / demand.
 *
 * State: 10 port pressures, pump pressure, pump flow (the stiff part), spool positions and rates,
 * and two energies (drawn, throttled). */
#include "hydraulics.h"

#include <math.h>
#include <string.h>

static double clamp(double x, double lo, double hi)
{
    return x < lo ? lo : x > hi ? hi : x;
}

/* Sharp-edged orifice, Q = Cd A sqrt(2 |dp| / rho) sign(dp), with a laminar core below the
 * transition pressure dp_t (Simscape Fluids' orifice regularisation):
 *     Q = Cd A sqrt(2 / rho) dp / (dp^2 + dp_t^2)^(1/4).
 * Returns the pressure factor dp / (dp^2 + dp_t^2)^(1/4) (sqrt(Pa)) and, when slope is not NULL
 * (the rates alone do not need it, and it costs two divisions), its slope, finite at dp = 0. */
static double orifice_root(double dp, double transition, double *slope)
{
    const double s = dp * dp + transition * transition;
    const double quarter_power = sqrt(sqrt(s));
    if (slope != NULL) {
        *slope = (1.0 - 0.5 * dp * dp / s) / quarter_power;
    }
    return dp / quarter_power;
}

/* The same law through a check valve: no flow against the drop. */
static double check_orifice_root(double dp, double transition, double *slope)
{
    if (dp <= 0.0) {
        if (slope != NULL) {
            *slope = 0.0;
        }
        return 0.0;
    }
    return orifice_root(dp, transition, slope);
}

/* Pressure relief valve: shut below its setting, then its flow grows with the gradient G
 * (Q_max / override, the valve's pressure override at full pump flow). The corner is a parabola
 * over `width`, so flow and slope are continuous and the Jacobian stays bounded. */
static double relief_flow(double excess, double gradient, double width, double *slope)
{
    if (excess <= 0.0) {
        *slope = 0.0;
        return 0.0;
    }
    if (excess < width) {
        *slope = gradient * excess / width;
        return 0.5 * gradient * excess * excess / width;
    }
    *slope = gradient;
    return gradient * (excess - 0.5 * width);
}

/* Metering opening from the spool position, signed like the spool: nothing opens within the
 * overlap; beyond it the edge area grows linearly to full at the end of the stroke, and the end
 * stops let it open no further (a spool overshooting its command past +-1 opens nothing more). */
static double metering_opening(double spool, double overlap)
{
    const double opening = clamp((fabs(spool) - overlap) / (1.0 - overlap), 0.0, 1.0);
    return spool < 0.0 ? -opening : opening;
}

/* d|opening|/d(spool): the edge's travel inside its open range, 0 in the overlap and at the stops. */
static double metering_opening_slope(double spool, double overlap)
{
    const double travel = fabs(spool);
    if (travel <= overlap || travel >= 1.0) {
        return 0.0;
    }
    return (spool < 0.0 ? -1.0 : 1.0) / (1.0 - overlap);
}

/* How far the section's LS pick-up passes its load pressure to the LS line: it opens over the
 * overlap stroke, before the metering edge does, so the LS signal (and the pump pressure) rises
 * as the lever leaves neutral and is continuous in the spool position. */
static double ls_pickup(double spool, double overlap)
{
    double pickup;
    if (overlap <= 0.0) {
        return spool != 0.0 ? 1.0 : 0.0;
    }
    pickup = fabs(spool) / overlap;
    return pickup < 1.0 ? pickup : 1.0; /* fmin's value (NaN included) without its call */
}

static double ls_pickup_slope(double spool, double overlap)
{
    if (overlap <= 0.0 || fabs(spool) >= overlap) {
        return 0.0;
    }
    return (spool < 0.0 ? -1.0 : 1.0) / overlap;
}

/* Pressure build-up in a volume (Merritt, Hydraulic Control Systems, eq. 3-5):
 *     dp/dt = beta_e(p) / V * Q_net,
 * with the effective bulk modulus of oil carrying free (entrained) air, as fluid-power tools model
 * cavitation (Merritt, sec. 2.3: 1/beta_e = (V_oil/V) / beta + (V_air/V) / p for isothermal air).
 * Per volume of oil the air takes R p0 / p (Boyle; R: the air's volume fraction at the tank
 * pressure p0, where the oil is vented), so with a = R p0
 *     beta_e(p) = (1 + a/p) / (1/beta + a/p^2) = (p^2 + a p) / (p^2 / beta + a).
 * Above a few bar beta_e is the oil's beta (R = 0.1 %: 99.6 % of it at 50 bar); near the tank
 * pressure the air makes the chamber soft (beta_e ~ p^2 / a: 9e7 Pa at 1 bar, 1/11 of the oil's),
 * and below a it falls as p, so a chamber being emptied approaches zero absolute pressure without
 * crossing it while its air expands into the cavity; the make-up valves refill it from the tank.
 * With a constant bulk modulus instead (the oil's beta down to zero, a chamber below tank pressure
 * made soft only by a factor p / p_tank), a chamber that the load pulls open falls from tens of bar
 * to 1 bar within milliseconds and rebounds as stiffly: the dig cycle's dump rang at 10 Hz between
 * 1 and 90 bar on the bucket's rod side, and the dump's tip path at a 0.5 ms macro step lay 27 mm
 * from the 1 ms run's (0.65 mm with the air; studies/sensitivity.py).
 * Below 1/1000 of a (where only the round-off of an implicit step can bring a pressure) beta_e is
 * held at its value there, so that a pressure that overshot zero still rises with its inflow.
 * Returns beta_e and, when slope is not NULL, d(beta_e)/dp. */
static double effective_bulk_modulus(double pressure, double beta, double air_at_tank, double *slope)
{
    const double floor = 1e-3 * air_at_tank;
    const double p = pressure > floor ? pressure : floor;
    const double numerator = p * p + air_at_tank * p, denominator = p * p / beta + air_at_tank;
    if (slope != NULL) {
        *slope = pressure > floor ? ((2.0 * p + air_at_tank) * denominator - numerator * 2.0 * p / beta)
                                        / (denominator * denominator)
                                  : 0.0;
    }
    return numerator / denominator;
}

#define AREA(diameter) (0.25 * 3.14159265358979323846 * (diameter) * (diameter))

void cylinder_areas(const cylinder_parameters *cyl, double *cap, double *rod_side)
{
    *cap = AREA(cyl->bore);
    *rod_side = AREA(cyl->bore) - AREA(cyl->rod);
}

double frame_displacement(const hydraulic_parameters *p)
{
    return p->gear_ratio * p->motor_displacement;
}

/* The rates, and the partials the integrator (jacobian: the stiff block) or an importer (partials:
 * all of them) asks for; both NULL: the rates alone. */
#if defined(__GNUC__)
#define INLINED __attribute__((always_inline)) inline
#else
#define INLINED inline
#endif

static INLINED void circuit(const hydraulic_parameters *p, const hydraulic_inputs *u, double elapsed,
                           const double x[STATE_COUNT], double dxdt[STATE_COUNT], hydraulic_outputs *out,
                           stiff_jacobian *jacobian, hydraulic_partials *partials)
{
    /* Net flow into each volume (the chambers and the pump line, indexed by their pressure state)
     * and, for the Jacobian, its slope with respect to every known (hydraulics.h, K_*); the rows
     * after the volumes hold the slopes of what is summed besides the flows (throttling power,
     * section flows, LS signal). The integrator needs only the volumes' stiff columns. */
    enum {
        VOLUMES = X_PUMP_PRESSURE + 1,
        ROW_THROTTLING = VOLUMES,
        ROW_SECTION_FLOW,
        ROW_LS = ROW_SECTION_FLOW + SECTION_COUNT,
        SLOPE_ROWS
    };
    double flow[VOLUMES], volume[VOLUMES];
    double slope[SLOPE_ROWS][KNOWN_COUNT];
    double volume_slope[VOLUMES]; /* d(volume)/d(its cylinder's stroke position) */
    int volume_cylinder[VOLUMES]; /* whose length moves the volume (-1: none) */
    double position_slope[CYLINDER_COUNT]; /* d(stroke position)/d(length): 0 outside the stroke */
    double opening[SECTION_COUNT], conductance[SECTION_COUNT], opening_slope[SECTION_COUNT];
    double delivered_spool_slope[SECTION_COUNT], pump_flow_row[KNOWN_COUNT];
    double ls_spool_slope = 0.0; /* d(p_LS)/d(the lead section's spool) */
    int fed[SECTION_COUNT], drained[SECTION_COUNT];
    const int want_all = partials != NULL;
    const int want_slopes = jacobian != NULL || want_all;
    const double tank = p->tank_pressure;
    const double transition = p->laminar_transition;
    const double root_2_over_rho = sqrt(2.0 / p->density);
    const double relief_gradient = p->pump_max_flow / p->relief_override;
    const double omega = p->spool_frequency;
    const double air_at_tank = p->air_fraction * tank; /* a = R p0 */
    double ls = tank, ls_weight = 0.0, throttling = 0.0;
    /* the orifices' slopes, computed only for the partials (0 in the rates alone) */
    double root, root_slope = 0.0, metering_slope_sum = 0.0, delivered = 0.0;
    double *const orifice_slope = want_slopes ? &root_slope : NULL;
    int lead = -1;         /* the chamber whose pressure is the LS signal (-1: none above tank) */
    int lead_section = -1; /* and its section */
    int s, c, i, k;

    memset(flow, 0, sizeof flow);
    if (want_slopes) {
        memset(slope, 0, (want_all ? SLOPE_ROWS : VOLUMES) * sizeof slope[0]);
        memset(pump_flow_row, 0, sizeof pump_flow_row);
        for (i = 0; i < VOLUMES; i++) {
            volume_slope[i] = 0.0;
            volume_cylinder[i] = -1;
        }
    }
#define SLOPE(row, column, value)                                                                   \
    do {                                                                                            \
        if (want_all || (want_slopes && (int)(row) < (int)VOLUMES && (int)(column) < (int)STIFF_STATE_COUNT)) { \
            slope[row][column] += (value);                                                          \
        }                                                                                           \
    } while (0)
/* factor * d(p_LS): through the lead chamber's pressure and the lead section's pick-up */
#define SLOPE_LS(row, factor)                                                                       \
    do {                                                                                            \
        if (lead >= 0) {                                                                            \
            SLOPE(row, lead, (factor) * ls_weight);                                                 \
            SLOPE(row, X_SPOOL + lead_section, (factor) * ls_spool_slope);                          \
        }                                                                                           \
    } while (0)

    /* Spool: second-order lag of the command, s'' = w^2 (u - s) - 2 zeta w s'. */
    for (s = 0; s < SECTION_COUNT; s++) {
        const double spool = x[X_SPOOL + s], spool_rate = x[X_SPOOL_RATE + s];
        double load, pickup;
        dxdt[X_SPOOL + s] = spool_rate;
        dxdt[X_SPOOL_RATE + s] =
            omega * omega * (clamp(u->command[s], -1.0, 1.0) - spool) - 2.0 * p->spool_damping * omega * spool_rate;
        opening[s] = metering_opening(spool, p->spool_overlap);
        opening_slope[s] = want_slopes ? metering_opening_slope(spool, p->spool_overlap) : 0.0;
        conductance[s] = p->discharge_coefficient * p->metering_area[s] * root_2_over_rho;
        fed[s] = CHAMBER(s, spool >= 0.0 ? SIDE_A : SIDE_B);
        drained[s] = CHAMBER(s, spool >= 0.0 ? SIDE_B : SIDE_A);
        /* LS signal: the highest load pressure among the sections that pick theirs up. */
        pickup = ls_pickup(spool, p->spool_overlap);
        load = tank + pickup * (x[fed[s]] - tank);
        if (load > ls) {
            ls = load;
            ls_weight = pickup;
            ls_spool_slope = want_slopes ? ls_pickup_slope(spool, p->spool_overlap) * (x[fed[s]] - tank) : 0.0;
            lead = fed[s];
            lead_section = s;
        }
    }
    SLOPE_LS(ROW_LS, 1.0);

    /* Meter-in, post-compensated (LUDV): Q_i = Cd A_i sqrt(2 (p_pump - p_LS) / rho), one drop for
     * all sections; the compensator doubles as the load-holding check (no flow back to the pump). */
    root = check_orifice_root(x[X_PUMP_PRESSURE] - ls, transition, orifice_slope);
    for (s = 0; s < SECTION_COUNT; s++) {
        const double gain = conductance[s] * fabs(opening[s]);
        const double q = gain * root;
        const double q_spool = conductance[s] * opening_slope[s] * root; /* dq/d(own spool) */
        const double drop = x[X_PUMP_PRESSURE] - x[fed[s]];
        flow[fed[s]] += q;
        delivered += q;
        metering_slope_sum += gain * root_slope;
        delivered_spool_slope[s] = q_spool;
        SLOPE(fed[s], X_PUMP_PRESSURE, gain * root_slope);
        SLOPE_LS(fed[s], -gain * root_slope);
        SLOPE(fed[s], X_SPOOL + s, q_spool);
        SLOPE(ROW_SECTION_FLOW + s, X_PUMP_PRESSURE, gain * root_slope);
        SLOPE_LS(ROW_SECTION_FLOW + s, -gain * root_slope);
        SLOPE(ROW_SECTION_FLOW + s, X_SPOOL + s, q_spool);
        throttling += drop * q; /* metering edge + compensator */
        SLOPE(ROW_THROTTLING, X_PUMP_PRESSURE, q + drop * gain * root_slope);
        SLOPE(ROW_THROTTLING, fed[s], -q);
        SLOPE_LS(ROW_THROTTLING, -drop * gain * root_slope);
        SLOPE(ROW_THROTTLING, X_SPOOL + s, drop * q_spool);
        if (out != NULL) {
            out->section_flow[s] = q;
        }
    }

    /* Meter-out edges to tank, plain orifices (area = meter-out ratio * meter-in area); below tank
     * pressure they let oil back in from the tank. */
    for (s = 0; s < SECTION_COUNT; s++) {
        const double gain = p->meter_out_area_ratio * conductance[s] * fabs(opening[s]);
        const double drop = x[drained[s]] - tank;
        const double outlet_root = orifice_root(drop, transition, orifice_slope);
        const double q = gain * outlet_root;
        const double q_spool = p->meter_out_area_ratio * conductance[s] * opening_slope[s] * outlet_root;
        flow[drained[s]] -= q;
        SLOPE(drained[s], drained[s], -gain * root_slope);
        SLOPE(drained[s], X_SPOOL + s, -q_spool);
        throttling += drop * q;
        SLOPE(ROW_THROTTLING, drained[s], q + drop * gain * root_slope);
        SLOPE(ROW_THROTTLING, X_SPOOL + s, drop * q_spool);
    }

    /* Anti-cavitation (make-up) check valve on every port, from the tank. */
    for (i = 0; i < CHAMBER_COUNT; i++) {
        const double gain = p->discharge_coefficient * p->anti_cavitation_area * root_2_over_rho;
        const double q = gain * check_orifice_root(tank - x[i], transition, orifice_slope);
        flow[i] += q;
        SLOPE(i, i, -gain * root_slope);
        throttling += (tank - x[i]) * q;
        SLOPE(ROW_THROTTLING, i, -q - (tank - x[i]) * gain * root_slope);
    }

    /* Cylinders: chamber volumes from the stroke position x = length - L_min (held inputs: the
     * length moves on with the velocity, the velocity with its acceleration), displacement flows
     * A v, port reliefs to tank, and the leakage across the piston, laminar. */
    for (c = 0; c < CYLINDER_COUNT; c++) {
        const cylinder_parameters *cyl = &p->cylinder[c];
        const int a = CHAMBER(CYLINDER_SECTION(c), SIDE_A), b = CHAMBER(CYLINDER_SECTION(c), SIDE_B);
        const double n = cyl->count;
        double cap_area, rod_side_area;
        const double velocity = u->velocity[c] + u->acceleration[c] * elapsed;
        const double travel = u->length[c] + (u->velocity[c] + 0.5 * u->acceleration[c] * elapsed) * elapsed
                              - cyl->min_length;
        const double position = clamp(travel, 0.0, cyl->stroke);
        const double leak = n * cyl->leakage * (x[a] - x[b]);
        cylinder_areas(cyl, &cap_area, &rod_side_area);
        volume[a] = n * (cyl->dead_volume + cap_area * position);
        volume[b] = n * (cyl->dead_volume + rod_side_area * (cyl->stroke - position));
        flow[a] -= n * cap_area * velocity + leak;
        flow[b] += n * rod_side_area * velocity + leak;
        SLOPE(a, a, -n * cyl->leakage);
        SLOPE(a, b, n * cyl->leakage);
        SLOPE(b, a, n * cyl->leakage);
        SLOPE(b, b, -n * cyl->leakage);
        SLOPE(a, K_VELOCITY + c, -n * cap_area);
        SLOPE(b, K_VELOCITY + c, n * rod_side_area);
        if (want_all) {
            position_slope[c] = travel > 0.0 && travel < cyl->stroke ? 1.0 : 0.0;
            volume_slope[a] = n * cap_area;
            volume_slope[b] = -n * rod_side_area;
            volume_cylinder[a] = volume_cylinder[b] = c;
        }
        throttling += (x[a] - x[b]) * leak;
        SLOPE(ROW_THROTTLING, a, 2.0 * leak);
        SLOPE(ROW_THROTTLING, b, -2.0 * leak);
        for (k = 0; k < 2; k++) {
            const int port = k == 0 ? a : b;
            const double q = relief_flow(x[port] - p->port_relief_pressure, relief_gradient, transition, &root_slope);
            flow[port] -= q;
            SLOPE(port, port, -root_slope);
            throttling += (x[port] - tank) * q;
            SLOPE(ROW_THROTTLING, port, q + (x[port] - tank) * root_slope);
        }
        if (out != NULL) {
            out->force[c] = n * ((x[a] - tank) * cap_area - (x[b] - tank) * rod_side_area);
        }
        if (want_all) {
            memset(partials->force[c], 0, sizeof partials->force[c]);
            partials->force[c][a] = n * cap_area;
            partials->force[c][b] = -n * rod_side_area;
        }
    }

    /* Swing motor: ideal displacement D (per radian of its shaft) behind the gear, so its flow is
     * D * ratio * swing speed and its torque on the upper frame ratio * D * (pA - pB); leakage
     * A <-> B laminar; a cross-port relief each way. */
    {
        const int a = CHAMBER(SECTION_SWING, SIDE_A), b = CHAMBER(SECTION_SWING, SIDE_B);
        const double displacement = frame_displacement(p);
        const double q_motor = displacement * (u->swing_speed + u->swing_acceleration * elapsed);
        const double leak = p->motor_leakage * (x[a] - x[b]);
        double slope_ab, slope_ba;
        const double q_ab = relief_flow(x[a] - x[b] - p->cross_relief_pressure, relief_gradient, transition, &slope_ab);
        const double q_ba = relief_flow(x[b] - x[a] - p->cross_relief_pressure, relief_gradient, transition, &slope_ba);
        const double across = leak + q_ab - q_ba; /* A -> B besides the motor */
        const double across_slope = p->motor_leakage + slope_ab + slope_ba;
        volume[a] = p->motor_line_volume;
        volume[b] = p->motor_line_volume;
        flow[a] -= q_motor + across;
        flow[b] += q_motor + across;
        SLOPE(a, a, -across_slope);
        SLOPE(a, b, across_slope);
        SLOPE(b, a, across_slope);
        SLOPE(b, b, -across_slope);
        SLOPE(a, K_SWING_SPEED, -displacement);
        SLOPE(b, K_SWING_SPEED, displacement);
        throttling += (x[a] - x[b]) * across;
        SLOPE(ROW_THROTTLING, a, across + (x[a] - x[b]) * across_slope);
        SLOPE(ROW_THROTTLING, b, -across - (x[a] - x[b]) * across_slope);
        if (out != NULL) {
            out->torque = displacement * (x[a] - x[b]);
        }
        if (want_all) {
            memset(partials->torque, 0, sizeof partials->torque);
            partials->torque[a] = displacement;
            partials->torque[b] = -displacement;
        }
    }

    /* Pump line: the pump's flow in; the sections', the main relief's and the pump's internal
     * leakage (to its case, laminar) out. */
    {
        double relief_slope;
        const double q_relief = relief_flow(x[X_PUMP_PRESSURE] - p->relief_pressure, relief_gradient, transition,
                                            &relief_slope);
        const double q_leak = p->pump_leakage * (x[X_PUMP_PRESSURE] - tank);
        volume[X_PUMP_PRESSURE] = p->pump_line_volume;
        flow[X_PUMP_PRESSURE] = x[X_PUMP_FLOW] - delivered - q_relief - q_leak;
        SLOPE(X_PUMP_PRESSURE, X_PUMP_FLOW, 1.0);
        SLOPE(X_PUMP_PRESSURE, X_PUMP_PRESSURE, -metering_slope_sum - relief_slope - p->pump_leakage);
        SLOPE_LS(X_PUMP_PRESSURE, metering_slope_sum);
        for (s = 0; s < SECTION_COUNT; s++) {
            SLOPE(X_PUMP_PRESSURE, X_SPOOL + s, -delivered_spool_slope[s]);
        }
        throttling += (x[X_PUMP_PRESSURE] - tank) * (q_relief + q_leak);
        SLOPE(ROW_THROTTLING, X_PUMP_PRESSURE,
              q_relief + q_leak + (x[X_PUMP_PRESSURE] - tank) * (relief_slope + p->pump_leakage));
    }

    /* LS pump regulator. Set point: p_LS + margin, capped at the main relief setting (pressure
     * cut-off: in steady state the pump never works against its own relief). Command: the flow
     * the open metering edges pass at the set point plus the pump's leakage there (flow
     * matching), corrected in proportion to the pressure error with the gain V / (beta tau) that
     * would close the error within one displacement time constant; between 0 and Q_max. The
     * swashplate follows with that time constant: tau Q' = Q_command - Q. So the set point holds
     * exactly in steady state (rated flows at the margin, standby at tank + margin), and after
     * the valves shut the pump destrokes and its leakage lets the line down to standby. */
    {
        const double gain = p->pump_line_volume / (p->bulk_modulus * p->pump_time_constant);
        const double target_drop = clamp(p->relief_pressure - ls, 0.0, p->ls_margin);
        const double target_pressure = ls + target_drop;
        const double target_root = check_orifice_root(target_drop, transition, orifice_slope);
        /* d(target_drop)/d(p_LS) is -1 where the cut-off holds the set point at the relief setting */
        const double cut_off = target_drop > 0.0 && target_drop < p->ls_margin;
        const double target_slope = cut_off ? 0.0 : 1.0; /* d(target pressure)/d(p_LS) */
        double demand = 0.0, demand_slope = 0.0;          /* d(demand)/d(p_LS) */
        double command, command_slope_ls;
        for (s = 0; s < SECTION_COUNT; s++) {
            demand += conductance[s] * fabs(opening[s]) * target_root;
            demand_slope -= cut_off ? conductance[s] * fabs(opening[s]) * root_slope : 0.0;
        }
        command = demand + p->pump_leakage * (target_pressure - tank) + gain * (target_pressure - x[X_PUMP_PRESSURE]);
        command_slope_ls = demand_slope + (p->pump_leakage + gain) * target_slope;
        dxdt[X_PUMP_FLOW] = (clamp(command, 0.0, p->pump_max_flow) - x[X_PUMP_FLOW]) / p->pump_time_constant;
        if (want_slopes) {
            const int regulating = command > 0.0 && command < p->pump_max_flow;
            pump_flow_row[X_PUMP_FLOW] = -1.0 / p->pump_time_constant;
            if (regulating) {
                pump_flow_row[X_PUMP_PRESSURE] = -gain / p->pump_time_constant;
                if (lead >= 0) {
                    pump_flow_row[lead] = command_slope_ls * ls_weight / p->pump_time_constant;
                    pump_flow_row[X_SPOOL + lead_section] += command_slope_ls * ls_spool_slope / p->pump_time_constant;
                }
                for (s = 0; s < SECTION_COUNT; s++) { /* the demand follows every opening */
                    pump_flow_row[X_SPOOL + s] += conductance[s] * opening_slope[s] * target_root / p->pump_time_constant;
                }
            }
            if (jacobian != NULL) {
                memcpy((*jacobian)[X_PUMP_FLOW], pump_flow_row, sizeof (*jacobian)[X_PUMP_FLOW]);
            }
            if (want_all) {
                memcpy(partials->rate[X_PUMP_FLOW], pump_flow_row, sizeof partials->rate[X_PUMP_FLOW]);
            }
        }
    }

    /* Pressure build-up in every volume (Merritt), with the oil's effective bulk modulus. */
    for (i = 0; i < VOLUMES; i++) {
        double beta_slope = 0.0;
        const double beta = effective_bulk_modulus(x[i], p->bulk_modulus, air_at_tank,
                                                   want_slopes ? &beta_slope : NULL);
        const double stiffness = beta / volume[i];
        dxdt[i] = stiffness * flow[i];
        if (jacobian != NULL) {
            for (k = 0; k < STIFF_STATE_COUNT; k++) {
                (*jacobian)[i][k] = stiffness * slope[i][k];
            }
            (*jacobian)[i][i] += beta_slope / volume[i] * flow[i];
        }
        if (want_all) {
            double *row = partials->rate[i];
            for (k = 0; k < KNOWN_COUNT; k++) {
                row[k] = stiffness * slope[i][k];
            }
            row[i] += beta_slope / volume[i] * flow[i];
            c = volume_cylinder[i];
            if (c >= 0) { /* the stiffness beta / V follows the stroke position: d/dV = -dxdt / V */
                const double volume_rate = -dxdt[i] / volume[i] * volume_slope[i] * position_slope[c];
                row[K_LENGTH + c] += volume_rate;
                row[K_VELOCITY + c] += volume_rate * elapsed;
            }
        }
    }
#undef SLOPE_LS
#undef SLOPE

    /* Energies: hydraulic power drawn from the pump, and the heat of every restriction. */
    dxdt[X_PUMP_ENERGY] = (x[X_PUMP_PRESSURE] - tank) * x[X_PUMP_FLOW];
    dxdt[X_THROTTLING_ENERGY] = throttling;
    if (out != NULL) {
        out->ls_pressure = ls;
        out->pump_power = dxdt[X_PUMP_ENERGY];
        out->throttling_power = throttling;
    }
    if (want_all) {
        /* the spools: linear; the energies: their powers */
        for (s = 0; s < SECTION_COUNT; s++) {
            double *position_row = partials->rate[X_SPOOL + s], *rate_row = partials->rate[X_SPOOL_RATE + s];
            memset(position_row, 0, sizeof partials->rate[0]);
            memset(rate_row, 0, sizeof partials->rate[0]);
            position_row[X_SPOOL_RATE + s] = 1.0;
            rate_row[X_SPOOL + s] = -omega * omega;
            rate_row[X_SPOOL_RATE + s] = -2.0 * p->spool_damping * omega;
            rate_row[K_COMMAND + s] = fabs(u->command[s]) <= 1.0 ? omega * omega : 0.0;
        }
        memset(partials->pump_power, 0, sizeof partials->pump_power);
        partials->pump_power[X_PUMP_PRESSURE] = x[X_PUMP_FLOW];
        partials->pump_power[X_PUMP_FLOW] = x[X_PUMP_PRESSURE] - tank;
        memcpy(partials->rate[X_PUMP_ENERGY], partials->pump_power, sizeof partials->pump_power);
        memcpy(partials->throttling_power, slope[ROW_THROTTLING], sizeof partials->throttling_power);
        memcpy(partials->rate[X_THROTTLING_ENERGY], slope[ROW_THROTTLING], sizeof partials->throttling_power);
        memcpy(partials->ls_pressure, slope[ROW_LS], sizeof partials->ls_pressure);
        for (s = 0; s < SECTION_COUNT; s++) {
            memcpy(partials->section_flow[s], slope[ROW_SECTION_FLOW + s], sizeof partials->section_flow[s]);
        }
    }
}

void hydraulic_rates(const hydraulic_parameters *p, const hydraulic_inputs *u, double elapsed,
                     const double x[STATE_COUNT], double dxdt[STATE_COUNT], hydraulic_outputs *out,
                     stiff_jacobian *jacobian)
{
    /* the rates alone (the integrator's Newton iterations) in a call of their own, so that the
     * compiler can drop every slope from it */
    if (jacobian == NULL) {
        circuit(p, u, elapsed, x, dxdt, out, NULL, NULL);
    } else {
        circuit(p, u, elapsed, x, dxdt, out, jacobian, NULL);
    }
}

void hydraulic_rates_and_partials(const hydraulic_parameters *p, const hydraulic_inputs *u, double elapsed,
                                  const double x[STATE_COUNT], double dxdt[STATE_COUNT], hydraulic_outputs *out,
                                  hydraulic_partials *partials)
{
    circuit(p, u, elapsed, x, dxdt, out, NULL, partials);
}

/* The force and torque laws of hydraulic_rates differentiated in time (the areas are constant):
 * dF/dt = count (A_cap dpA/dt - A_rod dpB/dt), dT/dt = ratio D (dpA/dt - dpB/dt). */
void hydraulic_output_rates(const hydraulic_parameters *p, const double dxdt[STATE_COUNT],
                            double force_rate[CYLINDER_COUNT], double *torque_rate)
{
    const double *pressure_rate = dxdt + X_CHAMBER;
    int c;
    for (c = 0; c < CYLINDER_COUNT; c++) {
        const cylinder_parameters *cyl = &p->cylinder[c];
        const int a = CHAMBER(CYLINDER_SECTION(c), SIDE_A), b = CHAMBER(CYLINDER_SECTION(c), SIDE_B);
        double cap_area, rod_side_area;
        cylinder_areas(cyl, &cap_area, &rod_side_area);
        force_rate[c] = cyl->count * (pressure_rate[a] * cap_area - pressure_rate[b] * rod_side_area);
    }
    *torque_rate = frame_displacement(p)
                   * (pressure_rate[CHAMBER(SECTION_SWING, SIDE_A)] - pressure_rate[CHAMBER(SECTION_SWING, SIDE_B)]);
}
