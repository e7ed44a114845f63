/* The synthetic BTF generator's public API: set-up, threaded rendering and
 * the dataset writer (btfkit layout, see btf_dataset.h). */
#include "synth_internal.h"

#include "btf/btf_dataset.h"
#include "btf/btf_material.h"

#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>

#define MAX_THREADS 256

static const char *const material_names[BTF_SYNTH_MATERIAL_COUNT] = {"wool", "stone", "leather",
                                                                     "metal", "lafortune"};

const char *btf_synth_material_name(btf_synth_material material) {
    if ((int)material < 0 || material >= BTF_SYNTH_MATERIAL_COUNT)
        return "unknown";
    return material_names[material];
}

int btf_synth_material_parse(const char *name, btf_synth_material *out) {
    if (!name)
        return 0;
    for (int i = 0; i < BTF_SYNTH_MATERIAL_COUNT; i++)
        if (!strcmp(name, material_names[i])) {
            *out = (btf_synth_material)i;
            return 1;
        }
    return 0;
}

void btf_synth_destroy(btf_synth *s) {
    if (!s)
        return;
    const btf_allocator *a = s->allocator;
    btf__free(a, s->grid.height);
    btf__free(a, s->grid.normal);
    btf__free(a, s->grid.shade);
    btf__free(a, s->laf);
    btf__free(a, s);
}

btf_result btf_synth_create(const btf_synth_create_info *info, btf_synth **out, btf_error *err) {
    if (out)
        *out = NULL;
    if (!info || !out)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "synth: info and out must not be NULL");
    if ((int)info->material < 0 || info->material >= BTF_SYNTH_MATERIAL_COUNT)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "synth: material %d is not one of 0..%d",
                         (int)info->material, BTF_SYNTH_MATERIAL_COUNT - 1);
    int size = info->size ? info->size : BTF_SYNTH_DEFAULT_SIZE;
    if (size < 1 || size > BTF_SYNTH_MAX_SIZE)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "synth: size %d is outside 1..%d", size,
                         BTF_SYNTH_MAX_SIZE);
    btf_sampling_kind sampling = info->sampling ? info->sampling : BTF_SAMPLING_UBO2003;
    if (sampling != BTF_SAMPLING_UBO2003 && sampling != BTF_SAMPLING_UBO2014)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "synth: sampling %d is not ubo2003 or ubo2014", (int)sampling);
    btf_image_format format = info->format ? info->format : BTF_IMAGE_FORMAT_PNG;
    if (format != BTF_IMAGE_FORMAT_PNG && format != BTF_IMAGE_FORMAT_EXR)
        return btf__fail(err, BTF_ERROR_UNSUPPORTED,
                         "synth: format %s: only png and exr are written",
                         btf_image_format_name(format));
    int threads = info->threads ? info->threads : 1;
    if (threads < 1 || threads > MAX_THREADS)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "synth: threads %d is outside 1..%d",
                         threads, MAX_THREADS);
    float noise = info->noise;
    if (!isfinite(noise) || noise > 1.0f)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "synth: noise sigma %g is not a number in [0, 1]", (double)noise);
    if (noise == 0.0f)
        noise = BTF_SYNTH_DEFAULT_NOISE;
    if (noise < 0.0f || info->material != BTF_SYNTH_LAFORTUNE)
        noise = 0.0f;

    btf_synth *s = btf__calloc(info->allocator, 1, sizeof *s);
    if (!s)
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY, "synth: out of memory");
    s->material = info->material;
    s->size = size;
    s->sampling = sampling;
    s->seed = info->seed;
    s->format = format;
    s->threads = threads;
    s->noise = noise;
    s->allocator = info->allocator;
    s->progress = info->progress;
    s->progress_user = info->progress_user;
    btf_result r = btf__synth_build(s, err);
    if (r != BTF_OK) {
        btf_synth_destroy(s);
        return r;
    }
    *out = s;
    return BTF_OK;
}

int btf_synth_size(const btf_synth *s) {
    return s ? s->size : 0;
}

btf_synth_material btf_synth_get_material(const btf_synth *s) {
    return s ? s->material : BTF_SYNTH_WOOL;
}

