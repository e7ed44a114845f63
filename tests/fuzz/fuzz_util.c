#include "btf_fuzz.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

const char *const btf_fuzz_names_list[] = {
    "material", "lp", "names", "manifest", "image", "material_rt", "btf14", "material_z", NULL};

btf_fuzz_fn btf_fuzz_lookup(const char *name) {
    static const struct {
        const char *name;
        btf_fuzz_fn fn;
    } table[] = {{"material", btf_fuzz_material}, {"lp", btf_fuzz_lp},
                 {"names", btf_fuzz_names},       {"manifest", btf_fuzz_manifest},
                 {"image", btf_fuzz_image},       {"material_rt", btf_fuzz_material_rt},
                 {"btf14", btf_fuzz_btf14},       {"material_z", btf_fuzz_material_z}};
    for (size_t i = 0; i < sizeof table / sizeof table[0]; i++)
        if (!strcmp(table[i].name, name))
            return table[i].fn;
    return NULL;
}

const char *btf_fuzz_write_temp(const char *tag, const char *suffix, const uint8_t *data,
                                size_t size, char *path, size_t cap) {
    const char *dir = getenv("BTF_FUZZ_TMP");
    if (!dir || !*dir)
        dir = getenv("BTF_TEST_TMP");
    if (!dir || !*dir)
        dir = "/tmp";
    int n = snprintf(path, cap, "%s/btf_fuzz_%ld_%s%s", dir, (long)getpid(), tag, suffix);
    if (n < 0 || (size_t)n >= cap)
        return NULL;
    FILE *f = fopen(path, "wb");
    if (!f)
        return NULL;
    size_t w = size ? fwrite(data, 1, size, f) : 0;
    if (fclose(f) != 0 || w != size) {
        remove(path);
        return NULL;
    }
    return path;
}

void btf_fuzz_fail(const char *harness, const char *what) {
    fprintf(stderr, "btf_fuzz_%s: invariant broken: %s\n", harness, what);
    abort();
}
