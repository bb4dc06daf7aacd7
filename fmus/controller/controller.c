/* Controller FMU: one sampled nonlinear PID loop per actuator (swing, boom, arm, tele, bucket),
 * like the paper's lower computer: it reads the measurement at each sample instant, computes the
 * valve command and holds it until the next sample.
 *
 * Control law (machine.toml [controller]; the paper names the constants ap, bp, cp, ai, ad):
 *
 *     u = kp(e)*e + ki(e)*integral(e) + kd*de/dt,
 *     kp(e) = ap + bp*(1 - sech(cp*e)),  ki(e) = ai*sech(ci*e),  kd = ad,
 *
 * so the proportional gain grows from ap at zero error to ap + bp at large error, and the integral
 * gain fades from ai with the error (integrating only near the target). e = reference - measured,
 * in m for the cylinders (measured: pin-to-pin length) and rad for the swing (measured: upper-frame
 * angle, not wrapped: the planner gives continuous references inside [-pi, pi]). A positive command
 * extends the cylinder or turns the swing towards positive angles.
 *
 * Discrete-time update at sample k, time t_k = t_0 + k*Ts (t_0: start time, Ts: sample_time), with
 * r_k, rdot_k, rddot_k, rdddot_k, y_k the reference, its rate, acceleration and jerk, and the
 * measurement at t_k:
 *
 *  (1) e_k = clamp(r_k, Lmin, Lmax) - clamp(y_k, Lmin, Lmax),  Lmax = Lmin + stroke
 *      for a cylinder (min_length, stroke: the cylinder's; the swing has no stroke ends, e = r - y).
 *      A reference at or beyond a stroke end asks for the stop, and a cylinder pressed into its
 *      stop's compliance (y beyond Lmax) has reached it: without the clamp that error of a few
 *      tenths of a mm pulled the telescope off its stop, the integral then pushed it back, and the
 *      valve crossed its overlap every second or two, switching the LS line between its two sides.
 *  (2) d_k = a*d_{k-1} + (1 - a)*(y_k - y_{k-1})/Ts,  a = tf/(tf + Ts)
 *      the measured rate through the first-order filter tf*d' + d = y' (backward Euler; tf = 0 is
 *      the plain backward difference). On the measurement, not the error, so that a reference step
 *      gives no derivative kick.
 *  (3) v_k = kp(e_k)*e_k + ki(e_k)*I_k - ad*d_k + kff_k*f_k - kpl*h_k,
 *      f_k = rdot_k + kff_acceleration*rddot_k + kff_jerk*rdddot_k
 *      kff_k = kff for f_k >= 0, kff*kff_negative_ratio for f_k < 0
 *      kff: velocity feedforward in command per (m/s) or per (rad/s); 0 disables it. The ratio
 *      lets a retracting cylinder, whose load often overruns it so that the meter-out edge sets
 *      its speed, take another gain than the extending one. The planned acceleration and jerk
 *      terms invert the flow-driven actuator's second-order lag: with the valve a flow source
 *      feeding an inertia J through oil of stiffness K, the flow that moves the load at the planned
 *      rate also has to cover the leakage at the accelerating pressure (~ rddot) and the
 *      compression of the oil as that pressure builds (~ rdddot): kff_acceleration = 2 zeta/w and
 *      kff_jerk = 1/w^2 of the loaded mode (Merritt, Hydraulic Control Systems, 1967).
 *      h_k = c*(h_{k-1} + pL_k - pL_{k-1}),  c = tpl/(tpl + Ts),  pL = pA - alpha*pB
 *      alpha = A_rod / A_cap = (bore^2 - rod^2) / bore^2 from the parameters c.bore and c.rod
 *      (the Hydraulics' cylinder of that channel), alpha = 1 for the swing motor (both ports act
 *      on the same displacement), so that pL is the piston force per cap area.
 *      dynamic load-pressure feedback (Merritt, Hydraulic Control Systems, 1967): the
 *      load pressure through a first-order high-pass filter of time constant tpl. The post-compensated valve is a flow
 *      source that adds no damping to the oil-spring/load mode; bleeding off flow in proportion to
 *      the load pressure's changes does, while the steady load pressure (holding, inertia during a
 *      long ramp) passes without effect. kpl = 0 disables it.
 *  (4) u_k = clamp(w(g_k*v_k), -1, 1), with the stroke-end limit g_k, 1 away from the stops:
 *          g = min(1, (2*Lmax - y_c - r_c)/band)   for v > 0 (towards Lmax),
 *          g = min(1, (y_c + r_c - 2*Lmin)/band)   for v < 0 (towards Lmin),
 *      y_c, r_c the clamped measurement and reference of (1), band = stroke_end_band; g = 0 where
 *      both are at that end (band = 0: g = 1 until then: the integral, which (1) no longer unwinds
 *      in the stop, would otherwise hold the valve open into it).
 *      As the reference comes to a stroke end and the cylinder reaches it, the push into the stop
 *      fades to zero over the last band: the stop holds the cylinder and the valve closes inside
 *      its overlap instead of feeding a standing cylinder (and the LS line) at the overlap edge.
 *      Continuous in r and y; g = 1 wherever r_c or y_c is a band or more from the end. The dead-band compensation:
 *          w(v) = sign(v)*(s + (1 - s)*(|v| - b))  for |v| >= b,
 *          w(v) = v*s/b                            for |v| < b   (b > 0; b = 0: w(0) = 0)
 *      The valve spool opens nothing for |u| <= s (spool_overlap, the hydraulics' machine.toml
 *      hydraulics.spool_overlap), so w makes the opening, proportional to (|u| - s)/(1 - s), equal
 *      to |v| - b beyond b. Below b (spool_overlap_ramp) w runs linearly through zero instead of
 *      jumping from -s to +s: round-off in the measurement (a derivative of 1e-14) would otherwise
 *      toggle the command between -s and +s at rest. The opening max(0, |v| - b) is continuous with
 *      a slope of at most 1. An opening of |v| beyond b, with the ramp only crossing the overlap
 *      below it, had the opening jump from 0 to b within 1 % of b: a held boom or arm whose command
 *      sat there switched its flow on and off at a gain of about 100, and the dig cycle's dump
 *      magnified a 1e-9 change of any parameter a thousandfold (studies/sensitivity.py).
 *  (5) I_{k+1} = I_k + Ts*e_k, except when the command is saturated and the error would drive it
 *      further (v_k > 1 and e_k > 0, or v_k < -1 and e_k < 0), or when the stroke-end limit holds
 *      the push back and the error would push further into that stop (g_k < 1 for v_k > 0 and
 *      e_k > 0, or for v_k < 0 and e_k < 0): then I_{k+1} = I_k (anti-windup by conditional
 *      integration; the integral does not wind against a stop).
 *  (6) u_k is held on [t_k, t_{k+1}): in Co-Simulation the command read after fmi2DoStep(t_k, h)
 *      is u_k, and the command read at a communication point t_{k+1} (after a step that ends there)
 *      is still u_k, sample k + 1 being taken at the start of the step from t_{k+1}.
 *
 * Start: at t_0 (fmi2ExitInitializationMode) I_0 = 0, d_{-1} = 0, y_{-1} = y_0, h_{-1} = 0,
 * pL_{-1} = pL_0, and sample 0 is
 * taken from the inputs set during initialization. Model Exchange: each later sample is a time
 * event (nextEventTime = t_{k+1}), taken in fmi2NewDiscreteStates from the inputs set at t_k.
 * Co-Simulation: fmi2DoStep(t, h) takes every sample with t <= t_k < t + h (within the framework's
 * time tolerance) from the inputs set for that step: a sample on a communication point takes the
 * inputs set at t_k, as in Model Exchange, so that 1 ms and 5 ms steps give the same commands for
 * any input signal; a step whose communication points miss the sample instants takes a sample
 * inside it from the inputs held over that step.
 */
