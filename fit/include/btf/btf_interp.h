/* btfkit: interpolation over measured directions (views or lights).
 *
 * A direction u = (ux, uy, uz) of the upper hemisphere (unit, uz >= 0, surface
 * frame of btf_sampling.h) is projected to the parabolic disc
 *     p = (ux / (1 + uz), uy / (1 + uz)),   |p| <= 1, |p| = 1 at the horizon.
 * The measured directions are triangulated there (Delaunay), together with a
 * ring of "horizon" vertices at |p| = 1 that carry no data: their weight is
 * dropped, so interpolated values fade linearly to zero between the outermost
 * measured ring and the horizon. A query returns the corners of the enclosing
 * triangle and their barycentric weights:
 *   - inside the convex hull of the measured directions the weights sum to 1;
 *   - between the measured directions and the horizon they sum to < 1, and
 *     to 0 at the horizon (|p| = 1) itself;
 *   - at a measured direction the weight is exactly 1 on that direction;
 *   - below the horizon (uz < 0) nothing contributes.
 * Points of the disc outside the triangulated polygon (the thin slivers
 * between the horizon polygon and the circle) take the weights of the
 * nearest point of the polygon's boundary, i.e. zero or nearly so.
 *
 * Measured directions below the horizon (z < 0) are not triangulated and never
 * get weight; of directions that coincide (|dp| < 1e-5) the first one is used.
 * A horizon vertex closer than a tenth of the ring spacing to a measured
 * direction is left out (the measured one then bounds the disc there).
 * Triangulation costs O(n^2): meant for samplings of up to a few thousand.
 *
 * ---- The lookup table, as the shader reads it ----------------------------
 * A btf_interp_table of size N covers the square [-1,1]^2 of the parabolic
 * plane with N x N texels; texel (i, j) (column i along p.x, row j along p.y,
 * row 0 at p.y = -1) holds the exact query at its centre
 *     p_c = (-1 + (2*i + 1) / N, -1 + (2*j + 1) / N)
 * (texel centres outside the unit disc hold zero weights). Entry e = j*N + i
 * has 4 slots, so that it uploads as one RGBA16_UINT and one RGBA32_SFLOAT
 * texel:
 *     index[4*e + k], weight[4*e + k]   k = 0,1,2; slot 3 is 0 (padding)
 * The three corners are sorted by decreasing weight, so corner 0 is the
 * nearest measured direction ("nearest" specialisations read only corner 0),
 * and zero-weight corners come last with index 0 (a valid index, so a fetch
 * the shader does not skip stays in bounds). The lookup is nearest, never
 * filtered (indices cannot be interpolated):
 *
 *     if (!(u.z > 0.0)) -> no contribution (at and below the horizon)
 *     vec2  p  = u.xy / (1.0 + u.z);
 *     ivec2 ij = clamp(ivec2(floor((p + 1.0) * (0.5 * float(N)))), 0, N - 1);
 *     uvec4 idx = texelFetch(index_tex, ij, 0);
 *     vec4  w   = texelFetch(weight_tex, ij, 0);   // w.x >= w.y >= w.z >= 0
 *
 * btf_interp_table_lookup() is this function on the CPU, and the reference
 * evaluator (btf_reference.h) uses it, so CPU and GPU pick the same texel
 * except where a direction falls within rounding of a texel edge.
 *
 * Accuracy of the table against the exact query: L1 distance between the two
 * weight vectors over the measured directions (2 = completely different),
 * on a 600x600 grid of the disc (tests/test_interp.c prints and bounds it on
 * a 400x400 grid, which finds maxima up to 10% lower).
 * Nearest lookup is piecewise constant, so the error is the barycentric
 * gradient times the distance to the texel centre and halves with each
 * doubling of N:
 *                    N = 64          128            256
 *     UBO2003  max   0.41           0.20           0.10
 *              mean  0.109          0.055          0.028
 *     UBO2014  max   0.86           0.42           0.22
 *              mean  0.156          0.079          0.040
 * The barycentric gradient is 1 / altitude: the error is largest where the
 * triangles are smallest. */
