/* ActuatorServo: six linear actuators, each second order, in one of two modes.
 *
 * servo.mode = 0, position servo: a P-position / P-velocity cascade with kp = wn / (2 zeta),
 * kv = 2 zeta wn and the velocity reference kp (r - q) saturated at +-vmax,
 *
 *   ddq = sat(wn^2 (r - q), 2 zeta wn vmax) - 2 zeta wn dq - (d(dq) + Fc(dq)) / M
 *   F   = M sat(wn^2 (r - q), 2 zeta wn vmax) - (2 zeta wn M - Fv) dq
 *
 * so that q / r = wn^2 / (s^2 + 2 zeta wn s + wn^2) while the reference is unsaturated and the
 * effects are off; F = M ddq + (Fv + dFv) dq + Fc + F0 is the force the servo applies.
 * With velocity feed-forward (servo.feedforward = kff > 0) the velocity reference is
 * kp (r - q) + kff w, w = command[i].velocity: the same law with r replaced by
 * r + kff (2 zeta / wn) w (feed_forward below), so that with w = dr/dt
 *
 *   q / r = (2 zeta wn kff s + wn^2) / (s^2 + 2 zeta wn s + wn^2).
 *
 * The feed-forward velocity is taken as it is set: not delayed by delay[i].time, not scaled
 * by gain[i].error, no dead zone.
 *
 * servo.mode = 1, force-driven axis:
 *
 *   M ddq + Fv dq + d(dq) + Fc(dq) = F + Fd,  F = g_tau u
 *
 * Fd is the additive disturbance force disturbance[i].force (an input, default 0), which acts
 * in mode 0 too: on the friction side with the offset, F0 - Fd (side_force below), so the
 * servo rejects it through its stiffness as it does F0.
 *
 * The effects, every one off by default (README.md):
 *
 *   d(v)  = dFv(v) v + F0,  dFv = dFv+ (v > 0), dFv- (v < 0)
 *   Fc(v) = Fc+ (v > 0), -Fc- (v < 0); at v = 0 it holds the other forces Fo up to
 *           -Fc- <= Fo <= Fc+ (stiction; beyond, the axis slips with Fc = Fc+ or -Fc-)
 *   command c -> c(t - T) -> (1 + eps) c -> dead zone of width w -> [mode 0: + offset, clipped
 *   to the stroke] = r or u
 *   load position = play operator of width b of the axis position q
 *   inelastic end stops at servo.stroke_min and servo.stroke_max
 *
 * RK4 with the fixed step solver.step, at most MAX_SOLVER_STEPS of them per DoStep (a longer
 * communication step is an error before any is taken, so every call does bounded work). A
 * step is cut where the right-hand side changes its smooth piece (the delayed command
 * switches, the velocity reference enters or leaves its saturation, the velocity passes 0
 * with friction or viscous asymmetry on, the axis reaches an end stop), so none of them costs
 * the method its order; the cuts of one step are bounded too (16 events, each found by a
 * bisection to 1e-15 of the step).
 */
#include "fmi_common.h"

#include <math.h>
#include <stdio.h>

/* N_ACT (actuators) and SLOTS (of the delay ring buffer, per actuator) are the [sizes] of
 * variables.toml: delay.stamp has SLOTS elements and delay.buffer N_ACT * SLOTS */

enum { MODE_SERVO = 0, MODE_FORCE = 1 };

/* The shortest solver.step, the `min` of variables.toml, and the most RK4 steps one DoStep may
 * take, as the description of solver.step states (tests/components/test_actuator_servo.py keeps
 * both in step with the model description). */
#define MIN_SOLVER_STEP 1e-7
#define MAX_SOLVER_STEPS 100000

#define BUFFER(i, slot) M(delay_buffer[(i) * SLOTS + (slot)])

static double clip(double x, double lo, double hi) { return x < lo ? lo : x > hi ? hi : x; }

static double larger(double a, double b) { return a > b ? a : b; }

/* ---- the equations -------------------------------------------------------------------- */

/* Dead zone of total width w: 0 for |c| <= w/2, moved by w/2 toward 0 outside. */
static double dead_zone(double c, double w) {
    if (c > 0.5 * w) return c - 0.5 * w;
    if (c < -0.5 * w) return c + 0.5 * w;
    return 0.0;
}

/* The command the actuator acts on, from the (delayed) command c of actuator i. */
static double effective_command(const ModelInstance *comp, int i, double c) {
    c *= 1 + M(gain_error[i]);
    if (M(mode) == MODE_FORCE) return dead_zone(c, M(deadzone_drive[i]));
    return clip(dead_zone(c, M(deadzone_position[i])) + M(offset_position[i]), M(stroke_min),
                M(stroke_max));
}

/* The servo's drive term wn^2 (r - q) and its saturation at +-2 zeta wn vmax: +1 / -1 when the
 * velocity reference is saturated up / down, 0 when not. */
static double servo_limit(const ModelInstance *comp) {
    return 2 * M(zeta) * M(wn) * M(velocity_limit);
}

