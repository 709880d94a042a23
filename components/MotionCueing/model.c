/* MotionCueing: the classical washout of Reid and Nahon (1985), vehicle motion to platform pose.
 *
 * Inputs, vehicle frame (x forward, y left, z up): specific force f (m/s2, g e_z at rest) at
 * the vehicle reference point and angular rate w (rad/s). Per communication step, with the
 * inputs held over it:
 *
 *   head        f_h = f + dw/dt x r + w x (w x r)          r = head.*, dw/dt = (w_k - w_k-1) / h
 *   reference   u_i = clip(k_i (f_h - g e_z)_i, +-L_i)     f_ref = u + g e_z  (to render)
 *               w_s = clip(k_j w_j, +-L_j)
 *   translation a = R(pose) f_ref - g e_z   (translation.inertial; else a = u)
 *               p_i = H_i(s) / s^2 a_i,     H_i = s^2 / (s^2 + 2 zeta wn s + wn^2) [* s / (s + wb)]
 *   tilt        pitch_t = -gain L(s) u_x / g,  roll_t = gain L(s) u_y / g,
 *               L = wn^2 / (s^2 + 2 zeta wn s + wn^2), then |d tilt / dt| <= tilt.rate_limit
 *   rotation    eta' = T(roll, pitch) w_s   (Euler-angle rates of R = Rz Ry Rx)
 *               beta_j = H_j(s) / s eta'_j,  H_j = s / (s + wn) or s^2 / (s^2 + 2 zeta wn s + wn^2)
 *   pose        (p, roll_r + roll_t, pitch_r + pitch_t, yaw_r), each clipped to its position
 *               limit (its rate 0 while clipped)
 *
 * Every linear filter (the channel's transfer function from its input to the displacement or
 * angle, strictly proper) is one Filter in controllable canonical form, advanced by its exact
 * zero-order-hold discretisation at the step h: x <- Phi x + Gamma u with
 * [[Phi, Gamma], [0, 1]] = exp([[A, B], [0, 0]] h) (scaling and squaring of the Taylor series,
 * to rounding), computed once per step size (discrete.*). The outputs after DoStep(t, h) are
 * the values at t + h; the rates are the
 * filters' exact derivatives there (with the held input where the filter feeds it through).
 * R and T are taken at the pose at t, the start of the step.
 */
#include "fmi_common.h"

#include <math.h>
#include <stdio.h>

/* N_STATES (the largest filter order) and N_CHANNELS (the filters) are the [sizes] of
 * variables.toml */
#define NM (N_STATES + 1)

enum { CH_X, CH_Y, CH_Z, CH_ROLL, CH_PITCH, CH_YAW, CH_TILT_ROLL, CH_TILT_PITCH };

static double clip(double x, double lo, double hi) { return x < lo ? lo : x > hi ? hi : x; }

/* ---- a linear filter: num(s) / den(s), controllable canonical form ---------------------- */

typedef struct {
    int n;              /* order, 1..N_STATES */
    double a[N_STATES]; /* den(s) = s^n + a[n-1] s^(n-1) + ... + a[0] */
    double b[N_STATES]; /* num(s) = b[n-1] s^(n-1) + ... + b[0] */
} Filter;

/* Displacement per acceleration of a translational axis: H(s) / s^2. */
static Filter translational_filter(int order, double wn, double zeta, double wb) {
    if (order == 2) return (Filter){2, {wn * wn, 2 * zeta * wn, 0}, {1, 0, 0}};
    return (Filter){3, {wn * wn * wb, wn * wn + 2 * zeta * wn * wb, 2 * zeta * wn + wb},
                    {0, 1, 0}};
}

/* Angle per angular rate of a rotational axis: H(s) / s. */
static Filter rotational_filter(int order, double wn, double zeta) {
    if (order == 1) return (Filter){1, {wn, 0, 0}, {1, 0, 0}};
    return (Filter){2, {wn * wn, 2 * zeta * wn, 0}, {0, 1, 0}};
}