#ifndef BTF_INTERP_H
#define BTF_INTERP_H

#include "btf_common.h"
#include "btf_sampling.h"
#include "btf_limits.h"

#ifdef __cplusplus
extern "C" {
#endif

#define BTF_INTERP_DEFAULT_HORIZON 36  /* horizon vertices, 10 deg apart */
#define BTF_INTERP_DEFAULT_TABLE   128 /* N of the lookup tables */
#define BTF_INTERP_MAX_TABLE       4096
#define BTF_INTERP_MAX_DIRECTIONS  BTF_MAX_DIRECTIONS /* 65535: indices are stored as uint16 */

/* Delaunay triangulation of a sampling (plus horizon ring) on the parabolic
 * disc. Plain data, read-only after creation. */
typedef struct btf_triangulation {
    int n_measured;  /* directions of the sampling: indices 0..n_measured-1 */
    int n_vertices;  /* triangulated vertices (measured in use + horizon) */
    double *px, *py; /* n_vertices parabolic coordinates */
    int *source;     /* n_vertices: index into the sampling, -1 for a horizon vertex */
    int n_triangles;
    int *triangles;          /* 3 vertex indices per triangle, counter-clockwise */
    btf_allocator allocator; /* copy of the create info's (zero: malloc) */
} btf_triangulation;

typedef struct btf_triangulation_create_info {
    const btf_sampling *sampling; /* at least one direction with z >= 0 */
    int horizon_count;            /* vertices on the horizon ring, 0: default; >= 8 */
    const btf_allocator *allocator;
} btf_triangulation_create_info;

btf_result btf_triangulation_create(const btf_triangulation_create_info *info,
                                    btf_triangulation *out, btf_error *err);
void btf_triangulation_free(btf_triangulation *tri);

/* Exact query. Writes 3 indices into the sampling (or -1) and 3 weights
 * (0 where the index is -1), sorted by decreasing weight; returns how many
 * corners have a non-zero weight (0 below the horizon or for a non-finite u).
 * u need not be normalised. */
int btf_triangulation_query(const btf_triangulation *tri, float ux, float uy, float uz,
                            int index[3], float weight[3]);

/* One N x N table, layout as described above. */
typedef struct btf_interp_table {
    int size;                /* N */
    int n_measured;          /* directions indexed */
    uint16_t *index;         /* 4*N*N */
    float *weight;           /* 4*N*N */
    btf_allocator allocator; /* copy of the triangulation's, for btf_interp_table_free */
} btf_interp_table;

/* The table lookup exactly as the shader does it: same outputs as
 * btf_triangulation_query but read from the nearest texel (index -1 where the
 * table's weight is 0). */
int btf_interp_table_lookup(const btf_interp_table *table, float ux, float uy, float uz,
                            int index[3], float weight[3]);

/* ---- Exact alternative: triangle walk ------------------------------------
 * The nearest table above is piecewise constant (errors in the figures
 * above). A walk gives the exact barycentrics for about the same cost: a
 * small N x N grid (same addressing as the table) holds the triangle at each
 * texel centre, and per triangle a record holds its barycentric coordinates
 * as affine functions of p and its neighbours. From the texel's triangle the
 * walk crosses the edge opposite the most negative coordinate until none is
 * negative (at most BTF_INTERP_WALK_MAX steps; max_steps says how many a
 * dense test at creation needed: 3 on UBO2003 and 4 on UBO2014 at N = 32,
 * where a texel holds a vertex and the walk goes round it; most queries make
 * none). The start grid can be small: 32 x 32 is exact.
 * In GLSL, with float arithmetic exactly as btf_interp_walk_lookup():
 *
 *     if (!(u.z > 0.0)) -> no contribution
 *     vec2 p = u.xy / (1.0 + u.z);
 *     ivec2 ij = clamp(ivec2(floor((p + 1.0) * (0.5 * float(N)))), 0, N - 1);
 *     int t = int(texelFetch(start_tex, ij, 0).r);                   // R16_UINT
 *     vec3 l;
 *     for (int s = 0; s <= WALK_MAX; s++) {
 *         l = vec3(dot(affine[3*t+0].xyz, vec3(p, 1.0)),             // std430 vec4s
 *                  dot(affine[3*t+1].xyz, vec3(p, 1.0)),
 *                  dot(affine[3*t+2].xyz, vec3(p, 1.0)));
 *         int k = l.x <= l.y ? (l.x <= l.z ? 0 : 2) : (l.y <= l.z ? 1 : 2);
 *         if (s == WALK_MAX || l[k] >= 0.0) break;
 *         int n = links[2*t+1][k];                                   // ivec4s
 *         if (n < 0) break;                                          // outside the hull
 *         t = n;
 *     }
 *     l = max(l, 0.0); l /= (l.x + l.y + l.z);       // sum > 0 always holds
 *     corners links[2*t][k] (-1: horizon vertex, weight dropped), weights l[k]
 *
 * dot() is written out as a*p.x + b*p.y + c in that order on the CPU. The
 * result equals btf_triangulation_query to float rounding (max L1 1.6e-6 on
 * UBO2003, 2.8e-6 on UBO2014), so a shader using the walk is compared with
 * the reference evaluator's BTF_REFERENCE_WALK. */
/* BTF_INTERP_WALK_MAX: btf_limits.h */
#define BTF_INTERP_DEFAULT_WALK 32 /* N of the start grid */

typedef struct btf_interp_walk {
    int size;       /* N of the start grid */
    int n_measured; /* directions indexed */
    int n_triangles;
    int max_steps;           /* most crossings a dense test grid needed at creation */
    uint16_t *start;         /* N*N triangle ids, entry j*N + i */
    float *affine;           /* 12 per triangle: (a_k, b_k, c_k, 0) k = 0..2,
                              * lambda_k = a_k * p.x + b_k * p.y + c_k */
    int32_t *links;          /* 8 per triangle: corners (sampling index, -1 horizon), 0,
                              * then neighbour across the edge opposite corner k (-1: hull), 0 */
    btf_allocator allocator; /* copy of the triangulation's, for btf_interp_walk_free */
} btf_interp_walk;

btf_result btf_interp_walk_create(const btf_triangulation *tri, int size, btf_interp_walk *walk,
                                  btf_error *err);
void btf_interp_walk_free(btf_interp_walk *walk);
/* The walk as the shader does it; outputs as btf_triangulation_query
 * (sorted by decreasing weight, -1 / 0 for no corner). */
int btf_interp_walk_lookup(const btf_interp_walk *walk, float ux, float uy, float uz, int index[3],
                           float weight[3]);

/* The view and light tables of a material, with the triangulations they were
 * computed from. */
typedef struct btf_interp_tables {
    int size;
    btf_triangulation view_tri, light_tri;
    btf_interp_table view, light;
    btf_interp_walk view_walk, light_walk;
    btf_allocator allocator; /* copy of the create info's (zero: malloc) */
} btf_interp_tables;

typedef struct btf_interp_tables_create_info {
    const btf_sampling *views; /* at most BTF_INTERP_MAX_DIRECTIONS each */
    const btf_sampling *lights;
    int size;          /* N, 0: BTF_INTERP_DEFAULT_TABLE; 2..BTF_INTERP_MAX_TABLE */
    int horizon_count; /* 0: BTF_INTERP_DEFAULT_HORIZON */
    int walk_size;     /* N of the walk's start grids, 0: BTF_INTERP_DEFAULT_WALK */
    const btf_allocator *allocator;
} btf_interp_tables_create_info;

btf_result btf_interp_tables_create(const btf_interp_tables_create_info *info,
                                    btf_interp_tables *out, btf_error *err);
void btf_interp_tables_free(btf_interp_tables *tables);

/* Fills one table from a triangulation (used by btf_interp_tables_create;
 * exposed for tools that need a single table). `table` is allocated with the
 * triangulation's allocator and released by btf_interp_table_free. */
btf_result btf_interp_table_create(const btf_triangulation *tri, int size, btf_interp_table *table,
                                   btf_error *err);
void btf_interp_table_free(btf_interp_table *table);

#ifdef __cplusplus
}
#endif

#endif /* BTF_INTERP_H */
