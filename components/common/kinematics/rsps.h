/* Kinematics of the 6-RSPS platform of paper 001, shared by RspsInverseKinematics and
 * RspsForwardKinematics. The Python reference is stewartsim/kinematics/rsps.py; this file
 * follows it equation for equation, including its corrections to the paper.
 *
 * Six legs of variable length join the platform joints A_i to six sliders B_i that ride
 * a circular rail of radius r_B on the base, each slider driven by its own motor.
 *
 * Frames (SI: m, rad): the base frame has its origin at the rail centre, z up, the rail
 * in z = 0. The platform frame has its origin at the centre of the platform joint
 * circle, the joints at z = joint_height in it. A pose is (x, y, z, roll, pitch, yaw),
 * as in every FMU (README, "Conventions"): the platform origin relative to its neutral
 * position, which is neutral_height above the rail plane, so that the origin is at
 * P = (x, y, neutral_height + z) in the base frame, and the angles of
 * R = Rz(yaw) Ry(pitch) Rx(roll). yaw is a continuous angle, never wrapped. (The paper's
 * Pi = (x, y, z, psi, phi, varphi) is (x, y, neutral_height + z, roll, pitch, yaw).)
 *
 *   A_i     = r_A (cos theta_Ai, sin theta_Ai, 0) + (0, 0, joint_height)   (eq. 3, cos/sin)
 *   theta_Ai = a_i - s_i alpha,  a_i = (i-1) pi/3 (odd i), i pi/3 (even i) (eq. 3, pi/3)
 *   theta_Bi = c_i + yaw + s_i (beta + delta_i)                             (eq. 2, +yaw)
 *   c_i     = i pi/3 (odd i), (i-1) pi/3 (even i);  s_i = -1 (odd i), +1 (even i)
 *   B_i     = r_B (cos theta_Bi, sin theta_Bi, 0)
 *   L_i     = P + R A_i - B_i,  l_i = |L_i|,  P = (x, y, neutral_height + z) (eq. 4)
 *
 * Leg i is numbered 1..6 in the comments and 0..5 in the arrays.
 */
#ifndef RSPS_H
#define RSPS_H

#include "platform.h"

#include <stdbool.h>
#include <stddef.h>

typedef struct {
    double r_B;            /* rail radius, m */
    double r_A;            /* platform joint circle radius, m */
    double alpha;          /* half angle of a platform joint pair, rad */
    double beta;           /* half angle of a nominal hinge pair, rad */
    double joint_height;   /* z of the platform joints in the platform frame, m */
    double neutral_height; /* height of the platform origin above the rail at the neutral pose, m */
    double A[N_LEGS][3];   /* platform joints A_i, platform frame, m */
    double side[N_LEGS];   /* s_i: -1 for odd hinges, +1 for even ones */
    double nominal[N_LEGS];/* theta_Bi at yaw = delta_i = 0: c_i + s_i beta, rad */
} RspsGeometry;

typedef struct {
    double L[3];     /* leg vector P + R A_i - B_i, base frame, m */
    double length;   /* |L_i|, m */
    double Z[3];     /* unit leg axis L_i / |L_i| */
    double RA[3];    /* R A_i, m */
} RspsLeg;

/* Outcome of rsps_forward. */
typedef enum {
    RSPS_CONVERGED,
    RSPS_MAX_ITERATIONS,   /* tolerance not met within max_iter Newton steps */
    RSPS_SINGULAR_JACOBIAN,/* the Newton matrix could not be factored */
    RSPS_DIVERGED,         /* a residual became non-finite */
    RSPS_DEGENERATE_LEG,   /* a leg of zero length on the way */
    RSPS_SINGULAR_POSE,    /* converged where the Jacobian's condition number is too large */
    RSPS_MIRROR_MODE,      /* converged with the platform below the base or upside down */
    RSPS_YAW_MODE,         /* converged a quarter turn or more from the hinges' yaw */
} RspsResult;

typedef struct {
    RspsResult result;
    int iterations;         /* Newton steps (Jacobian solves) taken */
    /* at the solution, for the pose rates (filled when `at_solution`): the legs, the
     * factors of the pose Jacobian (rsps_pose_jacobian, by lu6_div: lu6_solve with them
     * is solve6) and the hinge points B_i (r_B cos, r_B sin, 0) */
    bool at_solution;
    RspsLeg legs[N_LEGS];
    double LU[N_LEGS][6];
    int piv[6];
    double B[N_LEGS][3];
    double residual;        /* max_i | |L_i| - l_i | at the last iterate, m */
    double r[N_LEGS];       /* |L_i| - l_i at the last iterate, m */
    double condition;       /* 1-norm condition number of the Jacobian at the solution */
    double yaw_reference;   /* rsps_hinge_yaw of the hinge angles, rad */
    int degenerate_leg;     /* 1..6 for RSPS_DEGENERATE_LEG */
} RspsSolve;