/* The tilt low-pass. */
static Filter low_pass(double wn, double zeta) {
    return (Filter){2, {wn * wn, 2 * zeta * wn, 0}, {wn * wn, 0, 0}};
}

/* y = num/den u and its derivative, from the state x with the input u held. */
static void filter_output(const Filter *f, const double *x, double u, double *y, double *dy) {
    double out = 0, rate = 0, top = u;
    for (int j = 0; j < f->n; j++) {
        out += f->b[j] * x[j];
        top -= f->a[j] * x[j];
    }
    for (int j = 0; j + 1 < f->n; j++) rate += f->b[j] * x[j + 1];
    *y = out;
    *dy = rate + f->b[f->n - 1] * top;
}

/* The state at rest under the constant input u (every derivative 0). */
static void filter_steady(const Filter *f, double *x, double u) {
    for (int j = 0; j < N_STATES; j++) x[j] = 0;
    x[0] = u / f->a[0];
}

/* E = exp(Mh) for the n x n matrix Mh: scaling until the norm is below 1/2, Taylor series to
 * rounding, squaring back. A finite norm (< 2^1024) needs at most 1025 halvings, so the work
 * is bounded; false, E untouched, when the norm is not finite (the halving would not end). */
static bool expm(int n, double Mh[NM][NM], double E[NM][NM]) {
    double norm = 0;
    for (int i = 0; i < n; i++) {
        double row = 0;
        for (int j = 0; j < n; j++) row += fabs(Mh[i][j]);
        norm = fmax(norm, row);
    }
    if (!isfinite(norm)) return false;
    int squarings = 0;
    while (norm > 0.5) {
        norm *= 0.5;
        squarings++;
    }
    const double scale = ldexp(1.0, -squarings);
    double term[NM][NM], next[NM][NM];
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            term[i][j] = E[i][j] = (i == j);
            Mh[i][j] *= scale;
        }
    for (int k = 1; k <= 30; k++) {
        double largest = 0;
        for (int i = 0; i < n; i++)
            for (int j = 0; j < n; j++) {
                double s = 0;
                for (int l = 0; l < n; l++) s += term[i][l] * Mh[l][j];
                next[i][j] = s / k;
                largest = fmax(largest, fabs(next[i][j]));
            }
        for (int i = 0; i < n; i++)
            for (int j = 0; j < n; j++) {
                term[i][j] = next[i][j];
                E[i][j] += term[i][j];
            }
        if (largest < 1e-18) break;
    }
    for (int q = 0; q < squarings; q++) {
        for (int i = 0; i < n; i++)
            for (int j = 0; j < n; j++) {
                double s = 0;
                for (int l = 0; l < n; l++) s += E[i][l] * E[l][j];
                next[i][j] = s;
            }
        for (int i = 0; i < n; i++)
            for (int j = 0; j < n; j++) E[i][j] = next[i][j];
    }
    return true;
}

/* Phi (row-major, N_STATES x N_STATES) and Gamma (N_STATES) of the exact step of length h
 * with the input held: [[Phi, Gamma], [0, 1]] = exp([[A, B], [0, 0]] h); false, Phi and Gamma
 * untouched, when A h overflows. */
static bool discretise(const Filter *f, double h, double *phi, double *gamma) {
    const int n = f->n;
    double Mh[NM][NM] = {{0}}, E[NM][NM];
    for (int i = 0; i + 1 < n; i++) Mh[i][i + 1] = h;
    for (int j = 0; j < n; j++) Mh[n - 1][j] = -f->a[j] * h;
    Mh[n - 1][n] = h; /* B = e_n */
    if (!expm(n + 1, Mh, E)) return false;
    for (int i = 0; i < N_STATES; i++) {
        gamma[i] = i < n ? E[i][n] : 0;
        for (int j = 0; j < N_STATES; j++) phi[i * N_STATES + j] = i < n && j < n ? E[i][j] : 0;
    }
    return true;
}

