/* Forces at the cylinders and at the bucket tip (see contact.h). */
#include "contact.h"

#include <math.h>

#define PI 3.14159265358979323846
#define DEG (PI / 180.0)

/* Stribeck friction (Armstrong-Helouvry; Simscape's translational friction): the force falls from
 * the breakaway level to the Coulomb level over the Stribeck velocity, plus viscous friction; the
 * tanh makes it pass smoothly through zero speed instead of jumping, over a speed widened at high
 * chamber pressures so that the seal never acts stiffer than max_damping. */
double seal_stribeck(const friction_params *f, double velocity)
{
    double ratio = velocity / f->stribeck_velocity;
    return exp(-ratio * ratio);
}

double seal_friction(const friction_params *f, double velocity, double stribeck, double pressure_sum_gauge,
                     double count)
{
    double coulomb = f->coulomb_preload + f->coulomb_pressure_coeff * fmax(pressure_sum_gauge, 0.0);
    double breakaway = f->breakaway_ratio * coulomb;
    double level = coulomb + (breakaway - coulomb) * stribeck;
    double smoothing = fmax(f->smoothing_velocity, breakaway / f->max_damping);
    return -count * (level * tanh(velocity / smoothing) + f->viscous * velocity);
}

/* d(seal_friction)/d(pressure_sum_gauge): through the Coulomb level, which also sets the
 * breakaway level and, at high pressures, the smoothing speed. */
double seal_friction_pressure_slope(const friction_params *f, double velocity, double pressure_sum_gauge,
                                    double count)
{
    const double coulomb_slope = pressure_sum_gauge > 0.0 ? f->coulomb_pressure_coeff : 0.0;
    const double coulomb = f->coulomb_preload + f->coulomb_pressure_coeff * fmax(pressure_sum_gauge, 0.0);
    const double breakaway = f->breakaway_ratio * coulomb;
    const double ratio = velocity / f->stribeck_velocity;
    const double stribeck = exp(-ratio * ratio);
    const double level = coulomb + (breakaway - coulomb) * stribeck;
    const double level_slope = coulomb_slope * (1.0 + (f->breakaway_ratio - 1.0) * stribeck);
    const int widened = breakaway / f->max_damping > f->smoothing_velocity;
    const double smoothing = widened ? breakaway / f->max_damping : f->smoothing_velocity;
    const double smoothing_slope = widened ? f->breakaway_ratio * coulomb_slope / f->max_damping : 0.0;
    const double t = tanh(velocity / smoothing);
    /* d tanh(v / s)/ds = -(1 - tanh^2) v / s^2 */
    return -count * (level_slope * t - level * (1.0 - t * t) * velocity / (smoothing * smoothing) * smoothing_slope);
}

/* Kelvin-Voigt contact that may push but never pull: the damper acts only while the sum stays
 * repulsive, so the stop can only take energy out of the motion. The damping grows in over the
 * first tenth of a millimetre, so the force stays continuous when the rod leaves the stop. */
double end_stop_force(const end_stop_params *s, double length, double velocity, double len_min, double len_max,
                      double effective_mass)
{
    const double damping_onset = 1e-4; /* m */
    double damping = 2.0 * s->damping_ratio * sqrt(s->stiffness * effective_mass);
    double penetration = length < len_min ? len_min - length : length - len_max;
    double force;
    if (penetration <= 0.0) {
        return 0.0;
    }
    damping *= fmin(penetration / damping_onset, 1.0);
    /* velocity into the stop is positive at the upper end, negative at the lower end */
    force = fmax(0.0, s->stiffness * penetration + damping * (length < len_min ? -velocity : velocity));
    return length < len_min ? force : -force;
}

