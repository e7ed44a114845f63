/* Interpolation over measured directions: Delaunay validity on the Bonn and
 * random samplings, barycentric weights (sum, sign, exactness, continuity,
 * horizon fade), and the shader's lookup tables against the exact query. */
#include "btf/btf_interp.h"
#include "test_util.h"
#include "test_alloc_count.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define PI 3.14159265358979323846

/* Parabolic point -> unit direction (inverse of x/(1+z), y/(1+z)). */
static void unproject(double px, double py, float u[3]) {
    double r2 = px * px + py * py;
    u[0] = (float)(2.0 * px / (1.0 + r2));
    u[1] = (float)(2.0 * py / (1.0 + r2));
    u[2] = (float)((1.0 - r2) / (1.0 + r2));
}

static uint32_t lcg(uint32_t *s) {
    *s = *s * 1664525u + 1013904223u;
    return *s >> 8;
}
static double rnd(uint32_t *s) {
    return (double)lcg(s) / 16777216.0;
}

/* Dense weight vector over the measured directions of one query. */
static void dense(int n, const int idx[3], const float w[3], double *out) {
    memset(out, 0, (size_t)n * sizeof(double));
    for (int k = 0; k < 3; k++)
        if (idx[k] >= 0)
            out[idx[k]] += w[k];
}

static double l1(int n, const double *a, const double *b) {
    double d = 0.0;
    for (int i = 0; i < n; i++)
        d += fabs(a[i] - b[i]);
    return d;
}

/* Every triangle counter-clockwise and not flat, no vertex strictly inside
 * any circumcircle, the triangles tile the hull (areas add up to the hull's),
 * and Euler's count holds. */
static void check_delaunay(const btf_triangulation *t) {
    const double *x = t->px, *y = t->py;
    assert_true(t->n_triangles > 0);
    double area = 0.0;
    for (int k = 0; k < t->n_triangles; k++) {
        const int *v = &t->triangles[3 * k];
        for (int e = 0; e < 3; e++)
            assert_true(v[e] >= 0 && v[e] < t->n_vertices);
        double ax = x[v[0]], ay = y[v[0]], bx = x[v[1]], by = y[v[1]], cx = x[v[2]], cy = y[v[2]];
        double det = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax);
        double longest =
            fmax(hypot(bx - ax, by - ay), fmax(hypot(cx - bx, cy - by), hypot(ax - cx, ay - cy)));
        assert_true(det / longest > 1e-6); /* the smallest altitude */
        area += 0.5 * det;
        /* circumcentre */
        double d = 2.0 * det;
        double a2 = ax * ax + ay * ay, b2 = bx * bx + by * by, c2 = cx * cx + cy * cy;
        double ux = (a2 * (by - cy) + b2 * (cy - ay) + c2 * (ay - by)) / d;
        double uy = (a2 * (cx - bx) + b2 * (ax - cx) + c2 * (bx - ax)) / d;
        double r = hypot(ax - ux, ay - uy);
        assert_float_equal(hypot(bx - ux, by - uy), r, 1e-9 * (1.0 + r));
        for (int p = 0; p < t->n_vertices; p++) {
            if (p == v[0] || p == v[1] || p == v[2])
                continue;
            assert_true(hypot(x[p] - ux, y[p] - uy) >= r * (1.0 - 1e-9));
        }
    }
    /* hull: boundary edges are those with no reversed twin */
    int boundary = 0;
    double hull_area = 0.0;
    for (int k = 0; k < t->n_triangles; k++) {
        const int *v = &t->triangles[3 * k];
        for (int e = 0; e < 3; e++) {
            int a = v[e], b = v[(e + 1) % 3], twins = 0, same = 0;
            for (int m = 0; m < t->n_triangles; m++)
                for (int f = 0; f < 3; f++) {
                    int c = t->triangles[3 * m + f], dd = t->triangles[3 * m + (f + 1) % 3];
                    twins += c == b && dd == a;
                    same += c == a && dd == b;
                }
            assert_int_equal(same, 1); /* no edge used twice the same way: no overlap */
            assert_true(twins <= 1);
            if (!twins) {
                boundary++;
                hull_area += 0.5 * (x[a] * y[b] - x[b] * y[a]);
            }
        }
    }
    assert_float_equal(area, hull_area, 1e-9);
    assert_int_equal(t->n_triangles, 2 * t->n_vertices - 2 - boundary);
}

