/* Interpolation over measured directions: Bowyer-Watson Delaunay
 * triangulation on the parabolic disc, exact barycentric queries, and the
 * nearest-texel lookup tables the shader reads (layout in btf_interp.h). */
#include "btf/btf_interp.h"
#include "core/internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define INTERP_PI 3.14159265358979323846
/* Measured directions closer than this on the disc are one vertex. */
#define DUPLICATE_EPS 1e-5
/* A horizon vertex this close to a measured one (fraction of the ring
 * spacing) would make a sliver triangle: the measured direction takes its place. */
#define HORIZON_CLEARANCE 0.1
/* The super-triangle must be far enough that its removal leaves the convex
 * hull; queries outside whatever hull remains fall back to the nearest edge. */
#define SUPER_RADIUS 1.0e3
#define MAX_HORIZON  4096

/* Normalises in double, then projects; queries and vertices share this code
 * so a query at a measured direction lands bit-exactly on its vertex. */
static int project(double x, double y, double z, double *px, double *py) {
    if (!isfinite(x) || !isfinite(y) || !isfinite(z))
        return 0;
    double len = sqrt(x * x + y * y + z * z);
    if (!(len > 0.0) || !isfinite(len))
        return 0;
    x /= len;
    y /= len;
    z /= len;
    if (z < 0.0)
        return 0;
    *px = x / (1.0 + z);
    *py = y / (1.0 + z);
    return 1;
}

static double orient(double ax, double ay, double bx, double by, double cx, double cy) {
    return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax);
}

/* > 0 when p lies inside the circumcircle of the counter-clockwise a, b, c. */
static double incircle(const double *x, const double *y, const int *t, double px, double py) {
    double adx = x[t[0]] - px, ady = y[t[0]] - py;
    double bdx = x[t[1]] - px, bdy = y[t[1]] - py;
    double cdx = x[t[2]] - px, cdy = y[t[2]] - py;
    double al = adx * adx + ady * ady, bl = bdx * bdx + bdy * bdy, cl = cdx * cdx + cdy * cdy;
    return al * (bdx * cdy - bdy * cdx) - bl * (adx * cdy - ady * cdx) +
           cl * (adx * bdy - ady * bdx);
}

/* Working state of one Bowyer-Watson run. Triangles are kept compact: the
 * cavity is removed and the new fan appended after each insertion. */
typedef struct dt_work {
    double *x, *y;
    int *tri; /* 3 per triangle */
    int n_tri, cap_tri;
    int *cavity; /* triangle indices */
    int n_cav;
    char *in_cav; /* per triangle */
    int *edges;   /* boundary edges, 2 per edge */
    int n_edges;
} dt_work;

/* The triangle holding the directed edge (b, a), i.e. the neighbour across
 * (a, b); -1 on the outer boundary. */
static int neighbour(const dt_work *w, int a, int b) {
    for (int t = 0; t < w->n_tri; t++) {
        const int *v = &w->tri[3 * t];
        for (int e = 0; e < 3; e++)
            if (v[e] == b && v[(e + 1) % 3] == a)
                return t;
    }
    return -1;
}

static void cavity_add(dt_work *w, int t) {
    w->in_cav[t] = 1;
    w->cavity[w->n_cav++] = t;
}

/* Inserts vertex p. The cavity grows by adjacency only (so it stays
 * connected), and any boundary edge p does not strictly see is pushed into
 * the cavity too: both keep co-circular rings and rounding from producing
 * overlapping or flat triangles. */