double ground_height(const soil_params *s, double x)
{
    int i, count = 1;
    while (count < SOIL_PROFILE_POINTS && s->profile_x[count] > s->profile_x[count - 1]) {
        count++;
    }
    if (count == 1 || x <= s->profile_x[0]) {
        return s->profile_z[0];
    }
    for (i = 1; i < count; i++) {
        if (x <= s->profile_x[i]) {
            double w = (x - s->profile_x[i - 1]) / (s->profile_x[i] - s->profile_x[i - 1]);
            return s->profile_z[i - 1] + w * (s->profile_z[i] - s->profile_z[i - 1]);
        }
    }
    return s->profile_z[count - 1];
}

/* McKyes (1985), Soil Cutting and Tillage, ch. 4: F = w (gamma d^2 N_gamma + c d N_c + q d N_q
 * + c_a d N_a) with, for rake alpha, soil friction phi, soil-metal friction delta and failure
 * angle beta, the common denominator D = cos(alpha + delta) + sin(alpha + delta) cot(beta + phi):
 *   N_gamma = (cot alpha + cot beta) / (2 D),  N_c = (1 + cot beta cot(beta + phi)) / D,
 *   N_q = (cot alpha + cot beta) / D,          N_a = (1 - cot alpha cot(beta + phi)) / D. */
/* What depends on the cut and not on the failure plane: per width, the weights of N_gamma, N_c,
 * N_q, N_a, and the rake's trigonometry. */
typedef struct {
    double weight, cohesion, surcharge, adhesion; /* rho g d^2, c d, q d, c_a d */
    double cot_rake, cos_rake_friction, sin_rake_friction, tan_friction;
} fee_cut;

static fee_cut fee_setup(const soil_params *s, double depth, double rake)
{
    fee_cut cut;
    cut.weight = s->density * s->gravity * depth * depth;
    cut.cohesion = s->cohesion * depth;
    cut.surcharge = s->surcharge * depth;
    cut.adhesion = s->adhesion * depth;
    cut.cot_rake = 1.0 / tan(rake);
    cut.cos_rake_friction = cos(rake + s->metal_friction);
    cut.sin_rake_friction = sin(rake + s->metal_friction);
    cut.tan_friction = tan(s->friction_angle);
    return cut;
}

static double fee_on_plane(const fee_cut *cut, double beta)
{
    /* cot(beta + phi) = (1 - tan beta tan phi) / (tan beta + tan phi): one tangent per plane */
    double tan_b = tan(beta), cot_b = 1.0 / tan_b;
    double cot_bp = (1.0 - tan_b * cut->tan_friction) / (tan_b + cut->tan_friction);
    double denominator = cut->cos_rake_friction + cut->sin_rake_friction * cot_bp;
    double wedge = cut->cot_rake + cot_b;
    if (!(denominator > 1e-6)) {
        return INFINITY; /* no equilibrium of the wedge on this failure plane */
    }
    return (0.5 * cut->weight * wedge + cut->cohesion * (1.0 + cot_b * cot_bp) + cut->surcharge * wedge
            + cut->adhesion * (1.0 - cut->cot_rake * cot_bp)) / denominator;
}

/* The soil fails on the plane that needs the least force (passive earth pressure): scan beta,
 * then refine the best bracket by successive parabolic interpolation (the force is smooth and
 * convex near its minimum, so a few steps reach round-off). The wedge is in equilibrium only on
 * planes with D = sin(alpha + delta + beta + phi) / sin(beta + phi) > 0, beta < pi - alpha - delta
 * - phi, and the force grows without bound towards both ends of (0, that): the scan spans it, up
 * to 88 deg (from 2 deg, the same share of it below). A fixed scan from 12.75 deg missed the
 * whole window of a steep blade in a high-friction soil (phi + delta above 67 deg at a vertical
 * blade) and gave an infinite force. With the rake at most 90 deg the window is never empty while
 * phi + delta < 90 deg, which the declared ranges of the two angles keep (mechanics.c). */
