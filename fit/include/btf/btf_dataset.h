/* btfkit: measured BTF datasets on disk, read one view at a time.
 *
 * A dataset is n_views x n_lights RGB images of one size with their view and
 * light directions. btf_dataset_open scans a directory, detects its layout
 * and takes every angle from the file names (or the manifest), never from an
 * assumed order. Pixels are read only by btf_dataset_load_view, one view's
 * surface reflectance field at a time, so memory is bounded by one view. */
#ifndef BTF_DATASET_H
#define BTF_DATASET_H

#include "btf_common.h"
#include "btf_image.h"
#include "btf_sampling.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum btf_layout {
    BTF_LAYOUT_UNKNOWN = 0,
    BTF_LAYOUT_UBO2003, /* tl015_pl000_tv015_pv120.png (spaces or '_', optional per-view
                           folders, optional 5-digit index prefix "00012 tl...") */
    BTF_LAYOUT_UTIA,    /* tv000_pv000/tl000_pl000_tv000_pv000.png|exr */
    BTF_LAYOUT_RTI,     /* one view, a .lp file: count, then "file x y z" per light */
    BTF_LAYOUT_BTFKIT,  /* written by `btf synth`: btfkit-dataset.txt manifest, see below */
    BTF_LAYOUT_UBO2014, /* one Bonn BTF database file, *.btf: a matrix factorisation
                           (!DFMF08FC, !FMF12FCE, !FMF06FC), see docs/ubo2014.md */
} btf_layout;

/* "ubo2003", "utia", "rti", "btfkit", "ubo2014" */
const char *btf_layout_name(btf_layout layout);

/* The btfkit layout. DIR/btfkit-dataset.txt is a text manifest, one record a
 * line, '#' starts a comment, unknown keys are ignored:
 *
 *   btfkit-dataset 1
 *   size W H
 *   colorspace srgb|linear
 *   view V THETA PHI              (V = 0..n_views-1, once each)
 *   light L THETA PHI             (L = 0..n_lights-1, once each; all views share them)
 *   material NAME                 (informational)
 *   seed S                        (informational)
 *
 * and the image of view V, light L is DIR/vVVV/lLLL.png or .exr (three digits). */
#define BTF_DATASET_MANIFEST "btfkit-dataset.txt"

typedef struct btf_dataset btf_dataset;

typedef struct btf_dataset_open_info {
    const char *path;               /* directory, or the RTI .lp file, or a .btf file */
    btf_colorspace colorspace;      /* AUTO: sRGB for 8/16-bit, linear for EXR */
    const btf_allocator *allocator; /* NULL: malloc */
    size_t memory_budget;           /* bytes one loaded view may take; 0: 8 GiB */
    int threads;                    /* images btf_dataset_load_view decodes at once;
                                       0: one per processor, at most 8 */
    /* Non-zero: a light whose image is missing (an .lp line naming a file that
     * does not exist, a view lacking a light the others have) is left out of
     * every view, so that all views keep one light set, and named in a warning
     * and by btf_dataset_skipped_light. Refused (BTF_ERROR_NOT_FOUND) when a
     * view would keep fewer than BTF_DATASET_MIN_LIGHTS lights or fewer than
     * half of those it lists. Zero: btf_dataset_load_view fails on the
     * missing image, naming it (`btf fit --skip-missing-lights`). */
    int skip_missing_lights;
} btf_dataset_open_info;

/* The fewest lights a view may keep when missing lights are skipped. */
#define BTF_DATASET_MIN_LIGHTS 9

btf_result btf_dataset_open(const btf_dataset_open_info *info, btf_dataset **out, btf_error *err);
void btf_dataset_close(btf_dataset *dataset);

typedef struct btf_dataset_desc {
    btf_layout layout;
    const char *path;
    int width, height; /* of every image (from the first image's header) */
    int n_views;
    int n_lights;  /* the most lights any view has */
    int n_images;  /* images found */
    int n_missing; /* (view, light) pairs the layout implies but are absent */
    int n_skipped; /* lights left out by skip_missing_lights (btf_dataset_skipped_light) */
    btf_image_format format;
    btf_colorspace colorspace;
    btf_sampling_kind sampling; /* UBO2003/UBO2014 when the directions match one, else CUSTOM */
} btf_dataset_desc;

void btf_dataset_get_desc(const btf_dataset *dataset, btf_dataset_desc *out);

/* Directions. Views are ordered by (theta, phi); the lights of a view are the
 * lights its images were taken under, ordered by (theta, phi). A light whose
 * image the layout implies but is absent (an .lp line naming a missing file,
 * a view lacking a light the other views have) stays in the list with a NULL
 * image path, so that btf_dataset_load_view can name it. */
