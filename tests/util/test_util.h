/* Helpers shared by the cmocka tests. */
#ifndef BTF_TEST_UTIL_H
#define BTF_TEST_UTIL_H

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

/* A fresh empty directory under $BTF_TEST_TMP for this test, e.g.
 * build/tests/tmp/<name>; returns a static-free, caller-owned string. */
char *btf_test_dir(const char *name);
/* Joins directory and file name into a new string. */
char *btf_test_path(const char *dir, const char *file);
/* $BTF_SHARED_DATA/<sub> when it exists, else NULL (tests then skip). */
char *btf_test_shared(const char *sub);
/* Writes `size` bytes to a file; returns 0 on success. */
int btf_test_write_file(const char *path, const void *data, size_t size);
/* Reads a whole file (NUL-terminated past its end); *size receives its
 * length. NULL on failure. */
void *btf_test_read_file(const char *path, size_t *size);
/* Runs a shell command, returns its exit status (or -1). */
int btf_test_system(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
/* Deterministic test randomness (splitmix64): the next 64 bits, a uniform
 * double in [0, 1), and a standard normal (Box-Muller). */
uint64_t rng_next(uint64_t *state);
double rng_uniform(uint64_t *state);
double rng_gauss(uint64_t *state);
/* Path of the built `btf` program ($BTF_CLI). */
const char *btf_test_cli(void);

struct btf_view_data;
struct btf_sampling;
/* A synthetic view for the fitter's tests: w x h texels under `lights`, one
 * random Lafortune lobe per texel and channel (within 70 deg of the normal,
 * n 1..41), with `distort` every value bent by 0.05 + 0.7 sqrt(v) (a
 * monotone curve the remap undoes and a lobe cannot), plus 0.5% uniform
 * noise. Deterministic in seed; light_dirs and samples are malloc'd. */
void btf_test_lobe_view(struct btf_view_data *d, const struct btf_sampling *lights, int view, int w,
                        int h, uint64_t seed, int distort);

#endif