static void dt_insert(dt_work *w, int p) {
    double px = w->x[p], py = w->y[p];
    int seed = -1;
    double best = -INFINITY;
    for (int t = 0; t < w->n_tri; t++) {
        const int *v = &w->tri[3 * t];
        double m = INFINITY;
        for (int e = 0; e < 3; e++) {
            int a = v[e], b = v[(e + 1) % 3];
            double o = orient(w->x[a], w->y[a], w->x[b], w->y[b], px, py);
            if (o < m)
                m = o;
        }
        if (m > best) {
            best = m;
            seed = t;
        }
    }
    w->n_cav = 0;
    cavity_add(w, seed);
    for (int i = 0; i < w->n_cav; i++) {
        int t = w->cavity[i];
        for (int e = 0; e < 3; e++) {
            int a = w->tri[3 * t + e], b = w->tri[3 * t + (e + 1) % 3];
            int n = neighbour(w, a, b);
            if (n >= 0 && !w->in_cav[n] && incircle(w->x, w->y, &w->tri[3 * n], px, py) > 0.0)
                cavity_add(w, n);
        }
    }
    for (;;) {
        int grown = 0;
        w->n_edges = 0;
        for (int i = 0; i < w->n_cav && !grown; i++) {
            int t = w->cavity[i];
            for (int e = 0; e < 3; e++) {
                int a = w->tri[3 * t + e], b = w->tri[3 * t + (e + 1) % 3];
                int n = neighbour(w, a, b);
                if (n >= 0 && w->in_cav[n])
                    continue;
                if (n >= 0 && !(orient(w->x[a], w->y[a], w->x[b], w->y[b], px, py) > 0.0)) {
                    cavity_add(w, n);
                    grown = 1;
                    break;
                }
                w->edges[2 * w->n_edges] = a;
                w->edges[2 * w->n_edges + 1] = b;
                w->n_edges++;
            }
        }
        if (!grown)
            break;
    }
    int out = 0;
    for (int t = 0; t < w->n_tri; t++) {
        if (w->in_cav[t])
            continue;
        memmove(&w->tri[3 * out], &w->tri[3 * t], 3 * sizeof(int));
        out++;
    }
    for (int i = 0; i < w->n_edges; i++) {
        w->tri[3 * out] = w->edges[2 * i];
        w->tri[3 * out + 1] = w->edges[2 * i + 1];
        w->tri[3 * out + 2] = p;
        out++;
    }
    w->n_tri = out;
    memset(w->in_cav, 0, (size_t)w->cap_tri);
}

void btf_triangulation_free(btf_triangulation *tri) {
    if (!tri)
        return;
    const btf_allocator *a = &tri->allocator;
    btf__free(a, tri->px);
    btf__free(a, tri->py);
    btf__free(a, tri->source);
    btf__free(a, tri->triangles);
    memset(tri, 0, sizeof(*tri));
}

