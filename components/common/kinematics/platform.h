/* Geometry and kinematics of a 6-DOF Stewart/Gough platform with gimballed legs, shared
 * by the InverseKinematics, ForwardKinematics and CouplingCompensator models.
 *
 * Frames: the base frame has its origin at the centre of the base joint circle, z up.
 * The platform frame has its origin at the centre of the platform joint circle; at the
 * neutral pose it sits `height` above the base frame. A pose is
 * (x, y, z, roll, pitch, yaw) of the platform frame relative to its neutral position,
 * in m and rad, with R = Rz(yaw) Ry(pitch) Rx(roll) (rotation about the fixed X, then
 * fixed Y, then fixed Z axes). Leg i joins base joint A_i to platform joint B_i.
 *
 * Twist (paper 000, eq. 14-18): the leg axis is Z_i = L_i / |L_i|. The cross axis of
 * the upper gimbal is X_mi = Z_i x G_mi / |Z_i x G_mi| with G_mi = R G_mi^B, that of
 * the lower gimbal X_ni = Z_i x G_ni / |Z_i x G_ni|. The twist psi_i is the signed
 * angle between them, positive when X_mi x X_ni points along L_i:
 * psi_i = atan2((X_mi x X_ni) . Z_i, X_mi . X_ni).
 */
#ifndef PLATFORM_H
#define PLATFORM_H

#include <stdbool.h>

/* The [sizes] N_LEGS of geometry.toml is this one: the model_variables.h of a model that
 * includes geometry.toml defines it too, and the build (-Werror) fails when the two differ. */
#define N_LEGS 6

typedef struct {
    double base[N_LEGS][3];        /* A_i in the base frame, m */
    double platform[N_LEGS][3];    /* B_i in the platform frame, m */
    double gimbal_base[N_LEGS][3]; /* G_ni: fixed axis of the lower gimbal, base frame */
    double gimbal_platform[N_LEGS][3]; /* G_mi^B: fixed axis of the upper gimbal, platform frame */
    double height;                 /* neutral height of the platform frame, m */
} Platform;

typedef struct {
    double L[3];     /* leg vector B_i - A_i, base frame, m */
    double length;   /* |L_i|, m */
    double Z[3];     /* unit leg axis */
    double Xm[3];    /* cross axis of the upper gimbal */
    double Xn[3];    /* cross axis of the lower gimbal */
    double am;       /* |Z x G_mi| */
    double an;       /* |Z x G_ni| */
    double Gm[3];    /* G_mi in the base frame */
    double psi;      /* twist, rad */
} Leg;

/* Joints on circles of the given radii at the given angles (rad). A gimbal axis given
 * as (0, 0, 0) means "horizontal and tangent to its circle at the joint". */
void platform_setup(Platform *p, double base_radius, double platform_radius,
                    const double base_angle[N_LEGS], const double platform_angle[N_LEGS],
                    double height, const double gimbal_base[N_LEGS][3],
                    const double gimbal_platform[N_LEGS][3]);

/* Move the joints of a set-up Platform off their nominal places: base joint i by
 * base_radial[i] outward along its radius (angle base_angle[i]) and base_height[i] up
 * (base z), platform joint i the same in the platform frame (m). A zero error leaves the
 * joint's bits as platform_setup made them; the gimbal axes are not changed. */
void platform_move_joints(Platform *p, const double base_angle[N_LEGS],
                          const double platform_angle[N_LEGS], const double base_radial[N_LEGS],
                          const double base_height[N_LEGS], const double platform_radial[N_LEGS],
                          const double platform_height[N_LEGS]);

/* R = Rz(yaw) Ry(pitch) Rx(roll) and its partial derivative with respect to angle k
 * (0 roll, 1 pitch, 2 yaw). */
void rotation_matrix(const double angles[3], double R[3][3]);
void rotation_derivative(const double angles[3], int k, double dR[3][3]);

/* Legs at `pose`. Returns 0, or 1 + i when leg i is degenerate (zero length, or a
 * gimbal axis parallel to the leg). */
int platform_legs(const Platform *p, const double pose[6], Leg legs[N_LEGS]);

/* Directional derivatives of every leg length and twist along the pose change `dpose`
 * (per unit of it): with dpose = pose rates these are the leg velocities and the
 * coupling angular velocities omega_si. */
void platform_leg_rates(const Platform *p, const double pose[6], const Leg legs[N_LEGS],
                        const double dpose[6], double dlength[N_LEGS], double dpsi[N_LEGS]);

/* Jacobians: dlength[i][k] = d length_i / d pose_k and dpsi[i][k] = d psi_i / d pose_k. */
void platform_jacobian(const Platform *p, const double pose[6], const Leg legs[N_LEGS],
                       double dlength[N_LEGS][6], double dpsi[N_LEGS][6]);

