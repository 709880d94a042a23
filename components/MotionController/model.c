/* MotionController: the control computer between the kinematics and the drives.
 *
 * Sampled at t_k = startTime + k Ts. At each sample k, for each leg i:
 *
 *   r_k   = clamp(setpoint, stroke_min, stroke_max)                     stroke
 *   v_k   = clamp(v*(r_k - x_(k-1)), v_(k-1) - a_max Ts, v_(k-1) + a_max Ts),
 *           clamped to [-v_max, v_max]                                   shaper
 *   x_k   = x_(k-1) + v_k Ts            (exactly r_k on the landing step, see shape)
 *   y_k   = x_(k-N), w_k = v_(k-N)                                       delay
 *   q_ref = round(y_k P) / P            (y_k when P = 0)                 quantisation
 *   qf_k  = b0 q_k + (1 - b0) q_(k-1),  dq_k = (qf_k - qf_(k-1)) / Ts    velocity estimate
 *   u_k   = sat(kp kv (q_ref - q_k) - kv dq_k + ud_k, u_sat)             cascade (mode 1)
 *
 * with ud_k the additive drive disturbance disturbance[i].drive at the sample (default 0).
 *
 * v*(e) is the largest velocity from which the shaper can still stop exactly at the
 * target with decelerations of a_max Ts per sample (stop_velocity below), so a reachable
 * target is met in minimum time without overshoot (shaper.mode = 0). The tracking shaper
 * (shaper.mode = 1) applies the same profile in the frame moving with the setpoint:
 *
 *   u_k = (r_k - r_(k-1)) / Ts,  d_k = r_(k-1) - x_(k-1),  v* = u_k + v*(d_k)
 *
 * so while x sits on the setpoint (d = 0) and u stays within the limits (|u_k| <= v_max,
 * |u_k - v_(k-1)| <= a_max Ts) it follows the setpoint exactly, x_k = r_k; otherwise it
 * moves at the limits and closes the gap d from behind with the stop profile. Quantisation is memoryless, so the
 * buffer holds the unquantised x and the quantiser acts on the delayed value.
 *
 * DoStep(t, h) processes every sample with t_k in [t, t + h) in order, with the inputs set
 * before the call; between samples the outputs hold. A step over more than MAX_SAMPLES
 * samples is an error before any of them is processed, so every call does bounded work.
 * See README.md.
 */
#include "fmi_common.h"

#include <float.h>
#include <limits.h>
#include <math.h>

/* N_LEGS and DELAY_MAX are the [sizes] of variables.toml: the ring buffer delay.position has
 * N_LEGS * DELAY_MAX slots. */
/* A sample instant within this fraction of Ts before t + h belongs to the next step. */
#define SAMPLE_TOLERANCE 1e-6
/* The shortest controller.period, the `min` of variables.toml: a 1 MHz control loop. The
 * most samples one DoStep may process, as the description of controller.period states
 * (tests/components/test_motion_controller.py keeps both in step with the model description). */
#define MIN_PERIOD 1e-6
#define MAX_SAMPLES 100000
/* sample.next is a Float64 holding an integer: exact below 2^53. */
#define COUNTER_LIMIT 9007199254740992.0

static double clamp(double value, double lo, double hi) {
    return value < lo ? lo : value > hi ? hi : value;
}

/* The largest speed from which a distance d >= 0 is covered exactly, ending at rest, by
 * velocities decreasing by dv = a Ts per sample: with n = floor(v / dv) the distance is
 *   f(v) = Ts [(n + 1) v - dv n (n + 1) / 2],
 * so n is the largest integer with dv Ts n (n + 1) / 2 <= d and v = d / ((n + 1) Ts) + n dv / 2. */
static double stop_velocity(double d, double a, double Ts, double *n_out) {
    const double dv = a * Ts;
    const double D = d / (dv * Ts);  /* distance in units of a Ts^2 */
    double n = floor((sqrt(1.0 + 8.0 * D) - 1.0) / 2.0);
    while (n > 0 && n * (n + 1) / 2 > D) n -= 1;
    while ((n + 1) * (n + 2) / 2 <= D) n += 1;
    *n_out = n;
    return d / ((n + 1) * Ts) + n * dv / 2;
}

/* The parameters a sample uses, read once per DoStep (products formed as the equations form
 * them, so the results are bit-identical): with them in locals the compiler need not read
 * them again after every store to the state. */
