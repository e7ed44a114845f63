/* Internals of the synthetic BTF generator (synth*.c). Not installed. */
#ifndef BTF_SYNTH_INTERNAL_H
#define BTF_SYNTH_INTERNAL_H

#include "btf/btf_synth.h"
#include "core/internal.h"

#include <stdint.h>

/* Grid cells per output texel: the height field is sampled finer than the
 * output so that ray marching resolves features below one texel. */
#define BTF__SYNTH_CELLS_PER_TEXEL 2
/* View rays per output texel (a 2x2 grid), averaged: anti-aliases edges and
 * shadow boundaries. */
#define BTF__SYNTH_SUBSAMPLES 2

/* One surface point of the periodic material, in tile coordinates. */
typedef struct btf__synth_point {
    float height;     /* in tile units (the tile is 1 x 1) */
    float albedo[3];  /* diffuse reflectance */
    float f0[3];      /* specular reflectance at normal incidence */
    float alpha_t;    /* GGX roughness along the fibre tangent */
    float alpha_b;    /* GGX roughness across it */
    float tangent[2]; /* unit fibre direction in the surface plane */
    float sheen;      /* asperity scattering of loose fibres (fuzz), times albedo */
    float fuzz;       /* optical depth of the loose-fibre layer above the surface */
} btf__synth_point;

/* The sampled surface: m x m cells covering one tile, cell (i, j) centred at
 * tile coordinates ((i + 0.5)/m, (j + 0.5)/m), +j along the surface's +y. */
typedef struct btf__synth_grid {
    int m;
    float *height; /* m*m, in cell units (so slopes are resolution independent) */
    float *normal; /* m*m*3 */
    float *shade;  /* m*m*BTF__SYNTH_SHADE_FLOATS: albedo, f0, alpha_t, alpha_b, tx, ty,
                    sheen, fuzz */
    float hmin, hmax, href;
} btf__synth_grid;

#define BTF__SYNTH_SHADE_FLOATS 12

/* Per texel of the lafortune material: rho[3], lobe theta, lobe phi (radians),
 * exponent n, grazing flag. */
#define BTF__SYNTH_LAF_FLOATS 7

struct btf_synth {
    btf_synth_material material;
    int size;
    btf_sampling_kind sampling;
    uint64_t seed;
    btf_image_format format;
    int threads;
    float noise;
    btf_allocator allocator; /* copy of the create info's (zero: malloc) */
    void (*progress)(void *user, double fraction);
    void *progress_user;
    btf__synth_grid grid; /* height-field materials */
    float *laf;           /* lafortune: size*size*BTF__SYNTH_LAF_FLOATS */
};

/* Counter-based hashing: a pure function of its inputs. */
uint64_t btf__synth_hash(uint64_t seed, uint64_t a, uint64_t b, uint64_t c);
float btf__synth_u01(uint64_t h);   /* [0, 1) */
float btf__synth_gauss(uint64_t h); /* standard normal */

/* Evaluates the material at tile coordinates (u, v) in [0, 1). */
void btf__synth_material_point(btf_synth_material material, uint64_t seed, float u, float v,
                               btf__synth_point *out);
/* Fills synth->grid or synth->laf. */
btf_result btf__synth_build(btf_synth *synth, btf_error *err);

/* One lobe's parameters of texel t, channel c, seen from view (unit). */
void btf__synth_laf_params(const btf_synth *synth, int t, int c, const float view[3], float out[5]);

/* Per-view cache of the view rays' hit points, for rows [y0, y1). */
typedef struct btf__synth_hit {
    float p[3]; /* hit point, cell units */
    float n[3]; /* shading normal */
    float t[3]; /* fibre tangent, orthogonal to n */
    float b[3]; /* n x t */
    float albedo[3];
    float f0[3];
    float alpha_t, alpha_b;
    float sheen;
    float fuzz_v; /* transmittance of the fuzz layer towards the view */
    float fuzz;
    float lambda_v; /* Smith Lambda of the view direction */
    float nv;
    float ambient; /* occlusion factor of the bounce light */
} btf__synth_hit;

/* hits must hold (y1 - y0) * size * SUBSAMPLES^2 entries. */
void btf__synth_trace_view(const btf_synth *synth, const float view[3], unsigned flags, int y0,
                           int y1, btf__synth_hit *hits);
/* Visibility of the lamp in direction light from each grid cell, rows
 * [j0, j1) of the m x m map (65535 = fully lit). Shadows depend on the
 * surface point and the light only, so a dataset computes each light's map
 * once and shares it between all views. */
void btf__synth_shadow_map(const btf_synth *synth, const float light[3], unsigned flags, int j0,
                           int j1, uint16_t *map);
/* Shades rows [y0, y1) into rgb (full image rows, indexed from y0). */
void btf__synth_shade(const btf_synth *synth, const float view[3], const float light[3], int y0,
                      int y1, const btf__synth_hit *hits, const uint16_t *vis_map, float *rgb);
/* lafortune: the parameters of rows [y0, y1) seen from view, 15 floats a
 * texel (3 channels x rho, dx, dy, dz, n), then the image rows from them. */
void btf__synth_laf_view(const btf_synth *synth, const float view[3], int y0, int y1,
                         float *params);
void btf__synth_shade_lafortune(const btf_synth *synth, const float view[3], const float light[3],
                                unsigned flags, int y0, int y1, const float *params, float *rgb);

#endif /* BTF_SYNTH_INTERNAL_H */