#include <math.h>
#include <stddef.h>
#include <stdio.h>

#include "fmu_model.h"
#include "machine_defaults.h"
#include "shared_ranges.h"

enum { SWING, BOOM, ARM, TELE, BUCKET, CHANNEL_COUNT };

typedef struct {
    /* inputs */
    double reference;         /* r: planned position, m or rad */
    double reference_rate;    /* rdot: its rate, m/s or rad/s */
    double reference_acceleration; /* rddot */
    double reference_jerk;    /* rdddot */
    double measured;          /* y: cylinder length (m) or swing angle (rad) */
    double pressure_a;        /* pA: chamber or motor-port pressure, Pa */
    double pressure_b;        /* pB */
    /* output */
    double command;           /* u: valve command, 1 */
    /* parameters */
    double ap, bp, cp, ai, ci, ad, kff, tf, kff_negative_ratio, kpl, tpl, kff_acceleration, kff_jerk;
    double bore, rod;         /* m: the cylinder's piston and rod diameters (unused by the swing) */
    double min_length, stroke; /* m: the cylinder's Lmin and Lmax - Lmin (unused by the swing) */
    double low, high;         /* Lmin and Lmax at initialization; -inf and inf for the swing */
    double area_ratio;        /* alpha, from bore and rod at initialization */
    /* discrete states */
    double integral;          /* I_k */
    double rate_estimate;     /* d_{k-1}, then d_k */
    double previous_measured; /* y_{k-1} */
    double pressure_highpass; /* h_{k-1}, then h_k */
    double previous_load_pressure; /* pL_{k-1} */
} channel;

