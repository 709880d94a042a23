/* InverseKinematics: leg lengths and velocities of the Stewart platform from the pose.
 *
 *   L_i = p + R b_i - a_i,   l_i = |L_i|,   dl_i/dt = Z_i . dL_i/dt
 *
 * with p = (x, y, H + z), R = Rz(yaw) Ry(pitch) Rx(roll), a_i the base joints and b_i
 * the platform joints (common/platform.h). The actuator position is l_i - l_i,home.
 * A pose that needs a leg outside [stroke_min, stroke_max] is reported through
 * in_stroke and stroke_violations and a logged warning, never clipped.
 */
#include "fmi_common.h"
#include "geometry.h"

static Status calculate(ModelInstance *comp, const Platform *p) {
    const double neutral[6] = {0};
    const double pose[6] = {M(pose_x), M(pose_y), M(pose_z), M(pose_roll), M(pose_pitch), M(pose_yaw)};
    const double rate[6] = {M(rate_x), M(rate_y), M(rate_z), M(rate_roll), M(rate_pitch), M(rate_yaw)};
    Leg home[N_LEGS], legs[N_LEGS];
    platform_legs(p, neutral, home);
    int bad = platform_legs(p, pose, legs);
    if (bad)
        return log_status(comp, STATUS_ERROR, "pose puts leg %d through its own joint", bad);
    double dpsi[N_LEGS];
    platform_leg_rates(p, pose, legs, rate, M(leg_velocity), dpsi);
    int violations = 0;
    for (int i = 0; i < N_LEGS; i++) {
        M(leg_length[i]) = legs[i].length;
        M(leg_position[i]) = legs[i].length - home[i].length;
        if (M(leg_position[i]) < M(stroke_min) || M(leg_position[i]) > M(stroke_max))
            violations |= 1 << i;
    }
    if (violations && violations != M(stroke_violations)) {
        for (int i = 0; i < N_LEGS; i++)
            if (violations & (1 << i))
                log_warning(comp, "t = %g s: leg %d needs actuator position %.6f m, outside its "
                            "stroke [%g, %g] m", comp->time, i + 1, M(leg_position[i]),
                            M(stroke_min), M(stroke_max));
    }
    M(stroke_violations) = violations;
    M(in_stroke) = violations == 0;
    return violations ? STATUS_WARNING : STATUS_OK;
}

Status model_initialize(ModelInstance *comp) {
    Platform p;
    Status status = geometry_from_model(comp, &p);
    if (status > STATUS_WARNING) return status;
    if (!(M(stroke_min) < M(stroke_max)))
        return log_status(comp, STATUS_ERROR,
                          "parameters leg.stroke_min = %g m and leg.stroke_max = %g m contradict "
                          "each other (min must be below max)", M(stroke_min), M(stroke_max));
    return calculate(comp, &p);
}

Status model_do_step(ModelInstance *comp, double t, double h) {
    (void)t;
    (void)h;
    Platform p;
    geometry_platform(comp, &p);
    return calculate(comp, &p);
}
