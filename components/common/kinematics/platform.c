/* Geometry and kinematics of the gimballed Stewart platform (see platform.h). */
#include "platform.h"

#include <math.h>
#include <string.h>

#include "vec3.h"

void platform_setup(Platform *p, double base_radius, double platform_radius,
                    const double base_angle[N_LEGS], const double platform_angle[N_LEGS],
                    double height, const double gimbal_base[N_LEGS][3],
                    const double gimbal_platform[N_LEGS][3]) {
    p->height = height;
    for (int i = 0; i < N_LEGS; i++) {
        double a = base_angle[i], b = platform_angle[i];
        p->base[i][0] = base_radius * cos(a);
        p->base[i][1] = base_radius * sin(a);
        p->base[i][2] = 0;
        p->platform[i][0] = platform_radius * cos(b);
        p->platform[i][1] = platform_radius * sin(b);
        p->platform[i][2] = 0;
        const double tangent_base[3] = {-sin(a), cos(a), 0};
        const double tangent_platform[3] = {-sin(b), cos(b), 0};
        const double *gb = norm(gimbal_base[i]) > 0 ? gimbal_base[i] : tangent_base;
        const double *gp = norm(gimbal_platform[i]) > 0 ? gimbal_platform[i] : tangent_platform;
        double nb = norm(gb), np = norm(gp);
        for (int k = 0; k < 3; k++) {
            p->gimbal_base[i][k] = gb[k] / nb;
            p->gimbal_platform[i][k] = gp[k] / np;
        }
    }
}

void platform_move_joints(Platform *p, const double base_angle[N_LEGS],
                          const double platform_angle[N_LEGS], const double base_radial[N_LEGS],
                          const double base_height[N_LEGS], const double platform_radial[N_LEGS],
                          const double platform_height[N_LEGS]) {
    for (int i = 0; i < N_LEGS; i++) {
        if (base_radial[i] != 0) {
            p->base[i][0] += base_radial[i] * cos(base_angle[i]);
            p->base[i][1] += base_radial[i] * sin(base_angle[i]);
        }
        if (base_height[i] != 0) p->base[i][2] = base_height[i];
        if (platform_radial[i] != 0) {
            p->platform[i][0] += platform_radial[i] * cos(platform_angle[i]);
            p->platform[i][1] += platform_radial[i] * sin(platform_angle[i]);
        }
        if (platform_height[i] != 0) p->platform[i][2] = platform_height[i];
    }
}

void rotation_matrix(const double angles[3], double R[3][3]) {
    double cr = cos(angles[0]), sr = sin(angles[0]);
    double cp = cos(angles[1]), sp = sin(angles[1]);
    double cy = cos(angles[2]), sy = sin(angles[2]);
    R[0][0] = cy * cp; R[0][1] = cy * sp * sr - sy * cr; R[0][2] = cy * sp * cr + sy * sr;
    R[1][0] = sy * cp; R[1][1] = sy * sp * sr + cy * cr; R[1][2] = sy * sp * cr - cy * sr;
    R[2][0] = -sp;     R[2][1] = cp * sr;                R[2][2] = cp * cr;
}

void rotation_derivative(const double angles[3], int k, double dR[3][3]) {
    double cr = cos(angles[0]), sr = sin(angles[0]);
    double cp = cos(angles[1]), sp = sin(angles[1]);
    double cy = cos(angles[2]), sy = sin(angles[2]);
    if (k == 0) {  /* d/d roll */
        dR[0][0] = 0; dR[0][1] = cy * sp * cr + sy * sr;  dR[0][2] = -cy * sp * sr + sy * cr;
        dR[1][0] = 0; dR[1][1] = sy * sp * cr - cy * sr;  dR[1][2] = -sy * sp * sr - cy * cr;
        dR[2][0] = 0; dR[2][1] = cp * cr;                 dR[2][2] = -cp * sr;
    } else if (k == 1) {  /* d/d pitch */
        dR[0][0] = -cy * sp; dR[0][1] = cy * cp * sr; dR[0][2] = cy * cp * cr;
        dR[1][0] = -sy * sp; dR[1][1] = sy * cp * sr; dR[1][2] = sy * cp * cr;
        dR[2][0] = -cp;      dR[2][1] = -sp * sr;     dR[2][2] = -sp * cr;
    } else {  /* d/d yaw */
        dR[0][0] = -sy * cp; dR[0][1] = -sy * sp * sr - cy * cr; dR[0][2] = -sy * sp * cr + cy * sr;
        dR[1][0] = cy * cp;  dR[1][1] = cy * sp * sr - sy * cr;  dR[1][2] = cy * sp * cr + sy * sr;
        dR[2][0] = 0;        dR[2][1] = 0;                       dR[2][2] = 0;
    }
}

