/* The synthetic BTF generator's public API: set-up, threaded rendering and
 * the dataset writer (btfkit layout, see btf_dataset.h). */
#include "synth/synth_internal.h"

#include "btf/btf_dataset.h"
#include "btf/btf_material.h"
#include "core/parallel.h"

#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>

#define MAX_THREADS BTF__MAX_THREADS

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

/* Every direction goes through this one normalisation, in the dataset
 * writer as in btf_synth_render, so that the same btf_direction gives the
 * same bits, hence the same noise, on both paths. */
static float unit_dir(const btf_direction *d, float out[3]) {
    float x = d->x, y = d->y, z = d->z;
    float len = sqrtf(x * x + y * y + z * z);
    if (isfinite(len) && len >= 1e-6f) {
        out[0] = x / len;
        out[1] = y / len;
        out[2] = z / len;
    }
    return len;
}

void btf_synth_destroy(btf_synth *s) {
    if (!s)
        return;
    btf_allocator a = s->allocator; /* outlives s */
    btf__free(&a, s->grid.height);
    btf__free(&a, s->grid.normal);
    btf__free(&a, s->grid.shade);
    btf__free(&a, s->laf);
    btf__free(&a, s);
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
    s->allocator = btf__allocator_copy(info->allocator);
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

/* A parallel loop over [0, count) split into one contiguous range a
 * worker (btf__parallel_for). Every item is computed the same way whichever
 * thread runs it, so the result does not depend on the thread count. fn
 * returns nonzero on failure; so does parallel_for if any range failed. */
typedef int (*range_fn)(void *ctx, int begin, int end);

typedef struct range_loop {
    range_fn fn;
    void *ctx;
    int count;
} range_loop;

static int range_worker(void *arg, int worker, int workers) {
    const range_loop *l = arg;
    size_t begin, end;
    btf__parallel_range((size_t)l->count, worker, workers, &begin, &end);
    return l->fn(l->ctx, (int)begin, (int)end);
}

static int parallel_for(int threads, int count, range_fn fn, void *ctx) {
    int nt = threads < count ? threads : count;
    if (nt < 1)
        return 0;
    range_loop l = {fn, ctx, count};
    return btf__parallel_for(nt, range_worker, &l);
}

static size_t grid_cells(const btf_synth *s) {
    return (size_t)s->grid.m * (size_t)s->grid.m;
}

typedef struct shadow_ctx {
    const btf_synth *s;
    const btf_sampling *lights; /* NULL: one light, `light` */
    const float *light;
    unsigned flags;
    uint16_t *maps;
} shadow_ctx;

/* Over map rows (one light) or over lights (a whole sampling). */
static int shadow_rows(void *arg, int b, int e) {
    shadow_ctx *c = arg;
    btf__synth_shadow_map(c->s, c->light, c->flags, b, e, c->maps);
    return 0;
}

static int shadow_lights(void *arg, int b, int e) {
    shadow_ctx *c = arg;
    for (int li = b; li < e; li++) {
        float l[3];
        unit_dir(&c->lights->dirs[li], l);
        btf__synth_shadow_map(c->s, l, c->flags, 0, c->s->grid.m,
                              c->maps + (size_t)li * grid_cells(c->s));
    }
    return 0;
}

/* Rows are rendered in bands so that the hit cache stays small whatever
 * the image size. */
#define BAND_ROWS 8

typedef struct render_ctx {
    const btf_synth *s;
    const float *v, *l;
    unsigned flags;
    const uint16_t *vis;
    float *rgb;
} render_ctx;

static int render_rows(void *arg, int y0, int y1) {
    render_ctx *c = arg;
    const btf_synth *s = c->s;
    const int n = s->size, spp = BTF__SYNTH_SUBSAMPLES * BTF__SYNTH_SUBSAMPLES;
    btf__synth_hit *hits = NULL;
    float *params = NULL;
    if (s->material == BTF_SYNTH_LAFORTUNE)
        params = btf__alloc(&s->allocator, (size_t)BAND_ROWS * (size_t)n * 15 * sizeof(float));
    else
        hits = btf__alloc(&s->allocator, (size_t)BAND_ROWS * (size_t)n * spp * sizeof *hits);
    if (!params && !hits)
        return 1;
    for (int b = y0; b < y1; b += BAND_ROWS) {
        int e = b + BAND_ROWS < y1 ? b + BAND_ROWS : y1;
        float *dst = c->rgb + (size_t)b * (size_t)n * 3;
        if (params) {
            btf__synth_laf_view(s, c->v, b, e, params);
            btf__synth_shade_lafortune(s, c->v, c->l, c->flags, b, e, params, dst);
        } else {
            btf__synth_trace_view(s, c->v, c->flags, b, e, hits);
            btf__synth_shade(s, c->v, c->l, b, e, hits, c->vis, dst);
        }
    }
    btf__free(&s->allocator, hits);
    btf__free(&s->allocator, params);
    return 0;
}

static btf_result check_dir(const btf_direction *d, const char *what, float min_z, float out[3],
                            btf_error *err) {
    if (!d)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT, "synth: %s direction is NULL", what);
    float len = unit_dir(d, out);
    if (!isfinite(len) || len < 1e-6f)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "synth: %s direction (%g, %g, %g) is not a finite non-zero vector", what,
                         (double)d->x, (double)d->y, (double)d->z);
    if (out[2] < min_z)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "synth: %s direction (%g, %g, %g) is too close to the horizon", what,
                         (double)d->x, (double)d->y, (double)d->z);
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
    uint16_t *vis = NULL;
    if (s->material != BTF_SYNTH_LAFORTUNE) {
        vis = btf__alloc(&s->allocator, grid_cells(s) * sizeof *vis);
        if (!vis)
            return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY,
                             "synth: cannot allocate a %d x %d shadow map", s->grid.m, s->grid.m);
        shadow_ctx sc = {s, NULL, l, flags, vis};
        parallel_for(s->threads, s->grid.m, shadow_rows, &sc);
    }
    render_ctx rc = {s, v, l, flags, vis, rgb};
    int failed = parallel_for(s->threads, s->size, render_rows, &rc);
    btf__free(&s->allocator, vis);
    if (failed)
        return btf__fail(err, BTF_ERROR_OUT_OF_MEMORY,
                         "synth: cannot allocate the render buffers for %d x %d", s->size, s->size);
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