const btf_direction *btf_dataset_view_dir(const btf_dataset *dataset, int view);
int btf_dataset_light_count(const btf_dataset *dataset, int view);
const btf_direction *btf_dataset_light_dir(const btf_dataset *dataset, int view, int light);
/* Path of the image, or NULL where the file is missing (always NULL for a
 * .btf file, which holds no images: n_images counts its views x lights). */
const char *btf_dataset_image_path(const btf_dataset *dataset, int view, int light);
/* Human-readable names of missing images (i < n_missing), e.g. the .lp line
 * that names a file that does not exist. */
const char *btf_dataset_missing_name(const btf_dataset *dataset, int i);
/* The lights skip_missing_lights left out (i < n_skipped): the missing
 * image and the light's direction, e.g. "jpg/image48.jpg (light theta 81.2,
 * phi 30.0)". NULL out of range. */
const char *btf_dataset_skipped_light(const btf_dataset *dataset, int i);
/* The dataset's identity as a short "key=value ..." string (at most
 * BTF_DATASET_IDENTITY_MAX bytes with its NUL): image size, view and light
 * counts, sampling, a digest of every view and light direction, one of the
 * image files' names (relative to the dataset) and sizes, and one of their
 * modification times. Materials record it (btf_material.dataset), so that a
 * checkpoint is not resumed and a material not evaluated against another
 * dataset than the one it was fitted from. */
#define BTF_DATASET_IDENTITY_MAX 256
void btf_dataset_identity(const btf_dataset *dataset, char *buf, size_t cap);
/* What btf_dataset_identity_matches compares beyond the size, the counts and
 * the sampling, which it always does. */
#define BTF_DATASET_IDENTITY_DIRS   1 /* the direction digest (exact) */
#define BTF_DATASET_IDENTITY_FILES  2 /* the image files' names and sizes */
#define BTF_DATASET_IDENTITY_MTIMES 4 /* their modification times */
/* Whether `current` (btf_dataset_identity) is the dataset `recorded` names,
 * for the parts `keys` selects. An empty `recorded` (a file from before
 * identities) matches. On a mismatch `why` says what differs, e.g. "its view
 * or light directions differ (...)". */
int btf_dataset_identity_matches(const char *recorded, const char *current, int keys, char *why,
                                 size_t cap);
/* Things that did not stop the dataset from opening but deserve a look, e.g.
 * an .lp whose count line disagrees with the lights it lists, or image files
 * whose names carry no angles (i < btf_dataset_warning_count). */
int btf_dataset_warning_count(const btf_dataset *dataset);
/* For a dataset that is one container file (a Bonn .btf), one line on what it
 * holds (signature, version, scalar type, components, colour model); NULL for
 * image datasets. */
const char *btf_dataset_container(const btf_dataset *dataset);
const char *btf_dataset_warning(const btf_dataset *dataset, int i);

/* One view's surface reflectance field in texel-major order: for texel t
 * (row-major, t = y*width + x) and channel c (0=R,1=G,2=B), the n_lights
 * samples are contiguous:
 *     samples[((size_t)t * 3 + c) * n_lights + l]
 * in linear light. */
typedef struct btf_view_data {
    int view;
    int width, height;
    int n_lights;
    btf_direction view_dir;
    btf_direction *light_dirs; /* n_lights */
    float *samples;
    /* Internal: the image buffers btf_dataset_reload_view keeps for the next
     * reload into this struct (a fresh 256 x 256 buffer per image cost a
     * quarter of a million page faults per BTF). NULL to start; released by
     * btf_view_data_free. */
    struct btf_view_cache *cache;
    /* Copy of the dataset's allocator the buffers came from (zero: malloc):
     * btf_view_data_free needs no dataset, which may be closed first. */
    btf_allocator allocator;
} btf_view_data;

/* Loads every image of the view. Fails, naming the file, on a missing or
 * unreadable image, an image of another size, or NaN/Inf/negative values;
 * fails with BTF_ERROR_LIMIT before allocating when the view exceeds the
 * memory budget. Images are decoded `threads` at a time, 16 lights per block
 * transposed into place. */
btf_result btf_dataset_load_view(const btf_dataset *dataset, int view, btf_view_data *out,
                                 btf_error *err);
void btf_view_data_free(btf_view_data *data);

/* btf_dataset_load_view into `data`, which is either zeroed or holds an
 * earlier load from the same dataset: its buffers are reused when they have
 * the size this view needs (else freed and allocated anew), so a loop over
 * views maps and faults in the 3 * width * height * n_lights floats once.
 * On failure data is freed and zeroed, as after btf_view_data_free. Free it
 * with btf_view_data_free after the last view. */
btf_result btf_dataset_reload_view(const btf_dataset *dataset, int view, btf_view_data *data,
                                   btf_error *err);

#ifdef __cplusplus
}
#endif

#endif /* BTF_DATASET_H */
