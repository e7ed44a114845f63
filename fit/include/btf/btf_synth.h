/* btfkit: synthetic BTFs rendered from procedural height-field surfaces.
 *
 * Real multi-view BTFs are not available offline, so this generator stands in
 * for them. Each material is a periodic height field with per-point albedo,
 * specular colour, roughness and fibre tangent, rectified to the head-on view
 * like the Bonn data: for every output texel and view the view ray is cast
 * into the height field (masking, parallax), the light ray is cast from the
 * hit point (cast shadows), and the hit is shaded with a Lambertian plus
 * anisotropic GGX BRDF (wool adds the sheen and the grazing-angle
 * attenuation of its layer of loose fibres). The `lafortune` material instead evaluates known
 * per-texel one-lobe Lafortune parameters plus Gaussian noise, so that a fit
 * can be checked against the truth.
 *
 * Everything is a pure function of the seed (a counter-based hash, no global
 * state): the same seed gives the same bytes whatever the thread count.
 * Values are linear light, mostly in [0, 1] (highlights may exceed 1; PNG
 * output clamps them). */
#ifndef BTF_SYNTH_H
#define BTF_SYNTH_H

#include "btf_common.h"
#include "btf_image.h"
#include "btf_sampling.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum btf_synth_material {
    BTF_SYNTH_WOOL = 0,  /* knitted yarn: interleaved loops, anisotropic, deep grooves (hard) */
    BTF_SYNTH_STONE,     /* rough granite-like grains, near diffuse (easy) */
    BTF_SYNTH_LEATHER,   /* pebble grain with creases, moderately glossy */
    BTF_SYNTH_METAL,     /* plain weave of brushed brass wire, specular */
    BTF_SYNTH_LAFORTUNE, /* known one-lobe Lafortune parameters per texel, plus noise */
    BTF_SYNTH_MATERIAL_COUNT
} btf_synth_material;

/* "wool", "stone", "leather", "metal", "lafortune". */
const char *btf_synth_material_name(btf_synth_material material);
/* Returns 1 and sets *out for a known name (case-sensitive), else 0. */
int btf_synth_material_parse(const char *name, btf_synth_material *out);

#define BTF_SYNTH_DEFAULT_SIZE  64
#define BTF_SYNTH_DEFAULT_NOISE 0.005f
/* The dataset writer keeps every light's shadow map (n_lights x (2N)^2 x 2
 * bytes) and, per thread, a view's hits (about 420 N^2 bytes): at N = 256
 * about 42 MB + 27 MB a thread, at 512 four times that. */
#define BTF_SYNTH_MAX_SIZE 512

/* Zero-initialised means defaults throughout. */
typedef struct btf_synth_create_info {
    btf_synth_material material;
    int size;                   /* images are size x size texels; 0: 64 */
    btf_sampling_kind sampling; /* views and lights; CUSTOM (0): UBO2003 */
    uint64_t seed;
    btf_image_format format; /* PNG (sRGB 8-bit) or EXR (linear half); UNKNOWN: PNG */
    int threads;             /* worker threads; 0: 1 */
    float noise;             /* lafortune only: Gaussian sigma added to every value;
                                0: BTF_SYNTH_DEFAULT_NOISE, negative: no noise */
    const btf_allocator *allocator;
    /* Called from worker threads (serialised) with the fraction of images
     * done; may be NULL. */
    void (*progress)(void *user, double fraction);
    void *progress_user;
} btf_synth_create_info;

typedef struct btf_synth btf_synth;

/* Builds the material's surface (height field and maps) for the seed. */
btf_result btf_synth_create(const btf_synth_create_info *info, btf_synth **out, btf_error *err);
void btf_synth_destroy(btf_synth *synth);

int btf_synth_size(const btf_synth *synth);
btf_synth_material btf_synth_get_material(const btf_synth *synth);
/* The Gaussian sigma actually added (0 for the height-field materials). */
float btf_synth_noise(const btf_synth *synth);

/* Render flags: ablations that show what each effect contributes. */
enum {
    BTF_SYNTH_NO_SHADOWS = 1u << 0,  /* skip the light ray (no cast shadows) */
    BTF_SYNTH_NO_PARALLAX = 1u << 1, /* shade each texel's own column (no masking/parallax) */
    BTF_SYNTH_NO_NOISE = 1u << 2,    /* lafortune: the noiseless truth */
};

/* Renders the image seen from `view` under `light` (unit vectors in the
 * surface frame, view->z > 0.01) into rgb[(y*size + x)*3 + c], linear light,
 * using the create info's thread count. A light below the horizon gives black.
 * The dataset writer calls the same function, so for sampled directions the
 * result equals the written image before encoding. */
btf_result btf_synth_render(const btf_synth *synth, const btf_direction *view,
                            const btf_direction *light, unsigned flags, float *rgb, btf_error *err);

/* lafortune only: the true parameters for `view`, in the material layout of
 * btf_material.h with one lobe: params[((size_t)t*3 + c)*5 + k] for
 * k = rho, dx, dy, dz, n and t = y*size + x. */
btf_result btf_synth_lafortune_truth(const btf_synth *synth, const btf_direction *view,
                                     float *params, btf_error *err);

/* Renders every (view, light) image of the sampling and writes the btfkit
 * layout (btf_dataset.h) into out_dir, created if needed: vVVV/lLLL.png|exr,
 * then the manifest btfkit-dataset.txt (last, so that a dataset with a
 * manifest is complete), and for lafortune the truth as a material file
 * truth.exr. Every file is written atomically. */
btf_result btf_synth_write_dataset(const btf_synth *synth, const char *out_dir, btf_error *err);

/* btf_synth_create + btf_synth_write_dataset + btf_synth_destroy. */
btf_result btf_synth_generate(const btf_synth_create_info *info, const char *out_dir,
                              btf_error *err);

#ifdef __cplusplus
}
#endif

#endif /* BTF_SYNTH_H */
