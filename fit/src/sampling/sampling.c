/* Direction sets: the UBO2003/UTIA and UBO2014 samplings and arbitrary lists. */
#include "btf/btf_sampling.h"
#include "core/internal.h"

#include <math.h>
#include <string.h>
#include <strings.h>

#define BTF_PI 3.14159265358979323846

/* theta rings and azimuth counts of the two Bonn samplings */
static const float ubo2003_theta[] = {0, 15, 30, 45, 60, 75};
static const int ubo2003_phis[] = {1, 6, 12, 18, 20, 24};
static const float ubo2014_theta[] = {0, 11, 23.5f, 30, 37.5f, 45, 52.5f, 60, 67.5f, 75};
static const int ubo2014_phis[] = {1, 6, 12, 12, 12, 18, 18, 24, 24, 24};

const char *btf_sampling_kind_name(btf_sampling_kind kind) {
    switch (kind) {
    case BTF_SAMPLING_UBO2003:
        return "ubo2003";
    case BTF_SAMPLING_UBO2014:
        return "ubo2014";
    case BTF_SAMPLING_CUSTOM:
        break;
    }
    return "custom";
}

int btf_sampling_kind_parse(const char *name, btf_sampling_kind *out) {
    if (!strcasecmp(name, "ubo2003") || !strcasecmp(name, "utia")) {
        *out = BTF_SAMPLING_UBO2003;
        return 1;
    }
    if (!strcasecmp(name, "ubo2014")) {
        *out = BTF_SAMPLING_UBO2014;
        return 1;
    }
    return 0;
}

btf_direction btf_direction_from_angles(float theta_deg, float phi_deg) {
    double t = theta_deg * (BTF_PI / 180.0), p = phi_deg * (BTF_PI / 180.0);
    btf_direction d;
    d.theta_deg = theta_deg;
    d.phi_deg = phi_deg;
    d.x = (float)(sin(t) * cos(p));
    d.y = (float)(sin(t) * sin(p));
    d.z = (float)cos(t);
    return d;
}

btf_result btf_direction_from_vector(float x, float y, float z, btf_direction *out,
                                     btf_error *err) {
    double len = sqrt((double)x * x + (double)y * y + (double)z * z);
    if (!isfinite(len) || len < 1e-12)
        return btf__fail(err, BTF_ERROR_BAD_VALUE, "direction (%g, %g, %g) is zero or not finite",
                         x, y, z);
    double nx = x / len, ny = y / len, nz = z / len;
    if (nz > 1.0)
        nz = 1.0;
    if (nz < -1.0)
        nz = -1.0;
    out->x = (float)nx;
    out->y = (float)ny;
    out->z = (float)nz;
    out->theta_deg = (float)(acos(nz) * 180.0 / BTF_PI);
    double phi = atan2(ny, nx) * 180.0 / BTF_PI;
    if (phi < 0.0)
        phi += 360.0;
    if (sqrt(nx * nx + ny * ny) < 1e-9)
        phi = 0.0; /* the pole has no azimuth */
    out->phi_deg = (float)phi;
    return BTF_OK;
}

static btf_result alloc_dirs(int count, const btf_allocator *allocator, btf_sampling *out,
                             btf_error *err) {
    if (count <= 0)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "a sampling needs at least one direction");
    out->allocator = btf__allocator_copy(allocator);
    out->dirs = btf__calloc(&out->allocator, (size_t)count, sizeof *out->dirs);
    if (!out->dirs)
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "cannot allocate %d directions", count);
    out->count = count;
    return BTF_OK;
}

static btf_result rings(const float *theta, const int *phis, int n_rings, btf_sampling_kind kind,
                        const btf_allocator *allocator, btf_sampling *out, btf_error *err) {
    int count = 0;
    for (int r = 0; r < n_rings; r++)
        count += phis[r];
    btf_result res = alloc_dirs(count, allocator, out, err);
    if (res != BTF_OK)
        return res;
    out->kind = kind;
    int k = 0;
    for (int r = 0; r < n_rings; r++)
        for (int p = 0; p < phis[r]; p++)
            out->dirs[k++] =
                btf_direction_from_angles(theta[r], 360.0f * (float)p / (float)phis[r]);
    return BTF_OK;
}

btf_result btf_sampling_create(btf_sampling_kind kind, const btf_allocator *allocator,
                               btf_sampling *out, btf_error *err) {
    memset(out, 0, sizeof *out);
    switch (kind) {
    case BTF_SAMPLING_UBO2003:
        return rings(ubo2003_theta, ubo2003_phis, 6, kind, allocator, out, err);
    case BTF_SAMPLING_UBO2014:
        return rings(ubo2014_theta, ubo2014_phis, 10, kind, allocator, out, err);
    case BTF_SAMPLING_CUSTOM:
        break;
    }
    return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                     "a custom sampling is built from angles or vectors, not by kind");
}

btf_result btf_sampling_from_angles(const float *theta_phi_deg, int count,
                                    const btf_allocator *allocator, btf_sampling *out,
                                    btf_error *err) {
    memset(out, 0, sizeof *out);
    for (int i = 0; i < count; i++) {
        float t = theta_phi_deg[2 * i], p = theta_phi_deg[2 * i + 1];
        if (!isfinite(t) || !isfinite(p) || t < 0.0f || t > 180.0f)
            return btf__fail(err, BTF_ERROR_BAD_VALUE,
                             "direction %d: theta %g, phi %g is not a valid direction", i, t, p);
    }
    btf_result res = alloc_dirs(count, allocator, out, err);
    if (res != BTF_OK)
        return res;
    for (int i = 0; i < count; i++)
        out->dirs[i] = btf_direction_from_angles(theta_phi_deg[2 * i], theta_phi_deg[2 * i + 1]);
    return BTF_OK;
}

btf_result btf_sampling_from_vectors(const float *xyz, int count, const btf_allocator *allocator,
                                     btf_sampling *out, btf_error *err) {
    memset(out, 0, sizeof *out);
    btf_result res = alloc_dirs(count, allocator, out, err);
    if (res != BTF_OK)
        return res;
    for (int i = 0; i < count; i++) {
        res = btf_direction_from_vector(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2], &out->dirs[i],
                                        err);
        if (res != BTF_OK) {
            btf_sampling_free(out);
            return res;
        }
    }
    return BTF_OK;
}

void btf_sampling_free(btf_sampling *sampling) {
    if (!sampling)
        return;
    btf__free(&sampling->allocator, sampling->dirs);
    memset(sampling, 0, sizeof *sampling);
}

int btf_sampling_find(const btf_sampling *sampling, float theta_deg, float phi_deg, float tol_deg) {
    btf_direction q = btf_direction_from_angles(theta_deg, phi_deg);
    int best = -1;
    double best_cos = cos((double)tol_deg * BTF_PI / 180.0) - 1e-9;
    for (int i = 0; i < sampling->count; i++) {
        const btf_direction *d = &sampling->dirs[i];
        double c = (double)d->x * q.x + (double)d->y * q.y + (double)d->z * q.z;
        if (c > best_cos) {
            best_cos = c;
            best = i;
        }
    }
    return best;
}