static btf_triangulation make_tri(const btf_sampling *s, int horizon) {
    btf_triangulation t;
    btf_error err = {0};
    btf_triangulation_create_info info = {.sampling = s, .horizon_count = horizon};
    btf_result r = btf_triangulation_create(&info, &t, &err);
    if (r != BTF_OK)
        fail_msg("triangulation: %s", err.message);
    return t;
}

static void check_measured_used(const btf_triangulation *t, const btf_sampling *s) {
    for (int i = 0; i < s->count; i++) {
        int found = 0;
        for (int v = 0; v < t->n_vertices; v++)
            found += t->source[v] == i;
        assert_int_equal(found, s->dirs[i].z >= 0.0f ? 1 : 0);
    }
}

static void test_bonn_delaunay(void **state) {
    (void)state;
    btf_sampling_kind kinds[2] = {BTF_SAMPLING_UBO2003, BTF_SAMPLING_UBO2014};
    int counts[2] = {81, 151};
    int horizons[3] = {24, 36, 0};
    for (int k = 0; k < 2; k++) {
        btf_sampling s;
        assert_int_equal(btf_sampling_create(kinds[k], NULL, &s, NULL), BTF_OK);
        assert_int_equal(s.count, counts[k]);
        for (int h = 0; h < 3; h++) {
            btf_triangulation t = make_tri(&s, horizons[h]);
            int nh = horizons[h] ? horizons[h] : BTF_INTERP_DEFAULT_HORIZON;
            assert_int_equal(t.n_measured, counts[k]);
            assert_int_equal(t.n_vertices, counts[k] + nh);
            check_delaunay(&t);
            check_measured_used(&t, &s);
            /* the hull is the horizon polygon */
            double area = 0.0;
            for (int i = 0; i < t.n_triangles; i++) {
                const int *v = &t.triangles[3 * i];
                area += 0.5 * ((t.px[v[1]] - t.px[v[0]]) * (t.py[v[2]] - t.py[v[0]]) -
                               (t.py[v[1]] - t.py[v[0]]) * (t.px[v[2]] - t.px[v[0]]));
            }
            assert_float_equal(area, 0.5 * nh * sin(2.0 * PI / nh), 1e-9);
            btf_triangulation_free(&t);
        }
        btf_sampling_free(&s);
    }
}

/* Random directions, then an RTI-like set: lights in one half-plane, some
 * duplicated, some below the horizon, some not unit length. */
static void test_random_delaunay(void **state) {
    (void)state;
    uint32_t seed = 12345u;
    for (int trial = 0; trial < 20; trial++) {
        int n = 3 + (int)(rnd(&seed) * 190);
        float *xyz = malloc((size_t)n * 3 * sizeof(float));
        for (int i = 0; i < n; i++) {
            double z = rnd(&seed), phi = 2.0 * PI * rnd(&seed), r = sqrt(1.0 - z * z);
            xyz[3 * i] = (float)(r * cos(phi));
            xyz[3 * i + 1] = (float)(r * sin(phi));
            xyz[3 * i + 2] = (float)z;
        }
        btf_sampling s;
        assert_int_equal(btf_sampling_from_vectors(xyz, n, NULL, &s, NULL), BTF_OK);
        btf_triangulation t = make_tri(&s, 0);
        check_delaunay(&t);
        check_measured_used(&t, &s);
        btf_triangulation_free(&t);
        btf_sampling_free(&s);
        free(xyz);
    }

    enum { N = 50 };
    float xyz[3 * N];
    for (int i = 0; i < N; i++) {
        double z = 0.2 + 0.8 * rnd(&seed), phi = PI * rnd(&seed), r = sqrt(1.0 - z * z);
        double len = 0.5 + rnd(&seed);
        xyz[3 * i] = (float)(len * r * cos(phi));
        xyz[3 * i + 1] = (float)(len * r * sin(phi));
        xyz[3 * i + 2] = (float)(len * z);
    }
    memcpy(&xyz[3 * 7], &xyz[3 * 3], 3 * sizeof(float)); /* duplicate of light 3 */
    xyz[3 * 11 + 2] = -0.3f;                             /* below the horizon */
    btf_sampling s;
    assert_int_equal(btf_sampling_from_vectors(xyz, N, NULL, &s, NULL), BTF_OK);
    btf_triangulation t = make_tri(&s, 0);
    check_delaunay(&t);
    assert_int_equal(t.n_vertices, N - 2 + BTF_INTERP_DEFAULT_HORIZON);
    for (int i = 0; i < 2000; i++) {
        float u[3];
        unproject(2.0 * rnd(&seed) - 1.0, 2.0 * rnd(&seed) - 1.0, u);
        int idx[3];
        float w[3];
        btf_triangulation_query(&t, u[0], u[1], u[2], idx, w);
        for (int k = 0; k < 3; k++)
            assert_true(idx[k] != 7 && idx[k] != 11);
    }
    int idx[3];
    float w[3];
    assert_int_equal(btf_triangulation_query(&t, s.dirs[7].x, s.dirs[7].y, s.dirs[7].z, idx, w), 1);
    assert_int_equal(idx[0], 3);
    btf_triangulation_free(&t);
    btf_sampling_free(&s);
}