btf_result btf_triangulation_create(const btf_triangulation_create_info *info,
                                    btf_triangulation *out, btf_error *err) {
    if (out)
        memset(out, 0, sizeof(*out));
    if (!info || !out)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_triangulation_create: info and out must not be NULL");
    const btf_sampling *s = info->sampling;
    if (!s || s->count <= 0 || !s->dirs)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_triangulation_create: the sampling has no directions");
    if (s->count > BTF_INTERP_MAX_DIRECTIONS)
        return btf__fail(err, BTF_ERROR_LIMIT,
                         "btf_triangulation_create: %d directions, at most %d are indexable",
                         s->count, BTF_INTERP_MAX_DIRECTIONS);
    int n_h = info->horizon_count ? info->horizon_count : BTF_INTERP_DEFAULT_HORIZON;
    if (n_h < 8 || n_h > MAX_HORIZON)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_triangulation_create: horizon_count %d is outside 8..%d", n_h,
                         MAX_HORIZON);
    out->allocator = btf__allocator_copy(info->allocator);
    const btf_allocator *al = &out->allocator;
    out->n_measured = s->count;

    int max_v = s->count + n_h + 3;
    int cap_tri = 4 * max_v + 8;
    dt_work w = {0};
    w.cap_tri = cap_tri;
    w.x = btf__calloc(al, (size_t)max_v, sizeof(double));
    w.y = btf__calloc(al, (size_t)max_v, sizeof(double));
    int *source = btf__calloc(al, (size_t)max_v, sizeof(int));
    w.tri = btf__calloc(al, (size_t)cap_tri * 3, sizeof(int));
    w.cavity = btf__calloc(al, (size_t)cap_tri, sizeof(int));
    w.in_cav = btf__calloc(al, (size_t)cap_tri, 1);
    w.edges = btf__calloc(al, (size_t)cap_tri * 6, sizeof(int));
    btf_result res = BTF_OK;
    if (!w.x || !w.y || !source || !w.tri || !w.cavity || !w.in_cav || !w.edges) {
        res = btf__fail(err, BTF_ERROR_OUT_OF_MEMORY,
                        "btf_triangulation_create: out of memory for %d directions", s->count);
        goto done;
    }

    /* Vertices 0..2: the super-triangle; then the measured directions. */
    for (int k = 0; k < 3; k++) {
        double ang = INTERP_PI / 2.0 + 2.0 * INTERP_PI * k / 3.0;
        w.x[k] = SUPER_RADIUS * cos(ang);
        w.y[k] = SUPER_RADIUS * sin(ang);
        source[k] = -2;
    }
    int nv = 3;
    for (int i = 0; i < s->count; i++) {
        double px, py;
        if (!project(s->dirs[i].x, s->dirs[i].y, s->dirs[i].z, &px, &py))
            continue;
        int dup = 0;
        for (int v = 3; v < nv && !dup; v++)
            dup = hypot(w.x[v] - px, w.y[v] - py) < DUPLICATE_EPS;
        if (dup)
            continue;
        w.x[nv] = px;
        w.y[nv] = py;
        source[nv] = i;
        nv++;
    }
    int n_meas = nv - 3;
    if (n_meas == 0) {
        res = btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                        "btf_triangulation_create: no direction of the sampling lies on or "
                        "above the horizon");
        goto done;
    }
    double clearance = HORIZON_CLEARANCE * 2.0 * INTERP_PI / n_h;
    for (int k = 0; k < n_h; k++) {
        double ang = 2.0 * INTERP_PI * k / n_h;
        double hx = cos(ang), hy = sin(ang);
        int near = 0;
        for (int v = 3; v < 3 + n_meas && !near; v++)
            near = hypot(w.x[v] - hx, w.y[v] - hy) < clearance;
        if (near)
            continue;
        w.x[nv] = hx;
        w.y[nv] = hy;
        source[nv] = -1;
        nv++;
    }

    w.tri[0] = 0;
    w.tri[1] = 1;
    w.tri[2] = 2;
    w.n_tri = 1;
    for (int v = 3; v < nv; v++)
        dt_insert(&w, v);

    /* Drop the super-triangle's fans and renumber vertices without it. */
    int n_keep = 0;
    for (int t = 0; t < w.n_tri; t++) {
        const int *v = &w.tri[3 * t];
        if (v[0] < 3 || v[1] < 3 || v[2] < 3)
            continue;
        for (int e = 0; e < 3; e++)
            w.tri[3 * n_keep + e] = v[e] - 3;
        n_keep++;
    }
    out->n_vertices = nv - 3;
    out->n_triangles = n_keep;
    out->px = btf__calloc(al, (size_t)out->n_vertices, sizeof(double));
    out->py = btf__calloc(al, (size_t)out->n_vertices, sizeof(double));
    out->source = btf__calloc(al, (size_t)out->n_vertices, sizeof(int));
    out->triangles = btf__calloc(al, (size_t)(n_keep > 0 ? n_keep : 1) * 3, sizeof(int));
    if (!out->px || !out->py || !out->source || !out->triangles) {
        res = btf__fail(err, BTF_ERROR_OUT_OF_MEMORY,
                        "btf_triangulation_create: out of memory for %d directions", s->count);
        goto done;
    }
    memcpy(out->px, w.x + 3, (size_t)out->n_vertices * sizeof(double));
    memcpy(out->py, w.y + 3, (size_t)out->n_vertices * sizeof(double));
    memcpy(out->source, source + 3, (size_t)out->n_vertices * sizeof(int));
    memcpy(out->triangles, w.tri, (size_t)n_keep * 3 * sizeof(int));
    if (n_keep == 0)
        res = btf__fail(err, BTF_ERROR_NUMERIC,
                        "btf_triangulation_create: the directions produced no triangle");

