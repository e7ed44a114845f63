/* btf_fuzz_replay HARNESS PATH...: runs every file (folders: every file in
 * them) through one harness, as libFuzzer would, without libFuzzer. */
#include "btf_fuzz.h"

#include <dirent.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

static int run_file(btf_fuzz_fn fn, const char *path) {
    FILE *f = fopen(path, "rb");
    if (!f) {
        fprintf(stderr, "%s: cannot open\n", path);
        return 1;
    }
    size_t cap = 1 << 16, n = 0;
    unsigned char *buf = malloc(cap);
    size_t got;
    while (buf && (got = fread(buf + n, 1, cap - n, f)) > 0) {
        n += got;
        if (n == cap) {
            unsigned char *b2 = realloc(buf, cap * 2);
            if (!b2) {
                free(buf);
                buf = NULL;
                break;
            }
            buf = b2;
            cap *= 2;
        }
    }
    fclose(f);
    if (!buf) {
        fprintf(stderr, "%s: out of memory\n", path);
        return 1;
    }
    fprintf(stderr, "%s (%zu bytes)\n", path, n);
    fn(buf, n);
    free(buf);
    return 0;
}

int main(int argc, char **argv) {
    if (argc < 3) {
        fprintf(stderr, "usage: btf_fuzz_replay HARNESS PATH...\nharnesses:");
        for (int i = 0; btf_fuzz_names_list[i]; i++)
            fprintf(stderr, " %s", btf_fuzz_names_list[i]);
        fprintf(stderr, "\n");
        return 2;
    }
    btf_fuzz_fn fn = btf_fuzz_lookup(argv[1]);
    if (!fn) {
        fprintf(stderr, "btf_fuzz_replay: unknown harness '%s'\n", argv[1]);
        return 2;
    }
    int bad = 0;
    for (int i = 2; i < argc; i++) {
        struct stat st;
        if (stat(argv[i], &st) == 0 && S_ISDIR(st.st_mode)) {
            DIR *d = opendir(argv[i]);
            struct dirent *e;
            while (d && (e = readdir(d)) != NULL) {
                if (e->d_name[0] == '.')
                    continue;
                char path[4096];
                snprintf(path, sizeof path, "%s/%s", argv[i], e->d_name);
                bad |= run_file(fn, path);
            }
            if (d)
                closedir(d);
        } else {
            bad |= run_file(fn, argv[i]);
        }
    }
    return bad;
}
