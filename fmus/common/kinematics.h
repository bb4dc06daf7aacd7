/* Kinematic maps of the telescopic excavator: forward and inverse kinematics in the paper's D-H
 * form, the actuator <-> joint maps (boom and arm by the law of cosines, telescopic linear,
 * bucket through the four-bar) with their analytic derivatives, and limit checks.
 *
 * Pure functions over an exc_geometry; no globals, no allocation. Shared by the FMUs and, through
 * ctypes, by the Python side (cosim.kinematics), so planning and simulation run the same code.
 *
 * Vectors, in this order everywhere:
 *   q    joint vector   (theta1 swing, theta2 boom, theta3 arm, a3 arm length, theta4 bucket)
 *   act  actuator vector (swing angle, boom, arm, tele, bucket cylinder lengths pin to pin)
 *   pose tip pose        (x, y, z, pitch) in the world frame; pitch = theta2 + theta3 + theta4
 * Units: m and rad. Frames and signs: scenarios/machine.toml [frames].
 */
#ifndef EXC_KINEMATICS_H
#define EXC_KINEMATICS_H

#include <stddef.h>

#if defined(EXC_KINEMATICS_SHARED)
#define EXC_API __attribute__((visibility("default")))
#else
#define EXC_API
#endif

enum { EXC_Q_THETA1 = 0, EXC_Q_THETA2, EXC_Q_THETA3, EXC_Q_A3, EXC_Q_THETA4, EXC_NQ };
enum { EXC_SWING = 0, EXC_BOOM, EXC_ARM, EXC_TELE, EXC_BUCKET, EXC_NACT };

/* What a map or a check found out of range. Codes 1..5 are the joints in q order, 6..9 the
 * cylinder lengths in act order (boom..bucket); the rest are geometric failures. */
typedef enum {
    EXC_OK = 0,
    EXC_QTY_THETA1 = 1,
    EXC_QTY_THETA2,
    EXC_QTY_THETA3,
    EXC_QTY_A3,
    EXC_QTY_THETA4,
    EXC_QTY_LEN_BOOM,
    EXC_QTY_LEN_ARM,
    EXC_QTY_LEN_TELE,
    EXC_QTY_LEN_BUCKET,
    EXC_QTY_REACH,       /* distance from the boom foot pin C to the bucket pin G */
    EXC_QTY_SWING_AXIS,  /* tip on the swing axis: theta1 undefined */
    EXC_QTY_FOURBAR,     /* bucket four-bar cannot be assembled */
    EXC_QTY_GEOMETRY,    /* inconsistent machine geometry */
    EXC_QTY_COUNT
} exc_quantity;

/* Tolerance of the limit checks (m or rad): round-off at a stroke end is not a violation. */
#define EXC_LIMIT_TOL 1e-9

typedef struct {
    int quantity;  /* exc_quantity */
    double value;  /* the value found */
    double lo, hi; /* the allowed range */
} exc_violation;

typedef struct {
    double x, z;
} exc_vec2;

/* A cylinder's hinge triangle: a fixed pin and a moving pin at distances r_fixed and r_moving from
 * the joint; the angle between them is phi = sign * (joint + offset), in (0, pi) over the range. */
typedef struct {
    double r_fixed, r_moving, offset, sign;
} exc_hinge_triangle;

typedef struct {
    /* From the machine file. */
    double d1, a1, a2, a3_retracted, a4;
    double joint_min[EXC_NQ], joint_max[EXC_NQ];
    double len_min[EXC_NACT], stroke[EXC_NACT]; /* swing: unused (its range is theta1's) */
    exc_vec2 A_in_upper, B_in_boom, D_in_boom, E_in_outer_arm;
    exc_vec2 H_in_inner_arm, K_in_inner_arm, L_in_bucket;
    double rocker_KJ, link_JL;
    double fourbar_side_J, fourbar_side_L;
    /* Derived by exc_geometry_derive. */
    exc_hinge_triangle boom, arm;
    double bucket_GL, bucket_L_angle; /* link pin L in the bucket frame, polar */
    double fourbar_side_J_of_KL;      /* the branch seen from theta4: side of J on K->L */
} exc_geometry;