done:
    btf__free(al, w.x);
    btf__free(al, w.y);
    btf__free(al, source);
    btf__free(al, w.tri);
    btf__free(al, w.cavity);
    btf__free(al, w.in_cav);
    btf__free(al, w.edges);
    if (res != BTF_OK)
        btf_triangulation_free(out);
    return res;
}

/* Drops horizon corners, sorts by decreasing weight, and marks zero-weight
 * corners with index -1. */
static int finish(const btf_triangulation *tri, const int vert[3], const double lam[3],
                  int index[3], float weight[3]) {
    int n = 0;
    for (int k = 0; k < 3; k++) {
        int src = tri->source[vert[k]];
        float wk = (float)lam[k];
        if (src >= 0 && wk > 0.0f) {
            index[n] = src;
            weight[n] = wk;
            n++;
        }
    }
    for (int k = n; k < 3; k++) {
        index[k] = -1;
        weight[k] = 0.0f;
    }
    for (int i = 1; i < n; i++)
        for (int j = i; j > 0 && weight[j] > weight[j - 1]; j--) {
            float tw = weight[j];
            weight[j] = weight[j - 1];
            weight[j - 1] = tw;
            int ti = index[j];
            index[j] = index[j - 1];
            index[j - 1] = ti;
        }
    return n;
}

static int zero_result(int index[3], float weight[3]) {
    for (int k = 0; k < 3; k++) {
        index[k] = -1;
        weight[k] = 0.0f;
    }
    return 0;
}

static int query_point(const btf_triangulation *tri, double px, double py, int index[3],
                       float weight[3]) {
    const double *x = tri->px, *y = tri->py;
    int best_t = -1;
    double best_m = -INFINITY, best_lam[3] = {0, 0, 0};
    for (int t = 0; t < tri->n_triangles; t++) {
        const int *v = &tri->triangles[3 * t];
        double ax = x[v[0]], ay = y[v[0]];
        double det = orient(ax, ay, x[v[1]], y[v[1]], x[v[2]], y[v[2]]);
        if (!(det > 0.0))
            continue;
        /* Written so that p equal to a corner gives exactly 1 and 0, 0. */
        double l1 = ((px - ax) * (y[v[2]] - ay) - (py - ay) * (x[v[2]] - ax)) / det;
        double l2 = ((x[v[1]] - ax) * (py - ay) - (y[v[1]] - ay) * (px - ax)) / det;
        double l0 = 1.0 - l1 - l2;
        double m = fmin(l0, fmin(l1, l2));
        if (m > best_m) {
            best_m = m;
            best_t = t;
            best_lam[0] = l0;
            best_lam[1] = l1;
            best_lam[2] = l2;
        }
        if (m >= 0.0)
            break;
    }
    if (best_t >= 0 && best_m >= -1e-12) {
        double sum = 0.0;
        for (int k = 0; k < 3; k++) {
            if (best_lam[k] < 0.0)
                best_lam[k] = 0.0;
            sum += best_lam[k];
        }
        for (int k = 0; k < 3; k++)
            best_lam[k] /= sum;
        return finish(tri, &tri->triangles[3 * best_t], best_lam, index, weight);
    }
    /* Outside the triangulated polygon: the nearest point of its boundary,
     * which lies on the nearest of all edges. */
    double best_d = INFINITY;
    int vert[3] = {0, 0, 0};
    double lam[3] = {0, 0, 0};
    for (int t = 0; t < tri->n_triangles; t++) {
        const int *v = &tri->triangles[3 * t];
        for (int e = 0; e < 3; e++) {
            int a = v[e], b = v[(e + 1) % 3];
            double ex = x[b] - x[a], ey = y[b] - y[a];
            double len2 = ex * ex + ey * ey;
            double s = len2 > 0.0 ? ((px - x[a]) * ex + (py - y[a]) * ey) / len2 : 0.0;
            s = s < 0.0 ? 0.0 : (s > 1.0 ? 1.0 : s);
            double dx = x[a] + s * ex - px, dy = y[a] + s * ey - py;
            double d = dx * dx + dy * dy;
            if (d < best_d) {
                best_d = d;
                vert[0] = a;
                vert[1] = b;
                vert[2] = v[(e + 2) % 3];
                lam[0] = 1.0 - s;
                lam[1] = s;
                lam[2] = 0.0;
            }
        }
    }
    if (!isfinite(best_d))
        return zero_result(index, weight);
    return finish(tri, vert, lam, index, weight);
}

