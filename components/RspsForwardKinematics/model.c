/* RspsForwardKinematics: the pose of the 6-RSPS platform (paper 001) from its six leg
 * lengths l_i and six hinge rail angles theta_Bi (common/kinematics/rsps.h for the frames).
 *
 * The pose (x, y, z, roll, pitch, yaw) from neutral, R = Rz(yaw) Ry(pitch) Rx(roll), as
 * every FMU, solves r_i(pose) = |P + R A_i - B_i(theta_Bi)| - l_i = 0 with
 * P = (x, y, neutral_height + z) by Newton-Raphson with the analytic Jacobian J = dl/dpose
 * and a halving line search (common/kinematics/rsps.c, as
 * stewartsim.kinematics.rsps.pose_from_leg_lengths), warm-started from the previous pose,
 * or from the neutral pose turned to the hinges' yaw while the input solver.cold_start is
 * true and at initialisation. The constraints repeat every 2 pi in yaw; the number of
 * turns comes from the hinges (mean_i(theta_Bi - nominal_i)), so the yaw is continuous and
 * never wrapped.
 *
 * The pose rates solve J dpose/dt = dl/dt - diag(dl_i/dtheta_Bi) dtheta_B/dt.
 *
 * A solve that does not meet solver.tolerance, or meets it at a singular point or in
 * another assembly mode, returns a discard with a message naming the legs and values;
 * the outputs keep the last good pose and solver.converged is false. Bad inputs (a
 * non-positive length, hinge angles out of rail order or wrapped) are an error.
 */
#include "fmi_common.h"
#include "rsps.h"

#include <math.h>
#include <stdio.h>

static void write_pose(ModelInstance *comp, const double pose[6], const double rate[6]) {
    M(pose_x) = pose[0]; M(pose_y) = pose[1]; M(pose_z) = pose[2];
    M(pose_roll) = pose[3]; M(pose_pitch) = pose[4]; M(pose_yaw) = pose[5];
    M(rate_x) = rate[0]; M(rate_y) = rate[1]; M(rate_z) = rate[2];
    M(rate_roll) = rate[3]; M(rate_pitch) = rate[4]; M(rate_yaw) = rate[5];
}

static Status check_inputs(ModelInstance *comp) {
    for (int i = 0; i < N_LEGS; i++)
        if (!(M(leg_length[i]) > 0))
            return log_status(comp, STATUS_ERROR, "t = %g s: input leg[%d].length = %g m must "
                              "be positive", comp->time, i + 1, M(leg_length[i]));
    double gap = 0;
    int k = rsps_rail_order(M(hinge_angle), &gap);
    if (k)
        return log_status(comp, STATUS_ERROR,
                          "t = %g s: hinge angles must keep the rail order 1..6 (sliders cannot "
                          "pass each other) and be continuous, not wrapped; got a gap of %g rad "
                          "from hinge %d to hinge %d (angles [%g %g %g %g %g %g] rad)",
                          comp->time, gap, k, k % N_LEGS + 1, M(hinge_angle[0]),
                          M(hinge_angle[1]), M(hinge_angle[2]), M(hinge_angle[3]),
                          M(hinge_angle[4]), M(hinge_angle[5]));
    return STATUS_OK;
}

/* Stroke of the input lengths: reported, never clipped. */
static Status report_stroke(ModelInstance *comp, const RspsHome *rh) {
    if (!rh->neutral_ok)
        return log_status(comp, STATUS_ERROR, "geometry: a leg has zero length at the neutral "
                          "pose");
    const double *home = rh->neutral_length;
    int violations = 0;
    for (int i = 0; i < N_LEGS; i++) {
        double q = M(leg_length[i]) - home[i];
        if (q < M(stroke_min) || q > M(stroke_max)) violations |= 1 << i;
    }
    bool say;
    Status status = stroke_status(M(stroke_status), violations, M(stroke_violations), &say);
    if (say)
        for (int i = 0; i < N_LEGS; i++)
            if (violations & (1 << i))
                log_status(comp, status, "t = %g s: leg %d length %.6f m is actuator position "
                           "%.6f m, outside its stroke [%g, %g] m", comp->time, i + 1,
                           M(leg_length[i]), M(leg_length[i]) - home[i], M(stroke_min),
                           M(stroke_max));
    M(stroke_violations) = violations;
    M(in_stroke) = violations == 0;
    return status;
}