/* Fill in the derived data (A_i, s_i, nominal theta_Bi) of a geometry. */
void rsps_setup(RspsGeometry *g, double r_B, double r_A, double alpha, double beta,
                double joint_height, double neutral_height);

/* theta_Bi = c_i + yaw + s_i (beta + delta_i) (eq. 2 with the common rotation +yaw). */
void rsps_hinge_angles(const RspsGeometry *g, double yaw, const double delta[N_LEGS],
                       double theta[N_LEGS]);

/* d theta_Bi / dt = d yaw / dt + s_i d delta_i / dt. */
void rsps_hinge_rates(const RspsGeometry *g, double yaw_rate, const double delta_rate[N_LEGS],
                      double theta_rate[N_LEGS]);

/* The common rotation the hinges imply: mean_i(theta_Bi - nominal_i) = yaw + mean(s_i delta_i). */
double rsps_hinge_yaw(const RspsGeometry *g, const double theta[N_LEGS]);

/* Rail order theta_1 < theta_2 < ... < theta_6 < theta_1 + 2 pi (sliders cannot pass each
 * other, angles not wrapped). Returns 0, or 1 + k when the gap from hinge k + 1 to the next
 * is not positive; *gap receives that gap (rad). */
int rsps_rail_order(const double theta[N_LEGS], double *gap);

/* Legs at `pose` (from neutral) with the hinges at `theta`. Returns 0, or 1 + i when leg i
 * has zero length. */
int rsps_legs(const RspsGeometry *g, const double pose[6], const double theta[N_LEGS],
              RspsLeg legs[N_LEGS]);

/* J[i][k] = d l_i / d pose_k with the hinges held:
 * Z_i^T [I, dR/droll A_i, dR/dpitch A_i, dR/dyaw A_i]. */
void rsps_pose_jacobian(const RspsGeometry *g, const double pose[6], const RspsLeg legs[N_LEGS],
                        double J[N_LEGS][6]);

/* d l_i / d theta_Bi = -r_B Z_i . (-sin theta_Bi, cos theta_Bi, 0) (leg i sees hinge i only). */
void rsps_hinge_jacobian(const RspsGeometry *g, const double theta[N_LEGS],
                         const RspsLeg legs[N_LEGS], double dl_dtheta[N_LEGS]);

/* rsps_hinge_jacobian from the hinge points B_i = r_B (cos theta_Bi, sin theta_Bi, 0) (the
 * same bits, no trigonometry). */
void rsps_hinge_jacobian_at(const double B[N_LEGS][3], const RspsLeg legs[N_LEGS],
                            double dl_dtheta[N_LEGS]);

/* A geometry with its neutral leg lengths (rsps_neutral_lengths), from a one-entry cache
 * per thread keyed by the exact bits of the six parameters: rsps_setup's trigonometry
 * runs once, not at every step. The pointer is valid until the thread's next call. */
typedef struct {
    RspsGeometry g;
    bool neutral_ok;                /* false: a leg of zero length at the neutral pose */
    double neutral_length[N_LEGS];  /* m */
} RspsHome;
const RspsHome *rsps_home(double r_B, double r_A, double alpha, double beta, double joint_height,
                          double neutral_height);

/* Leg velocities dl_i/dt = Z_i . (dP/dt + dR/dt A_i - dB_i/dtheta_Bi dtheta_Bi/dt). */
void rsps_leg_rates(const RspsGeometry *g, const double pose[6], const double theta[N_LEGS],
                    const RspsLeg legs[N_LEGS], const double pose_rate[6],
                    const double theta_rate[N_LEGS], double dl[N_LEGS]);

/* rsps_legs then rsps_leg_rates (the same bits) with the hinge points' sin/cos and the
 * rotation's computed once: returns rsps_legs' code, dl set only when it is 0. */
int rsps_legs_and_rates(const RspsGeometry *g, const double pose[6], const double theta[N_LEGS],
                        const double pose_rate[6], const double theta_rate[N_LEGS],
                        RspsLeg legs[N_LEGS], double dl[N_LEGS]);