int btf_triangulation_query(const btf_triangulation *tri, float ux, float uy, float uz,
                            int index[3], float weight[3]) {
    double px, py;
    if (!tri || !tri->triangles || !project(ux, uy, uz, &px, &py))
        return zero_result(index, weight);
    return query_point(tri, px, py, index, weight);
}

void btf_interp_table_free(btf_interp_table *table) {
    if (!table)
        return;
    btf__free(&table->allocator, table->index);
    btf__free(&table->allocator, table->weight);
    memset(table, 0, sizeof(*table));
}

btf_result btf_interp_table_create(const btf_triangulation *tri, int size, btf_interp_table *table,
                                   btf_error *err) {
    if (table)
        memset(table, 0, sizeof(*table));
    if (!tri || !table || !tri->triangles)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_interp_table_create: triangulation and table must not be NULL");
    if (size < 2 || size > BTF_INTERP_MAX_TABLE)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_interp_table_create: size %d is outside 2..%d", size,
                         BTF_INTERP_MAX_TABLE);
    if (tri->n_measured > BTF_INTERP_MAX_DIRECTIONS)
        return btf__fail(err, BTF_ERROR_LIMIT,
                         "btf_interp_table_create: %d directions do not fit 16-bit indices",
                         tri->n_measured);
    size_t n = (size_t)size * (size_t)size * 4;
    table->allocator = tri->allocator;
    table->index = btf__calloc(&table->allocator, n, sizeof(uint16_t));
    table->weight = btf__calloc(&table->allocator, n, sizeof(float));
    if (!table->index || !table->weight) {
        btf_interp_table_free(table);
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY,
                         "btf_interp_table_create: out of memory for a %dx%d table", size, size);
    }
    table->size = size;
    table->n_measured = tri->n_measured;
    for (int j = 0; j < size; j++) {
        double py = -1.0 + (2.0 * j + 1.0) / size;
        for (int i = 0; i < size; i++) {
            double px = -1.0 + (2.0 * i + 1.0) / size;
            size_t e = ((size_t)j * size + i) * 4;
            if (px * px + py * py > 1.0)
                continue; /* below the horizon: calloc left zero weights */
            int idx[3];
            float wt[3];
            query_point(tri, px, py, idx, wt);
            for (int k = 0; k < 3; k++) {
                table->index[e + k] = (uint16_t)(idx[k] >= 0 ? idx[k] : 0);
                table->weight[e + k] = idx[k] >= 0 ? wt[k] : 0.0f;
            }
        }
    }
    return BTF_OK;
}

int btf_interp_table_lookup(const btf_interp_table *table, float ux, float uy, float uz,
                            int index[3], float weight[3]) {
    if (!table || !table->index || !table->weight || !(uz > 0.0f) || !isfinite(ux) ||
        !isfinite(uy) || !isfinite(uz))
        return zero_result(index, weight);
    /* The shader's arithmetic, in float, step by step. */
    int n = table->size;
    float px = ux / (1.0f + uz), py = uy / (1.0f + uz);
    float half_n = 0.5f * (float)n;
    float fi = floorf((px + 1.0f) * half_n), fj = floorf((py + 1.0f) * half_n);
    int i = fi < 0.0f ? 0 : (fi > (float)(n - 1) ? n - 1 : (int)fi);
    int j = fj < 0.0f ? 0 : (fj > (float)(n - 1) ? n - 1 : (int)fj);
    size_t e = ((size_t)j * n + i) * 4;
    int count = 0;
    for (int k = 0; k < 3; k++) {
        float wk = table->weight[e + k];
        if (wk > 0.0f) {
            index[k] = table->index[e + k];
            weight[k] = wk;
            count++;
        } else {
            index[k] = -1;
            weight[k] = 0.0f;
        }
    }
    return count;
}

