/* Hydraulics of the excavator: five LUDV valve sections fed by one load-sensing pump, four
 * cylinders (boom: two in parallel) and the swing motor. The equations are in hydraulics.c; this
 * header holds their data: parameters, inputs, the state vector and what they give besides the
 * state rates. Plain data only (no pointers), so that an FMU state is a byte copy. */
#ifndef EXC_HYDRAULICS_H
#define EXC_HYDRAULICS_H

/* Valve sections in the contract's actuator order; cylinder c is driven by section c + 1. */
enum { SECTION_SWING, SECTION_BOOM, SECTION_ARM, SECTION_TELE, SECTION_BUCKET, SECTION_COUNT };
#define CYLINDER_COUNT (SECTION_COUNT - 1)
#define CYLINDER_SECTION(c) ((c) + 1)

/* The two working ports of a section: A is a cylinder's cap side and the motor port that turns
 * the upper frame positive; a positive spool position connects P->A and B->T. */
enum { SIDE_A, SIDE_B };
#define CHAMBER_COUNT (2 * SECTION_COUNT)
#define CHAMBER(section, side) (2 * (section) + (side))

/* The state vector. The stiff part (pressures and the pump flow) comes first: it is what the
 * implicit integrator's Newton iteration solves for (see hydraulics_fmu.c). */
enum {
    X_CHAMBER = 0,                           /* CHAMBER(s, side): port pressure, Pa (absolute) */
    X_PUMP_PRESSURE = X_CHAMBER + CHAMBER_COUNT, /* Pa (absolute) */
    X_PUMP_FLOW,                             /* m^3/s: what the swashplate angle delivers */
    STIFF_STATE_COUNT,
    X_SPOOL = STIFF_STATE_COUNT,             /* SECTION_COUNT spool positions, 1 (+-1: full stroke) */
    X_SPOOL_RATE = X_SPOOL + SECTION_COUNT,  /* their rates, 1/s */
    X_PUMP_ENERGY = X_SPOOL_RATE + SECTION_COUNT, /* J drawn from the pump (hydraulic) */
    X_THROTTLING_ENERGY,                     /* J turned into heat at every restriction */
    STATE_COUNT
};

typedef struct {
    int count;          /* cylinders in parallel on the section */
    double bore, rod;   /* m: piston and rod diameters */
    double min_length;  /* m: pin-to-pin length, fully retracted */
    double stroke;      /* m */
    double dead_volume; /* m^3 per chamber and cylinder (hoses, end-of-stroke space) */
    double leakage;     /* m^3/(s Pa): internal, across the piston */
} cylinder_parameters;

typedef struct {
    /* oil and tank */
    double tank_pressure, density, bulk_modulus;
    double air_fraction; /* free air per volume of oil at the tank pressure */
    /* pump */
    double pump_max_flow, relief_pressure, ls_margin, pump_time_constant, pump_line_volume;
    double pump_leakage; /* m^3/(s Pa): internal, to the case */
    /* valve sections */
    double discharge_coefficient, laminar_transition, meter_out_area_ratio;
    double spool_frequency, spool_damping, spool_overlap; /* rad/s, 1, 1 */
    double metering_area[SECTION_COUNT];                   /* m^2: meter-in edge at full stroke */
    double port_relief_pressure, relief_override, anti_cavitation_area;
    cylinder_parameters cylinder[CYLINDER_COUNT];
    /* swing motor */
    double motor_displacement; /* m^3/rad of the motor shaft */
    double gear_ratio;         /* motor turns per upper-frame turn */
    double cross_relief_pressure, motor_line_volume, motor_leakage;
} hydraulic_parameters;

typedef struct {
    double command[SECTION_COUNT];                      /* 1, in [-1, 1] */
    double length[CYLINDER_COUNT], velocity[CYLINDER_COUNT]; /* m, m/s */
    double swing_angle, swing_speed;                    /* rad, rad/s */
    /* the rates of the velocities while the inputs are held (m/s^2, rad/s^2; 0: held constant) */
    double acceleration[CYLINDER_COUNT], swing_acceleration;
} hydraulic_inputs;

/* What the equations give besides the state rates. */
typedef struct {
    double force[CYLINDER_COUNT]; /* N, + pushes out: pressure force of all cylinders of the section */
    double torque;                /* N m on the upper frame */
    double section_flow[SECTION_COUNT]; /* m^3/s from the pump through each section's meter-in edge */
    double ls_pressure;           /* Pa: highest load pressure, as the LS line signals it */
    double pump_power;            /* W: (pump - tank pressure) * pump flow */
    double throttling_power;      /* W: sum of pressure drop * flow over every restriction */
} hydraulic_outputs;

/* The stiff block of the Jacobian, d(rate of stiff state i) / d(stiff state k). */
typedef double stiff_jacobian[STIFF_STATE_COUNT][STIFF_STATE_COUNT];

/* Every partial derivative an implicit solver of the coupled system needs (hydraulic_partials):
 * of the state rates and the outputs with respect to the knowns, the states followed by the
 * inputs in this order. */
enum {
    K_COMMAND = STATE_COUNT,                 /* SECTION_COUNT valve commands */
    K_LENGTH = K_COMMAND + SECTION_COUNT,    /* CYLINDER_COUNT cylinder lengths */
    K_VELOCITY = K_LENGTH + CYLINDER_COUNT,  /* CYLINDER_COUNT cylinder velocities */
    K_SWING_ANGLE = K_VELOCITY + CYLINDER_COUNT,
    K_SWING_SPEED,
    KNOWN_COUNT
};

typedef struct {
    double rate[STATE_COUNT][KNOWN_COUNT];
    double force[CYLINDER_COUNT][KNOWN_COUNT];
    double torque[KNOWN_COUNT];
    double section_flow[SECTION_COUNT][KNOWN_COUNT];
    double ls_pressure[KNOWN_COUNT];
    double pump_power[KNOWN_COUNT];
    double throttling_power[KNOWN_COUNT];
} hydraulic_partials;

/* A cylinder's piston areas, m^2: the cap side and the annulus on the rod side (one cylinder). */
void cylinder_areas(const cylinder_parameters *cyl, double *cap, double *rod_side);

/* The swing motor's displacement per radian of the upper frame, m^3/rad (gear ratio included). */
double frame_displacement(const hydraulic_parameters *p);

/* State rates dxdt (and, when not NULL, the outputs and the stiff Jacobian) at state x, with the
 * inputs held since `elapsed` seconds: the velocities move on with their accelerations, the
 * cylinder lengths with the velocities. */
void hydraulic_rates(const hydraulic_parameters *p, const hydraulic_inputs *u, double elapsed,
                     const double x[STATE_COUNT], double dxdt[STATE_COUNT], hydraulic_outputs *out,
                     stiff_jacobian *jacobian);

/* The same, with every partial derivative (exact, piecewise: at a kink of the circuit, such as a
 * valve edge opening or the LS signal changing section, the slope of the side the state is on). */
void hydraulic_rates_and_partials(const hydraulic_parameters *p, const hydraulic_inputs *u, double elapsed,
                                  const double x[STATE_COUNT], double dxdt[STATE_COUNT], hydraulic_outputs *out,
                                  hydraulic_partials *partials);

/* The time derivatives of the cylinder forces and the motor torque (hydraulic_outputs) from the
 * state rates dxdt of hydraulic_rates. */
void hydraulic_output_rates(const hydraulic_parameters *p, const double dxdt[STATE_COUNT],
                            double force_rate[CYLINDER_COUNT], double *torque_rate);

#endif
