/* btfkit: a whole dataset into a material file, the loop `btf fit` runs.
 *
 * btf_fit_dataset fits the selected views of an open dataset one after the
 * other with btf_fit_view (btf_model.h) and writes one material file. With a
 * checkpoint folder every fitted view is saved there as it is done, so that
 * a call that was interrupted (a signal, a full disk, a crash) and is made
 * again with the same settings fits only the views still missing; the
 * checkpoints are removed once the material is written. With more than one
 * thread the next view is read, and the last one checkpointed, on helper
 * threads while a view is fitted. The written bytes depend neither on the
 * thread count nor on which views came from checkpoints.
 *
 * The call prints nothing: what `btf fit` shows comes from the events and
 * the summary. */
#ifndef BTF_FIT_H
#define BTF_FIT_H

#include "btf_common.h"
#include "btf_dataset.h"
#include "btf_material.h"
#include "btf_model.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum btf_fit_event_kind {
    BTF_FIT_EVENT_TEMP_REMOVED,  /* path: a temporary file left by a killed run was removed */
    BTF_FIT_EVENT_VIEW_BEGIN,    /* view, index, count: a view's fit starts */
    BTF_FIT_EVENT_VIEW_PROGRESS, /* view, fraction of its fit done in [0, 1] */
    BTF_FIT_EVENT_VIEW_DONE,     /* view, stats: fitted, its checkpoint under way */
} btf_fit_event_kind;

typedef struct btf_fit_event {
    btf_fit_event_kind kind;
    int view;                        /* the dataset's view index */
    int index;                       /* 1-based among the selected views, resumed ones first */
    int count;                       /* selected views */
    double fraction;                 /* VIEW_PROGRESS */
    const btf_fit_view_stats *stats; /* VIEW_DONE */
    const char *path;                /* TEMP_REMOVED */
} btf_fit_event;

/* Called on the calling thread. */
typedef void (*btf_fit_event_fn)(void *user, const btf_fit_event *event);
/* Called around every file the call writes (the material on the calling
 * thread, each checkpoint on a helper thread when threads > 1), so that a
 * program can hold a signal until the file is committed or discarded
 * (`btf fit` does). */
typedef void (*btf_fit_write_fn)(void *user);

/* Zero members mean the defaults noted. */
typedef struct btf_fit_dataset_info {
    const btf_dataset *dataset; /* open; not changed */
    const char *output;         /* the material file, written atomically */
    const int *views;           /* n_views indices to fit (a shard); NULL: every view */
    int n_views;
    btf_model_kind model; /* BTF_MODEL_LAFORTUNE (0) ... */
    int lobes;            /* Lafortune models: 1..BTF_MAX_LOBES (0: 1); else ignored */
    /* > 0: one lobe plus a diffuse term of this exponent per channel
     * (btf_fit_view_info.diffuse), the material has 2 lobes in memory,
     * btf_material.diffuse = E (the file stores the term's albedos, format
     * version 4) and "diffuse=E" in its settings; needs a Lafortune model,
     * the shared shape and lobes 0 or 1. 0: none. `btf fit`'s default is
     * BTF_DIFFUSE_DEFAULT_EXPONENT wherever it applies (`--no-diffuse`: 0);
     * a zeroed info keeps the lobe alone, as before the term existed. */
    double diffuse;
    int poly_degree;           /* LAFORTUNE_POLY: 0..BTF_REMAP_MAX_DEGREE; else ignored */
    btf_mapping_kind mapping;  /* LAFORTUNE_POLY */
    btf_lobe_shape lobe_shape; /* Lafortune models (PER_CHANNEL = 0; btf fit: SHARED) */
    btf_lm_settings lm;        /* max_iterations, ftol and xtol are recorded in the file */
    btf_precision precision;   /* of the stored parameters */
    int threads;               /* fit, checkpoint and compress; 0 or 1: the calling thread */
    /* NULL: no checkpoints. Created if missing (not its parents). */
    const char *checkpoint_dir;
    int resume; /* nonzero: views found in checkpoint_dir with the same settings are kept */
    btf_fit_event_fn on_event;               /* optional */
    btf_fit_write_fn write_begin, write_end; /* optional, both or neither */
    void *user;                              /* passed to the three callbacks */
    const btf_allocator *allocator;          /* the material's and the fits' buffers */
} btf_fit_dataset_info;

/* The step a failed call stopped at. */
typedef enum btf_fit_stage {
    BTF_FIT_STAGE_NONE = 0,   /* it succeeded */
    BTF_FIT_STAGE_SETUP,      /* arguments, output check, material, checkpoint folder */
    BTF_FIT_STAGE_FREE_SPACE, /* the output folder lacks space: bytes_free < bytes_needed */
    BTF_FIT_STAGE_READ,       /* a view's images */
    BTF_FIT_STAGE_FIT,        /* btf_fit_view */
    BTF_FIT_STAGE_CHECKPOINT, /* failed_view was fitted, its checkpoint not written */
    BTF_FIT_STAGE_WRITE,      /* the material; every fitted view is in a checkpoint */
} btf_fit_stage;

typedef struct btf_fit_dataset_summary {
    int views_selected, views_fitted, views_resumed;
    size_t fits; /* per-texel Lafortune fits (0 for PTM and HSH) */
    size_t stop_counts[BTF_LM_STOP_COUNT];
    size_t remap_identity;     /* images whose remap fell back to the identity */
    int iterations_median_max; /* the largest per-view median of LM trials */
    int iterations_p99_max;
    /* The fit error of the material: over the views fitted now and those
     * resumed from checkpoints (each checkpoint keeps its view's error),
     * mean MAE and root of the mean RMSE^2 over views_in_error views;
     * views_in_error < views_fitted + views_resumed only where a checkpoint
     * of an older version carried no error. */
    double mae, rmse;
    int views_in_error;
    /* seconds_read and seconds_write count only the waits on the helper
     * threads, the rest overlapped the fits */
    double seconds_read, seconds_fit, seconds_poly, seconds_write, seconds_total;
    btf_fit_stage failed_stage;
    int failed_view;      /* READ, FIT, CHECKPOINT: the view; else -1 */
    int checkpoints_kept; /* views safe in checkpoint_dir after a failure */
    double bytes_needed;  /* the estimate checked against bytes_free */
    double bytes_free;    /* FREE_SPACE: what the folder had */
    char settings[512];   /* the settings string stored in the material */
} btf_fit_dataset_summary;

/* Fits the selected views of info->dataset into info->output. The material's
 * lights are those of the first selected view, which every other view must
 * share. Before any fit it checks that the output can be created and that
 * its folder has the space the material and its checkpoints need. Fails with
 * BTF_ERROR_INVALID_ARGUMENT on a bad argument (a view index out of range, an
 * empty selection, write_begin without write_end), BTF_ERROR_LIMIT when the
 * space is lacking, and otherwise with the error of the step that failed,
 * which summary->failed_stage names; checkpoints written before a failure
 * are kept. summary may be NULL. */
btf_result btf_fit_dataset(const btf_fit_dataset_info *info, btf_fit_dataset_summary *summary,
                           btf_error *err);

#ifdef __cplusplus
}
#endif

#endif /* BTF_FIT_H */
