#include "test_util.h"

#include "btf/btf_dataset.h"
#include "btf/btf_model.h"
#include "btf/btf_sampling.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

char *btf_test_path(const char *dir, const char *file) {
    size_t n = strlen(dir) + strlen(file) + 2;
    char *p = malloc(n);
    snprintf(p, n, "%s/%s", dir, file);
    return p;
}

char *btf_test_dir(const char *name) {
    const char *base = getenv("BTF_TEST_TMP");
    if (!base || !base[0])
        base = "/tmp";
    char *dir = btf_test_path(base, name);
    btf_test_system("rm -rf '%s' && mkdir -p '%s'", dir, dir);
    return dir;
}

char *btf_test_shared(const char *sub) {
    const char *base = getenv("BTF_SHARED_DATA");
    if (!base || !base[0])
        return NULL;
    char *p = btf_test_path(base, sub);
    struct stat st;
    if (stat(p, &st) != 0) {
        free(p);
        return NULL;
    }
    return p;
}

int btf_test_write_file(const char *path, const void *data, size_t size) {
    FILE *f = fopen(path, "wb");
    if (!f)
        return -1;
    size_t w = fwrite(data, 1, size, f);
    return (fclose(f) == 0 && w == size) ? 0 : -1;
}

void *btf_test_read_file(const char *path, size_t *size) {
    FILE *f = fopen(path, "rb");
    if (!f)
        return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    /* one extra byte, always NUL, so text files can be used as strings */
    char *buf = malloc((n > 0 ? (size_t)n : 0) + 1);
    if (buf && fread(buf, 1, (size_t)n, f) != (size_t)n) {
        free(buf);
        buf = NULL;
    }
    if (buf)
        buf[n > 0 ? n : 0] = '\0';
    fclose(f);
    if (buf && size)
        *size = (size_t)n;
    return buf;
}

int btf_test_system(const char *fmt, ...) {
    char cmd[8192];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(cmd, sizeof cmd, fmt, ap);
    va_end(ap);
    int st = system(cmd);
    if (st == -1 || !WIFEXITED(st))
        return -1;
    return WEXITSTATUS(st);
}

const char *btf_test_cli(void) {
    const char *p = getenv("BTF_CLI");
    return p && p[0] ? p : "btf";
}

uint64_t rng_next(uint64_t *s) {
    uint64_t z = (*s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

double rng_uniform(uint64_t *s) {
    return (double)(rng_next(s) >> 11) * (1.0 / 9007199254740992.0);
}

void btf_test_lobe_view(btf_view_data *d, const btf_sampling *lights, int view, int w, int h,
                        uint64_t seed, int distort) {
    const int nl = lights->count;
    memset(d, 0, sizeof *d);
    d->view = view;
    d->width = w;
    d->height = h;
    d->n_lights = nl;
    d->light_dirs = malloc(sizeof(btf_direction) * (size_t)nl);
    d->samples = malloc(sizeof(float) * (size_t)w * (size_t)h * 3 * (size_t)nl);
    assert_non_null(d->light_dirs);
    assert_non_null(d->samples);
    memcpy(d->light_dirs, lights->dirs, sizeof(btf_direction) * (size_t)nl);
    uint64_t rng = seed;
    for (int t = 0; t < w * h; t++)
        for (int c = 0; c < 3; c++) {
            btf_direction ld = btf_direction_from_angles((float)(70.0 * rng_uniform(&rng)),
                                                         (float)(360.0 * rng_uniform(&rng)));
            float p[5] = {(float)(0.2 + 0.6 * rng_uniform(&rng)), ld.x, ld.y, ld.z,
                          (float)(1.0 + 40.0 * rng_uniform(&rng))};
            for (int l = 0; l < nl; l++) {
                const btf_direction *u = &d->light_dirs[l];
                double v = btf_lafortune_eval(p, 1, u->x, u->y, u->z);
                if (distort)
                    v = 0.05 + 0.7 * sqrt(v);
                v += 0.005 * (rng_uniform(&rng) - 0.5);
                d->samples[((size_t)t * 3 + (size_t)c) * (size_t)nl + (size_t)l] = (float)v;
            }
        }
}

double rng_gauss(uint64_t *s) {
    double u = rng_uniform(s), v = rng_uniform(s);
    if (u < 1e-300)
        u = 1e-300;
    return sqrt(-2.0 * log(u)) * cos(6.283185307179586 * v);
}
