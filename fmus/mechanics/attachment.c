/* Equations of motion of the attachment (model and assumptions: fmus/mechanics/README.md).
 *
 * Kane's form of Lagrange's equations: every body's centre of mass is carried along the chain
 * C -> boom -> F -> outer arm -> G -> inner arm / bucket -> four-bar with its position, its Jacobian
 * by q and its velocity-product acceleration (dJ/dt qd). Then
 *   M       = sum m Jv^T Jv + I Jw^T Jw              (planar block) and J_swing (swing),
 *   C qd    = sum m Jv^T (dJv/dt qd) + I Jw^T (dJw/dt qd) - 1/2 theta1_dot^2 dJ_swing/dq,
 *             swing row (dJ_swing/dq . qd) theta1_dot,
 *   g       = sum m g Jv_z^T.
 * The swing adds no cross terms: it moves points normal to the attachment plane. */
#include "attachment.h"

#include <math.h>
#include <string.h>

#include "machine_defaults.h"

#define PLANAR EXC_Q_THETA2 /* the first coordinate the attachment plane's geometry depends on */

/* A frame moving in the attachment plane, with what its velocity and acceleration need. */
typedef struct {
    exc_vec2 p;             /* origin */
    double jp[2][EXC_NQ];   /* d p / d q */
    exc_vec2 ap;            /* (d/dt jp) qd: the acceleration of p when qdd = 0 */
    double angle;           /* absolute angle in the plane */
    double cos_angle, sin_angle;
    double ja[EXC_NQ];      /* d angle / d q */
    double aa;              /* (d/dt ja) qd */
    double omega;           /* angular velocity */
    int columns;            /* jp and ja are zero from this column on (the chain adds the joints in order) */
} frame;

static frame fixed_frame(exc_vec2 p)
{
    frame f;
    memset(&f, 0, sizeof f);
    f.p = p;
    f.cos_angle = 1.0;
    f.columns = PLANAR;
    return f;
}

/* Turn the frame by a relative angle that depends on q[joint] alone, with d(angle)/d(q[joint])
 * = rate and d2(angle)/d(q[joint])^2 = curvature. (The frame operations work in place: a chain of
 * copies returned by value cost a quarter of the equations.) */
static void turn(frame *f, double relative, int joint, double rate, double curvature, const double qd[EXC_NQ])
{
    f->angle += relative;
    f->cos_angle = cos(f->angle);
    f->sin_angle = sin(f->angle);
    f->ja[joint] += rate;
    f->aa += curvature * qd[joint] * qd[joint];
    f->omega += rate * qd[joint];
    f->columns = joint + 1 > f->columns ? joint + 1 : f->columns;
}

/* Move the frame to its point (x, z), keeping its orientation:
 * v = vO + w perp(r), a = aO + dw perp(r) - w^2 r. */
static void move(frame *f, double x, double z)
{
    const double c = f->cos_angle, s = f->sin_angle;
    const double rx = c * x - s * z, rz = s * x + c * z;
    int j;
    f->p.x += rx;
    f->p.z += rz;
    for (j = PLANAR; j < f->columns; j++) {
        f->jp[0][j] -= rz * f->ja[j];
        f->jp[1][j] += rx * f->ja[j];
    }
    f->ap.x += -rz * f->aa - f->omega * f->omega * rx;
    f->ap.z += rx * f->aa - f->omega * f->omega * rz;
}

/* Slide the frame along its own x axis by q[joint] (the telescopic arm): besides the rotation of
 * the offset, d/dt adds qd[joint] u, and its acceleration the Coriolis term 2 qd[joint] w perp(u). */
static void slide(frame *f, int joint, const double q[EXC_NQ], const double qd[EXC_NQ])
{
    const double ux = f->cos_angle, uz = f->sin_angle;
    move(f, q[joint], 0.0);
    f->jp[0][joint] += ux;
    f->jp[1][joint] += uz;
    f->ap.x += -2.0 * qd[joint] * f->omega * uz;
    f->ap.z += 2.0 * qd[joint] * f->omega * ux;
    f->columns = joint + 1 > f->columns ? joint + 1 : f->columns;
}