/* Triangle with the largest smallest barycentric coordinate at p: the one
 * containing p, or the nearest-looking one outside the hull. */
static int locate(const btf_triangulation *tri, double px, double py) {
    const double *x = tri->px, *y = tri->py;
    int best_t = 0;
    double best_m = -INFINITY;
    for (int t = 0; t < tri->n_triangles; t++) {
        const int *v = &tri->triangles[3 * t];
        double ax = x[v[0]], ay = y[v[0]];
        double det = orient(ax, ay, x[v[1]], y[v[1]], x[v[2]], y[v[2]]);
        if (!(det > 0.0))
            continue;
        double l1 = ((px - ax) * (y[v[2]] - ay) - (py - ay) * (x[v[2]] - ax)) / det;
        double l2 = ((x[v[1]] - ax) * (py - ay) - (y[v[1]] - ay) * (px - ax)) / det;
        double m = fmin(1.0 - l1 - l2, fmin(l1, l2));
        if (m > best_m) {
            best_m = m;
            best_t = t;
        }
        if (m >= 0.0)
            break;
    }
    return best_t;
}

typedef struct half_edge {
    int lo, hi;      /* vertex pair, sorted */
    int tri, corner; /* triangle and the corner opposite the edge */
} half_edge;

static int half_edge_cmp(const void *pa, const void *pb) {
    const half_edge *a = pa, *b = pb;
    if (a->lo != b->lo)
        return a->lo < b->lo ? -1 : 1;
    if (a->hi != b->hi)
        return a->hi < b->hi ? -1 : 1;
    return (a->tri > b->tri) - (a->tri < b->tri);
}

/* The walk in float, exactly the GLSL of btf_interp.h. Returns the final
 * triangle, its coordinates in l, and the crossings made in *steps. */
static int walk_run(const btf_interp_walk *w, float px, float py, float l[3], int *steps) {
    int n = w->size;
    float half_n = 0.5f * (float)n;
    float fi = floorf((px + 1.0f) * half_n), fj = floorf((py + 1.0f) * half_n);
    int i = fi < 0.0f ? 0 : (fi > (float)(n - 1) ? n - 1 : (int)fi);
    int j = fj < 0.0f ? 0 : (fj > (float)(n - 1) ? n - 1 : (int)fj);
    int t = w->start[(size_t)j * n + i];
    int s = 0;
    for (;; s++) {
        const float *a = &w->affine[12 * (size_t)t];
        for (int k = 0; k < 3; k++)
            l[k] = a[4 * k] * px + a[4 * k + 1] * py + a[4 * k + 2];
        int k = l[0] <= l[1] ? (l[0] <= l[2] ? 0 : 2) : (l[1] <= l[2] ? 1 : 2);
        if (s == BTF_INTERP_WALK_MAX || l[k] >= 0.0f)
            break;
        int next = w->links[8 * (size_t)t + 4 + k];
        if (next < 0)
            break;
        t = next;
    }
    if (steps)
        *steps = s;
    return t;
}

