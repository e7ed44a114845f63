/* btfkit: the limits every part of btfkit agrees on (the fitter, the material
 * file, the CPU reference and interpolation, libbtf_vk and the shaders).
 * btf_material_validate (btf_material.h) enforces them on a material; the
 * writer, the reader, the fitter and libbtf_vk all call it, so a material one
 * part accepts is one every part can use. tests/test_limits.c fails if a part
 * drifts from them.
 *
 * Only #defines of integer constants and comments: the file is valid C and
 * valid GLSL, and shaders/btf_eval.glsl includes it (through btf_gpu_layout.h)
 * as the C side does, so a limit is written once. */
#ifndef BTF_LIMITS_H
#define BTF_LIMITS_H

/* Lafortune lobes of a material, 1..BTF_MAX_LOBES. */
#define BTF_MAX_LOBES        4
#define BTF_LAFORTUNE_PARAMS 5 /* per lobe: rho, dx, dy, dz, n */

/* Degree of the per-image polynomial remap, 0..BTF_REMAP_MAX_DEGREE. */
#define BTF_REMAP_MAX_DEGREE 8

/* Texels on a side of a material's parameter maps, 1..BTF_MAX_SIDE. */
#define BTF_MAX_SIDE 65536

/* Views, and lights, of a material, 1..BTF_MAX_DIRECTIONS: the lookup tables
 * of btf_interp.h store direction indices as uint16. */
#define BTF_MAX_DIRECTIONS 65535

/* Edge crossings of one triangle walk (btf_interp.h), CPU and shader alike. */
#define BTF_INTERP_WALK_MAX 8

#endif /* BTF_LIMITS_H */