static void check_weights(const btf_sampling *s, const btf_triangulation *t, double cap_r);

/* Worst cases for the in-circle test: a square grid on the disc (every cell
 * co-circular, long collinear rows) and rings with aligned azimuths (every
 * trapezoid between two rings is cyclic), with and without the zenith. */
static void test_cocircular_delaunay(void **state) {
    (void)state;
    float xyz[3 * 400];
    int n = 0;
    for (int j = -9; j <= 9; j++)
        for (int i = -9; i <= 9; i++) {
            double px = 0.1 * i, py = 0.1 * j, r2 = px * px + py * py;
            if (r2 >= 0.95 * 0.95)
                continue;
            xyz[3 * n] = (float)(2.0 * px / (1.0 + r2));
            xyz[3 * n + 1] = (float)(2.0 * py / (1.0 + r2));
            xyz[3 * n + 2] = (float)((1.0 - r2) / (1.0 + r2));
            n++;
        }
    btf_sampling s;
    assert_int_equal(btf_sampling_from_vectors(xyz, n, NULL, &s, NULL), BTF_OK);
    for (int h = 8; h <= 72; h += 32) {
        btf_triangulation t = make_tri(&s, h);
        check_delaunay(&t);
        check_measured_used(&t, &s);
        check_weights(&s, &t, 0.0);
        btf_triangulation_free(&t);
    }
    btf_sampling_free(&s);

    for (int zenith = 0; zenith < 2; zenith++) {
        float ang[2 * 80];
        int m = 0;
        if (zenith) {
            ang[m++] = 0.0f;
            ang[m++] = 0.0f;
        }
        for (int ring = 1; ring <= 6; ring++)
            for (int a = 0; a < 12; a++) {
                ang[m++] = 14.0f * ring;
                ang[m++] = 30.0f * a;
            }
        assert_int_equal(btf_sampling_from_angles(ang, m / 2, NULL, &s, NULL), BTF_OK);
        btf_triangulation t = make_tri(&s, 24);
        check_delaunay(&t);
        check_measured_used(&t, &s);
        check_weights(&s, &t, zenith ? 0.3 : 0.0);
        btf_triangulation_free(&t);
        btf_sampling_free(&s);
    }

    /* measured directions on the horizon itself: all co-circular with the
     * ring, some replacing ring vertices */
    float ang[2 * 11] = {0.0f, 0.0f};
    for (int a = 1; a <= 10; a++) {
        ang[2 * a] = 90.0f;
        ang[2 * a + 1] = 36.0f * a + (a % 3 == 0 ? 0.0f : 3.7f);
    }
    assert_int_equal(btf_sampling_from_angles(ang, 11, NULL, &s, NULL), BTF_OK);
    btf_triangulation t = make_tri(&s, 0);
    check_delaunay(&t);
    check_measured_used(&t, &s);
    check_weights(&s, &t, 0.0);
    btf_triangulation_free(&t);
    btf_sampling_free(&s);
}

