/* 3-vector helpers shared by the platform and the 6-RSPS kinematics, inlined at every use
 * (the per-step fast paths are made of them) and written out: gcc does not unroll a loop of
 * three at -O2. */
#ifndef VEC3_H
#define VEC3_H

#include <math.h>

#define INLINE static inline __attribute__((always_inline))

INLINE void cross(const double a[3], const double b[3], double c[3]) {
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

INLINE double dot(const double a[3], const double b[3]) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

INLINE double norm(const double a[3]) { return sqrt(dot(a, a)); }

INLINE void mat_vec(const double A[3][3], const double x[3], double y[3]) {
    double y0 = A[0][0] * x[0] + A[0][1] * x[1] + A[0][2] * x[2];
    double y1 = A[1][0] * x[0] + A[1][1] * x[1] + A[1][2] * x[2];
    double y2 = A[2][0] * x[0] + A[2][1] * x[1] + A[2][2] * x[2];
    y[0] = y0;
    y[1] = y1;
    y[2] = y2;
}

#endif
