/* The per-step kinematics of ForwardKinematics and InverseKinematics as lanes: the six legs
 * at once, one array per vector component (see platform.h: lanes_*, lu6t, lu6t_solve2). */
#include "platform.h"

#include <math.h>
#include <string.h>

#include "vec3.h"

/* Two lanes at once (gcc vector extensions: SSE2 without -march); a comparison gives a
 * lane mask of all ones or zeros */
typedef double v2d __attribute__((vector_size(16)));
typedef long long v2i __attribute__((vector_size(16)));
typedef double v4d __attribute__((vector_size(32)));
typedef long long v4i __attribute__((vector_size(32)));
INLINE v2d vsel(v2i mask, v2d a, v2d b) { return (v2d)((mask & (v2i)a) | (~mask & (v2i)b)); }

INLINE v2d load2(const double *a) {
    v2d v;
    memcpy(&v, a, sizeof(v));
    return v;
}

INLINE void store2(double *a, v2d v) { memcpy(a, &v, sizeof(v)); }

/* The lane functions in two builds, chosen at the first call: AVX2 (four legs per operation,
 * three-operand forms) where the CPU has it, the SSE2 baseline otherwise. No FMA in either
 * (avx2 does not enable it), and the loops over the legs are element-wise: the same bits.
 * Each is an INLINE body NAME_in, compiled twice by LANES_WRAP (plain static functions, not
 * gcc's target_clones, whose ifunc symbols would be exported from the FMU). */
#if defined(__x86_64__) && defined(__GNUC__) && !defined(KIN_NO_CLONES)
static bool has_avx2(void) {
    static int has = -1;  /* a race writes the same value */
    if (has < 0) __builtin_cpu_init(), has = __builtin_cpu_supports("avx2") ? 1 : 0;
    return has;
}
#define LANES_COPIES(ret, name, params, body)                                                \
    __attribute__((target("avx2"), noinline)) static ret name##_avx2 params { body; }        \
    __attribute__((noinline)) static ret name##_sse2 params { body; }