static void check_weights(const btf_sampling *s, const btf_triangulation *t, double cap_r) {
    uint32_t seed = 99u;
    for (int q = 0; q < 20000; q++) {
        double r = sqrt(rnd(&seed)), a = 2.0 * PI * rnd(&seed);
        float u[3];
        unproject(r * cos(a), r * sin(a), u);
        int idx[3];
        float w[3];
        int n = btf_triangulation_query(t, u[0], u[1], u[2], idx, w);
        double sum = 0.0;
        for (int k = 0; k < 3; k++) {
            assert_true(w[k] >= 0.0f);
            assert_true(idx[k] >= -1 && idx[k] < s->count);
            assert_true((idx[k] >= 0) == (w[k] > 0.0f));
            assert_true((k < n) == (w[k] > 0.0f));
            if (k > 0)
                assert_true(w[k] <= w[k - 1]);
            sum += w[k];
        }
        assert_true(sum <= 1.0 + 1e-6);
        if (r < cap_r)
            assert_float_equal(sum, 1.0, 1e-6);
    }
    for (int i = 0; i < s->count; i++) {
        const btf_direction *d = &s->dirs[i];
        int idx[3];
        float w[3];
        assert_int_equal(btf_triangulation_query(t, d->x, d->y, d->z, idx, w), 1);
        assert_int_equal(idx[0], i);
        assert_true(w[0] == 1.0f);
        assert_true(idx[1] == -1 && w[1] == 0.0f && idx[2] == -1 && w[2] == 0.0f);
    }
}

static void test_weights(void **state) {
    (void)state;
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
    btf_triangulation t = make_tri(&s, 0);
    /* inside the 24-gon of the 75 deg ring the measured weights sum to 1 */
    check_weights(&s, &t, tan(75.0 * PI / 360.0) * cos(PI / 24.0) - 1e-9);
    btf_triangulation_free(&t);
    btf_sampling_free(&s);

    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2014, NULL, &s, NULL), BTF_OK);
    t = make_tri(&s, 24);
    check_weights(&s, &t, tan(75.0 * PI / 360.0) * cos(PI / 24.0) - 1e-9);
    btf_triangulation_free(&t);
    btf_sampling_free(&s);
}

/* Across every interior edge the two triangles agree, and along random
 * paths the weights move no faster than the steepest barycentric gradient. */
static void test_continuity(void **state) {
    (void)state;
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
    btf_triangulation t = make_tri(&s, 0);
    double *a = malloc((size_t)s.count * sizeof(double));
    double *b = malloc((size_t)s.count * sizeof(double));
    int edges = 0;
    double max_grad = 0.0;
    for (int k = 0; k < t.n_triangles; k++) {
        const int *v = &t.triangles[3 * k];
        for (int e = 0; e < 3; e++) {
            int p = v[e], q = v[(e + 1) % 3], o = v[(e + 2) % 3];
            double ex = t.px[q] - t.px[p], ey = t.py[q] - t.py[p], len = hypot(ex, ey);
            double det = ex * (t.py[o] - t.py[p]) - ey * (t.px[o] - t.px[p]);
            if (len / det > max_grad)
                max_grad = len / det; /* |grad lambda| = edge length / (2 area) */
            double mx = 0.5 * (t.px[p] + t.px[q]), my = 0.5 * (t.py[p] + t.py[q]);
            double nx = -ey / len, ny = ex / len, h = 1e-7;
            float u[3];
            int ia[3], ib[3];
            float wa[3], wb[3];
            unproject(mx + h * nx, my + h * ny, u);
            btf_triangulation_query(&t, u[0], u[1], u[2], ia, wa);
            unproject(mx - h * nx, my - h * ny, u);
            btf_triangulation_query(&t, u[0], u[1], u[2], ib, wb);
            dense(s.count, ia, wa, a);
            dense(s.count, ib, wb, b);
            assert_true(l1(s.count, a, b) < 1e-4);
            edges++;
        }
    }
    assert_true(edges == 3 * t.n_triangles);
    uint32_t seed = 7u;
    for (int path = 0; path < 50; path++) {
        double x0 = 1.4 * rnd(&seed) - 0.7, y0 = 1.4 * rnd(&seed) - 0.7;
        double dx = 0.6 * rnd(&seed) - 0.3, dy = 0.6 * rnd(&seed) - 0.3;
        int steps = 2000;
        double step = hypot(dx, dy) / steps;
        float u[3];
        int idx[3];
        float w[3];
        unproject(x0, y0, u);
        btf_triangulation_query(&t, u[0], u[1], u[2], idx, w);
        dense(s.count, idx, w, a);
        for (int i = 1; i <= steps; i++) {
            unproject(x0 + dx * i / steps, y0 + dy * i / steps, u);
            btf_triangulation_query(&t, u[0], u[1], u[2], idx, w);
            dense(s.count, idx, w, b);
            /* three weights move, each by at most grad*step (plus float rounding
             * of the direction, about 1e-7 on the disc) */
            assert_true(l1(s.count, a, b) <= 3.0 * max_grad * (step + 4e-7) + 1e-6);
            memcpy(a, b, (size_t)s.count * sizeof(double));
        }
    }
    free(a);
    free(b);
    btf_triangulation_free(&t);
    btf_sampling_free(&s);
}

