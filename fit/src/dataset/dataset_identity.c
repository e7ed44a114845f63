/* btf_dataset_identity (btf_dataset.h): what a material or a checkpoint was
 * fitted from, as one short string, so that a resume or an evaluation
 * against another dataset (or the same one with edited light angles) is
 * refused instead of silently mixing the two. */
#include "btf/btf_dataset.h"

#include "core/internal.h"

#include <inttypes.h>
#include <stdbool.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>

#define FNV_OFFSET 0xcbf29ce484222325ULL
#define FNV_PRIME  0x100000001b3ULL

static void fnv(uint64_t *h, const void *data, size_t n) {
    const unsigned char *p = data;
    for (size_t i = 0; i < n; i++) {
        *h ^= p[i];
        *h *= FNV_PRIME;
    }
}

static void fnv_dir(uint64_t *h, const btf_direction *d) {
    /* the angles as stored (float), rounded to 1e-4 degree so that the
     * same .lp parsed twice always gives the same digest */
    long long t = d ? (long long)(d->theta_deg * 1e4 + (d->theta_deg < 0 ? -0.5 : 0.5)) : -1;
    long long p = d ? (long long)(d->phi_deg * 1e4 + (d->phi_deg < 0 ? -0.5 : 0.5)) : -1;
    fnv(h, &t, sizeof t);
    fnv(h, &p, sizeof p);
}

void btf_dataset_identity(const btf_dataset *dataset, char *buf, size_t cap) {
    if (!buf || cap == 0)
        return;
    buf[0] = '\0';
    if (!dataset)
        return;
    btf_dataset_desc desc;
    btf_dataset_get_desc(dataset, &desc);
    uint64_t dirs = FNV_OFFSET, files = FNV_OFFSET, mtimes = FNV_OFFSET;
    size_t root = desc.path ? strlen(desc.path) : 0;
    for (int v = 0; v < desc.n_views; v++) {
        fnv_dir(&dirs, btf_dataset_view_dir(dataset, v));
        int nl = btf_dataset_light_count(dataset, v);
        fnv(&dirs, &nl, sizeof nl);
        for (int l = 0; l < nl; l++) {
            fnv_dir(&dirs, btf_dataset_light_dir(dataset, v, l));
            const char *path = btf_dataset_image_path(dataset, v, l);
            if (!path) {
                fnv(&files, "\0missing", 8);
                continue;
            }
            /* relative to the dataset, so that a moved copy is the same */
            const char *rel = root && !strncmp(path, desc.path, root) ? path + root : path;
            fnv(&files, rel, strlen(rel) + 1);
            struct stat st;
            long long size = -1, sec = 0, nsec = 0;
            if (stat(path, &st) == 0) {
                size = (long long)st.st_size;
                sec = (long long)st.st_mtim.tv_sec;
                nsec = (long long)st.st_mtim.tv_nsec;
            }
            fnv(&files, &size, sizeof size);
            fnv(&mtimes, &sec, sizeof sec);
            fnv(&mtimes, &nsec, sizeof nsec);
        }
    }
    snprintf(buf, cap,
             "size=%dx%d views=%d lights=%d sampling=%s dirs=%016" PRIx64 " files=%016" PRIx64
             " mtimes=%016" PRIx64,
             desc.width, desc.height, desc.n_views, desc.n_lights,
             btf_sampling_kind_name(desc.sampling), dirs, files, mtimes);
}

/* The value of `key=` in an identity string, into out; false without it. */
static bool identity_value(const char *id, const char *key, char *out, size_t cap) {
    size_t kl = strlen(key);
    for (const char *p = id; p && *p;) {
        while (*p == ' ')
            p++;
        if (!strncmp(p, key, kl) && p[kl] == '=') {
            const char *v = p + kl + 1;
            size_t n = strcspn(v, " ");
            snprintf(out, cap, "%.*s", (int)n, v);
            return true;
        }
        p = strchr(p, ' ');
    }
    return false;
}

int btf_dataset_identity_matches(const char *recorded, const char *current, int keys, char *why,
                                 size_t cap) {
    static const char *const names[] = {"size", "views", "lights", "sampling",
                                        "dirs", "files", "mtimes"};
    static const char *const what[] = {"image size",
                                       "view count",
                                       "light count",
                                       "sampling",
                                       "view or light directions",
                                       "image files (names, sizes)",
                                       "image modification times"};
    static const int needs[] = {0,
                                0,
                                0,
                                0,
                                BTF_DATASET_IDENTITY_DIRS,
                                BTF_DATASET_IDENTITY_FILES,
                                BTF_DATASET_IDENTITY_MTIMES};
    if (why && cap)
        why[0] = '\0';
    if (!recorded || !recorded[0] || !current)
        return true; /* an older file: nothing to compare */
    for (int k = 0; k < 7; k++) {
        if (needs[k] && !(keys & needs[k]))
            continue;
        char a[64], b[64];
        bool ha = identity_value(recorded, names[k], a, sizeof a);
        bool hb = identity_value(current, names[k], b, sizeof b);
        if (ha != hb || (ha && strcmp(a, b))) {
            if (why && cap)
                snprintf(why, cap, "its %s differ (%s=%s, the dataset has %s)", what[k], names[k],
                         ha ? a : "?", hb ? b : "?");
            return false;
        }
    }
    return true;
}
