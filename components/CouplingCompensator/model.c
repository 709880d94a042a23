/* CouplingCompensator: the screw-coupling compensation of paper 000 (eq. 12-21).
 *
 * A leg's nut sits on a screw between two gimbals, so when the legs twist about their
 * own axes (psi_i changes) the nut turns on the screw and the leg changes length by
 * hand * (psi_i - psi_i,home) / (2 pi) * Da although the actuator did not move (this is
 * the mechanism in ForwardKinematics). The compensator adds the opposite length:
 *
 *   L_i = B_i - A_i                                  eq. 12-13 (common/platform.c)
 *   Z_i = L_i / |L_i|                                eq. 14, 16
 *   X_mi = Z_i x G_mi / |Z_i x G_mi|, G_mi = R G_mi^B  eq. 15
 *   X_ni = Z_i x G_ni / |Z_i x G_ni|                 eq. 17
 *   psi_i = atan2((X_mi x X_ni) . Z_i, X_mi . X_ni)  eq. 18 with its sign rule
 *   omega_si = d psi_i / dt                          eq. 19, derived exactly (README)
 *   Delta_i = -hand * (psi_i - psi_i,home) / (2 pi) * Da          eq. 20
 *   L_ti = l_i + Delta_i                  (form 0, absolute)
 *   L_ti = l_i + (Delta_i - Delta_pi)     (form 1, the paper's eq. 21)
 *
 * with l_i the theoretical length from the InverseKinematics FMU and Delta_pi the
 * correction at the previous communication point (a local variable, advanced by DoStep
 * only). The actuator position to command is L_ti - l_i,home.
 */
#include "fmi_common.h"
#include "geometry.h"

#include <math.h>

#define TWO_PI 6.283185307179586

/* theory[i].length further than this from |L_i(pose)| is reported (m) */
#define MISMATCH_TOLERANCE 1e-3

static Status check_parameters(ModelInstance *comp, Platform *p) {
    Status status = geometry_from_model(comp, p);
    check_nonnegative(comp, &status, "screw.lead", M(screw_lead));
    if (M(screw_hand) != 1 && M(screw_hand) != -1)
        status = worst(status, log_status(comp, STATUS_ERROR,
                                          "parameter screw.hand = %d must be +1 or -1",
                                          M(screw_hand)));
    if (M(form) != 0 && M(form) != 1)
        status = worst(status, log_status(comp, STATUS_ERROR,
                                          "parameter compensation.form = %d must be 0 (absolute) "
                                          "or 1 (incremental, eq. 21)", M(form)));
    return status;
}

/* The outputs from the inputs at one communication point. Nothing is written unless
 * every check passed, so a failed call leaves the last good outputs in place. */
static Status calculate(ModelInstance *comp, bool initial) {
    Status status = STATUS_OK;
    if (initial) {
        Platform checked;
        status = check_parameters(comp, &checked);
    }
    if (status > STATUS_WARNING) return status;
    /* parameters checked at initialisation; geometry and home legs from the cache */
    const PlatformHome *ph = geometry_home(comp);
    for (int i = 0; i < N_LEGS; i++)
        if (!(M(theory_length[i]) > 0))
            status = worst(status, log_status(comp, STATUS_ERROR,
                                              "t = %g s: input theory[%d].length = %g m must be "
                                              "positive (connect leg[%d].length of the "
                                              "InverseKinematics FMU)", comp->time, i + 1,
                                              M(theory_length[i]), i + 1));
    if (status > STATUS_WARNING) return status;

    const double pose[6] = {M(pose_x), M(pose_y), M(pose_z), M(pose_roll), M(pose_pitch), M(pose_yaw)};
    const double rate[6] = {M(rate_x), M(rate_y), M(rate_z), M(rate_roll), M(rate_pitch), M(rate_yaw)};
    Rotation rot;
    LegState legs[N_LEGS];
    rotation_frame(&pose[3], &rot);
    int bad = platform_legs_state(&ph->p, pose, &rot, legs, true);
    if (bad)
        return log_status(comp, STATUS_ERROR,
                          "t = %g s: the commanded pose [%g %g %g m, %g %g %g rad] puts leg %d "
                          "through its own joint or along a gimbal axis, where its coupling angle "
                          "is undefined", comp->time, pose[0], pose[1], pose[2], pose[3], pose[4],
                          pose[5], bad);

    /* eq. 19: omega_si, the derivative of psi_i along the pose rates (one pass per leg) */
    LegGradient grad[N_LEGS];
    double w[3], omega[N_LEGS];
    platform_state_gradients(&ph->p, legs, true, grad);
    rotation_omega(&rot, &rate[3], w);
    for (int i = 0; i < N_LEGS; i++) {
        const LegGradient *d = &grad[i];
        omega[i] = d->a[0] * rate[0] + d->a[1] * rate[1] + d->a[2] * rate[2] +
                   d->ma[0] * w[0] + d->ma[1] * w[1] + d->ma[2] * w[2];
    }

    const double c = M(screw_hand) * M(screw_lead) / TWO_PI;
    double mismatch = 0;
    int mismatch_leg = 0;
    for (int i = 0; i < N_LEGS; i++) {
        double psi = remainder(legs[i].psi - ph->home_psi[i], TWO_PI);  /* eq. 18, from home */
        double delta = -c * psi;                                     /* eq. 20 */
        double applied = M(form) == 0 ? delta : delta - M(previous_correction[i]); /* eq. 21 */
        M(coupling_angle[i]) = psi;
        M(coupling_rate[i]) = omega[i];
        M(correction[i]) = delta;
        M(leg_length[i]) = M(enabled) ? M(theory_length[i]) + applied : M(theory_length[i]);
        M(leg_position[i]) = M(leg_length[i]) - ph->home_length[i];
        double e = fabs(M(theory_length[i]) - legs[i].length);
        if (e > mismatch) {
            mismatch = e;
            mismatch_leg = i;
        }
    }

    bool mismatched = mismatch > MISMATCH_TOLERANCE;
    if (mismatched && !M(theory_mismatch)) {
        log_warning(comp, "t = %g s: input theory[%d].length = %.6f m differs by %.3g m from the "
                    "length of leg %d at the commanded pose; check that the geometry parameters "
                    "match the InverseKinematics FMU and that both see the same pose",
                    comp->time, mismatch_leg + 1, M(theory_length[mismatch_leg]), mismatch,
                    mismatch_leg + 1);
        status = worst(status, STATUS_WARNING);
    }
    M(theory_mismatch) = mismatched;
    return status;
}

Status model_initialize(ModelInstance *comp) { return calculate(comp, true); }

Status model_do_step(ModelInstance *comp, double t, double h) {
    (void)t;
    (void)h;
    /* the correction of the last calculation (at t) becomes Delta_pi for t + h */
    double kept[N_LEGS];
    for (int i = 0; i < N_LEGS; i++) {
        kept[i] = M(previous_correction[i]);
        M(previous_correction[i]) = M(correction[i]);
    }
    Status status = calculate(comp, false);
    if (status > STATUS_WARNING)
        for (int i = 0; i < N_LEGS; i++) M(previous_correction[i]) = kept[i];
    return status;
}