/* x <- Phi x + Gamma u. */
static void filter_step(const Filter *f, const double *phi, const double *gamma, double *x,
                        double u) {
    double next[N_STATES];
    for (int i = 0; i < f->n; i++) {
        next[i] = gamma[i] * u;
        for (int j = 0; j < f->n; j++) next[i] += phi[i * N_STATES + j] * x[j];
    }
    for (int i = 0; i < f->n; i++) x[i] = next[i];
}

/* ---- the parameters of one axis ---------------------------------------------------------- */

typedef struct {
    const char *name;
    double scale, limit, wn, zeta, wb, position_limit;
    int order;
} Axis;

static Axis axis_of(const ModelInstance *comp, int k) {
    switch (k) {
    case CH_X: return (Axis){"x", M(x_scale), M(x_limit), M(x_wn), M(x_zeta), M(x_wb), M(x_plim), M(x_order)};
    case CH_Y: return (Axis){"y", M(y_scale), M(y_limit), M(y_wn), M(y_zeta), M(y_wb), M(y_plim), M(y_order)};
    case CH_Z: return (Axis){"z", M(z_scale), M(z_limit), M(z_wn), M(z_zeta), M(z_wb), M(z_plim), M(z_order)};
    case CH_ROLL: return (Axis){"roll", M(roll_scale), M(roll_limit), M(roll_wn), M(roll_zeta), 0, M(roll_plim), M(roll_order)};
    case CH_PITCH: return (Axis){"pitch", M(pitch_scale), M(pitch_limit), M(pitch_wn), M(pitch_zeta), 0, M(pitch_plim), M(pitch_order)};
    default: return (Axis){"yaw", M(yaw_scale), M(yaw_limit), M(yaw_wn), M(yaw_zeta), 0, M(yaw_plim), M(yaw_order)};
    }
}

static Filter filter_of(const ModelInstance *comp, int ch) {
    if (ch >= CH_TILT_ROLL) return low_pass(M(tilt_wn), M(tilt_zeta));
    const Axis ax = axis_of(comp, ch);
    return ch < CH_ROLL ? translational_filter(ax.order, ax.wn, ax.zeta, ax.wb)
                        : rotational_filter(ax.order, ax.wn, ax.zeta);
}

static double *state_of(ModelInstance *comp, int ch) {
    double *states[N_CHANNELS] = {M(state_x), M(state_y), M(state_z), M(state_roll),
                                  M(state_pitch), M(state_yaw), M(state_tilt_roll),
                                  M(state_tilt_pitch)};
    return states[ch];
}

static const char *channel_name(int ch) {
    static const char *names[N_CHANNELS] = {"x", "y", "z", "roll", "pitch", "yaw", "tilt roll",
                                            "tilt pitch"};
    return names[ch];
}