int platform_legs(const Platform *p, const double pose[6], Leg legs[N_LEGS]) {
    double R[3][3];
    rotation_matrix(&pose[3], R);
    const double origin[3] = {pose[0], pose[1], p->height + pose[2]};
    for (int i = 0; i < N_LEGS; i++) {
        Leg *g = &legs[i];
        double Rb[3], am[3], an[3], c[3];
        mat_vec(R, p->platform[i], Rb);
        for (int k = 0; k < 3; k++) g->L[k] = origin[k] + Rb[k] - p->base[i][k];
        g->length = norm(g->L);
        if (!(g->length > 1e-12)) return 1 + i;
        for (int k = 0; k < 3; k++) g->Z[k] = g->L[k] / g->length;
        mat_vec(R, p->gimbal_platform[i], g->Gm);
        cross(g->Z, g->Gm, am);
        cross(g->Z, p->gimbal_base[i], an);
        g->am = norm(am);
        g->an = norm(an);
        if (!(g->am > 1e-9) || !(g->an > 1e-9)) return 1 + i;
        for (int k = 0; k < 3; k++) {
            g->Xm[k] = am[k] / g->am;
            g->Xn[k] = an[k] / g->an;
        }
        cross(g->Xm, g->Xn, c);
        g->psi = atan2(dot(c, g->Z), dot(g->Xm, g->Xn));
    }
    return 0;
}

/* d(unit(a)) for a = |a| u: (da - u (u . da)) / |a| */
static void unit_derivative(const double u[3], double a_norm, const double da[3], double du[3]) {
    double ud = dot(u, da);
    for (int k = 0; k < 3; k++) du[k] = (da[k] - u[k] * ud) / a_norm;
}

void platform_leg_rates(const Platform *p, const double pose[6], const Leg legs[N_LEGS],
                        const double dpose[6], double dlength[N_LEGS], double dpsi[N_LEGS]) {
    double dR[3][3] = {{0}};
    for (int k = 0; k < 3; k++) {
        if (dpose[3 + k] == 0) continue;
        double Dk[3][3];
        rotation_derivative(&pose[3], k, Dk);
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 3; c++) dR[r][c] += Dk[r][c] * dpose[3 + k];
    }
    for (int i = 0; i < N_LEGS; i++) {
        const Leg *g = &legs[i];
        double dRb[3], dL[3], dZ[3], dGm[3], t1[3], t2[3], dam[3], dan[3], dXm[3], dXn[3];
        mat_vec(dR, p->platform[i], dRb);
        for (int k = 0; k < 3; k++) dL[k] = dpose[k] + dRb[k];
        dlength[i] = dot(g->Z, dL);
        unit_derivative(g->Z, g->length, dL, dZ);
        /* upper gimbal: a_m = Z x G_m with G_m = R G_m^B */
        mat_vec(dR, p->gimbal_platform[i], dGm);
        cross(dZ, g->Gm, t1);
        cross(g->Z, dGm, t2);
        for (int k = 0; k < 3; k++) dam[k] = t1[k] + t2[k];
        unit_derivative(g->Xm, g->am, dam, dXm);
        /* lower gimbal: a_n = Z x G_n with G_n fixed */
        cross(dZ, p->gimbal_base[i], dan);
        unit_derivative(g->Xn, g->an, dan, dXn);
        /* psi = atan2(s, c), s = (Xm x Xn) . Z, c = Xm . Xn */
        double XmXn[3], a[3], b[3];
        cross(g->Xm, g->Xn, XmXn);
        cross(dXm, g->Xn, a);
        cross(g->Xm, dXn, b);
        double s = dot(XmXn, g->Z), c = dot(g->Xm, g->Xn);
        double ds = dot(a, g->Z) + dot(b, g->Z) + dot(XmXn, dZ);
        double dc = dot(dXm, g->Xn) + dot(g->Xm, dXn);
        dpsi[i] = (c * ds - s * dc) / (s * s + c * c);
    }
}