#define LANES_WRAP(ret, name, params, args)                        \
    LANES_COPIES(ret, name, params, return name##_in args)         \
    ret name params { return has_avx2() ? name##_avx2 args : name##_sse2 args; }
#define LANES_WRAP_VOID(name, params, args)                        \
    LANES_COPIES(void, name, params, name##_in args)               \
    void name params {                                             \
        if (has_avx2()) name##_avx2 args;                          \
        else name##_sse2 args;                                     \
    }
#else
#define LANES_WRAP(ret, name, params, args) ret name params { return name##_in args; }
#define LANES_WRAP_VOID(name, params, args) void name params { name##_in args; }
#endif

/* Lane forms of cross and dot: component k of the vectors of leg i is x[k][i] */
#define LCROSS(out, x, y, i)                                   \
    do {                                                       \
        out##0 = x[1][i] * y[2][i] - x[2][i] * y[1][i];        \
        out##1 = x[2][i] * y[0][i] - x[0][i] * y[2][i];        \
        out##2 = x[0][i] * y[1][i] - x[1][i] * y[0][i];        \
    } while (0)
#define LDOT(x, y, i) (x[0][i] * y[0][i] + x[1][i] * y[1][i] + x[2][i] * y[2][i])

/* The twist terms of every leg (leg_twist without psi) */
INLINE void lanes_twist_terms(const PlatformLanes *restrict pl, LegLanes *restrict g) {
    const double (*Gn)[N_LEGS] = pl->gn;
    for (int i = 0; i < N_LEGS; i++) {
        double x0, x1, x2;
        LCROSS(x, g->Gm, Gn, i);
        g->GmGn[0][i] = x0; g->GmGn[1][i] = x1; g->GmGn[2][i] = x2;
        double zm = LDOT(g->Z, g->Gm, i), zn = LDOT(g->Z, Gn, i);
        g->zm[i] = zm; g->zn[i] = zn;
        g->s[i] = g->Z[0][i] * x0 + g->Z[1][i] * x1 + g->Z[2][i] * x2;
        g->c[i] = LDOT(g->Gm, Gn, i) - zm * zn;
    }
}

/* atan2(y, x) of the lanes of one vector VD (VI: its lane masks) at y, x, into out: within
 * about 2 ulp of the exact value (glibc's atan2 is within 1) for finite lanes that are not
 * both zero; branch-free. |y| <= |x| or the swap (atan2 = pi/2 - atan(|x|/|y|)) leaves t = min/max in [0, 1];
 * t > tan(pi/8) is reduced to pi/4 + atan((t - 1) / (t + 1)), so |u| <= tan(pi/8) and
 * atan(u) = u + u z P(z), z = u^2, with P the degree-10 Chebyshev economisation of the
 * Taylor series of (atan(u) / u - 1) / z on [0, 0.1716] (from its degree-60 Taylor
 * polynomial in exact rationals; truncation below 3.1e-17 in P, 5e-18 relative in atan);
 * then pi - r for x < 0 and the sign of y. The constants are hi + lo pairs. */
#define ATAN2_LANES(VD, VI, y, x, out)                                                        \
    do {                                                                                      \
        const VI sign = (VI){0} | (long long)(1ULL << 63);                                     \
        const VD zero = {0};                                                                   \
        VD vx, vy;                                                                             \
        memcpy(&vx, x, sizeof(vx));                                                            \
        memcpy(&vy, y, sizeof(vy));                                                            \
        const VD ax = (VD)((VI)vx & ~sign), ay = (VD)((VI)vy & ~sign);                          \
        const VI swap = ay > ax;                                                               \
        const VD n = (VD)((swap & (VI)ax) | (~swap & (VI)ay));                                 \
        const VD d = (VD)((swap & (VI)ay) | (~swap & (VI)ax));                                 \
        const VI big = n > 0.41421356237309503 * d; /* tan(pi/8) */                            \
        const VD num = (VD)((big & (VI)(n - d)) | (~big & (VI)n));                             \
        const VD den = (VD)((big & (VI)(n + d)) | (~big & (VI)d));                             \
        const VD u = num / den, z = u * u;                                                     \
        VD p = z * -1.92001900930824330e-02 + 3.92517898095033554e-02;                        \
        p = p * z - 5.08618902909689710e-02;                                                   \
        p = p * z + 5.85829925481106753e-02;                                                   \
        p = p * z - 6.66452992826722240e-02;                                                   \
        p = p * z + 7.69218459734058863e-02;                                                   \
        p = p * z - 9.09090464331888809e-02;                                                   \
        p = p * z + 1.11111110169930416e-01;                                                   \
        p = p * z - 1.42857142846900542e-01;                                                   \
        p = p * z + 1.99999999999956435e-01;                                                   \
        p = p * z - 3.33333333333333315e-01;                                                   \
        const VD hi = (VD)(big & (VI)(zero + 7.85398163397448279e-01)); /* pi/4 */             \
        const VD lo = (VD)(big & (VI)(zero + 3.06161699786838302e-17));                        \
        VD r = hi + (u + (u * z * p + lo));                                                    \
        const VD r2 = (1.57079632679489656e+00 - r) + 6.12323399573676604e-17; /* pi/2 - r */  \
        r = (VD)((swap & (VI)r2) | (~swap & (VI)r));                                           \
        const VD r3 = (3.14159265358979312e+00 - r) + 1.22464679914735321e-16; /* pi - r */    \
        const VI left = vx < zero;                                                             \
        r = (VD)((left & (VI)r3) | (~left & (VI)r));                                           \
        r = (VD)(((VI)r & ~sign) | ((VI)vy & sign));                                           \
        memcpy(out, &r, sizeof(r));                                                            \
    } while (0)

/* lanes 0-3 in one vector of four (two of two without AVX), lanes 4-5 in one of two */
INLINE void lanes_atan2(const double y[N_LEGS], const double x[N_LEGS], double out[N_LEGS]) {
    ATAN2_LANES(v4d, v4i, y, x, out);
    ATAN2_LANES(v2d, v2i, y + 4, x + 4, out + 4);
}

INLINE void lanes_twists_in(const PlatformLanes *pl, LegLanes *g) {
    lanes_twist_terms(pl, g);
    lanes_atan2(g->s, g->c, g->psi);  /* psi = atan2(s, c) */
}

LANES_WRAP_VOID(lanes_twists, (const PlatformLanes *pl, LegLanes *g), (pl, g))

INLINE int lanes_legs_in(const PlatformLanes *restrict pl, const double pose[6], const Rotation *rot,
                         LegLanes *restrict g, bool twist) {
    const double o0 = pose[0], o1 = pose[1], o2 = pl->height + pose[2];
    const double R00 = rot->R[0][0], R01 = rot->R[0][1], R02 = rot->R[0][2];
    const double R10 = rot->R[1][0], R11 = rot->R[1][1], R12 = rot->R[1][2];
    const double R20 = rot->R[2][0], R21 = rot->R[2][1], R22 = rot->R[2][2];
    const double (*a)[N_LEGS] = pl->a, (*b)[N_LEGS] = pl->b, (*gm)[N_LEGS] = pl->gm;
    const double (*Gn)[N_LEGS] = pl->gn;
    double am2[N_LEGS], an2[N_LEGS];
    for (int i = 0; i < N_LEGS; i++) {
        /* mat_vec(R, b_i), L = origin + R b_i - a_i, |L|, Z = L / |L|, G_m = R G_m^B */
        double r0 = R00 * b[0][i] + R01 * b[1][i] + R02 * b[2][i];
        double r1 = R10 * b[0][i] + R11 * b[1][i] + R12 * b[2][i];
        double r2 = R20 * b[0][i] + R21 * b[1][i] + R22 * b[2][i];
        double L0 = o0 + r0 - a[0][i], L1 = o1 + r1 - a[1][i], L2 = o2 + r2 - a[2][i];
        double length = sqrt(L0 * L0 + L1 * L1 + L2 * L2), inv = 1 / length;
        double z0 = L0 * inv, z1 = L1 * inv, z2 = L2 * inv;
        double m0 = R00 * gm[0][i] + R01 * gm[1][i] + R02 * gm[2][i];
        double m1 = R10 * gm[0][i] + R11 * gm[1][i] + R12 * gm[2][i];
        double m2 = R20 * gm[0][i] + R21 * gm[1][i] + R22 * gm[2][i];
        /* |Z x G|^2 of both gimbals: platform_legs_state's degeneracy test */
        double p0 = z1 * m2 - z2 * m1, p1 = z2 * m0 - z0 * m2, p2 = z0 * m1 - z1 * m0;
        double n0 = z1 * Gn[2][i] - z2 * Gn[1][i], n1 = z2 * Gn[0][i] - z0 * Gn[2][i];
        double n2 = z0 * Gn[1][i] - z1 * Gn[0][i];
        am2[i] = p0 * p0 + p1 * p1 + p2 * p2;
        an2[i] = n0 * n0 + n1 * n1 + n2 * n2;
        g->Rb[0][i] = r0; g->Rb[1][i] = r1; g->Rb[2][i] = r2;
        g->Z[0][i] = z0; g->Z[1][i] = z1; g->Z[2][i] = z2;
        g->Gm[0][i] = m0; g->Gm[1][i] = m1; g->Gm[2][i] = m2;
        g->length[i] = length;
        g->inv_length[i] = inv;
        g->psi[i] = 0;
    }
    v2i regular = {-1, -1};  /* one test of every leg (two per operation), then the first */
    for (int i = 0; i < N_LEGS; i += 2)  /* bad one if any */
        regular &= (load2(&g->length[i]) > 1e-12) & (load2(&am2[i]) > 1e-18) &
                   (load2(&an2[i]) > 1e-18);
    if (!(regular[0] & regular[1]))
        for (int i = 0; i < N_LEGS; i++)
            if (!(g->length[i] > 1e-12) || !(am2[i] > 1e-18) || !(an2[i] > 1e-18)) return 1 + i;
    if (twist) lanes_twists_in(pl, g);
    return 0;
}

LANES_WRAP(int, lanes_legs,
           (const PlatformLanes *restrict pl, const double pose[6], const Rotation *rot,
            LegLanes *restrict g, bool twist),
           (pl, pose, rot, g, twist))

/* The rows of every leg as jacobian_row with its c_i != 0: row_i = Z_i - c_i a_i and
 * n_i = mz_i - c_i ma_i, with the twist gradient of twist_gradient, d psi_i = a_i . dp +
 * ma_i . omega, and mz_i = Rb_i x Z_i */
INLINE void lanes_twist_rows(const PlatformLanes *restrict pl, const LegLanes *restrict g,
                             const double c[N_LEGS], double row[3][N_LEGS],
                             double n[3][N_LEGS]) {
    const double (*Gn)[N_LEGS] = pl->gn, (*Z)[N_LEGS] = g->Z, (*Gm)[N_LEGS] = g->Gm;
    const double (*GmGn)[N_LEGS] = g->GmGn, (*Rb)[N_LEGS] = g->Rb;
    for (int i = 0; i < N_LEGS; i++) {
        const double zm = g->zm[i], zn = g->zn[i], s = g->s[i], cs = g->c[i];
        const double iq = 1 / (s * s + cs * cs);
        double x0, x1, x2, m0, m1, m2;
        LCROSS(x, Gn, Z, i);  /* Gn x Z */
        LCROSS(m, Rb, Z, i);  /* mz */
        const double GnZ[3] = {x0, x1, x2}, mz[3] = {m0, m1, m2};
        double gZ[3], gG[3], a[3];
        for (int k = 0; k < 3; k++) {
            gZ[k] = (cs * GmGn[k][i] + s * (zn * Gm[k][i] + zm * Gn[k][i])) * iq;
            gG[k] = (cs * GnZ[k] - s * (Gn[k][i] - zn * Z[k][i])) * iq;
        }
        /* a = across(Z, gZ, |L|), ma = Rb x a + Gm x gG */
        const double uv = Z[0][i] * gZ[0] + Z[1][i] * gZ[1] + Z[2][i] * gZ[2];
        const double inv = g->inv_length[i];
        for (int k = 0; k < 3; k++) a[k] = (gZ[k] - Z[k][i] * uv) * inv;
        const double ma[3] = {Rb[1][i] * a[2] - Rb[2][i] * a[1] + (Gm[1][i] * gG[2] - Gm[2][i] * gG[1]),
                              Rb[2][i] * a[0] - Rb[0][i] * a[2] + (Gm[2][i] * gG[0] - Gm[0][i] * gG[2]),
                              Rb[0][i] * a[1] - Rb[1][i] * a[0] + (Gm[0][i] * gG[1] - Gm[1][i] * gG[0])};
        for (int k = 0; k < 3; k++) {
            row[k][i] = Z[k][i] - c[i] * a[k];
            n[k][i] = mz[k] - c[i] * ma[k];
        }
    }
}

INLINE void lanes_jacobian_in(const PlatformLanes *pl, const Rotation *rot, const LegLanes *g,
                              const double c[N_LEGS], bool twist, double JT[6][N_LEGS]) {
    double n[3][N_LEGS];
    const double (*Z)[N_LEGS] = g->Z, (*Rb)[N_LEGS] = g->Rb;
    if (twist) {
        lanes_twist_rows(pl, g, c, JT, n);
        for (int i = 0; i < N_LEGS; i++)
            if (c[i] == 0) {  /* the plain rows of this leg, as jacobian_row */
                double m0, m1, m2;
                LCROSS(m, Rb, Z, i);
                n[0][i] = m0; n[1][i] = m1; n[2][i] = m2;
                for (int k = 0; k < 3; k++) JT[k][i] = Z[k][i];
            }
    } else
        for (int i = 0; i < N_LEGS; i++) {
            double m0, m1, m2;
            LCROSS(m, Rb, Z, i);  /* mz = Rb x Z */
            n[0][i] = m0; n[1][i] = m1; n[2][i] = m2;
            for (int k = 0; k < 3; k++) JT[k][i] = Z[k][i];
        }
    const double (*ax)[3] = rot->axis;
    for (int k = 0; k < 3; k++) {
        const double a0 = ax[k][0], a1 = ax[k][1], a2 = ax[k][2];
        for (int i = 0; i < N_LEGS; i++) JT[3 + k][i] = a0 * n[0][i] + a1 * n[1][i] + a2 * n[2][i];
    }
}

LANES_WRAP_VOID(lanes_jacobian,
                (const PlatformLanes *pl, const Rotation *rot, const LegLanes *g,
                 const double c[N_LEGS], bool twist, double JT[6][N_LEGS]),
                (pl, rot, g, c, twist, JT))

INLINE void lanes_length_rates_in(const Rotation *rot, const LegLanes *g, const double rate[6],
                                  double dlength[N_LEGS]) {
    double w[3];
    rotation_omega(rot, &rate[3], w);
    const double (*Z)[N_LEGS] = g->Z, (*Rb)[N_LEGS] = g->Rb;
    for (int i = 0; i < N_LEGS; i++) {
        double m0, m1, m2;
        LCROSS(m, Rb, Z, i);
        dlength[i] = Z[0][i] * rate[0] + Z[1][i] * rate[1] + Z[2][i] * rate[2] + m0 * w[0] +
                     m1 * w[1] + m2 * w[2];
    }
}

LANES_WRAP_VOID(lanes_length_rates,
                (const Rotation *rot, const LegLanes *g, const double rate[6],
                 double dlength[N_LEGS]),
                (rot, g, rate, dlength))

/* lu6 on the transpose: T[c][r] = A[r][c]. The same operations on every entry as lu6 (a
 * row swap is a swap in every column, a row update runs down each column to the right of
 * the pivot, two rows per operation), so T ends as the transpose of lu6's factors. */
INLINE bool lu6t_in(double T[6][6], int piv[6]) {
    const v2i magnitude = ~(v2i){(long long)(1ULL << 63), (long long)(1ULL << 63)};
    v2d top = {0, 0};
#pragma GCC unroll 6
    for (int c = 0; c < 6; c++)
#pragma GCC unroll 3
        for (int r = 0; r < 6; r += 2) {
            const v2d e = (v2d)((v2i)load2(&T[c][r]) & magnitude);
#ifdef __SSE2__
            top = __builtin_ia32_maxpd(e, top);  /* per lane: e > top ? e : top */
#else
            top = vsel(e > top, e, top);
#endif
        }
    const double scale = top[1] > top[0] ? top[1] : top[0];
    if (!(scale > 0)) return false;
    const double small = 1e-12 * scale;
#pragma GCC unroll 6
    for (int col = 0; col < 6; col++) {
        double *t = T[col];
        int pr = col;
        double big = fabs(t[col]);
        for (int r = col + 1; r < 6; r++) {
            double e = fabs(t[r]);
            if (e > big) {
                big = e;
                pr = r;
            }
        }
        if (!(big > small)) return false;
        piv[col] = pr;
        if (pr != col)
            for (int c = 0; c < 6; c++) {  /* the row swap: in every column */
                const double tmp = T[c][col];
                T[c][col] = T[c][pr], T[c][pr] = tmp;
            }
        const double inv = 1 / t[col];
        /* rows below the pivot: one alone when col + 1 is odd, then pairs */
        const int head = (col + 1) & 1, first = col + 1 + head;
#pragma GCC unroll 3
        for (int r = first; r < 6; r += 2) store2(&t[r], load2(&t[r]) * inv);  /* multipliers */
        if (head) t[col + 1] *= inv;
#pragma GCC unroll 6
        for (int c = col + 1; c < 6; c++) {
            double *u = T[c];
            const double p = u[col];
            if (head) u[col + 1] -= t[col + 1] * p;
#pragma GCC unroll 3
            for (int r = first; r < 6; r += 2) store2(&u[r], load2(&u[r]) - load2(&t[r]) * p);
        }
    }
    return true;
}

LANES_WRAP(bool, lu6t, (double T[6][6], int piv[6]), (T, piv))

/* two lu6_solve with the factors of lu6t, one right-hand side per lane */
INLINE void lu6t_solve2_in(const double T[6][6], const int piv[6], const double b[6],
                           const double b2[6], double x[6], double x2[6]) {
    v2d y[6], z[6];
#pragma GCC unroll 6
    for (int r = 0; r < 6; r++) y[r] = (v2d){b[r], b2[r]};
#pragma GCC unroll 6
    for (int col = 0; col < 6; col++)
        if (piv[col] != col) {
            v2d t = y[col];
            y[col] = y[piv[col]];
            y[piv[col]] = t;
        }
#pragma GCC unroll 6
    for (int col = 0; col < 6; col++)
#pragma GCC unroll 6
        for (int r = col + 1; r < 6; r++) y[r] -= T[col][r] * y[col];
#pragma GCC unroll 6
    for (int r = 5; r >= 0; r--) {
        v2d s = y[r];
#pragma GCC unroll 6
        for (int c = r + 1; c < 6; c++) s -= T[c][r] * z[c];
        z[r] = s / T[r][r];
    }
#pragma GCC unroll 6
    for (int r = 0; r < 6; r++) x[r] = z[r][0], x2[r] = z[r][1];
}

LANES_WRAP_VOID(lu6t_solve2,
                (const double T[6][6], const int piv[6], const double b[6], const double b2[6],
                 double x[6], double x2[6]),
                (T, piv, b, b2, x, x2))
