/* btf-demo --figure: the paper's Fig. 1 / Fig. 4 analogue. Rows are light
 * and view positions; columns the measured data, the 1-lobe Lafortune fit
 * (the proposed model without its remap) and the proposed model, on a
 * sphere and on a flat patch; each model panel carries its mean absolute
 * error against the measured panel beside it. */
#include "demo_app.h"

#include "text/font5x7.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct figure_row {
    float camera[2], light[2];
} figure_row;

/* Head-on view under an oblique light at a measured direction (45, 60), head-on
 * view under a grazing light,
 * an oblique view with the light from the side. */
static const figure_row rows[] = {
    {{0.0f, 0.0f}, {45.0f, 60.0f}},
    {{0.0f, 0.0f}, {75.0f, 30.0f}},
    {{55.0f, 90.0f}, {45.0f, 210.0f}},
};
static const demo_mode cols[] = {DEMO_MODE_RAW, DEMO_MODE_LAFORTUNE, DEMO_MODE_PROPOSED};
static const char *col_names[] = {"MEASURED", "LAFORTUNE 1 LOBE", "PROPOSED"};

#define LABEL_W 110
#define HEADER  30
#define GAP     4
#define CAPTION 12

static const float white[3] = {8.0f, 8.0f, 8.0f};
static const float grey[3] = {0.8f, 0.8f, 0.8f};

int demo_figure(demo_app *app, const char *path, int panel) {
    const int nr = (int)(sizeof rows / sizeof rows[0]), nc = 6;
    int w = LABEL_W + nc * (panel + GAP) + GAP;
    int h = HEADER + nr * (panel + CAPTION + GAP) + GAP;
    size_t pp = (size_t)panel * (size_t)panel;
    float *canvas = calloc((size_t)w * (size_t)h * 3, sizeof *canvas);
    float *shots[3] = {malloc(pp * 4 * sizeof(float)), malloc(pp * 4 * sizeof(float)),
                       malloc(pp * 4 * sizeof(float))};
    int rc = 1;
    if (!canvas || !shots[0] || !shots[1] || !shots[2]) {
        fprintf(stderr, "btf-demo: out of memory for the figure\n");
        goto done;
    }
    int gx = LABEL_W + GAP;
    btf__font_draw(canvas, w, h, gx, 4, 1, "SPHERE", white);
    btf__font_draw(canvas, w, h, gx + 3 * (panel + GAP), 4, 1, "FLAT PATCH", white);
    for (int c = 0; c < nc; c++)
        btf__font_draw(canvas, w, h, gx + c * (panel + GAP), 17, 1, col_names[c % 3], grey);
    const float clear[3] = {0.02f, 0.02f, 0.025f};
    for (int r = 0; r < nr; r++) {
        int y0 = HEADER + r * (panel + CAPTION + GAP);
        char label[64];
        snprintf(label, sizeof label, "VIEW TH %.0f PH %.0f", (double)rows[r].camera[0],
                 (double)rows[r].camera[1]);
        btf__font_draw(canvas, w, h, 4, y0 + panel / 2 - 12, 1, label, white);
        snprintf(label, sizeof label, "LIGHT TH %.0f PH %.0f", (double)rows[r].light[0],
                 (double)rows[r].light[1]);
        btf__font_draw(canvas, w, h, 4, y0 + panel / 2 + 4, 1, label, white);
        for (int patch = 0; patch < 2; patch++) {
            for (int c = 0; c < 3; c++) {
                demo_shot s = {.patch = patch,
                               .camera = {rows[r].camera[0], rows[r].camera[1]},
                               .light = {rows[r].light[0], rows[r].light[1]},
                               .tiles = patch ? 1.0f : 2.0f,
                               .mode = cols[c]};
                if (demo_app_render(app, &s, shots[c]) != 0)
                    goto done;
            }
            for (int c = 0; c < 3; c++) {
                int x0 = gx + (3 * patch + c) * (panel + GAP);
                double sum = 0.0;
                size_t covered = 0;
                for (int y = 0; y < panel; y++) {
                    for (int x = 0; x < panel; x++) {
                        size_t i = (size_t)y * (size_t)panel + (size_t)x;
                        const float *px = shots[c] + 4 * i, *raw = shots[0] + 4 * i;
                        float *o = canvas + (((size_t)(y0 + y) * (size_t)w) + (size_t)(x0 + x)) * 3;
                        memcpy(o, px, 3 * sizeof(float));
                        /* Pixels still at the clear colour in the raw panel are background. */
                        if (raw[0] == clear[0] && raw[1] == clear[1] && raw[2] == clear[2])
                            continue;
                        ++covered;
                        for (int k = 0; k < 3; k++)
                            sum += fabs((double)px[k] - (double)raw[k]);
                    }
                }
                if (c > 0 && covered) {
                    snprintf(label, sizeof label, "MAE %.4f", sum / (3.0 * (double)covered));
                    btf__font_draw(canvas, w, h, x0, y0 + panel + 2, 1, label, grey);
                    printf("figure: row %d %s %s: MAE against the measured panel %.4f\n", r,
                           patch ? "patch" : "sphere", demo_mode_name(cols[c]),
                           sum / (3.0 * (double)covered));
                }
            }
        }
    }
    rc = demo_write_png(path, canvas, w, h);
    if (rc == 0)
        printf("wrote %s (%dx%d)\n", path, w, h);
done:
    free(canvas);
    for (int i = 0; i < 3; i++)
        free(shots[i]);
    return rc;
}
