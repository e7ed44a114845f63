/* The Bonn BTF database's `.btf` container (UBO2014 and the older FMF files):
 * a per-channel or shared matrix factorisation of the BTF, read one view at a
 * time with pread, never decoded whole. The format follows Zdravko Velinov's
 * MIT-licensed Free BTF Library (btf.hh); docs/ubo2014.md lists the fields.
 * Not installed. */
#ifndef BTF_DATASET_UBO2014_H
#define BTF_DATASET_UBO2014_H

#include "btf/btf_dataset.h"
#include "core/internal.h"

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

/* Largest view and light count read: the file's own size bounds every other
 * count, this one keeps the int indices of the dataset API safe. */
#define BTF__BTF14_MAX_DIRS 65536
/* Colour models read (field of !DFMF files). */
#define BTF__BTF14_COLOR_RGB    0
#define BTF__BTF14_COLOR_LOGYUV 11
/* Dynamic range reduction and the log-luminance model add this before the log. */
#define BTF__BTF14_DRR_EPS 1e-5f

typedef enum btf__btf14_kind {
    BTF__BTF14_DFMF = 0, /* "!DFMF08FC": one factorisation per channel */
    BTF__BTF14_FMF1,     /* "!FMF12FCE": one for all channels, extended header */
    BTF__BTF14_FMF0,     /* "!FMF06FC": one for all channels */
} btf__btf14_kind;

typedef struct btf__btf14 btf__btf14;

/* What the header says, for `btf info` and the tests. */
typedef struct btf__btf14_info {
    btf__btf14_kind kind;
    const char *signature; /* "!DFMF08FC", with an "R" appended when rotations follow */
    bool rotations;
    uint32_t version;     /* common header version, 1..4 */
    uint32_t n_rotations; /* matrices listed (skipped) */
    uint32_t color_model; /* 0 or 11 (always 0 for FMF) */
    bool drr;             /* dynamic range reduction: value = exp(v) - 1e-5 */
    uint32_t ext_version; /* FMF1 extended header version, 0..2 */
    uint32_t xml_bytes;   /* length of the XML string (version 3+), skipped */
    int n_views, n_lights, width, height;
    int scalar_size[3]; /* bytes of one U / SxV scalar per channel: 2, 4 or 8 */
    int components[3];  /* per channel (FMF: the shared count three times) */
    char channel_names[3][16];
    char setup[3][81]; /* measurement setup, image sensor, light source (printable) */
    uint64_t file_size;
} btf__btf14_info;

/* Opens and checks the whole layout against the file size before anything
 * is allocated by count. Fails with BTF_ERROR_FORMAT (or _VERSION, _LIMIT),
 * the message naming the file and the field. */
btf_result btf__btf14_open(const char *path, const btf_allocator *allocator, btf__btf14 **out,
                           btf_error *err);
void btf__btf14_close(btf__btf14 *b);
const btf__btf14_info *btf__btf14_get_info(const btf__btf14 *b);

/* One line for `btf info`: signature, version, scalars, components, colour
 * model, channels, rotations, file size. */
const char *btf__btf14_description(const btf__btf14 *b);

/* Directions in the dataset's order, by (theta, phi) like every layout (two
 * views or two lights with the same angles are refused at open), with the
 * index each has in the file. Every view of the file lists its lights; those
 * of view 0 are used for all, as by the reference reader, and
 * btf__btf14_light_mismatch returns the largest angle (degrees) by which a
 * later view's list differs, with that view and light (file indices). */
btf_direction btf__btf14_view_dir(const btf__btf14 *b, int view);
int btf__btf14_view_file_index(const btf__btf14 *b, int view);
btf_direction btf__btf14_light_dir(const btf__btf14 *b, int light);
int btf__btf14_light_file_index(const btf__btf14 *b, int light);
float btf__btf14_light_mismatch(const btf__btf14 *b, int *view, int *light);

/* Decodes view `view` (dataset order) into the dataset layout
 *     samples[((size_t)t * 3 + c) * n_lights + l]
 * (l in dataset order, texel t = y * width + x), which is the file's column
 * (height - 1 - y) * width + x: the file's origin is at the bottom, as the
 * reference flips it. Channels are RGB after the colour model and the dynamic
 * range reduction; negative reconstructions are set to 0; a non-finite value
 * fails with BTF_ERROR_BAD_VALUE naming the view, texel and light. Working
 * memory besides `samples`: the view's U rows and at most 4 MiB of SxV
 * floats, refused with BTF_ERROR_LIMIT above `budget` (0: no limit). */
btf_result btf__btf14_read_view(const btf__btf14 *b, int view, float *samples, size_t budget,
                                btf_error *err);

/* Compares the file's directions with btfkit's UBO2014 sampling: true when
 * every view and every light lies within tol_deg of a distinct direction of
 * it; otherwise `why` says what differs first (a count, or a direction and how
 * far it is from the nearest). */
bool btf__btf14_check_ubo2014(const btf__btf14 *b, float tol_deg, char *why, size_t cap);

#endif /* BTF_DATASET_UBO2014_H */