static int saturation_of(const ModelInstance *comp, double r, double q) {
    if (M(mode) != MODE_SERVO || !(M(velocity_limit) > 0)) return 0;
    const double e = M(wn) * M(wn) * (r - q);
    return e > servo_limit(comp) ? 1 : e < -servo_limit(comp) ? -1 : 0;
}

/* The servo's own law, sat(wn^2 (r - q), 2 zeta wn vmax) - 2 zeta wn v, on the given side of
 * its saturation. */
static double servo_law(const ModelInstance *comp, int saturation, double r, double q, double v) {
    const double drive = saturation ? saturation * servo_limit(comp) : M(wn) * M(wn) * (r - q);
    return drive - 2 * M(zeta) * M(wn) * v;
}

/* The force the drive applies to axis i. */
static double drive_force(const ModelInstance *comp, double c, double q, double v) {
    if (M(mode) == MODE_FORCE) return M(drive_gain) * c;
    return M(mass) * servo_law(comp, saturation_of(comp, c, q), c, q, v) + M(viscous) * v;
}

static bool has_friction(const ModelInstance *comp, int i) {
    return M(coulomb_pos[i]) > 0 || M(coulomb_neg[i]) > 0;
}

/* Friction or viscous asymmetry: the right-hand side has a kink or a jump at v = 0. */
static bool kinked_at_rest(const ModelInstance *comp, int i) {
    return has_friction(comp, i) || M(viscous_pos[i]) != M(viscous_neg[i]);
}

/* Steps are cut where the axis reverses: at a kink, and with backlash (the load's dead band
 * starts at the reversal). */
static bool tracks_reversals(const ModelInstance *comp, int i) {
    return kinked_at_rest(comp, i) || M(backlash[i]) > 0;
}

/* The smooth piece of the right-hand side a state is in. */
typedef struct {
    int saturation; /* of the servo's velocity reference: +1, -1, or 0 when unsaturated */
    int direction;  /* when reversals are tracked: the direction of motion, 0 at rest (stuck
                       where there is a kink); else 0 */
    int stop;       /* +1 / -1 past stroke_max / stroke_min */
} Piece;

/* The force on the friction side of axis i besides the friction: the offset F0 less the
 * additive disturbance Fd (the input disturbance[i].force, held over the step), so that
 * M ddq + ... + F0 = F + Fd. With Fd = 0 it is F0 itself, bit for bit. */
static double side_force(const ModelInstance *comp, int i) {
    return M(offset_force[i]) - M(disturbance_force[i]);
}

/* ddq of axis i with command c (r or u) at (q, v), on the piece p of the right-hand side (a
 * step integrates one piece, extended smoothly past its border, and is cut where it leaves). */
static double acceleration_in(const ModelInstance *comp, int i, const Piece *p, double c,
                              double q, double v) {
    const double a0 = M(mode) == MODE_FORCE ? (M(drive_gain) * c - M(viscous) * v) / M(mass)
                                            : servo_law(comp, p->saturation, c, q, v);
    if (!kinked_at_rest(comp, i)) /* then delta_positive = delta_negative */
        return a0 - (M(viscous_pos[i]) * v + side_force(comp, i)) / M(mass);
    if (p->direction == 0) return 0; /* stuck: friction holds the axis */
    const double dFv = p->direction > 0 ? M(viscous_pos[i]) : M(viscous_neg[i]);
    const double Fc = p->direction > 0 ? M(coulomb_pos[i]) : -M(coulomb_neg[i]);
    return a0 - (dFv * v + side_force(comp, i) + Fc) / M(mass);
}

/* The piece of the state (q, v). At rest the friction holds the other forces Fo up to its
 * levels (-Fc- <= Fo <= Fc+: stuck); beyond, the axis slips the way Fo pushes it. */
static Piece piece_of(const ModelInstance *comp, int i, double c, double q, double v) {
    Piece p = {saturation_of(comp, c, q), 0, q > M(stroke_max) ? 1 : q < M(stroke_min) ? -1 : 0};
    if (!tracks_reversals(comp, i)) return p;
    if (v != 0) {
        p.direction = v > 0 ? 1 : -1;
        return p;
    }
    const double Fo = M(mode) == MODE_FORCE
                          ? M(drive_gain) * c - side_force(comp, i)
                          : M(mass) * servo_law(comp, p.saturation, c, q, 0) - side_force(comp, i);
    p.direction = Fo > M(coulomb_pos[i]) ? 1 : Fo < -M(coulomb_neg[i]) ? -1 : 0; /* 0 N without */
    return p;
}

/* ddq of axis i in the state (q, v). */
static double acceleration(const ModelInstance *comp, int i, double c, double q, double v) {
    const Piece p = piece_of(comp, i, c, q, v);
    return acceleration_in(comp, i, &p, c, q, v);
}

