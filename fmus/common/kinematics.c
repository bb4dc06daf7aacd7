/* Kinematic maps of the telescopic excavator (see kinematics.h). Equations: the seed paper's
 * D-H forward kinematics and closed-form inverse; hinge triangles by the law of cosines; the
 * bucket four-bar by two circle intersections and, for its derivative, the velocity condition of
 * the rigid coupler. */
#include "kinematics.h"

#include <math.h>
#include <stddef.h>

#include "machine_defaults.h"

#define DEG (3.14159265358979323846 / 180.0)
#define PI 3.14159265358979323846

static double wrap_angle(double angle)
{
    /* into (-pi, pi] */
    double wrapped = fmod(angle + PI, 2.0 * PI);
    if (wrapped <= 0.0) {
        wrapped += 2.0 * PI;
    }
    return wrapped - PI;
}

static double cross(exc_vec2 a, exc_vec2 b) { return a.x * b.z - a.z * b.x; }
static double dot(exc_vec2 a, exc_vec2 b) { return a.x * b.x + a.z * b.z; }
static exc_vec2 sub(exc_vec2 a, exc_vec2 b) { return (exc_vec2){a.x - b.x, a.z - b.z}; }
static exc_vec2 perp(exc_vec2 a) { return (exc_vec2){-a.z, a.x}; } /* rotated by +90 deg */
static double norm(exc_vec2 a) { return hypot(a.x, a.z); }
static double polar_angle(exc_vec2 a) { return atan2(a.z, a.x); }

static int fail(exc_violation *why, int quantity, double value, double lo, double hi)
{
    if (why) {
        why->quantity = quantity;
        why->value = value;
        why->lo = lo;
        why->hi = hi;
    }
    return quantity;
}

/* ---- machine-file members by name ------------------------------------------------------------ */

typedef struct {
    const char *name;
    size_t offset;
    double scale; /* file unit -> SI */
    double file_value;
} param_entry;