/* The writer: `threads` workers render views (tracing each view's rays
 * once for all its lights), and a few I/O threads encode and commit the
 * files. Committing a file waits for the disk (fsync), and concurrent
 * commits share the wait, so overlapping them with rendering is what keeps
 * thousands of small images fast. Finished images pass through a fixed set
 * of slots, which bounds the memory. */
#define IO_THREADS 16

typedef struct image_slot {
    float *rgb;
    char path[4200];
} image_slot;

typedef struct write_ctx {
    const btf_synth *s;
    const char *dir;
    const btf_sampling *views, *lights;
    const uint16_t *maps; /* per light, grid_cells() each */
    pthread_mutex_t lock;
    pthread_cond_t slot_free, slot_ready;
    image_slot *slots;
    int n_slots;
    int *free_list, n_free;
    int *ready, ready_head, n_ready;
    int producers_left;
    int direct; /* no I/O threads: workers write themselves */
    int next_view;
    long done, total;
    btf_result result;
    btf_error err;
} write_ctx;

static void record_failure(write_ctx *c, btf_result r, const btf_error *err) {
    if (c->result == BTF_OK) {
        c->result = r;
        c->err = *err;
    }
}

static btf_result write_slot(write_ctx *c, image_slot *slot, btf_error *err) {
    const btf_synth *s = c->s;
    btf_image_write_info wi = {
        .path = slot->path,
        .width = s->size,
        .height = s->size,
        .channels = 3,
        .pixels = slot->rgb,
        .bits = s->format == BTF_IMAGE_FORMAT_EXR ? 16 : 8,
        .colorspace =
            s->format == BTF_IMAGE_FORMAT_EXR ? BTF_COLORSPACE_LINEAR : BTF_COLORSPACE_SRGB,
    };
    return btf_image_write(&wi, err);
}

static void image_done(write_ctx *c) {
    c->done++;
    if (c->s->progress && c->result == BTF_OK)
        c->s->progress(c->s->progress_user, (double)c->done / (double)c->total);
}

static void *io_worker(void *arg) {
    write_ctx *c = arg;
    btf_error err = {0};
    pthread_mutex_lock(&c->lock);
    for (;;) {
        while (c->n_ready == 0 && c->producers_left > 0)
            pthread_cond_wait(&c->slot_ready, &c->lock);
        if (c->n_ready == 0)
            break;
        int k = c->ready[c->ready_head];
        c->ready_head = (c->ready_head + 1) % c->n_slots;
        c->n_ready--;
        int skip = c->result != BTF_OK;
        pthread_mutex_unlock(&c->lock);
        btf_result r = skip ? BTF_OK : write_slot(c, &c->slots[k], &err);
        pthread_mutex_lock(&c->lock);
        if (r != BTF_OK)
            record_failure(c, r, &err);
        else if (!skip)
            image_done(c);
        c->free_list[c->n_free++] = k;
        pthread_cond_broadcast(&c->slot_free); /* wakes everyone after a failure too */
    }
    pthread_mutex_unlock(&c->lock);
    return NULL;
}