/* One classical Runge-Kutta step of length dt on the piece p, with the command c held. */
static void rk4(const ModelInstance *comp, int i, const Piece *p, double c, double dt, double *q,
                double *v) {
    const double q0 = *q, v0 = *v;
    const double k1q = v0, k1v = acceleration_in(comp, i, p, c, q0, v0);
    const double k2q = v0 + 0.5 * dt * k1v;
    const double k2v = acceleration_in(comp, i, p, c, q0 + 0.5 * dt * k1q, k2q);
    const double k3q = v0 + 0.5 * dt * k2v;
    const double k3v = acceleration_in(comp, i, p, c, q0 + 0.5 * dt * k2q, k3q);
    const double k4q = v0 + dt * k3v;
    const double k4v = acceleration_in(comp, i, p, c, q0 + dt * k3q, k4q);
    *q = q0 + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q);
    *v = v0 + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v);
}

/* Did a step that began on the piece `start` end on another one at (q, v)? */
static bool left_piece(const ModelInstance *comp, const Piece *start, double c, double q,
                       double v) {
    return q > M(stroke_max) || q < M(stroke_min) ||
           saturation_of(comp, c, q) != start->saturation ||
           (start->direction != 0 && start->direction * v <= 0);
}

/* At an end stop and pushed into it: the axis stays there. */
static bool held_by_stop(const ModelInstance *comp, int i, double c, double q, double v) {
    if (q >= M(stroke_max) && v >= 0) return acceleration(comp, i, c, M(stroke_max), 0) >= 0;
    if (q <= M(stroke_min) && v <= 0) return acceleration(comp, i, c, M(stroke_min), 0) <= 0;
    return false;
}

/* Play operator of width b: the load y follows q only when q pushes it from either side of
 * the gap. Returns +1 / -1 when q drove the load up / down, 0 when the load stayed. */
static int play(double q, double b, double *y) {
    if (q - *y > 0.5 * b) {
        *y = q - 0.5 * b;
        return 1;
    }
    if (q - *y < -0.5 * b) {
        *y = q + 0.5 * b;
        return -1;
    }
    return 0;
}

/* Advance axis i by dt with the command c held. An RK4 step integrates the piece of the
 * right-hand side it starts on; when it ends on another, it is cut where it leaves (bisection
 * on the step length, to 1e-15 of it): there the axis stops at an end stop (an inelastic one:
 * the velocity goes to 0), comes to rest when v passes 0 with a kink there (friction then holds
 * it or lets it slip the other way), or goes on past the border of the saturation; the rest of
 * the step goes on from that state. The load y follows through the play operator at the end
 * of every piece, so the turning points of q are not missed. Returns the play's contact. */
static int advance(const ModelInstance *comp, int i, double c, double dt, double *q, double *v,
                   double *y) {
    const double b = M(backlash[i]);
    for (int events = 0; dt > 0; events++) {
        if (held_by_stop(comp, i, c, *q, *v)) {
            *q = *q >= M(stroke_max) ? M(stroke_max) : M(stroke_min);
            *v = 0;
            break;
        }
        const Piece start = piece_of(comp, i, c, *q, *v);
        if (kinked_at_rest(comp, i) && start.direction == 0) break; /* stuck for the rest */
        double q1 = *q, v1 = *v;
        rk4(comp, i, &start, c, dt, &q1, &v1);
        if (events >= 16 || !left_piece(comp, &start, c, q1, v1)) {
            *q = clip(q1, M(stroke_min), M(stroke_max));
            *v = v1;
            break;
        }
        double before = 0, past = 1; /* fractions of dt: still on the piece, off it */
        while (past - before > 1e-15) {
            const double mid = 0.5 * (before + past);
            double qm = *q, vm = *v;
            rk4(comp, i, &start, c, mid * dt, &qm, &vm);
            if (left_piece(comp, &start, c, qm, vm)) past = mid; else before = mid;
        }
        rk4(comp, i, &start, c, past * dt, q, v);
        if (*q > M(stroke_max) || *q < M(stroke_min)) {
            *q = clip(*q, M(stroke_min), M(stroke_max));
            *v = 0;
        }
        if (start.direction != 0 && start.direction * *v <= 0) *v = 0;
        if (b > 0) play(*q, b, y);
        dt -= past * dt;
    }
    if (!(b > 0)) {
        *y = *q;
        return 0;
    }
    return play(*q, b, y);
}

/* ---- the fast paths: one solver step of one axis, with the constants gathered once ------- */

/* The constants of the servo law, gathered once per communication step as the same products
 * servo_law, servo_limit and saturation_of form, so the results are bit-identical. In force
 * mode the velocity reference has no saturation (saturation_of is 0 there). */
typedef struct {
    double wn2;   /* wn wn */
    double kv;    /* 2 zeta wn */
    double limit; /* 2 zeta wn vmax */
    bool limited; /* servo mode and vmax > 0 */
    bool force;   /* servo.mode = 1 */
    double drive_gain, viscous, mass; /* drive.gain, axis.viscous, axis.mass */
    double smin, smax;
} ServoConstants;