float btf_synth_noise(const btf_synth *s) {
    return s ? s->noise : 0.0f;
}

/* Rows are rendered in bands so that the hit cache stays small whatever
 * the image size. */
#define BAND_ROWS 8

static size_t band_floats(const btf_synth *s) {
    return s->material == BTF_SYNTH_LAFORTUNE ? (size_t)BAND_ROWS * (size_t)s->size * 15 : 0;
}

static size_t band_hits(const btf_synth *s) {
    return s->material == BTF_SYNTH_LAFORTUNE ? 0
                                              : (size_t)BAND_ROWS * (size_t)s->size *
                                                    BTF__SYNTH_SUBSAMPLES * BTF__SYNTH_SUBSAMPLES;
}

/* Rows [y0, y1) of one image, with caller-provided band buffers. */
static void render_rows(const btf_synth *s, const float v[3], const float l[3], unsigned flags,
                        int y0, int y1, btf__synth_hit *hits, float *params, float *rgb) {
    for (int b = y0; b < y1; b += BAND_ROWS) {
        int e = b + BAND_ROWS < y1 ? b + BAND_ROWS : y1;
        float *dst = rgb + (size_t)b * (size_t)s->size * 3;
        if (s->material == BTF_SYNTH_LAFORTUNE) {
            btf__synth_laf_view(s, v, b, e, params);
            btf__synth_shade_lafortune(s, v, l, flags, b, e, params, dst);
        } else {
            btf__synth_trace_view(s, v, flags, b, e, hits);
            btf__synth_shade(s, v, l, flags, b, e, hits, dst);
        }
    }
}

typedef struct render_job {
    const btf_synth *s;
    const float *v, *l;
    unsigned flags;
    int y0, y1;
    float *rgb;
    int failed;
} render_job;

static void *render_job_run(void *arg) {
    render_job *j = arg;
    const btf_synth *s = j->s;
    btf__synth_hit *hits = NULL;
    float *params = NULL;
    if (band_hits(s) && !(hits = btf__alloc(s->allocator, band_hits(s) * sizeof *hits)))
        j->failed = 1;
    if (band_floats(s) && !(params = btf__alloc(s->allocator, band_floats(s) * sizeof(float))))
        j->failed = 1;
    if (!j->failed)
        render_rows(s, j->v, j->l, j->flags, j->y0, j->y1, hits, params, j->rgb);
    btf__free(s->allocator, hits);
    btf__free(s->allocator, params);
    return NULL;
}

static btf_result check_dir(const btf_direction *d, const char *what, float min_z, float out[3],
                            btf_error *err) {
    if (!d)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "synth: %s direction is NULL", what);
    float x = d->x, y = d->y, z = d->z;
    float len = sqrtf(x * x + y * y + z * z);
    if (!isfinite(len) || len < 1e-6f)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "synth: %s direction (%g, %g, %g) is not a finite non-zero vector", what,
                         (double)x, (double)y, (double)z);
    out[0] = x / len;
    out[1] = y / len;
    out[2] = z / len;
    if (out[2] < min_z)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "synth: %s direction (%g, %g, %g) is too close to the horizon", what,
                         (double)x, (double)y, (double)z);
    return BTF_OK;
}

btf_result btf_synth_render(const btf_synth *s, const btf_direction *view,
                            const btf_direction *light, unsigned flags, float *rgb,
                            btf_error *err) {
    if (!s || !rgb)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "synth: synth and rgb must not be NULL");
    float v[3], l[3];
    btf_result r = check_dir(view, "view", 0.01f, v, err);
    if (r == BTF_OK)
        r = check_dir(light, "light", -2.0f, l, err);
    if (r != BTF_OK)
        return r;
    int nt = s->threads < s->size ? s->threads : s->size;
    render_job jobs[MAX_THREADS];
    pthread_t tids[MAX_THREADS];
    int started[MAX_THREADS] = {0};
    for (int i = 0; i < nt; i++)
        jobs[i] = (render_job){s, v, l, flags, s->size * i / nt, s->size * (i + 1) / nt, rgb, 0};
    /* band 0 runs on the caller's thread, and so does any band whose thread
     * could not be started: fewer threads give the same bytes */
    for (int i = 1; i < nt; i++)
        started[i] = pthread_create(&tids[i], NULL, render_job_run, &jobs[i]) == 0;
    render_job_run(&jobs[0]);
    for (int i = 1; i < nt; i++) {
        if (started[i])
            pthread_join(tids[i], NULL);
        else
            render_job_run(&jobs[i]);
    }
    for (int i = 0; i < nt; i++)
        if (jobs[i].failed)
            return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY,
                             "synth: cannot allocate the render buffers for %d x %d", s->size,
                             s->size);
    return BTF_OK;
}