/* The geometry's machine-file members, as X-macro lists for tables built from them (the library's
 * own by-name access, the Mechanics FMU's parameters). X(member, key, default, lo, hi, description)
 * for a scalar, POINT(member, key, default macro stem, x lo, x hi, z lo, z hi, description) for a
 * point (key[0], key[1]); keys are the dotted machine-file keys, defaults the generated
 * machine_defaults.h macros, all in m. [lo, hi]: the values over which the machine still works
 * with the other members at the design (the Mechanics FMU's declared ranges), measured by
 * studies/geometry_ranges.py: this library accepts the geometry (the hinge triangles one-to-one,
 * the strokes inside the joint limits, the four-bar over its stroke) and every cylinder keeps at
 * least half the design's least lever arm over its stroke, within 20 % of the design value (at
 * least 0.1 m). The boom's and the arm's strokes map to within 0.01-0.09 deg of their structure
 * stops (the theta2 and theta3 limits), which a design change would move along: measured with
 * those stops 5 deg further out. The Mechanics FMU refuses a geometry whose strokes map past the
 * machine's stops (validate()); the study's second table is what one member alone may change. */
#define EXC_GEOMETRY_SHAPE(X, POINT)                                                                      \
    X(d1, "dh.d1", EXC_MACHINE_DH_D1, 1.919, 2.34, "height of the boom foot pin C above the ground")                  \
    X(a1, "dh.a1", EXC_MACHINE_DH_A1, 0.1, 0.264, "boom foot pin C ahead of the swing axis")                         \
    X(a2, "dh.a2", EXC_MACHINE_DH_A2, 5.641, 5.731, "boom chord C->F")                                                 \
    X(a3_retracted, "dh.a3_retracted", EXC_MACHINE_DH_A3_RETRACTED, 1.76, 2.64, "arm chord F->G, telescope retracted") \
    X(a4, "dh.a4", EXC_MACHINE_DH_A4, 1.2, 1.8, "bucket pin G to tooth tip")                                       \
    X(len_min[EXC_BOOM], "cylinders.boom.Lmin", EXC_MACHINE_CYLINDERS_BOOM_LMIN, 1.808, 1.901, "boom cylinder, shortest pin-to-pin length") \
    X(stroke[EXC_BOOM], "cylinders.boom.stroke", EXC_MACHINE_CYLINDERS_BOOM_STROKE, 1.068, 1.366, "boom cylinder stroke")  \
    X(len_min[EXC_ARM], "cylinders.arm.Lmin", EXC_MACHINE_CYLINDERS_ARM_LMIN, 2.02, 2.109, "arm cylinder, shortest pin-to-pin length") \
    X(stroke[EXC_ARM], "cylinders.arm.stroke", EXC_MACHINE_CYLINDERS_ARM_STROKE, 1.192, 1.499, "arm cylinder stroke")      \
    X(len_min[EXC_TELE], "cylinders.tele.Lmin", EXC_MACHINE_CYLINDERS_TELE_LMIN, 1.4059, 2.1079, "telescopic cylinder, shortest length") \
    X(stroke[EXC_TELE], "cylinders.tele.stroke", EXC_MACHINE_CYLINDERS_TELE_STROKE, 0.7363, 1.1043, "telescopic cylinder stroke") \
    X(len_min[EXC_BUCKET], "cylinders.bucket.Lmin", EXC_MACHINE_CYLINDERS_BUCKET_LMIN, 1.44, 1.662, "bucket cylinder, shortest pin-to-pin length") \
    X(stroke[EXC_BUCKET], "cylinders.bucket.stroke", EXC_MACHINE_CYLINDERS_BUCKET_STROKE, 0.896, 1.212, "bucket cylinder stroke") \
    POINT(A_in_upper, "points.A_in_upper", EXC_MACHINE_POINTS_A_IN_UPPER, 0.486, 0.66, 0.92, 1.181, "boom cylinder base pin, upper frame") \
    POINT(B_in_boom, "points.B_in_boom", EXC_MACHINE_POINTS_B_IN_BOOM, 2.2802, 2.3902, 0.7244, 0.8994, "boom cylinder rod pin, boom frame")   \
    POINT(D_in_boom, "points.D_in_boom", EXC_MACHINE_POINTS_D_IN_BOOM, 3.019, 3.109, 0.504, 0.66, "arm cylinder base pin, boom frame")   \
    POINT(E_in_outer_arm, "points.E_in_outer_arm", EXC_MACHINE_POINTS_E_IN_OUTER_ARM, -1.0182, -0.8372, 0.5033, 0.6223, "arm cylinder rod pin, outer arm frame") \
    POINT(H_in_inner_arm, "points.H_in_inner_arm", EXC_MACHINE_POINTS_H_IN_INNER_ARM, -2.533, -2.306, 0.31, 0.51, "bucket cylinder base pin, inner arm frame") \
    POINT(K_in_inner_arm, "points.K_in_inner_arm", EXC_MACHINE_POINTS_K_IN_INNER_ARM, -0.413, -0.24, -0.18, 0.02, "rocker pivot, inner arm frame") \
    POINT(L_in_bucket, "points.L_in_bucket", EXC_MACHINE_POINTS_L_IN_BUCKET, 0.0732, 0.2732, 0.3584, 0.5584, "link pin on the bucket, bucket frame") \
    X(rocker_KJ, "points.rocker_KJ", EXC_MACHINE_POINTS_ROCKER_KJ, 0.608, 0.816, "rocker length K->J")                 \
    X(link_JL, "points.link_JL", EXC_MACHINE_POINTS_LINK_JL, 0.512, 0.768, "link length J->L")

