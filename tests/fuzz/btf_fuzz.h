/* The fuzz harnesses of btfkit's file parsers. Each is a plain function so
 * that the same code runs under libFuzzer (fuzz_entry.c, BTF_FUZZ=ON with
 * clang) and in the normal suite, where test_fuzz_replay feeds it every
 * corpus and crash file. A harness returns 0 and aborts when the parser
 * breaks one of its own promises (a crash, a NaN it let through, an error
 * without a message), so that both the fuzzer and the replay see it. */
#ifndef BTF_FUZZ_H
#define BTF_FUZZ_H

#include <stddef.h>
#include <stdint.h>

int btf_fuzz_material(const uint8_t *data, size_t size);
int btf_fuzz_lp(const uint8_t *data, size_t size);
int btf_fuzz_names(const uint8_t *data, size_t size);
int btf_fuzz_manifest(const uint8_t *data, size_t size);
int btf_fuzz_image(const uint8_t *data, size_t size);
int btf_fuzz_material_rt(const uint8_t *data, size_t size);
int btf_fuzz_btf14(const uint8_t *data, size_t size);
int btf_fuzz_material_z(const uint8_t *data, size_t size);

/* Harness name -> function, for the replay driver; NULL when unknown. */
typedef int (*btf_fuzz_fn)(const uint8_t *data, size_t size);
btf_fuzz_fn btf_fuzz_lookup(const char *name);
extern const char *const btf_fuzz_names_list[]; /* NULL-terminated */

/* Writes `data` to a file private to this process (the parsers under test
 * open paths, not buffers) and returns its path, or NULL. The folder is
 * $BTF_FUZZ_TMP, else $BTF_TEST_TMP, else /tmp; `suffix` is the extension. */
const char *btf_fuzz_write_temp(const char *tag, const char *suffix, const uint8_t *data,
                                size_t size, char *path, size_t cap);

/* Aborts with a message: a broken invariant is a finding. */
void btf_fuzz_fail(const char *harness, const char *what);

#endif /* BTF_FUZZ_H */
