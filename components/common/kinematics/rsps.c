/* Kinematics of the 6-RSPS platform of paper 001 (see rsps.h). */
#include "rsps.h"

#include <math.h>
#include <string.h>

#define PI 3.14159265358979323846
#define TWO_PI (2.0 * PI)

#include "vec3.h"

/* angle + 2 pi k for the integer k that brings it nearest to reference */
static double wrap_to(double angle, double reference) {
    return angle + TWO_PI * round((reference - angle) / TWO_PI);
}

void rsps_setup(RspsGeometry *g, double r_B, double r_A, double alpha, double beta,
                double joint_height, double neutral_height) {
    g->r_B = r_B;
    g->r_A = r_A;
    g->alpha = alpha;
    g->beta = beta;
    g->joint_height = joint_height;
    g->neutral_height = neutral_height;
    for (int i = 0; i < N_LEGS; i++) {
        int n = i + 1;                       /* the paper's hinge number */
        bool odd = n % 2 == 1;
        g->side[i] = odd ? -1.0 : 1.0;
        double base_centre = (odd ? n : n - 1) * (PI / 3.0);
        double platform_centre = (odd ? n - 1 : n) * (PI / 3.0);
        double theta_a = platform_centre - g->side[i] * alpha;
        g->A[i][0] = r_A * cos(theta_a);
        g->A[i][1] = r_A * sin(theta_a);
        g->A[i][2] = joint_height;
        g->nominal[i] = base_centre + g->side[i] * beta;
    }
}

void rsps_hinge_angles(const RspsGeometry *g, double yaw, const double delta[N_LEGS],
                       double theta[N_LEGS]) {
    for (int i = 0; i < N_LEGS; i++) {
        int n = i + 1;
        double base_centre = (n % 2 == 1 ? n : n - 1) * (PI / 3.0);
        theta[i] = base_centre + yaw + g->side[i] * (g->beta + delta[i]);
    }
}

void rsps_hinge_rates(const RspsGeometry *g, double yaw_rate, const double delta_rate[N_LEGS],
                      double theta_rate[N_LEGS]) {
    for (int i = 0; i < N_LEGS; i++) theta_rate[i] = yaw_rate + g->side[i] * delta_rate[i];
}

double rsps_hinge_yaw(const RspsGeometry *g, const double theta[N_LEGS]) {
    double sum = 0;
    for (int i = 0; i < N_LEGS; i++) sum += theta[i] - g->nominal[i];
    return sum / N_LEGS;
}

int rsps_rail_order(const double theta[N_LEGS], double *gap) {
    for (int k = 0; k < N_LEGS; k++) {
        double next = k + 1 < N_LEGS ? theta[k + 1] : theta[0] + TWO_PI;
        double d = next - theta[k];
        if (!(d > 0)) {
            if (gap) *gap = d;
            return 1 + k;
        }
    }
    return 0;
}

/* The hinge points B_i(theta_i) on the rail: their sin/cos once per solve, not per
 * evaluation. */
static void hinge_points(const RspsGeometry *g, const double theta[N_LEGS], double B[N_LEGS][3]) {
    for (int i = 0; i < N_LEGS; i++) {
        const double t = theta[i];  /* one load: gcc makes sin and cos of it one sincos */
        B[i][0] = g->r_B * cos(t);
        B[i][1] = g->r_B * sin(t);
        B[i][2] = 0.0;
    }
}

/* The legs at `pose`; `rot` receives the rotation of the pose (rotation_frame: the same
 * bits as rotation_matrix) for the Jacobian at the same point. */
static int legs_at(const RspsGeometry *g, const double pose[6], const double B[N_LEGS][3],
                   RspsLeg legs[N_LEGS], Rotation *rot) {
    rotation_frame(&pose[3], rot);
    const double (*R)[3] = rot->R;
    /* the platform origin in the base frame: the pose counts from the neutral position */
    const double P[3] = {pose[0], pose[1], g->neutral_height + pose[2]};
    int bad = 0;
    for (int i = 0; i < N_LEGS; i++) {
        RspsLeg *leg = &legs[i];
        mat_vec(R, g->A[i], leg->RA);
#pragma GCC unroll 3
        for (int k = 0; k < 3; k++) leg->L[k] = P[k] + leg->RA[k] - B[i][k];
        leg->length = sqrt(dot(leg->L, leg->L));
        if (!(leg->length > 0)) {
            if (!bad) bad = 1 + i;
#pragma GCC unroll 3
            for (int k = 0; k < 3; k++) leg->Z[k] = 0;
            continue;
        }
#pragma GCC unroll 3
        for (int k = 0; k < 3; k++) leg->Z[k] = leg->L[k] / leg->length;
    }
    return bad;
}