static double weight_sum(const btf_triangulation *t, double theta, double phi) {
    float u[3] = {(float)(sin(theta) * cos(phi)), (float)(sin(theta) * sin(phi)),
                  (float)cos(theta)};
    int idx[3];
    float w[3];
    btf_triangulation_query(t, u[0], u[1], u[2], idx, w);
    return (double)w[0] + w[1] + w[2];
}

static void test_horizon_fade(void **state) {
    (void)state;
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
    btf_triangulation t = make_tri(&s, 0);
    for (int k = 0; k < 720; k++) {
        double phi = 2.0 * PI * k / 720.0;
        int idx[3];
        float w[3];
        assert_int_equal(
            btf_triangulation_query(&t, (float)cos(phi), (float)sin(phi), 0.0f, idx, w), 0);
        assert_true(weight_sum(&t, 89.9 * PI / 180.0, phi) < 0.01);
        assert_true(weight_sum(&t, 89.0 * PI / 180.0, phi) < 0.1);
        assert_int_equal(
            btf_triangulation_query(&t, (float)cos(phi), (float)sin(phi), -0.01f, idx, w), 0);
        assert_true(w[0] == 0.0f && idx[0] == -1);
        /* from the last measured ring to the horizon the total falls steadily */
        double prev = weight_sum(&t, 75.0 * PI / 180.0, phi);
        assert_true(prev > 0.95); /* 0.97 between the 24 azimuths of that ring */
        for (int th = 1; th <= 60; th++) {
            double cur = weight_sum(&t, (75.0 + 0.25 * th) * PI / 180.0, phi);
            assert_true(cur <= prev + 1e-6);
            prev = cur;
        }
    }
    int idx[3];
    float w[3];
    assert_int_equal(btf_triangulation_query(&t, NAN, 0.0f, 1.0f, idx, w), 0);
    assert_int_equal(btf_triangulation_query(&t, 0.0f, 0.0f, 0.0f, idx, w), 0);
    assert_int_equal(btf_triangulation_query(&t, 0.0f, 0.0f, 5.0f, idx, w), 1); /* not unit */
    assert_int_equal(idx[0], 0);
    btf_triangulation_free(&t);
    btf_sampling_free(&s);
}

/* Max and mean L1 error of the table against the exact weights over a fine
 * grid of the disc. */