/* A free slot, or -1 once the write has failed. */
static int take_slot(write_ctx *c) {
    pthread_mutex_lock(&c->lock);
    while (c->n_free == 0 && c->result == BTF_OK)
        pthread_cond_wait(&c->slot_free, &c->lock);
    int k = c->result == BTF_OK ? c->free_list[--c->n_free] : -1;
    pthread_mutex_unlock(&c->lock);
    return k;
}

static void submit_slot(write_ctx *c, int k) {
    pthread_mutex_lock(&c->lock);
    c->ready[(c->ready_head + c->n_ready) % c->n_slots] = k;
    c->n_ready++;
    pthread_cond_signal(&c->slot_ready);
    pthread_mutex_unlock(&c->lock);
}

/* One of the workers that render views: each takes the next view left. */
static int render_worker(void *arg, int worker, int workers) {
    (void)worker;
    (void)workers;
    write_ctx *c = arg;
    const btf_synth *s = c->s;
    const int n = s->size, spp = BTF__SYNTH_SUBSAMPLES * BTF__SYNTH_SUBSAMPLES;
    size_t px = (size_t)n * (size_t)n;
    const char *ext = s->format == BTF_IMAGE_FORMAT_EXR ? "exr" : "png";
    btf__synth_hit *hits = NULL;
    float *params = NULL;
    if (s->material == BTF_SYNTH_LAFORTUNE)
        params = btf__alloc(&s->allocator, px * 15 * sizeof(float));
    else
        hits = btf__alloc(&s->allocator, px * (size_t)spp * sizeof *hits);
    btf_error err = {0};
    if (!params && !hits) {
        btf__fail(&err, BTF_ERROR_OUT_OF_MEMORY,
                  "%s: cannot allocate the hit buffers for %d x %d images", c->dir, n, n);
        pthread_mutex_lock(&c->lock);
        record_failure(c, BTF_ERROR_OUT_OF_MEMORY, &err);
        pthread_cond_broadcast(&c->slot_free);
        pthread_mutex_unlock(&c->lock);
    }
    for (;;) {
        pthread_mutex_lock(&c->lock);
        int vi = c->result == BTF_OK && c->next_view < c->views->count ? c->next_view++ : -1;
        pthread_mutex_unlock(&c->lock);
        if (vi < 0)
            break;
        float v[3];
        unit_dir(&c->views->dirs[vi], v);
        /* the view rays are shared by all lights of the view */
        if (params)
            btf__synth_laf_view(s, v, 0, n, params);
        else
            btf__synth_trace_view(s, v, 0, 0, n, hits);
        for (int li = 0; li < c->lights->count; li++) {
            int k = take_slot(c);
            if (k < 0)
                break;
            image_slot *slot = &c->slots[k];
            float l[3];
            unit_dir(&c->lights->dirs[li], l);
            if (params)
                btf__synth_shade_lafortune(s, v, l, 0, 0, n, params, slot->rgb);
            else
                btf__synth_shade(s, v, l, 0, n, hits, c->maps + (size_t)li * grid_cells(s),
                                 slot->rgb);
            snprintf(slot->path, sizeof slot->path, "%s/v%03d/l%03d.%s", c->dir, vi, li, ext);
            if (!c->direct) {
                submit_slot(c, k);
                continue;
            }
            btf_result r = write_slot(c, slot, &err);
            pthread_mutex_lock(&c->lock);
            if (r != BTF_OK)
                record_failure(c, r, &err);
            else
                image_done(c);
            c->free_list[c->n_free++] = k;
            pthread_mutex_unlock(&c->lock);
        }
    }
    btf__free(&s->allocator, hits);
    btf__free(&s->allocator, params);
    return 0;
}

