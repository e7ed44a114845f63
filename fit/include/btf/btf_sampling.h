/* btfkit: measured direction sets (view and light samplings).
 *
 * Directions live in the surface's local frame: z is the normal, phi is
 * measured from +x towards +y. Angles are in degrees. */
#ifndef BTF_SAMPLING_H
#define BTF_SAMPLING_H

#include "btf_common.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct btf_direction {
    float theta_deg, phi_deg; /* polar angle from the normal, azimuth */
    float x, y, z;            /* unit vector */
} btf_direction;

typedef enum btf_sampling_kind {
    BTF_SAMPLING_CUSTOM = 0,
    BTF_SAMPLING_UBO2003, /* 81: theta 0..75 step 15, 1,6,12,18,20,24 azimuths (also UTIA) */
    BTF_SAMPLING_UBO2014, /* 151: theta 0,11,23.5,30,...,75 */
} btf_sampling_kind;

typedef struct btf_sampling {
    btf_sampling_kind kind;
    int count;
    btf_direction *dirs;
    /* Copy of the allocator dirs came from (zero: malloc), used by
     * btf_sampling_free. A sampling built by hand over someone else's dirs
     * (never freed) leaves it zero. */
    btf_allocator allocator;
} btf_sampling;

const char *btf_sampling_kind_name(btf_sampling_kind kind); /* "custom", "ubo2003", "ubo2014" */
/* Parses "ubo2003", "utia" (same set) or "ubo2014"; returns false otherwise. */
int btf_sampling_kind_parse(const char *name, btf_sampling_kind *out);

btf_direction btf_direction_from_angles(float theta_deg, float phi_deg);
/* Normalises (x,y,z); fails on a zero or non-finite vector. */
btf_result btf_direction_from_vector(float x, float y, float z, btf_direction *out, btf_error *err);

btf_result btf_sampling_create(btf_sampling_kind kind, const btf_allocator *allocator,
                               btf_sampling *out, btf_error *err);
btf_result btf_sampling_from_angles(const float *theta_phi_deg, int count,
                                    const btf_allocator *allocator, btf_sampling *out,
                                    btf_error *err);
btf_result btf_sampling_from_vectors(const float *xyz, int count, const btf_allocator *allocator,
                                     btf_sampling *out, btf_error *err);
/* Frees dirs with the sampling's own allocator copy. */
void btf_sampling_free(btf_sampling *sampling);

/* Index of the direction with the smallest angle to (theta, phi), or -1 if
 * none lies within tol_deg. */
int btf_sampling_find(const btf_sampling *sampling, float theta_deg, float phi_deg, float tol_deg);

#ifdef __cplusplus
}
#endif

#endif /* BTF_SAMPLING_H */