int rsps_legs(const RspsGeometry *g, const double pose[6], const double theta[N_LEGS],
              RspsLeg legs[N_LEGS]) {
    double B[N_LEGS][3];
    Rotation rot;
    hinge_points(g, theta, B);
    return legs_at(g, pose, B, legs, &rot);
}

/* dR/d angle_k = [axis_k]x R: Z . (axis_k x RA) = axis_k . (RA x Z), one pass per leg */
static void pose_jacobian_at(const Rotation *rot, const RspsLeg legs[N_LEGS], double J[N_LEGS][6]) {
    for (int i = 0; i < N_LEGS; i++) {
        const double *Z = legs[i].Z, *RA = legs[i].RA;
        const double m[3] = {RA[1] * Z[2] - RA[2] * Z[1], RA[2] * Z[0] - RA[0] * Z[2],
                             RA[0] * Z[1] - RA[1] * Z[0]};
#pragma GCC unroll 3
        for (int k = 0; k < 3; k++) J[i][k] = Z[k];
#pragma GCC unroll 3
        for (int k = 0; k < 3; k++) J[i][3 + k] = dot(rot->axis[k], m);
    }
}

void rsps_pose_jacobian(const RspsGeometry *g, const double pose[6], const RspsLeg legs[N_LEGS],
                        double J[N_LEGS][6]) {
    (void)g;
    Rotation rot;
    rotation_frame(&pose[3], &rot);
    pose_jacobian_at(&rot, legs, J);
}

void rsps_hinge_jacobian(const RspsGeometry *g, const double theta[N_LEGS],
                         const RspsLeg legs[N_LEGS], double dl_dtheta[N_LEGS]) {
    for (int i = 0; i < N_LEGS; i++) {
        const double dB[3] = {-g->r_B * sin(theta[i]), g->r_B * cos(theta[i]), 0.0};
        dl_dtheta[i] = -dot(legs[i].Z, dB);
    }
}

void rsps_hinge_jacobian_at(const double B[N_LEGS][3], const RspsLeg legs[N_LEGS],
                            double dl_dtheta[N_LEGS]) {
    for (int i = 0; i < N_LEGS; i++) {
        /* (-r_B sin, r_B cos, 0): -(r_B sin) is (-r_B) sin exactly */
        const double dB[3] = {-B[i][1], B[i][0], 0.0};
        dl_dtheta[i] = -dot(legs[i].Z, dB);
    }
}

const RspsHome *rsps_home(double r_B, double r_A, double alpha, double beta, double joint_height,
                          double neutral_height) {
    /* one entry per thread: instances on other threads never see a half-written entry */
    static __thread bool valid;
    static __thread double key[6];
    static __thread RspsHome home;
    const double q[6] = {r_B, r_A, alpha, beta, joint_height, neutral_height};
    if (valid && memcmp(key, q, sizeof(key)) == 0) return &home;
    rsps_setup(&home.g, r_B, r_A, alpha, beta, joint_height, neutral_height);
    /* rsps_neutral_lengths: pose 0, delta = 0 */
    const double zero[N_LEGS] = {0};
    const double neutral[6] = {0};
    double theta[N_LEGS];
    RspsLeg legs[N_LEGS];
    rsps_hinge_angles(&home.g, 0.0, zero, theta);
    home.neutral_ok = rsps_legs(&home.g, neutral, theta, legs) == 0;
    for (int i = 0; i < N_LEGS; i++) home.neutral_length[i] = legs[i].length;
    memcpy(key, q, sizeof(key));
    valid = true;
    return &home;
}

/* dl_i/dt = J_i . pose_rate + h_i theta_rate_i */
static void leg_rates_from(const double J[N_LEGS][6], const double h[N_LEGS],
                           const double pose_rate[6], const double theta_rate[N_LEGS],
                           double dl[N_LEGS]) {
    for (int i = 0; i < N_LEGS; i++) {
        double s = 0;
        for (int k = 0; k < 6; k++) s += J[i][k] * pose_rate[k];
        dl[i] = s + h[i] * theta_rate[i];
    }
}