void platform_jacobian(const Platform *p, const double pose[6], const Leg legs[N_LEGS],
                       double dlength[N_LEGS][6], double dpsi[N_LEGS][6]) {
    for (int k = 0; k < 6; k++) {
        double e[6] = {0}, dl[N_LEGS], dp[N_LEGS];
        e[k] = 1;
        platform_leg_rates(p, pose, legs, e, dl, dp);
        for (int i = 0; i < N_LEGS; i++) {
            dlength[i][k] = dl[i];
            dpsi[i][k] = dp[i];
        }
    }
}

bool solve6(double A[6][6], double b[6], double x[6]) {
    double scale = 0;
    for (int r = 0; r < 6; r++)
#pragma GCC unroll 6
        for (int c = 0; c < 6; c++) {
            double e = fabs(A[r][c]);
            if (e > scale) scale = e;  /* fmax without the libm call (same value) */
        }
    if (!(scale > 0)) return false;
#pragma GCC unroll 6
    for (int col = 0; col < 6; col++) {
        int piv = col;
        double big = fabs(A[col][col]);
        for (int r = col + 1; r < 6; r++) {
            double e = fabs(A[r][col]);
            if (e > big) {
                big = e;
                piv = r;
            }
        }
        if (!(big > 1e-12 * scale)) return false;
        if (piv != col) {
            double tmp[6];
            memcpy(tmp, A[col], sizeof(tmp));
            memcpy(A[col], A[piv], sizeof(tmp));
            memcpy(A[piv], tmp, sizeof(tmp));
            double tb = b[col];
            b[col] = b[piv];
            b[piv] = tb;
        }
        /* column col below the pivot is never read again: not updated */
        for (int r = col + 1; r < 6; r++) {
            double f = A[r][col] / A[col][col];
#pragma GCC unroll 6
            for (int c = col + 1; c < 6; c++) A[r][c] -= f * A[col][c];
            b[r] -= f * b[col];
        }
    }
#pragma GCC unroll 6
    for (int r = 5; r >= 0; r--) {
        double s = b[r];
#pragma GCC unroll 6
        for (int c = r + 1; c < 6; c++) s -= A[r][c] * x[c];
        x[r] = s / A[r][r];
    }
    return true;
}

/* ---- the per-step fast path ------------------------------------------------------------ */

const PlatformHome *platform_home(const void *raw) {
    /* one entry per thread: instances on other threads never see a half-written entry */
    static __thread bool valid;
    static __thread PlatformParameters key;
    static __thread PlatformHome home;
    if (valid && memcmp(&key, raw, sizeof(key)) == 0) return &home;
    memcpy(&key, raw, sizeof(key));  /* bytes: the models pass their own fields */
    const PlatformParameters *q = &key;
    double gb[N_LEGS][3], gp[N_LEGS][3];
    for (int i = 0; i < N_LEGS; i++) {
        gb[i][0] = q->gimbal_base_x[i];
        gb[i][1] = q->gimbal_base_y[i];
        gb[i][2] = q->gimbal_base_z[i];
        gp[i][0] = q->gimbal_platform_x[i];
        gp[i][1] = q->gimbal_platform_y[i];
        gp[i][2] = q->gimbal_platform_z[i];
    }
    platform_setup(&home.p, q->base_radius, q->platform_radius, q->base_angle, q->platform_angle,
                   q->height, gb, gp);
    /* the home lengths and twists are those of the nominal joints (the legs are homed to
     * them); the joint errors then move the joints the legs reach */
    const double neutral[6] = {0};
    Leg legs[N_LEGS];
    memset(legs, 0, sizeof(legs));
    home.home_bad = platform_legs(&home.p, neutral, legs);
    for (int i = 0; i < N_LEGS; i++) {
        home.home_length[i] = legs[i].length;
        home.home_psi[i] = legs[i].psi;
    }
    bool moved = false;
    for (int i = 0; i < N_LEGS; i++)
        if (q->base_radial[i] != 0 || q->base_height[i] != 0 || q->platform_radial[i] != 0 ||
            q->platform_height[i] != 0)
            moved = true;
    if (moved) {
        platform_move_joints(&home.p, q->base_angle, q->platform_angle, q->base_radial,
                             q->base_height, q->platform_radial, q->platform_height);
        int bad = platform_legs(&home.p, neutral, legs);
        if (bad) home.home_bad = bad;
    }
    platform_lanes(&home.p, &home.lanes);
    valid = true;
    return &home;
}

