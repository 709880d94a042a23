/* The platform geometry parameters of common/geometry.toml, checked and turned into a
 * Platform. Included by the models that include geometry.toml in their variables. */
#ifndef GEOMETRY_H
#define GEOMETRY_H

#include "fmi_common.h"
#include "platform.h"

#include <math.h>

/* The Platform of parameters that geometry_from_model has already checked (at
 * initialisation): for use in model_do_step, where the checks would be repeated work. */
static inline void geometry_platform(ModelInstance *comp, Platform *p) {
    double gb[N_LEGS][3], gp[N_LEGS][3];
    for (int i = 0; i < N_LEGS; i++) {
        gb[i][0] = M(gimbal_base_x[i]);
        gb[i][1] = M(gimbal_base_y[i]);
        gb[i][2] = M(gimbal_base_z[i]);
        gp[i][0] = M(gimbal_platform_x[i]);
        gp[i][1] = M(gimbal_platform_y[i]);
        gp[i][2] = M(gimbal_platform_z[i]);
    }
    platform_setup(p, M(base_radius), M(platform_radius), M(base_angle), M(platform_angle),
                   M(neutral_height), gb, gp);
    platform_move_joints(p, M(base_angle), M(platform_angle), M(base_radial_error),
                         M(base_height_error), M(platform_radial_error), M(platform_height_error));
}

/* geometry.toml's fields lie in ModelData in the order of PlatformParameters, one after
 * the other: platform_home reads them as one block. */
#define GEOMETRY_AT(field, key) \
    (offsetof(ModelData, field) - offsetof(ModelData, base_radius) == offsetof(PlatformParameters, key))
_Static_assert(GEOMETRY_AT(platform_radius, platform_radius) && GEOMETRY_AT(neutral_height, height) &&
               GEOMETRY_AT(base_angle, base_angle) && GEOMETRY_AT(platform_angle, platform_angle) &&
               GEOMETRY_AT(gimbal_base_x, gimbal_base_x) && GEOMETRY_AT(gimbal_base_y, gimbal_base_y) &&
               GEOMETRY_AT(gimbal_base_z, gimbal_base_z) &&
               GEOMETRY_AT(gimbal_platform_x, gimbal_platform_x) &&
               GEOMETRY_AT(gimbal_platform_y, gimbal_platform_y) &&
               GEOMETRY_AT(gimbal_platform_z, gimbal_platform_z) &&
               GEOMETRY_AT(base_radial_error, base_radial) &&
               GEOMETRY_AT(base_height_error, base_height) &&
               GEOMETRY_AT(platform_radial_error, platform_radial) &&
               GEOMETRY_AT(platform_height_error, platform_height) &&
               sizeof(((ModelData *)0)->platform_height_error) ==
                   sizeof(((PlatformParameters *)0)->platform_height),
               "the geometry parameters of ModelData are not laid out as PlatformParameters");
#undef GEOMETRY_AT

/* The Platform of the (checked) parameters with its neutral-pose legs, from
 * platform_home's per-thread cache: no trigonometry of the geometry per step, and the
 * key compared in place. */
static inline const PlatformHome *geometry_home(ModelInstance *comp) {
    return platform_home(&M(base_radius));
}

/* Build the Platform from the geometry parameters; log and return an error for a
 * non-positive radius or height, a non-finite value, or a geometry that is singular
 * at the neutral pose (e.g. coincident joints). */
static inline Status geometry_from_model(ModelInstance *comp, Platform *p) {
    Status status = STATUS_OK;
    check_positive(comp, &status, "geometry.base_radius", M(base_radius));
    check_positive(comp, &status, "geometry.platform_radius", M(platform_radius));
    check_positive(comp, &status, "geometry.neutral_height", M(neutral_height));
    if (status > STATUS_WARNING) return status;
    geometry_platform(comp, p);
    const double neutral[6] = {0};
    Leg legs[N_LEGS];
    int bad = platform_legs(p, neutral, legs);
    if (bad)
        return log_status(comp, STATUS_ERROR,
                          "geometry: leg %d is degenerate at the neutral pose (zero length or a "
                          "gimbal axis along the leg)", bad);
    double J[N_LEGS][6], dpsi[N_LEGS][6], b[6] = {0}, x[6];
    platform_jacobian(p, neutral, legs, J, dpsi);
    if (!solve6(J, b, x))
        return log_status(comp, STATUS_ERROR,
                          "geometry is singular at the neutral pose (base radius %g m, platform "
                          "radius %g m, height %g m): the legs cannot hold the platform",
                          M(base_radius), M(platform_radius), M(neutral_height));
    return STATUS_OK;
}

#endif /* GEOMETRY_H */