static void table_error(const btf_triangulation *t, const btf_interp_table *tab, int n,
                        double *max_err, double *mean_err) {
    double *a = malloc((size_t)n * sizeof(double));
    double *b = malloc((size_t)n * sizeof(double));
    double worst = 0.0, total = 0.0;
    int count = 0, g = 400;
    for (int j = 0; j < g; j++)
        for (int i = 0; i < g; i++) {
            double px = -1.0 + (2.0 * i + 1.0) / g, py = -1.0 + (2.0 * j + 1.0) / g;
            if (px * px + py * py >= 1.0)
                continue;
            float u[3];
            unproject(px, py, u);
            int ia[3], ib[3];
            float wa[3], wb[3];
            btf_triangulation_query(t, u[0], u[1], u[2], ia, wa);
            btf_interp_table_lookup(tab, u[0], u[1], u[2], ib, wb);
            dense(n, ia, wa, a);
            dense(n, ib, wb, b);
            double d = l1(n, a, b);
            worst = fmax(worst, d);
            total += d;
            count++;
        }
    *max_err = worst;
    *mean_err = total / count;
    free(a);
    free(b);
}

static void test_tables(void **state) {
    (void)state;
    btf_sampling_kind kinds[2] = {BTF_SAMPLING_UBO2003, BTF_SAMPLING_UBO2014};
    int sizes[3] = {64, 128, 256};
    double prev_max = INFINITY;
    for (int k = 0; k < 2; k++) {
        btf_sampling s;
        assert_int_equal(btf_sampling_create(kinds[k], NULL, &s, NULL), BTF_OK);
        prev_max = INFINITY;
        for (int z = 0; z < 3; z++) {
            btf_interp_tables tabs;
            btf_error err = {0};
            btf_interp_tables_create_info info = {.views = &s, .lights = &s, .size = sizes[z]};
            assert_int_equal(btf_interp_tables_create(&info, &tabs, &err), BTF_OK);
            const btf_interp_table *tab = &tabs.light;
            int n = tab->size;
            assert_int_equal(n, sizes[z]);
            /* every texel centre holds the exact query there, and a direction
             * through a centre reads its own texel */
            for (int j = 0; j < n; j++)
                for (int i = 0; i < n; i++) {
                    double px = -1.0 + (2.0 * i + 1.0) / n, py = -1.0 + (2.0 * j + 1.0) / n;
                    size_t e = ((size_t)j * n + i) * 4;
                    assert_true(tab->index[e + 3] == 0 && tab->weight[e + 3] == 0.0f);
                    if (px * px + py * py > 1.0) {
                        assert_true(tab->weight[e] == 0.0f);
                        continue;
                    }
                    float u[3];
                    unproject(px, py, u);
                    int ia[3], ib[3];
                    float wa[3], wb[3];
                    btf_interp_table_lookup(tab, u[0], u[1], u[2], ib, wb);
                    for (int q = 0; q < 3; q++) {
                        assert_true(wb[q] == tab->weight[e + q]);
                        assert_true(ib[q] == (wb[q] > 0.0f ? (int)tab->index[e + q] : -1));
                        if (q > 0)
                            assert_true(wb[q] <= wb[q - 1]);
                    }
                    btf_triangulation_query(&tabs.light_tri, u[0], u[1], u[2], ia, wa);
                    double sa = 0.0, sb = 0.0;
                    for (int q = 0; q < 3; q++) {
                        sa += wa[q];
                        sb += wb[q];
                    }
                    assert_float_equal(sa, sb, 1e-5);
                }
            double max_err, mean_err;
            table_error(&tabs.light_tri, tab, s.count, &max_err, &mean_err);
            printf("# %s table %dx%d: max L1 weight error %.4f, mean %.5f\n",
                   btf_sampling_kind_name(kinds[k]), n, n, max_err, mean_err);
            /* nearest lookup: the error halves with each doubling of N; the
             * bounds are the figures quoted in btf_interp.h, with some margin */
            assert_true(max_err < 0.55 * prev_max);
            assert_true(max_err * n < (kinds[k] == BTF_SAMPLING_UBO2003 ? 28.0 : 58.0));
            assert_true(mean_err * n < (kinds[k] == BTF_SAMPLING_UBO2003 ? 7.5 : 10.5));
            prev_max = max_err;
            int idx[3];
            float w[3];
            assert_int_equal(btf_interp_table_lookup(tab, 0.0f, 1.0f, -0.001f, idx, w), 0);
            assert_int_equal(btf_interp_table_lookup(tab, 0.6f, 0.8f, 0.0f, idx, w), 0);
            assert_int_equal(btf_interp_table_lookup(tab, NAN, 0.0f, 1.0f, idx, w), 0);
            /* the zenith reads the texel up and right of the centre */
            assert_true(btf_interp_table_lookup(tab, 0.0f, 0.0f, 1.0f, idx, w) >= 1);
            size_t e = ((size_t)(n / 2) * n + n / 2) * 4;
            assert_true(w[0] == tab->weight[e] && idx[0] == tab->index[e]);
            btf_interp_tables_free(&tabs);
        }
        btf_sampling_free(&s);
    }
}