int btf_interp_walk_lookup(const btf_interp_walk *walk, float ux, float uy, float uz, int index[3],
                           float weight[3]) {
    if (!walk || !walk->start || !walk->affine || !walk->links || !(uz > 0.0f) || !isfinite(ux) ||
        !isfinite(uy) || !isfinite(uz))
        return zero_result(index, weight);
    float px = ux / (1.0f + uz), py = uy / (1.0f + uz);
    float l[3];
    int t = walk_run(walk, px, py, l, NULL);
    float sum = 0.0f;
    for (int k = 0; k < 3; k++) {
        l[k] = l[k] > 0.0f ? l[k] : 0.0f;
        sum += l[k];
    }
    if (!(sum > 0.0f))
        return zero_result(index, weight);
    int n = 0;
    for (int k = 0; k < 3; k++) {
        int src = walk->links[8 * (size_t)t + k];
        float wk = l[k] / sum;
        if (src >= 0 && wk > 0.0f) {
            index[n] = src;
            weight[n] = wk;
            n++;
        }
    }
    for (int k = n; k < 3; k++) {
        index[k] = -1;
        weight[k] = 0.0f;
    }
    for (int i = 1; i < n; i++)
        for (int j = i; j > 0 && weight[j] > weight[j - 1]; j--) {
            float tw = weight[j];
            weight[j] = weight[j - 1];
            weight[j - 1] = tw;
            int ti = index[j];
            index[j] = index[j - 1];
            index[j - 1] = ti;
        }
    return n;
}

void btf_interp_walk_free(btf_interp_walk *walk) {
    if (!walk)
        return;
    btf__free(&walk->allocator, walk->start);
    btf__free(&walk->allocator, walk->affine);
    btf__free(&walk->allocator, walk->links);
    memset(walk, 0, sizeof(*walk));
}

btf_result btf_interp_walk_create(const btf_triangulation *tri, int size, btf_interp_walk *walk,
                                  btf_error *err) {
    if (walk)
        memset(walk, 0, sizeof(*walk));
    if (!tri || !walk || !tri->triangles || tri->n_triangles <= 0)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_interp_walk_create: triangulation and walk must not be NULL");
    if (size < 2 || size > BTF_INTERP_MAX_TABLE)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_interp_walk_create: size %d is outside 2..%d", size,
                         BTF_INTERP_MAX_TABLE);
    int nt = tri->n_triangles;
    if (nt > 65535)
        return btf__fail(err, BTF_ERROR_LIMIT,
                         "btf_interp_walk_create: %d triangles do not fit 16-bit ids", nt);
    walk->allocator = tri->allocator;
    const btf_allocator *al = &walk->allocator;
    walk->start = btf__calloc(al, (size_t)size * (size_t)size, sizeof(uint16_t));
    walk->affine = btf__calloc(al, (size_t)nt * 12, sizeof(float));
    walk->links = btf__calloc(al, (size_t)nt * 8, sizeof(int32_t));
    half_edge *edges = btf__calloc(al, (size_t)nt * 3, sizeof(half_edge));
    if (!walk->start || !walk->affine || !walk->links || !edges) {
        btf__free(al, edges);
        btf_interp_walk_free(walk);
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY,
                         "btf_interp_walk_create: out of memory for %d triangles", nt);
    }
    walk->size = size;
    walk->n_measured = tri->n_measured;
    walk->n_triangles = nt;
    const double *x = tri->px, *y = tri->py;
    for (int t = 0; t < nt; t++) {
        const int *v = &tri->triangles[3 * t];
        double ax = x[v[0]], ay = y[v[0]], bx = x[v[1]], by = y[v[1]], cx = x[v[2]], cy = y[v[2]];
        double det = orient(ax, ay, bx, by, cx, cy);
        /* lambda_1 and lambda_2 of query_point, expanded into a p.x + b p.y + c */
        double a1 = (cy - ay) / det, b1 = -(cx - ax) / det;
        double c1 = (-ax * (cy - ay) + ay * (cx - ax)) / det;
        double a2 = -(by - ay) / det, b2 = (bx - ax) / det;
        double c2 = (-ay * (bx - ax) + ax * (by - ay)) / det;
        double co[3][3] = {{-a1 - a2, -b1 - b2, 1.0 - c1 - c2}, {a1, b1, c1}, {a2, b2, c2}};
        for (int k = 0; k < 3; k++) {
            for (int q = 0; q < 3; q++)
                walk->affine[12 * (size_t)t + 4 * k + q] = (float)co[k][q];
            walk->links[8 * (size_t)t + k] = tri->source[v[k]];
            walk->links[8 * (size_t)t + 4 + k] = -1;
            int p0 = v[(k + 1) % 3], p1 = v[(k + 2) % 3];
            edges[3 * t + k] = (half_edge){p0 < p1 ? p0 : p1, p0 < p1 ? p1 : p0, t, k};
        }
    }
    qsort(edges, (size_t)nt * 3, sizeof(half_edge), half_edge_cmp);
    for (int e = 0; e + 1 < nt * 3; e++) {
        const half_edge *a = &edges[e], *b = &edges[e + 1];
        if (a->lo == b->lo && a->hi == b->hi) {
            walk->links[8 * (size_t)a->tri + 4 + a->corner] = b->tri;
            walk->links[8 * (size_t)b->tri + 4 + b->corner] = a->tri;
        }
    }
    btf__free(al, edges);
    for (int j = 0; j < size; j++)
        for (int i = 0; i < size; i++) {
            /* centres beyond the horizon start from their point on it, where
             * the queries of that texel are */
            double px = -1.0 + (2.0 * i + 1.0) / size, py = -1.0 + (2.0 * j + 1.0) / size;
            double r = hypot(px, py);
            if (r > 1.0) {
                px /= r;
                py /= r;
            }
            walk->start[(size_t)j * size + i] = (uint16_t)locate(tri, px, py);
        }
    /* How far queries actually walk: 5 x 5 points over every texel of the disc. */
    int max_steps = 0;
    for (int j = 0; j < size; j++)
        for (int i = 0; i < size; i++)
            for (int q = 0; q < 25; q++) {
                float px = (float)(-1.0 + (2.0 * i + 0.05 + 0.475 * (q % 5)) / size);
                float py = (float)(-1.0 + (2.0 * j + 0.05 + 0.475 * (q / 5)) / size);
                if (px * px + py * py > 1.0f)
                    continue;
                float l[3];
                int steps;
                walk_run(walk, px, py, l, &steps);
                if (steps > max_steps)
                    max_steps = steps;
            }
    walk->max_steps = max_steps;
    return BTF_OK;
}