typedef struct {
    double Ts, a_max, dv;       /* controller.period, limit.acceleration, a_max Ts */
    double v_max, smin, smax;   /* limit.velocity, limit.stroke_min, limit.stroke_max */
    double P;                   /* quantisation.pulses_per_metre */
    double kpkv, kv, u_sat;     /* kp kv, kv, drive.saturation */
    double b0, b1;              /* velocity_filter.b0 and 1 - b0 */
    int mode, shaper_mode, N;   /* controller.mode, shaper.mode, delay.samples */
} Sampling;

static Sampling sampling(const ModelInstance *comp) {
    const Sampling c = {M(Ts), M(a_max), M(a_max) * M(Ts), M(v_max), M(stroke_min),
                        M(stroke_max), M(pulses_per_metre), M(kp) * M(kv), M(kv), M(u_sat),
                        M(b0), 1 - M(b0), M(mode), M(shaper_mode), M(delay_samples)};
    return c;
}

/* One sample of the minimum-time second-order shaper of leg i towards r. */
static void shape(ModelInstance *comp, const Sampling *c, int i, double r) {
    const double Ts = c->Ts, dv = c->dv;
    const double x = M(x[i]), v = M(v[i]), e = r - x;
    if (e == 0 && v == 0) return;                          /* at rest on the target */
    double n;
    const double v_stop = copysign(stop_velocity(fabs(e), c->a_max, Ts, &n), e);
    double v_next = clamp(v_stop, v - dv, v + dv);
    v_next = clamp(v_next, -c->v_max, c->v_max);
    const double x_next = x + v_next * Ts;
    /* The landing step ends exactly on r, at rest from the next sample on: either the stop
     * velocity covers e in one sample (n = 0), or the step reaches or passes r towards it
     * while the stop velocity allowed it up to the rounding of positions (the deceleration
     * profile accumulates rounding of about eps |x| / Ts in velocity). The velocity kept
     * is the one chosen under the limits, so rounding can neither overshoot r, nor leave
     * a residue to chatter on, nor bend a limit. */
    const double rounding = 64 * DBL_EPSILON * (fabs(x) + fabs(r)) / Ts;
    const bool lands = (v_next == v_stop && n == 0) ||
                       (v_next * e > 0 && (x_next - r) * e >= 0 &&
                        fabs(v_next) <= fabs(v_stop) + rounding);
    if (lands) {
        M(x[i]) = r;
        M(v[i]) = copysign(fmin(fabs(v_next), dv), v_next);
        return;
    }
    M(x[i]) = clamp(x_next, c->smin, c->smax);
    M(v[i]) = v_next;
}

/* One sample of the tracking shaper of leg i towards the moving setpoint r (shaper.mode = 1).
 * d = r_(k-1) - x_(k-1) is the gap left behind the setpoint; v* = u + v*(d) closes it with
 * the stop profile relative to the setpoint's own velocity u. When v* is within the limits
 * and closes d in one sample (n = 0), the step lands on r exactly (x_k = r_k), so tracking
 * accumulates no rounding. */
static void track(ModelInstance *comp, const Sampling *c, int i, double r) {
    const double Ts = c->Ts, dv = c->dv;
    const double x = M(x[i]), v = M(v[i]), d = M(r_prev[i]) - x;
    const double u = (r - M(r_prev[i])) / Ts;
    double n = 0;
    const double v_gap = d == 0 ? 0 : copysign(stop_velocity(fabs(d), c->a_max, Ts, &n), d);
    const double v_want = u + v_gap;
    double v_next = clamp(v_want, v - dv, v + dv);
    v_next = clamp(v_next, -c->v_max, c->v_max);
    if (v_next == v_want && n == 0) {
        M(x[i]) = r;
        M(v[i]) = v_next;
        return;
    }
    M(x[i]) = clamp(x + v_next * Ts, c->smin, c->smax);
    M(v[i]) = v_next;
}