static ServoConstants servo_constants(const ModelInstance *comp) {
    const bool force = M(mode) == MODE_FORCE;
    const ServoConstants s = {M(wn) * M(wn), 2 * M(zeta) * M(wn), servo_limit(comp),
                              !force && M(velocity_limit) > 0, force, M(drive_gain),
                              M(viscous), M(mass), M(stroke_min), M(stroke_max)};
    return s;
}

/* The effects of axis i that act inside a step, gathered once per communication step. */
typedef struct {
    double F0;         /* side_force: offset[i].force - disturbance[i].force */
    double vpos, vneg; /* viscous[i].delta_positive, delta_negative */
    double cpos, cneg; /* coulomb[i].positive, negative */
    double b;          /* backlash[i].width */
    bool kinked;       /* kinked_at_rest */
    bool bare;         /* delta_positive = 0 and F0 = 0: dFv v + F0 is a zero, not divided */
} AxisEffects;

static AxisEffects axis_effects(const ModelInstance *comp, int i) {
    const double F0 = side_force(comp, i);
    const AxisEffects e = {F0, M(viscous_pos[i]), M(viscous_neg[i]), M(coulomb_pos[i]),
                           M(coulomb_neg[i]), M(backlash[i]), kinked_at_rest(comp, i),
                           M(viscous_pos[i]) == 0 && F0 == 0};
    return e;
}

/* saturation_of (0 in force mode). */
static inline int plain_saturation(const ServoConstants *s, double r, double q) {
    if (!s->limited) return 0;
    const double e = s->wn2 * (r - q);
    return e > s->limit ? 1 : e < -s->limit ? -1 : 0;
}

/* The nominal law a0 of acceleration_in: servo_law (mode 0) or (g_tau u - Fv v) / M (mode 1). */
static inline __attribute__((always_inline)) double
nominal_acceleration(const ServoConstants *s, bool force, int saturation, double c, double q,
                     double v) {
    if (force) return (s->drive_gain * c - s->viscous * v) / s->mass;
    const double drive = saturation ? saturation * s->limit : s->wn2 * (c - q);
    return drive - s->kv * v;
}

/* acceleration_in on the piece (saturation, direction), the same operations in the same
 * order; `kinked` and `bare` as in AxisEffects, given as constants where the call is inlined.
 * Without a kink, dFv v + F0 is a zero when bare (or NaN), which the division by M leaves as
 * it is, so it is not divided. */
static inline __attribute__((always_inline)) double
fast_acceleration(const ServoConstants *s, const AxisEffects *e, bool force, bool kinked,
                  bool bare, int saturation, int direction, double c, double q, double v) {
    const double a0 = nominal_acceleration(s, force, saturation, c, q, v);
    if (!kinked) return bare ? a0 - (e->vpos * v + e->F0) : a0 - (e->vpos * v + e->F0) / s->mass;
    if (direction == 0) return 0;
    const double dFv = direction > 0 ? e->vpos : e->vneg;
    const double Fc = direction > 0 ? e->cpos : -e->cneg;
    return a0 - (dFv * v + e->F0 + Fc) / s->mass;
}

/* The outcome of a fast step. */
enum { FAST_NONE = 0, FAST_DONE, FAST_REST };

/* fast_step_in's RK4 step on the piece (sat, dir), its checks and the play. */
static inline __attribute__((always_inline)) int
fast_rk4(const ServoConstants *s, const AxisEffects *e, bool force, bool tracks, bool kinked,
         bool bare, int sat, int dir, double c, double dt, double *q, double *v, double *y,
         int *contact) {
    const double q0 = *q, v0 = *v;
#define ACC(qq, vv) fast_acceleration(s, e, force, kinked, bare, sat, dir, c, qq, vv)
    const double k1q = v0, k1v = ACC(q0, v0);
    if (!tracks && v0 == 0 && !signbit(v0) && k1v == 0 && !(q0 == 0 && signbit(q0))) {
        *y = q0;
        *contact = 0;
        return FAST_REST;
    }
    const double k2q = v0 + 0.5 * dt * k1v;
    const double k2v = ACC(q0 + 0.5 * dt * k1q, k2q);
    const double k3q = v0 + 0.5 * dt * k2v;
    const double k3v = ACC(q0 + 0.5 * dt * k2q, k3q);
    const double k4q = v0 + dt * k3v;
    const double k4v = ACC(q0 + dt * k3q, k4q);
#undef ACC
    const double q1 = q0 + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q);
    const double v1 = v0 + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v);
    if (q1 > s->smax || q1 < s->smin || plain_saturation(s, c, q1) != sat ||
        (dir != 0 && dir * v1 <= 0))
        return FAST_NONE;
    *q = clip(q1, s->smin, s->smax);
    *v = v1;
    *contact = tracks && e->b > 0 ? play(*q, e->b, y) : (*y = *q, 0);
    return FAST_DONE;
}

