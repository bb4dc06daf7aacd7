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
 * Returns the pressure factor dp / (dp^2 + dp_t^2)^(1/4) (sqrt(Pa)) and its slope, finite at dp = 0. */
static double orifice_root(double dp, double transition, double *slope)
{
    const double s = dp * dp + transition * transition;
    const double quarter_power = sqrt(sqrt(s));
    *slope = (1.0 - 0.5 * dp * dp / s) / quarter_power;
    return dp / quarter_power;
}

/* The same law through a check valve: no flow against the drop. */
static double check_orifice_root(double dp, double transition, double *slope)
{
    if (dp <= 0.0) {
        *slope = 0.0;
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

/* How far the section's LS pick-up passes its load pressure to the LS line: it opens over the
 * overlap stroke, before the metering edge does, so the LS signal (and the pump pressure) rises
 * as the lever leaves neutral and is continuous in the spool position. */
static double ls_pickup(double spool, double overlap)
{
    if (overlap <= 0.0) {
        return spool != 0.0 ? 1.0 : 0.0;
    }
    return fmin(fabs(spool) / overlap, 1.0);
}

/* Pressure build-up in a volume (Merritt, Hydraulic Control Systems, eq. 3-5):
 *     dp/dt = beta / V * Q_net.
 * Anti-cavitation, second line of defence: below tank pressure a chamber being emptied releases
 * gas and vapour, so its stiffness falls with the absolute pressure (beta p / p_tank) and the
 * pressure approaches the vapour level (taken as 0: oil's is a few hundred Pa) without crossing
 * it. Returns the compliance factor phi in dp/dt = beta / V * phi * Q_net and d(phi)/dp. */
static double cavitation_factor(double pressure, double net_flow, double tank, double *slope)
{
    *slope = 0.0;
    if (net_flow >= 0.0 || pressure >= tank) {
        return 1.0;
    }
    if (pressure <= 0.0) {
        return 0.0;
    }
    *slope = 1.0 / tank;
    return pressure / tank;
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

void hydraulic_rates(const hydraulic_parameters *p, const hydraulic_inputs *u, double elapsed,
                     const double x[STATE_COUNT], double dxdt[STATE_COUNT], hydraulic_outputs *out,
                     stiff_jacobian *jacobian)
{
    /* Net flow into each volume (the chambers and the pump line, indexed by their pressure state)
     * and, for the Jacobian, its slope with respect to every stiff state. */
    enum { VOLUMES = X_PUMP_PRESSURE + 1 };
    double flow[VOLUMES], volume[VOLUMES];
    double slope[VOLUMES][STIFF_STATE_COUNT];
    double opening[SECTION_COUNT], conductance[SECTION_COUNT];
    int fed[SECTION_COUNT], drained[SECTION_COUNT];
    const int want_slopes = jacobian != NULL;
    const double tank = p->tank_pressure;
    const double transition = p->laminar_transition;
    const double root_2_over_rho = sqrt(2.0 / p->density);
    const double relief_gradient = p->pump_max_flow / p->relief_override;
    const double omega = p->spool_frequency;
    double ls = tank, ls_weight = 0.0, throttling = 0.0;
    double root, root_slope, metering_slope_sum = 0.0, delivered = 0.0;
    int lead = -1; /* the chamber whose pressure is the LS signal (-1: none above tank) */
    int s, c, i, k;

    memset(flow, 0, sizeof flow);
    if (want_slopes) {
        memset(slope, 0, sizeof slope);
    }
#define SLOPE(row, column, value)                                                                   \
    do {                                                                                            \
        if (want_slopes) {                                                                          \
            slope[row][column] += (value);                                                          \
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
        conductance[s] = p->discharge_coefficient * p->metering_area[s] * root_2_over_rho;
        fed[s] = CHAMBER(s, spool >= 0.0 ? SIDE_A : SIDE_B);
        drained[s] = CHAMBER(s, spool >= 0.0 ? SIDE_B : SIDE_A);
        /* LS signal: the highest load pressure among the sections that pick theirs up. */
        pickup = ls_pickup(spool, p->spool_overlap);
        load = tank + pickup * (x[fed[s]] - tank);
        if (load > ls) {
            ls = load;
            ls_weight = pickup;
            lead = fed[s];
        }
    }

    /* Meter-in, post-compensated (LUDV): Q_i = Cd A_i sqrt(2 (p_pump - p_LS) / rho), one drop for
     * all sections; the compensator doubles as the load-holding check (no flow back to the pump). */
    root = check_orifice_root(x[X_PUMP_PRESSURE] - ls, transition, &root_slope);
    for (s = 0; s < SECTION_COUNT; s++) {
        const double gain = conductance[s] * fabs(opening[s]);
        const double q = gain * root;
        flow[fed[s]] += q;
        delivered += q;
        metering_slope_sum += gain * root_slope;
        SLOPE(fed[s], X_PUMP_PRESSURE, gain * root_slope);
        if (lead >= 0) {
            SLOPE(fed[s], lead, -gain * root_slope * ls_weight);
        }
        throttling += (x[X_PUMP_PRESSURE] - x[fed[s]]) * q; /* metering edge + compensator */
        if (out != NULL) {
            out->section_flow[s] = q;
        }
    }

    /* Meter-out edges to tank, plain orifices (area = meter-out ratio * meter-in area); below tank
     * pressure they let oil back in from the tank. */
    for (s = 0; s < SECTION_COUNT; s++) {
        const double gain = p->meter_out_area_ratio * conductance[s] * fabs(opening[s]);
        const double q = gain * orifice_root(x[drained[s]] - tank, transition, &root_slope);
        flow[drained[s]] -= q;
        SLOPE(drained[s], drained[s], -gain * root_slope);
        throttling += (x[drained[s]] - tank) * q;
    }

    /* Anti-cavitation (make-up) check valve on every port, from the tank. */
    for (i = 0; i < CHAMBER_COUNT; i++) {
        const double gain = p->discharge_coefficient * p->anti_cavitation_area * root_2_over_rho;
        const double q = gain * check_orifice_root(tank - x[i], transition, &root_slope);
        flow[i] += q;
        SLOPE(i, i, -gain * root_slope);
        throttling += (tank - x[i]) * q;
    }

    /* Cylinders: chamber volumes from the stroke position x = length - L_min (held inputs: the
     * length moves on with the velocity, the velocity with its acceleration), displacement flows A v, port reliefs to tank, and the
     * leakage across the piston, laminar. */
    for (c = 0; c < CYLINDER_COUNT; c++) {
        const cylinder_parameters *cyl = &p->cylinder[c];
        const int a = CHAMBER(CYLINDER_SECTION(c), SIDE_A), b = CHAMBER(CYLINDER_SECTION(c), SIDE_B);
        const double n = cyl->count;
        double cap_area, rod_side_area;
        const double velocity = u->velocity[c] + u->acceleration[c] * elapsed;
        const double travel = (u->velocity[c] + 0.5 * u->acceleration[c] * elapsed) * elapsed;
        const double position = clamp(u->length[c] + travel - cyl->min_length, 0.0, cyl->stroke);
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
        throttling += (x[a] - x[b]) * leak;
        for (k = 0; k < 2; k++) {
            const int port = k == 0 ? a : b;
            const double q = relief_flow(x[port] - p->port_relief_pressure, relief_gradient, transition, &root_slope);
            flow[port] -= q;
            SLOPE(port, port, -root_slope);
            throttling += (x[port] - tank) * q;
        }
        if (out != NULL) {
            out->force[c] = n * ((x[a] - tank) * cap_area - (x[b] - tank) * rod_side_area);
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
        throttling += (x[a] - x[b]) * across;
        if (out != NULL) {
            out->torque = displacement * (x[a] - x[b]);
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
        if (lead >= 0) {
            SLOPE(X_PUMP_PRESSURE, lead, metering_slope_sum * ls_weight);
        }
        throttling += (x[X_PUMP_PRESSURE] - tank) * (q_relief + q_leak);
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
        const double target_root = check_orifice_root(target_drop, transition, &root_slope);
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
            memset((*jacobian)[X_PUMP_FLOW], 0, sizeof (*jacobian)[X_PUMP_FLOW]);
            (*jacobian)[X_PUMP_FLOW][X_PUMP_FLOW] = -1.0 / p->pump_time_constant;
            if (regulating) {
                (*jacobian)[X_PUMP_FLOW][X_PUMP_PRESSURE] = -gain / p->pump_time_constant;
                if (lead >= 0) {
                    (*jacobian)[X_PUMP_FLOW][lead] = command_slope_ls * ls_weight / p->pump_time_constant;
                }
            }
        }
    }

    /* Pressure build-up in every volume (Merritt), with the cavitation limit. */
    for (i = 0; i < VOLUMES; i++) {
        double phi_slope;
        const double stiffness = p->bulk_modulus / volume[i];
        const double phi = cavitation_factor(x[i], flow[i], tank, &phi_slope);
        dxdt[i] = stiffness * phi * flow[i];
        if (want_slopes) {
            for (k = 0; k < STIFF_STATE_COUNT; k++) {
                (*jacobian)[i][k] = stiffness * phi * slope[i][k];
            }
            (*jacobian)[i][i] += stiffness * phi_slope * flow[i];
        }
    }
#undef SLOPE

    /* Energies: hydraulic power drawn from the pump, and the heat of every restriction. */
    dxdt[X_PUMP_ENERGY] = (x[X_PUMP_PRESSURE] - tank) * x[X_PUMP_FLOW];
    dxdt[X_THROTTLING_ENERGY] = throttling;
    if (out != NULL) {
        out->ls_pressure = ls;
        out->pump_power = dxdt[X_PUMP_ENERGY];
        out->throttling_power = throttling;
    }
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