static Status check_parameters(ModelInstance *comp) {
    Status status = STATUS_OK;
    char name[48];
    for (int k = 0; k < 6; k++) {
        const Axis ax = axis_of(comp, k);
        const bool translational = k < CH_ROLL;
        const int lo = translational ? 2 : 1, hi = translational ? 3 : 2;
        snprintf(name, sizeof(name), "%s.scale", ax.name);
        check_nonnegative(comp, &status, name, ax.scale);
        snprintf(name, sizeof(name), "%s.limit", ax.name);
        check_positive(comp, &status, name, ax.limit);
        snprintf(name, sizeof(name), "%s.frequency", ax.name);
        check_positive(comp, &status, name, ax.wn);
        snprintf(name, sizeof(name), "%s.damping", ax.name);
        check_positive(comp, &status, name, ax.zeta);
        if (translational) {
            snprintf(name, sizeof(name), "%s.break_frequency", ax.name);
            check_positive(comp, &status, name, ax.wb);
        }
        snprintf(name, sizeof(name), "%s.position_limit", ax.name);
        if (k == CH_ROLL || k == CH_PITCH) /* T(roll, pitch) needs |pitch| < pi/2 */
            check_range(comp, &status, name, ax.position_limit, 1e-12, 1.5);
        else
            check_positive(comp, &status, name, ax.position_limit);
        if (ax.order < lo || ax.order > hi)
            status = worst(status, log_status(comp, STATUS_ERROR,
                                              "parameter %s.order = %d must be %d or %d",
                                              ax.name, ax.order, lo, hi));
    }
    check_nonnegative(comp, &status, "tilt.gain", M(tilt_gain));
    check_positive(comp, &status, "tilt.frequency", M(tilt_wn));
    check_positive(comp, &status, "tilt.damping", M(tilt_zeta));
    check_nonnegative(comp, &status, "tilt.rate_limit", M(tilt_rate_limit));
    check_finite(comp, &status, "head.x", M(head_x));
    check_finite(comp, &status, "head.y", M(head_y));
    check_finite(comp, &status, "head.z", M(head_z));
    check_positive(comp, &status, "gravity", M(gravity));
    if (status > STATUS_WARNING) return status;
    for (int ch = 0; ch < N_CHANNELS; ch++) {
        const Filter f = filter_of(comp, ch);
        bool finite = true;
        for (int j = 0; j < f.n; j++) finite = finite && isfinite(f.a[j]) && isfinite(f.b[j]);
        if (!finite)
            status = worst(status, log_status(comp, STATUS_ERROR,
                                              "parameters of the %s filter overflow its "
                                              "coefficients (denominator %g, %g, %g): its "
                                              "frequency or break frequency is too large",
                                              channel_name(ch), f.a[0], f.a[1], f.a[2]));
    }
    return status;
}

/* ---- the channels' inputs ------------------------------------------------------------------ */