typedef struct {
    mech_terms *terms;
    const double *qd;
    double gravity;
    double swing_inertia;
    double swing_inertia_gradient[EXC_NQ]; /* d J_swing / d q */
} accumulator;

/* What a set of bodies and point masses fixed to one frame adds up to (exact, for every motion of
 * the frame): the mass at the common centre of mass c, the in-plane inertia about c (the parts'
 * own plus sum m |r - c|^2), and for the vertical axis the parts' own inertias (slender along the
 * frame's x axis) plus the spread of the masses: with d = r - c in the frame and the frame at alpha,
 * sum m ((R d).x)^2 = cos^2 xx - 2 sin cos xz + sin^2 zz (the second moments of d). The swing
 * inertia about c is then cos^2 (own + xx) - 2 sin cos xz + sin^2 zz. Bodies and point masses share a
 * frame: the 17 bodies and point masses make 7 composites, 7 passes over the Jacobians instead of 17. */
typedef struct {
    double mass;
    exc_vec2 com;              /* in the frame */
    double inertia;            /* in-plane, about com */
    double swing_xx, swing_xz, swing_zz; /* as above; a lone slender body: (its inertia, 0, 0) */
} composite;

typedef struct {
    exc_vec2 at; /* centre of mass in the frame */
    double mass, inertia;
} part;

static composite composite_of(const part *parts, int n)
{
    composite out;
    double own = 0.0, xx = 0.0, xz = 0.0, zz = 0.0;
    int k;
    memset(&out, 0, sizeof out);
    for (k = 0; k < n; k++) {
        out.mass += parts[k].mass;
        out.com.x += parts[k].mass * parts[k].at.x;
        out.com.z += parts[k].mass * parts[k].at.z;
        own += parts[k].inertia;
    }
    if (out.mass > 0.0) {
        out.com.x /= out.mass;
        out.com.z /= out.mass;
    }
    for (k = 0; k < n; k++) {
        const double dx = parts[k].at.x - out.com.x, dz = parts[k].at.z - out.com.z;
        xx += parts[k].mass * dx * dx;
        xz += parts[k].mass * dx * dz;
        zz += parts[k].mass * dz * dz;
    }
    out.inertia = own + xx + zz;
    out.swing_xx = own + xx;
    out.swing_xz = xz;
    out.swing_zz = zz;
    return out;
}

/* A composite whose centre of mass moves with frame c (at c's angle alpha). */
static void add_body(accumulator *acc, const frame *c, const composite *b)
{
    mech_terms *t = acc->terms;
    const double m = b->mass, I = b->inertia;
    const double cos2 = c->cos_angle * c->cos_angle, sin_sq = c->sin_angle * c->sin_angle;
    const double sin_double = 2.0 * c->sin_angle * c->cos_angle, cos_double = cos2 - sin_sq;
    /* d(swing inertia about the com)/d alpha */
    const double swing_slope = -sin_double * (b->swing_xx - b->swing_zz) - 2.0 * cos_double * b->swing_xz;
    double v[2] = {0.0, 0.0};
    int i, j;
    if (m == 0.0 && I == 0.0) {
        return;
    }
    /* planar bodies do not depend on theta1: its column is zero, and M is symmetric; nor on the
     * joints after the frame's in the chain */
    for (j = PLANAR; j < c->columns; j++) {
        v[0] += c->jp[0][j] * acc->qd[j];
        v[1] += c->jp[1][j] * acc->qd[j];
    }
    for (i = PLANAR; i < c->columns; i++) {
        for (j = i; j < c->columns; j++) {
            t->mass_matrix[i][j] += m * (c->jp[0][i] * c->jp[0][j] + c->jp[1][i] * c->jp[1][j]) + I * c->ja[i] * c->ja[j];
        }
        t->coriolis[i] += m * (c->jp[0][i] * c->ap.x + c->jp[1][i] * c->ap.z) + I * c->ja[i] * c->aa;
        t->gravity[i] += m * acc->gravity * c->jp[1][i];
        acc->swing_inertia_gradient[i] += 2.0 * m * c->p.x * c->jp[0][i] + swing_slope * c->ja[i];
    }
    acc->swing_inertia += m * c->p.x * c->p.x + cos2 * b->swing_xx - sin_double * b->swing_xz + sin_sq * b->swing_zz;
    t->kinetic += 0.5 * m * (v[0] * v[0] + v[1] * v[1]) + 0.5 * I * c->omega * c->omega;
    t->potential += m * acc->gravity * c->p.z;
}

