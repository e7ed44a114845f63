/* What the two writer-reader harnesses (fuzz_material_rt, fuzz_material_z)
 * share: the headers they test through, the input read as a byte stream
 * (wrapping around), and the writer's test override one byte chooses. */
#ifndef BTF_FUZZ_MATERIAL_INPUT_H
#define BTF_FUZZ_MATERIAL_INPUT_H

#include "btf_fuzz.h"

#include "btf/btf_material.h"
#include "btf/btf_model.h"
#include "core/internal.h"
#include "material/material_internal.h"

#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct input {
    const uint8_t *p;
    size_t n, pos;
} input;

static inline uint8_t next_byte(input *in) {
    return in->n ? in->p[in->pos++ % in->n] : 0;
}

/* The next 4 bytes, the first the most significant. */
static inline uint32_t next_u32(input *in) {
    uint32_t u = 0;
    for (int i = 0; i < 4; i++)
        u = u << 8 | next_byte(in);
    return u;
}

/* The float whose bits are u. */
static inline float float_of_bits(uint32_t u) {
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}

/* One case in four of byte b carries an override the reader must catch
 * (*refused_expected): version first_bad + (b >> 3), a part count one off,
 * or a flipped bit of a parameter checksum; bit 6: single-line zip chunks. */
static inline btf__material_write_override override_of(uint8_t b, int first_bad,
                                                       bool *refused_expected) {
    btf__material_write_override ov = {.version = BTF_MATERIAL_FORMAT_VERSION};
    switch (b % 8) {
    case 0:
        ov.version = (int)(b >> 3) + first_bad;
        break;
    case 1:
        ov.n_parts_delta = b & 8 ? 1 : -1;
        break;
    case 2:
        ov.params_crc_xor = 1u << (b >> 3);
        break;
    default:
        break;
    }
    *refused_expected = ov.version != BTF_MATERIAL_FORMAT_VERSION || ov.n_parts_delta != 0 ||
                        ov.params_crc_xor != 0;
    ov.single_line_zip = (b & 0x40) != 0;
    return ov;
}

#endif