void rsps_leg_rates(const RspsGeometry *g, const double pose[6], const double theta[N_LEGS],
                    const RspsLeg legs[N_LEGS], const double pose_rate[6],
                    const double theta_rate[N_LEGS], double dl[N_LEGS]) {
    double J[N_LEGS][6], h[N_LEGS];
    rsps_pose_jacobian(g, pose, legs, J);
    rsps_hinge_jacobian(g, theta, legs, h);
    leg_rates_from(J, h, pose_rate, theta_rate, dl);
}

int rsps_legs_and_rates(const RspsGeometry *g, const double pose[6], const double theta[N_LEGS],
                        const double pose_rate[6], const double theta_rate[N_LEGS],
                        RspsLeg legs[N_LEGS], double dl[N_LEGS]) {
    double B[N_LEGS][3], J[N_LEGS][6], h[N_LEGS];
    Rotation rot;
    hinge_points(g, theta, B);
    int bad = legs_at(g, pose, B, legs, &rot);
    if (bad) return bad;
    pose_jacobian_at(&rot, legs, J);
    rsps_hinge_jacobian_at(B, legs, h);
    leg_rates_from(J, h, pose_rate, theta_rate, dl);
    return 0;
}

/* ||J||_1 ||J^-1||_1 from the factors of J (lu6 or lu6_div) */
static double condition_of(const double J[6][6], const double LU[6][6], const int piv[6]) {
    double norm = 0, inverse_norm = 0;
    for (int c = 0; c < 6; c++) {
        double col = 0;
        for (int r = 0; r < 6; r++) col += fabs(J[r][c]);
        if (col > norm) norm = col;  /* fmax(norm, col) */
    }
    for (int c = 0; c < 6; c++) {
        double e[6] = {0}, x[6];
        e[c] = 1;
        lu6_solve(LU, piv, e, x);
        double col = 0;
        for (int r = 0; r < 6; r++) col += fabs(x[r]);
        if (col > inverse_norm) inverse_norm = col;
    }
    return isfinite(norm * inverse_norm) ? norm * inverse_norm : INFINITY;
}

double rsps_condition(const double J[6][6]) {
    double LU[6][6];
    int piv[6];
    memcpy(LU, J, sizeof(LU));
    if (!lu6(LU, piv)) return INFINITY;  /* one factorisation for the six columns */
    return condition_of(J, LU, piv);
}

/* Legs and residuals r_i = |L_i| - l_i at x; false when a leg has zero length. */
static bool evaluate(const RspsGeometry *g, const double x[6], const double B[N_LEGS][3],
                     const double lengths[N_LEGS], RspsLeg legs[N_LEGS], Rotation *rot,
                     double r[N_LEGS], int *bad) {
    *bad = legs_at(g, x, B, legs, rot);
    for (int i = 0; i < N_LEGS; i++) r[i] = legs[i].length - lengths[i];
    return *bad == 0;
}

static double max_abs(const double r[N_LEGS]) {
    double m = 0;
    for (int i = 0; i < N_LEGS; i++) {
        if (!isfinite(r[i])) return INFINITY;
        double e = fabs(r[i]);
        if (e > m) m = e;  /* fmax without the libm call */
    }
    return m;
}

static double norm2(const double r[N_LEGS]) {
    double s = 0;
    for (int i = 0; i < N_LEGS; i++) s += r[i] * r[i];
    return sqrt(s);
}