/* The parts fixed to frame f, as one composite at their centre of mass. */
static void add_parts(accumulator *acc, const frame *f, const part *parts, int n)
{
    const composite b = composite_of(parts, n);
    frame com = *f;
    move(&com, b.com.x, b.com.z);
    add_body(acc, &com, &b);
}

/* d^2 length / d q^2 of each cylinder on its joint, from the slopes of exc_actuators_from_linkage.
 * Hinge triangle: len^2 = a^2 + b^2 - 2 a b cos(phi), so len' = a b sin(phi) / len and
 * len'' = (a b cos(phi) - len'^2) / len. Bucket: len^2 = |J - H|^2 with J' = r' n, n = perp(J - K)
 * (r: the rocker's angle) and n' = -r' (J - K), so len'' = (|J'|^2 + (J - H).J'' - len'^2) / len,
 * J'' = r'' n - r'^2 (J - K). The swing and the telescope are linear. */
static void actuator_curvatures(const exc_geometry *g, const double q[EXC_NQ], const exc_bucket_linkage *k,
                                const double act[EXC_NACT], const double slope[EXC_NACT], double out[EXC_NACT])
{
    const exc_hinge_triangle *triangles[2] = {&g->boom, &g->arm};
    const exc_vec2 arm = {k->J.x - g->K_in_inner_arm.x, k->J.z - g->K_in_inner_arm.z};
    const exc_vec2 cylinder = {k->J.x - g->H_in_inner_arm.x, k->J.z - g->H_in_inner_arm.z};
    const exc_vec2 normal = {-arm.z, arm.x};
    const double rate = k->rocker_rate, arm_squared = arm.x * arm.x + arm.z * arm.z;
    int i;
    for (i = 0; i < 2; i++) {
        const exc_hinge_triangle *t = triangles[i];
        const double product = t->r_fixed * t->r_moving;
        out[EXC_BOOM + i] = (product * cos(q[EXC_Q_THETA2 + i] + t->offset) - slope[EXC_BOOM + i] * slope[EXC_BOOM + i])
                            / act[EXC_BOOM + i];
    }
    out[EXC_SWING] = 0.0;
    out[EXC_TELE] = 0.0;
    out[EXC_BUCKET] = (rate * rate * arm_squared
                       + k->rocker_curvature * (cylinder.x * normal.x + cylinder.z * normal.z)
                       - rate * rate * (cylinder.x * arm.x + cylinder.z * arm.z)
                       - slope[EXC_BUCKET] * slope[EXC_BUCKET]) / act[EXC_BUCKET];
}