void rotation_frame(const double angles[3], Rotation *rot) {
    double cr = cos(angles[0]), sr = sin(angles[0]);
    double cp = cos(angles[1]), sp = sin(angles[1]);
    double cy = cos(angles[2]), sy = sin(angles[2]);
    double (*R)[3] = rot->R;
    R[0][0] = cy * cp; R[0][1] = cy * sp * sr - sy * cr; R[0][2] = cy * sp * cr + sy * sr;
    R[1][0] = sy * cp; R[1][1] = sy * sp * sr + cy * cr; R[1][2] = sy * sp * cr - cy * sr;
    R[2][0] = -sp;     R[2][1] = cp * sr;                R[2][2] = cp * cr;
    /* roll about Rz Ry e_x (= the first column of R), pitch about Rz e_y, yaw about e_z */
    rot->axis[0][0] = R[0][0]; rot->axis[0][1] = R[1][0]; rot->axis[0][2] = R[2][0];
    rot->axis[1][0] = -sy;     rot->axis[1][1] = cy;      rot->axis[1][2] = 0;
    rot->axis[2][0] = 0;       rot->axis[2][1] = 0;       rot->axis[2][2] = 1;
}

/* The twist terms of one leg and psi from them. (Z x Gm) x (Z x Gn) = (Z . (Gm x Gn)) Z
 * and (Z x Gm) . (Z x Gn) = Gm . Gn - (Z . Gm)(Z . Gn): psi without normalising the cross
 * axes. */
INLINE void leg_twist(const double Gn[3], LegState *g) {
    cross(g->Gm, Gn, g->GmGn);
    g->zm = dot(g->Z, g->Gm);
    g->zn = dot(g->Z, Gn);
    g->s = dot(g->Z, g->GmGn);
    g->c = dot(g->Gm, Gn) - g->zm * g->zn;
    g->psi = atan2(g->s, g->c);
}

int platform_legs_state(const Platform *p, const double pose[6], const Rotation *rot,
                        LegState legs[N_LEGS], bool twist) {
    const double origin[3] = {pose[0], pose[1], p->height + pose[2]};
    double R[3][3];  /* a local copy: the stores into legs cannot alias it */
    memcpy(R, rot->R, sizeof(R));
    for (int i = 0; i < N_LEGS; i++) {
        LegState *g = &legs[i];
        const double *Gn = p->gimbal_base[i], *b = p->platform[i], *a = p->base[i];
        const double *gp = p->gimbal_platform[i];
        double Rb[3], L[3], Z[3], Gm[3], am[3], an[3];
        mat_vec(R, b, Rb);
#pragma GCC unroll 3
        for (int k = 0; k < 3; k++) L[k] = origin[k] + Rb[k] - a[k];
        double length = norm(L);
        if (!(length > 1e-12)) return 1 + i;
        double inv = 1 / length;
#pragma GCC unroll 3
        for (int k = 0; k < 3; k++) Z[k] = L[k] * inv;
        mat_vec(R, gp, Gm);
        /* the same degeneracy test as platform_legs (|Z x G| > 1e-9), without the roots */
        cross(Z, Gm, am);
        cross(Z, Gn, an);
        if (!(dot(am, am) > 1e-18) || !(dot(an, an) > 1e-18)) return 1 + i;
        memcpy(g->Rb, Rb, sizeof(Rb));
        memcpy(g->L, L, sizeof(L));
        memcpy(g->Z, Z, sizeof(Z));
        memcpy(g->Gm, Gm, sizeof(Gm));
        g->length = length;
        g->psi = 0;
        if (twist) leg_twist(Gn, g);
    }
    return 0;
}

