/* Forces at the cylinders (seal friction, end stops) and at the bucket (soil cutting): pure
 * functions of the motion, no state. */
#ifndef EXC_CONTACT_H
#define EXC_CONTACT_H

#include "kinematics.h"

/* Seal friction of one cylinder: Stribeck curve plus viscous term, smoothed through zero speed
 * (Simscape's translational friction form). */
typedef struct {
    double coulomb_preload;        /* N */
    double coulomb_pressure_coeff; /* N per Pa of the two chamber pressures (gauge) together */
    double breakaway_ratio;        /* breakaway / Coulomb force */
    double stribeck_velocity;      /* m/s */
    double viscous;                /* N s/m */
    double smoothing_velocity;     /* m/s: below it the friction force goes linearly through zero */
    double max_damping;            /* N s/m: near zero speed the seal acts at most this stiffly */
} friction_params;

/* Friction force on the rod (opposing the velocity), for `count` cylinders in parallel, with the
 * Stribeck factor of that velocity (seal_stribeck: it depends on the velocity alone, so the
 * Mechanics computes it once per state for all the inputs it meets there). */
double seal_friction(const friction_params *f, double velocity, double stribeck, double pressure_sum_gauge,
                     double count);
double seal_stribeck(const friction_params *f, double velocity);
/* Its slope with respect to pressure_sum_gauge (0 up to and at 0, where the Coulomb level starts to grow). */
double seal_friction_pressure_slope(const friction_params *f, double velocity, double pressure_sum_gauge,
                                    double count);

/* End stop at both ends of a stroke (the cylinder's end cushion): a spring-damper that only
 * pushes back out of the stop, damped at a ratio of critical for the mass the cylinder moves. */
typedef struct {
    double stiffness;     /* N/m */
    double damping_ratio; /* 1: critically damped */
} end_stop_params;

/* Force along the cylinder (+ extends) at a length beyond [len_min, len_max]; 0 inside.
 * effective_mass: the mass the cylinder drives, M_jj / (d length / d q_j)^2. */
double end_stop_force(const end_stop_params *s, double length, double velocity, double len_min, double len_max,
                      double effective_mass);

/* Soil: the Fundamental Earthmoving Equation (Reece 1964) with McKyes' (1985) factors for a flat
 * blade, under a piecewise-linear ground surface. */
#define SOIL_PROFILE_POINTS 8
typedef struct {
    double density;            /* kg/m^3 */
    double cohesion;           /* Pa */
    double friction_angle;     /* rad, internal */
    double metal_friction;     /* rad, soil-tool */
    double adhesion;           /* Pa */
    double surcharge;          /* Pa */
    double gravity;            /* m/s^2 */
    double width;              /* m, the bucket's */
    double smoothing_velocity; /* m/s: the force direction follows the edge velocity above it */
    double max_damping;        /* N s/m: below the smoothing speed the soil acts at most this stiffly */
    /* Ground surface z(x) in the attachment plane at swing angle 0 (x radial): linear between the
     * points, flat beyond them. Points with x not increasing end the profile. */
    double profile_x[SOIL_PROFILE_POINTS], profile_z[SOIL_PROFILE_POINTS];
} soil_params;

double ground_height(const soil_params *s, double x);

typedef struct {
    double depth;      /* m below the surface, 0 above */
    double rake;       /* rad, blade from the horizontal */
    double failure;    /* rad, the failure plane angle beta that minimises the force */
    double magnitude;  /* N */
    double force[3];   /* N on the bucket tip, world (x, y, z): against the tip velocity */
} soil_cut;

/* The FEE force at the tip moving with velocity tip_velocity (world frame), the blade running
 * from the tip in the direction blade_up (unit, world x-z plane of the attachment). */
void soil_cutting(const soil_params *s, const double tip[3], const double tip_velocity[3], const double blade_up[3],
                  soil_cut *out);

#endif