int mech_equations(const mech_params *p, double payload_mass, const double q[EXC_NQ], const double qd[EXC_NQ],
                   mech_terms *out)
{
    const exc_geometry *g = &p->geometry;
    const double *cyl = p->cylinder_mass;
    exc_bucket_linkage linkage;
    accumulator acc;
    frame upper, boom, outer_arm, inner_arm, bucket, pin_K, rocker, link, tip;
    double theta1_dot = qd[EXC_Q_THETA1];
    int i, status = exc_bucket_linkage_at(g, q[EXC_Q_THETA4], &linkage, NULL);
    if (status != EXC_OK) {
        return status;
    }
    memset(out, 0, sizeof *out);
    memset(&acc, 0, sizeof acc);
    acc.terms = out;
    acc.qd = qd;
    acc.gravity = p->gravity;
    acc.swing_inertia = p->upper_inertia;

    upper = fixed_frame((exc_vec2){0.0, 0.0});
    boom = upper;
    move(&boom, g->a1, g->d1);
    turn(&boom, q[EXC_Q_THETA2], EXC_Q_THETA2, 1.0, 0.0, qd);
    outer_arm = boom;
    move(&outer_arm, g->a2, 0.0);
    turn(&outer_arm, q[EXC_Q_THETA3], EXC_Q_THETA3, 1.0, 0.0, qd);
    inner_arm = outer_arm;
    slide(&inner_arm, EXC_Q_A3, q, qd);
    bucket = inner_arm;
    turn(&bucket, q[EXC_Q_THETA4], EXC_Q_THETA4, 1.0, 0.0, qd);
    pin_K = inner_arm;
    move(&pin_K, g->K_in_inner_arm.x, g->K_in_inner_arm.z);
    /* the rocker's and the link's directions relative to the arm depend on theta4 alone */
    rocker = pin_K;
    turn(&rocker, linkage.rocker_angle, EXC_Q_THETA4, linkage.rocker_rate, linkage.rocker_curvature, qd);
    link = rocker;
    move(&link, g->rocker_KJ, 0.0);
    turn(&link, linkage.link_angle - linkage.rocker_angle, EXC_Q_THETA4, linkage.link_rate - linkage.rocker_rate,
         linkage.link_curvature - linkage.rocker_curvature, qd);

    {
        /* each body with the point masses on its frame; cylinders: half the mass at each pin */
        const double rocker_inertia = p->rocker_mass * g->rocker_KJ * g->rocker_KJ / 12.0;
        const double link_inertia = p->link_mass * g->link_JL * g->link_JL / 12.0;
        const part on_upper[] = {{g->A_in_upper, 0.5 * cyl[EXC_BOOM], 0.0}};
        const part on_boom[] = {{p->boom.com, p->boom.mass, p->boom.inertia},
                                {g->B_in_boom, 0.5 * cyl[EXC_BOOM], 0.0},
                                {g->D_in_boom, 0.5 * cyl[EXC_ARM], 0.0}};
        const part on_outer_arm[] = {{p->outer_arm.com, p->outer_arm.mass, p->outer_arm.inertia},
                                     {g->E_in_outer_arm, 0.5 * cyl[EXC_ARM], 0.0},
                                     {p->outer_arm.com, 0.5 * cyl[EXC_TELE], 0.0}};
        const part on_inner_arm[] = {{p->inner_arm.com, p->inner_arm.mass, p->inner_arm.inertia},
                                     {p->inner_arm.com, 0.5 * cyl[EXC_TELE], 0.0},
                                     {g->H_in_inner_arm, 0.5 * cyl[EXC_BUCKET], 0.0}};
        const part on_bucket[] = {{p->bucket.com, p->bucket.mass, p->bucket.inertia},
                                  {p->payload_com, payload_mass, 0.0}};
        const part on_rocker[] = {{{0.5 * g->rocker_KJ, 0.0}, p->rocker_mass, rocker_inertia}};
        const part on_link[] = {{{0.5 * g->link_JL, 0.0}, p->link_mass, link_inertia},
                                {{0.0, 0.0}, 0.5 * cyl[EXC_BUCKET], 0.0}};
        add_parts(&acc, &upper, on_upper, 1);
        add_parts(&acc, &boom, on_boom, 3);
        add_parts(&acc, &outer_arm, on_outer_arm, 3);
        add_parts(&acc, &inner_arm, on_inner_arm, 3);
        add_parts(&acc, &bucket, on_bucket, 2);
        add_parts(&acc, &rocker, on_rocker, 1);
        add_parts(&acc, &link, on_link, 2);
    }

    for (i = PLANAR; i < EXC_NQ; i++) {
        int j;
        for (j = PLANAR; j < i; j++) {
            out->mass_matrix[i][j] = out->mass_matrix[j][i];
        }
    }
    out->mass_matrix[EXC_Q_THETA1][EXC_Q_THETA1] = acc.swing_inertia;
    for (i = EXC_Q_THETA2; i < EXC_NQ; i++) {
        out->coriolis[EXC_Q_THETA1] += acc.swing_inertia_gradient[i] * qd[i] * theta1_dot;
        out->coriolis[i] -= 0.5 * theta1_dot * theta1_dot * acc.swing_inertia_gradient[i];
    }
    out->kinetic += 0.5 * acc.swing_inertia * theta1_dot * theta1_dot;
    tip = bucket;
    move(&tip, g->a4, 0.0);
    memcpy(out->tip_jacobian, tip.jp, sizeof out->tip_jacobian);
    out->tip[0] = tip.p.x;
    out->tip[1] = tip.p.z;
    out->tip_pitch = tip.angle;
    out->tip_pitch_cos = tip.cos_angle;
    out->tip_pitch_sin = tip.sin_angle;
    exc_actuators_from_linkage(g, q, &linkage, out->actuator, out->actuator_derivative);
    actuator_curvatures(g, q, &linkage, out->actuator, out->actuator_derivative, out->actuator_curvature);
    return EXC_OK;
}