typedef struct {
    double sample_time;        /* Ts */
    double spool_overlap;      /* s */
    double spool_overlap_ramp; /* b */
    double stroke_end_band;    /* band of (4)'s stroke-end limit */
    channel channels[CHANNEL_COUNT];
    double first_sample_time; /* t_0 */
    long sample_index;        /* k of the last sample taken */
} controller;

static double sech(double x)
{
    return 1.0 / cosh(x); /* cosh overflows to inf for |x| > 710: sech -> 0, as it should */
}

/* (4) w(v): the command that opens the spool by |v| - ramp beyond its overlap, crossing the overlap below |v| = ramp. */
static double compensate_dead_band(double v, double overlap, double ramp)
{
    if (fabs(v) < ramp) {
        return v * overlap / ramp;
    }
    if (v > 0.0) {
        return overlap + (1.0 - overlap) * (v - ramp);
    }
    if (v < 0.0) {
        return -overlap + (1.0 - overlap) * (v + ramp);
    }
    return 0.0;
}

static double clamp_to_unit(double u)
{
    return u > 1.0 ? 1.0 : u < -1.0 ? -1.0 : u;
}

static double clamp_to(double x, double low, double high)
{
    return x > high ? high : x < low ? low : x;
}

/* (4) g: how much of a push towards a stroke end passes, from the clamped reference and measurement. */
static double stroke_end_limit(double v, double reference, double measured, double low, double high, double band)
{
    const double room = v > 0.0 ? (high - measured) + (high - reference) : (measured - low) + (reference - low);
    if (room >= band && room > 0.0) {
        return 1.0; /* also the swing: an infinite room */
    }
    return room > 0.0 ? room / band : 0.0; /* band 0: the push stops at the stop */
}

/* One sample of one loop: steps (1) to (5) of the header. */
static void sample(channel *ch, const controller *c)
{
    const double sample_time = c->sample_time;
    const double low = ch->low, high = ch->high;
    const double reference = clamp_to(ch->reference, low, high);
    const double measured = clamp_to(ch->measured, low, high);
    const double error = reference - measured;
    const double lag = ch->tf / (ch->tf + sample_time);
    const double kp = ch->ap + ch->bp * (1.0 - sech(ch->cp * error));
    const double ki = ch->ai * sech(ch->ci * error);
    const double load_pressure = ch->pressure_a - ch->area_ratio * ch->pressure_b;
    const double highpass = ch->tpl / (ch->tpl + sample_time);
    const double planned = ch->reference_rate + ch->kff_acceleration * ch->reference_acceleration
                           + ch->kff_jerk * ch->reference_jerk;
    const double feedforward = ch->kff * (planned < 0.0 ? ch->kff_negative_ratio : 1.0) * planned;
    double unsaturated, limit;
    int winding_up;
    ch->rate_estimate = lag * ch->rate_estimate + (1.0 - lag) * (ch->measured - ch->previous_measured) / sample_time;
    ch->pressure_highpass = highpass * (ch->pressure_highpass + load_pressure - ch->previous_load_pressure);
    unsaturated = kp * error + ki * ch->integral - ch->ad * ch->rate_estimate + feedforward
                  - ch->kpl * ch->pressure_highpass;
    limit = stroke_end_limit(unsaturated, reference, measured, low, high, c->stroke_end_band);
    ch->command = clamp_to_unit(compensate_dead_band(limit * unsaturated, c->spool_overlap, c->spool_overlap_ramp));
    winding_up = (unsaturated > 1.0 && error > 0.0) || (unsaturated < -1.0 && error < 0.0)
                 || (limit < 1.0 && unsaturated * error > 0.0);
    if (!winding_up) {
        ch->integral += sample_time * error;
    }
    ch->previous_measured = ch->measured;
    ch->previous_load_pressure = load_pressure;
}

/* alpha = A_rod / A_cap = 1 - (rod / bore)^2, the same as (bore^2 - rod^2) / bore^2 */
static double area_ratio(const channel *ch, int i)
{
    return i == SWING ? 1.0 : 1.0 - (ch->rod / ch->bore) * (ch->rod / ch->bore);
}

static double sample_instant(const controller *c, long k)
{
    return c->first_sample_time + (double)k * c->sample_time;
}

