/* Equations of motion of the excavator's attachment in the paper's joint coordinates,
 * M(q) qdd + C(q, qd) qd + g(q) = tau (model: fmus/mechanics/README.md). Pure functions over a
 * parameter struct; no globals, no allocation. */
#ifndef EXC_ATTACHMENT_H
#define EXC_ATTACHMENT_H

#include "kinematics.h"

#if defined(EXC_MECHANICS_SHARED)
#define MECH_API __attribute__((visibility("default")))
#else
#define MECH_API
#endif

typedef struct {
    double mass;    /* kg */
    exc_vec2 com;   /* centre of mass in the body's frame, m */
    double inertia; /* about the centre of mass, normal to the attachment plane, kg m^2 */
} mech_body;

typedef struct {
    exc_geometry geometry;
    double gravity;       /* m/s^2 */
    double upper_inertia; /* upper frame about the swing axis, kg m^2 */
    mech_body boom, outer_arm, inner_arm, bucket;
    double rocker_mass, link_mass;
    double cylinder_mass[EXC_NACT]; /* all cylinders of that function together; swing unused */
    exc_vec2 payload_com;           /* in the bucket frame */
} mech_params;

typedef struct {
    double mass_matrix[EXC_NQ][EXC_NQ];
    double coriolis[EXC_NQ];         /* C(q, qd) qd: Coriolis and centrifugal */
    double gravity[EXC_NQ];          /* g(q) = dV/dq */
    double tip_jacobian[2][EXC_NQ];  /* d(tip r, tip z)/dq in the attachment plane */
    double tip[2];                   /* tip (r, z) in the attachment plane */
    double tip_pitch, tip_pitch_cos, tip_pitch_sin;
    double actuator[EXC_NACT];       /* swing angle and cylinder lengths */
    double actuator_derivative[EXC_NACT]; /* d actuator_i / d q_i */
    double actuator_curvature[EXC_NACT];  /* d^2 actuator_i / d q_i^2 */
    double kinetic, potential;       /* J */
} mech_terms;

/* The machine compiled in from scenarios/machine.toml. */
MECH_API int mech_params_default(mech_params *p, exc_violation *why);

/* The terms of the equations of motion at (q, qd) with the payload's mass in the bucket. Returns
 * EXC_OK or EXC_QTY_FOURBAR (theta4 where the bucket linkage cannot be assembled). */
MECH_API int mech_equations(const mech_params *p, double payload_mass, const double q[EXC_NQ],
                            const double qd[EXC_NQ], mech_terms *out);

/* Flat-array form for the Python tests: M row-major 25, then coriolis 5, gravity 5, tip Jacobian 10,
 * kinetic and potential energy: 47 doubles. */
MECH_API size_t mech_params_size(void);
MECH_API int mech_equations_flat(const mech_params *p, double payload_mass, const double *q, const double *qd,
                                 double *out);

#endif