/* (v - u (u . v)) / n: the part of v across the unit vector u, over n */
INLINE void across(const double u[3], const double v[3], double n, double out[3]) {
    double uv = dot(u, v), inv = 1 / n;
#pragma GCC unroll 3
    for (int k = 0; k < 3; k++) out[k] = (v[k] - u[k] * uv) * inv;
}

/* The twist gradient of one leg: d psi = a . dp + ma . omega. psi = atan2(s, c):
 * d psi = (c ds - s dc) / (s^2 + c^2) = gZ . dZ + gG . dGm, with dZ = across(Z, dL) / |L|,
 * dL = dp + omega x Rb, dGm = omega x Gm. */
INLINE void twist_gradient(const double Gn[3], const LegState *g, double a[3], double ma[3]) {
    const double *Z = g->Z, *Gm = g->Gm, *GmGn = g->GmGn;
    const double zm = g->zm, zn = g->zn, s = g->s, c = g->c, iq = 1 / (s * s + c * c);
    double GnZ[3], gZ[3], gG[3], t1[3], t2[3];
    cross(Gn, Z, GnZ);
#pragma GCC unroll 3
    for (int k = 0; k < 3; k++) {
        gZ[k] = (c * GmGn[k] + s * (zn * Gm[k] + zm * Gn[k])) * iq;
        gG[k] = (c * GnZ[k] - s * (Gn[k] - zn * Z[k])) * iq;
    }
    across(Z, gZ, g->length, a);
    cross(g->Rb, a, t1);
    cross(Gm, gG, t2);
#pragma GCC unroll 3
    for (int k = 0; k < 3; k++) ma[k] = t1[k] + t2[k];
}

void platform_state_gradients(const Platform *p, const LegState legs[N_LEGS], bool twist,
                              LegGradient grad[N_LEGS]) {
    for (int i = 0; i < N_LEGS; i++) {
        const LegState *g = &legs[i];
        LegGradient *d = &grad[i];
#pragma GCC unroll 3
        for (int k = 0; k < 3; k++) d->Z[k] = g->Z[k];
        cross(g->Rb, g->Z, d->mz);  /* Z . (omega x Rb) = omega . (Rb x Z) */
        if (twist) twist_gradient(p->gimbal_base[i], g, d->a, d->ma);
    }
}

/* The fast path on Leg (the layout of platform_legs): the same values through LegState */
int platform_legs_at(const Platform *p, const double pose[6], const Rotation *rot, Leg legs[N_LEGS],
                     bool twist) {
    LegState state[N_LEGS];
    int bad = platform_legs_state(p, pose, rot, state, twist);
    for (int i = 0; i < (bad ? bad - 1 : N_LEGS); i++) {
        memcpy(legs[i].L, state[i].L, sizeof(legs[i].L));
        legs[i].length = state[i].length;
        memcpy(legs[i].Z, state[i].Z, sizeof(legs[i].Z));
        memcpy(legs[i].Gm, state[i].Gm, sizeof(legs[i].Gm));
        legs[i].psi = state[i].psi;
    }
    return bad;
}

void platform_gradients(const Platform *p, const Rotation *rot, const Leg legs[N_LEGS],
                        bool twist, LegGradient grad[N_LEGS]) {
    LegState state[N_LEGS];
    for (int i = 0; i < N_LEGS; i++) {
        LegState *g = &state[i];
        memcpy(g->Z, legs[i].Z, sizeof(g->Z));
        memcpy(g->Gm, legs[i].Gm, sizeof(g->Gm));
        g->length = legs[i].length;
        mat_vec(rot->R, p->platform[i], g->Rb);
        if (twist) leg_twist(p->gimbal_base[i], g);
    }
    platform_state_gradients(p, state, twist, grad);
}

