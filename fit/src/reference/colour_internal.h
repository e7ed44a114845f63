/* A faster btf_colour_score_add for loops over many samples (the
 * compressor's colour score): the same counts, the off-colour test made on
 * the cosine of the angle against a precomputed cut (squared: no square
 * root, no division), with the exact angle only where the cosine is within
 * 1e-6 of the cut. Not installed. */
#ifndef BTF_COLOUR_INTERNAL_H
#define BTF_COLOUR_INTERNAL_H

#include "btf/btf_reference.h"

#include <stddef.h>

/* cos of the score's angle threshold, +- 1e-6: a cosine below lo is off
 * colour, one above hi is not, one between is decided by the angle. */
typedef struct btf__colour_cut {
    double lo, hi;
    double lo2, hi2; /* lo |lo|, hi |hi| */
} btf__colour_cut;

/* The cut of score's angle threshold (btf_colour_score_init first). */
void btf__colour_cut_init(btf__colour_cut *cut, const btf_colour_score *score);

/* btf_colour_score_add(score, measured, modelled) without the returned
 * angle: score ends up the same bytes. cut: of score's threshold. */
void btf__colour_score_add_cut(btf_colour_score *score, const btf__colour_cut *cut,
                               const float measured[3], const float modelled[3]);

/* btf__colour_score_add_cut for n samples given as planes: sample t is
 * (measured[0][t], measured[1][t], measured[2][t]) against modelled's. */
void btf__colour_score_add_planes(btf_colour_score *score, const btf__colour_cut *cut,
                                  const float *const measured[3], const float *const modelled[3],
                                  size_t n);

#endif