static double initialize(void *data, double start_time)
{
    controller *c = (controller *)data;
    int i;
    c->first_sample_time = start_time;
    c->sample_index = 0;
    for (i = 0; i < CHANNEL_COUNT; ++i) {
        channel *ch = &c->channels[i];
        ch->area_ratio = area_ratio(ch, i);
        ch->low = i == SWING ? -HUGE_VAL : ch->min_length; /* the swing turns without stops */
        ch->high = i == SWING ? HUGE_VAL : ch->min_length + ch->stroke;
        ch->integral = 0.0;
        ch->rate_estimate = 0.0;
        ch->previous_measured = ch->measured;
        ch->pressure_highpass = 0.0;
        ch->previous_load_pressure = ch->pressure_a - ch->area_ratio * ch->pressure_b;
        sample(ch, c);
    }
    return sample_instant(c, 1);
}

/* Time events are the sample instants; any other event leaves the held commands alone. */
static double event_update(void *data, double time, int sample_due)
{
    controller *c = (controller *)data;
    int i;
    (void)time; /* the sample instant is t_k by construction; time is t_k up to round-off */
    if (sample_due) {
        c->sample_index += 1;
        for (i = 0; i < CHANNEL_COUNT; ++i) {
            sample(&c->channels[i], c);
        }
    }
    return sample_instant(c, c->sample_index + 1);
}

/* ------------------------------------------------------------------------------------------------
 * Variables. Value reference = position: the controller-wide parameters, then per channel (in the
 * order above) the variables below.
 */
enum {
    REFERENCE,
    REFERENCE_RATE,
    REFERENCE_ACCELERATION,
    REFERENCE_JERK,
    MEASURED,
    COMMAND,
    AP,
    BP,
    CP,
    AI,
    CI,
    AD,
    KFF,
    TF,
    KFF_NEGATIVE_RATIO,
    PRESSURE_A,
    PRESSURE_B,
    KPL,
    TPL,
    KFF_ACCELERATION,
    KFF_JERK,
    CHANNEL_VARIABLE_COUNT
};
enum { VR_SAMPLE_TIME, VR_SPOOL_OVERLAP, VR_SPOOL_OVERLAP_RAMP, CONTROLLER_VARIABLE_COUNT };
#define VR(ch, variable) (CONTROLLER_VARIABLE_COUNT + (ch)*CHANNEL_VARIABLE_COUNT + (variable))
/* The cylinder channels' dimensions come after all channels, so that the others keep their references. */
enum { BORE, ROD, CYLINDER_VARIABLE_COUNT };
#define VR_CYLINDER(ch, variable) (VR(CHANNEL_COUNT, 0) + ((ch)-BOOM) * CYLINDER_VARIABLE_COUNT + (variable))
/* Their stroke ends, then the stroke-end band, after those, for the same reason. */
enum { MIN_LENGTH, STROKE, STROKE_VARIABLE_COUNT };
#define VR_STROKE(ch, variable) (VR_CYLINDER(CHANNEL_COUNT, 0) + ((ch)-BOOM) * STROKE_VARIABLE_COUNT + (variable))
#define VR_STROKE_END_BAND VR_STROKE(CHANNEL_COUNT, 0)
#define VARIABLE_COUNT (VR_STROKE_END_BAND + 1)

/* Units of a cylinder channel (position in m) and of the swing channel (position in rad). */
#define M_POSITION "m"
#define M_RATE "m/s"
#define M_PER_POSITION "1/m"
#define M_PER_POSITION_TIME "1/(m.s)"
#define M_TIME_PER_POSITION "s/m"
#define RAD_POSITION "rad"
#define RAD_RATE "rad/s"
#define RAD_PER_POSITION "1/rad"
#define RAD_PER_POSITION_TIME "1/(rad.s)"
#define RAD_TIME_PER_POSITION "s/rad"
#define M_ACCELERATION "m/s2"
#define M_JERK "m/s3"
#define RAD_ACCELERATION "rad/s2"
#define RAD_JERK "rad/s3"