/* Solve A x = b (6 x 6) by LU with partial pivoting; false when A is singular (a pivot
 * below 1e-12 of the largest entry). A and b are overwritten. */
bool solve6(double A[6][6], double b[6], double x[6]);

/* ---- the per-step fast path (no allocation, one sin/cos per angle per pose) ---------- */

/* The platform's parameters as the models hold them, in the order of geometry.toml's
 * variables (one array per gimbal component): the key of platform_home's cache, compared
 * and copied as raw bytes, so a model passes the address of its first geometry field
 * (geometry.h checks the layout at compile time). */
typedef struct {
    double base_radius, platform_radius, height;            /* m */
    double base_angle[N_LEGS], platform_angle[N_LEGS];      /* rad */
    double gimbal_base_x[N_LEGS], gimbal_base_y[N_LEGS], gimbal_base_z[N_LEGS];
    double gimbal_platform_x[N_LEGS], gimbal_platform_y[N_LEGS], gimbal_platform_z[N_LEGS];
    double base_radial[N_LEGS], base_height[N_LEGS];          /* joint errors, m */
    double platform_radial[N_LEGS], platform_height[N_LEGS];  /* (platform_move_joints) */
} PlatformParameters;

/* A Platform's joints and gimbal axes as lanes: one array per component, the leg index
 * last (a[k][i] = base[i][k]), the layout of the lanes_* functions, whose loops over the
 * legs the compiler vectorises. */
typedef struct {
    double a[3][N_LEGS];   /* A_i, base frame, m */
    double b[3][N_LEGS];   /* B_i, platform frame, m */
    double gn[3][N_LEGS];  /* G_ni, base frame */
    double gm[3][N_LEGS];  /* G_mi^B, platform frame */
    double height;         /* m */
} PlatformLanes;
void platform_lanes(const Platform *p, PlatformLanes *pl);

/* A Platform with its legs at the neutral pose. */
typedef struct {
    Platform p;
    PlatformLanes lanes;         /* p as lanes */
    double home_length[N_LEGS];  /* |L_i| at the neutral pose, m, of the nominal joints */
    double home_psi[N_LEGS];     /* psi_i at the neutral pose, rad, of the nominal joints */
    int home_bad;                /* platform_legs' code at the neutral pose (0: regular) */
} PlatformHome;

/* The PlatformHome of the parameters at `raw` (the bytes of a PlatformParameters;
 * platform_setup, platform_legs at the neutral pose for the home lengths and twists, then
 * platform_move_joints: p holds the joints with their errors, the home values are those
 * of the nominal joints, to which the legs are homed), from a one-entry cache per thread
 * keyed by their exact bits: the trigonometry of the geometry runs once, not at every
 * step. The pointer is valid until the thread's next call. */
const PlatformHome *platform_home(const void *raw);

/* R = Rz(yaw) Ry(pitch) Rx(roll) (the same bits as rotation_matrix) and the world-frame
 * axes of the three angle rates: omega = sum_k rate_k axis[k] (roll: R e_x before Rx,
 * i.e. Rz Ry e_x; pitch: Rz e_y; yaw: e_z), so dR/d angle_k = [axis_k]x R. */
typedef struct {
    double R[3][3];
    double axis[3][3];
} Rotation;
void rotation_frame(const double angles[3], Rotation *rot);

/* A leg at a pose for the fast path: what platform_legs_at computes once and the
 * gradients reuse (no Xm, Xn: the twist comes from unnormalised terms). */
typedef struct {
    double L[3];      /* leg vector, base frame, m */
    double length;    /* |L_i|, m */
    double Z[3];      /* unit leg axis */
    double Rb[3];     /* R b_i, m */
    double Gm[3];     /* G_mi in the base frame */
    double psi;       /* twist, rad (0 without `twist`) */
    /* twist terms: psi = atan2(s, c), s = Z . (Gm x Gn), c = Gm . Gn - zm zn */
    double GmGn[3], zm, zn, s, c;
} LegState;

/* Legs at `pose` with R given (platform_legs' degeneracy checks, without the roots):
 * fills L, length, Z, Rb, Gm; with `twist` also the twist terms and psi (libm's atan2).
 * Returns 0, or 1 + i when leg i is degenerate. */
int platform_legs_state(const Platform *p, const double pose[6], const Rotation *rot,
                        LegState legs[N_LEGS], bool twist);

/* Per leg the gradients of length and twist: d length_i = Z_i . dp + omega . mz_i and
 * d psi_i = a_i . dp + omega . ma_i for a pose change (dp, omega) (translation, m, and a
 * world-frame rotation, rad), in one pass per leg from the terms of platform_legs_state
 * (`twist`: the legs hold the twist terms). */