/* The commands of leg i from the delayed shaped setpoint (y, w) and the feedback (q, dq). */
static void command(ModelInstance *comp, const Sampling *c, int i, double y, double w, double q,
                    double dq) {
    const double P = c->P;
    if (P > 0) {
        const double pulses = round(y * P);
        M(command_pulses[i]) = (int)pulses;
        M(command_position[i]) = pulses / P;
    } else {
        M(command_pulses[i]) = 0;
        M(command_position[i]) = y;
    }
    M(command_velocity[i]) = w;
    M(feedback_velocity[i]) = dq;
    if (c->mode == 1) {
        const double q_ref = M(command_position[i]);
        const double law = c->kpkv * (q_ref - q) - c->kv * dq;
        const double ud = M(disturbance_drive[i]);
        const double u = ud == 0 ? law : law + ud; /* not -0.0 + 0.0 = +0.0: bit-identical */
        M(command_drive[i]) = clamp(u, -c->u_sat, c->u_sat);
        M(saturated[i]) = fabs(u) > c->u_sat;
    } else {
        M(command_drive[i]) = 0;
        M(saturated[i]) = false;
    }
}

/* Sample k: every stage of every leg, with the inputs as they are now. */
static void sample(ModelInstance *comp, const Sampling *c) {
    const int N = c->N, slot = M(delay_index);
    for (int i = 0; i < N_LEGS; i++) {
        const double r = clamp(M(setpoint[i]), c->smin, c->smax);
        if (c->shaper_mode == 1)
            track(comp, c, i, r);
        else
            shape(comp, c, i, r);
        M(r_prev[i]) = r;
        M(limited[i]) = M(x[i]) != M(setpoint[i]);

        double y = M(x[i]), w = M(v[i]);
        if (N > 0) {
            double *bx = &M(delay_x[i * DELAY_MAX]), *bv = &M(delay_v[i * DELAY_MAX]);
            y = bx[slot];
            w = bv[slot];
            bx[slot] = M(x[i]);
            bv[slot] = M(v[i]);
        }

        const double q = M(feedback_position[i]);
        const double qf = c->b0 * q + c->b1 * M(q_prev[i]);
        const double dq = (qf - M(qf_prev[i])) / c->Ts;
        M(q_prev[i]) = q;
        M(qf_prev[i]) = qf;
        command(comp, c, i, y, w, q, dq);
    }
    if (N > 0) M(delay_index) = (slot + 1) % N;
}

static Status check_parameters(ModelInstance *comp) {
    Status status = STATUS_OK;
    check_positive(comp, &status, "controller.period", M(Ts));
    check_minimum(comp, &status, "controller.period", M(Ts), MIN_PERIOD, "s");
    check_positive(comp, &status, "limit.velocity", M(v_max));
    check_positive(comp, &status, "limit.acceleration", M(a_max));
    check_finite(comp, &status, "limit.stroke_min", M(stroke_min));
    check_finite(comp, &status, "limit.stroke_max", M(stroke_max));
    check_nonnegative(comp, &status, "quantisation.pulses_per_metre", M(pulses_per_metre));
    check_positive(comp, &status, "gain.kp", M(kp));
    check_positive(comp, &status, "gain.kv", M(kv));
    check_positive(comp, &status, "drive.saturation", M(u_sat));
    check_range(comp, &status, "velocity_filter.b0", M(b0), 0.0, 1.0);
    if (isfinite(M(stroke_min)) && isfinite(M(stroke_max)) && !(M(stroke_min) < M(stroke_max)))
        status = worst(status, log_status(comp, STATUS_ERROR,
            "parameters limit.stroke_min = %g m and limit.stroke_max = %g m contradict each "
            "other (stroke_min must be below stroke_max)", M(stroke_min), M(stroke_max)));
    if (M(mode) != 0 && M(mode) != 1)
        status = worst(status, log_status(comp, STATUS_ERROR,
            "parameter controller.mode = %d must be 0 (setpoint shaping) or 1 (cascade closed "
            "loop)", M(mode)));
    if (M(shaper_mode) != 0 && M(shaper_mode) != 1)
        status = worst(status, log_status(comp, STATUS_ERROR,
            "parameter shaper.mode = %d must be 0 (minimum-time stop at the setpoint) or 1 "
            "(setpoint tracking)", M(shaper_mode)));
    if (M(delay_samples) < 0 || M(delay_samples) > DELAY_MAX)
        status = worst(status, log_status(comp, STATUS_ERROR,
            "parameter delay.samples = %d must be in [0, %d] (the ring buffer holds %d samples)",
            M(delay_samples), DELAY_MAX, DELAY_MAX));
    if (status > STATUS_WARNING) return status;
    if (!isfinite(M(kp) * M(kv)))
        status = worst(status, log_status(comp, STATUS_ERROR,
            "parameters gain.kp = %g 1/s and gain.kv = %g V.s/m: their product kp kv "
            "overflows", M(kp), M(kv)));
    /* stop_velocity counts the stroke in units of a_max Ts^2; past 1e15 of them the
     * counts are no longer exact in double precision */
    const double span = (M(stroke_max) - M(stroke_min)) / (M(a_max) * M(Ts) * M(Ts));
    if (!(span < 1e15))
        status = worst(status, log_status(comp, STATUS_ERROR,
            "parameters controller.period = %g s and limit.acceleration = %g m/s2 give a "
            "position step a_max Ts^2 = %g m, below 1e-15 of the stroke [%g, %g] m: "
            "too fine to shape in double precision", M(Ts), M(a_max),
            M(a_max) * M(Ts) * M(Ts), M(stroke_min), M(stroke_max)));
    const double reach = fmax(fabs(M(stroke_min)), fabs(M(stroke_max))) * M(pulses_per_metre);
    if (!(reach < INT_MAX))
        status = worst(status, log_status(comp, STATUS_ERROR,
            "parameter quantisation.pulses_per_metre = %g is too fine: the stroke [%g, %g] m "
            "would need %.0f pulses, more than an Int32 holds (%d)", M(pulses_per_metre),
            M(stroke_min), M(stroke_max), reach, INT_MAX));
    return status;
}

