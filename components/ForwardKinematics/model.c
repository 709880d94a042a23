/* ForwardKinematics: the mechanism. Pose from the six actuator positions q_i.
 *
 * With the screw coupling of paper 000, leg i is as long as
 *
 *   l_i(pose) = l_i,home + q_i + d_i + hand * (psi_i(pose) - psi_i,home) / (2 pi) * Da_i
 *
 * so the pose solves r_i(pose) = |L_i(pose)| - c_i (psi_i(pose) - psi_i,home) - l_i,home - d_i - q_i = 0
 * with c_i = hand Da_i / (2 pi), Da_i = screw.lead + leg[i].screw_lead_error and d_i the leg's
 * length offset (leg[i].length_offset, not seen by the encoder). The joint position errors
 * of geometry.toml enter the geometry (platform_home's cache). Newton-Raphson with the analytic Jacobian
 * J = d|L|/dpose - c dpsi/dpose (common/platform.c: the length and twist rows of a leg in
 * one pass, factorised in place and reused for the pose rates; the geometry and the
 * neutral legs come from platform_home's cache), warm-started from the previous
 * pose extrapolated with the last pose rates over the step (or from neutral while the
 * input solver.cold_start is true). Pose rates solve
 * J dpose/dt = dq/dt.
 */
#include "fmi_common.h"
#include "geometry.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define TWO_PI 6.283185307179586

static void read_pose(ModelInstance *comp, double pose[6]) {
    pose[0] = M(pose_x); pose[1] = M(pose_y); pose[2] = M(pose_z);
    pose[3] = M(pose_roll); pose[4] = M(pose_pitch); pose[5] = M(pose_yaw);
}

static void write_pose(ModelInstance *comp, const double pose[6], const double rate[6]) {
    M(pose_x) = pose[0]; M(pose_y) = pose[1]; M(pose_z) = pose[2];
    M(pose_roll) = pose[3]; M(pose_pitch) = pose[4]; M(pose_yaw) = pose[5];
    M(rate_x) = rate[0]; M(rate_y) = rate[1]; M(rate_z) = rate[2];
    M(rate_roll) = rate[3]; M(rate_pitch) = rate[4]; M(rate_yaw) = rate[5];
}

/* The screw coupling of every leg, c_i = hand (Da + lead error_i) / 2 pi: true when
 * any c_i is not 0 (the twist enters a residual). */
static bool coupling(ModelInstance *comp, double c[N_LEGS]) {
    const double hand = M(screw_hand), lead = M(screw_lead);
    for (int i = 0; i < N_LEGS; i++) c[i] = hand * (lead + M(screw_lead_error[i])) / TWO_PI;
    bool twist = false;
    for (int i = 0; i < N_LEGS; i++) twist |= c[i] != 0;
    return twist;
}

/* Leg residuals at `pose` (and the legs, the rotation): 0, or platform_legs' code.
 * `home` is l_i,home + the leg's length offset. Without `twist` (every c_i == 0) the twist
 * does not enter the residual (c (psi - psi_home) is +-0 exactly) and is left to the
 * caller, for the legs at the solution only. */
static int residuals(ModelInstance *comp, const PlatformHome *ph, const double c[N_LEGS],
                     bool twist, const double home[N_LEGS], const double pose[6], const Rotation *rot,
                     LegLanes *legs, double r[N_LEGS], double *worst_r) {
    int bad = lanes_legs(&ph->lanes, pose, rot, legs, twist);
    if (bad) return bad;
    /* l_i - c_i (psi_i - psi_i,home): exactly l_i when c_i == 0 (l_i > 0, psi_i finite; 0
     * without `twist`), so no test per leg */
    for (int i = 0; i < N_LEGS; i++)
        r[i] = legs->length[i] - c[i] * (legs->psi[i] - ph->home_psi[i]) - home[i] -
               M(actuator_position[i]);
    double worst = 0;
    for (int i = 0; i < N_LEGS; i++) {
        double e = fabs(r[i]);
        if (e > worst) worst = e;  /* fmax(worst, e) without the libm call */
    }
    *worst_r = worst;
    return 0;
}

/* J = d|L|/dpose - c dpsi/dpose at the legs (one pass over the legs), as its transpose JT,
 * factorised in place; false when singular */
static bool factorise(const PlatformHome *ph, const Rotation *rot, const LegLanes *legs,
                      const double c[N_LEGS], bool twist, double JT[6][N_LEGS], int piv[6]) {
    lanes_jacobian(&ph->lanes, rot, legs, c, twist, JT);
    return lu6t(JT, piv);
}