static btf_result render_and_write(write_ctx *c, btf_error *err) {
    const btf_synth *s = c->s;
    const int threads = s->threads < c->views->count ? s->threads : c->views->count;
    size_t px = (size_t)s->size * (size_t)s->size;
    /* two slots an I/O thread keep the disk busy; fewer I/O threads for
     * large images keep the buffers within about 256 MiB */
    size_t image_bytes = px * 3 * sizeof(float);
    size_t io_fit = ((size_t)256 << 20) / (2 * image_bytes);
    int io_threads = io_fit >= IO_THREADS ? IO_THREADS : io_fit < 1 ? 1 : (int)io_fit;
    c->n_slots = threads + 2 * io_threads;
    c->slots = btf__calloc(&s->allocator, (size_t)c->n_slots, sizeof *c->slots);
    c->free_list = btf__calloc(&s->allocator, (size_t)c->n_slots, sizeof(int));
    c->ready = btf__calloc(&s->allocator, (size_t)c->n_slots, sizeof(int));
    btf_result r = c->slots && c->free_list && c->ready ? BTF_OK : BTF_ERROR_OUT_OF_MEMORY;
    for (int k = 0; k < c->n_slots && r == BTF_OK; k++) {
        c->slots[k].rgb = btf__alloc(&s->allocator, px * 3 * sizeof(float));
        if (!c->slots[k].rgb)
            r = BTF_ERROR_OUT_OF_MEMORY;
        c->free_list[c->n_free++] = k;
    }
    if (r != BTF_OK) {
        r = btf__fail(err, r, "%s: cannot allocate the image buffers", c->dir);
    } else {
        pthread_mutex_init(&c->lock, NULL);
        pthread_cond_init(&c->slot_free, NULL);
        pthread_cond_init(&c->slot_ready, NULL);
        c->producers_left = 1;
        pthread_t io[IO_THREADS];
        int n_io = 0;
        while (n_io < io_threads && pthread_create(&io[n_io], NULL, io_worker, c) == 0)
            n_io++;
        c->direct = n_io == 0;
        /* every worker runs the same loop over views */
        btf__parallel_for(threads, render_worker, c);
        pthread_mutex_lock(&c->lock);
        c->producers_left = 0;
        pthread_cond_broadcast(&c->slot_ready);
        pthread_mutex_unlock(&c->lock);
        for (int i = 0; i < n_io; i++)
            pthread_join(io[i], NULL);
        pthread_cond_destroy(&c->slot_free);
        pthread_cond_destroy(&c->slot_ready);
        pthread_mutex_destroy(&c->lock);
        r = c->result;
        if (r != BTF_OK && err)
            *err = c->err;
    }
    for (int k = 0; c->slots && k < c->n_slots; k++)
        btf__free(&s->allocator, c->slots[k].rgb);
    btf__free(&s->allocator, c->slots);
    btf__free(&s->allocator, c->free_list);
    btf__free(&s->allocator, c->ready);
    return r;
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
        .allocator = &s->allocator,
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
            float v[3];
            unit_dir(&views->dirs[vi], v);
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
    btf_result r = btf_temp_file_create(path, tmp, sizeof tmp, err);
    if (r != BTF_OK)
        return r;
    FILE *f = fopen(tmp, "w");
    if (!f) {
        btf_temp_file_discard(tmp);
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
        fprintf(f, "noise %.6g\n", (double)s->noise);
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
        btf_temp_file_discard(tmp);
        return btf__fail(err, BTF_ERROR_IO, "%s: write failed", path);
    }
    return btf_temp_file_commit(tmp, path, err);
}

btf_result btf_synth_write_dataset(const btf_synth *s, const char *out_dir, btf_error *err) {
    if (!s || !out_dir)
        return btf__fail(err, BTF_ERROR_INVALID_ARGUMENT,
                         "synth: synth and out_dir must not be NULL");
    btf_result r = make_dir(out_dir, err);
    if (r != BTF_OK)
        return r;
    btf_sampling dirs;
    r = btf_sampling_create(s->sampling, &s->allocator, &dirs, err);
    if (r != BTF_OK)
        return r;
    char sub[4200];
    for (int vi = 0; vi < dirs.count && r == BTF_OK; vi++) {
        snprintf(sub, sizeof sub, "%s/v%03d", out_dir, vi);
        r = make_dir(sub, err);
    }
    if (r != BTF_OK) {
        btf_sampling_free(&dirs);
        return r;
    }
    uint16_t *maps = NULL;
    if (s->material != BTF_SYNTH_LAFORTUNE) {
        size_t bytes;
        if (!btf__mul3_size(grid_cells(s), (size_t)dirs.count, sizeof *maps, &bytes) ||
            !(maps = btf__alloc(&s->allocator, bytes)))
            r = btf__fail(err, BTF_ERROR_OUT_OF_MEMORY,
                          "%s: cannot allocate %d shadow maps of %d x %d", out_dir, dirs.count,
                          s->grid.m, s->grid.m);
        else {
            shadow_ctx sc = {s, &dirs, NULL, 0, maps};
            parallel_for(s->threads, dirs.count, shadow_lights, &sc);
        }
    }
    if (r == BTF_OK) {
        write_ctx c = {
            .s = s,
            .dir = out_dir,
            .views = &dirs,
            .lights = &dirs,
            .maps = maps,
            .total = (long)dirs.count * dirs.count,
            .result = BTF_OK,
        };
        r = render_and_write(&c, err);
    }
    btf__free(&s->allocator, maps);
    if (r == BTF_OK && s->material == BTF_SYNTH_LAFORTUNE)
        r = write_truth(s, out_dir, &dirs, &dirs, err);
    if (r == BTF_OK)
        r = write_manifest(s, out_dir, &dirs, &dirs, err);
    btf_sampling_free(&dirs);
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