/* The machine compiled in from scenarios/machine.toml, derived and ready to use. */
EXC_API int exc_geometry_default(exc_geometry *g, exc_violation *why);
/* Recompute the derived members after the machine-file members were changed. Returns EXC_OK, or
 * for an impossible geometry: EXC_QTY_GEOMETRY (a hinge triangle or the four-bar does not work
 * over its range), or the joint whose limits a cylinder stroke maps past. */
EXC_API int exc_geometry_derive(exc_geometry *g, exc_violation *why);

/* The machine-file members by their dotted key in scenarios/machine.toml (SI units). */
EXC_API size_t exc_geometry_param_count(void);
EXC_API const char *exc_geometry_param_name(size_t index);
EXC_API double exc_geometry_param_get(const exc_geometry *g, size_t index);
EXC_API void exc_geometry_param_set(exc_geometry *g, size_t index, double value);
EXC_API size_t exc_geometry_size(void);

/* Allowed ranges, including the derived ones (a3 and theta4 from the strokes). */
EXC_API void exc_joint_limits(const exc_geometry *g, double lo[EXC_NQ], double hi[EXC_NQ]);
EXC_API void exc_actuator_limits(const exc_geometry *g, double lo[EXC_NACT], double hi[EXC_NACT]);

EXC_API const char *exc_quantity_name(int quantity);
EXC_API const char *exc_quantity_unit(int quantity);

/* Tip pose from joints (the paper's D-H product). Never fails. */
EXC_API void exc_forward(const exc_geometry *g, const double q[EXC_NQ], double pose[4]);
/* d pose / d q, row-major 4 x 5. */
EXC_API void exc_forward_jacobian(const exc_geometry *g, const double q[EXC_NQ], double jac[4 * EXC_NQ]);
/* Closed-form inverse kinematics for a tip pose and a given arm length a3 (arm folded in,
 * theta3 < 0). Returns EXC_OK, EXC_QTY_SWING_AXIS or EXC_QTY_REACH (with the violation filled).
 * Joint limits are not checked here: see exc_check_joints. */
EXC_API int exc_inverse(const exc_geometry *g, const double pose[4], double a3, double q[EXC_NQ],
                        exc_violation *why);

/* Actuators from joints and back. Return EXC_OK or EXC_QTY_FOURBAR (or EXC_QTY_GEOMETRY for a
 * hinge triangle that cannot close); limits are not checked. */
