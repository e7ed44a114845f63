/* Internal pieces of the material module shared by material.c,
 * material_file.c and the tests. Not installed. */
#ifndef BTF_MATERIAL_INTERNAL_H
#define BTF_MATERIAL_INTERNAL_H

#include "btf/btf_material.h"

#include <stdbool.h>

/* The bounds a file may declare are those of every material
 * (btf_limits.h, enforced by btf_material_validate); they also keep every
 * size product far from overflow and refuse absurd headers before anything
 * is allocated. */

/* Deliberately inconsistent files for the tests of the reader's refusals.
 * A zero member means "write the true value". */
typedef struct btf__material_write_override {
    int version;             /* written as btfkit.version */
    int n_parts_delta;       /* added to btfkit.nParts */
    uint32_t params_crc_xor; /* flips bits of every btfkit.paramsCrc32 */
    bool single_line_zip;    /* ZIPS instead of ZIP: many small chunks, where
                                OpenEXRCore's exact-size case shows up */
    bool uncompressed;       /* NONE instead of ZIP: `btf fit` checkpoints, which
                                are read back once or never, so zlib's time
                                on them is wasted; the reader takes either */
    int threads;             /* threads that check and compress (0: one per
                                online CPU, at most 8): `btf fit --threads` */
    bool no_diffuse_attr;    /* a diffuse material's channels without its
                                btfkit.diffuse (left out of the header CRC too) */
} btf__material_write_override;

btf_result btf__material_write_ex(const char *path, const btf_material *material,
                                  const btf__material_write_override *override, btf_error *err);

#endif /* BTF_MATERIAL_INTERNAL_H */