/* Forward kinematics by Newton's method with the analytic Jacobian and a halving line
 * search on |r|_2, as stewartsim.kinematics.rsps.pose_from_leg_lengths: the pose with
 * |P + R A_i - B_i(theta_Bi)| = l_i. Newton starts from `pose` (warm) or, with `cold`,
 * from the neutral pose turned to the hinges' yaw; `pose` holds the last iterate on
 * return. The yaw is moved by whole turns to the branch nearest rsps_hinge_yaw before
 * and after the solve, never wrapped to (-pi, pi]. The result is RSPS_CONVERGED only
 * when max_i |r_i| <= tol at a regular point (condition number <= max_condition) of the
 * working assembly mode (platform origin above the rail, neutral_height + z > 0, not upside
 * down, yaw within a quarter turn of the hinges). `pose` counts from the neutral position.
 * The caller checks the inputs (finite, lengths positive, rail order). */
RspsResult rsps_forward(const RspsGeometry *g, const double lengths[N_LEGS],
                        const double theta[N_LEGS], bool cold, double tol, int max_iter,
                        double max_condition, double pose[6], RspsSolve *info);

/* One line describing a result (for log messages). */
const char *rsps_result_text(RspsResult result);

/* The condition number ||J||_1 ||J^-1||_1 of a 6 x 6 matrix; INFINITY when singular. */
double rsps_condition(const double J[6][6]);

/* ---- for the models: the geometry parameters of their variables.toml ------------------
 * Compiled only where fmi_common.h (and so the model's ModelData with the fields r_B,
 * r_A, alpha, beta, platform_joint_height, neutral_height, stroke_min, stroke_max) is
 * included first. */
#ifdef FMI_COMMON_H

/* The geometry of parameters that rsps_geometry_from_model has already checked. */
static inline void rsps_geometry(ModelInstance *comp, RspsGeometry *g) {
    rsps_setup(g, M(r_B), M(r_A), M(alpha), M(beta), M(platform_joint_height),
               M(neutral_height));
}

/* The cached geometry and neutral lengths of parameters that rsps_geometry_from_model has
 * already checked. */
static inline const RspsHome *rsps_geometry_home(ModelInstance *comp) {
    return rsps_home(M(r_B), M(r_A), M(alpha), M(beta), M(platform_joint_height),
                     M(neutral_height));
}

/* Check the geometry and stroke parameters (logging every problem) and build the geometry. */
static inline Status rsps_geometry_from_model(ModelInstance *comp, RspsGeometry *g) {
    const double third = 1.047197551196597746;  /* pi / 3 */
    Status status = STATUS_OK;
    check_positive(comp, &status, "geometry.r_B", M(r_B));
    check_positive(comp, &status, "geometry.r_A", M(r_A));
    check_positive(comp, &status, "geometry.neutral_height", M(neutral_height));
    if (!(M(alpha) > 0 && M(alpha) < third))
        status = log_status(comp, STATUS_ERROR, "parameter geometry.alpha = %g rad (%g deg) must "
                            "lie in (0, pi/3) so that the joints of a pair stay apart and the "
                            "pairs do not overlap", M(alpha), M(alpha) * 60 / third);
    if (!(M(beta) > 0 && M(beta) < third))
        status = log_status(comp, STATUS_ERROR, "parameter geometry.beta = %g rad (%g deg) must "
                            "lie in (0, pi/3) so that the hinges of a pair stay apart and the "
                            "pairs do not overlap", M(beta), M(beta) * 60 / third);
    check_finite(comp, &status, "geometry.platform_joint_height", M(platform_joint_height));
    if (!(M(stroke_min) < M(stroke_max)))
        status = log_status(comp, STATUS_ERROR,
                            "parameters leg.stroke_min = %g m and leg.stroke_max = %g m "
                            "contradict each other (min must be below max)",
                            M(stroke_min), M(stroke_max));
    if (status > STATUS_WARNING) return status;
    rsps_geometry(comp, g);
    return STATUS_OK;
}

/* Leg lengths at the neutral pose (all zero) with delta = 0, from which the actuator
 * positions count; false when a leg has zero length there. */
static inline bool rsps_neutral_lengths(const RspsGeometry *g, double length[N_LEGS]) {
    const double zero[N_LEGS] = {0};
    const double neutral[6] = {0};
    double theta[N_LEGS];
    RspsLeg legs[N_LEGS];
    rsps_hinge_angles(g, 0.0, zero, theta);
    if (rsps_legs(g, neutral, theta, legs)) return false;
    for (int i = 0; i < N_LEGS; i++) length[i] = legs[i].length;
    return true;
}

#endif /* FMI_COMMON_H */

#endif /* RSPS_H */