btf_result btf_synth_lafortune_truth(const btf_synth *s, const btf_direction *view, float *params,
                                     btf_error *err) {
    if (!s || !params)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "synth: synth and params must not be NULL");
    if (s->material != BTF_SYNTH_LAFORTUNE)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "synth: material %s has no Lafortune truth (only lafortune has)",
                         btf_synth_material_name(s->material));
    float v[3];
    btf_result r = check_dir(view, "view", 0.01f, v, err);
    if (r != BTF_OK)
        return r;
    btf__synth_laf_view(s, v, 0, s->size, params);
    return BTF_OK;
}

/* ---- dataset writer ------------------------------------------------------- */

static btf_result make_dir(const char *path, btf_error *err) {
    char buf[4096];
    size_t n = strlen(path);
    if (n == 0 || n >= sizeof buf)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "%s: output path is empty or too long",
                         path);
    memcpy(buf, path, n + 1);
    /* create the parents too, like mkdir -p */
    for (size_t i = 1; i <= n; i++) {
        if (buf[i] != '/' && buf[i] != '\0')
            continue;
        char saved = buf[i];
        buf[i] = '\0';
        if (mkdir(buf, 0777) != 0 && errno != EEXIST)
            return btf__fail(err, BTF_ERROR_IO, "%s: cannot create the directory: %s", buf,
                             strerror(errno));
        buf[i] = saved;
    }
    struct stat st;
    if (stat(path, &st) != 0 || !S_ISDIR(st.st_mode))
        return btf__fail(err, BTF_ERROR_IO, "%s: exists and is not a directory", path);
    return BTF_OK;
}

typedef struct write_ctx {
    const btf_synth *s;
    const char *dir;
    const btf_sampling *views, *lights;
    pthread_mutex_t lock;
    int next_view;
    long done, total;
    btf_result result;
    btf_error err;
} write_ctx;

static btf_result write_view(write_ctx *c, int vi, btf__synth_hit *hits, float *params, float *rgb,
                             btf_error *err) {
    const btf_synth *s = c->s;
    const btf_direction *vd = &c->views->dirs[vi];
    float v[3] = {vd->x, vd->y, vd->z};
    const int n = s->size;
    const char *ext = s->format == BTF_IMAGE_FORMAT_EXR ? "exr" : "png";
    char path[4200];
    /* the view rays' hits are shared by all lights: trace them once */
    for (int li = 0; li < c->lights->count; li++) {
        const btf_direction *ld = &c->lights->dirs[li];
        float l[3] = {ld->x, ld->y, ld->z};
        if (s->material == BTF_SYNTH_LAFORTUNE) {
            if (li == 0)
                btf__synth_laf_view(s, v, 0, n, params);
            btf__synth_shade_lafortune(s, v, l, 0, 0, n, params, rgb);
        } else {
            if (li == 0)
                btf__synth_trace_view(s, v, 0, 0, n, hits);
            btf__synth_shade(s, v, l, 0, 0, n, hits, rgb);
        }
        snprintf(path, sizeof path, "%s/v%03d/l%03d.%s", c->dir, vi, li, ext);
        btf_image_write_info wi = {
            .path = path,
            .width = n,
            .height = n,
            .channels = 3,
            .pixels = rgb,
            .bits = s->format == BTF_IMAGE_FORMAT_EXR ? 16 : 8,
            .colorspace =
                s->format == BTF_IMAGE_FORMAT_EXR ? BTF_COLORSPACE_LINEAR : BTF_COLORSPACE_SRGB,
        };
        btf_result r = btf_image_write(&wi, err);
        if (r != BTF_OK)
            return r;
        pthread_mutex_lock(&c->lock);
        c->done++;
        int stop = c->result != BTF_OK;
        if (s->progress && !stop)
            s->progress(s->progress_user, (double)c->done / (double)c->total);
        pthread_mutex_unlock(&c->lock);
        if (stop)
            return BTF_OK;
    }
    return BTF_OK;
}

