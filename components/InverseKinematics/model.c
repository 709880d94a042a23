/* InverseKinematics: leg lengths and velocities of the Stewart platform from the pose.
 *
 *   L_i = p + R b_i - a_i,   l_i = |L_i|,   dl_i/dt = Z_i . dL_i/dt
 *
 * with p = (x, y, H + z), R = Rz(yaw) Ry(pitch) Rx(roll), a_i the base joints and b_i
 * the platform joints (common/platform.h), dl_i/dt = Z_i . v + omega . (R b_i x Z_i) with
 * omega the angular velocity of the angle rates. The actuator position is l_i - l_i,home.
 * A pose that needs a leg outside [stroke_min, stroke_max] is reported through
 * in_stroke and stroke_violations, never clipped, and by the status leg.stroke_status
 * chooses (default: a warning with its message when the set of legs changes).
 */
#include "fmi_common.h"
#include "geometry.h"

/* Lengths and their rates at the pose: one sin/cos per angle, no twist (atan2), the
 * geometry and the home lengths from platform_home's cache. */
static Status calculate(ModelInstance *comp, const PlatformHome *ph) {
    const double pose[6] = {M(pose_x), M(pose_y), M(pose_z), M(pose_roll), M(pose_pitch), M(pose_yaw)};
    const double rate[6] = {M(rate_x), M(rate_y), M(rate_z), M(rate_roll), M(rate_pitch), M(rate_yaw)};
    Rotation rot;
    LegLanes legs;
    rotation_frame(&pose[3], &rot);
    int bad = lanes_legs(&ph->lanes, pose, &rot, &legs, false);
    if (bad)
        return log_status(comp, STATUS_ERROR, "pose puts leg %d through its own joint", bad);
    double velocity[N_LEGS];
    lanes_length_rates(&rot, &legs, rate, velocity);
    for (int i = 0; i < N_LEGS; i++) M(leg_velocity[i]) = velocity[i];
    const double *home_length = ph->home_length;
    int violations = 0;
    for (int i = 0; i < N_LEGS; i++) {
        M(leg_length[i]) = legs.length[i];
        M(leg_position[i]) = legs.length[i] - home_length[i];
        if (M(leg_position[i]) < M(stroke_min) || M(leg_position[i]) > M(stroke_max))
            violations |= 1 << i;
    }
    bool say;
    Status status = stroke_status(M(stroke_status), violations, M(stroke_violations), &say);
    if (say)
        for (int i = 0; i < N_LEGS; i++)
            if (violations & (1 << i))
                log_status(comp, status, "t = %g s: leg %d needs actuator position %.6f m, "
                           "outside its stroke [%g, %g] m", comp->time, i + 1,
                           M(leg_position[i]), M(stroke_min), M(stroke_max));
    M(stroke_violations) = violations;
    M(in_stroke) = violations == 0;
    return status;
}

Status model_initialize(ModelInstance *comp) {
    Platform p;
    Status status = geometry_from_model(comp, &p);
    check_stroke_mode(comp, &status, M(stroke_status));
    if (status > STATUS_WARNING) return status;
    if (!(M(stroke_min) < M(stroke_max)))
        return log_status(comp, STATUS_ERROR,
                          "parameters leg.stroke_min = %g m and leg.stroke_max = %g m contradict "
                          "each other (min must be below max)", M(stroke_min), M(stroke_max));
    return calculate(comp, geometry_home(comp));
}

Status model_do_step(ModelInstance *comp, double t, double h) {
    (void)t;
    (void)h;
    return calculate(comp, geometry_home(comp));
}