#define MEMBER(ch, member) offsetof(controller, channels[ch].member)
#define TANK_PRESSURE (1e5 * EXC_MACHINE_HYDRAULICS_TANK_PRESSURE_BAR)
#define MID_STROKE(CYLINDER)                                                                        \
    (EXC_MACHINE_CYLINDERS_##CYLINDER##_LMIN + 0.5 * EXC_MACHINE_CYLINDERS_##CYLINDER##_STROKE)

#define INPUT(name_, description_, unit_, start_, offset_)                                          \
    {.name = name_, .description = description_, .unit = unit_, .type = FMU_REAL,                  \
     .causality = FMU_INPUT, .variability = FMU_CONTINUOUS, .start = start_, .offset = offset_}
#define TUNABLE(name_, description_, unit_, start_, range_, offset_)                                \
    {.name = name_, .description = description_, .unit = unit_, .type = FMU_REAL,                  \
     .causality = FMU_PARAMETER, .variability = FMU_TUNABLE, .initial = FMU_EXACT, .start = start_, \
     .range = range_, .offset = offset_}
#define GAIN(name_, description_, unit_, start_, range_, offset_)                                   \
    TUNABLE(name_, description_, unit_, start_, range_, offset_)

/* Declared ranges of the gains, per m for a cylinder and per rad for the swing alike (1 rad of swing
 * moves the tip about as far as 1 m of a cylinder stroke moves it): beyond every gain a tuning or
 * a sweep of this machine has tried (scenarios/, studies/: ap up to 30, ai up to 144, kff up to 10.6,
 * kpl up to 9.2e-9), up to where one gain alone saturates the valve at a resolution the measurement
 * does not have (1000/m: the full command at 1 mm of error). All of (1)-(5) is then finite: each
 * term is at most a gain times a bounded signal. */
#define PROPORTIONAL_RANGE FMU_BETWEEN(0.0, 1000.0)       /* ap, bp: the full command at 1 mm */
#define ERROR_SCALE_RANGE FMU_BETWEEN(0.0, 1e4)           /* cp, ci: the sech knee down to 0.1 mm */
#define INTEGRAL_RANGE FMU_BETWEEN(0.0, 1e4)              /* ai: 1 mm integrates to the full command in 0.1 s */
#define DERIVATIVE_RANGE FMU_BETWEEN(0.0, 100.0)          /* ad: the full command at 1 cm/s */
#define FEEDFORWARD_RANGE FMU_BETWEEN(0.0, 100.0)         /* kff: the full command at 1 cm/s */
#define NEGATIVE_RATIO_RANGE FMU_BETWEEN(0.0, 10.0)
#define ACCELERATION_FEEDFORWARD_RANGE FMU_BETWEEN(0.0, 10.0) /* s: 2 zeta / w of a loaded mode down to 0.2 rad/s */
#define JERK_FEEDFORWARD_RANGE FMU_BETWEEN(0.0, 10.0)     /* s2: 1 / w^2 down to 0.3 rad/s */
#define PRESSURE_FEEDBACK_RANGE FMU_BETWEEN(0.0, 1e-6)    /* kpl: the full command per bar of change */
#define FILTER_TIME_RANGE FMU_BETWEEN(0.0, 1.0)           /* tf, s: a corner down to 0.16 Hz */
#define HIGH_PASS_TIME_RANGE FMU_BETWEEN(0.0, 100.0)      /* tpl, s: a corner down to 1.6 mHz */
#define SPOOL_OVERLAP_RAMP_RANGE FMU_BETWEEN(0.0, 0.1)    /* below a tenth of the command */
#define STROKE_END_BAND_RANGE FMU_BETWEEN(0.0, 0.05)      /* m: a stop's compliance to a 5 cm cushion */

/* One channel's entries. channel_name: "boom"; measured_name: "length" or "angle"; U: M or RAD; GAINS: the
 * machine.toml [controller] table (CYLINDER or SWING) its seed gains come from. */
#define CHANNEL_VARIABLES(ch, channel_name, measured_name, measured_description, measured_start, U, GAINS)       \
    [VR(ch, REFERENCE)] = INPUT(channel_name ".reference", "planned position (master)", U##_POSITION,      \
                                measured_start, MEMBER(ch, reference)),                             \
    [VR(ch, REFERENCE_RATE)] = INPUT(channel_name ".reference_rate",                                        \
                                     "rate of the planned position, for the feedforward (master)", \
                                     U##_RATE, 0.0, MEMBER(ch, reference_rate)),                    \
    [VR(ch, REFERENCE_ACCELERATION)] = INPUT(channel_name ".reference_acceleration",                        \
                                             "acceleration of the planned position, for the feedforward (master)", \
                                             U##_ACCELERATION, 0.0, MEMBER(ch, reference_acceleration)), \
    [VR(ch, REFERENCE_JERK)] = INPUT(channel_name ".reference_jerk",                                        \
                                     "jerk of the planned position, for the feedforward (master)",  \
                                     U##_JERK, 0.0, MEMBER(ch, reference_jerk)),                    \
    [VR(ch, MEASURED)] = INPUT(channel_name "." measured_name, measured_description, U##_POSITION,              \
                               measured_start, MEMBER(ch, measured)),                               \
    [VR(ch, COMMAND)] =                                                                             \
        {.name = channel_name ".command",                                                                   \
         .description = "valve command held between samples; + extends the cylinder / turns the "  \
                        "swing positive",                                                           \
         .unit = "1",                                                                               \
         .type = FMU_REAL,                                                                          \
         .causality = FMU_OUTPUT,                                                                   \
         .variability = FMU_DISCRETE,                                                               \
         .initial = FMU_CALCULATED,                                                                 \
         .range = FMU_BETWEEN(-1.0, 1.0),                                                           \
         .offset = MEMBER(ch, command),                                                             \
         .depends_on = FMU_DEPENDS_ON(VR(ch, REFERENCE), VR(ch, REFERENCE_RATE), VR(ch, REFERENCE_ACCELERATION), \
                                      VR(ch, REFERENCE_JERK), VR(ch, MEASURED), VR(ch, PRESSURE_A), \
                                      VR(ch, PRESSURE_B)),                                          \
         .initially_depends_on = FMU_DEPENDS_ON(VR_SPOOL_OVERLAP, VR_SPOOL_OVERLAP_RAMP, VR(ch, REFERENCE), \
                                                VR(ch, REFERENCE_RATE), VR(ch, REFERENCE_ACCELERATION), \
                                                VR(ch, REFERENCE_JERK), VR(ch, MEASURED), VR(ch, AP), \
                                                VR(ch, BP), VR(ch, CP), VR(ch, KFF),                \
                                                VR(ch, KFF_NEGATIVE_RATIO), VR(ch, KFF_ACCELERATION), \
                                                VR(ch, KFF_JERK))},                                 \
    [VR(ch, AP)] = GAIN(channel_name ".ap", "kp(e) = ap + bp*(1 - sech(cp*e)): proportional gain at zero error", \
                        U##_PER_POSITION, EXC_MACHINE_CONTROLLER_##GAINS##_AP, PROPORTIONAL_RANGE, \
                        MEMBER(ch, ap)),     \
    [VR(ch, BP)] = GAIN(channel_name ".bp", "kp(e) = ap + bp*(1 - sech(cp*e)): added proportional gain at large error", \
                        U##_PER_POSITION, EXC_MACHINE_CONTROLLER_##GAINS##_BP, PROPORTIONAL_RANGE, \
                        MEMBER(ch, bp)),     \
    [VR(ch, CP)] = GAIN(channel_name ".cp", "kp(e) = ap + bp*(1 - sech(cp*e)): how fast kp grows with the error", \
                        U##_PER_POSITION, EXC_MACHINE_CONTROLLER_##GAINS##_CP, ERROR_SCALE_RANGE, \
                        MEMBER(ch, cp)),     \
    [VR(ch, AI)] = GAIN(channel_name ".ai", "ki(e) = ai*sech(ci*e): integral gain at zero error",           \
                        U##_PER_POSITION_TIME, EXC_MACHINE_CONTROLLER_##GAINS##_AI, INTEGRAL_RANGE, \
                        MEMBER(ch, ai)), \
    [VR(ch, CI)] = GAIN(channel_name ".ci",                                                                 \
                        "ki(e) = ai*sech(ci*e): how fast ki fades with the error (default: the "    \
                        "machine file's cp; set it with cp when sweeping cp)",                      \
                        U##_PER_POSITION, EXC_MACHINE_CONTROLLER_##GAINS##_CP, ERROR_SCALE_RANGE, MEMBER(ch, ci)),     \
    [VR(ch, AD)] = GAIN(channel_name ".ad", "kd = ad: derivative gain, on the filtered measured rate",      \
                        U##_TIME_PER_POSITION, EXC_MACHINE_CONTROLLER_##GAINS##_AD, DERIVATIVE_RANGE, \
                        MEMBER(ch, ad)), \
    [VR(ch, KFF)] = GAIN(channel_name ".kff", "velocity feedforward kff*reference_rate; 0 disables it",     \
                         U##_TIME_PER_POSITION, 0.0, FEEDFORWARD_RANGE, MEMBER(ch, kff)),                              \
    [VR(ch, TF)] = GAIN(channel_name ".tf", "time constant of the first-order filter on the measured rate", \
                        "s", EXC_MACHINE_CONTROLLER_DERIVATIVE_FILTER_TIME, FILTER_TIME_RANGE, \
                        MEMBER(ch, tf)),                                                            \
    [VR(ch, KFF_NEGATIVE_RATIO)] = GAIN(channel_name ".kff_negative_ratio",                                 \
                                        "feedforward gain for negative reference rates, as a fraction of kff", \
                                        "1", 1.0, NEGATIVE_RATIO_RANGE, MEMBER(ch, kff_negative_ratio)),                  \
    [VR(ch, PRESSURE_A)] = INPUT(channel_name ".pA", "pressure of port A, fed for a positive command (hydraulics)", \
                                 "Pa", TANK_PRESSURE, MEMBER(ch, pressure_a)),                      \
    [VR(ch, PRESSURE_B)] = INPUT(channel_name ".pB", "pressure of port B, fed for a negative command (hydraulics)", \
                                 "Pa", TANK_PRESSURE, MEMBER(ch, pressure_b)),                      \
    [VR(ch, KPL)] = GAIN(channel_name ".kpl",                                                               \
                         "dynamic load-pressure feedback: command per Pa of high-passed pA - alpha*pB; 0 disables it", \
                         "1/Pa", 0.0, PRESSURE_FEEDBACK_RANGE, MEMBER(ch, kpl)),                              \
    [VR(ch, TPL)] = GAIN(channel_name ".tpl", "time constant of the high-pass filter on the load pressure", \
                         "s", EXC_MACHINE_CONTROLLER_PRESSURE_FEEDBACK_TIME, HIGH_PASS_TIME_RANGE, \
                         MEMBER(ch, tpl)),     \
    [VR(ch, KFF_ACCELERATION)] = GAIN(channel_name ".kff_acceleration",                                     \
                                      "feedforward of the planned acceleration, as a time: kff*(rdot + this*rddot + ...)", \
                                      "s", 0.0, ACCELERATION_FEEDFORWARD_RANGE, MEMBER(ch, kff_acceleration)),                      \
    [VR(ch, KFF_JERK)] = GAIN(channel_name ".kff_jerk",                                                     \
                              "feedforward of the planned jerk, as a squared time: kff*(... + this*rdddot)", \
                              "s2", 0.0, JERK_FEEDFORWARD_RANGE, MEMBER(ch, kff_jerk))

/* A cylinder channel's piston and rod diameters. CYLINDER: the machine.toml [cylinders] key in capitals. */
#define DIMENSION(name_, description_, start_, range_, offset_)                                     \
    {.name = name_, .description = description_, .unit = "m", .type = FMU_REAL,                    \
     .causality = FMU_PARAMETER, .variability = FMU_FIXED, .initial = FMU_EXACT, .start = start_,   \
     .range = range_, .offset = offset_}
#define CYLINDER_VARIABLES(ch, channel_name, CYLINDER)                                              \
    [VR_CYLINDER(ch, BORE)] = DIMENSION(channel_name ".bore",                                       \
                                        "piston diameter: alpha = 1 - (rod/bore)^2 (match the hydraulics' " \
                                        channel_name ".bore)",                                      \
                                        EXC_MACHINE_CYLINDERS_##CYLINDER##_BORE, BORE_RANGE,    \
                                        MEMBER(ch, bore)),                                          \
    [VR_CYLINDER(ch, ROD)] = DIMENSION(channel_name ".rod",                                         \
                                       "rod diameter, less than the bore (match the hydraulics' "   \
                                       channel_name ".rod)",                                        \
                                       EXC_MACHINE_CYLINDERS_##CYLINDER##_ROD, ROD_RANGE,   \
                                       MEMBER(ch, rod))

/* A cylinder channel's stroke ends. CYLINDER: the machine.toml [cylinders] key in capitals. */
#define STROKE_VARIABLES(ch, channel_name, CYLINDER)                                                \
    [VR_STROKE(ch, MIN_LENGTH)] = DIMENSION(channel_name ".min_length",                             \
                                            "pin-to-pin length fully retracted: a stroke end of (1) and (4) " \
                                            "(match the hydraulics' " channel_name ".min_length)",  \
                                            EXC_MACHINE_CYLINDERS_##CYLINDER##_LMIN, MIN_LENGTH_RANGE, \
                                            MEMBER(ch, min_length)),                                \
    [VR_STROKE(ch, STROKE)] = DIMENSION(channel_name ".stroke",                                     \
                                        "stroke: min_length + stroke is the other end (match the hydraulics' " \
                                        channel_name ".stroke)",                                    \
                                        EXC_MACHINE_CYLINDERS_##CYLINDER##_STROKE, STROKE_RANGE,  \
                                        MEMBER(ch, stroke))

static const fmu_variable variables[VARIABLE_COUNT] = {
    [VR_SAMPLE_TIME] = {.name = "sample_time",
                        .description = "sample period of all loops; each sample is a time event",
                        .unit = "s",
                        .type = FMU_REAL,
                        .causality = FMU_PARAMETER,
                        .variability = FMU_FIXED,
                        .initial = FMU_EXACT,
                        .start = EXC_MACHINE_CONTROLLER_SAMPLE_TIME,
                        /* a lower computer of a hydraulic machine samples at 10 Hz to 10 kHz; the
                         * lower bound also keeps a step's samples countable (fmu_fmi2.c refuses a
                         * step of more than 1e5 time events: 10 s at 1e-4 s) */
                        .range = FMU_BETWEEN(1e-4, 0.1),
                        .offset = offsetof(controller, sample_time)},
    [VR_SPOOL_OVERLAP] = TUNABLE("spool_overlap",
                                 "valve dead band compensated: the command fraction that opens no spool "
                                 "(match the hydraulics' spool_overlap; 0 disables)",
                                 "1", EXC_MACHINE_HYDRAULICS_SPOOL_OVERLAP, SPOOL_OVERLAP_RANGE,
                                 offsetof(controller, spool_overlap)),
    [VR_SPOOL_OVERLAP_RAMP] = TUNABLE("spool_overlap_ramp",
                                      "below this |command| the dead-band compensation crosses the overlap "
                                      "linearly and opens nothing; beyond it the opening is |command| minus this "
                                      "(no jump in the spool or in the opening); 0: the exact jump",
                                      "1", EXC_MACHINE_CONTROLLER_SPOOL_OVERLAP_RAMP, SPOOL_OVERLAP_RAMP_RANGE,
                                      offsetof(controller, spool_overlap_ramp)),
    CHANNEL_VARIABLES(SWING, "swing", "angle", "measured upper-frame angle (mechanics)", 0.0, RAD, SWING),
    CHANNEL_VARIABLES(BOOM, "boom", "length", "measured pin-to-pin cylinder length (mechanics)",
                      MID_STROKE(BOOM), M, CYLINDER),
    CHANNEL_VARIABLES(ARM, "arm", "length", "measured pin-to-pin cylinder length (mechanics)", MID_STROKE(ARM),
                      M, CYLINDER),
    CHANNEL_VARIABLES(TELE, "tele", "length", "measured pin-to-pin cylinder length (mechanics)",
                      MID_STROKE(TELE), M, CYLINDER),
    CHANNEL_VARIABLES(BUCKET, "bucket", "length", "measured pin-to-pin cylinder length (mechanics)",
                      MID_STROKE(BUCKET), M, CYLINDER),
    CYLINDER_VARIABLES(BOOM, "boom", BOOM),
    CYLINDER_VARIABLES(ARM, "arm", ARM),
    CYLINDER_VARIABLES(TELE, "tele", TELE),
    CYLINDER_VARIABLES(BUCKET, "bucket", BUCKET),
    STROKE_VARIABLES(BOOM, "boom", BOOM),
    STROKE_VARIABLES(ARM, "arm", ARM),
    STROKE_VARIABLES(TELE, "tele", TELE),
    STROKE_VARIABLES(BUCKET, "bucket", BUCKET),
    [VR_STROKE_END_BAND] = TUNABLE("stroke_end_band",
                                   "a push towards a stroke end the reference is at fades to zero over this "
                                   "last length of the cylinder's travel; 0: only at the stop",
                                   "m", EXC_MACHINE_CONTROLLER_STROKE_END_BAND, STROKE_END_BAND_RANGE,
                                   offsetof(controller, stroke_end_band)),
};

static const char *const channel_names[CHANNEL_COUNT] = {"swing", "boom", "arm", "tele", "bucket"};

/* A rod as thick as the bore leaves no rod-side area: alpha would be 0 or negative. */
static int validate(const void *data, char *why, size_t why_size)
{
    const controller *c = (const controller *)data;
    int i;
    for (i = BOOM; i < CHANNEL_COUNT; ++i) {
        const channel *ch = &c->channels[i];
        if (!(ch->rod < ch->bore)) {
            snprintf(why, why_size, "%s.rod = %g m is outside its allowed range [%g, %g) m: it must be smaller than "
                     "%s.bore = %g m", channel_names[i], ch->rod, ROD_RANGE->min, ch->bore, channel_names[i], ch->bore);
            return 1;
        }
    }
    return 0;
}

const fmu_model fmu_model_definition = {
    .identifier = "Controller",
    .description = "Sampled nonlinear PID per actuator (swing, boom, arm, tele, bucket): derivative on the "
                   "filtered measurement, conditional-integration anti-windup, velocity, acceleration and jerk "
                   "feedforward, dynamic load-pressure feedback and valve dead-band compensation; commands in [-1, 1]",
    .version = "1.0",
    .variables = variables,
    .variable_count = VARIABLE_COUNT,
    .data_size = sizeof(controller),
    .data_version = 5,
    .default_experiment = {.start_time = 0.0,
                           .stop_time = 10.0,
                           .tolerance = 1e-6,
                           .step_size = EXC_MACHINE_COSIM_MACRO_STEP},
    .validate = validate,
    .initialize = initialize,
    .event_update = event_update,
};