/* One solver step of axis i (either mode) that starts strictly inside the stroke, where no end
 * stop holds it, and ends on the piece of the right-hand side it starts on: advance's first
 * pass with the constants gathered. FAST_NONE, with q, v and y untouched, when the step starts
 * or ends elsewhere: advance then takes it. FAST_REST when the axis is at rest and stays
 * there bit for bit: v = +0, ddq = 0, q not -0, so every stage of RK4 repeats the first and
 * the rest of the communication step, with the command held, leaves the state as it is.
 * *contact is the play's, as advance returns it. */
static inline __attribute__((always_inline)) int
fast_step_in(const ServoConstants *s, const AxisEffects *e, bool force, bool tracks,
             bool kinked, bool bare, double c, double dt, double *q, double *v, double *y,
             int *contact) {
    const double q0 = *q, v0 = *v;
    if (!(q0 < s->smax && q0 > s->smin)) return FAST_NONE;
    const int sat = plain_saturation(s, c, q0);
    int dir = 0; /* the piece's direction (piece_of) */
    if (tracks) {
        if (v0 != 0) {
            dir = v0 > 0 ? 1 : -1;
        } else {
            const double Fo = force ? s->drive_gain * c - e->F0
                                    : s->mass * nominal_acceleration(s, false, sat, c, q0, 0) -
                                          e->F0;
            dir = Fo > e->cpos ? 1 : Fo < -e->cneg ? -1 : 0;
        }
        if (kinked && dir == 0) { /* stuck: advance stops here for the rest of dt */
            *contact = e->b > 0 ? play(q0, e->b, y) : (*y = q0, 0);
            return FAST_DONE;
        }
    }
    /* the saturation as a constant where it is 0 (the servo's usual piece, and force mode) */
    return force || sat == 0
               ? fast_rk4(s, e, force, tracks, kinked, bare, 0, dir, c, dt, q, v, y, contact)
               : fast_rk4(s, e, force, tracks, kinked, bare, sat, dir, c, dt, q, v, y, contact);
}

/* The n solver steps of dt of axis i with the command c held (no delay): the fast step, or
 * advance where it cannot go. Once the axis is at rest bit for bit (FAST_REST) it stays so
 * over the steps left. Returns the play's contact after the last step. */
static inline __attribute__((always_inline)) int
run_in(const ModelInstance *comp, const ServoConstants *s, const AxisEffects *e, bool force,
       bool tracks, bool kinked, bool bare, int i, double c, double dt, long n, double *q,
       double *v, double *y) {
    double qq = *q, vv = *v;
    int contact = 0;
    for (long k = 0; k < n; k++) {
        const int fast = fast_step_in(s, e, force, tracks, kinked, bare, c, dt, &qq, &vv, y,
                                      &contact);
        if (fast == FAST_REST) break;
        if (fast == FAST_NONE) {
            double q1 = qq, v1 = vv; /* qq and vv stay in registers */
            contact = advance(comp, i, c, dt, &q1, &v1, y);
            qq = q1;
            vv = v1;
        }
    }
    *q = qq;
    *v = vv;
    return contact;
}

/* run_in compiled once per mode and kind of axis, so the steps carry no test of them. */
static int run_axis(const ModelInstance *comp, const ServoConstants *s, const AxisEffects *e,
                    int i, double c, double dt, long n, double *q, double *v, double *y) {
    const bool tracks = e->kinked || e->b > 0;
#define RUN(force, tracks, kinked, bare) \
    run_in(comp, s, e, force, tracks, kinked, bare, i, c, dt, n, q, v, y)
    if (s->force) {
        if (!tracks) return e->bare ? RUN(true, false, false, true) : RUN(true, false, false, false);
        return e->kinked ? RUN(true, true, true, false) : RUN(true, true, false, false);
    }
    if (!tracks) return e->bare ? RUN(false, false, false, true) : RUN(false, false, false, false);
    return e->kinked ? RUN(false, true, true, false) : RUN(false, true, false, false);
#undef RUN
}

/* One solver step of dt of axis i with the command c held (a piece of a delayed command). */
static int step_axis(const ModelInstance *comp, const ServoConstants *s, const AxisEffects *e,
                     int i, double c, double dt, double *q, double *v, double *y) {
    return run_axis(comp, s, e, i, c, dt, 1, q, v, y);
}

/* The outputs of actuator i from its state, with the command c that acts at this instant. */
static void calculate_outputs(ModelInstance *comp, int i, double c, int contact) {
    const double q = M(x[i]), v = M(v[i]);
    double a = acceleration(comp, i, c, q, v);
    if ((q >= M(stroke_max) && a > 0) || (q <= M(stroke_min) && a < 0)) a = 0; /* on the stop */
    M(force[i]) = drive_force(comp, c, q, v);
    if (M(backlash[i]) > 0) {
        const bool driven = (contact > 0 && v > 0) || (contact < 0 && v < 0);
        M(position[i]) = M(load[i]);
        M(velocity[i]) = driven ? v : 0;
        M(acceleration[i]) = driven ? a : 0;
    } else {
        M(position[i]) = q;
        M(velocity[i]) = v;
        M(acceleration[i]) = a;
    }
}