static void *write_worker(void *arg) {
    write_ctx *c = arg;
    const btf_synth *s = c->s;
    size_t px = (size_t)s->size * (size_t)s->size;
    btf__synth_hit *hits = NULL;
    float *params = NULL;
    float *rgb = btf__alloc(s->allocator, px * 3 * sizeof(float));
    int ok = rgb != NULL;
    if (s->material == BTF_SYNTH_LAFORTUNE)
        ok = ok && (params = btf__alloc(s->allocator, px * 15 * sizeof(float))) != NULL;
    else
        ok = ok &&
             (hits = btf__alloc(s->allocator, px * BTF__SYNTH_SUBSAMPLES * BTF__SYNTH_SUBSAMPLES *
                                                  sizeof *hits)) != NULL;
    btf_error err = {0};
    btf_result r = ok ? BTF_OK
                      : btf__fail(&err, BTF_ERROR_OUT_OF_MEMORY,
                                  "%s: cannot allocate the buffers for %d x %d images", c->dir,
                                  s->size, s->size);
    while (r == BTF_OK) {
        pthread_mutex_lock(&c->lock);
        int vi = c->result == BTF_OK && c->next_view < c->views->count ? c->next_view++ : -1;
        pthread_mutex_unlock(&c->lock);
        if (vi < 0)
            break;
        r = write_view(c, vi, hits, params, rgb, &err);
    }
    if (r != BTF_OK) {
        pthread_mutex_lock(&c->lock);
        if (c->result == BTF_OK) {
            c->result = r;
            c->err = err;
        }
        pthread_mutex_unlock(&c->lock);
    }
    btf__free(s->allocator, hits);
    btf__free(s->allocator, params);
    btf__free(s->allocator, rgb);
    return NULL;
}

static btf_result write_truth(const btf_synth *s, const char *dir, const btf_sampling *views,
                              const btf_sampling *lights, btf_error *err) {
    btf_material m;
    btf_material_create_info mi = {
        .model = BTF_MODEL_LAFORTUNE,
        .lobes = 1,
        .width = s->size,
        .height = s->size,
        .poly_degree = 0,
        .precision = BTF_PRECISION_FLOAT,
        .views = views,
        .lights = lights,
        .allocator = s->allocator,
    };
    btf_result r = btf_material_create(&mi, &m, err);
    if (r != BTF_OK)
        return r;
    snprintf(m.settings, sizeof m.settings,
             "source=btf-synth material=lafortune seed=%llu noise=%g", (unsigned long long)s->seed,
             (double)s->noise);
    for (int vi = 0; vi < views->count && r == BTF_OK; vi++) {
        r = btf_material_alloc_view(&m, vi, err);
        if (r == BTF_OK) {
            const btf_direction *d = &views->dirs[vi];
            float v[3] = {d->x, d->y, d->z};
            btf__synth_laf_view(s, v, 0, s->size, m.params[vi]);
        }
    }
    char path[4200];
    snprintf(path, sizeof path, "%s/truth.exr", dir);
    if (r == BTF_OK)
        r = btf_material_write(path, &m, err);
    btf_material_free(&m);
    return r;
}