RspsResult rsps_forward(const RspsGeometry *g, const double lengths[N_LEGS],
                        const double theta[N_LEGS], bool cold, double tol, int max_iter,
                        double max_condition, double pose[6], RspsSolve *info) {
    RspsLeg legs_a[N_LEGS], legs_b[N_LEGS];
    RspsLeg *legs = legs_a, *legs_new = legs_b;  /* swapped, not copied, on a step */
    Rotation rot, rot_new;  /* of x and x_new: the Jacobian reuses the legs' rotation */
    double r[N_LEGS], r_new[N_LEGS], x[6], x_new[6], J[N_LEGS][6], b[N_LEGS], step[6];
    int bad = 0;
    const double yaw_ref = rsps_hinge_yaw(g, theta);
    /* every field is set below (at_solution, legs, LU, piv only at a solution) */
    info->at_solution = false;
    double (*B)[3] = info->B;  /* the hinge points, sin/cos once per solve */
    hinge_points(g, theta, B);
    info->yaw_reference = yaw_ref;
    info->condition = NAN;
    if (cold) {
        x[0] = 0; x[1] = 0; x[2] = 0;
        x[3] = 0; x[4] = 0; x[5] = yaw_ref;
    } else {
        memcpy(x, pose, sizeof(x));
        x[5] = wrap_to(x[5], yaw_ref);
    }

    RspsResult result = RSPS_MAX_ITERATIONS;
    bool ok = evaluate(g, x, B, lengths, legs, &rot, r, &bad);
    double residual = ok ? max_abs(r) : INFINITY;
    int it = 0;
    if (!ok) result = RSPS_DEGENERATE_LEG;
    while (ok) {
        if (residual <= tol) {
            result = RSPS_CONVERGED;
            break;
        }
        if (it >= max_iter) {
            result = RSPS_MAX_ITERATIONS;
            break;
        }
        it++;
        pose_jacobian_at(&rot, legs, J);
        for (int i = 0; i < N_LEGS; i++) b[i] = -r[i];
        if (!solve6(J, b, step)) {
            result = RSPS_SINGULAR_JACOBIAN;
            break;
        }
        bool finite = true;
        for (int k = 0; k < 6; k++) finite = finite && isfinite(step[k]);
        if (!finite) {
            result = RSPS_SINGULAR_JACOBIAN;
            break;
        }
        /* halve the step until the residual norm decreases (or the step is 2^-21) */
        const double norm_r = norm2(r);
        double t = 1;
        bool ok_new;
        for (;;) {
            for (int k = 0; k < 6; k++) x_new[k] = x[k] + t * step[k];
            ok_new = evaluate(g, x_new, B, lengths, legs_new, &rot_new, r_new, &bad);
            if ((ok_new && norm2(r_new) < norm_r) || t < 0x1p-20) break;
            t *= 0.5;
        }
        if (!ok_new) {
            result = RSPS_DEGENERATE_LEG;
            break;
        }
        memcpy(x, x_new, sizeof(x));
        RspsLeg *was = legs;
        legs = legs_new;
        legs_new = was;
        memcpy(r, r_new, sizeof(r));
        rot = rot_new;
        residual = max_abs(r);
        if (!isfinite(residual)) {
            result = RSPS_DIVERGED;
            break;
        }
    }
    info->iterations = it;
    info->residual = residual;
    memcpy(info->r, r, sizeof(r));
    info->degenerate_leg = result == RSPS_DEGENERATE_LEG ? bad : 0;

    if (result == RSPS_CONVERGED) {
        const double yaw = wrap_to(x[5], yaw_ref);
        /* the legs at the wrapped solution: those of the last iterate unless the wrap moved
         * the yaw (the same bits either way) */
        bool at_solution = true;
        if (memcmp(&yaw, &x[5], sizeof(yaw)) != 0) {
            x[5] = yaw;
            at_solution = evaluate(g, x, B, lengths, legs, &rot, r, &bad);
        }
        if (at_solution) {
            /* one factorisation for the condition number and the caller's pose rates:
             * lu6_div, whose lu6_solve is solve6 to the bit */
            pose_jacobian_at(&rot, legs, J);
            memcpy(info->legs, legs, sizeof(info->legs));
            memcpy(info->LU, J, sizeof(J));
            info->at_solution = lu6_div(info->LU, info->piv);
            info->condition = info->at_solution ? condition_of(J, info->LU, info->piv) : INFINITY;
        } else {
            info->condition = INFINITY;
        }
        if (!(info->condition <= max_condition))
            result = RSPS_SINGULAR_POSE;
        else if (!(g->neutral_height + x[2] > 0 && rot.R[2][2] > 0))
            result = RSPS_MIRROR_MODE;
        else if (!(fabs(x[5] - yaw_ref) < PI / 2))
            result = RSPS_YAW_MODE;
    }
    memcpy(pose, x, sizeof(x));
    info->result = result;
    return result;
}

const char *rsps_result_text(RspsResult result) {
    switch (result) {
    case RSPS_CONVERGED: return "converged";
    case RSPS_MAX_ITERATIONS: return "maximum number of iterations reached";
    case RSPS_SINGULAR_JACOBIAN: return "singular Jacobian";
    case RSPS_DIVERGED: return "diverged";
    case RSPS_DEGENERATE_LEG: return "a leg of zero length";
    case RSPS_SINGULAR_POSE: return "singular configuration";
    case RSPS_MIRROR_MODE:
        return "converged to another assembly mode (platform below the base or flipped)";
    case RSPS_YAW_MODE:
        return "converged to another assembly mode (yaw a quarter turn or more from the hinges)";
    }
    return "?";
}