/* calculate_outputs of an axis that tracks no reversals (no friction, no viscous asymmetry,
 * no backlash), from the constants: acceleration and drive_force share the nominal law. */
static void plain_outputs(ModelInstance *comp, const ServoConstants *s, const AxisEffects *e,
                          int i, double c) {
    const double q = M(x[i]), v = M(v[i]);
    const int sat = plain_saturation(s, c, q);
    const double a0 = nominal_acceleration(s, s->force, sat, c, q, v);
    double a = a0 - (e->vpos * v + e->F0) / s->mass;
    if ((q >= s->smax && a > 0) || (q <= s->smin && a < 0)) a = 0; /* on the stop */
    M(force[i]) = s->force ? s->drive_gain * c : s->mass * a0 + s->viscous * v;
    M(position[i]) = q;
    M(velocity[i]) = v;
    M(acceleration[i]) = a;
}

/* The command c (r) of actuator i with the velocity feed-forward folded in (mode 0):
 * wn^2 (r + kff (2 zeta / wn) w - q) = wn^2 (r - q) + 2 zeta wn kff w. */
static double feed_forward(const ModelInstance *comp, int i, double c) {
    if (M(mode) != MODE_SERVO || M(feedforward) == 0) return c;
    return c + M(feedforward) * 2 * M(zeta) / M(wn) * M(command_velocity[i]);
}

/* The raw command of actuator i in the active mode. */
static double active_command(const ModelInstance *comp, int i) {
    return M(mode) == MODE_FORCE ? M(command_drive[i]) : M(command_position[i]);
}

/* ---- the transport delay: a ring buffer of the commands held over each communication step --- */

/* The command of actuator i that acts at time tau, c(tau - T), and the time `until` at which
 * the next sample takes over. False when that sample has already been overwritten. */
static bool delayed_command(const ModelInstance *comp, int i, double tau, double tol, double *c,
                            double *until) {
    const double when = tau - M(delay[i]);
    double next = INFINITY; /* stamp of the sample after the one looked at */
    int slot = M(delay_head);
    for (int k = 0; k < M(delay_count); k++) {
        if (M(delay_stamp[slot]) <= when + tol) {
            *c = BUFFER(i, slot);
            *until = next + M(delay[i]);
            return true;
        }
        next = M(delay_stamp[slot]);
        slot = (slot + SLOTS - 1) % SLOTS;
    }
    if (M(delay_count) < SLOTS) { /* before the first step: the command at initialisation */
        *c = M(delay_initial[i]);
        *until = next + M(delay[i]);
        return true;
    }
    return false;
}

static void push_commands(ModelInstance *comp, double t) {
    M(delay_head) = (M(delay_head) + 1) % SLOTS;
    M(delay_stamp[M(delay_head)]) = t;
    for (int i = 0; i < N_ACT; i++) BUFFER(i, M(delay_head)) = active_command(comp, i);
    if (M(delay_count) < SLOTS) M(delay_count)++;
}

/* ---- parameters ---------------------------------------------------------------------------- */

static const char *indexed(char *buffer, size_t size, const char *format, int i) {
    snprintf(buffer, size, format, i + 1);
    return buffer;
}

