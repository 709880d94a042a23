/* Trajectory: the commanded pose of the platform as a source FMU.
 *
 * For every degree of freedom k (x, y, z, roll, pitch, yaw)
 *
 *   q_k(t)  = r(t) (o_k + A_k sin(w_k t + phi_k)),     w_k = 2 pi f_k
 *   dq_k/dt = r'(t) (o_k + A_k sin(w_k t + phi_k)) + r(t) A_k w_k cos(w_k t + phi_k)
 *
 * with the ramp-in r(t) = s(tau), tau = (t - t0) / T_ramp clipped to [0, 1], and the
 * quintic smoothstep s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 (zero slope and curvature at
 * both ends). T_ramp = 0 turns the ramp off (r = 1). After DoStep(t, h) the outputs are
 * the values at t + h; during initialisation they are the values at the start time t0.
 */
#include "fmi_common.h"

#include <math.h>
#include <stdio.h>

#define N_DOF 6
#define TWO_PI 6.283185307179586

static Status check_parameters(ModelInstance *comp) {
    Status status = STATUS_OK;
    const char *names[N_DOF] = {"x", "y", "z", "roll", "pitch", "yaw"};
    const double f[N_DOF] = {M(frequency_x), M(frequency_y), M(frequency_z),
                             M(frequency_roll), M(frequency_pitch), M(frequency_yaw)};
    const double o[N_DOF] = {M(offset_x), M(offset_y), M(offset_z),
                             M(offset_roll), M(offset_pitch), M(offset_yaw)};
    const double a[N_DOF] = {M(amplitude_x), M(amplitude_y), M(amplitude_z),
                             M(amplitude_roll), M(amplitude_pitch), M(amplitude_yaw)};
    const double p[N_DOF] = {M(phase_x), M(phase_y), M(phase_z),
                             M(phase_roll), M(phase_pitch), M(phase_yaw)};
    char name[32];
    for (int k = 0; k < N_DOF; k++) {
        snprintf(name, sizeof(name), "%s.frequency", names[k]);
        check_nonnegative(comp, &status, name, f[k]);
        snprintf(name, sizeof(name), "%s.offset", names[k]);
        check_finite(comp, &status, name, o[k]);
        snprintf(name, sizeof(name), "%s.amplitude", names[k]);
        check_finite(comp, &status, name, a[k]);
        snprintf(name, sizeof(name), "%s.phase", names[k]);
        check_finite(comp, &status, name, p[k]);
    }
    check_nonnegative(comp, &status, "ramp.duration", M(ramp_duration));
    return status;
}

/* r(t) and dr/dt of the ramp-in. */
static void ramp(const ModelInstance *comp, double t, double *r, double *dr) {
    const double T = M(ramp_duration);
    if (!(T > 0)) {
        *r = 1;
        *dr = 0;
        return;
    }
    const double tau = (t - comp->startTime) / T;
    if (tau <= 0) {
        *r = 0;
        *dr = 0;
    } else if (tau >= 1) {
        *r = 1;
        *dr = 0;
    } else {
        *r = tau * tau * tau * (10 + tau * (-15 + 6 * tau));
        *dr = 30 * tau * tau * (1 - tau) * (1 - tau) / T;
    }
}

/* The pose and pose rates at time t. */
static Status calculate(ModelInstance *comp, double t) {
    const double o[N_DOF] = {M(offset_x), M(offset_y), M(offset_z),
                             M(offset_roll), M(offset_pitch), M(offset_yaw)};
    const double a[N_DOF] = {M(amplitude_x), M(amplitude_y), M(amplitude_z),
                             M(amplitude_roll), M(amplitude_pitch), M(amplitude_yaw)};
    const double f[N_DOF] = {M(frequency_x), M(frequency_y), M(frequency_z),
                             M(frequency_roll), M(frequency_pitch), M(frequency_yaw)};
    const double p[N_DOF] = {M(phase_x), M(phase_y), M(phase_z),
                             M(phase_roll), M(phase_pitch), M(phase_yaw)};
    double r, dr, q[N_DOF], dq[N_DOF];
    ramp(comp, t, &r, &dr);
    for (int k = 0; k < N_DOF; k++) {
        const double w = TWO_PI * f[k];
        const double shape = o[k] + a[k] * sin(w * t + p[k]);
        q[k] = r * shape;
        dq[k] = dr * shape + r * a[k] * w * cos(w * t + p[k]);
    }
    M(pose_x) = q[0]; M(pose_y) = q[1]; M(pose_z) = q[2];
    M(pose_roll) = q[3]; M(pose_pitch) = q[4]; M(pose_yaw) = q[5];
    M(rate_x) = dq[0]; M(rate_y) = dq[1]; M(rate_z) = dq[2];
    M(rate_roll) = dq[3]; M(rate_pitch) = dq[4]; M(rate_yaw) = dq[5];
    M(ramp_factor) = r;
    return STATUS_OK;
}

Status model_initialize(ModelInstance *comp) {
    Status status = check_parameters(comp);
    if (status > STATUS_WARNING) return status;
    return worst(status, calculate(comp, comp->time));
}

Status model_do_step(ModelInstance *comp, double t, double h) {
    return calculate(comp, t + h);
}