static double least_force_plane(const soil_params *s, double depth, double rake, double *force)
{
    const double hi = fmin(88.0 * DEG, PI - rake - s->metal_friction - s->friction_angle);
    const double lo = hi * (2.0 / 88.0);
    const int scan = 8;
    double step = (hi - lo) / scan, x[3], f[3], best = INFINITY;
    int i, best_i = 1;
    const fee_cut cut = fee_setup(s, depth, rake);
    for (i = 1; i < scan; i++) {
        double value = fee_on_plane(&cut, lo + i * step);
        if (value < best) {
            best = value;
            best_i = i;
        }
    }
    for (i = 0; i < 3; i++) {
        x[i] = lo + (best_i - 1 + i) * step;
        f[i] = fee_on_plane(&cut, x[i]);
    }
    for (i = 0; i < 4 && isfinite(f[0]) && isfinite(f[2]); i++) {
        /* vertex of the parabola through the three points, kept inside the bracket */
        double d1 = (x[1] - x[0]) * (f[1] - f[2]), d2 = (x[1] - x[2]) * (f[1] - f[0]);
        double denominator = 2.0 * (d1 - d2), vertex, value;
        if (fabs(denominator) < 1e-300) {
            break;
        }
        vertex = x[1] - ((x[1] - x[0]) * d1 - (x[1] - x[2]) * d2) / denominator;
        if (!(vertex > x[0] && vertex < x[2])) {
            break;
        }
        value = fee_on_plane(&cut, vertex);
        if (vertex < x[1]) {
            if (value < f[1]) {
                x[2] = x[1], f[2] = f[1], x[1] = vertex, f[1] = value;
            } else {
                x[0] = vertex, f[0] = value;
            }
        } else {
            if (value < f[1]) {
                x[0] = x[1], f[0] = f[1], x[1] = vertex, f[1] = value;
            } else {
                x[2] = vertex, f[2] = value;
            }
        }
    }
    *force = f[1];
    return x[1];
}

void soil_cutting(const soil_params *s, const double tip[3], const double tip_velocity[3], const double blade_up[3],
                  soil_cut *out)
{
    double speed_h = hypot(tip_velocity[0], tip_velocity[1]);
    double speed = sqrt(speed_h * speed_h + tip_velocity[2] * tip_velocity[2]);
    double back_x, back_y, along, per_width, scale, smoothing, inverse_speed_h;
    int k;
    out->depth = fmax(0.0, ground_height(s, tip[0]) - tip[2]);
    out->magnitude = 0.0;
    out->rake = out->failure = 0.0;
    for (k = 0; k < 3; k++) {
        out->force[k] = 0.0;
    }
    if (out->depth <= 0.0) {
        return;
    }
    /* Rake: the blade's angle from the horizontal direction behind the cut (against the horizontal
     * motion), kept where McKyes' wedge applies. That direction fades out below the smoothing speed,
     * so the rake passes continuously through 90 deg when the horizontal motion reverses: a rake
     * that jumped there made the tip chatter about zero horizontal speed in explicit steps of a
     * microsecond. */
    inverse_speed_h = 1.0 / sqrt(speed_h * speed_h + s->smoothing_velocity * s->smoothing_velocity);
    back_x = -tip_velocity[0] * inverse_speed_h;
    back_y = -tip_velocity[1] * inverse_speed_h;
    along = blade_up[0] * back_x + blade_up[1] * back_y;
    out->rake = fmin(fmax(atan2(blade_up[2], along), 10.0 * DEG), 90.0 * DEG);
    out->failure = least_force_plane(s, out->depth, out->rake, &per_width);
    out->magnitude = s->width * per_width;
    /* against the velocity, fading in over the smoothing speed so the force is continuous at rest;
     * a deep cut widens that speed so the soil never acts stiffer than max_damping */
    smoothing = fmax(s->smoothing_velocity, out->magnitude / s->max_damping);
    scale = -out->magnitude / sqrt(speed * speed + smoothing * smoothing);
    for (k = 0; k < 3; k++) {
        out->force[k] = scale * tip_velocity[k];
    }
}