/* The triangle walk reproduces the exact query to float rounding, from any
 * start-grid size, within the advertised number of steps. */
static void test_walk(void **state) {
    (void)state;
    btf_sampling_kind kinds[2] = {BTF_SAMPLING_UBO2003, BTF_SAMPLING_UBO2014};
    int sizes[3] = {8, 32, 64};
    for (int k = 0; k < 3; k++) {
        btf_sampling s;
        if (k < 2) {
            assert_int_equal(btf_sampling_create(kinds[k], NULL, &s, NULL), BTF_OK);
        } else {
            uint32_t seed = 4242u;
            float xyz[3 * 120];
            for (int i = 0; i < 120; i++) {
                double z = 0.15 + 0.85 * rnd(&seed), phi = 2.0 * PI * rnd(&seed);
                double r = sqrt(1.0 - z * z);
                xyz[3 * i] = (float)(r * cos(phi));
                xyz[3 * i + 1] = (float)(r * sin(phi));
                xyz[3 * i + 2] = (float)z;
            }
            assert_int_equal(btf_sampling_from_vectors(xyz, 120, NULL, &s, NULL), BTF_OK);
        }
        btf_triangulation t = make_tri(&s, 0);
        for (int z = 0; z < 3; z++) {
            btf_interp_walk w;
            btf_error err = {0};
            assert_int_equal(btf_interp_walk_create(&t, sizes[z], &w, &err), BTF_OK);
            assert_int_equal(w.n_triangles, t.n_triangles);
            assert_true(w.max_steps <= BTF_INTERP_WALK_MAX);
            /* neighbours are mutual and share the edge */
            int hull = 0;
            for (int q = 0; q < w.n_triangles; q++)
                for (int c = 0; c < 3; c++) {
                    int n = w.links[8 * q + 4 + c];
                    if (n < 0) {
                        hull++;
                        continue;
                    }
                    int back = 0;
                    for (int d = 0; d < 3; d++)
                        back += w.links[8 * n + 4 + d] == q;
                    assert_int_equal(back, 1);
                }
            assert_int_equal(hull, BTF_INTERP_DEFAULT_HORIZON);
            double *a = malloc((size_t)s.count * sizeof(double));
            double *b = malloc((size_t)s.count * sizeof(double));
            double worst = 0.0;
            int g = 300;
            for (int j = 0; j < g; j++)
                for (int i = 0; i < g; i++) {
                    double px = -1.0 + (2.0 * i + 1.0) / g, py = -1.0 + (2.0 * j + 1.0) / g;
                    if (px * px + py * py >= 1.0)
                        continue;
                    float u[3];
                    unproject(px, py, u);
                    int ia[3], ib[3];
                    float wa[3], wb[3];
                    btf_triangulation_query(&t, u[0], u[1], u[2], ia, wa);
                    btf_interp_walk_lookup(&w, u[0], u[1], u[2], ib, wb);
                    for (int q = 1; q < 3; q++)
                        assert_true(wb[q] <= wb[q - 1]);
                    dense(s.count, ia, wa, a);
                    dense(s.count, ib, wb, b);
                    worst = fmax(worst, l1(s.count, a, b));
                }
            printf("# walk, %s, start grid %d: %d triangles, max %d steps, max L1 vs exact %.2g\n",
                   k < 2 ? btf_sampling_kind_name(kinds[k]) : "random 120", sizes[z], w.n_triangles,
                   w.max_steps, worst);
            /* thin random triangles have larger affine coefficients */
            assert_true(worst < (k < 2 ? 1e-5 : 1e-4));
            for (int i = 0; i < s.count; i++) {
                const btf_direction *d = &s.dirs[i];
                int idx[3];
                float wt[3];
                btf_interp_walk_lookup(&w, d->x, d->y, d->z, idx, wt);
                assert_int_equal(idx[0], i);
                assert_float_equal(wt[0], 1.0f, 1e-5f);
            }
            int idx[3];
            float wt[3];
            assert_int_equal(btf_interp_walk_lookup(&w, 1.0f, 0.0f, 0.0f, idx, wt), 0);
            assert_int_equal(btf_interp_walk_lookup(&w, 0.0f, NAN, 1.0f, idx, wt), 0);
            free(a);
            free(b);
            btf_interp_walk_free(&w);
        }
        btf_triangulation_free(&t);
        btf_sampling_free(&s);
    }
}