void platform_jacobian_rows(const Rotation *rot, const LegGradient grad[N_LEGS], double c,
                            double J[N_LEGS][6]) {
    for (int i = 0; i < N_LEGS; i++) {
        const LegGradient *d = &grad[i];
        double n[3];
#pragma GCC unroll 3
        for (int k = 0; k < 3; k++) {
            J[i][k] = d->Z[k] - c * d->a[k];
            n[k] = d->mz[k] - c * d->ma[k];
        }
#pragma GCC unroll 3
        for (int k = 0; k < 3; k++) J[i][3 + k] = dot(rot->axis[k], n);
    }
}

void rotation_omega(const Rotation *rot, const double rate[3], double omega[3]) {
#pragma GCC unroll 3
    for (int k = 0; k < 3; k++)
        omega[k] = rate[0] * rot->axis[0][k] + rate[1] * rot->axis[1][k] + rate[2] * rot->axis[2][k];
}

/* ---- the legs as lanes -------------------------------------------------------------- */

void platform_lanes(const Platform *p, PlatformLanes *pl) {
    for (int i = 0; i < N_LEGS; i++)
        for (int k = 0; k < 3; k++) {
            pl->a[k][i] = p->base[i][k];
            pl->b[k][i] = p->platform[i][k];
            pl->gn[k][i] = p->gimbal_base[i][k];
            pl->gm[k][i] = p->gimbal_platform[i][k];
        }
    pl->height = p->height;
}

/* lu6 (multipliers by the reciprocal pivot) or lu6_div (by division, as solve6) */
INLINE bool lu6_factor(double A[6][6], int piv[6], bool divide) {
    double scale = 0;
    for (int r = 0; r < 6; r++)
#pragma GCC unroll 6
        for (int c = 0; c < 6; c++) {
            double e = fabs(A[r][c]);
            if (e > scale) scale = e;  /* fmax without the libm call */
        }
    if (!(scale > 0)) return false;
    const double small = 1e-12 * scale;
#pragma GCC unroll 6
    for (int col = 0; col < 6; col++) {
        int pr = col;
        double big = fabs(A[col][col]);
        for (int r = col + 1; r < 6; r++) {
            double e = fabs(A[r][col]);
            if (e > big) {
                big = e;
                pr = r;
            }
        }
        if (!(big > small)) return false;
        piv[col] = pr;
        if (pr != col) {
            double tmp[6];
            memcpy(tmp, A[col], sizeof(tmp));
            memcpy(A[col], A[pr], sizeof(tmp));
            memcpy(A[pr], tmp, sizeof(tmp));
        }
        const double pivot = A[col][col], inv = 1 / pivot;
        for (int r = col + 1; r < 6; r++) {
            double f = divide ? A[r][col] / pivot : A[r][col] * inv;
#pragma GCC unroll 6
            for (int c = col + 1; c < 6; c++) A[r][c] -= f * A[col][c];
            A[r][col] = f;  /* the multiplier, kept for lu6_solve */
        }
    }
    return true;
}

bool lu6(double A[6][6], int piv[6]) { return lu6_factor(A, piv, false); }

bool lu6_div(double A[6][6], int piv[6]) { return lu6_factor(A, piv, true); }

void lu6_solve(const double LU[6][6], const int piv[6], const double b[6], double x[6]) {
    double y[6];
    memcpy(y, b, sizeof(y));
    /* the multipliers moved with their rows: all swaps first, then the elimination */
#pragma GCC unroll 6
    for (int col = 0; col < 6; col++)
        if (piv[col] != col) {
            double t = y[col];
            y[col] = y[piv[col]];
            y[piv[col]] = t;
        }
#pragma GCC unroll 6
    for (int col = 0; col < 6; col++)
#pragma GCC unroll 6
        for (int r = col + 1; r < 6; r++) y[r] -= LU[r][col] * y[col];
#pragma GCC unroll 6
    for (int r = 5; r >= 0; r--) {
        double s = y[r];
#pragma GCC unroll 6
        for (int c = r + 1; c < 6; c++) s -= LU[r][c] * x[c];
        x[r] = s / LU[r][r];
    }
}