static Status solve(ModelInstance *comp, const PlatformHome *ph, double h) {
    double c[N_LEGS], home[N_LEGS];
    const bool twist = coupling(comp, c);
    for (int i = 0; i < N_LEGS; i++) home[i] = ph->home_length[i] + M(leg_length_offset[i]);
    const double tolerance = M(tolerance);
    const int max_iterations = M(max_iterations);
    Rotation rot;
    LegLanes legs;
    double pose[6], start[6], r[N_LEGS], JT[6][N_LEGS], dx[6], qdot[N_LEGS], rate[6];
    int piv[6];
    for (int i = 0; i < N_LEGS; i++) qdot[i] = M(actuator_velocity[i]);
    bool factorised = false;  /* J holds the factors of the last Newton iterate */
    read_pose(comp, start);
    if (M(cold_start))
        memset(pose, 0, sizeof(pose));
    else {
        /* extrapolate with the last pose rates: over a communication step the guess is
         * then second-order close and one Newton iteration usually suffices */
        const double rate[6] = {M(rate_x), M(rate_y), M(rate_z), M(rate_roll), M(rate_pitch), M(rate_yaw)};
        for (int k = 0; k < 6; k++) pose[k] = start[k] + rate[k] * h;
    }
    int it = 0, bad = 0;
    double worst_r = INFINITY;
    for (;;) {
        rotation_frame(&pose[3], &rot);
        bad = residuals(comp, ph, c, twist, home, pose, &rot, &legs, r, &worst_r);
        if (bad) break;
        if (worst_r < tolerance || it >= max_iterations) break;
        it++;
        factorised = factorise(ph, &rot, &legs, c, twist, JT, piv);
        if (!factorised) {
            bad = -1;
            break;
        }
        double minus_r[N_LEGS];
        for (int i = 0; i < N_LEGS; i++) minus_r[i] = -r[i];
        /* the step and the pose rates of these factors (used when the next iterate
         * converges), the two solves at once */
        lu6t_solve2(JT, piv, minus_r, qdot, dx, rate);
        /* keep a step inside the region where the linearisation means something */
        double scale = 1;
        for (int k = 0; k < 6; k++) {
            double e = fabs(dx[k]) / 0.5;
            if (e > scale) scale = e;
        }
        for (int k = 0; k < 6; k++) pose[k] += dx[k] / scale;
    }
    M(iterations) = it;
    if (bad || !(worst_r < M(tolerance))) {
        M(converged) = false;
        char detail[512];
        int n = 0;
        if (bad > 0) {
            n = snprintf(detail, sizeof(detail), "leg %d degenerate", bad);
        } else if (bad < 0) {
            n = snprintf(detail, sizeof(detail), "singular Jacobian");
        } else {
            n = snprintf(detail, sizeof(detail), "residuals");
            for (int i = 0; i < N_LEGS && n < (int)sizeof(detail) - 40; i++)
                if (fabs(r[i]) >= M(tolerance))
                    n += snprintf(detail + n, sizeof(detail) - n, " leg %d: %.3g m", i + 1, r[i]);
        }
        (void)n;
        /* keep the last good pose in the outputs */
        double rate0[6] = {M(rate_x), M(rate_y), M(rate_z), M(rate_roll), M(rate_pitch), M(rate_yaw)};
        write_pose(comp, start, rate0);
        return log_status(comp, STATUS_DISCARD,
                          "t = %g s: forward kinematics did not converge after %d iterations "
                          "(%s) for actuator positions [%g %g %g %g %g %g] m", comp->time, it,
                          detail, M(actuator_position[0]), M(actuator_position[1]),
                          M(actuator_position[2]), M(actuator_position[3]),
                          M(actuator_position[4]), M(actuator_position[5]));
    }
    /* pose rates: J dpose/dt = dq/dt, with the Jacobian of the last Newton iterate (it
     * differs from the one at the solution by the size of the last step, below 1e-6) */
    if (it == 0) {
        factorised = factorise(ph, &rot, &legs, c, twist, JT, piv);
        if (factorised) lu6t_solve2(JT, piv, qdot, qdot, rate, dx);
    }
    if (!factorised)
        return log_status(comp, STATUS_DISCARD, "t = %g s: the platform is at a singular pose",
                          comp->time);
    write_pose(comp, pose, rate);
    if (!twist) lanes_twists(&ph->lanes, &legs);  /* the twist outputs at the solution */
    for (int i = 0; i < N_LEGS; i++) {
        M(leg_twist[i]) = legs.psi[i];
        M(leg_length[i]) = legs.length[i];
    }
    M(converged) = true;
    return STATUS_OK;
}

Status model_initialize(ModelInstance *comp) {
    Platform p;
    Status status = geometry_from_model(comp, &p);  /* checks; the solve uses the cache */
    check_nonnegative(comp, &status, "screw.lead", M(screw_lead));
    for (int i = 0; i < N_LEGS; i++) {
        char name[40];
        snprintf(name, sizeof(name), "leg[%d].screw_lead_error", i + 1);
        check_finite(comp, &status, name, M(screw_lead_error[i]));
        snprintf(name, sizeof(name), "leg[%d].length_offset", i + 1);
        check_finite(comp, &status, name, M(leg_length_offset[i]));
    }
    check_positive(comp, &status, "solver.tolerance", M(tolerance));
    if (M(screw_hand) != 1 && M(screw_hand) != -1)
        status = log_status(comp, STATUS_ERROR, "parameter screw.hand = %d must be +1 or -1",
                            M(screw_hand));
    if (M(max_iterations) < 1 || M(max_iterations) > 1000)
        status = log_status(comp, STATUS_ERROR, "parameter solver.max_iterations = %d must be "
                            "in [1, 1000]", M(max_iterations));
    if (status > STATUS_WARNING) return status;
    return solve(comp, geometry_home(comp), 0.0);
}

Status model_do_step(ModelInstance *comp, double t, double h) {
    (void)t;
    return solve(comp, geometry_home(comp), h);
}