static void test_errors_and_allocator(void **state) {
    (void)state;
    btf_sampling s;
    assert_int_equal(btf_sampling_create(BTF_SAMPLING_UBO2003, NULL, &s, NULL), BTF_OK);
    btf_triangulation t;
    btf_error err = {0};
    assert_int_equal(btf_triangulation_create(NULL, &t, &err), BTF_ERROR_INVALID_ARGUMENT);
    btf_triangulation_create_info info = {.sampling = &s, .horizon_count = 3};
    assert_int_equal(btf_triangulation_create(&info, &t, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "horizon_count"));
    btf_sampling empty = {0};
    info = (btf_triangulation_create_info){.sampling = &empty};
    assert_int_equal(btf_triangulation_create(&info, &t, &err), BTF_ERROR_INVALID_ARGUMENT);
    btf_direction below[2] = {btf_direction_from_angles(100.0f, 0.0f),
                              btf_direction_from_angles(120.0f, 40.0f)};
    btf_sampling low = {.count = 2, .dirs = below};
    info.sampling = &low;
    assert_int_equal(btf_triangulation_create(&info, &t, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "horizon"));
    assert_null(t.triangles);

    btf_interp_tables tabs;
    btf_interp_tables_create_info ti = {.views = &s, .lights = &s, .size = 1};
    assert_int_equal(btf_interp_tables_create(&ti, &tabs, &err), BTF_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(err.message, "size"));

    /* one direction: a fan to the horizon */
    btf_direction one = btf_direction_from_angles(0.0f, 0.0f);
    btf_sampling single = {.count = 1, .dirs = &one};
    info.sampling = &single;
    assert_int_equal(btf_triangulation_create(&info, &t, &err), BTF_OK);
    check_delaunay(&t);
    assert_float_equal(weight_sum(&t, 45.0 * PI / 180.0, 0.3), 1.0 - tan(PI / 8.0), 1e-2);
    btf_triangulation_free(&t);

    /* the allocator is used for everything and everything is returned, also
     * when an allocation fails part way */
    counting c = {0, 0, -1};
    btf_allocator al = {count_alloc, count_free, &c};
    ti = (btf_interp_tables_create_info){.views = &s, .lights = &s, .size = 32, .allocator = &al};
    assert_int_equal(btf_interp_tables_create(&ti, &tabs, &err), BTF_OK);
    assert_true(c.live > 0);
    int total = c.calls;
    btf_interp_tables_free(&tabs);
    assert_int_equal(c.live, 0);
    for (int f = 0; f < total; f++) {
        c = (counting){0, 0, f};
        assert_int_equal(btf_interp_tables_create(&ti, &tabs, &err), BTF_ERROR_OUT_OF_MEMORY);
        assert_int_equal(c.live, 0);
        assert_null(tabs.view.index);
    }
    btf_sampling_free(&s);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_bonn_delaunay),
        cmocka_unit_test(test_random_delaunay),
        cmocka_unit_test(test_cocircular_delaunay),
        cmocka_unit_test(test_weights),
        cmocka_unit_test(test_continuity),
        cmocka_unit_test(test_horizon_fade),
        cmocka_unit_test(test_tables),
        cmocka_unit_test(test_walk),
        cmocka_unit_test(test_errors_and_allocator),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