static btf_result write_manifest(const btf_synth *s, const char *dir, const btf_sampling *views,
                                 const btf_sampling *lights, btf_error *err) {
    char path[4200], tmp[4300];
    snprintf(path, sizeof path, "%s/%s", dir, BTF_DATASET_MANIFEST);
    btf_result r = btf__temp_create(path, tmp, sizeof tmp, err);
    if (r != BTF_OK)
        return r;
    FILE *f = fopen(tmp, "w");
    if (!f) {
        btf__temp_discard(tmp);
        return btf__fail(err, BTF_ERROR_IO, "%s: cannot write: %s", path, strerror(errno));
    }
    fprintf(f, "btfkit-dataset 1\n");
    fprintf(f, "# written by btf synth (btfkit %s); image of view V, light L: vVVV/lLLL.%s\n",
            BTF_VERSION_STRING, s->format == BTF_IMAGE_FORMAT_EXR ? "exr" : "png");
    fprintf(f, "size %d %d\n", s->size, s->size);
    fprintf(f, "colorspace %s\n", s->format == BTF_IMAGE_FORMAT_EXR ? "linear" : "srgb");
    fprintf(f, "material %s\n", btf_synth_material_name(s->material));
    fprintf(f, "seed %llu\n", (unsigned long long)s->seed);
    fprintf(f, "sampling %s\n", btf_sampling_kind_name(s->sampling));
    if (s->material == BTF_SYNTH_LAFORTUNE) {
        fprintf(f, "noise %.9g\n", (double)s->noise);
        fprintf(f, "truth truth.exr\n");
    }
    for (int i = 0; i < views->count; i++)
        fprintf(f, "view %d %.9g %.9g\n", i, (double)views->dirs[i].theta_deg,
                (double)views->dirs[i].phi_deg);
    for (int i = 0; i < lights->count; i++)
        fprintf(f, "light %d %.9g %.9g\n", i, (double)lights->dirs[i].theta_deg,
                (double)lights->dirs[i].phi_deg);
    int bad = ferror(f);
    if (fclose(f) != 0 || bad) {
        btf__temp_discard(tmp);
        return btf__fail(err, BTF_ERROR_IO, "%s: write failed", path);
    }
    return btf__temp_commit(tmp, path, err);
}

btf_result btf_synth_write_dataset(const btf_synth *s, const char *out_dir, btf_error *err) {
    if (!s || !out_dir)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "synth: synth and out_dir must not be NULL");
    btf_result r = make_dir(out_dir, err);
    if (r != BTF_OK)
        return r;
    btf_sampling dirs;
    r = btf_sampling_create(s->sampling, s->allocator, &dirs, err);
    if (r != BTF_OK)
        return r;
    char sub[4200];
    for (int vi = 0; vi < dirs.count && r == BTF_OK; vi++) {
        snprintf(sub, sizeof sub, "%s/v%03d", out_dir, vi);
        r = make_dir(sub, err);
    }
    if (r != BTF_OK) {
        btf_sampling_free(&dirs, s->allocator);
        return r;
    }
    write_ctx c = {
        .s = s,
        .dir = out_dir,
        .views = &dirs,
        .lights = &dirs,
        .total = (long)dirs.count * dirs.count,
        .result = BTF_OK,
    };
    pthread_mutex_init(&c.lock, NULL);
    int nt = s->threads < dirs.count ? s->threads : dirs.count;
    pthread_t tids[MAX_THREADS];
    int started = 0;
    for (int i = 1; i < nt; i++) {
        if (pthread_create(&tids[started], NULL, write_worker, &c) != 0)
            break; /* fewer workers is still correct, only slower */
        started++;
    }
    write_worker(&c);
    for (int i = 0; i < started; i++)
        pthread_join(tids[i], NULL);
    pthread_mutex_destroy(&c.lock);
    r = c.result;
    if (r != BTF_OK && err)
        *err = c.err;
    if (r == BTF_OK && s->material == BTF_SYNTH_LAFORTUNE)
        r = write_truth(s, out_dir, &dirs, &dirs, err);
    if (r == BTF_OK)
        r = write_manifest(s, out_dir, &dirs, &dirs, err);
    btf_sampling_free(&dirs, s->allocator);
    return r;
}

btf_result btf_synth_generate(const btf_synth_create_info *info, const char *out_dir,
                              btf_error *err) {
    btf_synth *s = NULL;
    btf_result r = btf_synth_create(info, &s, err);
    if (r == BTF_OK)
        r = btf_synth_write_dataset(s, out_dir, err);
    btf_synth_destroy(s);
    return r;
}