void btf_interp_tables_free(btf_interp_tables *tables) {
    if (!tables)
        return;
    btf_interp_table_free(&tables->view);
    btf_interp_table_free(&tables->light);
    btf_interp_walk_free(&tables->view_walk);
    btf_interp_walk_free(&tables->light_walk);
    btf_triangulation_free(&tables->view_tri);
    btf_triangulation_free(&tables->light_tri);
    memset(tables, 0, sizeof(*tables));
}

btf_result btf_interp_tables_create(const btf_interp_tables_create_info *info,
                                    btf_interp_tables *out, btf_error *err) {
    if (out)
        memset(out, 0, sizeof(*out));
    if (!info || !out)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_interp_tables_create: info and out must not be NULL");
    if (!info->views || !info->lights)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "btf_interp_tables_create: both view and light samplings are needed");
    int size = info->size ? info->size : BTF_INTERP_DEFAULT_TABLE;
    out->allocator = btf__allocator_copy(info->allocator);
    out->size = size;
    btf_triangulation_create_info ti = {.sampling = info->views,
                                        .horizon_count = info->horizon_count,
                                        .allocator = info->allocator};
    btf_result res = btf_triangulation_create(&ti, &out->view_tri, err);
    if (res == BTF_OK) {
        ti.sampling = info->lights;
        res = btf_triangulation_create(&ti, &out->light_tri, err);
    }
    if (res == BTF_OK)
        res = btf_interp_table_create(&out->view_tri, size, &out->view, err);
    if (res == BTF_OK)
        res = btf_interp_table_create(&out->light_tri, size, &out->light, err);
    int walk_size = info->walk_size ? info->walk_size : BTF_INTERP_DEFAULT_WALK;
    if (res == BTF_OK)
        res = btf_interp_walk_create(&out->view_tri, walk_size, &out->view_walk, err);
    if (res == BTF_OK)
        res = btf_interp_walk_create(&out->light_tri, walk_size, &out->light_walk, err);
    if (res != BTF_OK)
        btf_interp_tables_free(out);
    return res;
}