EXC_API int exc_joints_to_actuators(const exc_geometry *g, const double q[EXC_NQ], double act[EXC_NACT],
                                    exc_violation *why);
EXC_API int exc_actuators_to_joints(const exc_geometry *g, const double act[EXC_NACT], double q[EXC_NQ],
                                    exc_violation *why);
/* d act_i / d q_i: the actuator Jacobian is diagonal (each cylinder moves one joint). */
EXC_API int exc_actuator_derivatives(const exc_geometry *g, const double q[EXC_NQ], double dact_dq[EXC_NACT],
                                     exc_violation *why);

/* The bucket four-bar at theta4, in the inner-arm frame (origin G): the pins J and L, the
 * directions of the rocker (K->J) and of the link (J->L), and their first and second derivatives
 * by theta4, for the velocities and accelerations of the linkage's bodies. */
typedef struct {
    exc_vec2 J, L;
    double rocker_angle, rocker_rate, rocker_curvature; /* rad, rad/rad, rad/rad^2 */
    double link_angle, link_rate, link_curvature;
    double cylinder_length, cylinder_rate;              /* bucket cylinder H-J: m, m/rad */
} exc_bucket_linkage;
EXC_API int exc_bucket_linkage_at(const exc_geometry *g, double theta4, exc_bucket_linkage *out, exc_violation *why);

/* Actuators and d act_i / d q_i at once, the bucket's from a linkage already solved at q's theta4
 * (the step path of the Mechanics FMU, which needs both and the linkage too). */
EXC_API void exc_actuators_from_linkage(const exc_geometry *g, const double q[EXC_NQ], const exc_bucket_linkage *linkage,
                                        double act[EXC_NACT], double dact_dq[EXC_NACT]);

/* The attachment's pins in the attachment plane (r, z) of the upper frame, for drawing and for the
 * force geometry. Returns EXC_OK or EXC_QTY_FOURBAR. */
enum {
    EXC_PIN_C = 0, EXC_PIN_A, EXC_PIN_B, EXC_PIN_D, EXC_PIN_E, EXC_PIN_F, EXC_PIN_G,
    EXC_PIN_H, EXC_PIN_K, EXC_PIN_J, EXC_PIN_L, EXC_PIN_TIP, EXC_NPINS
};
EXC_API int exc_attachment_pins(const exc_geometry *g, const double q[EXC_NQ], double rz[2 * EXC_NPINS],
                                exc_violation *why);

/* Limit checks: EXC_OK, or the first quantity out of range (q order, act order). */
EXC_API int exc_check_joints(const exc_geometry *g, const double q[EXC_NQ], exc_violation *why);
EXC_API int exc_check_actuators(const exc_geometry *g, const double act[EXC_NACT], exc_violation *why);

/* Batch forms for the Python side: n poses, row-major arrays. They stop at the first failure and
 * return its index in *failed_index (n when all succeed); checked forms also check the limits of
 * what goes in and what comes out. */
EXC_API void exc_forward_n(const exc_geometry *g, size_t n, const double *q, double *pose);
EXC_API void exc_forward_jacobian_n(const exc_geometry *g, size_t n, const double *q, double *jac);
EXC_API int exc_inverse_n(const exc_geometry *g, size_t n, const double *pose, const double *a3, double *q,
                          size_t *failed_index, exc_violation *why);
/* Inverse kinematics with every check, for n poses, recording each pose's status (an exc_quantity)
 * instead of stopping: for scanning which poses are feasible. */
EXC_API void exc_inverse_status_n(const exc_geometry *g, size_t n, const double *pose, const double *a3, double *q,
                                  double *act, int *status);
EXC_API int exc_joints_to_actuators_n(const exc_geometry *g, size_t n, const double *q, double *act,
                                      size_t *failed_index, exc_violation *why);
EXC_API int exc_actuators_to_joints_n(const exc_geometry *g, size_t n, const double *act, double *q,
                                      size_t *failed_index, exc_violation *why);
EXC_API int exc_actuator_derivatives_n(const exc_geometry *g, size_t n, const double *q, double *dact_dq,
                                       size_t *failed_index, exc_violation *why);

#endif
