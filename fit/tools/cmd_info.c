/* `btf info PATH`: what a dataset holds, and what is wrong with it. */
#include "cli.h"

#include "btf/btf_dataset.h"

#include <math.h>
#include <stdio.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>

#define MAX_LISTED 20

static void print_usage(FILE *out) {
    fprintf(out,
            "usage: btf info PATH [--json] [--quiet] [--colorspace auto|srgb|linear|gamma2.2]\n"
            "                [--skip-missing-lights]\n\n"
            "Prints what a dataset holds: the layout detected (ubo2003, utia, rti, btfkit),\n"
            "views, lights, image size, format, colour space, sampling, images found, the\n"
            "missing files (first %d) and warnings such as an .lp whose count line disagrees\n"
            "with the lights it lists.\n\n"
            "PATH is a dataset directory, an RTI .lp file, a Bonn BTF database .btf file\n"
            "(UBO2014) or a btfkit-dataset.txt manifest;\n"
            "a material file (.exr) written by `btf fit` is described instead.\n\n"
            "options:\n"
            "  --json            one JSON object on stdout instead of text\n"
            "  -q, --quiet       no summary of missing images and warnings on stderr\n"
            "  --colorspace CS   how 8/16-bit images are decoded (default auto: sRGB, EXR linear)\n"
            "  --skip-missing-lights\n"
            "                    the dataset as `btf fit --skip-missing-lights` sees it: the\n"
            "                    lights whose image is missing left out (listed as skipped)\n"
            "  -h, --help        this help\n\n"
            "examples:\n"
            "  btf info tests/data/rti/loewenkopf      (a real capture in btfkit's source tree)\n"
            "  btf synth --material wool --size 64 --out wool64 && btf info wool64\n\n"
            "Exit codes: 0 the dataset is complete, 1 it cannot be opened or has missing\n"
            "images or warnings (the report is still printed), 2 usage error.\n",
            MAX_LISTED);
}

/* Range of the light polar angles over all views, to see at a glance
 * whether an RTI dome reached grazing angles. */
static void light_theta_range(const btf_dataset *ds, int n_views, double *lo, double *hi) {
    *lo = INFINITY;
    *hi = -INFINITY;
    for (int v = 0; v < n_views; v++)
        for (int l = 0; l < btf_dataset_light_count(ds, v); l++) {
            double t = btf_dataset_light_dir(ds, v, l)->theta_deg;
            if (t < *lo)
                *lo = t;
            if (t > *hi)
                *hi = t;
        }
}

static void print_text(const btf_dataset *ds, const btf_dataset_desc *d) {
    double lo, hi;
    light_theta_range(ds, d->n_views, &lo, &hi);
    int min_lights = d->n_lights;
    for (int v = 0; v < d->n_views; v++) {
        int n = btf_dataset_light_count(ds, v);
        if (n < min_lights)
            min_lights = n;
    }
    printf("dataset:     %s\n", d->path);
    printf("layout:      %s\n", btf_layout_name(d->layout));
    printf("views:       %d\n", d->n_views);
    if (min_lights == d->n_lights)
        printf("lights:      %d per view\n", d->n_lights);
    else
        printf("lights:      %d to %d per view\n", min_lights, d->n_lights);
    printf("light theta: %.1f to %.1f deg\n", lo, hi);
    printf("size:        %d x %d\n", d->width, d->height);
    if (btf_dataset_container(ds))
        printf("container:   %s\n", btf_dataset_container(ds));
    else
        printf("format:      %s\n", btf_image_format_name(d->format));
    printf("colorspace:  %s\n", btf_colorspace_name(d->colorspace));
    printf("sampling:    %s\n", btf_sampling_kind_name(d->sampling));
    printf("images:      %d found, %d missing\n", d->n_images, d->n_missing);
    if (d->n_missing > 0) {
        printf("missing:\n");
        for (int i = 0; i < d->n_missing && i < MAX_LISTED; i++)
            printf("  %s\n", btf_dataset_missing_name(ds, i));
        if (d->n_missing > MAX_LISTED)
            printf("  ... and %d more\n", d->n_missing - MAX_LISTED);
    }
    if (d->n_skipped > 0) {
        printf("skipped:     %d light%s (--skip-missing-lights)\n", d->n_skipped,
               d->n_skipped == 1 ? "" : "s");
        for (int i = 0; i < d->n_skipped && i < MAX_LISTED; i++)
            printf("  %s\n", btf_dataset_skipped_light(ds, i));
    }
    int nw = btf_dataset_warning_count(ds);
    if (nw > 0) {
        printf("warnings:\n");
        for (int i = 0; i < nw; i++)
            printf("  %s\n", btf_dataset_warning(ds, i));
    }
}

