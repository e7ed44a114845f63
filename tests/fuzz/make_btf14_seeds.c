/* Writes the seeds of the `btf14` harness with the tests' .btf writer:
 * btf_fuzz_make_btf14_seeds corpus/btf14. Small files (2 views, 3 lights,
 * 2 x 2 texels) of every variant, so that mutations start past the header. */
#include "btf14_write.h"
#include "test_util.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

int main(int argc, char **argv) {
    if (argc != 2) {
        fprintf(stderr, "usage: %s DIR\n", argv[0]);
        return 2;
    }
    static const float views[] = {0.0f, 0.0f, 0.5f, 1.0f};
    static const float lights[] = {0.2f, 3.0f, 0.0f, 0.0f, 1.2f, 5.0f};
    static const struct {
        const char *name;
        btf_test_btf14_kind kind;
        int version, scalar, model, rotations, ext, drr;
    } seeds[] = {
        {"dfmf-half-rgb-v1.btf", BTF_TEST_DFMF, 1, 2, 0, -1, 0, 0},
        {"dfmf-half-yuv-v4.btf", BTF_TEST_DFMF, 4, 2, 11, -1, 0, 0},
        {"dfmf-float-yuv-rot-v3.btf", BTF_TEST_DFMF, 3, 4, 11, 1, 0, 0},
        {"dfmf-double-rgb-v2.btf", BTF_TEST_DFMF, 2, 8, 0, -1, 0, 0},
        {"fmf1-half-drr-v4.btf", BTF_TEST_FMF1, 4, 2, 0, -1, 1, 1},
        {"fmf1-float-heightmap-rot.btf", BTF_TEST_FMF1, 2, 4, 0, 2, 2, 0},
        {"fmf1-ext0-double.btf", BTF_TEST_FMF1, 1, 8, 0, -1, 0, 0},
        {"fmf0-half-v3.btf", BTF_TEST_FMF0, 3, 2, 0, 0, 0, 0},
    };
    for (size_t i = 0; i < sizeof seeds / sizeof seeds[0]; i++) {
        btf_test_btf14 s;
        memset(&s, 0, sizeof s);
        s.kind = seeds[i].kind;
        s.version = seeds[i].version;
        s.scalar_size = seeds[i].scalar;
        s.color_model = seeds[i].model;
        s.rotations = seeds[i].rotations;
        s.ext_version = seeds[i].ext;
        s.drr = seeds[i].drr;
        s.n_views = 2;
        s.n_lights = 3;
        s.width = s.height = 2;
        s.view_angles = views;
        s.light_angles = lights;
        s.components[0] = s.components[1] = s.components[2] = 2;
        if (s.kind == BTF_TEST_DFMF)
            s.components[2] = 3;
        btf_test_btf14_random(&s, 1 + i, seeds[i].model || seeds[i].drr ? -0.3 : 0.0, 0.5);
        btf_test_bytes b;
        char path[4096];
        snprintf(path, sizeof path, "%s/%s", argv[1], seeds[i].name);
        if (btf_test_btf14_build(&s, &b) != 0 || btf_test_write_file(path, b.data, b.size) != 0) {
            fprintf(stderr, "%s: cannot write\n", path);
            return 1;
        }
        printf("%s: %zu bytes\n", path, b.size);
        btf_test_bytes_free(&b);
        btf_test_btf14_free(&s);
    }
    return 0;
}