static void cross(const double a[3], const double b[3], double c[3]) {
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

/* The references: u = scaled, limited specific force deviation at the head (vehicle frame) and
 * w_s = scaled, limited angular rate; alpha is the angular acceleration over the step. */
static void references(ModelInstance *comp, const double alpha[3], double u[3], double ws[3]) {
    const double f[3] = {M(force_x), M(force_y), M(force_z)};
    const double w[3] = {M(omega_x), M(omega_y), M(omega_z)};
    const double r[3] = {M(head_x), M(head_y), M(head_z)};
    double ar[3], wr[3], wwr[3];
    cross(alpha, r, ar);
    cross(w, r, wr);
    cross(w, wr, wwr);
    int clipped = 0;
    for (int i = 0; i < 3; i++) {
        const Axis t = axis_of(comp, CH_X + i), q = axis_of(comp, CH_ROLL + i);
        const double fh = f[i] + ar[i] + wwr[i] - (i == 2 ? M(gravity) : 0);
        u[i] = clip(t.scale * fh, -t.limit, t.limit);
        ws[i] = clip(q.scale * w[i], -q.limit, q.limit);
        if (u[i] != t.scale * fh) clipped |= 1 << i;
        if (ws[i] != q.scale * w[i]) clipped |= 1 << (3 + i);
    }
    M(limits_input) = clipped;
    M(reference_force_x) = u[0];
    M(reference_force_y) = u[1];
    M(reference_force_z) = u[2] + M(gravity);
    M(reference_rate_x) = ws[0];
    M(reference_rate_y) = ws[1];
    M(reference_rate_z) = ws[2];
}

/* Each channel's filter input from the references at the attitude (roll, pitch, yaw). */
static void channel_inputs(const ModelInstance *comp, const double u[3], const double ws[3],
                           double roll, double pitch, double yaw, double in[N_CHANNELS]) {
    const double g = M(gravity);
    const double cr = cos(roll), sr = sin(roll), cp = cos(pitch), sp = sin(pitch);
    const double cy = cos(yaw), sy = sin(yaw);
    if (M(inertial)) { /* a = R f_ref - g e_z, R = Rz(yaw) Ry(pitch) Rx(roll) */
        const double fr[3] = {u[0], u[1], u[2] + g};
        const double R[3][3] = {{cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr},
                                {sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr},
                                {-sp, cp * sr, cp * cr}};
        for (int i = 0; i < 3; i++)
            in[CH_X + i] = R[i][0] * fr[0] + R[i][1] * fr[1] + R[i][2] * fr[2] - (i == 2 ? g : 0);
    } else {
        for (int i = 0; i < 3; i++) in[CH_X + i] = u[i];
    }
    /* Euler-angle rates of the body rates w_s */
    in[CH_ROLL] = ws[0] + (ws[1] * sr + ws[2] * cr) * sp / cp;
    in[CH_PITCH] = ws[1] * cr - ws[2] * sr;
    in[CH_YAW] = (ws[1] * sr + ws[2] * cr) / cp;
    in[CH_TILT_ROLL] = M(tilt_gain) * u[1] / g;
    in[CH_TILT_PITCH] = -M(tilt_gain) * u[0] / g;
}

/* ---- the outputs ---------------------------------------------------------------------------- */

/* The tilt after the rate limit: from `previous` toward the demand, at most rate_limit h. */
static double rate_limited(const ModelInstance *comp, double previous, double demand,
                           double demand_rate, double h, double *rate, bool *limited) {
    const double r = M(tilt_rate_limit);
    *limited = false;
    if (!(r > 0)) {
        *rate = demand_rate;
        return demand;
    }
    const double step = demand - previous;
    if (h > 0 && fabs(step) > r * h) {
        *limited = true;
        *rate = step > 0 ? r : -r;
        return previous + *rate * h;
    }
    *rate = clip(demand_rate, -r, r);
    return demand;
}

/* The pose from the filter states (with the inputs `in` held), the tilt rate-limited over h
 * (h = 0: at initialisation, not limited). */
static void calculate_outputs(ModelInstance *comp, const double in[N_CHANNELS], double h) {
    double y[N_CHANNELS], dy[N_CHANNELS];
    for (int ch = 0; ch < N_CHANNELS; ch++) {
        const Filter f = filter_of(comp, ch);
        filter_output(&f, state_of(comp, ch), in[ch], &y[ch], &dy[ch]);
    }
    bool lim_roll, lim_pitch;
    double rate_roll, rate_pitch;
    M(tilt_roll) = rate_limited(comp, M(tilt_roll), y[CH_TILT_ROLL], dy[CH_TILT_ROLL], h,
                                &rate_roll, &lim_roll);
    M(tilt_pitch) = rate_limited(comp, M(tilt_pitch), y[CH_TILT_PITCH], dy[CH_TILT_PITCH], h,
                                 &rate_pitch, &lim_pitch);
    M(tilt_rate_roll) = rate_roll;
    M(tilt_rate_pitch) = rate_pitch;
    M(tilt_limited) = (lim_roll ? 1 : 0) | (lim_pitch ? 2 : 0);
    double pose[6] = {y[CH_X], y[CH_Y], y[CH_Z], y[CH_ROLL] + M(tilt_roll),
                      y[CH_PITCH] + M(tilt_pitch), y[CH_YAW]};
    double rate[6] = {dy[CH_X], dy[CH_Y], dy[CH_Z], dy[CH_ROLL] + rate_roll,
                      dy[CH_PITCH] + rate_pitch, dy[CH_YAW]};
    int held = 0;
    for (int k = 0; k < 6; k++) {
        const double lim = axis_of(comp, k).position_limit;
        if (fabs(pose[k]) > lim) {
            pose[k] = pose[k] > 0 ? lim : -lim;
            rate[k] = 0;
            held |= 1 << k;
        }
    }
    M(limits_active) = held;
    M(pose_x) = pose[0]; M(pose_y) = pose[1]; M(pose_z) = pose[2];
    M(pose_roll) = pose[3]; M(pose_pitch) = pose[4]; M(pose_yaw) = pose[5];
    M(rate_x) = rate[0]; M(rate_y) = rate[1]; M(rate_z) = rate[2];
    M(rate_roll) = rate[3]; M(rate_pitch) = rate[4]; M(rate_yaw) = rate[5];
}

/* The steady state of every filter under the current inputs: the tilt first, then the other
 * channels at the tilt's attitude. */
static void steady_states(ModelInstance *comp, const double u[3], const double ws[3]) {
    double in[N_CHANNELS];
    channel_inputs(comp, u, ws, 0, 0, 0, in);
    for (int ch = CH_TILT_ROLL; ch <= CH_TILT_PITCH; ch++) {
        const Filter f = filter_of(comp, ch);
        filter_steady(&f, state_of(comp, ch), in[ch]);
    }
    channel_inputs(comp, u, ws, in[CH_TILT_ROLL], in[CH_TILT_PITCH], 0, in);
    for (int ch = CH_X; ch <= CH_YAW; ch++) {
        const Filter f = filter_of(comp, ch);
        filter_steady(&f, state_of(comp, ch), in[ch]);
    }
}

Status model_initialize(ModelInstance *comp) {
    Status status = check_parameters(comp);
    if (status > STATUS_WARNING) return status;
    const double zero[3] = {0, 0, 0};
    double u[3], ws[3], in[N_CHANNELS];
    M(previous_omega_x) = M(omega_x);
    M(previous_omega_y) = M(omega_y);
    M(previous_omega_z) = M(omega_z);
    references(comp, zero, u, ws);
    for (int ch = 0; ch < N_CHANNELS; ch++)
        for (int j = 0; j < N_STATES; j++) state_of(comp, ch)[j] = 0;
    M(discrete_step) = 0; /* the parameters may have changed */
    if (M(steady_start)) steady_states(comp, u, ws);
    M(tilt_roll) = M(tilt_pitch) = 0;
    M(pose_roll) = M(pose_pitch) = M(pose_yaw) = 0;
    if (M(steady_start)) { /* the attitude the steady state was taken at */
        double tilt[N_CHANNELS];
        channel_inputs(comp, u, ws, 0, 0, 0, tilt);
        M(pose_roll) = tilt[CH_TILT_ROLL];
        M(pose_pitch) = tilt[CH_TILT_PITCH];
    }
    channel_inputs(comp, u, ws, M(pose_roll), M(pose_pitch), M(pose_yaw), in);
    calculate_outputs(comp, in, 0);
    return status;
}

Status model_do_step(ModelInstance *comp, double t, double h) {
    /* a new step size: every filter discretised first, so an overflow stops the step before
     * any state moves (discrete.step = 0 then forces the discretisation again) */
    if (h != M(discrete_step))
        for (int ch = 0; ch < N_CHANNELS; ch++) {
            const Filter f = filter_of(comp, ch);
            if (!discretise(&f, h, &M(discrete_phi[ch * N_STATES * N_STATES]),
                            &M(discrete_gamma[ch * N_STATES]))) {
                M(discrete_step) = 0;
                return log_status(comp, STATUS_ERROR,
                                  "DoStep(t = %.17g s, h = %g s): the %s filter's A h overflows "
                                  "(its denominator coefficients %g, %g, %g times h): step by "
                                  "less", t, h, channel_name(ch), f.a[0], f.a[1], f.a[2]);
            }
        }
    M(discrete_step) = h;
    const double w[3] = {M(omega_x), M(omega_y), M(omega_z)};
    const double alpha[3] = {(w[0] - M(previous_omega_x)) / h, (w[1] - M(previous_omega_y)) / h,
                             (w[2] - M(previous_omega_z)) / h};
    M(previous_omega_x) = w[0];
    M(previous_omega_y) = w[1];
    M(previous_omega_z) = w[2];
    double u[3], ws[3], in[N_CHANNELS];
    references(comp, alpha, u, ws);
    channel_inputs(comp, u, ws, M(pose_roll), M(pose_pitch), M(pose_yaw), in);
    for (int ch = 0; ch < N_CHANNELS; ch++) {
        const Filter f = filter_of(comp, ch);
        filter_step(&f, &M(discrete_phi[ch * N_STATES * N_STATES]),
                    &M(discrete_gamma[ch * N_STATES]), state_of(comp, ch), in[ch]);
    }
    calculate_outputs(comp, in, h);
    return STATUS_OK;
}