static void print_json(const btf_dataset *ds, const btf_dataset_desc *d) {
    double lo, hi;
    light_theta_range(ds, d->n_views, &lo, &hi);
    printf("{\"path\": ");
    btf_cli_json_string(stdout, d->path);
    printf(", \"layout\": \"%s\", \"views\": %d, \"lights\": %d, \"width\": %d, \"height\": %d, "
           "\"format\": \"%s\", \"colorspace\": \"%s\", \"sampling\": \"%s\", "
           "\"light_theta_min\": %.3f, \"light_theta_max\": %.3f, \"images\": %d, "
           "\"n_missing\": %d, \"missing\": [",
           btf_layout_name(d->layout), d->n_views, d->n_lights, d->width, d->height,
           btf_image_format_name(d->format), btf_colorspace_name(d->colorspace),
           btf_sampling_kind_name(d->sampling), lo, hi, d->n_images, d->n_missing);
    for (int i = 0; i < d->n_missing; i++) {
        if (i)
            printf(", ");
        btf_cli_json_string(stdout, btf_dataset_missing_name(ds, i));
    }
    printf("], \"n_skipped\": %d, \"skipped\": [", d->n_skipped);
    for (int i = 0; i < d->n_skipped; i++) {
        if (i)
            printf(", ");
        btf_cli_json_string(stdout, btf_dataset_skipped_light(ds, i));
    }
    printf("], \"container\": ");
    if (btf_dataset_container(ds))
        btf_cli_json_string(stdout, btf_dataset_container(ds));
    else
        printf("null");
    printf(", \"lights_per_view\": [");
    for (int v = 0; v < d->n_views; v++)
        printf("%s%d", v ? ", " : "", btf_dataset_light_count(ds, v));
    printf("], \"warnings\": [");
    for (int i = 0; i < btf_dataset_warning_count(ds); i++) {
        if (i)
            printf(", ");
        btf_cli_json_string(stdout, btf_dataset_warning(ds, i));
    }
    printf("]}\n");
}

static bool parse_colorspace(const char *text, btf_colorspace *out) {
    static const btf_colorspace all[] = {BTF_COLORSPACE_AUTO, BTF_COLORSPACE_LINEAR,
                                         BTF_COLORSPACE_SRGB, BTF_COLORSPACE_GAMMA22};
    for (size_t i = 0; i < sizeof all / sizeof all[0]; i++)
        if (!strcasecmp(text, btf_colorspace_name(all[i]))) {
            *out = all[i];
            return true;
        }
    return false;
}

int btf_cmd_info(int argc, char **argv) {
    const char *path = NULL;
    bool json = false, quiet = false, skip = false;
    btf_colorspace cs = BTF_COLORSPACE_AUTO;
    for (int i = 1; i < argc; i++) {
        const char *arg = argv[i];
        const char *value = NULL;
        bool missing = false;
        if (!strcmp(arg, "-h") || !strcmp(arg, "--help")) {
            print_usage(stdout);
            return BTF_EXIT_OK;
        } else if (!strcmp(arg, "--json")) {
            json = true;
        } else if (!strcmp(arg, "--quiet") || !strcmp(arg, "-q")) {
            quiet = true;
        } else if (!strcmp(arg, "--skip-missing-lights")) {
            skip = true;
        } else if (btf_cli_option(argc, argv, &i, "--colorspace", &value, &missing)) {
            if (missing)
                return BTF_EXIT_USAGE;
            if (!parse_colorspace(value, &cs))
                return btf_cli_usage_error(
                    argv[0], "--colorspace: expected auto, srgb, linear or gamma2.2, got '%s'",
                    value);
        } else if (arg[0] == '-' && arg[1] != '\0') {
            return btf_cli_usage_error(argv[0], "unknown option '%s'", arg);
        } else if (path) {
            return btf_cli_usage_error(argv[0], "one PATH only (got '%s' and '%s')", path, arg);
        } else {
            path = arg;
        }
    }
    if (!path)
        return btf_cli_usage_error(argv[0], "missing PATH (a dataset directory or .lp file)");

    /* A material file is one .exr; a dataset is a folder (or its .lp or manifest). */
    struct stat st;
    size_t len = strlen(path);
    if (stat(path, &st) == 0 && S_ISREG(st.st_mode) && len > 4 &&
        !strcasecmp(path + len - 4, ".exr"))
        return btf_info_material(path, json);

    btf_dataset_open_info info = {.path = path, .colorspace = cs, .skip_missing_lights = skip};
    btf_dataset *ds = NULL;
    btf_error err = {0};
    btf_result res = btf_dataset_open(&info, &ds, &err);
    if (res != BTF_OK)
        return btf_cli_runtime_error(argv[0], res, &err);
    btf_dataset_desc d;
    btf_dataset_get_desc(ds, &d);
    if (json)
        print_json(ds, &d);
    else
        print_text(ds, &d);
    int nw = btf_dataset_warning_count(ds);
    int rc = BTF_EXIT_OK;
    if (d.n_missing > 0 || nw > 0) {
        if (!quiet)
            fprintf(stderr, "btf %s: %s: %d image%s missing, %d warning%s\n", argv[0], path,
                    d.n_missing, d.n_missing == 1 ? "" : "s", nw, nw == 1 ? "" : "s");
        rc = BTF_EXIT_RUNTIME;
    }
    btf_dataset_close(ds);
    return rc;
}
