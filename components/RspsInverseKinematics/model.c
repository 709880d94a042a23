/* RspsInverseKinematics: leg lengths and hinge rail angles of the 6-RSPS platform (paper 001)
 * from the pose and each hinge's own deviation (common/kinematics/rsps.h for the frames):
 *
 *   theta_Bi = c_i + yaw + s_i (beta + delta_i),   dtheta_Bi/dt = dyaw/dt + s_i ddelta_i/dt
 *   L_i = P + R A_i - B_i(theta_Bi),   l_i = |L_i|,   P = (x, y, neutral_height + z)
 *   dl_i/dt = Z_i . (dP/dt + dR/dt A_i - dB_i/dtheta_Bi dtheta_Bi/dt),   Z_i = L_i / l_i
 *
 * with the pose (x, y, z, roll, pitch, yaw) from neutral and R = Rz(yaw) Ry(pitch) Rx(roll),
 * as every FMU. The hinge angles are continuous: the yaw may turn any number of times. The
 * actuator position is l_i minus the neutral length (pose 0, delta = 0). A pose that needs
 * a leg outside [stroke_min, stroke_max] is reported through in_stroke, stroke_violations
 * and a logged warning, never clipped. Deviations that make a slider pass its neighbour are
 * an error.
 */
#include "fmi_common.h"
#include "rsps.h"

static Status calculate(ModelInstance *comp, const RspsHome *rh) {
    const RspsGeometry *g = &rh->g;
    const double pose[6] = {M(pose_x), M(pose_y), M(pose_z), M(pose_roll), M(pose_pitch),
                            M(pose_yaw)};
    const double rate[6] = {M(rate_x), M(rate_y), M(rate_z), M(rate_roll), M(rate_pitch),
                            M(rate_yaw)};
    double theta[N_LEGS], theta_rate[N_LEGS], gap = 0;
    RspsLeg legs[N_LEGS];

    /* rail order checked on the deviations alone (yaw = 0), as stewartsim.kinematics.rsps does */
    rsps_hinge_angles(g, 0.0, M(deviation), theta);
    int k = rsps_rail_order(theta, &gap);
    if (k)
        return log_status(comp, STATUS_ERROR,
                          "t = %g s: hinge deviations break the rail order (sliders cannot pass "
                          "each other): a gap of %g rad from hinge %d to hinge %d (deviations "
                          "[%g %g %g %g %g %g] rad)", comp->time, gap, k, k % N_LEGS + 1,
                          M(deviation[0]), M(deviation[1]), M(deviation[2]), M(deviation[3]),
                          M(deviation[4]), M(deviation[5]));

    rsps_hinge_angles(g, pose[5], M(deviation), theta);
    rsps_hinge_rates(g, rate[5], M(deviation_rate), theta_rate);
    double dl[N_LEGS];
    int bad = rsps_legs_and_rates(g, pose, theta, rate, theta_rate, legs, dl);
    if (bad)
        return log_status(comp, STATUS_ERROR, "t = %g s: the pose puts platform joint %d on "
                          "its hinge (leg %d of zero length)", comp->time, bad, bad);
    if (!rh->neutral_ok)
        return log_status(comp, STATUS_ERROR, "geometry: a leg has zero length at the neutral "
                          "pose");
    const double *home = rh->neutral_length;
    for (int i = 0; i < N_LEGS; i++) M(leg_velocity[i]) = dl[i];

    int violations = 0;
    for (int i = 0; i < N_LEGS; i++) {
        M(leg_length[i]) = legs[i].length;
        M(leg_position[i]) = legs[i].length - home[i];
        M(hinge_angle[i]) = theta[i];
        M(hinge_rate[i]) = theta_rate[i];
        if (M(leg_position[i]) < M(stroke_min) || M(leg_position[i]) > M(stroke_max))
            violations |= 1 << i;
    }
    bool say;
    Status status = stroke_status(M(stroke_status), violations, M(stroke_violations), &say);
    if (say)
        for (int i = 0; i < N_LEGS; i++)
            if (violations & (1 << i))
                log_status(comp, status, "t = %g s: leg %d needs actuator position %.6f m "
                           "(length %.6f m), outside its stroke [%g, %g] m", comp->time, i + 1,
                           M(leg_position[i]), M(leg_length[i]), M(stroke_min), M(stroke_max));
    M(stroke_violations) = violations;
    M(in_stroke) = violations == 0;
    return status;
}

Status model_initialize(ModelInstance *comp) {
    RspsGeometry g;
    Status status = rsps_geometry_from_model(comp, &g);
    check_stroke_mode(comp, &status, M(stroke_status));
    if (status > STATUS_WARNING) return status;
    return calculate(comp, rsps_geometry_home(comp));
}

Status model_do_step(ModelInstance *comp, double t, double h) {
    (void)t;
    (void)h;
    return calculate(comp, rsps_geometry_home(comp));
}
