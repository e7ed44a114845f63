/* Times the .btf reader on a file of the real UBO2014 size, which cannot be
 * downloaded here: `bench_ubo2014 write FILE K` writes 151 x 151 directions,
 * 400 x 400 texels, K half components per channel (the tests' writer);
 * `bench_ubo2014 read FILE` opens it and loads views 0, 50 and 100 into one
 * reused buffer, printing wall times, CPU times and the peak resident size.
 * Not a test: docs/ubo2014.md quotes its output. */
#include "btf14_write.h"
#include "test_util.h"

#include "btf/btf_dataset.h"
#include "btf/btf_sampling.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <time.h>

#define PI 3.14159265358979323846

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int write_file(const char *path, int k) {
    btf_sampling ubo;
    if (btf_sampling_create(BTF_SAMPLING_UBO2014, NULL, &ubo, NULL) != BTF_OK)
        return 1;
    float *rad = malloc(2 * (size_t)ubo.count * sizeof *rad);
    for (int i = 0; i < ubo.count; i++) {
        rad[2 * i] = (float)(ubo.dirs[i].theta_deg * PI / 180.0);
        rad[2 * i + 1] = (float)(ubo.dirs[i].phi_deg * PI / 180.0);
    }
    btf_test_btf14 s;
    memset(&s, 0, sizeof s);
    s.kind = BTF_TEST_DFMF;
    s.rotations = -1;
    s.version = 1;
    s.scalar_size = 2;
    s.n_views = s.n_lights = ubo.count;
    s.width = s.height = 400;
    s.view_angles = s.light_angles = rad;
    s.components[0] = s.components[1] = s.components[2] = k;
    btf_test_btf14_random(&s, 1, 0.0, 0.1);
    btf_test_bytes b;
    int rc = btf_test_btf14_build(&s, &b) || btf_test_write_file(path, b.data, b.size);
    if (!rc)
        printf("%s: %zu bytes\n", path, b.size);
    btf_test_bytes_free(&b);
    btf_test_btf14_free(&s);
    free(rad);
    btf_sampling_free(&ubo);
    return rc;
}

static int read_file(const char *path) {
    btf_dataset_open_info oi = {.path = path};
    btf_dataset *ds = NULL;
    btf_error err = {0};
    double t0 = now_s();
    if (btf_dataset_open(&oi, &ds, &err) != BTF_OK) {
        fprintf(stderr, "%s\n", err.message);
        return 1;
    }
    printf("open: %.3f s; %s\n", now_s() - t0, btf_dataset_container(ds));
    btf_view_data v = {0};
    for (int view = 0; view <= 100; view += 50) {
        double t = now_s();
        if (btf_dataset_reload_view(ds, view, &v, &err) != BTF_OK) {
            fprintf(stderr, "%s\n", err.message);
            return 1;
        }
        printf("view %d: %.2f s\n", view, now_s() - t);
    }
    struct rusage ru;
    getrusage(RUSAGE_SELF, &ru);
    printf("cpu: user %.2f s, system %.2f s; peak resident %.1f MiB\n",
           (double)ru.ru_utime.tv_sec + 1e-6 * (double)ru.ru_utime.tv_usec,
           (double)ru.ru_stime.tv_sec + 1e-6 * (double)ru.ru_stime.tv_usec,
           (double)ru.ru_maxrss / 1024.0);
    btf_view_data_free(&v);
    btf_dataset_close(ds);
    return 0;
}

int main(int argc, char **argv) {
    if (argc == 4 && !strcmp(argv[1], "write"))
        return write_file(argv[2], atoi(argv[3]));
    if (argc == 3 && !strcmp(argv[1], "read"))
        return read_file(argv[2]);
    fprintf(stderr, "usage: %s write FILE K | read FILE\n", argv[0]);
    return 2;
}