/* At rest on the (clamped) setpoint, the delay line full of it, the feedback history at
 * the present feedback (dq = 0); the outputs are those of that state. */
Status model_initialize(ModelInstance *comp) {
    Status status = check_parameters(comp);
    if (status > STATUS_WARNING) return status;
    M(sample_next) = 0;
    M(delay_index) = 0;
    M(warned_held_feedback) = false;
    const Sampling constants = sampling(comp);
    for (int i = 0; i < N_LEGS; i++) {
        M(x[i]) = clamp(M(setpoint[i]), M(stroke_min), M(stroke_max));
        M(v[i]) = 0;
        M(r_prev[i]) = M(x[i]);
        M(limited[i]) = M(x[i]) != M(setpoint[i]);
        for (int j = 0; j < DELAY_MAX; j++) {
            M(delay_x[i * DELAY_MAX + j]) = M(x[i]);
            M(delay_v[i * DELAY_MAX + j]) = 0;
        }
        M(q_prev[i]) = M(qf_prev[i]) = M(feedback_position[i]);
        command(comp, &constants, i, M(x[i]), 0, M(feedback_position[i]), 0);
    }
    return status;
}

Status model_do_step(ModelInstance *comp, double t, double h) {
    /* Samples k with t_k = startTime + k Ts in [t, t + h): k < k_end. An integer counter,
     * not the time, says which sample comes next, so none is lost or repeated. At most
     * MAX_SAMPLES of them per call, checked before the first is processed. */
    const double end = ceil((t + h - comp->startTime) / M(Ts) - SAMPLE_TOLERANCE);
    const double count = end - M(sample_next);
    Status status = check_work(comp, t, h, count, MAX_SAMPLES, "samples", "controller.period",
                               M(Ts));
    if (status > STATUS_WARNING) return status;
    if (!(end < COUNTER_LIMIT))
        return log_status(comp, STATUS_ERROR, "DoStep(t = %.17g s, h = %g s) reaches sample "
                          "%.17g of controller.period = %g s, past the 2^53 the sample counter "
                          "holds exactly", t, h, end, M(Ts));
    const int64_t first = (int64_t)M(sample_next), k_end = (int64_t)end;
    if (M(mode) == 1 && count > 1 && !M(warned_held_feedback)) {
        log_warning(comp, "t = %g s: a step of %g s covers %.0f samples of controller.period = "
                    "%g s; the closed loop holds the feedback over them (step at Ts or less)",
                    t, h, count, M(Ts));
        M(warned_held_feedback) = true;
        status = STATUS_WARNING;
    }
    const Sampling constants = sampling(comp);
    for (int64_t k = first; k < k_end; k++) sample(comp, &constants);
    if (k_end > first) M(sample_next) = (double)k_end;
    return status;
}