static Status check_parameters(ModelInstance *comp) {
    Status status = STATUS_OK;
    char name[64];
#define NAME(format) indexed(name, sizeof(name), format, i)
    if (M(mode) != MODE_SERVO && M(mode) != MODE_FORCE)
        status = log_status(comp, STATUS_ERROR,
                            "parameter servo.mode = %d must be 0 (position servo) or 1 "
                            "(force-driven axis)", M(mode));
    check_positive(comp, &status, "servo.wn", M(wn));
    check_nonnegative(comp, &status, "servo.zeta", M(zeta));
    check_nonnegative(comp, &status, "servo.velocity_limit", M(velocity_limit));
    check_finite(comp, &status, "servo.stroke_min", M(stroke_min));
    check_finite(comp, &status, "servo.stroke_max", M(stroke_max));
    check_positive(comp, &status, "axis.mass", M(mass));
    check_nonnegative(comp, &status, "axis.viscous", M(viscous));
    check_positive(comp, &status, "drive.gain", M(drive_gain));
    check_positive(comp, &status, "solver.step", M(step));
    check_minimum(comp, &status, "solver.step", M(step), MIN_SOLVER_STEP, "s");
    check_nonnegative(comp, &status, "servo.feedforward", M(feedforward));
    if (isfinite(M(stroke_min)) && isfinite(M(stroke_max)) && !(M(stroke_min) < M(stroke_max)))
        status = log_status(comp, STATUS_ERROR,
                            "parameters servo.stroke_min = %g m and servo.stroke_max = %g m "
                            "contradict each other (min must be below max)",
                            M(stroke_min), M(stroke_max));
    if (M(mode) == MODE_SERVO && M(zeta) == 0 && M(velocity_limit) > 0)
        status = log_status(comp, STATUS_ERROR,
                            "parameter servo.velocity_limit = %g m/s needs servo.zeta > 0 (the "
                            "limit acts through the velocity loop of gain 2 zeta wn, which "
                            "servo.zeta = 0 removes); set servo.velocity_limit = 0 for an "
                            "undamped servo", M(velocity_limit));
    for (int i = 0; i < N_ACT; i++) {
        check_finite(comp, &status, NAME("axis[%d].start_position"), M(start_position[i]));
        if (M(mode) == MODE_FORCE && isfinite(M(start_position[i])) &&
            !(M(start_position[i]) >= M(stroke_min) && M(start_position[i]) <= M(stroke_max)))
            status = log_status(comp, STATUS_ERROR,
                                "parameter axis[%d].start_position = %g m is outside the stroke "
                                "[servo.stroke_min, servo.stroke_max] = [%g, %g] m", i + 1,
                                M(start_position[i]), M(stroke_min), M(stroke_max));
        if (!(M(gain_error[i]) > -1) || !isfinite(M(gain_error[i])))
            status = log_status(comp, STATUS_ERROR,
                                "parameter gain[%d].error = %g must be finite and > -1 (the "
                                "command is scaled by 1 + error)", i + 1, M(gain_error[i]));
        check_nonnegative(comp, &status, NAME("delay[%d].time"), M(delay[i]));
        check_nonnegative(comp, &status, NAME("deadzone[%d].position"), M(deadzone_position[i]));
        check_nonnegative(comp, &status, NAME("deadzone[%d].drive"), M(deadzone_drive[i]));
        check_finite(comp, &status, NAME("offset[%d].position"), M(offset_position[i]));
        check_finite(comp, &status, NAME("offset[%d].force"), M(offset_force[i]));
        check_nonnegative(comp, &status, NAME("coulomb[%d].positive"), M(coulomb_pos[i]));
        check_nonnegative(comp, &status, NAME("coulomb[%d].negative"), M(coulomb_neg[i]));
        check_nonnegative(comp, &status, NAME("backlash[%d].width"), M(backlash[i]));
        const double *delta[2] = {&M(viscous_pos[i]), &M(viscous_neg[i])};
        const char *which[2] = {"positive", "negative"};
        for (int k = 0; k < 2; k++)
            if (!(M(viscous) + *delta[k] >= 0) || !isfinite(*delta[k]))
                status = log_status(comp, STATUS_ERROR,
                                    "parameter viscous[%d].delta_%s = %g N.s/m must be finite "
                                    "and leave axis.viscous + delta >= 0 (axis.viscous = %g N.s/m)",
                                    i + 1, which[k], *delta[k], M(viscous));
        if (M(mode) == MODE_SERVO && M(deadzone_drive[i]) != 0)
            log_warning(comp, "parameter deadzone[%d].drive = %g V has no effect in position-servo "
                        "mode (servo.mode = 0); deadzone[%d].position is the dead zone there",
                        i + 1, M(deadzone_drive[i]), i + 1);
        if (M(mode) == MODE_FORCE && M(deadzone_position[i]) != 0)
            log_warning(comp, "parameter deadzone[%d].position = %g m has no effect in force mode "
                        "(servo.mode = 1); deadzone[%d].drive is the dead zone there", i + 1,
                        M(deadzone_position[i]), i + 1);
        if (M(mode) == MODE_FORCE && M(offset_position[i]) != 0)
            log_warning(comp, "parameter offset[%d].position = %g m has no effect in force mode "
                        "(servo.mode = 1); offset[%d].force is the offset there", i + 1,
                        M(offset_position[i]), i + 1);
    }
#undef NAME
    return status;
}

/* The fastest rate of axis i's dynamics (the largest |eigenvalue|, bounded), for the stability
 * of RK4 at solver.step. */
static double fastest_rate(const ModelInstance *comp, int i) {
    /* larger() for fmax: the parameters are finite (refused otherwise) */
    const double dFv = larger(0, larger(M(viscous_pos[i]), M(viscous_neg[i])));
    if (M(mode) == MODE_FORCE) return (M(viscous) + dFv) / M(mass);
    return M(wn) * larger(1, 2 * M(zeta)) + dFv / M(mass);
}

/* The number of solver steps in the communication step h (at most MAX_SOLVER_STEPS, so a
 * DoStep does bounded work), or an error before any of them is taken. */