typedef struct {
    double Z[3], mz[3];  /* length: translation and rotation rows */
    double a[3], ma[3];  /* twist */
} LegGradient;
void platform_state_gradients(const Platform *p, const LegState legs[N_LEGS], bool twist,
                              LegGradient grad[N_LEGS]);

/* The same two on Leg (platform_legs' layout; for callers that hold Legs): platform_legs_at
 * fills L, length, Z, Gm and psi (0 unless `twist`), not Xm, Xn, am, an;
 * platform_gradients takes such legs and R. The same bits as the LegState functions. */
int platform_legs_at(const Platform *p, const double pose[6], const Rotation *rot, Leg legs[N_LEGS],
                     bool twist);
void platform_gradients(const Platform *p, const Rotation *rot, const Leg legs[N_LEGS],
                        bool twist, LegGradient grad[N_LEGS]);

/* Rows of d length/d pose - c d psi/d pose (pose = x y z roll pitch yaw) from gradients. */
void platform_jacobian_rows(const Rotation *rot, const LegGradient grad[N_LEGS], double c,
                            double J[N_LEGS][6]);

/* The world angular velocity of the Euler-angle rates `rate` (rad/s). */
void rotation_omega(const Rotation *rot, const double rate[3], double omega[3]);

/* ---- the legs as lanes (lanes.c): the LegState values, vectorised over the legs ------ */

/* The legs at a pose, one array per quantity (the fields of LegState but L, and 1 / |L_i|). */
typedef struct {
    double length[N_LEGS], inv_length[N_LEGS];
    double Z[3][N_LEGS], Rb[3][N_LEGS], Gm[3][N_LEGS];
    double psi[N_LEGS];  /* 0 until the twist terms are computed */
    double GmGn[3][N_LEGS], zm[N_LEGS], zn[N_LEGS], s[N_LEGS], c[N_LEGS];
} LegLanes;

/* platform_legs_state on lanes: the same values and the same return code, but psi (with
 * `twist`) from lanes_twists. */
int lanes_legs(const PlatformLanes *pl, const double pose[6], const Rotation *rot,
               LegLanes *legs, bool twist);

/* The twist terms and psi of legs that lanes_legs filled without `twist`: the terms with
 * the bits of platform_legs_state's, psi = atan2(s, c) by a branch-free atan2 within about
 * 2 ulp (libm's is within 1; both round the exact angle, to different last bits in about a
 * quarter of the cases). */
void lanes_twists(const PlatformLanes *pl, LegLanes *legs);

/* Rows of d length/d pose - c_i d psi/d pose, leg i with its own c_i, transposed: JT[k][i]
 * = J[i][k], the bits of platform_gradients then platform_jacobian_rows with c = c_i (a leg
 * with c_i == 0: d length/d pose, which differs from the general form at most in the sign
 * of exact zeros); without `twist` every c_i must be 0 and the twist terms need not be
 * filled. */
void lanes_jacobian(const PlatformLanes *pl, const Rotation *rot, const LegLanes *legs,
                    const double c[N_LEGS], bool twist, double JT[6][N_LEGS]);

/* d length_i / dt = Z_i . v + omega . (R b_i x Z_i) for the pose rates `rate` (v and the
 * Euler-angle rates): the bits of platform_state_gradients, rotation_omega and that sum. */
void lanes_length_rates(const Rotation *rot, const LegLanes *legs, const double rate[6],
                        double dlength[N_LEGS]);

/* In-place LU with partial pivoting of A (6 x 6), solve6's pivoting and singularity test
 * (multipliers by the reciprocal pivot: equal to solve6 to rounding); then any number of
 * lu6_solve with the factors. */
bool lu6(double A[6][6], int piv[6]);
/* lu6 with the multipliers by division: lu6_solve with these factors is solve6 to the bit
 * (the same operations on b, in the same order). */
bool lu6_div(double A[6][6], int piv[6]);
void lu6_solve(const double LU[6][6], const int piv[6], const double b[6], double x[6]);
/* lu6 of A given as its transpose T (T[c][r] = A[r][c]), e.g. lanes_jacobian's: T becomes
 * the transpose of lu6's factors, bit for bit (the same pivots and singularity test). */
bool lu6t(double T[6][6], int piv[6]);
/* Two lu6_solve at once with lu6t's factors, b to x and b2 to x2: the bits of lu6_solve
 * with lu6's factors. */
void lu6t_solve2(const double T[6][6], const int piv[6], const double b[6], const double b2[6],
                 double x[6], double x2[6]);

#endif /* PLATFORM_H */