int mech_params_default(mech_params *p, exc_violation *why)
{
    memset(p, 0, sizeof *p);
    p->gravity = EXC_MACHINE_ENVIRONMENT_GRAVITY;
    p->upper_inertia = EXC_MACHINE_BODIES_UPPER_INERTIA_SWING_AXIS;
    p->boom = (mech_body){EXC_MACHINE_BODIES_BOOM_MASS,
                          {EXC_MACHINE_BODIES_BOOM_COM_0, EXC_MACHINE_BODIES_BOOM_COM_1},
                          EXC_MACHINE_BODIES_BOOM_INERTIA};
    p->outer_arm = (mech_body){EXC_MACHINE_BODIES_OUTER_ARM_MASS,
                               {EXC_MACHINE_BODIES_OUTER_ARM_COM_0, EXC_MACHINE_BODIES_OUTER_ARM_COM_1},
                               EXC_MACHINE_BODIES_OUTER_ARM_INERTIA};
    p->inner_arm = (mech_body){EXC_MACHINE_BODIES_INNER_ARM_MASS,
                               {EXC_MACHINE_BODIES_INNER_ARM_COM_0, EXC_MACHINE_BODIES_INNER_ARM_COM_1},
                               EXC_MACHINE_BODIES_INNER_ARM_INERTIA};
    p->bucket = (mech_body){EXC_MACHINE_BODIES_BUCKET_MASS,
                            {EXC_MACHINE_BODIES_BUCKET_COM_0, EXC_MACHINE_BODIES_BUCKET_COM_1},
                            EXC_MACHINE_BODIES_BUCKET_INERTIA};
    p->rocker_mass = EXC_MACHINE_BODIES_ROCKER_MASS;
    p->link_mass = EXC_MACHINE_BODIES_LINK_MASS;
    p->cylinder_mass[EXC_BOOM] = EXC_MACHINE_CYLINDERS_BOOM_COUNT * EXC_MACHINE_CYLINDERS_BOOM_MASS;
    p->cylinder_mass[EXC_ARM] = EXC_MACHINE_CYLINDERS_ARM_COUNT * EXC_MACHINE_CYLINDERS_ARM_MASS;
    p->cylinder_mass[EXC_TELE] = EXC_MACHINE_CYLINDERS_TELE_COUNT * EXC_MACHINE_CYLINDERS_TELE_MASS;
    p->cylinder_mass[EXC_BUCKET] = EXC_MACHINE_CYLINDERS_BUCKET_COUNT * EXC_MACHINE_CYLINDERS_BUCKET_MASS;
    p->payload_com = (exc_vec2){EXC_MACHINE_BODIES_PAYLOAD_COM_IN_BUCKET_0, EXC_MACHINE_BODIES_PAYLOAD_COM_IN_BUCKET_1};
    return exc_geometry_default(&p->geometry, why);
}

size_t mech_params_size(void) { return sizeof(mech_params); }

int mech_equations_flat(const mech_params *p, double payload_mass, const double *q, const double *qd, double *out)
{
    mech_terms terms;
    int status = mech_equations(p, payload_mass, q, qd, &terms);
    if (status == EXC_OK) {
        memcpy(out, terms.mass_matrix, sizeof terms.mass_matrix);
        memcpy(out + 25, terms.coriolis, sizeof terms.coriolis);
        memcpy(out + 30, terms.gravity, sizeof terms.gravity);
        memcpy(out + 35, terms.tip_jacobian, sizeof terms.tip_jacobian);
        out[45] = terms.kinetic;
        out[46] = terms.potential;
    }
    return status;
}