static Status check_step(ModelInstance *comp, double t, double h, long *n) {
    const double ratio = h / M(step), whole = round(ratio);
    *n = 0;
    Status status = check_work(comp, t, h, whole, MAX_SOLVER_STEPS, "solver steps",
                               "solver.step", M(step));
    if (status > STATUS_WARNING) return status;
    *n = (long)whole; /* lround(ratio): whole is at most MAX_SOLVER_STEPS */
    if (*n < 1 || fabs(ratio - (double)*n) > 1e-9 * (double)*n)
        return log_status(comp, STATUS_ERROR,
                          "communication step %.17g s is not a whole multiple of solver.step = "
                          "%.17g s (ratio %.12g): choose a solver.step that divides every "
                          "communication step", h, M(step), ratio);
    /* the rest depends on the parameters only, which no step can change (none is tunable;
     * a reset sets nSteps to 0) */
    if (comp->nSteps != 0) return STATUS_OK;
    for (int i = 0; i < N_ACT; i++) {
        const double rate = fastest_rate(comp, i);
        if (M(step) * rate > 2)
            return log_status(comp, STATUS_ERROR,
                              "parameter solver.step = %g s is too coarse for actuator %d: its "
                              "fastest rate is %g 1/s (from servo.wn and servo.zeta, or from "
                              "(axis.viscous + viscous.delta) / axis.mass), and RK4 needs "
                              "solver.step <= %g s", M(step), i + 1, rate, 2 / rate);
        if (M(delay[i]) > (SLOTS - 1) * h * (1 + 1e-9))
            return log_status(comp, STATUS_ERROR,
                              "parameter delay[%d].time = %g s is longer than the delay buffer "
                              "holds: %d slots of the communication step %g s reach back %g s",
                              i + 1, M(delay[i]), SLOTS, h, (SLOTS - 1) * h);
    }
    return STATUS_OK;
}

/* ---- the FMI model functions ------------------------------------------------------------- */

Status model_initialize(ModelInstance *comp) {
    Status status = check_parameters(comp);
    if (status > STATUS_WARNING) return status;
    M(delay_head) = SLOTS - 1;
    M(delay_count) = 0;
    for (int i = 0; i < N_ACT; i++) {
        const double c = active_command(comp, i);
        const double r = effective_command(comp, i, c);
        M(delay_initial[i]) = c;
        /* at rest: the servo in equilibrium with its command (and the offset force), the
         * force-driven axis where it was put */
        M(x[i]) = M(mode) == MODE_FORCE
                      ? M(start_position[i])
                      : clip(r - side_force(comp, i) / (M(mass) * M(wn) * M(wn)), M(stroke_min),
                             M(stroke_max));
        M(v[i]) = 0;
        M(load[i]) = M(x[i]);
        calculate_outputs(comp, i, feed_forward(comp, i, r), 0);
    }
    return status;
}

/* The outputs of actuator i, by the fast path where it applies. */
static void outputs(ModelInstance *comp, const ServoConstants *s, const AxisEffects *e, int i,
                    double c, int contact) {
    if (e->kinked || e->b > 0)
        calculate_outputs(comp, i, c, contact);
    else
        plain_outputs(comp, s, e, i, c);
}

/* Actuator i over the communication step [t, t + h] of n solver steps of dt, its command
 * delayed: one solver step per piece of constant (delayed) command, the whole solver step
 * unless the delayed command switches inside it. False (an error logged) when the delay
 * reaches past the buffer. */
static bool delayed_axis(ModelInstance *comp, const ServoConstants *s, const AxisEffects *e,
                         int i, double t, long n, double dt, double tol) {
    double q = M(x[i]), v = M(v[i]), c = 0;
    int contact = 0;
    for (long k = 0; k < n; k++) {
        double tau = t + (double)k * dt, remaining = dt;
        while (remaining > 0) {
            double raw, until;
            if (!delayed_command(comp, i, tau, tol, &raw, &until)) {
                log_status(comp, STATUS_ERROR,
                           "parameter delay[%d].time = %g s reaches back to t = %.9g s, beyond "
                           "the last %d communication steps the delay buffer holds", i + 1,
                           M(delay[i]), tau - M(delay[i]), SLOTS);
                return false;
            }
            const double piece = until > tau + tol && until < tau + remaining - tol
                                     ? until - tau
                                     : remaining;
            c = feed_forward(comp, i, effective_command(comp, i, raw));
            contact = step_axis(comp, s, e, i, c, piece, &q, &v, &M(load[i]));
            tau += piece;
            remaining -= piece;
        }
    }
    M(x[i]) = q;
    M(v[i]) = v;
    outputs(comp, s, e, i, c, contact);
    return true;
}

Status model_do_step(ModelInstance *comp, double t, double h) {
    long n;
    Status status = check_step(comp, t, h, &n);
    if (status > STATUS_WARNING) return status;
    push_commands(comp, t);
    const double dt = h / (double)n, tol = 1e-6 * dt;
    const ServoConstants constants = servo_constants(comp);
    for (int i = 0; i < N_ACT; i++) {
        const AxisEffects effects = axis_effects(comp, i);
        if (M(delay[i]) != 0) {
            if (!delayed_axis(comp, &constants, &effects, i, t, n, dt, tol)) return STATUS_ERROR;
            continue;
        }
        /* no delay: the command just pushed acts over the whole step */
        const double c = feed_forward(comp, i, effective_command(comp, i, active_command(comp, i)));
        double q = M(x[i]), v = M(v[i]);
        const int contact = run_axis(comp, &constants, &effects, i, c, dt, n, &q, &v, &M(load[i]));
        M(x[i]) = q;
        M(v[i]) = v;
        outputs(comp, &constants, &effects, i, c, contact);
    }
    return STATUS_OK;
}