static Status solve(ModelInstance *comp, const RspsHome *rh, bool cold) {
    const RspsGeometry *g = &rh->g;
    Status status = check_inputs(comp);
    if (status > STATUS_WARNING) return status;
    status = report_stroke(comp, rh);
    if (status > STATUS_WARNING) return status;

    double pose[6] = {M(pose_x), M(pose_y), M(pose_z), M(pose_roll), M(pose_pitch),
                      M(pose_yaw)};
    RspsSolve info;
    RspsResult result = rsps_forward(g, M(leg_length), M(hinge_angle), cold, M(tolerance),
                                     M(max_iterations), M(max_condition), pose, &info);
    M(iterations) = info.iterations;
    if (isfinite(info.residual)) M(residual) = info.residual;  /* else: as before */

    if (result != RSPS_CONVERGED) {
        /* keep the last good pose and rates in the outputs */
        M(converged) = false;
        char detail[512];
        int n = 0;
        switch (result) {
        case RSPS_MAX_ITERATIONS:
        case RSPS_SINGULAR_JACOBIAN:
        case RSPS_DIVERGED:
            n = snprintf(detail, sizeof(detail), "residuals");
            for (int i = 0; i < N_LEGS && n < (int)sizeof(detail) - 40; i++)
                if (!(fabs(info.r[i]) <= M(tolerance)))
                    n += snprintf(detail + n, sizeof(detail) - n, " leg %d: %.3g m", i + 1,
                                  info.r[i]);
            break;
        case RSPS_DEGENERATE_LEG:
            snprintf(detail, sizeof(detail), "leg %d of zero length", info.degenerate_leg);
            break;
        case RSPS_SINGULAR_POSE:
            snprintf(detail, sizeof(detail), "condition number %.3g above solver.max_condition "
                     "= %g at the solution", info.condition, M(max_condition));
            break;
        default:
            snprintf(detail, sizeof(detail), "solution z = %.6g m from neutral (origin %.6g m "
                     "above the rail), yaw = %.6g rad; the hinges' yaw is %.6g rad", pose[2],
                     g->neutral_height + pose[2], pose[5], info.yaw_reference);
            break;
        }
        return log_status(comp, STATUS_DISCARD,
                          "t = %g s: forward kinematics did not converge (%s) after %d "
                          "iterations (%s) for leg lengths [%.9g %.9g %.9g %.9g %.9g %.9g] m "
                          "and hinge angles [%.9g %.9g %.9g %.9g %.9g %.9g] rad; keeping the "
                          "last good pose", comp->time, rsps_result_text(result),
                          info.iterations, detail, M(leg_length[0]), M(leg_length[1]),
                          M(leg_length[2]), M(leg_length[3]), M(leg_length[4]),
                          M(leg_length[5]), M(hinge_angle[0]), M(hinge_angle[1]),
                          M(hinge_angle[2]), M(hinge_angle[3]), M(hinge_angle[4]),
                          M(hinge_angle[5]));
    }

    /* pose rates at the solution: J dpose/dt = dl/dt - diag(dl_i/dtheta_Bi) dtheta_B/dt,
     * with the legs, J and the hinge points of the solve (a converged solve has them) */
    double h[N_LEGS], b[N_LEGS], rate[6];
    rsps_hinge_jacobian_at(info.B, info.legs, h);
    for (int i = 0; i < N_LEGS; i++) b[i] = M(leg_velocity[i]) - h[i] * M(hinge_rate[i]);
    if (info.at_solution) lu6_solve(info.LU, info.piv, b, rate);
    if (!info.at_solution) {
        M(converged) = false;
        return log_status(comp, STATUS_DISCARD, "t = %g s: the platform is at a singular pose "
                          "(pose rates undetermined); keeping the last good pose", comp->time);
    }
    write_pose(comp, pose, rate);
    M(converged) = true;
    return status;
}

Status model_initialize(ModelInstance *comp) {
    RspsGeometry g;
    Status status = rsps_geometry_from_model(comp, &g);
    check_positive(comp, &status, "solver.tolerance", M(tolerance));
    check_positive(comp, &status, "solver.max_condition", M(max_condition));
    check_stroke_mode(comp, &status, M(stroke_status));
    if (M(max_iterations) < 1 || M(max_iterations) > 1000)
        status = log_status(comp, STATUS_ERROR, "parameter solver.max_iterations = %d must be "
                            "in [1, 1000]", M(max_iterations));
    if (status > STATUS_WARNING) return status;

    /* the geometry must hold the platform at its neutral pose */
    const double zero[N_LEGS] = {0};
    const double neutral[6] = {0};
    double theta[N_LEGS], J[N_LEGS][6];
    RspsLeg legs[N_LEGS];
    rsps_hinge_angles(&g, 0.0, zero, theta);
    if (rsps_legs(&g, neutral, theta, legs))
        return log_status(comp, STATUS_ERROR, "geometry: a leg has zero length at the neutral "
                          "pose");
    rsps_pose_jacobian(&g, neutral, legs, J);
    double cond = rsps_condition(J);
    if (!(cond <= M(max_condition)))
        return log_status(comp, STATUS_ERROR,
                          "geometry is singular at the neutral pose (r_B %g m, r_A %g m, alpha "
                          "%g rad, beta %g rad, neutral height %g m: condition number %.3g): the "
                          "legs cannot hold the platform", M(r_B), M(r_A), M(alpha), M(beta),
                          M(neutral_height), cond);
    /* no previous pose yet: always a cold start */
    return solve(comp, rsps_geometry_home(comp), true);
}

Status model_do_step(ModelInstance *comp, double t, double h) {
    (void)t;
    (void)h;
    return solve(comp, rsps_geometry_home(comp), M(cold_start));
}