#define PARAM(member, key, value, scale) {key, offsetof(exc_geometry, member), scale, value}
#define SHAPE(member, key, value, lo, hi, description) PARAM(member, key, value, 1.0),
#define SHAPE_POINT(member, key, macro, x_lo, x_hi, z_lo, z_hi, description) \
    PARAM(member.x, key "[0]", macro##_0, 1.0), PARAM(member.z, key "[1]", macro##_1, 1.0),

static const param_entry params[] = {
    EXC_GEOMETRY_SHAPE(SHAPE, SHAPE_POINT)
    PARAM(joint_min[EXC_Q_THETA1], "limits.theta1_deg[0]", EXC_MACHINE_LIMITS_THETA1_DEG_0, DEG),
    PARAM(joint_max[EXC_Q_THETA1], "limits.theta1_deg[1]", EXC_MACHINE_LIMITS_THETA1_DEG_1, DEG),
    PARAM(joint_min[EXC_Q_THETA2], "limits.theta2_deg[0]", EXC_MACHINE_LIMITS_THETA2_DEG_0, DEG),
    PARAM(joint_max[EXC_Q_THETA2], "limits.theta2_deg[1]", EXC_MACHINE_LIMITS_THETA2_DEG_1, DEG),
    PARAM(joint_min[EXC_Q_THETA3], "limits.theta3_deg[0]", EXC_MACHINE_LIMITS_THETA3_DEG_0, DEG),
    PARAM(joint_max[EXC_Q_THETA3], "limits.theta3_deg[1]", EXC_MACHINE_LIMITS_THETA3_DEG_1, DEG),
    PARAM(fourbar_side_J, "points.fourbar_side_J", EXC_MACHINE_POINTS_FOURBAR_SIDE_J, 1.0),
    PARAM(fourbar_side_L, "points.fourbar_side_L", EXC_MACHINE_POINTS_FOURBAR_SIDE_L, 1.0),
};

#define PARAM_COUNT (sizeof params / sizeof params[0])

size_t exc_geometry_param_count(void) { return PARAM_COUNT; }
size_t exc_geometry_size(void) { return sizeof(exc_geometry); }

const char *exc_geometry_param_name(size_t index) { return index < PARAM_COUNT ? params[index].name : NULL; }

double exc_geometry_param_get(const exc_geometry *g, size_t index)
{
    if (index >= PARAM_COUNT) {
        return NAN;
    }
    return *(const double *)((const char *)g + params[index].offset);
}

void exc_geometry_param_set(exc_geometry *g, size_t index, double value)
{
    if (index < PARAM_COUNT) {
        *(double *)((char *)g + params[index].offset) = value;
    }
}

int exc_geometry_default(exc_geometry *g, exc_violation *why)
{
    size_t i;
    for (i = 0; i < PARAM_COUNT; i++) {
        exc_geometry_param_set(g, i, params[i].file_value * params[i].scale);
    }
    return exc_geometry_derive(g, why);
}

/* ---- building blocks ------------------------------------------------------------------------- */

/* Intersection of circle(p, rp) and circle(q, rq) on the given side of the directed line p->q
 * (+1 left, -1 right). Returns 0 when the circles do not meet. */
static int circle_intersection(exc_vec2 p, double rp, exc_vec2 q, double rq, double side, exc_vec2 *out)
{
    exc_vec2 d = sub(q, p);
    double dist = norm(d);
    double along, height2, height;
    if (!(dist > 0.0)) {
        return 0;
    }
    along = (rp * rp - rq * rq + dist * dist) / (2.0 * dist);
    height2 = rp * rp - along * along;
    if (!(height2 >= 0.0)) {
        return 0;
    }
    height = side * sqrt(height2);
    out->x = p.x + (along * d.x - height * d.z) / dist;
    out->z = p.z + (along * d.z + height * d.x) / dist;
    return 1;
}

static double triangle_length(const exc_hinge_triangle *t, double joint)
{
    double phi = joint + t->offset;
    double len2 = t->r_fixed * t->r_fixed + t->r_moving * t->r_moving - 2.0 * t->r_fixed * t->r_moving * cos(phi);
    return sqrt(len2);
}

/* d length / d joint from d(len^2) = 2 rf rm sin(phi) dphi. */
static double triangle_derivative(const exc_hinge_triangle *t, double joint)
{
    return t->r_fixed * t->r_moving * sin(joint + t->offset) / triangle_length(t, joint);
}

/* Joint angle from length; 0 when no triangle with these sides exists. */
static int triangle_joint(const exc_hinge_triangle *t, double len, double *joint)
{
    double cos_phi = (t->r_fixed * t->r_fixed + t->r_moving * t->r_moving - len * len) / (2.0 * t->r_fixed * t->r_moving);
    if (!(cos_phi >= -1.0 && cos_phi <= 1.0)) {
        return 0;
    }
    *joint = wrap_angle(t->sign * acos(cos_phi) - t->offset);
    return 1;
}

/* fixed pin and moving pin relative to the joint, the moving one in the child frame */
static int hinge_triangle(exc_vec2 fixed_from_joint, exc_vec2 moving_in_child, double joint_lo, double joint_hi,
                          exc_hinge_triangle *t)
{
    double offset = wrap_angle(polar_angle(moving_in_child) - polar_angle(fixed_from_joint));
    double lo = sin(joint_lo + offset), hi = sin(joint_hi + offset);
    t->r_fixed = norm(fixed_from_joint);
    t->r_moving = norm(moving_in_child);
    t->offset = offset;
    t->sign = sin(0.5 * (joint_lo + joint_hi) + offset) >= 0.0 ? 1.0 : -1.0;
    /* The law of cosines is one-to-one only while phi stays on one side of 0 and pi. */
    return t->r_fixed > 0.0 && t->r_moving > 0.0 && joint_hi - joint_lo < PI && lo * t->sign > 0.0 && hi * t->sign > 0.0;
}

/* Bucket four-bar in the inner-arm frame (G at the origin): link pin L and rocker pin J. */
static int bucket_from_length(const exc_geometry *g, double len, double *theta4, exc_vec2 *J, exc_vec2 *L)
{
    const exc_vec2 G = {0.0, 0.0};
    if (!circle_intersection(g->H_in_inner_arm, len, g->K_in_inner_arm, g->rocker_KJ, g->fourbar_side_J, J)) {
        return 0;
    }
    if (!circle_intersection(*J, g->link_JL, G, g->bucket_GL, g->fourbar_side_L, L)) {
        return 0;
    }
    *theta4 = wrap_angle(polar_angle(*L) - g->bucket_L_angle);
    return 1;
}

static int bucket_from_angle(const exc_geometry *g, double theta4, double *len, exc_vec2 *J, exc_vec2 *L)
{
    double angle = theta4 + g->bucket_L_angle;
    L->x = g->bucket_GL * cos(angle);
    L->z = g->bucket_GL * sin(angle);
    if (!circle_intersection(g->K_in_inner_arm, g->rocker_KJ, *L, g->link_JL, g->fourbar_side_J_of_KL, J)) {
        return 0;
    }
    *len = norm(sub(*J, g->H_in_inner_arm));
    return 1;
}

/* Loop closure of the four-bar, K + KJ e(rocker) + JL e(link) = L(theta4) with L on a circle of
 * radius GL about G, differentiated once and twice by theta4; both give a 2 x 2 system in the
 * rocker's and the link's angular rates with the same matrix. */
int exc_bucket_linkage_at(const exc_geometry *g, double theta4, exc_bucket_linkage *out, exc_violation *why)
{
    double len, det, rhs_x, rhs_z;
    exc_vec2 rocker, link, rocker_n, link_n, dL;
    if (!bucket_from_angle(g, theta4, &len, &out->J, &out->L)) {
        return fail(why, EXC_QTY_FOURBAR, theta4, g->joint_min[EXC_Q_THETA4], g->joint_max[EXC_Q_THETA4]);
    }
    rocker = sub(out->J, g->K_in_inner_arm);
    link = sub(out->L, out->J);
    out->rocker_angle = polar_angle(rocker);
    out->link_angle = polar_angle(link);
    rocker_n = perp(rocker); /* d(rocker vector)/d(rocker angle) */
    link_n = perp(link);
    det = cross(rocker_n, link_n);
    if (fabs(det) < 1e-12) { /* rocker and link aligned: the toggle position */
        return fail(why, EXC_QTY_FOURBAR, theta4, g->joint_min[EXC_Q_THETA4], g->joint_max[EXC_Q_THETA4]);
    }
    dL = perp(out->L);
    /* Cramer's rule for rocker_n * a + link_n * b = rhs */
    out->rocker_rate = cross(dL, link_n) / det;
    out->link_rate = cross(rocker_n, dL) / det;
    /* second derivative: rocker_n a' + link_n b' = L'' + a^2 rocker + b^2 link, with L'' = -L */
    rhs_x = -out->L.x + out->rocker_rate * out->rocker_rate * rocker.x + out->link_rate * out->link_rate * link.x;
    rhs_z = -out->L.z + out->rocker_rate * out->rocker_rate * rocker.z + out->link_rate * out->link_rate * link.z;
    out->rocker_curvature = cross((exc_vec2){rhs_x, rhs_z}, link_n) / det;
    out->link_curvature = cross(rocker_n, (exc_vec2){rhs_x, rhs_z}) / det;
    /* the cylinder's rate is the speed of J along H->J: dJ/dtheta4 = rocker_rate * perp(J - K) */
    out->cylinder_length = len;
    out->cylinder_rate = out->rocker_rate * dot(sub(out->J, g->H_in_inner_arm), rocker_n) / len;
    return EXC_OK;
}

static int bucket_derivative(const exc_geometry *g, double theta4, double *dlen)
{
    exc_bucket_linkage linkage;
    if (exc_bucket_linkage_at(g, theta4, &linkage, NULL) != EXC_OK) {
        return 0;
    }
    *dlen = linkage.cylinder_rate;
    return 1;
}

int exc_geometry_derive(exc_geometry *g, exc_violation *why)
{
    const exc_vec2 C = {g->a1, g->d1}, F = {g->a2, 0.0};
    const exc_vec2 F_to_D = sub(g->D_in_boom, F);
    exc_vec2 J, L;
    double len_lo = g->len_min[EXC_BUCKET], len_hi = len_lo + g->stroke[EXC_BUCKET];
    double theta4 = 0.0, previous = 0.0;
    int i, steps = 64;

    g->joint_min[EXC_Q_A3] = g->a3_retracted;
    g->joint_max[EXC_Q_A3] = g->a3_retracted + g->stroke[EXC_TELE];
    if (!hinge_triangle(sub(g->A_in_upper, C), g->B_in_boom, g->joint_min[EXC_Q_THETA2], g->joint_max[EXC_Q_THETA2],
                        &g->boom) ||
        !hinge_triangle(F_to_D, g->E_in_outer_arm, g->joint_min[EXC_Q_THETA3], g->joint_max[EXC_Q_THETA3], &g->arm)) {
        return fail(why, EXC_QTY_GEOMETRY, 0.0, 0.0, 0.0);
    }
    for (i = 0; i < 2; i++) {
        /* every length of the stroke must be a pose inside the joint limits */
        const exc_hinge_triangle *t = i == 0 ? &g->boom : &g->arm;
        int joint = EXC_Q_THETA2 + i, cylinder = EXC_BOOM + i, end;
        for (end = 0; end < 2; end++) {
            double len = g->len_min[cylinder] + end * g->stroke[cylinder], angle = NAN;
            if (!triangle_joint(t, len, &angle) || angle < g->joint_min[joint] || angle > g->joint_max[joint]) {
                return fail(why, EXC_QTY_THETA1 + joint, angle, g->joint_min[joint], g->joint_max[joint]);
            }
        }
    }
    g->bucket_GL = norm(g->L_in_bucket);
    g->bucket_L_angle = polar_angle(g->L_in_bucket);

    /* The branch seen from theta4 is the side of J on K->L at mid-stroke; then the whole stroke
     * must assemble, keep that side and map monotonically (extension curls the bucket), or the
     * maps would not be inverses of each other. */
    if (!bucket_from_length(g, 0.5 * (len_lo + len_hi), &theta4, &J, &L)) {
        return fail(why, EXC_QTY_GEOMETRY, len_lo, len_lo, len_hi);
    }
    g->fourbar_side_J_of_KL = cross(sub(L, g->K_in_inner_arm), sub(J, g->K_in_inner_arm)) >= 0.0 ? 1.0 : -1.0;
    for (i = 0; i <= steps; i++) {
        double len = len_lo + (len_hi - len_lo) * i / steps;
        if (!bucket_from_length(g, len, &theta4, &J, &L) ||
            cross(sub(L, g->K_in_inner_arm), sub(J, g->K_in_inner_arm)) * g->fourbar_side_J_of_KL <= 0.0 ||
            (i > 0 && theta4 >= previous)) {
            return fail(why, EXC_QTY_FOURBAR, len, len_lo, len_hi);
        }
        if (i == 0) {
            g->joint_max[EXC_Q_THETA4] = theta4;
        }
        previous = theta4;
    }
    g->joint_min[EXC_Q_THETA4] = theta4;
    return EXC_OK;
}

void exc_joint_limits(const exc_geometry *g, double lo[EXC_NQ], double hi[EXC_NQ])
{
    int j;
    for (j = 0; j < EXC_NQ; j++) {
        lo[j] = g->joint_min[j];
        hi[j] = g->joint_max[j];
    }
}

void exc_actuator_limits(const exc_geometry *g, double lo[EXC_NACT], double hi[EXC_NACT])
{
    int c;
    lo[EXC_SWING] = g->joint_min[EXC_Q_THETA1];
    hi[EXC_SWING] = g->joint_max[EXC_Q_THETA1];
    for (c = EXC_BOOM; c < EXC_NACT; c++) {
        lo[c] = g->len_min[c];
        hi[c] = g->len_min[c] + g->stroke[c];
    }
}

/* ---- names ----------------------------------------------------------------------------------- */

const char *exc_quantity_name(int quantity)
{
    static const char *const names[EXC_QTY_COUNT] = {
        "ok", "theta1 (swing angle)", "theta2 (boom angle)", "theta3 (arm angle)", "a3 (arm length)",
        "theta4 (bucket angle)", "boom cylinder length", "arm cylinder length", "telescopic cylinder length",
        "bucket cylinder length", "reach |C-G| (boom foot pin to bucket pin)", "tip distance from the swing axis",
        "bucket four-bar assembly", "machine geometry",
    };
    return quantity >= 0 && quantity < EXC_QTY_COUNT ? names[quantity] : "unknown quantity";
}

const char *exc_quantity_unit(int quantity)
{
    switch (quantity) {
    case EXC_QTY_THETA1:
    case EXC_QTY_THETA2:
    case EXC_QTY_THETA3:
    case EXC_QTY_THETA4:
        return "rad";
    default:
        return "m";
    }
}

/* ---- maps ------------------------------------------------------------------------------------ */

void exc_forward(const exc_geometry *g, const double q[EXC_NQ], double pose[4])
{
    double t2 = q[EXC_Q_THETA2], t23 = t2 + q[EXC_Q_THETA3], t234 = t23 + q[EXC_Q_THETA4];
    double a3 = q[EXC_Q_A3];
    double r = g->a1 + g->a2 * cos(t2) + a3 * cos(t23) + g->a4 * cos(t234);
    pose[0] = cos(q[EXC_Q_THETA1]) * r;
    pose[1] = sin(q[EXC_Q_THETA1]) * r;
    pose[2] = g->d1 + g->a2 * sin(t2) + a3 * sin(t23) + g->a4 * sin(t234);
    pose[3] = t234;
}

void exc_forward_jacobian(const exc_geometry *g, const double q[EXC_NQ], double jac[4 * EXC_NQ])
{
    double t2 = q[EXC_Q_THETA2], t23 = t2 + q[EXC_Q_THETA3], t234 = t23 + q[EXC_Q_THETA4];
    double a3 = q[EXC_Q_A3], c1 = cos(q[EXC_Q_THETA1]), s1 = sin(q[EXC_Q_THETA1]);
    double r = g->a1 + g->a2 * cos(t2) + a3 * cos(t23) + g->a4 * cos(t234);
    /* planar derivatives of (r, z) by theta2, theta3, a3, theta4 */
    double dr[EXC_NQ], dz[EXC_NQ];
    int j;
    dr[EXC_Q_THETA1] = 0.0;
    dz[EXC_Q_THETA1] = 0.0;
    dr[EXC_Q_THETA4] = -g->a4 * sin(t234);
    dz[EXC_Q_THETA4] = g->a4 * cos(t234);
    dr[EXC_Q_THETA3] = -a3 * sin(t23) + dr[EXC_Q_THETA4];
    dz[EXC_Q_THETA3] = a3 * cos(t23) + dz[EXC_Q_THETA4];
    dr[EXC_Q_THETA2] = -g->a2 * sin(t2) + dr[EXC_Q_THETA3];
    dz[EXC_Q_THETA2] = g->a2 * cos(t2) + dz[EXC_Q_THETA3];
    dr[EXC_Q_A3] = cos(t23);
    dz[EXC_Q_A3] = sin(t23);
    for (j = 0; j < EXC_NQ; j++) {
        jac[0 * EXC_NQ + j] = c1 * dr[j];
        jac[1 * EXC_NQ + j] = s1 * dr[j];
        jac[2 * EXC_NQ + j] = dz[j];
        jac[3 * EXC_NQ + j] = (j == EXC_Q_THETA2 || j == EXC_Q_THETA3 || j == EXC_Q_THETA4) ? 1.0 : 0.0;
    }
    jac[0 * EXC_NQ + EXC_Q_THETA1] = -s1 * r;
    jac[1 * EXC_NQ + EXC_Q_THETA1] = c1 * r;
}

int exc_inverse(const exc_geometry *g, const double pose[4], double a3, double q[EXC_NQ], exc_violation *why)
{
    double r = hypot(pose[0], pose[1]), pitch = pose[3];
    /* bucket pin G relative to the boom foot pin C, in the attachment plane */
    double dx = r - g->a4 * cos(pitch) - g->a1, dz = pose[2] - g->a4 * sin(pitch) - g->d1;
    double reach = hypot(dx, dz);
    double cos3 = (reach * reach - g->a2 * g->a2 - a3 * a3) / (2.0 * g->a2 * a3);
    double theta3;
    if (!(r > 1e-9)) {
        return fail(why, EXC_QTY_SWING_AXIS, r, 1e-9, INFINITY);
    }
    if (!(cos3 >= -1.0 && cos3 <= 1.0)) {
        return fail(why, EXC_QTY_REACH, reach, fabs(g->a2 - a3), g->a2 + a3);
    }
    theta3 = -acos(cos3); /* the arm folds in */
    q[EXC_Q_THETA1] = atan2(pose[1], pose[0]);
    q[EXC_Q_THETA2] = wrap_angle(atan2(dz, dx) - atan2(a3 * sin(theta3), g->a2 + a3 * cos(theta3)));
    q[EXC_Q_THETA3] = theta3;
    q[EXC_Q_A3] = a3;
    q[EXC_Q_THETA4] = wrap_angle(pitch - q[EXC_Q_THETA2] - theta3);
    return EXC_OK;
}

int exc_joints_to_actuators(const exc_geometry *g, const double q[EXC_NQ], double act[EXC_NACT], exc_violation *why)
{
    exc_vec2 J, L;
    act[EXC_SWING] = q[EXC_Q_THETA1];
    act[EXC_BOOM] = triangle_length(&g->boom, q[EXC_Q_THETA2]);
    act[EXC_ARM] = triangle_length(&g->arm, q[EXC_Q_THETA3]);
    act[EXC_TELE] = g->len_min[EXC_TELE] + (q[EXC_Q_A3] - g->a3_retracted);
    if (!bucket_from_angle(g, q[EXC_Q_THETA4], &act[EXC_BUCKET], &J, &L)) {
        return fail(why, EXC_QTY_FOURBAR, q[EXC_Q_THETA4], g->joint_min[EXC_Q_THETA4], g->joint_max[EXC_Q_THETA4]);
    }
    return EXC_OK;
}

int exc_actuators_to_joints(const exc_geometry *g, const double act[EXC_NACT], double q[EXC_NQ], exc_violation *why)
{
    exc_vec2 J, L;
    const exc_hinge_triangle *triangles[2] = {&g->boom, &g->arm};
    int i;
    for (i = 0; i < 2; i++) {
        const exc_hinge_triangle *t = triangles[i];
        if (!triangle_joint(t, act[EXC_BOOM + i], &q[EXC_Q_THETA2 + i])) {
            return fail(why, EXC_QTY_LEN_BOOM + i, act[EXC_BOOM + i], fabs(t->r_fixed - t->r_moving),
                        t->r_fixed + t->r_moving);
        }
    }
    q[EXC_Q_THETA1] = act[EXC_SWING];
    q[EXC_Q_A3] = g->a3_retracted + (act[EXC_TELE] - g->len_min[EXC_TELE]);
    if (!bucket_from_length(g, act[EXC_BUCKET], &q[EXC_Q_THETA4], &J, &L)) {
        return fail(why, EXC_QTY_FOURBAR, act[EXC_BUCKET], g->len_min[EXC_BUCKET],
                    g->len_min[EXC_BUCKET] + g->stroke[EXC_BUCKET]);
    }
    return EXC_OK;
}

int exc_actuator_derivatives(const exc_geometry *g, const double q[EXC_NQ], double dact_dq[EXC_NACT],
                             exc_violation *why)
{
    dact_dq[EXC_SWING] = 1.0;
    dact_dq[EXC_BOOM] = triangle_derivative(&g->boom, q[EXC_Q_THETA2]);
    dact_dq[EXC_ARM] = triangle_derivative(&g->arm, q[EXC_Q_THETA3]);
    dact_dq[EXC_TELE] = 1.0;
    if (!bucket_derivative(g, q[EXC_Q_THETA4], &dact_dq[EXC_BUCKET])) {
        return fail(why, EXC_QTY_FOURBAR, q[EXC_Q_THETA4], g->joint_min[EXC_Q_THETA4], g->joint_max[EXC_Q_THETA4]);
    }
    return EXC_OK;
}

void exc_actuators_from_linkage(const exc_geometry *g, const double q[EXC_NQ], const exc_bucket_linkage *linkage,
                                double act[EXC_NACT], double dact_dq[EXC_NACT])
{
    const exc_hinge_triangle *triangles[2] = {&g->boom, &g->arm};
    int i;
    for (i = 0; i < 2; i++) {
        const exc_hinge_triangle *t = triangles[i];
        double phi = q[EXC_Q_THETA2 + i] + t->offset, product = t->r_fixed * t->r_moving;
        double len = sqrt(t->r_fixed * t->r_fixed + t->r_moving * t->r_moving - 2.0 * product * cos(phi));
        act[EXC_BOOM + i] = len;
        dact_dq[EXC_BOOM + i] = product * sin(phi) / len;
    }
    act[EXC_SWING] = q[EXC_Q_THETA1];
    dact_dq[EXC_SWING] = 1.0;
    act[EXC_TELE] = g->len_min[EXC_TELE] + (q[EXC_Q_A3] - g->a3_retracted);
    dact_dq[EXC_TELE] = 1.0;
    act[EXC_BUCKET] = linkage->cylinder_length;
    dact_dq[EXC_BUCKET] = linkage->cylinder_rate;
}

static exc_vec2 place(exc_vec2 origin, double angle, exc_vec2 local)
{
    double c = cos(angle), s = sin(angle);
    return (exc_vec2){origin.x + c * local.x - s * local.z, origin.z + s * local.x + c * local.z};
}

int exc_attachment_pins(const exc_geometry *g, const double q[EXC_NQ], double rz[2 * EXC_NPINS], exc_violation *why)
{
    double boom = q[EXC_Q_THETA2], arm = boom + q[EXC_Q_THETA3], bucket = arm + q[EXC_Q_THETA4], len;
    exc_vec2 pins[EXC_NPINS], J, L;
    int i;
    if (!bucket_from_angle(g, q[EXC_Q_THETA4], &len, &J, &L)) {
        return fail(why, EXC_QTY_FOURBAR, q[EXC_Q_THETA4], g->joint_min[EXC_Q_THETA4], g->joint_max[EXC_Q_THETA4]);
    }
    pins[EXC_PIN_C] = (exc_vec2){g->a1, g->d1};
    pins[EXC_PIN_A] = g->A_in_upper;
    pins[EXC_PIN_B] = place(pins[EXC_PIN_C], boom, g->B_in_boom);
    pins[EXC_PIN_D] = place(pins[EXC_PIN_C], boom, g->D_in_boom);
    pins[EXC_PIN_F] = place(pins[EXC_PIN_C], boom, (exc_vec2){g->a2, 0.0});
    pins[EXC_PIN_E] = place(pins[EXC_PIN_F], arm, g->E_in_outer_arm);
    pins[EXC_PIN_G] = place(pins[EXC_PIN_F], arm, (exc_vec2){q[EXC_Q_A3], 0.0});
    pins[EXC_PIN_H] = place(pins[EXC_PIN_G], arm, g->H_in_inner_arm);
    pins[EXC_PIN_K] = place(pins[EXC_PIN_G], arm, g->K_in_inner_arm);
    pins[EXC_PIN_J] = place(pins[EXC_PIN_G], arm, J);
    pins[EXC_PIN_L] = place(pins[EXC_PIN_G], arm, L);
    pins[EXC_PIN_TIP] = place(pins[EXC_PIN_G], bucket, (exc_vec2){g->a4, 0.0});
    for (i = 0; i < EXC_NPINS; i++) {
        rz[2 * i] = pins[i].x;
        rz[2 * i + 1] = pins[i].z;
    }
    return EXC_OK;
}

/* ---- limit checks ---------------------------------------------------------------------------- */

static int within(double value, double lo, double hi) { return value >= lo - EXC_LIMIT_TOL && value <= hi + EXC_LIMIT_TOL; }

int exc_check_joints(const exc_geometry *g, const double q[EXC_NQ], exc_violation *why)
{
    int j;
    for (j = 0; j < EXC_NQ; j++) {
        if (!within(q[j], g->joint_min[j], g->joint_max[j])) {
            return fail(why, EXC_QTY_THETA1 + j, q[j], g->joint_min[j], g->joint_max[j]);
        }
    }
    return EXC_OK;
}

int exc_check_actuators(const exc_geometry *g, const double act[EXC_NACT], exc_violation *why)
{
    static const int quantity[EXC_NACT] = {EXC_QTY_THETA1, EXC_QTY_LEN_BOOM, EXC_QTY_LEN_ARM, EXC_QTY_LEN_TELE,
                                           EXC_QTY_LEN_BUCKET};
    double lo[EXC_NACT], hi[EXC_NACT];
    int c;
    exc_actuator_limits(g, lo, hi);
    for (c = 0; c < EXC_NACT; c++) {
        if (!within(act[c], lo[c], hi[c])) {
            return fail(why, quantity[c], act[c], lo[c], hi[c]);
        }
    }
    return EXC_OK;
}

/* ---- batch forms ----------------------------------------------------------------------------- */

void exc_forward_n(const exc_geometry *g, size_t n, const double *q, double *pose)
{
    size_t i;
    for (i = 0; i < n; i++) {
        exc_forward(g, q + EXC_NQ * i, pose + 4 * i);
    }
}

void exc_forward_jacobian_n(const exc_geometry *g, size_t n, const double *q, double *jac)
{
    size_t i;
    for (i = 0; i < n; i++) {
        exc_forward_jacobian(g, q + EXC_NQ * i, jac + 4 * EXC_NQ * i);
    }
}

/* The checked single-pose maps behind the batch forms: the limits of what goes in and comes out. */
static int joints_to_actuators_checked(const exc_geometry *g, const double *q, double *act, exc_violation *why)
{
    int status = exc_check_joints(g, q, why);
    if (status == EXC_OK) {
        status = exc_joints_to_actuators(g, q, act, why);
    }
    return status == EXC_OK ? exc_check_actuators(g, act, why) : status;
}

static int actuators_to_joints_checked(const exc_geometry *g, const double *act, double *q, exc_violation *why)
{
    int status = exc_check_actuators(g, act, why);
    if (status == EXC_OK) {
        status = exc_actuators_to_joints(g, act, q, why);
    }
    return status == EXC_OK ? exc_check_joints(g, q, why) : status;
}

static int actuator_derivatives_checked(const exc_geometry *g, const double *q, double *dact_dq, exc_violation *why)
{
    int status = exc_check_joints(g, q, why);
    return status == EXC_OK ? exc_actuator_derivatives(g, q, dact_dq, why) : status;
}

/* Inverse kinematics, then the limits of the joints and of the actuators they need. */
static int inverse_checked(const exc_geometry *g, const double pose[4], double a3, double q[EXC_NQ],
                           double act[EXC_NACT], exc_violation *why)
{
    int status = exc_inverse(g, pose, a3, q, why);
    return status == EXC_OK ? joints_to_actuators_checked(g, q, act, why) : status;
}

typedef int (*checked_map)(const exc_geometry *g, const double *in, double *out, exc_violation *why);

/* Apply a map of 5-vectors to n rows, stopping at the first failure. */
static int map_rows(const exc_geometry *g, checked_map map, size_t n, const double *in, double *out,
                    size_t *failed_index, exc_violation *why)
{
    size_t i;
    for (i = 0; i < n; i++) {
        int status = map(g, in + 5 * i, out + 5 * i, why);
        if (status != EXC_OK) {
            *failed_index = i;
            return status;
        }
    }
    *failed_index = n;
    return EXC_OK;
}

int exc_joints_to_actuators_n(const exc_geometry *g, size_t n, const double *q, double *act, size_t *failed_index,
                              exc_violation *why)
{
    return map_rows(g, joints_to_actuators_checked, n, q, act, failed_index, why);
}

int exc_actuators_to_joints_n(const exc_geometry *g, size_t n, const double *act, double *q, size_t *failed_index,
                              exc_violation *why)
{
    return map_rows(g, actuators_to_joints_checked, n, act, q, failed_index, why);
}

int exc_actuator_derivatives_n(const exc_geometry *g, size_t n, const double *q, double *dact_dq, size_t *failed_index,
                               exc_violation *why)
{
    return map_rows(g, actuator_derivatives_checked, n, q, dact_dq, failed_index, why);
}

int exc_inverse_n(const exc_geometry *g, size_t n, const double *pose, const double *a3, double *q,
                  size_t *failed_index, exc_violation *why)
{
    size_t i;
    double act[EXC_NACT];
    for (i = 0; i < n; i++) {
        int status = inverse_checked(g, pose + 4 * i, a3[i], q + EXC_NQ * i, act, why);
        if (status != EXC_OK) {
            *failed_index = i;
            return status;
        }
    }
    *failed_index = n;
    return EXC_OK;
}

void exc_inverse_status_n(const exc_geometry *g, size_t n, const double *pose, const double *a3, double *q,
                          double *act, int *status)
{
    size_t i;
    for (i = 0; i < n; i++) {
        status[i] = inverse_checked(g, pose + 4 * i, a3[i], q + EXC_NQ * i, act + EXC_NACT * i, NULL);
    }
}
